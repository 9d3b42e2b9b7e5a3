"""Modal analysis about a (deformed, stressed) state: shift-invert Lanczos (``scipy.sparse.linalg.eigsh``).

The stiffness is the tangent of the chosen geometry at the state (``stress-stiffening`` and
``large-deformation``: material + geometric stiffness, i.e. the stress-stiffened modes of the dead-load
state; ``linear``: material stiffness only). The tangent with respect to spin increments is not exactly
symmetric away from equilibrium; its symmetric part is used (exact at equilibrium for conservative
loads). Modes are mass-normalised (phi^T M phi = 1) and returned in all nodal DOFs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from taichi_flutter.fem.state import StructuralState
from taichi_flutter.fem.static import SingularStiffnessError, describe_mechanism, factorize
from taichi_flutter.fem.geometry import Geometry
from taichi_flutter.fem.system import StructuralSystem

EFFECTIVE_MASS_DIRECTIONS = ("ux", "uy", "uz", "rx", "ry", "rz")


@dataclass
class ModalResult:
    """Natural modes.

    Attributes
    ----------
    omega : (n,) rad/s          circular frequencies, ascending
    shapes : (n, N, 6)          mass-normalised mode shapes in all nodal DOFs (slaves filled in)
    reduced_shapes : (n_free, n) the same in the independent DOFs
    effective_mass : (n, 6)     modal effective masses (kg; kg m^2 for rotations about global axes
                                through the model's centre of mass)
    total_mass : (6,)           the rigid-body masses of the same directions (free DOFs only)
    """

    omega: np.ndarray
    shapes: np.ndarray
    reduced_shapes: np.ndarray
    effective_mass: np.ndarray
    total_mass: np.ndarray

    @property
    def frequency(self) -> np.ndarray:
        return self.omega / (2.0 * np.pi)

    @property
    def period(self) -> np.ndarray:
        return 1.0 / self.frequency


def modal_analysis(
    system: StructuralSystem,
    n_modes: int,
    state: StructuralState | None = None,
    geometry: Geometry | str = Geometry.STRESS_STIFFENING,
    f_ext: np.ndarray | None = None,
    shift: float | None = None,
) -> ModalResult:
    """The ``n_modes`` lowest natural modes about ``state`` (default: the model's initial state).

    Parameters
    ----------
    f_ext : full external load in equilibrium with ``state`` (enters the rigid-link geometric term);
            defaults to none.
    shift : eigenvalue shift (rad/s)^2 for shift-invert; default slightly below zero.
    """
    geometry = Geometry.of(geometry)
    if n_modes < 1:
        raise ValueError(f"n_modes must be >= 1, got {n_modes}")
    state = state or StructuralState.initial(system.model)
    K = system.initial_tangent(state, geometry, f_ext=f_ext)
    K = (0.5 * (K + K.T)).tocsc()
    M = system.mass_matrix(state).tocsc()
    n_free = K.shape[0]
    if n_modes >= n_free - 1:
        raise ValueError(f"asked for {n_modes} modes of a model with only {n_free} independent DOFs")
    factorize(K, system)  # names the mechanism if K is singular
    diagM = M.diagonal()
    if not np.any(diagM > 0):
        raise ValueError(f"{system.model.source or system.model.name}: the model has no mass")
    if shift is None:
        shift = -1e-6 * float(np.median(K.diagonal()[diagM > 0] / diagM[diagM > 0]))
    try:
        # a fixed start vector (seeded, not ones: a symmetric start would miss antisymmetric modes): the
        # same modes, bit for bit, on every call (ARPACK's default start is random)
        v0 = np.random.default_rng(0).standard_normal(n_free)
        vals, vecs = spla.eigsh(K, k=n_modes, M=M, sigma=shift, which="LM", v0=v0)
    except RuntimeError as exc:  # pragma: no cover - ARPACK failure
        raise SingularStiffnessError(f"{describe_mechanism(K, system)} ({exc})") from None
    order = np.argsort(vals)
    vals, vecs = vals[order], vecs[:, order]
    if np.any(vals <= 0):
        bad = int(np.sum(vals <= 0))
        raise SingularStiffnessError(
            f"{system.model.source or system.model.name}: {bad} non-positive eigenvalue(s) (min {vals.min():.3g}): "
            "the structure is unstable or a mechanism at this state"
        )
    norms = np.sqrt(np.einsum("in,in->n", vecs, M @ vecs))
    vecs = vecs / norms
    T = system.dofs.transformation(state)
    shapes = (T @ vecs).T.reshape(n_modes, system.model.n_nodes, 6)
    eff, tot = _effective_masses(system, state, M, vecs, T)
    return ModalResult(np.sqrt(vals), shapes, vecs, eff, tot)


def _effective_masses(system, state, M, vecs, T):
    """Gamma_d = phi^T M r_d for rigid-body influence vectors r_d (reduced via least squares on T)."""
    x = system.model.coords + state.u
    m = system.mass.translational[:, 2]
    c = (x * m[:, None]).sum(axis=0) / max(m.sum(), 1e-300)
    n = system.model.n_nodes
    eff = np.zeros((vecs.shape[1], 6))
    tot = np.zeros(6)
    free_full = system.dofs.free_full
    for d in range(6):
        r = np.zeros((n, 6))
        if d < 3:
            r[:, d] = 1.0
        else:
            axis = np.zeros(3)
            axis[d - 3] = 1.0
            r[:, :3] = np.cross(axis, x - c)
            r[:, d] = 1.0
        r_red = r.reshape(-1)[free_full]
        gamma = vecs.T @ (M @ r_red)
        eff[:, d] = gamma**2
        tot[d] = float(r_red @ (M @ r_red))
    return eff, tot
