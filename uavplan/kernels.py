"""Whether the planners use their compiled kernels (``uavplan._kernels``, numba) or the numpy code.

The numpy code is the reference; the kernels compute the same numbers bit for bit
(tests/test_kernels.py) in a fraction of the time, and are used by default. The environment
variable ``UAVPLAN_KERNELS`` chooses (read at the first call):

* unset or ``auto``: the kernels, once the process has planned for ``LOAD_AFTER_S`` with the
  numpy code. Loading them from numba's cache costs about 0.75 s per process (measured on the
  2-core machine of benchmarks/RESULTS-aciga.md, "Small problems"), more than they save on a
  small problem: ``uavplan route missions/paper-15.toml`` plans in less than that and never
  loads them, while a larger plan switches after that long and keeps nearly all of their
  speed-up (the rent-or-buy rule: at most the load cost is spent before buying). The results
  are the same bit for bit either way. A library call compiles them at that point if numba's
  on-disk cache does not hold them yet (some seconds, once per install); the planning commands
  (``uavplan plan``, ``replan``, ``route``, ``watch``) never wait for that: until the kernels are
  compiled they run the numpy code and compile the kernels in a background process
  (``python -m uavplan.planning.compile_kernels``, at the lowest priority), so the first plan after an install
  is no slower than before and the next ones are faster (``for_command``);
* ``1``: the kernels, compiled in this process if need be;
* ``0``: the numpy code.

Without numba the numpy code runs whatever the variable says. Problems with more than
``MAX_NODES`` nodes run the numpy code.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType
from typing import Callable, Iterator

ENV = "UAVPLAN_KERNELS"
# The kernels sum over a UAV's nodes as numpy does for up to 128 terms (one pairwise block);
# problems with more nodes run the numpy code.
MAX_NODES = 128
# In ``auto`` mode the kernels are loaded once the process has been planning this long (seconds since
# its first call of ``get``): about what loading them from numba's cache costs on a 2-core machine.
LOAD_AFTER_S = 0.75
# A background compilation that has not finished after this long is taken for dead.
WARM_STALE_S = 900.0

_loaded: list[ModuleType | None] = []
_first_call: list[float] = []  # perf_counter() of the process's first ``get`` (auto mode)


def _mode() -> str:
    return os.environ.get(ENV, "auto").strip().lower() or "auto"


def _import() -> ModuleType | None:
    try:
        from uavplan import _kernels
    except ImportError:  # numba not installed: the numpy code
        return None
    return _kernels


def get(m: int) -> ModuleType | None:
    """The kernel module for a problem of ``m`` nodes, or None when the numpy code is to run."""
    if m > MAX_NODES:
        return None
    if not _loaded:
        mode = _mode()
        if mode == "auto":
            now = time.perf_counter()
            if not _first_call:
                _first_call.append(now)
            if now - _first_call[0] < LOAD_AFTER_S:
                return None  # not worth loading yet: the numpy code, same numbers
        _loaded.append(None if mode == "0" else _import())
    return _loaded[0]


def preload() -> None:
    """In ``auto`` mode, load the kernels now if numba's cache holds them: for a caller about to run many planner
    runs or to start worker processes, which then inherit them (forked) instead of each paying the load after
    its own ``LOAD_AFTER_S`` of numpy code. (paper-43, two workers: 6.4 s with the lazy rule alone, 4.6 s
    with the kernels from the start.)"""
    if not _loaded and _mode() == "auto" and compiled():
        _loaded.append(_import())


def set_enabled(on: bool) -> None:
    """Use the kernels (when numba is there) or the numpy code from now on (tests compare both)."""
    _loaded[:] = [_import() if on else None]


@contextmanager
def forced(on: bool) -> Iterator[None]:
    """``set_enabled(on)`` for the duration of a ``with`` block."""
    saved = list(_loaded)
    set_enabled(on)
    try:
        yield
    finally:
        _loaded[:] = saved


# --------------------------------------------------------------------------- compiled or not


def _source() -> Path:
    spec = importlib.util.find_spec("uavplan._kernels")
    assert spec is not None and spec.origin is not None
    return Path(spec.origin)


def _marker() -> Path | None:
    """The file that says numba's cache holds the kernels compiled from this very source (its path,
    size and time stamp, as numba keys its cache) by this numba and Python; None without numba."""
    try:
        from importlib.metadata import version

        nb = version("numba")
    except Exception:  # not installed
        return None
    src = _source()
    st = src.stat()
    # Not the interpreter's path: a venv's bin/python and bin/python3 (the console scripts' one) are
    # the same interpreter and share numba's cache, so they share the marker too.
    key = f"{src}|{st.st_size}|{st.st_mtime_ns}|{nb}|{sys.version_info[:3]}|{sys.implementation.cache_tag}"
    import hashlib

    digest = hashlib.sha1(key.encode()).hexdigest()[:16]
    return _marker_dir(src) / f"uavplan-kernels-{digest}.ready"


def _marker_dir(src: Path) -> Path:
    """Where numba keeps the cache (so that removing it removes the marker too): NUMBA_CACHE_DIR,
    else the ``__pycache__`` beside the source when it can be written, else the user's cache."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    tree = src.parent / "__pycache__"
    if os.access(tree if tree.exists() else src.parent, os.W_OK):
        return tree
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "uavplan"


def compiled() -> bool:
    """True when the kernels can be loaded from numba's cache without compiling."""
    mk = _marker()
    return mk is not None and mk.exists()


def _start_warm(mk: Path, compiler: str) -> None:
    """Start ``python -m COMPILER MARKER`` detached, unless one is already running."""
    lock = mk.with_suffix(".lock")
    try:
        mk.parent.mkdir(parents=True, exist_ok=True)
        if lock.exists() and time.time() - lock.stat().st_mtime > WARM_STALE_S:
            lock.unlink(missing_ok=True)
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        os.close(fd)
        subprocess.Popen(
            [sys.executable, "-m", compiler, str(mk)],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            close_fds=True,  # the same session (and so scheduler group) as the command: the low priority holds
            env={**os.environ, ENV: "1"},
        )
    except OSError:  # already compiling, or nowhere to write: the numpy code this time
        pass


@contextmanager
def for_command(compiler: str) -> Iterator[None]:
    """What a planning command runs in: the kernels when they are compiled; else (``auto``) the
    numpy code, for this command and its worker processes, while a background process
    (``python -m COMPILER MARKER``: the module that runs every kernel once, and calls
    ``compile_and_mark``) compiles them for the next command."""
    mk = _marker() if _mode() == "auto" else None
    if mk is None or mk.exists():
        yield
        return
    saved, env = list(_loaded), os.environ.get(ENV)
    _loaded[:] = [None]
    os.environ[ENV] = "0"
    _start_warm(mk, compiler)
    try:
        yield
    finally:
        _loaded[:] = saved
        if env is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = env


def compile_and_mark(warm: Callable[[], None], argv: list[str]) -> int:
    """What ``python -m COMPILER [MARKER]`` runs: ``warm()`` (which runs every kernel once, so numba caches
    them on disk), then the marker file is written."""
    mk = Path(argv[0]) if argv else _marker()
    try:
        if _import() is not None:
            warm()
        if mk is not None:
            mk.parent.mkdir(parents=True, exist_ok=True)
            mk.write_text("numba cache of uavplan._kernels is warm\n")
    finally:
        if mk is not None:
            mk.with_suffix(".lock").unlink(missing_ok=True)
    return 0


if __name__ == "__main__":  # pragma: no cover - the old entry point, moved with the routine that calls the planners
    sys.stderr.write(
        "error: the kernels are compiled by `python -m uavplan.planning.compile_kernels` now "
        "(this module sits below the planners and does not call them: docs/ARCHITECTURE.md)\n"
    )
    sys.exit(2)
