"""Golden references: recorded traces a run must reproduce, and what made them.

A reference is a CSV or Parquet file of ``time`` and the compared signals (one row per
communication point), written by ``telecosim check --update-golden`` together with its
*provenance*: the SHA-256 of the effective config (without ``[checks]``,
:func:`orchestrator.simulation.config_hash`) and its values by dotted key (so that a mismatch names
the keys that changed), and per instance its FMU, the FMU file's SHA-256 and,
for FMUs built by telecosim, the hash of the sources it was built from (``sources/build.hash``
inside the FMU). In a CSV file the provenance is the first line (``# telecosim-golden {json}``),
in a Parquet file the schema metadata (key ``telecosim_golden``). A ``results.csv`` or
``results.parquet`` of ``telecosim run`` also serves as a reference (the Parquet file carries the
run's summary, with the same hashes).

A run matches when every compared sample satisfies ``|x - ref| <= atol + rtol |ref|`` (per
signal, numpy's ``isclose`` rule). On a mismatch the provenance says why: the config changed,
an FMU changed (its sources, or only its binary: the same sources built by another compiler),
or neither (then the engine, the platform or an FMU that is not deterministic).
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np

from ..paths import OutsideFolder, inside
from .measurement import EvaluationError, judged, measurement

META_KEY = "telecosim_golden"
CSV_PREFIX = "# telecosim-golden "
#: Times of the run and of the reference must agree to this (relative to max(1, |t|)).
TIME_TOLERANCE = 1e-9


def reference_path(check, doc) -> Path:
    """The reference file of a golden check (relative paths: next to the config)."""
    path = Path(check.options["file"])
    if path.is_absolute():
        return path
    return (doc.path.parent if doc.path else Path.cwd()) / path


def is_reference(path: Path) -> bool:
    """Whether the file at ``path`` is a golden reference telecosim wrote (its provenance line
    or metadata), or a ``results.parquet`` of ``telecosim run`` (its summary)."""
    try:
        if path.suffix == ".csv":
            with path.open(encoding="utf-8") as stream:
                return stream.readline().startswith(CSV_PREFIX)
        import pyarrow.parquet as pq

        metadata = pq.read_schema(path).metadata or {}
        return META_KEY.encode() in metadata or b"telecosim" in metadata
    except (OSError, UnicodeDecodeError, ValueError):  # (pyarrow's ArrowInvalid is a ValueError)
        return False


def check_replaceable(check, doc, force: bool) -> None:
    """Before ``--update-golden`` writes the reference of ``check``: it must lie inside the
    config's folder, and a file already there must be a golden reference (:func:`is_reference`),
    unless ``force``.

    Raises
    ------
    ConfigError
        At the check's ``file``, naming why and ``--force``.
    """
    if force:
        return
    folder = doc.path.parent if doc.path else Path.cwd()
    key, fix = f"{check.key}.file", ("write the reference beside the config (file = \"golden/NAME.parquet\"), "
                                     "or add --force to write it there anyway.")
    try:
        path = inside(folder, check.options["file"])
    except OutsideFolder as exc:
        raise doc.error(f"--update-golden would write {check.options['file']!r} outside the "
                        f"config's folder: {exc}.", key, fix) from None
    if path.exists() and not is_reference(path):
        raise doc.error(f"--update-golden would replace {path}, which is not a golden reference "
                        "(no telecosim provenance).", key, fix)


def build_hash(fmu: Path) -> str | None:
    """The hash of the sources an FMU was built from (``sources/build.hash``), if it has one."""
    try:
        with zipfile.ZipFile(fmu) as archive:
            return archive.read("sources/build.hash").decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def provenance(result) -> dict:
    """What made a run: config hash, engine, step, and per instance its FMU and hashes."""
    summary = result.summary
    fmus = {}
    for name, comp in result.system.components.items():
        fmus[name] = {"fmu": comp.fmu, "sha256": summary["fmus"][name]["sha256"],
                      "build_hash": build_hash(comp.path)}
    return {"config_sha256": summary["config_sha256"], "config": config_values(result.system.doc.data),
            "engine": summary["engine"], "step": summary["step"], "fmus": fmus}


def config_values(data: dict, prefix: str = "") -> dict:
    """The effective config as ``{dotted key: value}``, without ``[checks]`` (what
    :func:`orchestrator.simulation.config_hash` hashes), so that a mismatch names the keys that
    changed."""
    out = {}
    for key, value in data.items():
        if not prefix and key == "checks":
            continue
        if isinstance(value, dict):
            out.update(config_values(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = json.loads(json.dumps(value, default=str))
    return out


def _config_changes(old, new: dict) -> str:
    """What changed between two :func:`config_values` (``key: old -> new``), or why it is not
    known (a reference written before the keys were recorded)."""
    if not isinstance(old, dict):
        return ("config changed (its SHA-256 differs from the reference's, which records no keys: "
                "write the reference again with --update-golden to have them named)")
    gone = object()

    def text(value):
        return "(none)" if value is gone else json.dumps(value)

    changed = [f"{k}: {text(old.get(k, gone))} -> {text(new.get(k, gone))}" for k in sorted(set(old) | set(new))
               if text(old.get(k, gone)) != text(new.get(k, gone))]
    shown = "; ".join(changed[:10]) + (f"; and {len(changed) - 10} more" if len(changed) > 10 else "")
    return f"config changed: {shown or 'the same keys and values (its SHA-256 differs)'}"


def compared_signals(check, point) -> list:
    """The check's signals, else every signal the config records (not those other checks at
    the same point add)."""
    return list(check.options["signals"] or [".".join(s) for s in point.record])


def write_reference(path: Path, times, columns: dict, meta: dict) -> None:
    """Write ``time`` and ``columns`` (name -> samples) with the provenance ``meta``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    names = ["time"] + list(columns)
    table = np.column_stack([times] + [columns[n] for n in columns])
    if path.suffix == ".csv":
        with path.open("w", encoding="utf-8") as stream:
            stream.write(CSV_PREFIX + json.dumps(meta, sort_keys=True) + "\n")
            np.savetxt(stream, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema([pa.field(n, pa.float64()) for n in names],
                       metadata={META_KEY: json.dumps(meta, sort_keys=True)})
    arrow = pa.Table.from_arrays([pa.array(table[:, k]) for k in range(len(names))], schema=schema)
    pq.write_table(arrow, path, compression="zstd")


def read_reference(path: Path) -> tuple:
    """``(columns, meta)``: ``{name: samples}`` (with ``time``) and the provenance (None when
    the file records none)."""
    import pandas as pd

    meta = None
    try:
        if path.suffix == ".csv":
            with path.open(encoding="utf-8") as stream:
                first = stream.readline()
            if first.startswith(CSV_PREFIX):
                meta = json.loads(first[len(CSV_PREFIX):])
            frame = pd.read_csv(path, skiprows=1 if meta is not None else 0)
        else:
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            stored = table.schema.metadata or {}
            if META_KEY.encode() in stored:
                meta = json.loads(stored[META_KEY.encode()])
            elif b"telecosim" in stored:  # results.parquet of `telecosim run`: its summary
                summary = json.loads(stored[b"telecosim"])
                meta = {"config_sha256": summary.get("config_sha256"), "engine": summary.get("engine"),
                        "fmus": {k: {"sha256": v.get("sha256")} for k, v in summary.get("fmus", {}).items()}}
            frame = table.to_pandas()
    except (OSError, ValueError, json.JSONDecodeError) as exc:
        raise EvaluationError(f"cannot read the reference {path}: {exc}") from None
    if "time" not in frame.columns:
        raise EvaluationError(f"the reference {path} has no time column (columns: "
                              f"{', '.join(map(str, frame.columns))})")
    return {str(c): frame[c].to_numpy(dtype=float) for c in frame.columns}, meta


def diagnosis(reference: dict | None, now: dict) -> list:
    """Why a run may differ from its reference, from the two provenances (a list of causes)."""
    if reference is None:
        return ["the reference records no provenance (not written by --update-golden): the cause "
                "is unknown"]
    causes = []
    if reference.get("config_sha256") != now["config_sha256"]:
        causes.append(_config_changes(reference.get("config"), now["config"]))
    models = []
    old, new = reference.get("fmus", {}), now["fmus"]
    for name in sorted(set(old) | set(new)):
        a, b = old.get(name), new.get(name)
        if a is None or b is None:
            models.append(f"instance {name!r} {'added' if a is None else 'removed'}")
        elif a.get("sha256") != b["sha256"]:
            if a.get("build_hash") and a.get("build_hash") == b["build_hash"]:
                models.append(f"{name!r}: FMU rebuilt from the same sources (its binary differs: "
                              "compiler or platform)")
            else:
                models.append(f"{name!r}: FMU {b['fmu']} differs from the reference's"
                              + (" (its sources changed)" if a.get("build_hash") and b["build_hash"] else ""))
    if models:
        causes.append("model changed: " + "; ".join(models))
    if reference.get("engine") and reference["engine"] != now["engine"]:
        causes.append(f"engine {now['engine']} instead of {reference['engine']}")
    return causes


def golden(check, point) -> dict:
    """Compare the point's run with the check's reference, or (``update_golden``) write it."""
    o = check.options
    path = reference_path(check, point.doc)
    result = point.run()
    if result.error is not None:
        end = result.times[-1] if len(result.times) else point.system.start
        message = f"the run failed at t = {end:g} s: {result.summary['error']}"
        if point.update_golden:
            raise EvaluationError(f"{message}; no reference written")
        return judged(math.inf, -math.inf, "run failed", [message], passed=False)
    signals = compared_signals(check, point)
    now = provenance(result)
    if point.update_golden:
        write_reference(path, result.times, {n: result[n] for n in signals}, now)
        return measurement("pass", 0.0, 1.0, f"reference written: {len(result.times)} rows, "
                           f"{len(signals)} signals", [f"wrote {path}"])
    if not path.is_file():
        raise EvaluationError(f"no reference file {path}: write it with `telecosim check "
                              "--update-golden` (and commit it)")
    columns, meta = read_reference(path)
    causes = diagnosis(meta, now)
    notes = [f"reference {path}"]
    missing = [n for n in signals if n not in columns]
    if missing:
        return judged(math.inf, -math.inf, f"{len(missing)} signal(s) not in the reference",
                      notes + [f"missing: {', '.join(missing)}; the reference has "
                               f"{', '.join(c for c in columns if c != 'time')}"] + causes)
    times, ref_times = result.times, columns["time"]
    if len(times) != len(ref_times) or np.any(np.abs(times - ref_times) > TIME_TOLERANCE
                                              * np.maximum(1.0, np.abs(ref_times))):
        span = lambda t: f"{len(t)} points, {t[0]:g}..{t[-1]:g} s" if len(t) else "no points"  # noqa: E731
        return judged(math.inf, -math.inf, "time points differ from the reference's",
                      notes + [f"run: {span(times)}; reference: {span(ref_times)}"] + causes)
    worst = (0.0, None, None, 0.0)  # ratio, signal, index, deviation
    for name in signals:
        limits = o["tolerance"].get(name, {})
        atol, rtol = limits.get("atol", o["atol"]), limits.get("rtol", o["rtol"])
        x, ref = result[name], columns[name]
        deviation = np.abs(x - ref)
        allowed = atol + rtol * np.abs(ref)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(allowed > 0, deviation / allowed, np.where(deviation > 0, np.inf, 0.0))
        same = (x == ref) | (np.isnan(x) & np.isnan(ref))   # equal, also inf or NaN alike
        ratio = np.where(same, 0.0, np.where(np.isnan(ratio), np.inf, ratio))
        k = int(np.argmax(ratio))
        if ratio[k] > worst[0] or worst[1] is None:
            worst = (float(ratio[k]), name, k, float(deviation[k]))
    ratio, name, k, deviation = worst
    if ratio == 0.0:
        text = f"identical to the reference ({len(signals)} signals, {len(times)} points)"
    else:
        text = (f"worst {name} at t = {times[k]:g} s: |x - ref| = {deviation:.3g}, "
                f"{ratio:.3g} x its tolerance")
    passed = ratio <= 1.0
    if passed and causes:
        notes.append("the traces match, though: " + "; ".join(causes))
    elif not passed:
        notes.append("cause: " + ("; ".join(causes) if causes else "neither the config nor the "
                                  "FMUs changed (the engine, the platform or an FMU that is not "
                                  "deterministic)"))
    return judged(ratio, 1.0 - ratio, text, notes, passed=passed)
