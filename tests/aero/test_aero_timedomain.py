"""Time-domain self-excited forces (NumPy reference and Taichi funcs) and the amplitude tracker."""

import numpy as np
import pytest

from taichi_flutter.aero.fd import force_scale, fds_from_transfer
from taichi_flutter.aero.theodorsen import flat_plate_fds
from taichi_flutter.aero.timedomain import AmplitudeTracker, TimeDomainRF


def forced_identification(td, K, U=10.0, B=2.0, rho=1.2, amplitude=0.0, cycles=40, per_cycle=200):
    """Impose h = h0 cos(wt) and alpha = a0 cos(wt) (separate runs), integrate the lag states, and
    project the forces on exp(i w t) over the last 10 cycles: Q_fx = F_complex / (q force_scale x0)."""
    w = K * U / B
    dt = 2 * np.pi / w / per_cycle
    n = cycles * per_cycle
    t = np.arange(n + 1) * dt
    Q = np.zeros((3, 3), dtype=complex)
    k, g1, _ = td.bracket(np.array([amplitude]))
    Ma, Ca, Ka = td.matrices(k, g1, np.array([U]), B, rho)
    for col, x0 in ((0, 0.05), (2, 0.02)):
        X = np.zeros((n + 1, 3))
        X[:, col] = x0 * np.cos(w * t)
        V = np.zeros_like(X)
        V[:, col] = -x0 * w * np.sin(w * t)
        A = -w**2 * X
        phi = np.zeros((1, td.n_states))
        F = np.zeros((n + 1, 3))
        for i in range(n + 1):
            F[i] = Ma[0] @ A[i] + Ca[0] @ V[i] + Ka[0] @ X[i] + td.lag_force(phi, k, g1, np.array([U]), B, rho)[0]
            if i < n:
                phi = td.advance(phi, X[i][None], X[i + 1][None], np.array([U]), B, dt)
        sel = slice(n - 10 * per_cycle, n)
        Fc = 2 * np.mean(F[sel] * np.exp(-1j * w * t[sel])[:, None], axis=0)
        Q[:, col] = Fc / (0.5 * rho * U**2 * force_scale(B)[:, col] * x0)
    return Q


@pytest.mark.parametrize("K", [0.25, 0.8, 2.0])
def test_forced_harmonic_motion_reidentifies_fds(jones_rf_level, K):
    """The RF model was fitted to R.T. Jones' flat-plate FDs (closed form); forcing it harmonically in
    the time domain must give those FDs back within 1 %."""
    model, _ = jones_rf_level
    td = TimeDomainRF(model)
    fd = fds_from_transfer(K, forced_identification(td, K))
    ref = flat_plate_fds(K, "jones", "B-up")
    for n in ("H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4"):
        assert fd[n] == pytest.approx(ref[n], rel=1e-2, abs=1e-2 * max(abs(ref[n]), 0.05)), n


def test_forced_motion_between_levels_interpolates_eq33(jones_rf_level):
    """A two-level model (level 2 = 1.5 x level 1) held at an intermediate amplitude reproduces the
    linearly interpolated FDs (Eqs. 30-33) within 1 %."""
    import dataclasses

    model, _ = jones_rf_level
    two = dataclasses.replace(model, amplitudes=np.deg2rad([1.0, 5.0]),
                              poly=np.stack([model.poly[0], 1.5 * model.poly[0]]),
                              lag_d=np.concatenate([model.lag_d] * 2),
                              lag_A=np.stack([model.lag_A[0], 1.5 * model.lag_A[0]]))
    td = TimeDomainRF(two)
    K = 0.6
    fd = fds_from_transfer(K, forced_identification(td, K, amplitude=np.deg2rad(2.0)))
    ref = flat_plate_fds(K, "jones", "B-up")
    for n in ("H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4"):
        assert fd[n] == pytest.approx(1.125 * ref[n], rel=1e-2), n


def test_taichi_funcs_match_numpy_reference(jones_rf_shared):
    """The Taichi functions (bracket, aerodynamic matrices, lag force, lag advance) equal the NumPy
    reference to 1e-13 relative (1e-12 absolute floor for entries that cancel to ~0; 1e-15 on lag states
    of size ~1e-2). One evaluation, no recursion: each entry is a sum of a few RF terms (A1..A3 and two
    lags, times U/B powers and rho), ~20 rounded operations, so two operation orders or FMA contractions
    differ by ~20 eps = 4e-15 of the entry's terms; 1e-13 leaves a margin for terms that partly cancel.
    Measured: 6e-16 relative on every entry."""
    import taichi as ti

    from taichi_flutter.aero import ti_funcs as tf

    model, _ = jones_rf_shared
    td = TimeDomainRF(model)
    rf = tf.TiRF(td)
    n = 3
    phi = tf.make_lag_states(rf, n)
    out = ti.field(ti.f64, shape=(n, 3 * 3 * 3 + 3))
    rng = np.random.default_rng(3)
    xo = rng.normal(size=(n, 3)) * 0.01
    xn = xo + rng.normal(size=(n, 3)) * 0.001
    phi0 = rng.normal(size=(n, td.n_states)) * 0.01
    phi.from_numpy(phi0)
    U = np.array([5.0, 20.0, 40.0])
    B, rho, dt = 30.0, 1.225, 0.01
    xo_f = ti.Vector.field(3, ti.f64, shape=n)
    xn_f = ti.Vector.field(3, ti.f64, shape=n)
    xo_f.from_numpy(xo)
    xn_f.from_numpy(xn)
    U_f = ti.field(ti.f64, shape=n)
    U_f.from_numpy(U)

    @ti.kernel
    def go():
        for r in range(n):
            k, g1, flag = tf.rf_bracket(rf, 0.0)
            Ma, Ca, Ka = tf.rf_matrices(rf, k, g1, U_f[r], B, rho)
            fl = tf.rf_lag_force(rf, phi, r, k, g1, U_f[r], B, rho)
            for i in ti.static(range(3)):
                for j in ti.static(range(3)):
                    out[r, 3 * i + j] = Ma[i, j]
                    out[r, 9 + 3 * i + j] = Ca[i, j]
                    out[r, 18 + 3 * i + j] = Ka[i, j]
                out[r, 27 + i] = fl[i]
            tf.rf_lag_advance(rf, phi, r, U_f[r], B, dt, xo_f[r], xn_f[r])

    go()
    o = out.to_numpy()
    k, g1, _ = td.bracket(np.zeros(n))
    Ma, Ca, Ka = td.matrices(k, g1, U, B, rho)
    fl = td.lag_force(phi0, k, g1, U, B, rho)
    np.testing.assert_allclose(o[:, :9], Ma.reshape(n, 9), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(o[:, 9:18], Ca.reshape(n, 9), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(o[:, 18:27], Ka.reshape(n, 9), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(o[:, 27:], fl, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(phi.to_numpy(), td.advance(phi0, xo, xn, U, B, dt), rtol=1e-13, atol=1e-15)


def test_lag_update_exact_for_linear_motion():
    """phi' = -lam phi + v with v constant has phi(t) = phi0 e^{-lam t} + v (1 - e^{-lam t}) / lam."""
    from taichi_flutter.aero.rational_function import RFModel

    m = RFModel(None, np.zeros((1, 3, 3, 3)), np.full((1, 3, 3, 1), 0.5), np.zeros((1, 3, 3, 1)))
    m.lag_A[0, 0, 2, 0] = 1.0  # one state on alpha, d = 0.5
    td = TimeDomainRF(m)
    U, B, v = 10.0, 2.0, 0.3
    lam = 0.5 * U / B
    phi, x, dt = np.array([[0.2]]), np.zeros((1, 3)), 0.37
    for _ in range(5):
        xn = x.copy()
        xn[0, 2] += v * dt
        phi = td.advance(phi, x, xn, np.array([U]), B, dt)
        x = xn
    T = 5 * dt
    assert phi[0, 0] == pytest.approx(0.2 * np.exp(-lam * T) + v * (1 - np.exp(-lam * T)) / lam, rel=1e-13)


def test_tracker_sinusoid_within_1pct_after_two_cycles():
    T, dt = 2.0, 2.0 / 50
    t = np.arange(0, 8 * T, dt)
    x = 0.1 + 0.05 * np.sin(2 * np.pi * t / T + 0.3)  # nonzero mean: amplitude about the running mean
    tr = AmplitudeTracker(1)
    a = np.array([tr.update([v])[0] for v in x])
    assert np.all(np.abs(a[t >= 2 * T] / 0.05 - 1) < 1e-2)
    assert tr.mean[0] == pytest.approx(0.1, abs=1e-4)


def test_tracker_follows_growing_envelope_with_one_period_lag():
    """Envelope e^{sigma t}, 4 % growth per cycle: the tracked amplitude (w = 0.5) equals the envelope one
    period earlier within 1.5 % (stated lag: ~T; quarter period from the half peak-to-peak, T/2 from the
    smoothing, T/4 mean hold between extrema)."""
    T, dt, sig = 2.0, 2.0 / 50, 0.02
    t = np.arange(0, 20 * T, dt)
    x = np.exp(sig * t) * np.sin(2 * np.pi * t / T)
    tr = AmplitudeTracker(1)
    a = np.array([tr.update([v])[0] for v in x])
    sel = t > 3 * T
    assert np.max(np.abs(a[sel] / np.exp(sig * (t[sel] - T)) - 1)) < 1.5e-2


def test_tracker_frozen_and_taichi_match():
    """Frozen amplitudes are returned as given; the Taichi tracker equals the NumPy one over 667 updates to
    1e-14 relative. The tracker is a contracting filter (each update keeps a share w = 0.5 of the previous
    estimate), so the ~5 ulps by which one update can differ between the two codes are not accumulated:
    the difference stays below 5 eps / (1 - w) = 2.2e-15 of the amplitude. Measured: 1.1e-16."""
    import taichi as ti

    from taichi_flutter.aero import ti_funcs as tf

    tr = AmplitudeTracker(2, frozen=[0.1, 0.2])
    assert tr.update([0.0, 1.0]) == pytest.approx([0.1, 0.2])
    t = np.arange(0, 20, 0.03)
    sig = np.stack([np.sin(1.3 * t) * (1 + 0.05 * t), 0.2 + np.cos(2.1 * t)], axis=1)
    ref = AmplitudeTracker(2, smoothing=0.5, initial=0.01)
    a_ref = np.array([ref.update(s) for s in sig])
    trk = tf.make_tracker_states(2, 0.01)
    x_f = ti.field(ti.f64, shape=(len(t), 2))
    x_f.from_numpy(sig)
    out = ti.field(ti.f64, shape=(len(t), 2))

    @ti.kernel
    def go():
        for r in range(2):
            for i in range(x_f.shape[0]):
                out[i, r] = tf.tracker_update(trk, r, x_f[i, r], 0.5)

    go()
    np.testing.assert_allclose(out.to_numpy(), a_ref, rtol=1e-14, atol=1e-15)


def test_steady_lag_states_of_a_growing_oscillation(jones_rf_shared):
    """For x(t) = Re(x0 e^{lam t}) with complex lam (a growing oscillation), integrating Eq. 24 from zero
    for 30 lag time constants gives the closed form phi = Re(lam xhat / (lam + lambda_s) e^{lam t}) of
    ``steady_lag_states`` to 1e-6 of its magnitude (the transient e^{-30} is gone; the exponential update is
    exact for linear motion, second order otherwise: 2000 steps per cycle)."""
    td = TimeDomainRF(jones_rf_shared[0])
    U, B = 10.0, 2.0
    lam = complex(0.05, 2.0)
    x0 = np.array([0.05 + 0.01j, 0.0, 0.02 - 0.03j])
    T = 30.0 / (td.state_d.min() * U / B)
    dt = 2 * np.pi / lam.imag / 2000
    n = int(T / dt)
    t = np.arange(n + 1) * dt
    X = np.real(x0[None] * np.exp(lam * t)[:, None])
    phi = np.zeros((1, td.n_states))
    for i in range(n):
        phi = td.advance(phi, X[i][None], X[i + 1][None], np.array([U]), B, dt)
    ref = td.steady_lag_states(lam * np.exp(0j), x0 * np.exp(lam * t[-1]), U, B)
    assert np.abs(phi[0] - ref).max() < 1e-6 * np.abs(ref).max()


def test_cycle_mean_of_a_signal_with_harmonics_and_taichi_match():
    """x = m + A sin(w t) + a2 cos(2 w t + 0.4) + a3 sin(3 w t) sampled 47.3 times a cycle (not a whole
    number: the window's ends fall anywhere between samples), fed with the tracker's minima: after the first
    whole cycles the cycle mean is m within (pi/2) S (dt/T)^2, S = A + 2 a2 + 3 a3 the largest slope / w at
    the crossings (``cycle_mean_step``'s window ends at the mean crossings; 9e-4 here, measured 2.9e-4, and
    1e-16 at a whole 50 samples a cycle), while the midpoint of the extrema (the tracker's ``mean``) is off
    by the even harmonic at the extrema (a2 cos 0.4 = 0.09). The Taichi function gives the NumPy
    reference's numbers to 1e-14 (same arithmetic, one order of operations)."""
    import taichi as ti

    from taichi_flutter.aero import ti_funcs as tf
    from taichi_flutter.aero.timedomain import CYCLE_MEAN_SIZE, cycle_mean_step

    A, m, a2, a3, T = 1.0, 0.05, 0.1, 0.03, 1.0
    dt = T / 47.3
    t = np.arange(0, 12 * T, dt)
    x = m + A * np.sin(2 * np.pi * t / T) + a2 * np.cos(4 * np.pi * t / T + 0.4) + a3 * np.sin(6 * np.pi * t / T)
    tr = AmplitudeTracker(1)
    st = np.zeros(CYCLE_MEAN_SIZE)
    means, new_min, guesses = [], [], []
    for v in x:
        before = tr.state[0, 3]
        tr.update([v])
        nm = tr.state[0, 3] == -1.0 and before != -1.0
        new_min.append(nm)
        guesses.append(tr.mean[0])
        cycle_mean_step(st, v, nm, tr.mean[0])
        means.append(st[2])
    means = np.array(means)
    late = t > 4 * T
    assert np.abs(means[late] - m).max() < np.pi / 2 * (A + 2 * a2 + 3 * a3) * (dt / T) ** 2
    assert abs(tr.mean[0] - m) > 0.05  # the extrema midpoint's bias the cycle mean avoids
    cm = ti.field(ti.f64, shape=(1, CYCLE_MEAN_SIZE))
    xf = ti.field(ti.f64, shape=len(x))
    nf = ti.field(ti.i32, shape=len(x))
    gf = ti.field(ti.f64, shape=len(x))
    out = ti.field(ti.f64, shape=len(x))
    xf.from_numpy(x)
    nf.from_numpy(np.array(new_min, dtype=np.int32))
    gf.from_numpy(np.array(guesses))

    @ti.kernel
    def go():
        for r in range(1):
            for i in range(xf.shape[0]):
                tf.cycle_mean_update(cm, r, xf[i], nf[i], gf[i])
                out[i] = cm[r, 2]

    go()
    np.testing.assert_allclose(out.to_numpy(), means, rtol=1e-14, atol=1e-15)
