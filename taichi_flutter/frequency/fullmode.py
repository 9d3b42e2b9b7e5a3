"""Full-mode flutter of a bridge in the frequency domain: linear (Eq. 8) and nonlinear (Fig. 2 steps 1-13).

Structure
---------
``M`` (lumped), ``K_t`` (the stress-stiffened tangent at the form-found dead-load state: the model's
initial state with the dead load as external force; symmetric part, as the modal analysis) and Rayleigh
``C_s = a M + b K_t`` (Eqs. 13-15, from two chosen modes and damping ratios), all in the reduced DOFs of
the shared element library (:class:`~taichi_flutter.fem.system.StructuralSystem`). The aerodynamic
matrices come from :mod:`taichi_flutter.frequency.aero_matrices` (Eqs. 3-7).

Complex eigen analysis (full mode, no modal truncation)
-------------------------------------------------------
At wind speed U and trial frequency omega, Eq. 8 ``M X'' + C' X' + K' X = 0`` (``C' = C_s - C_se``,
``K' = K_t - K_se``) is written as the 2n first-order system ``A z = lambda B z``, ``z = (X, X')``,
``A = [[0, I], [-K', -C']]``, ``B = diag(I, M)``. Its eigenvalues nearest a complex shift sigma are found
by ARPACK (``scipy.sparse.linalg.eigs``) in shift-invert mode: the operator ``(A - sigma B)^-1 B`` is
applied through one sparse LU of the n x n matrix ``D = sigma^2 M + sigma C' + K'`` (SuperLU), and
``lambda = sigma + 1/nu``. The shift is the tracked branch's latest eigenvalue, so only the few
eigenvalues around the branch are computed.

Branches
--------
A branch starts from structural mode j. At every speed its eigenvalue is the one nearest the branch's
previous eigenvalue and most alike its previous mode (score ``|lambda - lambda_ref|/|lambda_ref| +
(1 - MAC)``); speed steps where the branch changes abruptly are halved (mode swapping at frequency
crossings is the classic failure). Frequency iteration (Fig. 2 steps 4-7): the FDs are evaluated at the
branch's own reduced frequency ``K = B omega / U`` until omega is a fixed point. Damping ratio
``xi = -Re(lambda)/|lambda|``, frequency ``Im(lambda)/(2 pi)``. The critical speed is the first zero of a
branch's damping, bracketed by the speed grid and refined by Brent's method.

Nonlinear full mode (Sect. 2.2)
-------------------------------
For branch j: ``x_max,j`` is the deck node where structural mode j's amplitude-dof shape (torsion for a
torsional-amplitude FD table) is largest; the scanned amplitude ``A_r`` is the amplitude there. Node
amplitudes follow the amplitude shape (Eq. 16; initially the structural mode's, Eq. 18), FDs per node at
``(U*, A_r,x)`` (Eq. 17), frequency iteration and amplitude-shape iteration with the convergence factor
of Eq. 19 until both converge; ``xi_j(A, U)``, ``omega_j(A, U)``, ``A_r,x(A, U)`` are stored over the
grid, and LCOs are the zeros of ``xi_j(., U)`` (step 13): stable where the damping increases with
amplitude. ``scheme="nested"`` is the paper's double loop (frequency iterated to convergence before each
shape update); ``scheme="merged"`` (default) updates frequency and shape in the same pass: same fixed
point, fewer eigen solves.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import brentq

from taichi_flutter import conventions as cv
from taichi_flutter.backend import single_blas_thread
from taichi_flutter.fem.damping import rayleigh_coefficients
from taichi_flutter.fem.geometry import Geometry
from taichi_flutter.fem.modal import ModalResult, modal_analysis
from taichi_flutter.fem.state import StructuralState
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.frequency.aero_matrices import AMPLITUDE_COMPONENT, DeckAero, NodeTransfer
from taichi_flutter.time.progress import ProgressBar


# ---------------------------------------------------------------------------------------------------
# the structural problem
@dataclass
class FlutterProblem:
    """Structure + deck of one flutter analysis (see module docstring).

    Attributes
    ----------
    M, K, C : sparse (n_free, n_free)  mass, stress-stiffened tangent (symmetric part), Rayleigh damping
    modes : ModalResult                  the structural modes about the same state (branch starts)
    deck : DeckAero
    labels : list[str | None]            mode labels (``analysis.mode_labels``) where available
    kinds : list[str]                    dominant deck motion of each mode: "V", "L", "T" or "-" (none)
    rayleigh : dict                      alpha, beta, modes (0-based), ratios
    """

    model: object
    system: StructuralSystem
    state: StructuralState
    M: sp.csr_matrix
    K: sp.csr_matrix
    C: sp.csr_matrix
    modes: ModalResult
    deck: DeckAero
    labels: list
    kinds: list
    rayleigh: dict

    @property
    def n(self) -> int:
        return self.M.shape[0]

    def mode_name(self, j: int) -> str:
        return self.labels[j] or f"mode-{j + 1}"

    def resolve_mode(self, spec) -> int:
        """0-based structural mode index from a label ("T-S-1") or a 1-based mode number (7 or "7")."""
        if isinstance(spec, (int, np.integer)):
            j = int(spec) - 1
        else:
            text = str(spec).strip()
            if text in self.labels:
                return self.labels.index(text)
            try:
                j = int(text) - 1
            except ValueError:
                known = ", ".join(f"{i + 1}:{lab}" for i, lab in enumerate(self.labels) if lab) or "none"
                raise ValueError(f"unknown mode {spec!r}: give a mode number 1..{len(self.labels)} or a label "
                                 f"(labels: {known})") from None
        if not 0 <= j < len(self.labels):
            raise ValueError(f"mode number {j + 1} outside 1..{len(self.labels)} (computed modes)")
        return j


def _mode_labels(model, modes):
    try:
        from taichi_flutter.analysis.mode_labels import label_modes
    except ImportError:
        return [None] * len(modes.omega)
    try:
        labels = list(label_modes(model, modes))
    except Exception as exc:  # labelling is a convenience; never let it stop an analysis
        warnings.warn(f"mode labelling failed ({exc}); use mode numbers", RuntimeWarning, stacklevel=3)
        return [None] * len(modes.omega)
    return [None if lab in ("", None) else str(lab) for lab in labels]


def deck_kind(deck: DeckAero, x_red: np.ndarray, B: float) -> str:
    """Dominant deck motion of a mode: "V" (h), "L" (p), "T" (B/2 alpha), "-" if the deck does not move."""
    u = deck.deck_motion(x_red)
    w = deck.tributary
    e = np.array([np.sum(w * abs(u[:, 0]) ** 2), np.sum(w * abs(u[:, 1]) ** 2),
                  np.sum(w * abs(0.5 * B * u[:, 2]) ** 2)])
    if e.max() <= 0:
        return "-"
    return "VLT"[int(np.argmax(e))]


def build_problem(model, B: float, *, rho: float = cv.AIR_DENSITY, n_modes: int = 20, damping=0.0,
                  rayleigh_modes=None, load_case: str | None = "dead", group: str = "deck",
                  formulation: str = "lumped", geometry: Geometry | str = Geometry.STRESS_STIFFENING,
                  system: StructuralSystem | None = None) -> FlutterProblem:
    """Assemble M, K_t, C_s and the deck of ``model`` at its initial (form-found) state.

    Parameters
    ----------
    B : deck width (m) the FDs are applied with
    damping : structural damping ratio of the two Rayleigh modes (float), or a pair (xi_i, xi_j)
    rayleigh_modes : two modes (labels or 1-based numbers) for Eqs. 14-15; default: the lowest
                     vertical and the lowest torsional deck mode (``V-S-1``/``T-S-1`` where labelled)
    load_case : dead-load case in equilibrium with the initial state (external force of the tangent's
                rigid-link term); ignored if the model has no such case
    geometry : "stress-stiffening" (tangent at the state, default) or "linear" (material only)
    """
    system = system or StructuralSystem(model)
    state = StructuralState.initial(model)
    f_ext = None
    if load_case is not None and load_case in model.load_cases:
        f_ext = system.external_force(load_case)
    K = system.initial_tangent(state, geometry, f_ext=f_ext)
    K = (0.5 * (K + K.T)).tocsr()
    M = system.mass_matrix(state).tocsr()
    n_modes = min(n_modes, K.shape[0] - 2)
    modes = modal_analysis(system, n_modes, state=state, geometry=geometry, f_ext=f_ext)
    deck = DeckAero(system, state, B=B, rho=rho, group=group, formulation=formulation)
    labels = _mode_labels(model, modes)
    kinds = [deck_kind(deck, modes.reduced_shapes[:, j], B) for j in range(n_modes)]
    prob = FlutterProblem(model, system, state, M, K, sp.csr_matrix(K.shape), modes, deck, labels, kinds,
                          {"alpha": 0.0, "beta": 0.0, "modes": None, "ratios": (0.0, 0.0)})
    xi = (float(damping), float(damping)) if np.isscalar(damping) else tuple(float(v) for v in damping)
    if any(v > 0 for v in xi):
        if rayleigh_modes is None:
            rayleigh_modes = _default_rayleigh_modes(prob)
        i, j = (prob.resolve_mode(m) for m in rayleigh_modes)
        a, b = rayleigh_coefficients(modes.omega[i], modes.omega[j], xi[0], xi[1])
        prob.C = (a * M + b * K).tocsr()
        prob.rayleigh = {"alpha": a, "beta": b, "modes": (i, j), "ratios": xi}
    return prob


def _default_rayleigh_modes(prob: FlutterProblem):
    if "V-S-1" in prob.labels and "T-S-1" in prob.labels:
        return ("V-S-1", "T-S-1")
    try:
        iv = prob.kinds.index("V")
        it = prob.kinds.index("T")
    except ValueError:
        raise ValueError("Rayleigh damping: no vertical or no torsional deck mode among the computed modes; "
                         "give rayleigh_modes") from None
    return (iv + 1, it + 1)


# ---------------------------------------------------------------------------------------------------
# eigen solvers: full mode (sparse, shift-invert ARPACK) and multimode (dense, see multimode.py)
def mac(u: np.ndarray, v: np.ndarray) -> float:
    """Modal assurance criterion of two complex vectors."""
    den = np.vdot(u, u).real * np.vdot(v, v).real
    return float(abs(np.vdot(u, v)) ** 2 / den) if den > 0 else 0.0


class FullModeSolver:
    """Eigenvalues of Eq. 8 near a shift, in all reduced DOFs (see module docstring).

    ``n_eig`` eigenvalues are computed per solve (default 4: the branch and its neighbours, enough to
    choose by MAC at a crossing). ``stats`` counts LU factorisations, eigen solves and operator
    applications and their wall time.
    """

    kind = "full-mode"

    def __init__(self, problem: FlutterProblem, aero, n_eig: int = 4, eig_tol: float = 1e-10):
        self.problem = problem
        self.deck = problem.deck
        self.transfer = NodeTransfer(aero)
        self.n_eig = n_eig
        self.eig_tol = eig_tol
        self.stats = {"eigen_solves": 0, "factorisations": 0, "operator_applications": 0,
                      "time_assembly": 0.0, "time_factorisation": 0.0, "time_eigs": 0.0, "time_aero": 0.0}
        self.n = problem.n

    def start(self, j: int):
        """(lambda, vector) of structural mode j with its structural damping (branch start)."""
        p = self.problem
        w = p.modes.omega[j]
        phi = p.modes.reduced_shapes[:, j].astype(complex)
        xi = float(np.real(phi.conj() @ (p.C @ phi))) / (2 * w) if p.C.nnz else 0.0
        return complex(-xi * w, w * math.sqrt(max(1 - xi * xi, 0.0))), phi

    def deck_motion(self, x):
        return self.deck.deck_motion(x)

    def kinetic(self, x) -> float:
        """x^H M x (twice the kinetic energy per unit velocity amplitude squared)."""
        return float(np.vdot(x, self.problem.M @ x).real)

    def Q(self, U, omega, amplitudes):
        t0 = time.perf_counter()
        Q = self.transfer(self.deck.B * omega / U, amplitudes)
        self.stats["time_aero"] += time.perf_counter() - t0
        return Q

    def eig_near(self, U, omega, amplitudes, sigma, v_ref, scale=1.0):
        """Eigenvalues (k,) and displacement parts (n, k) of the k eigenpairs nearest ``sigma``
        (aerodynamic matrices times ``scale``: the homotopy that starts a branch)."""
        p = self.problem
        Q = self.Q(U, omega, amplitudes)
        t0 = time.perf_counter()
        Kse, Cse = self.deck.reduced_matrices(scale * Q, U, omega)
        Kp = (p.K - Kse).tocsc()
        Cp = (p.C - Cse).tocsc()
        D = (sigma * sigma) * p.M + sigma * Cp + Kp
        t1 = time.perf_counter()
        lu = spla.splu(D.tocsc().astype(complex))
        t2 = time.perf_counter()
        n = self.n
        M = p.M
        CsM = (Cp + sigma * M).tocsr()
        counter = [0]

        def apply(y):
            y = np.asarray(y).ravel()
            y1, y2 = y[:n], y[n:]
            x = -lu.solve(M @ y2 + CsM @ y1)
            counter[0] += 1
            return np.concatenate([x, y1 + sigma * x])

        op = spla.LinearOperator((2 * n, 2 * n), matvec=apply, dtype=complex)
        lam_guess = sigma
        v0 = np.concatenate([v_ref, lam_guess * v_ref]) if v_ref is not None else None
        k = min(self.n_eig, 2 * n - 2)
        nu, Z = spla.eigs(op, k=k, which="LM", v0=v0, ncv=min(2 * n, max(2 * k + 1, 20)), tol=self.eig_tol)
        t3 = time.perf_counter()
        st = self.stats
        st["eigen_solves"] += 1
        st["factorisations"] += 1
        st["operator_applications"] += counter[0]
        st["time_assembly"] += t1 - t0
        st["time_factorisation"] += t2 - t1
        st["time_eigs"] += t3 - t2
        lam = sigma + 1.0 / nu
        return lam, Z[:n, :]


# ---------------------------------------------------------------------------------------------------
# one branch at one speed: frequency iteration (and amplitude-shape iteration)
@dataclass
class BranchPoint:
    """The tracked branch at one speed (and amplitude)."""

    U: float
    lam: complex
    x: np.ndarray  # mode in the solver's coordinates
    iterations: int = 0
    converged: bool = True
    shape: np.ndarray | None = None  # normalised amplitude shape r0(x)/r0(x_max) (nonlinear)
    amplitude: float | None = None  # A_r at x_max (nonlinear)

    @property
    def omega(self) -> float:
        return self.lam.imag

    @property
    def frequency(self) -> float:
        return self.lam.imag / (2 * np.pi)

    @property
    def damping(self) -> float:
        return -self.lam.real / abs(self.lam)


def _shift(lam: complex) -> complex:
    """A shift next to (not on) the expected eigenvalue, keeping D = D(sigma) regular."""
    return lam + 1e-3 * abs(lam) * (0.3 + 1.0j)


def track_vector(solver, x):
    """The vector branches are matched by: the deck motion (h, p, alpha) weighted by the square roots
    of the deck's lumped masses and polar inertias (a kinetic-energy MAC of the deck)."""
    return (solver.deck_motion(x) * solver.deck.mass_weights).ravel()


def deck_share(solver, x, t=None) -> float:
    """Share of a mode's kinetic energy (x^H M x) carried by the deck's h, p, alpha."""
    t = track_vector(solver, x) if t is None else t
    e = solver.kinetic(x)
    return float(np.vdot(t, t).real / e) if e > 0 else 0.0


def similarity(t, s, t_ref, s_ref) -> float:
    """Deck MAC times the ratio of the deck energy shares (<= 1): a cable mode whose small deck motion is
    shaped like the branch's still scores low."""
    if s <= 0 or s_ref <= 0:
        return 0.0
    return mac(t, t_ref) * min(s, s_ref) / max(s, s_ref)


def deck_mac(solver, x, y) -> float:
    return mac(track_vector(solver, x), track_vector(solver, y))


#: weight of the branch's identity (its structural mode's deck motion) in :func:`_pick`. 2.0: with 0.5,
#: paper_1650m's T-S-1 branch tracked from 12 m/s (2 or 0.5 m/s steps) went through the avoided crossing
#: with the cable mode C-L-A-1 near 16 m/s and stayed on it (0.1884 Hz, damping ~0, identity similarity
#: 0.18 at 20 m/s), while the torsional branch (0.1865 Hz, similarity 0.83) flutters; with 2.0 every start
#: (8, 12 m/s; 0.5-2 m/s steps) returns to the torsional branch after the crossing
IDENTITY_WEIGHT = 2.0


def set_branch_identity(solver, j: int) -> None:
    """Remember structural mode j's deck motion as the tracked branch's identity (see :func:`_pick`)."""
    _, x0 = solver.start(j)
    t0 = track_vector(solver, x0)
    solver.branch_identity = (t0, deck_share(solver, x0, t0))


def _pick(solver, lams, X, lam_ref, x_ref):
    """The branch's eigenpair among candidates: least ``|lambda - lambda_ref|/|lambda_ref| + (1 - sim
    with the previous point) + IDENTITY_WEIGHT (1 - sim with the branch's structural mode)``, sim the
    deck-energy MAC times the ratio of deck energy shares (:func:`similarity`).

    Matching the deck motion rather than all DOFs follows the deck's branch through near-coincident
    cable modes (they dominate a full-vector MAC once they mix in); the share ratio rejects a cable mode
    whose small deck motion happens to look like the branch's; the identity term keeps the branch on
    its own character through dense clusters, where step-to-step continuity alone drifts along an
    avoided crossing into the neighbour (all three seen on paper_1650m around T-S-1)."""
    cand = [i for i in range(len(lams)) if lams[i].imag > 1e-9 * abs(lams[i])]
    if not cand:
        raise ValueError("no oscillatory eigenvalue near the branch")
    t_ref = track_vector(solver, x_ref)
    s_ref = deck_share(solver, x_ref, t_ref)
    ident = getattr(solver, "branch_identity", None)
    score = []
    for i in cand:
        t = track_vector(solver, X[:, i])
        sh = deck_share(solver, X[:, i], t)
        sc = abs(lams[i] - lam_ref) / abs(lam_ref) + (1.0 - similarity(t, sh, t_ref, s_ref))
        if ident is not None:
            sc += IDENTITY_WEIGHT * (1.0 - similarity(t, sh, *ident))
        score.append(sc)
    i = cand[int(np.argmin(score))]
    x = X[:, i]
    return lams[i], x / x[np.argmax(np.abs(x))]


def eig_step(solver, U, omega, amplitudes, lam_est, lam_ref, x_ref, scale=1.0):
    """One eigen solve at trial frequency ``omega``: the branch's eigenpair (lambda, x)."""
    lams, X = solver.eig_near(U, omega, amplitudes, _shift(lam_est), x_ref, scale)
    return _pick(solver, lams, X, lam_ref, x_ref)


def frequency_iteration(solver, U, lam_ref, x_ref, amplitudes=None, tol=1e-7, maxit=15, scale=1.0) -> BranchPoint:
    """p-k iteration of one branch at speed ``U`` (Fig. 2 steps 4-7) from reference (lam_ref, x_ref).

    Plain fixed-point steps omega <- Im lambda(omega), secant-accelerated after 4 steps. Returns a
    BranchPoint with ``converged`` False (and nan eigenvalue) when no fixed point is found or the
    aerodynamic model is undefined there (reduced velocity outside an FD table)."""
    omega = lam_ref.imag
    lam_est = lam_ref
    hist = []
    try:
        for it in range(1, maxit + 1):
            lam, x = eig_step(solver, U, omega, amplitudes, lam_est, lam_ref, x_ref, scale)
            g = lam.imag - omega
            if abs(g) <= tol * abs(omega):
                return BranchPoint(U, complex(lam), x, it, True)
            hist.append((omega, g))
            w_new = lam.imag
            if len(hist) >= 4 and hist[-1][1] != hist[-2][1]:
                (w1, g1), (w2, g2) = hist[-2], hist[-1]
                w_sec = w2 - g2 * (w2 - w1) / (g2 - g1)
                if 0.5 * omega < w_sec < 2 * omega:
                    w_new = w_sec
            omega, lam_est = w_new, lam
    except ValueError:
        pass
    return BranchPoint(U, complex(np.nan, np.nan), x_ref, maxit, False)


def continue_branch(solver, prev: BranchPoint, U1: float, amplitudes=None, tol=1e-7, depth=0,
                    max_depth=3) -> BranchPoint:
    """Follow a branch from ``prev`` to speed U1, halving the step where it changes abruptly
    (eigenvalue moving by more than 10 % or MAC with the previous mode below 0.8)."""
    pt = frequency_iteration(solver, U1, prev.lam, prev.x, amplitudes, tol)
    if depth >= max_depth:
        return pt
    abrupt = (not pt.converged) or abs(pt.lam - prev.lam) > 0.1 * abs(prev.lam) or deck_mac(solver, pt.x, prev.x) < 0.8
    if abrupt:
        Um = 0.5 * (prev.U + U1)
        mid = continue_branch(solver, prev, Um, amplitudes, tol, depth + 1, max_depth)
        if not mid.converged:
            return pt
        return continue_branch(solver, mid, U1, amplitudes, tol, depth + 1, max_depth)
    return pt


# ---------------------------------------------------------------------------------------------------
# linear flutter
def flutter_mode(deck: DeckAero, x_deck: np.ndarray, model) -> dict:
    """Complex flutter mode along the deck (Eqs. 10-12): amplitude A = 2|p + iq| and phase
    phi = arg, per deck node, for h (m), p (m), alpha (rad); scaled so that max |alpha| = 1 rad
    (or max |h| = 1 m when the deck does not twist), phases relative to that node (deg)."""
    u = np.asarray(x_deck)
    ref_c = 2 if np.max(np.abs(u[:, 2])) > 0 else 0
    i_ref = int(np.argmax(np.abs(u[:, ref_c])))
    u = u / u[i_ref, ref_c]
    out = {"x": deck.x, "node_ids": model.node_ids[deck.nodes], "reference": {"component": cv.AERO_MOTIONS[ref_c],
                                                                            "node_id": int(model.node_ids[deck.nodes[i_ref]])}}
    for c, name in enumerate(cv.AERO_MOTIONS):
        out[f"{name}_amplitude"] = np.abs(u[:, c])
        out[f"{name}_phase_deg"] = np.rad2deg(np.angle(u[:, c]))
    return out


@dataclass
class BranchHistory:
    name: str
    mode: int  # 0-based structural mode
    speeds: np.ndarray
    points: list  # BranchPoint or None per speed

    @property
    def frequency(self):
        return np.array([p.frequency if p and p.converged else np.nan for p in self.points])

    @property
    def damping(self):
        return np.array([p.damping if p and p.converged else np.nan for p in self.points])


@dataclass
class LinearFlutterResult:
    speeds: np.ndarray
    branches: list  # BranchHistory
    critical_speed: float | None
    critical_frequency: float | None  # Hz
    critical_branch: str | None
    flutter_mode: dict | None
    critical_point: BranchPoint | None = None
    stats: dict = field(default_factory=dict)
    amplitude: float | None = None  # uniform amplitude of amplitude-dependent FDs (rad)

    @property
    def status(self) -> str:
        """``flutter`` (a crossing in the range), ``unstable_from_start`` (a tracked branch already below
        -DAMPING_NOISE at the lowest speed: the critical speed is below the range) or ``stable``, the words
        of :mod:`taichi_flutter.frequency.section`. The branches start at the lowest speed (see
        :func:`start_branch` for why there is no lead-in from still air here)."""
        from taichi_flutter.frequency.section import FLUTTER, STABLE, UNSTABLE_FROM_START

        first = [b.damping[0] for b in self.branches if len(b.damping) and np.isfinite(b.damping[0])]
        if any(d < -DAMPING_NOISE for d in first):
            return UNSTABLE_FROM_START
        return FLUTTER if self.critical_speed is not None else STABLE

    def to_json(self) -> dict:
        return {
            "status": self.status,
            "critical_speed": self.critical_speed,
            "critical_frequency": self.critical_frequency,
            "critical_branch": self.critical_branch,
            "branches": [{"name": b.name, "mode": b.mode + 1, "speed": b.speeds, "frequency": b.frequency,
                          "damping_ratio": b.damping} for b in self.branches],
            "flutter_mode": self.flutter_mode,
            "amplitude_deg": None if self.amplitude is None else float(np.rad2deg(self.amplitude)),
        }


def start_branch(solver, j: int, U: float, amplitudes=None, tol=1e-7) -> BranchPoint:
    """The branch of structural mode j at speed U: frequency iteration from the structural eigenpair,
    the eigenvalue chosen by MAC of the deck motion with mode j (and distance).

    Neither a speed ramp (it would take the FDs below the table's reduced-velocity range) nor a homotopy
    on the aerodynamic matrices (its small steps follow an avoided crossing continuously into a mixed
    neighbour, e.g. a lateral or cable mode 1 % away from T-S-1, measured on paper_1650m) is used:
    the branch is the eigenvalue most like the structural mode at the first speed."""
    lam0, x0 = solver.start(j)
    set_branch_identity(solver, j)
    return frequency_iteration(solver, U, lam0, x0, amplitudes, tol)


def track_branch(solver, j: int, speeds, amplitudes=None, name=None, tol=1e-7, max_lost: int = 2) -> BranchHistory:
    """Branch of structural mode j over ``speeds`` (ascending); given up after ``max_lost`` consecutive
    speeds without a fixed point."""
    set_branch_identity(solver, j)
    prev = None
    pts = []
    lost = 0
    for U in speeds:
        if lost >= max_lost:  # a branch without a fixed point (heavily damped heave past coalescence)
            pts.append(None)
            continue
        if prev is None:
            pt = start_branch(solver, j, float(U), amplitudes, tol)
        else:
            pt = continue_branch(solver, prev, float(U), amplitudes, tol)
        if pt.converged:
            pts.append(pt)
            prev, lost = pt, 0
        else:
            pts.append(None)
            lost += 1
    return BranchHistory(name or f"mode-{j + 1}", j, np.asarray(speeds, dtype=float), pts)


#: damping ratios within +-DAMPING_NOISE are round-off for the zero-crossing search (critical_crossing)
DAMPING_NOISE = 1e-6


def critical_crossing(solver, hist: BranchHistory, amplitudes=None, tol=1e-7):
    """First zero-damping crossing (positive -> non-positive) of a branch, refined by Brent's method
    between the bracketing speeds; (U_c, BranchPoint) or None."""
    set_branch_identity(solver, hist.mode)
    d = hist.damping
    for i in range(len(hist.speeds) - 1):
        if np.isfinite(d[i]) and np.isfinite(d[i + 1]) and d[i] > 0 >= d[i + 1]:
            # a branch without aerodynamic coupling (a cable mode) has damping at round-off level whose sign
            # flips at random: a crossing counts only between damping above +noise before and below -noise after
            if not (np.nanmax(d[: i + 1]) > DAMPING_NOISE and np.nanmin(d[i + 1:]) < -DAMPING_NOISE):
                continue
            base = hist.points[i]

            def at(U):
                return continue_branch(solver, base, U, amplitudes, tol)

            def xi(U):
                p = at(U)
                if not p.converged:
                    raise ValueError("branch lost")
                return p.damping

            try:
                if d[i + 1] == 0:
                    Uc = float(hist.speeds[i + 1])
                else:
                    Uc = brentq(xi, hist.speeds[i], hist.speeds[i + 1], xtol=1e-7 * hist.speeds[i], rtol=1e-10)
            except ValueError:
                continue
            return float(Uc), at(Uc)
    return None


def _drop_duplicates(hists, rtol=1e-6):
    """A branch that lost its own fixed point (e.g. a heavily damped heave branch past coalescence)
    may land on another tracked branch: where two branches share an eigenvalue, drop it from the one
    that jumped more since its last point."""
    last = [None] * len(hists)
    for i in range(len(hists[0].speeds) if hists else 0):
        for a in range(len(hists)):
            for b in range(a + 1, len(hists)):
                pa, pb = hists[a].points[i], hists[b].points[i]
                if pa is None or pb is None or abs(pa.lam - pb.lam) > rtol * abs(pa.lam):
                    continue
                ja = abs(pa.lam - last[a]) if last[a] is not None else 0.0
                jb = abs(pb.lam - last[b]) if last[b] is not None else 0.0
                if ja >= jb:
                    hists[a].points[i] = None
                else:
                    hists[b].points[i] = None
        for a in range(len(hists)):
            if hists[a].points[i] is not None:
                last[a] = hists[a].points[i].lam


@single_blas_thread
def linear_flutter(solver, speeds, branches, amplitude=None, tol=1e-7) -> LinearFlutterResult:
    """Linear full-mode (or multimode) flutter: branches of the structural modes ``branches`` (0-based)
    over ``speeds``; critical speed = lowest zero-damping crossing of any tracked branch.

    ``amplitude``: one amplitude (rad) applied uniformly along the span for amplitude-dependent FDs
    (default: the lowest level)."""
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or len(speeds) < 1 or np.any(np.diff(speeds) <= 0) or speeds[0] <= 0:
        raise ValueError("speeds must be positive and strictly ascending")
    if amplitude is None and solver.transfer.amplitude_dependent:
        amplitude = float(solver.transfer.levels[0])
    prob = solver.problem
    hists = [track_branch(solver, j, speeds, amplitude, prob.mode_name(j), tol) for j in branches]
    _drop_duplicates(hists)
    best = None
    for h in hists:
        c = critical_crossing(solver, h, amplitude, tol)
        if c is not None and (best is None or c[0] < best[0]):
            best = (c[0], c[1], h.name)
    if best is None:
        return LinearFlutterResult(speeds, hists, None, None, None, None, None, dict(solver.stats), amplitude)
    Uc, pt, name = best
    mode = flutter_mode(prob.deck, solver.deck_motion(pt.x), prob.model)
    return LinearFlutterResult(speeds, hists, Uc, pt.frequency, name, mode, pt, dict(solver.stats), amplitude)


# ---------------------------------------------------------------------------------------------------
# nonlinear full mode (Fig. 2)
def _normalise_shape(r: np.ndarray, i_max: int) -> np.ndarray:
    ref = r[i_max]
    if not ref > 0:
        raise ValueError("the amplitude shape vanishes at the amplitude-search location x_max")
    return r / ref


def shape_convergence(r_new, r_old, floor=1e-2) -> float:
    """max over deck nodes of Eq. 19, mu(x) = |r_{d+1}(x) - r_d(x)| / r_d(x), for shapes normalised to 1
    at x_max; the denominator is floored at ``floor`` (nodes at supports have r = 0)."""
    return float(np.max(np.abs(r_new - r_old) / np.maximum(np.abs(r_old), floor)))


def amplitude_point(solver, U, A, lam_ref, x_ref, shape0, i_max, dof="alpha", scheme="merged",
                    tol_omega=1e-6, tol_shape=1e-3, maxit=60, shape_mode="iterate") -> BranchPoint:
    """The branch at speed U and amplitude A at x_max (Fig. 2 steps 3-10).

    ``shape0``: starting amplitude shape (normalised at ``i_max``; Eq. 18 for a cold start).
    ``shape_mode``: "iterate" (the paper), "fixed" (keep ``shape0``: Eq. 18 only) or "uniform"
    (every deck node at A; the section-model equivalence). Returns a BranchPoint with ``shape`` the
    converged normalised shape; node amplitudes are ``A * shape``."""
    c = AMPLITUDE_COMPONENT[dof]
    shape = np.asarray(shape0, dtype=float).copy()
    if shape_mode == "uniform":
        shape = np.ones_like(shape)
    omega = lam_ref.imag
    lam_est = lam_ref
    freq_ok = False
    it_total = 0
    try:
        for it in range(1, maxit + 1):
            it_total = it
            lam, x = eig_step(solver, U, omega, A * shape, lam_est, lam_ref, x_ref)
            freq_ok = abs(lam.imag - omega) <= tol_omega * abs(omega)
            if shape_mode == "iterate":
                new_shape = _normalise_shape(np.abs(solver.deck_motion(x)[:, c]), i_max)
            else:
                new_shape = shape
            if scheme == "nested" and not freq_ok:  # inner loop: frequency first, shape held
                omega, lam_est = lam.imag, lam
                continue
            mu = shape_convergence(new_shape, shape)
            if freq_ok and mu < tol_shape:
                return BranchPoint(U, complex(lam), x, it, True, shape, A)
            omega, lam_est, shape = lam.imag, lam, new_shape
    except ValueError:
        return BranchPoint(U, complex(np.nan, np.nan), x_ref, it_total, False, shape, A)
    return BranchPoint(U, complex(np.nan, np.nan), x_ref, it_total, False, shape, A)


@dataclass
class NonlinearResult:
    """xi_j(A, U), omega_j(A, U), A_r,x(A, U) of one branch and its LCOs (Fig. 2 step 13)."""

    branch: str
    mode: int
    speeds: np.ndarray  # (n_U,)
    amplitudes: np.ndarray  # (n_A,) rad (or m) at x_max
    damping: np.ndarray  # (n_A, n_U)
    frequency: np.ndarray  # (n_A, n_U) Hz
    node_amplitude: np.ndarray  # (n_A, n_U, n_deck) A_r,x
    iterations: np.ndarray  # (n_A, n_U) eigen solves per grid point
    converged: np.ndarray  # (n_A, n_U) bool
    x_max: dict  # {"index", "node_id", "x"}
    deck_x: np.ndarray
    amplitude_dof: str
    lco: list
    stats: dict
    seconds: float
    structural_damping: dict
    #: the branch point (eigenvalue, eigenvector) at each LCO of ``lco`` (same order; the nearest grid point
    #: where the refinement did not converge): the motion a time-domain run can start in (time.flutter_start)
    lco_points: list = field(default_factory=list)

    def to_json(self) -> dict:
        deg = self.amplitude_dof == "alpha"
        conv = (lambda a: np.rad2deg(a)) if deg else (lambda a: a)
        return {
            "branch": self.branch, "mode": self.mode + 1, "speeds": self.speeds,
            "amplitudes_deg" if deg else "amplitudes_m": conv(self.amplitudes),
            "damping_ratio": self.damping, "frequency": self.frequency,
            "iterations": self.iterations, "converged": self.converged, "x_max": self.x_max,
            "deck_x": self.deck_x,
            "node_amplitude_deg" if deg else "node_amplitude_m": conv(self.node_amplitude),
            "lco": self.lco, "stats": self.stats, "seconds": self.seconds,
            "structural_damping": self.structural_damping,
        }


def search_location(solver, j: int, dof: str = "alpha") -> int:
    """x_max,j: deck node of the largest amplitude-dof motion of structural mode j (step 2)."""
    _, x0 = solver.start(j)
    r = np.abs(solver.deck_motion(x0)[:, AMPLITUDE_COMPONENT[dof]])
    if r.max() <= 0:
        raise ValueError(f"structural mode {j + 1} has no deck {dof} motion: no amplitude-search location")
    return int(np.argmax(r))


@single_blas_thread
def nonlinear_scan(solver, speeds, amplitudes, branch: int, *, scheme: str = "merged", shape_mode="iterate",
                   tol_omega=1e-6, tol_shape=1e-3, refine: bool = True, progress: bool = True,
                   name: str | None = None) -> NonlinearResult:
    """Nonlinear full-mode (or multimode) scan of branch ``branch`` (0-based structural mode) over the
    (amplitude, speed) grid (Fig. 2 steps 1-13), with warm starts: the first amplitude at each speed
    starts from the previous speed's, every other amplitude from the previous amplitude at the same
    speed (eigenvalue, mode and amplitude shape).

    LCOs: zeros of xi(., U) along the amplitude grid, refined by Brent's method on the amplitude when
    ``refine``; ``stable`` where the damping increases through zero with amplitude. Each LCO carries the
    span-wise amplitude of the amplitude dof and of h (Fig. 15)."""
    t_start = time.perf_counter()
    stats0 = dict(solver.stats)
    speeds = np.asarray(speeds, dtype=float)
    amplitudes = np.asarray(amplitudes, dtype=float)
    if np.any(np.diff(speeds) <= 0) or np.any(np.diff(amplitudes) <= 0) or amplitudes[0] <= 0:
        raise ValueError("speeds and amplitudes must be strictly ascending (amplitudes positive)")
    prob = solver.problem
    dof = solver.transfer.amplitude_dof
    c = AMPLITUDE_COMPONENT[dof]
    i_max = search_location(solver, branch, dof)
    set_branch_identity(solver, branch)
    lam0, x0 = solver.start(branch)
    shape0 = _normalise_shape(np.abs(solver.deck_motion(x0)[:, c]), i_max)  # Eq. 18
    nA, nU, nd = len(amplitudes), len(speeds), prob.deck.n_deck
    damp = np.full((nA, nU), np.nan)
    freq = np.full((nA, nU), np.nan)
    nodeA = np.full((nA, nU, nd), np.nan)
    iters = np.zeros((nA, nU), dtype=int)
    conv = np.zeros((nA, nU), dtype=bool)
    pts = [[None] * nU for _ in range(nA)]
    bar = ProgressBar(nA * nU, f"{name or prob.mode_name(branch)} {solver.kind}", enabled=progress)
    kw = dict(dof=dof, scheme=scheme, tol_omega=tol_omega, tol_shape=tol_shape, shape_mode=shape_mode)
    first = start_branch(solver, branch, float(speeds[0]), amplitudes[0] * shape0)  # homotopy from mode j
    first.shape = shape0
    if not first.converged:
        first = BranchPoint(0.0, lam0, x0, shape=shape0)
    for i, U in enumerate(speeds):
        prev = first
        for k, A in enumerate(amplitudes):
            if k > 0 and pts[k - 1][i] is not None:
                prev = pts[k - 1][i]
            elif i > 0 and pts[k][i - 1] is not None:
                prev = pts[k][i - 1]
            pt = amplitude_point(solver, float(U), float(A), prev.lam, prev.x, prev.shape, i_max, **kw)
            if not pt.converged and prev is not first and prev.U != U:
                # a large speed step: continue at the previous speed's amplitude shape via half steps
                mid = amplitude_point(solver, 0.5 * (prev.U + U), float(A), prev.lam, prev.x, prev.shape, i_max, **kw)
                if mid.converged:
                    pt = amplitude_point(solver, float(U), float(A), mid.lam, mid.x, mid.shape, i_max, **kw)
            iters[k, i] = pt.iterations
            if pt.converged:
                pts[k][i] = pt
                damp[k, i], freq[k, i] = pt.damping, pt.frequency
                nodeA[k, i] = A * pt.shape
                conv[k, i] = True
            bar.update(1, f"U={U:.4g} A={np.rad2deg(A) if dof == 'alpha' else A:.4g}")
        if pts[0][i] is not None:
            first = pts[0][i]
    bar.close()
    lcos, lco_points = [], []
    for i, U in enumerate(speeds):
        for k in range(nA - 1):
            d0, d1 = damp[k, i], damp[k + 1, i]
            if not (np.isfinite(d0) and np.isfinite(d1)) or (d0 > 0) == (d1 > 0):
                continue
            stable = d1 > d0
            A0, A1 = amplitudes[k], amplitudes[k + 1]
            t = d0 / (d0 - d1)
            A_lco = A0 + t * (A1 - A0)
            pt = None
            if refine:
                base = pts[k][i]

                def xi_of(A, base=base, U=float(U)):
                    p = amplitude_point(solver, U, float(A), base.lam, base.x, base.shape, i_max, **kw)
                    if not p.converged:
                        raise ValueError("not converged")
                    return p.damping

                try:
                    A_lco = brentq(xi_of, A0, A1, xtol=1e-6 * A1, rtol=1e-8)
                    pt = amplitude_point(solver, float(U), float(A_lco), base.lam, base.x, base.shape, i_max, **kw)
                except ValueError:
                    pt = None
            if pt is not None and pt.converged:
                f_lco, shape = pt.frequency, pt.shape
                h_amp = np.abs(solver.deck_motion(pt.x)[:, 0]) / max(abs(solver.deck_motion(pt.x)[i_max, c]), 1e-300)
            else:
                f_lco = freq[k, i] + t * (freq[k + 1, i] - freq[k, i])
                shape = pts[k][i].shape
                xk = solver.deck_motion(pts[k][i].x)
                h_amp = np.abs(xk[:, 0]) / max(abs(xk[i_max, c]), 1e-300)
            span = {"x": prob.deck.x, "node_ids": prob.model.node_ids[prob.deck.nodes]}
            if dof == "alpha":
                span["alpha_deg"] = np.rad2deg(A_lco * shape)
                span["h_m"] = A_lco * h_amp  # vertical amplitude per the same mode scaling (m per rad * rad)
            else:
                span[f"{dof}_m"] = A_lco * shape
            lcos.append({"speed": float(U),
                         "amplitude_deg" if dof == "alpha" else "amplitude_m":
                             float(np.rad2deg(A_lco)) if dof == "alpha" else float(A_lco),
                         "frequency": float(f_lco), "stable": bool(stable), "span": span})
            lco_points.append(pt if pt is not None and pt.converged else pts[k][i])
    stats = {k: v - stats0.get(k, 0) for k, v in solver.stats.items()}
    stats.update({"grid_points": nA * nU, "converged_points": int(conv.sum()),
                  "eigen_solves_per_point": float(iters[conv].mean()) if conv.any() else None,
                  "clamped_low": solver.transfer.clamped_low, "clamped_high": solver.transfer.clamped_high})
    secs = time.perf_counter() - t_start
    stats["eigen_solves_per_second"] = stats["eigen_solves"] / secs if secs > 0 else None
    xm = {"index": i_max, "node_id": int(prob.model.node_ids[prob.deck.nodes[i_max]]), "x": float(prob.deck.x[i_max])}
    return NonlinearResult(name or prob.mode_name(branch), branch, speeds, amplitudes, damp, freq, nodeA, iters, conv,
                           xm, prob.deck.x, dof, lcos, stats, secs, dict(prob.rayleigh), lco_points)
