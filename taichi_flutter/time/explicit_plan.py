"""What the explicit solver's program is built from: the host arrays of one model, geometry and initial
state (:class:`ExplicitPlan`, made by :func:`explicit_plan`). The program
(:class:`~taichi_flutter.time.explicit_kernels.ExplicitProgram`) copies them into its device fields; the
plug-ins' ``validate(plan)`` reads them (``minv``). Node arrays are indexed by model node, SI units."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..conventions import DOF_NAMES
from ..fem import rotations
from ..fem.geometry import Geometry

#: node kinds of :attr:`ExplicitPlan.kind`
BODY, CONSTRAINED, SLAVE, TRANSLATIONS_ONLY = 0, 1, 2, 3


@dataclass(frozen=True, eq=False)
class CorotationalPlan:
    """Element data of a large-deformation program (E beams, T trusses).

    b_nodes : (E, 2) int end nodes; b_d0 : (E, 3) m reference chord; b_frame : (E, 3, 3) reference local
    frames; b_props : (E, 5) length m, EA N, GJ N m^2, EIy N m^2, EIz N m^2.
    t_nodes : (T, 2) int; t_d0 : (T, 3) m; t_props : (T, 3) EA N, unstressed length m, tension only (0/1).
    ib_ptr, ib : (N + 1,), (2 E,) element ends (2 e + side) at each node, CSR by node; it_ptr, it: trusses.
    """

    b_nodes: np.ndarray
    b_d0: np.ndarray
    b_frame: np.ndarray
    b_props: np.ndarray
    t_nodes: np.ndarray
    t_d0: np.ndarray
    t_props: np.ndarray
    ib_ptr: np.ndarray
    ib: np.ndarray
    it_ptr: np.ndarray
    it: np.ndarray


@dataclass(frozen=True, eq=False)
class ConstantStiffnessPlan:
    """The constant stiffness of a ``linear`` / ``stress-stiffening`` program.

    kb_ptr, kb_col, kb_val : (N + 1,), (nnzb,), (nnzb, 6, 6) the reduced stiffness (N/m, N/rad, N m/rad) as
    6 x 6 node blocks, block CSR by node (independent DOFs placed at their nodes' DOFs, zeros elsewhere);
    f0 : (N, 6) N, N m internal force at the initial state, reduced and placed alike;
    K_red : (n_free, n_free) sparse reduced stiffness; T0 : (6 N, n_free) sparse constraint map about the
    initial state.
    """

    kb_ptr: np.ndarray
    kb_col: np.ndarray
    kb_val: np.ndarray
    f0: np.ndarray
    K_red: sp.csr_matrix
    T0: sp.csr_matrix


@dataclass(frozen=True, eq=False)
class ExplicitPlan:
    """The host arrays of one explicit program (N nodes).

    kind : (N,) int32 node kind: BODY (rotations integrated), CONSTRAINED (fixed DOFs or inactive
        rotations), SLAVE (rigid-link slave), TRANSLATIONS_ONLY (cable nodes without rotations);
    free : (N, 6) bool DOFs that move (not fixed; no rotations at rotation-inactive nodes);
    m6 : (N, 6, 6) rigid-cluster mass about each node (kg, kg m, kg m^2 blocks; the energy account's
        kinetic energy);
    minv : (N, 6, 6) inverse rigid-cluster mass on the free DOFs (1/kg, 1/(kg m^2) blocks), zero elsewhere;
    sl_ptr, sl_idx : (N + 1,), (n_slaves,) int the rigid-link slaves of each master, CSR by node;
    r0 : (N, 3) m offset of each slave from its master at the reference geometry (zero elsewhere);
    u0 : (N, 3) m, th0 : (N, 3) rad (rotation vectors), R0 : (N, 3, 3) the initial state;
    spring : (N, 6) N/m, N m/rad nodal springs;
    fdead : (N, 6) N, N m the dead load (constant stiffness: reduced and placed as ``f0``);
    corotational : the element data (large deformation), else None;
    constant : the constant stiffness (linear, stress stiffening) or, in large deformation with the
        stiffness damping on the initial tangent, that tangent (its ``f0`` unused); else None.
    """

    N: int
    kind: np.ndarray
    free: np.ndarray
    m6: np.ndarray
    minv: np.ndarray
    sl_ptr: np.ndarray
    sl_idx: np.ndarray
    r0: np.ndarray
    u0: np.ndarray
    th0: np.ndarray
    R0: np.ndarray
    spring: np.ndarray
    fdead: np.ndarray
    corotational: CorotationalPlan | None = None
    constant: ConstantStiffnessPlan | None = None


def mass_blocks(system):
    """(N, 6, 6) per node: the rigid-cluster mass about the node in the reference frame (its slaves' masses
    carried)."""
    model, mass, dm = system.model, system.mass, system.dofs
    N = model.n_nodes
    M6 = np.zeros((N, 6, 6))
    M6[:, [0, 1, 2], [0, 1, 2]] = mass.translational
    M6[:, 3:, 3:] = mass.rotational
    for s, m in zip(dm.slaves, dm.masters):
        r = model.coords[s] - model.coords[m]
        Ms = np.diag(mass.translational[s])
        S = rotations.np_skew(r)
        M6[m, :3, :3] += Ms
        M6[m, :3, 3:] += -Ms @ S
        M6[m, 3:, :3] += S @ Ms
        M6[m, 3:, 3:] += mass.rotational[s] - S @ Ms @ S
    return M6


def node_kinds(system, plugin_nodes) -> np.ndarray:
    """(N,) the :attr:`ExplicitPlan.kind` of each node (``plugin_nodes``: nodes a plug-in loads keep their
    rotations)."""
    model, dm = system.model, system.dofs
    N = model.n_nodes
    kind = np.full(N, BODY, np.int32)
    kind[model.fixed.any(axis=1) | dm.rotation_inactive] = CONSTRAINED
    has_slaves = np.zeros(N, bool)
    has_slaves[dm.masters] = True
    loaded = np.zeros(N, bool)
    loaded[np.asarray(plugin_nodes, dtype=np.int64)] = True
    kind[dm.rotation_inactive & ~has_slaves & ~loaded] = TRANSLATIONS_ONLY
    kind[dm.slaves] = SLAVE
    return kind


def inverse_masses(model, kind, free, M6) -> np.ndarray:
    """(N, 6, 6) the inverse of each non-slave node's cluster mass on its free DOFs; ValueError naming the
    node where a free DOF has no mass."""
    minv = np.zeros((model.n_nodes, 6, 6))
    for n in np.flatnonzero(kind != SLAVE):
        f = np.flatnonzero(free[n])
        if kind[n] == TRANSLATIONS_ONLY and np.abs(M6[n][:3, :3] - np.diag(np.diag(M6[n][:3, :3]))).max() > 0:
            raise AssertionError("translation-only node with a non-diagonal mass")
        if len(f) == 0:
            continue
        sub = M6[n][np.ix_(f, f)]
        w = np.linalg.eigvalsh(0.5 * (sub + sub.T))
        if w.min() <= 1e-12 * max(w.max(), 1e-300):
            names = ", ".join(DOF_NAMES[d] for d in f)
            raise ValueError(f"{model.source or model.name}: node {int(model.node_ids[n])} has no mass on some of "
                             f"its free DOFs ({names}): the explicit solver needs mass on every free DOF")
        minv[n][np.ix_(f, f)] = np.linalg.inv(sub)
    return minv


def _node_ends(conn: np.ndarray, N: int):
    """(ptr (N + 1,), ends) the element ends (2 e + side) at each node of connectivity ``conn`` (E, 2), CSR."""
    ends = np.stack([np.arange(len(conn)) * 2, np.arange(len(conn)) * 2 + 1], axis=1).reshape(-1)
    nodes_of_end = conn.reshape(-1)
    o = np.argsort(nodes_of_end, kind="stable")
    ptr = np.zeros(N + 1, np.int64)
    np.add.at(ptr, nodes_of_end + 1, 1)
    return np.cumsum(ptr), ends[o]


def corotational_plan(model) -> CorotationalPlan:
    """The element data of a large-deformation program."""
    X, N = model.coords, model.n_nodes
    bn = model.beams.nodes.astype(np.int64)
    tn = model.trusses.nodes.astype(np.int64)
    bp = model.beam_properties()
    tr = model.trusses
    ib_ptr, ib = _node_ends(bn, N)
    it_ptr, it = _node_ends(tn, N)
    return CorotationalPlan(
        b_nodes=bn, b_d0=X[bn[:, 1]] - X[bn[:, 0]] if len(bn) else np.zeros((0, 3)),
        b_frame=model.beam_frames(),
        b_props=np.stack([model.beam_lengths(), bp["EA"], bp["GJ"], bp["EIy"], bp["EIz"]], axis=1)
        if len(bn) else np.zeros((0, 5)),
        t_nodes=tn, t_d0=X[tn[:, 1]] - X[tn[:, 0]] if len(tn) else np.zeros((0, 3)),
        t_props=np.stack([tr.E * tr.A, tr.unstressed_length, tr.tension_only.astype(float)], axis=1)
        if len(tn) else np.zeros((0, 3)),
        ib_ptr=ib_ptr, ib=ib, it_ptr=it_ptr, it=it)


def constant_stiffness_plan(system, state0, geometry: Geometry, f_dead) -> tuple[ConstantStiffnessPlan, np.ndarray]:
    """(the constant stiffness of a linear / stress-stiffening program about ``state0``, the dead load
    reduced and placed at the nodes (N, 6))."""
    dm, N = system.dofs, system.model.n_nodes
    T0 = dm.transformation(state0)
    K = system.initial_tangent(state0, geometry, f_ext=f_dead)
    ev = system.evaluate(state0, tangent=False)
    P = sp.csr_matrix((np.ones(dm.n_free), (dm.free_full, np.arange(dm.n_free))), shape=(6 * N, dm.n_free))
    Kn = sp.bsr_matrix((P @ K @ P.T).tocsr(), blocksize=(6, 6))
    Kn.sort_indices()
    plan = ConstantStiffnessPlan(kb_ptr=Kn.indptr.astype(np.int64), kb_col=Kn.indices.astype(np.int64),
                                 kb_val=np.ascontiguousarray(Kn.data), f0=(P @ (T0.T @ ev.f_int)).reshape(N, 6),
                                 K_red=K, T0=T0)
    return plan, (P @ (T0.T @ f_dead)).reshape(N, 6)


def explicit_plan(system, state0, geometry: Geometry, f_dead: np.ndarray, plugin_nodes,
                  initial_tangent: bool = False) -> ExplicitPlan:
    """The plan of a program of ``system`` in ``geometry`` from ``state0`` (slaves placed), dead load
    ``f_dead`` (6 N,), the nodes the plug-ins load ``plugin_nodes``; ``initial_tangent``: large deformation
    also gets the tangent at ``state0`` (the stress-stiffening one) for its stiffness damping."""
    model, dm = system.model, system.dofs
    N, X = model.n_nodes, model.coords
    kind = node_kinds(system, plugin_nodes)
    free = ~model.fixed.copy()
    free[dm.rotation_inactive, 3:] = False
    M6 = mass_blocks(system)
    sl_ptr = np.zeros(N + 1, np.int64)
    order = np.argsort(dm.masters, kind="stable")
    np.add.at(sl_ptr, dm.masters + 1, 1)
    r0 = np.zeros((N, 3))
    r0[dm.slaves] = X[dm.slaves] - X[dm.masters]
    corotational = constant = None
    if geometry.constant_stiffness:
        constant, fdead = constant_stiffness_plan(system, state0, geometry, f_dead)
    else:
        corotational, fdead = corotational_plan(model), f_dead.reshape(N, 6).copy()
        if initial_tangent:
            constant = constant_stiffness_plan(system, state0, Geometry.STRESS_STIFFENING, f_dead)[0]
    return ExplicitPlan(N=N, kind=kind, free=free, m6=M6, minv=inverse_masses(model, kind, free, M6),
                        sl_ptr=np.cumsum(sl_ptr),
                        sl_idx=dm.slaves[order], r0=r0, u0=state0.u.copy(),
                        th0=rotations.np_log_so3(state0.R), R0=state0.R.copy(), spring=model.springs.copy(),
                        fdead=fdead, corotational=corotational, constant=constant)
