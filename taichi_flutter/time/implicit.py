"""Implicit time integration of the structural model (Newmark, HHT-alpha, generalised-alpha;
:mod:`.implicit_schemes`) with Newton-Raphson on the consistent tangent of the shared element library
and SciPy's sparse LU. ``large-deformation``: finite rotations, exact inertia of the lumped masses, the
reduced matrices assembled in one fixed pattern (:mod:`.implicit_assembly`); ``stress-stiffening`` /
``linear``: one linear step about the initial state, one LU per step size. Equations, damping, the Newton
matrix, convergence and the external-force hook: ``docs/implicit-solver.md``.

External forces: ``external`` with ``force(kin)``, optional ``commit(kin)`` (once per accepted step) and
``tangent(kin) -> (K, C, M)`` (:class:`ExternalForce`); ``force`` is called at trial kinematics and must
not change the hook's committed state. A plain ``f(t, state)`` also works.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from taichi_flutter.fem import rotations
from taichi_flutter.fem.static import ConvergenceError, factorize
from taichi_flutter.fem.state import StructuralState
from taichi_flutter.fem.geometry import Geometry
from taichi_flutter.fem.system import Evaluation, StructuralSystem
from taichi_flutter.time.implicit_assembly import (FixedPattern, OrderedLU, bincount, combine_external,
                                                   matrix_signature, same_signature)
from taichi_flutter.time.implicit_schemes import Scheme, generalized_alpha, hht, newmark

__all__ = [
    "Scheme", "newmark", "hht", "generalized_alpha", "Kinematics", "ExternalForce", "DynamicState",
    "Recorder", "TransientResult", "ImplicitSolver", "ConvergenceError",
]


def _step_failed(message: str, residual=None) -> ConvergenceError:
    """A :class:`ConvergenceError` carrying the reduced residual of the step's last iterate (``residual``,
    None where there is none), so that a caller can say where the step failed (the node of its largest
    entry: ``dofs.expand``)."""
    err = ConvergenceError(message)
    err.residual = None if residual is None else np.array(residual, dtype=float)
    return err


# ------------------------------------------------------------------------------------------------------
# external-force hook
# ------------------------------------------------------------------------------------------------------
@dataclass
class Kinematics:
    """Trial (or committed) motion handed to an external-force hook. Full nodal arrays.

    t : time (s); state : StructuralState (positions and rotations); velocity, acceleration : (N, 6)
    translational velocity / acceleration and spatial angular velocity / acceleration (rad/s, rad/s^2),
    rigid-link slaves included (exact rigid kinematics in large deformation); initial : the solver's
    initial state."""

    t: float
    state: StructuralState
    velocity: np.ndarray
    acceleration: np.ndarray
    initial: StructuralState | None = None

    def relative(self, nodes=None) -> np.ndarray:
        """(k, 6) displacement from the initial state: ``u - u0`` and the spatial rotation vector of
        ``R R0^T``: the ``q`` the explicit solver's node plug-ins receive (``time/explicit_plugins.py``)."""
        idx = slice(None) if nodes is None else np.asarray(nodes, dtype=np.int64)
        u, R = self.state.u[idx], self.state.R[idx]
        if self.initial is None:
            return np.concatenate([u, rotations.np_log_so3(R)], axis=-1)
        u0, R0 = self.initial.u[idx], self.initial.R[idx]
        return np.concatenate([u - u0, rotations.np_log_so3(R @ np.swapaxes(R0, -1, -2))], axis=-1)


class ExternalForce(Protocol):
    def force(self, kin: Kinematics) -> np.ndarray:  # full (6N,) or (N, 6), N and N m in global axes
        ...


class _CallableForce:
    def __init__(self, fn: Callable):
        self.fn = fn

    def force(self, kin: Kinematics) -> np.ndarray:
        return self.fn(kin.t, kin.state)


def _as_external(obj):
    if obj is None or hasattr(obj, "force"):
        return obj
    if callable(obj):
        return _CallableForce(obj)
    raise TypeError("external must be None, an object with force(kin), or a callable f(t, state)")


# ------------------------------------------------------------------------------------------------------
# states and results
# ------------------------------------------------------------------------------------------------------
@dataclass
class DynamicState:
    """Everything a step needs from the previous one (reduced = independent DOFs).

    q : reduced displacement from the initial state (constant geometries; None in large deformation)
    v, a : reduced velocity and acceleration (spatial angular components; a is generalised-alpha's
        algorithmic acceleration where alpha_m != 0)
    f_int, f_inertia, f_ext : internal, inertial and external force at this state (full (6N,) in large
        deformation, reduced in the constant geometries); f_damp : reduced damping force
    K : reduced tangent at this state (large deformation)
    """

    t: float
    state: StructuralState | None
    v: np.ndarray
    a: np.ndarray
    f_int: np.ndarray
    f_inertia: np.ndarray
    f_ext: np.ndarray
    f_damp: np.ndarray
    q: np.ndarray | None = None
    K: sp.csr_matrix | None = None
    kin: Kinematics | None = None
    T: sp.csr_matrix | None = None  # constraint map at this state (large deformation)


@dataclass
class Recorder:
    """Record the six DOFs of chosen nodes (indices) every ``every`` steps: displacement (translation
    and rotation vector log R, rad), velocity and acceleration (spatial angular components)."""

    nodes: Sequence[int]
    every: int = 1

    @classmethod
    def by_id(cls, model, node_ids: Sequence[int], every: int = 1) -> "Recorder":
        return cls([model.node_index(int(i)) for i in node_ids], every)


@dataclass
class TransientResult:
    t: np.ndarray                 # (n_rec,)
    nodes: np.ndarray             # recorded node indices
    displacement: np.ndarray      # (n_rec, k, 6)
    velocity: np.ndarray          # (n_rec, k, 6)
    acceleration: np.ndarray      # (n_rec, k, 6)
    iterations: np.ndarray        # (n_steps,) Newton iterations of each step (residual evaluations - 1)
    factorizations: int
    final: DynamicState
    timing: dict = field(default_factory=dict)  # seconds spent per part


# ------------------------------------------------------------------------------------------------------
# solver
# ------------------------------------------------------------------------------------------------------
class ImplicitSolver:
    """Implicit transient of a :class:`StructuralSystem`.

    Parameters
    ----------
    system : StructuralSystem
    dt : float                    time step (s)
    scheme : Scheme               default :func:`newmark` (average acceleration)
    geometry : {"large-deformation", "stress-stiffening", "linear"}
    dead_load : str, array or None  load case name or full (6N,) vector held constant (the load the
                                  initial state is in equilibrium with)
    state0 : StructuralState      initial state (default ``StructuralState.initial(model)``)
    rayleigh : (alpha_M, beta_K) or None
    rayleigh_stiffness : "committed" | "initial"   (large deformation only; see module docstring)
    external : hook or callable f(t, state) -> (6N,), see :class:`ExternalForce`
    newton : "full" (default: tangent and LU at every iterate) | "modified" (the Newton matrix of the
             step-start tangent, factorised once per step and refreshed with the current tangent whenever
             an iteration reduces the residual by less than a factor 4). Same convergence test.
    predictor : first iterate of a step: "displacement" (default: D = 0, robust) | "auto" (a(n+1) = a(n)
             where its residual is below that of D = 0: one Newton correction a step for smooth bridge
             motion, but a poor guess where stiff unresolved modes oscillate) | "acceleration" | "velocity"
             (D = h v(n))
    exact_inertia_above : rotation size per step (max |theta|, h |w|) above which the mass matrix of
             the Newton matrix is re-reduced at every iterate (see ``_effective_large``)
    """

    def __init__(self, system: StructuralSystem, dt: float, scheme: Scheme | None = None,
                 geometry: Geometry | str = Geometry.LARGE_DEFORMATION, dead_load=None,
                 state0: StructuralState | None = None, rayleigh: tuple[float, float] | None = None,
                 rayleigh_stiffness: str = "committed",
                 external=None, newton: str = "full", predictor: str = "displacement", force_tol: float = 1e-8,
                 max_iterations: int = 25, max_cuts: int = 4, roundoff_factor: float = 100.0,
                 exact_inertia_above: float = 1e-2):
        geometry = Geometry.of(geometry)
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        from ..fem.damping import RAYLEIGH_STIFFNESS

        if rayleigh_stiffness not in RAYLEIGH_STIFFNESS:
            raise ValueError(f"rayleigh_stiffness must be one of {RAYLEIGH_STIFFNESS}, got {rayleigh_stiffness!r}")
        if newton not in ("full", "modified"):
            raise ValueError(f"newton must be 'full' or 'modified', got {newton!r}")
        if predictor not in ("auto", "acceleration", "velocity", "displacement"):
            raise ValueError(f"predictor must be 'auto', 'acceleration', 'velocity' or 'displacement', got {predictor!r}")
        self.system = system
        self.model = system.model
        self.dofs = system.dofs
        self.dt = float(dt)
        self.scheme = scheme or newmark()
        self.geometry = geometry
        self.large = not geometry.constant_stiffness
        self.rayleigh = (0.0, 0.0) if rayleigh is None else (float(rayleigh[0]), float(rayleigh[1]))
        self.rayleigh_stiffness = rayleigh_stiffness
        self.external = _as_external(external)
        self.newton = newton
        self.predictor = predictor
        self.exact_inertia_above = float(exact_inertia_above)
        self.force_tol = float(force_tol)
        self.max_iterations = int(max_iterations)
        self.max_cuts = int(max_cuts)
        self.roundoff_factor = float(roundoff_factor)
        self.timing = {k: 0.0 for k in ("evaluate", "assemble", "factorize", "solve", "kinematics", "external")}
        self.factorizations = 0

        n = self.model.n_nodes
        if dead_load is None:
            self.f_dead = np.zeros(6 * n)
        elif isinstance(dead_load, str):
            self.f_dead = system.external_force(dead_load)
        else:
            self.f_dead = np.asarray(dead_load, dtype=float).reshape(-1).copy()
            if self.f_dead.shape != (6 * n,):
                raise ValueError(f"dead_load must have {6 * n} entries, got {self.f_dead.size}")
        self.state0 = (state0 or StructuralState.initial(self.model)).copy()
        self.dofs.place_slaves(self.state0)

        # mass data (full) and the fixed sparsity of the full block-diagonal mass matrix
        self.m_t = system.mass.translational
        self.J0 = system.mass.rotational
        self._has_J = np.abs(self.J0).reshape(n, 9).max(axis=1) > 0
        self.rotary_nodes = np.flatnonzero(self._has_J)
        # nodes that can turn (independent rotations or rigid-link slaves): the only ones whose R changes
        self._turning = np.flatnonzero((self.dofs.free_index[:, 3:] >= 0).any(axis=1) | (self.dofs.free_index[:, 3] == -2))
        base = 6 * np.arange(n)
        rr = [base + d for d in range(3)] + [base + 3 + a for a in range(3) for b in range(3)]
        cc = [base + d for d in range(3)] + [base + 3 + b for a in range(3) for b in range(3)]
        self._m_rows, self._m_cols = np.concatenate(rr), np.concatenate(cc)
        # owner of each node's rotation DOFs among the independent DOFs (slaves: their master)
        owner = np.arange(n)
        owner[self.dofs.slaves] = self.dofs.masters
        self._rot_index = self.dofs.free_index[owner, 3:]   # (N, 3), < 0 where not independent
        own_rot = self.dofs.free_index[:, 3:]
        self._own_rot = own_rot  # independent rotation DOFs of each (non-slave) node
        x = self.model.coords + self.state0.u
        self._extent = float(np.abs(x).max()) + float(np.ptp(x, axis=0).max()) if n else 1.0

        # reference (initial-state) tangent, constraint map and mass. Stored tangents ``DynamicState.K``
        # carry the rigid-link term of the internal force only; the external-load part is added where
        # a tangent of the static force is meant (K_ref, Rayleigh damping).
        self._pat = FixedPattern(self) if self.large else None
        self._gyro_slot_cache: dict = {}
        ev0 = system.evaluate(self.state0, tangent=False)
        if self.large:  # the same tangent in the fixed pattern the Newton iterations update in place
            f0, K0 = self._pat.evaluate(self.state0)
            ev0 = Evaluation(f0, self._pat.matrix(K0), ev0.truss_axial_force, ev0.beam_local_force)
            self.K_ref = self._static_tangent(ev0.K, self.state0, self.f_dead)
        else:
            self.K_ref = system.initial_tangent(self.state0, geometry, f_ext=self.f_dead)
        self.T0 = self.dofs.transformation(self.state0)
        self._ev0 = ev0
        self.M0 = (self.T0.T @ self.mass_matrix_full(self.state0.R) @ self.T0).tocsr()
        self._kdiag = float(np.abs(self.K_ref.diagonal()).max()) if self.K_ref.shape[0] else 1.0
        if not self.large:
            self.f_ref = self.T0.T @ ev0.f_int
            self.C0 = (self.rayleigh[0] * self.M0 + self.rayleigh[1] * self.K_ref).tocsr()
        self._lu_cache: dict = {}
        self._lu = OrderedLU()
        self._ext_lu: dict = {}  # step size -> (signature of the external tangent, LU), constant geometries
        self._const_part: dict = {}

    def _static_tangent(self, K, state, f_ext):
        """Tangent of ``T^T (f_int - f_ext)`` from the internal-force tangent (rigid-link term of f_ext)."""
        if len(self.dofs.slaves) == 0 or f_ext is None:
            return K
        if self._pat is not None:
            return self._pat.matrix(self._pat.data_of(K) + self._pat.link(state, -np.asarray(f_ext).reshape(-1)))
        return (K + self.dofs.link_geometric_stiffness(state, -np.asarray(f_ext).reshape(-1))).tocsr()

    # --- scheme coefficients -------------------------------------------------------------------------
    def _coefficients(self, h):
        s = self.scheme
        return 1.0 / (s.beta * h * h), s.gamma / (s.beta * h)

    # --- mass ----------------------------------------------------------------------------------------
    def rotary_tensors(self, R: np.ndarray, nodes=None) -> np.ndarray:
        """Spatial rotary-inertia tensors ``R J0 R^T`` (N, 3, 3) (of ``nodes`` if given, R of those)."""
        J0 = self.J0 if nodes is None else self.J0[nodes]
        return R @ J0 @ np.transpose(R, (0, 2, 1))

    def mass_matrix_full(self, R: np.ndarray) -> sp.csr_matrix:
        n = self.model.n_nodes
        J = self.J0
        if self.large and len(self.rotary_nodes):
            J = self.J0.copy()
            J[self.rotary_nodes] = self.rotary_tensors(R[self.rotary_nodes], self.rotary_nodes)
        vals = np.concatenate([self.m_t[:, d] for d in range(3)] + [J[:, a, b] for a in range(3) for b in range(3)])
        return sp.csr_matrix((vals, (self._m_rows, self._m_cols)), shape=(6 * n, 6 * n))

    # --- initial conditions --------------------------------------------------------------------------
    def _reduced(self, vec, what):
        if vec is None:
            return np.zeros(self.dofs.n_free)
        v = np.asarray(vec, dtype=float)
        if v.shape == (self.dofs.n_free,):
            return v.copy()
        if v.size == self.dofs.n_full:
            return self.dofs.restrict(v.reshape(-1))
        raise ValueError(f"{what}: expected ({self.dofs.n_free},) reduced or ({self.model.n_nodes}, 6) nodal values, "
                         f"got shape {v.shape}")

    def initial(self, displacement=None, velocity=None, t0: float = 0.0) -> DynamicState:
        """Initial dynamic state: the initial state plus an optional perturbation (e.g. a mode shape, in
        reduced or (N, 6) form; rotations as spins applied multiplicatively in large deformation) and
        initial velocities; the initial acceleration solves ``M a0 = f_ext - f_int - f_D`` (massless DOFs: 0)."""
        d = self._reduced(displacement, "displacement")
        v = self._reduced(velocity, "velocity")
        n_free = self.dofs.n_free
        a0 = np.zeros(n_free)
        if self.large:
            st = self.dofs.apply_increment(self.state0, d) if np.any(d) else self.state0.copy()
            pat = self._pat
            if np.any(d):
                f_st, K_st = pat.evaluate(st)
                ev = Evaluation(f_st, pat.matrix(K_st), None, None)
            else:
                ev = self._ev0
            T = pat.transformation(st)
            Mred = pat.matrix(pat.mass(self, st))
            kin = self._kinematics(t0, st, T, v, a0)
            fe = self._external_total(kin)
            C = self._damping_matrix(Mred, self._static_tangent(ev.K, st, fe)
                                     if self.rayleigh_stiffness == "committed" else self.K_ref)
            f_I0 = self._inertia_full(st, kin)  # gyroscopic part only (a = 0)
            rhs = T.T @ (fe - ev.f_int - f_I0) - C @ v
            a0 = self._solve_mass(Mred, rhs)
            kin = self._kinematics(t0, st, T, v, a0)
            f_I = self._inertia_full(st, kin)
            return DynamicState(t0, st, v, a0, ev.f_int, f_I, fe, C @ v, None, ev.K, kin, T)
        q = d
        kin = self._kinematics(t0, None, self.T0, v, a0, q) if self.external is not None else None
        fe = self.T0.T @ self._external_total(kin)
        rhs = fe - (self.f_ref + self.K_ref @ q) - self.C0 @ v
        a0 = self._solve_mass(self.M0, rhs)
        if kin is not None:
            kin = self._kinematics(t0, None, self.T0, v, a0, q)
        return DynamicState(t0, None, v, a0, self.f_ref + self.K_ref @ q, self.M0 @ a0, fe, self.C0 @ v, q, None, kin)

    def _solve_mass(self, M, rhs):
        diag = M.diagonal()
        massive = np.flatnonzero(np.abs(diag) > 1e-14 * max(np.abs(diag).max(), 1e-300))
        a = np.zeros(len(rhs))
        if len(massive):
            Mm = M[massive][:, massive].tocsc()
            a[massive] = spla.splu(Mm).solve(rhs[massive])
        return a

    def _damping_matrix(self, Mred, K):
        aM, bK = self.rayleigh
        if aM == 0.0 and bK == 0.0:
            return sp.csr_matrix(Mred.shape)
        return (aM * Mred + bK * K).tocsr()

    # --- kinematics and forces -----------------------------------------------------------------------
    def _kinematics(self, t, state, T, v, a, q=None) -> Kinematics:
        n = self.model.n_nodes
        vf = (T @ v).reshape(n, 6)
        af = (T @ a).reshape(n, 6)
        if self.large:
            sl, ms = self.dofs.slaves, self.dofs.masters
            if len(sl):
                x = self.model.coords + state.u
                r = x[sl] - x[ms]
                w = vf[ms, 3:]
                af[sl, :3] += np.cross(w, np.cross(w, r))
        else:
            if state is None and self.external is not None:
                state = self.state_from_q(q)
        return Kinematics(float(t), state, vf, af, self.state0)

    def state_from_q(self, q: np.ndarray) -> StructuralState:
        """State of a constant-geometry solution (linear constraint map about the initial state)."""
        d = (self.T0 @ q).reshape(-1, 6)
        return StructuralState(self.state0.u + d[:, :3], rotations.np_exp_so3(d[:, 3:]) @ self.state0.R)

    def _inertia_full(self, state, kin, parts: bool = False):
        """Full inertial force ``m a`` and ``J(R) alpha + w x J(R) w``. ``parts=True`` also returns the
        norm of its velocity-dependent part (gyroscopic and centripetal), for the convergence scale."""
        n = self.model.n_nodes
        f = np.zeros((n, 6))
        f[:, :3] = self.m_t * kin.acceleration[:, :3]
        gyro = 0.0
        if parts and len(self.dofs.slaves):
            sl, ms = self.dofs.slaves, self.dofs.masters
            x = self.model.coords + state.u
            w = kin.velocity[ms, 3:]
            gyro = float(np.linalg.norm(self.m_t[sl] * np.cross(w, np.cross(w, x[sl] - x[ms]))))
        if len(self.rotary_nodes):
            jn = self.rotary_nodes
            J = self.rotary_tensors(state.R[jn], jn)
            w, al = kin.velocity[jn, 3:], kin.acceleration[jn, 3:]
            g = np.cross(w, np.einsum("nij,nj->ni", J, w))
            f[jn, 3:] = np.einsum("nij,nj->ni", J, al) + g
            if parts:
                gyro = max(gyro, float(np.linalg.norm(g)))
        return (f.reshape(-1), gyro) if parts else f.reshape(-1)

    def _external_total(self, kin) -> np.ndarray:
        if self.external is None:
            return self.f_dead
        t0 = time.perf_counter()
        f = np.asarray(self.external.force(kin), dtype=float).reshape(-1)
        self.timing["external"] += time.perf_counter() - t0
        return self.f_dead + f

    def _external_tangent(self, kin, T):
        if self.external is None or not hasattr(self.external, "tangent"):
            return None
        mats = self.external.tangent(kin)
        return mats

    # --- stepping ------------------------------------------------------------------------------------
    def step(self, ds: DynamicState, dt: float | None = None) -> tuple[DynamicState, dict]:
        """Advance one step (``dt`` default: the solver's); on non-convergence split into half steps."""
        h = self.dt if dt is None else float(dt)
        return self._step_with_cuts(ds, h, 0)

    def _step_with_cuts(self, ds, h, depth):
        try:
            return (self._step_large if self.large else self._step_constant)(ds, h)
        except ConvergenceError as exc:
            if depth >= self.max_cuts:
                raise _step_failed(f"t = {ds.t + h:.6g} s: {exc} (after {depth} step cuts to dt = {h:.3g} s)",
                                   getattr(exc, "residual", None)) from None
            mid, i1 = self._step_with_cuts(ds, 0.5 * h, depth + 1)
            end, i2 = self._step_with_cuts(mid, 0.5 * h, depth + 1)
            return end, {"iterations": i1["iterations"] + i2["iterations"], "residual": i2["residual"],
                         "cuts": 1 + i1["cuts"] + i2["cuts"], "history": i1["history"] + i2["history"]}

    def _newmark(self, D, ds, h):
        s = self.scheme
        c1, _ = self._coefficients(h)
        a1 = c1 * (D - h * ds.v) - (0.5 / s.beta - 1.0) * ds.a
        v1 = ds.v + h * ((1.0 - s.gamma) * ds.a + s.gamma * a1)
        return a1, v1

    def _converged(self, rnorm, scale):
        floor = self.roundoff_factor * np.finfo(float).eps * self._kdiag * self._extent
        return rnorm <= max(self.force_tol * scale, floor)

    def _factorize(self, S):
        t0 = time.perf_counter()
        lu = self._lu.factor(S)
        if lu is None:  # a near-zero pivot in the ordered LU: the default LU, or the mechanism's DOFs named
            lu = factorize(S.tocsc(), self.system, "effective (dynamic) stiffness")
        self.timing["factorize"] += time.perf_counter() - t0
        self.factorizations += 1
        return lu

    def _solve(self, lu, r):
        t0 = time.perf_counter()
        x = lu.solve(r)
        self.timing["solve"] += time.perf_counter() - t0
        return x

    # constant geometries: linear in the unknowns (iterate only for state-dependent external forces)
    def _step_constant(self, ds: DynamicState, h: float):
        s = self.scheme
        am, af = s.alpha_m, s.alpha_f
        c1, c2 = self._coefficients(h)
        t1 = ds.t + h
        key = h
        lu = self._lu_cache.get(key)
        ext_key = None
        old = am * ds.f_inertia + af * (ds.f_int + ds.f_damp - ds.f_ext)
        D = np.zeros(self.dofs.n_free)
        r0 = None
        history = []
        for it in range(self.max_iterations + 1):
            t0 = time.perf_counter()
            a1, v1 = self._newmark(D, ds, h)
            q1 = ds.q + D
            kin = self._kinematics(t1, None, self.T0, v1, a1, q1) if self.external is not None else None
            self.timing["kinematics"] += time.perf_counter() - t0
            fe = self.T0.T @ self._external_total(kin)
            t0 = time.perf_counter()
            f_int = self.f_ref + self.K_ref @ q1
            f_I = self.M0 @ a1
            f_D = self.C0 @ v1
            r = -((1.0 - am) * f_I + (1.0 - af) * (f_int + f_D - fe) + old)
            rnorm = float(np.linalg.norm(r))
            scale = max(float(np.linalg.norm(fe)), float(np.linalg.norm(f_int)), float(np.linalg.norm(f_I)),
                        float(np.linalg.norm(f_D)), 1e-300)
            self.timing["assemble"] += time.perf_counter() - t0
            history.append(rnorm / scale)
            if self._converged(rnorm, scale) or (it > 0 and self.external is None):
                new = DynamicState(t1, None, v1, a1, f_int, f_I, fe, f_D, q1, None, kin)
                if self.external is not None and hasattr(self.external, "commit"):
                    self.external.commit(kin)
                return new, {"iterations": it, "residual": rnorm / scale, "cuts": 0, "history": history}
            if not np.isfinite(rnorm) or (r0 is not None and rnorm > 1e8 * max(r0, 1e-300)):
                raise _step_failed(f"residual diverged to {rnorm:.3g}", r)
            r0 = rnorm if r0 is None else r0
            mats = self._external_tangent(kin, self.T0) if kin is not None else None
            if mats is not None and mats is not ext_key:
                ext_key = mats
                # the hook's tangent is often unchanged over many steps (aerodynamic coefficients move only
                # when the amplitude tracker updates): reuse the LU of identical matrices (same result)
                sig = matrix_signature(mats)
                cached = self._ext_lu.get(key)
                if cached is not None and same_signature(cached[0], sig):
                    lu = cached[1]
                else:
                    S = self._effective_constant(c1, c2) - (1.0 - af) * self._reduce_external(mats, self.T0, c1, c2)
                    lu = self._factorize(S)
                    self._ext_lu[key] = (sig, lu)
            elif lu is None:
                lu = self._factorize(self._effective_constant(c1, c2))
                if self.external is None or not hasattr(self.external, "tangent"):
                    self._lu_cache[key] = lu
            D = D + self._solve(lu, r)
        raise _step_failed(f"no convergence in {self.max_iterations} iterations (residual {rnorm / scale:.3e})", r)

    def _effective_constant(self, c1, c2):
        S = self._const_part.get((c1, c2))
        if S is None:
            s = self.scheme
            S = ((1.0 - s.alpha_m) * c1 * self.M0 + (1.0 - s.alpha_f) * (self.K_ref + c2 * self.C0)).tocsc()
            self._const_part[(c1, c2)] = S
        return S

    @staticmethod
    def _reduce_external(mats, T, c1, c2):
        Kx, Cx, Mx = mats
        A = sp.csr_matrix((T.shape[0], T.shape[0]))
        for m, c in ((Kx, 1.0), (Cx, c2), (Mx, c1)):
            if m is not None:
                A = A + c * m
        return (T.T @ A @ T).tocsr()

    # large deformation
    def _step_large(self, ds: DynamicState, h: float):
        s = self.scheme
        am, af = s.alpha_m, s.alpha_f
        c1, c2 = self._coefficients(h)
        t1 = ds.t + h
        dofs = self.dofs
        Rn_T = np.transpose(ds.state.R, (0, 2, 1))
        un = ds.state.u
        timing = self.timing
        # held over the step: damping matrix, the step-start inertia + damping part of the Newton matrix
        t0 = time.perf_counter()
        pat = self._pat
        Tn = ds.T if ds.T is not None else pat.transformation(ds.state)
        Mn = pat.mass(self, ds.state)  # data arrays of the fixed pattern from here on
        aM, bK = self.rayleigh
        if bK != 0.0 and self.rayleigh_stiffness == "committed":
            Kst = pat.data_of(self._static_tangent(ds.K, ds.state, ds.f_ext))
        else:
            Kst = pat.data_of(self.K_ref)
        C_d = aM * Mn + bK * Kst if (aM != 0.0 or bK != 0.0) else np.zeros(pat.nnz)
        C = pat.matrix(C_d)
        A_step = (1.0 - am) * c1 * Mn + (1.0 - af) * c2 * C_d
        old_full = am * ds.f_inertia + af * (ds.f_int - ds.f_ext)
        old_red = af * ds.f_damp
        timing["assemble"] += time.perf_counter() - t0

        def residual(state, f_int, T):
            t0 = time.perf_counter()
            theta_full = np.zeros((self.model.n_nodes, 3))
            tn = self._turning
            theta_full[tn] = rotations.np_log_so3(state.R[tn] @ Rn_T[tn])
            D = dofs.restrict(np.concatenate([state.u - un, theta_full], axis=1))
            a1, v1 = self._newmark(D, ds, h)
            if T is None:
                T = pat.transformation(state)
            kin = self._kinematics(t1, state, T, v1, a1)
            f_I, gyro = self._inertia_full(state, kin, parts=True)
            timing["kinematics"] += time.perf_counter() - t0
            fe = self._external_total(kin)
            t0 = time.perf_counter()
            f_D = C @ v1
            B = (1.0 - am) * f_I + (1.0 - af) * (f_int - fe) + old_full
            r = -(T.T @ B + (1.0 - af) * f_D + old_red)
            rnorm = float(np.linalg.norm(r))
            scale = max(float(np.linalg.norm(T.T @ fe)), float(np.linalg.norm(T.T @ f_int)),
                        float(np.linalg.norm(T.T @ f_I)), gyro, float(np.linalg.norm(f_D)), 1e-300)
            timing["assemble"] += time.perf_counter() - t0
            return dict(theta=theta_full, a1=a1, v1=v1, T=T, kin=kin, f_I=f_I, fe=fe, f_D=f_D, B=B, r=r,
                        rnorm=rnorm, scale=scale)

        state, f_int, K = ds.state, ds.f_int, pat.data_of(ds.K)
        res = residual(state, f_int, Tn)
        if self.predictor != "displacement" and (np.any(ds.v) or np.any(ds.a)):
            # a(n+1) = a(n) ("acceleration") or D = h v(n) ("velocity"); "auto" keeps it only where its
            # residual is below that of D = 0 (stiff, oscillating accelerations make it a poor guess)
            acc = self.predictor in ("acceleration", "auto")
            D0 = h * ds.v + (0.5 * h * h * ds.a if acc else 0.0)
            st_p = dofs.apply_increment(ds.state, D0)
            t0 = time.perf_counter()
            f_p, K_p = pat.evaluate(st_p, tangent=self.newton == "full")
            timing["evaluate"] += time.perf_counter() - t0
            res_p = residual(st_p, f_p, None)
            if self.predictor != "auto" or res_p["rnorm"] / res_p["scale"] < res["rnorm"] / res["scale"]:
                state, f_int, res = st_p, f_p, res_p
                K = K_p if K_p is not None else K  # modified Newton: the step-start tangent
        lu = None
        r0 = rprev = None
        history = []
        for it in range(self.max_iterations + 1):
            if it > 0:
                res = residual(state, f_int, None)
            theta_full, a1, v1, T, kin = res["theta"], res["a1"], res["v1"], res["T"], res["kin"]
            f_I, fe, f_D, B, r, rnorm, scale = (res[k] for k in ("f_I", "fe", "f_D", "B", "r", "rnorm", "scale"))
            history.append(rnorm / scale)
            if self._converged(rnorm, scale):
                if self.newton == "modified" or K is None:
                    t0 = time.perf_counter()
                    K = pat.evaluate(state)[1]  # the next step's damping and Newton matrix
                    timing["evaluate"] += time.perf_counter() - t0
                new = DynamicState(t1, state, v1, a1, f_int, f_I, fe, f_D, None, pat.matrix(K), kin, T)
                if self.external is not None and hasattr(self.external, "commit"):
                    self.external.commit(kin)
                return new, {"iterations": it, "residual": rnorm / scale, "cuts": 0, "history": history}
            if not np.isfinite(rnorm) or (r0 is not None and rnorm > 1e8 * max(r0, 1e-300)):
                raise _step_failed(f"residual diverged to {rnorm:.3g} at iteration {it}", r)
            r0 = rnorm if r0 is None else r0
            slow = rprev is not None and rnorm > 0.25 * rprev
            rprev = rnorm
            if lu is None or self.newton == "full" or slow:
                if K is None or (slow and self.newton == "modified"):
                    t0 = time.perf_counter()
                    K = pat.evaluate(state)[1]
                    timing["evaluate"] += time.perf_counter() - t0
                t0 = time.perf_counter()
                S = self._effective_large(state, T, K, A_step, C, kin, theta_full, B - (1.0 - af) * f_int, c1, c2, h)
                timing["assemble"] += time.perf_counter() - t0
                lu = self._factorize(S)
            d = self._solve(lu, r)
            state = dofs.apply_increment(state, d)
            t0 = time.perf_counter()
            f_int, K_new = pat.evaluate(state, tangent=self.newton == "full")
            K = K_new if self.newton == "full" else K
            timing["evaluate"] += time.perf_counter() - t0
        raise _step_failed(f"no convergence in {self.max_iterations} iterations (residual {rnorm / scale:.3e}, "
                           f"tolerance {self.force_tol:g})", r)

    def _effective_large(self, state, T, K, A_step, C, kin, theta_full, B_rest, c1, c2, h):
        """Newton matrix: d(residual)/d(spin and translation corrections), see the module docstring.
        ``K``, ``A_step``: data arrays of the fixed pattern (:class:`FixedPattern`); ``C`` its matrix.

        ``d theta / d spin = P = J_l(theta)^-1`` multiplies the inertia and the damping part (Rayleigh's
        beta K is of the order of K itself at bridge damping and h = 0.01 s), plus the gyroscopic and
        centripetal terms G. The mass matrix (and its constraint map) is re-reduced at the iterate only
        where the step's rotations (max |theta|, h |w|) exceed ``exact_inertia_above`` (default 1e-2);
        below, the step-start one is used: its error, of that relative size, only slows the last Newton
        digits (measured on the paper model: no extra iteration)."""
        s = self.scheme
        am, af = s.alpha_m, s.alpha_f
        pat = self._pat
        w = kin.velocity[:, 3:]
        size = max(float(np.abs(theta_full).max(initial=0.0)), h * float(np.abs(w).max(initial=0.0)))
        if size > self.exact_inertia_above:
            A = (1.0 - am) * c1 * pat.mass(self, state) + (1.0 - af) * c2 * pat.data_of(C)
        else:
            A = A_step
        S = (1.0 - af) * K + pat.times_theta_jacobian(A, theta_full)
        S += (1.0 - am) * self._gyro_data(state, kin, theta_full, c2)
        if len(self.dofs.slaves):
            S += pat.link(state, B_rest)
        mats = self._external_tangent(kin, T)
        if mats is not None:
            ext = pat.reduce_full(combine_external(mats, c1, c2, T.shape[0]), state)
            if ext is None:
                return pat.matrix(S) - (1.0 - af) * self._reduce_external(mats, T, c1, c2)
            S -= (1.0 - af) * ext
        return pat.matrix(S)

    def _gyro_data(self, state, kin, theta_full, c2):
        """Inertia terms of the Newton matrix beyond ``c1 M P`` (data of the fixed pattern): rotation of
        J(R) and the gyroscopic moment at every node; rotation of the offset and the centripetal
        acceleration of rigid-link slaves (``a_s = a_m + alpha x r + w x (w x r)``, ``r`` turning with the
        master)."""
        pat = self._pat
        sk = rotations.np_skew
        out = np.zeros(pat.nnz)

        def scatter(ri, ci, G, part):
            slots = self._gyro_slot_cache.get(part)
            if slots is None:  # the same node sets every call: slots once
                rr = np.broadcast_to(ri[:, :, None], G.shape)
                cc = np.broadcast_to(ci[:, None, :], G.shape)
                keep = (rr >= 0) & (cc >= 0)
                slots = (keep, pat.slots(rr[keep], cc[keep]))
                self._gyro_slot_cache[part] = slots
            keep, sl_ = slots
            out[:] += bincount(sl_, G[keep], pat.nnz)

        nodes = np.flatnonzero(self._has_J & (self._rot_index >= 0).any(axis=1))
        if len(nodes):
            w = kin.velocity[nodes, 3:]
            al = kin.acceleration[nodes, 3:]
            if np.abs(w).max() > 0.0 or np.abs(al).max() > 0.0:
                J = self.rotary_tensors(state.R[nodes], nodes)
                Jw = np.einsum("nij,nj->ni", J, w)
                Ja = np.einsum("nij,nj->ni", J, al)
                Sw = sk(w)
                A = -sk(Jw) + J @ Sw                 # d(J w)/d(spin), w fixed: [d]x J w - J [d]x w
                D_R = -sk(Ja) + J @ sk(al) + Sw @ A  # direct spin derivative of J alpha + w x J w
                D_w = c2 * (-sk(Jw) + Sw @ J)        # through w(theta)
                G = D_R + D_w @ rotations.np_left_jacobian_inv(theta_full[nodes])
                scatter(self._rot_index[nodes], self._rot_index[nodes], G, "J")
        sl, ms = self.dofs.slaves, self.dofs.masters
        if len(sl):
            m = self.m_t[sl]
            heavy = np.flatnonzero(np.abs(m).max(axis=1) > 0)
            sl, ms, m = sl[heavy], ms[heavy], m[heavy]
        if len(sl):
            x = self.model.coords + state.u
            r = x[sl] - x[ms]
            w = kin.velocity[ms, 3:]
            al = kin.acceleration[ms, 3:]
            Sr, Sw = sk(r), sk(w)
            P = rotations.np_left_jacobian_inv(theta_full[sl])
            dA = -sk(al) @ Sr - Sw @ Sw @ Sr + c2 * (-sk(np.cross(w, r)) - Sw @ Sr) @ P  # d a_s / d spin_m
            F = m[:, :, None] * dA                      # d F_s / d spin_m (3 x 3)
            G = np.concatenate([F, Sr @ F], axis=1)     # rows: master translation, master rotation (r x F_s)
            fi = self.dofs.free_index
            ri = np.concatenate([fi[ms, :3], fi[ms, 3:]], axis=1)
            scatter(ri, fi[ms, 3:], G, "slaves")
        return out

    # --- driver --------------------------------------------------------------------------------------
    def nodal_displacements(self, ds: DynamicState, nodes) -> np.ndarray:
        """(k, 6) displacements of nodes: translations and rotation vectors (log R) from the reference."""
        nodes = np.asarray(nodes, dtype=np.int64)
        if self.large:
            st = ds.state
            return np.concatenate([st.u[nodes], rotations.np_log_so3(st.R[nodes])], axis=1)
        d = (self.T0 @ ds.q).reshape(-1, 6)[nodes]
        R = rotations.np_exp_so3(d[:, 3:]) @ self.state0.R[nodes]
        return np.concatenate([self.state0.u[nodes] + d[:, :3], rotations.np_log_so3(R)], axis=1)

    def nodal_motion(self, ds: DynamicState, nodes):
        """(k, 6) velocities and accelerations of nodes (full kinematics incl. rigid-link slaves)."""
        nodes = np.asarray(nodes, dtype=np.int64)
        if ds.kin is not None:
            return ds.kin.velocity[nodes], ds.kin.acceleration[nodes]
        T = self.T0
        n = self.model.n_nodes
        return (T @ ds.v).reshape(n, 6)[nodes], (T @ ds.a).reshape(n, 6)[nodes]

    def run(self, ds: DynamicState, n_steps: int, recorder: Recorder | None = None,
            callback: Callable | None = None) -> TransientResult:
        """``n_steps`` steps from ``ds``; ``callback(ds, info)`` after each (return True to stop)."""
        rec = recorder or Recorder([], 1)
        nodes = np.asarray(rec.nodes, dtype=np.int64)
        every = max(1, int(rec.every))
        ts, U, V, A = [], [], [], []

        def record(d):
            ts.append(d.t)
            if len(nodes):
                U.append(self.nodal_displacements(d, nodes))
                v, a = self.nodal_motion(d, nodes)
                V.append(v), A.append(a)

        record(ds)
        iters = np.zeros(n_steps, dtype=np.int64)
        t_start = time.perf_counter()
        for k in range(n_steps):
            ds, info = self.step(ds)
            iters[k] = info["iterations"]
            if (k + 1) % every == 0:
                record(ds)
            if callback is not None and callback(ds, info):
                iters = iters[: k + 1]
                break
        timing = dict(self.timing)
        timing["total"] = time.perf_counter() - t_start
        shape = (len(ts), len(nodes), 6)
        U = np.array(U).reshape(shape)
        V = np.array(V).reshape(shape)
        A = np.array(A).reshape(shape)
        return TransientResult(np.array(ts), nodes, U, V, A, iters, self.factorizations, ds, timing)
