"""Compile ``engine.c`` (with ``engine.h``) into a shared library, cached in :func:`orchestrator.paths.engine_cache_dir`.

The library's file name carries a hash of its inputs (the C source, the compiler flags and
the FMI headers), so an edit of ``engine.c`` builds a new library on first use and a stale one
is never loaded. The build writes to a temporary file and renames it, so two processes that
build at once both end with a complete library.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import tempfile
from pathlib import Path

from ..build import FMI_HEADERS, BuildError, compiler_flags, run_compiler
from ..paths import engine_cache_dir

SOURCE = Path(__file__).with_name("engine.c")
HEADER = Path(__file__).with_name("engine.h")  # the tables and functions, shared with the system FMU
# -ffp-contract=off: no fused multiply-add, the arithmetic of the Python master (plan.py)
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-ffp-contract=off",
          "-Wall", "-Wextra", "-Werror"]
HEADERS = ("fmi2FunctionTypes.h", "fmi2TypesPlatform.h")


def library_path() -> Path:
    """Path of the library built from the current ``engine.c`` (it may not exist yet)."""
    digest = hashlib.sha256(SOURCE.read_bytes())
    digest.update(HEADER.read_bytes())
    digest.update(" ".join(compiler_flags(CFLAGS)).encode())
    for header in HEADERS:
        digest.update((FMI_HEADERS / header).read_bytes())
    return engine_cache_dir() / f"engine-{digest.hexdigest()[:16]}.so"


def build_engine(force: bool = False) -> tuple[Path, bool]:
    """Compile the engine unless the library for the current source exists.

    Returns
    -------
    path : Path
        The shared library.
    rebuilt : bool
        Whether it was compiled now.

    Raises
    ------
    BuildError
        When gcc fails (the message holds its output).
    """
    target = library_path()
    if target.is_file() and not force:
        return target, False
    cache = target.parent
    cache.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(prefix="engine-", suffix=".so.part", dir=cache)
    os.close(fd)
    command = ["gcc", *compiler_flags(CFLAGS), f"-I{HEADER.parent}", f"-I{FMI_HEADERS}", "-o", partial, str(SOURCE), "-lm"]
    try:
        result = run_compiler(command)
        if result.returncode != 0:
            raise BuildError(f"gcc failed for the compiled master {SOURCE}. Fix: use --engine "
                             f"python, or correct the source; gcc says:\n{result.stderr}")
        os.replace(partial, target)
    finally:
        if os.path.exists(partial):
            os.unlink(partial)
    for old in cache.glob("engine-*.so"):  # libraries of earlier sources
        if old != target:
            old.unlink(missing_ok=True)
    return target, True


_loaded: dict = {}


def load_engine() -> ctypes.CDLL:
    """The engine library, built first when needed and loaded once per process."""
    path, _ = build_engine()
    if path not in _loaded:
        _loaded[path] = ctypes.CDLL(str(path))
    return _loaded[path]
