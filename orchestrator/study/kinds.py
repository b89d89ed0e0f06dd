"""The built-in task kinds of a study (``[task] kind``) and their option checks.

Each kind is a task function ``(config, point, seed, options) -> dict`` (the contract of
:mod:`orchestrator.study.tasks`). They reach the frequency-domain analysis and the
co-simulation only through their public APIs (:func:`orchestrator.case.load_case`,
:func:`orchestrator.optimization.certified_optimum` / :func:`~orchestrator.optimization.swarm_optimum`,
:func:`~orchestrator.optimization.family_optimum` / :func:`~orchestrator.optimization.wave_optimum`,
:func:`orchestrator.analysis.cost.cost`, :func:`orchestrator.simulation.simulate`).

``optimize``
    Options: ``classes`` (default ``["diagonal", "symmetric"]``), ``bounds`` (default
    ``["nonneg", "signed"]``), ``swarm_runs`` (default 0: independent runs of the paper's
    particle swarm per class and bounds, each one restart with its own seed derived from the
    point's seed; swarm size and iterations from the base config's ``[optimize]``),
    ``supply`` (``"sweep"`` default, or ``"lmi"``: how ``(delta_e, eps_e)`` are computed).
    ``classes`` may also hold the designs ``"family"`` (the certified family's optimum,
    :func:`orchestrator.optimization.family_optimum`, per bounds) and ``"wave"`` (standard wave
    variables with the ``J``-optimal ``b``, :func:`orchestrator.optimization.wave_optimum`; bounds
    do not apply); the swarm runs for the classes of ``B`` only.
    Outputs per class ``C`` and bounds ``V``: ``J_C_V`` (certified optimum), ``theta_deg_C_V``,
    ``B_C_V`` (2x2), ``boundary_C_V`` (``family``: also ``c_family_V``; ``wave``: ``J_wave``,
    ``theta_deg_wave``, ``B_wave``, ``boundary_wave`` and ``impedance_wave``, its ``b``); with
    swarm runs also ``Jswarm_best_C_V``, ``Jswarm_worst_C_V``,
    ``Jswarm_spread_C_V = (worst - best) / J_C_V`` and ``Jswarm_gap_C_V = best / J_C_V - 1``.
    Always ``delta_e``, ``eps_e`` and ``round_trip`` (the delay ``T = T1 + T2``, s).
``evaluate_cost``
    Options: ``M`` (2x2, optional; default: the config's own ``B`` with ``theta`` from eq. 4
    unless the config fixes it). Outputs ``J``, ``theta_deg`` (when ``M`` is not given), ``M``,
    ``round_trip``.
``cosim``
    Options: ``force`` (signal, default ``"environment.f_e"``), ``impedance_at`` (rad/s list,
    or ``"multisine"``: the Human's multisine frequencies; the displayed impedance is fitted
    from ``hsi.xdot_m`` and ``scattering_l.f_m`` by
    :func:`orchestrator.transparency.estimate_impedance`), ``t_from`` (start of that fit, s;
    default half the run), ``settling`` (``{signal, band}``: the last time the signal
    is farther than ``band * max |signal - final|`` from its final value), ``design``
    (``{class, bounds}``, defaults from the config's ``[optimize]``: points whose
    ``scattering_l`` is ``mode = "generalized"`` first get the certified optimum of ``B`` and
    ``theta`` for their own config, in both scattering blocks), ``engine`` (co-simulation engine).
    Outputs ``peak_force``, ``channel_energy_final``, ``channel_energy_min``,
    ``channel_energy_max``, ``channel_negative_points`` (points with ``E:channel < 0``),
    ``pc_energy`` (with a TdpaChannel: ``E:pc`` at the end, what its passivity controllers
    removed), ``sim_error`` (None when the run completed), ``sim_time``
    (simulated seconds), optional ``settling_time``, ``Zh_w``, ``Zh_abs``, ``Zh_phase_deg``,
    and ``J_design`` with ``design``.
"""

from __future__ import annotations

import importlib

import numpy as np

from ..config import Document
from .definition import point_seed

OPTIMIZE_OPTIONS = {"classes", "bounds", "swarm_runs", "supply"}
EVALUATE_OPTIONS = {"M"}
COSIM_OPTIONS = {"force", "impedance_at", "t_from", "settling", "design", "engine"}


def _case(config, path=None):
    from ..case import load_case

    text = path.read_text(encoding="utf-8") if path else ""
    # a point's case needs no [checks]: the study validated the base's once when it was read
    data = {key: value for key, value in config.items() if key != "checks"}
    return load_case(Document(data=data, path=path, text=text))


def _supply(case, method):
    from ..analysis.dissipativity import family_indices

    found = family_indices(case.env.polys, method)
    return float(found.delta), float(found.eps)


def optimize(config, point, seed, options):
    """Certified optimum of ``B`` per class and bounds at one point (and the swarm's spread)."""
    from ..analysis.cost import prepare
    from ..optimization import certified_optimum, family_optimum, swarm_optimum, wave_optimum

    case = _case(config)
    settings = case.optimize
    supply = _supply(case, options.get("supply", "sweep"))
    prepared = prepare(case.env, case.grid, case.T)     # once for every class and bounds
    out = {"delta_e": supply[0], "eps_e": supply[1], "round_trip": case.T}
    run, searched = 0, {}

    def store(tag, best):
        out.update({f"J_{tag}": best.J, f"theta_deg_{tag}": best.theta_deg,
                    f"B_{tag}": best.B.tolist(), f"boundary_{tag}": bool(best.boundary)})

    for cls in options.get("classes", ["diagonal", "symmetric"]):
        if cls == "wave":  # standard wave variables: no bounds, no swarm
            best = wave_optimum(case.env, case.T, case.grid, supply)
            store("wave", best)
            out["impedance_wave"] = best.b  # (a column b_wave would be B_wave: SQLite ignores case)
            continue
        for bounds in options.get("bounds", ["nonneg", "signed"]):
            tag = f"{cls}_{bounds}"
            if cls == "family":  # the certified family (no swarm)
                best = family_optimum(case.env, case.T, bounds, settings["b_max"], case.grid, supply)
                store(tag, best)
                out[f"c_{tag}"] = best.c
                continue
            common = dict(env=case.env, T=case.T, cls=cls, bounds=bounds, b_max=settings["b_max"],
                          grid=case.grid, supply=supply, prepared=prepared)
            # the bounds restrict off-diagonal entries only: one search serves diagonal B of both
            key = cls if cls == "diagonal" else (cls, bounds)
            if key not in searched:
                searched[key] = certified_optimum(**common)
            best = searched[key]
            store(tag, best)
            runs = int(options.get("swarm_runs", 0))
            if runs:
                found = []
                for _ in range(runs):
                    found.append(swarm_optimum(**common, seed=point_seed(seed, run),
                                               swarm=settings["swarm"],
                                               iterations=settings["iterations"], restarts=1).J)
                    run += 1
                lo, hi = min(found), max(found)
                out.update({f"Jswarm_best_{tag}": lo, f"Jswarm_worst_{tag}": hi,
                            f"Jswarm_spread_{tag}": (hi - lo) / best.J,
                            f"Jswarm_gap_{tag}": lo / best.J - 1.0})
    return out


def evaluate_cost(config, point, seed, options):
    """``J`` of a given ``M``, or of the config's own ``B`` (theta from eq. 4 unless fixed)."""
    from ..analysis.cost import cost
    from ..analysis.scattering import scattering_matrix, supply_matrix

    case = _case(config)
    out = {"round_trip": case.T}
    if "M" in options:
        M = np.asarray(options["M"], dtype=float)
    else:
        s = scattering_matrix(case.B, supply_matrix(*_supply(case, "sweep")), theta=case.theta)
        M = s.M
        out["theta_deg"] = s.theta_deg
    out.update({"J": float(cost(M, case.env, case.grid, case.T)), "M": M.tolist()})
    return out


def cosim(config, point, seed, options):
    """Co-simulate the point's config and reduce the run to metrics."""
    from ..simulation import simulate
    from ..transparency import estimate_impedance, multisine_frequencies

    out = {}
    design = options.get("design")
    scattering = config.get("components", {}).get("scattering_l", {})
    if design and scattering.get("mode", "generalized") == "generalized":
        config, out["J_design"] = _with_optimum(config, design)
    result = simulate(config, engine=options.get("engine", "auto"), progress=False, build=False,
                      raise_errors=False, warn=False)
    times = result.times
    force = result[options.get("force", "environment.f_e")]
    channel = result.energy.get("E:channel")
    out.update({"sim_error": result.summary["error"],
                "sim_time": float(times[-1] - times[0]) if len(times) else 0.0,
                "peak_force": float(np.max(np.abs(force))) if len(force) else None,
                "force_growth": force_growth(force)})
    if channel is not None and len(channel):
        out.update({"channel_energy_final": float(channel[-1]),
                    "channel_energy_min": float(channel.min()),
                    "channel_energy_max": float(channel.max()),
                    "channel_negative_points": int(np.sum(channel < 0))})
    removed = result.energy.get("E:pc")
    if removed is not None and len(removed):
        out["pc_energy"] = float(removed[-1])
    settling = options.get("settling")
    if settling and len(times):
        out["settling_time"] = settling_time(times, result[settling["signal"]],
                                             settling.get("band", 0.02))
    frequencies = options.get("impedance_at")
    if frequencies and result.error is None:
        if frequencies == "multisine":
            frequencies = multisine_frequencies(result.system.components["human"])
        t_from = options.get("t_from", (times[0] + times[-1]) / 2)
        Z = estimate_impedance(times, result["hsi.xdot_m"], result["scattering_l.f_m"],
                               frequencies, t_from)
        out.update({"Zh_w": [float(w) for w in frequencies], "Zh_abs": np.abs(Z).tolist(),
                    "Zh_phase_deg": np.degrees(np.angle(Z)).tolist()})
    return out


def force_growth(force) -> float | None:
    """Peak ``|force|`` over the last quarter of the record divided by that over the first.

    A bounded (settling or steadily driven) loop gives about 1 or less; a diverging one grows
    without bound (docs/conventions.md, "Discrete time": judge stability by long runs). None for records shorter
    than 8 samples or a first quarter that is identically 0.
    """
    force = np.abs(np.asarray(force, float))
    quarter = len(force) // 4
    if quarter < 2 or not force[:quarter].max() > 0:
        return None
    return float(force[-quarter:].max() / force[:quarter].max())


def settling_time(times, signal, band: float = 0.02) -> float:
    """Time from the start after which ``signal`` stays within ``band`` of its final value.

    The band is relative to the largest deviation from the final value over the record:
    the result is the first sample after the last one with ``|signal - final| > band * max``.
    0 when the signal never leaves the band (e.g. a constant).
    """
    times, signal = np.asarray(times, float), np.asarray(signal, float)
    deviation = np.abs(signal - signal[-1])
    outside = np.nonzero(deviation > band * deviation.max())[0]
    # the last sample has deviation 0, so outside[-1] + 1 is always a sample
    return float(times[outside[-1] + 1] - times[0]) if outside.size else 0.0


def _with_optimum(config, design):
    """A copy of ``config`` with the certified optimum of ``B``, ``theta`` in both blocks."""
    from ..optimization import design_assignments, design_values
    from .definition import apply_point

    best = _case(config).optimum(design.get("class"), design.get("bounds"))
    return apply_point(config, design_assignments(design_values(best.B, best.theta))), best.J


KINDS = {"optimize": optimize, "evaluate_cost": evaluate_cost, "cosim": cosim}


def resolve(task: dict):
    """The task function named by a ``[task]`` table.

    Raises
    ------
    ValueError
        When the kind is unknown or a ``python`` function cannot be imported.
    """
    kind = task.get("kind")
    if kind == "python":
        target = task.get("function", "")
        module_name, _, attribute = str(target).partition(":")
        if not module_name or not attribute:
            raise ValueError(f"python task needs function = 'module:name', got {target!r}")
        function = getattr(importlib.import_module(module_name), attribute, None)
        if not callable(function):
            raise ValueError(f"{target!r} is not a callable")
        return function
    if not isinstance(kind, str) or kind not in KINDS:
        raise ValueError(f"unknown task kind {kind!r}; one of {', '.join(KINDS)} or python")
    return KINDS[kind]


def check(study) -> None:
    """Validate the ``[task]`` table and the base config before any work starts.

    Raises
    ------
    ConfigError
        Naming the study file, line and key of the mistake.
    """
    doc = study.document
    task = study.task
    try:
        resolve(task)
    except (ValueError, ImportError) as exc:
        key = "task.function" if task.get("kind") == "python" else "task.kind"
        raise doc.error(f"{exc}.", key, "see docs/studies.md for the task kinds.") from None
    kind = task["kind"]
    if kind == "python":
        return
    allowed = {"optimize": OPTIMIZE_OPTIONS, "evaluate_cost": EVALUATE_OPTIONS,
               "cosim": COSIM_OPTIONS}[kind]
    unknown = sorted(set(task) - allowed - {"kind"})
    if unknown:
        raise doc.error(f"unknown option(s) {unknown} for kind {kind!r}.", f"task.{unknown[0]}",
                        f"use {', '.join(sorted(allowed))}.")
    if kind == "optimize":
        from ..optimization import BOUNDS, CLASSES, DESIGNS

        for key, names in (("classes", CLASSES + DESIGNS), ("bounds", BOUNDS)):
            given = task.get(key, [])
            if (not isinstance(given, list) or not all(isinstance(g, str) for g in given)
                    or not set(given) <= set(names)):
                raise doc.error(f"must be a list of {', '.join(names)}, got {given!r}.",
                                f"task.{key}", f"write {key} = {list(names)[:2]!r}.")
        runs = task.get("swarm_runs", 0)
        if isinstance(runs, bool) or not isinstance(runs, int) or runs < 0:
            raise doc.error(f"must be a whole number >= 0, got {runs!r}.", "task.swarm_runs",
                            "write swarm_runs = 10 (0: no swarm).")
        from .definition import LIMITS

        doc.within_limit("swarm_runs", LIMITS["swarm_runs"], runs, "task.swarm_runs",
                         "task.swarm_runs", "use fewer swarm runs per point")
        if task.get("supply", "sweep") not in ("sweep", "lmi"):
            raise doc.error(f"must be 'sweep' or 'lmi', got {task['supply']!r}.", "task.supply",
                            'write supply = "sweep".')
    if kind == "evaluate_cost" and "M" in task:
        M = task["M"]
        if not (isinstance(M, list) and len(M) == 2 and all(
                isinstance(row, list) and len(row) == 2 and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
                    for v in row) for row in M)):
            raise doc.error(f"must be a 2x2 matrix of finite numbers, got {M!r}.", "task.M",
                            "write M = [[1.0, 0.0], [0.0, 1.0]].")
    if kind in ("optimize", "evaluate_cost"):
        _case(apply_first_point(study), study.base_path)   # the base must be an analysis case
    if kind == "cosim":
        from ..simulation import build_shipped
        from ..system import load_system

        system = load_system(apply_first_point(study))
        _check_cosim(doc, task, system)
        build_shipped(system)    # once here: workers run with build=False


def _check_cosim(doc, task, system) -> None:
    """The cosim options name signals the run records and valid settings (else every point
    would fail the same way after its co-simulation)."""
    from ..results import energy_signals
    from ..master_choice import ENGINES

    recorded = {".".join(s) for s in system.record + energy_signals(system)}
    settling = task.get("settling", {})
    if not isinstance(settling, dict) or (settling and "signal" not in settling):
        raise doc.error(f"must be a table {{signal, band}}, got {settling!r}.", "task.settling",
                        'write settling = {signal = "environment.f_e", band = 0.02}.')
    for key, signal in (("task.force", task.get("force", "environment.f_e")),
                        ("task.settling", settling.get("signal"))):
        if signal is not None and (not isinstance(signal, str) or signal not in recorded):
            raise doc.error(f"{signal!r} is not a signal the co-simulation records.", key,
                            f"use one of {', '.join(sorted(recorded))} (or add it to the base "
                            "config's [record] signals).")
    if set(settling) - {"signal", "band"}:
        raise doc.error(f"unknown key(s) {sorted(set(settling) - {'signal', 'band'})} in settling.",
                        "task.settling", 'write settling = {signal = "environment.f_e", band = 0.02}.')
    band = settling.get("band", 0.02)
    if isinstance(band, bool) or not isinstance(band, (int, float)) or not 0 < band < 1:
        raise doc.error(f"settling band must be a number in (0, 1), got {band!r}.", "task.settling",
                        "write band = 0.02 (2 % of the largest deviation).")
    t_from = task.get("t_from", 0.0)
    if isinstance(t_from, bool) or not isinstance(t_from, (int, float)) or not np.isfinite(t_from):
        raise doc.error(f"must be a finite number (s), got {t_from!r}.", "task.t_from",
                        "write t_from = 5.0 (or leave it out: half the run).")
    design = task.get("design", {})
    from ..optimization import BOUNDS, CLASSES

    if (not isinstance(design, dict) or set(design) - {"class", "bounds"}
            or design.get("class", CLASSES[0]) not in CLASSES
            or design.get("bounds", BOUNDS[0]) not in BOUNDS):
        raise doc.error(f"must be a table {{class, bounds}} ({', '.join(CLASSES)}; "
                        f"{', '.join(BOUNDS)}), got {design!r}.", "task.design",
                        'write design = {class = "symmetric", bounds = "signed"}.')
    if task.get("engine", "auto") not in ENGINES:
        raise doc.error(f"must be one of {', '.join(ENGINES)}, got {task['engine']!r}.", "task.engine",
                        'write engine = "auto".')
    frequencies = task.get("impedance_at")
    if frequencies is not None and frequencies != "multisine" and not (
            isinstance(frequencies, list) and frequencies
            and all(isinstance(w, (int, float)) and not isinstance(w, bool) and w > 0
                    for w in frequencies)):
        raise doc.error(f"must be \"multisine\" or a list of frequencies > 0 (rad/s), got "
                        f"{frequencies!r}.", "task.impedance_at", 'write impedance_at = "multisine".')


def apply_first_point(study) -> dict:
    """The config of the study's first point (to validate the base config early)."""
    from .definition import apply_point

    return apply_point(study.base, study.overrides(study.points()[0]))
