"""``telecosim analyze`` and ``telecosim optimize``: the frequency-domain design of ``M``."""

from __future__ import annotations

import json
import os
from pathlib import Path

import click
import numpy as np

from ..config import ConfigError, apply_overrides, load_document
from ..optimize.sampled import MARGIN as SAMPLED_MARGIN
from ..system import load_system, show_warnings
from ..optimize.structure import BOUNDS, CLASSES, DESIGNS
from .common import out_option, overrides_option, user_errors


def _indices(case, doc):
    """``(env, left, lmi)`` IF-OFP indices: the sweep (exact to rounding) is used, the KYP LMI
    (cvxpy, accurate to the solver's ~1e-8) cross-checks it."""
    import numpy as np

    from ..analysis.dissipativity import family_indices, ifofp_sweep

    if any(not np.any(num) for num, _ in case.env.polys):
        raise doc.error("the environment's impedance is zero (free space): it has no finite "
                        "output-feedback index to design M for.", "components.environment",
                        "give the environment a stiffness or damping > 0.")
    try:
        env = family_indices(case.env.polys, "sweep")
        lmi = family_indices(case.env.polys, "lmi")
    except ValueError as exc:  # e.g. Z_e = 0 (k = b = 0): no finite output-feedback index
        raise doc.error(f"the environment's impedance has no finite IF-OFP indices ({exc}).",
                        "components.environment", "check the environment parameters (a zero "
                        "impedance, e.g. k = b = 0, cannot be analysed).") from None
    for name in ("delta", "eps"):
        a, b = getattr(env, name), getattr(lmi, name)
        if abs(a - b) > 1e-5 * max(1.0, abs(a)):
            click.echo(f"warning: {name}_e: sweep {a:.8g} and LMI {b:.8g} disagree", err=True)
    if env.delta * env.eps >= 0.25:
        raise doc.error("the environment's supply matrix is not indefinite.", "components.environment",
                        "check the environment parameters.")
    try:
        left = ifofp_sweep(*case.left)
    except ValueError as exc:  # e.g. K_h = 1e308: Y_m's coefficients overflow
        raise doc.error(f"the operator side (human and HSI) has no IF-OFP indices ({exc}).",
                        "components.human", "use arm and device parameters of a physical size "
                        "(K_h, B_h, m_h of the human, m_d, b_d of the HSI).") from None
    return env, left, lmi


def _prepared(case, doc):
    from ..analysis.cost import GridError, prepare

    try:
        return prepare(case.env, case.grid, case.T)
    except GridError as exc:
        raise doc.error(f"{exc}.", "grid.n", "use an even n on a symmetric linear grid (so w = 0 is not a "
                        "grid point) or kind = \"log\".") from None


def _refined(M, case):
    """``J`` of ``M`` on the grid with twice the points, and a warning when it moved by > 1 %."""
    from dataclasses import replace

    from ..analysis.cost import cost_from, prepare

    fine = replace(case.grid, n=2 * case.grid.n)
    J = float(cost_from(M, prepare(case.env, case.grid, case.T)))
    J2 = float(cost_from(M, prepare(case.env, fine, case.T)))
    change = J2 / J - 1.0 if J > 0 else 0.0
    if abs(change) > 0.01:
        click.echo(f"warning: J changes by {change:+.1%} on a grid of {fine.n} points: the grid does not "
                   "resolve the integrand (poles near the axis, or w = 0); refine [grid] or narrow the band.", err=True)
    return {"J_2n": J2, "change": change}


def _warn_poles(poles):
    if poles:
        click.echo(f"warning: Z_h or Z_e has poles on the imaginary axis in the band at w = {[float(p) for p in poles]} rad/s; "
                   "the grid value of J is an artefact of the grid there (docs/analysis.md).", err=True)


def _write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")


@click.command()
@click.argument("config", type=click.Path())
@out_option()
@overrides_option()
@user_errors
def analyze(config, out, overrides):
    """Evaluate the config's own B: IF-OFP indices, theta (eq. 4), M, J, poles, stability, Bode plot."""
    import numpy as np

    from ..analysis.cost import cost_from, poles_in_band
    from ..analysis.dissipativity import stability_test
    from ..analysis.disturbance import disturbance_peak
    from ..case import load_case
    from ..analysis.plot import bode
    from ..analysis.scattering import ScatteringError, scattering_matrix, supply_matrix, transformed_supply

    doc = load_document(config, overrides)
    system = load_system(doc)
    show_warnings(system.warnings)
    case = load_case(system)
    env_idx, left_idx, lmi = _indices(case, doc)
    Pe = supply_matrix(env_idx.delta, env_idx.eps)
    try:
        s = scattering_matrix(case.B, Pe, theta=case.theta)
    except ScatteringError as exc:
        raise doc.error(f"{exc}.", "components.scattering_l", "use an invertible, well-conditioned B.") from None
    W = s.W
    eq4 = bool(abs(W[0, 1]) <= 1e-9 * np.max(np.abs(W)) and W[0, 0] > 0 > W[1, 1])
    # a member of the certified family (eq. 4 for P(c), 0 <= c <= delta_e; wave variables: passivity)
    from ..analysis.dissipativity import Indices
    from ..optimize.family import certifying_supply

    design = (env_idx.delta, env_idx.eps) if eq4 else certifying_supply(s.M, env_idx.delta, env_idx.eps)
    if design is not None and not eq4:
        click.echo(f"note: theta = {s.theta_deg:.4f} deg solves eq. (4) for the supply (delta', eps') = "
                   f"({design[0]:.6g}, {design[1]:.6g}) of the certified family, not for (delta_e, eps_e) = "
                   f"({env_idx.delta:.6g}, {env_idx.eps:.6g}): certified with that supply "
                   f"(docs/analysis.md section 8).", err=True)
    if design is None:
        passive = scattering_matrix(case.B, Pe)
        click.echo(f"warning: theta = {s.theta_deg:.4f} deg of the config is not the channel-passive root "
                   f"of eq. (4) for this system's supply (delta_e, eps_e) = ({env_idx.delta:.6g}, "
                   f"{env_idx.eps:.6g}), which is {passive.theta_deg:.4f} deg: the delay-independent "
                   f"stability argument does not hold for this design (delete theta from the config to "
                   f"have it computed).", err=True)
    prep = _prepared(case, doc)
    J = float(cost_from(s.M, prep))
    poles = poles_in_band(s.M, case.env, case.grid, case.T)
    _warn_poles(poles)
    test = stability_test(Indices(*design) if design else env_idx, left_idx)
    lo, hi = case.grid.band()
    dist = (disturbance_peak(s.M, design, case.env, case.left, case.T1, case.T2, (lo, hi))[0]
            if design else None)
    out_dir = doc.output_dir(out)
    result = {"config": str(config), "delta_e": env_idx.delta, "eps_e": env_idx.eps,
              "delta_e_lmi": lmi.delta, "eps_e_lmi": lmi.eps,
              "delta_l": left_idx.delta, "eps_l": left_idx.eps, "B": s.B.tolist(),
              "P_B": transformed_supply(s.B, Pe).tolist(), "theta_deg": s.theta_deg,
              "theta_source": "config" if case.theta is not None else "eq4", "theta_satisfies_eq4": eq4,
              "certified_supply": list(design) if design else None,
              "M": s.M.tolist(), "W": W.tolist(), "J": J, "T": case.T, "grid": case.grid.to_dict(),
              "poles_in_band": poles, "grid_check": _refined(s.M, case), "stable": bool(design and test.stable),
              "stability": {"margins": list(test.margins), "verdict": test.verdict if design else "not certified",
                            "test": "eps_l + delta' > 0 and eps' + delta_l > 0 (Section 2.1) with (delta', eps') "
                                    "the certified supply: (delta_e, eps_e) for eq. (4)"},
              "disturbance_peak": dist}
    result["sampled"] = _sampled_analysis(system, s.M)
    _write_json(out_dir / "analysis.json", result)
    bode(out_dir / "analysis_bode.png", s.M, case.env, case.T, lo, hi, title=f"{Path(config).name}: config B")
    verdict = result["stability"]["verdict"]
    click.echo(f"J = {J:.6g}, theta = {s.theta_deg:.4f} deg -> {out_dir / 'analysis.json'}")
    _echo_family(case)
    margins = ", ".join(f"{m:.4g}" for m in test.margins)
    click.echo(f"  continuous certificate (IF-OFP, Section 2.1; analysis.json `stable` = {result['stable']}): "
               + {"certified": f"certified, margins ({margins}) > 0: stable for any constant delay",
                  "marginal": f"marginal, margins ({margins}) >= 0 but not both > 0: it proves no "
                              "stability either way (the loop's own is the next line)",
                  "not certified": f"not certified (margins {margins}): it proves nothing"}[verdict])
    sampled = result["sampled"]
    rho = sampled.get("spectral_radius")
    click.echo("  the loop itself, as sampled (this delay): " + (
        f"not analysed ({sampled['loop_reason']})" if rho is None else
        f"spectral radius {rho:.6g} {'< 1: stable' if rho < 1 else '>= 1: not stable'}"))
    if "reason" in sampled and "certificate" not in sampled:
        click.echo(f"  sampled loop: not analysed ({sampled['reason']})")
    else:
        cert, ind = sampled["certificate"], sampled["indices"]
        click.echo(f"  sampled loop at {sampled['rate']:g} Hz: IF-OFP indices operator side (delta_l, eps_l) = "
                   f"({ind['operator']['delta']:.6g}, {ind['operator']['eps']:.6g}), remote side (delta_r, eps_r) = "
                   f"({ind['remote']['delta']:.6g}, {ind['remote']['eps']:.6g}) (continuous: delta_l = "
                   f"{left_idx.delta:.6g}, eps_l = {left_idx.eps:.6g}, delta_e = {env_idx.delta:.6g}, eps_e = "
                   f"{env_idx.eps:.6g})")
        click.echo("  sampled certificate (every whole-step delay): " + (
            f"certified, margin {cert['margin']:.4g} (tightest at {cert['frequency_hz']:.4g} Hz, |L| = {cert['gain']:.6f})"
            if cert["certified"] else f"NOT certified: {cert['reason']}"))


@click.command()
@click.argument("config", type=click.Path())
@click.option("--class", "cls", type=click.Choice(CLASSES + DESIGNS + ("free",)), default=None,
              help="Class of B, or family (eq. 4 with delta' = c in [0, delta_e]) or wave (standard wave "
                   "variables, optimal b), or free (--certify sampled only: both rows of M free); default: [optimize] class.")
@click.option("--certify", type=click.Choice(("sampled", "continuous")), default=None,
              help="The certificate designs must pass: sampled (the loop at its rate, for every whole-step "
                   "delay: docs/analysis.md section 9; the default when the HSI is the physical device, "
                   "scheme = \"zoh\") or continuous (the paper's IF-OFP argument, eq. 4).")
@click.option("--margin", type=click.FloatRange(min=0.0), default=None,
              help="--certify sampled: the smallest certificate margin accepted (default 0.01).")
@click.option("--bounds", type=click.Choice(BOUNDS), default=None, help="Bounds of B (default: [optimize] bounds).")
@click.option("--seed", type=click.IntRange(min=0), default=None, help="Swarm seed (default: [optimize] seed).")
@out_option()
@overrides_option()
@click.option("--apply", "apply_", is_flag=True, help="Also write a copy of the config with the optimised B and theta "
              "(wave variables, --class wave or the family at c = 0: mode = \"wave\" and b; the keys the "
              "mode ignores removed).")
@user_errors
def optimize(config, cls, certify, margin, bounds, seed, out, overrides, apply_):
    """Minimise J over B (certified 1-D search + the paper's particle swarm); write
    optimum_<class>.json (optimum_<class>_sampled.json under --certify sampled; optimum.json: a copy
    of the latest) and a Bode plot.

    --class family: over the certified family (eq. 4 with delta' = c, 0 <= c <= delta_e), with the
    curve J*(c) (optimum_family.png); --class wave: the wave impedance b. Neither runs the swarm.
    """
    from ..analysis.cost import poles_in_band
    from ..analysis.dissipativity import stability_test
    from ..case import load_case
    from ..analysis.plot import bode
    from ..optimize import certified_optimum, swarm_optimum

    doc = load_document(config, overrides)
    system = load_system(doc)
    show_warnings(system.warnings)
    case = load_case(system)
    settings = dict(case.optimize)
    settings.update({k: v for k, v in (("class", cls), ("bounds", bounds), ("seed", seed)) if v is not None})
    env_idx, left_idx, lmi = _indices(case, doc)
    prepared = _prepared(case, doc)
    if (certify or default_certificate(system)) == "sampled":
        _optimize_sampled(config, doc, system, settings, env_idx, prepared, doc.output_dir(out),
                          overrides, apply_, SAMPLED_MARGIN if margin is None else margin)
        return _echo_family(case)
    if settings["class"] == "free":
        raise doc.error("--class free is a design set of the sampled certificate only.", "optimize.class",
                        "add --certify sampled, or choose an eq. (4) class, family or wave.")
    if settings["class"] in DESIGNS:  # the certified family / wave variables: no swarm
        _optimize_design(config, doc, case, settings, (env_idx, left_idx, lmi), doc.output_dir(out),
                         overrides, apply_)
        return _echo_family(case)
    supply = (env_idx.delta, env_idx.eps)
    common = dict(env=case.env, T=case.T, cls=settings["class"], bounds=settings["bounds"],
                  b_max=settings["b_max"], grid=case.grid, supply=supply)
    best = certified_optimum(**common)
    found = swarm_optimum(**common, seed=settings["seed"], swarm=settings["swarm"],
                          iterations=settings["iterations"], restarts=settings["restarts"])
    gap = found.J / best.J - 1.0 if best.J > 0 else found.J
    if gap > 1e-3:
        click.echo(f"warning: the swarm's J is {gap:.3%} above the certified optimum", err=True)
    poles = poles_in_band(best.M, case.env, case.grid, case.T)
    _warn_poles(poles)
    test = stability_test(env_idx, left_idx)
    out_dir = doc.output_dir(out)
    result = {"config": str(config), **best.to_dict(), "poles_in_band": poles,
              "grid_check": _refined(best.M, case), "stable": bool(test.stable),
              "stability": {"margins": list(test.margins), "verdict": test.verdict,
                            "delta_e_lmi": lmi.delta, "eps_e_lmi": lmi.eps, "delta_l": left_idx.delta, "eps_l": left_idx.eps},
              "swarm": {**found.to_dict(), "seed": settings["seed"], "swarm": settings["swarm"],
                        "iterations": settings["iterations"], "restarts": settings["restarts"],
                        "gap": gap, "certified": bool(gap <= 1e-3)}}
    written = _write_optimum(out_dir, best.cls, result)
    lo, hi = case.grid.band()
    bode(out_dir / "optimum_bode.png", best.M, case.env, case.T, lo, hi,
         title=f"{Path(config).name}: optimal {best.cls}/{best.bounds} B, J = {best.J:.4g}")
    message = (f"{best.cls}/{best.bounds}: J = {best.J:.6g} (swarm {found.J:.6g}), theta = {best.theta_deg:.4f} deg"
               f" -> {written}")
    if apply_:
        target = out_dir / f"{Path(config).stem}_optimized.toml"
        apply_design(Path(config), overrides, best.B, best.theta, target)
        message += f"; config with the optimum: {target}"
    click.echo(message)
    _echo_family(case)


def _echo_family(case) -> None:
    """Say that the printed ``J`` sums over the environment family (eq. 14), when there is one."""
    env = case.env
    if env.size > 1:
        click.echo(f"  J sums over the {env.size} environments of [environment_family] ({env.family} = "
                   f"{min(env.values):.6g} .. {max(env.values):.6g}, eq. 14): one of them alone gives "
                   f"about J / {env.size}")


def _write_optimum(out_dir: Path, name: str, result: dict) -> Path:
    """``optimum_<name>.json`` (one per class and certificate, so that optimisations into one
    folder keep each other's) and ``optimum.json``, a copy of the latest; returns the first."""
    path = out_dir / f"optimum_{name}.json"
    _write_json(path, result)
    _write_json(out_dir / "optimum.json", result)
    return path


def apply_design(config: Path, overrides, B, theta: float, target: Path, values: dict | None = None) -> Path:
    """Copy ``config`` (with its ``--set`` overrides) to ``target`` with ``B`` and ``theta`` (rad) in both
    scattering blocks (``mode = "generalized"``), keeping the file's comments and layout; ``.fmu``
    paths relative to ``config`` are rewritten relative to ``target``'s folder. ``values``, when
    given, are the block parameters to set instead (e.g. ``{"mode": "wave", "b": b}``). The
    parameters the written mode ignores (``MODE_PARAMETERS``: ``b`` in generalized mode,
    ``b11`` .. ``theta`` in wave mode) are removed from both blocks."""
    import tomlkit

    doc = tomlkit.parse(config.read_text(encoding="utf-8"))
    apply_overrides(doc, overrides)
    for table in doc.get("components", {}).values():  # .fmu paths relative to the config:
        fmu = table.get("fmu")                         # relative to the copy now
        if isinstance(fmu, str) and fmu.endswith(".fmu") and not Path(fmu).is_absolute() \
                and (config.parent / fmu).is_file():
            table["fmu"] = os.path.relpath((config.parent / fmu).resolve(), target.parent.resolve())
    from ..optimize import MODE_PARAMETERS, design_values

    values = design_values(B, theta) if values is None else values
    ignored = [key for mode, keys in MODE_PARAMETERS.items() if mode != values["mode"] for key in keys]
    for name in ("scattering_l", "scattering_r"):
        table = doc.get("components", {}).get(name)
        if table is None:
            raise ConfigError(f"has no [components.{name}] to apply the optimum to.", config,
                              f"components.{name}", None, f"add a [components.{name}] table.")
        for key in ignored:
            if key in table:
                del table[key]
        for key, value in values.items():
            item = tomlkit.item(value)
            item.comment("set by telecosim optimize --apply")
            table[key] = item
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(tomlkit.dumps(doc), encoding="utf-8")
    return target


def _optimize_design(config, doc, case, settings, indices, out_dir: Path, overrides, apply_: bool) -> None:
    """``--class family | wave``: optimise the certified family or the wave impedance, write
    ``optimum.json``, the Bode plot (the family also ``optimum_family.png``, ``J*(c)``) and with
    ``apply_`` a runnable copy of the config; print a summary."""
    from ..analysis.cost import poles_in_band
    from ..analysis.dissipativity import Indices, stability_test
    from ..analysis.plot import bode, plot_family_curve
    from ..optimize.family import family_curve, family_optimum, wave_optimum

    env_idx, left_idx, lmi = indices
    supply = (env_idx.delta, env_idx.eps)
    name = Path(config).name
    if settings["class"] == "family":
        try:
            best = family_optimum(case.env, case.T, settings["bounds"], settings["b_max"], case.grid, supply)
        except ValueError as exc:
            raise doc.error(f"{exc}.", "components.environment",
                            "the certified family needs delta_e >= 0; use --class wave or an eq. (4) class "
                            "(diagonal, symmetric, full).") from None
        design_supply, certified = best.design_supply, True
        label = f"family/{best.bounds}"
    else:
        best = wave_optimum(case.env, case.T, case.grid, supply)
        design_supply, certified = (0.0, 0.0), best.certified
        label = "wave"
        if not certified:
            click.echo(f"warning: delta_e = {env_idx.delta:.6g} < 0: the environment is not passive, so wave "
                       "variables are not certified for any delay.", err=True)
    test = stability_test(Indices(*design_supply), left_idx)
    poles = poles_in_band(best.M, case.env, case.grid, case.T)
    _warn_poles(poles)
    result = {"config": str(config), **best.to_dict(), "poles_in_band": poles,
              "grid_check": _refined(best.M, case), "stable": bool(certified and test.stable),
              "stability": {"margins": list(test.margins), "verdict": test.verdict if certified else "not certified",
                            "design_supply": list(design_supply),
                            "test": "eps_l + delta' > 0 and eps' + delta_l > 0 (Section 2.1, the design's supply)",
                            "delta_e_lmi": lmi.delta, "eps_e_lmi": lmi.eps, "delta_l": left_idx.delta,
                            "eps_l": left_idx.eps},
              "swarm": None}
    written = _write_optimum(out_dir, settings["class"], result)
    lo, hi = case.grid.band()
    bode(out_dir / "optimum_bode.png", best.M, case.env, case.T, lo, hi,
         title=f"{name}: optimal {label}, J = {best.J:.4g}")
    if settings["class"] == "family":
        import numpy as np

        dense = family_curve(case.env, case.T, np.linspace(0.0, env_idx.delta, 41), best.bounds, case.grid,
                             supply) if env_idx.delta > 0 else None
        plot_family_curve(out_dir / "optimum_family.png", best.curve, env_idx.delta, best, dense=dense,
                   title=f"{name}: certified family ({best.bounds} B), J*(c), T = {case.T * 1e3:g} ms")
        where = {"delta_e": "c = delta_e: the paper's eq. (4) design",
                 "zero": "c = 0" + (": standard wave variables" if env_idx.eps == 0 else ""),
                 "interior": (f"interior, c / delta_e = {best.c / env_idx.delta:.4g}" if env_idx.delta > 0
                              else "interior")}
        message = (f"{label}: J = {best.J:.6g} at c = {best.c:.6g} ({where[best.location]}), "
                   f"theta = {best.theta_deg:.4f} deg; J at c = delta_e {best.curve[-1].J:.6g}, "
                   f"at c = 0 {best.curve[0].J:.6g} -> {written}")
        click.echo(message)
        if best.c == 0 and best.beta:
            click.echo(f"  at c = 0 the family's member is standard wave variables, b = {best.beta:.6g} N s/m")
        click.echo(f"  B = {np.round(best.B, 6).tolist()}, M = {np.round(best.M, 6).tolist()}")
        for p in best.curve:
            click.echo(f"  c = {p.c:<12.6g} J*(c) = {p.J:.8g}")
    else:
        click.echo(f"{label}: J = {best.J:.6g}, b = {best.b:.6g} N s/m (theta = 45 deg, B = diag(sqrt b, 1/sqrt b))"
                   f" -> {written}")
    if apply_:
        target = out_dir / f"{Path(config).stem}_optimized.toml"
        b = best.b if settings["class"] == "wave" else (best.beta if best.c == 0 else None)
        values = {"mode": "wave", "b": float(b)} if b else None  # the natural form of wave variables
        apply_design(Path(config), overrides, best.B, best.theta, target, values=values)
        click.echo(f"config with the optimum: {target}")


def default_certificate(system) -> str:
    """``"sampled"`` when the system's HSI is the physical device (``scheme = "zoh"``: the force
    held by the DAC), else ``"continuous"``."""
    devices = [c for c in system.components.values() if c.builtin == "HSI"]
    return "sampled" if devices and all(c.choice("scheme") == "zoh" for c in devices) else "continuous"


def _what_would_pass(config, overrides, cls: str, settings, supply, prepared, margin: float) -> list:
    """Changes of the loop under which the design set has a sampled-certified member: a faster
    rate, a more damped or heavier device, a filtered velocity estimate (each alone)."""
    from ..analysis.certificate import sides
    from ..optimize.sampled import NoSampledDesign, sampled_optimum

    base = load_system(config, overrides)
    hsi = next(c for c in base.components.values() if c.builtin == "HSI")
    trials = [(f"simulation.step = {base.step / f:g} ({f:g}x the rate)", [f"simulation.step={base.step / f!r}"])
              for f in (2, 4, 10)]
    trials += [(f"{hsi.key}.b_d = {float(hsi.value('b_d')) * f:g} N s/m (device damping x{f:g})",
                [f"{hsi.key}.b_d={float(hsi.value('b_d')) * f!r}"]) for f in (2, 5, 10, 50)]
    trials += [(f"{hsi.key}.m_d = {float(hsi.value('m_d')) * f:g} kg (a handle {f:g}x as heavy: the held "
                "force's shortage of passivity shrinks with the mass it drives)",
                [f"{hsi.key}.m_d={float(hsi.value('m_d')) * f!r}"]) for f in (2, 5, 10)]
    trials += [(f"{hsi.key}.velocity = \"filtered\", f_c = {fc:g} Hz (the velocity estimate low-passed)",
                [f'{hsi.key}.velocity="filtered"', f"{hsi.key}.f_c={fc!r}"]) for fc in (50.0, 200.0)]
    found = []
    for text, extra in trials:
        try:
            sampled_optimum(cls, sides(load_system(config, list(overrides) + extra)), prepared, supply,
                            settings["bounds"], settings["b_max"], margin)
        except (NoSampledDesign, ValueError, ConfigError):  # not certified, or a change the loop refuses
            continue
        found.append(text)
    return found


def _optimize_sampled(config, doc, system, settings, env_idx, prepared, out_dir: Path, overrides, apply_: bool,
                      margin: float) -> None:
    """``--certify sampled``: the smallest ``J`` of the design set that the sampled certificate
    accepts (orchestrator.optimize.sampled); ``optimum.json``; with ``apply_`` a runnable copy."""
    from ..analysis.certificate import CertificateError, NotLinear, sides
    from ..optimize.sampled import NoSampledDesign, sampled_optimum

    cls = settings["class"]
    supply = (env_idx.delta, env_idx.eps)
    try:
        cut = sides(system)
    except (CertificateError, NotLinear) as exc:
        raise doc.error(f"the sampled certificate cannot cut this loop at its scattering blocks ({exc}).",
                        "components", "use --certify continuous, or a loop of shipped linear components "
                        "(one ScatteringLeft, a DelayChannel, one ScatteringRight).") from None
    try:
        best = sampled_optimum(cls, cut, prepared, supply, settings["bounds"], settings["b_max"], margin)
    except NoSampledDesign as exc:
        would = _what_would_pass(config, overrides, cls, settings, supply, prepared, margin)
        fix = ("one of these passes: " + "; ".join(would)) if would else (
            "no faster rate (to 10x), device damping (to 50x), heavier handle (to 10x) or velocity "
            "filter alone helps: try --class free or a smaller --margin")
        raise doc.error(f"{exc} (margin >= {margin:g}, {cut.delay_steps} steps round trip at "
                        f"{1 / cut.h:g} Hz).", "optimize.class", fix) from None
    c = best.certificate
    result = {"config": str(config), **best.to_dict(), "margin_required": margin, "h": cut.h,
              "delay_steps": cut.delay_steps, "supply": list(supply)}
    written = _write_optimum(out_dir, f"{cls}_sampled", result)
    extra = f", b = {best.parameters['b']:.6g} N s/m" if cls == "wave" else ""
    click.echo(f"{cls} (sampled certificate): J = {best.J:.6g}{extra}, theta = {np.degrees(best.theta):.4f} deg; "
               f"certified for every whole-step delay at {1 / cut.h:g} Hz, margin {c.margin:.4g} "
               f"(tightest at {c.frequency / (2 * np.pi):.4g} Hz, |L| = {c.gain:.6f}) -> {written}")
    click.echo(f"  M = {np.round(best.M, 6).tolist()}, B = {np.round(best.B, 6).tolist()}")
    if apply_:
        target = out_dir / f"{Path(config).stem}_optimized.toml"
        apply_design(Path(config), overrides, best.B, best.theta, target, values=best.values)
        click.echo(f"config with the optimum: {target}")


def _sampled_analysis(system, M) -> dict:
    """The sampled loop's spectral radius (its own stability at the config's delay,
    docs/analysis.md section 7), its IF-OFP indices (unit circle and discrete KYP LMI) and the
    sampled certificate of ``M`` (section 9), or the reasons it has none."""
    from ..analysis.certificate import (CertificateError, NotLinear, certify, sampled_indices,
                                        sampled_indices_lmi, sides)
    from ..analysis.sampled import sampled_loop

    try:
        loop = {"spectral_radius": sampled_loop(system).spectral_radius()}
    except NotLinear as exc:
        loop = {"spectral_radius": None, "loop_reason": str(exc)}
    try:
        cut = sides(system)
    except (CertificateError, NotLinear) as exc:
        return {**loop, "reason": str(exc)}
    indices = {}
    for name, side, sign in (("operator", cut.operator, -1.0), ("remote", cut.remote, 1.0)):
        exact = sampled_indices(side, sign)
        entry = {"delta": exact.delta, "eps": exact.eps}
        try:
            lmi = sampled_indices_lmi(side, sign)
            entry.update(delta_lmi=lmi.delta, eps_lmi=lmi.eps)
        except (ValueError, ArithmeticError) as exc:  # a solver failure: the exact value stands
            entry["lmi_error"] = str(exc)
        indices[name] = entry
    return {**loop, "rate": 1.0 / cut.h, "delay_steps": cut.delay_steps, "indices": indices,
            "certificate": certify(M, cut).to_dict(),
            "convention": "operator side: -G_l = the admittance f_m -> xdot_m; remote: G_r = f_e / xdot_s; "
                          "supply u y - delta u^2 - eps y^2"}
