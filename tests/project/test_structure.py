"""Structure rules the import-linter contract cannot state: no import circles anywhere
(function-local imports included), and no function too long to read."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


PACKAGES = ("placement", "strategies", "surrogates", "benchmarks")


def _modules() -> dict[str, Path]:
    """Every module of the four packages by dotted name (a package by its own name)."""
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            out[
                ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
            ] = path
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The modules of ``known`` that module ``name`` imports anywhere (in functions too;
    relative imports resolved; ``from a import b`` is module ``a.b`` where that is one)."""
    here = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = here.split(".")[: len(here.split(".")) - node.level + 1]
                base = ".".join([*parts, *([node.module] if node.module else [])])
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base
                       for a in node.names]  # fmt: skip
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:  # a name inside a module: the module
                target = target.rpartition(".")[0]
            if target and target != name:
                out.add(target)
    return out


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt] if nxt in path else [node, nxt]
            if state.get(nxt) is None and (found := visit(nxt, [*path, nxt])):
                return found
        state[node] = 2
        return None

    for node in sorted(graph):
        if state.get(node) is None and (found := visit(node, [node])):
            return found
    return None


def test_no_import_circles_anywhere():
    """No module of the four packages reaches itself through imports, the function-local
    ones included (import-linter checks the layers, not the order inside one)."""
    modules = _modules()
    graph = {name: _imports(name, path, set(modules)) for name, path in modules.items()}
    assert "strategies.helpers.screening" in graph["strategies.greedy"]  # relative imports are seen
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_the_cycle_finder_sees_a_circle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


#: The longest function body allowed in placement/, in lines of code (its docstring aside).
MAX_LINES = 80


def test_no_function_in_placement_is_too_long_to_read():
    long = []
    for path in sorted((ROOT / "placement").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            first = node.body[0]
            has_doc = isinstance(first, ast.Expr) and isinstance(
                getattr(first, "value", None), ast.Constant
            ) and isinstance(first.value.value, str)  # fmt: skip
            start = first.end_lineno + 1 if has_doc and len(node.body) > 1 else first.lineno
            lines = node.end_lineno - start + 1
            if lines > MAX_LINES:
                long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines})")
    assert not long, "\n".join(long)


def test_the_first_paths_of_moved_modules_are_the_modules_themselves():
    """``placement.api``, ``placement.config``, ``placement.runfile`` and ``placement.stats``
    are what users import; they are the moved modules themselves, so a patch on one is seen
    by the other."""
    import importlib

    for name in ("api", "config", "runfile"):
        first = importlib.import_module(f"placement.{name}")
        assert first is importlib.import_module(f"placement.run.{name}"), name
    assert importlib.import_module("placement.stats") is importlib.import_module(
        "placement.evaluation.stats"
    )
    from placement.api import select_sensors
    from placement.config import RunConfig, VerifyConfig
    from placement.sections import VerifyConfig as section

    assert select_sensors.__module__ == "placement.run.api" and VerifyConfig is section
    assert RunConfig.__module__ == "placement.run.config"
