"""The packages' imports, read from the source (ast), run one way (DESIGN.md, Layout): no module
imports one of a package above its own, and no modules import each other in a circle, lazy
(function-level) imports included."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Lower packages first; a package may import only packages before it (and itself).
LAYERS = ("traffic", "centrality", "calibration", "marl", "reports", "socialdrive")
#: Packages that import no other package of the project.
LEAVES = ("traffic", "centrality")


def _module_name(path: Path) -> str:
    """The installed name: traffic/fast/sim.py -> socialdrive.traffic.fast.sim (pyproject package-dir)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    if parts[0] != "socialdrive":
        parts = ["socialdrive"] + parts
    return ".".join(parts)


def concern(module: str) -> str:
    """The design card's package a module belongs to: socialdrive.marl.ddqn -> marl; the
    command-line modules (socialdrive.cli, socialdrive.commands...) -> socialdrive."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS[:-1] else "socialdrive"


def project_imports() -> dict[str, set[str]]:
    """module -> the project modules it imports (anywhere in its body)."""
    modules = {}
    for pkg in LAYERS:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            modules[_module_name(path)] = path
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        is_pkg = path.name == "__init__.py"
        targets = set()
        tree = ast.parse(path.read_text(), str(path))
        # imports under `if TYPE_CHECKING:` are for annotations only: they never run
        typing_only = {
            id(n)
            for node in ast.walk(tree)
            if isinstance(node, ast.If) and ast.unparse(node.test).endswith("TYPE_CHECKING")
            for n in ast.walk(node)
        }
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[: len(base) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                # "from pkg import sub" imports the submodule when there is one
                names = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in modules else mod for a in node.names]
            else:
                continue
            for n in names:
                while n and n not in modules:
                    n = n.rpartition(".")[0]
                if n and n != name:
                    targets.add(n)
        graph[name] = targets
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every elementary cycle found by depth-first search (one per strongly connected back edge)."""
    cycles, state, stack = [], {}, []

    def visit(u):
        state[u] = 1
        stack.append(u)
        for v in sorted(graph.get(u, ())):
            # a package's __init__ importing its own submodules is not a loop of concerns
            if v.startswith(u + "."):
                continue
            if state.get(v) == 1:
                cycles.append(stack[stack.index(v) :] + [v])
            elif v not in state:
                visit(v)
        stack.pop()
        state[u] = 2

    for u in sorted(graph):
        if u not in state:
            visit(u)
    return cycles


def test_no_import_cycle():
    cycles = find_cycles(project_imports())
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_no_package_imports_one_above_it():
    upward = []
    for mod, targets in project_imports().items():
        pkg = concern(mod)
        for t in targets:
            tp = concern(t)
            if tp == pkg:
                continue
            if pkg in LEAVES or LAYERS.index(tp) > LAYERS.index(pkg):
                upward.append(f"{mod} -> {t}")
    assert not upward, "imports against the layering: " + ", ".join(sorted(upward))


def test_the_checker_sees_a_cycle():
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c", "a"]]
    assert find_cycles({"p": {"p.x"}, "p.x": set()}) == []
