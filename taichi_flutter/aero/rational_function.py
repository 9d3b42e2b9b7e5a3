"""Rational-function (RF) approximation of self-excited forces (Roger form; the paper's Eqs. 23-24, 30-37).

Normalisation (canonical "B-up", K = B omega / U, motions xhat = (h/B, p/B, alpha)): for each force
component f in (L, D, M) and motion x in (h, p, alpha)

    Q_fx(iK) = A1 + A2 (iK) + A3 (iK)^2 + sum_n A_n iK / (iK + d_n),

the Laplace-domain form of Eq. 24; in the time domain (``taichi_flutter.aero.timedomain``)

    L / (q B) = sum_x [A1 xhat + A2 (B/U) xhat' + A3 (B/U)^2 xhat'' + sum_n A_n phi_{x,n}],
    phi_{x,n}' = -(d_n U / B) phi_{x,n} + xhat',

(moment with q B^2). All coefficients are dimensionless and the lags d_n are B-based (R.T. Jones' flat
plate: 0.091, 0.6). With the paper's half-width b and dimensional coefficients, A1_paper(Lh) = A1,
A1_paper(Lalpha) = B A1 ... and d_paper = d / 2. The quasi-steady constraints (Eq. 37) read
A1_Lh = A1_Mh = 0, A1_Lalpha = dC_L/dalpha, A1_Malpha = dC_M/dalpha (B-based static slopes; the paper's
"b C_L'" with coefficients referred to b).

Amplitude dependence: one RF set per amplitude level; forces (hence transfer matrices) interpolated
linearly between the two bracketing levels (Eqs. 30-33).

Lag layouts: ``"level"`` (each level and component has its own lags, as the paper's Tables 3-6) and
``"shared"`` (one set of lags for all levels and components: the lag states then depend only on the
motion, 2 lags x 2 motions = 4 states per node).

RF file format (TOML): ``docs/aero-data.md``.
"""

from __future__ import annotations

import itertools
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from taichi_flutter import conventions as cv
from taichi_flutter.aero.fd import FORCE_INDEX, MOTION_INDEX, TRANSFER_FDS, fds_from_transfer

DEFAULT_COMPONENTS = (("L", "h"), ("L", "alpha"), ("M", "h"), ("M", "alpha"))
DEFAULT_LAG_BOUNDS = (0.02, 5.0)  # B-based


def component_key(f: str, x: str) -> str:
    return f"{f}{x}"


def parse_component(key: str) -> tuple[str, str]:
    f, x = key[0], key[1:]
    if f not in FORCE_INDEX or x not in MOTION_INDEX:
        raise ValueError(f"unknown RF component {key!r}; use e.g. Lh, Lalpha, Mh, Malpha, Dp")
    return f, x


def roger_transfer(K, poly, lag_d, lag_A) -> np.ndarray:
    """Roger-form transfer Q(iK) = A1 + A2 iK + A3 (iK)^2 + sum_n A_n iK/(iK + d_n).

    The one RF -> transfer (hence RF -> FD, via :func:`fds_from_transfer`) formula of the package.

    Parameters
    ----------
    K : array_like (...), reduced frequency B omega / U
    poly : array (..c, 3), [A1, A2, A3] per component (any leading shape c)
    lag_d, lag_A : arrays (..c, n_lags), B-based lags and their coefficients

    Returns
    -------
    complex array (...) + (..c)
    """
    K = np.asarray(K, dtype=float)
    s = 1j * K.reshape(K.shape + (1,) * (np.ndim(poly) - 1))
    poly = np.asarray(poly, dtype=float)
    out = poly[..., 0] + poly[..., 1] * s + poly[..., 2] * s**2
    lag_d = np.asarray(lag_d, dtype=float)
    lag_A = np.asarray(lag_A, dtype=float)
    for n in range(lag_d.shape[-1]):
        out = out + lag_A[..., n] * s / (s + lag_d[..., n])
    return out


@dataclass
class RFModel:
    """Amplitude-dependent Roger-form RF model (see module docstring).

    Attributes
    ----------
    amplitudes : ndarray (n_levels,) or None, amplitude levels (rad for torsion), ascending
    poly : ndarray (n_levels, 3, 3, 3), [level, force, motion, (A1, A2, A3)]
    lag_d, lag_A : ndarray (n_levels, 3, 3, n_lags), B-based lags and coefficients (0 where unused)
    components : tuple of (force, motion) fitted (others are zero)
    lag_layout : {"level", "shared"}
    B : float, deck width of the source data (m), for information
    amplitude_dof : "alpha" or "h"
    meta : dict (source, quasi-steady slopes, fit settings)
    """

    amplitudes: np.ndarray | None
    poly: np.ndarray
    lag_d: np.ndarray
    lag_A: np.ndarray
    components: tuple = DEFAULT_COMPONENTS
    lag_layout: str = "level"
    B: float = 1.0
    amplitude_dof: str = "alpha"
    meta: dict = field(default_factory=dict)
    extrapolate: bool = False
    source_path: str = "<memory>"

    @property
    def n_levels(self) -> int:
        return self.poly.shape[0]

    @property
    def n_lags(self) -> int:
        return self.lag_d.shape[-1]

    def level_weights(self, amplitude) -> list[tuple[int, float]]:
        """[(level index, weight)] of the bracketing levels for ``amplitude`` (Eq. 33)."""
        if self.amplitudes is None or self.n_levels == 1:
            return [(0, 1.0)]
        amps = self.amplitudes
        if amplitude is None:
            raise ValueError(f"{self.source_path}: RF model has {len(amps)} amplitude levels; give an amplitude")
        a = float(amplitude)
        if a < amps[0] - 1e-12 or a > amps[-1] + 1e-12:
            msg = (f"{self.source_path}: amplitude {np.rad2deg(a):.4g} deg outside the RF levels "
                   f"{np.rad2deg(amps[0]):.4g}..{np.rad2deg(amps[-1]):.4g} deg")
            if not self.extrapolate:
                raise ValueError(msg + " (extrapolation refused; set extrapolate=True to hold the end level)")
            warnings.warn(msg + ": holding the end level", RuntimeWarning, stacklevel=3)
            a = min(max(a, amps[0]), amps[-1])
        k = int(np.clip(np.searchsorted(amps, a, side="right") - 1, 0, len(amps) - 2))
        g1 = (a - amps[k]) / (amps[k + 1] - amps[k])
        return [(k, 1.0 - g1), (k + 1, g1)]

    def transfer(self, K, amplitude=None) -> np.ndarray:
        """Normalised transfer matrices Q (..., 3, 3) of the RF model at ``amplitude``."""
        K = np.asarray(K, dtype=float)
        Q = np.zeros(K.shape + (3, 3), dtype=complex)
        for lvl, w in self.level_weights(amplitude):
            Q = Q + w * roger_transfer(K, self.poly[lvl], self.lag_d[lvl], self.lag_A[lvl])
        return Q

    def fds(self, K=None, amplitude=None, *, Vr=None) -> dict:
        """Canonical FDs back-calculated from the RF coefficients."""
        if Vr is not None:
            K = 2 * np.pi / np.asarray(Vr, dtype=float)
        return fds_from_transfer(K, self.transfer(K, amplitude))

    def static_slopes(self):
        return (self.meta.get("dCL_dalpha"), self.meta.get("dCM_dalpha"))


# ---------------------------------------------------------------------------------------------------
@dataclass
class LevelReport:
    """Fit report of one amplitude level."""

    amplitude: float | None
    fd_errors: dict  # FD name -> {"rms_rel": RMS error / max |FD data|, "max_abs": max abs error}
    lags: dict  # component key -> list of lags
    lags_at_bound: list  # [(component key, lag)] lags within 0.1 % of a bound
    residual: float  # RMS of the normalised transfer residual


@dataclass
class FitReport:
    levels: list
    lag_layout: str
    lag_bounds: tuple
    n_lags: int
    use_A3: bool
    constraints: str

    def summary(self) -> dict:
        out = {"lag_layout": self.lag_layout, "n_lags": self.n_lags, "lag_bounds": list(self.lag_bounds),
               "use_A3": self.use_A3, "constraints": self.constraints, "levels": []}
        for lv in self.levels:
            out["levels"].append({
                "amplitude_deg": None if lv.amplitude is None else float(np.rad2deg(lv.amplitude)),
                "fd_errors": lv.fd_errors, "lags": lv.lags,
                "lags_at_bound": [list(x) for x in lv.lags_at_bound], "residual": lv.residual,
            })
        return out


#: a fit is flagged when its worst FD error (RMS error / max |data| of one FD at one level) exceeds this
MAX_FD_ERROR = 0.05
#: ... or when its flutter speed differs from the raw FDs' by more than this (relative), or has none
MAX_FLUTTER_DIFFERENCE = 0.02


def fit_warnings(report: FitReport | None, flutter_check=None) -> list[str]:
    """One line per level whose fit is poor: the worst FD error above :data:`MAX_FD_ERROR` (with the lags
    at their bounds; ``report`` None: an RF file, no fit report) and (``flutter_check``:
    :func:`taichi_flutter.frequency.section.rf_flutter_check`) a flutter speed of the RF model off the raw
    FDs' by more than :data:`MAX_FLUTTER_DIFFERENCE`, or missing."""
    out = []
    for lv in (report.levels if report is not None else []):
        where = "" if lv.amplitude is None else f"level {np.rad2deg(lv.amplitude):.4g} deg: "
        name, err = max(lv.fd_errors.items(), key=lambda kv: kv[1]["rms_rel"])
        if err["rms_rel"] > MAX_FD_ERROR:
            bound = f", {len(lv.lags_at_bound)} lags at their bounds" if lv.lags_at_bound else ""
            out.append(f"{where}poor RF fit: {name} error {100 * err['rms_rel']:.1f} % of its largest value "
                       f"(limit {100 * MAX_FD_ERROR:g} %){bound}")
    for chk in flutter_check or []:
        where = "" if chk["amplitude_deg"] is None else f"level {chk['amplitude_deg']:.4g} deg: "
        if chk["critical_speed_fd"] is None:
            continue
        if chk["critical_speed_rf"] is None:
            out.append(f"{where}the RF model has no flutter in the check's range, the FDs flutter at "
                       f"{chk['critical_speed_fd']:.4g} m/s")
        elif abs(chk["relative_difference"]) > MAX_FLUTTER_DIFFERENCE:
            out.append(f"{where}RF flutter speed {chk['critical_speed_rf']:.4g} m/s vs {chk['critical_speed_fd']:.4g} "
                       f"m/s of the FDs ({100 * chk['relative_difference']:+.1f} %, limit "
                       f"{100 * MAX_FLUTTER_DIFFERENCE:g} %)")
    return out


def _design(K, lags, use_A1, use_A3):
    """Real design matrix (2 n_K, n_unknowns) of Q(iK) for fixed lags; columns [A1?, A2, A3?, A_n...]."""
    s = 1j * K
    cols = []
    if use_A1:
        cols.append(np.ones_like(s))
    cols.append(s)
    if use_A3:
        cols.append(s**2)
    for d in lags:
        cols.append(s / (s + d))
    Z = np.stack(cols, axis=-1)
    return np.concatenate([Z.real, Z.imag], axis=0)


def _solve_component(K, Qd, lags, A1_fixed, use_A3, scale):
    """Linear least squares for the RF coefficients of one component with fixed lags.

    Returns (poly[3], lag_A[n], residual vector normalised by ``scale``)."""
    use_A1 = A1_fixed is None
    X = _design(K, lags, use_A1, use_A3)
    rhs = Qd - (0.0 if use_A1 else A1_fixed)
    y = np.concatenate([rhs.real, rhs.imag])
    coef, *_ = np.linalg.lstsq(X / scale, y / scale, rcond=None)
    res = (X @ coef - y) / scale
    i = 0
    A1 = coef[i] if use_A1 else A1_fixed
    i += 1 if use_A1 else 0
    A2 = coef[i]
    i += 1
    A3 = 0.0
    if use_A3:
        A3 = coef[i]
        i += 1
    return np.array([A1, A2, A3]), coef[i:], res


def _initial_lag_sets(n_lags, bounds):
    lo, hi = bounds
    grid = np.geomspace(max(lo * 1.5, 0.03), min(hi / 1.5, 3.0), 5)
    return [np.array(c) for c in itertools.combinations(grid, n_lags)]


def fit_rf(aero, *, n_lags: int = 2, lag_layout: str = "level", use_A3: bool = False,
           components=DEFAULT_COMPONENTS, lag_bounds=DEFAULT_LAG_BOUNDS, constraints: str = "quasi-steady",
           K=None, dCL_dalpha=None, dCM_dalpha=None) -> tuple[RFModel, FitReport]:
    """Fit Roger-form RFs to the FDs of ``aero`` (an FD table or any FD provider), level by level.

    Constrained nonlinear least squares (``scipy.optimize.least_squares``, trust-region reflective,
    bounded lags) over the lags, with the remaining coefficients solved linearly for the current lags
    (variable projection), from several starts. Residual: the normalised transfer Q = K^2 (FD_disp +
    i FD_vel) at the tabulated reduced frequencies, each component scaled by its largest |Q|.

    Parameters
    ----------
    aero : FDTable or provider with ``transfer(K, amplitude)``, ``amplitudes`` and (if K is None) levels
    n_lags : int, number of lag terms (m = 3 + n_lags in the paper's numbering; 2 gives m = 5)
    lag_layout : {"level", "shared"}
    use_A3 : bool, fit the acceleration (apparent-mass) coefficient A3 (default: zero, as the paper)
    components : iterable of (force, motion)
    lag_bounds : (lo, hi), B-based bounds of the lags (> 0)
    constraints : {"quasi-steady", "none"}; quasi-steady fixes A1 (Eq. 37): 0 for Lh, Mh (and every
        motion-h/p component), dC_L/dalpha for Lalpha, dC_M/dalpha for Malpha; slopes from the arguments
        or the provider's header (``dCL_dalpha``, ``dCM_dalpha``); without them A1 of Lalpha/Malpha is free.
    K : array, reduced frequencies to fit at (default: each level's tabulated points)

    Returns
    -------
    (RFModel, FitReport)
    """
    lo, hi = _check_fit_options(n_lags, lag_layout, lag_bounds, constraints)
    components = tuple(tuple(c) for c in components)
    sl = aero.static_slopes() if hasattr(aero, "static_slopes") else (None, None)
    dCL = dCL_dalpha if dCL_dalpha is not None else sl[0]
    dCM = dCM_dalpha if dCM_dalpha is not None else sl[1]
    amps = aero.amplitudes
    level_amps = [None] if amps is None else list(amps)
    fit = _LagFit(_fit_data(aero, level_amps, K), components, n_lags, (lo, hi), use_A3,
                  _quasi_steady_A1(constraints, dCL, dCM))
    nL = len(level_amps)
    if lag_layout == "shared":
        jobs = [(j, f, x) for j in range(nL) for (f, x) in components]
        shared = fit.best_lags(jobs)
        lag_sets = {job: shared for job in jobs}
    else:
        lag_sets = {(j, f, x): fit.best_lags([(j, f, x)]) for j in range(nL) for (f, x) in components}
    poly = np.zeros((nL, 3, 3, 3))
    lag_d = np.zeros((nL, 3, 3, n_lags))
    lag_A = np.zeros((nL, 3, 3, n_lags))
    reports = [fit.level(j, level_amps[j], lag_sets, poly[j], lag_d[j], lag_A[j]) for j in range(nL)]
    meta = {"source": getattr(aero, "source_path", "<memory>"), "fit_constraints": constraints}
    if dCL is not None:
        meta["dCL_dalpha"] = float(dCL)
    if dCM is not None:
        meta["dCM_dalpha"] = float(dCM)
    model = RFModel(amplitudes=None if amps is None else np.asarray(amps, dtype=float), poly=poly,
                    lag_d=lag_d, lag_A=lag_A, components=components, lag_layout=lag_layout,
                    B=float(getattr(aero, "B", 1.0)), amplitude_dof=getattr(aero, "amplitude_dof", "alpha"),
                    meta=meta)
    return model, FitReport(reports, lag_layout, (lo, hi), n_lags, use_A3, constraints)


def _check_fit_options(n_lags, lag_layout, lag_bounds, constraints):
    """(lo, hi) of ``lag_bounds``; ValueError for an option of :func:`fit_rf` out of its range."""
    if lag_layout not in ("level", "shared"):
        raise ValueError(f"lag_layout {lag_layout!r}: use 'level' or 'shared'")
    if constraints not in ("quasi-steady", "none"):
        raise ValueError(f"constraints {constraints!r}: use 'quasi-steady' or 'none'")
    lo, hi = map(float, lag_bounds)
    if not (0 < lo < hi):
        raise ValueError(f"lag_bounds {lag_bounds!r}: need 0 < lo < hi")
    if n_lags < 0:
        raise ValueError(f"n_lags {n_lags!r} must be >= 0")
    return lo, hi


def _quasi_steady_A1(constraints, dCL, dCM):
    """``A1(force, motion)``: the fixed A1 of a component (Eq. 37), None where it is fitted."""
    def A1_of(f, x):
        if constraints == "none":
            return None
        if x != "alpha":
            return 0.0
        if f == "L":
            return None if dCL is None else float(dCL)
        if f == "M":
            return None if dCM is None else float(dCM)
        return None
    return A1_of


def _fit_data(aero, level_amps, K):
    """Per level: (reduced frequencies K (n_K,), the provider's transfer Q (n_K, 3, 3)) to fit."""
    data = []
    for j, amp in enumerate(level_amps):
        Kj = 2 * np.pi / aero.levels[j].Vr if K is None else np.asarray(K, dtype=float)
        data.append((Kj, aero.transfer(Kj, amp)))
    return data


@dataclass
class _LagFit:
    """The variable-projection fit of :func:`fit_rf`: ``data`` per level (K, Q), the fitted components, the
    lag count and bounds, whether A3 is fitted, and the rule ``A1_of(force, motion)`` of the fixed A1."""

    data: list
    components: tuple
    n_lags: int
    bounds: tuple
    use_A3: bool
    A1_of: object

    def __post_init__(self):
        self.scales = {}  # (level, force, motion) -> max |Q| of that component (1 where it is zero)
        for j, (_, Qj) in enumerate(self.data):
            for (f, x) in self.components:
                sc = float(np.max(np.abs(Qj[:, FORCE_INDEX[f], MOTION_INDEX[x]])))
                self.scales[(j, f, x)] = sc if sc > 0 else 1.0

    def solve(self, job, lags):
        """(poly[3], lag_A[n], normalised residual) of component ``job`` = (level, force, motion)."""
        j, f, x = job
        Kj, Qj = self.data[j]
        q = Qj[:, FORCE_INDEX[f], MOTION_INDEX[x]]
        return _solve_component(Kj, q, lags, self.A1_of(f, x), self.use_A3, self.scales[job])

    def residual(self, lags, jobs):
        lags = np.sort(lags)
        return np.concatenate([self.solve(job, lags)[2] for job in jobs])

    def best_lags(self, jobs):
        """The lags (sorted) of the best of several bounded least-squares starts, shared by ``jobs``."""
        if self.n_lags == 0:
            return np.zeros(0)
        lo, hi = self.bounds
        best = None
        for x0 in _initial_lag_sets(self.n_lags, (lo, hi)):
            sol = least_squares(self.residual, x0, args=(jobs,), bounds=(lo, hi), method="trf",
                                x_scale="jac", xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=400)
            if best is None or sol.cost < best.cost:
                best = sol
        return np.sort(best.x)

    def level(self, j, amplitude, lag_sets, poly, lag_d, lag_A) -> LevelReport:
        """Fill level ``j``'s coefficients ``poly`` (3, 3, 3), ``lag_d``, ``lag_A`` (3, 3, n) with the lags
        ``lag_sets`` and report the fit against the data's FDs."""
        lo, hi = self.bounds
        Kj, Qj = self.data[j]
        res_all, lags_rep, at_bound = [], {}, []
        for (f, x) in self.components:
            lags = lag_sets[(j, f, x)]
            p, a, res = self.solve((j, f, x), lags)
            fi, xi = FORCE_INDEX[f], MOTION_INDEX[x]
            poly[fi, xi], lag_d[fi, xi], lag_A[fi, xi] = p, lags, a
            res_all.append(res)
            lags_rep[component_key(f, x)] = [float(v) for v in lags]
            at_bound += [(component_key(f, x), float(v)) for v in lags
                         if abs(v - lo) <= 1e-3 * lo or abs(v - hi) <= 1e-3 * hi]
        lag_d[lag_d == 0] = 1.0  # unused lag slots (components not fitted) keep d = 1 with A = 0 (harmless)
        errs = _fd_errors(Kj, Qj, roger_transfer(Kj, poly, lag_d, lag_A), self.components)
        return LevelReport(amplitude, errs, lags_rep, at_bound, float(np.sqrt(np.mean(np.concatenate(res_all) ** 2))))


def _fd_errors(K, Q_data, Q_fit, components) -> dict:
    """Per FD of the fitted components: RMS error relative to its largest |value| and largest |error|."""
    fd_data = fds_from_transfer(K, Q_data)
    fd_fit = fds_from_transfer(K, Q_fit)
    errs = {}
    for (f, x) in components:
        for name in TRANSFER_FDS[(f, x)]:
            dv, fv = fd_data[name], fd_fit[name]
            ref = float(np.max(np.abs(dv)))
            err = fv - dv
            errs[name] = {"rms_rel": float(np.sqrt(np.mean(err**2)) / ref) if ref > 0 else 0.0,
                          "max_abs": float(np.max(np.abs(err)))}
    return errs


# ---------------------------------------------------------------------------------------------------
RF_FORMAT = "taichi-flutter-rf"
RF_VERSION = 1


def save_rf_toml(path, model: RFModel, header: str = "") -> None:
    """Write ``model`` as a TOML RF coefficient file (format: ``docs/aero-data.md``)."""
    import tomli_w

    doc = {"format": RF_FORMAT, "version": RF_VERSION, "B": model.B, "amplitude_dof": model.amplitude_dof,
           "normalisation": "B-up: L/(qB), D/(qB), M/(qB^2) vs h/B, p/B, alpha; lags B-based",
           "lag_layout": model.lag_layout, "n_lags": model.n_lags,
           "components": [component_key(f, x) for f, x in model.components]}
    meta = {k: v for k, v in model.meta.items() if isinstance(v, (str, int, float, bool))}
    if meta:
        doc["meta"] = meta
    if model.lag_layout == "shared" and model.n_lags:
        f, x = model.components[0]
        doc["shared_lags"] = [float(v) for v in model.lag_d[0, FORCE_INDEX[f], MOTION_INDEX[x]]]
    levels = []
    for j in range(model.n_levels):
        lv = {}
        if model.amplitudes is not None:
            key = "amplitude_deg" if model.amplitude_dof == "alpha" else "amplitude_m"
            a = model.amplitudes[j]
            lv[key] = float(np.rad2deg(a)) if model.amplitude_dof == "alpha" else float(a)
        for f, x in model.components:
            fi, xi = FORCE_INDEX[f], MOTION_INDEX[x]
            c = {"A": [float(v) for v in model.poly[j, fi, xi]],
                 "lag_A": [float(v) for v in model.lag_A[j, fi, xi]]}
            if model.lag_layout == "level":
                c["lags"] = [float(v) for v in model.lag_d[j, fi, xi]]
            lv[component_key(f, x)] = c
        levels.append(lv)
    doc["level"] = levels
    text = tomli_w.dumps(doc)
    if header:
        text = "".join(f"# {ln}\n" for ln in header.splitlines()) + text
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


#: the keys of an RF file's top level (docs/aero-data.md); anything else is refused, as in model files
RF_TOP_LEVEL_KEYS = frozenset({"format", "version", "B", "amplitude_dof", "normalisation", "lag_layout", "n_lags",
                               "components", "meta", "shared_lags", "level"})


def load_rf_toml(path, *, extrapolate: bool = False) -> RFModel:
    """Read a TOML RF coefficient file; errors name the file, key and value."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such RF file")
    with open(path, "rb") as fh:
        try:
            doc = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: invalid TOML: {exc}") from None

    def need(d, key, where):
        if key not in d:
            raise ValueError(f"{path}: {where}: missing key {key!r}")
        return d[key]

    if doc.get("format") != RF_FORMAT:
        raise ValueError(f"{path}: format = {doc.get('format')!r}; expected {RF_FORMAT!r}")
    if doc.get("version") != RF_VERSION:
        raise ValueError(f"{path}: version = {doc.get('version')!r}; this reader knows {RF_VERSION}")
    unknown = sorted(set(doc) - RF_TOP_LEVEL_KEYS)
    if unknown:
        raise ValueError(f"{path}: unknown top-level key(s) {', '.join(map(repr, unknown))}; allowed: "
                         f"{', '.join(sorted(RF_TOP_LEVEL_KEYS))}")
    layout = need(doc, "lag_layout", "top level")
    if layout not in ("level", "shared"):
        raise ValueError(f"{path}: lag_layout = {layout!r}; use 'level' or 'shared'")
    n_lags = int(need(doc, "n_lags", "top level"))
    try:
        comps = tuple(parse_component(c) for c in need(doc, "components", "top level"))
    except ValueError as exc:
        raise ValueError(f"{path}: components: {exc}") from None
    amp_dof = doc.get("amplitude_dof", "alpha")
    levels = need(doc, "level", "top level")
    akey = "amplitude_deg" if amp_dof == "alpha" else "amplitude_m"
    has_amp = [akey in lv for lv in levels]
    if any(has_amp) and not all(has_amp):
        raise ValueError(f"{path}: every [[level]] needs {akey} when one has it")
    shared = None
    if layout == "shared" and n_lags:
        shared = np.asarray(need(doc, "shared_lags", "top level"), dtype=float)
        if shared.shape != (n_lags,):
            raise ValueError(f"{path}: shared_lags = {shared.tolist()} needs {n_lags} values")
    nL = len(levels)
    poly = np.zeros((nL, 3, 3, 3))
    lag_d = np.ones((nL, 3, 3, n_lags))
    lag_A = np.zeros((nL, 3, 3, n_lags))
    amps = []
    for j, lv in enumerate(levels):
        if all(has_amp):
            a = float(lv[akey])
            if a < 0:
                raise ValueError(f"{path}: level {j + 1}: {akey} = {a!r} is negative")
            amps.append(np.deg2rad(a) if amp_dof == "alpha" else a)
        extra = sorted(set(lv) - {akey} - {component_key(f, x) for f, x in comps})
        if extra:
            raise ValueError(f"{path}: level {j + 1}: unknown key(s) {', '.join(map(repr, extra))} (not in "
                             f"components, nor {akey})")
        for f, x in comps:
            key = component_key(f, x)
            c = need(lv, key, f"level {j + 1}")
            A = np.asarray(need(c, "A", f"level {j + 1}.{key}"), dtype=float)
            la = np.asarray(need(c, "lag_A", f"level {j + 1}.{key}"), dtype=float)
            ld = shared if layout == "shared" else np.asarray(need(c, "lags", f"level {j + 1}.{key}"), dtype=float)
            if A.shape != (3,) or la.shape != (n_lags,) or (n_lags and ld.shape != (n_lags,)):
                raise ValueError(f"{path}: level {j + 1}.{key}: A needs 3 values, lag_A and lags {n_lags}")
            if n_lags and np.any(ld <= 0):
                raise ValueError(f"{path}: level {j + 1}.{key}: lags {ld.tolist()} must be positive")
            if not (np.all(np.isfinite(A)) and np.all(np.isfinite(la))):
                raise ValueError(f"{path}: level {j + 1}.{key}: non-finite coefficient")
            fi, xi = FORCE_INDEX[f], MOTION_INDEX[x]
            poly[j, fi, xi] = A
            lag_A[j, fi, xi] = la
            if n_lags:
                lag_d[j, fi, xi] = ld
    amps_arr = np.array(amps) if amps else None
    if amps_arr is not None and np.any(np.diff(amps_arr) <= 0):
        raise ValueError(f"{path}: {akey} of the levels must be strictly ascending: "
                         f"{[lv[akey] for lv in levels]}")
    return RFModel(amplitudes=amps_arr, poly=poly, lag_d=lag_d, lag_A=lag_A, components=comps,
                   lag_layout=layout, B=float(doc.get("B", 1.0)), amplitude_dof=amp_dof,
                   meta=dict(doc.get("meta", {})), extrapolate=extrapolate, source_path=str(path))
