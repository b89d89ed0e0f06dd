"""telecosim installed from a wheel, outside the checkout: every import is declared, and the
wheel alone (component sources, configs, golden references and engine source as package data)
builds the FMUs into a user cache and runs the demo, a shipped config, its checks and a user's
config from any folder."""

import ast
import os
import site
import subprocess
import sys
import tomllib
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest
from packaging.requirements import Requirement

import orchestrator

pytestmark = pytest.mark.slow  # seconds per test: outside `pytest -m "not slow"` (docs/ci.md)

PACKAGE = Path(orchestrator.__file__).parent
ROOT = PACKAGE.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def third_party_imports() -> set:
    """Top-level names of the non-standard-library modules the package imports."""
    names = set()
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != "orchestrator"}


def test_every_import_is_a_declared_dependency():
    requirements = [Requirement(r) for r in PYPROJECT["project"]["dependencies"]]
    declared = {r.name.lower() for r in requirements} | {e for r in requirements for e in r.extras}
    owners = packages_distributions()
    optional = {"bokeh"}  # imported only to tell whether Dask's dashboard can be shown
    missing = {}
    for name in sorted(third_party_imports() - optional):
        dists = {d.lower() for d in owners.get(name, [name])}
        if not dists & declared:
            missing[name] = sorted(dists)
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"


def run(command, cwd, env, timeout=600):
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=timeout)
    assert result.returncode == 0, f"{command}: {result.stdout}\n{result.stderr}"
    return result.stdout + result.stderr


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh venv with telecosim installed from a wheel built now. Its dependencies are
    borrowed from the running environment (a .pth file) to keep the test fast; the wheel's
    own package comes first on the path."""
    tmp = tmp_path_factory.mktemp("install")
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp / "dist"),
         str(ROOT)], tmp, os.environ)
    wheel, = (tmp / "dist").glob("telecosim-*.whl")
    venv = tmp / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp, os.environ)
    python = venv / "bin" / "python"
    run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q",
         str(wheel)], tmp, os.environ)
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    Path(purelib, "borrowed.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("TELECOSIM_", "PYTHON"))}
    env |= {"HOME": str(tmp / "home"), "XDG_CACHE_HOME": str(tmp / "cache")}
    work = tmp / "work"
    work.mkdir()
    return venv, env, work, tmp


def test_the_wheel_is_used_not_the_checkout(installed):
    venv, env, work, _ = installed
    where = run([str(venv / "bin" / "python"), "-c", "import orchestrator.paths as p; "
                 "print(p.PACKAGE, p.checkout(), p.COMPONENTS_DIR, p.fmus_dir())"], work, env)
    package, checkout, components, fmus = where.split()
    assert str(venv) in package and checkout == "None"
    assert components.startswith(package) and components.endswith("data/components")
    assert fmus == str(Path(env["XDG_CACHE_HOME"]) / "telecosim" / "fmus")


def test_build_demo_and_configs_run_from_any_folder(installed):
    venv, env, work, tmp = installed
    telecosim = str(venv / "bin" / "telecosim")
    # the README's first command: the demo on a fresh cache, before any build (it builds what it runs)
    demo = run([telecosim, "demo"], work, env)
    assert "rel.err" in demo and (work / "out" / "demo" / "results.csv").is_file()
    assert "cosim: least-squares fit" in demo and "10000 steps of 0.001 s" in demo
    built = run([telecosim, "build"], work, env)
    cache = Path(env["XDG_CACHE_HOME"]) / "telecosim"
    assert str(cache / "fmus" / "EyeTissue.fmu") in built and (cache / "engine").is_dir()
    shipped = run([telecosim, "run", "configs/section5.toml", "--set", "simulation.stop=0.2",
                   "--no-plots"], work, env)
    assert "wrote results.csv" in shipped and (work / "out" / "section5" / "summary.json").is_file()
    checked = run([telecosim, "check", "configs/section5.toml", "--out", str(tmp / "checks")], work, env)
    assert "PASS  golden" in checked and (tmp / "checks" / "junit.xml").is_file()  # references shipped
    listed = run([telecosim, "configs"], work, env)
    assert "configs/eye_surgery.toml" in listed.split()
    run([telecosim, "configs", "--copy", "mine"], work, env)
    own = work / "mine" / "msd.toml"
    own.write_text(own.read_text().replace("stop = 5.0", "stop = 0.1", 1))
    result = run([telecosim, "run", str(own), "--out", str(tmp / "own"), "--no-plots"], tmp, env)
    assert "wrote results.csv" in result and (tmp / "own" / "results.csv").is_file()
