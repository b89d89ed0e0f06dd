"""The ``telecosim run`` and ``telecosim demo`` commands."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..paths import CONFIGS_DIR
from .common import engine_option, out_option, overrides_option, user_errors

EYE_CONFIG = CONFIGS_DIR / "eye_surgery.toml"
DEMO_OUT = Path("out") / "demo"


def _report(result, out: Path) -> None:
    s = result.summary
    rate = s["steps_per_second"]
    click.echo(f"{s['steps']} steps of {s['step']:g} s ({s['simulated_time_s']:g} s simulated) in "
               f"{s['stepping_time_s']:.3g} s with the {s['engine']} master"
               + (f": {rate:,.0f} steps/s, {s['real_time_factor']:.3g} x real time" if rate else ""))
    channel = s["energy_J"].get("channel")
    if channel and s["channel_passive"] is not None:
        click.echo(f"channel energy E(T) = {channel['final']:.4g} J, min E(t) = {channel['min']:.4g} J"
                   f" ({'passive' if s['channel_passive'] else 'ACTIVE: E(t) < 0'})")
    paced = s["realtime"]
    if paced:
        def ms(value):
            return "-" if value is None else f"{value * 1e3:.3g} ms"

        bound = "none" if paced["max_lateness"] is None else ms(paced["max_lateness"])
        click.echo(f"real time at speed {paced['speed']:g}: {paced['points']} points, "
                   f"{paced['overruns']} overruns, lateness max {ms(paced['lateness_max'])}, "
                   f"p99 {ms(paced['lateness_p99'])} (bound {bound})")
    removed = s["energy_J"].get("pc")
    if removed and removed["final"] is not None:  # TdpaChannels: E:pc of summary.json
        click.echo(f"passivity controllers removed E_pc(T) = {removed['final']:.4g} J (E_pc_l + E_pc_r "
                   "of the TdpaChannels, E:pc in results and summary.json)")
    click.echo(f"wrote {', '.join(p.name for p in result.files)} to {out}")


def _simulate_and_write(config, overrides, out, engine, plots, force=False, realtime=False):
    from ..config import ConfigError
    from ..simulation import simulate
    from ..system import load_system

    system = load_system(config, overrides)
    out = system.doc.output_dir(out)  # before the run, so that a bad --out costs no simulation
    from ..results import unwritable

    problem = unwritable(out)
    if problem:
        raise ConfigError(f"cannot write the results: {problem}.", config, None, None,
                          "remove or rename it, or give another --out directory.")
    from ..outputs import record, refuse_foreign
    from ..results import FILES

    refuse_foreign(out, FILES, force, config)
    from ..deploy.pair import listening

    if listening(system):  # a half of a split loop: say where it waits for its peer
        click.echo(f"{config}: {listening(system)}", err=True)
    result = simulate(system, engine=engine, raise_errors=False, realtime=realtime)  # (shows the warnings first)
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
@click.option("--realtime", is_flag=True,
              help="Pace each communication point to the wall clock (compiled master; "
                   "[simulation.realtime]); the values are those of an unpaced run.")
@click.option("--speed", type=float, default=None,
              help="With --realtime: simulated seconds per wall-clock second (default 1; "
                   "sets simulation.realtime.speed).")
@click.option("--max-lateness", type=float, default=None,
              help="With --realtime: stop at the first point that starts more than this many "
                   "seconds after its deadline (sets simulation.realtime.max_lateness).")
@user_errors
def run(config, out, overrides, engine, no_plots, force, explain, realtime, speed, max_lateness):
    """Co-simulate the system CONFIG; write results.csv, results.parquet, summary.json, plots.

    FMUs whose sources changed are rebuilt first. Files of those names in OUT that telecosim
    did not write are not replaced (without --force). With --realtime the run keeps pace with
    the wall clock and summary.json records each point's lateness (docs/orchestrator.md).
    """
    from ..config import ConfigError

    paced = {"speed": speed, "max_lateness": max_lateness}
    for key, value in paced.items():
        if value is not None and not realtime:
            raise ConfigError(f"--{key.replace('_', '-')} paces a run: it needs --realtime.",
                              f"--{key.replace('_', '-')}", fix="add --realtime, or leave the option out.")
    overrides = [*overrides, *(f"simulation.realtime.{key}={value!r}" for key, value in paced.items()
                               if value is not None)]
    if explain:
        from ..plan import explain as explained, make_plan
        from ..system import load_system, show_warnings

        system = load_system(config, overrides)
        plan = make_plan(system)
        show_warnings(system.warnings + plan.warnings)
        click.echo(explained(plan, system))
        return
    _simulate_and_write(config, overrides, out, engine, not no_plots, force, realtime)


@click.command("demo")
@click.argument("config", type=click.Path(dir_okay=False), required=False)
@click.option("--out", "-o", type=click.Path(file_okay=False), default=None,
              help=f"Output directory (default: {DEMO_OUT} for the eye, out/demo_<config name> for CONFIG).")
@overrides_option()
@engine_option
@user_errors
def demo(config, out, overrides, engine):
    """The verdict on a loop: what the hand feels against the environment, for CONFIG (a system
    config; default the eye-surgery loop of Section 6, 1 kHz, 10 ms each way).

    Beside the config's own design: on the physical device (hsi.scheme = "zoh") the
    sampled-certified optimum of the config's [optimize] class, the paper's eq. (4) optimum with
    its fate there and the most transparent sampled-certified design of any set; on the idealised
    device (trapezoid) the certified family's optimum and the paper's (docs/analysis.md section 9).
    Prints for each the static stiffness felt K_h(0) in % of the environment's, J (eq. 14, summed
    over the environment family) with two readable scales, the sampled loop's spectral radius
    (decay or growth time) and the sampled certificate, and Z_h co-simulated and from eq. (7)
    against Z_e at the human's multisine frequencies. Runs the certified design (else the most
    transparent, else the config's) and writes its results and bode.png (every Z_h and Z_e) to OUT.
    """
    from ..config import ConfigError
    from ..results import unwritable
    from ..demo import verdict

    path = EYE_CONFIG if config is None else config
    out = Path(out) if out else (DEMO_OUT if config is None else Path("out") / f"demo_{Path(config).stem}")
    problem = unwritable(out)
    if problem:  # before the work
        raise ConfigError(f"cannot write the results: {problem}.", path, None, None,
                          "remove or rename it, or give another --out directory.")
    v = verdict(path, overrides, engine)
    _print_verdict(v, Path(path).name)
    run = v.recommended().run
    if run is not None:
        run.write(out, plots=True)
        click.echo(f"co-simulated the {v.recommended().name} design:")
        _report(run, out)
    click.echo(f"wrote {v.bode(out / 'bode.png').name} (Z_h of every design, eq. 7 and co-simulated, "
               f"against Z_e) to {out}")


def _print_verdict(v, name: str) -> None:
    """The verdict (:class:`orchestrator.demo.Verdict`) as tables."""
    system = v.system
    hsi = next((c for c in system.components.values() if c.builtin == "HSI"), None)
    device = ("the haptic device as built (hsi.scheme = \"zoh\": force held by the DAC)"
              if hsi is not None and hsi.choice("scheme") == "zoh" else
              "the idealised device (hsi.scheme = \"trapezoid\", implicit: no device has it)")
    channel = system.components["channel"]
    N = round(v.T / system.step)
    click.echo(f"{name}: {1 / system.step:g} Hz, {channel.value('T1') * 1e3:g} ms + "
               f"{channel.value('T2') * 1e3:g} ms ({N} steps round trip), {device}")
    click.echo(f"environment: {v.environment}, static stiffness K_e(0) = {v.stiffness:.4g} N/m"
               + (f"; J sums over the {v.members} members of [environment_family]" if v.members > 1 else ""))
    width = max(len(f.name) for f in v.felt) + 1
    click.echo("designs:")
    for f in v.felt:
        click.echo(f"  {f.name + ':':<{width}} {f.design.label}")
    lo, hi = v.band
    click.echo(f"what the hand feels (K_h(0): the stiffness felt at rest; J: eq. 14 on [grid], "
               f"(N s/m)^2 rad/s{f', summed over {v.members} environments' if v.members > 1 else ''};"
               f" sqrt(J/J_e): J against a hand that feels nothing (0 transparent, 1 nothing);"
               f" RMS rel.err: |Z_h - Z_e|/|Z_e| over {lo:.3g}..{hi:.3g} rad/s, log-spaced):")
    click.echo(f"  {'':<{width}} {'K_h(0) [N/m]':>12}  {'of K_e':>7}  {'J':>11}  {'sqrt(J/J_e)':>11}  {'RMS rel.err':>11}")
    for f in v.felt:
        share = v.share(f)
        click.echo(f"  {f.name:<{width}} {f.stiffness:12.4g}  {'-' if share is None else f'{share:.1%}':>7}  "
                   f"{f.design.J:11.6g}  {v.relative(f):11.3g}  {f.rms:11.3g}")
    click.echo("stability (rho: the sampled loop's spectral radius at this delay, drift modes set apart: "
               "< 1 decays, > 1 grows; the certificate covers every whole-step delay):")
    for f in v.felt:
        click.echo(f"  {f.name + ':':<{width}} {f.design.stability_text(system.step)}; {f.design.certificate_text()}")
    cosim = v.settle is not None and any(f.Zh_cosim is not None for f in v.felt)
    for f in v.felt:  # a run that failed is said, with its error, never taken for "no multisine"
        if f.run is not None and f.run.error is not None:
            click.echo(f"warning: the co-simulation of the {f.name} design failed: {f.run.summary['error']}",
                       err=True)
    click.echo("Z_h against Z_e " + (f"at the human's multisine frequencies (cosim: least-squares fit of "
                                     f"f_m and xdot_m over t >= {v.settle:g} s; eq.7: the paper's formula):"
                                     if cosim else "(eq. 7; no co-simulated Z_h: "
                                     + ("every run failed" if v.settle is not None else
                                        "the human plays no multisine, set components.human.profile = "
                                        "\"multisine\" for it") + "):"))
    head = "".join(f"  {f.name[:28]:<28}" for f in v.felt)
    click.echo(f"  {'':24}{head}")
    cols = "".join(f"  {'|Z_h| cosim' if cosim else '':>11} {'eq.7':>8} {'rel.err':>7}" for _ in v.felt)
    click.echo(f"  {'w [rad/s]':>9}  {'|Z_e| [N s/m]':>13}{cols}")
    for k, wk in enumerate(v.w):
        row = ""
        for f in v.felt:
            c = "-" if f.Zh_cosim is None else f"{abs(f.Zh_cosim[k]):.4g}"
            row += (f"  {c if cosim else '':>11} {abs(f.Zh[k]):8.4g} "
                    f"{abs(f.Zh[k] - v.Ze[k]) / abs(v.Ze[k]):7.3f}")
        click.echo(f"  {wk:9.3g}  {abs(v.Ze[k]):13.4g}{row}")
    click.echo("  rel.err = |Z_h - Z_e| / |Z_e| (eq. 7; 0: perfectly transparent)")
