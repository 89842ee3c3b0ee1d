"""A normal install works: the wheel carries the shipped defaults.

Builds the wheel from a copy of the files a build needs (pyproject.toml, README.md,
coaster_mj/, models/, tracks/), checks its contents against the source tree, installs it into
a throwaway virtual environment and runs commands of the installed copy from an unrelated
directory, with the defaults resolved inside site-packages. An editable install of the same
copy finds the defaults in the checkout. pip builds in an isolated environment, so it fetches
setuptools from PyPI (or its cache) once.

The throwaway environment sees exactly the packages of the environment running the tests
(:func:`_venv`): it is made without system site packages, and a ``.pth`` file names the
running environment's own site-packages directories, after the throwaway one's. So the wheel
is installed ``--no-deps`` (no download of the dependencies), whatever the base interpreter
of the machine holds; a venv made with system site packages would see the base interpreter's
packages instead, which a new machine does not have (tests/test_environment_guard.py forbids it).
"""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from support.environment import base_site_dirs

pytestmark = pytest.mark.slow     # the quick loop (-m "not slow") leaves this file out

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ("pyproject.toml", "README.md", "coaster_mj", "models", "tracks")


def _run(cmd, cwd, **kw) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}   # only what is installed counts
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, **kw)
    assert p.returncode == 0, f"{cmd}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p


def _source_copy(dest: Path) -> Path:
    dest.mkdir(parents=True)
    for name in SOURCE:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy(src, dest / name)
    return dest


def _running_site_dirs() -> list[str]:
    """The site-packages directories of the environment running the tests (purelib, platlib)."""
    paths = sysconfig.get_paths()
    return list(dict.fromkeys(str(Path(paths[k]).resolve()) for k in ("purelib", "platlib")))


def _venv(path: Path) -> Path:
    """A throwaway venv that sees its own site-packages, then the running environment's, and
    nothing of the base interpreter (no system site packages)."""
    _run([sys.executable, "-m", "venv", "--without-pip", path], cwd=path.parent)
    py = path / "bin" / "python"
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=path).stdout.strip())
    # plain path lines: the running environment's packages, but not its own .pth hooks (its
    # editable install of coaster_mj among them), so only the copy installed here is found
    (site / "zz_running_environment.pth").write_text("".join(d + "\n" for d in _running_site_dirs()))
    cfg = (path / "pyvenv.cfg").read_text()
    assert "include-system-site-packages = false" in cfg, cfg
    seen = json.loads(_run([py, "-c", "import json, sys; print(json.dumps(sys.path))"], cwd=path).stdout)
    assert not base_site_dirs() & {str(Path(p).resolve()) for p in seen if p}, "the throwaway venv sees the base interpreter"
    return path / "bin"


def _pip(bin_: Path, *args) -> list:
    """pip of the running environment, installing into the throwaway venv ``bin_``'s interpreter."""
    return [sys.executable, "-m", "pip", "--python", bin_ / "python", *args]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("wheel")
    src = _source_copy(base / "src")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", base / "dist", src], cwd=base,
         timeout=600)
    (whl,) = (base / "dist").glob("coaster_mj-*.whl")
    return whl


def _shipped_files() -> set[str]:
    return {str(p.relative_to(ROOT)) for d in ("models", "tracks") for p in (ROOT / d).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


def test_wheel_holds_the_code_and_every_shipped_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    code = {str(p.relative_to(ROOT)) for p in (ROOT / "coaster_mj").rglob("*.py")}
    assert code <= names, f"modules missing from the wheel: {sorted(code - names)}"
    shipped = {f"coaster_mj/_shipped/{f}" for f in _shipped_files()}
    assert shipped <= names, f"data missing from the wheel: {sorted(shipped - names)}"
    assert {"coaster_mj/_shipped/models/spinning_car.toml", "coaster_mj/_shipped/tracks/spinner/track.csv"} <= names
    ep = next(n for n in names if n.endswith("entry_points.txt"))
    assert "coaster-mj = coaster_mj.cli:run" in zipfile.ZipFile(wheel).read(ep).decode()


def test_packages_in_pyproject_are_those_of_the_source_tree():
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    tree = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "coaster_mj").rglob("__init__.py")}
    assert listed == tree | {"coaster_mj._shipped.models", "coaster_mj._shipped.tracks"}


def test_installed_wheel_runs_from_an_unrelated_directory(wheel, tmp_path):
    bin_ = _venv(tmp_path / "venv")
    _run(_pip(bin_, "install", "-q", "--no-deps", wheel), cwd=tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    site = (tmp_path / "venv").resolve()

    # the defaults resolve inside the installed package, not in the source tree
    p = _run([bin_ / "python", "-c", "import json, coaster_mj, coaster_mj.io as io; print(json.dumps("
              "[coaster_mj.__file__, str(io.shipped_dir('models')), str(io.shipped_dir('tracks'))]))"], cwd=elsewhere)
    for path in json.loads(p.stdout):
        assert Path(path).resolve().is_relative_to(site), path
    files = _run(_pip(bin_, "show", "-f", "coaster-mj"), cwd=elsewhere).stdout
    for f in ("coaster_mj/_shipped/models/friction.toml", "coaster_mj/_shipped/models/limits/en13814_base_case.toml",
              "coaster_mj/_shipped/tracks/spinner/track.csv"):
        assert f in files

    info = json.loads(_run([bin_ / "coaster-mj", "track", "info", "tracks/spinner", "--json"], cwd=elsewhere).stdout)
    shipped = json.loads((ROOT / "tracks" / "spinner" / "summary.json").read_text())
    assert abs(info["length_m"] - shipped["length_m"]) < 0.01 and info["closed"]    # the shipped track
    veh = json.loads(_run([bin_ / "coaster-mj", "model", "info", "--json"], cwd=elsewhere).stdout)
    assert Path(veh["vehicle"]).resolve().is_relative_to(site)
    _run([bin_ / "coaster-mj", "model", "build", "--out", "m"], cwd=elsewhere)
    assert (elsewhere / "m" / "model.xml").is_file()
    _run([bin_ / "coaster-mj", "pipeline", "--until", "model", "--configs", "1", "--no-replay", "--quiet"],
         cwd=elsewhere, timeout=600)
    top = json.loads((elsewhere / "out" / "summary.json").read_text())
    assert top["stage_status"] == {"track": "done", "model": "done", "report": "done"}


def test_editable_install_finds_the_checkout_defaults(tmp_path):
    src = _source_copy(tmp_path / "src")
    bin_ = _venv(tmp_path / "venv")
    _run(_pip(bin_, "install", "-q", "--no-deps", "-e", src), cwd=tmp_path, timeout=600)
    p = _run([bin_ / "python", "-c", "import json, coaster_mj, coaster_mj.io as io; print(json.dumps("
              "[coaster_mj.__file__, str(io.shipped_file('models/fatigue.toml'))]))"], cwd=tmp_path)
    mod, fatigue = map(Path, json.loads(p.stdout))
    assert mod.resolve() == (src / "coaster_mj" / "__init__.py").resolve()
    assert fatigue.resolve() == (src / "models" / "fatigue.toml").resolve() and fatigue.is_file()
