"""Critical time step of the explicit central-difference solver.

Undamped central differences are stable for ``dt <= 2/omega_max``; with a damping ratio ``xi`` at
``omega_max`` the limit is ``dt <= (2/omega_max)(sqrt(1 + xi^2) - xi)`` (docs/references.md). This holds for
the solver's lagged-velocity damping exactly: the modal recursion ``u+ - 2u + u- + 2 xi h (u - u-) +
h^2 u = 0`` (``h = omega dt``) has its roots in the unit disc iff ``h < 2(sqrt(1 + xi^2) - xi)``
(Jury's test: ``p(-1) = 4 - 4 xi h - h^2 > 0``). With Rayleigh damping ``xi(omega) = alpha/(2 omega) +
beta omega/2``, evaluated at ``omega_max`` (beta makes it the governing term).

``omega_max`` is bounded (default, :func:`gershgorin_frequency_bound`) by Gershgorin's theorem on the
mass-scaled tangent ``S = M^-1/2 K M^-1/2`` of the independent DOFs at the initial state (``M`` the
block-diagonal lumped mass with the rigid-link clusters, ``K`` the tangent of the solver's geometry):
``omega_max^2 = lambda_max(S) <= max_i sum_j |S_ij|``. It uses the assembled nodal masses, so a light
element (a hanger) between heavy nodes does not set the step. The alternative element bound
(:func:`element_frequency_bound`) is the largest frequency of any element alone on its own lumped masses (Irons'
theorem: ``lambda_max(K, M) <= max_e lambda_max(K_e, M_e)`` when ``M = sum M_e + extra >= 0``; nodal
masses, secondary dead load and rigid-link clusters only lower it):

* truss/cable: ``2 sqrt(k/(m L))`` with ``k = EA/L_u + max(N, 0)/l`` (axial plus the taut-string term),
  element mass ``m L`` (``dt = L/c`` for the axial wave);
* beam: axial ``(2/L) sqrt(EA/m)``, torsion ``(2/L) sqrt(GJ/I_p)``, bending in each plane
  ``sqrt(EI/(m L^4) max(48 + 6/a, 2/a))`` with the element's own nodal rotary inertia ``J = a m L^3``
  (lumped Euler-Bernoulli element, docs/references.md);
* grounded spring: ``sqrt(k/m_node)`` (the node's whole lumped mass).

With the ``lowpass`` damping model (the default of the solver, ``docs/explicit-solver.md``) the stiffness
damping force passes through the first-order filter ``g(n) = g(n-1) + kappa (beta K v(n-1/2) - g(n-1))``,
``kappa = 1 - exp(-omega_c dt)``; the modal recursion then has three states ``(x(n), v(n-1/2), g(n-1))``
(:func:`lowpass_step_matrix`) and its limit (:func:`lowpass_limit`) is found by bisection on the spectral
radius over the frequencies up to ``omega_max``: about ``2/omega_max / sqrt(1 + beta omega_c)`` (the
filter's lag adds the stiffness ``beta omega_c K`` to the modes far above the cut-off and damps them with
``alpha/(2 w) + beta omega_c^2/(2 w)`` only), instead of ``~1/(omega_max xi)`` for ``beta K`` itself.

The bound is conservative (a few per cent to tens of per cent above the assembled ``omega_max``, see
``tests/time/test_explicit_stability.py`` where it is checked against power iteration on
``M^-1 K``). ``dt="auto"`` takes ``SAFETY`` times the bound's limit: the margin covers stiffening of
cables and the geometric stiffness of beams under large motion (``large-deformation``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taichi_flutter.fem.damping import DAMPING_MODELS, DEFAULT_DAMPING_MODEL
from taichi_flutter.fem.mass import beam_rotary_inertia

SAFETY = 0.8
"""``dt="auto"`` = SAFETY x the damped element-bound limit (the smallest over the cases)."""


@dataclass
class StabilityBound:
    """Element-bound estimate of the highest frequency and the resulting time-step limits.

    omega_max : rad/s, the bound; which : 'truss 17 axial' etc. (the governing element, user ids)
    dt_undamped : 2 / omega_max
    xi : (C,) damping ratio of each case at omega_max (of the damping model)
    dt_critical : (C,) damped limit per case; dt_limit = min over the cases
    damping_model : ``rayleigh`` or ``lowpass``; cutoff : (C,) the low-pass cut-off (rad/s; inf: none)
    """

    omega_max: float
    which: str
    dt_undamped: float
    xi: np.ndarray
    dt_critical: np.ndarray
    damping_model: str = "rayleigh"
    cutoff: np.ndarray | None = None

    @property
    def dt_limit(self) -> float:
        return float(np.min(self.dt_critical))

    @property
    def dt_auto(self) -> float:
        return SAFETY * self.dt_limit


def damped_limit(omega_max: float, xi) -> np.ndarray:
    """``(2/omega_max)(sqrt(1 + xi^2) - xi)`` (s)."""
    xi = np.asarray(xi, dtype=float)
    return (2.0 / omega_max) * (np.sqrt(1.0 + xi**2) - xi)


def element_frequency_bound(system, truss_axial_force: np.ndarray | None = None) -> tuple[float, str]:
    """Upper bound of the highest natural frequency (rad/s) from element bounds, and the governing element.

    ``truss_axial_force`` (T,): axial forces at the initial state (tension positive) for the taut-string
    term; None: from the unstressed lengths at the reference geometry.
    """
    model = system.model
    candidates = []  # (omega, description)
    bp = model.beam_properties()
    if len(model.beams):
        L = model.beam_lengths()
        m = bp["mass_per_length"]
        Jy, Jz, _ = beam_rotary_inertia(model, bool(system.mass.rotary_floor_raised.any()))
        with np.errstate(divide="ignore", invalid="ignore"):
            axial = 2.0 * np.sqrt(bp["EA"] / m) / L
            torsion = 2.0 * np.sqrt(bp["GJ"] / bp["polar_mass_per_length"]) / L
            bend = []
            for J, EI in ((Jy, bp["EIy"]), (Jz, bp["EIz"])):
                a = J / (2.0 * m * L**2)  # nodal J = J_per_length L / 2 = a m L^3
                bend.append(np.sqrt(EI / (m * L**4) * np.maximum(48.0 + 6.0 / a, 2.0 / a)))
        for name, w in (("axial", axial), ("torsion", torsion), ("bending y", bend[0]), ("bending z", bend[1])):
            w = np.where(np.isfinite(w), w, np.inf)
            k = int(np.argmax(w))
            candidates.append((float(w[k]), f"beam {int(model.beams.ids[k])} {name}"))
    tr = model.trusses
    if len(tr):
        L = model.truss_lengths()
        EA = tr.E * tr.A
        if truss_axial_force is None:
            N = EA * (L - tr.unstressed_length) / tr.unstressed_length
        else:
            N = np.asarray(truss_axial_force, dtype=float)
        k = EA / tr.unstressed_length + np.maximum(N, 0.0) / L
        with np.errstate(divide="ignore", invalid="ignore"):
            w = 2.0 * np.sqrt(k / (tr.mass_per_length * L))
        w = np.where(np.isfinite(w), w, np.inf)
        j = int(np.argmax(w))
        candidates.append((float(w[j]), f"truss {int(tr.ids[j])} axial"))
    springs = model.springs
    if springs.any():
        mt = system.mass.translational
        mr = np.diagonal(system.mass.rotational, axis1=1, axis2=2)
        mass6 = np.concatenate([mt, mr], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.sqrt(np.where(springs > 0, springs / mass6, 0.0))
        w = np.where(np.isfinite(w), w, np.inf)
        n, d = np.unravel_index(int(np.argmax(w)), w.shape)
        candidates.append((float(w[n, d]), f"spring at node {int(model.node_ids[n])} dof {d}"))
    if not candidates:
        raise ValueError(f"{model.source or model.name}: no elements: no time-step limit")
    omega, which = max(candidates, key=lambda c: c[0])
    if not np.isfinite(omega):
        raise ValueError(f"{model.source or model.name}: {which} has no mass: the explicit time step is zero "
                         "(give it mass or rotary inertia)")
    return omega, which


def gershgorin_frequency_bound(system, K, M) -> tuple[float, str]:
    """``sqrt(max_i sum_j |S_ij|)``, ``S = M^-1/2 K_sym M^-1/2`` (reduced DOFs), and the governing DOF.

    ``M`` must be block diagonal by node (lumped, rigid-link clusters); its node blocks are inverted by
    their eigen-decomposition.
    """
    import scipy.sparse as sp

    dm = system.dofs
    n_free = dm.n_free
    node_of = dm.free_full // 6
    M = sp.csr_matrix(M)
    rows, cols, vals = [], [], []
    order = np.argsort(node_of, kind="stable")
    bounds = np.flatnonzero(np.diff(np.concatenate([[-1], node_of[order], [-2]])))
    for a, b in zip(bounds[:-1], bounds[1:]):
        idx = order[a:b]
        blk = M[idx][:, idx].toarray()
        w, V = np.linalg.eigh(0.5 * (blk + blk.T))
        if w.min() <= 0:
            node = int(system.model.node_ids[node_of[idx[0]]])
            raise ValueError(f"{system.model.source or system.model.name}: node {node} has no mass on some free "
                             "DOF: the explicit time step is zero")
        D = (V / np.sqrt(w)) @ V.T
        ii, jj = np.meshgrid(idx, idx, indexing="ij")
        rows.append(ii.ravel()), cols.append(jj.ravel()), vals.append(D.ravel())
    Dm = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_free, n_free))
    S = Dm @ (0.5 * (K + K.T)) @ Dm
    row = np.asarray(abs(S).sum(axis=1)).ravel()
    i = int(np.argmax(row))
    return float(np.sqrt(row[i])), f"Gershgorin row of {dm.describe(i)}"


def lowpass_step_matrix(omega, dt: float, alpha, beta, cutoff) -> np.ndarray:
    """(..., 3, 3) one step of the solver's modal recursion with low-pass stiffness damping, acting on
    ``(x(n), v(n-1/2), g(n-1))`` (broadcast over ``omega``, ``alpha``, ``beta``, ``cutoff``):
    ``g(n) = (1-k) g(n-1) + k beta w^2 v(n-1/2)``, ``v(n+1/2) = v(n-1/2) + dt (-w^2 x(n) - g(n) - alpha
    v(n-1/2))``, ``x(n+1) = x(n) + dt v(n+1/2)``, ``k = 1 - exp(-cutoff dt)`` (``cutoff`` inf: k = 1, the
    Rayleigh recursion)."""
    w2 = np.asarray(omega, dtype=float) ** 2
    alpha, beta, cutoff = (np.asarray(a, dtype=float) for a in (alpha, beta, cutoff))
    k = -np.expm1(-cutoff * dt)
    c = 1.0 - dt * alpha - dt * k * beta * w2
    zero = np.zeros(np.broadcast(w2, alpha, beta, cutoff).shape)
    one = 1.0 + zero
    rows = [[one - dt * dt * w2, dt * c, -dt * dt * (1.0 - k)],
            [-dt * w2, c, -dt * (1.0 - k)],
            [zero, k * beta * w2, 1.0 - k]]
    return np.stack([np.stack([a + zero for a in r], axis=-1) for r in rows], axis=-2)


def lowpass_limit(omega_max: float, alpha, beta, cutoff, n_grid: int = 96, rel_tol: float = 1e-6) -> np.ndarray:
    """(C,) largest dt (s) at which every mode up to ``omega_max`` of :func:`lowpass_step_matrix` has
    spectral radius <= 1 (bisection to ``rel_tol``; frequencies on a log grid from omega_max/1000, the
    top included). Cases without a filter get the closed form :func:`damped_limit`."""
    alpha = np.atleast_1d(np.asarray(alpha, dtype=float))
    beta = np.broadcast_to(np.asarray(beta, dtype=float), alpha.shape)
    cutoff = np.broadcast_to(np.asarray(cutoff, dtype=float), alpha.shape)
    xi = alpha / (2.0 * omega_max) + beta * omega_max / 2.0
    out = damped_limit(omega_max, xi)
    w = omega_max * np.geomspace(1e-3, 1.0, n_grid)
    for c in np.flatnonzero(np.isfinite(cutoff) & (beta > 0)):
        lo, hi = 0.0, 2.0 / omega_max
        while hi - lo > rel_tol * hi:
            mid = 0.5 * (lo + hi)
            rho = np.abs(np.linalg.eigvals(lowpass_step_matrix(w, mid, alpha[c], beta[c], cutoff[c]))).max()
            lo, hi = (mid, hi) if rho <= 1.0 + 1e-9 else (lo, mid)
        out[c] = lo
    return out


def stability_bound(system, alpha, beta, truss_axial_force=None, K=None, M=None,
                    damping_model: str = DEFAULT_DAMPING_MODEL, cutoff=None) -> StabilityBound:
    """Bound of omega_max and the damped limits for per-case damping coefficients (C,): Gershgorin on
    the reduced tangent ``K`` and mass ``M`` when given, else the element bound. ``damping_model``:
    ``lowpass`` (default, as the solver; ``cutoff`` (C,) rad/s, default
    :func:`taichi_flutter.fem.damping.lowpass_cutoff`) or ``rayleigh`` (``beta K`` unfiltered). ``alpha``,
    ``beta`` and ``cutoff`` are the kernel's (:func:`taichi_flutter.fem.damping.kernel_damping`)."""
    from taichi_flutter.fem.damping import lowpass_cutoff, lowpass_damping_ratio

    if damping_model not in DAMPING_MODELS:
        raise ValueError(f"damping_model must be one of {DAMPING_MODELS}, got {damping_model!r}")
    if K is not None and M is not None:
        omega, which = gershgorin_frequency_bound(system, K, M)
    else:
        omega, which = element_frequency_bound(system, truss_axial_force)
    alpha = np.atleast_1d(np.asarray(alpha, dtype=float))
    beta = np.broadcast_to(np.atleast_1d(np.asarray(beta, dtype=float)), alpha.shape)
    if not omega > 0:  # no stiffness (a free rigid body): only the lagged mass damping limits dt (dt alpha < 2)
        with np.errstate(divide="ignore"):
            limit = np.where(alpha > 0, 2.0 / alpha, np.inf)
        return StabilityBound(0.0, "no stiffness", np.inf, np.zeros(alpha.shape), limit, damping_model,
                              np.full(alpha.shape, np.inf))
    if damping_model == "rayleigh":
        xi = alpha / (2.0 * omega) + beta * omega / 2.0
        return StabilityBound(omega, which, 2.0 / omega, xi, damped_limit(omega, xi), damping_model,
                              np.full(alpha.shape, np.inf))
    cut = lowpass_cutoff(alpha, beta) if cutoff is None else np.broadcast_to(np.asarray(cutoff, float), alpha.shape)
    xi = lowpass_damping_ratio(omega, alpha, beta, cut)
    return StabilityBound(omega, which, 2.0 / omega, xi, lowpass_limit(omega, alpha, beta, cut), damping_model,
                          np.array(cut, dtype=float))


def power_iteration_omega_max(K, M, tol: float = 1e-10, max_iter: int = 20000, seed: int = 0) -> float:
    """Largest ``sqrt(lambda)`` of ``K x = lambda M x`` by power iteration on ``M^-1 K_sym`` (rad/s).

    ``K`` (reduced tangent, made symmetric) and ``M`` (reduced mass, block diagonal, SPD) are SciPy sparse
    matrices. Iterates on ``y = M^{1/2} x`` with the symmetric ``M^-1/2 K M^-1/2`` (Cholesky of the
    small diagonal blocks via a dense factor of M's block structure: a sparse LU solve of M here).
    Stops when the Rayleigh quotient changes by less than ``tol`` relative.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    K = 0.5 * (K + K.T)
    M = sp.csc_matrix(M)
    lu = spla.splu(M)
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(K.shape[0])
    lam_old = 0.0
    lam = 0.0
    for _ in range(max_iter):
        y = lu.solve(K @ x)
        lam = float(x @ (K @ x)) / float(x @ (M @ x))
        nrm = np.sqrt(float(y @ (M @ y)))
        x = y / nrm
        if abs(lam - lam_old) <= tol * abs(lam):
            break
        lam_old = lam
    return float(np.sqrt(max(lam, 0.0)))
