"""Parameter studies on Dask: vary a system config, compute at every point, store, plot.

Public API::

    from orchestrator.study import load_study, run_study, load_results

    study = load_study("configs/studies/fig7_fig8.toml")     # Study (definition.py)
    run = run_study(study, "out/fig7", workers=2)             # StudyRun (execute.py)
    frame = load_results("out/fig7")                          # pandas DataFrame (store.py)

Modules: :mod:`.definition` (study configs, points, digest), :mod:`.tasks` (the per-point task
contract and the batch run on workers), :mod:`.kinds` (built-in tasks: optimize,
evaluate_cost, cosim), :mod:`.execute` (Dask client, batching, progress), :mod:`.store`
(SQLite results store), :mod:`.plots` (heat maps, lines), :mod:`.cli` (``telecosim study``).
See docs/studies.md.
"""

from .definition import Parameter, Study, load_study
from .execute import StudyRun, run_study
from .store import Store, load_results

__all__ = ["Parameter", "Study", "StudyRun", "Store", "load_results", "load_study", "run_study"]
