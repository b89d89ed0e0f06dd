"""Where telecosim's files live: what it ships, and where it writes what it builds.

Shipped (read-only)
    ``components/`` (the C sources and ``spec.toml`` of every FMU) and ``configs/`` (the
    paper's systems and studies). In a checkout they are the folders at the top of the
    repository; an installed wheel carries them as package data in ``orchestrator/data/``.
Built (user-writable)
    The FMUs (:func:`fmus_dir`) and the compiled master (:func:`engine_cache_dir`). In a
    checkout: ``fmus/`` and ``build/engine/`` of the repository. Installed:
    ``$XDG_CACHE_HOME/telecosim`` (default ``~/.cache/telecosim``) with ``fmus/`` and
    ``engine/``. ``TELECOSIM_CACHE_DIR`` moves both; ``TELECOSIM_FMU_DIR`` the FMUs alone.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
_BUNDLED = PACKAGE / "data"


def checkout() -> Path | None:
    """The repository root when the package runs from a source checkout, else None."""
    root = PACKAGE.parent
    if not _BUNDLED.is_dir() and (root / "components").is_dir() and (root / "pyproject.toml").is_file():
        return root
    return None


def _shipped(name: str) -> Path:
    root = checkout()
    return root / name if root else _BUNDLED / name


COMPONENTS_DIR = _shipped("components")
CONFIGS_DIR = _shipped("configs")


def cache_dir() -> Path:
    """Where built files go: ``TELECOSIM_CACHE_DIR``, else the checkout, else the user cache."""
    if os.environ.get("TELECOSIM_CACHE_DIR"):
        return Path(os.environ["TELECOSIM_CACHE_DIR"]).expanduser()
    root = checkout()
    if root:
        return root
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "telecosim"


def fmus_dir() -> Path:
    """The folder of the built FMUs (``TELECOSIM_FMU_DIR`` overrides)."""
    if os.environ.get("TELECOSIM_FMU_DIR"):
        return Path(os.environ["TELECOSIM_FMU_DIR"]).expanduser()
    return cache_dir() / "fmus"


def engine_cache_dir() -> Path:
    """The folder of the compiled master's shared library."""
    base = cache_dir()
    return base / "build" / "engine" if base == checkout() else base / "engine"


def shipped_configs() -> list[str]:
    """The shipped configs and studies, as paths relative to ``configs/``."""
    return sorted(p.relative_to(CONFIGS_DIR).as_posix() for p in CONFIGS_DIR.rglob("*.toml"))


def resolve_config(path) -> Path:
    """``path`` if it exists, else the shipped config it names (``configs/eye_surgery.toml``,
    ``eye_surgery.toml`` or ``eye_surgery``), else ``path`` unchanged (for the error)."""
    path = Path(path)
    if path.exists() or path.is_absolute():
        return path
    name = path.as_posix()
    name = name[len("configs/"):] if name.startswith("configs/") else name
    for candidate in (name, f"{name}.toml"):
        shipped = CONFIGS_DIR / candidate
        if shipped.is_file():
            return shipped
    return path


class OutsideFolder(ValueError):
    """A path that would leave the folder it must stay in (:func:`inside`)."""


def inside(folder, name) -> Path:
    """``folder / name``, where ``name`` (a path a file, an SSP or a study names) must stay
    inside ``folder``: relative, not empty, no ``..`` that climbs out of it, and no symbolic
    link (of what exists already) leading out.

    Every path telecosim derives from what a user or a file wrote goes through here: a plot's
    ``file``, a study's ``name``, an imported SSP's FMUs and annotated paths, a golden reference
    written by ``check --update-golden``.

    Raises
    ------
    OutsideFolder
        Saying why, e.g. ``'../x.png' leaves the folder``.
    """
    text = os.fspath(name)
    if not text or os.path.normpath(text) == ".":
        raise OutsideFolder(f"{text!r} names no file in the folder")
    if os.path.isabs(text):
        raise OutsideFolder(f"{text!r} is an absolute path, not one inside the folder")
    if os.path.normpath(text).split(os.sep)[0] == os.pardir:
        raise OutsideFolder(f"{text!r} leaves the folder (through '..')")
    folder = Path(folder)
    path = folder / text
    if not path.resolve().is_relative_to(folder.resolve()):
        raise OutsideFolder(f"{text!r} leads out of the folder (through a symbolic link)")
    return path
