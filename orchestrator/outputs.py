"""What telecosim wrote into an output directory, so that it replaces its own files and no other.

A command that writes files of fixed names into a directory (``telecosim run``: results.csv,
summary.json, ...) records each in the directory's marker, :data:`MARKER` (JSON: file name ->
size and modification time in ns, as :func:`record` left them). Before it writes again,
:func:`refuse_foreign` lists the files of those names that the marker does not vouch for (not
recorded, or changed since: another size or time) and refuses to replace them without
``--force``: a user's own ``summary.json`` in ``--out``, or one they edited, is never
overwritten in silence. An export (an SSP package, a system FMU) is replaced only when it is
one of telecosim's (:func:`refuse_replacing_archive`).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from .config import ConfigError

MARKER = ".telecosim-outputs.json"


def _stamp(path: Path) -> list:
    status = path.stat()
    return [status.st_size, status.st_mtime_ns]


def _recorded(directory: Path) -> dict:
    try:
        recorded = json.loads((directory / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return recorded if isinstance(recorded, dict) else {}


def foreign(directory, names) -> list:
    """The files ``names`` in ``directory`` that exist and that telecosim's marker does not
    vouch for (it did not write them, or they changed since)."""
    directory = Path(directory)
    recorded = _recorded(directory)
    return [name for name in names if (directory / name).is_file()
            and recorded.get(name) != _stamp(directory / name)]


def refuse_foreign(directory, names, force: bool, source) -> None:
    """Refuse, before any work, to replace files of ``names`` in ``directory`` that telecosim
    did not write (:func:`foreign`), unless ``force``.

    Raises
    ------
    ConfigError
        Naming the files (``source``: the config whose command would write them).
    """
    found = [] if force else foreign(directory, names)
    if found:
        raise ConfigError(f"{Path(directory) / found[0]}"
                          + (f" (and {', '.join(found[1:])})" if found[1:] else "")
                          + " would be replaced, and telecosim did not write it (or it changed "
                          "since).", source, None, None,
                          "add --force to replace it, or give another --out directory.")


def record(directory, paths) -> None:
    """Note the files ``paths`` (just written into ``directory``) in its marker."""
    directory = Path(directory)
    recorded = _recorded(directory)
    recorded.update({Path(p).name: _stamp(Path(p)) for p in paths})
    with tempfile.NamedTemporaryFile("w", dir=directory, prefix=MARKER, delete=False,
                                     encoding="utf-8") as stream:  # (a new file, never a link)
        stream.write(json.dumps(recorded, indent=1, sort_keys=True) + "\n")
    os.replace(stream.name, directory / MARKER)


def refuse_replacing_archive(path, member: str, marker: bytes, force: bool, source) -> None:
    """Refuse to replace the file ``path`` (an export's target) unless it is an archive
    telecosim wrote: a zip holding ``member`` whose bytes contain ``marker``; or ``force``.

    Raises
    ------
    ConfigError
        Naming ``path`` and ``--force``.
    """
    import zipfile

    path = Path(path)
    if force or not (path.exists() or path.is_symlink()):
        return
    try:
        with zipfile.ZipFile(path) as archive:
            ours = marker in archive.read(member)
    except (OSError, KeyError, zipfile.BadZipFile):
        ours = False
    if not ours:
        raise ConfigError(f"{path} exists and telecosim did not write it: the export would replace "
                          "it.", source, None, None, "add --force to replace it, or give another "
                          "file with -o.")
