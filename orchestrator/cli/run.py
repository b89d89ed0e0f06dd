"""The ``telecosim run`` and ``telecosim demo`` commands."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import click

from ..paths import CONFIGS_DIR
from .common import engine_option, out_option, overrides_option, user_errors

EYE_CONFIG = CONFIGS_DIR / "eye_surgery.toml"
DEMO_OUT = Path("out") / "demo"


def _report(result, out: Path) -> None:
    s = result.summary
    for warning in s["warnings"]:
        click.echo(f"warning: {warning}", err=True)
    rate = s["steps_per_second"]
    click.echo(f"{s['steps']} steps of {s['step']:g} s ({s['simulated_time_s']:g} s simulated) in "
               f"{s['stepping_time_s']:.3g} s with the {s['engine']} engine"
               + (f": {rate:,.0f} steps/s, {s['real_time_factor']:.3g} x real time" if rate else ""))
    channel = s["energy_J"].get("channel")
    if channel and s["channel_passive"] is not None:
        click.echo(f"channel energy E(T) = {channel['final']:.4g} J, min E(t) = {channel['min']:.4g} J"
                   f" ({'passive' if s['channel_passive'] else 'ACTIVE: E(t) < 0'})")
    click.echo(f"wrote {', '.join(p.name for p in result.files)} to {out}")


def _simulate_and_write(config, overrides, out, engine, plots, force=False):
    from ..config import ConfigError
    from ..simulate import load, simulate
    from ..system import ConfigWarning

    with warnings.catch_warnings():  # the CLI prints them once, in _report
        warnings.simplefilter("ignore", ConfigWarning)
        system = load(config, overrides)
    out = system.doc.output_dir(out)  # before the run, so that a bad --out costs no simulation
    from ..results import unwritable

    problem = unwritable(out)
    if problem:
        raise ConfigError(f"cannot write the results: {problem}.", config, None, None,
                          "remove or rename it, or give another --out directory.")
    from ..outputs import record, refuse_foreign
    from ..results import FILES

    refuse_foreign(out, FILES, force, config)
    with warnings.catch_warnings():  # (plan-time warnings too: they are in the summary)
        warnings.simplefilter("ignore", ConfigWarning)
        result = simulate(system, engine=engine, raise_errors=False)
    interrupted = result.summary["status"] == "interrupted"
    try:
        record(out, result.write(out, plots=plots))
    except KeyboardInterrupt:  # a second Ctrl-C while writing: say what is there, no traceback
        click.echo(f"interrupted while writing the results to {out}", err=True)
        sys.exit(130)
    _report(result, out)
    if result.error is not None:
        what = "the interrupt" if interrupted else "the failure"
        click.echo(f"{'interrupted' if interrupted else 'error'}: {result.summary['error']}", err=True)
        click.echo(f"(the {len(result.times)} rows ({result.summary['steps']} steps) computed before "
                   f"{what} were written; summary.json says why)", err=True)
        sys.exit(130 if interrupted else 1)
    return result


@click.command("run")
@click.argument("config", type=click.Path(dir_okay=False))
@out_option()
@overrides_option()
@engine_option
@click.option("--no-plots", is_flag=True, help="Skip the PNG plots.")
@click.option("--force", is_flag=True,
              help="Replace results files in OUT that telecosim did not write (or that changed since).")
@click.option("--explain", is_flag=True,
              help="Print the plan (instances and their steps, the point's operations, loops, "
                   "fast groups' substeps) and exit without running.")
@user_errors
def run(config, out, overrides, engine, no_plots, force, explain):
    """Co-simulate the system CONFIG; write results.csv, results.parquet, summary.json, plots.

    FMUs whose sources changed are rebuilt first. Files of those names in OUT that telecosim
    did not write are not replaced (without --force).
    """
    if explain:
        from ..plan import explain as explained, make_plan
        from ..simulate import load
        from ..system import ConfigWarning

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConfigWarning)
            system = load(config, overrides)
            click.echo(explained(make_plan(system), system))
        return
    _simulate_and_write(config, overrides, out, engine, not no_plots, force)


@click.command("demo")
@click.option("--out", "-o", type=click.Path(file_okay=False), default=str(DEMO_OUT), show_default=True)
@engine_option
@user_errors
def demo(out, engine):
    """The eye-surgery loop (Section 6: 1 kHz, 10 ms each way): the certified design beside the paper's.

    On the physical device (hsi.scheme = "zoh", the shipped default) "certified" is the sampled
    certificate (docs/analysis.md section 9): the sampled-certified optimum of the config's
    [optimize] class; the paper's eq. (4) optimum is shown with its fate on that device, and the
    most transparent sampled-certified design of any set beside them. On the idealised device
    (trapezoid) it is the certified family's optimum. Prints each design's certificate and the
    sampled loop's spectral radius (decay or growth time); runs the certified design and writes the
    results to OUT; co-simulates the paper's design too, and prints, at the
    human's multisine frequencies, how close each displayed impedance is to the tissue's: Z_h
    estimated from the co-simulation's f_m and xdot_m, and eq. (7); the config's own M (standard
    wave variables, b = 10) from eq. (7); and the cost J of each on [grid].
    """
    import numpy as np

    from ..analysis.cost import cost_from
    from ..analysis.environment import make_environment
    from ..analysis.impedance import displayed_impedance
    from ..showcase import designs
    from ..simulate import load, simulate
    from ..transparency import estimate_impedance, multisine_frequencies, scattering_matrix_of

    found, prepared, base = designs(EYE_CONFIG)
    roles = {d.role: d for d in found}
    run_design = roles.get("certified") or roles.get("best") or roles["paper"]
    paper = roles["paper"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config_M = scattering_matrix_of(load(EYE_CONFIG))
    config_J = float(cost_from(config_M, prepared))
    hsi = next(c for c in base.components.values() if c.builtin == "HSI")
    device = ("the haptic device as built: force held by the DAC over the step (hsi.scheme = \"zoh\")"
              if hsi.choice("scheme") == "zoh" else
              "the idealised device (hsi.scheme = \"trapezoid\", implicit: no device has it)")
    channel = base.components["channel"]
    N = round((channel.value("T1") + channel.value("T2")) / base.step)
    click.echo(f"eye-surgery loop ({1 / base.step:g} Hz, {channel.value('T1') * 1e3:g} ms each way), {device}")
    names = {"certified": "certified:      ", "paper": "the paper's:    ", "best": "most transparent:"}
    for d in found:
        click.echo(f"  {names[d.role]} {d.label}")
    click.echo(f"  config's M:      standard wave variables, b = 10 N s/m, J = {config_J:.6g}")
    click.echo(f"stability on this loop, {N} steps round trip (the sampled loop's spectral radius rho, "
               "drift modes set apart):")
    for d in found:
        click.echo(f"  {names[d.role]} {d.stability_text(base.step)}; {d.certificate_text()}")
    result = _simulate_and_write(EYE_CONFIG, run_design.overrides, out, engine, True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paper_run = simulate(load(EYE_CONFIG, paper.overrides), engine=engine, build=False, progress=False)
    system = result.system
    env = system.components["environment"]
    w = np.array(multisine_frequencies(system.components["human"]))
    s = 1j * w
    Ze = make_environment(env.builtin, env.values).response(s)[0]
    T = system.components["channel"].value("T1") + system.components["channel"].value("T2")
    settle = system.start + 0.5 * (system.stop - system.start)
    columns = []
    for run in (result, paper_run):  # eq. (7) for the M each run applied
        columns.append((estimate_impedance(run.times, run["hsi.xdot_m"], run["scattering_l.f_m"], w, settle),
                        displayed_impedance(scattering_matrix_of(run.system), Ze, s, T)))
    Zh_config = displayed_impedance(config_M, Ze, s, T)
    click.echo(f"displayed impedance Z_h vs the tissue's Z_e (co-simulation: least-squares fit of "
               f"f_m and xdot_m over t >= {settle:g} s; eq. 7: the paper's formula):")
    click.echo(f"                               {run_design.role + ' M':<33}the paper's M (eq. 4)"
               "            config's M")
    click.echo("  w [rad/s]  |Z_e| [N s/m]  |Z_h| cosim  |Z_h| eq.7  rel.err   |Z_h| cosim  |Z_h| eq.7"
               "  rel.err   |Z_h| eq.7  rel.err")
    for k, wk in enumerate(w):
        rel = lambda Z: abs(Z[k] - Ze[k]) / abs(Ze[k])  # noqa: E731
        (c1, m1), (c2, m2) = columns
        click.echo(f"  {wk:9.3g}  {abs(Ze[k]):13.4g}  {abs(c1[k]):11.4g}  {abs(m1[k]):10.4g}  {rel(c1):7.3f}"
                   f"   {abs(c2[k]):11.4g}  {abs(m2[k]):10.4g}  {rel(c2):7.3f}"
                   f"   {abs(Zh_config[k]):10.4g}  {rel(Zh_config):7.3f}")
    click.echo(f"  J on [grid]        {run_design.J:>33.6g}  {paper.J:>33.6g}  {config_J:>19.6g}")
    click.echo(f"  rel.err = |Z_h - Z_e| / |Z_e| (0: perfectly transparent); the {run_design.role} M has "
               f"J {run_design.J / paper.J - 1:+.2%} against the paper's, {run_design.J / config_J - 1:+.2%} against "
               "the config's")
