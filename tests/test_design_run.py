"""The skeleton of a run of designs (orchestrator.experiment.design_run) and the stopwatch it
times with (orchestrator.timing), against a fake clock and a recording build: what is built,
in which order the work happens, where the seconds go."""

import warnings
from types import SimpleNamespace

import pytest

from orchestrator import simulation as simulate_module
from orchestrator import timing
from orchestrator.config import ConfigError
from orchestrator.experiment.design_run import DesignRun
from orchestrator.paths import CONFIGS_DIR
from orchestrator.system import load_system
from orchestrator.timing import Stopwatch


@pytest.fixture
def clock(monkeypatch):
    """perf_counter as a clock that advances by 1 s per reading: every interval is the count
    of readings in between, known exactly."""
    now = iter(range(1000))
    monkeypatch.setattr(timing, "perf_counter", lambda: float(next(now)))


@pytest.fixture
def built(monkeypatch):
    """build_component recorded instead of run."""
    names = []
    monkeypatch.setattr("orchestrator.build.build_component", names.append)
    return names


def systems(*names):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return [load_system(CONFIGS_DIR / name) for name in names]


def test_a_stage_adds_its_seconds_and_a_lap_counts_from_the_start(clock):
    watch = Stopwatch()                    # reading 0
    with watch("apply"):                   # 1 .. 2
        pass
    with watch("apply"):                   # 3 .. 4: a stage in two parts
        pass
    assert watch.lap("setup") == 5.0       # 5, since 0
    with pytest.raises(RuntimeError), watch("broken"):   # 6, then the block raises
        raise RuntimeError
    assert watch.seconds == {"apply": 2.0, "setup": 5.0}  # a block that raised: not done


def test_the_stopwatch_writes_into_the_dict_it_is_given(clock):
    timings = {"before": 7.0}
    with Stopwatch(timings)("stage"):
        pass
    assert timings == {"before": 7.0, "stage": 1.0}


def test_build_shipped_builds_every_systems_components_and_the_ones_named_once(built):
    section5, eye = systems("section5.toml", "eye_surgery.toml")
    simulate_module.build_shipped(section5, eye, also=("TdpaChannel",))
    expected = {c.builtin for s in (section5, eye) for c in s.components.values() if c.builtin}
    assert built == sorted(expected | {"TdpaChannel"})


def test_a_design_run_checks_the_folder_builds_runs_in_order_and_times_the_outputs(
        tmp_path, clock, built):
    (system,) = systems("section5.toml")
    run = DesignRun(system.doc, tmp_path / "out", [system], 3, progress=False)
    assert (tmp_path / "out").is_dir() and built            # before any design
    order = []
    results = run.each(["a", "b", "c"], lambda d: order.append(d) or d.upper())
    assert results == ["A", "B", "C"] and order == ["a", "b", "c"]

    def write(name):
        def writer(directory, report):
            return [directory / name]
        return writer

    report = SimpleNamespace(files=[])
    run.write(report, [("report", write("r.json")), ("plots", write("p.png"))])
    assert report.files == [tmp_path / "out" / "r.json", tmp_path / "out" / "p.png"]
    # one clock reading at the start, two per output stage, one for the total
    assert run.watch.seconds == {"report": 1.0, "plots": 1.0, "total": 5.0}


def test_a_design_run_into_a_folder_it_cannot_create_builds_nothing(tmp_path, built):
    (system,) = systems("section5.toml")
    (tmp_path / "file").write_text("")
    with pytest.raises(ConfigError, match="cannot create the output directory"):
        DesignRun(system.doc, tmp_path / "file" / "out", [system], 1, progress=False)
    assert built == []
