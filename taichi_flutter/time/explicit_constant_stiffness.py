"""The constant-stiffness part of the explicit solver's kernels (``linear`` and ``stress-stiffening``,
Taichi scope): the node update with the constant tangent in block-sparse rows, ``K q`` per node,
velocities of all nodes before positions (``docs/explicit-solver.md``, "Formulation").

:func:`constant_stiffness_kernels` builds them over one ``ExplicitProgram`` (its fields and options).
"""

from .. import backend  # noqa: F401  (sets TI_SKIP_VERSION_CHECK before taichi is imported)
import taichi as ti

from ..fem.beam import g_cross
from .explicit_launch import GeometryKernels
from .explicit_node_ops import NodeOps
from .explicit_rigid_body import g_m6v, local_vars as _vars


def constant_stiffness_kernels(prog, ops: NodeOps) -> GeometryKernels:
    """The constant-tangent node update over the fields of ``prog`` (an ``ExplicitProgram``)."""
    N = prog.N
    with_beta, plugins = prog.with_beta, prog.plugins
    energy, step_channels = prog.energy_every > 0, prog.step_channels
    zero, node_scalar3, minv6, check = ops.zero, ops.node_scalar3, ops.minv6, ops.check
    stiffness_damping, account = ops.stiffness_damping, ops.account
    plugin_forces, plugin_advance = ops.plugin_forces, ops.plugin_advance

    @ti.func
    def kinematics_linear(b, n):
        q = ti.Matrix.rows([prog.q[b, n, i] for i in ti.static(range(6))])
        qd = ti.Matrix.rows([prog.qd[b, n, i] for i in ti.static(range(6))])
        return q, qd

    @ti.func
    def node_linear_velocity(b, n, t, dt, h, alpha, beta, kappa, alive):
        """Velocity update of node n of block b (constant-stiffness geometries)."""
        if prog.kind[n] != 2:
            kq = _vars([zero() for _ in ti.static(range(6))])
            for k in range(prog.kb_ptr[n], prog.kb_ptr[n + 1]):
                m = prog.kb_col[k]
                qm = [prog.q[b, m, j] for j in ti.static(range(6))]
                for i in ti.static(range(6)):
                    for j in ti.static(range(6)):
                        kq[i] += prog.kb_val[k, i, j] * qm[j]
            fe = [prog.fdead[n, i] + prog.fcorr[n, i] + zero() for i in ti.static(range(6))]
            fi = [prog.f0[n, i] + kq[i] for i in ti.static(range(6))]
            net = _vars([fe[i] - fi[i] for i in ti.static(range(6))])
            fd = _vars([zero() for _ in ti.static(range(6))])
            if ti.static(with_beta):
                for i in ti.static(range(6)):
                    fd[i] = stiffness_damping(b, n, i, kq[i], prog.kq_prev, beta, kappa, dt)
                    net[i] -= fd[i]
            fa = _vars([zero() for _ in ti.static(range(6))])
            if ti.static(len(plugins) > 0):
                q, qd = kinematics_linear(b, n)
                fp = plugin_forces(b, n, t, q, qd)
                for i in ti.static(range(6)):
                    fa[i] = fp[i]
                    net[i] += fa[i]
            acc = g_m6v(minv6(n), net)
            hd = h * dt * alive
            qd0 = [prog.qd[b, n, i] for i in ti.static(range(6))]
            for i in ti.static(range(6)):
                prog.qd[b, n, i] = qd0[i] + hd * (acc[i] - alpha * qd0[i])
            if ti.static(energy or step_channels):
                vm = [0.5 * (qd0[i] + prog.qd[b, n, i]) for i in ti.static(range(6))]
                account(b, n, hd, alpha, vm, fi, fe, fd, fa, qd0, vm)

    @ti.func
    def node_linear_position(b, n, t, dt):
        """Position update of node n of block b (after every node's velocity) and of its slaves."""
        if prog.kind[n] != 2:
            q_old = kinematics_linear(b, n)[0]
            for i in ti.static(range(6)):
                prog.q[b, n, i] = prog.q[b, n, i] + dt * prog.qd[b, n, i]
            if ti.static(len(plugins) > 0):
                q1, qd1 = kinematics_linear(b, n)
                plugin_advance(b, n, t, dt, q_old, q1, qd1)
            x = (prog.q[b, n, 0], prog.q[b, n, 1], prog.q[b, n, 2])
            w2 = prog.qd[b, n, 3] ** 2 + prog.qd[b, n, 4] ** 2 + prog.qd[b, n, 5] ** 2
            check(b, n, x, w2)
            for k in range(prog.sl_ptr[n], prog.sl_ptr[n + 1]):
                s = prog.sl_idx[k]
                th = (prog.q[b, n, 3], prog.q[b, n, 4], prog.q[b, n, 5])
                dr = g_cross(th, node_scalar3(prog.r0, s))
                for i in ti.static(range(3)):
                    prog.q[b, s, i] = prog.q[b, n, i] + dr[i]
                    prog.q[b, s, 3 + i] = th[i]
                    prog.qd[b, s, i] = prog.qd[b, n, i]
                    prog.qd[b, s, 3 + i] = prog.qd[b, n, 3 + i]

    @ti.func
    def nodes_linear(b, step, t, dt, h, alpha, beta, kappa):
        alive = prog.alive[b]
        for n in range(N):
            node_linear_velocity(b, n, t, dt, h, alpha, beta, kappa, alive)
        for n in range(N):
            node_linear_position(b, n, t, dt)

    @ti.func
    def reset_dead_linear(b):
        dead = prog.alive[b] < 0.5
        for n in range(N):
            for i in ti.static(range(6)):
                prog.q[b, n, i] = ti.select(dead, 0.0, prog.q[b, n, i])
                prog.qd[b, n, i] = ti.select(dead, 0.0, prog.qd[b, n, i])

    return GeometryKernels(node_velocity=node_linear_velocity, node_position=node_linear_position, nodes=nodes_linear,
                           reset_dead=reset_dead_linear, beam_element=None, truss_element=None, elements=None,
                           residual=None)
