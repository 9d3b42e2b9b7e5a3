"""Time-domain self-excited forces of one deck node from an RF model: NumPy reference.

The same update is written as Taichi functions in :mod:`taichi_flutter.aero.ti_funcs` (used by the
solvers); this module is the reference they are tested against, vectorised over a leading axis of
nodes/cases.

Per node, motions x = (h, p, alpha) in "B-up" (h up, p downwind, alpha nose-up; m, m, rad), forces
F = (L, D, M) per unit span (N/m, N/m, N m/m). For an RF level (``rational_function`` module docstring)

    F = Ma x'' + Ca x' + Ka x + q Df W phi,
    Ka = q Df P1 N,  Ca = q (B/U) Df P2 N,  Ma = q (B/U)^2 Df P3 N,

with q = rho U^2 / 2, Df = diag(B, B, B^2), N = diag(1/B, 1/B, 1), P1..P3 the 3x3 matrices of the
RF coefficients A1..A3, and W (3, S) the lag coefficients acting on the S lag states phi_s (each the
lag d_s of one normalised motion xhat_m(s)). Between amplitude levels k, k+1 every matrix is
interpolated with the weights of Eq. 33 (which interpolates the forces of Eqs. 30-31 exactly, the lag
states being shared).

Lag states (Eq. 24): phi_s' = -lambda_s phi_s + xhat_m(s)', lambda_s = d_s U / B, advanced by the
exponential integrator exact for motion linear over the step:

    phi_s(t + dt) = e^{-lambda dt} phi_s(t) + (1 - e^{-lambda dt}) / (lambda dt) * (xhat(t + dt) - xhat(t)).

Amplitude outside the RF levels: the time-domain force holds the end level and counts the steps
below/above the range (reported by the solvers; never silent).

Amplitude tracker
-----------------
Peak tracking of one coordinate (torsion by default): an extremum is detected when the increment
changes sign, its value refined by a parabola through the last three samples; at each extremum (each
half cycle) the half peak-to-peak distance to the previous extremum of the other kind is a new
amplitude estimate (and their midpoint a running-mean estimate). The tracked amplitude is smoothed,
A <- A + w (A_new - A) (w = ``smoothing``, default 0.5; the first estimate is taken as is). For a
sinusoid the estimate is exact (to the parabola's error, ~1e-5 at 50 samples a cycle) from the first
half cycle on. For a growing envelope it lags: the estimate at an extremum is the envelope about a
quarter period earlier, and exponential smoothing adds (1 - w)/w half periods (T/2 for w = 0.5); it
then holds until the next extremum. ``frozen`` mode holds a given amplitude.
"""

from __future__ import annotations

import numpy as np

from taichi_flutter.aero.fd import FORCE_INDEX, MOTION_INDEX, force_scale
from taichi_flutter.aero.rational_function import RFModel

TRACKER_FIELDS = ("x1", "x2", "ext", "ext_type", "amp", "mean", "n_est", "n_samples")
TRACKER_SIZE = len(TRACKER_FIELDS)
#: whether the stiffness term (the RF constant terms, Eq. 37) acts on the deck's mean twist: "included" (the
#: quasi-steady static load of Eqs. 35-36 on the mean too) or "excluded" (on the twist about its cycle mean)
MEAN_ANGLE = ("included", "excluded")
CYCLE_MEAN_FIELDS = ("sum", "count", "mean", "armed", "prev", "open", "cycles")
CYCLE_MEAN_SIZE = len(CYCLE_MEAN_FIELDS)


class TimeDomainRF:
    """Lag-state layout and level matrices of an :class:`RFModel` for time stepping.

    Attributes
    ----------
    state_motion : int array (S,), motion index (0 h, 1 p, 2 alpha) of each lag state
    state_d : float array (S,), B-based lag of each state
    P : array (n_levels, 3, 3, 3), [level, A1/A2/A3, force, motion]
    W : array (n_levels, 3, S), [level, force, state]
    amplitudes : array (n_levels,), rad (one level padded to two identical levels)
    """

    def __init__(self, rf: RFModel):
        self.rf = rf
        states: dict = {}
        nL = rf.n_levels
        for j in range(nL):
            for f, x in rf.components:
                fi, xi = FORCE_INDEX[f], MOTION_INDEX[x]
                for n in range(rf.n_lags):
                    if rf.lag_A[j, fi, xi, n] != 0.0:
                        states.setdefault((xi, float(rf.lag_d[j, fi, xi, n])), len(states))
        S = max(len(states), 1)
        self.state_motion = np.zeros(S, dtype=np.int32)
        self.state_d = np.ones(S)
        for (xi, d), s in states.items():
            self.state_motion[s] = xi
            self.state_d[s] = d
        P = np.moveaxis(rf.poly, -1, 1).copy()  # (L, 3 coef, 3 f, 3 x)
        W = np.zeros((nL, 3, S))
        for j in range(nL):
            for fi in range(3):
                for xi in range(3):
                    for n in range(rf.n_lags):
                        a = rf.lag_A[j, fi, xi, n]
                        if a != 0.0:
                            W[j, fi, states[(xi, float(rf.lag_d[j, fi, xi, n]))]] += a
        amps = np.zeros(1) if rf.amplitudes is None else np.asarray(rf.amplitudes, dtype=float)
        if nL == 1:
            P = np.concatenate([P, P])
            W = np.concatenate([W, W])
            amps = np.array([amps[0], amps[0] + 1.0])
        self.P, self.W, self.amplitudes = P, W, amps
        self.n_states = S
        self.n_levels = len(amps)

    # --- per-step pieces (vectorised over a leading axis) -------------------------------------------
    def bracket(self, amplitude):
        """Level index k, weight g1 of level k+1 (Eq. 33), flag (-1 below, 0 inside, +1 above range)."""
        a = np.asarray(amplitude, dtype=float)
        amps = self.amplitudes
        flag = np.where(a < amps[0], -1, np.where(a > amps[-1], 1, 0))
        ac = np.clip(a, amps[0], amps[-1])
        k = np.clip(np.searchsorted(amps, ac, side="right") - 1, 0, len(amps) - 2)
        g1 = (ac - amps[k]) / (amps[k + 1] - amps[k])
        return k, g1, flag

    def matrices(self, k, g1, U, B, rho):
        """Physical aerodynamic mass, damping, stiffness matrices (..., 3, 3) at the bracket (k, g1)."""
        U = np.asarray(U, dtype=float)
        P = (1 - g1)[..., None, None, None] * self.P[k] + g1[..., None, None, None] * self.P[k + 1]
        q = 0.5 * rho * U**2
        base = q[..., None, None] * force_scale(B)
        Ka = base * P[..., 0, :, :]
        Ca = base * (B / U)[..., None, None] * P[..., 1, :, :]
        Ma = base * ((B / U) ** 2)[..., None, None] * P[..., 2, :, :]
        return Ma, Ca, Ka

    def lag_force(self, phi, k, g1, U, B, rho):
        """Physical lag-state forces (..., 3) = q Df W phi at the bracket (k, g1)."""
        W = (1 - g1)[..., None, None] * self.W[k] + g1[..., None, None] * self.W[k + 1]
        q = 0.5 * rho * np.asarray(U, dtype=float) ** 2
        Df = force_scale(B)[:, 2]  # (B, B, B^2): the force normalisation
        return q[..., None] * Df * np.einsum("...fs,...s->...f", W, phi)

    def advance(self, phi, x_old, x_new, U, B, dt):
        """Lag states after a step with motion linear from ``x_old`` to ``x_new`` (..., 3), physical."""
        Ninv = np.array([1 / B, 1 / B, 1.0])
        dx = (np.asarray(x_new) - np.asarray(x_old)) * Ninv
        lam_dt = self.state_d * (np.asarray(U, dtype=float)[..., None] / B) * dt
        e = np.exp(-lam_dt)
        return e * phi + (-np.expm1(-lam_dt) / lam_dt) * dx[..., self.state_motion]

    def steady_lag_states(self, lam, x, U, B):
        """Lag states (..., S) of the motion ``x(t) = Re(x e^{lam t})`` at t = 0 after it has lasted for
        ever: ``phi_s = Re(lam xhat_m(s) / (lam + lambda_s))`` (the solution of Eq. 24 without its
        transient). ``x`` (..., 3) complex physical motions (m, m, rad), ``lam`` complex (1/s): a run started
        from a flutter mode with these states has no lag-state transient."""
        Ninv = np.array([1 / B, 1 / B, 1.0])
        xh = np.asarray(x, dtype=complex) * Ninv
        lam_s = self.state_d * (float(U) / B)
        return np.real(lam * xh[..., self.state_motion] / (lam + lam_s))


class AmplitudeTracker:
    """Peak tracker of one coordinate for ``n`` nodes/cases (NumPy reference; see module docstring).

    Parameters
    ----------
    n : int, number of tracked signals
    smoothing : float in (0, 1], weight w of each new half-cycle estimate
    initial : float or array (n,), amplitude reported before the first estimate
    frozen : None or float/array (n,), hold this amplitude instead of tracking
    """

    def __init__(self, n: int, smoothing: float = 0.5, initial=0.0, frozen=None):
        if not (0 < smoothing <= 1):
            raise ValueError(f"smoothing {smoothing!r} must be in (0, 1]")
        self.w = float(smoothing)
        self.state = np.zeros((n, TRACKER_SIZE))
        self.state[:, 4] = initial
        self.frozen = None if frozen is None else np.broadcast_to(np.asarray(frozen, dtype=float), (n,))

    @property
    def amplitude(self):
        return self.frozen.copy() if self.frozen is not None else self.state[:, 4].copy()

    @property
    def mean(self):
        return self.state[:, 5].copy()

    def update(self, x):
        """Feed one sample per signal (n,); returns the current amplitudes (n,)."""
        st = self.state
        x = np.asarray(x, dtype=float)
        for i in range(st.shape[0]):
            tracker_step(st[i], float(x[i]), self.w)
        return self.amplitude


def cycle_mean_step(st, x, new_minimum, guess):
    """One update of the cycle-mean estimator, state ``st`` (CYCLE_MEAN_FIELDS), with sample ``x`` (in place);
    ``new_minimum``: the amplitude tracker registered a new minimum at this sample; ``guess``: the mean until
    the first whole cycle is in (the tracker's midpoint of the extrema).

    The mean of a signal over its last whole cycle: the average of the samples from one upward crossing of
    the mean estimate to the next (a crossing counts once the tracker has seen a minimum since the last
    one, so ripple at the crossing cannot start a new cycle). The window's ends lie where the signal is at
    its mean, so they cost (pi/2) A (dt/T)^2 (A the amplitude, dt the sampling interval, T the period),
    not the A dt/T of ends at the extrema; and every harmonic averages out, whereas the midpoint of
    successive extrema (the tracker's ``mean``) is off by the even harmonics at the extrema
    (docs/self-excited-forces.md)."""
    s, n, mean, armed, prev, started, cycles = st
    if cycles == 0:
        mean = guess
    if armed and prev < mean <= x:
        if started:
            mean = s / n
            cycles += 1.0
        s, n, started, armed = 0.0, 0.0, 1.0, 0.0
    if started:
        s += x
        n += 1.0
    if new_minimum:
        armed = 1.0
    st[:] = (s, n, mean, armed, x, started, cycles)


def tracker_step(st, x, w):
    """One tracker update of state vector ``st`` (TRACKER_FIELDS) with sample ``x`` (in place)."""
    x1, x2, ext, ext_type, amp, mean, n_est, ns = st
    if ns >= 2:
        d1 = x1 - x2
        d2 = x - x1
        typ = 0.0
        if d1 > 0 and d2 <= 0:
            typ = 1.0
        elif d1 < 0 and d2 >= 0:
            typ = -1.0
        if typ != 0.0:
            den = x - 2 * x1 + x2
            xe = x1 - (x - x2) ** 2 / (8 * den) if den != 0 else x1
            if ext_type == 0.0:
                ext, ext_type = xe, typ
            elif typ == ext_type:
                if (typ > 0 and xe > ext) or (typ < 0 and xe < ext):
                    ext = xe
            else:
                a_new = abs(xe - ext) / 2
                m_new = (xe + ext) / 2
                if n_est == 0:
                    amp, mean = a_new, m_new
                else:
                    amp += w * (a_new - amp)
                    mean += w * (m_new - mean)
                n_est += 1
                ext, ext_type = xe, typ
    st[:] = (x, x1, ext, ext_type, amp, mean, n_est, ns + 1)
