"""The run layer does not depend on the command line: no module of ``taichi_flutter/runs/`` imports
``taichi_flutter.commands`` (at module level or inside a function), so a sweep, a study or a user script
uses the run layer without the CLI modules. ``parse_range`` lives in ``runs/ranges.py``; ``commands/_common``
re-exports the same function."""

from __future__ import annotations

import ast
from pathlib import Path

RUNS = Path(__file__).resolve().parents[2] / "taichi_flutter" / "runs"


def imported_modules(path: Path) -> set:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_run_layer_imports_no_command_module():
    bad = {p.name: sorted(m for m in imported_modules(p) if m.startswith("taichi_flutter.commands"))
           for p in sorted(RUNS.glob("*.py"))}
    assert not {k: v for k, v in bad.items() if v}


def test_parse_range_reexported():
    from taichi_flutter.commands import _common
    from taichi_flutter.runs.ranges import parse_range

    assert _common.parse_range is parse_range
    assert parse_range("85:105:5", "--speeds").tolist() == [85.0, 90.0, 95.0, 100.0, 105.0]
