"""The shape of the public API: explicit re-exports, one home for the errors, no borrowed private names."""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import uavplan
from uavplan.errors import UavplanError

PACKAGE = Path(uavplan.__file__).resolve().parent


def _type_checking_imports() -> dict[str, str]:
    """name -> module of the ``if TYPE_CHECKING:`` imports in uavplan/__init__.py."""
    tree = ast.parse((PACKAGE / "__init__.py").read_text(encoding="utf-8"))
    out: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom) and imp.module
                for alias in imp.names:
                    assert alias.asname == alias.name, f"{alias.name}: re-export as `{alias.name} as {alias.name}`"
                    out[alias.name] = imp.module
    return out


def test_lazy_names_are_spelled_out_for_type_checkers():
    """Every lazily loaded name is also imported under TYPE_CHECKING (IDEs and mypy follow those), from the same module."""
    assert _type_checking_imports() == uavplan._LAZY


def test_all_lists_exactly_the_public_names():
    eager = {n for n in vars(uavplan) if n.endswith("Error")}
    assert sorted(uavplan.__all__) == sorted({*uavplan._LAZY, *eager, "__version__"})
    for name in uavplan.__all__:
        assert getattr(uavplan, name) is not None, name


def _all_modules() -> list[str]:
    return sorted(m.name for m in pkgutil.walk_packages([str(PACKAGE)], prefix="uavplan.") if not m.name.endswith("__main__"))


def test_every_error_is_defined_in_errors_py():
    """Each UavplanError the package defines lives in uavplan.errors (and is re-exported by the package)."""
    for name in _all_modules():
        importlib.import_module(name)
    todo, seen = [UavplanError], []
    while todo:
        cls = todo.pop()
        seen.append(cls)
        todo.extend(cls.__subclasses__())
    mine = [c for c in seen if c.__module__.startswith("uavplan")]
    assert {c.__module__ for c in mine} == {"uavplan.errors"}, [f"{c.__module__}.{c.__name__}" for c in mine]
    assert all(getattr(uavplan, c.__name__) is c for c in mine)
    # Still importable from where they were first defined.
    from uavplan.ops.calibrate import CalibrationError
    from uavplan.analysis.simulate import SimulationError

    assert CalibrationError is uavplan.CalibrationError and SimulationError is uavplan.SimulationError


def _private_imports(path: Path) -> list[str]:
    """``from a.b import _x`` of another module's private name, or an import from a private module
    (``a._m``) outside the package that holds it (its own package may use it: ``from a import _m``)."""
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    here = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
    package = here if rel.name == "__init__" else here.rpartition(".")[0]
    bad = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not isinstance(node, ast.ImportFrom) or not node.module or node.level:
            continue
        if not node.module.startswith("uavplan"):
            continue
        parts = node.module.split(".")
        for i, part in enumerate(parts):
            owner = ".".join(parts[:i])
            if part.startswith("_") and not (package == owner or package.startswith(owner + ".")):
                bad.append(f"{here}: from {node.module} import ...")
        for alias in node.names:
            private_module = (
                node.module == package and (PACKAGE.parent / package.replace(".", "/") / f"{alias.name}.py").is_file()
            )
            if alias.name.startswith("_") and node.module != here and not private_module:
                bad.append(f"{here}: from {node.module} import {alias.name}")
    return bad


def test_no_module_imports_another_modules_private_names():
    files = sorted(PACKAGE.rglob("*.py"))
    assert [b for p in files for b in _private_imports(p)] == []
