"""Per-node operations shared by the explicit solver's geometries (Taichi scope): state access, the nodal
mass, the bounds check, the stiffness-proportional damping force, the plug-in forces and the energy
account of one step (``docs/explicit-solver.md``, "Damping", "Energy").

:func:`node_ops` builds them as ``ti.func`` closures over one :class:`~taichi_flutter.time.explicit_kernels.
ExplicitProgram` (its fields and compile-time options), so that each program compiles for its own model.
"""

from dataclasses import dataclass
from typing import Callable

from .. import backend  # noqa: F401  (sets TI_SKIP_VERSION_CHECK before taichi is imported)
import taichi as ti

from .. import conventions as cv
from .explicit_rigid_body import g_m6v, local_vars as _vars

NO_FAILURE = 2**30
"""``fail_cand`` of a lane without a failing node in the current step."""

_SL, _DL = cv.AERO_LOADS["L"]
_SD, _DD = cv.AERO_LOADS["D"]
_SM, _DM = cv.AERO_LOADS["M"]
_SH, _DH = cv.AERO_KINEMATICS["h"]
_SP, _DP = cv.AERO_KINEMATICS["p"]
_SA, _DA = cv.AERO_KINEMATICS["alpha"]


@dataclass(frozen=True)
class NodeOps:
    """The shared per-node ``ti.func`` s of one program (see the module docstring)."""

    zero: Callable  # () -> a zero lane vector
    load_R: Callable  # (b, n) -> rotation rows of node n
    store_R: Callable  # (b, n, rows)
    load3: Callable  # (field, b, n) -> 3-tuple of lane vectors
    store3: Callable  # (field, b, n, 3-tuple)
    node_scalar3: Callable  # (field, n) -> 3-tuple of a per-node scalar field
    minv6: Callable  # (n) -> inverse nodal mass, 6 x 6
    mass6: Callable  # (n) -> nodal (cluster) mass, 6 x 6
    mass_times: Callable  # (n, 6-tuple) -> M x
    check: Callable  # (b, n, x, w2): mark lanes that left the bounds
    stiffness_damping: Callable  # (b, n, i, f, prev, beta, kappa, dt) -> damping force of DOF i
    damping_filter: Callable  # (b, n, i, fb, kappa) -> the damping force fb of DOF i as the solver applies it
    plugin_forces: Callable  # (b, n, t, q, qd) -> the plug-ins' forces at node n (6 lane vectors)
    plugin_advance: Callable  # (b, n, t, dt, q_old, q_new, qd_new): the plug-ins' state update
    account: Callable  # (b, n, hd, alpha, vm, fi, fe, fd, fa, u_old, u_mid): energy account of a step


# long function: a namespace of short ti.funcs (closures over one program's fields and compile-time
# options, the way a Taichi func is specialised per model), not one long procedure
def node_ops(prog) -> NodeOps:
    """The shared per-node functions over the fields of ``prog`` (an ``ExplicitProgram``)."""
    W = prog.W
    plugins = prog.plugins
    bound, wbound2 = prog.bound, prog.omega_bound ** 2
    energy, step_channels = prog.energy_every > 0, prog.step_channels

    def zero():
        return ti.Vector.zero(ti.f64, W)

    zero._is_wrapped_kernel = True

    @ti.func
    def load_R(b, n):
        return ((prog.R[b, n, 0], prog.R[b, n, 1], prog.R[b, n, 2]),
                (prog.R[b, n, 3], prog.R[b, n, 4], prog.R[b, n, 5]),
                (prog.R[b, n, 6], prog.R[b, n, 7], prog.R[b, n, 8]))

    @ti.func
    def store_R(b, n, Rn: ti.template()):
        for i in ti.static(range(3)):
            for j in ti.static(range(3)):
                prog.R[b, n, 3 * i + j] = Rn[i][j]

    @ti.func
    def load3(f: ti.template(), b, n):
        return (f[b, n, 0], f[b, n, 1], f[b, n, 2])

    @ti.func
    def store3(f: ti.template(), b, n, x: ti.template()):
        for i in ti.static(range(3)):
            f[b, n, i] = x[i]

    @ti.func
    def node_scalar3(f: ti.template(), n):
        return (f[n, 0], f[n, 1], f[n, 2])

    @ti.func
    def minv6(n):
        return [[prog.minv[n, i, j] for j in ti.static(range(6))] for i in ti.static(range(6))]

    @ti.func
    def mass6(n):
        """Nodal (cluster) mass, 6 x 6, in the frame of the velocities."""
        return [[prog.m6[n, i, j] for j in ti.static(range(6))] for i in ti.static(range(6))]

    @ti.func
    def check(b, n, x: ti.template(), w2):
        """Mark the lanes of node n that left the bounds (``fail_cand``: the lowest such node of the step,
        an atomic min, so that the result does not depend on the order the nodes are done in)."""
        m = ti.max(ti.max(ti.abs(x[0]), ti.abs(x[1])), ti.abs(x[2]))
        ok = (m <= bound) & (w2 <= wbound2)
        bad = ti.select(ok, 0.0, 1.0) * prog.alive[b]
        if bad.max() > 0.0:
            for i in ti.static(range(W)):
                if bad[i] > 0.0:
                    ti.atomic_min(prog.fail_cand[b][i], n)

    @ti.func
    def stiffness_damping(b, n, i, f, prev: ti.template(), beta, kappa, dt):
        """Stiffness-proportional damping force of DOF i at node n from the internal force f (or K q) and
        its value in the last step, ``prev`` (updated): ``beta (f - f_prev)/dt`` (``rayleigh``) or, with
        ``lowpass``, that force through the first-order low-pass filter ``g += kappa (force - g)``."""
        fb = beta * (f - prev[b, n, i]) / dt
        prev[b, n, i] = f
        return damping_filter(b, n, i, fb, kappa)

    @ti.func
    def damping_filter(b, n, i, fb, kappa):
        """The stiffness-proportional damping force ``fb`` of DOF i at node n as applied: as it is
        (``rayleigh``) or through the first-order low-pass filter ``g += kappa (fb - g)`` (``lowpass``)."""
        out = fb
        if ti.static(prog.lowpass):
            g = prog.fdamp[b, n, i] + kappa * (fb - prog.fdamp[b, n, i])
            prog.fdamp[b, n, i] = g
            out = g
        return out

    @ti.func
    def mass_times(n, x: ti.template()):
        """Nodal (cluster) mass times a 6-tuple (energy account)."""
        return g_m6v(mass6(n), x)

    @ti.func
    def account(b, n, hd, alpha, vm: ti.template(), fi: ti.template(), fe: ti.template(), fd: ti.template(),
                fa: ti.template(), u_old: ti.template(), u_mid: ti.template()):
        """Energy account of node n over one step (docs/explicit-solver.md, "Energy"): the work ``hd f .
        v_mid`` of the internal (fi), dead-load (fe), stiffness-damping (fd) and plug-in (fa) forces with
        the mid-step velocity ``vm`` (spatial), and that of the mass-proportional damping ``alpha M
        u_old . u_mid`` (velocities in the frame of the nodal mass: body frame for unconstrained nodes of
        large deformation); step channels: the plug-in force and velocity of this step."""
        if ti.static(energy):
            md = mass_times(n, u_old)
            wd = alpha * (md[0] * u_mid[0])
            wi = fi[0] * vm[0]
            we = fe[0] * vm[0]
            for i in ti.static(range(1, 6)):
                wd += alpha * (md[i] * u_mid[i])
                wi += fi[i] * vm[i]
                we += fe[i] * vm[i]
            for i in ti.static(range(6)):
                wd += fd[i] * vm[i]
            prog.eacc[b, n, 0] = prog.eacc[b, n, 0] + hd * wd
            prog.eacc[b, n, 1] = prog.eacc[b, n, 1] + hd * wi
            prog.eacc[b, n, 2] = prog.eacc[b, n, 2] + hd * we
            if ti.static(len(plugins) > 0):
                if prog.has_plugin[n] != 0:
                    for i in ti.static(range(6)):
                        prog.eaero[b, n, i] = prog.eaero[b, n, i] + hd * (fa[i] * vm[i])
        if ti.static(step_channels):
            if prog.has_plugin[n] != 0:
                prog.fse[b, n, 0] = _SL * fa[_DL]
                prog.fse[b, n, 1] = _SD * fa[_DD]
                prog.fse[b, n, 2] = _SM * fa[_DM]
                prog.fse[b, n, 3] = _SH * vm[_DH]
                prog.fse[b, n, 4] = _SP * vm[_DP]
                prog.fse[b, n, 5] = _SA * vm[_DA]

    @ti.func
    def plugin_forces(b, n, t, q, qd):
        """Sum of the plug-ins' forces and moments at node n (6 lane vectors, global axes)."""
        fa = _vars([zero() for _ in ti.static(range(6))])
        for j, pl in ti.static(enumerate(plugins)):
            k = prog.plugin_map[j][n]
            if k >= 0:
                fp = pl.force(b, k, t, q, qd)
                for i in ti.static(range(6)):
                    fa[i] += fp[i, :]
        return fa

    @ti.func
    def plugin_advance(b, n, t, dt, q_old, q_new, qd_new):
        """The plug-ins' state update after node n moved from ``q_old`` to ``q_new`` over the step."""
        for j, pl in ti.static(enumerate(plugins)):
            k = prog.plugin_map[j][n]
            if k >= 0:
                pl.advance(b, k, t, dt, q_old, q_new, qd_new)

    return NodeOps(zero=zero, load_R=load_R, store_R=store_R, load3=load3, store3=store3, node_scalar3=node_scalar3,
                   minv6=minv6, mass6=mass6, mass_times=mass_times, check=check,
                   stiffness_damping=stiffness_damping, damping_filter=damping_filter, plugin_forces=plugin_forces,
                   plugin_advance=plugin_advance, account=account)
