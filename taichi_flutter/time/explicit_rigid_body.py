"""Lane-generic rigid-body algebra of the explicit solver's node update (``docs/explicit-solver.md``,
"Rotations", "Rigid links"): the exponential map, the 6x6 cluster mass product, the body-frame
Euler-Poincare velocity update of an unconstrained node, the spatial update of a constrained one.

Functions named ``g_*`` are plain Python called by Taichi at compile time (:func:`taichi_flutter.fem.beam.
lane_generic`): their scalars are Taichi scalars or ``ti.Vector(W)`` lane expressions, tuples stand for
vectors and matrices.
"""

import numpy as np

from .. import backend  # noqa: F401  (sets TI_SKIP_VERSION_CHECK before taichi is imported)
import taichi as ti

from ..fem.beam import bind, g_cross, g_horner, g_mm, g_mtv, g_mv, lane_generic

EXP_FAST_ANGLE = 0.1
"""Below this rotation increment per step (rad, all lanes) the exponential map uses its Taylor series."""

_SINC_SERIES = tuple((-1.0) ** n / float(np.prod(np.arange(1, 2 * n + 2))) for n in reversed(range(7)))
_COSC_SERIES = tuple((-1.0) ** n / float(np.prod(np.arange(1, 2 * n + 3))) for n in reversed(range(7)))


@lane_generic
def g_exp_so3(theta, fast=False):
    """``exp([theta]x)`` (3 rows) of a rotation vector (lane-generic), Rodrigues:
    ``I + a T + b T^2``, ``a = sin t / t``, ``b = (1 - cos t)/t^2``; ``fast``: series (all lanes t < 0.1)."""
    t2 = bind(theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2])
    if fast:
        a = g_horner(t2, _SINC_SERIES)
        bb = g_horner(t2, _COSC_SERIES)
    else:
        t = bind(ti.sqrt(t2))
        small = bind(t < EXP_FAST_ANGLE)
        ts = bind(ti.select(small, 1.0, t))
        h = bind(0.5 * ts)
        sh = bind(ti.sin(h) / h)
        a = bind(ti.select(small, g_horner(t2, _SINC_SERIES), ti.sin(ts) / ts))
        bb = bind(ti.select(small, g_horner(t2, _COSC_SERIES), 0.5 * sh * sh))
    x, y, z = theta
    d = bind(1.0 - bb * t2)
    return ((d + bb * x * x, bb * x * y - a * z, bb * x * z + a * y),
            (bb * x * y + a * z, d + bb * y * y, bb * y * z - a * x),
            (bb * x * z - a * y, bb * y * z + a * x, d + bb * z * z))


@lane_generic
def g_m6v(Mi, v):
    """6x6 scalar matrix (tuple of 6 rows) times a 6-tuple."""
    return tuple(sum((Mi[i][j] * v[j] for j in range(1, 6)), Mi[i][0] * v[0]) for i in range(6))



def local_vars(t):
    """Fresh Taichi local variables holding the values of tuple ``t`` (a list, so that a ``ti.func`` body
    may assign to its elements inside run-time branches)."""
    return list(bind(tuple(t)))


local_vars._is_wrapped_kernel = True  # a deliberate Taichi-scope helper (see taichi_flutter.fem.beam.lane_generic)


GYROSCOPIC_ITERATIONS = 3
"""Fixed-point iterations of the implicit-midpoint gyroscopic force after the explicit predictor (each
reduces its error by ~dt |Omega| (a few 1e-4 for a bridge): docs/explicit-solver.md, "Rotations")."""


@lane_generic
def g_cluster_gyroscopic(M6, xi):
    """Body-frame gyroscopic force of a rigid cluster with body velocity ``xi = (V, Omega)`` (6-tuple):
    ``(Omega x P, Omega x H + V x P)`` with the body momentum ``(P, H) = M6 xi`` (the Euler-Poincare
    equations ``M6 dxi/dt + g(xi) = body force``). Its power ``xi . g(xi)`` is zero."""
    pm = g_m6v(M6, xi)
    vel, om = (xi[0], xi[1], xi[2]), (xi[3], xi[4], xi[5])
    mom, ang = (pm[0], pm[1], pm[2]), (pm[3], pm[4], pm[5])
    a = g_cross(om, mom)
    b = g_cross(om, ang)
    c = g_cross(vel, mom)
    return (a[0], a[1], a[2], b[0] + c[0], b[1] + c[1], b[2] + c[2])


@lane_generic
def g_body_velocity(xi0, rhs, M6, Minv, alpha, hd):
    """Velocity update of an unconstrained node (body-frame Euler-Poincare of the node with its rigid-link
    slaves, ``docs/explicit-solver.md``, "Rotations"): ``M6 (xi1 - xi0) = hd (rhs - g(xi_m) - alpha M6
    xi0)``, ``xi_m = (xi0 + xi1)/2``, the gyroscopic force ``g`` at the mid-step velocity (its work is
    zero, so the kinetic energy changes by the work of ``rhs`` and of the damping only), solved by
    :data:`GYROSCOPIC_ITERATIONS` fixed-point iterations from the explicit predictor. ``xi0``: body
    velocity of the last half step, ``rhs``: the net force in the body frame. Returns ``(xi1, xi_m)``."""
    xm = xi0
    xi1 = xi0
    for _ in range(GYROSCOPIC_ITERATIONS + 1):
        g = g_cluster_gyroscopic(M6, xm)
        acc = g_m6v(Minv, tuple(rhs[i] - g[i] for i in range(6)))
        xi1 = bind(tuple(xi0[i] + hd * (acc[i] - alpha * xi0[i]) for i in range(6)))
        xm = bind(tuple(0.5 * (xi0[i] + xi1[i]) for i in range(6)))
    return xi1, xm


@lane_generic
def g_constrained_velocity(v, om, net, Minv, alpha, hd, dt):
    """Velocity update of a node with fixed DOFs (spatial frame; ``Minv`` the constrained inverse)."""
    acc = g_m6v(Minv, tuple(net))
    v1 = tuple(v[i] + hd * (acc[i] - alpha * v[i]) for i in range(3))
    om1 = tuple(om[i] + hd * (acc[3 + i] - alpha * om[i]) for i in range(3))
    inc = tuple(dt * om1[i] for i in range(3))
    return v1, om1, inc, ti.max(ti.max(ti.abs(inc[0]), ti.abs(inc[1])), ti.abs(inc[2]))


@lane_generic
def g_relative_rotation(Rm, R0):
    """``R R0^T``."""
    return tuple(tuple(Rm[i][0] * R0[j][0] + Rm[i][1] * R0[j][1] + Rm[i][2] * R0[j][2] for j in range(3))
                 for i in range(3))


@lane_generic
def g_select3(k, th):
    """Component ``k`` (run-time 0..2) of a 3-tuple."""
    return ti.select(k == 0, th[0], ti.select(k == 1, th[1], th[2]))



@ti.func
def exp_so3(theta: ti.template()):
    """``exp([theta]x)`` (3 rows) with a uniform branch: the series when every lane turns by less than
    ``EXP_FAST_ANGLE``, else Rodrigues (whose sines and cosines cost ~20x the series per lane)."""
    t2 = theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2]
    E = [local_vars((0.0 * t2, 0.0 * t2, 0.0 * t2)) for _ in ti.static(range(3))]
    if t2.max() < EXP_FAST_ANGLE * EXP_FAST_ANGLE:
        Ex = g_exp_so3(theta, True)
        for i, j in ti.static(ti.ndrange(3, 3)):
            E[i][j] = Ex[i][j]
    else:
        Ex = g_exp_so3(theta, False)
        for i, j in ti.static(ti.ndrange(3, 3)):
            E[i][j] = Ex[i][j]
    return E


@ti.func
def cluster_velocity(v: ti.template(), om: ti.template(), net: ti.template(), Rm: ti.template(), M6: ti.template(),
                     Minv: ti.template(), alpha, hd, dt, lag):
    """Velocity update of an unconstrained node of large deformation (with its rigid-link slaves): the
    stored spatial velocity ``v`` (in the frame ``R(n - 1/2) = R exp(-lag Omega)`` of its half step) to
    the body velocity ``xi0 = (V, Omega)``, :func:`g_body_velocity` with the body-frame net force ``(R^T F,
    R^T M)``, and the new translational velocity back to space in the frame ``R(n + 1/2) = R exp(dt/2
    Omega1)``. ``Rm``: the node's rotation at the step. Returns ``(xi0, xi1, xi_m, v1)``."""
    vb = g_mv(exp_so3([lag * om[i] for i in ti.static(range(3))]), g_mtv(Rm, v))
    fb = g_mtv(Rm, (net[0], net[1], net[2]))
    mb = g_mtv(Rm, (net[3], net[4], net[5]))
    xi0 = (vb[0], vb[1], vb[2], om[0], om[1], om[2])
    xi1, xm = g_body_velocity(xi0, (fb[0], fb[1], fb[2], mb[0], mb[1], mb[2]), M6, Minv, alpha, hd)
    v1 = g_mv(Rm, g_mv(exp_so3([0.5 * dt * xi1[3 + i] for i in ti.static(range(3))]), (xi1[0], xi1[1], xi1[2])))
    return xi0, xi1, xm, v1


@ti.func
def turned(Rm: ti.template(), inc: ti.template(), tmax, body: ti.template()):
    """``R exp([inc]x)`` (``body``: the increment is in the body frame) or ``exp([inc]x) R`` (spatial), with
    the series exponential when every lane turns less than ``EXP_FAST_ANGLE / 2`` (``tmax``: the lanes'
    largest increment component). Returns the 3 rows."""
    Rn = [local_vars(row) for row in Rm]
    if tmax.max() < 0.5 * EXP_FAST_ANGLE:
        if ti.static(body):
            Rx = g_mm(Rm, g_exp_so3(inc, True))
            for i, j in ti.static(ti.ndrange(3, 3)):
                Rn[i][j] = Rx[i][j]
        else:
            Rx = g_mm(g_exp_so3(inc, True), Rm)
            for i, j in ti.static(ti.ndrange(3, 3)):
                Rn[i][j] = Rx[i][j]
    else:
        if ti.static(body):
            Rx = g_mm(Rm, g_exp_so3(inc, False))
            for i, j in ti.static(ti.ndrange(3, 3)):
                Rn[i][j] = Rx[i][j]
        else:
            Rx = g_mm(g_exp_so3(inc, False), Rm)
            for i, j in ti.static(ti.ndrange(3, 3)):
                Rn[i][j] = Rx[i][j]
    return Rn
