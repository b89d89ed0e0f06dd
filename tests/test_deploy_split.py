"""telecosim split: a system config cut at its channel into the operator and the patient half
(orchestrator.deploy.split, docs/deploy.md "Splitting a loop")."""

import tomllib

import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.config import ConfigError
from orchestrator.deploy.split import SIDES, Network, split, write_halves
from orchestrator.paths import CONFIGS_DIR
from orchestrator.system import load_system

EYE = CONFIGS_DIR / "eye_surgery.toml"
TDPA = CONFIGS_DIR / "variants" / "eye_tdpa_wave.toml"


def halves(config=EYE, overrides=(), **options):
    return split(load_system(config, overrides), **options)


def test_the_halves_partition_the_loop_and_keep_every_connection():
    source = tomllib.loads(EYE.read_text())
    h = halves()
    op, pa = h["operator"].data, h["patient"].data
    # every connection of the source is in exactly one half, unchanged
    assert sorted(op["connections"] + pa["connections"]) == sorted(source["connections"])
    assert not set(op["connections"]) & set(pa["connections"])
    assert set(op["components"]) == {"human", "hsi", "scattering_l", "channel"}
    assert set(pa["components"]) == {"channel", "scattering_r", "teleoperator", "environment"}
    for name in ("human", "hsi", "scattering_l"):
        assert op["components"][name] == source["components"][name]
    for name in ("scattering_r", "teleoperator", "environment"):
        assert pa["components"][name] == source["components"][name]
    # the substeps go with their instances (both of the eye loop's are the operator's)
    assert op["simulation"]["substeps"] == source["simulation"]["substeps"]
    assert "substeps" not in pa["simulation"]
    for data in (op, pa):
        assert {k: v for k, v in data["simulation"].items() if k != "substeps"} == \
            {k: v for k, v in source["simulation"].items() if k != "substeps"}
        assert not {"checks", "optimize", "grid", "environment_family", "export"} & set(data)
    # each text is the TOML of its data, with the comments
    for side in SIDES:
        assert tomllib.loads(h[side].text) == h[side].data
        assert "Not in a half: [checks], [optimize], [grid], [environment_family], [export]" in h[side].text


def test_the_link_ends_carry_the_delays_the_ports_and_one_session():
    h = halves(overrides=["components.channel.T1=0.02", "components.channel.T2=0.02"])
    op, pa = (h[side].data["components"]["channel"] for side in SIDES)
    assert op["fmu"] == pa["fmu"] == "NetworkLink"
    assert (op["end"], pa["end"]) == ("left", "right") and op["step"] == pa["step"] == 0.001
    assert (op["delay_steps"], pa["delay_steps"]) == (20, 20)  # N = T / h
    assert (op["peer_delay_steps"], pa["peer_delay_steps"]) == (20, 20)
    assert op["session"] == pa["session"] and len(op["session"]) == 16
    assert (op["local_port"], op["peer_port"], pa["local_port"], pa["peer_port"]) == (5001, 5002, 5002, 5001)
    # the channel's input d is the patient end's; the other end's inputs are set (to 0: the
    # link ignores them), so that no half warns of an unconnected input
    assert pa["d"] == 0.0 and (op["v_r"], op["d"], pa["u_l"]) == (0.0, 0.0, 0.0)
    other = halves(overrides=["components.channel.T1=0.02", "components.channel.T2=0.02",
                              "components.environment.k=1000"])
    assert other["operator"].data["components"]["channel"]["session"] != op["session"]


def test_delays_that_differ_are_each_ends_in_lockstep_and_emulated_per_direction_in_realtime():
    asymmetric = ["components.channel.T1=0.02", "components.channel.T2=0.005"]
    h = halves(overrides=asymmetric)
    op, pa = (h[side].data["components"]["channel"] for side in SIDES)
    # each end waits N = T / h of the direction it receives and knows the other's (the pair is
    # its identity): the operator T2 (5), the patient T1 (20)
    assert (op["delay_steps"], op["peer_delay_steps"]) == (5, 20)
    assert (pa["delay_steps"], pa["peer_delay_steps"]) == (20, 5)
    h = halves(overrides=asymmetric, mode="realtime")
    # each end delays what it receives: the operator the backward path (T2), the patient the
    # forward one (T1)
    assert h["operator"].data["components"]["channel"]["emulate_delay"] == 0.005
    assert h["patient"].data["components"]["channel"]["emulate_delay"] == 0.02


def test_hosts_and_ports_of_two_machines():
    h = halves(network=Network("10.0.0.1", "10.0.0.2", 6000, 6001))
    op, pa = (h[side].data["components"]["channel"] for side in SIDES)
    assert (op["local_port"], op["peer_host"], op["peer_port"]) == (6000, "10.0.0.2", 6001)
    assert (pa["local_port"], pa["peer_host"], pa["peer_port"]) == (6001, "10.0.0.1", 6000)


@pytest.mark.parametrize("T, nearest", [(0.0105, "T1 = 0.01 (N = 10)"), (0.0, "T1 = 0.001 (N = 1)"),
                                        (0.0004, "T1 = 0.001 (N = 1)")])
def test_a_delay_that_is_no_whole_number_of_steps_is_refused_in_lockstep(T, nearest):
    with pytest.raises(ConfigError) as error:
        halves(overrides=[f"components.channel.T1={T}"])
    assert error.value.key == "components.channel.T1" and nearest in error.value.fix
    assert halves(overrides=[f"components.channel.T1={T}"], mode="realtime")  # paced: any delay


def test_jitter_and_loss_are_the_realtime_emulation_and_refused_in_lockstep():
    jittered = ["components.channel.jitter1=0.002", "components.channel.loss2=0.1",
                "components.channel.seed=7"]
    with pytest.raises(ConfigError) as error:
        halves(overrides=jittered)
    # (the operator half comes first: it receives the backward path, loss2)
    assert error.value.key == "components.channel.loss2" and "--mode realtime" in error.value.fix
    h = halves(overrides=jittered, mode="realtime")
    op, pa = (h[side].data["components"]["channel"] for side in SIDES)
    assert (pa["emulate_delay"], pa["emulate_jitter"], pa["emulate_loss"]) == (0.01, 0.002, 0.0)
    assert (op["emulate_delay"], op["emulate_jitter"], op["emulate_loss"]) == (0.01, 0.0, 0.1)
    assert op["seed"] == pa["seed"] == 7 and "delay_steps" not in op
    plain = halves(overrides=jittered, mode="realtime", emulate=False)["patient"].data
    assert not any(k.startswith("emulate") for k in plain["components"]["channel"])


def test_a_tdpa_channel_becomes_links_with_its_observers():
    h = halves(TDPA)
    for side in SIDES:
        link = h[side].data["components"]["channel"]
        assert (link["tdpa"], link["b"]) == ("wave", 1.0)
        assert {"channel.E_in", "channel.E_out", "channel.E_pc"} <= set(h[side].data["record"]["signals"])


@pytest.mark.parametrize("at, words", [("hsi", "'hsi' is an instance of HSI"),
                                       ("nosuch", "there is no instance 'nosuch'")])
def test_only_a_channel_is_cut(at, words):
    with pytest.raises(ConfigError) as error:
        halves(at=at)
    assert words in str(error.value) and "--at channel" in error.value.fix


def test_a_loop_joined_outside_the_channel_is_refused(tmp_path):
    text = EYE.read_text().replace('"scattering_r.xdot_s -> teleoperator.xdot_cmd"',
                                   '"hsi.xdot_m -> teleoperator.xdot_cmd"')
    path = tmp_path / "joined.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as error:
        halves(path)
    assert "joins the operator and the patient side outside channel" in str(error.value)
    assert error.value.key.startswith("connections[")


def test_split_writes_the_halves_and_replaces_only_its_own(tmp_path):
    out = tmp_path / "split"
    runner = CliRunner()
    result = runner.invoke(main, ["split", str(EYE), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert tomllib.loads((out / "operator.toml").read_text())["components"]["channel"]["end"] == "left"
    again = runner.invoke(main, ["split", str(EYE), "--out", str(out), "--mode", "realtime"])
    assert again.exit_code == 0, again.output  # its own files: replaced
    (out / "patient.toml").write_text("# mine\n")
    refused = runner.invoke(main, ["split", str(EYE), "--out", str(out)])
    assert refused.exit_code == 2 and "patient.toml would be replaced" in refused.output
    assert (out / "patient.toml").read_text() == "# mine\n"
    forced = runner.invoke(main, ["split", str(EYE), "--out", str(out), "--force"])
    assert forced.exit_code == 0 and "NetworkLink" in (out / "patient.toml").read_text()


def test_the_shipped_halves_are_what_split_writes(tmp_path):
    """configs/deployed/ is `telecosim split configs/eye_surgery.toml` (lock-step): it cannot
    drift from the source or from split (regenerate: docs/deploy.md)."""
    written = write_halves(halves(), tmp_path)
    for path in written:
        assert (CONFIGS_DIR / "deployed" / path.name).read_text() == path.read_text(), path.name


def test_check_validates_the_halves_and_skips_them(tmp_path):
    from orchestrator.checks.runner import run_checks

    report = run_checks([CONFIGS_DIR / "deployed"], out=tmp_path)
    assert [(c.path.name, c.skipped_kind, c.error) for c in report.configs] == \
        [("operator.toml", "half", None), ("patient.toml", "half", None)]
    broken = tmp_path / "operator.toml"  # a half that does not validate is an error, not a skip
    broken.write_text((CONFIGS_DIR / "deployed" / "operator.toml").read_text()
                      .replace('end = "left"', 'end = "middle"'))
    (config,) = run_checks([broken], out=tmp_path / "out").configs
    assert config.skipped is None and "components.channel.end" in config.error
