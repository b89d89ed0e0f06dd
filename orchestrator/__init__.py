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
   ``Z_h``, IF-OFP indices, cost ``J``), :mod:`.optimize` (the search for ``B``),
   :mod:`.identify` (impedances from recorded signals).
3. **co-simulation**: :mod:`.system` (a validated config), :mod:`.checks_section` (its
   ``[checks]``, read with it), :mod:`.export_section` (its ``[export]``, the system FMU's
   interface, read with it), :mod:`.plan` (what the masters
   execute), :mod:`.master` and :mod:`.engine` (Python and compiled masters),
   :mod:`.master_choice` (which of the two runs, by ``--engine``), :mod:`.results`,
   :mod:`.simulate` (the API), :mod:`.transparency`.
4. **applications**: :mod:`.case` (a config as an analysis case), :mod:`.validate`,
   :mod:`.ssp`, :mod:`.system_fmu` (a system as one FMU), :mod:`.study`, :mod:`.checks` (a
   config's ``[checks]``, ``telecosim check``), :mod:`.experiment` (the Section 6 experiment),
   :mod:`.compare` (designs and baselines side by side, ``telecosim compare``), :mod:`.design`
   (a config's design of ``M`` analysed and optimised, ``telecosim analyze``/``optimize``), :mod:`.showcase`
   (the demo's designs with their certificates and stability), :mod:`.verdict` (what the hand
   feels against the environment, for any config: ``telecosim demo [CONFIG]``), :mod:`.stability_map` (each
   design's spectral radius over delay, rate and device mass, ``telecosim stability``),
   :mod:`.deploy` (a loop split over a network: ``telecosim split``, ``telecosim split-run``),
   :mod:`.device_sim` (the HSI model behind the device port, ``telecosim device-sim``).
5. **commands**: :mod:`.cli` (``telecosim``).
"""

__version__ = "0.1.0"

#: The layers of the docstring, top (imported by everything) to bottom.
LAYERS = (
    ("paths", "config", "outputs", "spec", "fmu", "graph", "timing", "packet"),
    ("build", "analysis", "optimize", "identify"),
    ("system", "checks_section", "export_section", "plan", "master", "engine", "master_choice",
     "results", "simulate", "transparency"),
    ("case", "validate", "ssp", "system_fmu", "study", "checks", "experiment", "compare", "design",
     "showcase", "verdict", "stability_map", "deploy",
     "device_sim"),
    ("cli", "__main__"),
)
