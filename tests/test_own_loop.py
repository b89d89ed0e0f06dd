"""docs/own-loop.md stays true: its lab config (the toml block) and every command of its console
blocks run in a temporary folder, with short stop times (--set simulation.stop) where a command
co-simulates, and exit 0 with the files the page names."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from click.testing import CliRunner

from orchestrator.cli import main

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

PAGE = Path(__file__).resolve().parents[1] / "docs" / "own-loop.md"
#: Commands that take --set, and the stop time they run with here (s).
SHORT = ("simulation.stop=2.0",)
TAKES_SET = {"demo", "run", "optimize", "stability", "export-fmu"}


def test_own_loop_page_runs(fmus, tmp_path, monkeypatch):
    text = PAGE.read_text()
    (tmp_path / "lab.toml").write_text(re.search(r"```toml\n(.*?)```", text, re.S).group(1))
    commands = [line for block in re.findall(r"```console\n(.*?)```", text, re.S)
                for line in block.splitlines() if line.startswith("telecosim ")]
    assert len(commands) >= 6
    monkeypatch.chdir(tmp_path)
    outputs = {}
    for command in commands:
        args = shlex.split(command)[1:]
        if args[0] in TAKES_SET:
            args += [a for s in SHORT for a in ("--set", s)]
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 0, f"{command}: {result.output}"
        outputs[args[0]] = result.output
    for name in ("out/demo_lab/bode.png", "out/lab/optimum_free_sampled.json", "out/lab/lab_optimized.toml",
                 "out/lab/summary.json", "lab.fmu"):
        assert (tmp_path / name).is_file(), name
    assert 'mode = "generalized"' in (tmp_path / "out/lab/lab_optimized.toml").read_text()
    # the figures the page quotes (printed to 0.1 % and 4 digits; the page's text, not recomputed)
    felt = {line[:19].strip(): line.split() for line in outputs["demo"].splitlines() if line.startswith("  ") and "%" in line}
    assert felt["the config's"][3] == "7.4%" and felt["most transparent"][3] == "50.8%"
    assert "rho = 1.0016" in outputs["demo"] and "rho = 0.9920" in outputs["demo"]
