"""Start motions of a batch: cases that start in a frequency-domain flutter-branch motion (``start = "lco"``,
:class:`taichi_flutter.time.flutter_start.BranchMotion`, the study's LCO starts) read their motions from a
file the spec names by path and SHA-256 (``start_motions``), so such a batch runs from its spec alone.

The file is a NumPy ``.npz`` written byte-for-byte reproducibly (fixed zip timestamps: the same motions give
the same SHA-256, so the spec hash is stable): ``case`` (K,) the case indices, ``lam`` (K,) complex
eigenvalues (1/s), ``x`` (K, n_dof) complex reduced-DOF vectors, ``x6`` (K, N, 6) complex nodal amplitudes,
``deck_motion`` (K, n_deck, 3) complex deck (h, p, alpha), ``speed`` (K,) m/s."""

from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path

import numpy as np

from taichi_flutter.errors import UserError

_KEYS = ("case", "lam", "x", "x6", "deck_motion", "speed")


def write_start_motions(path, motions: list) -> Path:
    """Write the (C,) list of BranchMotion or None (atomically, reproducibly)."""
    from numpy.lib import format as npformat

    idx = [c for c, m in enumerate(motions) if m is not None]
    arrays = {"case": np.array(idx, dtype=np.int64),
              "lam": np.array([motions[c].lam for c in idx], dtype=complex),
              "x": np.array([motions[c].x for c in idx], dtype=complex),
              "x6": np.array([motions[c].x6 for c in idx], dtype=complex),
              "deck_motion": np.array([motions[c].deck_motion for c in idx], dtype=complex),
              "speed": np.array([motions[c].speed for c in idx], dtype=float)}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as z:
            for key in _KEYS:
                buf = io.BytesIO()
                npformat.write_array(buf, np.ascontiguousarray(arrays[key]), allow_pickle=False)
                z.writestr(zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0)), buf.getvalue())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def read_start_motions(path, n_cases: int, lco_cases: list, where: str) -> list:
    """The (C,) list of BranchMotion (None for the other cases); UserError naming ``where`` when the file does
    not hold exactly the ``lco_cases``."""
    from taichi_flutter.time.flutter_start import BranchMotion

    try:
        with np.load(path, allow_pickle=False) as f:
            a = {k: f[k] for k in _KEYS}
    except (OSError, KeyError, ValueError) as exc:
        raise UserError(f"{where}: cannot read the start motions ({exc})") from None
    cases = [int(c) for c in a["case"]]
    if cases != list(lco_cases):
        raise UserError(f"{where}: holds the motions of cases {cases}, the spec starts cases {list(lco_cases)} "
                        f"in an LCO")
    out: list = [None] * n_cases
    for k, c in enumerate(cases):
        out[c] = BranchMotion(complex(a["lam"][k]), a["x"][k], a["x6"][k], a["deck_motion"][k], float(a["speed"][k]))
    return out
