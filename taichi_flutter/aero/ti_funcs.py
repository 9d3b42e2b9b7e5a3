"""Taichi functions of the per-node self-excited force update (same algebra as
:mod:`taichi_flutter.aero.timedomain`, the NumPy reference they are tested against).

Use from a kernel (any number of nodes x cases, flattened to ``row``)::

    rf = TiRF(TimeDomainRF(model))           # fields of the RF model (after backend.init())
    phi = make_lag_states(rf, n_rows)        # lag states, ti.field (n_rows, S)
    trk = make_tracker_states(n_rows, init)  # amplitude tracker states, ti.field (n_rows, 8)

    @ti.kernel
    def step(...):
        for row in range(n_rows):
            amp = tracker_update(trk, row, alpha, 0.5)
            k, g1, flag = rf_bracket(rf, amp)
            Ma, Ca, Ka = rf_matrices(rf, k, g1, U, B, rho)
            f_lag = rf_lag_force(rf, phi, row, k, g1, U, B, rho)
            ...                                  # structural update to x_new
            rf_lag_advance(rf, phi, row, U, B, dt, x_old, x_new)

Vectors are (h, p, alpha) for motions and (L, D, M) for forces, in the package's "B-up" sense.
"""


import numpy as np
import taichi as ti

from taichi_flutter.aero.timedomain import TRACKER_SIZE, TimeDomainRF


@ti.data_oriented
class TiRF:
    """Fields of a :class:`TimeDomainRF` (levels L, lag states S as compile-time sizes)."""

    def __init__(self, td: TimeDomainRF):
        from taichi_flutter import backend

        backend.init()
        self.L = int(td.n_levels)
        self.S = int(td.n_states)
        self.amps = ti.field(ti.f64, shape=self.L)
        self.P = ti.Matrix.field(3, 3, ti.f64, shape=(self.L, 3))
        self.W = ti.field(ti.f64, shape=(self.L, 3, self.S))
        self.sd = ti.field(ti.f64, shape=self.S)
        self.sm = ti.field(ti.i32, shape=self.S)
        self.amps.from_numpy(np.asarray(td.amplitudes, dtype=np.float64))
        self.P.from_numpy(np.ascontiguousarray(td.P, dtype=np.float64))
        self.W.from_numpy(np.ascontiguousarray(td.W, dtype=np.float64))
        self.sd.from_numpy(np.asarray(td.state_d, dtype=np.float64))
        self.sm.from_numpy(np.asarray(td.state_motion, dtype=np.int32))


def make_lag_states(rf: TiRF, n_rows: int):
    """Zeroed lag-state field (n_rows, S)."""
    return ti.field(ti.f64, shape=(n_rows, rf.S))


def make_tracker_states(n_rows: int, initial=0.0):
    """Tracker state field (n_rows, 8) with the initial amplitude set (``timedomain.TRACKER_FIELDS``)."""
    f = ti.field(ti.f64, shape=(n_rows, TRACKER_SIZE))
    st = np.zeros((n_rows, TRACKER_SIZE))
    st[:, 4] = initial
    f.from_numpy(st)
    return f


@ti.func
def rf_bracket(rf: ti.template(), amp: ti.f64):
    """Bracketing level k, weight g1 of level k+1 (Eq. 33), flag -1/0/+1 (below/inside/above; held)."""
    a = amp
    flag = 0
    if a < rf.amps[0]:
        flag = -1
        a = rf.amps[0]
    if a > rf.amps[rf.L - 1]:
        flag = 1
        a = rf.amps[rf.L - 1]
    k = 0
    for j in range(rf.L - 1):
        if a >= rf.amps[j]:
            k = j
    g1 = (a - rf.amps[k]) / (rf.amps[k + 1] - rf.amps[k])
    return k, g1, flag


@ti.func
def rf_scale(B: ti.f64):
    """Df N scaling of (force, motion) entries: rows L, D, M; columns h, p, alpha."""
    return ti.Matrix([[1.0, 1.0, B], [1.0, 1.0, B], [B, B, B * B]], ti.f64)


@ti.func
def rf_matrices(rf: ti.template(), k: ti.i32, g1: ti.f64, U: ti.f64, B: ti.f64, rho: ti.f64):
    """Physical aerodynamic (mass, damping, stiffness) 3x3 matrices at the bracket (k, g1)."""
    q = 0.5 * rho * U * U
    base = q * rf_scale(B)
    Ka = base * ((1.0 - g1) * rf.P[k, 0] + g1 * rf.P[k + 1, 0])
    Ca = (B / U) * base * ((1.0 - g1) * rf.P[k, 1] + g1 * rf.P[k + 1, 1])
    Ma = (B / U) ** 2 * base * ((1.0 - g1) * rf.P[k, 2] + g1 * rf.P[k + 1, 2])
    return Ma, Ca, Ka


@ti.func
def about_mean(x, m: ti.template(), mean: ti.f64):
    """Motion ``x`` with ``mean`` taken from component ``m``: what the stiffness term (the RF constant terms,
    Eq. 37) acts on where the deck's mean twist is left out of it (``mean_angle = "excluded"``)."""
    y = ti.Vector([x[0], x[1], x[2]], ti.f64)
    y[m] -= mean
    return y


@ti.func
def rf_lag_force(rf: ti.template(), phi: ti.template(), row: ti.i32, k: ti.i32, g1: ti.f64, U: ti.f64,
                 B: ti.f64, rho: ti.f64):
    """Physical lag-state forces (L, D, M) = q Df W phi at the bracket (k, g1)."""
    acc = ti.Vector([0.0, 0.0, 0.0], ti.f64)
    for s in range(rf.S):
        p = phi[row, s]
        for f in ti.static(range(3)):
            acc[f] += ((1.0 - g1) * rf.W[k, f, s] + g1 * rf.W[k + 1, f, s]) * p
    q = 0.5 * rho * U * U
    return q * ti.Vector([B * acc[0], B * acc[1], B * B * acc[2]], ti.f64)


@ti.func
def rf_lag_advance(rf: ti.template(), phi: ti.template(), row: ti.i32, U: ti.f64, B: ti.f64, dt: ti.f64,
                   x_old, x_new):
    """Advance the lag states of ``row`` over a step with motion linear from x_old to x_new (Eq. 24)."""
    dx = ti.Vector([(x_new[0] - x_old[0]) / B, (x_new[1] - x_old[1]) / B, x_new[2] - x_old[2]], ti.f64)
    for s in range(rf.S):
        lam_dt = rf.sd[s] * U / B * dt
        e = ti.exp(-lam_dt)
        m = rf.sm[s]
        d = dx[0]
        if m == 1:
            d = dx[1]
        elif m == 2:
            d = dx[2]
        phi[row, s] = e * phi[row, s] + (1.0 - e) / lam_dt * d


@ti.func
def cycle_mean_update(cm: ti.template(), row: ti.i32, x: ti.f64, new_minimum: ti.i32, guess: ti.f64):
    """One cycle-mean update of ``row`` (``timedomain.cycle_mean_step``, the NumPy reference)."""
    s = cm[row, 0]
    n = cm[row, 1]
    mean = cm[row, 2]
    armed = cm[row, 3]
    prev = cm[row, 4]
    started = cm[row, 5]
    cycles = cm[row, 6]
    if cycles == 0.0:
        mean = guess
    if armed != 0.0 and prev < mean and mean <= x:
        if started != 0.0:
            mean = s / n
            cycles += 1.0
        s = 0.0
        n = 0.0
        started = 1.0
        armed = 0.0
    if started != 0.0:
        s += x
        n += 1.0
    if new_minimum != 0:
        armed = 1.0
    cm[row, 0] = s
    cm[row, 1] = n
    cm[row, 2] = mean
    cm[row, 3] = armed
    cm[row, 4] = x
    cm[row, 5] = started
    cm[row, 6] = cycles


@ti.func
def tracker_update(trk: ti.template(), row: ti.i32, x: ti.f64, w: ti.f64) -> ti.f64:
    """One amplitude-tracker update (``timedomain.tracker_step``); returns the tracked amplitude."""
    x1 = trk[row, 0]
    x2 = trk[row, 1]
    ext = trk[row, 2]
    ext_type = trk[row, 3]
    amp = trk[row, 4]
    mean = trk[row, 5]
    n_est = trk[row, 6]
    ns = trk[row, 7]
    if ns >= 2.0:
        d1 = x1 - x2
        d2 = x - x1
        typ = 0.0
        if d1 > 0.0 and d2 <= 0.0:
            typ = 1.0
        elif d1 < 0.0 and d2 >= 0.0:
            typ = -1.0
        if typ != 0.0:
            den = x - 2.0 * x1 + x2
            xe = x1
            if den != 0.0:
                xe = x1 - (x - x2) ** 2 / (8.0 * den)
            if ext_type == 0.0:
                ext = xe
                ext_type = typ
            elif typ == ext_type:
                if (typ > 0.0 and xe > ext) or (typ < 0.0 and xe < ext):
                    ext = xe
            else:
                a_new = ti.abs(xe - ext) / 2.0
                m_new = (xe + ext) / 2.0
                if n_est == 0.0:
                    amp = a_new
                    mean = m_new
                else:
                    amp += w * (a_new - amp)
                    mean += w * (m_new - mean)
                n_est += 1.0
                ext = xe
                ext_type = typ
    trk[row, 0] = x
    trk[row, 1] = x1
    trk[row, 2] = ext
    trk[row, 3] = ext_type
    trk[row, 4] = amp
    trk[row, 5] = mean
    trk[row, 6] = n_est
    trk[row, 7] = ns + 1.0
    return amp
