"""The public API (orchestrator/__init__.py, docs/orchestrator.md "The Python API"): every name
is the object its module defines, the docs list exactly these names, and ``import orchestrator``
imports none of them (the commands start light)."""

import re
import subprocess
import sys
from importlib import import_module
from pathlib import Path

import pytest

import orchestrator


@pytest.mark.parametrize("name", orchestrator.__all__)
def test_each_name_is_its_modules_object(name):
    module = import_module(f"orchestrator.{orchestrator.API[name]}")
    assert getattr(orchestrator, name) is getattr(module, {"read_results": "read"}.get(name, name))


def test_the_docs_table_lists_exactly_the_public_names():
    text = (Path(__file__).resolve().parents[1] / "docs" / "orchestrator.md").read_text()
    section = text.split("### The Python API", 1)[1].split("\n### ", 1)[0]
    table = [line for line in section.splitlines() if line.startswith("| ") and "`" in line]
    listed = {name for line in table for name in re.findall(r"`(\w+)`", line.split("|")[2])}
    assert listed == set(orchestrator.__all__)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        orchestrator.simulat  # noqa: B018


def test_importing_the_package_imports_no_numerics():
    code = "import sys, orchestrator; print(sorted(m for m in ('numpy', 'scipy', 'fmpy') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
