"""telecosim: FMU-based co-simulation and transparency optimisation of time-delayed
bilateral teleoperation with the generalized scattering transformation.

The package is layered; a module imports only from its own layer and the ones above it in
this list (``tests/test_layers.py`` checks it, and that no two modules import each other):

1. **foundation**: :mod:`.paths` (where files live), :mod:`.config` (TOML documents, errors
   that name file, line and key), :mod:`.outputs` (what telecosim wrote, so that it replaces
   nothing else), :mod:`.spec` (component interfaces), :mod:`.fmu` (the one FMU driver),
   :mod:`.graph` (feedthrough graph, algebraic loops), :mod:`.timing` (seconds per stage),
   :mod:`.packet` (the UDP packet of a deployed loop, docs/deploy.md).
2. **models**: :mod:`.build` (C components into FMUs), :mod:`.analysis` (scattering algebra,
   ``Z_h``, IF-OFP indices, cost ``J``), :mod:`.optimization` (the search for ``B``),
   :mod:`.identify` (impedances from recorded signals).
3. **co-simulation**: :mod:`.system` (a validated config), :mod:`.checks_section` (its
   ``[checks]``, read with it), :mod:`.export_section` (its ``[export]``, the system FMU's
   interface, read with it), :mod:`.plan` (what the masters
   execute), :mod:`.master` and :mod:`.engine` (Python and compiled masters),
   :mod:`.master_choice` (which of the two runs, by ``--engine``), :mod:`.results`,
   :mod:`.simulation` (the API), :mod:`.transparency`.
4. **applications**: :mod:`.case` (a config as an analysis case), :mod:`.validate`,
   :mod:`.ssp`, :mod:`.system_fmu` (a system as one FMU), :mod:`.study`, :mod:`.checks` (a
   config's ``[checks]``, ``telecosim check``), :mod:`.experiment` (the Section 6 experiment),
   :mod:`.compare` (designs and baselines side by side, ``telecosim compare``), :mod:`.design`
   (a config's design of ``M`` analysed and optimised, ``telecosim analyze``/``optimize``), :mod:`.showcase`
   (the demo's designs with their certificates and stability), :mod:`.demo` (what the hand
   feels against the environment, for any config: ``telecosim demo [CONFIG]``), :mod:`.stability_map` (each
   design's spectral radius over delay, rate and device mass, ``telecosim stability``),
   :mod:`.deploy` (a loop split over a network: ``telecosim split``, ``telecosim split-run``),
   :mod:`.device_sim` (the HSI model behind the device port, ``telecosim device-sim``).
5. **commands**: :mod:`.cli` (``telecosim``).

The public API is this package's namespace, a flat one as python-control's: ``import
orchestrator as tc`` and then ``tc.simulate(...)``, ``tc.optimize(...)`` (docs/orchestrator.md,
"The Python API", lists it). Each name is imported from its module on first use, so that
``import orchestrator`` (and every ``telecosim`` command) stays light; ``dir(orchestrator)``
and ``orchestrator.__all__`` list them.
"""

__version__ = "0.1.0"

#: The layers of the docstring, top (imported by everything) to bottom.
LAYERS = (
    ("paths", "config", "outputs", "spec", "fmu", "graph", "timing", "packet"),
    ("build", "analysis", "optimization", "identify"),
    ("system", "checks_section", "export_section", "plan", "master", "engine", "master_choice",
     "results", "simulation", "transparency"),
    ("case", "validate", "ssp", "system_fmu", "study", "checks", "experiment", "compare", "design",
     "showcase", "demo", "stability_map", "deploy", "device_sim"),
    ("cli", "__main__"),
)


#: The public API: name -> the module that defines it (imported on first use, PEP 562).
API = {
    # configs
    "load_system": "system", "System": "system", "ConfigError": "config",
    "ConfigWarning": "system",
    # co-simulation
    "simulate": "simulation", "Result": "simulation", "SimulationError": "simulation",
    "read_results": "results", "build_all": "build",
    # design and analysis
    "analyze": "design", "optimize": "design", "Options": "design",
    "certified_optimum": "optimization", "family_optimum": "optimization",
    "wave_optimum": "optimization",
    "sampled_optimum": "optimization.sampled", "scattering_matrix": "analysis",
    "supply_matrix": "analysis", "ifofp_indices": "analysis", "displayed_impedance": "analysis",
    "sampled_loop": "analysis.sampled", "sides": "analysis.certificate",
    "certify": "analysis.certificate", "verdict": "demo",
    # studies, checks, experiments
    "run_study": "study", "load_study": "study", "run_checks": "checks",
    "run_experiment": "experiment", "load_experiment": "experiment",
    "run_comparison": "compare", "load_comparison": "compare",
    # other tools, deployment
    "export_fmu": "system_fmu", "export_ssp": "ssp", "split": "deploy.split",
    "write_halves": "deploy.split", "run_pair": "deploy.pair",
}
#: The attribute of its module each public name is, where the names differ.
_ATTRIBUTE = {"read_results": "read"}
__all__ = sorted(API)


def __getattr__(name: str):
    if name not in API:
        raise AttributeError(f"module 'orchestrator' has no attribute {name!r}")
    from importlib import import_module

    value = getattr(import_module(f".{API[name]}", __name__), _ATTRIBUTE.get(name, name))
    globals()[name] = value  # the next access is a plain attribute
    return value


def __dir__() -> list:
    return sorted(set(globals()) | set(API))
