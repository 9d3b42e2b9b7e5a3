"""2-DOF section model in the time domain with RF lag states (Taichi, many wind speeds at once).

Equations: the structure of :class:`taichi_flutter.frequency.section.Section` (DOFs q = (h, alpha) at the
elastic axis, h up) with the time-domain self-excited forces of :mod:`taichi_flutter.aero.timedomain`
acting at mid-chord (x = T q):

    (M - T^T Ma T) q'' + (C - T^T Ca T) q' + (K - T^T Ka T) q = T^T f_lag(phi),

Ma, Ca, Ka and f_lag at the amplitude level bracket of the tracked torsional amplitude (or a frozen one).

Integrator: central differences, q'_n = (q_{n+1} - q_{n-1}) / 2dt, q''_n = (q_{n+1} - 2 q_n + q_{n-1}) / dt^2,
the instantaneous aerodynamic terms taken implicitly (a 2x2 solve per step), the lag states advanced
from step n to n+1 by the exponential integrator exact for motion linear over the step. Second order;
stable for dt < 2 / omega_max (default dt = T_a / 200). Starts from rest displaced by (h0, alpha0),
lag states zero.

The per-case update is written with the Taichi functions of :mod:`taichi_flutter.aero.ti_funcs`; a NumPy
reference of the same loop (``backend="numpy"``) is used by the tests.
"""


from dataclasses import dataclass

import numpy as np

from taichi_flutter.aero.timedomain import AmplitudeTracker, TimeDomainRF
from taichi_flutter.frequency.section import Section


@dataclass
class SectionTimeResult:
    t: np.ndarray  # (n_rec,) s
    speeds: np.ndarray  # (C,) m/s
    h: np.ndarray  # (C, n_rec) m, elastic axis, up
    alpha: np.ndarray  # (C, n_rec) rad
    amplitude: np.ndarray  # (C, n_rec) rad, tracked (or frozen) amplitude used for the forces
    steps_below: np.ndarray  # (C,) steps with the amplitude below the RF levels (lowest level held)
    steps_above: np.ndarray  # (C,) steps above the RF levels (highest level held)
    dt: float


#: torsional rotation (rad) beyond which a section's response is called divergent: no bridge deck LCO
#: reaches 57 deg, and the RF models are identified at a few degrees
DIVERGED_ALPHA = 1.0


def default_dt(section: Section, steps_per_period: int = 200) -> float:
    return 1.0 / (max(section.fa, section.fh) * steps_per_period)


def _section_arrays(section):
    """(M, C, K) and the elastic axis aft of mid-chord, a b (m)."""
    M, C, K = section.structural_matrices()
    return M, C, K, section.a * section.b


def _simulate_numpy(section, td, speeds, nsteps, dt, alpha0, h0, smoothing, frozen, record_every):
    M, C, K, ea_offset = _section_arrays(section)
    T = section.aero_transform()
    Cn = len(speeds)
    U = np.asarray(speeds, dtype=float)
    q = np.tile([h0, alpha0], (Cn, 1)).astype(float)
    qp = q.copy()
    phi = np.zeros((Cn, td.n_states))
    trk = AmplitudeTracker(Cn, smoothing=smoothing, initial=abs(alpha0), frozen=frozen)
    x_old = q @ T.T
    nrec = nsteps // record_every
    out_h, out_a, out_amp = (np.zeros((Cn, nrec)) for _ in range(3))
    below = np.zeros(Cn, dtype=int)
    above = np.zeros(Cn, dtype=int)
    for n in range(nsteps):
        amp = trk.update(q[:, 1])
        k, g1, flag = td.bracket(amp)
        below += flag < 0
        above += flag > 0
        Ma, Ca, Ka = td.matrices(k, g1, U, section.B, section.rho)
        fl = td.lag_force(phi, k, g1, U, section.B, section.rho)
        Me = M - np.einsum("fi,cfg,gj->cij", T, Ma, T)
        Ce = C - np.einsum("fi,cfg,gj->cij", T, Ca, T)
        Ke = K - np.einsum("fi,cfg,gj->cij", T, Ka, T)
        rhs = (fl @ T - np.einsum("cij,cj->ci", Ke, q) + np.einsum("cij,cj->ci", Me, 2 * q - qp) / dt**2
               + np.einsum("cij,cj->ci", Ce, qp) / (2 * dt))
        A = Me / dt**2 + Ce / (2 * dt)
        qn = np.linalg.solve(A, rhs[..., None])[..., 0]
        x_new = qn @ T.T
        phi = td.advance(phi, x_old, x_new, U, section.B, dt)
        if (n + 1) % record_every == 0:
            r = (n + 1) // record_every - 1
            out_h[:, r], out_a[:, r], out_amp[:, r] = qn[:, 0], qn[:, 1], amp
        qp, q, x_old = q, qn, x_new
    return out_h, out_a, out_amp, below, above


_kernel_cache: dict = {}
_field_cache: dict = {}


def _simulate_taichi(section, td, speeds, nsteps, dt, alpha0, h0, smoothing, frozen, record_every):
    from taichi_flutter import backend

    ti = backend.init()
    from taichi_flutter.aero import ti_funcs as tf

    key = id(td)
    if key not in _kernel_cache or _kernel_cache[key][0] is not td:
        _kernel_cache[key] = (td, tf.TiRF(td))
    rf = _kernel_cache[key][1]
    Cn = len(speeds)
    nrec = nsteps // record_every
    M, C, K, ea_offset = _section_arrays(section)
    # fields are template arguments of the kernel: reuse them for equal sizes so that it compiles once
    fkey = (key, Cn, nrec)
    if fkey not in _field_cache:
        _field_cache[fkey] = (ti.field(ti.f64, shape=Cn), ti.field(ti.f64, shape=Cn), tf.make_lag_states(rf, Cn),
                              tf.make_tracker_states(Cn), ti.field(ti.f64, shape=(Cn, nrec, 3)),
                              ti.field(ti.i32, shape=(Cn, 2)))
    Uf, frz, phi, trk, out, cnt = _field_cache[fkey]
    Uf.from_numpy(np.asarray(speeds, dtype=np.float64))
    frz.from_numpy(np.zeros(Cn) if frozen is None else np.broadcast_to(np.asarray(frozen, float), (Cn,)).copy())
    phi.fill(0.0)
    st = np.zeros((Cn, trk.shape[1]))
    st[:, 4] = abs(alpha0)
    trk.from_numpy(st)
    out.fill(0.0)
    cnt.fill(0)
    Ms = ti.Matrix(M.tolist(), ti.f64)
    Cs = ti.Matrix(C.tolist(), ti.f64)
    Ks = ti.Matrix(K.tolist(), ti.f64)
    use_frozen = 0 if frozen is None else 1
    _run_kernel(rf, phi, trk, Uf, frz, out, cnt, Ms, Cs, Ks, ea_offset, section.B, section.rho, dt, nsteps,
                record_every, h0, alpha0, smoothing, use_frozen)
    o = out.to_numpy()
    c = cnt.to_numpy()
    return o[:, :, 0], o[:, :, 1], o[:, :, 2], c[:, 0], c[:, 1]


def _build_kernel():
    import taichi as ti

    from taichi_flutter.aero import ti_funcs as tf

    @ti.kernel
    def run(rf: ti.template(), phi: ti.template(), trk: ti.template(), Uf: ti.template(), frz: ti.template(),
            out: ti.template(), cnt: ti.template(), Ms: ti.types.matrix(2, 2, ti.f64),
            Cs: ti.types.matrix(2, 2, ti.f64), Ks: ti.types.matrix(2, 2, ti.f64), ea_offset: ti.f64, B: ti.f64,
            rho: ti.f64, dt: ti.f64, nsteps: ti.i32, record_every: ti.i32, h0: ti.f64, alpha0: ti.f64,
            w: ti.f64, use_frozen: ti.i32):
        T = ti.Matrix([[1.0, ea_offset], [0.0, 0.0], [0.0, 1.0]], ti.f64)
        for c in range(Uf.shape[0]):
            U = Uf[c]
            q = ti.Vector([h0, alpha0], ti.f64)
            qp = q
            x_old = T @ q
            for n in range(nsteps):
                amp = tf.tracker_update(trk, c, q[1], w)
                if use_frozen == 1:
                    amp = frz[c]
                k, g1, flag = tf.rf_bracket(rf, amp)
                if flag < 0:
                    cnt[c, 0] += 1
                if flag > 0:
                    cnt[c, 1] += 1
                Ma, Ca, Ka = tf.rf_matrices(rf, k, g1, U, B, rho)
                fl = tf.rf_lag_force(rf, phi, c, k, g1, U, B, rho)
                Me = Ms - T.transpose() @ Ma @ T
                Ce = Cs - T.transpose() @ Ca @ T
                Ke = Ks - T.transpose() @ Ka @ T
                rhs = T.transpose() @ fl - Ke @ q + Me @ (2.0 * q - qp) / (dt * dt) + Ce @ qp / (2.0 * dt)
                A = Me / (dt * dt) + Ce / (2.0 * dt)
                qn = A.inverse() @ rhs
                x_new = T @ qn
                tf.rf_lag_advance(rf, phi, c, U, B, dt, x_old, x_new)
                if (n + 1) % record_every == 0:
                    r = (n + 1) // record_every - 1
                    out[c, r, 0] = qn[0]
                    out[c, r, 1] = qn[1]
                    out[c, r, 2] = amp
                qp = q
                q = qn
                x_old = x_new

    return run


_RUN = []


def _run_kernel(*args):
    if not _RUN:
        _RUN.append(_build_kernel())
    _RUN[0](*args)


def simulate_section(section: Section, rf, speeds, *, duration: float, dt: float | None = None,
                     alpha0: float = np.deg2rad(1.0), h0: float = 0.0, smoothing: float = 0.5,
                     frozen_amplitude=None, record_every: int = 1, backend: str = "taichi",
                     td: TimeDomainRF | None = None) -> SectionTimeResult:
    """Integrate the section with RF self-excited forces at each wind speed of ``speeds`` (one case each).

    Parameters
    ----------
    section : Section
    rf : RFModel (ignored when ``td`` is given)
    speeds : array (C,), m/s
    duration : float, s
    dt : float, s (default T / 200 of the higher structural frequency)
    alpha0, h0 : initial displacement (rad, m), from rest
    smoothing : tracker weight (``aero.timedomain`` docstring)
    frozen_amplitude : None (track torsion) or rad (float or (C,)): the amplitude level used throughout
    record_every : record every n-th step
    backend : "taichi" (default) or "numpy" (reference)
    """
    dt = default_dt(section) if dt is None else float(dt)
    td = TimeDomainRF(rf) if td is None else td
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    if np.any(speeds <= 0):
        raise ValueError(f"wind speeds must be positive: {speeds}")
    nsteps = int(round(duration / dt))
    if backend == "numpy":
        h, a, amp, below, above = _simulate_numpy(section, td, speeds, nsteps, dt, alpha0, h0, smoothing,
                                                  frozen_amplitude, record_every)
    elif backend == "taichi":
        h, a, amp, below, above = _simulate_taichi(section, td, speeds, nsteps, dt, alpha0, h0, smoothing,
                                                   frozen_amplitude, record_every)
    else:
        raise ValueError(f"backend {backend!r}: use 'taichi' or 'numpy'")
    t = dt * record_every * np.arange(1, h.shape[1] + 1)
    return SectionTimeResult(t, speeds, h, a, amp, np.asarray(below), np.asarray(above), dt)


# ---------------------------------------------------------------------------------------------------
def half_cycle_amplitudes(t, x):
    """(times, amplitudes): half peak-to-peak amplitudes between consecutive extrema of ``x``."""
    d = np.diff(x)
    idx = np.nonzero((d[:-1] > 0) & (d[1:] <= 0) | (d[:-1] < 0) & (d[1:] >= 0))[0] + 1
    if len(idx) < 2:
        return np.zeros(0), np.zeros(0)
    ext = x[idx]
    return 0.5 * (t[idx[1:]] + t[idx[:-1]]), 0.5 * np.abs(np.diff(ext))


def growth_rate(t, x, window=(0.5, 1.0)) -> float:
    """Exponential growth rate sigma (1/s) of ``x`` from a straight-line fit of log half-cycle amplitudes
    within the ``window`` fraction of the record (nan if fewer than 4 half cycles)."""
    tm, A = half_cycle_amplitudes(t, x)
    T = t[-1]
    sel = (tm >= window[0] * T) & (tm <= window[1] * T) & (A > 0)
    if sel.sum() < 4:
        return np.nan
    return float(np.polyfit(tm[sel], np.log(A[sel]), 1)[0])


def time_flutter_speed(section: Section, rf, U_lo: float, U_hi: float, *, amplitude=None, n_speeds: int = 8,
                       rounds: int = 2, cycles: float = 60.0, dt=None, backend="taichi") -> dict:
    """Critical speed by growth-vs-decay bracketing of time integrations (linear: frozen amplitude).

    Each round integrates ``n_speeds`` speeds at once over ``cycles`` periods of f_a, fits the growth
    rate of the torsional response over the second half, and narrows [U_lo, U_hi] to the first bracket
    where it changes from decay to growth; the critical speed is the linear zero of the growth rate in
    the last bracket.
    """
    frozen = 0.0 if amplitude is None else float(amplitude)
    if rf.amplitudes is None:
        frozen = 0.0
    duration = cycles / section.fa
    td = TimeDomainRF(rf)
    history = []
    lo, hi = float(U_lo), float(U_hi)
    Uc = None
    for _ in range(rounds):
        speeds = np.linspace(lo, hi, n_speeds)
        res = simulate_section(section, rf, speeds, duration=duration, dt=dt, alpha0=1e-3, frozen_amplitude=frozen,
                               record_every=1, backend=backend, td=td)
        sig = np.array([growth_rate(res.t, res.alpha[c]) for c in range(len(speeds))])
        history.append({"speeds": speeds, "growth_rate": sig})
        idx = [i for i in range(len(speeds) - 1) if sig[i] < 0 <= sig[i + 1]]
        if not idx:
            return {"critical_speed": None, "critical_frequency": None, "history": history,
                    "note": f"no decay-to-growth change between {lo:.6g} and {hi:.6g} m/s"}
        i = idx[0]
        Uc = speeds[i] - sig[i] * (speeds[i + 1] - speeds[i]) / (sig[i + 1] - sig[i])
        lo, hi = speeds[i], speeds[i + 1]
        tm, _ = half_cycle_amplitudes(res.t, res.alpha[i + 1])
        f_c = 1.0 / (2.0 * np.mean(np.diff(tm[len(tm) // 2:]))) if len(tm) > 8 else None
    return {"critical_speed": float(Uc), "critical_frequency": f_c, "history": history, "bracket": (lo, hi)}


def lco_time_domain(section: Section, rf, speeds, *, cycles: float = 300.0, alpha0=np.deg2rad(1.0), dt=None,
                    smoothing=0.5, backend="taichi") -> dict:
    """Stable torsional amplitude vs speed by time integration with the amplitude-dependent RF model.

    The stable amplitude is the mean half-cycle amplitude over the last 10 % of the record;
    ``converged`` when the amplitudes of the last 10 % and of the 10 % before differ by less than 2 %.
    A response whose rotation leaves :data:`DIVERGED_ALPHA` (or the floating-point range) has no stable
    amplitude (NaN): ``diverged``, with the time it left and the largest finite rotation reached by then.
    """
    res = simulate_section(section, rf, speeds, duration=cycles / section.fa, dt=dt, alpha0=alpha0,
                           smoothing=smoothing, backend=backend, record_every=1)
    T = res.t[-1]
    amp, conv, mean = [], [], []
    out_of_range = ~(np.abs(res.alpha) <= DIVERGED_ALPHA)  # NaN counts
    diverged = out_of_range.any(axis=1)
    first = np.argmax(out_of_range, axis=1)
    div_time = np.where(diverged, res.t[first], np.nan)
    div_amp = np.array([np.nanmax(np.abs(np.where(np.isfinite(a[:k + 1]), a[:k + 1], np.nan))) if d else np.nan
                        for a, k, d in zip(res.alpha, first, diverged)])
    for c in range(len(res.speeds)):
        if diverged[c]:
            amp.append(np.nan)
            conv.append(False)
            mean.append(np.nan)
            continue
        tm, A = half_cycle_amplitudes(res.t, res.alpha[c])
        last = A[tm >= 0.9 * T]
        prev = A[(tm >= 0.8 * T) & (tm < 0.9 * T)]
        a_last = float(np.mean(last)) if len(last) else np.nan
        a_prev = float(np.mean(prev)) if len(prev) else np.nan
        amp.append(a_last)
        conv.append(bool(np.isfinite(a_last) and np.isfinite(a_prev) and a_prev > 0
                         and abs(a_last / a_prev - 1) < 0.02))
        seg = res.alpha[c][res.t >= 0.9 * T]
        mean.append(float(np.mean(seg)))
    return {"speeds": res.speeds, "stable_amplitude": np.array(amp), "converged": np.array(conv),
            "mean_alpha": np.array(mean), "steps_below_range": res.steps_below,
            "steps_above_range": res.steps_above, "dt": res.dt, "duration": T, "result": res,
            "diverged": diverged, "divergence_time": div_time, "divergence_amplitude": div_amp}
