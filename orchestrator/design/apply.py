"""A copy of a config with a design in its scattering blocks (``telecosim optimize --apply``)."""

from __future__ import annotations

import os
from pathlib import Path

from ..config import ConfigError, apply_overrides
from ..optimization import MODE_PARAMETERS


def apply_design(config: Path, overrides, values: dict, target: Path) -> Path:
    """Copy ``config`` (with its ``--set`` overrides) to ``target`` with the block parameters
    ``values`` (:func:`orchestrator.optimization.design_values` of ``B`` and ``theta``, or e.g.
    ``{"mode": "wave", "b": b}``) in both scattering blocks, keeping the file's comments and
    layout; ``.fmu`` paths relative to ``config`` are rewritten relative to ``target``'s folder.
    The parameters the written mode ignores (``MODE_PARAMETERS``: ``b`` in generalized mode,
    ``b11`` .. ``theta`` in wave mode) are removed from both blocks."""
    import tomlkit

    doc = tomlkit.parse(config.read_text(encoding="utf-8"))
    apply_overrides(doc, overrides)
    for table in doc.get("components", {}).values():  # .fmu paths relative to the config:
        fmu = table.get("fmu")                         # relative to the copy now
        if isinstance(fmu, str) and fmu.endswith(".fmu") and not Path(fmu).is_absolute() \
                and (config.parent / fmu).is_file():
            table["fmu"] = os.path.relpath((config.parent / fmu).resolve(), target.parent.resolve())
    ignored = [key for mode, keys in MODE_PARAMETERS.items() if mode != values["mode"] for key in keys]
    for name in ("scattering_l", "scattering_r"):
        table = doc.get("components", {}).get(name)
        if table is None:
            raise ConfigError(f"has no [components.{name}] to apply the optimum to.", config,
                              f"components.{name}", None, f"add a [components.{name}] table.")
        for key in ignored:
            if key in table:
                del table[key]
        for key, value in values.items():
            item = tomlkit.item(value)
            item.comment("set by telecosim optimize --apply")
            table[key] = item
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(tomlkit.dumps(doc), encoding="utf-8")
    return target

