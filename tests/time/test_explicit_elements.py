"""The explicit solver's lane (SIMD) evaluation of the element physics against the scalar path.

Reference: :class:`taichi_flutter.fem.element_kernels.ElementKernels` (scalar ``ti.func`` s, verified in
tests/fem against finite differences and closed forms) and the NumPy twins of fem/rotations.py. Both
paths call the same lane-generic functions of fem/beam.py and fem/truss.py; this checks the lane
plumbing and the series fast path (``fast=True``) to 1e-13 relative.
"""

import numpy as np
import pytest

from taichi_flutter import backend
from taichi_flutter.fem import beam as B
from taichi_flutter.fem.element_kernels import ElementKernels
from taichi_flutter.fem.rotations import np_exp_so3, np_log_so3
from taichi_flutter.fem.truss import g_truss_force

W = 8
SECTION = dict(EA=3.0, GJ=0.7, EIy=1.1, EIz=0.9)


def _rot(rng, max_angle, n):
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return np_exp_so3(rng.uniform(0, max_angle, size=(n, 1)) * axis)


@pytest.fixture(scope="module")
def lane_kernels():
    ti = backend.init()
    d = ti.Vector.field(W, ti.f64, shape=(3,))
    R1 = ti.Vector.field(W, ti.f64, shape=(9,))
    R2 = ti.Vector.field(W, ti.f64, shape=(9,))
    F0 = ti.field(ti.f64, shape=(9,))
    out = ti.Vector.field(W, ti.f64, shape=(12,))
    logs = ti.Vector.field(W, ti.f64, shape=(6,))

    @ti.func
    def rows(f: ti.template()):
        return ((f[0], f[1], f[2]), (f[3], f[4], f[5]), (f[6], f[7], f[8]))

    @ti.kernel
    def beam(fast: ti.i32, L0: ti.f64):
        dd = (d[0], d[1], d[2])
        Rr, l, Rb1, Rb2 = B.g_beam_frame(dd, rows(R1), rows(R2), rows(F0))
        if fast != 0:
            g = B.g_beam_force_from_frame(Rr, l, Rb1, Rb2, L0, 3.0, 0.7, 1.1, 0.9, True)
            for i in ti.static(range(12)):
                out[i] = g["f"][i]
        else:
            g = B.g_beam_force_from_frame(Rr, l, Rb1, Rb2, L0, 3.0, 0.7, 1.1, 0.9, False)
            for i in ti.static(range(12)):
                out[i] = g["f"][i]

    @ti.kernel
    def log():
        a = B.g_log_so3(rows(R1), False)
        b = B.g_log_so3(rows(R2), True)
        for i in ti.static(range(3)):
            logs[i] = a[i]
            logs[3 + i] = b[i]

    @ti.kernel
    def truss(EA: ti.f64, L_u: ti.f64, tens: ti.f64):
        l, e, N, act = g_truss_force((d[0], d[1], d[2]), EA, L_u, tens)
        for i in ti.static(range(3)):
            out[i] = N * e[i]

    return dict(d=d, R1=R1, R2=R2, F0=F0, out=out, logs=logs, beam=beam, log=log, truss=truss)


def _set(k, name, arr):
    k[name].from_numpy(np.ascontiguousarray(arr))


@pytest.mark.parametrize("fast", [False, True])
def test_lane_beam_force_equals_scalar_element(lane_kernels, fast):
    """8 random large-rotation states of one beam as lanes vs ElementKernels (scalar): 1e-13 of the
    largest force. fast=True: small local rotations (< 0.3 rad, the series path's domain) on top of a
    large rigid turn. One evaluation of the corotational force, a few hundred rounded operations, but
    well conditioned (the local deformations are O(0.1-1) rad, no cancellation of large terms): the two
    codes (lane vectors vs NumPy, other order and FMA use) differ by ~100 eps = 2e-14 of the force at most.
    Measured: 1.1e-16 and 1.7e-16 (fast path) absolute, 5e-4 and 5e-3 of the bound."""
    k = lane_kernels
    rng = np.random.default_rng(3 + fast)
    X1, X2 = np.zeros(3), np.array([1.3, 0.4, -0.2])
    F0 = B.local_frame_from_vecxz(X1[None], X2[None], np.array([0.0, 0.0, 1.0]))[0]
    Q = _rot(rng, 2.5, W)  # rigid rotation
    dev = 0.15 if fast else 1.0
    R1 = Q @ _rot(rng, dev, W)
    R2 = Q @ _rot(rng, dev, W)
    chord = np.einsum("cij,j->ci", Q, X2 - X1) * rng.uniform(0.95, 1.05, size=(W, 1))
    L0 = float(np.linalg.norm(X2 - X1))
    _set(k, "d", chord.T)
    _set(k, "R1", R1.reshape(W, 9).T)
    _set(k, "R2", R2.reshape(W, 9).T)
    _set(k, "F0", F0.reshape(9))
    k["beam"](int(fast), L0)
    lanes = k["out"].to_numpy().T  # (W, 12)
    ek = ElementKernels(np.arange(2 * W).reshape(W, 2), np.repeat(F0[None], W, 0), np.full(W, L0),
                        *(np.full(W, SECTION[s]) for s in ("EA", "GJ", "EIy", "EIz")),
                        np.zeros((0, 2), int), np.zeros(0), np.zeros(0), np.zeros(0, bool), 2 * W)
    x = np.zeros((2 * W, 3))
    x[1::2] = chord
    R = np.stack([R1, R2], axis=1).reshape(2 * W, 3, 3)
    ref = ek.evaluate(x, R, tangent=False).beam_force
    np.testing.assert_allclose(lanes, ref, rtol=0, atol=1e-13 * np.abs(ref).max())


def test_lane_log_general_and_fast(lane_kernels):
    """Rotation vector of the lane log (general path up to 3.1 rad, series path below 0.5 rad) vs
    rotations.np_log_so3: 1e-14 absolute. Both use Shepperd's quaternion and 2 atan2(|v|, w), well
    conditioned up to pi, ~30 rounded operations: ~15 eps = 3.3e-15 relative to |theta| <= 3.1 gives 1e-14.
    Measured 4.4e-16."""
    k = lane_kernels
    rng = np.random.default_rng(7)
    big, small = _rot(rng, 3.1, W), _rot(rng, 0.49, W)
    _set(k, "R1", big.reshape(W, 9).T)
    _set(k, "R2", small.reshape(W, 9).T)
    k["log"]()
    out = k["logs"].to_numpy()
    np.testing.assert_allclose(out[:3].T, np_log_so3(big), rtol=0, atol=1e-14)
    np.testing.assert_allclose(out[3:].T, np_log_so3(small), rtol=0, atol=1e-14)


def test_lane_truss_force_and_slack(lane_kernels):
    """N = EA (l - L_u)/L_u along the chord; tension-only lanes with l < L_u carry nothing."""
    k = lane_kernels
    rng = np.random.default_rng(5)
    chord = rng.normal(size=(W, 3))
    l = np.linalg.norm(chord, axis=1)
    L_u = float(np.median(l))
    _set(k, "d", chord.T)
    k["truss"](2.0, L_u, 1.0)
    f = k["out"].to_numpy()[:3].T
    N = 2.0 * (l - L_u) / L_u * (l >= L_u)
    np.testing.assert_allclose(f, N[:, None] * chord / l[:, None], rtol=0, atol=1e-14)
