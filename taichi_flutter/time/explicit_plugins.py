"""Per-node external-force plug-ins of the explicit solver (composed into its kernel at build time).

A plug-in acts on a set of (non-slave) nodes and may keep per-node, per-case state (the aerodynamic RF
lag states: ~112 floats per deck node per case). The solver calls, inside its kernel, for every step and
every plug-in node ``k`` (index into ``plugin.nodes``) of case block ``b``:

``force(b, k, t, q, qd) -> ti.Matrix(6, W)``
    external force and moment on the node (global axes, N and N m) at time ``t`` from the node's
    kinematics ``q`` (6 x W: displacement from the initial state ``ux, uy, uz`` and the spatial rotation
    vector of ``R R0^T``) and ``qd`` (6 x W: translational and spatial angular velocity at the previous half
    step). Rows are DOFs, columns the W cases of the block (SIMD lanes). Must not change the state.
``advance(b, k, t, dt, q_old, q_new, qd_new)``
    after the node has moved from ``q_old`` (at t) to ``q_new`` (at t + dt): update the state (e.g. the
    exponential lag-state update exact for motion linear over the step).

Both are ``ti.func`` s of a ``@ti.data_oriented`` class. ``allocate(fb, n_blocks, lanes)`` creates the
plug-in's fields in the solver's ``ti.FieldsBuilder`` (so they are freed with the solver);
``initialise()`` fills them; ``set_case_values`` style methods are the plug-in's own business (per-case
values live in lane fields of shape ``(n_blocks, ...)``, case ``c`` in block ``c // W``, lane ``c % W``).
The aerodynamic coupling (``taichi_flutter.aero``) maps ``q``/``qd`` to (h, p, alpha) with
:data:`taichi_flutter.conventions.AERO_KINEMATICS` and its forces back with ``AERO_LOADS``.
"""

from __future__ import annotations

import numpy as np

from .. import backend  # noqa: F401
import taichi as ti

from ..fem.beam import bind


def lanes_from_cases(values: np.ndarray, n_blocks: int, lanes: int) -> np.ndarray:
    """(C, ...) per-case array -> (n_blocks, ..., lanes) for a lane field (padding cases repeat case 0)."""
    v = np.asarray(values, dtype=np.float64)
    C = v.shape[0]
    full = np.concatenate([v, np.repeat(v[:1], n_blocks * lanes - C, axis=0)]) if C < n_blocks * lanes else v
    full = full.reshape((n_blocks, lanes) + v.shape[1:])
    return np.ascontiguousarray(np.moveaxis(full, 1, -1))


def cases_from_lanes(a: np.ndarray, n_cases: int) -> np.ndarray:
    """Inverse of :func:`lanes_from_cases`: (n_blocks, ..., lanes) -> (C, ...)."""
    a = np.moveaxis(np.asarray(a), -1, 1)
    return a.reshape((-1,) + a.shape[2:])[:n_cases]


@ti.data_oriented
class NodalForcePlugin:
    """Base class: no force, no state. Subclass and override ``force`` / ``advance`` (``ti.func``)."""

    state_size = 0

    def __init__(self, nodes):
        self.nodes = np.asarray(nodes, dtype=np.int64).reshape(-1)
        if len(np.unique(self.nodes)) != len(self.nodes):
            raise ValueError("plug-in nodes must be distinct")
        self.n_blocks = None
        self.lanes = None

    def allocate(self, fb, n_blocks: int, lanes: int):
        self.n_blocks, self.lanes = int(n_blocks), int(lanes)

    def state_bytes(self, n_blocks: int, lanes: int) -> int:
        return int(n_blocks) * len(self.nodes) * int(self.state_size) * int(lanes) * 8

    def initialise(self):
        pass

    def validate(self, plan):
        """Called by the solver with its :class:`~taichi_flutter.time.explicit_plan.ExplicitPlan` (``minv``
        (N, 6, 6) inverse nodal masses, ...) before the run:
        raise ValueError if the plug-in cannot run stably on this model (default: nothing to check)."""

    def get_state(self) -> dict:
        """The plug-in's per-case state as host arrays with the case axis first (for checkpoints)."""
        return {}

    def set_state(self, state: dict):
        """Restore what :meth:`get_state` returned."""

    def report(self) -> dict:
        """Per-case diagnostics for results files (JSON-serialisable; default: none)."""
        return {}

    @ti.func
    def force(self, b, k, t, q, qd):
        return ti.Matrix.zero(ti.f64, 6, self.lanes)

    @ti.func
    def advance(self, b, k, t, dt, q_old, q_new, qd_new):
        pass


@ti.data_oriented
class ConstantNodalForce(NodalForcePlugin):
    """Per-case constant nodal loads: ``forces`` (C, k, 6) on ``nodes`` (k,), N and N m, global axes.

    Example: a per-case static wind load, or a step load for a transient check.
    """

    def __init__(self, nodes, forces):
        super().__init__(nodes)
        self.values = np.asarray(forces, dtype=np.float64)
        if self.values.ndim != 3 or self.values.shape[1:] != (len(self.nodes), 6):
            raise ValueError(f"forces must have shape (C, {len(self.nodes)}, 6), got {self.values.shape}")

    def allocate(self, fb, n_blocks, lanes):
        super().allocate(fb, n_blocks, lanes)
        self.F = ti.Vector.field(lanes, ti.f64, shape=None)
        fb.dense(ti.ijk, (n_blocks, len(self.nodes), 6)).place(self.F)

    def state_bytes(self, n_blocks, lanes):
        return int(n_blocks) * len(self.nodes) * 6 * int(lanes) * 8

    def initialise(self):
        C = self.values.shape[0]
        if C > self.n_blocks * self.lanes:
            raise ValueError(f"forces given for {C} cases, the solver has {self.n_blocks * self.lanes} lanes")
        self.F.from_numpy(lanes_from_cases(self.values, self.n_blocks, self.lanes))

    @ti.func
    def force(self, b, k, t, q, qd):
        return ti.Matrix.rows([self.F[b, k, i] for i in ti.static(range(6))])


@ti.data_oriented
class HarmonicNodalForce(ConstantNodalForce):
    """Per-case harmonic nodal loads ``forces (C, k, 6) * sin(omega_c t)``, ``omega`` (C,) rad/s."""

    def __init__(self, nodes, forces, omega):
        super().__init__(nodes, forces)
        self.omega_values = np.broadcast_to(np.asarray(omega, dtype=np.float64), (self.values.shape[0],))

    def allocate(self, fb, n_blocks, lanes):
        super().allocate(fb, n_blocks, lanes)
        self.omega = ti.Vector.field(lanes, ti.f64, shape=None)
        fb.dense(ti.i, (n_blocks,)).place(self.omega)

    def initialise(self):
        super().initialise()
        self.omega.from_numpy(lanes_from_cases(self.omega_values, self.n_blocks, self.lanes))

    @ti.func
    def force(self, b, k, t, q, qd):
        s = ti.sin(self.omega[b] * t)
        return ti.Matrix.rows([self.F[b, k, i] * s for i in ti.static(range(6))])


@ti.data_oriented
class SyntheticLagStates(NodalForcePlugin):
    """A stand-in with the memory and arithmetic pattern of the aerodynamic RF lag states.

    ``S`` states per node and case (default 112), each driven by one motion component ``m(s)`` of
    (uz, uy, -rx) (h, p, alpha): ``phi_s <- e_s phi_s + c_s (x_m(new) - x_m(old))`` (the exponential update
    of :mod:`taichi_flutter.aero.timedomain`), forces ``(L, D, M) = gain * sum_s W[f, s] phi_s`` mapped to
    (+FZ, +FY, -MX) (``conventions.AERO_LOADS``). With ``gain = 0`` it costs the same and changes nothing:
    the throughput benchmark and a test use it so; it is not an aerodynamic model.
    """

    def __init__(self, nodes, n_states: int = 112, gain: float = 0.0, lag_per_step: float = 1e-3, seed: int = 0):
        super().__init__(nodes)
        self.per_motion = -(-int(n_states) // 3)
        self.state_size = 3 * self.per_motion  # states s = 3 j + m driven by motion m (h, p, alpha)
        self.gain = float(gain)
        rng = np.random.default_rng(seed)
        lam = lag_per_step * (1.0 + rng.random(self.state_size))
        self._decay = np.exp(-lam)
        self._coef = (1.0 - self._decay) / lam
        self._weights = rng.standard_normal((3, self.state_size))

    def allocate(self, fb, n_blocks, lanes):
        super().allocate(fb, n_blocks, lanes)
        S = self.state_size
        self.phi = ti.Vector.field(lanes, ti.f64, shape=None)
        fb.dense(ti.ijk, (n_blocks, len(self.nodes), S)).place(self.phi)
        self.decay = ti.field(ti.f64, shape=None)
        self.coef = ti.field(ti.f64, shape=None)
        fb.dense(ti.i, (S,)).place(self.decay, self.coef)
        self.weights = ti.field(ti.f64, shape=None)
        fb.dense(ti.ij, (3, S)).place(self.weights)

    def initialise(self):
        self.decay.from_numpy(self._decay)
        self.coef.from_numpy(self._coef)
        self.weights.from_numpy(self._weights)

    @ti.func
    def force(self, b, k, t, q, qd):
        z0 = ti.Vector.zero(ti.f64, self.lanes)
        acc = bind((z0, z0, z0))
        for s in range(self.state_size):
            p = self.phi[b, k, s]
            for f in ti.static(range(3)):
                acc[f] += self.weights[f, s] * p
        g = self.gain
        z = ti.Vector.zero(ti.f64, self.lanes)
        return ti.Matrix.rows([z, g * acc[1], g * acc[0], -g * acc[2], z, z])

    @ti.func
    def advance(self, b, k, t, dt, q_old, q_new, qd_new):
        dx = (q_new[2, :] - q_old[2, :], q_new[1, :] - q_old[1, :], q_old[3, :] - q_new[3, :])
        for j in range(self.per_motion):
            for m in ti.static(range(3)):
                s = 3 * j + m
                self.phi[b, k, s] = self.decay[s] * self.phi[b, k, s] + self.coef[s] * dx[m]
