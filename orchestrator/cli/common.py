"""What every ``telecosim`` command shares: user errors without a traceback, and the options
that mean the same everywhere (``--set``, ``--out``, ``--engine``)."""

from __future__ import annotations

import contextlib
import functools
import sys
import warnings

import click

from ..config import ConfigError
from ..master_choice import ENGINES


@contextlib.contextmanager
def warning_lines():
    """Print each config warning the command's top calls show
    (:func:`orchestrator.system.show_warnings`) as one ``warning:`` line on stderr, each
    message once, when it is shown."""
    from ..system import ConfigWarning

    seen = set()
    with warnings.catch_warnings():  # (restores showwarning and the filters on the way out)
        warnings.simplefilter("always", ConfigWarning)
        others = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if not issubclass(category, ConfigWarning):
                return others(message, category, filename, lineno, file, line)
            if str(message) not in seen:
                seen.add(str(message))
                click.echo(f"warning: {message}", err=True)

        warnings.showwarning = show
        yield


def user_errors(func):
    """Print a user's mistake (config, parameter, file, failed build) as one line, exit 2;
    the config's warnings as ``warning:`` lines, each once (:func:`warning_lines`)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from ..build import BuildError

        try:
            with warning_lines():
                return func(*args, **kwargs)
        except (ConfigError, BuildError) as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(2)
        except OSError as exc:  # e.g. an output directory that cannot be created or written
            from ..config import located

            what = exc.strerror or str(exc)
            click.echo(f"error: {located(f'{what}.', exc.filename)} Fix: check the path and its "
                       "permissions (or give another --out).", err=True)
            sys.exit(2)

    return wrapper


def overrides_option(example: str = "components.channel.T1=0.02"):
    """``--set DOTTED.PATH=VALUE`` (repeatable), collected as ``overrides``."""
    return click.option("--set", "overrides", multiple=True, metavar="DOTTED.PATH=VALUE",
                        help=f"Override a config value, e.g. --set {example} (repeatable).")


def out_option(default_help: str = "[output] dir of the config, else out/<config name>"):
    """``--out/-o DIR``."""
    return click.option("--out", "-o", "out", type=click.Path(file_okay=False), default=None,
                        help=f"Output directory (default: {default_help}).")


engine_option = click.option(
    "--engine", type=click.Choice(ENGINES), default="auto", show_default=True,
    help="auto: the compiled master when available, else python (both give identical numbers).")


def cluster_options(func):
    """The options of the Dask cluster a command runs on (``study``, ``check``):
    ``--scheduler``, the client's TLS files, the local dashboard's address; collected as
    ``cluster`` (a dict of :func:`orchestrator.study.execute.run_study`'s ``scheduler``,
    ``tls`` and ``dashboard``)."""
    from ..study.cluster import LOCAL_DASHBOARD, Tls, check_dashboard

    def dashboard_address(ctx, param, value):
        try:
            return check_dashboard(value)
        except ValueError as exc:
            raise click.BadParameter(str(exc)) from None

    @functools.wraps(func)
    def wrapper(*args, scheduler, tls_ca_file, tls_cert, tls_key, dashboard_address, **kwargs):
        tls = Tls(tls_ca_file, tls_cert, tls_key)
        if tls.given() and not scheduler:
            raise click.UsageError("--tls-ca-file/--tls-cert/--tls-key are the client's "
                                   "credentials for --scheduler tls://HOST:PORT (a local "
                                   "cluster listens on 127.0.0.1 only).")
        if scheduler and dashboard_address != LOCAL_DASHBOARD:
            raise click.UsageError("--dashboard-address places the local cluster's dashboard; "
                                   "with --scheduler the scheduler serves its own.")
        cluster = {"scheduler": scheduler, "tls": tls if tls.given() else None,
                   "dashboard": dashboard_address}
        return func(*args, cluster=cluster, **kwargs)

    options = [
        click.option("--scheduler", metavar="ADDRESS",
                     help="Address of a running Dask scheduler, tcp://HOST:PORT or "
                          "tls://HOST:PORT (default: start a local cluster)."),
        click.option("--tls-ca-file", metavar="PEM",
                     help="With --scheduler tls://: the CA certificate that signed the "
                          "scheduler's and workers' certificates."),
        click.option("--tls-cert", metavar="PEM",
                     help="With --scheduler tls://: this client's certificate (it may hold "
                          "the key too)."),
        click.option("--tls-key", metavar="PEM",
                     help="With --scheduler tls://: this client's private key."),
        click.option("--dashboard-address", metavar="HOST:PORT", default=LOCAL_DASHBOARD,
                     show_default=True, callback=dashboard_address,
                     help="Where the local cluster's Dask dashboard listens (it has no login): "
                          "this machine only by default; e.g. :8787 serves every interface."),
    ]
    for option in reversed(options):
        wrapper = option(wrapper)
    return wrapper
