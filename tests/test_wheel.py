"""The wheel stands alone: built offline, installed into a fresh venv, run outside the source tree.

Nothing is downloaded. The wheel is built with the build backend this interpreter already has
(``pip wheel --no-build-isolation --no-index``), from a copy of the source tree so no ``build/``
or ``*.egg-info`` lands in the checkout. The fresh venv is made with ``--system-site-packages``
plus a ``.pth`` file naming this interpreter's import path (when this interpreter is itself a
venv, ``--system-site-packages`` alone reaches only the base Python's packages), so the runtime
dependencies (numpy, pyproj, …) come from what is installed here. uavplan itself comes only
from the wheel: the checkout is left off that path, the venv's own site-packages is searched
first, and an editable install's import hook is never activated through a ``.pth`` path.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

from tests.helpers import MISSIONS, ROOT


# What a source checkout may hold that is not part of the project.
IGNORE = shutil.ignore_patterns(
    ".git",
    ".venv",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    ".hypothesis",
    "out",
    "uavplan-demo",
)
TIMEOUT_S = 120


def _unmet_build_requirements() -> list[str]:
    """The pyproject build requirements this interpreter does not satisfy (name and what is found)."""
    try:
        from packaging.requirements import Requirement
    except ImportError:  # pip always carries a copy
        from pip._vendor.packaging.requirements import Requirement
    requires = tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]["requires"]
    unmet = []
    for text in requires:
        req = Requirement(text)
        try:
            found = metadata.version(req.name)
        except metadata.PackageNotFoundError:
            unmet.append(f"{text} (not installed)")
            continue
        if not req.specifier.contains(found, prereleases=True):
            unmet.append(f"{text} (found {found})")
    return unmet


def _skip_unless_buildable_offline() -> None:
    try:
        import pip  # noqa: F401
    except ImportError:
        pytest.skip("building the wheel offline needs pip in this interpreter")
    unmet = _unmet_build_requirements()
    if unmet:
        pytest.skip(
            "building the wheel offline needs the build backend installed in this interpreter: "
            + ", ".join(unmet)
            + " (the [test] extra installs it: pip install -e '.[test]')"
        )


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT_S)
    assert out.returncode == 0, f"{' '.join(map(str, cmd))} exited {out.returncode}\n{out.stdout}\n{out.stderr}"
    return out


def test_wheel_installs_into_a_fresh_venv_and_validates_tiny(tmp_path):
    """The wheel holds py.typed and LICENSE, and its `uavplan validate missions/tiny.toml` exits 0 elsewhere."""
    _skip_unless_buildable_offline()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    env["PYTHONNOUSERSITE"] = "1"
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"

    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=IGNORE)
    dist = tmp_path / "dist"
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-w",
            str(dist),
            str(src),
        ],
        cwd=tmp_path,
        env=env,
    )
    (wheel,) = dist.glob("uavplan-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "uavplan/py.typed" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)

    venv_dir = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv_dir)], cwd=tmp_path)
    bindir = venv_dir / ("Scripts" if os.name == "nt" else "bin")
    py = bindir / ("python.exe" if os.name == "nt" else "python")
    venv_site = Path(
        _run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], cwd=tmp_path, env=env).stdout.strip()
    )
    parent_path = [p for p in sys.path if p and Path(p).is_dir() and Path(p).resolve() != ROOT]
    (venv_site / "_uavplan_test_parent_path.pth").write_text("\n".join(parent_path) + "\n")
    _run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", "--no-index", str(wheel)],
        cwd=tmp_path,
        env=env,
    )

    work = tmp_path / "elsewhere"
    (work / "missions").mkdir(parents=True)
    shutil.copy(MISSIONS / "tiny.toml", work / "missions" / "tiny.toml")
    uavplan = bindir / ("uavplan.exe" if os.name == "nt" else "uavplan")
    _run([str(uavplan), "validate", "missions/tiny.toml"], cwd=work, env=env)

    probe = _run(
        [
            str(py),
            "-c",
            "import importlib.metadata as m, pathlib, uavplan;"
            "pkg = pathlib.Path(uavplan.__file__).resolve().parent;"
            "print(pkg); print((pkg / 'py.typed').is_file());"
            "print(uavplan.__version__); print(m.version('uavplan'))",
        ],
        cwd=work,
        env=env,
    ).stdout.split("\n")
    pkg, typed, version, dist_version = probe[:4]
    assert Path(pkg).is_relative_to(venv_dir.resolve()), f"uavplan imported from {pkg}, not the fresh venv"
    assert typed == "True"
    assert version == dist_version  # one version number: the metadata is uavplan.__version__
    shown = _run([str(uavplan), "--version"], cwd=work, env=env).stdout.strip()
    assert shown == f"uavplan {version}"
