"""Numeric ranges of the command line and of run options: ``start:stop:step`` (inclusive) or a comma list.

Here, not in ``commands/``, because the run layer (``runs/options.py``) parses them too and must not
depend on the command-line modules; ``commands/_common.py`` re-exports :func:`parse_range`.
"""

from __future__ import annotations

import numpy as np

from taichi_flutter.errors import UserError

__all__ = ["parse_range"]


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
