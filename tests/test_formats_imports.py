"""modfit.formats has no import cycles; its bottom module imports nothing of ours above it."""

from __future__ import annotations

import ast
from pathlib import Path

FORMATS = Path(__file__).resolve().parents[1] / "modfit" / "formats"


def _imports(path: Path) -> set[str]:
    """Every ``modfit...`` module a file imports, at the top or inside functions."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("modfit"):
                out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("modfit"))
    return out


def _graph() -> dict[str, set[str]]:
    return {
        f"modfit.formats.{p.stem}": {m for m in _imports(p) if m.startswith("modfit.formats.")}
        for p in FORMATS.glob("*.py")
        if p.stem != "__init__"
    }


def test_no_import_cycles_inside_formats():
    graph = _graph()
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            assert state.get(nxt) != 1, f"import cycle: {' -> '.join([*path, nxt])}"
            if nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])


def test_log_and_validate_do_not_import_each_other():
    graph = _graph()
    assert "modfit.formats.validate" not in graph["modfit.formats.meta"]
    assert "modfit.formats.log" not in graph["modfit.formats.validate"]
    assert "modfit.formats.log" not in graph["modfit.formats.meta"]


def test_bottom_module_and_readers_do_not_import_the_package_root():
    assert _imports(FORMATS / "meta.py") <= {"modfit.errors", "modfit.agent.spec", "modfit.common"}
    for path in FORMATS.glob("*.py"):
        assert "modfit" not in _imports(path), f"{path.name} imports the package root"
