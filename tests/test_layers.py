"""The package's layers only point down: no import cycle between its modules, nor between its
top-level parts (a subpackage or a top module: ``envs``, ``rl``, ``registry``, ...), read from the
source's import statements (function-level imports too)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "crl_bench"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    """``{module: modules of crl_bench it imports}``; ``from crl_bench.x import y`` counts as
    ``crl_bench.x.y`` when that is a module, else ``crl_bench.x``."""
    modules = {_module_name(p): p for p in ROOT.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        out = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                out |= {a.name for a in node.names if a.name.split(".")[0] == "crl_bench"}
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "crl_bench":
                for a in node.names:
                    full = f"{node.module}.{a.name}"
                    out.add(full if full in modules else node.module)
        graph[name] = {m for m in out if m in modules and m != name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (a list of nodes, first repeated last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def _part(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2])


def _parts_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for a, bs in graph.items():
        if a == "crl_bench":
            continue  # the package's face names its parts
        out.setdefault(_part(a), set()).update(_part(b) for b in bs if _part(b) not in (_part(a), "crl_bench"))
    return out


def test_no_import_cycle_between_modules():
    assert _cycle(_imports()) is None, " -> ".join(_cycle(_imports()) or [])


def test_parts_only_import_downward():
    parts = _parts_graph(_imports())
    found = _cycle(parts)
    assert found is None, "an import runs back up: " + " -> ".join(found or [])


@pytest.mark.parametrize("graph, expected", [({"a": {"b"}, "b": {"a"}}, ["a", "b", "a"]),
                                             ({"a": {"b"}, "b": {"c"}, "c": set()}, None)])
def test_the_cycle_finder_finds_a_cycle(graph, expected):
    assert _cycle(graph) == expected


def test_the_registry_and_the_machinery_stay_below_the_tasks():
    graph = _imports()
    low = [m for m in graph if m == "crl_bench.registry" or m.startswith("crl_bench.envs")]
    up = {m: sorted(b for b in graph[m] if b.startswith(("crl_bench.tasks", "crl_bench.harness", "crl_bench.rl",
                                                          "crl_bench.methods"))) for m in low}
    assert not any(up.values()), {m: b for m, b in up.items() if b}
