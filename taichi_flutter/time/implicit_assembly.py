"""The reduced matrices of a large-deformation implicit step in one fixed sparse pattern
(:class:`FixedPattern`), and the sparse LU that reuses its ordering (:class:`OrderedLU`).

This is a second path to the matrices that ``StructuralSystem.evaluate`` and ``DofMap`` build with SciPy
sparse products (``T^T K T``, the mass ``T^T M(R) T``, the rigid-link terms): the same element
contributions, summed straight into the data array of a pattern fixed for the whole run, so that a
Newton iteration does no sparse products or sums and the LU keeps its fill-reducing ordering. The two
paths agree to round-off (tests/time/test_implicit_vs_explicit.py); the speed-up is why the second
path exists (docs/implicit-solver.md).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from taichi_flutter.fem import rotations
from taichi_flutter.fem.state import StructuralState


def combine_external(mats, c1, c2, n_full):
    """``K + c2 C + c1 M`` of an external tangent ``(K, C, M)`` (None entries skipped), full DOFs."""
    A = sp.csr_matrix((n_full, n_full))
    for m, c in zip(mats, (1.0, c2, c1)):
        if m is not None:
            A = A + c * m
    return A


def matrix_signature(mats):
    """Copies of the structure and values of an external tangent ``(K, C, M)`` (None entries kept)."""
    out = []
    for m in mats:
        if m is None:
            out.append(None)
            continue
        m = m if sp.isspmatrix_csr(m) or isinstance(m, sp.csr_array) else sp.csr_matrix(m)
        out.append((m.shape, m.indptr.copy(), m.indices.copy(), m.data.copy()))
    return out


def same_signature(a, b) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if x is None or y is None:
            if x is not y:
                return False
            continue
        if x[0] != y[0] or not all(np.array_equal(u, v) for u, v in zip(x[1:], y[1:])):
            return False
    return True


def bincount(slots, weights, n):
    """Sums of ``weights`` per slot, float64 also when there are none (np.bincount then gives int64)."""
    return np.bincount(slots, weights=weights, minlength=n).astype(np.float64, copy=False)


class FixedPattern:
    """Every reduced matrix of a large-deformation step in one fixed CSR pattern, assembled straight into
    its data array: the consistent tangent ``T^T K T`` plus the rigid-link term, the mass ``T^T M(R) T``,
    Rayleigh damping, the Newton matrix (``A P``, gyroscopic and centripetal blocks). Same matrices as the
    SciPy products of ``StructuralSystem.evaluate`` / ``DofMap`` (to round-off), without assembled full-DOF
    matrices, sparse products or sparse sums, and with one pattern for the whole run (the ordered LU then
    reuses its ordering).

    ``T`` (``fem/constraints.py``) maps independent DOFs to all nodal DOFs: a free DOF's row holds one 1, a
    slave's rotation row a 1 at its master's rotation, a slave's translation row a 1 at its master's
    translation and the two off-diagonal entries of ``-[r]x`` at its master's rotations. Its pattern does
    not change with the state, only the arms ``r`` do; so every entry of every element matrix (spring,
    nodal mass block) reaches a fixed list of reduced entries through at most 3 x 3 products
    ``T[i, I] K_e[p, q] T[j, J]``: the lists, the values each product needs and the target slots are built
    once, an evaluation is one gather-multiply and one ``np.bincount``. The pattern is the union of the
    dense blocks ``free DOFs(p) x free DOFs(q)`` of every pair of (owner) nodes coupled by an element, a
    mass or a link: every block operation of the Newton matrix stays inside it. Measured on paper_1650m:
    the tangent in 1.6 ms against 8.3 ms for assembly + ``T^T K T`` + link term through SciPy
    (small_suspension 0.33 against 2.4 ms).
    """

    def __init__(self, solver: "ImplicitSolver"):
        system = solver.system
        model, dofs = system.model, system.dofs
        self.system, self.dofs = system, dofs
        n, nf = model.n_nodes, dofs.n_free
        fi = dofs.free_index
        sl, ms = dofs.slaves, dofs.masters
        self.n_free = nf
        # T's entries per full DOF row: column (-1 none) and the index of the value in
        # tv = [1, -[r_0]x (9 values, row-major), -[r_1]x, ...]
        cols = -np.ones((6 * n, 3), dtype=np.int64)
        src = np.zeros((6 * n, 3), dtype=np.int64)
        own = fi.reshape(-1)
        cols[own >= 0, 0] = own[own >= 0]
        for k, (si, mi) in enumerate(zip(sl, ms)):
            for d in range(6):
                i = 6 * si + d
                cols[i, 0] = fi[mi, d]
                if d < 3:
                    c = 1
                    for b in range(3):
                        if b != d:
                            cols[i, c] = fi[mi, 3 + b]
                            src[i, c] = 1 + 9 * k + 3 * d + b
                            c += 1
        # the pattern: dense blocks of coupled owner-node pairs
        owner = np.arange(n)
        owner[sl] = ms
        pairs = [np.stack([np.arange(n), np.arange(n)], 1)]
        for en in (model.beams.nodes, model.trusses.nodes):
            en = np.asarray(en, dtype=np.int64).reshape(-1, 2)
            if len(en):
                o = owner[en]
                pairs += [o, o[:, ::-1]]
        pairs = np.unique(np.concatenate(pairs), axis=0)
        node_dofs = [fi[i][fi[i] >= 0] for i in range(n)]
        I = np.concatenate([np.repeat(node_dofs[a], len(node_dofs[b])) for a, b in pairs] or [np.zeros(0, np.int64)])
        J = np.concatenate([np.tile(node_dofs[b], len(node_dofs[a])) for a, b in pairs] or [np.zeros(0, np.int64)])
        self.keys = np.unique(I.astype(np.int64) * nf + J.astype(np.int64))
        self.nnz = len(self.keys)
        rows = self.keys // nf
        self.row = rows
        self.col = self.keys % nf
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=nf))]).astype(np.int64)
        self.indices = self.col.astype(np.int64)

        def contributions(ri, ci):
            kidx, ta, tb, tgt = [], [], [], []
            for a in range(3):
                Ia = cols[ri, a]
                for b in range(3):
                    Jb = cols[ci, b]
                    keep = (Ia >= 0) & (Jb >= 0)
                    kidx.append(np.flatnonzero(keep))
                    ta.append(src[ri[keep], a])
                    tb.append(src[ci[keep], b])
                    tgt.append(self.slots(Ia[keep], Jb[keep]))
            return tuple(map(np.concatenate, (kidx, ta, tb, tgt)))

        asm = system.assembler
        bd, td = asm.beam_dofs, asm.truss_dofs
        self.springs = np.flatnonzero(system.spring_stiffness)
        ri = np.concatenate([np.repeat(bd, 12, axis=1).ravel(), np.repeat(td, 6, axis=1).ravel(), self.springs])
        ci = np.concatenate([np.tile(bd, (1, 12)).ravel(), np.tile(td, (1, 6)).ravel(), self.springs])
        self.k_contrib = contributions(ri.astype(np.int64), ci.astype(np.int64))
        # nodal mass blocks: translations (N, 3) diagonal, rotary tensors (N, 3, 3) of the nodes that have one
        m_nodes = np.flatnonzero(np.abs(solver.m_t).max(axis=1) > 0)
        j_nodes = solver.rotary_nodes
        self.m_nodes, self.j_nodes = m_nodes, j_nodes
        mr = np.concatenate([6 * m_nodes[:, None] + np.arange(3)]).ravel() if len(m_nodes) else np.zeros(0, np.int64)
        jr = (6 * j_nodes[:, None, None] + 3 + np.arange(3)[None, :, None] + 0 * np.arange(3)[None, None, :]).ravel()
        jc = (6 * j_nodes[:, None, None] + 3 + 0 * np.arange(3)[None, :, None] + np.arange(3)[None, None, :]).ravel()
        self.m_contrib = contributions(np.concatenate([mr, jr]).astype(np.int64),
                                       np.concatenate([mr, jc]).astype(np.int64))
        # rigid-link term: the masters' rotation blocks
        lr = np.stack([fi[ms, 3 + a] for a in range(3) for b in range(3)], axis=1).reshape(-1, 9)
        lc = np.stack([fi[ms, 3 + b] for a in range(3) for b in range(3)], axis=1).reshape(-1, 9)
        self.link_keep = (lr >= 0) & (lc >= 0)
        self.link_slot = self.slots(lr[self.link_keep], lc[self.link_keep])
        # d theta / d spin on the rotation columns: for each entry in a rotation column of an independent
        # node, the slots of the same row at that node's three rotation columns (nnz: a zero dummy)
        own_rot = fi[:, 3:]
        col_node = -np.ones(nf, dtype=np.int64)
        col_comp = np.zeros(nf, dtype=np.int64)
        for c in range(3):
            ok = own_rot[:, c] >= 0
            col_node[own_rot[ok, c]] = np.flatnonzero(ok)
            col_comp[own_rot[ok, c]] = c
        e_rot = np.flatnonzero(col_node[self.col] >= 0)
        self.p_entries = e_rot
        self.p_node = col_node[self.col[e_rot]]
        self.p_comp = col_comp[self.col[e_rot]]
        trip = np.full((len(e_rot), 3), self.nnz, dtype=np.int64)
        for c in range(3):
            cc = own_rot[self.p_node, c]
            ok = cc >= 0
            trip[ok, c] = self.slots(self.row[e_rot][ok], cc[ok])
        self.p_trip = trip
        self.own_rot = own_rot
        # T itself in a fixed pattern (entries of zero arm components kept)
        self.t_cols, self.t_srcs = cols, src
        keep = cols >= 0
        self.t_indptr = np.concatenate([[0], np.cumsum(keep.sum(axis=1))]).astype(np.int64)
        self.t_indices = cols[keep].astype(np.int64)
        self.t_src = src[keep]

    def slots(self, I, J, missing_ok=False):
        """Data slots of entries (I, J) (arrays); -1 where absent if ``missing_ok``, else an error."""
        key = np.asarray(I, dtype=np.int64) * self.n_free + np.asarray(J, dtype=np.int64)
        pos = np.searchsorted(self.keys, key)
        pos = np.minimum(pos, max(self.nnz - 1, 0))
        hit = self.keys[pos] == key if self.nnz else np.zeros(len(key), dtype=bool)
        if not missing_ok and not np.all(hit):
            raise RuntimeError("fixed pattern: an entry outside the coupled-node blocks")
        return np.where(hit, pos, -1)

    def transformation(self, state) -> sp.csr_matrix:
        """``DofMap.transformation(state)`` (same values; the entries of zero arm components kept)."""
        tv, _ = self._tv(self.system.model.coords + state.u)
        return sp.csr_matrix((tv[self.t_src], self.t_indices, self.t_indptr), shape=(6 * len(state.u), self.n_free))

    def matrix(self, data) -> sp.csr_matrix:
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n_free, self.n_free))

    def data_of(self, M) -> np.ndarray:
        """Data array of a reduced matrix in this pattern (M's entries must lie inside it)."""
        M = M.tocsr()
        if M.nnz == self.nnz and np.array_equal(M.indptr, self.indptr) and np.array_equal(M.indices, self.indices):
            return M.data
        C = M.tocoo()
        out = np.zeros(self.nnz)
        np.add.at(out, self.slots(C.row, C.col), C.data)
        return out

    def reduce_full(self, A_full, state):
        """Data of ``T^T A T`` for a full-DOF sparse ``A`` (an external tangent), or None where an entry
        falls outside the pattern (then reduce with SciPy)."""
        C = sp.coo_matrix(A_full)
        if C.nnz == 0:
            return np.zeros(self.nnz)
        tv, _ = self._tv(self.system.model.coords + state.u)
        rows, cols_ = C.row.astype(np.int64), C.col.astype(np.int64)
        I, J, w = [], [], []
        for a in range(3):
            Ia = self.t_cols[rows, a]
            for b in range(3):
                Jb = self.t_cols[cols_, b]
                keep = (Ia >= 0) & (Jb >= 0)
                I.append(Ia[keep])
                J.append(Jb[keep])
                w.append(C.data[keep] * tv[self.t_srcs[rows[keep], a]] * tv[self.t_srcs[cols_[keep], b]])
        slots = self.slots(np.concatenate(I), np.concatenate(J), missing_ok=True)
        if np.any(slots < 0):
            return None
        return bincount(slots, np.concatenate(w), self.nnz)

    def _tv(self, x):
        sl, ms = self.dofs.slaves, self.dofs.masters
        tv = np.ones(1 + 9 * len(sl))
        r = None
        if len(sl):
            r = x[sl] - x[ms]
            tv[1:] = (-rotations.np_skew(r)).reshape(-1)
        return tv, r

    def _reduce(self, contrib, flat, tv):
        kidx, ta, tb, tgt = contrib
        return bincount(tgt, flat[kidx] * tv[ta] * tv[tb], self.nnz)

    def link(self, state, f_full, x=None, r=None) -> np.ndarray:
        """Data of ``DofMap.link_geometric_stiffness(state, f_full)``."""
        sl, ms = self.dofs.slaves, self.dofs.masters
        if len(sl) == 0:
            return np.zeros(self.nnz)
        if r is None:
            x = self.system.model.coords + state.u if x is None else x
            r = x[sl] - x[ms]
        F = np.asarray(f_full).reshape(-1, 6)[sl, :3]
        blocks = (rotations.np_skew(F) @ rotations.np_skew(r)).reshape(len(sl), 9)
        return bincount(self.link_slot, blocks[self.link_keep], self.nnz)

    def evaluate(self, state: StructuralState, tangent: bool = True):
        """(f_int full (6N,), data of the reduced tangent incl. the rigid-link term of f_int, or None): what
        ``StructuralSystem.evaluate(state, tangent)`` gives, from the same element kernels."""
        sys_ = self.system
        x = sys_.model.coords + state.u
        ev = sys_.elements.evaluate(x, state.R, tangent=tangent, geometric=True)
        f = sys_.assembler.vector(ev.beam_force, ev.truss_force)
        f += sys_.spring_force(state)
        if not tangent:
            return f, None
        flat = np.concatenate([np.asarray(ev.beam_tangent).reshape(-1), np.asarray(ev.truss_tangent).reshape(-1),
                               sys_.spring_stiffness[self.springs]])
        tv, r = self._tv(x)
        data = self._reduce(self.k_contrib, flat, tv)
        if r is not None:
            data += self.link(state, f, r=r)
        return f, data

    def mass(self, solver, state) -> np.ndarray:
        """Data of ``T^T M(R) T`` at ``state`` (rotary tensors R J0 R^T)."""
        x = self.system.model.coords + state.u
        tv, _ = self._tv(x)
        J = solver.rotary_tensors(state.R[self.j_nodes], self.j_nodes)
        flat = np.concatenate([solver.m_t[self.m_nodes].reshape(-1), J.reshape(-1)])
        return self._reduce(self.m_contrib, flat, tv)

    def times_theta_jacobian(self, A, theta_full) -> np.ndarray:
        """Data of ``A P``, ``P = d theta / d spin = J_l(theta)^-1`` on each independent node's rotation
        columns (partly fixed rotations: the free components only); A itself where every |theta| < 1e-7."""
        nodes = np.flatnonzero((self.own_rot >= 0).any(axis=1))
        if len(nodes) == 0 or np.abs(theta_full[nodes]).max() < 1e-7:
            return A
        Jinv = np.zeros((len(theta_full), 3, 3))
        Jinv[nodes] = rotations.np_left_jacobian_inv(theta_full[nodes])
        Aext = np.append(A, 0.0)
        W = Jinv[self.p_node, :, self.p_comp]  # (n_entries, 3): column comp of each node's J_l^-1
        out = A.copy()
        out[self.p_entries] = np.einsum("ec,ec->e", Aext[self.p_trip], W)
        return out


class OrderedLU:
    """Sparse LU of matrices that keep one sparsity pattern (the Newton matrices of a run): the
    fill-reducing ordering is computed once per pattern and applied symmetrically, and SuperLU then
    factors with its natural order and diagonal pivots preferred (``SymmetricMode``, threshold
    ``PIVOT_THRESHOLD``: a diagonal pivot is kept unless it is below that fraction of its column).

    Why: SciPy's default (COLAMD column ordering, partial pivoting) re-orders every matrix and pivots off
    the diagonal; the Newton matrices here are structurally symmetric and diagonally strong (the inertia
    term c1 M), for which a symmetric minimum-degree ordering (``MMD_AT_PLUS_A``) gives ~25 % less fill.
    Measured on paper_1650m (3372 DOFs): 5-6 ms per factorisation against 15-17 ms (2-core box, load ~4);
    solutions agree with the default LU to ~3e-15 (relative). A matrix whose factorisation this way shows
    a (near-)zero pivot is factored again the default way before being declared singular.
    """

    PIVOT_THRESHOLD = 0.01
    MAX_PATTERNS = 8

    def __init__(self):
        self._patterns: list = []  # [(indptr, indices, perm, indptr_p, indices_p, data_map)]

    def _pattern(self, S: sp.csc_matrix):
        for entry in self._patterns:
            if (entry[0].shape == S.indptr.shape and entry[1].shape == S.indices.shape
                    and np.array_equal(entry[0], S.indptr) and np.array_equal(entry[1], S.indices)):
                return entry
        lu0 = spla.splu(S, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=self.PIVOT_THRESHOLD,
                        options=dict(SymmetricMode=True))
        q = np.empty_like(lu0.perm_c)
        q[lu0.perm_c] = np.arange(len(q))  # new position k holds old index q[k]
        # permute a matrix of entry numbers (1-based: no entry is zero) to get the data map of the pattern
        idx = sp.csc_matrix((np.arange(1, S.nnz + 1, dtype=np.float64), S.indices.copy(), S.indptr.copy()),
                            shape=S.shape)
        Sp = idx[:, q][q, :].tocsc()
        Sp.sort_indices()
        if Sp.nnz != S.nnz:  # pragma: no cover - SciPy dropped or merged entries
            raise RuntimeError("ordered LU: permuting the pattern changed its number of entries")
        entry = (S.indptr.copy(), S.indices.copy(), q, Sp.indptr.copy(), Sp.indices.copy(),
                 Sp.data.astype(np.int64) - 1)
        self._patterns = ([entry] + self._patterns)[: self.MAX_PATTERNS]
        return entry

    def factor(self, S):
        S = S.tocsc()
        if not S.has_sorted_indices:
            S = S.sorted_indices()
        _, _, q, indptr_p, indices_p, data_map = self._pattern(S)
        Sp = sp.csc_matrix((S.data[data_map], indices_p, indptr_p), shape=S.shape)
        try:
            lu = spla.splu(Sp, permc_spec="NATURAL", diag_pivot_thresh=self.PIVOT_THRESHOLD,
                           options=dict(SymmetricMode=True))
        except RuntimeError:
            return None
        diag = np.abs(lu.U.diagonal())
        if not np.all(np.isfinite(diag)) or diag.min() <= 1e-13 * diag.max():
            return None
        return PermutedSolve(lu, q)


class PermutedSolve:
    """``solve(b)`` of ``S x = b`` from the LU of ``S[q][:, q]``."""

    def __init__(self, lu, q):
        self.lu, self.q = lu, q

    def solve(self, b):
        x = np.empty(len(self.q))
        x[self.q] = self.lu.solve(np.asarray(b)[self.q])
        return x
