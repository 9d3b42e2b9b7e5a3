"""JSON output of results (``--json`` of the commands, the study's summary.json): NumPy arrays and
scalars are written as lists and numbers."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np


def _default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(path: str | Path | None, payload: dict) -> None:
    """Write ``payload`` to ``path`` as JSON (NumPy arrays become lists), replaced atomically through
    ``PATH.tmp`` (a full disk leaves the previous file, or none, never half of one). ``None`` writes
    nothing."""
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(payload, indent=2, default=_default) + "\n"
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
