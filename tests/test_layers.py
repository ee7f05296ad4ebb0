"""The stages import one way and no module imports itself through others (docs/architecture.md).

Every import of every module under the four packages is read with ``ast``, wherever it sits:
module top, inside a function, under ``if TYPE_CHECKING:``. The layers, lowest first:

    humos_sim core (errors, io, constants, options, skeleton, data, body, physics)
    -> humos_sim.model, humos_sim.train -> mjcf -> tracking -> eval
    -> CLI (humos_sim.cli, humos_sim.commands)

A module may import its own layer and the layers below it, never one above. Tests
(``*_test.py`` beside their module, ``tests/``, ``conftest.py``) and ``benchmarks/`` may drive
the stages end to end through the CLI and are exempt from that rule, not from the next one:
between modules there must be no import cycle at all, not even one that only an import inside
a function closes (a cycle is broken by moving what both sides need into the lower one, not
hidden by a late import).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("humos_sim", "mjcf", "tracking", "eval")
LAYERS = ("humos_sim core", "humos_sim.model/train", "mjcf", "tracking", "eval", "CLI")


def layer(module: str) -> int:
    """Index into LAYERS of a dotted module name of the four packages."""
    parts = module.split(".")
    if parts[0] == "humos_sim":
        if parts[1:2] in (["cli"], ["commands"]):
            return 5
        if parts[1:2] in (["model"], ["train"]):
            return 1
        return 0
    return {"mjcf": 2, "tracking": 3, "eval": 4}[parts[0]]


def module_files() -> dict[str, Path]:
    """Dotted name -> file of every module of the four packages (a package is its __init__)."""
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def imports(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[int, str]]:
    """(line, imported module) of every import in a file that names one of ``modules``.

    ``from a.b import c`` imports the module ``a.b.c`` when there is one, else ``a.b``;
    ``import a.b.c`` the deepest of ``a.b.c``, ``a.b``, ``a`` that is a module here.
    """
    is_package = path.name == "__init__.py"
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".")[: len(name.split(".")) - node.level + (1 if is_package else 0)]
                base = ".".join([*anchor, *([base] if base else [])])
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                       for alias in node.names]
        else:
            continue
        for target in targets:
            parts = target.split(".")
            while parts and ".".join(parts) not in modules:
                parts.pop()
            if parts and ".".join(parts) != name and (node.lineno, ".".join(parts)) not in found:
                found.append((node.lineno, ".".join(parts)))
    return found


Graph = dict[str, list[tuple[str, str]]]
"""node -> [(target node, "file:line imports module"), ...]"""


def import_graph() -> Graph:
    """Module -> the modules it imports, each with where."""
    modules = module_files()
    return {name: [(target, f"{path.relative_to(ROOT)}:{line} imports {target}")
                   for line, target in imports(name, path, modules)]
            for name, path in modules.items()}


def package(module: str) -> str:
    """The package a module belongs to: ``humos_sim.<subpackage>`` or a top-level package."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "humos_sim" and len(parts) > 1 else parts[0]


def package_graph(graph: Graph) -> Graph:
    """The imports between packages (``humos_sim.model`` -> ``humos_sim.train``, ...) of their
    modules, tests left out (they may use any package)."""
    out: Graph = {}
    for name, edges in graph.items():
        if name.endswith("_test"):
            continue
        out.setdefault(package(name), [])
        out[package(name)] += [(package(t), where) for t, where in edges if package(t) != package(name)]
    for edges in list(out.values()):
        for target, _ in edges:
            out.setdefault(target, [])
    return out


def upward_imports(graph: Graph) -> list[str]:
    return [f"{where} ({LAYERS[layer(target)]}), a layer above its own ({LAYERS[layer(name)]})"
            for name, edges in graph.items() if not name.endswith("_test")
            for target, where in edges if layer(target) > layer(name)]


def cycles(graph: Graph) -> list[tuple[set[str], list[str]]]:
    """The strongly connected components of more than one node (Tarjan), each as its members
    and the list of their imports that stay inside it."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []

    def visit(node: str) -> None:  # recursion depth <= number of modules (~170)
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target, _ in graph[node]:
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = set()
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.add(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(component)

    for node in graph:
        if node not in index:
            visit(node)
    return [(component, sorted(where for name in component for target, where in graph[name] if target in component))
            for component in components]


def test_the_graph_sees_every_kind_of_import():
    graph = {name: {target for target, _ in edges} for name, edges in import_graph().items()}
    assert "humos_sim.physics.cop" in graph["humos_sim.physics"]  # at the module top
    assert "tracking.reference" in graph["humos_sim.commands.track"]  # inside run()
    assert "humos_sim.body.model" in graph["mjcf.humanoid"]  # under TYPE_CHECKING
    assert "humos_sim.data.features" in graph["humos_sim.data"]  # relative or absolute, resolved
    assert len(graph) > 100


def test_no_module_imports_a_layer_above_its_own():
    bad = upward_imports(import_graph())
    assert not bad, "upward imports:\n" + "\n".join(bad)


def test_no_import_cycles_between_modules():
    found = [edges for _, edges in cycles(import_graph())]
    assert not found, "import cycles:\n" + "\n\n".join("\n".join(c) for c in found)


def test_no_import_cycles_between_packages():
    found = [edges for _, edges in cycles(package_graph(import_graph()))]
    assert not found, "import cycles between packages:\n" + "\n\n".join("\n".join(c) for c in found)


def test_an_upward_import_and_a_cycle_are_caught():
    graph = import_graph()
    graph["humos_sim.physics.zmp"] = [("tracking.tracker", "humos_sim/physics/zmp.py:3 imports tracking.tracker")]
    graph["tracking.tracker"] = [("humos_sim.physics.zmp", "tracking/tracker.py:5 imports humos_sim.physics.zmp")]
    assert upward_imports(graph) == [
        "humos_sim/physics/zmp.py:3 imports tracking.tracker (tracking), a layer above its own (humos_sim core)"]
    assert ({"humos_sim.physics.zmp", "tracking.tracker"}, ["humos_sim/physics/zmp.py:3 imports tracking.tracker",
            "tracking/tracker.py:5 imports humos_sim.physics.zmp"]) in cycles(graph)
