"""SSP 1.0 export and import (orchestrator.ssp).

The round trip is checked three ways: the package follows the SSP 1.0 schemas and fmpy's
independent SSP reader sees the config's components, connections and parameter values in it;
the imported config validates to the same system; and it runs to bit-identical results (the
same FMUs, the same plan: tolerance zero).
"""

import re
import shutil
import warnings
import zipfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.config import ConfigError
from orchestrator.engine import run_plan
from orchestrator.ssp import export_ssp, import_ssp, write_config
from orchestrator.plan import make_plan
from orchestrator.system import ConfigWarning, load_system
from orchestrator.paths import CONFIGS_DIR

ROOT = Path(__file__).resolve().parent.parent
SECTION5 = CONFIGS_DIR / "section5.toml"
# the eye loop on one rate (the idealised device): SSP 1.0 cannot say the shipped eye's
# [simulation.substeps] and export-ssp refuses it (tests/test_multirate.py)
EYE = ROOT / "tests" / "data" / "eye_single_rate.toml"


def system(path, *overrides):
    return load_system(path, overrides)


def summary(sys_):
    """What makes two systems equivalent: FMUs, values, wiring, timing, recording, outputs."""
    return {
        "components": {n: (c.builtin or Path(c.path).read_bytes(), c.values)
                       for n, c in sys_.components.items()},
        "connections": [(c.source, c.target) for c in sys_.connections],
        "timing": (sys_.start, sys_.stop, sys_.step, sys_.n_steps, sys_.method,
                   sys_.loop_tolerance, sys_.loop_max_iterations),
        "record": sys_.record,
        "output": sys_.output_dir,
        "other": {k: v for k, v in sys_.doc.data.items()
                  if k not in ("components", "connections", "simulation")},
    }


def run(sys_):
    plan = make_plan(sys_)
    plan.instantiate()
    try:
        return run_plan(plan, progress=False)
    finally:
        plan.free()


@pytest.fixture
def roundtrip(fmus, tmp_path):
    def make(config, *overrides, inline=False):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConfigWarning)
            package = export_ssp(config, tmp_path / "system.ssp", overrides, inline=inline)
        target = tmp_path / "imported.toml"
        write_config(import_ssp(package, config_path=target), target)
        return package, target

    return make


@pytest.mark.parametrize("inline", [False, True], ids=["ssv-files", "inline"])
def test_exported_package_imports_back_to_an_equivalent_config(roundtrip, inline):
    package, imported = roundtrip(EYE, inline=inline)
    assert summary(system(imported)) == summary(system(EYE))


def test_imported_config_runs_to_the_same_results(roundtrip):
    overrides = ("simulation.stop=0.5",)
    package, imported = roundtrip(SECTION5, *overrides)
    original, again = run(system(SECTION5, *overrides)), run(system(imported))
    assert original.error is None and again.error is None
    assert again.data.tobytes() == original.data.tobytes()


def test_package_follows_the_schema_and_fmpy_reads_it(roundtrip):
    from fmpy.ssp.ssd import read_ssd

    package, _ = roundtrip(SECTION5)
    ssd = read_ssd(str(package), validate=True)  # validates the SSD and every .ssv
    components = {c.name: c for c in ssd.system.elements}
    expected = system(SECTION5)
    assert set(components) == set(expected.components)
    assert components["environment"].source == "resources/SpringDamper.fmu"
    with zipfile.ZipFile(package) as archive:
        assert "resources/SpringDamper.fmu" in archive.namelist()
    values = {p.name: p.value for b in components["environment"].parameterBindings
              for s in b.parameterValues for p in s.parameters}
    assert {k: float(v) for k, v in values.items()} == expected.components["environment"].values
    wired = [(c.startElement, c.startConnector, c.endElement, c.endConnector)
             for c in ssd.system.connections]
    assert wired == [(*c.source, *c.target) for c in expected.connections]


SCHEMAS = ROOT / "tests" / "data" / "ssp"  # SSP 1.0's XSDs (modelica/ssp-standard v1.0.1, BSD-2)


def _schema(name):
    from lxml import etree

    return etree.XMLSchema(etree.parse(str(SCHEMAS / name)))


@pytest.mark.parametrize("inline", [False, True], ids=["ssv-files", "inline"])
def test_the_ssd_and_ssv_files_validate_against_the_ssp_1_0_schemas(roundtrip, inline):
    from lxml import etree

    package, _ = roundtrip(EYE, inline=inline)
    ssd, ssv = _schema("SystemStructureDescription.xsd"), _schema("SystemStructureParameterValues.xsd")
    with zipfile.ZipFile(package) as archive:
        names = archive.namelist()
        tree = etree.fromstring(archive.read("SystemStructure.ssd"))
        ssd.assertValid(tree)
        for name in (n for n in names if n.endswith(".ssv")):
            ssv.assertValid(etree.fromstring(archive.read(name)))
    assert any(n.endswith(".ssv") for n in names) != inline


def test_the_system_says_what_omsimulator_reads_and_warns_about_its_loop(fmus, tmp_path):
    """OMSimulator takes the system's type and step from its own annotation, the first
    ssc:Annotation of the system, matching element names with their prefixes (pugixml):
    ssd:, ssc:, oms:. Bindings say their type; no String connector is written unless set."""
    from lxml import etree

    with pytest.warns(ConfigWarning, match="master must solve them at every communication step"):
        package = export_ssp(EYE, tmp_path / "eye.ssp")
    with zipfile.ZipFile(package) as archive:
        text = archive.read("SystemStructure.ssd").decode()
    root = etree.fromstring(text.encode())
    (sys_,) = [e for e in root if e.tag.endswith("}System")]
    assert "algebraic loop" in sys_.get("description") and "export-fmu" in sys_.get("description")
    first = sys_.find("ssd:Annotations", NS_TEST)[0]
    assert first.tag == "{%s}Annotation" % NS_TEST["ssc"] and first.get("type") == "org.openmodelica"
    assert "<ssc:Annotation " in text and "<oms:Annotations" in text and "<oms:FixedStepMaster" in text
    master = first.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS_TEST)
    assert master.get("description") == "oms-ma" and float(master.get("stepSize")) == 0.001
    bindings = root.findall(".//ssd:ParameterBinding", NS_TEST)
    assert bindings and all(b.get("type") == "application/x-ssp-parameter-set" for b in bindings)
    assert root.findall(".//ssd:Connector/ssc:String", NS_TEST) == []  # (csv_file is not set)
    # a choice is an Integer connector (libcosim refuses Enumeration ones), its items listed
    assert root.findall(".//ssd:Component[@name='scattering_l']/ssd:Connectors/"
                        "ssd:Connector[@name='mode']/ssc:Integer", NS_TEST)
    (items,) = root.findall("ssd:Enumerations/ssc:Enumeration[@name='ScatteringLeft.mode']", NS_TEST)
    assert [(i.get("name"), i.get("value")) for i in items] == [("generalized", "1"), ("wave", "2")]


NS_TEST = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
           "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
           "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"}


def _edited_fmu(source, target, edit):
    """A copy of an FMU with its modelDescription.xml edited."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            dst.writestr(item, edit(data) if item.filename == "modelDescription.xml" else data)


@pytest.mark.filterwarnings("ignore::orchestrator.system.ConfigWarning")
def test_an_fmu_that_is_not_a_component_is_extracted_beside_the_config(fmus, tmp_path):
    foreign = tmp_path / "src" / "Foreign.fmu"
    foreign.parent.mkdir()
    _edited_fmu(fmus["SpringDamper"], foreign,  # another model: a different GUID
                lambda xml: re.sub(rb'guid="[^"]+"', b'guid="{00000000-0000-0000-0000-000000000001}"', xml))
    config = tmp_path / "src" / "one.toml"
    config.write_text('[simulation]\nstop = 0.01\nstep = 0.001\n\n'
                      '[components.env]\nfmu = "Foreign.fmu"\nk = 7.0\n')
    package = export_ssp(config, tmp_path / "one.ssp")
    target = tmp_path / "out" / "one.toml"
    target.parent.mkdir()
    data = import_ssp(package, config_path=target)
    assert data["components"]["env"] == {"fmu": "one_fmus/Foreign.fmu", "k": 7.0}
    assert (target.parent / "one_fmus" / "Foreign.fmu").read_bytes() == foreign.read_bytes()
    write_config(data, target)
    assert system(target).components["env"].values == {"k": 7.0}


def test_an_unpacked_ssd_file_imports_with_its_fmus_in_place(roundtrip, tmp_path):
    package, _ = roundtrip(SECTION5)
    folder = tmp_path / "unpacked"
    with zipfile.ZipFile(package) as archive:
        archive.extractall(folder)
    data = import_ssp(folder / "SystemStructure.ssd", config_path=tmp_path / "x.toml")
    assert data["components"]["environment"]["fmu"] == "SpringDamper"
    assert data["simulation"]["step"] == system(SECTION5).step


def _rewrite_ssd(package, edit):
    with zipfile.ZipFile(package) as archive:
        items = {name: archive.read(name) for name in archive.namelist()}
    items["SystemStructure.ssd"] = edit(items["SystemStructure.ssd"].decode()).encode()
    with zipfile.ZipFile(package, "w") as archive:
        for name, data in items.items():
            archive.writestr(name, data)


def test_without_the_annotation_the_step_comes_from_the_option_or_the_fmus(roundtrip, tmp_path):
    package, _ = roundtrip(SECTION5)
    _rewrite_ssd(package, lambda t: re.sub(r"<ssd:DefaultExperiment.*</ssd:DefaultExperiment>",
                                           '<ssd:DefaultExperiment startTime="0.0" stopTime="1.0"/>',
                                           t, flags=re.S))
    assert import_ssp(package, step=0.002)["simulation"]["step"] == 0.002
    # OMSimulator's annotation of the system has it too
    assert import_ssp(package)["simulation"]["step"] == system(SECTION5).step
    _rewrite_ssd(package, lambda t: re.sub(r"<ssd:Annotations>.*?</ssd:Annotations>\s*</ssd:System>",
                                           "</ssd:System>", t, flags=re.S))
    # every telecosim FMU declares DefaultExperiment stepSize = 0.001
    assert import_ssp(package)["simulation"] == {"start": 0.0, "stop": 1.0, "step": 0.001}


def test_element_names_become_instance_names(roundtrip):
    package, _ = roundtrip(SECTION5)
    _rewrite_ssd(package, lambda t: t.replace('"environment"', '"the eye"'))
    data = import_ssp(package)
    assert data["components"]["the_eye"]["fmu"] == "SpringDamper"
    assert "teleoperator.xdot_s -> the_eye.xdot_s" in data["connections"]


def test_what_a_flat_config_cannot_express_is_a_clear_error(roundtrip):
    package, _ = roundtrip(SECTION5)
    _rewrite_ssd(package, lambda t: t.replace(
        'endElement="hsi" endConnector="f_h"/>',
        'endElement="hsi" endConnector="f_h"><ssc:LinearTransformation factor="2.0"/></ssd:Connection>'))
    with pytest.raises(ConfigError, match="transformations are not supported") as info:
        import_ssp(package)
    assert "SystemStructure.ssd" in str(info.value) and info.value.line


def test_a_model_exchange_fmu_is_a_clear_error(roundtrip, tmp_path):
    package, _ = roundtrip(SECTION5)
    member = "resources/SpringDamper.fmu"
    with zipfile.ZipFile(package) as archive:
        items = {name: archive.read(name) for name in archive.namelist()}
    (tmp_path / "cs.fmu").write_bytes(items[member])
    _edited_fmu(tmp_path / "cs.fmu", tmp_path / "me.fmu", lambda xml: re.sub(
        rb"<CoSimulation [^>]*?(/>|>.*?</CoSimulation>)", b'<ModelExchange modelIdentifier="SpringDamper"/>',
        xml, flags=re.S))
    items[member] = (tmp_path / "me.fmu").read_bytes()
    with zipfile.ZipFile(package, "w") as archive:
        for name, data in items.items():
            archive.writestr(name, data)
    with pytest.raises(ConfigError, match="not an FMI 2.0 co-simulation FMU") as info:
        import_ssp(package)
    assert "environment" in str(info.value) or "SpringDamper.fmu" in str(info.value)


def test_a_file_that_is_not_a_package_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.ssp"
    bad.write_text("not a zip")
    with pytest.raises(ConfigError, match="not an SSP package"):
        import_ssp(bad)


def test_cli_round_trip_and_errors(fmus, tmp_path):
    runner = CliRunner()
    package, config = tmp_path / "s5.ssp", tmp_path / "s5.toml"
    result = runner.invoke(main, ["export-ssp", str(SECTION5), "-o", str(package),
                                  "--set", "simulation.stop=0.5"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(main, ["import-ssp", str(package), "-o", str(config)])
    assert result.exit_code == 0, result.output
    assert "7 components" in result.output
    assert system(config).stop == 0.5
    result = runner.invoke(main, ["import-ssp", str(tmp_path / "missing.ssp")])
    assert result.exit_code == 2 and "file not found" in result.output
    assert "Traceback" not in result.output
    before = config.read_text()
    result = runner.invoke(main, ["import-ssp", str(package), "-o", str(config), "--step", "-0.001"])
    assert result.exit_code == 2 and "--step" in result.output
    assert config.read_text() == before          # the good config is not replaced by a bad one
    shutil.rmtree(tmp_path / "s5_fmus", ignore_errors=True)


def _annotated(text):
    """An edit of the SSD that puts ``text`` first in telecosim's annotation (CDATA)."""
    return lambda t: t.replace("<![CDATA[", f"<![CDATA[{text}\n", 1)


def _output_dir(path):
    """An edit of the SSD that sets the annotation's ``[output] dir`` (section5 has one)."""
    return lambda t: re.sub(r'\[output\]\s*dir = "[^"]*"', f'[output]\ndir = "{path}"', t)


@pytest.mark.parametrize("edit, key", [
    (_output_dir("/tmp/anywhere"), "output.dir"),
    (_output_dir("../../elsewhere"), "output.dir"),
    (_annotated('[checks.g]\nkind = "golden"\nfile = "/etc/telecosim-golden.csv"'), "checks.g.file"),
    (_annotated('[checks.g]\nkind = "golden"\nfile = "../../golden.csv"'), "checks.g.file"),
    (_annotated('[components.human]\nfmu = "/elsewhere/Human.fmu"'), "components"),
])
def test_an_annotation_cannot_point_outside_the_import(roundtrip, tmp_path, edit, key):
    """telecosim's SSP annotation restores config keys SSP cannot express: it set [output] dir
    or a golden reference anywhere (which `run` and `check --update-golden` then wrote), and its
    [components] replaced the SSD's. Now such paths must stay in the config's folder."""
    package, _ = roundtrip(SECTION5)
    _rewrite_ssd(package, edit)
    with pytest.raises(ConfigError, match=re.escape(key)) as info:
        import_ssp(package, config_path=tmp_path / "new" / "x.toml")
    assert "telecosim annotation" in str(info.value) and info.value.fix


@pytest.mark.parametrize("edit, words", [
    (_annotated("this is = = not TOML"), "not TOML"),
    (lambda t: re.sub(r'(<telecosim:Config[^>]*) step="[^"]*"', r"\1", t), "no step"),
    (lambda t: re.sub(r'(<telecosim:Config[^>]*) step="[^"]*"', r'\1 step="fast"', t), "'fast'"),
    (lambda t: re.sub(r'(<telecosim:Config[^>]*) step="[^"]*"', r'\1 step="-1"', t), "'-1'"),
])
def test_a_bad_annotation_is_a_clear_error(roundtrip, edit, words):
    """An annotation that is not TOML, or a step that is missing or not a number, ended in a
    traceback (TOMLDecodeError, TypeError, ValueError)."""
    package, _ = roundtrip(SECTION5)
    _rewrite_ssd(package, edit)
    with pytest.raises(ConfigError, match=re.escape(words)) as info:
        import_ssp(package)
    assert "SystemStructure.ssd" in str(info.value) and info.value.fix


@pytest.mark.filterwarnings("ignore::orchestrator.system.ConfigWarning")
def test_two_fmus_of_one_name_in_different_folders_do_not_collide(fmus, tmp_path):
    """FMUs were extracted by base name: resources/a/Model.fmu and resources/b/Model.fmu were
    written to the same file, and both components ran the last one. Each keeps its own path."""
    foreign = tmp_path / "src" / "Foreign.fmu"
    foreign.parent.mkdir()
    _edited_fmu(fmus["SpringDamper"], foreign,
                lambda xml: re.sub(rb'guid="[^"]+"', b'guid="{00000000-0000-0000-0000-000000000001}"', xml))
    config = tmp_path / "src" / "one.toml"
    config.write_text('[simulation]\nstop = 0.01\nstep = 0.001\n\n'
                      '[components.env]\nfmu = "Foreign.fmu"\nk = 7.0\n')
    package = export_ssp(config, tmp_path / "one.ssp")
    with zipfile.ZipFile(package) as archive:
        items = {name: archive.read(name) for name in archive.namelist()}
    first = items.pop("resources/Foreign.fmu")
    items["resources/a/Foreign.fmu"], items["resources/b/Foreign.fmu"] = first, first + b"\0"
    ssd = items["SystemStructure.ssd"].decode()
    component = re.search(r"<ssd:Component .*?</ssd:Component>", ssd, flags=re.S).group(0)
    twin = component.replace('name="env"', 'name="env2"').replace("resources/Foreign.fmu",
                                                                   "resources/b/Foreign.fmu")
    ssd = ssd.replace(component, component.replace("resources/Foreign.fmu", "resources/a/Foreign.fmu")
                      + twin)
    items["SystemStructure.ssd"] = ssd.encode()
    with zipfile.ZipFile(package, "w") as archive:
        for name, data in items.items():
            archive.writestr(name, data)
    target = tmp_path / "out" / "one.toml"
    data = import_ssp(package, config_path=target)
    paths = [target.parent / data["components"][name]["fmu"] for name in ("env", "env2")]
    assert paths[0] != paths[1]
    assert paths[0].read_bytes() == first and paths[1].read_bytes() == first + b"\0"


def test_import_ssp_replaces_no_config_it_did_not_write(fmus, tmp_path, monkeypatch):
    """`import-ssp FILE.ssp` without -o wrote FILE.toml here, replacing a config of that name
    (comments and all). A config telecosim did not write is replaced only with --force; one it
    imported before (its first line says so) is replaced again."""
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    assert runner.invoke(main, ["export-ssp", str(SECTION5), "-o", "s5.ssp"]).exit_code == 0
    mine = "# my own notes\n[simulation]\nstop = 1.0\n"
    Path("s5.toml").write_text(mine)
    result = runner.invoke(main, ["import-ssp", "s5.ssp"])
    assert result.exit_code == 2 and "--force" in result.output and "Traceback" not in result.output
    assert Path("s5.toml").read_text() == mine
    assert runner.invoke(main, ["import-ssp", "s5.ssp", "--force"]).exit_code == 0
    assert Path("s5.toml").read_text() != mine
    result = runner.invoke(main, ["import-ssp", "s5.ssp"])   # its own import: replaced
    assert result.exit_code == 0, result.output
