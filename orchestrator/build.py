"""Compile the C components into FMI 2.0 co-simulation FMUs in
:func:`orchestrator.paths.fmus_dir` (``fmus/`` of a checkout).

An FMU is built from its component's folder, the runtime and the shared files its spec lists
under ``[model] common`` (all in ``components/common``), and nothing else: those are the files
of its ``sources/`` folder. It is rebuilt only when one of its inputs changed: those files,
the spec generator, the FMI headers, or the compiler flags. The hash of those inputs is stored
inside the FMU (``sources/build.hash``) so a fresh checkout with up-to-date FMUs does not
rebuild. The SHA-256 of the compiled library is stored too
(``sources/binary.sha256``): an FMU whose binary no longer matches it (a truncated or damaged
file) is out of date, and :class:`orchestrator.fmu.Fmu` refuses to load it when asked to
verify (``verify=True``, as the co-simulation does for the shipped components).

:func:`build_fmu` builds any folder laid out like a component (``spec.toml``, ``model.c``),
e.g. the test-only FMUs of ``tests/fmus``; ``runtime=False`` leaves out
``components/common`` for a model that implements the FMI functions itself.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import fmpy

from .paths import COMPONENTS_DIR, fmus_dir
from .spec import SpecError, c_header, component_names, load_spec, model_description

COMMON_DIR = COMPONENTS_DIR / "common"
RUNTIME = ("runtime", "runtime_internal", "fmu_state")
"""The shared files every FMU is built from (names in ``components/common`` without suffix)."""
FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"
# -Wl,-z,defs: a shared file missing from a spec's [model] common fails the link, not the loading
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wl,-z,defs", "-fvisibility=hidden",
          "-Wall", "-Wextra", "-Werror", "-D_POSIX_C_SOURCE=200809L"]
FMI_HEADER_FILES = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
SANITIZE = "TELECOSIM_SANITIZE"
"""Environment variable: when set (not empty, not ``0``), every C build (the FMUs, the compiled
master, the system FMU) adds :data:`SANITIZE_FLAGS` (docs/ci.md, "Sanitizers"); the flags are
part of each build's hash, so such a build never passes for an ordinary one. Use it with
``TELECOSIM_CACHE_DIR`` (a folder of its own)."""
SANITIZE_FLAGS = ["-fsanitize=address,undefined", "-fno-sanitize-recover=undefined",
                  "-fno-omit-frame-pointer", "-g"]
#: Where in an FMU the build keeps the hash of its sources and of its compiled library.
BUILD_HASH, BINARY_HASH = "sources/build.hash", "sources/binary.sha256"


class BuildError(Exception):
    """A component failed to compile (the message holds gcc's output)."""


@dataclass
class BuildResult:
    name: str
    fmu: Path
    rebuilt: bool


def compiler_flags(flags: list[str]) -> list[str]:
    """``flags``, with :data:`SANITIZE_FLAGS` when :data:`SANITIZE` is set."""
    if os.environ.get(SANITIZE, "") not in ("", "0"):
        return [*flags, *SANITIZE_FLAGS]
    return list(flags)


def _sources(folder: Path) -> list[Path]:
    return [p for p in sorted(folder.rglob("*")) if p.is_file()]


def _common_sources(folder: Path) -> list[Path]:
    """The files of ``components/common`` the component in ``folder`` is built from: the
    runtime and the names its spec lists under ``[model] common``, each as its ``.c`` and ``.h``."""
    spec = load_spec(folder / "spec.toml")
    files = []
    for stem in RUNTIME + tuple(s for s in spec.common if s not in RUNTIME):
        found = [COMMON_DIR / f"{stem}{suffix}" for suffix in (".c", ".h")]
        found = [path for path in found if path.is_file()]
        if not found:
            raise SpecError(f"{spec.path}: [model] common lists {stem!r}, but {COMMON_DIR} "
                            f"has no {stem}.c or {stem}.h")
        files += found
    return files


def source_hash(name, runtime: bool = True) -> str:
    """Hash of everything an FMU is built from (``name``: a component, or a component folder)."""
    folder = Path(name) if isinstance(name, Path) else COMPONENTS_DIR / name
    digest = hashlib.sha256()
    generator = Path(__file__).parent / "spec.py"
    common = _common_sources(folder) if runtime else []
    referenced = load_spec(folder / "spec.toml").parameters_of
    specs = [COMPONENTS_DIR / referenced / "spec.toml"] if referenced else []  # [model] parameters_of
    for path in _sources(folder) + common + specs + [generator, Path(__file__)]:
        label = (path.relative_to(COMPONENTS_DIR) if path.is_relative_to(COMPONENTS_DIR)
                 else path.relative_to(folder.parent) if path.is_relative_to(folder) else path.name)
        digest.update(str(label).encode())  # the same in a checkout and an installed wheel
        digest.update(path.read_bytes())
    for header in FMI_HEADER_FILES:  # compiled in too (they come with fmpy)
        digest.update(header.encode())
        digest.update((FMI_HEADERS / header).read_bytes())
    digest.update(" ".join(compiler_flags(CFLAGS)).encode())
    return digest.hexdigest()


def fmu_path(name: str) -> Path:
    return fmus_dir() / f"{name}.fmu"


def binary_name(name: str) -> str:
    """The path of a component's library inside its FMU."""
    return f"binaries/linux64/{name}.so"


def is_up_to_date(name: str, target: Path | None = None, folder: Path | None = None,
                  runtime: bool = True) -> bool:
    """True when the FMU (default ``fmus/<name>.fmu``) was built from the current sources and
    its binary still has the hash recorded at build time (a damaged FMU is out of date)."""
    path = target or fmu_path(name)
    if not path.is_file():
        return False
    try:
        with zipfile.ZipFile(path) as archive:
            if archive.read(BUILD_HASH).decode() != source_hash(folder or name, runtime):
                return False
            binary = hashlib.sha256(archive.read(binary_name(name))).hexdigest()
            return archive.read(BINARY_HASH).decode() == binary
    except (KeyError, zipfile.BadZipFile, OSError, EOFError, zlib.error):
        return False


def build_component(name: str, force: bool = False) -> BuildResult:
    """Build one component into ``fmus/<name>.fmu`` (skipped when up to date)."""
    return build_fmu(COMPONENTS_DIR / name, fmu_path(name), force)


def build_fmu(folder: Path, target: Path, force: bool = False, runtime: bool = True) -> BuildResult:
    """Build the component in ``folder`` (``spec.toml``, C sources, optional ``resources/``)
    into the FMU ``target`` (skipped when up to date).

    Parameters
    ----------
    folder : Path
        The component's folder; the FMU's model name is its spec's.
    target : Path
        The ``.fmu`` file to write (atomically: written under another name, then renamed).
    force : bool
        Rebuild even when up to date.
    runtime : bool
        Compile in the shared runtime ``components/common`` (False: the model's C files
        implement the FMI 2.0 functions themselves).

    Raises
    ------
    BuildError
        When gcc fails.
    """
    folder, target = Path(folder), Path(target)
    spec = load_spec(folder / "spec.toml")
    name = spec.name
    if not force and is_up_to_date(name, target, folder, runtime):
        return BuildResult(name, target, False)
    with tempfile.TemporaryDirectory(prefix=f"telecosim-{name}-") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        src.mkdir()
        common = _common_sources(folder) if runtime else []
        for path in common + [p for p in _sources(folder) if p.suffix in (".c", ".h")]:
            shutil.copy2(path, src / path.name)
        for header in FMI_HEADER_FILES:
            shutil.copy2(FMI_HEADERS / header, src / header)
        (src / "vr.h").write_text(c_header(spec))
        (src / "spec.toml").write_text(spec.path.read_text())
        c_files = sorted(p.name for p in src.glob("*.c"))
        flags = compiler_flags(CFLAGS)
        user_flags = [f for f in flags if f != "-Werror"]  # another gcc may warn about more
        (src / "build.sh").write_text(
            "#!/bin/sh\n# Rebuild the shared library of this FMU from its sources (Linux, gcc).\n"
            f"cd \"$(dirname \"$0\")\" && gcc {' '.join(user_flags)} -I. -o {name}.so {' '.join(c_files)} -lm\n")
        (src / "build.hash").write_text(source_hash(folder, runtime))
        binary = tmp / binary_name(name)
        binary.parent.mkdir(parents=True)
        command = ["gcc", *flags, f"-I{src}", "-o", str(binary), *[str(src / f) for f in c_files], "-lm"]
        result = run_compiler(command)
        if result.returncode != 0:
            raise BuildError(f"gcc failed for component {name} ({folder}). Fix: correct its C "
                             f"sources; gcc says:\n{result.stderr}")
        (src / "binary.sha256").write_text(hashlib.sha256(binary.read_bytes()).hexdigest())
        (tmp / "modelDescription.xml").write_text(model_description(spec, c_files))
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, partial = tempfile.mkstemp(prefix=f"{name}-", suffix=".fmu.part", dir=target.parent)
        os.close(fd)  # a name of its own: two processes building at once both end complete
        try:
            os.chmod(partial, 0o644)  # mkstemp makes it private
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
                archive.write(tmp / "modelDescription.xml", "modelDescription.xml")
                archive.write(binary, binary_name(name))
                for path in sorted(src.iterdir()):
                    archive.write(path, f"sources/{path.name}")
                resources = folder / "resources"
                for path in sorted(resources.rglob("*")) if resources.is_dir() else []:
                    if path.is_file():
                        archive.write(path, f"resources/{path.relative_to(resources)}")
            os.replace(partial, target)
        finally:
            if os.path.exists(partial):
                os.unlink(partial)
    return BuildResult(name, target, True)


def run_compiler(command: list[str]) -> subprocess.CompletedProcess:
    """Run gcc (``command``); a missing compiler is a :class:`BuildError`."""
    try:
        return subprocess.run(command, capture_output=True, text=True)
    except FileNotFoundError:
        raise BuildError(f"{command[0]} was not found. Fix: install a C compiler (gcc) to build "
                         "the FMUs and the compiled master.") from None


def build_all(names: list[str] | None = None, force: bool = False) -> list[BuildResult]:
    """Build the named components (all by default); only what changed is recompiled."""
    return [build_component(name, force) for name in (names or component_names())]
