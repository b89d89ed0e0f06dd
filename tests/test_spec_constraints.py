"""The values a component accepts, declared once in its spec.toml (``min``, ``max``,
``min_exclusive``; an Enumeration's ``items``), checked by the config validation for every
command, and in agreement with the FMU's own checks (``model_setup``; ``fmi2SetInteger`` for an
Enumeration)."""

from pathlib import Path

import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.config import ConfigError
from orchestrator.fmu import Fmu
from orchestrator.spec import component_names, load_spec
from orchestrator.system import load_system

BASE = Path(__file__).parent / "data" / "loop.toml"

DECLARED = [(name, v) for name in component_names() for v in load_spec(name).variables
            if v.items or v.min is not None or v.max is not None]


# set before the parameter under test: a NetworkLink whose peer_port names no peer waits its
# connect_timeout (10 s) for one; 0.2 s is enough to see that its parameters are accepted
QUICK = {"NetworkLink": {"connect_timeout": 0.2}}


def _rejected(path, name, value, component=None):
    """Whether the FMU itself refuses ``name = value`` (its error names the parameter)."""
    from fmpy.fmi1 import FMICallException

    with Fmu(path) as archive:
        inst = archive.instance("x", initialize=False)
        try:
            inst.slave.setupExperiment(startTime=0.0)
            inst.slave.enterInitializationMode()
            try:  # an Enumeration's fmi2SetInteger refuses a non-item at once
                inst.set(**{**QUICK.get(component, {}), name: value})
                inst.slave.exitInitializationMode()
            except FMICallException:
                pass
            return any(f"parameter {name} " in m or f"parameter {name}=" in m
                       for m in inst.errors())
        finally:
            inst.free()


def _bad_values(v):
    if v.items:  # the values next to the items' 1 .. n
        return [0, len(v.items) + 1]
    bad = []
    if v.min is not None:
        bad.append(v.min if v.min_exclusive else v.min - max(1.0, abs(v.min)))
    if v.max is not None:
        bad.append(v.max + max(1.0, abs(v.max)))
    return bad


def _good_values(v):
    if v.items:
        return list(range(1, len(v.items) + 1))
    good = []
    if v.min is not None:
        good.append(v.min + 1e-3 * max(1.0, abs(v.min)) if v.min_exclusive else v.min)
    if v.max is not None:
        good.append(v.max)
    return good


#: Declared items a component takes by reference ([model] parameters_of) and refuses itself,
#: by value: the DevicePort's scheme trapezoid (an idealised device whose outputs depend on the
#: forces of the same point; no device behind a port answers that way: docs/components.md).
REFUSED_ITEMS = {("DevicePort", "scheme"): {1}}


@pytest.mark.parametrize("component, variable", DECLARED,
                         ids=[f"{c}.{v.name}" for c, v in DECLARED])
def test_the_declaration_agrees_with_the_fmu(fmu, component, variable):
    """Every value the spec refuses, the FMU refuses too (naming the parameter), and the values
    at the declared bounds and every declared choice are not refused for that parameter (the
    FMU may still refuse them for another one, e.g. profile = "csv" without a file)."""
    path = fmu(component)
    for value in _bad_values(variable):
        assert _rejected(path, variable.name, value, component), (component, variable.name, value)
    refused = REFUSED_ITEMS.get((component, variable.name), set())
    for value in _good_values(variable):
        assert _rejected(path, variable.name, value, component) == (value in refused), \
            (component, variable.name, value)


@pytest.mark.parametrize("override, words", [
    ('components.teleoperator.mode="foo"', "mode of Teleoperator must be one of ideal, pd"),
    ("components.human.K_h=-1000", "K_h of Human must be >= 0"),
    ("components.human.K_h=-1e308", "K_h of Human must be >= 0"),
    ("components.hsi.m_d=0.0", "m_d of HSI must be > 0"),
    ("components.channel.loss1=1.5", "loss1 of DelayChannel must be <= 1"),
    ("components.channel.T1=-0.01", "T1 of DelayChannel must be >= 0"),
    ("components.channel.seed=4294967296", "does not fit an FMI Integer"),
    ("components.channel.seed=-2147483649", "does not fit an FMI Integer"),
])
def test_the_system_refuses_what_the_fmu_would(override, words):
    with pytest.raises(ConfigError) as info:
        load_system(BASE, [override])
    assert words in info.value.message and info.value.fix
    assert info.value.key == override.split("=")[0]


@pytest.mark.parametrize("command", ["run", "analyze", "optimize"])
@pytest.mark.parametrize("override", ['components.teleoperator.mode="foo"',
                                      "components.teleoperator.mode=[\"pd\"]",
                                      "components.human.K_h=-1000"])
def test_every_command_refuses_a_bad_parameter_value(tmp_path, command, override):
    """analyze and optimize used to accept these (a bad mode was taken as ideal)."""
    result = CliRunner().invoke(main, [command, str(BASE), "--out", str(tmp_path / "out"),
                                       "--set", override])
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and "Fix:" in result.output
    assert f"[{override.split('=')[0]}]" in result.output and str(BASE) in result.output
    assert not (tmp_path / "out").exists()


def test_the_bounds_reach_the_model_description_and_bind_a_user_fmu(fmu, tmp_path):
    """min/max are written into modelDescription.xml, so a config naming the .fmu file (read
    as any FMI 2.0 FMU) is checked the same way."""
    with Fmu(fmu("HSI")) as archive:
        assert archive.variables["b_d"].min == "0.0"
    text = BASE.read_text().replace('fmu = "HSI"', f'fmu = "{fmu("HSI")}"')
    config = tmp_path / "user.toml"
    config.write_text(text)
    load_system(config)
    with pytest.raises(ConfigError, match="b_d of HSI must be >= 0"):
        load_system(config, ["components.hsi.b_d=-1.0"])
