"""The large-deformation (corotational) part of the explicit solver's kernels (Taichi scope): element
forces of the corotational beams and trusses, their assembly per node, and the node update with exact
rotations (``docs/explicit-solver.md``, "Rotations", "Rigid links").

:func:`large_deformation_kernels` builds them over one ``ExplicitProgram`` (its fields and options).
"""

from .. import backend  # noqa: F401  (sets TI_SKIP_VERSION_CHECK before taichi is imported)
import taichi as ti

from ..fem.beam import FAST_TRACE, g_beam_fast_ok, g_beam_force_from_frame, g_beam_frame, g_cross, g_log_so3, g_mv
from ..fem.truss import g_truss_force
from .explicit_launch import PAD, GeometryKernels
from .explicit_node_ops import NodeOps
from .explicit_rigid_body import cluster_velocity, g_constrained_velocity, g_relative_rotation, local_vars as _vars
from .explicit_rigid_body import turned

# long function: a namespace of short ti.funcs (closures over one program's fields and compile-time
# options, the way a Taichi func is specialised per model), not one long procedure
def large_deformation_kernels(prog, ops: NodeOps) -> GeometryKernels:
    """The corotational element pass and node update over the fields of ``prog`` (an ``ExplicitProgram``)."""
    W, B, N, E, T = prog.W, prog.B, prog.N, prog.E, prog.T
    with_beta, gather = prog.with_beta, prog.assembly == "gather"
    k0_damping = prog.k0_damping  # the stiffness damping on the initial tangent: beta K_0 v
    plugins = prog.plugins
    energy, step_channels = prog.energy_every > 0, prog.step_channels
    zero, load_R, store_R, load3, store3 = ops.zero, ops.load_R, ops.store_R, ops.load3, ops.store3
    node_scalar3, minv6, mass6, check = ops.node_scalar3, ops.minv6, ops.mass6, ops.check
    stiffness_damping, damping_filter, account = ops.stiffness_damping, ops.damping_filter, ops.account
    plugin_forces, plugin_advance = ops.plugin_forces, ops.plugin_advance

    @ti.func
    def add_acc(b, n, f: ti.template(), off: ti.template(), k: ti.template()):
        for i in ti.static(range(k)):
            prog.facc[b, n, i] = prog.facc[b, n, i] + f[off + i]

    @ti.func
    def store_beam(b, e, n1, n2, f: ti.template()):
        """Beam end forces (12) into the element buffer (gather) or the two nodes' accumulators."""
        if ti.static(gather):
            for i in ti.static(range(12)):
                prog.fbuf[b, e, i] = f[i]
        else:
            add_acc(b, n1, f, 0, 6)
            add_acc(b, n2, f, 6, 6)

    @ti.func
    def beam_element(b, e):
        """End forces of beam e of block b into the element buffer (gather) or the accumulators."""
        n1 = prog.b_nodes[e, 0]
        n2 = prog.b_nodes[e, 1]
        u1 = load3(prog.u, b, n1)
        u2 = load3(prog.u, b, n2)
        d = (prog.b_d0[e, 0] + u2[0] - u1[0], prog.b_d0[e, 1] + u2[1] - u1[1],
             prog.b_d0[e, 2] + u2[2] - u1[2])
        F0 = ((prog.b_frame[e, 0], prog.b_frame[e, 1], prog.b_frame[e, 2]),
              (prog.b_frame[e, 3], prog.b_frame[e, 4], prog.b_frame[e, 5]),
              (prog.b_frame[e, 6], prog.b_frame[e, 7], prog.b_frame[e, 8]))
        L0 = prog.b_props[e, 0]
        EA = prog.b_props[e, 1]
        GJ = prog.b_props[e, 2]
        EIy = prog.b_props[e, 3]
        EIz = prog.b_props[e, 4]
        Rr, l, Rb1, Rb2 = g_beam_frame(d, load_R(b, n1), load_R(b, n2), F0)
        # the fast path (small local rotations) and the general one are compiled separately
        if g_beam_fast_ok(Rb1, Rb2).min() > 0.0:
            store_beam(b, e, n1, n2, g_beam_force_from_frame(Rr, l, Rb1, Rb2, L0, EA, GJ, EIy, EIz, True)["f"])
        else:
            store_beam(b, e, n1, n2, g_beam_force_from_frame(Rr, l, Rb1, Rb2, L0, EA, GJ, EIy, EIz, False)["f"])

    @ti.func
    def truss_element(b, t):
        """Axial force vector of truss t of block b into the element buffer or the accumulators."""
        n1 = prog.t_nodes[t, 0]
        n2 = prog.t_nodes[t, 1]
        u1 = load3(prog.u, b, n1)
        u2 = load3(prog.u, b, n2)
        d = (prog.t_d0[t, 0] + u2[0] - u1[0], prog.t_d0[t, 1] + u2[1] - u1[1],
             prog.t_d0[t, 2] + u2[2] - u1[2])
        l, ev, Nf, act = g_truss_force(d, prog.t_props[t, 0], prog.t_props[t, 1], prog.t_props[t, 2])
        if ti.static(gather):
            for i in ti.static(range(3)):
                prog.tbuf[b, t, i] = Nf * ev[i]
        else:
            for i in ti.static(range(3)):
                prog.facc[b, n1, i] = prog.facc[b, n1, i] - Nf * ev[i]
                prog.facc[b, n2, i] = prog.facc[b, n2, i] + Nf * ev[i]

    @ti.func
    def initial_tangent_rate(b, n):
        """``kv = K_0 v`` at node n: the initial tangent's block row times the start-of-step velocities
        (spatial angular velocities; slaves are condensed into K_0, their masters' columns), read before
        any node moves (the element phase), so the node order does not matter."""
        if ti.static(k0_damping):
            if prog.kind[n] != 2:
                kv = _vars([zero() for _ in ti.static(range(6))])
                for k in range(prog.kb_ptr[n], prog.kb_ptr[n + 1]):
                    m = prog.kb_col[k]
                    om = load3(prog.w, b, m)
                    ws = _vars(om)
                    if prog.kind[m] == 0:  # body-frame angular velocity
                        wb = g_mv(load_R(b, m), om)
                        for i in ti.static(range(3)):
                            ws[i] = wb[i]
                    vm = (prog.v[b, m, 0], prog.v[b, m, 1], prog.v[b, m, 2], ws[0], ws[1], ws[2])
                    for i in ti.static(range(6)):
                        for j in ti.static(range(6)):
                            kv[i] += prog.kb_val[k, i, j] * vm[j]
                for i in ti.static(range(6)):
                    prog.kv[b, n, i] = kv[i]

    @ti.func
    def elements(b):
        for e in range(E):
            beam_element(b, e)
        for t in range(T):
            truss_element(b, t)
        if ti.static(k0_damping):
            for n in range(N):
                initial_tangent_rate(b, n)

    @ti.func
    def damping_force(b, n, i, f, beta, kappa, dt):
        """The stiffness-proportional damping force of DOF i at node n: ``beta K_t v`` from the internal
        force ``f`` and its last value (the current tangent) or ``beta K_0 v`` (the initial one)."""
        fd = zero()
        if ti.static(k0_damping):
            fd = damping_filter(b, n, i, beta * prog.kv[b, n, i], kappa)
        else:
            fd = stiffness_damping(b, n, i, f, prog.fprev, beta, kappa, dt)
        return fd

    @ti.func
    def node_force(b, n):
        """Internal force (6 lanes, global axes) at node n: element ends plus its grounded spring."""
        f0, f1, f2, f3, f4, f5 = zero(), zero(), zero(), zero(), zero(), zero()
        if ti.static(gather):
            for k in range(prog.ib_ptr[n], prog.ib_ptr[n + 1]):
                code = prog.ib[k]
                e = code >> 1
                o = 6 * (code & 1)
                f0 += prog.fbuf[b, e, o + 0]
                f1 += prog.fbuf[b, e, o + 1]
                f2 += prog.fbuf[b, e, o + 2]
                f3 += prog.fbuf[b, e, o + 3]
                f4 += prog.fbuf[b, e, o + 4]
                f5 += prog.fbuf[b, e, o + 5]
            for k in range(prog.it_ptr[n], prog.it_ptr[n + 1]):
                code = prog.it[k]
                t = code >> 1
                sg = 2.0 * ti.cast(code & 1, ti.f64) - 1.0
                f0 += sg * prog.tbuf[b, t, 0]
                f1 += sg * prog.tbuf[b, t, 1]
                f2 += sg * prog.tbuf[b, t, 2]
        else:
            f0, f1, f2 = prog.facc[b, n, 0], prog.facc[b, n, 1], prog.facc[b, n, 2]
            f3, f4, f5 = prog.facc[b, n, 3], prog.facc[b, n, 4], prog.facc[b, n, 5]
            for i in ti.static(range(6)):
                prog.facc[b, n, i] = zero()
        if prog.has_spring[n] != 0:
            th = g_log_so3(load_R(b, n))
            f0 += prog.spring[n, 0] * prog.u[b, n, 0]
            f1 += prog.spring[n, 1] * prog.u[b, n, 1]
            f2 += prog.spring[n, 2] * prog.u[b, n, 2]
            f3 += prog.spring[n, 3] * th[0]
            f4 += prog.spring[n, 4] * th[1]
            f5 += prog.spring[n, 5] * th[2]
        return (f0, f1, f2, f3, f4, f5)

    @ti.func
    def reduced_forces(b, n, Rm: ti.template()):
        """Internal and dead-load forces at master n with its slaves' (moment r x F, r = R_m r0)."""
        fi = _vars(node_force(b, n))
        fe = _vars([prog.fdead[n, i] + prog.fcorr[n, i] + zero() for i in ti.static(range(6))])
        for k in range(prog.sl_ptr[n], prog.sl_ptr[n + 1]):
            s = prog.sl_idx[k]
            r = g_mv(Rm, node_scalar3(prog.r0, s))
            fs = node_force(b, s)
            fsd = (prog.fdead[s, 0], prog.fdead[s, 1], prog.fdead[s, 2])
            mi = g_cross(r, (fs[0], fs[1], fs[2]))
            md = g_cross(r, fsd)
            for i in ti.static(range(3)):
                fi[i] += fs[i]
                fi[3 + i] += fs[3 + i] + mi[i]
                fe[i] += fsd[i]
                fe[3 + i] += prog.fdead[s, 3 + i] + md[i]
        return fi, fe

    @ti.func
    def kinematics_large(b, n, Rm: ti.template()):
        """(q, qd) 6 x W matrices: displacement from the initial state (translation, spatial rotation
        vector log(R R0^T)) and velocity (translational, spatial angular)."""
        R0 = ((prog.R0[n, 0], prog.R0[n, 1], prog.R0[n, 2]), (prog.R0[n, 3], prog.R0[n, 4], prog.R0[n, 5]),
              (prog.R0[n, 6], prog.R0[n, 7], prog.R0[n, 8]))
        dR = g_relative_rotation(Rm, R0)
        th = _vars((zero(), zero(), zero()))
        if (dR[0][0] + dR[1][1] + dR[2][2]).min() > FAST_TRACE:
            t1 = g_log_so3(dR, True)
            for i in ti.static(range(3)):
                th[i] = t1[i]
        else:
            t1 = g_log_so3(dR, False)
            for i in ti.static(range(3)):
                th[i] = t1[i]
        om = load3(prog.w, b, n)
        ws = _vars(om)
        if prog.kind[n] == 0:
            wb = g_mv(Rm, om)
            for i in ti.static(range(3)):
                ws[i] = wb[i]
        q = ti.Matrix.rows([prog.u[b, n, 0] - prog.u0[n, 0], prog.u[b, n, 1] - prog.u0[n, 1],
                            prog.u[b, n, 2] - prog.u0[n, 2], th[0], th[1], th[2]])
        qd = ti.Matrix.rows([prog.v[b, n, 0], prog.v[b, n, 1], prog.v[b, n, 2], ws[0], ws[1], ws[2]])
        return q, qd

    @ti.func
    def node_cable(b, n, dt, h, alpha, beta, kappa, alive):
        """Velocity and position update of a truss-only (cable) node: translations, diagonal mass."""
        f = node_force(b, n)
        v = _vars(load3(prog.v, b, n))
        u = _vars(load3(prog.u, b, n))
        hd = h * dt * alive
        for i in ti.static(range(3)):
            fe = prog.fdead[n, i] + prog.fcorr[n, i]
            net = fe - f[i]
            fd = zero()
            if ti.static(with_beta):
                fd = damping_force(b, n, i, f[i], beta, kappa, dt)
                net -= fd
            v_old = v[i]
            v[i] += hd * (prog.minv[n, i, i] * net - alpha * v[i])
            u[i] += dt * v[i]
            if ti.static(energy):  # diagonal mass, translations only
                vm = 0.5 * (v_old + v[i])
                m = prog.m6[n, i, i]
                prog.eacc[b, n, 0] = prog.eacc[b, n, 0] + hd * ((fd + alpha * m * v_old) * vm)
                prog.eacc[b, n, 1] = prog.eacc[b, n, 1] + hd * (f[i] * vm)
                prog.eacc[b, n, 2] = prog.eacc[b, n, 2] + hd * (fe * vm)
        store3(prog.u, b, n, u)
        store3(prog.v, b, n, v)
        check(b, n, u, 0.0 * alive)

    @ti.func
    def node_large(b, n, t, dt, h, alpha, beta, kappa, alive):
        """Velocity and position update of node n of block b (and of its rigid-link slaves)."""
        kind = prog.kind[n]
        if kind == 3:  # translations only (cable node): no rotation, diagonal mass, no slaves
            node_cable(b, n, dt, h, alpha, beta, kappa, alive)
        elif kind != 2:
            Rm = load_R(b, n)
            fi, fe = reduced_forces(b, n, Rm)
            net = _vars([fe[i] - fi[i] for i in ti.static(range(6))])
            fd = _vars([zero() for _ in ti.static(range(6))])
            if ti.static(with_beta):
                for i in ti.static(range(6)):
                    fd[i] = damping_force(b, n, i, fi[i], beta, kappa, dt)
                    net[i] -= fd[i]
            fa = _vars([zero() for _ in ti.static(range(6))])
            q = ti.Matrix.zero(ti.f64, 6, W)
            qd = ti.Matrix.zero(ti.f64, 6, W)
            if ti.static(len(plugins) > 0):
                if prog.has_plugin[n] != 0:
                    q, qd = kinematics_large(b, n, Rm)
                fp = plugin_forces(b, n, t, q, qd)
                for i in ti.static(range(6)):
                    fa[i] = fp[i]
                    net[i] += fa[i]
            v = _vars(load3(prog.v, b, n))
            om = _vars(load3(prog.w, b, n))
            v0 = _vars(v)
            om0 = _vars(om)
            Rn = [_vars(row) for row in Rm]
            hd = h * dt * alive
            xi0 = _vars([zero() for _ in ti.static(range(6))])  # kind 0: body velocity of the last half step
            xm = _vars([zero() for _ in ti.static(range(6))])
            if kind == 0:  # unconstrained: body-frame Euler-Poincare with the 6x6 rigid-cluster mass
                xb0, xb1, xbm, v1 = cluster_velocity(v, om, net, Rm, mass6(n), minv6(n), alpha, hd, dt, dt * (h - 0.5))
                for i in ti.static(range(3)):
                    v[i] = v1[i]
                    om[i] = xb1[3 + i]
                for i in ti.static(range(6)):
                    xi0[i] = xb0[i]
                    xm[i] = xbm[i]
                inc = [dt * om[i] for i in ti.static(range(3))]
                Rx = turned(Rm, inc, ti.max(ti.max(ti.abs(inc[0]), ti.abs(inc[1])), ti.abs(inc[2])), True)
                for i, j in ti.static(ti.ndrange(3, 3)):
                    Rn[i][j] = Rx[i][j]
            else:  # constrained: spatial frame, constrained inverse mass at the initial state
                v1, om1, inc, tmax = g_constrained_velocity(v, om, net, minv6(n), alpha, hd, dt)
                for i in ti.static(range(3)):
                    v[i] = v1[i]
                    om[i] = om1[i]
                Rx = turned(Rm, inc, tmax, False)
                for i, j in ti.static(ti.ndrange(3, 3)):
                    Rn[i][j] = Rx[i][j]
            if ti.static(energy or step_channels):
                if kind == 0:  # body frame: the mass acts on xi = (V, Omega); the forces' power is spatial
                    vs = g_mv(Rm, (xm[0], xm[1], xm[2]))
                    ws = g_mv(Rm, (xm[3], xm[4], xm[5]))
                    account(b, n, hd, alpha, (vs[0], vs[1], vs[2], ws[0], ws[1], ws[2]), fi, fe, fd, fa,
                            (xi0[0], xi0[1], xi0[2], xi0[3], xi0[4], xi0[5]),
                            (xm[0], xm[1], xm[2], xm[3], xm[4], xm[5]))
                else:
                    vmid = [0.5 * (v0[i] + v[i]) for i in ti.static(range(3))]
                    omid = [0.5 * (om0[i] + om[i]) for i in ti.static(range(3))]
                    vm = (vmid[0], vmid[1], vmid[2], omid[0], omid[1], omid[2])
                    account(b, n, hd, alpha, vm, fi, fe, fd, fa, (v0[0], v0[1], v0[2], om0[0], om0[1], om0[2]), vm)
            u = _vars(load3(prog.u, b, n))
            for i in ti.static(range(3)):
                u[i] += dt * v[i]
            store3(prog.u, b, n, u)
            store3(prog.v, b, n, v)
            store3(prog.w, b, n, om)
            store_R(b, n, Rn)
            if ti.static(len(plugins) > 0):
                if prog.has_plugin[n] != 0:
                    q1, qd1 = kinematics_large(b, n, Rn)
                    plugin_advance(b, n, t, dt, q, q1, qd1)
            check(b, n, u, om[0] * om[0] + om[1] * om[1] + om[2] * om[2])
            for k in range(prog.sl_ptr[n], prog.sl_ptr[n + 1]):
                s = prog.sl_idx[k]
                r0 = node_scalar3(prog.r0, s)
                r = g_mv(Rn, r0)
                for i in ti.static(range(3)):
                    prog.u[b, s, i] = u[i] + r[i] - r0[i]
                store_R(b, s, Rn)

    @ti.func
    def nodes_large(b, step, t, dt, h, alpha, beta, kappa):
        alive = prog.alive[b]
        for n in range(N):
            node_large(b, n, t, dt, h, alpha, beta, kappa, alive)

    @ti.func
    def reset_dead_large(b):
        dead = prog.alive[b] < 0.5
        for n in range(N):
            for i in ti.static(range(3)):
                prog.u[b, n, i] = ti.select(dead, prog.u0[n, i], prog.u[b, n, i])
                prog.v[b, n, i] = ti.select(dead, 0.0, prog.v[b, n, i])
                prog.w[b, n, i] = ti.select(dead, 0.0, prog.w[b, n, i])
            for i in ti.static(range(9)):
                prog.R[b, n, i] = ti.select(dead, prog.R0[n, i], prog.R[b, n, i])

    @ti.kernel
    def residual():
        """fres = reduced internal - dead-load force at every master (and fprev = internal)."""
        for p in range(B * PAD):
            if p % PAD == 0:
                b = p // PAD
                elements(b)
                for n in range(N):
                    if prog.kind[n] != 2:
                        Rm = load_R(b, n)
                        fi, fe = reduced_forces(b, n, Rm)
                        for i in ti.static(range(6)):
                            prog.fres[b, n, i] = fi[i] - fe[i]
                            if ti.static(with_beta and not k0_damping):
                                prog.fprev[b, n, i] = fi[i]

    return GeometryKernels(node_velocity=node_large, node_position=None, nodes=nodes_large, reset_dead=reset_dead_large,
                           beam_element=beam_element, truss_element=truss_element, elements=elements, residual=residual,
                           node_rate=initial_tangent_rate if k0_damping else None)
