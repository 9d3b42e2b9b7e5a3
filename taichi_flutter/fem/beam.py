"""3D corotational beam on a linear local Euler-Bernoulli element (Crisfield; Battini & Pacoste).

Physics only: ``@ti.func`` s with plain ``ti.Vector`` / ``ti.Matrix`` arguments, callable from any
kernel (the batched kernels of :mod:`taichi_flutter.fem.element_kernels`, or a solver's own kernel).

Degrees of freedom (global axes): ``[u1(3), w1(3), u2(3), w2(3)]``; ``u`` translations (m), ``w``
*spins* (rad): a variation ``dw_i`` changes the nodal rotation as ``dR_i = [dw_i]x R_i``. Forces are the
element internal forces (N, N m) conjugate to these DOFs, in global axes (what balances external loads).

Formulation
-----------
``frame0`` (3x3) holds the element local axes at the reference configuration as columns: local x along the
chord, local z in the plane of the user's orientation vector (OpenSees ``vecxz``), local y = z x x
(:func:`local_frame_from_vecxz`). Nodal rotations ``R_i`` are the rotations from the reference
(identity there), so the current nodal triads are ``R_i frame0``.

* Corotated frame ``R_r = [e1 e2 e3]``: ``e1`` = chord unit vector, ``q = (q1 + q2)/2`` with
  ``q_i = R_i frame0[:, 1]`` (nodal local y axes), ``e3 = e1 x q/|e1 x q|``, ``e2 = e3 x e1``
  (Battini & Pacoste 2002, Sect. 3.1: symmetric in the two nodes).
* Local deformations ``d_l = [u, theta1, theta2]`` (7): ``u = l - L0``,
  ``theta_i = log(R_r^T R_i frame0)`` (local axes, rad).
* Local forces ``f_l = K_l d_l = [N, M1(3), M2(3)]``: ``N = EA u/L0``, torque ``GJ (theta2x - theta1x)/L0``
  (``M1x = -M2x``), bending ``EI/L0 [[4, 2], [2, 4]]`` about local y (``EIy``) and z (``EIz``).
* Variations, in frame components: the frame spin is ``omega = G^T dd`` with the ``eta = q_x/q_y`` term
  of the mean vector ``q``; ``dtheta_i = J_l^{-1}(theta_i) (R_r^T dw_i - omega)``; ``du = e1 . (du2 - du1)``.
  This gives ``f_g = B^T f_l`` (``B = B_l E^T``, ``E = diag(R_r, R_r, R_r, R_r)``).
* Tangent ``K = dF/dd``, split into the *material* part ``B^T K_l B`` and the *geometric* part, the
  exact directional derivative of ``B^T f_l`` at fixed ``f_l`` (variation of ``J_l^{-T}``, of the frame
  and of ``q``, ``l``, ``eta``). The consistent tangent is **not symmetric** away from equilibrium (spins are
  non-additive, and the mean-``q`` frame is not a potential-derived choice); it is the exact Jacobian of
  the internal force with respect to spin increments, which is what Newton's method needs.

All local vectors inside this module are components in the corotated frame ``R_r``.

Functions
---------
``beam_state(x1, x2, R1, R2, frame0, L0, EA, GJ, EIy, EIz) -> BeamState`` (frame, ``d_l``, ``f_l``, ...);
``beam_force(st) -> (12,)``; ``beam_internal_force(...) -> (f (12,), f_l (7,))``;
``beam_tangent_column(st, j) -> (k_material (12,), k_geometric (12,))``, column ``j`` of the tangent.
The tangent comes by columns (the caller loops over ``j`` at run time) because a fully unrolled 12x12
matrix makes Taichi 1.7 compile for minutes. Everything is branch-free (``ti.select``), so a solver may
call these per SIMD lane without divergent control flow.

Lane-generic implementation
---------------------------
The internal force is written once, in plain Python functions (``g_*`` below) over "scalars" that may
be Taichi scalar expressions or ``ti.Vector(W)`` expressions holding W cases as SIMD lanes; 3-vectors
are tuples of 3 scalars, 3x3 matrices tuples of 3 rows. Called inside a kernel they emit straight-line
code (no ``ti.func`` inlining cost). The scalar ``ti.func`` s of this module (``beam_state``,
``beam_local_forces``, ...) unpack their ``ti.Vector`` arguments and call the same functions, and the
explicit solver (:mod:`taichi_flutter.time.explicit_kernels`) calls them with lane vectors: one
implementation of the element's physics for every solver. ``g_beam_force(..., fast=True)`` takes the
Taylor series of the rotation coefficients for every lane (valid only when all local rotations are
below ``SERIES_ANGLE``; the caller checks and branches uniformly), which avoids transcendental calls.

References
----------
Crisfield, M. A. (1990). A consistent co-rotational formulation for non-linear, three-dimensional,
beam-elements. Comput. Methods Appl. Mech. Engrg. 81, 131-150.
Crisfield, M. A. (1997). Non-linear Finite Element Analysis of Solids and Structures, Vol. 2, ch. 17.
Battini, J.-M., Pacoste, C. (2002). Co-rotational beam elements with warping effects in instability
problems. Comput. Methods Appl. Mech. Engrg. 191, 1755-1789.
"""

import functools

import numpy as np

from .. import backend  # noqa: F401  (sets TI_SKIP_VERSION_CHECK before taichi is imported)
import taichi as ti
from taichi.lang import impl as ti_impl

from .rotations import (
    SERIES_ANGLE,
    JINV_C_SERIES,
    left_jacobian_inv,
    left_jacobian_inv_t_derivative,
    mat_t_vec,
    mat_vec,
)


def local_frame_from_vecxz(X1, X2, vecxz):
    """Reference local frames (OpenSees ``geomTransf`` convention), NumPy.

    Parameters
    ----------
    X1, X2 : (E, 3) array
        Reference positions of the element end nodes (m).
    vecxz : (3,) or (E, 3) array
        A vector in the local x-z plane, not parallel to the chord.

    Returns
    -------
    frame0 : (E, 3, 3) array
        Columns local x (chord), y = vecxz x x (normalised), z = x x y.
    """
    d = np.asarray(X2, dtype=float) - np.asarray(X1, dtype=float)
    ex = d / np.linalg.norm(d, axis=-1, keepdims=True)
    ey = np.cross(np.broadcast_to(np.asarray(vecxz, dtype=float), ex.shape), ex)
    n = np.linalg.norm(ey, axis=-1, keepdims=True)
    if np.any(n < 1e-8 * np.linalg.norm(vecxz, axis=-1, keepdims=True)):
        raise ValueError("vecxz is parallel to an element chord")
    ey = ey / n
    return np.stack([ex, ey, np.cross(ex, ey)], axis=-1)


def lane_generic(fn):
    """Mark a plain Python function as a deliberate Taichi-scope helper (see "Lane-generic implementation").

    Taichi's AST transformer calls such functions at compile time with the expressions as arguments, and
    warns ("Calling non-taichi function") unless the function carries this marker. Their bodies are not
    transformed: no ``if``/``for`` on run-time values (``ti.select`` instead), no subscripting of Taichi
    vectors (tuples only; convert with :func:`g_vec3`, :func:`g_vec7`, :func:`g_rows` in ``ti.func`` scope).
    """
    @functools.wraps(fn)
    def bound(*args, **kwargs):
        # bind the result to Taichi local variables: a plain function returns expression trees, and a tree
        # used twice would be emitted twice (exponential growth through nested helpers)
        return ti_impl.expr_init(fn(*args, **kwargs))

    bound._is_wrapped_kernel = True
    bound.unbound = fn
    return bound


def bind(x):
    """Bind an expression (or a tuple of them) to Taichi local variables (see :func:`lane_generic`)."""
    return ti_impl.expr_init(x)


bind._is_wrapped_kernel = True


# --- lane-generic algebra (scalars: Taichi scalar or ti.Vector(W) expressions; see module docstring) ----
@lane_generic
def g_add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@lane_generic
def g_sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@lane_generic
def g_scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@lane_generic
def g_dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@lane_generic
def g_cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@lane_generic
def g_mv(A, v):
    """``A v`` (A as 3 rows)."""
    return tuple(A[i][0] * v[0] + A[i][1] * v[1] + A[i][2] * v[2] for i in range(3))


@lane_generic
def g_mtv(A, v):
    """``A^T v``."""
    return tuple(A[0][j] * v[0] + A[1][j] * v[1] + A[2][j] * v[2] for j in range(3))


@lane_generic
def g_mm(A, B):
    """``A B``."""
    return tuple(tuple(A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j] for j in range(3))
                 for i in range(3))


@lane_generic
def g_mtm(A, B):
    """``A^T B``."""
    return tuple(tuple(A[0][i] * B[0][j] + A[1][i] * B[1][j] + A[2][i] * B[2][j] for j in range(3))
                 for i in range(3))


@lane_generic
def g_col(A, j):
    return (A[0][j], A[1][j], A[2][j])


@lane_generic
def g_cols(a, b, c):
    """Matrix (3 rows) with columns ``a, b, c``."""
    return tuple((a[i], b[i], c[i]) for i in range(3))


@ti.func
def g_rows(M):
    """A ``ti.Matrix`` (3x3) as a tuple of rows."""
    return ((M[0, 0], M[0, 1], M[0, 2]), (M[1, 0], M[1, 1], M[1, 2]), (M[2, 0], M[2, 1], M[2, 2]))


@ti.func
def g_vec3(v):
    """A ``ti.Vector(3)`` as a tuple."""
    return (v[0], v[1], v[2])


@ti.func
def g_vec7(v):
    """A ``ti.Vector(7)`` as a tuple."""
    return (v[0], v[1], v[2], v[3], v[4], v[5], v[6])


@lane_generic
def g_horner(t2, coeffs):
    """Polynomial in ``t2``, coefficients highest power first."""
    acc = bind(0.0 * t2 + coeffs[0])
    for c in coeffs[1:]:
        acc = bind(acc * t2 + c)
    return acc


# atan(r)/r = sum (-1)^n r^2n / (2n + 1): 16 terms are exact to round-off for r <= tan(SERIES_ANGLE/2)
_ATAN_SERIES = tuple((-1.0) ** n / (2 * n + 1) for n in reversed(range(16)))


@lane_generic
def g_atan2_nonneg(y, x):
    """``atan2(y, x)`` for ``y, x >= 0`` (not both zero), accurate to round-off for lane vectors.

    ``ti.atan2`` on ``ti.Vector(f64)`` lanes is lowered to an approximation good to ~4e-8 only (taichi 1.7.4,
    LLVM 15), so the angle comes from ``atan(r)``, ``r = min/max <= 1``, reduced twice by
    ``atan r = 2 atan(r / (1 + sqrt(1 + r^2)))`` to ``r <= tan(pi/16)`` and a 16-term series.
    """
    swap = bind(y > x)
    num = bind(ti.select(swap, x, y))
    den = bind(ti.select(swap, y, x))
    r = bind(num / ti.select(den > 0.0, den, 1.0))
    r = bind(r / (1.0 + ti.sqrt(1.0 + r * r)))
    r = bind(r / (1.0 + ti.sqrt(1.0 + r * r)))
    a = bind(4.0 * r * g_horner(r * r, _ATAN_SERIES))
    return ti.select(swap, 0.5 * np.pi - a, a)


@lane_generic
def g_log_so3(R, fast=False):
    """Rotation vector of R (3 rows), as :func:`taichi_flutter.fem.rotations.log_so3` (Spurrier, branch-free).

    ``fast``: every lane has an angle below ``SERIES_ANGLE`` (the caller guarantees it): the trace is the
    best pivot and ``atan`` comes from its series (no transcendental call).
    """
    tr = bind(R[0][0] + R[1][1] + R[2][2])
    a0 = bind(R[2][1] - R[1][2])
    a1 = bind(R[0][2] - R[2][0])
    a2 = bind(R[1][0] - R[0][1])
    if fast:
        w4 = bind(1.0 + tr)  # 4 w^2 (the trace pivot: angle < pi/2)
        inv = bind(1.0 / ti.sqrt(w4 * w4 + a0 * a0 + a1 * a1 + a2 * a2))
        w = bind(w4 * inv)
        v = bind((a0 * inv, a1 * inv, a2 * inv))
        g = bind((2.0 / w) * g_horner(g_dot(v, v) / (w * w), _ATAN_SERIES))
        return g_scale(g, v)
    s01 = bind(R[1][0] + R[0][1])
    s02 = bind(R[2][0] + R[0][2])
    s12 = bind(R[2][1] + R[1][2])
    best = bind(1.0 + tr)
    col = (best, a0, a1, a2)
    for i, cand in ((0, (a0, None, s01, s02)), (1, (a1, s01, None, s12)), (2, (a2, s02, s12, None))):
        d = bind(1.0 + 2.0 * R[i][i] - tr)
        take = bind(d > best)
        col = bind(tuple(ti.select(take, d if c is None else c, o) for c, o in zip(cand, col)))
        best = bind(ti.max(best, d))
    inv = bind(1.0 / ti.sqrt(col[0] * col[0] + col[1] * col[1] + col[2] * col[2] + col[3] * col[3]))
    sign = bind(ti.select(col[0] < 0.0, -inv, inv))
    w = bind(col[0] * sign)
    v = bind((col[1] * sign, col[2] * sign, col[3] * sign))
    s = bind(ti.sqrt(g_dot(v, v)))
    small = bind(s < 1e-3 * w)
    ws = bind(ti.select(small, w, 1.0))
    r2 = bind((s / ws) * (s / ws))
    g = bind(ti.select(small, (2.0 / ws) * (1.0 - r2 / 3.0 + r2 * r2 / 5.0),
                     2.0 * g_atan2_nonneg(s, w) / ti.select(small, 1.0, s)))
    return g_scale(g, v)


@lane_generic
def g_jinv_coef(theta, fast=False):
    """``c = (1 - (t/2) cot(t/2))/t^2`` of ``J_l^{-1} = I - T/2 + c T^2`` (as in ``rotations``)."""
    t2 = g_dot(theta, theta)
    series = g_horner(t2, JINV_C_SERIES)
    if fast:
        return series
    t = bind(ti.sqrt(t2))
    small = bind(t < SERIES_ANGLE)
    ts = bind(ti.select(small, 1.0, t))
    h = bind(0.5 * ts)
    return ti.select(small, series, 1.0 / (ts * ts) - 0.5 * (ti.cos(h) / ti.sin(h)) / ts)


@lane_generic
def g_jinv_t_apply(theta, M, fast=False):
    """``J_l^{-T}(theta) M = M + theta x M / 2 + c theta x (theta x M)``: moments conjugate to spins."""
    c = g_jinv_coef(theta, fast)
    tm = g_cross(theta, M)
    ttm = g_cross(theta, tm)
    return tuple(M[i] + 0.5 * tm[i] + c * ttm[i] for i in range(3))


@lane_generic
def g_beam_local_forces(d_l, L0, EA, GJ, EIy, EIz):
    """Tuple version of :func:`beam_local_forces`."""
    T = bind(GJ * (d_l[4] - d_l[1]) / L0)
    ky = 2.0 * EIy / L0
    kz = 2.0 * EIz / L0
    return (EA * d_l[0] / L0, -T, ky * (2.0 * d_l[2] + d_l[5]), kz * (2.0 * d_l[3] + d_l[6]),
            T, ky * (d_l[2] + 2.0 * d_l[5]), kz * (d_l[3] + 2.0 * d_l[6]))


@lane_generic
def g_local_force(N, m1, m2, q1, q2, l):
    """Tuple version of :func:`_local_force`: blocks ``(f_u2, f_w1, f_w2)`` in frame components."""
    s = g_add(m1, m2)
    inv_qy = bind(2.0 / (q1[1] + q2[1]))
    eta = 0.5 * (q1[0] + q2[0]) * inv_qy
    g = bind(0.5 * s[0] * inv_qy)
    inv_l = bind(1.0 / l)
    fu2 = (N, -s[2] * inv_l, (s[1] + eta * s[0]) * inv_l)
    fw1 = (m1[0] - g * q1[1], m1[1] + g * q1[0], m1[2])
    fw2 = (m2[0] - g * q2[1], m2[1] + g * q2[0], m2[2])
    return fu2, fw1, fw2


@lane_generic
def g_to_global(Rr, fu2, fw1, fw2):
    """Element force (12-tuple) on ``[u1, w1, u2, w2]`` in global axes from the frame blocks."""
    gu = g_mv(Rr, fu2)
    g1 = g_mv(Rr, fw1)
    g2 = g_mv(Rr, fw2)
    return (-gu[0], -gu[1], -gu[2], g1[0], g1[1], g1[2], gu[0], gu[1], gu[2], g2[0], g2[1], g2[2])


@lane_generic
def g_beam_frame(d, R1, R2, frame0):
    """Corotated frame of a beam with current chord ``d`` (x2 - x1) and nodal rotations R1, R2.

    Returns ``(Rr, l, Rb1, Rb2)``: frame (3 rows, columns e1 e2 e3), chord length, and the nodal triads
    relative to the frame ``Rb_i = R_r^T R_i frame0``.
    """
    l = bind(ti.sqrt(g_dot(d, d)))
    e1 = g_scale(1.0 / l, d)
    T1 = g_mm(R1, frame0)
    T2 = g_mm(R2, frame0)
    e3 = g_cross(e1, (T1[0][1] + T2[0][1], T1[1][1] + T2[1][1], T1[2][1] + T2[2][1]))
    e3 = g_scale(1.0 / ti.sqrt(g_dot(e3, e3)), e3)
    Rr = g_cols(e1, g_cross(e3, e1), e3)
    return Rr, l, g_mtm(Rr, T1), g_mtm(Rr, T2)


@lane_generic
def g_beam_force(d, R1, R2, frame0, L0, EA, GJ, EIy, EIz, fast=False):
    """Internal force of a corotational beam, lane-generic (see the module docstring).

    Parameters
    ----------
    d : 3-tuple      current chord x2 - x1 (m)
    R1, R2 : 3 rows  nodal rotations from the reference
    frame0 : 3 rows  reference element frame (columns local x, y, z)
    L0, EA, GJ, EIy, EIz : section constants (as :func:`beam_state`)
    fast : bool      series coefficients only (all local rotations below ``SERIES_ANGLE``)

    Returns
    -------
    dict with ``f`` (12-tuple, global axes), and the intermediate quantities ``Rr, l, q1, q2, th1, th2,
    d_l, f_l, m1, m2, fu2, fw1, fw2``.
    """
    Rr, l, Rb1, Rb2 = g_beam_frame(d, R1, R2, frame0)
    return g_beam_force_from_frame(Rr, l, Rb1, Rb2, L0, EA, GJ, EIy, EIz, fast)


@lane_generic
def g_beam_force_from_frame(Rr, l, Rb1, Rb2, L0, EA, GJ, EIy, EIz, fast=False):
    """Second half of :func:`g_beam_force`, from the output of :func:`g_beam_frame` (a caller may test
    :func:`g_beam_fast_ok` in between and branch)."""
    th1 = g_log_so3(Rb1, fast)
    th2 = g_log_so3(Rb2, fast)
    d_l = bind((l - L0, th1[0], th1[1], th1[2], th2[0], th2[1], th2[2]))
    f_l = g_beam_local_forces(d_l, L0, EA, GJ, EIy, EIz)
    m1 = g_jinv_t_apply(th1, (f_l[1], f_l[2], f_l[3]), fast)
    m2 = g_jinv_t_apply(th2, (f_l[4], f_l[5], f_l[6]), fast)
    q1 = g_col(Rb1, 1)
    q2 = g_col(Rb2, 1)
    fu2, fw1, fw2 = g_local_force(f_l[0], m1, m2, q1, q2, l)
    return dict(f=g_to_global(Rr, fu2, fw1, fw2), Rr=Rr, l=l, q1=q1, q2=q2, th1=th1, th2=th2, d_l=d_l,
                f_l=f_l, m1=m1, m2=m2, fu2=fu2, fw1=fw1, fw2=fw2, Rb1=Rb1, Rb2=Rb2)


@lane_generic
def g_beam_fast_ok(Rb1, Rb2):
    """Margin (per lane) for ``fast=True``: ``min(trace Rb1, trace Rb2) - (1 + 2 cos SERIES_ANGLE)``; both
    relative rotation angles are below ``SERIES_ANGLE`` where it is positive. A lane-vector caller takes
    ``.min()`` over the lanes and branches on its sign."""
    return ti.min(Rb1[0][0] + Rb1[1][1] + Rb1[2][2], Rb2[0][0] + Rb2[1][1] + Rb2[2][2]) - FAST_TRACE

FAST_TRACE = 1.0 + 2.0 * float(np.cos(SERIES_ANGLE))


vec3 = ti.types.vector(3, ti.f64)
mat3 = ti.types.matrix(3, 3, ti.f64)

BeamState = ti.types.struct(
    Rr=mat3,  # corotated frame [e1 e2 e3]
    l=ti.f64,  # current chord length
    q1=vec3,  # nodal local-y vectors q_i, frame components
    q2=vec3,
    d_l=ti.types.vector(7, ti.f64),  # local deformations [u, theta1, theta2]
    f_l=ti.types.vector(7, ti.f64),  # local forces [N, M1, M2]
    Jinv1=mat3,  # J_l^{-1}(theta_i)
    Jinv2=mat3,
    m1=vec3,  # moments conjugate to spins, J_l^{-T}(theta_i) M_i
    m2=vec3,
    D1=mat3,  # d(J_l^{-T}(theta_i) M_i)/d theta_i at fixed M_i
    D2=mat3,
    fu2=vec3,  # local force blocks B_l^T f_l (f_u1 = -f_u2)
    fw1=vec3,
    fw2=vec3,
    section=ti.types.vector(5, ti.f64),  # L0, EA, GJ, EIy, EIz
)
"""State of one corotational beam at a configuration (all vectors in frame components)."""


@ti.func
def beam_local_forces(d_l, L0, EA, GJ, EIy, EIz):
    """Local Euler-Bernoulli forces ``f_l = K_l d_l`` (7,) on ``[u, theta1(3), theta2(3)]``.

    Parameters
    ----------
    d_l : ti.Vector(7)
        ``[u (m), theta1 (3, rad), theta2 (3, rad)]``, rotations in the corotated frame.
    L0 : float
        Reference length (m).
    EA, GJ, EIy, EIz : float
        Axial (N), torsional and bending stiffnesses about local y and z (N m^2).

    Returns
    -------
    ti.Vector(7)
        ``[N, M1(3), M2(3)]`` (N, N m): ``N = EA u/L0``, ``M2x = -M1x = GJ (theta2x - theta1x)/L0``,
        ``[M1, M2] = EI/L0 [[4, 2], [2, 4]] [theta1, theta2]`` about y (``EIy``) and z (``EIz``).
    """
    return ti.Vector(g_beam_local_forces(g_vec7(d_l), L0, EA, GJ, EIy, EIz))


@ti.func
def _local_force(N, m1, m2, q1, q2, l):
    """``B_l^T f_l`` in frame components, blocks ``(f_u2, f_w1, f_w2)`` (``f_u1 = -f_u2``).

    ``m_i = J_l^{-T}(theta_i) M_i`` are the moments conjugate to spins; the frame spin ``omega = G^T dd``
    contributes ``-G s`` with ``s = m1 + m2`` (see :func:`_frame_spin`, its transpose).
    """
    fu2, fw1, fw2 = g_local_force(N, g_vec3(m1), g_vec3(m2), g_vec3(q1), g_vec3(q2), l)
    return ti.Vector(fu2), ti.Vector(fw1), ti.Vector(fw2)


@ti.func
def _local_force_variation(N, m1, m2, q1, q2, l, dm1, dm2, dq1, dq2, dl):
    """Directional derivative of :func:`_local_force` at fixed ``N``."""
    s = m1 + m2
    ds = dm1 + dm2
    qy = 0.5 * (q1[1] + q2[1])
    dqy = 0.5 * (dq1[1] + dq2[1])
    eta = 0.5 * (q1[0] + q2[0]) / qy
    deta = (0.5 * (dq1[0] + dq2[0]) - eta * dqy) / qy
    g = 0.5 * s[0] / qy
    dg = 0.5 * ds[0] / qy - g * dqy / qy
    dfu2 = ti.Vector([
        0.0,
        -ds[2] / l + s[2] * dl / (l * l),
        (ds[1] + eta * ds[0] + deta * s[0]) / l - (s[1] + eta * s[0]) * dl / (l * l),
    ])
    dfw1 = dm1 - dg * ti.Vector([q1[1], -q1[0], 0.0]) - g * ti.Vector([dq1[1], -dq1[0], 0.0])
    dfw2 = dm2 - dg * ti.Vector([q2[1], -q2[0], 0.0]) - g * ti.Vector([dq2[1], -dq2[0], 0.0])
    return dfu2, dfw1, dfw2


@ti.func
def _frame_spin(a1, b1, a2, b2, q1, q2, l):
    """Spin ``omega = G^T dd`` of the corotated frame (frame components) for a variation
    ``dd = [a1, b1, a2, b2]`` (translations and spins, frame components)."""
    qy = 0.5 * (q1[1] + q2[1])
    eta = 0.5 * (q1[0] + q2[0]) / qy
    a = a2 - a1
    w0 = 0.5 * (q1[1] * b1[0] - q1[0] * b1[1] + q2[1] * b2[0] - q2[0] * b2[1]) / qy - eta * a[2] / l
    return ti.Vector([w0, -a[2] / l, a[1] / l])


@ti.func
def _to_global(Rr, fu2, fw1, fw2):
    return ti.Vector(g_to_global(g_rows(Rr), g_vec3(fu2), g_vec3(fw1), g_vec3(fw2)))


@ti.func
def beam_state(x1, x2, R1, R2, frame0, L0, EA, GJ, EIy, EIz):
    """Corotated frame, local deformations and forces of a 3D corotational beam.

    Parameters
    ----------
    x1, x2 : ti.Vector(3)
        Current node positions (m).
    R1, R2 : ti.Matrix(3, 3)
        Current nodal rotations from the reference (identity at the reference).
    frame0 : ti.Matrix(3, 3)
        Reference element frame, columns local x (chord), y, z.
    L0 : float
        Reference (stress-free) length (m).
    EA, GJ, EIy, EIz : float
        Section stiffnesses (N; N m^2), bending ``EIy`` about local y, ``EIz`` about local z.

    Returns
    -------
    BeamState
        Input of :func:`beam_force` and :func:`beam_tangent_column`.
    """
    g = g_beam_force(g_vec3(x2 - x1), g_rows(R1), g_rows(R2), g_rows(frame0), L0, EA, GJ, EIy, EIz)
    th1 = ti.Vector(g["th1"])
    th2 = ti.Vector(g["th2"])
    f_l = ti.Vector(g["f_l"])
    M1 = ti.Vector([f_l[1], f_l[2], f_l[3]])
    M2 = ti.Vector([f_l[4], f_l[5], f_l[6]])
    Rr = ti.Matrix(g["Rr"])
    l = g["l"]
    q1 = ti.Vector(g["q1"])
    q2 = ti.Vector(g["q2"])
    d_l = ti.Vector(g["d_l"])
    Jinv1 = left_jacobian_inv(th1)
    Jinv2 = left_jacobian_inv(th2)
    m1 = ti.Vector(g["m1"])
    m2 = ti.Vector(g["m2"])
    fu2 = ti.Vector(g["fu2"])
    fw1 = ti.Vector(g["fw1"])
    fw2 = ti.Vector(g["fw2"])
    return BeamState(
        Rr=Rr, l=l, q1=q1, q2=q2, d_l=d_l, f_l=f_l, Jinv1=Jinv1, Jinv2=Jinv2, m1=m1, m2=m2,
        D1=left_jacobian_inv_t_derivative(th1, M1), D2=left_jacobian_inv_t_derivative(th2, M2),
        fu2=fu2, fw1=fw1, fw2=fw2, section=ti.Vector([L0, EA, GJ, EIy, EIz]),
    )


@ti.func
def beam_force(st):
    """Internal force ``f`` (12,) on ``[u1, w1, u2, w2]`` in global axes (N, N m) of a :class:`BeamState`."""
    return _to_global(st.Rr, st.fu2, st.fw1, st.fw2)


@ti.func
def beam_internal_force(x1, x2, R1, R2, frame0, L0, EA, GJ, EIy, EIz):
    """Internal force of a 3D corotational beam (arguments of :func:`beam_state`).

    Returns
    -------
    f : ti.Vector(12)
        Internal force on ``[u1, w1, u2, w2]`` in global axes (N, N m).
    f_l : ti.Vector(7)
        Local forces ``[N, M1(3), M2(3)]`` in the corotated frame (N, N m), conjugate to
        ``[u, theta1, theta2]``.
    """
    st = beam_state(x1, x2, R1, R2, frame0, L0, EA, GJ, EIy, EIz)
    return beam_force(st), st.f_l


@ti.func
def beam_tangent_column(st, j):
    """Column ``j`` of the consistent tangent, split into material and geometric parts.

    Call it in a run-time loop ``for j in range(12)`` (not ``ti.static``) to keep kernels small.

    Parameters
    ----------
    st : BeamState
        From :func:`beam_state`.
    j : int
        Global DOF of the element, 0..11 in ``[u1, w1, u2, w2]`` (``w`` spins in global axes).

    Returns
    -------
    k_material : ti.Vector(12)
        ``(B^T K_l B)[:, j]``.
    k_geometric : ti.Vector(12)
        Derivative of ``B^T f_l`` at fixed ``f_l`` along DOF ``j``. ``K = K_material + K_geometric``
        is ``dF/dd``; it is not symmetric in general.
    """
    Rr, l, q1, q2 = st.Rr, st.l, st.q1, st.q2
    c = j % 3
    blk = j // 3
    u = ti.Vector([Rr[c, 0], Rr[c, 1], Rr[c, 2]])  # R_r^T e_c
    a1 = u * ti.cast(blk == 0, ti.f64)
    b1 = u * ti.cast(blk == 1, ti.f64)
    a2 = u * ti.cast(blk == 2, ti.f64)
    b2 = u * ti.cast(blk == 3, ti.f64)
    omega = _frame_spin(a1, b1, a2, b2, q1, q2, l)
    p1 = b1 - omega  # spin of node i relative to the frame
    p2 = b2 - omega
    dth1 = mat_vec(st.Jinv1, p1)
    dth2 = mat_vec(st.Jinv2, p2)
    dl = a2[0] - a1[0]
    sec = st.section
    # material part: B^T K_l B dd
    dd_l = ti.Vector([dl, dth1[0], dth1[1], dth1[2], dth2[0], dth2[1], dth2[2]])
    df = beam_local_forces(dd_l, sec[0], sec[1], sec[2], sec[3], sec[4])
    dm1 = mat_t_vec(st.Jinv1, ti.Vector([df[1], df[2], df[3]]))
    dm2 = mat_t_vec(st.Jinv2, ti.Vector([df[4], df[5], df[6]]))
    ku2, kw1, kw2 = _local_force(df[0], dm1, dm2, q1, q2, l)
    k_mat = _to_global(Rr, ku2, kw1, kw2)
    # geometric part: variations of J_l^{-T}, q_i, l, eta at fixed f_l, and the frame carrying f
    gm1 = mat_vec(st.D1, dth1)
    gm2 = mat_vec(st.D2, dth2)
    gu2, gw1, gw2 = _local_force_variation(
        st.f_l[0], st.m1, st.m2, q1, q2, l, gm1, gm2, p1.cross(q1), p2.cross(q2), dl
    )
    gu2 += omega.cross(st.fu2)  # d(R_r f_k) = R_r (omega x f_k)
    gw1 += omega.cross(st.fw1)
    gw2 += omega.cross(st.fw2)
    return k_mat, _to_global(Rr, gu2, gw1, gw2)
