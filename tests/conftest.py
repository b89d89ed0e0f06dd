"""Shared fixtures: FMUs are built on demand, once per test session (incrementally)."""

import pytest

from orchestrator.build import build_all, build_component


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
