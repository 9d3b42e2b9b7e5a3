"""OpenSeesPy peer model of a :class:`~taichi_flutter.model.model.Model` (independent cross-check).

Builds the same structure in OpenSeesPy (``ops.model('basic', '-ndm', 3, '-ndf', 6)``) and runs
eigenvalue, static (Newton, load control) and explicit transient analyses on it. The mapping, the
prestress convention and what differs from our own model are in ``docs/opensees.md``.

``openseespy`` is imported lazily, so this module imports without it; every function that needs it
raises :class:`ImportError` with the reason (tests use ``pytest.importorskip``).

Tags are deterministic: node index ``i`` -> node tag ``i + 1``; ground nodes of springs follow
(``N + 1, ...``); element tags: beams ``1..nb``, trusses ``nb + 1..``, springs after. OpenSees writes its
messages to stderr (never to stdout); with ``quiet=True`` (default) they go to a log file instead and
the tail of that log is attached to the :class:`OpenSeesError` of a failed analysis.
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from taichi_flutter.conventions import GRAVITY, UZ
from taichi_flutter.model.model import Model

__all__ = [
    "OpenSeesError", "OpenSeesModel", "lumped_masses",
    "truss_material_parameters", "build", "eigen_frequencies", "static_solve", "explicit_transient", "timed",
]

_LOG = os.path.join(tempfile.gettempdir(), f"taichi_flutter_opensees_{os.getpid()}.log")


class OpenSeesError(RuntimeError):
    """An OpenSees command or analysis failed; the message carries the tail of OpenSees' log."""


def _ops():
    try:
        import openseespy.opensees as ops
    except Exception as exc:  # ImportError, or a missing libblas/liblapack (OSError)
        raise ImportError(f"openseespy is not importable ({exc}); install it with 'pip install openseespy' "
                          "and Debian's libblas3 liblapack3") from exc
    return ops


def _log_tail(n: int = 2000) -> str:
    try:
        with open(_LOG) as fh:
            return fh.read()[-n:].strip()
    except OSError:
        return ""


def _fail(what: str):
    tail = _log_tail()
    raise OpenSeesError(f"OpenSees: {what}" + (f"\n--- OpenSees log (tail) ---\n{tail}" if tail else ""))


# ------------------------------------------------------------------------------------------------------
# lumped masses (the package's rule)
# ------------------------------------------------------------------------------------------------------
def lumped_masses(model: Model) -> np.ndarray:
    """(N, 6) lumped nodal masses and inertias of the package (:func:`taichi_flutter.fem.mass.lumped_mass`,
    physical rotary inertia, without the explicit-time-step floor), diagonals of the rotary tensors
    (OpenSees nodal masses are diagonal; exact for members along global axes)."""
    from taichi_flutter.fem.mass import lumped_mass

    lm = lumped_mass(model, rotary_floor=False)
    return np.hstack([lm.translational, np.diagonal(lm.rotational, axis1=1, axis2=2)])


def truss_material_parameters(E, length, unstressed_length):
    """OpenSees material parameters for a truss of our law ``N = E A (l - L_u) / L_u``.

    OpenSees' trusses use the engineering strain on the reference chord L, ``eps = (l - L) / L``, and
    ``InitStrainMaterial`` adds its initial strain: ``N = E' A (eps + eps0)`` (positive eps0 = tension).
    With ``E' = E L / L_u`` and ``eps0 = 1 - L_u / L``: ``N = E A (L/L_u)((l - L)/L + (L - L_u)/L) =
    E A (l - L_u) / L_u`` for every l: the reference tension and the axial stiffness both match exactly.
    Returns ``(E', eps0)`` (arrays or floats).
    """
    E = np.asarray(E, dtype=float)
    L = np.asarray(length, dtype=float)
    Lu = np.asarray(unstressed_length, dtype=float)
    return E * L / Lu, 1.0 - Lu / L


# ------------------------------------------------------------------------------------------------------
# build
# ------------------------------------------------------------------------------------------------------
@dataclass
class OpenSeesModel:
    """What :func:`build` made: tag maps and the masses it gave OpenSees.

    ``node_tags[i]`` is the OpenSees tag of node index ``i``; ``masses`` (N, 6) the lumped nodal masses
    of the peer model (the package's lumping or the ``nodal_masses`` given); ``auto_fixed`` node indices whose
    rotations were fixed because nothing gives them stiffness (nodes touched only by trusses).
    """

    model: Model
    node_tags: np.ndarray
    beam_tags: np.ndarray
    truss_tags: np.ndarray
    spring_elements: list  # (node index, zeroLength tag, ground node tag)
    masses: np.ndarray
    auto_fixed: np.ndarray
    linear: bool
    notes: list = field(default_factory=list)

    def node_tag(self, i: int) -> int:
        return int(self.node_tags[i])

    def displacements(self) -> np.ndarray:
        """(N, 6) current nodal displacements (OpenSees nodal rotations: summed spins under Corotational)."""
        ops = _ops()
        return np.array([ops.nodeDisp(int(t)) for t in self.node_tags], dtype=float).reshape(-1, 6)

    def free_dof_count(self) -> int:
        m = self.model
        fixed = m.fixed.copy()
        fixed[self.auto_fixed, 3:] = True
        n = 6 * m.n_nodes - int(fixed.sum())
        return n - 6 * len(m.rigid_links)


def _has_rotational_stiffness(model: Model) -> np.ndarray:
    has = np.zeros(model.n_nodes, dtype=bool)
    has[model.beams.nodes.ravel()] = True
    has[model.rigid_links.master] = True
    has[model.rigid_links.slave] = True
    has |= (model.springs[:, 3:] != 0).any(axis=1)
    return has


def _as_nodal_masses(masses, notes: list) -> np.ndarray:
    """(N, 6) array, or an object with ``translational`` (N, 3) and ``rotational`` (N, 3, 3) (the
    package's ``LumpedMass``): its rotational tensors' diagonals are kept (OpenSees masses are diagonal)."""
    if hasattr(masses, "translational") and hasattr(masses, "rotational"):
        rot = np.asarray(masses.rotational, dtype=float)
        diag = np.diagonal(rot, axis1=1, axis2=2)
        off = np.abs(rot - np.einsum("ni,ij->nij", diag, np.eye(3))).max() if len(rot) else 0.0
        if off > 1e-12 * max(np.abs(diag).max(), 1e-300):
            notes.append(f"off-diagonal rotary inertia dropped (max {off:.3g} kg m^2)")
        return np.hstack([np.asarray(masses.translational, dtype=float), diag])
    return np.asarray(masses, dtype=float)


def build(model: Model, *, linear: bool = False, nodal_masses: np.ndarray | None = None,
          fix_free_rotations: bool = True, quiet: bool = True) -> OpenSeesModel:
    """Build ``model`` in OpenSeesPy (after ``ops.wipe()``); returns the tag map.

    linear : ``Linear`` geometric transformation and ``Truss`` (no geometric stiffness) instead of
        ``Corotational`` and ``corotTruss``.
    nodal_masses : (N, 6) exact nodal masses/inertias to use instead of our lumping (then the elements get
        no mass at all): hand over the package's own lumped masses to compare like with like. A
        ``LumpedMass`` (``translational``, ``rotational``) is accepted: diagonals of its tensors are used.
    fix_free_rotations : fix the rotations of nodes that only trusses touch (no rotational stiffness;
        they would make K singular). Their nodal moments and rotational masses are then dropped.
    quiet : send OpenSees' messages to a log file instead of stderr.
    """
    ops = _ops()
    if quiet:
        ops.logFile(_LOG, "-noEcho")
    ops.wipe()
    ops.model("basic", "-ndm", 3, "-ndf", 6)
    n = model.n_nodes
    notes = []
    if model.initial_displacement is not None and np.any(model.initial_displacement != 0):
        notes.append("initial_displacement ignored: OpenSees starts from the reference geometry "
                     "(run the dead-load case with static_solve to reach the saved state)")

    node_tags = np.arange(1, n + 1, dtype=np.int64)
    for i in range(n):
        ops.node(int(node_tags[i]), *map(float, model.coords[i]))

    # --- supports ------------------------------------------------------------------------------------
    fixed = model.fixed.copy()
    auto = np.zeros(0, dtype=np.int64)
    if fix_free_rotations:
        auto = np.flatnonzero(~_has_rotational_stiffness(model))
        fixed[auto, 3:] = True
    for i in np.flatnonzero(fixed.any(axis=1)):
        ops.fix(int(node_tags[i]), *[int(v) for v in fixed[i]])

    # --- masses --------------------------------------------------------------------------------------
    if nodal_masses is not None:
        nodal_masses = _as_nodal_masses(nodal_masses, notes)
        if nodal_masses.shape != (n, 6):
            raise ValueError(f"nodal_masses must have shape ({n}, 6), got {nodal_masses.shape}")
        node_mass = nodal_masses.copy()
    else:  # the package's own lumping, handed over as nodal masses (elements massless)
        node_mass = lumped_masses(model)
    total = node_mass.copy()
    if len(auto):
        dropped = total[auto, 3:]
        if np.any(dropped != 0):
            notes.append(f"rotational masses of {int((dropped != 0).any(axis=1).sum())} truss-only nodes dropped")
        node_mass[auto, 3:] = 0.0
        total[auto, 3:] = 0.0
    for i in np.flatnonzero((node_mass != 0).any(axis=1)):
        ops.mass(int(node_tags[i]), *map(float, node_mass[i]))

    # --- beams ---------------------------------------------------------------------------------------
    transf_kind = "Linear" if linear else "Corotational"
    transf_tags: dict[tuple, int] = {}
    nb = len(model.beams)
    beam_tags = np.arange(1, nb + 1, dtype=np.int64)
    for e in range(nb):
        key = tuple(float(v) for v in model.beams.orientation[e])
        if key not in transf_tags:
            transf_tags[key] = len(transf_tags) + 1
            ops.geomTransf(transf_kind, transf_tags[key], *key)
        sec = model.sections[model.section_list[model.beams.section[e]]]
        mat = model.materials[sec.material]
        i, j = model.beams.nodes[e]
        # OpenSees order: A, E, G, J, Iy, Iz (Iy about local y, Iz about local z: same as our Section)
        ops.element("elasticBeamColumn", int(beam_tags[e]), int(node_tags[i]), int(node_tags[j]),
                    float(sec.A), float(mat.E), float(mat.G), float(sec.J), float(sec.Iy), float(sec.Iz),
                    transf_tags[key])

    # --- trusses -------------------------------------------------------------------------------------
    nt = len(model.trusses)
    truss_tags = np.arange(nb + 1, nb + nt + 1, dtype=np.int64)
    mat_tag = 0
    if nt:
        tr = model.trusses
        E_os, eps0 = truss_material_parameters(tr.E, model.truss_lengths(), tr.unstressed_length)
        kind = "Truss" if linear else "corotTruss"
        for e in range(nt):
            mat_tag += 1
            if tr.tension_only[e]:
                ops.uniaxialMaterial("Elastic", mat_tag, float(E_os[e]), 0.0, 0.0)  # Eneg = 0: no compression
            else:
                ops.uniaxialMaterial("Elastic", mat_tag, float(E_os[e]))
            if eps0[e] != 0.0:
                mat_tag += 1
                ops.uniaxialMaterial("InitStrainMaterial", mat_tag, mat_tag - 1, float(eps0[e]))
            i, j = tr.nodes[e]
            ops.element(kind, int(truss_tags[e]), int(node_tags[i]), int(node_tags[j]), float(tr.A[e]), mat_tag)

    # --- rigid links ---------------------------------------------------------------------------------
    for m_idx, s_idx in zip(model.rigid_links.master, model.rigid_links.slave):
        ops.rigidLink("beam", int(node_tags[m_idx]), int(node_tags[s_idx]))

    # --- springs to ground ---------------------------------------------------------------------------
    springs = []
    next_node = n + 1
    next_ele = nb + nt + 1
    for i in np.flatnonzero((model.springs != 0).any(axis=1)):
        ops.node(next_node, *map(float, model.coords[i]))
        ops.fix(next_node, 1, 1, 1, 1, 1, 1)
        mats, dirs = [], []
        for d in np.flatnonzero(model.springs[i] != 0):
            mat_tag += 1
            ops.uniaxialMaterial("Elastic", mat_tag, float(model.springs[i, d]))
            mats.append(mat_tag)
            dirs.append(int(d) + 1)
        ops.element("zeroLength", next_ele, next_node, int(node_tags[i]), "-mat", *mats, "-dir", *dirs)
        springs.append((int(i), next_ele, next_node))
        next_node += 1
        next_ele += 1

    return OpenSeesModel(model=model, node_tags=node_tags, beam_tags=beam_tags, truss_tags=truss_tags,
                         spring_elements=springs, masses=total, auto_fixed=auto, linear=linear, notes=notes)


# ------------------------------------------------------------------------------------------------------
# analyses
# ------------------------------------------------------------------------------------------------------
def _length_scale(model: Model) -> float:
    ext = np.ptp(model.coords, axis=0).max() if model.n_nodes > 1 else 1.0
    return float(ext) if ext > 0 else 1.0


def _nodal_load_vector(om: OpenSeesModel, load_case) -> np.ndarray:
    """(N, 6) nodal loads of a load case (name or LoadCase): its nodal loads plus gravity as the lumped
    z-masses times g times the case's gravity factor along -z."""
    model = om.model
    lc = model.load_cases[load_case] if isinstance(load_case, str) else load_case
    f = np.array(lc.nodal, dtype=float, copy=True)
    if lc.gravity != 0.0:
        f[:, UZ] -= lc.gravity * GRAVITY * om.masses[:, UZ]
    return f


def _apply_loads(om: OpenSeesModel, loads: np.ndarray, series: str, tag: int):
    ops = _ops()
    ops.timeSeries(series, tag)
    ops.pattern("Plain", tag, tag)
    for i in np.flatnonzero((loads != 0).any(axis=1)):
        ops.load(om.node_tag(i), *map(float, loads[i]))


def _setup_static(om: OpenSeesModel, system: str, tol: float | None, max_iter: int):
    ops = _ops()
    ops.constraints("Transformation")
    ops.numberer("RCM")
    ops.system(system)
    ops.test("NormDispIncr", tol if tol is not None else 1e-10 * _length_scale(om.model), max_iter, 0)
    ops.algorithm("Newton")
    ops.integrator("LoadControl", 1.0)
    ops.analysis("Static")


def _run_load_control(n_steps: int, max_halvings: int):
    """Newton with load control from the current load factor to 1; halves the increment on failure."""
    ops = _ops()
    dl = 1.0 / n_steps
    halvings = 0
    while ops.getTime() < 1.0 - 1e-12:
        step = min(dl, 1.0 - ops.getTime())
        ops.integrator("LoadControl", step)
        if ops.analyze(1) == 0:
            continue
        halvings += 1
        if halvings > max_halvings:
            _fail(f"static Newton did not converge at load factor {ops.getTime():.6g} "
                  f"(increment {step:.3g} after {max_halvings} halvings)")
        dl = step / 2.0


def static_solve(model: Model, load_case, n_steps: int = 10, *, tol: float | None = None, max_iter: int = 50,
                 max_halvings: int = 10, system: str = "UmfPack", return_build: bool = False, **build_kw):
    """Static equilibrium under ``load_case`` (name or LoadCase) by Newton with load control in
    ``n_steps`` equal increments (halved on non-convergence). Loads are dead (fixed direction).

    Returns (N, 6) nodal displacements from the reference geometry: translations, and the OpenSees nodal
    rotations (with ``Corotational`` these are the sums of the iterative spins, not a rotation vector
    in general). ``return_build=True`` returns ``(displacements, OpenSeesModel)`` with the model left in
    OpenSees (e.g. for an eigen solve about the deformed state).
    """
    om = build(model, **build_kw)
    _apply_loads(om, _nodal_load_vector(om, load_case), "Linear", 1)
    _setup_static(om, system, tol, max_iter)
    _run_load_control(n_steps, max_halvings)
    u = om.displacements()
    return (u, om) if return_build else u


def eigen_frequencies(model: Model, n_modes: int, *, solver: str = "auto", load_case=None, n_steps: int = 10,
                      return_modes: bool = False, **build_kw):
    """First ``n_modes`` natural frequencies in Hz (ascending) of the peer model.

    solver : ``'fullGenLapack'`` (dense generalized LAPACK: robust, any number of modes, but O(n^3):
        0.04 s at 120 DOFs, 0.45 s at 300, 33 s at 1200), ``'genBandArpack'`` (OpenSees' default, ARPACK
        shift-invert: fast; needs n_modes < free DOFs - 1), or ``'auto'``: fullGenLapack for at most 150
        free DOFs or when ARPACK cannot give n_modes, else genBandArpack. Both work with rigid links under
        the ``Transformation`` constraint handler (set up here before the solve) and agree to 1e-10.
    load_case : if given, first solve it statically (``n_steps``) and take the modes about that
        deformed, stressed state (tangent stiffness incl. geometric stiffness; Corotational only).
    return_modes : also return mode shapes (n_modes, N, 6), each scaled to unit max |component|.
    """
    ops = _ops()
    if load_case is not None:
        _, om = static_solve(model, load_case, n_steps, return_build=True, **build_kw)
    else:
        om = build(model, **build_kw)
        _setup_static(om, "UmfPack", None, 50)
    if solver == "auto":
        n_free = om.free_dof_count()
        solver = "fullGenLapack" if (n_free <= 150 or n_modes >= n_free - 1) else "genBandArpack"
    if solver not in ("fullGenLapack", "genBandArpack", "symmBandLapack"):
        raise ValueError(f"unknown eigen solver {solver!r}")
    lam = ops.eigen(f"-{solver}", int(n_modes))
    if not lam or len(lam) < n_modes:
        _fail(f"eigen ({solver}) returned {len(lam) if lam else 0} of {n_modes} eigenvalues")
    lam = np.asarray(lam, dtype=float)
    freqs = np.sqrt(np.clip(lam, 0.0, None)) / (2.0 * np.pi)
    if not return_modes:
        return freqs
    modes = np.zeros((n_modes, model.n_nodes, 6))
    for k in range(n_modes):
        for i, tag in enumerate(om.node_tags):
            modes[k, i] = ops.nodeEigenvector(int(tag), k + 1)
        peak = np.abs(modes[k]).max()
        if peak > 0:
            modes[k] /= peak
    return freqs, modes


def explicit_transient(model: Model, dt: float, n_steps: int, *, record_nodes=None, initial_velocity=None,
                       load=None, load_case=None, integrator: str = "CentralDifference", rayleigh=None,
                       system: str | None = None, **build_kw):
    """Explicit time integration of the peer model; returns ``(t (n_steps+1,), u (n_steps+1, k, 6))``,
    the displacement histories of ``record_nodes`` (node indices; default all nodes).

    integrator : ``'CentralDifference'`` (OpenSees solves ``(M/dt^2 + C/(2 dt)) u_{n+1} = ...``) or
        ``'ExplicitDifference'`` (leapfrog with a diagonal-mass solve). Both use ``algorithm Linear``.
    initial_velocity : (N, 6) nodal velocities at t = 0 (rigid-link slaves: ignored, they follow their
        master). ``ExplicitDifference`` takes them via ``setNodeVel``. OpenSees' ``CentralDifference``
        ignores initial velocities (it starts with u_{-1} = u_0), so here they enter as an impulse
        ``M v0 / dt`` during the first step, giving ``u_1 = u_0 + dt v0 + dt^2 a_0`` (the textbook start
        has ``dt^2 a_0 / 2``; identical when a_0 = 0, e.g. free vibration from equilibrium).
    load : (N, 6) constant nodal loads from t = 0 (a step load); load_case : a load case added likewise
        (its gravity as lumped masses times g). Note ``ExplicitDifference`` takes the initial acceleration
        as zero (its committed value), so a step load acts one step later than with CentralDifference.
    rayleigh : ``(alpha_M, beta_K)`` Rayleigh damping (beta_K on the current tangent), or None.
    system : linear system; default ``'Diagonal'`` for ExplicitDifference without rigid links, else
        ``'UmfPack'``. Every free DOF needs mass (beams get rotary inertia; truss-only node rotations are
        fixed by :func:`build`).
    """
    ops = _ops()
    if integrator not in ("CentralDifference", "ExplicitDifference"):
        raise ValueError(f"unknown explicit integrator {integrator!r}")
    om = build(model, **build_kw)
    n = model.n_nodes
    nodes = np.arange(n) if record_nodes is None else np.atleast_1d(np.asarray(record_nodes, dtype=np.int64))
    loads = np.zeros((n, 6))
    if load is not None:
        loads += np.asarray(load, dtype=float)
    if load_case is not None:
        loads += _nodal_load_vector(om, load_case)
    if np.any(loads != 0):
        _apply_loads(om, loads, "Constant", 1)

    fixed = model.fixed.copy()
    fixed[om.auto_fixed, 3:] = True
    slave = np.zeros(n, dtype=bool)
    slave[model.rigid_links.slave] = True
    if initial_velocity is not None:
        v0 = np.asarray(initial_velocity, dtype=float).copy()
        v0[fixed] = 0.0
        v0[slave] = 0.0
        if integrator == "ExplicitDifference":
            set_initial_velocity(om, model, v0)
        else:
            impulse = _rigid_velocity_field(model, v0) * om.masses / dt
            # CentralDifference evaluates loads at the current time t_n: factor 1 at t = 0, 0 from t = dt
            ops.timeSeries("Path", 2, "-time", 0.0, float(dt), "-values", 1.0, 0.0)
            ops.pattern("Plain", 2, 2)
            for i in np.flatnonzero((impulse != 0).any(axis=1)):
                ops.load(om.node_tag(i), *map(float, impulse[i]))

    if rayleigh is not None:
        ops.rayleigh(float(rayleigh[0]), float(rayleigh[1]), 0.0, 0.0)
    if system is None:
        system = "Diagonal" if (integrator == "ExplicitDifference" and len(model.rigid_links) == 0) else "UmfPack"
    ops.constraints("Transformation")
    ops.numberer("RCM")
    ops.system(system)
    ops.algorithm("Linear")
    ops.integrator(integrator)
    ops.analysis("Transient")

    t = dt * np.arange(n_steps + 1)
    u = np.zeros((n_steps + 1, len(nodes), 6))
    tags = [om.node_tag(i) for i in nodes]
    u[0] = [ops.nodeDisp(tg) for tg in tags]
    for k in range(1, n_steps + 1):
        if ops.analyze(1, float(dt)) != 0:
            _fail(f"{integrator} step {k} (t = {k * dt:.6g} s) failed")
        u[k] = [ops.nodeDisp(tg) for tg in tags]
    return t, u


def set_initial_velocity(om, model: Model, v0) -> None:
    """Nodal velocities (N, 6) at t = 0 into the built peer model ``om`` (``setNodeVel``, committed), skipping
    fixed DOFs (also the rotations :func:`build` fixes on truss-only nodes) and rigid-link slaves."""
    ops = _ops()
    v0 = np.asarray(v0, dtype=float)
    fixed = model.fixed.copy()
    fixed[om.auto_fixed, 3:] = True
    slave = np.zeros(model.n_nodes, dtype=bool)
    slave[model.rigid_links.slave] = True
    for i in np.flatnonzero((v0 != 0).any(axis=1)):
        if slave[i]:
            continue
        for d in np.flatnonzero((v0[i] != 0) & ~fixed[i]):
            ops.setNodeVel(om.node_tag(int(i)), int(d) + 1, float(v0[i, d]), "-commit")


def define_newmark(*, gamma: float = 0.5, beta: float = 0.25, tol: float = 1e-10, max_iter: int = 50,
                   rayleigh=None, system: str = "UmfPack") -> None:
    """An OpenSees transient analysis: Newmark (average acceleration by default) with full Newton-Raphson,
    ``NormDispIncr`` test at ``tol`` (m, rad), Rayleigh ``(alpha_M, beta_K)`` (beta on the current
    tangent) or None; the caller steps it with ``ops.analyze(1, dt)`` (the reference of the implicit
    solver's tests and benchmark)."""
    ops = _ops()
    if rayleigh is not None:
        ops.rayleigh(float(rayleigh[0]), float(rayleigh[1]), 0.0, 0.0)
    ops.constraints("Transformation")
    ops.numberer("RCM")
    ops.system(system)
    ops.test("NormDispIncr", float(tol), int(max_iter), 0)
    ops.algorithm("Newton")
    ops.integrator("Newmark", float(gamma), float(beta))
    ops.analysis("Transient")


def _rigid_velocity_field(model: Model, v0: np.ndarray) -> np.ndarray:
    """Velocities with rigid-link slaves moving with their masters (small-rotation, reference offsets)."""
    v = v0.copy()
    rl = model.rigid_links
    for m_idx, s_idx in zip(rl.master, rl.slave):
        r = model.coords[s_idx] - model.coords[m_idx]
        v[s_idx, :3] = v[m_idx, :3] + np.cross(v[m_idx, 3:], r)
        v[s_idx, 3:] = v[m_idx, 3:]
    return v


# ------------------------------------------------------------------------------------------------------
# timing
# ------------------------------------------------------------------------------------------------------
def timed(fn, *args, repeat: int = 1, **kwargs):
    """Run ``fn(*args, **kwargs)`` ``repeat`` times; returns ``(result of the last run, best wall time s)``.
    For benchmarks, e.g. ``timed(eigen_frequencies, model, 10, repeat=3)``."""
    best = np.inf
    result = None
    for _ in range(max(1, int(repeat))):
        t0 = time.perf_counter()
        result = fn(*args, **kwargs)
        best = min(best, time.perf_counter() - t0)
    return result, best
