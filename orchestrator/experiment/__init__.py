"""The paper's Section 6 experiment, virtual: what the hand feels, identified as Tables 2 and 3.

Public API::

    from orchestrator.experiment import load_experiment, run_experiment

    experiment = load_experiment("configs/eye_experiment.toml", ["experiment.record=10.0"])
    report = run_experiment(experiment, "out/eye_experiment")     # writes the files
    [r.stability.spectral_radius for r in report.results]

Modules, one concern each: :mod:`.definition` (the ``[experiment]`` section, its designs and
the excitation), :mod:`.designs` (a recipe applied to the loop), :mod:`.stability`
(eigenvalues of the sampled loop, long runs), :mod:`.identification` (FRF, LS3, six-parameter
fit, equation error, rendering error of one record), :mod:`.run` (every design, then the
outputs), :mod:`.design_run` (the skeleton of a run of designs, which ``telecosim compare``
shares: the output folder, the FMUs, the progress bar, the outputs, timed), :mod:`.report` (``experiment.json``, Tables 2 and 3), :mod:`.plots` (Bode, traces).
The command is ``telecosim experiment`` (:mod:`orchestrator.cli.experiment`); the experiment
and its results are in docs/reproduction.md ("Section 6: the experiment").
"""

from .definition import Design, Experiment, load_experiment
from .run import DesignResult, Report, run_experiment

__all__ = ["Design", "DesignResult", "Experiment", "Report", "load_experiment", "run_experiment"]
