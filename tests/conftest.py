"""Shared fixtures: FMUs are built on demand, once per test session (incrementally), and
opened through the package's one FMU driver (:mod:`orchestrator.fmu`)."""

import subprocess
import sys

import pytest

from orchestrator.build import build_all, build_component
from orchestrator.fmu import Fmu


@pytest.fixture(scope="session")
def fmu():
    """Return a function ``fmu(name) -> path`` that builds one component when needed."""
    built = {}

    def get(name):
        if name not in built:
            built[name] = str(build_component(name).fmu)
        return built[name]

    return get


@pytest.fixture(scope="session")
def fmus():
    """Build every component; return {name: path of its FMU}."""
    return {result.name: str(result.fmu) for result in build_all()}


@pytest.fixture
def slave(fmu):
    """Return ``slave(name, instance=...) ->`` an instantiated, not yet initialised
    :class:`orchestrator.fmu.Instance`; all are freed after the test."""
    archives, instances = {}, []

    def make(name, instance="instance"):
        if name not in archives:
            archives[name] = Fmu(fmu(name))
        instances.append(archives[name].instance(instance, initialize=False))
        return instances[-1]

    yield make
    for instance in instances:
        instance.free()
    for archive in archives.values():
        archive.close()


@pytest.fixture(scope="session")
def faulty(tmp_path_factory):
    """The test-only FMU ``tests/fmus/Faulty`` (a damper ``f = b v`` that fails on request),
    built once per session with the project's build machinery; returns the .fmu path."""
    from pathlib import Path

    from orchestrator.build import build_fmu

    folder = Path(__file__).parent / "fmus" / "Faulty"
    target = tmp_path_factory.mktemp("faulty") / "Faulty.fmu"
    return build_fmu(folder, target, runtime=False).fmu


# Property-based tests (tests/test_fuzz.py): derandomised, no example database, so that CI
# runs the same examples every time ("ci"); HYPOTHESIS_PROFILE=explore draws new ones.
from hypothesis import settings as _settings  # noqa: E402

_settings.register_profile("ci", derandomize=True, database=None, deadline=None,
                           print_blob=True)
_settings.register_profile("explore", derandomize=False, deadline=None)
_settings.load_profile(__import__("os").environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def device_sim(fmu):
    """Start ``telecosim device-sim --port 0`` (a free port); return its port. Stopped (by its
    pid) after the test."""
    fmu("HSI")
    process = subprocess.Popen([sys.executable, "-m", "orchestrator", "device-sim", "--port", "0"],
                               stderr=subprocess.PIPE, text=True)
    line = process.stderr.readline()  # the readiness line
    assert "listening on" in line, line + process.stderr.read()
    yield int(line.split("listening on ")[1].split()[0].rsplit(":", 1)[1])
    process.terminate()
    process.communicate(timeout=30)
