"""The package's house: its layers import one way, no module reaches into another
subpackage's private names, no module, function or compiled kernel outgrows a screen, and
docs/architecture.md lists exactly the modules there are.

The import graph is read from the source (module level and inside functions), so a lazy
import is checked like any other.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "octarm_mj"

# The floors, bottom first: a module may import its own floor and the floors below it.
# Modules on one floor that are siblings (a tuple) must not import each other.
FLOORS: tuple[tuple[str, ...], ...] = (
    ("octarm_mj.util",),
    ("octarm_mj.model",),
    ("octarm_mj.control",),
    ("octarm_mj.plant.common",),
    ("octarm_mj.plant.analytic", "octarm_mj.plant.mujoco"),
    ("octarm_mj.planning",),
    ("octarm_mj.render",),
    ("octarm_mj.scenarios",),
    ("octarm_mj.sweep",),
    ("octarm_mj.cli",),
)
# The entry points stand above every floor: the public face and the `python -m` shims.
ENTRY = {
    "octarm_mj",
    "octarm_mj.run",
    "octarm_mj.bench",
    "octarm_mj.gains_table",
    "octarm_mj.mjcf",
    "octarm_mj.sweep.__main__",
}
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80
MAX_KERNEL_ARGS = 25
# Anything over the limits fails the test: split it.
OVERSIZED: dict[str, int] = {}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def imports_of(name: str, path: Path, known: set[str]) -> list[tuple[str, list[str], int]]:
    """(module imported, names taken from it, line) for every package import in the
    source of ``name``; ``from pkg import mod`` counts as importing ``pkg.mod``."""
    tree = ast.parse(path.read_text())
    base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out: list[tuple[str, list[str], int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names if a.name in known]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                root = ".".join(base[: len(base) - node.level + 1])
                mod = f"{root}.{node.module}" if node.module else root
            else:
                mod = node.module or ""
            subs = [a.name for a in node.names if f"{mod}.{a.name}" in known]
            attrs = [a.name for a in node.names if f"{mod}.{a.name}" not in known]
            out += [(f"{mod}.{s}", [], node.lineno) for s in subs]
            if mod in known and (attrs or not subs):
                out.append((mod, attrs, node.lineno))
    return out


def floor_of(name: str) -> tuple[int, str] | None:
    """(floor index, the sibling prefix it belongs to), or None for an entry point."""
    if name in ENTRY:
        return None
    for i, floor in enumerate(FLOORS):
        for prefix in floor:
            if name == prefix or name.startswith(prefix + "."):
                return i, prefix
    for i, floor in enumerate(FLOORS):  # a package whose modules stand on several floors
        if any(prefix.startswith(name + ".") for prefix in floor):
            return i, name
    raise AssertionError(f"{name} is on no floor: add it to FLOORS or ENTRY")


def layer_violations(graph: dict[str, list[tuple[str, list[str], int]]]) -> list[str]:
    bad = []
    for name, deps in graph.items():
        here = floor_of(name)
        for dep, _, line in deps:
            there = floor_of(dep)
            if here is None:
                continue  # an entry point may import anything
            if there is None:
                bad.append(f"{name}:{line} imports the entry point {dep}")
            elif there[0] > here[0] or (there[0] == here[0] and not here[1].startswith(there[1])):
                bad.append(f"{name}:{line} imports {dep}, on a floor above or beside it")
    return bad


def private_violations(graph: dict[str, list[tuple[str, list[str], int]]], known: set[str]) -> list[str]:
    bad = []
    for name, deps in graph.items():
        home = name if name in ENTRY else name.rsplit(".", 1)[0]
        for dep, names, line in deps:
            owner = dep if modules().get(dep, Path()).name == "__init__.py" else dep.rsplit(".", 1)[0]
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if dep.rsplit(".", 1)[-1].startswith("_") and not dep.endswith("__main__"):
                private.append(dep)
            if private and owner != home:
                bad.append(f"{name}:{line} takes {', '.join(private)} from {dep}")
    return bad


def _graph() -> dict[str, list[tuple[str, list[str], int]]]:
    mods = modules()
    known = set(mods)
    return {n: imports_of(n, p, known) for n, p in mods.items()}


def test_every_module_is_on_a_floor_and_the_layers_import_one_way():
    assert layer_violations(_graph()) == []


def test_no_module_takes_another_subpackages_private_names():
    assert private_violations(_graph(), set(modules())) == []


def test_the_checks_see_what_they_look_for(tmp_path):
    # The checkers themselves, on a made-up graph: control importing the plant runs
    # against the floors, the analytic plant importing the MuJoCo one is a sibling's,
    # a scenario taking a plant's private kernel is a private name.
    graph = {
        "octarm_mj.control.x": [("octarm_mj.plant.mujoco.loop", [], 3)],
        "octarm_mj.plant.analytic": [("octarm_mj.plant.mujoco.hardware", ["estimate"], 4)],
        "octarm_mj.scenarios.y": [("octarm_mj.plant.mujoco.plant_io", ["_sense"], 5)],
        "octarm_mj.cli.run": [("octarm_mj.scenarios", ["names"], 6)],
    }
    assert len(layer_violations(graph)) == 2
    assert private_violations(graph, set()) == [
        "octarm_mj.scenarios.y:5 takes _sense from octarm_mj.plant.mujoco.plant_io"
    ]
    (tmp_path / "a.py").write_text("def f():\n    from .b import _k\n")
    assert imports_of("p.a", tmp_path / "a.py", {"p.b"}) == [("p.b", ["_k"], 2)]


def test_no_import_cycles_in_the_package():
    graph = {n: sorted({d for d, _, _ in deps}) for n, deps in _graph().items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in graph[n]:
            if state.get(m) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*stack[stack.index(m) :], m]))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def _is_kernel(node: ast.FunctionDef) -> bool:
    names = {ast.unparse(d.func if isinstance(d, ast.Call) else d) for d in node.decorator_list}
    return bool(names & {"njit", "numba.njit", "jit", "numba.jit"})


def sizes() -> dict[str, int]:
    """Every module over MAX_MODULE_LINES lines, every function over MAX_FUNCTION_LINES
    lines and every compiled kernel over MAX_KERNEL_ARGS arguments: name -> size."""
    found: dict[str, int] = {}
    for name, path in modules().items():
        src = path.read_text()
        if len(src.splitlines()) > MAX_MODULE_LINES:
            found[f"{name} (lines)"] = len(src.splitlines())
        for node in ast.walk(ast.parse(src)):
            if not isinstance(node, ast.FunctionDef):
                continue
            n_lines = (node.end_lineno or node.lineno) - node.lineno + 1
            if n_lines > MAX_FUNCTION_LINES:
                found[f"{name}.{node.name} (lines)"] = n_lines
            a = node.args
            n_args = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs)
            if _is_kernel(node) and n_args > MAX_KERNEL_ARGS:
                found[f"{name}.{node.name} (arguments)"] = n_args
    return found


def test_no_module_function_or_kernel_outgrows_its_limit():
    assert sizes() == OVERSIZED


def test_the_module_table_of_the_architecture_lists_every_module():
    text = (ROOT / "docs" / "architecture.md").read_text()
    table = text.split("## Modules", 1)[1].split("\n## ", 1)[0]
    listed = set(re.findall(r"^\| `([\w./]+)` \|", table, flags=re.MULTILINE))
    there = {str(p.relative_to(PKG)) for p in PKG.rglob("*.py")}
    assert sorted(listed - there) == [], "listed but gone"
    assert sorted(there - listed) == [], "there but not listed"


SUBPACKAGES = [f for floor in FLOORS for f in floor if (PKG / f[10:].replace(".", "/")).is_dir()]


@pytest.mark.parametrize("floor", SUBPACKAGES)
def test_every_subpackage_says_what_it_owns_and_may_import(floor):
    init = PKG / floor[len("octarm_mj.") :].replace(".", "/") / "__init__.py"
    doc = ast.get_docstring(ast.parse(init.read_text())) or ""
    assert len(doc) > 80 and "import" in doc, f"{init}: its docstring says what it owns and may import"
