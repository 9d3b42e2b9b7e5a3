"""Finite rotations on SO(3): Taichi functions and their NumPy twins.

One file holds both implementations so that they stay in step; ``tests/fem/test_rotations.py`` checks
them against each other. Conventions (used by every element and solver of the package):

* A rotation is a 3x3 orthogonal matrix ``R`` (det +1) mapping material (reference) vectors to current
  ones. A rotation vector ``theta`` (rad) has angle ``|theta|`` and axis ``theta/|theta|``.
* Rotation increments are *spins in global axes*: ``R_new = exp([dw]x) R_old`` (left, multiplicative
  update). Rotation vectors are never added.
* ``J_l(theta)`` is the left Jacobian of the exponential: ``exp(theta + d) = exp([J_l(theta) d]x)
  exp(theta) + O(d^2)``, i.e. ``d(exp theta) exp(theta)^T = [J_l dtheta]x``. So a spin ``dw`` changes the
  rotation vector by ``dtheta = J_l(theta)^{-1} dw``.

Closed forms with ``t = |theta|``, ``T = [theta]x``:

* ``exp(theta) = I + a T + b T^2``,  ``a = sin t / t``, ``b = (1 - cos t)/t^2 = (sin(t/2)/(t/2))^2/2``
  (the half-angle form has no cancellation; Rodrigues).
* ``J_l = I + b T + c1 T^2``,  ``c1 = (t - sin t)/t^3``.
* ``J_l^{-1} = I - T/2 + c T^2``,  ``c = (1 - (t/2) cot(t/2))/t^2 = sum_n |B_2n|/(2n)! t^(2n-2)``.
* ``D(theta, m) = d(J_l^{-T}(theta) m)/d theta = -[m]x/2 + (c'/t) (T^2 m) theta^T
  + c ((theta.m) I + theta m^T - 2 m theta^T)``, the derivative that the geometric stiffness of a
  corotational beam needs (the variation of ``J_l^{-T}`` at fixed local moments ``m``).

Coefficients with cancellation (``c1``, ``c``, ``c'/t``) switch to their Taylor series below
``SERIES_ANGLE`` (rad); the series are accurate to round-off there.

The logarithm extracts a unit quaternion as Spurrier does (pivot on the largest of the trace and the
diagonal; here the pivot column of Shepperd's matrix ``4 q q^T``, normalised, no ``arccos``), chooses
``w >= 0`` and returns ``2 atan2(|v|, w) v/|v|``: angle in ``[0, pi]``, accurate near 0 and near pi. The
Taichi functions are branch-free (``ti.select``), which keeps kernels small and SIMD-friendly.

References
----------
Spurrier, R. A. (1978). Comment on "Singularity-free extraction of a quaternion from a direction-cosine
matrix". J. Spacecraft Rockets 15(4), 255.
Shepperd, S. W. (1978). Quaternion from rotation matrix. J. Guidance Control 1(3), 223-224.
Crisfield, M. A. (1997). Non-linear Finite Element Analysis of Solids and Structures, Vol. 2, ch. 16-17.
Battini, J.-M., Pacoste, C. (2002). Co-rotational beam elements with warping effects in instability
problems. Comput. Methods Appl. Mech. Engrg. 191, 1755-1789 (their ``T_s`` plays the role of ``J_l``).
"""


import math
from fractions import Fraction

import numpy as np

from .. import backend  # noqa: F401  (sets TI_SKIP_VERSION_CHECK before taichi is imported)
import taichi as ti

# --- coefficient series (shared by both implementations) -------------------------------------------------

SERIES_ANGLE = 0.5
"""Below this angle (rad) the cancelling coefficients use their Taylor series."""

TINY_ANGLE = 1e-4
"""Below this angle (rad) ``sin t / t`` uses its series (only to avoid 0/0)."""

_BERNOULLI_ABS = (  # |B_2n|, n = 1..9
    Fraction(1, 6), Fraction(1, 30), Fraction(1, 42), Fraction(1, 30), Fraction(5, 66),
    Fraction(691, 2730), Fraction(7, 6), Fraction(3617, 510), Fraction(43867, 798),
)
_JINV = [b / math.factorial(2 * n) for n, b in enumerate(_BERNOULLI_ABS, start=1)]  # c = sum _JINV[k] t^2k


def _horner_desc(coeffs):
    """Coefficients in t^2, constant term first -> tuple of floats, highest power first (for Horner)."""
    return tuple(float(c) for c in reversed(coeffs))


#: Horner coefficients (highest power first) of the series of c(t) in J_l^-1 = I - S/2 + c S^2, in t^2
JINV_C_SERIES = _horner_desc(_JINV[:8])
_DC_SERIES = _horner_desc([2 * k * _JINV[k] for k in range(1, 9)])  # c'(t)/t
_C1_SERIES = _horner_desc([Fraction((-1) ** n, math.factorial(2 * n + 3)) for n in range(8)])
_SINC_SERIES = _horner_desc([Fraction((-1) ** n, math.factorial(2 * n + 1)) for n in range(4)])


# --- Taichi functions ----------------------------------------------------------------------------------


@ti.func
def _series(t2, coeffs: ti.template()):
    acc = 0.0
    for c in ti.static(coeffs):
        acc = acc * t2 + c
    return acc


@ti.func
def _sinc(t):
    small = t < TINY_ANGLE
    return ti.select(small, _series(t * t, _SINC_SERIES), ti.sin(t) / ti.select(small, 1.0, t))


@ti.func
def _coef_c(t):
    """``c = (1 - (t/2) cot(t/2))/t^2`` and ``c'(t)/t`` (branch-free)."""
    small = t < SERIES_ANGLE
    ts = ti.select(small, 1.0, t)
    h = 0.5 * ts
    cot = ti.cos(h) / ti.sin(h)
    c = ti.select(small, _series(t * t, JINV_C_SERIES), 1.0 / (ts * ts) - 0.5 * cot / ts)
    dc = ti.select(
        small,
        _series(t * t, _DC_SERIES),
        -2.0 / ts**4 + 0.5 * cot / ts**3 + 0.25 / (ts * ts * ti.sin(h) ** 2),
    )
    return c, dc


# Small dense algebra written out entry by entry: Taichi inlines its generic ``@`` through several layers
# of Python-level functions, which makes kernels full of 3x3 products slow to compile (about 0.6 s per
# matrix product with taichi 1.7.4, against 0.1 s here).


@ti.func
def mat_vec(A, v):
    """``A v`` for a 3x3 matrix and a 3-vector."""
    return ti.Vector([
        A[0, 0] * v[0] + A[0, 1] * v[1] + A[0, 2] * v[2],
        A[1, 0] * v[0] + A[1, 1] * v[1] + A[1, 2] * v[2],
        A[2, 0] * v[0] + A[2, 1] * v[1] + A[2, 2] * v[2],
    ])


@ti.func
def mat_t_vec(A, v):
    """``A^T v`` for a 3x3 matrix and a 3-vector."""
    return ti.Vector([
        A[0, 0] * v[0] + A[1, 0] * v[1] + A[2, 0] * v[2],
        A[0, 1] * v[0] + A[1, 1] * v[1] + A[2, 1] * v[2],
        A[0, 2] * v[0] + A[1, 2] * v[1] + A[2, 2] * v[2],
    ])


@ti.func
def _col(B, j: ti.template()):
    return ti.Vector([B[0, j], B[1, j], B[2, j]])


@ti.func
def mat_mat(A, B):
    """``A B`` for 3x3 matrices."""
    return ti.Matrix.cols([mat_vec(A, _col(B, 0)), mat_vec(A, _col(B, 1)), mat_vec(A, _col(B, 2))])


@ti.func
def mat_t_mat(A, B):
    """``A^T B`` for 3x3 matrices."""
    return ti.Matrix.cols([mat_t_vec(A, _col(B, 0)), mat_t_vec(A, _col(B, 1)), mat_t_vec(A, _col(B, 2))])


@ti.func
def outer(a, b):
    """``a b^T`` for 3-vectors."""
    return ti.Matrix([
        [a[0] * b[0], a[0] * b[1], a[0] * b[2]],
        [a[1] * b[0], a[1] * b[1], a[1] * b[2]],
        [a[2] * b[0], a[2] * b[1], a[2] * b[2]],
    ])


@ti.func
def skew(v):
    """Skew-symmetric matrix ``[v]x`` (3x3) with ``[v]x u = v x u``."""
    return ti.Matrix([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@ti.func
def _quadratic(theta, a, b):
    """``I + a T + b T^2`` with ``T = [theta]x`` (``T^2 = theta theta^T - |theta|^2 I``)."""
    x, y, z = theta[0], theta[1], theta[2]
    d = 1.0 - b * (x * x + y * y + z * z)
    return ti.Matrix([
        [d + b * x * x, b * x * y - a * z, b * x * z + a * y],
        [b * x * y + a * z, d + b * y * y, b * y * z - a * x],
        [b * x * z - a * y, b * y * z + a * x, d + b * z * z],
    ])


@ti.func
def exp_so3(theta):
    """Rotation matrix ``exp([theta]x)`` (Rodrigues) of a rotation vector ``theta`` (3,), rad."""
    t = theta.norm()
    s = _sinc(0.5 * t)
    return _quadratic(theta, _sinc(t), 0.5 * s * s)


@ti.func
def log_so3(R):
    """Rotation vector ``theta`` (3,), ``|theta| <= pi``, with ``exp([theta]x) = R``.

    Spurrier's choice written branch-free (``ti.select``): the column of the matrix ``4 q q^T`` (Shepperd)
    with the largest diagonal entry, normalised, gives the quaternion ``(w, v)``; ``w >= 0`` is chosen.
    """
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    a0 = R[2, 1] - R[1, 2]
    a1 = R[0, 2] - R[2, 0]
    a2 = R[1, 0] - R[0, 1]
    s01 = R[1, 0] + R[0, 1]
    s02 = R[2, 0] + R[0, 2]
    s12 = R[2, 1] + R[1, 2]
    best = 1.0 + tr
    col = ti.Vector([best, a0, a1, a2])
    d = 1.0 + 2.0 * R[0, 0] - tr
    col = ti.select(d > best, ti.Vector([a0, d, s01, s02]), col)
    best = ti.max(best, d)
    d = 1.0 + 2.0 * R[1, 1] - tr
    col = ti.select(d > best, ti.Vector([a1, s01, d, s12]), col)
    best = ti.max(best, d)
    d = 1.0 + 2.0 * R[2, 2] - tr
    col = ti.select(d > best, ti.Vector([a2, s02, s12, d]), col)
    q = col / col.norm()
    q = ti.select(q[0] < 0.0, -q, q)
    w = q[0]
    v = ti.Vector([q[1], q[2], q[3]])
    s = v.norm()
    small = s < 1e-3 * w
    ws = ti.select(small, w, 1.0)
    r2 = (s / ws) ** 2
    g = ti.select(
        small, (2.0 / ws) * (1.0 - r2 / 3.0 + r2 * r2 / 5.0), 2.0 * ti.atan2(s, w) / ti.select(small, 1.0, s)
    )
    return g * v


@ti.func
def left_jacobian(theta):
    """Left Jacobian ``J_l(theta)`` (3x3) of the SO(3) exponential."""
    t = theta.norm()
    s = _sinc(0.5 * t)
    small = t < SERIES_ANGLE
    ts = ti.select(small, 1.0, t)
    c1 = ti.select(small, _series(t * t, _C1_SERIES), (ts - ti.sin(ts)) / ts**3)
    return _quadratic(theta, 0.5 * s * s, c1)


@ti.func
def left_jacobian_inv(theta):
    """Inverse left Jacobian ``J_l(theta)^{-1}`` (3x3): ``dtheta = J_l^{-1} dw`` for a spin ``dw``."""
    c, dc = _coef_c(theta.norm())
    return _quadratic(theta, -0.5, c)


@ti.func
def left_jacobian_inv_t_derivative(theta, m):
    """``D = d(J_l^{-T}(theta) m)/d theta`` (3x3) at fixed ``m`` (3,); see the module docstring."""
    c, dc = _coef_c(theta.norm())
    tm = theta.dot(m)
    ttm = tm * theta - theta.dot(theta) * m  # theta x (theta x m)
    ctm = c * tm
    diag = ti.Matrix([[ctm, 0.0, 0.0], [0.0, ctm, 0.0], [0.0, 0.0, ctm]])
    return diag - 0.5 * skew(m) + outer(dc * ttm - 2.0 * c * m, theta) + c * outer(theta, m)


@ti.func
def rotate_spin(R, dw):
    """Multiplicative update ``exp([dw]x) R`` of a rotation matrix by a spin ``dw`` in global axes."""
    return mat_mat(exp_so3(dw), R)


# --- NumPy twins (vectorised over leading axes) --------------------------------------------------------


def _np_series(t2, coeffs):
    acc = np.zeros_like(t2)
    for c in coeffs:
        acc = acc * t2 + c
    return acc


def _np_sinc(t):
    safe = np.where(t < TINY_ANGLE, 1.0, t)
    return np.where(t < TINY_ANGLE, _np_series(t * t, _SINC_SERIES), np.sin(safe) / safe)


def _np_coef_c(t):
    small = t < SERIES_ANGLE
    ts = np.where(small, 1.0, t)
    h = 0.5 * ts
    cot = np.cos(h) / np.sin(h)
    c = np.where(small, _np_series(t * t, JINV_C_SERIES), 1.0 / ts**2 - 0.5 * cot / ts)
    dc = np.where(
        small,
        _np_series(t * t, _DC_SERIES),
        -2.0 / ts**4 + 0.5 * cot / ts**3 + 0.25 / (ts**2 * np.sin(h) ** 2),
    )
    return c, dc


def np_skew(v):
    """``[v]x`` for ``v`` (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def _np_quadratic(theta, a, b):
    """``I + a T + b T^2`` with scalar coefficients (...) and ``T = [theta]x``."""
    T = np_skew(theta)
    return np.eye(3) + a[..., None, None] * T + b[..., None, None] * (T @ T)


def np_exp_so3(theta):
    """``exp([theta]x)`` for ``theta`` (..., 3) -> (..., 3, 3). NumPy twin of :func:`exp_so3`."""
    theta = np.asarray(theta, dtype=float)
    t = np.linalg.norm(theta, axis=-1)
    s = _np_sinc(0.5 * t)
    return _np_quadratic(theta, _np_sinc(t), 0.5 * s * s)


def np_log_so3(R):
    """Rotation vector (..., 3), ``|theta| <= pi``, of ``R`` (..., 3, 3). Twin of :func:`log_so3`."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R, axis1=-2, axis2=-1)
    a = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s01, s02, s12 = R[..., 1, 0] + R[..., 0, 1], R[..., 2, 0] + R[..., 0, 2], R[..., 2, 1] + R[..., 1, 2]
    d0, d1, d2 = (1.0 + 2.0 * R[..., i, i] - tr for i in range(3))
    K = np.stack(  # columns of 4 q q^T (Shepperd), quaternion order (w, v0, v1, v2)
        [
            np.stack([1.0 + tr, a[..., 0], a[..., 1], a[..., 2]], -1),
            np.stack([a[..., 0], d0, s01, s02], -1),
            np.stack([a[..., 1], s01, d1, s12], -1),
            np.stack([a[..., 2], s02, s12, d2], -1),
        ],
        -2,
    )
    pick = np.argmax(np.stack([1.0 + tr, d0, d1, d2], -1), axis=-1)  # first maximum, as in log_so3
    col = np.take_along_axis(K, pick[..., None, None], axis=-2)[..., 0, :]
    q = col / np.linalg.norm(col, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0.0, -q, q)
    w, v = q[..., 0], q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    small = s < 1e-3 * w
    ws = np.where(small, w, 1.0)
    r2 = (s / ws) ** 2
    g = np.where(
        small, (2.0 / ws) * (1.0 - r2 / 3.0 + r2 * r2 / 5.0), 2.0 * np.arctan2(s, w) / np.where(small, 1.0, s)
    )
    return g[..., None] * v


def np_left_jacobian(theta):
    """``J_l(theta)`` (..., 3, 3). Twin of :func:`left_jacobian`."""
    theta = np.asarray(theta, dtype=float)
    t = np.linalg.norm(theta, axis=-1)
    ts = np.where(t < SERIES_ANGLE, 1.0, t)
    c1 = np.where(t < SERIES_ANGLE, _np_series(t * t, _C1_SERIES), (ts - np.sin(ts)) / ts**3)
    s = _np_sinc(0.5 * t)
    return _np_quadratic(theta, 0.5 * s * s, c1)


def np_left_jacobian_inv(theta):
    """``J_l(theta)^{-1}`` (..., 3, 3). Twin of :func:`left_jacobian_inv`."""
    theta = np.asarray(theta, dtype=float)
    c, _ = _np_coef_c(np.linalg.norm(theta, axis=-1))
    return _np_quadratic(theta, np.full_like(c, -0.5), c)


def np_left_jacobian_inv_t_derivative(theta, m):
    """``d(J_l^{-T}(theta) m)/d theta`` (..., 3, 3). Twin of :func:`left_jacobian_inv_t_derivative`."""
    theta = np.asarray(theta, dtype=float)
    m = np.asarray(m, dtype=float)
    c, dc = _np_coef_c(np.linalg.norm(theta, axis=-1))
    T = np_skew(theta)
    ttm = np.einsum("...ij,...jk,...k->...i", T, T, m)
    tm = np.einsum("...i,...i->...", theta, m)
    outer = lambda a, b: a[..., :, None] * b[..., None, :]  # noqa: E731
    return (
        -0.5 * np_skew(m)
        + dc[..., None, None] * outer(ttm, theta)
        + c[..., None, None] * (tm[..., None, None] * np.eye(3) + outer(theta, m) - 2.0 * outer(m, theta))
    )


def np_rotate_spin(R, dw):
    """Multiplicative update ``exp([dw]x) R``: ``R`` (..., 3, 3), spin ``dw`` (..., 3) in global axes."""
    return np_exp_so3(dw) @ np.asarray(R, dtype=float)
