"""``telecosim analyze`` and ``telecosim optimize``: the frequency-domain design of ``M``
(the work is :mod:`orchestrator.design`'s; this module reads the options and prints)."""

from __future__ import annotations

import click
import numpy as np

from ..optimization.structure import BOUNDS, CLASSES, DESIGNS
from .common import out_option, overrides_option, user_errors


def _echo_disagreements(indices) -> None:
    """Environment indices on which the sweep and the KYP LMI disagree."""
    for name, sweep, lmi in indices.disagreements:
        click.echo(f"warning: {name}_e: sweep {sweep:.8g} and LMI {lmi:.8g} disagree", err=True)


def _echo_cost_warnings(poles, check) -> None:
    """Poles on the imaginary axis in the band; a grid that does not resolve ``J``."""
    if poles:
        click.echo(f"warning: Z_h or Z_e has poles on the imaginary axis in the band at w = {[float(p) for p in poles]} rad/s; "
                   "the grid value of J is an artefact of the grid there (docs/analysis.md).", err=True)
    if not check.resolved:
        click.echo(f"warning: J changes by {check.change:+.1%} on a grid of {check.n} points: the grid does not "
                   "resolve the integrand (poles near the axis, or w = 0); refine [grid] or narrow the band.", err=True)


@click.command()
@click.argument("config", type=click.Path())
@out_option()
@overrides_option()
@user_errors
def analyze(config, out, overrides):
    """Evaluate the config's own B: IF-OFP indices, theta (eq. 4), M, J, poles, stability, Bode plot."""
    from ..design import analyze as analyzed

    a = analyzed(config, overrides, out)
    result, s = a.result, a.scattering
    env_idx, left_idx = a.indices.env, a.indices.left
    _echo_disagreements(a.indices)
    design = result["certified_supply"]
    if design is not None and not result["theta_satisfies_eq4"]:
        click.echo(f"note: theta = {s.theta_deg:.4f} deg solves eq. (4) for the supply (delta', eps') = "
                   f"({design[0]:.6g}, {design[1]:.6g}) of the certified family, not for (delta_e, eps_e) = "
                   f"({env_idx.delta:.6g}, {env_idx.eps:.6g}): certified with that supply "
                   f"(docs/analysis.md section 8).", err=True)
    if design is None:
        click.echo(f"warning: theta = {s.theta_deg:.4f} deg of the config is not the channel-passive root "
                   f"of eq. (4) for this system's supply (delta_e, eps_e) = ({env_idx.delta:.6g}, "
                   f"{env_idx.eps:.6g}), which is {a.passive_theta_deg:.4f} deg: the delay-independent "
                   f"stability argument does not hold for this design (delete theta from the config to "
                   f"have it computed).", err=True)
    _echo_cost_warnings(result["poles_in_band"], a.grid_check)
    verdict = result["stability"]["verdict"]
    click.echo(f"J = {result['J']:.6g}, theta = {s.theta_deg:.4f} deg -> {a.path}")
    _echo_family(a.case)
    margins = ", ".join(f"{m:.4g}" for m in result["stability"]["margins"])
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
    from ..design import ClassDesign, FamilyDesign, Options, optimize as optimized

    problem, found = optimized(config, overrides, out, Options(cls, certify, margin, bounds, seed, apply_))
    _echo_disagreements(problem.indices)
    if isinstance(found, ClassDesign):
        _echo_class(found)
    elif isinstance(found, FamilyDesign):
        _echo_design(problem, found)
    else:
        _echo_sampled(problem, found)
    _echo_family(problem.case)


def _echo_class(found) -> None:
    best = found.best
    if not found.confirmed:
        click.echo(f"warning: the swarm's J is {found.gap:.3%} above the certified optimum", err=True)
    _echo_cost_warnings(found.poles, found.grid_check)
    message = (f"{best.cls}/{best.bounds}: J = {best.J:.6g} (swarm {found.found.J:.6g}), theta = {best.theta_deg:.4f} deg"
               f" -> {found.path}")
    if found.applied is not None:
        message += f"; config with the optimum: {found.applied}"
    click.echo(message)


def _echo_design(problem, found) -> None:
    best, label, env_idx = found.best, found.label, problem.indices.env
    if not found.certified:
        click.echo(f"warning: delta_e = {env_idx.delta:.6g} < 0: the environment is not passive, so wave "
                   "variables are not certified for any delay.", err=True)
    _echo_cost_warnings(found.poles, found.grid_check)
    if label != "wave":
        where = {"delta_e": "c = delta_e: the paper's eq. (4) design",
                 "zero": "c = 0" + (": standard wave variables" if env_idx.eps == 0 else ""),
                 "interior": (f"interior, c / delta_e = {best.c / env_idx.delta:.4g}" if env_idx.delta > 0
                              else "interior")}
        click.echo(f"{label}: J = {best.J:.6g} at c = {best.c:.6g} ({where[best.location]}), "
                   f"theta = {best.theta_deg:.4f} deg; J at c = delta_e {best.curve[-1].J:.6g}, "
                   f"at c = 0 {best.curve[0].J:.6g} -> {found.path}")
        if best.c == 0 and best.beta:
            click.echo(f"  at c = 0 the family's member is standard wave variables, b = {best.beta:.6g} N s/m")
        click.echo(f"  B = {np.round(best.B, 6).tolist()}, M = {np.round(best.M, 6).tolist()}")
        for p in best.curve:
            click.echo(f"  c = {p.c:<12.6g} J*(c) = {p.J:.8g}")
    else:
        click.echo(f"{label}: J = {best.J:.6g}, b = {best.b:.6g} N s/m (theta = 45 deg, B = diag(sqrt b, 1/sqrt b))"
                   f" -> {found.path}")
    if found.applied is not None:
        click.echo(f"config with the optimum: {found.applied}")


def _echo_sampled(problem, found) -> None:
    best, cut, c = found.best, found.cut, found.best.certificate
    cls = problem.settings["class"]
    extra = f", b = {best.parameters['b']:.6g} N s/m" if cls == "wave" else ""
    click.echo(f"{cls} (sampled certificate): J = {best.J:.6g}{extra}, theta = {np.degrees(best.theta):.4f} deg; "
               f"certified for every whole-step delay at {1 / cut.h:g} Hz, margin {c.margin:.4g} "
               f"(tightest at {c.frequency / (2 * np.pi):.4g} Hz, |L| = {c.gain:.6f}) -> {found.path}")
    click.echo(f"  M = {np.round(best.M, 6).tolist()}, B = {np.round(best.B, 6).tolist()}")
    if found.applied is not None:
        click.echo(f"config with the optimum: {found.applied}")


def _echo_family(case) -> None:
    """Say that the printed ``J`` sums over the environment family (eq. 14), when there is one."""
    env = case.env
    if env.size > 1:
        click.echo(f"  J sums over the {env.size} environments of [environment_family] ({env.family} = "
                   f"{min(env.values):.6g} .. {max(env.values):.6g}, eq. 14): one of them alone gives "
                   f"about J / {env.size}")
