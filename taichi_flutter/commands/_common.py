"""Helpers shared by CLI subcommands: JSON output, numeric ranges."""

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


def parse_range(text: str, option: str) -> np.ndarray:
    """'a:b:c' -> a, a + c, ..., b (inclusive); 'a,b' -> the list. Bad text raises UserError naming the
    option and the value."""
    try:
        if ":" in text:
            a, b, c = (float(v) for v in text.split(":"))
            if not (c > 0 and b >= a):
                raise ValueError
            return np.round(np.arange(a, b + 0.5 * c, c), 12)
        vals = np.array([float(v) for v in text.split(",")])
        if vals.size == 0:
            raise ValueError
        return vals
    except ValueError:
        from taichi_flutter.errors import UserError

        raise UserError(f"{option} {text!r}: use start:stop:step (step > 0, stop >= start) or a comma list") from None
