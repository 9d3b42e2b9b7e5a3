"""Nonlinear statics: Newton-Raphson with load stepping and a backtracking line search.

Convergence (each load step): ``||r|| <= force_tol * max(||f_ext||, ||f_int||)`` on the reduced residual
``r = T^T (f_ext - f_int)`` (default ``force_tol = 1e-9``), or below the round-off floor
``roundoff_factor * eps * max(K_ii) * extent`` (``roundoff_factor = 100``, extent = model size + distance
from the origin): very stiff axial members cannot reach a relative residual of 1e-9 in float64, since
the internal force carries an error of about ``EA/L * eps * |x|``. A load step that diverges or does not
converge is bisected (up to ``max_bisections`` times) and retried from the last equilibrium; easy steps
let the step grow back. An optional energy line search (Crisfield) is off by default: with stiff axial
members the full Newton step is better than any line search on it.
Geometry ``linear`` and ``stress-stiffening`` are one linear solve (constant stiffness).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from taichi_flutter.fem.state import StructuralState
from taichi_flutter.fem.geometry import Geometry
from taichi_flutter.fem.system import StructuralSystem


class SingularStiffnessError(RuntimeError):
    """The structure is a mechanism (or unsupported) at this state: the message names the free DOFs."""


class ConvergenceError(RuntimeError):
    pass


@dataclass
class StepReport:
    load_factor: float
    iterations: int
    residual: float  # relative residual norm at convergence
    line_search_cuts: int


@dataclass
class StaticResult:
    """Equilibrium state, nodal displacements (N, 6), reactions (N, 6) at fixed DOFs, per-step report."""

    state: StructuralState
    displacements: np.ndarray
    reactions: np.ndarray
    truss_axial_force: np.ndarray
    steps: list = field(default_factory=list)
    geometry: Geometry = Geometry.LARGE_DEFORMATION


def factorize(K: sp.csr_matrix, system: StructuralSystem, what: str = "stiffness"):
    """Sparse LU of a reduced matrix; on a singular matrix, raise naming the mechanism's DOFs."""
    try:
        lu = spla.splu(K.tocsc())
    except RuntimeError:
        raise SingularStiffnessError(describe_mechanism(K, system, what)) from None
    diag = np.abs(lu.U.diagonal())
    if not np.all(np.isfinite(diag)) or diag.min() <= 1e-13 * diag.max():
        raise SingularStiffnessError(describe_mechanism(K, system, what))
    return lu


def describe_mechanism(K: sp.csr_matrix, system: StructuralSystem, what: str = "stiffness") -> str:
    """Name the DOFs that move in the (near) null space of ``K``."""
    src = system.model.source or system.model.name
    d = np.abs(K.diagonal())
    zero = np.flatnonzero(d <= 1e-12 * max(d.max(), 1e-300))
    if len(zero):
        names = ", ".join(system.dofs.describe(i) for i in zero[:8])
        more = f" and {len(zero) - 8} more" if len(zero) > 8 else ""
        return f"{src}: singular {what}: no stiffness at {names}{more} (unsupported or unconnected DOFs)"
    Ks = 0.5 * (K + K.T)
    shift = -1e-8 * d.max()
    try:
        vals, vecs = spla.eigsh(Ks, k=1, sigma=shift, which="LM", v0=np.random.default_rng(0).standard_normal(Ks.shape[0]))
        v = np.abs(vecs[:, 0])
        top = np.argsort(v)[::-1][:6]
        names = ", ".join(system.dofs.describe(i) for i in top)
        return (f"{src}: singular {what} (mechanism, smallest eigenvalue {vals[0]:.3g}); the mechanism moves "
                f"mostly {names}")
    except Exception:  # pragma: no cover - the diagnosis itself failed
        return f"{src}: singular {what} (mechanism); could not identify the free DOFs"


def solve_static(
    system: StructuralSystem,
    load_case: str | None,
    geometry: Geometry | str = Geometry.LARGE_DEFORMATION,
    n_steps: int = 10,
    state0: StructuralState | None = None,
    force_tol: float = 1e-9,
    roundoff_factor: float = 100.0,
    max_iterations: int = 30,
    max_bisections: int = 8,
    line_search: bool = False,
    f_ext: np.ndarray | None = None,
    report=None,
) -> StaticResult:
    """Static equilibrium under a load case (or an explicit full load vector ``f_ext``).

    Parameters
    ----------
    system : StructuralSystem
    load_case : str or None   name in ``model.load_cases``; its loads are applied in ``n_steps`` equal
                              increments (geometry ``large-deformation``)
    geometry : {"linear", "stress-stiffening", "large-deformation"}
    state0 : starting state (default: the model's initial state); for ``stress-stiffening`` the tangent
             is taken there
    report : callable(StepReport) or None, called after each load step
    """
    geometry = Geometry.of(geometry)
    model = system.model
    state = (state0 or StructuralState.initial(model)).copy()
    system.dofs.place_slaves(state)
    F = system.external_force(load_case) if f_ext is None else np.asarray(f_ext, dtype=float)
    steps: list[StepReport] = []

    if geometry.constant_stiffness:
        return _solve_constant_stiffness(system, state, F, geometry, report)

    f_ref_scale = max(np.linalg.norm(system.reduce_vector(F, state)), 1e-30)
    lam_done, lam_step = 0.0, 1.0 / n_steps
    ev = None
    while lam_done < 1.0 - 1e-12:
        lam = min(1.0, lam_done + lam_step)
        trial, info = _newton(system, state, lam * F, lam * f_ref_scale, force_tol, roundoff_factor, max_iterations,
                              line_search)
        if trial is None:
            if lam_step <= (1.0 / n_steps) / 2**max_bisections:
                raise ConvergenceError(
                    f"{model.source or model.name}: Newton did not converge at load factor {lam:.4g} "
                    f"(step {lam_step:.3g} after {max_bisections} bisections): {info}"
                )
            lam_step *= 0.5  # bisect the load step and try again from the last equilibrium
            continue
        state, ev = trial, info.pop("evaluation")
        lam_done = lam
        steps.append(StepReport(lam, info["iterations"], info["residual"], info["line_search_cuts"]))
        if report:
            report(steps[-1])
        if info["iterations"] <= 6:
            lam_step = min(lam_step * 2.0, 1.0 / n_steps)  # grow back after easy steps
    return _result(system, state, ev.f_int, F, steps, geometry, truss_N=ev.truss_axial_force)


#: a residual accepted at the round-off floor must still be this small relative to the load, else the load
#: is lost in the round-off of the internal forces (E = 1e20 Pa: the residual is the whole load)
MAX_FLOOR_RESIDUAL = 1e-3


def _newton(system, state, Fk, f_scale, force_tol, roundoff_factor, max_iterations, line_search):
    """Newton iterations at a fixed load. Returns (state, info) or (None, reason) on divergence."""
    cuts = 0
    r0norm = None
    x = system.model.coords + state.u
    extent = float(np.abs(x).max()) + float(np.ptp(x, axis=0).max())
    for it in range(1, max_iterations + 1):
        ev = system.evaluate(state, tangent=True, f_ext=Fk)
        r = system.reduce_vector(Fk - ev.f_int, state)
        rnorm = float(np.linalg.norm(r))
        if not np.isfinite(rnorm) or (r0norm is not None and rnorm > 1e8 * max(r0norm, 1e-300)):
            return None, f"residual diverged to {rnorm:.3g} at iteration {it}"
        r0norm = rnorm if r0norm is None else r0norm
        scale = max(f_scale, float(np.linalg.norm(system.reduce_vector(ev.f_int, state))), 1e-30)
        floor = roundoff_factor * np.finfo(float).eps * float(np.abs(ev.K.diagonal()).max()) * extent
        if rnorm <= max(force_tol * scale, floor):
            if f_scale > 1e-30 and rnorm > MAX_FLOOR_RESIDUAL * f_scale:  # (no load: nothing to lose)
                raise ConvergenceError(
                    f"{system.model.source or system.model.name}: the load is below the round-off of the internal "
                    f"forces (residual {rnorm / f_scale:.3g} of the load at the round-off floor {floor:.3g} = "
                    f"{roundoff_factor:g} eps x largest stiffness {float(np.abs(ev.K.diagonal()).max()):.3g} x extent "
                    f"{extent:.3g} m): no equilibrium can be resolved; check the units of E and of the loads")
            return state, {"iterations": it, "residual": rnorm / scale, "line_search_cuts": cuts, "evaluation": ev}
        dq = factorize(ev.K, system).solve(r)
        trial = system.dofs.apply_increment(state, dq)
        if line_search:
            trial, n_cut = _energy_line_search(system, state, trial, dq, r, Fk)
            cuts += n_cut
        state = trial
    return None, f"no convergence in {max_iterations} iterations (residual {rnorm / scale:.3e}, tolerance {force_tol:g})"


def _energy_line_search(system, state, trial, dq, r0, Fk, max_tries: int = 5):
    """Crisfield's energy line search: seek a zero of s(a) = dq . r(a) (work of the residual along the
    Newton direction, dimensionally consistent for forces and moments). The full step is kept when
    |s(1)| <= 0.5 |s(0)|; otherwise secant steps on s, with a in [0.1, 1]."""
    s0 = float(dq @ r0)
    a_lo, s_lo = 0.0, s0
    a, n_cut = 1.0, 0
    for _ in range(max_tries):
        ev = system.evaluate(trial, tangent=False)
        r = system.reduce_vector(Fk - ev.f_int, trial)
        s_a = float(dq @ r) if np.all(np.isfinite(r)) else np.nan
        if np.isfinite(s_a) and abs(s_a) <= 0.5 * abs(s0):
            break
        if not np.isfinite(s_a):
            a_new = 0.5 * a
        else:
            denom = s_lo - s_a
            a_new = a_lo + (a - a_lo) * s_lo / denom if denom != 0.0 else 0.5 * a
            if s_a * s_lo > 0:  # no sign change yet: the zero lies beyond a; keep the full step
                if a >= 1.0:
                    break
                a_lo, s_lo = a, s_a
            a_new = min(max(a_new, 0.1), 1.0)
        if abs(a_new - a) < 1e-3:
            break
        a = a_new
        n_cut += 1
        trial = system.dofs.apply_increment(state, a * dq)
    return trial, n_cut


def _solve_constant_stiffness(system, state, F, geometry, report):
    """One linear solve: ``linear`` about the reference geometry, ``stress-stiffening`` about ``state``."""
    from taichi_flutter.fem import rotations

    model = system.model
    if not geometry.prestressed:
        base = StructuralState.reference(model.n_nodes)
        K_full = system.linear_stiffness_full()
        K = system.reduce_matrix(K_full, base)
        f_int0 = np.zeros_like(F)
    else:
        base = state
        ev = system.evaluate(base, tangent=True, f_ext=F)
        K, K_full, f_int0 = ev.K, ev.K_full, ev.f_int
    r = system.reduce_vector(F - f_int0, base)
    dq = factorize(K, system).solve(r)
    q_full = system.dofs.transformation(base) @ dq
    d = q_full.reshape(-1, 6)
    new = StructuralState(base.u + d[:, :3], rotations.np_exp_so3(d[:, 3:]) @ base.R)
    f_int = f_int0 + K_full @ q_full
    steps = [StepReport(1.0, 1, 0.0, 0)]
    if report:
        report(steps[-1])
    truss_N = np.full(len(model.trusses), np.nan)
    return _result(system, new, f_int, F, steps, geometry, truss_N=truss_N)


def _result(system, state, f_int, F, steps, geometry, truss_N):
    reactions = (f_int - F).reshape(-1, 6).copy()
    mask = system.model.fixed.copy()
    reactions[~mask] = 0.0
    return StaticResult(state, state.displacements(), reactions, truss_N, steps, geometry)
