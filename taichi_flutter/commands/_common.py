"""Helpers shared by CLI subcommands: JSON output (:mod:`taichi_flutter.io.json_output`), numeric ranges."""

from __future__ import annotations

import numpy as np

from taichi_flutter.errors import UserError
from taichi_flutter.io.json_output import write_json  # noqa: F401 (the commands' JSON output, re-exported)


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
        raise UserError(f"{option} {text!r}: use start:stop:step (step > 0, stop >= start) or a comma list") from None
