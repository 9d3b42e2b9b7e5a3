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
  sums have a fixed order, so the result of a case does not depend on the thread count, nor on the other
  cases of its block while the block stays on the series paths of the uniform branches (docs/explicit-solver.md,
  "Performance layout").
* Element forces are evaluated per element into a per-element buffer and *gathered* per node through a
  node -> element-end incidence list (``assembly="gather"``), or added into per-node accumulators in
  element order (``assembly="scatter"``; plain loads and stores, race-free because a block belongs to one
  thread). Both are deterministic; they differ in memory traffic (see ``benchmarks/explicit_throughput.py``).
* Immutable model data (connectivity, frames, section constants, inverse nodal mass matrices) are scalar
  fields shared by all lanes and blocks.

The kernels are built from parts, one module each: ``explicit_node_ops`` (state access, mass, bounds,
damping, plug-in forces, energy account), ``explicit_large_deformation`` (corotational elements and the
node update with exact rotations; ``explicit_rigid_body`` holds its rigid-body algebra),
``explicit_constant_stiffness`` (``K q``), ``explicit_recording`` (recorders and the energy sums) and
``explicit_launch`` (the launch kernel of each layout). This module holds the program: its fields, their
filling from the plan, and the composition of those parts.

Everything model- or option-dependent (sizes, geometry, damping on/off, plug-ins, recorders) is fixed at
construction (``ti.static``), so a program is compiled for one model and one set of options.
"""

import numpy as np

from .. import backend  # noqa: F401  (sets TI_SKIP_VERSION_CHECK before taichi is imported)
import taichi as ti

from ..fem.geometry import Geometry
from .explicit_constant_stiffness import constant_stiffness_kernels
from .explicit_large_deformation import large_deformation_kernels
from .explicit_launch import LAYOUTS, launch_kernels
from .explicit_node_ops import NO_FAILURE, node_ops
from .explicit_plan import SLAVE, ExplicitPlan
from .explicit_plugins import cases_from_lanes
from .explicit_recording import N_ENERGY, STEP_CODE0, recording_kernels


class ExplicitProgram:
    """Fields and kernels of one solver instance (see the module docstring).

    Built by :class:`taichi_flutter.time.explicit.ExplicitSolver` from its
    :class:`~taichi_flutter.time.explicit_plan.ExplicitPlan`; not meant to be used directly.
    """

    def __init__(self, plan: ExplicitPlan, n_blocks: int, lanes: int, geometry: str, with_beta: bool, plugins,
                 recorders, assembly: str = "gather", bound: float = 1e3, omega_bound: float = 1e4,
                 lowpass: bool = False, layout: str = "blocks", n_threads: int = 1, energy_every: int = 0,
                 energy_samples: int = 0, initial_tangent_damping: bool = False):
        self.plan = plan
        self.B = int(n_blocks)
        self.W = int(lanes)
        self.geometry = geometry
        self.linear = Geometry.of(geometry).constant_stiffness
        self.with_beta = bool(with_beta)
        self.lowpass = bool(lowpass) and self.with_beta
        # large deformation: the stiffness damping on the initial tangent, beta K_0 v (plan.constant holds K_0)
        self.k0_damping = bool(initial_tangent_damping) and self.with_beta and not self.linear
        if self.k0_damping and plan.constant is None:
            raise ValueError("initial-tangent damping needs the plan's initial tangent "
                             "(explicit_plan(initial_tangent=True))")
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
        if self.linear or self.k0_damping:  # the constant (or initial) tangent in block-sparse rows
            self.kb_ptr = self._scalar("kb_ptr", (N + 1,), i32)
            nnzb = max(len(p.constant.kb_col), 1)
            self.kb_col = self._scalar("kb_col", (nnzb,), i32)
            self.kb_val = self._scalar("kb_val", (nnzb, 6, 6))
        if self.linear:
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
            if self.k0_damping:
                self.kv = self._lanes("kv", (B, N, 6))  # K_0 v of the step's start velocities
            elif self.with_beta:
                self.fprev = self._lanes("fprev", (B, N, 6))
            if self.with_beta:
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
        if self.linear or self.k0_damping:
            k = p.constant
            put(self.kb_ptr, k.kb_ptr, np.int32)
            put(self.kb_col, pad(np.asarray(k.kb_col, np.int32), 1), np.int32)
            put(self.kb_val, pad(np.asarray(k.kb_val), 1))
        if self.linear:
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

    def _build_kernels(self):
        ops = node_ops(self)
        geometry = constant_stiffness_kernels(self, ops) if self.linear else large_deformation_kernels(self, ops)
        launches = launch_kernels(self, ops, geometry, recording_kernels(self, ops))
        self.advance = launches.advance
        self.step_parallel = launches.step_parallel
        self.record_now = launches.record_now
        if not self.linear:
            self.residual = geometry.residual
