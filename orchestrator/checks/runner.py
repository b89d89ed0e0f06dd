"""Running the checks of configs: find them, evaluate each check where it must hold, report.

For each config: read and validate it with its ``[checks]`` (a mistake is reported for that
config, which is then not run, and the others go on), build the FMUs it uses, then evaluate
its checks. Checks that share a point (the same ``set``, no ``over``) share its co-simulation,
sampled loop and analysis case (:class:`~orchestrator.checks.evaluate.Point`), evaluated in
this process; when one of them fails, the co-simulation they read is written to
``OUT/<config>/run/`` (``OUT/<config>/<check>/`` for a check with its own ``set``). The points of an ``over`` axis are a study
(:mod:`orchestrator.study`): base config, one parameter, a ``python`` task
(:func:`~orchestrator.checks.evaluate.study_task`), its store in
``OUT/<config>/<check>/results.sqlite``. With ``workers > 1`` it runs on a Dask
:func:`~orchestrator.study.cluster.local_cluster` (started once, shared by every axis), or on
an existing scheduler (``scheduler``, plain or TLS: :mod:`orchestrator.study.cluster`), else its
batch runs in this process (:func:`orchestrator.study.tasks.run_batch`, what a Dask worker runs):
the same task function either way, so the results are the same.

Folders are searched recursively for ``*.toml`` (hidden folders skipped). A study file is
skipped (its points are not one system: its base config carries the checks); so is a TOML file
that is no telecosim config at all (none of ``components``, ``simulation``, ``connections``,
``checks``), when found in a folder, and a half of a split loop (a config with a NetworkLink,
``configs/deployed/``: validated, but it runs only with its peer). A config without ``[checks]``
is reported as skipped.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from ..config import ConfigError, Document, load_document
from ..paths import CONFIGS_DIR, resolve_config
from ..checks_section import Check, point_document
from ..deploy.split import LINK
from ..system import load_system, show_warnings
from .definition import is_study, parse_checks
from .evaluate import Point, check_to_dict, evaluate

DEFAULT_OUT = Path("out") / "checks"
CONFIG_KEYS = ("components", "simulation", "connections", "checks")


@dataclass
class CheckResult:
    """The outcome of one check (over every point of its axis).

    Attributes
    ----------
    config : str
        The config's label (its path as shown).
    name, kind : str
    status : str
        ``pass``, ``fail`` (measured, out of the limit) or ``error`` (not evaluated).
    value : float or None
        The measured value at the worst point.
    text, limit : str
        The measured value and the limit, as printed.
    where : str or None
        The worst point of the axis (``T1 = 0.2``).
    notes : list of str
    seconds : float
        Time spent on the check (over all its points).
    points : list of dict
        Per point of the axis: ``at``, ``status``, ``value``, ``text``.
    assignments : tuple of str
        The check's ``set``: what its run changed in the config.
    """

    config: str
    name: str
    kind: str
    status: str
    value: float | None
    text: str
    limit: str
    where: str | None = None
    notes: list = field(default_factory=list)
    seconds: float = 0.0
    points: list = field(default_factory=list)
    assignments: tuple = ()

    @property
    def ran_with(self) -> str:
        """``with set = [...]`` (the check's own overrides), or ``""``."""
        return f"with set = [{', '.join(map(repr, self.assignments))}]" if self.assignments else ""

    @property
    def message(self) -> str:
        """One line: measured vs limit (and where, and the check's ``set``)."""
        at = f" at {self.where}" if self.where else ""
        verdict = {"pass": "within", "fail": "outside", "error": "not evaluated against"}[self.status]
        return f"{self.text}{at}: {verdict} the limit {self.limit}" + (f" ({self.ran_with})" if self.ran_with else "")

    def details(self) -> str:
        lines = list(self.notes)
        if len(self.points) > 1:
            lines.append("points: " + "; ".join(f"{p['at']}: {p['status']} {p['text']}" for p in self.points))
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {**{k: getattr(self, k) for k in ("name", "kind", "status", "value", "text", "limit",
                                                 "where", "notes", "seconds", "points")},
                "set": list(self.assignments)}


@dataclass
class ConfigReport:
    """The checks of one config (or why it was not run)."""

    path: Path
    label: str
    results: list = field(default_factory=list)
    error: str | None = None         # a config error: nothing was run
    skipped: str | None = None       # why no check was run (a study, no [checks], ...)
    skipped_kind: str | None = None  # "study", "no checks", "not a config", "half"
    seconds: float = 0.0
    timestamp: str = ""

    def to_dict(self) -> dict:
        return {"config": self.label, "path": str(self.path), "error": self.error,
                "skipped": self.skipped, "seconds": self.seconds,
                "checks": [r.to_dict() for r in self.results]}


@dataclass
class Report:
    """Everything ``telecosim check`` did."""

    configs: list
    seconds: float = 0.0
    workers: int = 1

    @property
    def results(self) -> list:
        return [r for c in self.configs for r in c.results]

    def counts(self) -> dict:
        out = {"pass": 0, "fail": 0, "error": 0}
        for result in self.results:
            out[result.status] += 1
        out["config errors"] = sum(c.error is not None for c in self.configs)
        out["skipped"] = sum(c.skipped is not None for c in self.configs)
        return out

    @property
    def exit_code(self) -> int:
        """0 when every check passed; 2 for a config error (or nothing to check); else 1."""
        counts = self.counts()
        if counts["config errors"] or not self.results:
            return 2
        return 1 if counts["fail"] or counts["error"] else 0

    def to_dict(self) -> dict:
        return {"seconds": self.seconds, "workers": self.workers, "counts": self.counts(),
                "exit_code": self.exit_code, "configs": [c.to_dict() for c in self.configs]}


# ---------------------------------------------------------------- finding configs

def discover(paths, log=None) -> list:
    """The config files named by ``paths`` (files, or folders searched recursively), in order.

    ``configs/...`` that does not exist here names the shipped configs (as for every command).

    Raises
    ------
    ConfigError
        For a path that is neither a file nor a folder, or a folder without ``.toml`` files.
    """
    found = []
    for given in paths:
        path = Path(given)
        if not path.exists():
            name = path.as_posix().rstrip("/")
            if name == "configs" or name.startswith("configs/"):
                path = CONFIGS_DIR / name[len("configs"):].lstrip("/")
                if path.exists() and log:
                    log(f"{given} is not here: checking the shipped {path}")
            if not path.exists():
                path = resolve_config(given)
        if path.is_dir():
            files = sorted(p for p in path.rglob("*.toml")
                           if not any(part.startswith(".") for part in p.relative_to(path).parts))
            if not files:
                raise ConfigError("the folder holds no .toml file.", path, fix="give a config or a "
                                  "folder of configs.")
            found += [(p, True) for p in files]
        elif path.is_file():
            found.append((path, False))
        else:
            raise ConfigError("no such file or folder.", given, fix="give a system config or a "
                              "folder of them (configs/ names the shipped ones).")
    seen, out = set(), []
    for path, searched in found:
        key = path.resolve()
        if key not in seen:
            seen.add(key)
            out.append((path, searched))
    return out


def label_of(path: Path) -> str:
    """How a config is shown: relative to the working folder, or ``configs/...`` when shipped."""
    resolved = path.resolve()
    for base, prefix in ((Path.cwd().resolve(), ""), (CONFIGS_DIR.resolve(), "configs/")):
        try:
            return prefix + resolved.relative_to(base).as_posix()
        except ValueError:
            continue
    return resolved.as_posix()


def _subdir(label: str) -> Path:
    """The config's folder in the output: its label without ``.toml`` (a config outside the
    working folder: its name alone)."""
    stem = label[:-5] if label.endswith(".toml") else label
    if stem.startswith("/"):
        stem = Path(stem).name
    return Path(*[p for p in stem.split("/") if p not in ("", ".", "..")])


# ---------------------------------------------------------------- running

def run_checks(paths, *, out=None, workers: int = 1, overrides=(), update_golden: bool = False,
               force: bool = False, on_config=None, log=None, scheduler: str | None = None,
               tls=None, dashboard: str | None = None) -> Report:
    """Run the checks of every config named by ``paths``.

    Parameters
    ----------
    paths : iterable of str or Path
        Configs, or folders of configs (:func:`discover`).
    out : path, optional
        Output folder (default ``out/checks``): co-simulation results, the axes' study stores.
    workers : int
        1: everything in this process; more: the points of ``over`` axes on a local Dask
        cluster of that many worker processes.
    overrides : iterable of str
        ``DOTTED.PATH=VALUE`` applied to every config (``--set``).
    update_golden : bool
        Write the references of the golden checks instead of comparing. A reference outside
        its config's folder, or over a file that is not a golden reference, is a mistake of
        that config (:func:`~orchestrator.checks.golden.check_replaceable`) unless ``force``.
    force : bool
        With ``update_golden``: write such references too.
    on_config : callable, optional
        Called with each :class:`ConfigReport` as soon as it is done.
    log : callable, optional
        One-line status messages (the Dask cluster).
    scheduler : str, optional
        Address of a running Dask scheduler the points of ``over`` axes run on (instead of a
        local cluster).
    tls : orchestrator.study.cluster.Tls, optional
        The client's credentials for a ``tls://`` scheduler.
    dashboard : str, optional
        ``HOST:PORT`` of the local cluster's dashboard (default: 127.0.0.1, any free port).

    Returns
    -------
    Report

    Raises
    ------
    ConfigError
        When a path does not exist (mistakes inside a config are reported in its
        :class:`ConfigReport`).
    """
    files = discover(paths, log)
    runner = _Runner(Path(out) if out else DEFAULT_OUT, workers, update_golden, force, log,
                     scheduler, tls, dashboard)
    began = time.perf_counter()
    reports = []
    try:
        for path, searched in files:
            report = runner.config(path, overrides, searched)
            reports.append(report)
            if on_config:
                on_config(report)
    finally:
        runner.close()
    return Report(reports, time.perf_counter() - began, workers)


def write_summary(report: Report, path) -> Path:
    """``checks.json``: every result, machine-readable."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report.to_dict(), indent=2, default=_json) + "\n")
    return path


def _json(value):
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    try:
        return value.item()
    except AttributeError:
        return str(value)


class _Runner:
    def __init__(self, out: Path, workers: int, update_golden: bool, force: bool, log,
                 scheduler=None, tls=None, dashboard=None):
        self.out, self.workers, self.update_golden, self.force = out, int(workers), update_golden, force
        self.log = log or (lambda message: None)
        self.scheduler, self.tls, self.dashboard = scheduler, tls, dashboard
        self._client = self._cluster = None
        self._used = set()

    def close(self):
        if self._client is not None:
            self._client.close()
            self._cluster.close()
            self._client = self._cluster = None

    def _address(self) -> str:
        if self.scheduler:
            return self.scheduler
        if self._cluster is None:
            from ..study.cluster import LOCAL_DASHBOARD, local_cluster

            self._client, self._cluster = local_cluster(self.workers, 1, True, self.log,
                                                        self.dashboard or LOCAL_DASHBOARD)
        return self._cluster.scheduler_address

    def config(self, path: Path, overrides, searched: bool) -> ConfigReport:
        began = time.perf_counter()
        label = label_of(path)
        report = ConfigReport(path, label, timestamp=datetime.now().replace(microsecond=0).isoformat())
        try:
            doc = load_document(path, overrides)
            if is_study(doc):
                report.skipped, report.skipped_kind = ("a study file: its base config carries "
                                                       "the checks"), "study"
                return report
            if searched and not any(key in doc.data for key in CONFIG_KEYS):
                report.skipped, report.skipped_kind = "not a telecosim config", "not a config"
                return report
            system = load_system(doc)
            show_warnings(system.warnings)
            if any(c.builtin == LINK for c in system.components.values()):
                report.skipped, report.skipped_kind = ("a half of a split loop: it runs with its "
                                                       "peer (telecosim split-run)"), "half"
                return report
            checks = parse_checks(doc, system)
            if self.update_golden:
                from .golden import check_replaceable

                for check in checks:
                    if check.kind == "golden":
                        check_replaceable(check, doc, self.force)
            if not checks:
                report.skipped, report.skipped_kind = "no [checks] in this config", "no checks"
                return report
            self._build(doc, checks, system)
        except ConfigError as exc:
            report.error = str(exc)
            return report
        finally:
            report.seconds = time.perf_counter() - began
        subdir, n = _subdir(label), 1
        while subdir in self._used:  # two configs of one name from different folders
            n += 1
            subdir = _subdir(label).with_name(f"{_subdir(label).name}-{n}")
        self._used.add(subdir)
        measured = self._evaluate(doc, checks, subdir)
        report.results = [_combine(check, label, measured[check.name]) for check in checks]
        report.seconds = time.perf_counter() - began
        return report

    def _build(self, doc: Document, checks, system) -> None:
        """Build (when their sources changed) the FMUs of every point's components."""
        from ..build import BuildError
        from ..simulation import build_shipped

        points = [load_system(point_document(doc, check.assignments))
                  for check in checks if check.assignments]
        try:
            build_shipped(system, *points)
        except BuildError as exc:
            message, _, fix = str(exc).partition(" Fix: ")  # a BuildError says its own fix
            raise ConfigError(f"cannot build the FMUs: {message}", doc.path, None, None,
                              fix or "correct the component's sources (telecosim build shows "
                              "the compiler's messages).") from None

    def _evaluate(self, doc: Document, checks, subdir: Path) -> dict:
        """``{check name: [(axis value or None, measurement)]}``."""
        groups = {}
        for check in checks:
            axis = None if check.axis is None else (check.axis.paths, check.axis.values)
            groups.setdefault((check.assignments, axis), []).append(check)
        measured = {}
        for (assignments, axis), group in groups.items():
            if axis is None:
                point = Point(point_document(doc, assignments), group,
                              update_golden=self.update_golden)
                values = evaluate(point)
                if point.simulated is not None and any(v["status"] != "pass" for v in values.values()):
                    where = self.out / subdir / ("run" if not assignments else group[0].name)
                    try:  # what a failed check read, to look at (no plots: CI artifacts)
                        point.simulated.write(where, plots=False)
                    except OSError as exc:
                        for check in group:
                            values[check.name]["notes"].append(f"results not written: {exc}")
                for check in group:
                    measured[check.name] = [(None, values[check.name])]
            else:
                for check in group:
                    measured[check.name] = []
                for value, row in self._sweep(doc, subdir, group):
                    for check in group:
                        measured[check.name].append((value, _row_measurement(row, check)))
        return measured

    def _sweep(self, doc: Document, subdir: Path, group: list) -> list:
        """The points of the group's axis as a study; ``[(axis value, store row)]``."""
        from ..study.definition import Parameter, Study, point_seed
        from ..study.execute import run_study
        from ..study.store import STORE_NAME, Store, load_results
        from ..study.tasks import run_batch
        from . import evaluate as evaluation

        first = group[0]
        axis = first.axis
        base = json.loads(json.dumps(point_document(doc, first.assignments).data))
        task = {"kind": "python", "function": f"{evaluation.__name__}:study_task",
                "config": str(doc.path.resolve()) if doc.path else "",
                "checks": [check_to_dict(c) for c in group]}
        name = f"{subdir.as_posix().replace('/', '.')}.{first.name}"
        parameter = Parameter(name=axis.name, paths=list(axis.paths), values=list(axis.values),
                              log=axis.log)
        definition = {"study": {"name": name, "seed": 0}, "task": task,
                      "parameter": [{"name": axis.name, "paths": list(axis.paths),
                                     "values": list(axis.values)}]}
        study = Study(name=name, path=doc.path, base_path=doc.path, base=base, seed=0,
                      parameters=[parameter], combine="grid", task=task, execution={}, output={},
                      plots=[], document=Document(data=definition, path=doc.path))
        where = self.out / subdir / first.name
        store = where / STORE_NAME
        if store.exists():  # a previous `telecosim check`: its points are recomputed
            store.unlink()
        if self.scheduler or self.workers > 1:
            run_study(study, where, scheduler=self._address(), tls=self.tls, progress=False,
                      plots=False)
        else:
            items = [(i, p, study.overrides(p), point_seed(study.seed, i))
                     for i, p in enumerate(study.points())]
            rows = run_batch(study.base, study.task, items, (axis.name,))
            with Store.create(store, study) as written:
                written.write(rows)
        frame = load_results(where)
        return [(row[axis.name], row) for row in frame.to_dict("records")]


def _row_measurement(row: dict, check: Check) -> dict:
    from .measurement import measurement

    if row.get("status") != "ok" or not isinstance(row.get("checks"), dict):
        return measurement("error", text="not evaluated", notes=[str(row.get("error"))])
    return row["checks"][check.name]


def _combine(check: Check, label: str, points: list) -> CheckResult:
    """One result from the measurements at every point: the worst point decides."""
    statuses = [m["status"] for _, m in points]
    status = "error" if "error" in statuses else "fail" if "fail" in statuses else "pass"
    judged = [(v, m) for v, m in points if m["status"] != "error" and m["slack"] is not None]
    if status == "error" or not judged:
        value, chosen = next((v, m) for v, m in points if m["status"] == "error") if "error" in statuses \
            else points[0]
    else:
        value, chosen = min(judged, key=lambda p: p[1]["slack"])
    axis = check.axis
    where = axis.describe(value) if axis is not None and value is not None else None
    notes = list(chosen["notes"])
    if axis is not None:
        values = [v for v, _ in points]
        notes.insert(0, f"over {', '.join(axis.paths)} = {_span(values)} ({len(values)} points), "
                        f"{'worst' if status != 'error' else 'first error'} at {where}")
    return CheckResult(config=label, name=check.name, kind=check.kind, status=status,
                       value=chosen["value"], text=chosen["text"],
                       limit=chosen.get("limit") or check.limit_text(),
                       where=where, notes=notes, seconds=sum(m["seconds"] for _, m in points),
                       assignments=tuple(check.assignments),
                       points=[{"at": v, "status": m["status"], "value": m["value"], "text": m["text"]}
                               for v, m in points] if axis is not None else [])


def _span(values) -> str:
    numbers = all(isinstance(v, (int, float)) for v in values)
    if numbers and len(values) > 2:
        return f"{min(values):g}..{max(values):g}"
    return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in values)

