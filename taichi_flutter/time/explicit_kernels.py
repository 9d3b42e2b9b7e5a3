"""Taichi kernels of the explicit central-difference solver (:mod:`taichi_flutter.time.explicit`).

Layout (``docs/explicit-solver.md``, docs/taichi-performance.md)
-----------------------------------------------------
* Cases are SIMD lanes: every per-case value is a ``ti.Vector(W)`` (W = 8 by default), cases ``8 b .. 8 b
  + 7`` form *block* ``b``. State fields are ``ti.Vector.field(W)`` of shape ``(n_blocks, n_nodes, k)``.
* Three layouts (:data:`LAYOUTS`) run the same per-element and per-node functions: ``blocks`` (one launch
  advances a chunk of steps; the outermost loop runs over case blocks, padded to ``PAD`` iterations per
  block since the CPU backend hands out parallel iterations in chunks of 512; each thread owns whole
  blocks and runs the time loop), ``cooperative`` (one launch per chunk; every thread takes items of every
  step -- a strided share of the elements or of the nodes -- in order from a work counter, an item
  starting once the previous phases are done: both cores on one block) and ``parallel`` (one launch per
  step, loops over blocks x elements and blocks x nodes: the GPU layout). Lanes never mix and the node
  sums have a fixed order, so the result of a case depends neither on the thread count nor on the other
  cases of its block.
* Element forces are evaluated per element into a per-element buffer and *gathered* per node through a
  node -> element-end incidence list (``assembly="gather"``), or added into per-node accumulators in
  element order (``assembly="scatter"``; plain loads and stores, race-free because a block belongs to one
  thread). Both are deterministic; they differ in memory traffic (see ``benchmarks/explicit_throughput.py``).
* Immutable model data (connectivity, frames, section constants, inverse nodal mass matrices) are scalar
  fields shared by all lanes and blocks.

Everything model- or option-dependent (sizes, geometry, damping on/off, plug-ins, recorders) is fixed at
construction (``ti.static``), so a program is compiled for one model and one set of options.
"""

import numpy as np

from .. import backend  # noqa: F401  (sets TI_SKIP_VERSION_CHECK before taichi is imported)
import taichi as ti

from ..fem.beam import (
    FAST_TRACE,
    _b,
    g_beam_fast_ok,
    g_beam_force_from_frame,
    g_beam_frame,
    g_cross,
    g_horner,
    g_log_so3,
    g_mm,
    g_mtv,
    g_mv,
    lane_generic,
)
from ..fem.geometry import Geometry
from ..fem.truss import g_truss_force
from .. import conventions as cv
from .explicit_plan import SLAVE, ExplicitPlan
from .explicit_plugins import cases_from_lanes

_SL, _DL = cv.AERO_LOADS["L"]
_SD, _DD = cv.AERO_LOADS["D"]
_SM, _DM = cv.AERO_LOADS["M"]
_SH, _DH = cv.AERO_KINEMATICS["h"]
_SP, _DP = cv.AERO_KINEMATICS["p"]
_SA, _DA = cv.AERO_KINEMATICS["alpha"]

PAD = 512
"""Iterations of the padded outer loop per case block (the CPU backend's parallel chunk size)."""

LAYOUTS = ("blocks", "cooperative", "parallel")
"""``blocks``: one thread per case block, the time loop inside (CPU, n_blocks >= threads);
``cooperative``: one launch per chunk, all threads share the elements and nodes of every step through a
work counter (CPU, fewer blocks than threads); ``parallel``: one launch per step, loops over blocks x
elements and blocks x nodes (GPU). Same item functions, same arithmetic: bitwise equal results."""

CHUNKS_PER_THREAD = 4
"""Cooperative layout: work items per thread and phase (elements, nodes) of a step (load balance)."""

STEP_CODE0 = 12
"""Recorder channel code of the first step channel (plug-in lift, drag, moment, then the mid-step h', p',
alpha' of the last completed step; codes 0-5 displacements, 6-11 velocities)."""

N_ENERGY = 10
"""Channels of the energy account per case and sample: kinetic energy, work dissipated by structural damping,
work of the internal forces, work of the dead loads, then the plug-ins' work on each of the 6 DOFs (J)."""

NO_FAILURE = 2**30
"""``fail_cand`` of a lane without a failing node in the current step."""

EXP_FAST_ANGLE = 0.1
"""Below this rotation increment per step (rad, all lanes) the exponential map uses its Taylor series."""

_SINC_SERIES = tuple((-1.0) ** n / float(np.prod(np.arange(1, 2 * n + 2))) for n in reversed(range(7)))
_COSC_SERIES = tuple((-1.0) ** n / float(np.prod(np.arange(1, 2 * n + 3))) for n in reversed(range(7)))


@lane_generic
def g_exp_so3(theta, fast=False):
    """``exp([theta]x)`` (3 rows) of a rotation vector (lane-generic), Rodrigues:
    ``I + a T + b T^2``, ``a = sin t / t``, ``b = (1 - cos t)/t^2``; ``fast``: series (all lanes t < 0.1)."""
    t2 = _b(theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2])
    if fast:
        a = g_horner(t2, _SINC_SERIES)
        bb = g_horner(t2, _COSC_SERIES)
    else:
        t = _b(ti.sqrt(t2))
        small = _b(t < EXP_FAST_ANGLE)
        ts = _b(ti.select(small, 1.0, t))
        h = _b(0.5 * ts)
        sh = _b(ti.sin(h) / h)
        a = _b(ti.select(small, g_horner(t2, _SINC_SERIES), ti.sin(ts) / ts))
        bb = _b(ti.select(small, g_horner(t2, _COSC_SERIES), 0.5 * sh * sh))
    x, y, z = theta
    d = _b(1.0 - bb * t2)
    return ((d + bb * x * x, bb * x * y - a * z, bb * x * z + a * y),
            (bb * x * y + a * z, d + bb * y * y, bb * y * z - a * x),
            (bb * x * z - a * y, bb * y * z + a * x, d + bb * z * z))


@lane_generic
def g_m6v(Mi, v):
    """6x6 scalar matrix (tuple of 6 rows) times a 6-tuple."""
    return tuple(sum((Mi[i][j] * v[j] for j in range(1, 6)), Mi[i][0] * v[0]) for i in range(6))


def _vars(t):
    """Fresh Taichi local variables holding the values of tuple ``t`` (a list, so that a ``ti.func`` body
    may assign to its elements inside run-time branches)."""
    return list(_b(tuple(t)))


_vars._is_wrapped_kernel = True  # a deliberate Taichi-scope helper (see taichi_flutter.fem.beam.lane_generic)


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
        xi1 = _b(tuple(xi0[i] + hd * (acc[i] - alpha * xi0[i]) for i in range(6)))
        xm = _b(tuple(0.5 * (xi0[i] + xi1[i]) for i in range(6)))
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


class ExplicitProgram:
    """Fields and kernels of one solver instance (see the module docstring).

    Built by :class:`taichi_flutter.time.explicit.ExplicitSolver` from its
    :class:`~taichi_flutter.time.explicit_plan.ExplicitPlan`; not meant to be used directly.
    """

    def __init__(self, plan: ExplicitPlan, n_blocks: int, lanes: int, geometry: str, with_beta: bool, plugins,
                 recorders, assembly: str = "gather", bound: float = 1e3, omega_bound: float = 1e4,
                 lowpass: bool = False, layout: str = "blocks", n_threads: int = 1, energy_every: int = 0,
                 energy_samples: int = 0):
        self.plan = plan
        self.B = int(n_blocks)
        self.W = int(lanes)
        self.geometry = geometry
        self.linear = Geometry.of(geometry).constant_stiffness
        self.with_beta = bool(with_beta)
        self.lowpass = bool(lowpass) and self.with_beta
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        if layout != "blocks" and assembly != "gather":
            raise ValueError(f"layout {layout!r} needs assembly='gather' (the scatter accumulators are per block)")
        self.layout = layout
        self.n_threads = max(int(n_threads), 1)
        self.plugins = list(plugins)
        self.recorders = list(recorders)
        # energy account (docs/explicit-solver.md, "Energy"): per-node accumulators every step, summed over
        # the nodes every ``energy_every`` steps into a buffer of ``energy_samples`` samples per chunk
        self.energy_every = int(energy_every)
        self.energy_samples = int(energy_samples)
        self.step_channels = any(c >= STEP_CODE0 for rec in self.recorders for _, c in rec.channels)
        self.assembly = assembly
        self.bound = float(bound)
        self.omega_bound = float(omega_bound)
        self.N = int(plan.N)
        self.E = int(len(plan.corotational.b_nodes)) if plan.corotational is not None else 0
        self.T = int(len(plan.corotational.t_nodes)) if plan.corotational is not None else 0
        self._fb = ti.FieldsBuilder()
        self.bytes = {}
        self._make_fields()
        self._tree = self._fb.finalize()
        self._fill()
        self._build_kernels()

    # --- fields ----------------------------------------------------------------------------------
    def _lanes(self, name, shape, dtype=ti.f64):
        f = ti.Vector.field(self.W, dtype, shape=None)
        self._fb.dense(ti.ijk if len(shape) == 3 else (ti.ij if len(shape) == 2 else ti.i), shape).place(f)
        self.bytes[name] = int(np.prod(shape)) * self.W * 8
        return f

    def _scalar(self, name, shape, dtype=ti.f64):
        shape = tuple(max(int(s), 1) for s in shape)
        f = ti.field(dtype, shape=None)
        axes = {1: ti.i, 2: ti.ij, 3: ti.ijk, 4: ti.ijkl}[len(shape)]
        self._fb.dense(axes, shape).place(f)
        self.bytes[name] = int(np.prod(shape)) * (8 if dtype == ti.f64 else 4)
        return f

    def _make_fields(self):
        p, B, N, E, T = self.plan, self.B, self.N, self.E, self.T
        c = p.constant if self.linear else p.corotational
        i32 = ti.i32
        # node data
        self.kind = self._scalar("kind", (N,), i32)
        self.minv = self._scalar("minv", (N, 6, 6))
        self.sl_ptr = self._scalar("sl_ptr", (N + 1,), i32)
        self.sl_idx = self._scalar("sl_idx", (max(len(p.sl_idx), 1),), i32)
        self.r0 = self._scalar("r0", (N, 3))
        self.fdead = self._scalar("fdead", (N, 6))
        self.fcorr = self._scalar("fcorr", (N, 6))
        self.u0 = self._scalar("u0", (N, 3))
        self.th0 = self._scalar("th0", (N, 3))
        self.R0 = self._scalar("R0", (N, 9))
        # per-case parameters and status
        self.alpha = self._lanes("alpha", (B,))
        self.beta = self._lanes("beta", (B,))
        self.alive = self._lanes("alive", (B,))
        self.fail_step = self._lanes("fail_step", (B,), i32)
        self.fail_node = self._lanes("fail_node", (B,), i32)
        self.fail_cand = self._lanes("fail_cand", (B,), i32)  # lowest failing node of this step (atomic min)
        self.kappa = self._lanes("kappa", (B,))  # low-pass damping: 1 - exp(-cutoff dt) (set per dt)
        self.claim = self._scalar("claim", (1,), i32)  # cooperative layout: work items claimed / done
        self.done = self._scalar("done", (1,), i32)
        if self.linear:
            self.kb_ptr = self._scalar("kb_ptr", (N + 1,), i32)
            nnzb = max(len(c.kb_col), 1)
            self.kb_col = self._scalar("kb_col", (nnzb,), i32)
            self.kb_val = self._scalar("kb_val", (nnzb, 6, 6))
            self.f0 = self._scalar("f0", (N, 6))
            self.q = self._lanes("q", (B, N, 6))
            self.qd = self._lanes("qd", (B, N, 6))
            if self.with_beta:
                self.kq_prev = self._lanes("kq_prev", (B, N, 6))
                if self.lowpass:
                    self.fdamp = self._lanes("fdamp", (B, N, 6))
        else:
            self.spring = self._scalar("spring", (N, 6))
            self.has_spring = self._scalar("has_spring", (N,), i32)
            self.b_nodes = self._scalar("b_nodes", (E, 2), i32)
            self.b_d0 = self._scalar("b_d0", (E, 3))
            self.b_frame = self._scalar("b_frame", (E, 9))
            self.b_props = self._scalar("b_props", (E, 5))
            self.t_nodes = self._scalar("t_nodes", (T, 2), i32)
            self.t_d0 = self._scalar("t_d0", (T, 3))
            self.t_props = self._scalar("t_props", (T, 3))
            self.ib_ptr = self._scalar("ib_ptr", (N + 1,), i32)
            self.ib = self._scalar("ib", (max(len(c.ib), 1),), i32)
            self.it_ptr = self._scalar("it_ptr", (N + 1,), i32)
            self.it = self._scalar("it", (max(len(c.it), 1),), i32)
            self.u = self._lanes("u", (B, N, 3))
            self.R = self._lanes("R", (B, N, 9))
            self.v = self._lanes("v", (B, N, 3))
            self.w = self._lanes("w", (B, N, 3))
            self.fres = self._lanes("fres", (B, N, 6))
            if self.with_beta:
                self.fprev = self._lanes("fprev", (B, N, 6))
                if self.lowpass:
                    self.fdamp = self._lanes("fdamp", (B, N, 6))
            if self.assembly == "gather":
                self.fbuf = self._lanes("fbuf", (B, max(E, 1), 12))
                self.tbuf = self._lanes("tbuf", (B, max(T, 1), 3))
            else:
                self.facc = self._lanes("facc", (B, N, 6))
        self.has_plugin = self._scalar("has_plugin", (N,), i32)
        self.plugin_map = []  # per plug-in: node index -> index into plugin.nodes, or -1
        for k, pl in enumerate(self.plugins):
            self.plugin_map.append(self._scalar(f"plugin{k}_map", (N,), i32))
            pl.allocate(self._fb, B, self.W)
            self.bytes[f"plugin{k}_state"] = pl.state_bytes(B, self.W)
        self.rec_node, self.rec_dof, self.rec_buf = [], [], []  # per recorder: channels and sample buffer
        for k, rec in enumerate(self.recorders):
            self.rec_node.append(self._scalar(f"rec{k}_node", (len(rec.channels),), i32))
            self.rec_dof.append(self._scalar(f"rec{k}_dof", (len(rec.channels),), i32))
            self.rec_buf.append(self._lanes(f"rec{k}_buffer", (B, rec.samples_per_chunk, len(rec.channels))))
        if self.step_channels:  # plug-in force and mid-step velocity of the last step (L, D, M, h', p', alpha')
            self.fse = self._lanes("fse", (B, N, 6))
        if self.energy_every or not self.linear:  # large deformation: the body-frame momentum
            self.m6 = self._scalar("m6", (N, 6, 6))  # nodal (cluster) mass in the frame of the velocities
        if self.energy_every:
            self.eacc = self._lanes("eacc", (B, N, 3))  # work of damping (dissipated), internal, dead loads
            self.eaero = self._lanes("eaero", (B, N, 6))  # work of the plug-in forces per DOF
            self.ebuf = self._lanes("energy_buffer", (B, max(self.energy_samples, 1), N_ENERGY))

    def _fill(self):
        p = self.plan
        c = p.constant if self.linear else p.corotational
        put = lambda f, a, dt=np.float64: f.from_numpy(np.ascontiguousarray(a, dtype=dt))  # noqa: E731
        pad = lambda a, n: np.concatenate([a, np.zeros((n - len(a),) + a.shape[1:], a.dtype)]) if len(a) < n else a  # noqa: E731,E501
        put(self.kind, p.kind, np.int32)
        put(self.minv, p.minv)
        put(self.sl_ptr, p.sl_ptr, np.int32)
        put(self.sl_idx, pad(np.asarray(p.sl_idx, np.int32), 1), np.int32)
        put(self.r0, p.r0)
        put(self.fdead, p.fdead)
        put(self.fcorr, np.zeros((self.N, 6)))
        put(self.u0, p.u0)
        put(self.th0, p.th0)
        put(self.R0, p.R0.reshape(self.N, 9))
        self.alive.from_numpy(np.ones((self.B, self.W)))
        self.fail_step.from_numpy(-np.ones((self.B, self.W), np.int32))
        self.fail_node.from_numpy(-np.ones((self.B, self.W), np.int32))
        self.fail_cand.from_numpy(np.full((self.B, self.W), NO_FAILURE, np.int32))
        self.kappa.from_numpy(np.ones((self.B, self.W)))
        if self.linear:
            put(self.kb_ptr, c.kb_ptr, np.int32)
            put(self.kb_col, pad(np.asarray(c.kb_col, np.int32), 1), np.int32)
            put(self.kb_val, pad(np.asarray(c.kb_val), 1))
            put(self.f0, c.f0)
        else:
            put(self.spring, p.spring)
            put(self.has_spring, (p.spring != 0).any(axis=1), np.int32)
            E1, T1 = max(self.E, 1), max(self.T, 1)
            put(self.b_nodes, pad(c.b_nodes.astype(np.int32), E1), np.int32)
            put(self.b_d0, pad(c.b_d0, E1))
            put(self.b_frame, pad(c.b_frame.reshape(-1, 9), E1))
            put(self.b_props, pad(c.b_props, E1))
            put(self.t_nodes, pad(c.t_nodes.astype(np.int32), T1), np.int32)
            put(self.t_d0, pad(c.t_d0, T1))
            put(self.t_props, pad(c.t_props, T1))
            put(self.ib_ptr, c.ib_ptr, np.int32)
            put(self.ib, pad(np.asarray(c.ib, np.int32), 1), np.int32)
            put(self.it_ptr, c.it_ptr, np.int32)
            put(self.it, pad(np.asarray(c.it, np.int32), 1), np.int32)
        hp = np.zeros(self.N, np.int32)
        for pl in self.plugins:
            hp[np.asarray(pl.nodes)] = 1
        self.has_plugin.from_numpy(hp)
        for pl, pmap in zip(self.plugins, self.plugin_map):
            m = -np.ones(self.N, np.int32)
            m[np.asarray(pl.nodes)] = np.arange(len(pl.nodes))
            pmap.from_numpy(m)
            pl.initialise()
        for rec, node, dof in zip(self.recorders, self.rec_node, self.rec_dof):
            node.from_numpy(np.array([c[0] for c in rec.channels], np.int32))
            dof.from_numpy(np.array([c[1] for c in rec.channels], np.int32))
        if self.energy_every or not self.linear:
            m6 = np.array(p.m6, dtype=np.float64)
            m6[p.kind == SLAVE] = 0.0  # slaves: their mass is in the master's cluster
            put(self.m6, m6)

    def recorder_samples(self, k: int, n_cases: int) -> np.ndarray:
        """(C, samples_per_chunk, n_channels) sample buffer of recorder ``k`` after a launch."""
        return cases_from_lanes(self.rec_buf[k].to_numpy(), n_cases)

    def energy_samples_of(self, n_cases: int) -> np.ndarray:
        """(C, energy_samples, N_ENERGY) buffer of the energy account after a launch."""
        return cases_from_lanes(self.ebuf.to_numpy(), n_cases)

    def destroy(self):
        if self._tree is not None:
            self._tree.destroy()
            self._tree = None

    # --- small helpers (Taichi scope) -------------------------------------------------------------
    def _zero(self):
        return ti.Vector.zero(ti.f64, self.W)

    def _build_kernels(self):
        W, B, N, E, T = self.W, self.B, self.N, self.E, self.T
        linear, with_beta, gather = self.linear, self.with_beta, self.assembly == "gather"
        plugins, recorders = self.plugins, self.recorders
        bound, wbound2 = self.bound, self.omega_bound ** 2
        energy, step_channels = self.energy_every > 0, self.step_channels
        energy_every = max(self.energy_every, 1)
        prog = self

        def zero():
            return ti.Vector.zero(ti.f64, W)

        zero._is_wrapped_kernel = True

        # ---------------- large deformation: state access ----------------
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

        # ---------------- element pass ----------------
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
        def elements(b):
            for e in range(E):
                beam_element(b, e)
            for t in range(T):
                truss_element(b, t)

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
            if ti.static(prog.lowpass):
                g = prog.fdamp[b, n, i] + kappa * (fb - prog.fdamp[b, n, i])
                prog.fdamp[b, n, i] = g
                fb = g
            return fb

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
        def settle(b, step):
            """After the node pass of a step: lanes marked by :func:`check` are stopped (``fail_step``,
            ``fail_node``), reset to the initial state and frozen."""
            bad = ti.select(prog.fail_cand[b] < NO_FAILURE, 1.0, 0.0) * prog.alive[b]
            if bad.max() > 0.0:
                for i in ti.static(range(W)):
                    if bad[i] > 0.0:
                        prog.fail_step[b][i] = step
                        prog.fail_node[b][i] = prog.fail_cand[b][i]
                prog.alive[b] = prog.alive[b] * (1.0 - bad)
                reset(b)
            for i in ti.static(range(W)):
                prog.fail_cand[b][i] = NO_FAILURE

        @ti.func
        def node_large(b, n, t, dt, h, alpha, beta, kappa, alive):
            """Velocity and position update of node n of block b (and of its rigid-link slaves)."""
            kind = prog.kind[n]
            if kind == 3:  # translations only (cable node): no rotation, diagonal mass, no slaves
                f = node_force(b, n)
                v = _vars(load3(prog.v, b, n))
                u = _vars(load3(prog.u, b, n))
                hd = h * dt * alive
                for i in ti.static(range(3)):
                    fe = prog.fdead[n, i] + prog.fcorr[n, i]
                    net = fe - f[i]
                    fd = zero()
                    if ti.static(with_beta):
                        fd = stiffness_damping(b, n, i, f[i], prog.fprev, beta, kappa, dt)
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
            elif kind != 2:
                Rm = load_R(b, n)
                fi, fe = reduced_forces(b, n, Rm)
                net = _vars([fe[i] - fi[i] for i in ti.static(range(6))])
                fd = _vars([zero() for _ in ti.static(range(6))])
                if ti.static(with_beta):
                    for i in ti.static(range(6)):
                        fd[i] = stiffness_damping(b, n, i, fi[i], prog.fprev, beta, kappa, dt)
                        net[i] -= fd[i]
                fa = _vars([zero() for _ in ti.static(range(6))])
                q = ti.Matrix.zero(ti.f64, 6, W)
                qd = ti.Matrix.zero(ti.f64, 6, W)
                if ti.static(len(plugins) > 0):
                    if prog.has_plugin[n] != 0:
                        q, qd = kinematics_large(b, n, Rm)
                    for j, pl in ti.static(enumerate(plugins)):
                        k = prog.plugin_map[j][n]
                        if k >= 0:
                            fp = pl.force(b, k, t, q, qd)
                            for i in ti.static(range(6)):
                                fa[i] += fp[i, :]
                    for i in ti.static(range(6)):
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
                    # v is spatial at the half step, in the frame R(n - 1/2) = R(n) exp(-lag Omega)
                    vb = g_mv(g_exp_so3([dt * (h - 0.5) * om[i] for i in ti.static(range(3))]), g_mtv(Rm, v))
                    fb = g_mtv(Rm, (net[0], net[1], net[2]))
                    mb = g_mtv(Rm, (net[3], net[4], net[5]))
                    for i in ti.static(range(3)):
                        xi0[i] = vb[i]
                        xi0[3 + i] = om[i]
                    xi1, xmid = g_body_velocity(xi0, (fb[0], fb[1], fb[2], mb[0], mb[1], mb[2]), mass6(n), minv6(n),
                                                alpha, hd)
                    for i in ti.static(range(3)):
                        om[i] = xi1[3 + i]
                    for i in ti.static(range(6)):
                        xm[i] = xmid[i]
                    v1 = g_mv(Rm, g_mv(g_exp_so3([0.5 * dt * om[i] for i in ti.static(range(3))]),
                                       (xi1[0], xi1[1], xi1[2])))  # in the frame R(n + 1/2)
                    for i in ti.static(range(3)):
                        v[i] = v1[i]
                    inc = [dt * om[i] for i in ti.static(range(3))]
                    tmax = ti.max(ti.max(ti.abs(inc[0]), ti.abs(inc[1])), ti.abs(inc[2]))
                    if tmax.max() < 0.5 * EXP_FAST_ANGLE:
                        Rx = g_mm(Rm, g_exp_so3(inc, True))
                        for i, j in ti.static(ti.ndrange(3, 3)):
                            Rn[i][j] = Rx[i][j]
                    else:
                        Rx = g_mm(Rm, g_exp_so3(inc, False))
                        for i, j in ti.static(ti.ndrange(3, 3)):
                            Rn[i][j] = Rx[i][j]
                else:  # constrained: spatial frame, constrained inverse mass at the initial state
                    v1, om1, inc, tmax = g_constrained_velocity(v, om, net, minv6(n), alpha, hd, dt)
                    for i in ti.static(range(3)):
                        v[i] = v1[i]
                        om[i] = om1[i]
                    if tmax.max() < 0.5 * EXP_FAST_ANGLE:
                        Rx = g_mm(g_exp_so3(inc, True), Rm)
                        for i, j in ti.static(ti.ndrange(3, 3)):
                            Rn[i][j] = Rx[i][j]
                    else:
                        Rx = g_mm(g_exp_so3(inc, False), Rm)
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
                        for j, pl in ti.static(enumerate(plugins)):
                            k = prog.plugin_map[j][n]
                            if k >= 0:
                                pl.advance(b, k, t, dt, q, q1, qd1)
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

        # ---------------- constant-stiffness geometries ----------------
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
                    for j, pl in ti.static(enumerate(plugins)):
                        k = prog.plugin_map[j][n]
                        if k >= 0:
                            fp = pl.force(b, k, t, q, qd)
                            for i in ti.static(range(6)):
                                fa[i] += fp[i, :]
                    for i in ti.static(range(6)):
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
                    for j, pl in ti.static(enumerate(plugins)):
                        k = prog.plugin_map[j][n]
                        if k >= 0:
                            pl.advance(b, k, t, dt, q_old, q1, qd1)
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

        # ---------------- recorders ----------------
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
                    vb = g_mv(g_exp_so3([lag * om[i] for i in ti.static(range(3))]), g_mtv(load_R(b, n), v))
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

        # ---------------- kernels ----------------
        nodes = nodes_linear if linear else nodes_large
        reset = reset_dead_linear if linear else reset_dead_large

        node_velocity = node_linear_velocity if linear else node_large  # first (or only) node pass
        NT = self.n_threads
        REC = 1 if len(recorders) > 0 or energy else 0
        EA = 0 if linear else CHUNKS_PER_THREAD * NT  # element items of a step
        NB = CHUNKS_PER_THREAD * NT  # node items of a step (per node pass)
        A_END = REC + EA  # phase A: record + elements; phase N1: nodes (velocity); N2: positions (linear)
        N1_END = A_END + NB
        N2_END = N1_END + (NB if linear else 0)
        P = N2_END + 1  # + settle

        @ti.kernel
        def advance(n_steps: ti.i32, dt: ti.f64, t0: ti.f64, step0: ti.i32, first: ti.i32, chunk0: ti.i32,
                    record_end: ti.i32):
            """``blocks`` layout: one thread per case block, the time loop inside."""
            for p in range(B * PAD):
                if p % PAD == 0:
                    b = p // PAD
                    alpha = prog.alpha[b]
                    beta = prog.beta[b]
                    kappa = prog.kappa[b]
                    for s in range(n_steps):
                        step = step0 + s
                        h = step_fraction(first, s)
                        if ti.static(len(recorders) > 0 or energy):
                            record(b, step, chunk0, dt * (h - 0.5))
                        if ti.static(not linear):
                            elements(b)
                        nodes(b, step, t0 + s * dt, dt, h, alpha, beta, kappa)
                        settle(b, step)
                    if ti.static(len(recorders) > 0 or energy):
                        if record_end != 0:
                            record(b, step0 + n_steps, chunk0, dt * (step_fraction(first, n_steps) - 0.5))

        @ti.func
        def step_fraction(first, s):
            """``h`` of step s of a launch: 1/2 for the starting half step of a fresh state, else 1."""
            h = 1.0
            if first != 0 and s == 0:
                h = 0.5
            return h

        @ti.func
        def phase_start(r):
            ps = 0
            if r >= A_END:
                ps = A_END
            if r >= N1_END:
                ps = N1_END
            if r >= N2_END:
                ps = N2_END
            return ps

        @ti.func
        def work_item(r, s, dt, t0, step0, first, chunk0):
            """Item r of step s (cooperative layout): the recorders, a strided share of the elements, of
            the nodes, or the settling of the step."""
            step = step0 + s
            h = step_fraction(first, s)
            t = t0 + s * dt
            if r < REC:
                for b in range(B):
                    record(b, step, chunk0, dt * (h - 0.5))
            elif r < A_END:
                if ti.static(not linear):
                    c = r - REC
                    for b in range(B):
                        for j in range((E - c + EA - 1) // EA):
                            beam_element(b, c + j * EA)
                        for j in range((T - c + EA - 1) // EA):
                            truss_element(b, c + j * EA)
            elif r < N1_END:
                c = r - A_END
                for b in range(B):
                    alive = prog.alive[b]
                    for j in range((N - c + NB - 1) // NB):
                        node_velocity(b, c + j * NB, t, dt, h, prog.alpha[b], prog.beta[b], prog.kappa[b], alive)
            elif r < N2_END:
                if ti.static(linear):
                    c = r - N1_END
                    for b in range(B):
                        for j in range((N - c + NB - 1) // NB):
                            node_linear_position(b, c + j * NB, t, dt)
            else:
                for b in range(B):
                    settle(b, step)

        @ti.kernel
        def advance_cooperative(n_steps: ti.i32, dt: ti.f64, t0: ti.f64, step0: ti.i32, first: ti.i32,
                                chunk0: ti.i32, record_end: ti.i32):
            """``cooperative`` layout: the threads claim the items of every step in order from a counter; an
            item starts when every item of the previous phases is done (a completion counter), so a thread
            that starts late or never only leaves more items to the others (no barrier, no deadlock)."""
            prog.claim[0] = 0
            prog.done[0] = 0
            ti.loop_config(block_dim=1)
            for tid in range(NT):
                total = n_steps * P + record_end * REC
                it = ti.atomic_add(prog.claim[0], 1)
                while it < total:
                    s = it // P
                    r = it % P
                    start = s * P + phase_start(r)
                    while ti.atomic_add(prog.done[0], 0) < start:
                        pass
                    work_item(r, s, dt, t0, step0, first, chunk0)
                    ti.atomic_add(prog.done[0], 1)
                    it = ti.atomic_add(prog.claim[0], 1)

        @ti.kernel
        def step_parallel(s: ti.i32, dt: ti.f64, t0: ti.f64, step0: ti.i32, first: ti.i32, chunk0: ti.i32):
            """``parallel`` layout (GPU): one step, loops over blocks x elements and blocks x nodes."""
            h = step_fraction(first, s)
            if ti.static(len(recorders) > 0 or energy):
                for b in range(B):
                    record(b, step0 + s, chunk0, dt * (h - 0.5))
            if ti.static(not linear and E > 0):
                for b, e in ti.ndrange(B, E):
                    beam_element(b, e)
            if ti.static(not linear and T > 0):
                for b, t in ti.ndrange(B, T):
                    truss_element(b, t)
            for b, n in ti.ndrange(B, N):
                node_velocity(b, n, t0 + s * dt, dt, h, prog.alpha[b], prog.beta[b], prog.kappa[b], prog.alive[b])
            if ti.static(linear):
                for b, n in ti.ndrange(B, N):
                    node_linear_position(b, n, t0 + s * dt, dt)
            for b in range(B):
                settle(b, step0 + s)

        @ti.kernel
        def record_now(step: ti.i32, chunk0: ti.i32, lag: ti.f64):
            for b in range(B):
                record(b, step, chunk0, lag)

        self.advance = {"blocks": advance, "cooperative": advance_cooperative}.get(self.layout)
        self.step_parallel = step_parallel
        self.record_now = record_now

        if not linear:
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
                                    if ti.static(with_beta):
                                        prog.fprev[b, n, i] = fi[i]

            self.residual = residual
