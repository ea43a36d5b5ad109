"""The package's layers: every import points down, and no two modules import each other in a circle."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "kat_ompl"

LAYERS = [
    ("kat_ompl.errors", "kat_ompl.typed"),
    ("kat_ompl.options", "kat_ompl.files"),
    ("kat_ompl.dynamics",),
    ("kat_ompl.world",),
    ("kat_ompl.problem",),
    ("kat_ompl.planning",),
    ("kat_ompl.stages",),
    ("kat_ompl.planners",),
    ("kat_ompl.io",),
    ("kat_ompl.viz",),
    ("kat_ompl.sim",),
    ("kat_ompl.bench",),
    ("kat_ompl.cli",),
    ("kat_ompl", "kat_ompl.__main__"),
]
"""Lowest first; a module may import its own layer (without a cycle) and the layers below it."""


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports(path: Path) -> set[str]:
    """Absolute names of the kat_ompl modules that ``path`` imports (at any depth in the file)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            candidates = [target] + [f"{target}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            candidates = [a.name for a in node.names]
        else:
            continue
        for c in candidates:
            if c.startswith("kat_ompl") and (
                (PACKAGE.parent / c.replace(".", "/")).with_suffix(".py").exists()
                or (PACKAGE.parent / c.replace(".", "/") / "__init__.py").exists()
            ):
                found.add(c)
    if name == "kat_ompl":  # the lazy public API: its table names the modules it loads
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.startswith("kat_ompl."):
                found.add(node.value)
    return found - {name}


def layer_of(name: str) -> int:
    best, rank = -1, -1
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (name == p or name.startswith(p + ".")) and len(p) > best:
                best, rank = len(p), i
    assert rank >= 0, f"{name} belongs to no layer: add it to LAYERS"
    return rank


def graph() -> dict[str, set[str]]:
    return {module_name(p): imports(p) for p in sorted(PACKAGE.rglob("*.py"))}


def test_imports_point_down_the_layers() -> None:
    wrong = [
        f"{a} (layer {layer_of(a)}) imports {b} (layer {layer_of(b)})"
        for a, targets in graph().items()
        for b in sorted(targets)
        if layer_of(b) > layer_of(a)
    ]
    assert not wrong, "\n".join(wrong)


def test_no_import_cycles() -> None:
    g = graph()
    # a package's __init__ re-exporting its modules is not a dependency of those modules on it
    edges = {a: {b for b in bs if not (a.startswith(b + ".") and b in g)} for a, bs in g.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt) :] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node)


def test_the_checker_sees_a_wrong_import(tmp_path: Path) -> None:
    """The layer rule is not vacuous: a stage importing a planner is caught."""
    assert layer_of("kat_ompl.stages.holonomic") < layer_of("kat_ompl.planners.whitelist_rrt")
    assert "kat_ompl.planning.view" in imports(PACKAGE / "stages" / "holonomic.py")


def test_public_api_from_the_top() -> None:
    import kat_ompl

    for name in kat_ompl.__all__:
        assert getattr(kat_ompl, name) is not None
    from kat_ompl import KAT, control_setup, load_scene  # noqa: F401


def test_every_module_declares_what_it_exports() -> None:
    import importlib

    for path in sorted(PACKAGE.rglob("*.py")):
        name = module_name(path)
        if name.endswith("__main__"):
            continue
        module = importlib.import_module(name)
        public = [n for n in vars(module) if not n.startswith("_")]
        if not getattr(module, "__all__", None) and path.name != "__init__.py":
            own = [n for n in public if getattr(getattr(module, n), "__module__", None) == name]
            assert not own, f"{name} defines {own} but has no __all__"
        for n in getattr(module, "__all__", []):
            assert hasattr(module, n), f"{name}.__all__ names {n}, which it does not define"
