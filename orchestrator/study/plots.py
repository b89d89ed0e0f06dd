"""Plots of a study's results: heat maps over two parameters, lines over one.

``[[plot]]`` tables of a study config::

    [[plot]]
    kind = "heatmap"                  # or "line"
    file = "fig7_D_nonneg.png"        # in the output directory
    x = "b"                           # parameter names
    y = "k"
    value = "J_diagonal_nonneg - J_symmetric_nonneg"   # expression over store columns
    where = "design == 'wave'"        # optional row filter (a condition), e.g. to fix other axes
    title = "..."
    label = "D"                       # colour-bar label
    unit = "(N s/m)^2 rad/s"
    norm = "diverging"                # linear (default) | diverging (centred on 0) | log

    [[plot]]
    kind = "line"
    file = "eye_J_vs_T.png"
    x = "T"
    y = ["J_diagonal_signed", "J_symmetric_signed"]     # expressions, one line each
    labels = ["diagonal B", "symmetric B"]
    group = "design"                  # optional: one line per value of this column (and y)
    label = "J*"; unit = "..."; logy = true

Expressions are data (:mod:`orchestrator.study.expressions`: column names, numbers, arithmetic,
comparisons, and/or/not and a few functions; nothing that reaches Python), checked when the
study is read and evaluated on the successful rows; a point that failed or is missing leaves a
grey cell (heat map) or a gap (line).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..paths import OutsideFolder, inside
from .expressions import ExpressionError, evaluate, parse


@dataclass
class HeatMap:
    """The data of one heat map: ``z[i, j]`` at ``y[i]``, ``x[j]`` (NaN where no result)."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray


#: What each plot kind needs besides ``x`` (a parameter name).
REQUIRED = {"heatmap": ("y", "value"), "line": ("y",)}
#: The keys a plot of each kind may hold (a misspelt key, ``lable``, is an error).
COMMON_KEYS = ("kind", "file", "x", "y", "where", "title", "label", "unit")
KEYS = {"heatmap": COMMON_KEYS + ("value", "norm"), "line": COMMON_KEYS + ("labels", "group", "logy")}
NORMS = ("linear", "diverging", "log")
#: File types matplotlib writes that a plot's ``file`` may end in.
SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def check(study) -> None:
    """Validate every ``[[plot]]`` as far as it can be without results (kind, keys, file, norm,
    parameter names, the types of the texts), so that a mistake is told before the study
    computes.

    Raises
    ------
    ConfigError
        Naming the study file, the plot (``plot[i].key``) and the fix.
    """
    doc = study.document
    for index, spec in enumerate(study.plots):
        at = f"plot[{index}]"
        kind = spec.get("kind", "heatmap")
        if not isinstance(kind, str) or kind not in REQUIRED:
            raise doc.error(f"plot {index + 1}: kind must be heatmap or line, got {kind!r}.",
                            f"{at}.kind", 'write kind = "heatmap" (or "line").')
        doc.check_keys(at, spec, KEYS[kind])
        missing = [key for key in ("x",) + REQUIRED[kind] if key not in spec]
        if missing:
            raise doc.error(f"plot {index + 1} ({kind}) has no {missing[0]!r}.", at,
                            "see docs/studies.md for the keys of a plot.")
        file = spec.get("file", f"plot{index + 1}.png")
        if not isinstance(file, str) or not file.lower().endswith(SUFFIXES) or Path(file).is_absolute():
            raise doc.error(f"plot {index + 1}: file must be a relative file name ending in "
                            f"{', '.join(SUFFIXES)}, got {file!r}.", f"{at}.file",
                            'write file = "my_plot.png" (it is written into the output directory).')
        _inside(study, spec, study.path.parent, file)  # (drawing checks it in the output directory)
        if spec.get("norm", "linear") not in NORMS:
            raise doc.error(f"plot {index + 1}: norm must be one of {', '.join(NORMS)}, got "
                            f"{spec['norm']!r}.", f"{at}.norm", 'write norm = "diverging".')
        texts = ["where", "title", "label", "unit", "group"] + (["value", "y"] if kind == "heatmap" else [])
        lists = {"y": spec.get("y"), "labels": spec.get("labels")} if kind == "line" else {}
        for key in texts:
            if key in spec and not isinstance(spec[key], str):
                raise doc.error(f"plot {index + 1}: {key} must be a string, got {spec[key]!r}.",
                                f"{at}.{key}", f'write {key} = "..." in quotes.')
        for key, value in lists.items():
            if value is not None and not (isinstance(value, str) or (
                    isinstance(value, list) and value and all(isinstance(v, str) for v in value))):
                raise doc.error(f"plot {index + 1}: {key} must be a string or a list of strings, "
                                f"got {value!r}.", f"{at}.{key}", f'write {key} = ["..."].')
        if kind == "line" and "labels" in spec:
            y = spec["y"] if isinstance(spec["y"], list) else [spec["y"]]
            labels = spec["labels"] if isinstance(spec["labels"], list) else [spec["labels"]]
            if len(labels) != len(y):
                raise doc.error(f"plot {index + 1}: {len(labels)} labels for {len(y)} lines.",
                                f"{at}.labels", "give one label per expression of y.")
        if "logy" in spec and not isinstance(spec["logy"], bool):
            raise doc.error(f"plot {index + 1}: logy must be true or false, got {spec['logy']!r}.",
                            f"{at}.logy", "write logy = true.")
        expressions = ([("where", spec.get("where"))] if spec.get("where") else []) + (
            [("value", spec["value"])] if kind == "heatmap" else
            [("y", text) for text in (spec["y"] if isinstance(spec["y"], list) else [spec["y"]])])
        for key, text in expressions:
            _parsed(study, spec, key, text)
        _parameter(study, spec, "x")
        if kind == "heatmap":
            _parameter(study, spec, "y")


def make_plots(study, frame, out) -> list:
    """Draw every ``[[plot]]`` of ``study`` from the store's ``frame`` into ``out``.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ConfigError
        When a plot names an unknown parameter or its expression cannot be evaluated.
    """
    import matplotlib

    matplotlib.use("Agg")
    check(study)
    written = []
    for index, spec in enumerate(study.plots):
        draw = {"heatmap": _draw_heatmap, "line": _draw_line}[spec.get("kind", "heatmap")]
        path = _inside(study, spec, Path(out), spec.get("file", f"plot{index + 1}.png"))
        draw(study, frame, spec, path)
        written.append(path)
    return written


def heatmap_data(study, frame, spec) -> HeatMap:
    """The full grid of one heat-map spec (every value of the x and y parameters)."""
    xp, yp = _parameter(study, spec, "x"), _parameter(study, spec, "y")
    rows = _rows(study, frame, spec)
    values = _evaluate(study, rows, spec, "value", spec["value"])
    z = np.full((len(yp.values), len(xp.values)), np.nan)
    xi = {v: j for j, v in enumerate(xp.values)}
    yi = {v: i for i, v in enumerate(yp.values)}
    if rows.duplicated([xp.name, yp.name]).any():
        others = [p.name for p in study.parameters if p.name not in (xp.name, yp.name)]
        raise study.document.error(f"plot {spec.get('file', '')!r}: several points per cell; fix "
                                   f"the other parameters ({', '.join(others)}) with `where`.",
                                   _key(study, spec, "where"), f"add e.g. where = \"{others[0]} == ...\".")
    for xv, yv, value in zip(rows[xp.name], rows[yp.name], values.to_numpy()):
        z[yi[yv], xi[xv]] = value
    return HeatMap(x=np.asarray(xp.values), y=np.asarray(yp.values), z=z)


def _draw_heatmap(study, frame, spec, path):
    import matplotlib.pyplot as plt
    from matplotlib import colors

    xp, yp = _parameter(study, spec, "x"), _parameter(study, spec, "y")
    data = heatmap_data(study, frame, spec)
    fig, ax = plt.subplots(figsize=(6.4, 5.0), constrained_layout=True)
    finite = data.z[np.isfinite(data.z)]
    norm_kind = spec.get("norm", "linear")
    cmap = plt.get_cmap("RdBu_r" if norm_kind == "diverging" else "viridis").with_extremes(bad="0.8")
    norm = None
    if finite.size and norm_kind == "diverging":
        span = max(abs(finite.min()), abs(finite.max())) or 1.0
        norm = colors.TwoSlopeNorm(vcenter=0.0, vmin=min(finite.min(), -span * 1e-3),
                                   vmax=max(finite.max(), span * 1e-3))
    elif finite.size and norm_kind == "log" and finite.min() > 0:
        norm = colors.LogNorm(vmin=finite.min(), vmax=finite.max())
    mesh = ax.pcolormesh(_edges(xp, data.x), _edges(yp, data.y), np.ma.masked_invalid(data.z),
                         cmap=cmap, norm=norm, shading="flat")
    _axis(ax.set_xlabel, ax.set_xscale, ax.set_xticks, xp)
    _axis(ax.set_ylabel, ax.set_yscale, ax.set_yticks, yp)
    bar = fig.colorbar(mesh, ax=ax)
    bar.set_label(_label(spec.get("label", spec["value"]), spec.get("unit", "")))
    missing = int(np.isnan(data.z).sum())
    title = spec.get("title", spec["value"])
    if finite.size and finite.min() == finite.max():
        title += f"\n(the same value {finite[0]:.6g} at every point)"
    if missing:
        title += f"\n({missing} of {data.z.size} points without a result: grey)"
    ax.set_title(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _draw_line(study, frame, spec, path):
    import matplotlib.pyplot as plt

    xp = _parameter(study, spec, "x")
    expressions = spec["y"] if isinstance(spec.get("y"), list) else [spec.get("y")]
    labels = spec.get("labels", expressions)
    rows = _rows(study, frame, spec)
    groups = [(None, rows)] if "group" not in spec else list(rows.groupby(spec["group"]))
    fig, ax = plt.subplots(figsize=(6.4, 4.4), constrained_layout=True)
    positive = False
    for group, part in groups:
        part = part.sort_values(xp.name)
        for expression, label in zip(expressions, labels):
            values = _evaluate(study, part, spec, "y", expression)
            name = label if group is None else f"{label}, {spec['group']} = {group}"
            ax.plot(np.asarray(part[xp.name], float) * xp.display_scale, values.to_numpy(),
                    marker=".", label=name)
            positive |= bool((values > 0).any())
    _axis(ax.set_xlabel, ax.set_xscale, None, xp)
    if spec.get("logy") and positive:
        ax.set_yscale("log")
    ax.set_ylabel(_label(spec.get("label", ", ".join(expressions)), spec.get("unit", "")))
    ax.set_title(spec.get("title", ""), fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _parameter(study, spec, axis):
    name = spec.get(axis)
    try:
        return study.parameter(name)
    except KeyError:
        names = [p.name for p in study.parameters]
        raise study.document.error(f"plot {spec.get('file', '')!r}: {axis} = {name!r} is not a "
                                   f"parameter of the study ({', '.join(names)}).", _key(study, spec, axis),
                                   f"use one of {', '.join(names)}.") from None


def _key(study, spec, key: str) -> str:
    """``plot[i].key`` of a plot spec (for the line of an error)."""
    index = next((i for i, other in enumerate(study.plots) if other is spec), None)
    return "plot" if index is None else f"plot[{index}].{key}"


def _inside(study, spec, folder: Path, file: str) -> Path:
    """The plot's ``file`` in ``folder``, which it may not leave."""
    try:
        return inside(folder, file)
    except OutsideFolder as exc:
        raise study.document.error(f"plot {spec.get('file', '')!r}: {exc} (the output directory).",
                                   _key(study, spec, "file"), 'write file = "my_plot.png" (or '
                                   '"figures/my_plot.png": a path inside the output directory).') from None


def _parsed(study, spec, key, text):
    """The tree of one of a plot's expressions; a form that is not allowed is a ConfigError."""
    try:
        return parse(text)
    except ExpressionError as exc:
        raise study.document.error(f"plot {spec.get('file', '')!r}: {key} = {text!r}: {exc}.",
                                   _key(study, spec, key), "write an expression of the store's "
                                   "columns, numbers, + - * / **, comparisons, and/or/not and "
                                   "functions such as log10(...), e.g. \"J_a - J_b\" or "
                                   "where = \"design == 'wave'\" (docs/studies.md).") from None


def _computed(study, rows, spec, key, text) -> np.ndarray:
    """An expression of a plot per row of ``rows``."""
    try:
        return evaluate(_parsed(study, spec, key, text), rows, len(rows))
    except ExpressionError as exc:
        columns = ", ".join(str(c) for c in rows.columns)
        raise study.document.error(f"plot {spec.get('file', '')!r}: cannot evaluate {key} = "
                                   f"{text!r}: {exc} (store columns: {columns}).",
                                   _key(study, spec, key), "use the store's columns.") from None


def _rows(study, frame, spec):
    rows = frame[frame["status"] == "ok"] if "status" in frame else frame
    if spec.get("where") and not rows.empty:
        mask = _computed(study, rows, spec, "where", spec["where"])
        if mask.dtype != bool:
            raise study.document.error(f"plot {spec.get('file', '')!r}: where = {spec['where']!r} "
                                       "is not a condition.", _key(study, spec, "where"),
                                       "write a comparison, e.g. where = \"design == 'wave'\".")
        rows = rows[mask]
    return rows


def _evaluate(study, rows, spec, key, expression):
    """``expression`` (the plot's ``key``) per row (a float Series with the rows' index)."""
    import pandas as pd

    if rows.empty:
        return pd.Series([], dtype=float)
    values = _computed(study, rows, spec, key, expression)
    try:
        return pd.Series(np.asarray(values, dtype=float), index=rows.index)
    except (TypeError, ValueError):
        raise study.document.error(f"plot {spec.get('file', '')!r}: {key} = {expression!r} is not "
                                   "a number per row.", _key(study, spec, key),
                                   "plot a numeric expression of the store's columns.") from None


def _edges(parameter, centres):
    """Cell edges around the axis values (geometric midpoints on a log axis)."""
    if not np.issubdtype(np.asarray(centres).dtype, np.number):
        return np.arange(len(centres) + 1) - 0.5
    c = np.asarray(centres, float) * parameter.display_scale
    if len(c) == 1:
        return np.array([c[0] * 0.9, c[0] * 1.1]) if parameter.log else np.array([c[0] - 0.5, c[0] + 0.5])
    if parameter.log:
        lc = np.log(c)
        mid = (lc[1:] + lc[:-1]) / 2
        return np.exp(np.concatenate([[2 * lc[0] - mid[0]], mid, [2 * lc[-1] - mid[-1]]]))
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _axis(set_label, set_scale, set_ticks, parameter):
    set_label(_label(parameter.label, parameter.display_unit))
    if parameter.log:
        set_scale("log")
    if set_ticks is not None and not np.issubdtype(np.asarray(parameter.values).dtype, np.number):
        set_ticks(range(len(parameter.values)), [str(v) for v in parameter.values])


def _label(text, unit):
    return f"{text} [{unit}]" if unit else text
