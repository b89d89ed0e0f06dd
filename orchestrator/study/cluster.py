"""The Dask cluster a study runs on: a local one, or an existing scheduler (plain or TLS).

A local cluster binds its scheduler, workers and dashboard to 127.0.0.1 (the dashboard serves
the cluster's details without a login): ``dashboard`` exposes the dashboard elsewhere on
request. An existing scheduler at a ``tls://`` address needs the client's credentials, given as
:class:`Tls` files or in Dask's own configuration (``distributed.comm.tls.*``); they are checked
before any connection, so that a missing or unreadable file is a one-line error.

Ctrl-C in a terminal signals the whole process group: the client stops (and shuts the cluster
down), the local worker processes must not die with ``KeyboardInterrupt`` tracebacks of their
own. They start with SIGINT blocked (see :func:`_interrupts_held`), and ignore it from then on.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass

from ..config import ConfigError
from .allocator import worker_allocator

#: Seconds to wait for the first worker of an existing scheduler.
WORKER_TIMEOUT = 120.0
#: Seconds to wait for an existing scheduler to answer.
CONNECT_TIMEOUT = 30.0
#: Where a local cluster's dashboard listens by default: this machine only, any free port
#: (8787 may be taken by another cluster).
LOCAL_DASHBOARD = "127.0.0.1:0"


@dataclass(frozen=True)
class Tls:
    """The client's TLS credentials for a ``tls://`` scheduler (PEM files).

    Attributes
    ----------
    ca_file : str
        The certificate authority that signed the scheduler's and workers' certificates.
    cert : str
        The client's certificate (it may hold its private key too).
    key : str, optional
        The client's private key, when not in ``cert``.
    """

    ca_file: str | None = None
    cert: str | None = None
    key: str | None = None

    def given(self) -> bool:
        return any((self.ca_file, self.cert, self.key))


#: The command-line option of each :class:`Tls` field (errors name what the user typed).
TLS_OPTIONS = {"ca_file": "--tls-ca-file", "cert": "--tls-cert", "key": "--tls-key"}
TLS_HELP = "docs/studies.md, \"TLS\""


def security(scheduler: str, tls: Tls | None = None):
    """The :class:`distributed.Security` to reach ``scheduler`` with (None for plain TCP).

    Raises
    ------
    ConfigError
        Credentials for an address that is not ``tls://``; a ``tls://`` address without a CA
        and a client certificate (neither given nor in Dask's configuration); a file that is
        missing, unreadable or not a PEM certificate or key.
    """
    from distributed import Security

    encrypted = scheduler.lower().startswith("tls://")
    given = tls is not None and tls.given()
    if given and not encrypted:
        raise ConfigError(f"--tls-ca-file/--tls-cert/--tls-key are for a tls:// scheduler, "
                          f"not {scheduler}.", "--scheduler", None, None,
                          f"give the scheduler's tls:// address, or leave out the TLS options "
                          f"({TLS_HELP}).")
    if not encrypted:
        return None
    if given:
        for name in ("ca_file", "cert"):
            if not getattr(tls, name):
                raise ConfigError(f"a tls:// scheduler needs {TLS_OPTIONS[name]} too.",
                                  TLS_OPTIONS[name], None, None,
                                  "give --tls-ca-file CA.pem and --tls-cert CLIENT.pem (and "
                                  "--tls-key KEY.pem unless the certificate holds it) "
                                  f"({TLS_HELP}).")
        for name, option in TLS_OPTIONS.items():
            path = getattr(tls, name)
            if path:
                try:
                    with open(path, "rb"):
                        pass
                except OSError as exc:
                    raise ConfigError(f"cannot read {path}: {exc.strerror or exc}.", option,
                                      None, None, "give the path of a readable PEM file "
                                      f"({TLS_HELP}).") from None
        result = Security(tls_ca_file=tls.ca_file, tls_client_cert=tls.cert,
                          tls_client_key=tls.key, require_encryption=True)
        source = "--tls-ca-file/--tls-cert/--tls-key"
    else:
        result = Security()  # distributed.comm.tls.* of Dask's config (files or environment)
        if not (result.tls_ca_file and result.tls_client_cert):
            raise ConfigError(f"the scheduler {scheduler} speaks TLS and no client credentials "
                              "were given.", "--scheduler", None, None,
                              "give --tls-ca-file CA.pem --tls-cert CLIENT.pem [--tls-key "
                              "KEY.pem] (or set distributed.comm.tls.ca-file and "
                              f"distributed.comm.tls.client.cert in Dask's config) ({TLS_HELP}).")
        source = "Dask's distributed.comm.tls configuration"
    try:
        result.get_connection_args("client")  # builds the SSL context: reads every file
    except (OSError, ValueError) as exc:  # ssl.SSLError is an OSError
        raise ConfigError(f"the TLS credentials of {source} cannot be used: {exc}.",
                          "--scheduler", None, None, "give the CA certificate, the client's "
                          f"certificate and its private key as PEM files ({TLS_HELP}).") from None
    return result


def connect(scheduler: str, tls: Tls | None = None, where=None, log=None):
    """A :class:`distributed.Client` of the running scheduler at ``scheduler``, once it has a
    worker.

    Parameters
    ----------
    scheduler : str
        Its address, e.g. ``tcp://10.0.0.5:8786`` or ``tls://10.0.0.5:8786``.
    tls : Tls, optional
        Credentials for a ``tls://`` address (else Dask's configuration is used).
    where : path, optional
        The file errors are reported against (the study).
    log : callable, optional
        Receives a one-line message once connected.

    Raises
    ------
    ConfigError
        Bad credentials (:func:`security`), an unreachable scheduler, no worker in time.
    """
    from distributed import Client

    credentials = security(scheduler, tls)
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT, security=credentials)
    except (OSError, TimeoutError, ValueError) as exc:  # ValueError: a malformed address
        hint = (" (with TLS: check that --tls-ca-file signed the scheduler's certificate and "
                "that the scheduler accepts the client's)" if credentials else "")
        raise ConfigError(f"cannot reach the Dask scheduler at {scheduler}: {exc}", where, None,
                          None, "start one with `dask scheduler` (and `dask worker ADDRESS`), "
                          f"or leave out --scheduler for a local cluster{hint}.") from None
    try:
        client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
    except TimeoutError:
        client.close()
        raise ConfigError(f"no Dask worker joined the scheduler at {scheduler} within "
                          f"{WORKER_TIMEOUT:.0f} s.", where, None, None,
                          f"start workers with `dask worker {scheduler}`.") from None
    if log:
        log(f"connected to {scheduler}")
    return client


def check_dashboard(address: str) -> str:
    """``address`` if it reads ``[HOST]:PORT`` (PORT 0: any free port).

    Raises
    ------
    ValueError
        Otherwise, saying what is expected.
    """
    host, colon, port = address.rpartition(":")
    if not colon or not port.isdigit() or int(port) > 65535 or any(c.isspace() for c in host):
        raise ValueError(f"{address!r} is not HOST:PORT (e.g. 127.0.0.1:8787, or :8787 for "
                         "every interface; port 0: any free one)")
    return address


def local_cluster(workers: int | None = None, threads_per_worker: int = 1, processes: bool = True,
                  log=None, dashboard: str = LOCAL_DASHBOARD):
    """Start a :class:`distributed.LocalCluster` as studies run on; return ``(client, cluster)``.

    Parameters
    ----------
    workers : int, optional
        Local workers (default: one per core this process may run on).
    threads_per_worker : int
        Threads per worker.
    processes : bool
        Workers as processes (default) or threads of this process.
    log : callable, optional
        Receives a line before the workers start and a description of the cluster after.
    dashboard : str
        ``HOST:PORT`` of the dashboard (default :data:`LOCAL_DASHBOARD`, this machine only;
        ``:8787`` would serve every interface).

    Worker processes start with the allocator set-up of :mod:`orchestrator.study.allocator`.
    Close both when done (``client.close(); cluster.close()``). Another client can join the same
    cluster at ``cluster.scheduler_address`` (e.g. ``run_study(..., scheduler=address)``).
    A Ctrl-C while the workers start is raised (``KeyboardInterrupt``) once they are up, after
    the cluster is closed again.
    """
    from distributed import Client, LocalCluster

    n = int(workers or cores())
    check_dashboard(dashboard)
    cluster = None
    try:
        # (workers as threads: no process to spawn, Ctrl-C goes to this thread as usual)
        with (_interrupts_held() if processes else contextlib.nullcontext([])) as interrupted, \
                worker_allocator():
            if log:
                log(f"starting a local cluster of {n} workers")
            try:
                cluster = LocalCluster(n_workers=n, threads_per_worker=int(threads_per_worker),
                                       processes=processes, dashboard_address=dashboard,
                                       **({"host": "127.0.0.1"} if processes else {}))
            except (OSError, RuntimeError) as exc:  # Dask wraps a bind's OSError
                cause = exc if isinstance(exc, OSError) else exc.__cause__
                if not isinstance(cause, OSError):
                    raise
                # e.g. a dashboard host that is not this machine's
                raise ConfigError(f"cannot start a local Dask cluster (dashboard at "
                                  f"{dashboard}): {cause}.", "--dashboard-address", None, None,
                                  "give HOST:PORT of an interface of this machine (or leave it "
                                  "out: 127.0.0.1, any free port).") from None
        if interrupted:
            raise KeyboardInterrupt
        client = Client(cluster)
        if processes:
            client.register_plugin(_ignore_interrupts_plugin())  # also for restarted workers
        client.register_plugin(_quiet_cancellations_plugin())
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise
    if log:
        log(f"local cluster: {n} workers as {'processes' if processes else 'threads'}"
            + (f", dashboard {client.dashboard_link}" if _has_dashboard() else ""))
    return client, cluster


@contextlib.contextmanager
def _interrupts_held():
    """While the local workers are spawned: SIGINT is blocked in this (main) thread, so that
    every thread the cluster starts here inherits the block, and through fork and exec so does
    every worker process (Python leaves the mask as it finds it). A Ctrl-C meanwhile is noted
    by a handler (not lost, as it was with SIGINT ignored); the block yields a list that is
    not empty when one came. The resource tracker of ``multiprocessing`` is started first:
    it unblocks SIGINT in the thread that starts it."""
    import signal
    import threading

    noted = []
    if threading.current_thread() is not threading.main_thread():
        yield noted
        return
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    previous = signal.signal(signal.SIGINT, lambda number, frame: noted.append(number))
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield noted
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a pending Ctrl-C is noted here
        signal.signal(signal.SIGINT, previous)


def _ignore_interrupts_plugin():
    """A Dask worker plugin: the worker process ignores SIGINT (as :func:`_interrupts_held`
    arranges for the workers it starts, for the workers a nanny restarts after one died)."""
    from distributed import WorkerPlugin

    class IgnoreInterrupts(WorkerPlugin):
        name = "telecosim-ignore-interrupts"

        def setup(self, worker):
            import signal
            import threading

            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreInterrupts()


def _quiet_cancellations_plugin():
    """A Dask worker plugin: the worker does not log the cancellation of its running tasks
    (``Async instruction for <Task cancelled ...> ended with CancelledError``, a warning of
    ``distributed.worker.state_machine``). A Ctrl-C of the study cancels them; the command
    reports the interrupt itself, with the command that resumes (cli/study.py)."""
    import logging

    from distributed import WorkerPlugin

    class Cancellations(logging.Filter):
        def filter(self, record):
            message = record.getMessage()
            return not (message.startswith("Async instruction for")
                        and message.endswith("ended with CancelledError"))

    class QuietCancellations(WorkerPlugin):
        name = "telecosim-quiet-cancellations"

        def setup(self, worker):
            logger = logging.getLogger("distributed.worker.state_machine")
            if not any(type(f).__name__ == "Cancellations" for f in logger.filters):  # (once)
                logger.addFilter(Cancellations())

    return QuietCancellations()


def cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS tells, else all)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _has_dashboard() -> bool:
    """Whether the dashboard's dependency bokeh is installed (else the link shows nothing)."""
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True
