"""orchestrator.build: what makes a component's FMU out of date."""

import shutil

import pytest

from orchestrator import build


def test_an_fmu_is_rebuilt_when_the_fmi_headers_change(tmp_path, monkeypatch):
    """The FMI headers (from fmpy) are compiled into every FMU: a change of them is a change of
    the FMU's inputs, like one of its sources."""
    before = build.source_hash("SpringDamper")
    headers = tmp_path / "c-code"
    shutil.copytree(build.FMI_HEADERS, headers)
    monkeypatch.setattr(build, "FMI_HEADERS", headers)
    assert build.source_hash("SpringDamper") == before
    (headers / "fmi2TypesPlatform.h").write_text((headers / "fmi2TypesPlatform.h").read_text() + "\n")
    assert build.source_hash("SpringDamper") != before


@pytest.mark.slow
def test_another_tool_rebuilds_the_fmu_from_its_sources(fmu, tmp_path):
    """The FMU lists its C files as <SourceFiles>: fmpy's own builder (CMake) recompiles the
    binary from sources/ alone, and the rebuilt FMU simulates like ours (same code; its
    optimisation flags may differ, so agreement to 1e-12 relative, rounding only)."""
    import zipfile

    import numpy as np

    from fmpy import simulate_fmu

    fmpy_build = pytest.importorskip("fmpy.build")
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed")
    unzipped = tmp_path / "HSI"
    with zipfile.ZipFile(fmu("HSI")) as archive:
        archive.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    fmpy_build.build_platform_binary(unzipped.resolve())
    assert (unzipped / "binaries" / "linux64" / "HSI.so").is_file()
    signals = np.array([(0.0, 1.0), (0.5, -2.0)], dtype=[("time", float), ("f_h", float)])
    runs = [simulate_fmu(str(path), stop_time=0.5, step_size=1e-3, output_interval=1e-3, input=signals,
                         output=["x_m", "xdot_m"])
            for path in (fmu("HSI"), unzipped)]
    assert np.abs(runs[0]["xdot_m"]).max() > 0
    assert np.allclose(runs[1]["xdot_m"], runs[0]["xdot_m"], rtol=1e-12, atol=0)


def _truncate_binary(source, target, fraction=0.5):
    """A copy of the FMU ``source`` whose library is cut to ``fraction`` of its bytes (the zip and
    the build hash intact)."""
    import zipfile

    with zipfile.ZipFile(source) as a, zipfile.ZipFile(target, "w") as b:
        for info in a.infolist():
            data = a.read(info)
            if info.filename.endswith(".so"):
                data = data[:int(len(data) * fraction)]
            b.writestr(info, data)
    return target


ONE_COMPONENT = """
connections = []
[simulation]
stop = 0.01
step = 0.001
[components.environment]
fmu = "{fmu}"
xdot_s = 0.0
"""


@pytest.mark.slow
def test_a_damaged_shipped_fmu_is_refused_and_rebuilt(tmp_path, monkeypatch):
    """A truncated library inside a valid zip whose build hash is intact used to crash the
    process with SIGBUS. Its hash no longer matches the one the build stored: the FMU is out of
    date (run rebuilds it) and loading it unverified-and-damaged is refused with a message."""


    from orchestrator.simulation import SimulationError, simulate

    monkeypatch.setenv("TELECOSIM_FMU_DIR", str(tmp_path / "fmus"))
    built = build.build_component("SpringDamper").fmu
    assert build.is_up_to_date("SpringDamper")
    (tmp_path / "intact.fmu").write_bytes(built.read_bytes())
    _truncate_binary(tmp_path / "intact.fmu", built)
    assert not build.is_up_to_date("SpringDamper")
    config = tmp_path / "one.toml"
    config.write_text(ONE_COMPONENT.format(fmu="SpringDamper"))
    with pytest.raises(SimulationError) as info:
        simulate(config, build=False, engine="python")
    message = str(info.value)
    assert "verifying the FMU's binary failed" in message and "damaged" in message
    assert "telecosim build --force SpringDamper" in message and f"{config}:" in message
    result = simulate(config, engine="python")          # build=True: rebuilt, then it runs
    assert result.error is None and build.is_up_to_date("SpringDamper")


def test_a_truncated_user_library_is_an_error_not_a_crash(fmu, tmp_path):
    """A user's FMU records no hash telecosim trusts, but its library's ELF headers are checked
    against its size before the loader maps it."""


    from orchestrator.simulation import SimulationError, simulate

    broken = _truncate_binary(fmu("SpringDamper"), tmp_path / "Broken.fmu")
    config = tmp_path / "one.toml"
    config.write_text(ONE_COMPONENT.format(fmu=broken))
    with pytest.raises(SimulationError) as info:
        simulate(config, engine="python")
    message = str(info.value)
    assert "checking the FMU's shared library failed" in message and "is truncated" in message
    assert "no usable binary" in message and "Fix: " in message


def test_a_component_folder_outside_components_builds_with_the_same_machinery(faulty):
    """The test-only FMU (tests/fmus/Faulty, its own FMI functions: runtime=False)."""
    import zipfile

    with zipfile.ZipFile(faulty) as archive:
        names = set(archive.namelist())
    assert {"binaries/linux64/Faulty.so", "sources/model.c", "sources/binary.sha256"} <= names
    assert "sources/runtime.c" not in names


def test_an_fmu_is_built_from_the_runtime_and_the_shared_files_it_lists(fmus):
    """sources/, <SourceFiles> and sources/build.sh hold exactly the component's files, the
    runtime and the shared files of its spec's [model] common, nothing else (the shared
    hooks define model_outputs etc.: they must reach only the components that use them)."""
    import re
    import zipfile

    runtime = {"runtime.c", "runtime.h", "runtime_internal.h", "fmu_state.c"}
    generated = {"vr.h", "spec.toml", "build.sh", "build.hash", "binary.sha256",
                 "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"}
    own = {"model.c", "model.h"}
    expected = {"Human": runtime | own,
                "HSI": runtime | own | {"lti_env.c", "lti_env.h", "sampled_device.c", "sampled_device.h"},
                "SpringDamper": runtime | own | {"lti_env.c", "lti_env.h",
                                                 "environment_model.c", "environment_model.h"},
                "ScatteringLeft": runtime | own | {"scattering.c", "scattering.h",
                                                   "scattering_model.c", "scattering_model.h"}}
    for name, files in expected.items():
        with zipfile.ZipFile(fmus[name]) as archive:
            sources = {n.removeprefix("sources/") for n in archive.namelist() if n.startswith("sources/")}
            xml = archive.read("modelDescription.xml").decode()
            script = archive.read("sources/build.sh").decode()
        assert sources == files | generated
        c_files = sorted(f for f in files if f.endswith(".c"))
        assert re.findall(r'<File name="([^"]+)"/>', xml) == c_files
        assert re.search(r"-o \S+\.so (.*) -lm", script).group(1).split() == c_files


def test_a_shared_file_rebuilds_the_fmus_built_from_it_only(monkeypatch):
    """The hash covers the shared files an FMU is built from: a change of lti_env.h changes the
    HSI's, not the Human's (which does not use it); a change of the runtime changes both."""
    from pathlib import Path

    names = ("HSI", "Human")
    before = {name: build.source_hash(name) for name in names}
    read_bytes = Path.read_bytes
    for edited, changed in (("lti_env.h", {"HSI"}), ("fmu_state.c", {"HSI", "Human"})):
        path = build.COMMON_DIR / edited
        monkeypatch.setattr(Path, "read_bytes",
                            lambda self, path=path: read_bytes(self) + (b"\n" if self == path else b""))
        after = {name: build.source_hash(name) for name in names}
        assert {name for name in names if after[name] != before[name]} == changed, edited
        monkeypatch.setattr(Path, "read_bytes", read_bytes)
