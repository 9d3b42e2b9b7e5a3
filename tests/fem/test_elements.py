"""Corotational beam and truss elements through :class:`ElementKernels`.

References: central finite differences of the internal force (perturbing translations additively and
rotations multiplicatively, R -> exp([h e_k]x) R), the closed-form 12x12 Euler-Bernoulli space-frame
stiffness (Przemieniecki 1968, Theory of Matrix Structural Analysis, Eq. 5.116), the taut-string
stiffness, and rigid-body invariance (objectivity).
"""

import numpy as np
import pytest

from taichi_flutter.fem.beam import local_frame_from_vecxz
from taichi_flutter.fem.element_kernels import ElementKernels
from taichi_flutter.fem.rotations import np_exp_so3, np_log_so3

SECTION = dict(EA=3.0, GJ=0.7, EIy=1.1, EIz=0.9)  # O(1) units: geometric and material parts comparable


def _random_rotation(rng, max_angle):
    n = rng.normal(size=3)
    return np_exp_so3(rng.uniform(0, max_angle) * n / np.linalg.norm(n))


def beams(X1, X2, frame0, section=SECTION, L0=None):
    """An ElementKernels with one beam per row, each on its own two nodes."""
    E = len(X1)
    L0 = np.linalg.norm(X2 - X1, axis=1) if L0 is None else L0
    return ElementKernels(
        np.arange(2 * E).reshape(E, 2), frame0, L0,
        *(np.full(E, section[k]) for k in ("EA", "GJ", "EIy", "EIz")),
        np.zeros((0, 2), int), np.zeros(0), np.zeros(0), np.zeros(0, bool), 2 * E,
    )


def trusses(EA, L_u, tension_only, n):
    return ElementKernels(
        np.zeros((0, 2), int), np.zeros((0, 3, 3)), *([np.zeros(0)] * 5),
        np.arange(2 * n).reshape(n, 2), np.full(n, EA), np.full(n, L_u), np.full(n, tension_only), 2 * n,
    )


def _interleave(a, b):
    return np.stack([a, b], axis=1).reshape((-1,) + a.shape[1:])


def random_beam_states(rng, n, independent=False):
    """Large-rotation states of a beam with a random reference chord and frame.

    Nodal rotations: a rigid rotation of up to 2 rad times nodal deviations of up to 0.8 rad, or
    (``independent``) independent nodal rotations of up to 2 rad (kept if the local rotations stay
    below 2.5 rad, away from the log branch cut at pi); chord stretched by up to +-10 %.
    """
    X1, X2, F0, x1, x2, R1, R2 = ([] for _ in range(7))
    while len(X1) < n:
        a = rng.normal(size=3)
        b = a + rng.uniform(1.0, 3.0) * rng.normal(size=3) / np.sqrt(3)
        F = local_frame_from_vecxz(a[None], b[None], rng.normal(size=3))[0]
        if independent:
            Q = _random_rotation(rng, 2.0)
            r1, r2 = _random_rotation(rng, 2.0), _random_rotation(rng, 2.0)
        else:
            Q = _random_rotation(rng, 2.0)
            r1, r2 = _random_rotation(rng, 0.8) @ Q, _random_rotation(rng, 0.8) @ Q
        c = _random_rotation(rng, 0.4) @ Q @ (b - a) * rng.uniform(0.9, 1.1)
        y1 = rng.normal(size=3)
        y2 = y1 + c
        # local rotations of this state (as the element computes them) must stay off the branch cut
        e1 = c / np.linalg.norm(c)
        q = (r1 @ F[:, 1] + r2 @ F[:, 1]) / 2
        e3 = np.cross(e1, q) / np.linalg.norm(np.cross(e1, q))
        Rr = np.stack([e1, np.cross(e3, e1), e3], axis=1)
        th = np_log_so3(np.stack([Rr.T @ r1 @ F, Rr.T @ r2 @ F]))
        if np.linalg.norm(th, axis=1).max() > 2.5:
            continue
        for lst, v in zip((X1, X2, F0, x1, x2, R1, R2), (a, b, F, y1, y2, r1, r2)):
            lst.append(v)
    return [np.array(v) for v in (X1, X2, F0, x1, x2, R1, R2)]


def finite_difference_beam(X1, X2, F0, x1, x2, R1, R2, h=1e-6):
    """Central-difference tangents (n, 12, 12) of the beam internal force, all in one batched call."""
    n = len(X1)
    px1, px2, pR1, pR2 = [], [], [], []
    for k in range(12):
        for sgn in (1.0, -1.0):
            y1, y2, r1, r2 = x1.copy(), x2.copy(), R1.copy(), R2.copy()
            node, j = divmod(k, 6)
            if j < 3:
                (y1 if node == 0 else y2)[:, j] += sgn * h
            else:
                spin = np.zeros(3)
                spin[j - 3] = sgn * h
                if node == 0:
                    r1 = np_exp_so3(spin) @ r1
                else:
                    r2 = np_exp_so3(spin) @ r2
            px1.append(y1), px2.append(y2), pR1.append(r1), pR2.append(r2)
    px1, px2, pR1, pR2 = (np.concatenate(v) for v in (px1, px2, pR1, pR2))  # (24 n, ...)
    rep = lambda a: np.tile(a, (24,) + (1,) * (a.ndim - 1))  # noqa: E731
    ek = beams(rep(X1), rep(X2), rep(F0))
    f = ek.evaluate(_interleave(px1, px2), _interleave(pR1, pR2), tangent=False).beam_force
    f = f.reshape(12, 2, n, 12)
    return np.transpose((f[:, 0] - f[:, 1]) / (2 * h), (1, 2, 0))


@pytest.mark.parametrize("independent", [False, True])
def test_beam_tangent_matches_finite_differences(independent):
    """Full consistent tangent vs central differences at large-rotation states: relative error (max
    entry) <= 1e-6 for the full tangent and for its geometric part alone."""
    rng = np.random.default_rng(10 + independent)
    X1, X2, F0, x1, x2, R1, R2 = random_beam_states(rng, 8, independent)
    ek = beams(X1, X2, F0)
    x, R = _interleave(x1, x2), _interleave(R1, R2)
    full = ek.evaluate(x, R, tangent=True).beam_tangent
    mat = ek.evaluate(x, R, tangent=True, geometric=False).beam_tangent
    fd = finite_difference_beam(X1, X2, F0, x1, x2, R1, R2)
    for K, Km, Kfd in zip(full, mat, fd):
        assert np.abs(K - Kfd).max() <= 1e-6 * np.abs(K).max()
        Kg = K - Km
        assert np.abs(Kg).max() > 0.05 * np.abs(Km).max()  # the states really test the geometric part
        assert np.abs(Kfd - Km - Kg).max() <= 1e-6 * np.abs(Kg).max()


def test_beam_tangent_bridge_scale():
    """Same check with bridge-like section constants (EA 1e11 N, EI 1e12 N m^2, L 20 m): 1e-6."""
    rng = np.random.default_rng(12)
    X1, X2, F0, x1, x2, R1, R2 = random_beam_states(rng, 4)
    s = 20.0
    X1, X2, x1, x2 = (v * s for v in (X1, X2, x1, x2))
    c = x2 - x1  # small strain, large rotations
    L = np.linalg.norm(X2 - X1, axis=1, keepdims=True)
    x2 = x1 + c / np.linalg.norm(c, axis=1, keepdims=True) * L * (1 + 1e-3 * rng.uniform(-1, 1, size=(4, 1)))
    sec = dict(EA=1e11, GJ=5e11, EIy=1e12, EIz=3e13)
    ek = beams(X1, X2, F0, sec)
    K = ek.evaluate(_interleave(x1, x2), _interleave(R1, R2), tangent=True).beam_tangent
    # finite differences with the bridge section
    n = len(X1)
    h = 1e-6 * s
    fd = np.zeros_like(K)
    for k in range(12):
        f = []
        for sgn in (1.0, -1.0):
            y1, y2, r1, r2 = x1.copy(), x2.copy(), R1.copy(), R2.copy()
            node, j = divmod(k, 6)
            if j < 3:
                (y1 if node == 0 else y2)[:, j] += sgn * h
            else:
                spin = np.zeros(3)
                spin[j - 3] = sgn * 1e-6
                r1, r2 = (np_exp_so3(spin) @ r1, r2) if node == 0 else (r1, np_exp_so3(spin) @ r2)
            f.append(ek.evaluate(_interleave(y1, y2), _interleave(r1, r2), tangent=False).beam_force)
        fd[:, :, k] = (f[0] - f[1]) / (2 * (h if j < 3 else 1e-6))
    for i in range(n):
        assert np.abs(K[i] - fd[i]).max() <= 1e-6 * np.abs(K[i]).max()


def przemieniecki(L, EA, GJ, EIy, EIz):
    """Closed-form 12x12 space-frame stiffness in local axes, DOFs (u, v, w, rx, ry, rz) per node."""
    k = np.zeros((12, 12))
    k[0, 0] = k[6, 6] = EA / L
    k[0, 6] = -EA / L
    k[3, 3] = k[9, 9] = GJ / L
    k[3, 9] = -GJ / L
    # bending in x-y (v, rz) about local z
    k[1, 1] = k[7, 7] = 12 * EIz / L**3
    k[1, 7] = -12 * EIz / L**3
    k[1, 5] = k[1, 11] = 6 * EIz / L**2
    k[5, 7] = k[7, 11] = -6 * EIz / L**2
    k[5, 5] = k[11, 11] = 4 * EIz / L
    k[5, 11] = 2 * EIz / L
    # bending in x-z (w, ry) about local y
    k[2, 2] = k[8, 8] = 12 * EIy / L**3
    k[2, 8] = -12 * EIy / L**3
    k[2, 4] = k[2, 10] = -6 * EIy / L**2
    k[4, 8] = k[8, 10] = 6 * EIy / L**2
    k[4, 4] = k[10, 10] = 4 * EIy / L
    k[4, 10] = 2 * EIy / L
    return np.triu(k) + np.triu(k, 1).T


def test_reference_tangent_is_classical_space_frame():
    """At x = X0, R = I the tangent (material, and full: no stress) equals the Przemieniecki matrix
    transformed by frame0, to 1e-10 relative; so does linear_stiffness(X0)."""
    rng = np.random.default_rng(20)
    n = 5
    X1 = rng.normal(size=(n, 3))
    X2 = X1 + rng.uniform(0.5, 4.0, size=(n, 1)) * rng.normal(size=(n, 3))
    F0 = local_frame_from_vecxz(X1, X2, rng.normal(size=3))
    sec = dict(EA=2e10, GJ=3e9, EIy=7e9, EIz=4e10)
    ek = beams(X1, X2, F0, sec)
    X = _interleave(X1, X2)
    R = np.tile(np.eye(3), (2 * n, 1, 1))
    out_m = ek.evaluate(X, R, tangent=True, geometric=False)
    out_f = ek.evaluate(X, R, tangent=True)
    Kb, Kt = ek.linear_stiffness(X)
    assert Kt.shape == (0, 6, 6)
    for e in range(n):
        L = np.linalg.norm(X2[e] - X1[e])
        T = np.kron(np.eye(4), F0[e].T)  # global -> local components
        K_ref = T.T @ przemieniecki(L, **sec) @ T
        scale = np.abs(K_ref).max()
        for K in (out_m.beam_tangent[e], out_f.beam_tangent[e], Kb[e]):
            assert np.abs(K - K_ref).max() <= 1e-10 * scale
    assert np.abs(out_f.beam_force).max() <= 1e-12 * 2e10
    assert np.abs(out_f.beam_local_force).max() <= 1e-12 * 2e10


def _rigid(x, R, Q, c):
    return x @ Q.T + c, Q @ R


def test_beam_objectivity():
    """Rigid motion of an unstressed beam: internal force 0 (round-off, 1e-12 EA); from a stressed
    state: forces rotate with the body (f -> diag(Q) f) and local forces are unchanged, 1e-12."""
    rng = np.random.default_rng(30)
    X1, X2, F0, x1, x2, R1, R2 = random_beam_states(rng, 6)
    ek = beams(X1, X2, F0)
    X = _interleave(X1, X2)
    I3 = np.tile(np.eye(3), (len(X), 1, 1))
    x, R = _interleave(x1, x2), _interleave(R1, R2)
    base = ek.evaluate(x, R, tangent=False)
    for _ in range(3):
        Q = _random_rotation(rng, np.pi)
        c = rng.normal(size=3) * 10
        f0 = ek.evaluate(*_rigid(X, I3, Q, c), tangent=False)
        assert np.abs(f0.beam_force).max() <= 1e-12 * SECTION["EA"]
        moved = ek.evaluate(*_rigid(x, R, Q, c), tangent=False)
        rot_f = np.einsum("ij,ebj->ebi", Q, base.beam_force.reshape(-1, 4, 3)).reshape(-1, 12)
        np.testing.assert_allclose(moved.beam_force, rot_f, rtol=0, atol=1e-12 * np.abs(base.beam_force).max())
        np.testing.assert_allclose(moved.beam_local_force, base.beam_local_force, rtol=0,
                                   atol=1e-12 * np.abs(base.beam_local_force).max())


def test_beam_force_is_self_equilibrated():
    """Sum of nodal forces = 0 and sum of moments about the origin = 0 (1e-12) at large-rotation states."""
    rng = np.random.default_rng(31)
    X1, X2, F0, x1, x2, R1, R2 = random_beam_states(rng, 6, independent=True)
    f = beams(X1, X2, F0).evaluate(_interleave(x1, x2), _interleave(R1, R2), tangent=False).beam_force
    F1, M1, F2, M2 = f[:, 0:3], f[:, 3:6], f[:, 6:9], f[:, 9:12]
    scale = np.abs(f).max()
    assert np.abs(F1 + F2).max() <= 1e-12 * scale
    assert np.abs(M1 + M2 + np.cross(x1, F1) + np.cross(x2, F2)).max() <= 1e-12 * scale * 10


def test_truss_tangent_matches_finite_differences():
    """Truss tangent vs central differences (taut, compressed non-tension-only) <= 1e-6 relative;
    slack tension-only (l < L_u, away from the kink): force and tangent exactly 0."""
    rng = np.random.default_rng(40)
    n = 6
    for stretch, tension_only in ((1.2, True), (0.8, False), (0.8, True)):
        d = rng.normal(size=(n, 3))
        d *= 2.0 * stretch / np.linalg.norm(d, axis=1, keepdims=True)
        x1 = rng.normal(size=(n, 3))
        ek = trusses(5.0, 2.0, tension_only, n)
        out = ek.evaluate(_interleave(x1, x1 + d), np.tile(np.eye(3), (2 * n, 1, 1)), tangent=True)
        fd = np.zeros((n, 6, 6))
        h = 1e-6
        for k in range(6):
            f = []
            for sgn in (1, -1):
                y1, y2 = x1.copy(), x1 + d
                (y1 if k < 3 else y2)[:, k % 3] += sgn * h
                out_p = ek.evaluate(_interleave(y1, y2), np.tile(np.eye(3), (2 * n, 1, 1)), tangent=False)
                f.append(out_p.truss_force)
            fd[:, :, k] = (f[0] - f[1]) / (2 * h)
        if stretch < 1 and tension_only:
            assert not out.truss_tangent.any() and not out.truss_force.any() and not fd.any()
            continue
        np.testing.assert_allclose(out.truss_axial_force, 5.0 * (2.0 * stretch - 2.0) / 2.0, rtol=1e-14)
        for K, Kfd in zip(out.truss_tangent, fd):
            assert np.abs(K - Kfd).max() <= 1e-6 * np.abs(K).max()
            np.testing.assert_allclose(K, K.T, atol=1e-15 * np.abs(K).max())


def test_prestressed_cable_is_a_taut_string():
    """Straight prestressed cable (L_u < l): tangent = EA/L_u along the chord, N/l across (taut string),
    1e-14 of EA/L_u; material part EA/L_u e e^T; axial force EA (l - L_u)/L_u; linear stiffness EA/l e e^T."""
    EA, L_u, l = 2e9, 99.9, 100.0
    e = np.array([1.0, 2.0, 2.0]) / 3.0
    ek = trusses(EA, L_u, True, 1)
    x = np.stack([np.zeros(3), l * e])
    R = np.tile(np.eye(3), (2, 1, 1))
    full = ek.evaluate(x, R, tangent=True)
    mat = ek.evaluate(x, R, tangent=True, geometric=False)
    N = EA * (l - L_u) / L_u
    k = EA / L_u * np.outer(e, e) + N / l * (np.eye(3) - np.outer(e, e))
    ref = np.block([[k, -k], [-k, k]])
    cond = l / (l - L_u)  # the strain l - L_u cancels: round-off of l is amplified by l/(l - L_u)
    np.testing.assert_allclose(full.truss_axial_force, [N], rtol=1e-14 * cond)
    np.testing.assert_allclose(full.truss_tangent[0], ref, rtol=0, atol=1e-14 * EA / L_u)
    km = EA / L_u * np.outer(e, e)
    np.testing.assert_allclose(mat.truss_tangent[0], np.block([[km, -km], [-km, km]]), rtol=0,
                               atol=1e-14 * EA / L_u)
    np.testing.assert_allclose(full.truss_force[0], np.concatenate([-N * e, N * e]), rtol=1e-14 * cond)
    _, Kt = ek.linear_stiffness(x)
    kl = EA / l * np.outer(e, e)
    np.testing.assert_allclose(Kt[0], np.block([[kl, -kl], [-kl, kl]]), rtol=0, atol=1e-14 * EA / l)


def test_truss_objectivity():
    """Rigid motion of a prestressed cable: force rotates with it, axial force unchanged (1e-12)."""
    rng = np.random.default_rng(41)
    ek = trusses(7.0, 1.5, True, 1)
    x = np.array([[0.1, 0.2, 0.3], [1.0, 1.2, 0.8]])
    R = np.tile(np.eye(3), (2, 1, 1))
    base = ek.evaluate(x, R, tangent=False)
    Q = _random_rotation(rng, np.pi)
    moved = ek.evaluate(x @ Q.T + 3.0, R, tangent=False)
    expected = base.truss_force[0].reshape(2, 3) @ Q.T
    np.testing.assert_allclose(moved.truss_force[0].reshape(2, 3), expected,
                               atol=1e-12 * np.abs(base.truss_force).max())
    np.testing.assert_allclose(moved.truss_axial_force, base.truss_axial_force, rtol=1e-12)


def test_mixed_and_empty_sets():
    """Beams and trusses together on shared nodes; empty sets give empty arrays; DOF maps."""
    X = np.array([[0.0, 0, 0], [10.0, 0, 0], [10.0, 0, 5.0]])
    F0 = local_frame_from_vecxz(X[:1], X[1:2], [0, 0, 1.0])
    ek = ElementKernels([[0, 1]], F0, [10.0], [1e9], [1e8], [1e8], [1e8],
                        [[1, 2], [0, 2]], [1e8, 1e8], [5.0, np.sqrt(125.0)], [True, False], 3)
    out = ek.evaluate(X, np.tile(np.eye(3), (3, 1, 1)), tangent=True)
    assert out.beam_tangent.shape == (1, 12, 12) and out.truss_tangent.shape == (2, 6, 6)
    np.testing.assert_allclose(out.truss_axial_force, 0.0, atol=1e-6)
    np.testing.assert_array_equal(ek.beam_dofs(), [list(range(12))])
    np.testing.assert_array_equal(ek.truss_dofs()[0], [6, 7, 8, 12, 13, 14])
    empty = ElementKernels(np.zeros((0, 2), int), np.zeros((0, 3, 3)), *([np.zeros(0)] * 5),
                           np.zeros((0, 2), int), np.zeros(0), np.zeros(0), np.zeros(0, bool), 2)
    res = empty.evaluate(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)), tangent=True)
    assert res.beam_force.shape == (0, 12) and res.truss_tangent.shape == (0, 6, 6)


def test_frame_from_vecxz_convention():
    """OpenSees geomTransf: local y = vecxz x x, local z = x x y (z in the plane of x and vecxz)."""
    F = local_frame_from_vecxz(np.zeros((1, 3)), np.array([[0.0, 5.0, 0.0]]), [0.0, 0.0, 1.0])[0]
    np.testing.assert_allclose(F, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    with pytest.raises(ValueError):
        local_frame_from_vecxz(np.zeros((1, 3)), np.array([[0.0, 0.0, 2.0]]), [0.0, 0.0, 1.0])


def _cantilever_tip_moment(t, steps, ne=20):
    """Newton (full consistent tangent, multiplicative rotation update) for a cantilever of length 1,
    EI = 1, under a tip moment t EI/L about z. Returns the tip displacement and the largest iteration count."""
    X = np.zeros((ne + 1, 3))
    X[:, 0] = np.linspace(0.0, 1.0, ne + 1)
    nodes = np.stack([np.arange(ne), np.arange(1, ne + 1)], 1)
    F0 = local_frame_from_vecxz(X[nodes[:, 0]], X[nodes[:, 1]], [0, 0, 1.0])
    ek = ElementKernels(nodes, F0, np.full(ne, 1.0 / ne), np.full(ne, 1e4), np.ones(ne), np.ones(ne), np.ones(ne),
                        np.zeros((0, 2), int), np.zeros(0), np.zeros(0), np.zeros(0, bool), ne + 1)
    dofs, nd = ek.beam_dofs(), 6 * (ne + 1)
    free = np.arange(6, nd)
    u, R = np.zeros((ne + 1, 3)), np.tile(np.eye(3), (ne + 1, 1, 1))
    worst = 0
    for s in range(1, steps + 1):
        f_ext = np.zeros(nd)
        f_ext[6 * ne + 5] = t * s / steps
        for it in range(30):
            out = ek.evaluate(X + u, R, tangent=True)
            f, K = np.zeros(nd), np.zeros((nd, nd))
            for e in range(ne):
                f[dofs[e]] += out.beam_force[e]
                K[np.ix_(dofs[e], dofs[e])] += out.beam_tangent[e]
            r = (f_ext - f)[free]
            if np.linalg.norm(r) < 1e-8 * np.linalg.norm(f_ext):  # round-off floor ~1e-10
                break
            d = np.zeros(nd)
            d[free] = np.linalg.solve(K[np.ix_(free, free)], r)
            d = d.reshape(-1, 6)
            u, R = u + d[:, :3], np_exp_so3(d[:, 3:]) @ R
        worst = max(worst, it)
    return u[-1], worst


@pytest.mark.parametrize("t, ux, uy", [(np.pi / 2, -0.36338, 0.63662), (np.pi, -1.0, 0.63662), (2 * np.pi, -1.0, 0.0)])
def test_cantilever_tip_moment_elastica(t, ux, uy):
    """Euler elastica under a tip moment (Simo & Vu-Quoc 1986; docs/references.md): tip at (sin t/t - 1,
    (1 - cos t)/t) within 1e-3 L with 20 elements (discretisation error), t = 2 pi closes the circle;
    the result does not depend on the number of load steps (8 vs 16: 1e-8); Newton with the
    consistent tangent converges in every step, in <= 8 iterations with 16 steps."""
    tip8, it8 = _cantilever_tip_moment(t, 8)
    tip16, it16 = _cantilever_tip_moment(t, 16)
    assert abs(tip8[0] - ux) < 1e-3 and abs(tip8[1] - uy) < 1e-3 and abs(tip8[2]) < 1e-12
    np.testing.assert_allclose(tip8, tip16, atol=1e-8)
    assert it8 < 29 and it16 <= 8
