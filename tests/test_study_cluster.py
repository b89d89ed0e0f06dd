"""The cluster a study runs on (orchestrator/study/cluster.py, docs/studies.md "The cluster"):
the local dashboard on 127.0.0.1 only, and a real TLS deployment: a `dask scheduler` and a
`dask worker` speaking TLS with certificates made here by a CA made here, on 127.0.0.1, each
waited for by the line it logs once ready, stopped at the end.
"""

import datetime
import ipaddress
import queue
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from click.testing import CliRunner

from orchestrator.cli import main
from orchestrator.config import ConfigError
from orchestrator.study import cluster, load_results, load_study, run_study
from test_study_dask import BIN, N, WAIT, check_complete, env, write_study  # noqa: F401 (fixture)

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

psutil = pytest.importorskip("psutil")   # a dependency of distributed


def listening(port: int) -> set:
    """The addresses this process listens on at ``port`` (TCP)."""
    return {c.laddr.ip for c in psutil.Process().net_connections("tcp")
            if c.status == psutil.CONN_LISTEN and c.laddr.port == port}


@pytest.mark.parametrize("address, expected", [(cluster.LOCAL_DASHBOARD, {"127.0.0.1"}),
                                               ("127.0.0.2:0", {"127.0.0.2"})],
                         ids=["default", "option"])
def test_the_local_dashboard_listens_where_asked_only(address, expected):
    """It used to bind every interface (":0"): the default is 127.0.0.1; the option is
    followed (127.0.0.2, loopback too, stands for an interface given on purpose)."""
    client, local = cluster.local_cluster(1, 1, processes=False, dashboard=address)
    try:
        port = local.scheduler.http_server.port
        assert port > 0 and listening(port) == expected
    finally:
        client.close()
        local.close()


def test_a_dashboard_address_of_another_machine_is_one_line():
    """192.0.2.1 (TEST-NET-1, RFC 5737) is no address of this machine: Dask's RuntimeError
    around the bind's OSError becomes an error naming the option."""
    with pytest.raises(ConfigError, match=r"^--dashboard-address: cannot start a local Dask "
                                          r"cluster \(dashboard at 192\.0\.2\.1:0\): .*Fix: "):
        cluster.local_cluster(1, 1, processes=False, dashboard="192.0.2.1:0")


@pytest.mark.parametrize("command", ["study", "check"])
@pytest.mark.parametrize("options, message", [
    (["--dashboard-address", "8787"], "is not HOST:PORT"),
    (["--tls-ca-file", "ca.pem"], "credentials for --scheduler tls://"),
    (["--scheduler", "tcp://127.0.0.1:9", "--dashboard-address", ":8787"],
     "with --scheduler the scheduler serves its own"),
])
def test_cluster_options_are_checked_before_any_work(tmp_path, command, options, message):
    path = write_study(tmp_path, sleep=0.0)
    result = CliRunner().invoke(main, [command, str(path), *options])
    assert result.exit_code == 2 and message in result.output, result.output
    assert "Traceback" not in result.output


# ------------------------------------------------------------------ TLS credentials

def _key():
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _certificate(name, key, issuer=None, issuer_key=None, ca=False):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import NameOID

    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = datetime.datetime.now(datetime.timezone.utc)
    builder = (x509.CertificateBuilder().subject_name(subject)
               .issuer_name(issuer.subject if issuer else subject)
               .public_key(key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(now - datetime.timedelta(minutes=5))
               .not_valid_after(now + datetime.timedelta(days=1))
               .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True))
    if not ca:
        builder = builder.add_extension(x509.SubjectAlternativeName(
            [x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]), critical=False)
    return builder.sign(issuer_key or key, hashes.SHA256())


def _write(path: Path, key=None, certificate=None) -> str:
    from cryptography.hazmat.primitives import serialization

    data = b""
    if certificate is not None:
        data += certificate.public_bytes(serialization.Encoding.PEM)
    if key is not None:
        data += key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                  serialization.NoEncryption())
    path.write_bytes(data)
    return str(path)


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    """A self-signed CA and, signed by it, certificates for the scheduler, the worker and the
    client (keys in their own files); and a second CA that signed nothing here."""
    pytest.importorskip("cryptography")
    folder = tmp_path_factory.mktemp("pki")
    ca_key = _key()
    ca = _certificate("telecosim test CA", ca_key, ca=True)
    files = {"ca": _write(folder / "ca.pem", certificate=ca)}
    for role in ("scheduler", "worker", "client"):
        key = _key()
        files[f"{role}.cert"] = _write(folder / f"{role}.pem",
                                       certificate=_certificate(role, key, ca, ca_key))
        files[f"{role}.key"] = _write(folder / f"{role}.key", key=key)
    other = _key()
    files["other ca"] = _write(folder / "other-ca.pem",
                               certificate=_certificate("another CA", other, ca=True))
    return files


class Logged:
    """A process whose stderr lines are read by a thread (so that it never blocks on a full
    pipe), to wait for the line that says it is ready."""

    def __init__(self, command, env):
        self.proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
        self.lines, self.seen = queue.Queue(), []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.put(line)
        self.lines.put(None)

    def wait_for(self, pattern: str) -> re.Match:
        """The first line matching ``pattern``; fails when the process ends first or after
        the test's generous :data:`WAIT`."""
        while True:
            try:
                line = self.lines.get(timeout=WAIT)
            except queue.Empty:
                raise AssertionError(f"no line {pattern!r} within {WAIT} s: {self.seen}") from None
            if line is None:
                raise AssertionError(f"ended before {pattern!r}: {''.join(self.seen)}")
            self.seen.append(line)
            found = re.search(pattern, line)
            if found:
                return found

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def _tls(pki, role):
    return ["--tls-ca-file", pki["ca"], "--tls-cert", pki[f"{role}.cert"],
            "--tls-key", pki[f"{role}.key"]]


@pytest.fixture(scope="module")
def tls_scheduler(pki, tmp_path_factory):
    """A `dask scheduler` and a `dask worker` (no nanny) speaking TLS on 127.0.0.1; yields the
    scheduler's tls:// address once the worker logged that it registered."""
    import os

    tests = Path(__file__).resolve().parent
    path = os.pathsep.join([str(tests), str(tests.parent)])
    environment = {**os.environ, "PYTHONPATH": path}
    started = []
    try:
        scheduler = Logged([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                            "--protocol", "tls", "--no-dashboard", *_tls(pki, "scheduler")],
                           environment)
        started.append(scheduler)
        address = scheduler.wait_for(r"Scheduler at:\s+(tls://127\.0\.0\.1:\d+)").group(1)
        worker = Logged([str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny",
                         "--no-dashboard", "--host", "127.0.0.1", *_tls(pki, "worker")],
                        environment)
        started.append(worker)
        worker.wait_for(r"Registered to:\s+tls://")
        yield address
    finally:
        for process in reversed(started):
            process.stop()


def test_a_study_runs_on_a_tls_scheduler(tmp_path, env, pki, tls_scheduler):  # noqa: F811
    """`telecosim study --scheduler tls://... --tls-*`: every point computed by the TLS worker,
    the values of an uninterrupted run."""
    path = write_study(tmp_path, sleep=0.0)
    result = CliRunner().invoke(main, ["study", str(path), "--scheduler", tls_scheduler,
                                       *_tls(pki, "client"), "--out", str(tmp_path / "out"),
                                       "--no-progress"])
    assert result.exit_code == 0, result.output
    assert f"{N * N} points: {N * N} ok, 0 failed" in result.output
    check_complete(tmp_path / "out")
    workers = set(load_results(tmp_path / "out").worker)
    assert workers and all(w.startswith("tls://127.0.0.1:") for w in workers)


def test_check_runs_its_axes_on_a_tls_scheduler(tmp_path, pki, tls_scheduler):
    """`telecosim check --scheduler tls://... --tls-*`: the points of an `over` axis are
    computed by the TLS worker (the store says which worker computed each)."""
    from test_checks import BOTH_DELAYS, config

    path = config(tmp_path, "variants/section5_direct.toml", f"""
[checks.any_delay]
kind = "stable"
over = {{paths = {BOTH_DELAYS}, values = [0.0005, 0.01]}}
""")
    out = tmp_path / "checks"
    result = CliRunner().invoke(main, ["check", str(path), "--scheduler", tls_scheduler,
                                       *_tls(pki, "client"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "1 check in 1 config: 1 passed" in result.output
    frame = load_results(out / "section5_direct" / "any_delay")
    assert len(frame) == 2 and all(w.startswith("tls://127.0.0.1:") for w in frame.worker)


def test_a_tls_scheduler_without_credentials_is_one_line(tmp_path, tls_scheduler):
    """It used to be a TypeError traceback from distributed's TLS code."""
    path = write_study(tmp_path, sleep=0.0)
    result = CliRunner().invoke(main, ["study", str(path), "--scheduler", tls_scheduler,
                                       "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    assert "speaks TLS and no client credentials were given" in result.output
    assert "Fix: give --tls-ca-file CA.pem --tls-cert CLIENT.pem" in result.output
    assert not (tmp_path / "out" / "results.sqlite").exists()


def test_a_scheduler_of_another_ca_is_refused(tmp_path, monkeypatch, env, pki,  # noqa: F811
                                              tls_scheduler):
    """The client trusts only its CA: a scheduler whose certificate another CA signed is not
    reached (the error says what to check), and nothing is stored."""
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 10.0)  # the handshake fails at once
    study = load_study(write_study(tmp_path, sleep=0.0))
    tls = cluster.Tls(pki["other ca"], pki["client.cert"], pki["client.key"])
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler") as info:
        run_study(study, tmp_path / "out", scheduler=tls_scheduler, tls=tls, progress=False)
    assert "--tls-ca-file signed the scheduler's certificate" in str(info.value)
    assert not (tmp_path / "out" / "results.sqlite").exists()


@pytest.mark.parametrize("change, option, message", [
    ({"ca_file": "missing.pem"}, "--tls-ca-file", "cannot read missing.pem: No such file"),
    ({"key": "."}, "--tls-key", "cannot read .: Is a directory"),
    ({"cert": None}, "--tls-cert", "a tls:// scheduler needs --tls-cert too"),
    ({"cert": "ca"}, "--scheduler", "cannot be used"),   # a certificate without its key
])
def test_bad_credentials_are_named_before_connecting(pki, monkeypatch, tmp_path, change,
                                                     option, message):
    monkeypatch.chdir(tmp_path)
    files = {"ca_file": pki["ca"], "cert": pki["client.cert"], "key": pki["client.key"]}
    files.update({k: pki[v] if v in pki else v for k, v in change.items()})
    if change == {"cert": "ca"}:
        files["key"] = None
    with pytest.raises(ConfigError) as info:
        cluster.security("tls://127.0.0.1:9", cluster.Tls(**files))
    assert str(info.value).startswith(f"{option}: ") and message in str(info.value)
    assert "Fix: " in str(info.value)


def test_dask_config_credentials_still_work(pki, monkeypatch):
    """Without the options, Dask's own configuration (here its environment variables) is
    used, as before (set here in-process; environment variables DASK_DISTRIBUTED__COMM__TLS__* land there too)."""
    import dask

    with dask.config.set({"distributed.comm.tls.ca-file": pki["ca"],
                          "distributed.comm.tls.client.cert": pki["client.cert"],
                          "distributed.comm.tls.client.key": pki["client.key"]}):
        credentials = cluster.security("tls://127.0.0.1:9")
    assert credentials.tls_ca_file == pki["ca"]
    assert cluster.security("tcp://127.0.0.1:9") is None
