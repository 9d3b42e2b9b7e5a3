"""The recording part of the explicit solver's kernels (Taichi scope): recorder channels of the state,
the step channels of the plug-in forces, and the energy account's node sums with the kinetic energy
(``docs/explicit-solver.md``, "Energy", "Instability, recorders, memory").

:func:`recording_kernels` builds them over one ``ExplicitProgram`` (its fields and options).
"""

from typing import Callable

from .. import backend  # noqa: F401  (sets TI_SKIP_VERSION_CHECK before taichi is imported)
import taichi as ti

from ..fem.beam import g_log_so3, g_mtv, g_mv
from .explicit_node_ops import NodeOps
from .explicit_rigid_body import exp_so3, g_select3, local_vars as _vars

STEP_CODE0 = 12
"""Recorder channel code of the first step channel (plug-in lift, drag, moment, then the mid-step h', p',
alpha' of the last completed step; codes 0-5 displacements, 6-11 velocities)."""

N_ENERGY = 10
"""Channels of the energy account per case and sample: kinetic energy, work dissipated by structural damping,
work of the internal forces, work of the dead loads, then the plug-ins' work on each of the 6 DOFs (J)."""


def recording_kernels(prog, ops: NodeOps) -> Callable:
    """``record(b, step, chunk0, lag)``: the recorders' and the energy account's samples of block b at
    ``step`` over the fields of ``prog`` (an ``ExplicitProgram``)."""
    N, linear, plugins, recorders = prog.N, prog.linear, prog.plugins, prog.recorders
    energy, step_channels = prog.energy_every > 0, prog.step_channels
    energy_every = max(prog.energy_every, 1)
    zero, load_R, load3, mass_times = ops.zero, ops.load_R, ops.load3, ops.mass_times

    @ti.func
    def channel_value(b, n, dof):
        val = zero()
        if dof >= STEP_CODE0:
            if ti.static(step_channels):
                val = prog.fse[b, n, dof - STEP_CODE0]
        elif ti.static(linear):
            if dof < 3:
                val = prog.u0[n, dof] + prog.q[b, n, dof]
            elif dof < 6:
                val = prog.th0[n, dof - 3] + prog.q[b, n, dof]
            else:
                val = prog.qd[b, n, dof - 6]
        else:
            if dof < 3:
                val = prog.u[b, n, dof]
            elif dof < 6:
                val = g_select3(dof - 3, g_log_so3(load_R(b, n)))
            elif dof < 9:
                val = prog.v[b, n, dof - 6]
            else:
                if prog.kind[n] == 0:
                    val = g_select3(dof - 9, g_mv(load_R(b, n), load3(prog.w, b, n)))
                else:
                    val = g_select3(dof - 9, load3(prog.w, b, n))
        return val

    @ti.func
    def kinetic_energy(b, n, lag):
        """Kinetic energy of node n (with its rigid-link slaves) at the last half step: ``U^T M U / 2``,
        U = (V, Omega) for an unconstrained node of large deformation (V = R(n - 1/2)^T v, ``R(n - 1/2) =
        R exp(-lag Omega)``: ``lag`` = dt/2 after a step, 0 for a fresh state), (v, omega) otherwise."""
        u6 = _vars([zero() for _ in ti.static(range(6))])
        if ti.static(linear):
            for i in ti.static(range(6)):
                u6[i] = prog.qd[b, n, i]
        else:
            v = load3(prog.v, b, n)
            om = load3(prog.w, b, n)
            if prog.kind[n] == 0:
                vb = g_mv(exp_so3([lag * om[i] for i in ti.static(range(3))]), g_mtv(load_R(b, n), v))
                for i in ti.static(range(3)):
                    u6[i] = vb[i]
            else:
                for i in ti.static(range(3)):
                    u6[i] = v[i]
            for i in ti.static(range(3)):
                u6[3 + i] = om[i]
        mu = mass_times(n, u6)
        e = mu[0] * u6[0]
        for i in ti.static(range(1, 6)):
            e += mu[i] * u6[i]
        return 0.5 * e

    @ti.func
    def record_energy(b, s, lag):
        """Sample s of the energy account of block b: node sums in node order (deterministic)."""
        tot = _vars([zero() for _ in ti.static(range(N_ENERGY))])
        for n in range(N):
            if prog.kind[n] != 2:
                tot[0] += kinetic_energy(b, n, lag)
                for i in ti.static(range(3)):
                    tot[1 + i] += prog.eacc[b, n, i]
                if ti.static(len(plugins) > 0):
                    if prog.has_plugin[n] != 0:
                        for i in ti.static(range(6)):
                            tot[4 + i] += prog.eaero[b, n, i]
        for i in ti.static(range(N_ENERGY)):
            prog.ebuf[b, s, i] = tot[i]

    @ti.func
    def record(b, step, chunk0, lag):
        """The recorders' and the energy account's samples of the state at ``step`` (``lag``: see
        :func:`kinetic_energy`)."""
        for k in ti.static(range(len(recorders))):
            if step % ti.static(recorders[k].every) == 0:
                s = (step - chunk0) // ti.static(recorders[k].every)
                for c in range(ti.static(len(recorders[k].channels))):
                    prog.rec_buf[k][b, s, c] = channel_value(b, prog.rec_node[k][c], prog.rec_dof[k][c])
        if ti.static(energy):
            if step % energy_every == 0:
                record_energy(b, (step - chunk0) // energy_every, lag)

    return record
