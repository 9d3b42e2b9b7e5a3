"""Explicit central-difference time integration of a batch of cases of one model (Taichi, CPU or CUDA).

``ExplicitSolver(model, n_cases, geometry=...)`` compiles one program for the model and the options and
advances all cases together: every case has its own Rayleigh coefficients, initial perturbation and
external forces (plug-ins), and the same model. Formulation, rotations, rigid links, damping and the
time-step limit: ``docs/explicit-solver.md``. In short:

* lumped mass, central differences in the leapfrog form ``v(n+1/2) = v(n-1/2) + dt a(n)``,
  ``x(n+1) = x(n) + dt v(n+1/2)``; the first step from a given velocity takes half a step for v;
* ``large-deformation``: the corotational internal force of :mod:`taichi_flutter.fem.beam` /
  :mod:`~taichi_flutter.fem.truss` every step; nodal rotations are matrices updated multiplicatively
  ``R <- R exp(dt [Omega]x)`` with the angular velocity Omega in the node's body frame (Euler's equations
  with the gyroscopic term); ``stress-stiffening`` ``f = f_ref + K_ref dq`` and ``linear``
  ``f = f_ref + K_e dq`` about the initial state (as :mod:`taichi_flutter.time.implicit`);
* rigid-link slaves are placed from their masters every step; their forces (``r x F``) and masses
  (offset included: the master carries the cluster's 6x6 rigid-body mass) go to the master;
* Rayleigh damping ``alpha M v + beta K_t v`` with ``K_t v(n-1/2) = (f_int(n) - f_int(n-1))/dt``: the
  directional derivative of the internal force along the motion of the last step (exact for the
  constant geometries, second order for large deformation), so it grows with the amplitude where the
  tangent does (paper Fig. 17b); ``rayleigh_stiffness="initial"``: ``beta K_0 v(n-1/2)`` with the tangent
  of the initial (dead-load) state in large deformation too; by default (``damping_model="lowpass"``) the
  ``beta`` term passes a first-order low-pass filter of cut-off 20 x the higher Rayleigh frequency, so
  that it no longer sets the time step (the two Rayleigh modes keep their ratios exactly);
* kernel layouts: a thread per case block (default on a CPU), all threads on every block
  (``layout="cooperative"``), one launch per step over cases x elements / nodes (default on CUDA);
* ``dt="auto"``: :data:`~taichi_flutter.time.explicit_stability.SAFETY` x the damped element-bound limit;
  a larger requested ``dt`` is refused.

Example::

    solver = ExplicitSolver(model, n_cases=16, geometry="large-deformation", load_case="dead",
                            rayleigh=(alpha, beta), recorders=[Recorder([mid], ("uz", "rx"), every=10)])
    state = solver.initial_state(mode=6, amplitude=np.linspace(0.01, 0.05, 16), mode_dof="rx")
    result = solver.run(20000, dt="auto", state=state)
    result.recorders[0].data  # (16, n_samples, 2)
"""

from __future__ import annotations

import sys
import time as _time
from dataclasses import dataclass, field

import numpy as np

from .. import backend
from ..conventions import DOF_INDEX, DOF_NAMES
from ..fem import rotations
from ..fem.damping import DEFAULT_DAMPING_MODEL, kernel_damping
from ..fem.geometry import Geometry
from ..fem.state import StructuralState
from ..fem.system import StructuralSystem
from .explicit_recording import N_ENERGY, STEP_CODE0
from .explicit_plan import SLAVE, ExplicitPlan, explicit_plan
from .explicit_plugins import cases_from_lanes, lanes_from_cases
from .explicit_stability import SAFETY, StabilityBound, stability_bound

__all__ = ["ExplicitSolver", "ExplicitState", "ExplicitResult", "Recorder", "deck_recorder", "Instability",
           "EnergyBalance", "energy_balance_of", "STEP_CHANNELS", "channel_code", "N_ENERGY"]

EQUILIBRIUM_TOL = 1e-6
"""``equilibrate="auto"``: the initial residual is cancelled when below this fraction of the force scale."""

DEFAULT_CHUNK = 2000
"""Steps per kernel launch (recorder buffers are read back once per chunk)."""


# ------------------------------------------------------------------------------------------------------
# recorders
# ------------------------------------------------------------------------------------------------------
class Recorder:
    """Record chosen channels of chosen nodes every ``every`` steps, inside the kernel.

    A recorder is a specification (nodes, channels, interval) plus the history the solver hands it after
    each kernel launch (:meth:`append`); the sampling buffers belong to the solver's program.

    Parameters
    ----------
    nodes : node indices (0-based)
    dofs : names among ``ux uy uz rx ry rz`` (displacement from the reference geometry: translations and
        the rotation vector log R, rad), ``vx vy vz wx wy wz`` (velocity: translational and spatial
        angular, at the half step before the sample; not for rigid-link slaves), or the step channels of a
        plug-in node (:data:`STEP_CHANNELS`): ``lift drag moment`` the force the plug-ins applied to the node
        (N, N m; lift +z, drag +y, moment nose-up = -MX, ``conventions.AERO_LOADS``) and ``hdot pdot
        alphadot`` the velocity the work of that force is taken with (mid-step ``(v(n-1/2) + v(n+1/2))/2``,
        ``conventions.AERO_KINEMATICS``): both of the *last completed step* n, i.e. at time ``t - dt`` of
        the sample (zero before the first step); ``F dt v`` summed over the steps is the plug-ins' exact
        work in the solver's discrete energy balance (docs/explicit-solver.md, "Energy")
    every : sampling interval in steps (samples at steps 0, every, 2 every, ... and at the end when it
        falls on one)
    name : label

    After a run: ``t`` (n_samples,) s, ``data`` (C, n_samples, n_channels), ``channels`` [(node, code)],
    ``labels`` ['node 12 uz', ...] (user node ids).
    """

    _VEL = ("vx", "vy", "vz", "wx", "wy", "wz")

    def __init__(self, nodes, dofs=("ux", "uy", "uz", "rx", "ry", "rz"), every: int = 1, name: str = ""):
        self.nodes = np.atleast_1d(np.asarray(nodes, dtype=np.int64))
        dofs = (dofs,) if isinstance(dofs, str) else tuple(dofs)
        codes = [channel_code(d) for d in dofs]
        self.dofs = dofs
        self.channels = [(int(n), int(c)) for n in self.nodes for c in codes]
        self.every = int(every)
        if self.every < 1:
            raise ValueError("every must be >= 1")
        self.name = name
        self.samples_per_chunk = 0
        self._t: list = []
        self._data: list = []
        self.labels: list = []

    @property
    def t(self) -> np.ndarray:
        return np.concatenate(self._t) if self._t else np.zeros(0)

    @property
    def data(self) -> np.ndarray:
        return np.concatenate(self._data, axis=1) if self._data else np.zeros((0, 0, len(self.channels)))

    @property
    def last_time(self) -> float | None:
        """Time of the last sample held (s), None before the first."""
        for t in reversed(self._t):
            if len(t):
                return float(t[-1])
        return None

    @property
    def step_channels(self) -> bool:
        """Whether any channel is a step channel (plug-in force, mid-step velocity)."""
        return any(c >= STEP_CODE0 for _, c in self.channels)

    def append(self, t: np.ndarray, data: np.ndarray):
        """Add samples: times (n,) s and values (C, n, n_channels) (the solver, after each kernel launch)."""
        self._t.append(np.asarray(t, dtype=float))
        self._data.append(np.asarray(data))

    def series(self, node: int, dof: str) -> np.ndarray:
        """(C, n_samples) history of one channel (node index, dof name)."""
        return self.data[:, :, self.channels.index((int(node), channel_code(dof)))]

    def clear(self):
        self._t, self._data = [], []

    def nbytes(self, n_cases: int, n_steps: int) -> int:
        return (n_steps // self.every + 1) * len(self.channels) * n_cases * 8


STEP_CHANNELS = ("lift", "drag", "moment", "hdot", "pdot", "alphadot")
"""Recorder channels of a plug-in node that belong to the last completed step (see :class:`Recorder`)."""


def channel_code(name: str) -> int:
    """Channel code of a recorder channel name (ValueError naming the choices)."""
    if name in DOF_INDEX:
        return DOF_INDEX[name]
    if name in Recorder._VEL:
        return 6 + Recorder._VEL.index(name)
    if name in STEP_CHANNELS:
        return STEP_CODE0 + STEP_CHANNELS.index(name)
    raise ValueError(f"unknown recorder dof {name!r}; use {DOF_NAMES}, {Recorder._VEL} or {STEP_CHANNELS}")


def deck_recorder(model, dofs=("uz", "rx"), every: int = 100, group: str = "deck", name: str = "deck") -> Recorder:
    """Decimated deck-wide snapshot: ``dofs`` of every node of ``model.groups[group]`` every ``every`` steps."""
    if group not in model.groups:
        raise KeyError(f"{model.source or model.name}: no node group {group!r}")
    return Recorder(model.groups[group], dofs, every, name)


# ------------------------------------------------------------------------------------------------------
# states and results
# ------------------------------------------------------------------------------------------------------
@dataclass
class ExplicitState:
    """Host copy of the state of all cases.

    u : (C, N, 3) translations from the reference geometry (m); R : (C, N, 3, 3) nodal rotations from the
    reference; v : (C, N, 3) translational velocity; omega : (C, N, 3) spatial angular velocity (rad/s).
    Velocities are at ``t - dt/2`` once ``started`` (leapfrog), at ``t`` before the first step.
    ``step`` counts the steps taken; ``t`` (s).
    """

    u: np.ndarray
    R: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    t: float = 0.0
    step: int = 0
    started: bool = False

    @property
    def n_cases(self) -> int:
        return self.u.shape[0]

    def copy(self) -> "ExplicitState":
        return ExplicitState(self.u.copy(), self.R.copy(), self.v.copy(), self.omega.copy(), self.t, self.step,
                             self.started)

    def structural_state(self, case: int) -> StructuralState:
        return StructuralState(self.u[case].copy(), self.R[case].copy())

    def displacements(self, case: int) -> np.ndarray:
        """(N, 6) translations and rotation vectors (log R) of one case."""
        return self.structural_state(case).displacements()


@dataclass
class Instability:
    """A case stopped because its state left the bounds: ``case``, ``step``, ``t`` (s), ``node`` (index),
    ``node_id`` (user id). The case is reset to the initial state and frozen; the others go on."""

    case: int
    step: int
    t: float
    node: int
    node_id: int

    def __str__(self):
        return f"case {self.case}: unstable at t = {self.t:.6g} s (step {self.step}), node {self.node_id}"


@dataclass
class ExplicitResult:
    state: ExplicitState
    recorders: list
    instabilities: list
    dt: float
    n_steps: int
    wall_s: float
    case_steps_per_s: float
    info: dict = field(default_factory=dict)


@dataclass
class EnergyBalance:
    """Energy account of every case over a window ``[t1, t2]`` (J; arrays (C,)), from the solver's own forces
    (``ExplicitSolver(energy_every=...)``, :meth:`ExplicitSolver.energy_balance`; docs/explicit-solver.md,
    "Energy").

    aero_work : work of the plug-in (self-excited) forces on the structure
    aero_work_dofs : (C, 6) the same per DOF (ux .. rz, summed over the nodes): the work of drag (uy), lift
        (uz) and moment (rx) separately
    damping : work dissipated by structural damping (the force the solver applies: ``alpha M v`` and the
        stiffness term, low-pass filtered or not); > 0 when damping takes energy out
    kinetic_change : change of the kinetic energy (half-step velocities)
    strain_change : change of the strain energy plus the dead loads' potential: work of the internal forces
        minus that of the dead loads (for the constant geometries the discrete quadratic form
        ``q(n) K q(n+1) / 2`` of the constant tangent)
    t1, t2 : the sample times used (the samples nearest the window asked for)
    """

    t1: float
    t2: float
    aero_work: np.ndarray
    aero_work_dofs: np.ndarray
    damping: np.ndarray
    kinetic_change: np.ndarray
    strain_change: np.ndarray

    @property
    def energy_change(self) -> np.ndarray:
        """Change of kinetic + strain energy (+ dead-load potential) (C,), J."""
        return self.kinetic_change + self.strain_change

    @property
    def residual(self) -> np.ndarray:
        """``aero_work - damping - energy_change`` (C,), J: zero up to round-off and the time-step error."""
        return self.aero_work - self.damping - self.energy_change

    @property
    def aero_scale(self) -> np.ndarray:
        """Sum of the absolute per-DOF plug-in works (C,), J: the scale of :meth:`relative_error`."""
        return np.abs(self.aero_work_dofs).sum(axis=1)

    def relative_error(self, scale=None) -> np.ndarray:
        """``|residual| / scale`` (C,); ``scale`` default :attr:`aero_scale` (e.g. the sum of the absolute
        works on the harmonic components instead)."""
        sc = self.aero_scale if scale is None else np.asarray(scale, dtype=float)
        return np.abs(self.residual) / np.maximum(sc, 1e-300)


def energy_balance_of(t, account, t1: float | None = None, t2: float | None = None) -> EnergyBalance:
    """:class:`EnergyBalance` between the samples nearest ``t1`` and ``t2`` (s; default the first and the last)
    of an energy account's history: times (n,) and values (C, n, N_ENERGY) (:meth:`ExplicitSolver.
    energy_history`, or the same arrays read back from a results file)."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(account, dtype=float)
    if len(t) < 2:
        raise ValueError("the energy account has fewer than two samples: run longer or sample more often")
    i1 = 0 if t1 is None else int(np.argmin(np.abs(t - float(t1))))
    i2 = len(t) - 1 if t2 is None else int(np.argmin(np.abs(t - float(t2))))
    if i2 <= i1:
        raise ValueError(f"energy window [{t1}, {t2}] s holds no step between samples ({len(t)} samples, "
                         f"{t[0]:g} to {t[-1]:g} s)")
    d = e[:, i2] - e[:, i1]
    return EnergyBalance(t1=float(t[i1]), t2=float(t[i2]), aero_work=d[:, 4:].sum(axis=1),
                         aero_work_dofs=d[:, 4:].copy(), damping=d[:, 1].copy(), kinetic_change=d[:, 0].copy(),
                         strain_change=d[:, 2] - d[:, 3])


# ------------------------------------------------------------------------------------------------------
# solver
# ------------------------------------------------------------------------------------------------------
LANES = 4
"""Cases per SIMD block by default on a CPU (docs/explicit-solver.md, Performance layout: on paper_1650m
with the RF plug-in a 4-lane block runs as many case-steps per second per filled lane as an 8-lane one,
compiles in half the time and leaves fewer lanes idle)."""
GPU_LANES = 8
"""Cases per block on CUDA (``parallel``: a thread per block and element or node)."""
MIN_LANES = 2


def default_lanes(n_cases: int, threads: int, arch: str = "cpu") -> int:
    """The solver's default SIMD width: 1 for a single case, :data:`GPU_LANES` on CUDA; on a CPU
    :data:`LANES`, halved (down to :data:`MIN_LANES`) while half of it still holds every case or the
    batch has fewer blocks than ``threads`` (so that each thread runs a block of its own with no
    synchronisation: 8 cases on 2 threads are two blocks of 4, 1.6-1.9x one 8-lane block on one thread).
    The per-lane arithmetic is the same at every width (docs/explicit-solver.md, Performance layout)."""
    if n_cases == 1:
        return 1
    if arch != "cpu":
        return GPU_LANES
    lanes = LANES
    while lanes > MIN_LANES and (lanes // 2 >= n_cases or -(-n_cases // lanes) < threads):
        lanes //= 2
    return lanes


class ExplicitSolver:
    """Explicit central differences for ``n_cases`` cases of one model (see the module docstring).

    Parameters
    ----------
    model : Model or StructuralSystem
    n_cases : int
    geometry : ``large-deformation`` | ``stress-stiffening`` | ``linear``
    load_case : name of the load case in equilibrium with the initial state (dead load), applied as a
        constant external force; None: no dead load
    rayleigh : ``(alpha, beta)``, scalars or (C,) arrays: Rayleigh coefficients per case
    damping : ``(xi, omega_1, omega_2)`` (xi scalar or (C,)): Rayleigh coefficients giving ratio xi at
        both circular frequencies (paper Eqs. 14-15); exclusive with ``rayleigh``
    damping_model : ``"lowpass"`` (default): the stiffness term ``beta K_t v`` through a first-order
        low-pass filter of cut-off ``damping_cutoff``, so that it no longer shrinks the time step, with
        (alpha, beta) adjusted to keep the ratios of the two Rayleigh modes exact when their frequencies are
        known; ``"rayleigh"``: ``beta K_t v`` as it is (the classical damped limit). docs/explicit-solver.md
    damping_cutoff : rad/s, scalar or (C,): the filter's cut-off (default
        :func:`taichi_flutter.fem.damping.lowpass_cutoff`: 20 x the higher Rayleigh frequency)
    damping_frequencies : ``(omega_1, omega_2)`` (rad/s) of the Rayleigh modes of ``rayleigh=`` (taken
        from ``damping=``): their ratios are kept exact under ``lowpass``
    rayleigh_stiffness : the tangent K of the stiffness term in large deformation: ``"committed"`` (default,
        the current one, as above) or ``"initial"`` (the initial state's, ``K_0 v`` from its block rows);
        the constant geometries have one tangent, so both are the same there
    plugins : :class:`~taichi_flutter.time.explicit_plugins.NodalForcePlugin` instances (per-case nodal
        forces, aerodynamic lag states)
    recorders : :class:`Recorder` instances
    initial : StructuralState the cases start from (default ``StructuralState.initial(model)``)
    equilibrate : ``"auto"`` (default): if the initial state is in equilibrium with the dead load to
        ``EQUILIBRIUM_TOL`` of the force scale, the remaining residual (Newton tolerance, round-off of this
        solver's own force evaluation) is added as a constant load, so the structure does not drift;
        True/False: always / never
    bound : displacement (m) beyond which a case is declared unstable (default: 10 x the model's extent);
        also a non-finite value or an angular velocity above ``omega_bound`` (rad/s) stops a case
    lanes : SIMD width (cases per block); default :func:`default_lanes`: 4 on a CPU, narrowed to 2 where
        the batch has fewer blocks than ``threads`` (a block per thread) or 2 lanes hold it; 8 on CUDA; 1
        for a single case
    assembly : ``"gather"`` (node -> element-end list) or ``"scatter"`` (per-node accumulators)
    layout : ``"auto"`` (default), ``"blocks"``, ``"cooperative"`` or ``"parallel"``
        (:data:`~taichi_flutter.time.explicit_launch.LAYOUTS`); auto: ``parallel`` on CUDA, ``blocks`` on
        a CPU; ``cooperative`` (every thread on every block, synchronised per step) on request
    threads : CPU threads (default :func:`taichi_flutter.backend.cpu_threads`: Taichi's thread cap, at
        most the cores this process may use)
    arch : Taichi backend, ``"cpu"`` or ``"cuda"`` (through :func:`taichi_flutter.backend.init`)
    rotary_floor : see :func:`taichi_flutter.fem.mass.lumped_mass`
    chunk : most steps per kernel launch (recorder buffers hold one chunk; read back after each)
    energy_every : sample the energy account every this many steps (0: off, no cost): the work of the
        plug-in forces, of structural damping, of the internal forces and dead loads is accumulated per node
        every step, the kinetic energy and the node sums taken at the samples (:meth:`energy_balance`)
    """

    def __init__(self, model, n_cases: int, geometry: Geometry | str = Geometry.LARGE_DEFORMATION,
                 load_case: str | None = None, rayleigh=None, damping=None, plugins=(), recorders=(),
                 initial: StructuralState | None = None,
                 equilibrate="auto", bound: float | None = None, omega_bound: float = 1e4, lanes: int | None = None,
                 assembly: str = "gather", arch: str = "cpu", rotary_floor: bool = True, chunk: int = DEFAULT_CHUNK,
                 verbose: bool = False, damping_model: str = DEFAULT_DAMPING_MODEL, damping_cutoff=None,
                 damping_frequencies=None, layout: str = "auto", threads: int | None = None,
                 energy_every: int = 0, rayleigh_stiffness: str = "committed"):
        backend.init(arch)
        self.system = model if isinstance(model, StructuralSystem) else StructuralSystem(model, rotary_floor)
        self.model = self.system.model
        self.geometry = Geometry.of(geometry)
        self.n_cases = int(n_cases)
        if self.n_cases < 1:
            raise ValueError("n_cases must be >= 1")
        if assembly not in ("gather", "scatter"):
            raise ValueError(f"assembly must be 'gather' or 'scatter', got {assembly!r}")
        self.threads = int(threads) if threads is not None else backend.cpu_threads()
        import taichi as ti

        # the backend actually running (an earlier init may have started CUDA whatever ``arch`` says)
        running = "cuda" if arch == "cuda" or ti.lang.impl.current_cfg().arch == ti.cuda else "cpu"
        self.layout = self._layout(layout, running, assembly)
        # (narrowed for a thread per block: only where each block has a thread of its own)
        self.lanes = int(lanes) if lanes is not None else default_lanes(
            self.n_cases, self.threads if self.layout == "blocks" else 1, running)
        self.n_blocks = -(-self.n_cases // self.lanes)
        self.load_case = load_case
        self.verbose = verbose
        self.rayleigh = self._damping(rayleigh, damping)
        if damping is not None and damping_frequencies is None:
            damping_frequencies = (damping[1], damping[2])
        self.damping_model = damping_model
        from ..fem.damping import RAYLEIGH_STIFFNESS

        if rayleigh_stiffness not in RAYLEIGH_STIFFNESS:
            raise ValueError(f"rayleigh_stiffness must be one of {RAYLEIGH_STIFFNESS}, got {rayleigh_stiffness!r}")
        self.rayleigh_stiffness = rayleigh_stiffness
        kd = kernel_damping(*self.rayleigh, damping_model, damping_cutoff, damping_frequencies)
        self.alpha, self.beta, self.cutoff = kd.alpha, kd.beta, kd.cutoff
        with_beta = bool(np.any(self.beta != 0.0))
        k0 = rayleigh_stiffness == "initial" and not self.geometry.constant_stiffness and with_beta
        self.plugins = list(plugins)
        self.recorders = list(recorders)
        self.initial = (initial or StructuralState.initial(self.model)).copy()
        self.system.dofs.place_slaves(self.initial)
        extent = float(np.ptp(self.model.coords, axis=0).max()) if self.model.n_nodes > 1 else 1.0
        self.bound = float(bound) if bound is not None else 10.0 * max(extent, 1.0)
        self.f_dead = self.system.external_force(load_case)
        self._check_nodes()
        self.plan: ExplicitPlan = explicit_plan(self.system, self.initial, self.geometry, self.f_dead,
                                                [n for pl in self.plugins for n in pl.nodes],
                                                initial_tangent=k0)
        for pl in self.plugins:
            pl.validate(self.plan)
        self.chunk = int(chunk)
        for rec in self.recorders:
            self._check_recorder(rec)
            rec.samples_per_chunk = self.chunk // rec.every + 2
        self.energy_every = int(energy_every)
        if self.energy_every < 0:
            raise ValueError(f"energy_every must be >= 0 steps, got {energy_every!r}")
        self._energy = Recorder([], (), max(self.energy_every, 1), "energy")  # the account's history
        self._energy.samples_per_chunk = self.chunk // max(self.energy_every, 1) + 2
        from .explicit_kernels import ExplicitProgram

        t0 = _time.perf_counter()
        self.program = ExplicitProgram(self.plan, self.n_blocks, self.lanes, self.geometry,
                                       with_beta=with_beta, plugins=self.plugins,
                                       recorders=self.recorders, assembly=assembly, bound=self.bound,
                                       omega_bound=omega_bound, lowpass=damping_model == "lowpass",
                                       layout=self.layout, n_threads=self.threads, energy_every=self.energy_every,
                                       energy_samples=self._energy.samples_per_chunk, initial_tangent_damping=k0)
        self.info = {"build_s": _time.perf_counter() - t0}
        self.program.alpha.from_numpy(lanes_from_cases(self.alpha, self.n_blocks, self.lanes))
        self.program.beta.from_numpy(lanes_from_cases(self.beta, self.n_blocks, self.lanes))
        self.state = None
        self._stability = None
        self._kappa_dt = None
        self.set_state(self.initial_state())
        self._equilibrate(equilibrate)
        self.info["compile_s"] = _time.perf_counter() - t0

    # --- set-up ----------------------------------------------------------------------------------
    def _damping(self, rayleigh, damping):
        C = self.n_cases
        if rayleigh is not None and damping is not None:
            raise ValueError("give either rayleigh=(alpha, beta) or damping=(xi, omega_1, omega_2), not both")
        if damping is not None:
            from ..fem.damping import rayleigh_coefficients

            xi, w1, w2 = damping
            xi = np.broadcast_to(np.asarray(xi, dtype=float), (C,))
            ab = np.array([rayleigh_coefficients(w1, w2, x, x) for x in xi])
            return ab[:, 0].copy(), ab[:, 1].copy()
        if rayleigh is None:
            return np.zeros(C), np.zeros(C)
        a, b = rayleigh
        a = np.broadcast_to(np.asarray(a, dtype=float), (C,)).copy()
        b = np.broadcast_to(np.asarray(b, dtype=float), (C,)).copy()
        if np.any(a < 0) or np.any(b < 0):
            raise ValueError("Rayleigh coefficients must be non-negative")
        return a, b

    def _layout(self, layout, arch, assembly):
        from .explicit_launch import LAYOUTS

        if layout == "auto":
            if arch == "cuda":  # (the backend actually running, __init__)
                return "parallel"
            # a thread per block (the lanes narrowed so that every thread has one: default_lanes); not
            # "cooperative", which spins on a core that is taken (docs/explicit-solver.md)
            return "blocks"
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be 'auto' or one of {LAYOUTS}, got {layout!r}")
        return layout

    def _check_nodes(self):
        dm = self.system.dofs
        for pl in self.plugins:
            bad = pl.nodes[dm.master_of[pl.nodes] >= 0]
            if len(bad):
                raise ValueError(f"plug-in nodes must not be rigid-link slaves: node ids {self.model.node_ids[bad][:5]}")

    def _check_recorder(self, rec: Recorder):
        N = self.model.n_nodes
        for n, c in rec.channels:
            if not 0 <= n < N:
                raise ValueError(f"recorder {rec.name!r}: node index {n} out of range")
            if c >= STEP_CODE0 and not any(n in pl.nodes for pl in self.plugins):
                raise ValueError(f"recorder {rec.name!r}: {channel_dof_name(c)} is recorded at plug-in nodes only, node "
                                 f"{int(self.model.node_ids[n])} has no plug-in force")
            if c >= 6 and self.system.dofs.master_of[n] >= 0:
                raise ValueError(f"recorder {rec.name!r}: velocities of rigid-link slave node "
                                 f"{int(self.model.node_ids[n])} are not recorded (record its master)")

    # --- stability -------------------------------------------------------------------------------
    def stability(self, method: str = "gershgorin") -> StabilityBound:
        """Bound of omega_max and the per-case damped time-step limits (explicit_stability): Gershgorin on the
        mass-scaled tangent of this solver's geometry at the initial state (default), or ``"element"``."""
        if method == "element":
            N_truss = None
            if len(self.model.trusses):
                N_truss = self.system.evaluate(self.initial, tangent=False).truss_axial_force
            return stability_bound(self.system, self.alpha, self.beta, N_truss, damping_model=self.damping_model,
                                   cutoff=self.cutoff)
        if self._stability is None:
            if self.plan.constant is not None:
                K = self.plan.constant.K_red
            else:
                K = self.system.initial_tangent(self.initial, self.geometry, f_ext=self.f_dead)
            M = self.system.mass_matrix(self.initial)
            self._stability = stability_bound(self.system, self.alpha, self.beta, K=K, M=M,
                                              damping_model=self.damping_model, cutoff=self.cutoff)
        return self._stability

    def critical_dt(self) -> float:
        """Damped element-bound time-step limit (s), the smallest over the cases."""
        return self.stability().dt_limit

    def resolve_dt(self, dt) -> float:
        """``"auto"`` -> SAFETY x critical_dt(); a number above critical_dt() raises ValueError."""
        sb = self.stability()
        if isinstance(dt, str):
            if dt != "auto":
                raise ValueError(f"dt must be a number or 'auto', got {dt!r}")
            if not np.isfinite(sb.dt_auto):
                raise ValueError(f"dt='auto' needs a stiffness: {self.model.source or self.model.name} has none "
                                 f"that bounds the time step ({sb.which}); give dt in seconds")
            return sb.dt_auto
        dt = float(dt)
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        if dt > sb.dt_limit:
            case = int(np.argmin(sb.dt_critical))
            raise ValueError(
                f"dt = {dt:.6g} s exceeds the critical time step {sb.dt_limit:.6g} s of central differences "
                f"(omega_max <= {sb.omega_max:.6g} rad/s, {sb.which}, damping ratio {sb.xi[case]:.3g} at "
                f"omega_max in case {case}: dt_crit = (2/omega_max)(sqrt(1+xi^2)-xi)); use dt <= "
                f"{sb.dt_limit:.6g} s or dt='auto' ({SAFETY} x the limit)")
        return dt

    # --- states ----------------------------------------------------------------------------------
    def modes(self, n_modes: int):
        """Modes about the initial state (:func:`taichi_flutter.fem.modal.modal_analysis`; stiffness of this
        solver's geometry: the stress-stiffened tangent except for ``linear``)."""
        from ..fem.modal import modal_analysis

        return modal_analysis(self.system, n_modes, state=self.initial, geometry=self.geometry.modal,
                              f_ext=self.f_dead)

    def initial_state(self, mode: int | None = None, amplitude=0.0, kind: str = "displacement",
                      mode_dof: str | tuple | None = None, velocity=None, modes=None) -> ExplicitState:
        """The initial state of every case, optionally perturbed.

        mode : index of a mode of :meth:`modes` (0-based) to perturb along; ``amplitude`` (scalar or (C,))
            scales the shape normalised so that ``mode_dof`` is 1: a dof name (largest |value| of that dof
            over the nodes, e.g. ``"rx"`` for a torsional amplitude in rad), a (node index, dof name) pair,
            or None (largest translation, m). ``kind="displacement"`` displaces (rotations exactly:
            ``R = exp(a phi_r) R0``, slaves placed rigidly), ``"velocity"`` gives the velocity
            ``a omega phi`` instead (amplitude of the resulting displacement).
        velocity : (C, N, 6) or (N, 6) initial velocities (translational, spatial angular), added.
        modes : a ModalResult to take the shape from (default: :meth:`modes` with mode + 1 modes).
        """
        C, N = self.n_cases, self.model.n_nodes
        u = np.repeat(self.initial.u[None], C, axis=0)
        R = np.repeat(self.initial.R[None], C, axis=0)
        v = np.zeros((C, N, 3))
        w = np.zeros((C, N, 3))
        if mode is not None:
            res = modes if modes is not None else self.modes(int(mode) + 1)
            phi = res.shapes[int(mode)]
            phi = phi / _mode_scale(phi, mode_dof)
            amp = np.broadcast_to(np.asarray(amplitude, dtype=float), (C,))
            if kind == "displacement":
                for c in range(C):
                    st = StructuralState(self.initial.u + amp[c] * phi[:, :3],
                                         rotations.np_exp_so3(amp[c] * phi[:, 3:]) @ self.initial.R)
                    self.system.dofs.place_slaves(st)
                    u[c], R[c] = st.u, st.R
            elif kind == "velocity":
                om = float(res.omega[int(mode)])
                v += amp[:, None, None] * om * phi[None, :, :3]
                w += amp[:, None, None] * om * phi[None, :, 3:]
            else:
                raise ValueError(f"kind must be 'displacement' or 'velocity', got {kind!r}")
        if velocity is not None:
            vel = np.broadcast_to(np.asarray(velocity, dtype=float), (C, N, 6))
            v += vel[:, :, :3]
            w += vel[:, :, 3:]
        return ExplicitState(u, R, v, w)

    def set_state(self, state: ExplicitState):
        """Upload a host state (rigid-link slaves are placed from their masters, fixed DOFs' velocities
        zeroed)."""
        p, prog, C = self.plan, self.program, self.n_cases
        if state.u.shape[0] != C:
            raise ValueError(f"state has {state.u.shape[0]} cases, the solver {C}")
        dm = self.system.dofs
        free = p.free
        v = state.v * free[None, :, :3]
        w = state.omega * free[None, :, 3:]
        master = dm.master_of
        slaves = master >= 0
        B, W = self.n_blocks, self.lanes
        if not self.geometry.constant_stiffness:
            u = state.u.copy()
            R = state.R.copy()
            for c in range(C):
                st = StructuralState(u[c], R[c])
                dm.place_slaves(st)
            wb = w.copy()
            body = p.kind == 0
            wb[:, body] = np.einsum("cnji,cnj->cni", R[:, body], w[:, body])  # Omega = R^T omega
            prog.u.from_numpy(lanes_from_cases(u, B, W))
            prog.R.from_numpy(lanes_from_cases(R.reshape(C, -1, 9), B, W))
            prog.v.from_numpy(lanes_from_cases(v, B, W))
            prog.w.from_numpy(lanes_from_cases(wb, B, W))
        else:
            q = np.zeros((C, self.model.n_nodes, 6))
            q[:, :, :3] = state.u - p.u0[None]
            q[:, :, 3:] = rotations.np_log_so3(state.R) - p.th0[None]
            qd = np.concatenate([v, w], axis=2)
            ms = master[slaves]
            q[:, slaves, 3:] = q[:, ms, 3:]  # slaves from masters, linearised: dq_s = dq_m + dtheta_m x r0
            q[:, slaves, :3] = q[:, ms, :3] + np.cross(q[:, ms, 3:], p.r0[slaves][None])
            qd[:, slaves] = qd[:, ms]
            prog.q.from_numpy(lanes_from_cases(q, B, W))
            prog.qd.from_numpy(lanes_from_cases(qd, B, W))
            if prog.with_beta:
                Kq = np.zeros_like(q)
                c = p.constant
                for n in range(self.model.n_nodes):
                    for k in range(c.kb_ptr[n], c.kb_ptr[n + 1]):
                        Kq[:, n] += np.einsum("ij,cj->ci", c.kb_val[k], q[:, c.kb_col[k]])
                prog.kq_prev.from_numpy(lanes_from_cases(Kq, B, W))
        self.state = state.copy()
        self._started = bool(state.started)
        self._step = int(state.step)
        self._t = float(state.t)
        if not self.geometry.constant_stiffness and prog.with_beta:
            prog.residual()  # fprev = f_int(state): no stiffness damping force in the first step
        if prog.lowpass:
            prog.fdamp.fill(0.0)  # a fresh state has no damping memory (checkpoint/restore keeps it)
        for name in ("eacc", "eaero", "fse"):  # the energy account starts here (restore() puts it back)
            if hasattr(prog, name):
                getattr(prog, name).fill(0.0)
        self._energy.clear()

    def get_state(self) -> ExplicitState:
        """Download the state of all cases."""
        p, prog, C = self.plan, self.program, self.n_cases
        N = self.model.n_nodes
        if not self.geometry.constant_stiffness:
            u = cases_from_lanes(prog.u.to_numpy(), C)
            R = cases_from_lanes(prog.R.to_numpy(), C).reshape(C, N, 3, 3)
            v = cases_from_lanes(prog.v.to_numpy(), C)
            w = cases_from_lanes(prog.w.to_numpy(), C)
            body = p.kind == 0
            w[:, body] = np.einsum("cnij,cnj->cni", R[:, body], w[:, body])
        else:
            q = cases_from_lanes(prog.q.to_numpy(), C)
            qd = cases_from_lanes(prog.qd.to_numpy(), C)
            u = p.u0[None] + q[:, :, :3]
            R = rotations.np_exp_so3(p.th0[None] + q[:, :, 3:])
            v, w = qd[:, :, :3], qd[:, :, 3:]
        return ExplicitState(u, R, v, w, self._t, self._step, self._started)

    def checkpoint(self) -> dict:
        """Everything an exact restart needs (host copies, case axis first): ``state`` (:meth:`get_state`),
        ``fields`` (the device fields of :data:`_RESTART_FIELDS` as they are: the state in the solver's own
        variables, so that a restart is bitwise; the damping memory ``fprev``/``kq_prev`` -- the internal force
        / ``K q`` of the last step, which :meth:`set_state` would otherwise re-evaluate at the state and so drop
        the stiffness damping of the first step after it; the instability status ``alive``, ``fail_step``,
        ``fail_node``) and ``plugins`` (each plug-in's ``get_state()``). Recorder histories are not included."""
        prog, C = self.program, self.n_cases
        fields = {name: cases_from_lanes(getattr(prog, name).to_numpy(), C)
                  for name in _RESTART_FIELDS if hasattr(prog, name)}
        return {"state": self.get_state(), "fields": fields, "plugins": [pl.get_state() for pl in self.plugins]}

    def restore(self, checkpoint: dict):
        """Continue exactly from what :meth:`checkpoint` returned (same model, options and number of cases)."""
        self.set_state(checkpoint["state"])
        prog, B, W = self.program, self.n_blocks, self.lanes
        for name, a in checkpoint.get("fields", {}).items():
            if not hasattr(prog, name):
                raise ValueError(f"checkpoint field {name!r} does not exist in this solver (other geometry or "
                                 f"damping?)")
            dtype = np.int32 if name in ("fail_step", "fail_node") else np.float64
            prog_field = getattr(prog, name)
            prog_field.from_numpy(lanes_from_cases(a, B, W).astype(dtype))
        states = list(checkpoint.get("plugins", []))
        if len(states) != len(self.plugins):
            raise ValueError(f"checkpoint has {len(states)} plug-in states, the solver {len(self.plugins)} plug-ins")
        for pl, st in zip(self.plugins, states):
            pl.set_state(st)

    def _equilibrate(self, mode):
        prog, p = self.program, self.plan
        if not self.geometry.constant_stiffness:
            prog.residual()
            r = cases_from_lanes(prog.fres.to_numpy(), 1)[0]
        else:
            r = p.constant.f0 - p.fdead
        r = r * p.free
        r[p.kind == SLAVE] = 0.0
        scale = max(float(np.abs(self.f_dead).max()), 1e-300)
        if not self.geometry.constant_stiffness:
            fi = self.system.evaluate(self.initial, tangent=False).f_int
            scale = max(scale, float(np.abs(fi).max()))
        rel = float(np.abs(r).max()) / scale
        do = (rel <= EQUILIBRIUM_TOL) if mode == "auto" else bool(mode)
        self.info["initial_residual"] = rel
        self.info["equilibrated"] = do
        if do:
            prog.fcorr.from_numpy(np.ascontiguousarray(r))

    # --- memory ----------------------------------------------------------------------------------
    def memory_bytes(self, n_steps: int = 0) -> dict:
        """Bytes of the device fields (by name) and of the host recorder histories for ``n_steps``."""
        out = dict(self.program.bytes)
        for k, rec in enumerate(self.recorders):
            out[f"rec{k}_history"] = rec.nbytes(self.n_cases, n_steps)
        return out

    def memory_report(self, n_steps: int = 0) -> str:
        b = self.memory_bytes(n_steps)
        dev = sum(v for k, v in b.items() if not k.endswith("_history"))
        host = sum(v for k, v in b.items() if k.endswith("_history"))
        big = sorted(b.items(), key=lambda kv: -kv[1])[:5]
        return (f"explicit solver memory: device fields {dev / 2**20:.1f} MiB, recorder histories {host / 2**20:.1f} "
                f"MiB for {n_steps} steps (largest: " + ", ".join(f"{k} {v / 2**20:.1f} MiB" for k, v in big) + ")")

    # --- running ---------------------------------------------------------------------------------
    def compile(self) -> float:
        """Compile (or load from the offline cache) the stepping kernels now, without changing the state, so
        that a timed :meth:`run` does not include it; returns the seconds it took."""
        t0 = _time.perf_counter()
        prog = self.program
        if self.layout == "parallel":  # one step kernel: take a step and put everything back
            saved = self.checkpoint()
            prog.step_parallel(0, self.resolve_dt("auto"), self._t, self._step, 0, self._step)
            self.restore(saved)
        else:
            prog.advance(0, 1.0, self._t, self._step, 0, self._step, 0)  # zero steps: nothing changes
        return _time.perf_counter() - t0

    @property
    def step(self) -> int:
        """The clock: steps of the current state since its history began (``ExplicitState.step``)."""
        return self._step

    @property
    def time(self) -> float:
        """The clock: time of the current state (s), ``ExplicitState.t``."""
        return self._t

    def run(self, n_steps: int, dt="auto", state: ExplicitState | None = None, chunk: int | None = None,
            verbose: bool | None = None, callback=None) -> ExplicitResult:
        """Advance all cases ``n_steps`` steps (from ``state`` if given, else from the current state).

        ``callback(solver, steps_done, n_steps)``, if given, is called after every chunk (kernel launch),
        between launches: progress bars, checkpoints (:meth:`checkpoint`; the recorders then hold every
        sample of a step before ``solver.step``).

        Returns an :class:`ExplicitResult` (final state, recorders, instabilities, timing).
        """
        verbose = self.verbose if verbose is None else verbose
        if state is not None:
            self.set_state(state)
        dt = self.resolve_dt(dt)
        n_steps = int(n_steps)
        every = [r.every for r in self.recorders] + ([self.energy_every] if self.energy_every else [])
        if chunk is None:
            chunk = self.chunk
            if every:
                lcm = int(np.lcm.reduce(every))
                chunk = max(lcm, (chunk // lcm) * lcm) if lcm <= chunk else chunk
        chunk = max(1, min(int(chunk), self.chunk, max(n_steps, 1)))
        for rec in self.recorders:
            need = chunk // rec.every + 2
            if need > rec.samples_per_chunk:
                raise ValueError(f"recorder {rec.name!r}: chunk {chunk} needs {need} samples per chunk, the "
                                 f"program was built for {rec.samples_per_chunk} (give chunk=)")
        if verbose:
            print(self.memory_report(n_steps), file=sys.stderr)
        prog = self.program
        if prog.lowpass and self._kappa_dt != dt:
            kappa = -np.expm1(-self.cutoff * dt)  # 1 - exp(-omega_c dt); 1 where no filter (cut-off inf)
            prog.kappa.from_numpy(lanes_from_cases(kappa, self.n_blocks, self.lanes))
            self._kappa_dt = dt
        t_start = _time.perf_counter()
        self._run_origin = (self._step, self._t, dt)
        done = 0
        while done < n_steps:
            k = min(chunk, n_steps - done)
            last = done + k == n_steps
            step0 = self._step
            end_rec = 1 if last else 0
            first = 0 if self._started else 1
            if self.layout == "parallel":
                for s in range(k):
                    prog.step_parallel(s, dt, self._t, step0, first, step0)
                if end_rec and self.recorders:
                    prog.record_now(step0 + k, step0, 0.5 * dt)
            else:
                prog.advance(k, dt, self._t, step0, first, step0, end_rec)
            self._started = True
            read = [(rec, lambda j=j: prog.recorder_samples(j, self.n_cases)) for j, rec in enumerate(self.recorders)]
            if self.energy_every:
                read.append((self._energy, lambda: prog.energy_samples_of(self.n_cases)))
            for rec, samples in read:
                steps = np.arange(step0, step0 + k + (1 if last else 0))
                steps = steps[steps % rec.every == 0]
                t_last = rec.last_time
                if len(steps) and steps[0] == step0 and t_last is not None and abs(t_last - self._t) < 0.5 * dt:
                    steps = steps[1:]  # the previous run() call ended with this step's sample: not twice
                if len(steps):
                    idx = (steps - step0) // rec.every
                    rec.append(self._t + (steps - step0) * dt, samples()[:, idx, :])
            self._step += k
            self._t += k * dt
            done += k
            if callback is not None:
                callback(self, done, n_steps)
        wall = _time.perf_counter() - t_start
        final = self.get_state()
        self.state = final
        insts = self.instabilities(dt)
        for rec in self.recorders:
            rec.labels = [f"node {int(self.model.node_ids[n])} {channel_dof_name(c)}" for n, c in rec.channels]
        return ExplicitResult(final, self.recorders, insts, dt, n_steps, wall,
                              n_steps * self.n_cases / max(wall, 1e-12), dict(self.info))

    def energy_history(self) -> tuple[np.ndarray, np.ndarray]:
        """The energy account's samples since the last :meth:`set_state`: times (n,) s and (C, n, N_ENERGY)
        values (J): kinetic energy, damping dissipation, internal work, dead-load work, plug-in work per
        DOF (ux .. rz), the works accumulated from the state set (``energy_every`` > 0 only)."""
        if not self.energy_every:
            raise ValueError("the energy account is off: build the solver with energy_every > 0 steps")
        return self._energy.t, self._energy.data

    def energy_balance(self, t1: float | None = None, t2: float | None = None) -> EnergyBalance:
        """The energy account of every case between the samples nearest ``t1`` and ``t2`` (s; default the
        first and the last sample): :class:`EnergyBalance`."""
        t, e = self.energy_history()
        return energy_balance_of(t, e, t1, t2)

    def instabilities(self, dt: float | None = None) -> list:
        """Cases stopped so far (see :class:`Instability`)."""
        prog = self.program
        fs = cases_from_lanes(prog.fail_step.to_numpy(), self.n_cases)
        fn = cases_from_lanes(prog.fail_node.to_numpy(), self.n_cases)
        step0, t0, dt0 = getattr(self, "_run_origin", (0, 0.0, 0.0))
        dt = dt if dt is not None else dt0
        out = []
        for c in np.flatnonzero(fs >= 0):
            n = int(fn[c])
            t = t0 + (int(fs[c]) + 1 - step0) * dt  # the time the bound was exceeded (this run's dt)
            out.append(Instability(int(c), int(fs[c]), float(t), n, int(self.model.node_ids[n])))
        return out

    def close(self):
        """Free the device fields."""
        self.program.destroy()


_RESTART_FIELDS = ("u", "R", "v", "w", "q", "qd", "fprev", "kq_prev", "fdamp", "alive", "fail_step", "fail_node",
                   "eacc", "eaero", "fse")
"""Device fields that :meth:`ExplicitSolver.checkpoint` saves as they are (where they exist): the state in
the solver's own variables (body-frame angular velocity, or ``q``/``qd`` of the constant geometries: the
conversion to an :class:`ExplicitState` and back is exact only to round-off), the damping memory, the
instability status and the energy account's accumulators (and the step channels of the last step)."""


def channel_dof_name(c: int) -> str:
    """The dof name of a recorder channel code: ``ux`` ... ``rz`` (0-5), the velocity names, then the step
    channels (applied forces and mid-step velocities)."""
    if c >= STEP_CODE0:
        return STEP_CHANNELS[c - STEP_CODE0]
    return DOF_NAMES[c] if c < 6 else Recorder._VEL[c - 6]


def _mode_scale(phi: np.ndarray, mode_dof) -> float:
    if mode_dof is None:
        s = phi[:, :3][np.argmax(np.abs(phi[:, :3]).max(axis=1))]
        val = s[np.argmax(np.abs(s))]
    elif isinstance(mode_dof, str):
        col = phi[:, DOF_INDEX[mode_dof]]
        val = col[np.argmax(np.abs(col))]
    else:
        node, dof = mode_dof
        val = phi[int(node), DOF_INDEX[dof]]
    if val == 0:
        raise ValueError(f"the mode shape is zero at {mode_dof!r}: cannot normalise")
    return float(val)
