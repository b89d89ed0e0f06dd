"""The frequency-domain design of a config's ``M`` (``telecosim analyze``, ``telecosim
optimize``): its analysis, its optimum under either certificate, and a copy of the config
with the optimum::

    from orchestrator.design import Options, analyze, optimize

    analysis = analyze("configs/section5.toml")                 # Analysis (analysis.py)
    problem, found = optimize("configs/eye_surgery.toml", options=Options(cls="wave", apply=True))

One module per concern: :mod:`.inputs` (what every design starts from: indices, the prepared
cost, the grid check, the problem), :mod:`.analysis`, :mod:`.optimum` (the continuous
certificate, and the choice of certificate), :mod:`.sampled` (the sampled certificate),
:mod:`.apply` (the config copy), :mod:`.records` (the JSON files).
"""

from .analysis import Analysis, analyze, sampled_analysis
from .apply import apply_design
from .inputs import Options, Problem
from .optimum import ClassDesign, FamilyDesign, default_certificate, optimize
from .sampled import SampledDesign

__all__ = ["Analysis", "ClassDesign", "FamilyDesign", "Options", "Problem", "SampledDesign",
           "analyze", "apply_design", "default_certificate", "optimize", "sampled_analysis"]
