"""The package's import graph: no cycle, no import inside a function, app -> calib_core only."""
import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
# the server's modules load only for the commands that need them (they cost every other command ~1 s)
DEFERRED = {"app.cli"}


def modules(package: str) -> dict[str, Path]:
    """Dotted module name -> file, for every module of ``package``."""
    out = {}
    for path in sorted((REPO / package).rglob("*.py")):
        parts = list(path.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imported(name: str, path: Path, node) -> list[str]:
    """Absolute module names an import statement of module ``name`` may load."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    base = package[:len(package) - node.level + 1] if node.level else []
    source = ".".join(base + ([node.module] if node.module else []))
    return [source] + [f"{source}.{a.name}" for a in node.names]


def graph(names: dict[str, Path]) -> dict[str, set]:
    """Module -> the package modules its top-level imports load."""
    edges = {}
    for name, path in names.items():
        tree = ast.parse(path.read_text())
        targets = {t for node in tree.body if isinstance(node, (ast.Import, ast.ImportFrom))
                   for t in imported(name, path, node)}
        edges[name] = {t for t in targets if t in names and t != name}
    return edges


def cycle(edges: dict[str, set]) -> list[str] | None:
    """One import cycle of the graph, or None."""
    state, stack = {}, []

    def visit(u):
        state[u] = "open"
        stack.append(u)
        for v in sorted(edges[u]):
            if state.get(v) == "open":
                return stack[stack.index(v):] + [v]
            if v not in state and (found := visit(v)):
                return found
        stack.pop()
        state[u] = "done"
        return None

    for u in sorted(edges):
        if u not in state and (found := visit(u)):
            return found
    return None


ALL = {**modules("calib_core"), **modules("app")}


def test_no_import_cycle():
    assert cycle(graph(ALL)) is None


def test_the_cycle_check_finds_one():
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


@pytest.mark.parametrize("name", sorted(set(ALL) - DEFERRED))
def test_no_import_inside_a_function(name):
    tree = ast.parse(ALL[name].read_text())
    inner = [f"line {sub.lineno}" for node in ast.walk(tree)
             if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
             for sub in ast.walk(node) if isinstance(sub, (ast.Import, ast.ImportFrom))]
    assert not inner, f"{name}: import inside a function at {', '.join(inner)}"


def test_the_library_never_imports_the_service():
    edges = graph(ALL)
    assert not [(u, v) for u in edges if u.startswith("calib_core") for v in edges[u] if v.startswith("app")]
