"""The assembled structural system of one model: internal force, tangent, mass and loads in the
independent (reduced) DOFs, for the three geometry modes (:mod:`taichi_flutter.fem.geometry`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from taichi_flutter.conventions import GRAVITY
from taichi_flutter.fem import rotations
from taichi_flutter.fem.assembly import Assembler
from taichi_flutter.fem.constraints import DofMap
from taichi_flutter.fem.geometry import Geometry
from taichi_flutter.fem.mass import LumpedMass, lumped_mass
from taichi_flutter.fem.state import StructuralState

@dataclass
class Evaluation:
    """Full-DOF internal force (6 N,) and, if asked, the reduced tangent; plus element resultants."""

    f_int: np.ndarray
    K: sp.csr_matrix | None
    truss_axial_force: np.ndarray
    beam_local_force: np.ndarray
    K_full: sp.csr_matrix | None = None  # full-DOF element + spring tangent (no constraint terms)


class StructuralSystem:
    """Everything a solver needs about one model, evaluated through the shared element library.

    Parameters
    ----------
    model : Model
    rotary_floor : bool   see :func:`taichi_flutter.fem.mass.lumped_mass`
    """

    def __init__(self, model, rotary_floor: bool = True):
        from taichi_flutter.fem.element_kernels import ElementKernels

        self.model = model
        self.dofs = DofMap(model)
        self.assembler = Assembler(model.n_nodes, model.beams.nodes, model.trusses.nodes)
        bp = model.beam_properties()
        tr = model.trusses
        self.elements = ElementKernels(
            beam_nodes=model.beams.nodes,
            beam_frame0=model.beam_frames(),
            beam_L0=model.beam_lengths(),
            beam_EA=bp["EA"],
            beam_GJ=bp["GJ"],
            beam_EIy=bp["EIy"],
            beam_EIz=bp["EIz"],
            truss_nodes=tr.nodes,
            truss_EA=tr.E * tr.A,
            truss_unstressed_length=tr.unstressed_length,
            truss_tension_only=tr.tension_only,
            n_nodes=model.n_nodes,
        )
        self.mass: LumpedMass = lumped_mass(model, rotary_floor=rotary_floor)
        self.spring_stiffness = model.springs.reshape(-1)  # (6 N,) nodal spring stiffness, full DOFs
        self._linear_K_full = None

    # --- loads -----------------------------------------------------------------------------------
    def external_force(self, load_case: str | None, factor: float = 1.0) -> np.ndarray:
        """Full (6 N,) external load of a load case (gravity on the lumped masses, along -z)."""
        f = np.zeros(self.dofs.n_full)
        if load_case is None:
            return f
        if load_case not in self.model.load_cases:
            names = ", ".join(self.model.load_cases) or "none"
            raise KeyError(f"{self.model.source or self.model.name}: no load case {load_case!r} (defined: {names})")
        lc = self.model.load_cases[load_case]
        f += lc.nodal.reshape(-1)
        if lc.gravity:
            f.reshape(-1, 6)[:, 2] -= lc.gravity * GRAVITY * self.mass.translational[:, 2]
        return factor * f

    # --- element evaluation ----------------------------------------------------------------------
    def evaluate(self, state: StructuralState, tangent: bool = True, geometric: bool = True,
                 f_ext: np.ndarray | None = None) -> Evaluation:
        """Corotational internal force at ``state`` (full DOFs) and the reduced consistent tangent.

        ``f_ext`` (full) enters only the rigid-link geometric term of the tangent (the net force at
        the slave turns with the link)."""
        x = self.model.coords + state.u
        ev = self.elements.evaluate(x, state.R, tangent=tangent, geometric=geometric)
        f = self.assembler.vector(ev.beam_force, ev.truss_force)
        f += self.spring_force(state)
        K = K_full = None
        if tangent:
            K_full = self.assembler.matrix(ev.beam_tangent, ev.truss_tangent) + sp.diags(self.spring_stiffness)
            K = self.reduce_matrix(K_full, state)
            if geometric:
                f_net = f if f_ext is None else f - f_ext
                K = K + self.dofs.link_geometric_stiffness(state, f_net)
        return Evaluation(f, K, ev.truss_axial_force, ev.beam_local_force, K_full)

    def spring_force(self, state: StructuralState) -> np.ndarray:
        """(6 N,) force of the nodal springs at ``state`` (translations from the reference geometry, rotation
        vectors of the nodal rotations)."""
        if not self.spring_stiffness.any():
            return np.zeros(self.dofs.n_full)
        d = np.concatenate([state.u, rotations.np_log_so3(state.R)], axis=1).reshape(-1)
        return self.spring_stiffness * d

    def linear_stiffness_full(self) -> sp.csr_matrix:
        """Material stiffness at the reference geometry, no prestress (geometry ``linear``), full DOFs."""
        if self._linear_K_full is None:
            Kb, Kt = self.elements.linear_stiffness(self.model.coords)
            self._linear_K_full = self.assembler.matrix(Kb, Kt) + sp.diags(self.spring_stiffness)
        return self._linear_K_full

    # --- reduction -------------------------------------------------------------------------------
    def reduce_matrix(self, A_full: sp.spmatrix, state: StructuralState) -> sp.csr_matrix:
        T = self.dofs.transformation(state)
        return (T.T @ A_full @ T).tocsr()

    def reduce_vector(self, v_full: np.ndarray, state: StructuralState) -> np.ndarray:
        T = self.dofs.transformation(state)
        return T.T @ v_full

    def mass_matrix(self, state: StructuralState) -> sp.csr_matrix:
        """Reduced lumped mass matrix about ``state`` (slave masses carried by their masters)."""
        return self.reduce_matrix(self.mass.matrix(), state)

    def initial_tangent(self, state: StructuralState, geometry: Geometry | str,
                        f_ext: np.ndarray | None = None) -> sp.csr_matrix:
        """The reduced stiffness a solver of ``geometry`` starts from at ``state`` (the one rule, used by the
        solvers, the stability bound, modal and frequency-domain analyses): the consistent tangent at
        ``state`` (material + geometric, ``f_ext`` the external load in equilibrium with it, entering the
        rigid-link term) where the geometry is prestressed; for ``linear`` the material stiffness at the
        reference geometry, reduced with the constraint map about ``state`` (as the mass and the
        initial forces are)."""
        if not Geometry.of(geometry).prestressed:
            return self.reduce_matrix(self.linear_stiffness_full(), state)
        return self.evaluate(state, tangent=True, geometric=True, f_ext=f_ext).K
