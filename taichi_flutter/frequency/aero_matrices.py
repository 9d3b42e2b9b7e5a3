"""Aerodynamic stiffness and damping matrices of a bridge deck from flutter derivatives (paper Eqs. 3-7).

For harmonic motion at circular frequency ``omega`` and wind speed ``U`` every deck node ``i`` carries
the self-excited forces per unit span (lift, drag, moment; :mod:`taichi_flutter.conventions`)

    f_i = q (force_scale(B) * Q(K, A_i)) @ (h_i, p_i, alpha_i),   q = rho U^2 / 2,  K = B omega / U,

with ``Q`` the normalised transfer matrix of :mod:`taichi_flutter.aero.fd` (the one FD <-> force formula)
at the node's own amplitude ``A_i`` (Eq. 17; amplitude-dependent FDs interpolated linearly between levels,
Eq. 33). Integrated along the deck this is ``F_se = W(omega) X`` with ``W`` complex; its real part is
the aerodynamic stiffness ``K_se = Re W`` and its imaginary part the damping ``C_se = Im W / omega``
(``i omega X = X'``), so that Eq. 8 reads ``M X'' + (C_s - C_se) X' + (K_s - K_se) X = 0``.

Integration along the deck
--------------------------
``lumped`` (default, the paper's Eqs. 4-6): each deck node gets its tributary length (half of each
adjacent deck segment). ``consistent``: linear interpolation of (h, p, alpha) and of Q along each deck
segment, ``int N_a N_b Q dx`` = ``L/12 [[3 Q_a + Q_b, Q_a + Q_b], [Q_a + Q_b, Q_a + 3 Q_b]]``.

Mapping to the structure
------------------------
The deck nodes are the spine-girder nodes of the model's ``deck`` group, in span order. Their
aerodynamic coordinates are taken from the structural DOFs through ``conventions.AERO_KINEMATICS``
(h = UZ, p = UY, alpha = -RX) and the loads go back through ``conventions.AERO_LOADS`` (the same signs),
then through the constraint transformation T of :class:`~taichi_flutter.fem.constraints.DofMap`, so a
deck node that is a rigid-link slave still works: ``S = T^T P`` (n_free x 3 n_deck) and
``W_red = S W_deck S^T``.

Amplitudes outside the FD levels: below the lowest level the lowest level is used (nodes near the
supports move less than the smallest tested amplitude), above the highest level the highest is used;
:class:`NodeTransfer` counts both (``clamped_low``, ``clamped_high``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from taichi_flutter import conventions as cv
from taichi_flutter.aero.fd import force_scale
from taichi_flutter.model.deck import deck_arc_length, deck_nodes, tributary_lengths  # noqa: F401 (deck_nodes re-exported)

FORMULATIONS = ("lumped", "consistent")
AMPLITUDE_COMPONENT = {"alpha": 2, "h": 0, "p": 1}  # aerodynamic coordinate index of an amplitude dof


class NodeTransfer:
    """Normalised transfer matrices Q (n, 3, 3) at one reduced frequency and per-node amplitudes.

    Works for any aerodynamic model with ``transfer(K, amplitude)`` (FD tables, RF models, closed
    forms). For amplitude-dependent models all levels are evaluated once per call (vectorised for FD
    tables whose levels share one reduced-velocity grid, and for RF models) and interpolated linearly
    per node, which is exactly what the models do for one amplitude (Eq. 33).
    """

    def __init__(self, aero):
        self.aero = aero
        amps = getattr(aero, "amplitudes", None)
        self.levels = None if amps is None else np.asarray(amps, dtype=float)
        self.amplitude_dof = getattr(aero, "amplitude_dof", "alpha") or "alpha"
        self.clamped_low = 0
        self.clamped_high = 0
        self.calls = 0
        self._levels_fn = _level_evaluator(aero) if self.amplitude_dependent else None

    @property
    def amplitude_dependent(self) -> bool:
        return self.levels is not None and len(self.levels) > 1

    def level_matrices(self, K: float) -> np.ndarray:
        """Q at every amplitude level (n_levels, 3, 3)."""
        return self._levels_fn(float(K))

    def __call__(self, K: float, amplitudes=None) -> np.ndarray:
        """Q (n, 3, 3) at reduced frequency ``K`` for node amplitudes ``amplitudes`` (n,) (rad for
        torsion), or (1, 3, 3) (broadcastable) when the model is amplitude-independent or
        ``amplitudes`` is a scalar."""
        self.calls += 1
        Karr = np.array([float(K)])
        if not self.amplitude_dependent:
            a = None if self.levels is None else float(self.levels[0])
            return np.asarray(self.aero.transfer(Karr, a))[:1]
        if amplitudes is None:
            raise ValueError("amplitude-dependent aerodynamics: give the node amplitudes (or one amplitude)")
        a = np.atleast_1d(np.asarray(amplitudes, dtype=float))
        lv = self.levels
        self.clamped_low += int(np.sum(a < lv[0] - 1e-12))
        self.clamped_high += int(np.sum(a > lv[-1] + 1e-12))
        a = np.clip(a, lv[0], lv[-1])
        Ql = self.level_matrices(K)
        k = np.clip(np.searchsorted(lv, a, side="right") - 1, 0, len(lv) - 2)
        g = ((a - lv[k]) / (lv[k + 1] - lv[k]))[:, None, None]
        return (1.0 - g) * Ql[k] + g * Ql[k + 1]


def _level_evaluator(aero):
    """K -> Q at all amplitude levels (n_levels, 3, 3), vectorised where the model allows."""
    from scipy.interpolate import PchipInterpolator

    from taichi_flutter.aero.fd import FDTable, transfer_from_fds
    from taichi_flutter.aero.rational_function import RFModel, roger_transfer

    levels = np.asarray(aero.amplitudes, dtype=float)
    if isinstance(aero, RFModel):
        def rf_levels(K):
            return roger_transfer(np.array([K]), aero.poly, aero.lag_d, aero.lag_A)[0]
        return rf_levels
    if isinstance(aero, FDTable) and all(np.array_equal(lv.Vr, aero.levels[0].Vr) for lv in aero.levels):
        names = sorted(set().union(*(lv.fds for lv in aero.levels)))
        Vr = aero.levels[0].Vr
        Y = np.stack([np.stack([np.asarray(lv.fds.get(n, np.zeros_like(Vr)), dtype=float) for n in names], axis=-1)
                      for lv in aero.levels], axis=1)  # (n_Vr, n_levels, n_fds)
        interp = PchipInterpolator(Vr, Y, axis=0, extrapolate=True)

        def table_levels(K):
            v = 2 * np.pi / K
            aero.check_reduced_velocity(np.array([v]), aero.levels[0])  # the table's own range check / warning
            vals = interp(v)  # (n_levels, n_fds)
            fds = {n: vals[:, i] for i, n in enumerate(names)}
            return transfer_from_fds(np.full(len(levels), K), fds)
        return table_levels

    def generic_levels(K):
        Karr = np.array([K])
        return np.stack([np.asarray(aero.transfer(Karr, float(x)))[0] for x in levels])
    return generic_levels


class DeckAero:
    """The aerodynamic matrices of one deck in the reduced DOFs of a structural system.

    Parameters
    ----------
    system : StructuralSystem
    state : StructuralState        the state the constraint transformation is taken at (dead load)
    B : float                      deck width (m) the FDs are applied with
    rho : float                    air density (kg/m^3)
    group : str                    node group of the deck (span order)
    formulation : {"lumped", "consistent"}

    Attributes
    ----------
    nodes : (n_deck,) node indices;  x : (n_deck,) arc length along the deck (m)
    tributary : (n_deck,) tributary lengths (m); segment : (n_deck - 1,) segment lengths (m)
    S : sparse (n_free, 3 n_deck): reduced DOFs <- deck aerodynamic forces; S^T: deck motions <- DOFs
    mass_weights : (n_deck, 3) square roots of the deck nodes' lumped masses (h: z, p: y) and polar
                   inertias (alpha: about x), kg^0.5 and (kg m^2)^0.5: deck motions weighted by kinetic energy
    """

    def __init__(self, system, state, B: float, rho: float = cv.AIR_DENSITY, group: str = "deck",
                 formulation: str = "lumped"):
        if formulation not in FORMULATIONS:
            raise ValueError(f"unknown aerodynamic formulation {formulation!r}; use {', '.join(FORMULATIONS)}")
        if not (B > 0 and rho > 0):
            raise ValueError(f"deck width B = {B!r} and air density rho = {rho!r} must be positive")
        model = system.model
        self.B, self.rho, self.formulation = float(B), float(rho), formulation
        self.nodes = deck_nodes(model, group)
        self.x = deck_arc_length(model, self.nodes, state.u, group)
        self.segment = np.diff(self.x)
        self.tributary = tributary_lengths(self.x)
        mass = system.mass
        self.mass_weights = np.sqrt(np.stack([mass.translational[self.nodes, 2], mass.translational[self.nodes, 1],
                                              mass.rotational[self.nodes, 0, 0]], axis=1))
        n_deck = len(self.nodes)
        rows, cols, vals = [], [], []
        for c, name in enumerate(cv.AERO_MOTIONS):
            sign, dof = cv.AERO_KINEMATICS[name]
            lsign, ldof = cv.AERO_LOADS[{"h": "L", "p": "D", "alpha": "M"}[name]]
            assert (sign, dof) == (lsign, ldof), "aero kinematics and loads must be work-conjugate"
            rows.append(6 * self.nodes + dof)
            cols.append(3 * np.arange(n_deck) + c)
            vals.append(np.full(n_deck, sign))
        P = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(system.dofs.n_full, 3 * n_deck))
        T = system.dofs.transformation(state)
        self.S = (T.T @ P).tocsr()
        self.St = self.S.T.tocsr()
        self.n_deck = n_deck
        self.scale = force_scale(self.B)  # (3, 3)
        # block-sparse pattern of the deck matrix W (3 n_deck)^2
        if formulation == "lumped":
            pairs = [(i, i) for i in range(n_deck)]
        else:
            pairs = [(i, i) for i in range(n_deck)] + [(i, i + 1) for i in range(n_deck - 1)] + \
                    [(i + 1, i) for i in range(n_deck - 1)]
        pi = np.array([p[0] for p in pairs])
        pj = np.array([p[1] for p in pairs])
        r = (3 * pi[:, None, None] + np.arange(3)[None, :, None]) + 0 * np.arange(3)[None, None, :]
        c = (3 * pj[:, None, None] + np.arange(3)[None, None, :]) + 0 * np.arange(3)[None, :, None]
        self._pattern = (r.ravel(), c.ravel(), pi, pj)

    # --- amplitudes and deck motion ------------------------------------------------------------------
    def deck_motion(self, x_red: np.ndarray) -> np.ndarray:
        """(n_deck, 3) deck aerodynamic motions (h, p, alpha) of a reduced DOF vector (complex ok)."""
        return (self.St @ x_red).reshape(self.n_deck, 3)

    # --- matrices ------------------------------------------------------------------------------------
    def node_blocks(self, Q: np.ndarray) -> np.ndarray:
        """Complex blocks of the deck matrix, without q: (n_pairs, 3, 3), in the pattern's order.

        ``Q`` is (n_deck, 3, 3) or (1, 3, 3) (uniform)."""
        Q = np.broadcast_to(Q, (self.n_deck, 3, 3)) * self.scale
        if self.formulation == "lumped":
            return self.tributary[:, None, None] * Q
        n = self.n_deck
        Le = self.segment[:, None, None]
        diag = np.zeros((n, 3, 3), dtype=complex)
        diag[:-1] += Le / 12 * (3 * Q[:-1] + Q[1:])
        diag[1:] += Le / 12 * (Q[:-1] + 3 * Q[1:])
        off = Le / 12 * (Q[:-1] + Q[1:])
        return np.concatenate([diag, off, off])

    def deck_matrix(self, Q: np.ndarray, U: float) -> sp.csr_matrix:
        """Complex W_deck (3 n_deck square): deck forces = W_deck @ deck motions (harmonic)."""
        q = 0.5 * self.rho * U * U
        r, c, _, _ = self._pattern
        blocks = q * self.node_blocks(Q)
        return sp.csr_matrix((blocks.ravel(), (r, c)), shape=(3 * self.n_deck, 3 * self.n_deck))

    def reduced_matrices(self, Q: np.ndarray, U: float, omega: float) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """(K_se, C_se) in the reduced DOFs (real sparse): F_se = K_se X + C_se X' for harmonic motion
        at ``omega`` (Eq. 7)."""
        W = self.deck_matrix(Q, U)
        Wr = (self.S @ W @ self.St).tocsr()
        return Wr.real.tocsr(), (Wr.imag / omega).tocsr()

    def projected_matrix(self, Q: np.ndarray, U: float, Phi_deck: np.ndarray) -> np.ndarray:
        """Complex generalised aerodynamic matrix Phi^T W Phi (N x N) for deck motions of the modes
        ``Phi_deck`` (3 n_deck, N)."""
        q = 0.5 * self.rho * U * U
        blocks = q * self.node_blocks(Q)
        _, _, pi, pj = self._pattern
        Pd = Phi_deck.reshape(self.n_deck, 3, -1)
        # sum over pairs of Pd[i]^T B Pd[j]
        return np.einsum("pan,pab,pbm->nm", Pd[pi], blocks, Pd[pj], optimize=True)

    # --- span-wise amplitude (Eqs. 10-12, 16) --------------------------------------------------------
    def amplitude_shape(self, x_red: np.ndarray, dof: str = "alpha") -> np.ndarray:
        """|r_0(x)| of the amplitude dof along the deck (n_deck,), from a complex mode (Eq. 11 / 2)."""
        return np.abs(self.deck_motion(x_red)[:, AMPLITUDE_COMPONENT[dof]])
