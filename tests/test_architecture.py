"""The package's boundaries, read from its source: module sizes, imports across packages, import circles,
the planner's independence from the hand, the reports' from the stages, a schema that imports no heavy library
(not even for types), and names spelled in one place."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from bench_critic.critics.registry import CRITICS
from bench_critic.executors import EXECUTORS
from bench_critic.experiments import KINDS
from bench_critic.hand.spec import HANDS
from bench_critic.planning.interfaces import COSTS, PLANNERS
from bench_critic.planning.variants import STANDARD

PACKAGE = Path(__file__).resolve().parents[1] / "bench_critic"
MAX_LINES = 450


def modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _runtime_imports(tree: ast.AST) -> list[ast.ImportFrom | ast.Import]:
    """Every import statement, at any depth, except those under ``if TYPE_CHECKING:``."""
    found = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and getattr(child.test, "id", None) == "TYPE_CHECKING":
                continue
            if isinstance(child, ast.Import | ast.ImportFrom):
                found.append(child)
            visit(child)

    visit(tree)
    return found


def _module_level_imports(tree: ast.AST, types: bool) -> list[str]:
    """The modules imported when a module is (those inside functions are not), with ``types`` also those under
    ``if TYPE_CHECKING:``."""
    found = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                continue
            if isinstance(child, ast.If) and getattr(child.test, "id", None) == "TYPE_CHECKING" and not types:
                continue
            if isinstance(child, ast.Import):
                found.extend(a.name for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.module and not child.level:
                found.append(child.module)
                found.extend(f"{child.module}.{a.name}" for a in child.names)  # a submodule imported by name
            visit(child)

    visit(tree)
    return found


def import_graph(types: bool = False) -> dict[str, list[tuple[str, list[str]]]]:
    """module -> [(imported bench_critic module, names imported from it)]; with ``types`` also the imports under
    ``if TYPE_CHECKING:``."""
    mods = modules()
    graph = {}
    for name, path in mods.items():
        edges = []
        tree = ast.parse(path.read_text())
        found = [n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom)] if types else \
            _runtime_imports(tree)
        for node in found:
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("bench_critic"):
                edges.append((node.module, [a.name for a in node.names]))
            elif isinstance(node, ast.Import):
                edges += [(a.name, []) for a in node.names if a.name.startswith("bench_critic")]
        graph[name] = edges
    return graph


def package_of(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 2 or (PACKAGE / parts[-1]).is_dir() else "bench_critic"


def test_no_module_is_over_the_size_limit():
    sizes = {name: len(path.read_text().splitlines()) for name, path in modules().items()}
    assert {n: s for n, s in sizes.items() if s > MAX_LINES} == {}


def test_no_private_name_is_imported_across_packages():
    crossing = [(mod, target, name) for mod, edges in import_graph().items() for target, names in edges
                for name in names if name.startswith("_") and package_of(mod) != package_of(target)]
    assert crossing == []


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Import circles of ``graph`` (module -> modules it imports), each as the path that closes it."""
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycles.append([*stack[stack.index(nxt):], nxt])
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return cycles


def test_the_import_graph_has_no_circles():
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]  # it finds one
    for types in (False, True):  # not even a circle of imports for type annotations only
        graph = {m: {t for t, _ in edges if t in modules() and t != m} for m, edges in import_graph(types).items()}
        assert find_cycles(graph) == [], f"with type-only imports: {types}"


def test_the_planner_sees_only_learned_models():
    hand = [(m, t) for m, edges in import_graph().items() if m.startswith("bench_critic.planning")
            for t, _ in edges if t.startswith("bench_critic.hand")]
    assert hand == []


def test_the_reports_read_stored_results_only():
    stages = [(m, t) for m, edges in import_graph().items() if m.startswith("bench_critic.reports")
              for t, _ in edges if t.startswith(("bench_critic.planning", "bench_critic.experiments"))]
    assert stages == []


HEAVY = ("torch", "gpytorch", "pybullet", "ray", "ompl", "pandas", "scipy", "matplotlib")


def test_the_schema_and_the_registries_import_no_heavy_library_not_even_for_types():
    """What ``validate`` and ``list`` import -- the scenario schema, the command line, every registry's built-in
    modules -- and every module they import, type-only imports included, import none of the heavy libraries when
    imported: a component whose code needs one is registered by reference. (Through a type-only import the
    critics' registry once reached Algorithm 1, the data store and the hand: an import circle back to the
    scenario.)"""
    mods = modules()
    trees = {name: ast.parse(path.read_text()) for name, path in mods.items()}
    roots = ["bench_critic.scenario", "bench_critic.cli", *(m for r in (CRITICS, COSTS, PLANNERS, KINDS, EXECUTORS,
                                                                        HANDS) for m in r.builtins)]
    reached, todo = set(), list(roots)
    while todo:
        name = todo.pop()
        if name in reached or name not in mods:  # another library, or a namespace package (no __init__)
            continue
        reached.add(name)
        parts = name.split(".")
        todo += [".".join(parts[:i]) for i in range(2, len(parts))]  # its packages' __init__ run first
        todo += _module_level_imports(trees[name], types=True)
    heavy = {name: sorted({m.split(".")[0] for m in _module_level_imports(trees[name], types=False)} & set(HEAVY))
             for name in reached}
    assert {name: libs for name, libs in heavy.items() if libs} == {}


def test_the_plan_statuses_are_spelled_in_one_module():
    spelled = [m for m, path in modules().items() if '"no_solution"' in path.read_text()]
    assert spelled == ["bench_critic.plan_names"]


@pytest.mark.parametrize("name", [STANDARD, *CRITICS.names()])
def test_a_variant_name_is_spelled_in_at_most_two_modules(name):
    # The paper's own per-plan results carry the paper's labels of its arms (the authors' data, not our variants).
    paper_data = {"bench_critic.reports.paper_anchor_report"}
    spelled = [m for m, path in modules().items() if f'"{name}"' in path.read_text() and m not in paper_data]
    assert 1 <= len(spelled) <= 2, spelled
