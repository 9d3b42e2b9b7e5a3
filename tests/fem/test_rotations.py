"""SO(3) functions: Taichi vs NumPy twins, exp/log round trips (near 0 and pi), Jacobians.

References: closed forms evaluated in 100-digit arithmetic (mpmath) for the coefficient series and
branches; central finite differences for the Jacobians (truncation O(h^2), h = 1e-5).
"""

import mpmath as mp
import numpy as np
import pytest
import taichi as ti

from taichi_flutter.fem import rotations as rot

ND1 = ti.types.ndarray(dtype=ti.f64, ndim=2)
ND2 = ti.types.ndarray(dtype=ti.f64, ndim=3)


@ti.kernel
def _taichi_all(theta: ND1, m: ND1, Rin: ND2, exp_out: ND2, log_out: ND1, jl: ND2, jli: ND2, dj: ND2):
    for i in range(theta.shape[0]):
        th = ti.Vector([theta[i, 0], theta[i, 1], theta[i, 2]])
        mv = ti.Vector([m[i, 0], m[i, 1], m[i, 2]])
        R = ti.Matrix([[Rin[i, a, b] for b in ti.static(range(3))] for a in ti.static(range(3))])
        E = rot.exp_so3(th)
        L = rot.log_so3(R)
        J = rot.left_jacobian(th)
        Ji = rot.left_jacobian_inv(th)
        D = rot.left_jacobian_inv_t_derivative(th, mv)
        for a in ti.static(range(3)):
            log_out[i, a] = L[a]
            for b in ti.static(range(3)):
                exp_out[i, a, b] = E[a, b]
                jl[i, a, b] = J[a, b]
                jli[i, a, b] = Ji[a, b]
                dj[i, a, b] = D[a, b]


def taichi_all(theta, m, R):
    n = len(theta)
    outs = [np.zeros((n, 3, 3)), np.zeros((n, 3))] + [np.zeros((n, 3, 3)) for _ in range(3)]
    _taichi_all(np.ascontiguousarray(theta), np.ascontiguousarray(m), np.ascontiguousarray(R), *outs)
    return outs


def _angles():
    """Angles that visit every branch: zero, tiny, around TINY_ANGLE and SERIES_ANGLE, large, near pi."""
    eps = 1e-9
    return np.array([0.0, 1e-14, 1e-9, 1e-5, rot.TINY_ANGLE * (1 - eps), rot.TINY_ANGLE * (1 + eps), 0.01,
                     0.2, rot.SERIES_ANGLE * (1 - eps), rot.SERIES_ANGLE * (1 + eps), 0.9, 1.7, 2.5, 3.0,
                     np.pi - 1e-4, np.pi - 1e-8, np.pi - 1e-12])


def _vectors(rng, n_random=40):
    ang = _angles()
    axes = rng.normal(size=(len(ang) + n_random, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    t = np.concatenate([ang, rng.uniform(0, np.pi, n_random)])
    return axes * t[:, None]


def test_taichi_matches_numpy():
    """Taichi and NumPy twins agree to round-off: 1e-14 absolute on exp and J_l, 1e-13 on J_l^-1 and its
    derivative, 1e-12 on log (O(1) quantities, |theta| <= pi).

    Each is a closed form of at most ~40 rounded operations on O(1) values, well conditioned on the whole
    range (series below the switch angles, Shepperd's quaternion and atan2 in log), so an evaluation is
    exact to ~40 u = 20 eps of its scale and two evaluations (other operation order, FMA contraction by the
    host CPU) differ by at most ~40 eps = 9e-15 of it: the bounds hold on any CPU, the looser ones (J_l^-1
    divides by 1 - cos near 2 pi; log's pi neighbourhood) with room. Measured: 4.4e-16 (exp, log),
    2.2e-16 (J_l), 1.1e-16 (J_l^-1), 8.9e-16 (derivative)."""
    rng = np.random.default_rng(0)
    theta = _vectors(rng)
    m = rng.normal(size=theta.shape)
    R = rot.np_exp_so3(_vectors(rng))
    E, L, J, Ji, D = taichi_all(theta, m, R)
    np.testing.assert_allclose(E, rot.np_exp_so3(theta), rtol=0, atol=1e-14)
    np.testing.assert_allclose(L, rot.np_log_so3(R), rtol=0, atol=1e-12)
    np.testing.assert_allclose(J, rot.np_left_jacobian(theta), rtol=0, atol=1e-14)
    np.testing.assert_allclose(Ji, rot.np_left_jacobian_inv(theta), rtol=0, atol=1e-13)
    np.testing.assert_allclose(D, rot.np_left_jacobian_inv_t_derivative(theta, m), rtol=0, atol=1e-13)


def test_exp_log_round_trip_near_zero_and_pi():
    """log(exp(theta)) = theta (|theta| < pi) to 1e-13 and exp(log R) = R to 1e-14, including
    half-turns R = 2 n n^T - I (|log R| = pi)."""
    rng = np.random.default_rng(1)
    theta = _vectors(rng)
    back = rot.np_log_so3(rot.np_exp_so3(theta))
    np.testing.assert_allclose(back, theta, rtol=0, atol=1e-13 * np.pi)
    # half turns: axis sign is arbitrary, the rotation is not
    n = rng.normal(size=(10, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    R_pi = 2 * n[:, :, None] * n[:, None, :] - np.eye(3)
    for R in (R_pi, rot.np_exp_so3(theta)):
        L = rot.np_log_so3(R)
        np.testing.assert_allclose(rot.np_exp_so3(L), R, rtol=0, atol=1e-14)
        _, Lt, *_ = taichi_all(np.zeros_like(L), np.zeros_like(L), R)
        np.testing.assert_allclose(rot.np_exp_so3(Lt), R, rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(rot.np_log_so3(R_pi), axis=1), np.pi, rtol=1e-15)
    # exp is a rotation
    E = rot.np_exp_so3(theta)
    np.testing.assert_allclose(E @ np.swapaxes(E, 1, 2), np.broadcast_to(np.eye(3), E.shape), atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(E), 1.0, atol=1e-14)


def _mp_matrices(theta, m):
    """exp, J_l, J_l^{-1}, d(J_l^{-T} m)/dtheta from their closed forms in 100-digit arithmetic."""
    mp.mp.dps = 100  # the closed forms cancel ~t^-4 at small t
    th = mp.matrix([mp.mpf(float(v)) for v in theta])
    mm = mp.matrix([mp.mpf(float(v)) for v in m])
    t = mp.norm(th)
    T = mp.matrix([[0, -th[2], th[1]], [th[2], 0, -th[0]], [-th[1], th[0], 0]])
    eye = mp.eye(3)
    if t == 0:
        return [np.eye(3)] * 3 + [-0.5 * rot.np_skew(m)]
    a, b, c1 = mp.sin(t) / t, (1 - mp.cos(t)) / t**2, (t - mp.sin(t)) / t**3
    c = (1 - (t / 2) * mp.cot(t / 2)) / t**2
    dc = mp.diff(lambda s: (1 - (s / 2) * mp.cot(s / 2)) / s**2, t) / t
    E = eye + a * T + b * T * T
    J = eye + b * T + c1 * T * T
    Ji = eye - T / 2 + c * T * T
    tm = (th.T * mm)[0]
    ttm = T * (T * mm)
    D = -0.5 * mp.matrix([[0, -mm[2], mm[1]], [mm[2], 0, -mm[0]], [-mm[1], mm[0], 0]]) + dc * ttm * th.T \
        + c * (tm * eye + th * mm.T - 2 * mm * th.T)
    return [np.array(M.tolist(), dtype=float) for M in (E, J, Ji, D)]


def test_against_50_digit_closed_forms():
    """exp, J_l, J_l^{-1} and dJ_l^{-T}m/dtheta match 100-digit closed forms to 2e-15 (series branches
    included; mpmath, independent of the series coefficients)."""
    rng = np.random.default_rng(2)
    ang = _angles()[:-2]  # J_l^{-1} is singular at 2 pi only; keep away from pi's last digits for mp.diff
    for t in ang:
        n = rng.normal(size=3)
        theta = t * n / np.linalg.norm(n)
        m = rng.normal(size=3)
        ref = _mp_matrices(theta, m)
        got = [rot.np_exp_so3(theta), rot.np_left_jacobian(theta), rot.np_left_jacobian_inv(theta),
               rot.np_left_jacobian_inv_t_derivative(theta, m)]
        for name, r, g in zip(("exp", "J_l", "J_l^-1", "D"), ref, got):
            err = np.abs(g - r).max() / max(1.0, np.abs(r).max())
            assert err < 2e-15, (name, t, err)


def test_jacobians_by_finite_differences():
    """exp(theta + h d) exp(theta)^T = I + [J_l h d]x (left Jacobian definition) and D = d(J_l^{-T} m)/dtheta,
    central differences h = 1e-5: relative error <= 1e-8."""
    rng = np.random.default_rng(3)
    h = 1e-5
    for t in (0.05, 0.4, 0.7, 1.5, 2.8):
        n = rng.normal(size=3)
        theta = t * n / np.linalg.norm(n)
        m = rng.normal(size=3)
        J = rot.np_left_jacobian(theta)
        np.testing.assert_allclose(J @ rot.np_left_jacobian_inv(theta), np.eye(3), atol=1e-14)
        D = rot.np_left_jacobian_inv_t_derivative(theta, m)
        R0 = rot.np_exp_so3(theta)
        for k in range(3):
            dk = np.eye(3)[k] * h
            W = (rot.np_exp_so3(theta + dk) - rot.np_exp_so3(theta - dk)) @ R0.T / (2 * h)
            w = np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2
            assert np.abs(w - J[:, k]).max() < 1e-8 * np.abs(J).max()
            jt = lambda v: rot.np_left_jacobian_inv(v).T @ m  # noqa: E731
            g = (jt(theta + dk) - jt(theta - dk)) / (2 * h)
            assert np.abs(g - D[:, k]).max() < 1e-8 * np.abs(D).max()


def test_spin_update_is_left_multiplicative():
    """R_new = exp([dw]x) R_old, and the log of R_new R_old^T returns the spin."""
    rng = np.random.default_rng(4)
    R = rot.np_exp_so3(rng.normal(size=(5, 3)))
    dw = 0.3 * rng.normal(size=(5, 3))
    Rn = rot.np_rotate_spin(R, dw)
    np.testing.assert_allclose(rot.np_log_so3(Rn @ np.swapaxes(R, 1, 2)), dw, atol=1e-14)


@pytest.mark.parametrize("shape", [(3,), (2, 4, 3)])
def test_numpy_twins_broadcast_leading_axes(shape):
    rng = np.random.default_rng(5)
    th = rng.normal(size=shape)
    E = rot.np_exp_so3(th)
    assert E.shape == shape[:-1] + (3, 3)
    np.testing.assert_allclose(rot.np_log_so3(E), rot.np_log_so3(E.reshape(-1, 3, 3)).reshape(shape), atol=0)
