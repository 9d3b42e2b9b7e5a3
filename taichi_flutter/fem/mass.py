"""Lumped mass: translational masses and rotary-inertia tensors per node.

Each two-node element puts half its mass on each end node. Beams also lump, per node and in the
element's reference local frame (e1 axis, e2, e3 bending axes):

- polar mass moment ``I_p L / 2`` about e1 (the deck's torsional inertia, essential for flutter);
- rotary inertia about the bending axes ``J_y L / 2``, ``J_z L / 2``: by default the physical value
  ``m I_y / A``, ``m I_z / A`` per length (the section's radius of gyration, Timoshenko's rotary inertia),
  or the section's ``rotary_inertia_per_length``, raised to a floor where it would otherwise govern the
  explicit critical time step.

The floor (also in ``docs/structural-core.md``): with nodal rotary inertia ``J = a m L^3`` a lumped
Euler-Bernoulli element has ``omega_max^2 = EI/(m L^4) max(48 + 6/a, 2/a)`` (docs/references.md), so J -> 0
gives dt -> 0. ``a`` is raised only as far as needed for the rotational term ``6/a EI/(m L^4)`` (and
``2/a``) not to exceed ``(ROTARY_FLOOR_MARGIN * omega_t)^2``, with ``omega_t`` the highest *translational*
element frequency in the model (axial waves in cables, hangers and beams, transverse beam bending) and
``ROTARY_FLOOR_MARGIN = 2``: rotary inertia then costs at most a factor ~2 in the explicit step. Physical
rotary inertia (``a = r^2 / (2 L^2)``) already satisfies this for any element whose own axial wave is
the fastest (it needs ``a >= 1.5 r^2/L^2 / 4``), so the floor acts only where the given rotary inertia is
far below the physical one, and the low modes are not touched (tested: first 20 modes < 0.1 %).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

ROTARY_FLOOR_MARGIN = 2.0


@dataclass(frozen=True)
class LumpedMass:
    """Per-node lumped mass.

    Attributes
    ----------
    translational : (N, 3) float   kg, per global axis
    rotational : (N, 3, 3) float   kg m^2, rotary-inertia tensor in global axes at the reference state
    rotary_floor_raised : (E,) bool  beams whose bending rotary inertia was raised to the floor
    """

    translational: np.ndarray
    rotational: np.ndarray
    rotary_floor_raised: np.ndarray

    def matrix(self) -> sp.csr_matrix:
        """Global (6 N, 6 N) lumped mass matrix (block diagonal: 3 translational + 3x3 rotational)."""
        n = len(self.translational)
        rows, cols, vals = [], [], []
        base = 6 * np.arange(n)
        for d in range(3):
            rows.append(base + d), cols.append(base + d), vals.append(self.translational[:, d])
        for a in range(3):
            for b in range(3):
                rows.append(base + 3 + a), cols.append(base + 3 + b), vals.append(self.rotational[:, a, b])
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(6 * n, 6 * n))

    def total_mass(self) -> float:
        return float(self.translational[:, 2].sum())


def element_frequency_bounds(model) -> dict[str, np.ndarray]:
    """Highest translational frequencies of each lumped element alone (rad/s).

    beams: axial ``2 sqrt(EA/m)/L`` and bending ``sqrt(48 EI/(m L^4))`` (larger of the two planes);
    trusses: axial ``2 sqrt(EA/m)/L``.
    """
    bp = model.beam_properties()
    Lb = model.beam_lengths()
    Lt = model.truss_lengths()
    tr = model.trusses
    with np.errstate(divide="ignore", invalid="ignore"):
        beam_axial = 2.0 * np.sqrt(bp["EA"] / bp["mass_per_length"]) / Lb
        beam_bending = np.sqrt(48.0 * np.maximum(bp["EIy"], bp["EIz"]) / (bp["mass_per_length"] * Lb**4))
        truss_axial = 2.0 * np.sqrt(tr.E * tr.A / tr.mass_per_length) / Lt
    return {"beam_axial": beam_axial, "beam_bending": beam_bending, "truss_axial": truss_axial}


def lumped_mass(model, rotary_floor: bool = True) -> LumpedMass:
    """Lumped mass of ``model`` (elements plus the model's nodal masses).

    Parameters
    ----------
    rotary_floor : bool
        Raise beam bending rotary inertia to the floor described in the module docstring. ``False``
        keeps the physical (or given) values: used to show the floor leaves the low modes alone.
    """
    n = model.n_nodes
    trans = np.zeros((n, 3))
    rot = np.zeros((n, 3, 3))
    trans += model.nodal_mass[:, :3]
    rot[:, [0, 1, 2], [0, 1, 2]] += model.nodal_mass[:, 3:]

    tr = model.trusses
    if len(tr):
        half = 0.5 * tr.mass_per_length * model.truss_lengths()
        for k in range(2):
            np.add.at(trans, tr.nodes[:, k], half[:, None])

    raised = np.zeros(len(model.beams), dtype=bool)
    if len(model.beams):
        bp = model.beam_properties()
        L = model.beam_lengths()
        m = bp["mass_per_length"]
        Jy, Jz, raised = beam_rotary_inertia(model, rotary_floor)
        frames = model.beam_frames()
        e1, e2, e3 = frames[:, :, 0], frames[:, :, 1], frames[:, :, 2]
        outer = lambda v: v[:, :, None] * v[:, None, :]  # noqa: E731
        tensor = 0.5 * L[:, None, None] * (
            bp["polar_mass_per_length"][:, None, None] * outer(e1) + Jy[:, None, None] * outer(e2)
            + Jz[:, None, None] * outer(e3)
        )
        half = 0.5 * m * L
        for k in range(2):
            np.add.at(trans, model.beams.nodes[:, k], half[:, None])
            np.add.at(rot, model.beams.nodes[:, k], tensor)
    return LumpedMass(trans, rot, raised)


def beam_rotary_inertia(model, rotary_floor: bool = True):
    """Bending rotary inertia per length of every beam (kg m^2/m) about its local y and z axes.

    The section's ``rotary_inertia_per_length`` where given, else the physical ``m I / A``; with
    ``rotary_floor`` raised to the floor of the module docstring. Returns ``(Jy, Jz, raised)``, ``raised``
    (n_beams,) bool where the floor applied. The one source of these values for the lumped mass and the
    explicit solver's element frequency bounds."""
    bp = model.beam_properties()
    m = bp["mass_per_length"]
    sec = [model.sections[s] for s in model.section_list]
    A = np.array([s.A for s in sec])[model.beams.section]
    Iy = np.array([s.Iy for s in sec])[model.beams.section]
    Iz = np.array([s.Iz for s in sec])[model.beams.section]
    given = bp["rotary_inertia_per_length"]
    Jy = np.where(np.isnan(given), m * Iy / A, given)
    Jz = np.where(np.isnan(given), m * Iz / A, given)
    raised = np.zeros(len(model.beams), dtype=bool)
    if rotary_floor:
        Jy, Jz, raised = _apply_rotary_floor(model, model.beam_lengths(), m, bp, Jy, Jz)
    return Jy, Jz, raised


def _apply_rotary_floor(model, L, m, bp, Jy, Jz):
    bounds = element_frequency_bounds(model)
    finite = [b[np.isfinite(b)] for b in bounds.values()]
    target = ROTARY_FLOOR_MARGIN * max(float(b.max()) if len(b) else 0.0 for b in finite)
    raised = np.zeros(len(L), dtype=bool)
    Jy_new, Jz_new = Jy.copy(), Jz.copy()
    # rotation about local y bends the element in its x-z plane (stiffness EIy); about z: EIz
    massive = m > 0  # a massless element (statics) has no rotary inertia to floor
    for J, EI in ((Jy_new, bp["EIy"]), (Jz_new, bp["EIz"])):
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = target**2 * m * L**4 / EI  # (margin omega_t)^2 / (EI/(m L^4))
            a_need = 6.0 / lam  # (and 2/lam, always smaller)
            # nodal J = (J_per_length L / 2) from this element = a m L^3  ->  a = J_pl / (2 m L^2)
            a_have = J / (2.0 * m * L**2)
        low = massive & (a_have < a_need)
        J[low] = 2.0 * a_need[low] * m[low] * L[low] ** 2
        raised |= low
    return Jy_new, Jz_new, raised
