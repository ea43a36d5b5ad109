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
    ("kat_ompl.setup",),
    ("kat_ompl.toolkit",),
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


def module_name(path: Path, root: Path = PACKAGE) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports(path: Path, root: Path = PACKAGE) -> set[str]:
    """Absolute names of the kat_ompl modules that ``path`` imports (at any depth in the file)."""
    name = module_name(path, root)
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
                (root.parent / c.replace(".", "/")).with_suffix(".py").exists()
                or (root.parent / c.replace(".", "/") / "__init__.py").exists()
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


def graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    return {module_name(p, root): imports(p, root) for p in sorted(root.rglob("*.py"))}


def wrong_imports(g: dict[str, set[str]]) -> list[str]:
    return [
        f"{a} (layer {layer_of(a)}) imports {b} (layer {layer_of(b)})"
        for a, targets in g.items()
        for b in sorted(targets)
        if layer_of(b) > layer_of(a)
    ]


def find_cycle(g: dict[str, set[str]]) -> list[str]:
    """One import cycle of ``g`` (a package's ``__init__`` re-exporting its modules does not count), or []."""
    edges = {a: {b for b in bs if not (a.startswith(b + ".") and b in g)} for a, bs in g.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return []

    for node in sorted(edges):
        if node not in state and (cycle := visit(node)):
            return cycle
    return []


def test_imports_point_down_the_layers() -> None:
    wrong = wrong_imports(graph())
    assert not wrong, "\n".join(wrong)


def test_no_import_cycles() -> None:
    cycle = find_cycle(graph())
    assert not cycle, "import cycle: " + " -> ".join(cycle)


def test_the_checks_see_a_wrong_import_and_a_cycle(tmp_path: Path) -> None:
    """The rules are not vacuous: on a small tree, a stage importing a planner and a circle are both caught."""
    root = tmp_path / "kat_ompl"
    for folder, files in {"stages": {"bad.py": "from ..planners.kat import KAT\n"}, "planners": {"kat.py": ""}}.items():
        (root / folder).mkdir(parents=True)
        for name, text in files.items():
            (root / folder / name).write_text(text)
    (root / "world").mkdir()
    (root / "world" / "a.py").write_text("from .b import B\n")
    (root / "world" / "b.py").write_text("from .a import A\n")
    g = graph(root)
    assert g["kat_ompl.stages.bad"] == {"kat_ompl.planners.kat"}
    assert wrong_imports(g) == ["kat_ompl.stages.bad (layer 6) imports kat_ompl.planners.kat (layer 7)"]
    assert find_cycle(g) in (["kat_ompl.world.a", "kat_ompl.world.b", "kat_ompl.world.a"],)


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
