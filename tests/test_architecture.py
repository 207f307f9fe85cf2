"""The package's import graph: free of cycles, and each layer importing only the layers below it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "etc_marl"

#: The layers, lowest first (docs/ARCHITECTURE.md): a module imports only from its own layer or lower ones.
LAYERS = {
    "etc_marl.util": 0,
    "etc_marl.scenario": 0,
    "etc_marl.models": 1,
    "etc_marl.core": 1,
    "etc_marl.baselines": 2,
    "etc_marl.envs": 3,
    "etc_marl.analysis": 4,
    "etc_marl.learning": 5,
    "etc_marl.reproduce": 5,
    "etc_marl.sweep": 5,
    "etc_marl.cli": 6,
}


def _module(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _graph() -> dict[str, set[str]]:
    modules = {_module(p): p for p in PKG.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for t in targets:
                if t in modules and t != mod:
                    graph[mod].add(t)
    return graph


def _layer(mod: str) -> int:
    for prefix, rank in sorted(LAYERS.items(), key=lambda kv: -len(kv[0])):
        if mod == prefix or mod.startswith(prefix + "."):
            return rank
    return 7  # etc_marl/__init__.py: the public API re-exports everything


def test_imports_use_absolute_paths():
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                assert node.level == 0, f"{path.relative_to(PKG.parent)}:{node.lineno}: relative import"


def test_the_import_graph_has_no_cycles():
    graph = _graph()
    state: dict[str, int] = {}

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycle = stack[stack.index(t) :] + [t] if t in stack else [m, t]
                pytest.fail("import cycle: " + " → ".join(cycle))
            if t not in state:
                visit(t, stack + [t])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


def test_each_layer_imports_only_lower_layers():
    bad = [
        f"{m} (layer {_layer(m)}) imports {t} (layer {_layer(t)})"
        for m, targets in _graph().items()
        for t in targets
        if _layer(t) > _layer(m) and not (m.startswith("etc_marl.") and t == "etc_marl")
    ]
    assert not bad, "\n".join(bad)
