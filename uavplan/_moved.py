"""The old module paths (``uavplan.aciga``, ``uavplan.formats.qgc_plan``, …): thin aliases for one release.

Since the modules moved into subpackages (docs/ARCHITECTURE.md; CHANGELOG, "Moved modules"),
``import uavplan.aciga`` still works: it gives the module ``uavplan.planning.aciga`` itself (the same
object, so a name set on one is set on the other) and a ``DeprecationWarning`` that names the new
path. ``uavplan.safety`` was split in three; its alias is a module that looks each name up in the
three. ``install()`` (called by ``uavplan/__init__.py``) puts the finder first on ``sys.meta_path``.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings
from typing import Any, Sequence

# old module -> new module. Submodules of a moved package follow it (``uavplan.formats.waypoints``).
MOVED = {
    "uavplan.geo": "uavplan.model.geo",
    "uavplan.wind": "uavplan.model.wind",
    "uavplan.timing": "uavplan.model.timing",
    "uavplan.scenario": "uavplan.model.scenario",
    "uavplan.evaluate": "uavplan.model.evaluate",
    "uavplan.aciga": "uavplan.planning.aciga",
    "uavplan.baselines": "uavplan.planning.baselines",
    "uavplan.solvers": "uavplan.planning.solvers",
    "uavplan.warm": "uavplan.planning.warm",
    "uavplan.allocate": "uavplan.planning.allocate",
    "uavplan.alternatives": "uavplan.planning.alternatives",
    "uavplan.plan": "uavplan.planning.plan",
    "uavplan.simulate": "uavplan.analysis.simulate",
    "uavplan.report": "uavplan.analysis.report",
    "uavplan.mission": "uavplan.missions.items",
    "uavplan.formats": "uavplan.missions.formats",
    "uavplan.workflow": "uavplan.ops.workflow",
    "uavplan.calibrate": "uavplan.ops.calibrate",
    "uavplan.demo": "uavplan.ops.demo",
}
# old module -> the new modules its names are now in, searched in order
SPLIT = {
    "uavplan.safety": ("uavplan.analysis.safety", "uavplan.missions.gates", "uavplan.planning.failures"),
}


def new_name(old: str) -> str | None:
    """Where the module ``old`` now is (``None``: it did not move, or it was split)."""
    if old in MOVED:
        return MOVED[old]
    for prefix, target in MOVED.items():
        if old.startswith(prefix + "."):
            return target + old[len(prefix) :]
    return None


def _warn(old: str, new: str) -> None:
    warnings.warn(
        f"{old} moved to {new} (docs/ARCHITECTURE.md); import it from there: the old path is deprecated and goes in "
        f"the next release",
        DeprecationWarning,
        stacklevel=3,  # the importer's frame (importlib's own frames are skipped)
    )


class _Alias(importlib.abc.Loader):
    def __init__(self, old: str, new: str) -> None:
        self.old, self.new = old, new
        self.spec: importlib.machinery.ModuleSpec | None = None

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        _warn(self.old, self.new)
        module = importlib.import_module(self.new)
        self.spec = module.__spec__
        return module

    def exec_module(self, module: types.ModuleType) -> None:
        module.__spec__ = self.spec  # the import system set the alias's spec on the real module: put its own back


class _Split(importlib.abc.Loader):
    def __init__(self, old: str, targets: Sequence[str]) -> None:
        self.old, self.targets = old, tuple(targets)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        _warn(self.old, " / ".join(self.targets))
        return types.ModuleType(self.old, f"Deprecated: the names of {self.old} are now in {', '.join(self.targets)}.")

    def exec_module(self, module: types.ModuleType) -> None:
        mods = [importlib.import_module(t) for t in self.targets]
        names = sorted({n for m in mods for n in getattr(m, "__all__", ())})

        def __getattr__(name: str) -> Any:
            for m in mods:
                if hasattr(m, name):
                    return getattr(m, name)
            raise AttributeError(f"module {self.old!r} has no attribute {name!r}")

        module.__getattr__ = __getattr__  # type: ignore[method-assign]
        module.__all__ = names  # type: ignore[attr-defined]


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        if not fullname.startswith("uavplan."):
            return None
        if fullname in SPLIT:
            return importlib.machinery.ModuleSpec(fullname, _Split(fullname, SPLIT[fullname]))
        new = new_name(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias(fullname, new))


_FINDER = _Finder()


def install() -> None:
    """Put the old paths' finder first on ``sys.meta_path`` (once)."""
    if _FINDER not in sys.meta_path:
        sys.meta_path.insert(0, _FINDER)


def old_module(name: str) -> types.ModuleType | None:
    """``uavplan.<name>`` for an old module name (``uavplan.simulate`` as an attribute), imported through its alias."""
    full = f"uavplan.{name}"
    if full in MOVED or full in SPLIT:
        return importlib.import_module(full)
    return None
