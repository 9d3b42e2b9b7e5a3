"""Cycle-by-cycle amplitude envelope, and the stable amplitude and mean of an LCO (paper Sect. 5.2-5.3).

The paper reads, at each wind speed, the *stable amplitude* of the mid-span (and span-wise) torsion and
vertical displacement once the limit cycle has settled (Figs. 14-15), and the *mean* displacement of the
same stage (Figs. 18-19: the deck lifts up). Here:

* :func:`cycle_envelope` -- cuts the record into consecutive fundamental periods ``[t0 + k T, t0 + (k+1) T]``
  (``T = 1/f0``) and gives, per cycle, the maximum and minimum (sample extremum refined by a parabola
  through its neighbours), the amplitude ``(max - min) / 2`` and the mean (exact integral of the linear
  interpolant over the period, divided by ``T``): the growth envelope of the paper's Figs. 13, 22;
* :func:`stable_amplitude` -- the same quantities averaged over the last ``n_cycles`` cycles, and the
  *settled* criterion, reported with them: an LCO is settled when every cycle amplitude of the last
  ``n_cycles`` (default 20) lies within ``tol`` (default 1 %) of their mean (plus ``atol``, for records
  that decay to zero); ``settle_time`` is the start of the earliest cycle from which all later cycles
  satisfy the same bound;
* :func:`upcrossing_times` -- mean up-crossings of a history (cycle starts of the paper's ``T_n``);
* :func:`upcrossing_cycles` -- the amplitude of each cycle between successive up-crossings (the record's own
  cycles, no f0 needed: for comparing runs whose frequencies differ slightly, e.g. two integrators);
* :func:`lco_extrapolation` -- the LCO amplitude ``A_inf`` of a run that has not settled yet, from its
  cycle amplitudes fitted by ``A_inf + b exp(-t/tau)`` (the approach to a stable LCO is exponential near
  it; ``tau`` = the attraction time, given or fitted).

Amplitude here is half the peak-to-peak of the whole history, as the paper's stable amplitudes; the
amplitude of each harmonic component is :func:`taichi_flutter.analysis.harmonics.harmonic_components`.

Any layout works: time on ``axis``, e.g. (time,), (time, nodes, dofs), (cases, time, nodes, dofs) with
``axis=1``. ``f0`` may differ between series (one per case): give an array broadcastable to the shape of
``x`` without the time axis.

References
----------
Paper Sect. 5.2-5.3 (stable amplitude, mean displacement). Smith, J.O., Spectral Audio Signal Processing
(2011), quadratic interpolation of sampled extrema. Landau, L.D. & Lifshitz, E.M. / Stuart, J.T. (1960),
J. Fluid Mech. 9 (amplitude equation ``dA/dt = s A (1 - A^2/A_inf^2)``, the closed form the tests use).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from taichi_flutter.analysis.spectra import fundamental_frequency, parabolic_peak

__all__ = ["CycleEnvelope", "cycle_envelope", "StableAmplitude", "stable_amplitude", "upcrossing_times",
           "LCOExtrapolation", "lco_extrapolation", "upcrossing_cycles", "SETTLE_N_CYCLES", "SETTLE_TOL"]

SETTLE_N_CYCLES = 20
SETTLE_TOL = 0.01


@dataclass
class CycleEnvelope:
    """Per-cycle extrema, amplitude and mean (result of :func:`cycle_envelope`).

    Arrays have the shape of ``x`` with the time axis replaced by the cycle axis (``n_cycles`` = the
    largest count over the series; series with fewer cycles -- a higher ``f0`` gives more -- are padded
    with NaN at the end).

    Attributes
    ----------
    t_start, t_center : ndarray
        Cycle start and centre (s). 1-D (n_cycles,) for a scalar f0, else the full shape.
    maximum, minimum, amplitude, mean : ndarray
        Units of x; ``amplitude = (maximum - minimum) / 2``.
    f0 : float or ndarray
        Fundamental frequency used (Hz), per series.
    axis : int
        Cycle axis.
    """

    t_start: np.ndarray
    t_center: np.ndarray
    maximum: np.ndarray
    minimum: np.ndarray
    amplitude: np.ndarray
    mean: np.ndarray
    f0: object
    axis: int


def _integral_at(cum, y, fs, tq):
    """Integral from t = 0 to ``tq`` of the linear interpolant of ``y`` (last axis), ``cum`` its cumulative
    trapezoid at the samples; ``tq`` (...,) times inside the record."""
    n = y.shape[-1]
    pos = tq * fs
    i = np.clip(np.floor(pos).astype(int), 0, n - 2)
    tau = pos - i  # in samples, 0..1
    y0, y1 = y[..., i], y[..., i + 1]
    return cum[..., i] + (y0 * tau + 0.5 * (y1 - y0) * tau**2) / fs


def _cycles_one_f0(y, fs, f0, t0):
    """Cycle statistics of the series ``y`` (m, n) sharing one f0. Returns t_start (K,), and (m, K)
    arrays maximum, minimum, mean."""
    m, n = y.shape
    period = 1.0 / f0
    t_last = (n - 1) / fs
    n_cyc = int(np.floor((t_last - t0) * f0 + 1e-9))
    if n_cyc < 1:
        raise ValueError(f"record of {t_last:.4g} s after t0 = {t0} s holds no full cycle of f0 = {f0} Hz")
    a = t0 + np.arange(n_cyc) * period
    b = a + period
    s = np.ceil(a * fs - 1e-9).astype(int)
    e = np.minimum(np.floor(b * fs + 1e-9).astype(int), n - 1)
    width = int((e - s).max()) + 1
    idx = s[:, None] + np.arange(width)[None, :]
    inside = idx <= e[:, None]
    idx = np.minimum(idx, n - 1)
    vals = y[:, idx]  # (m, K, W)
    out = []
    for sign in (1.0, -1.0):
        v = np.where(inside, sign * vals, -np.inf)
        j = idx[np.arange(n_cyc)[None, :], np.argmax(v, axis=-1)]  # (m, K) sample index of the extremum
        jm, jp = np.clip(j - 1, 0, n - 1), np.clip(j + 1, 0, n - 1)
        rows = np.arange(m)[:, None]
        _, val = parabolic_peak(sign * y[rows, jm], sign * y[rows, j], sign * y[rows, jp])
        edge = (j == 0) | (j == n - 1)
        val = np.where(edge, sign * y[rows, j], val)
        out.append(sign * val)
    cum = np.concatenate([np.zeros((m, 1)), np.cumsum(0.5 * (y[:, 1:] + y[:, :-1]), axis=-1) / fs], axis=-1)
    mean = (_integral_at(cum, y, fs, b) - _integral_at(cum, y, fs, a)) / period
    return a, out[0], out[1], mean


def _series_view(x, axis, f0, fs):
    x = np.asarray(x, dtype=float)
    axis = axis % x.ndim
    xt = np.moveaxis(x, axis, -1)
    shape = xt.shape[:-1]
    y = xt.reshape(-1, xt.shape[-1])
    if f0 is None:
        f0_arr = np.atleast_1d(fundamental_frequency(y, fs))
        scalar = False
    else:
        scalar = np.ndim(f0) == 0
        f0_arr = np.broadcast_to(np.asarray(f0, dtype=float), shape).reshape(-1)
    if np.any(~(f0_arr > 0)):
        raise ValueError("f0 must be positive")
    return x, axis, shape, y, f0_arr, scalar


def cycle_envelope(x, fs: float, f0=None, *, axis: int = -1, t0: float = 0.0) -> CycleEnvelope:
    """Per-cycle maximum, minimum, amplitude and mean of histories.

    Parameters
    ----------
    x : array_like
        Histories, time along ``axis``.
    fs : float
        Sampling frequency (Hz); t = 0 at the first sample.
    f0 : float or array_like, optional
        Fundamental frequency (Hz): a scalar, or an array broadcastable to the shape of ``x`` without
        ``axis`` (one per case). Default: :func:`~taichi_flutter.analysis.spectra.fundamental_frequency`
        of each series.
    axis : int
        Time axis.
    t0 : float
        Start of the first cycle (s), e.g. an up-crossing (:func:`upcrossing_times`).

    Returns
    -------
    CycleEnvelope
    """
    x, axis, shape, y, f0_arr, scalar = _series_view(x, axis, f0, fs)
    groups = {}
    for i, f in enumerate(f0_arr):
        groups.setdefault(float(f), []).append(i)
    res = {}
    for f, rows in groups.items():
        res[f] = (rows, _cycles_one_f0(y[rows], fs, f, t0))
    k_max = max(r[1][0].size for r in res.values())
    m = y.shape[0]
    arrs = {k: np.full((m, k_max), np.nan) for k in ("t_start", "maximum", "minimum", "mean")}
    for f, (rows, (a, mx, mn, me)) in res.items():
        k = a.size
        arrs["t_start"][rows, :k] = a
        arrs["maximum"][rows, :k] = mx
        arrs["minimum"][rows, :k] = mn
        arrs["mean"][rows, :k] = me
    period = 1.0 / f0_arr[:, None]
    arrs["t_center"] = arrs["t_start"] + 0.5 * period
    back = lambda v: np.moveaxis(v.reshape(shape + (k_max,)), -1, axis)  # noqa: E731
    mx, mn = back(arrs["maximum"]), back(arrs["minimum"])
    if scalar:
        t_start, t_center = arrs["t_start"][0], arrs["t_center"][0]
        f0_out = float(f0_arr[0])
    else:
        t_start, t_center = back(arrs["t_start"]), back(arrs["t_center"])
        f0_out = f0_arr.reshape(shape)
    return CycleEnvelope(t_start=t_start, t_center=t_center, maximum=mx, minimum=mn, amplitude=0.5 * (mx - mn),
                         mean=back(arrs["mean"]), f0=f0_out, axis=axis)


@dataclass
class StableAmplitude:
    """Stable-stage amplitude and mean with the settled criterion (result of :func:`stable_amplitude`).

    Arrays have the shape of ``x`` without the time axis.

    Attributes
    ----------
    amplitude : ndarray
        Mean over the window of the per-cycle half peak-to-peak (units of x).
    mean : ndarray
        Mean value over the window (units of x).
    maximum, minimum : ndarray
        Mean over the window of the per-cycle maximum and minimum (the upward and downward excursions
        of an asymmetric vibration).
    settled : ndarray of bool
        ``variation <= tol`` (with ``atol``): the criterion.
    variation : ndarray
        ``max_j |a_j - a_mean| / a_mean`` over the window's cycle amplitudes ``a_j``.
    drift : ndarray
        Least-squares slope of the cycle amplitudes over the window, relative to their mean, per cycle
        (>0 still growing, <0 decaying).
    settle_time : ndarray
        Start (s) of the earliest cycle from which every later cycle amplitude is within the bound; NaN
        where not settled.
    window : (ndarray, ndarray)
        Start and end (s) of the window of the last ``n_cycles`` cycles.
    f0 : float or ndarray
        Fundamental frequency used (Hz).
    n_cycles, tol, atol : criterion parameters.
    """

    amplitude: np.ndarray
    mean: np.ndarray
    maximum: np.ndarray
    minimum: np.ndarray
    settled: np.ndarray
    variation: np.ndarray
    drift: np.ndarray
    settle_time: np.ndarray
    window: tuple
    f0: object
    n_cycles: int
    tol: float
    atol: float
    envelope: CycleEnvelope | None = field(default=None, repr=False)

    def report(self) -> str:
        """One-paragraph summary of the criterion and its outcome."""
        s = np.asarray(self.settled)
        lines = [f"settled criterion: every cycle amplitude of the last {self.n_cycles} cycles within "
                 f"{100 * self.tol:g} % of their mean (+ {self.atol:g} absolute)",
                 f"settled: {int(s.sum())} of {s.size} series; worst variation "
                 f"{100 * np.nanmax(self.variation):.3g} %, largest |drift| "
                 f"{100 * np.nanmax(np.abs(self.drift)):.3g} % per cycle"]
        if s.any():
            lines.append(f"latest settle time {np.nanmax(np.where(s, self.settle_time, np.nan)):.4g} s")
        return "\n".join(lines)


def stable_amplitude(x, fs: float, f0=None, *, axis: int = -1, n_cycles: int = SETTLE_N_CYCLES,
                     tol: float = SETTLE_TOL, atol: float = 0.0, t0: float = 0.0) -> StableAmplitude:
    """Stable amplitude and mean over the last ``n_cycles`` cycles, with the settled criterion.

    Parameters
    ----------
    x : array_like
        Histories, time along ``axis`` (e.g. (time, nodes, dofs) or (cases, time, nodes, dofs)).
    fs : float
        Sampling frequency (Hz).
    f0 : float or array_like, optional
        Fundamental frequency (Hz), see :func:`cycle_envelope`. Give the same f0 to all DOFs of a case
        (the flutter frequency): a DOF with a tiny amplitude may otherwise show another peak.
    axis : int
        Time axis.
    n_cycles : int
        Cycles of the window (default 20).
    tol : float
        Relative bound of the criterion (default 0.01).
    atol : float
        Absolute bound added to ``tol * a_mean`` (units of x; for series that decay to rest).
    t0 : float
        Start of the first cycle (s).

    Returns
    -------
    StableAmplitude
    """
    env = cycle_envelope(x, fs, f0, axis=axis, t0=t0)
    ax = env.axis
    get = lambda v: np.moveaxis(v, ax, -1)  # noqa: E731
    amp, mean, mx, mn = (get(v) for v in (env.amplitude, env.mean, env.maximum, env.minimum))
    shape = amp.shape[:-1]
    amp, mean, mx, mn = (v.reshape(-1, v.shape[-1]) for v in (amp, mean, mx, mn))
    t_start = np.broadcast_to(get(env.t_start) if np.ndim(env.t_start) > 1 else env.t_start,
                              shape + (amp.shape[-1],)).reshape(amp.shape)
    f0_arr = np.broadcast_to(np.asarray(env.f0, dtype=float), shape).reshape(-1)
    m = amp.shape[0]
    out = {k: np.full(m, np.nan) for k in ("amplitude", "mean", "maximum", "minimum", "variation", "drift",
                                           "settle_time", "w0", "w1")}
    settled = np.zeros(m, dtype=bool)
    n_valid = np.sum(~np.isnan(amp), axis=-1)
    if np.any(n_valid < n_cycles):
        raise ValueError(f"a series holds only {int(n_valid.min())} full cycles, fewer than n_cycles = {n_cycles}")
    for k_count in np.unique(n_valid):
        rows = np.flatnonzero(n_valid == k_count)
        sl = slice(k_count - n_cycles, k_count)
        a = amp[rows, sl]
        abar = a.mean(axis=-1)
        bound = tol * np.abs(abar) + atol
        dev = np.abs(a - abar[:, None])
        with np.errstate(divide="ignore", invalid="ignore"):
            out["variation"][rows] = dev.max(axis=-1) / np.abs(abar)
            jj = np.arange(n_cycles) - 0.5 * (n_cycles - 1)
            out["drift"][rows] = (a * jj).sum(-1) / (jj * jj).sum() / abar
        ok = dev.max(axis=-1) <= bound
        settled[rows] = ok
        out["amplitude"][rows] = abar
        out["mean"][rows] = mean[rows, sl].mean(axis=-1)
        out["maximum"][rows] = mx[rows, sl].mean(axis=-1)
        out["minimum"][rows] = mn[rows, sl].mean(axis=-1)
        # earliest cycle from which all later ones are within the bound
        within = np.abs(amp[rows, :k_count] - abar[:, None]) <= bound[:, None]
        bad_from_end = np.cumsum(~within[:, ::-1], axis=-1)[:, ::-1]  # bad cycles at or after each cycle
        first = np.argmax(bad_from_end == 0, axis=-1)
        all_bad_tail = bad_from_end[:, -1] != 0
        ts = t_start[rows, first]
        out["settle_time"][rows] = np.where(ok & ~all_bad_tail, ts, np.nan)
        out["w0"][rows] = t_start[rows, k_count - n_cycles]
        out["w1"][rows] = t_start[rows, k_count - 1] + 1.0 / f0_arr[rows]
    r = lambda v: v.reshape(shape)  # noqa: E731
    return StableAmplitude(amplitude=r(out["amplitude"]), mean=r(out["mean"]), maximum=r(out["maximum"]),
                           minimum=r(out["minimum"]), settled=r(settled), variation=r(out["variation"]),
                           drift=r(out["drift"]), settle_time=r(out["settle_time"]),
                           window=(r(out["w0"]), r(out["w1"])), f0=env.f0, n_cycles=int(n_cycles),
                           tol=float(tol), atol=float(atol), envelope=env)


def upcrossing_times(x, fs: float, level: float | None = None):
    """Times (s) at which a 1-D history crosses ``level`` upwards (linear interpolation between samples).

    Parameters
    ----------
    x : array_like (n,)
        History.
    fs : float
        Sampling frequency (Hz).
    level : float, optional
        Crossing level; default the mean of ``x`` (for a history with a drifting mean, pass the
        fundamental component of :func:`~taichi_flutter.analysis.harmonics.harmonic_components` and 0).

    Returns
    -------
    ndarray (n_crossings,)
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError("upcrossing_times takes a 1-D history")
    y = x - (x.mean() if level is None else float(level))
    i = np.flatnonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))
    return (i + y[i] / (y[i] - y[i + 1])) / fs


@dataclass
class LCOExtrapolation:
    """LCO amplitude extrapolated from a cycle envelope (result of :func:`lco_extrapolation`).

    Attributes
    ----------
    amplitude : float
        ``A_inf`` (units of the amplitudes).
    tau : float
        Attraction time (s): given, or fitted (NaN when the envelope is flat within round-off: then
        ``amplitude`` is its mean).
    tau_fitted : bool
        Whether ``tau`` was fitted.
    offset : float
        ``b``: the envelope's distance from ``A_inf`` at the first cycle used (units of the amplitudes).
    residual : float
        Largest |fit - envelope| (units of the amplitudes).
    covered : float
        Record length used / tau: the extrapolation is trustworthy when the record covers ~1 tau or more
        (the remaining distance ``b exp(-T/tau)`` is then measured, not guessed).
    n_cycles : int
        Cycles used.
    """

    amplitude: float
    tau: float
    tau_fitted: bool
    offset: float
    residual: float
    covered: float
    n_cycles: int


def lco_extrapolation(t, amplitude, tau: float | None = None, *, skip: int = 2) -> LCOExtrapolation:
    """LCO amplitude of a run approaching a stable limit cycle, from its cycle envelope.

    Near a stable LCO the amplitude obeys ``dA/dt = -(A - A_inf) / tau`` (the linearised amplitude
    equation; for Landau's ``dA/dt = s A (1 - A^2/A_inf^2)``, ``tau = 1/(2 s)``), so the cycle amplitudes
    are fitted by ``A_inf + b exp(-(t - t_1)/tau)``: linear least squares for a given ``tau`` (e.g. the
    frequency domain's ``1/(omega A dxi/dA)``), else ``tau`` is fitted too (a log-spaced scan of linear
    fits, refined by :func:`scipy.optimize.minimize_scalar`).

    Parameters
    ----------
    t : array_like (n,)
        Cycle times (s), e.g. ``CycleEnvelope.t_center``.
    amplitude : array_like (n,)
        Cycle amplitudes (NaN entries are dropped).
    tau : float, optional
        Attraction time (s); fitted when None.
    skip : int
        First cycles left out (the start-up of the run).

    Returns
    -------
    LCOExtrapolation
    """
    from scipy.optimize import minimize_scalar

    t, a = np.asarray(t, dtype=float).ravel(), np.asarray(amplitude, dtype=float).ravel()
    ok = np.isfinite(t) & np.isfinite(a)
    t, a = t[ok][skip:], a[ok][skip:]
    if len(a) < 4:
        raise ValueError(f"{len(a)} cycles after skipping {skip}: at least 4 are needed to extrapolate")
    ts = t - t[0]
    span = float(ts[-1])

    def fit(tau_):
        G = np.stack([np.ones_like(ts), np.exp(-ts / tau_)], axis=1)
        coef, *_ = np.linalg.lstsq(G, a, rcond=None)
        return coef, float(np.abs(G @ coef - a).max()), float(np.sum((G @ coef - a) ** 2))

    if tau is not None:
        if not tau > 0:
            raise ValueError(f"tau {tau!r} must be > 0 s")
        coef, res, _ = fit(float(tau))
        return LCOExtrapolation(float(coef[0]), float(tau), False, float(coef[1]), res, span / float(tau), len(a))
    if np.ptp(a) <= 1e-9 * max(np.abs(a).max(), 1e-300):
        return LCOExtrapolation(float(a.mean()), float("nan"), True, 0.0, float(np.ptp(a)), float("nan"), len(a))
    grid = span * np.logspace(-2, 2, 41)
    sse = [fit(g)[2] for g in grid]
    k = int(np.argmin(sse))
    lo, hi = np.log(grid[max(k - 1, 0)]), np.log(grid[min(k + 1, len(grid) - 1)])
    best = minimize_scalar(lambda z: fit(np.exp(z))[2], bounds=(lo, hi), method="bounded",
                           options={"xatol": 1e-6})
    tau_f = float(np.exp(best.x))
    coef, res, _ = fit(tau_f)
    return LCOExtrapolation(float(coef[0]), tau_f, True, float(coef[1]), res, span / tau_f, len(a))


def upcrossing_cycles(t, x):
    """Cycles of a 1-D history between its successive mean up-crossings.

    Parameters
    ----------
    t : array_like (n,)
        Uniform sample times (s).
    x : array_like (n,)
        History.

    Returns
    -------
    t_mid : ndarray (k,)
        Centre of each cycle (s).
    amplitude : ndarray (k,)
        Half the peak-to-peak of each cycle, extrema refined by the parabola through the extreme sample and
        its neighbours (:func:`~taichi_flutter.analysis.spectra.parabolic_peak`).
    up : ndarray (k + 1,)
        The up-crossing times (s).
    """
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    up = t[0] + upcrossing_times(x, 1.0 / float(np.median(np.diff(t))))
    xm = x - x.mean()

    def extreme(sel, sign):
        k = np.flatnonzero(sel)[np.argmax(sign * xm[sel])]
        return sign * float(parabolic_peak(sign * xm[k - 1], sign * xm[k], sign * xm[k + 1])[1])

    amps = []
    for a, b in zip(up[:-1], up[1:]):
        sel = (t > a) & (t < b)
        sel[[0, -1]] = False  # the parabola needs both neighbours
        amps.append(0.5 * (extreme(sel, 1.0) - extreme(sel, -1.0)))
    return 0.5 * (up[:-1] + up[1:]), np.array(amps), up
