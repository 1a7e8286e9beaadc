"""The layers the folders show: imports run one way, bus < sim < agents < bench < cli, with no cycle,
and zenoh imported only in bus/.  Read from the modules' own imports (``ast``), functions' included."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {"bus": 0, "sim": 1, "agents": 2, "bench": 3, "cli": 4}  # package -> rank
FOLDERS = {"bus": "bus", "sim": "sim", "agents": "agents", "bench": "benchmarks", "cli": "cli"}


def modules() -> dict[str, Path]:
    """Every module of the package, by dotted name (``arph.sim.world``)."""
    out = {}
    for package, folder in FOLDERS.items():
        for path in (ROOT / folder).rglob("*.py"):
            parts = path.relative_to(ROOT / folder).with_suffix("").parts
            name = ".".join(("arph", package, *parts)).removesuffix(".__init__")
            out[name] = path
    return out


def _type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING")


def imports(path: Path) -> set[str]:
    """The modules ``path`` imports, anywhere in it (``from arph.x import y`` counts ``arph.x.y`` when it is
    a module, else ``arph.x``), but under ``if TYPE_CHECKING:``: those name types for annotations and never
    run (import-linter's ``exclude_type_checking_imports``)."""
    tree = ast.parse(path.read_text(), str(path))
    skipped = {id(n) for block in ast.walk(tree) if _type_checking(block) for n in ast.walk(block)}
    found = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found |= {f"{node.module}.{alias.name}" for alias in node.names}
    return found


MODULES = modules()


def _layer(name: str) -> int:
    return LAYERS[name.split(".")[1]]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_run_one_way(name):
    mine = _layer(name)
    upward = sorted(m for m in imports(MODULES[name]) if m in MODULES and _layer(m) > mine)
    assert not upward, f"{name} imports a higher layer: {upward}"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_zenoh_only_in_bus(name):
    if name.startswith("arph.bus."):
        return
    assert not {m for m in imports(MODULES[name]) if m == "zenoh" or m.startswith("zenoh.")}, name


def test_no_import_cycle():
    graph = {name: {m for m in imports(path) if m in MODULES and m != name} for name, path in MODULES.items()}
    done: set[str] = set()

    def visit(name: str, path: list[str]) -> None:
        if name in path:
            raise AssertionError("import cycle: " + " -> ".join(path[path.index(name) :] + [name]))
        if name in done:
            return
        for other in sorted(graph[name]):
            visit(other, path + [name])
        done.add(name)

    for name in sorted(graph):
        visit(name, [])


def test_nothing_imports_cli():
    for name, path in MODULES.items():
        if not name.startswith("arph.cli"):
            assert not {m for m in imports(path) if m.startswith("arph.cli")}, name
