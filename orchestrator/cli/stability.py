"""``telecosim stability``: each recommended design's spectral radius over delay, rate and device mass."""

from __future__ import annotations

import click

from .common import out_option, overrides_option, user_errors


def parse_values(text: str | None, option: str, default, integer: bool = False) -> tuple:
    """``"a,b,c"`` or ``"start:stop[:step]"`` (inclusive, integers) as a tuple; ``default`` for None.

    Raises
    ------
    ConfigError
        For anything else (naming ``option`` and the forms it takes).
    """
    from ..config import ConfigError

    if text is None:
        return tuple(default)
    fix = (f"write e.g. {option} 1:200 or {option} 1,5,20" if integer
           else f"write a comma-separated list, e.g. {option} 250,1000,10000")
    try:
        if ":" in text:
            parts = [int(p) for p in text.split(":")]
            if not integer or len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] < 1):
                raise ValueError
            return tuple(range(parts[0], parts[1] + 1, parts[2] if len(parts) == 3 else 1))
        return tuple(int(p) if integer else float(p) for p in text.split(","))
    except ValueError:
        raise ConfigError(f"cannot read {text!r}.", None, option, None, f"{fix}.") from None


@click.command("stability")
@click.argument("config", type=click.Path(dir_okay=False))
@out_option()
@overrides_option('components.hsi.scheme="zoh"')
@click.option("--delays", default=None, metavar="LIST|A:B[:STEP]",
              help="Round-trip delays in steps (default: 1..7, then about log-spaced to 200).")
@click.option("--rates", default=None, metavar="LIST", help="Loop rates in Hz (default: 250,500,1000,2500,5000,10000).")
@click.option("--masses", default=None, metavar="LIST", help="Device masses m_d in kg (default: 0.05,0.1,0.2,0.5,1,2).")
@click.option("--no-plots", is_flag=True, help="Skip the heat maps.")
@user_errors
def stability(config, out, overrides, delays, rates, masses, no_plots):
    """Map where each design of CONFIG is stable on the sampled loop: the config's M, the eq. (4)
    optimum of [optimize] class, the certified family optimum and the J-optimal wave variables.
    Per design: the spectral radius (drift modes set apart) over (round-trip delay, loop rate)
    and over (delay, device mass), the sampled certificate (every delay at once) beside each
    rate and mass. Writes stability.json and stability_<design>.png (growth rate ln(rho)/h,
    the boundary rho = 1 drawn); prints a table.
    """
    from .. import stability_map as sm
    from ..config import load_document

    axes = (parse_values(delays, "--delays", sm.DELAYS, integer=True),
            parse_values(rates, "--rates", sm.RATES), parse_values(masses, "--masses", sm.MASSES))
    sm.check_axes(*axes)
    doc = load_document(config, overrides)
    directory = doc.output_dir(out)
    result = sm.stability_map(doc, *axes)
    files = sm.write(directory, result, doc.path.name, plots=not no_plots)
    for note in result.notes:
        click.echo(f"note: {note}")
    click.echo(f"{doc.path.name} at {1 / result.h:g} Hz, m_d = {result.m_d:g} kg, hsi.scheme = {result.scheme}")
    click.echo(sm.table(result))
    click.echo(f"wrote {', '.join(p.name for p in files)} to {directory} in {result.seconds:.2f} s")
