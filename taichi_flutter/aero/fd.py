"""Flutter-derivative (FD) tables: the normalised transfer form, CSV I/O, interpolation.

The normalised aerodynamic transfer matrix
------------------------------------------
For harmonic motion ``x(t) = x0 exp(i omega t)`` the self-excited forces per unit span of a deck of
width ``B`` in the canonical convention ("B-up", :mod:`taichi_flutter.conventions`) are

    L / (q B) = sum_x Q_Lx(K) xhat,   D / (q B) = sum_x Q_Dx(K) xhat,   M / (q B^2) = sum_x Q_Mx(K) xhat,

with ``q = rho U^2 / 2``, ``K = B omega / U`` and the normalised motions ``xhat = (h/B, p/B, alpha)``.
Each entry is ``Q_fx = K^2 (FD_displacement + i FD_velocity)``; e.g. ``Q_Lh = K^2 (H4 + i H1)``,
``Q_Malpha = K^2 (A3 + i A2)``. :func:`transfer_from_fds` and :func:`fds_from_transfer` are the one
FD <-> transfer formula of the package; every aerodynamic model (tables, Theodorsen, quasi-steady,
rational functions) exposes ``transfer(K, amplitude=None) -> complex array (..., 3, 3)`` in this form,
rows (L, D, M), columns (h, p, alpha) as in ``conventions.AERO_FORCES`` / ``AERO_MOTIONS``.

CSV format: see ``docs/aero-data.md``.
"""

from __future__ import annotations

import csv
import math
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from taichi_flutter import conventions as cv

FORCE_INDEX = {f: i for i, f in enumerate(cv.AERO_FORCES)}
MOTION_INDEX = {x: i for i, x in enumerate(cv.AERO_MOTIONS)}
# (force, motion) -> (displacement FD, velocity FD), derived from conventions.FD_TERMS
TRANSFER_FDS: dict[tuple[str, str], tuple[str, str]] = {}
for _name, (_f, _x, _kind) in cv.FD_TERMS.items():
    _pair = list(TRANSFER_FDS.get((_f, _x), (None, None)))
    _pair[0 if _kind == "displacement" else 1] = _name
    TRANSFER_FDS[(_f, _x)] = tuple(_pair)
del _name, _f, _x, _kind, _pair


class FDDataError(ValueError):
    """Bad flutter-derivative data (message names file, row/column and value)."""


def transfer_from_fds(K, fds: dict) -> np.ndarray:
    """Normalised transfer matrices Q (..., 3, 3) from canonical ("B-up") FDs.

    Parameters
    ----------
    K : array_like, shape (...)
        Reduced frequency B omega / U.
    fds : dict
        ``{"H1": array (...), ...}`` in the canonical convention; missing FDs count as zero.
    """
    K = np.asarray(K, dtype=float)
    Q = np.zeros(K.shape + (3, 3), dtype=complex)
    for (f, x), (disp, vel) in TRANSFER_FDS.items():
        val = np.zeros(K.shape, dtype=complex)
        if disp in fds:
            val = val + np.asarray(fds[disp], dtype=float)
        if vel in fds:
            val = val + 1j * np.asarray(fds[vel], dtype=float)
        Q[..., FORCE_INDEX[f], MOTION_INDEX[x]] = K**2 * val
    return Q


def force_scale(B: float) -> np.ndarray:
    """(3, 3) entry-wise scale Df N turning normalised transfer entries into physical ones.

    Physical force per unit span (L, D, M) = 0.5 rho U^2 * (force_scale(B) * Q) @ (h, p, alpha): rows
    (L, D, M) carry Df = (B, B, B^2), columns (h, p, alpha) carry N = (1/B, 1/B, 1).
    """
    Df = np.array([B, B, B * B], dtype=float)
    Ninv = np.array([1.0 / B, 1.0 / B, 1.0])
    return Df[:, None] * Ninv[None, :]


def fds_from_transfer(K, Q) -> dict:
    """Canonical FDs (all 18) from normalised transfer matrices Q (..., 3, 3); inverse of
    :func:`transfer_from_fds`."""
    K = np.asarray(K, dtype=float)
    Q = np.asarray(Q)
    out = {}
    for (f, x), (disp, vel) in TRANSFER_FDS.items():
        q = Q[..., FORCE_INDEX[f], MOTION_INDEX[x]] / K**2
        out[disp] = np.real(q)
        out[vel] = np.imag(q)
    return {name: out[name] for name in cv.FD_NAMES}


# ---------------------------------------------------------------------------------------------------
@dataclass
class FDLevel:
    """FDs at one amplitude level, canonical convention, tabulated at ascending reduced velocity."""

    amplitude: float | None  # rad (or m for a heave amplitude), None for an amplitude-independent table
    Vr: np.ndarray  # U / (f B), strictly ascending
    fds: dict  # name -> array like Vr (canonical "B-up")
    _interp: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self._interp = {n: PchipInterpolator(self.Vr, v, extrapolate=True) for n, v in self.fds.items()}

    def evaluate(self, Vr) -> dict:
        return {n: f(Vr) for n, f in self._interp.items()}


@dataclass
class FDTable:
    """Amplitude-dependent FD table (canonical convention inside).

    Interpolation: PCHIP (shape-preserving, monotone between data) in reduced velocity U/(fB) at each
    amplitude level, then linear between the two bracketing amplitude levels (the paper's Eq. 33).
    Reduced velocities outside a level's range and amplitudes outside the levels' range raise
    ``ValueError`` unless ``extrapolate=True`` was set, which then warns naming the range (PCHIP's end
    polynomials in Vr; the end level held constant in amplitude).

    Attributes
    ----------
    levels : list of FDLevel, by ascending amplitude
    B : float, deck width the data refer to (m)
    convention : str, convention of the source (data are stored converted to "B-up")
    amplitude_dof : {"alpha", "h"}, whose amplitude labels the levels (torsion by default)
    available : tuple of FD names present in the source (others are zero)
    meta : dict, remaining header keys (source, static coefficients, ...)
    """

    levels: list
    B: float
    convention: str = cv.CANONICAL_FD_CONVENTION
    amplitude_dof: str = "alpha"
    available: tuple = ()
    meta: dict = field(default_factory=dict)
    source_path: str = "<memory>"
    extrapolate: bool = False

    # ----- construction ------------------------------------------------------------------------------
    @classmethod
    def from_arrays(cls, Vr, fds: dict, B: float, convention: str = "B-down", amplitudes=None,
                    amplitude_dof: str = "alpha", meta: dict | None = None, extrapolate: bool = False):
        """Build from arrays. ``fds[name]`` has shape (n_Vr,) or (n_levels, n_Vr); ``amplitudes`` (rad)
        has shape (n_levels,) or is None for one amplitude-independent level."""
        conv = cv.fd_convention(convention)
        Vr = np.asarray(Vr, dtype=float)
        order = np.argsort(Vr)
        amps = [None] if amplitudes is None else [float(a) for a in np.atleast_1d(amplitudes)]
        levels = []
        for j, amp in enumerate(amps):
            raw = {}
            for n, v in fds.items():
                v = np.asarray(v, dtype=float)
                raw[n] = (v if v.ndim == 1 else v[j])[order]
            levels.append(FDLevel(amp, Vr[order], cv.convert_fds(raw, conv, cv.CANONICAL_FD_CONVENTION)))
        return cls(levels=levels, B=float(B), convention=conv, amplitude_dof=amplitude_dof,
                   available=tuple(n for n in cv.FD_NAMES if n in fds), meta=dict(meta or {}),
                   extrapolate=extrapolate)

    # ----- properties ---------------------------------------------------------------------------------
    @property
    def amplitudes(self) -> np.ndarray | None:
        """Amplitude levels (rad for torsion), ascending; None for an amplitude-independent table."""
        if self.levels[0].amplitude is None:
            return None
        return np.array([lv.amplitude for lv in self.levels])

    @property
    def Vr_range(self) -> tuple[float, float]:
        """Reduced-velocity range common to all levels."""
        return (max(lv.Vr[0] for lv in self.levels), min(lv.Vr[-1] for lv in self.levels))

    @property
    def K_range(self) -> tuple[float, float]:
        lo, hi = self.Vr_range
        return (2 * np.pi / hi, 2 * np.pi / lo)

    def static_slopes(self) -> tuple[float | None, float | None]:
        """(dC_L/dalpha, dC_M/dalpha) per rad, B-based, from the header, or None where not given."""
        return (self.meta.get("dCL_dalpha"), self.meta.get("dCM_dalpha"))

    # ----- evaluation ---------------------------------------------------------------------------------
    def _bracket(self, amplitude):
        amps = self.amplitudes
        if amps is None:
            return [(self.levels[0], 1.0)]
        if amplitude is None:
            if len(amps) == 1:
                return [(self.levels[0], 1.0)]
            raise ValueError(f"{self.source_path}: FD table has {len(amps)} amplitude levels "
                             f"({self._amp_text(amps[0])}..{self._amp_text(amps[-1])}); give an amplitude")
        a = float(amplitude)
        if a < amps[0] - 1e-12 or a > amps[-1] + 1e-12:
            msg = (f"{self.source_path}: amplitude {self._amp_text(a)} outside the table's levels "
                   f"{self._amp_text(amps[0])}..{self._amp_text(amps[-1])}")
            if not self.extrapolate:
                raise ValueError(msg + " (extrapolation refused; set extrapolate=True to hold the end level)")
            warnings.warn(msg + ": holding the end level", RuntimeWarning, stacklevel=3)
            a = min(max(a, amps[0]), amps[-1])
        if len(amps) == 1:
            return [(self.levels[0], 1.0)]
        k = int(np.clip(np.searchsorted(amps, a, side="right") - 1, 0, len(amps) - 2))
        upper_weight = (a - amps[k]) / (amps[k + 1] - amps[k])  # Eq. 33
        return [(self.levels[k], 1.0 - upper_weight), (self.levels[k + 1], upper_weight)]

    def _amp_text(self, a):
        return f"{np.rad2deg(a):.4g} deg" if self.amplitude_dof == "alpha" else f"{a:.4g} m"

    def check_reduced_velocity(self, Vr, level):
        """ValueError (or, with ``extrapolate``, a RuntimeWarning) where a reduced velocity ``Vr`` lies outside
        the tabulated range of amplitude ``level``."""
        lo, hi = level.Vr[0], level.Vr[-1]
        bad = (Vr < lo * (1 - 1e-12)) | (Vr > hi * (1 + 1e-12))
        if np.any(bad):
            msg = (f"{self.source_path}: reduced velocity U/(fB) = {float(Vr[bad].flat[0]):.6g} outside the "
                   f"tabulated range {lo:.6g}..{hi:.6g}")
            if not self.extrapolate:
                raise ValueError(msg + " (extrapolation refused; set extrapolate=True to allow it)")
            warnings.warn(msg + ": extrapolating (PCHIP end polynomials)", RuntimeWarning, stacklevel=4)

    def fds(self, K=None, amplitude=None, *, Vr=None) -> dict:
        """Canonical FDs at reduced frequency ``K`` (or reduced velocity ``Vr``) and ``amplitude``."""
        if (K is None) == (Vr is None):
            raise ValueError("give exactly one of K and Vr")
        Vr = np.asarray(2 * np.pi / np.asarray(K, dtype=float) if Vr is None else Vr, dtype=float)
        out = {n: np.zeros(Vr.shape) for n in cv.FD_NAMES}
        for level, w in self._bracket(amplitude):
            self.check_reduced_velocity(Vr, level)
            for n, v in level.evaluate(Vr).items():
                out[n] = out[n] + w * v
        return out

    def transfer(self, K, amplitude=None) -> np.ndarray:
        """Normalised transfer matrices Q(K) (..., 3, 3) at ``amplitude`` (see module docstring)."""
        return transfer_from_fds(K, self.fds(K, amplitude))

    def fds_in(self, convention: str, K=None, amplitude=None, *, Vr=None) -> dict:
        """FDs converted to ``convention`` (only those available in the source)."""
        d = cv.convert_fds(self.fds(K, amplitude, Vr=Vr), cv.CANONICAL_FD_CONVENTION, convention)
        return {n: d[n] for n in self.available}


# ---------------------------------------------------------------------------------------------------
HEADER_KEYS = {"B", "convention", "source", "amplitude_dof", "dCL_dalpha", "dCM_dalpha", "CL", "CD", "CM",
               "dCD_dalpha", "description", "notes", "generated_by", "formula", "parameters"}
FLOAT_KEYS = {"B", "dCL_dalpha", "dCM_dalpha", "CL", "CD", "CM", "dCD_dalpha"}
AMPLITUDE_COLUMNS = {"amplitude_deg": "alpha", "amplitude_m": "h"}


def _parse_header(path, lines):
    meta = {}
    for lineno, line in lines:
        body = line.lstrip("#").strip()
        if not body or ":" not in body:
            continue
        key, value = body.split(":", 1)
        key, value = key.strip(), value.strip()
        if key not in HEADER_KEYS:
            continue  # free comment text
        meta[key] = (value, lineno)
    return meta


def read_fd_csv(path, *, extrapolate: bool = False) -> FDTable:
    """Read a flutter-derivative CSV file (format: ``docs/aero-data.md``).

    Raises
    ------
    FDDataError
        Naming the file, line/column and offending value: missing or unknown columns, non-numeric or NaN
        values, negative amplitude, non-monotone or repeated reduced velocity within a level, unknown
        convention, missing or non-positive B.
    """
    path = Path(path)
    if not path.is_file():
        raise FDDataError(f"{path}: no such FD file")
    text = path.read_text().splitlines()
    comments = [(i + 1, ln) for i, ln in enumerate(text) if ln.lstrip().startswith("#")]
    data = [(i + 1, ln) for i, ln in enumerate(text) if ln.strip() and not ln.lstrip().startswith("#")]
    meta, conv = _read_metadata(path, comments)
    if not data:
        raise FDDataError(f"{path}: no data rows")
    cols = _read_columns(path, *data[0], meta)
    rows = _read_rows(path, data[1:], cols.names)
    levels = _levels(path, rows, cols, conv)
    return FDTable(levels=levels, B=meta["B"], convention=conv, amplitude_dof=cols.amplitude_dof,
                   available=tuple(n for n in cv.FD_NAMES if n in cols.fds),
                   meta={k: v for k, v in meta.items() if k not in ("B", "convention")},
                   source_path=str(path), extrapolate=extrapolate)


def _read_metadata(path: Path, comments):
    """The ``# key: value`` header merged with the side file ``<name>.toml`` (a key in both must agree),
    numbers parsed; B (> 0) and the convention required. Returns (metadata, FD convention)."""
    meta_raw = _parse_header(path, comments)
    side = path.with_suffix(".toml")
    if side.is_file():
        with open(side, "rb") as fh:
            try:
                side_meta = tomllib.load(fh)
            except tomllib.TOMLDecodeError as exc:
                raise FDDataError(f"{side}: invalid TOML: {exc}") from None
        for key, value in side_meta.items():
            if key not in HEADER_KEYS:
                raise FDDataError(f"{side}: unknown key {key!r}; known: {', '.join(sorted(HEADER_KEYS))}")
            if key in meta_raw and str(meta_raw[key][0]) != str(value):
                raise FDDataError(f"{path}: header {key}: {meta_raw[key][0]!r} conflicts with {side} "
                                  f"{key} = {value!r}")
            meta_raw[key] = (str(value), f"{side.name}")
    meta = {}
    for key, (value, where) in meta_raw.items():
        if key in FLOAT_KEYS:
            try:
                meta[key] = float(value)
            except ValueError:
                raise FDDataError(f"{path}: header line {where}: {key}: {value!r} is not a number") from None
            if not math.isfinite(meta[key]):
                raise FDDataError(f"{path}: header line {where}: {key}: {value!r} is not finite")
        else:
            meta[key] = value
    if "B" not in meta:
        raise FDDataError(f"{path}: missing header '# B: <deck width in m>' (or B in {side.name})")
    if meta["B"] <= 0:
        raise FDDataError(f"{path}: header B: {meta['B']!r} must be positive (deck width, m)")
    if "convention" not in meta:
        raise FDDataError(f"{path}: missing header '# convention: <name>' (e.g. B-down, b-up)")
    try:
        conv = cv.fd_convention(meta["convention"])
    except ValueError as exc:
        raise FDDataError(f"{path}: header convention: {exc}") from None
    return meta, conv


@dataclass(frozen=True)
class _Columns:
    """The header row of an FD file: its column names and what each is."""

    names: list
    frequency: str  # the reduced-frequency column (cv.REDUCED_FREQUENCY_COLUMNS)
    amplitude: str | None  # amplitude_deg / amplitude_m, or None for one amplitude-independent level
    fds: list  # the FD columns
    amplitude_dof: str  # "alpha" or "h"


def _read_columns(path: Path, header_line: int, header: str, meta: dict) -> _Columns:
    """Check the header row: one reduced-frequency column, at most one amplitude column, FD columns, no
    unknown or repeated names; the amplitude's DOF agrees with the header's amplitude_dof."""
    columns = [c.strip().replace("*", "") for c in next(csv.reader([header]))]
    freq_cols = [c for c in columns if c in cv.REDUCED_FREQUENCY_COLUMNS]
    if len(freq_cols) != 1:
        raise FDDataError(f"{path}: line {header_line}: need exactly one reduced-frequency column among "
                          f"{', '.join(cv.REDUCED_FREQUENCY_COLUMNS)}; found {freq_cols or 'none'}")
    amp_cols = [c for c in columns if c in AMPLITUDE_COLUMNS]
    if len(amp_cols) > 1:
        raise FDDataError(f"{path}: line {header_line}: more than one amplitude column: {amp_cols}")
    fd_cols = [c for c in columns if c in cv.FD_TERMS]
    unknown = [c for c in columns if c not in cv.FD_TERMS and c not in cv.REDUCED_FREQUENCY_COLUMNS
               and c not in AMPLITUDE_COLUMNS]
    if unknown:
        raise FDDataError(f"{path}: line {header_line}: unknown column(s) {unknown}; FD columns are "
                          f"{', '.join(cv.FD_NAMES)}, amplitude column amplitude_deg (torsion, deg) or "
                          "amplitude_m (heave, m)")
    if len(set(columns)) != len(columns):
        raise FDDataError(f"{path}: line {header_line}: repeated column name in {columns}")
    if not fd_cols:
        raise FDDataError(f"{path}: line {header_line}: no FD columns (H1..H6, P1..P6, A1..A6)")
    amp_dof = AMPLITUDE_COLUMNS[amp_cols[0]] if amp_cols else meta.get("amplitude_dof", "alpha")
    if "amplitude_dof" in meta and amp_cols and meta["amplitude_dof"] != amp_dof:
        raise FDDataError(f"{path}: header amplitude_dof: {meta['amplitude_dof']!r} contradicts column "
                          f"{amp_cols[0]!r}")
    if amp_dof not in ("alpha", "h"):
        raise FDDataError(f"{path}: header amplitude_dof: {amp_dof!r}; use alpha or h")
    return _Columns(names=columns, frequency=freq_cols[0], amplitude=amp_cols[0] if amp_cols else None,
                    fds=fd_cols, amplitude_dof=amp_dof)


def _read_rows(path: Path, data, columns) -> list:
    """[(line number, {column: value})] of the data rows: every value a finite number."""
    rows = []
    for lineno, line in data:
        cells = next(csv.reader([line]))
        if len(cells) != len(columns):
            raise FDDataError(f"{path}: line {lineno}: {len(cells)} values for {len(columns)} columns")
        vals = {}
        for c, cell in zip(columns, cells):
            try:
                v = float(cell)
            except ValueError:
                raise FDDataError(f"{path}: line {lineno}, column {c}: {cell.strip()!r} is not a number") from None
            if not math.isfinite(v):
                raise FDDataError(f"{path}: line {lineno}, column {c}: value {cell.strip()!r} is not finite")
            vals[c] = v
        rows.append((lineno, vals))
    if not rows:
        raise FDDataError(f"{path}: header row but no data rows")
    return rows


def _levels(path: Path, rows, cols: _Columns, conv) -> list:
    """One FDLevel per amplitude (ascending), its reduced velocities strictly monotone in the file and
    sorted ascending, the FDs converted to the canonical convention."""
    fcol, fd_cols, amp_dof = cols.frequency, cols.fds, cols.amplitude_dof
    amp_cols = [cols.amplitude] if cols.amplitude else []
    groups: dict = {}
    for lineno, vals in rows:
        if vals[fcol] <= 0:
            raise FDDataError(f"{path}: line {lineno}, column {fcol}: {vals[fcol]!r} must be positive")
        amp = None
        if amp_cols:
            amp = vals[amp_cols[0]]
            if amp < 0:
                raise FDDataError(f"{path}: line {lineno}, column {amp_cols[0]}: negative amplitude {amp!r}")
        groups.setdefault(amp, []).append((lineno, vals))
    levels = []
    for amp in sorted(groups, key=lambda a: -1 if a is None else a):
        grp = groups[amp]
        K = cv.reduced_frequency_K(fcol, [v[fcol] for _, v in grp])
        Vr = cv.reduced_velocity(K)
        d = np.diff(Vr)
        if len(Vr) < 2:
            raise FDDataError(f"{path}: amplitude level {amp}: only one reduced velocity (line {grp[0][0]})")
        if not (np.all(d > 0) or np.all(d < 0)):
            i = int(np.nonzero(np.sign(d) != np.sign(d[0]))[0][0]) if np.any(d != 0) else 0
            if np.any(d == 0):
                i = int(np.nonzero(d == 0)[0][0])
            lineno, vals = grp[i + 1]
            raise FDDataError(f"{path}: line {lineno}, column {fcol}: {vals[fcol]!r} breaks the monotone "
                              f"order of reduced velocity within amplitude level {amp}")
        order = np.argsort(Vr)
        raw = {c: np.array([v[c] for _, v in grp])[order] for c in fd_cols}
        amp_si = None if amp is None else (np.deg2rad(amp) if amp_dof == "alpha" else amp)
        levels.append(FDLevel(amplitude=amp_si, Vr=Vr[order],
                              fds=cv.convert_fds(raw, conv, cv.CANONICAL_FD_CONVENTION)))
    return levels


def write_fd_csv(path, table: FDTable, *, convention: str = "B-down", column: str = "Vr",
                 header_lines: tuple = ()) -> None:
    """Write ``table`` as CSV in ``convention`` with reduced-velocity column ``column`` ("Vr" or "K").

    ``header_lines`` are extra free comment lines (without '#').
    """
    conv = cv.fd_convention(convention)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(table.available)
    amp_col = None
    if table.amplitudes is not None:
        amp_col = "amplitude_deg" if table.amplitude_dof == "alpha" else "amplitude_m"
    lines = [f"# {t}" for t in header_lines]
    lines += [f"# B: {table.B:.17g}", f"# convention: {conv}"]
    for k, v in table.meta.items():
        if k in HEADER_KEYS and k not in ("B", "convention"):
            lines.append(f"# {k}: {v}")
    cols = [column] + ([amp_col] if amp_col else []) + names
    lines.append(",".join(cols))
    for lv in table.levels:
        d = cv.convert_fds({n: lv.fds[n] for n in names}, cv.CANONICAL_FD_CONVENTION, conv)
        xcol = lv.Vr if column == "Vr" else 2 * np.pi / lv.Vr
        for i in range(len(lv.Vr)):
            row = [f"{xcol[i]:.10g}"]
            if amp_col:
                a = np.rad2deg(lv.amplitude) if table.amplitude_dof == "alpha" else lv.amplitude
                row.append(f"{a:.10g}")
            row += [f"{d[n][i]:.10g}" for n in names]
            lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n")
