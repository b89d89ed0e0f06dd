"""Shared fixtures: the FMUs are built once per test session (incrementally)."""

import pytest

from orchestrator.build import build_all


@pytest.fixture(scope="session")
def fmus():
    """Build every component; return {name: path of its FMU}."""
    return {result.name: str(result.fmu) for result in build_all()}
