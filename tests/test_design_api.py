"""The Python API of `telecosim analyze`/`optimize` (orchestrator.design) and the settings
records that replaced long parameter lists (study.execute.Execution)."""

import json
import tomllib

import numpy as np
import pytest

from orchestrator.design import FamilyDesign, Options, analyze, optimize
from orchestrator.paths import CONFIGS_DIR
from orchestrator.study import cluster
from orchestrator.study.execute import Execution

SECTION5 = CONFIGS_DIR / "section5.toml"


def test_optimize_returns_the_wave_optimum_it_writes_and_applies(tmp_path):
    """Wave variables are M = R(45 deg) diag(sqrt b, 1/sqrt b) (docs/conventions.md, M = R(theta) B);
    the record, the JSON file and the applied config carry the same b, and the applied config's
    J (analysed afresh) is the optimum's. Tolerances: 1e-12 for M built from b (rounding of
    sqrt and cos/sin); 1e-9 relative for J recomputed from the applied file (b written to 17
    digits, the same grid)."""
    problem, found = optimize(SECTION5, out=tmp_path, options=Options(cls="wave", apply=True))
    assert isinstance(found, FamilyDesign) and found.label == "wave"
    b = found.best.b
    c = s = np.sqrt(0.5)
    expected = np.array([[c, s], [-s, c]]) @ np.diag([np.sqrt(b), 1 / np.sqrt(b)])
    assert np.allclose(found.best.M, expected, rtol=0, atol=1e-12)
    written = json.loads(found.path.read_text())
    assert written["J"] == pytest.approx(found.best.J, rel=1e-12)
    applied = tomllib.loads(found.applied.read_text())["components"]
    for block in ("scattering_l", "scattering_r"):
        assert applied[block]["mode"] == "wave"
        assert applied[block]["b"] == pytest.approx(b, rel=1e-12)
    again = analyze(found.applied, out=tmp_path / "again")
    assert again.result["J"] == pytest.approx(found.best.J, rel=1e-9)
    assert problem.settings["class"] == "wave"


def test_execution_options_win_over_the_study_table_then_the_defaults():
    """A run_study option beats [execution], which beats the local defaults (one worker per core,
    one thread each, automatic batches)."""
    table = {"workers": 2, "threads_per_worker": 4, "batch_size": 7}
    merged = Execution(workers=3).merged(table)
    assert (merged.workers, merged.threads_per_worker, merged.batch_size) == (3, 4, 7)
    default = Execution().merged({})
    assert (default.workers, default.threads_per_worker, default.batch_size) == (cluster.cores(), 1, None)
    assert default.scheduler is None and default.processes
