"""The JSON records of ``telecosim analyze`` and ``telecosim optimize``."""

from __future__ import annotations

import json
from pathlib import Path


def write_json(path: Path, data: dict) -> None:
    """``data`` as indented JSON at ``path`` (its folder created)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")


def write_optimum(out_dir: Path, name: str, result: dict) -> Path:
    """``optimum_<name>.json`` (one per class and certificate, so that optimisations into one
    folder keep each other's) and ``optimum.json``, a copy of the latest; returns the first."""
    path = out_dir / f"optimum_{name}.json"
    write_json(path, result)
    write_json(out_dir / "optimum.json", result)
    return path
