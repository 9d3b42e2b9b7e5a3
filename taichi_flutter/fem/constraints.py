"""Supports and rigid links as kinematic constraints: the map between the independent (reduced) DOFs
and all nodal DOFs.

Independent DOFs are the six DOFs of every node that is not a rigid-link slave, less the fixed ones and
less the rotations of nodes that nothing can turn (nodes carrying only trusses and cables: no beam, no
link, no rotational spring or inertia), which would otherwise be zero-stiffness, zero-mass DOFs.
A slave node moves rigidly with its master: ``x_s = x_m + R_m (X_s - X_m)`` and ``R_s = R_m`` (exact,
for any rotation). Linearised about the current state, an increment is
``du_s = du_m + dw_m x r`` with ``r = x_s - x_m`` and ``dw_s = dw_m`` (spins), i.e. ``dq_full = T dq_red``.
Rigid links are constraints, not stiff beams: stiff fake beams would wreck the explicit time step.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from taichi_flutter.conventions import DOF_NAMES
from taichi_flutter.fem import rotations
from taichi_flutter.fem.state import StructuralState


def skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrices."""
    return rotations.np_skew(v)


class DofMap:
    """Numbering of the independent DOFs of a model, and the constraint transformation.

    Attributes
    ----------
    n_full : int            6 N
    n_free : int            number of independent DOFs
    free_index : (N, 6) int index of each nodal DOF among the independent DOFs; -1 fixed, -2 slave
    master_of : (N,) int    master node of each slave, -1 elsewhere
    free_full : (n_free,) int  full DOF index (6 node + dof) of each independent DOF
    """

    def __init__(self, model):
        self.model = model
        n = model.n_nodes
        self.n_full = 6 * n
        self.master_of = -np.ones(n, dtype=np.int64)
        self.master_of[model.rigid_links.slave] = model.rigid_links.master
        is_slave = self.master_of >= 0
        turns = np.zeros(n, dtype=bool)
        turns[model.beams.nodes.ravel()] = True
        turns[model.rigid_links.master] = True
        turns |= (model.springs[:, 3:] != 0).any(axis=1) | (model.nodal_mass[:, 3:] != 0).any(axis=1)
        self.rotation_inactive = ~turns & ~is_slave
        free = ~model.fixed & ~is_slave[:, None]
        free[self.rotation_inactive, 3:] = False
        self.free_index = -np.ones((n, 6), dtype=np.int64)
        self.free_index[is_slave] = -2
        self.free_index[free] = np.arange(int(free.sum()))
        self.n_free = int(free.sum())
        self.slaves = np.flatnonzero(is_slave)
        self.masters = self.master_of[self.slaves]
        self.free_full = np.flatnonzero(free.ravel())
        self._link_offset0 = model.coords[self.slaves] - model.coords[self.masters]

    def describe(self, reduced_index: int) -> str:
        """'node 12 uz' for an independent DOF index."""
        full = int(self.free_full[reduced_index])
        return f"node {int(self.model.node_ids[full // 6])} {DOF_NAMES[full % 6]}"

    def transformation(self, state: StructuralState) -> sp.csr_matrix:
        """Sparse T (n_full, n_free) with dq_full = T dq_red about ``state``."""
        rows = [self.free_full]
        cols = [np.arange(self.n_free)]
        vals = [np.ones(self.n_free)]
        if len(self.slaves):
            x = self.model.coords + state.u
            r = x[self.slaves] - x[self.masters]
            for d in range(6):  # slave DOF d = master DOF d (translations and spins)
                mcol = self.free_index[self.masters, d]
                keep = mcol >= 0
                rows.append(6 * self.slaves[keep] + d)
                cols.append(mcol[keep])
                vals.append(np.ones(int(keep.sum())))
            # du_s += dw_m x r = -[r]x dw_m
            neg_skew_r = -skew(r)
            for a in range(3):
                for b in range(3):
                    mcol = self.free_index[self.masters, 3 + b]
                    keep = (mcol >= 0) & (neg_skew_r[:, a, b] != 0.0)
                    rows.append(6 * self.slaves[keep] + a)
                    cols.append(mcol[keep])
                    vals.append(neg_skew_r[keep, a, b])
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(self.n_full, self.n_free)
        )

    def link_geometric_stiffness(self, state: StructuralState, f_full: np.ndarray) -> sp.csr_matrix:
        """Reduced stiffness from the rotation of rigid-link offsets under the slave forces.

        The master carries ``r x F_s`` (F_s the internal force at the slave); with ``r`` turning with
        the master (``dr = dw_m x r``) this gives ``d(r x F_s) = [F_s]x [r]x dw_m``.
        """
        if len(self.slaves) == 0:
            return sp.csr_matrix((self.n_free, self.n_free))
        x = self.model.coords + state.u
        r = x[self.slaves] - x[self.masters]
        F = f_full.reshape(-1, 6)[self.slaves, :3]
        blocks = skew(F) @ skew(r)
        rows, cols, vals = [], [], []
        for a in range(3):
            ra = self.free_index[self.masters, 3 + a]
            for b in range(3):
                cb = self.free_index[self.masters, 3 + b]
                keep = (ra >= 0) & (cb >= 0)
                rows.append(ra[keep]), cols.append(cb[keep]), vals.append(blocks[keep, a, b])
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(self.n_free, self.n_free)
        )

    def expand(self, dq_red: np.ndarray) -> np.ndarray:
        """(n_free,) -> (N, 6) with zeros at fixed and slave DOFs."""
        out = np.zeros(self.n_full)
        out[self.free_full] = dq_red
        return out.reshape(-1, 6)

    def restrict(self, v_full: np.ndarray) -> np.ndarray:
        """(N, 6) or (6N,) -> (n_free,) picking the independent DOFs (no constraint transfer)."""
        return np.asarray(v_full).reshape(-1)[self.free_full]

    def apply_increment(self, state: StructuralState, dq_red: np.ndarray) -> StructuralState:
        """New state after an increment of the independent DOFs: translations added, rotations updated
        multiplicatively (R <- exp([dw]x) R), slaves placed exactly from their masters."""
        d = self.expand(dq_red)
        new = StructuralState(state.u + d[:, :3], rotations.np_exp_so3(d[:, 3:]) @ state.R)
        self.place_slaves(new)
        return new

    def place_slaves(self, state: StructuralState) -> None:
        """Set slave nodes from their masters (in place): x_s = x_m + R_m r0, R_s = R_m."""
        if len(self.slaves) == 0:
            return
        Rm = state.R[self.masters]
        xm = self.model.coords[self.masters] + state.u[self.masters]
        xs = xm + np.einsum("kij,kj->ki", Rm, self._link_offset0)
        state.u[self.slaves] = xs - self.model.coords[self.slaves]
        state.R[self.slaves] = Rm
