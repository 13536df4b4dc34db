"""The house (docs/ARCHITECTURE.md): imports only point down the layers, and no module imports itself round a circle.

The graph is built from the source with ``ast``: every import statement, at module level or inside a
function or an ``if TYPE_CHECKING:`` block. A function-local import is still a dependency; it only
hides a circle from the interpreter. ``from P import m`` where ``P.m`` is a module counts as an import of
``P.m``; any other ``from P import name`` counts as one of ``P``.
"""

from __future__ import annotations

import ast
import importlib
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "uavplan"

# Lowest first. A module may import its own layer (no circle) and the layers below it, nothing above.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    (
        "leaves",
        ("uavplan.errors", "uavplan.options", "uavplan.fileio", "uavplan.jsoncheck", "uavplan.kernels", "uavplan._kernels"),
    ),
    ("model", ("uavplan.model",)),
    ("planning", ("uavplan.planning",)),
    ("analysis", ("uavplan.analysis",)),
    ("missions", ("uavplan.missions",)),
    ("link", ("uavplan.link",)),
    ("ops", ("uavplan.ops",)),
    ("public face", ("uavplan", "uavplan._moved")),
    ("cli", ("uavplan.cli", "uavplan.__main__")),
)


def _modules() -> dict[str, Path]:
    mods = {}
    for p in sorted(PKG.rglob("*.py")):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = p
    return mods


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _edges(name: str) -> set[str]:
    """The uavplan modules ``name`` imports, anywhere in its source."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    package = name if _is_package(name) else name.rpartition(".")[0]
    out: set[str] = set()

    def known(mod: str) -> str | None:
        while mod and mod not in MODULES:
            mod = mod.rpartition(".")[0]
        return mod or None

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("uavplan"):
                    out.add(known(a.name) or a.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("uavplan"):
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                target = sub if sub in MODULES else known(mod)
                if target:
                    out.add(target)
    out.discard(name)
    return out


GRAPH = {m: _edges(m) for m in MODULES}


def _layer(name: str) -> int:
    best, rank = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (name == p or name.startswith(p + ".")) and len(p) > best:
                best, rank = len(p), i
    assert rank is not None, f"{name} is in no layer of tests/test_architecture.py (and docs/ARCHITECTURE.md): give it one"
    return rank


def test_every_module_has_a_layer():
    for m in MODULES:
        _layer(m)


def test_imports_only_point_down_the_layers():
    upward = []
    for m, targets in GRAPH.items():
        for t in targets:
            if _layer(t) > _layer(m):
                upward.append(f"{m} ({LAYERS[_layer(m)][0]}) imports {t} ({LAYERS[_layer(t)][0]})")
    assert upward == [], "imports that point up the layers (pass a function down instead, or move the code):\n" + "\n".join(
        sorted(upward)
    )


def _cycles() -> list[list[str]]:
    """Every strongly connected component of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(GRAPH.get(v, ())):
            if w not in MODULES:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(MODULES):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_counting_imports_inside_functions():
    assert _cycles() == []


def test_the_graph_sees_function_local_imports_and_circles(tmp_path, monkeypatch):
    """The checker itself: a function-local import is an edge, and a circle through one is found."""
    a = "def f():\n    from uavplan.model import scenario\n"
    tree_edges = set()
    for node in ast.walk(ast.parse(a)):
        if isinstance(node, ast.ImportFrom):
            tree_edges |= {f"{node.module}.{n.name}" for n in node.names}
    assert tree_edges == {"uavplan.model.scenario"} and "uavplan.model.scenario" in MODULES
    monkeypatch.setitem(GRAPH, "uavplan.model.geo", GRAPH["uavplan.model.geo"] | {"uavplan.model.scenario"})
    # The circle found holds both ends (and whatever lies between them: scenario -> timing -> airspace -> geo).
    assert any({"uavplan.model.geo", "uavplan.model.scenario"} <= set(c) for c in _cycles())


@pytest.mark.parametrize("old", sorted(__import__("uavplan._moved", fromlist=["MOVED"]).MOVED))
def test_old_module_paths_are_the_new_modules_with_a_deprecation_warning(old):
    from uavplan._moved import MOVED

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mod = importlib.import_module(old)
    assert mod is importlib.import_module(MOVED[old])
    assert mod.__spec__.name == MOVED[old]  # the alias leaves the real module's spec alone
    assert any(issubclass(w.category, DeprecationWarning) and MOVED[old] in str(w.message) for w in caught)


def test_the_split_safety_module_still_has_every_name():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        safety = importlib.import_module("uavplan.safety")
    from uavplan.analysis.safety import plan_slack
    from uavplan.missions.gates import upload_gate
    from uavplan.planning.failures import failure_text

    assert safety.upload_gate is upload_gate and safety.failure_text is failure_text and safety.plan_slack is plan_slack
    assert {"upload_gate", "failure_summary", "conflict_warnings", "SLACK_WARN_S"} <= set(safety.__all__)
    assert any(issubclass(w.category, DeprecationWarning) for w in caught)


def test_old_submodule_path_of_a_moved_package():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        old = importlib.import_module("uavplan.formats.qgc_plan")
        from uavplan.formats import load_export  # the package's own names too
    from uavplan.missions.formats import load_export as new_load, qgc_plan

    assert old is qgc_plan and load_export is new_load


def test_the_package_itself_imports_no_old_path():
    """uavplan's own modules use the new paths: importing every one of them warns about none."""
    import subprocess
    import sys

    code = (
        "import importlib, pkgutil, warnings; warnings.simplefilter('error', DeprecationWarning); import uavplan\n"
        "for m in pkgutil.walk_packages(uavplan.__path__, 'uavplan.'):\n"
        "    if not m.name.endswith('__main__'): importlib.import_module(m.name)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]


def test_no_module_of_the_package_imports_an_old_module_path():
    """Inside uavplan, every import names the new path (the old ones are aliases for users, uavplan/_moved.py):
    read from the source, so a function-local import of an old path is found too."""
    from uavplan._moved import MOVED, SPLIT, new_name

    old = []
    for m, path in MODULES.items():
        if m == "uavplan._moved":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for n in names:
                if n in MOVED or n in SPLIT or (new_name(n) is not None and n not in MODULES):
                    old.append(f"{m}:{node.lineno} imports {n}")
    assert old == []
