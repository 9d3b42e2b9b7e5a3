"""2-DOF section-model flutter in the frequency domain (p-k iteration) and amplitude-dependent LCOs.

Section (Theodorsen's notation, half-chord b = B/2): heave h of the elastic axis (positive *up* here, the
package's sense) and pitch alpha (nose-up). The elastic axis lies ``a`` half-chords aft of mid-chord,
the centre of mass ``x_a`` half-chords aft of the elastic axis; I is the polar mass moment about the
elastic axis; f_h, f_a are the uncoupled natural frequencies sqrt(K_h/m), sqrt(K_a/I) / (2 pi):

    M = [[m, -S], [-S, I]], S = m x_a b;  K = diag(m w_h^2, I w_a^2);  C = diag(2 xi_h m w_h, 2 xi_a I w_a).

Aerodynamic forces act at mid-chord (the reference point of the FDs); with the mid-chord motion
(h + a b alpha, 0, alpha) = T q they are transferred to the elastic axis by T^T (lift L,
moment M + a b L).

p-k method: at speed U and trial frequency w the harmonic aerodynamic matrix A(w) = T^T q (Df N * Q(K)) T,
K = B w / U, is split into stiffness Re A and damping Im A / w; the eigenvalue s of
M s^2 + (C - Im A / w) s + (K - Re A) nearest the branch gives the next w = Im s, until converged.
Damping ratio xi = -Re s / |s|; at xi = 0 the solution is exact harmonic flutter. Branches are followed
by eigenvector MAC and frequency from the structural modes near still air, whatever speeds are asked
(:func:`tracking_grid`), and the sweep says whether it found flutter in the range, none, or a branch
already unstable at its lowest speed (``status``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq

from taichi_flutter.aero.fd import force_scale


@dataclass
class Section:
    """2-DOF section parameters (SI; see module docstring).

    Parameters
    ----------
    B : deck width (m), = 2 b
    m : mass per unit span (kg/m)
    I : polar mass moment per unit span about the elastic axis (kg m^2/m)
    fh, fa : uncoupled heave / pitch natural frequencies (Hz)
    xi_h, xi_a : structural damping ratios (-)
    rho : air density (kg/m^3)
    a : elastic axis aft of mid-chord (half-chords)
    xa : centre of mass aft of the elastic axis (half-chords)
    """

    B: float
    m: float
    I: float
    fh: float
    fa: float
    xi_h: float = 0.0
    xi_a: float = 0.0
    rho: float = 1.225
    a: float = 0.0
    xa: float = 0.0

    def __post_init__(self):
        for name in ("B", "m", "I", "fh", "fa", "rho"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"section parameter {name} = {v!r} must be positive")
        for name in ("xi_h", "xi_a"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0 <= v < 1):
                raise ValueError(f"section parameter {name} = {v!r} must be in [0, 1)")
        S = self.m * self.xa * self.b
        if self.I * self.m - S**2 <= 0:
            raise ValueError(f"section: I = {self.I!r} must exceed m (x_a b)^2 = {S**2 / self.m!r} "
                             "(mass matrix not positive definite)")

    @property
    def b(self) -> float:
        return 0.5 * self.B

    @classmethod
    def from_nondimensional(cls, mu, r2, sigma, a=0.0, xa=0.0, b=1.0, omega_a=1.0, rho=1.0, xi=0.0):
        """Typical section from mu = m/(pi rho b^2), r^2 = I/(m b^2), sigma = w_h/w_a."""
        m = mu * np.pi * rho * b**2
        fa = omega_a / (2 * np.pi)
        return cls(B=2 * b, m=m, I=r2 * m * b**2, fh=sigma * fa, fa=fa, xi_h=xi, xi_a=xi, rho=rho,
                   a=a, xa=xa)

    def structural_matrices(self):
        """(M, C, K), each (2, 2), DOFs (h up, alpha nose-up) at the elastic axis."""
        wh, wa = 2 * np.pi * self.fh, 2 * np.pi * self.fa
        S = self.m * self.xa * self.b
        M = np.array([[self.m, -S], [-S, self.I]])
        K = np.diag([self.m * wh**2, self.I * wa**2])
        C = np.diag([2 * self.xi_h * self.m * wh, 2 * self.xi_a * self.I * wa])
        return M, C, K

    def aero_transform(self) -> np.ndarray:
        """T (3, 2): elastic-axis DOFs (h, alpha) -> mid-chord aerodynamic motions (h, p, alpha)."""
        return np.array([[1.0, self.a * self.b], [0.0, 0.0], [0.0, 1.0]])

    def to_dict(self):
        return asdict(self)


def aero_matrix(section: Section, aero, U: float, omega: float, amplitude=None) -> np.ndarray:
    """Harmonic aerodynamic matrix A (2, 2) complex: forces at the elastic axis = A q for q e^{i w t}."""
    K = section.B * omega / U
    Q = np.asarray(aero.transfer(np.array([K]), amplitude))[0]
    T = section.aero_transform()
    return T.T @ (0.5 * section.rho * U**2 * force_scale(section.B) * Q) @ T


def _mac(u, v):
    return abs(np.vdot(u, v)) ** 2 / (np.vdot(u, u).real * np.vdot(v, v).real)


def pk_solve(section: Section, aero, U, s0, vec0, amplitude=None, tol=1e-11, maxit=40):
    """p-k iteration of one branch at speed U, continuing from eigenvalue ``s0`` and mode ``vec0``.

    ``s0`` is the branch's eigenvalue at a nearby speed (complex, rad/s; a real number is read as the
    frequency i*omega). Among the eigenvalues of each iteration the one nearest ``s0`` (relative
    distance) and most alike ``vec0`` (MAC) is followed; the frequency is iterated to a fixed point
    (secant-accelerated after 4 plain steps).

    Returns (s, vec) with s the complex eigenvalue (rad/s) and vec the (2,) mode shape; (nan, vec0) when
    the aerodynamic model is undefined there (e.g. reduced velocity outside an FD table's range) or the
    iteration does not converge in ``maxit`` steps.
    """
    M, C, K = section.structural_matrices()
    Minv = np.linalg.inv(M)
    Z = np.zeros((2, 2))
    s0 = complex(s0) if np.iscomplexobj(s0) else 1j * float(s0)

    def eig_at(omega):
        A = aero_matrix(section, aero, U, omega, amplitude)
        S = np.block([[Z, np.eye(2)], [-Minv @ (K - A.real), -Minv @ (C - A.imag / omega)]])
        lam, V = np.linalg.eig(S)
        cand = [i for i in range(4) if lam[i].imag > 1e-9 * abs(lam[i])]
        if not cand:
            raise ValueError("no oscillatory eigenvalue")
        score = [abs(lam[i] - s0) / abs(s0) + (1 - _mac(V[:2, i], vec0)) for i in cand]
        i = cand[int(np.argmin(score))]
        return lam[i], V[:2, i] / V[:2, i][np.argmax(abs(V[:2, i]))]

    omega = s0.imag
    hist = []
    try:
        for it in range(maxit):
            s, v = eig_at(omega)
            g = s.imag - omega
            if abs(g) <= tol * omega:
                return s, v
            hist.append((omega, g))
            w_new = s.imag
            if len(hist) >= 4 and hist[-1][1] != hist[-2][1]:
                (w1, g1), (w2, g2) = hist[-2], hist[-1]
                w_sec = w2 - g2 * (w2 - w1) / (g2 - g1)
                if 0.5 * omega < w_sec < 2 * omega:
                    w_new = w_sec
            omega = w_new
    except ValueError:
        return np.nan + 0j, vec0
    return np.nan + 0j, vec0  # no fixed point found (e.g. a heavily damped branch past coalescence)


def _continue(section, aero, U0, U1, s_prev, v_prev, amplitude, depth=0):
    """Follow a branch from (U0, s_prev, v_prev) to U1, halving the step where it changes abruptly."""
    s, v = pk_solve(section, aero, U1, s_prev, v_prev, amplitude)
    if np.isnan(s) or depth >= 4:
        return s, v
    if abs(s - s_prev) > 0.1 * abs(s_prev) or _mac(v, v_prev) < 0.8:
        Um = 0.5 * (U0 + U1)
        sm, vm = _continue(section, aero, U0, Um, s_prev, v_prev, amplitude, depth + 1)
        if np.isnan(sm):
            return s, v
        return _continue(section, aero, Um, U1, sm, vm, amplitude, depth + 1)
    return s, v


def damping_ratio(s):
    return -s.real / abs(s)


def structural_modes(section: Section):
    """Undamped coupled modes (omega (2,), vectors (2, 2) as columns), ascending."""
    M, C, K = section.structural_matrices()
    w2, V = np.linalg.eig(np.linalg.solve(M, K))
    order = np.argsort(w2.real)
    return np.sqrt(w2.real[order]), V[:, order].real


#: status words of a flutter sweep (JSON ``status`` and the printed line of ``section-flutter``)
FLUTTER = "flutter"                        # a zero-damping crossing inside the speed range
DIVERGENCE = "divergence"                  # no flutter below the static divergence speed, in the range
STABLE = "stable"                          # every branch damped throughout the range
UNSTABLE_FROM_START = "unstable_from_start"  # a branch already negative at the lowest speed


@dataclass
class FlutterResult:
    speeds: np.ndarray  # (n_U,) m/s
    frequency: np.ndarray  # (n_branches, n_U) Hz (nan where undefined; 0 where overdamped)
    damping: np.ndarray  # (n_branches, n_U) damping ratio (1 where overdamped: a real root)
    critical_speed: float | None
    critical_frequency: float | None  # Hz
    critical_branch: int | None
    branch_names: list
    status: str = STABLE
    crossing_below_range: float | None = None  # m/s: the crossing met on the way up from still air
    divergence_speed: float | None = None  # m/s, static torsional divergence (closed form)

    def to_json(self) -> dict:
        return {
            "status": self.status,
            "critical_speed": self.critical_speed,
            "critical_frequency": self.critical_frequency,
            "critical_branch": self.critical_branch,
            "crossing_below_range": self.crossing_below_range,
            "divergence_speed": self.divergence_speed,
            "branches": [
                {"name": self.branch_names[j], "speed": self.speeds,
                 "frequency": self.frequency[j], "damping_ratio": self.damping[j]}
                for j in range(self.frequency.shape[0])
            ],
        }

    def describe(self) -> str:
        """One line: the status word, then the critical speed or why there is none."""
        lo, hi = self.speeds[0], self.speeds[-1]
        if self.status == FLUTTER:
            return (f"{FLUTTER}: critical speed {self.critical_speed:.4f} m/s, frequency "
                    f"{self.critical_frequency:.4f} Hz ({self.branch_names[self.critical_branch]} branch)")
        div = "" if self.divergence_speed is None else f"; static divergence at {self.divergence_speed:.4f} m/s"
        if self.status == DIVERGENCE:
            return f"{DIVERGENCE}: no flutter from {lo:g} m/s up to the static divergence speed{div}"
        if self.status == UNSTABLE_FROM_START:
            j = int(np.nanargmin(self.damping[:, 0]))
            below = ("" if self.crossing_below_range is None else
                     f"; zero damping at {self.crossing_below_range:.4f} m/s on the way up from still air")
            what = ("statically divergent" if self.frequency[j, 0] == 0 else
                    f"already at {100 * self.damping[j, 0]:.3g} % damping")
            return (f"{UNSTABLE_FROM_START}: the {self.branch_names[j]} branch is {what} at {lo:g} m/s: the "
                    f"critical speed is below the range{below}{div}")
        return f"{STABLE}: every branch damped from {lo:g} to {hi:g} m/s{div}"


#: lead-in and refinement of the internal speed grid: consecutive speeds differ by at most this ratio
MAX_SPEED_RATIO = 1.05
#: lowest reduced velocity U / (f_h B) of the lead-in for closed-form aerodynamics (near still air)
LEAD_IN_VR = 0.1


def tracking_grid(section: Section, aero, speeds) -> tuple[np.ndarray, np.ndarray]:
    """Internal speed grid of the branch continuation and the indices of ``speeds`` in it.

    The branches start from the still-air structural modes, which only hold near U = 0: the grid starts
    at the lowest speed the aerodynamic model is defined at for both modes (a table's lowest reduced
    velocity at the higher frequency; U / (f_h B) = 0.1 for closed forms) when that is below ``speeds``,
    and every step is at most 5 % of the speed, so no branch jumps onto the other between two of the
    user's speeds, whatever grid they give."""
    w0, _ = structural_modes(section)
    rng = getattr(aero, "Vr_range", None)
    if rng is not None:
        U0 = rng[0] * w0.max() / (2 * np.pi) * section.B * 1.01
    else:
        U0 = LEAD_IN_VR * section.fh * section.B
    pts = [float(U) for U in speeds]
    if U0 < pts[0] / MAX_SPEED_RATIO:
        n = int(np.ceil(np.log(pts[0] / U0) / np.log(MAX_SPEED_RATIO)))
        pts = list(U0 * (pts[0] / U0) ** (np.arange(n) / n)) + pts
    grid = [pts[0]]
    for U in pts[1:]:
        n = max(1, int(np.ceil(np.log(U / grid[-1]) / np.log(MAX_SPEED_RATIO) - 1e-9)))
        grid.extend(grid[-1] * (U / grid[-1]) ** (np.arange(1, n) / n))
        grid.append(U)
    grid = np.array(grid)
    idx = np.searchsorted(grid, np.asarray(speeds, dtype=float) - 1e-12 * np.asarray(speeds))
    return grid, idx


def _track(section, aero, grid, amplitude):
    """Both branches along ``grid`` by continuation from the structural modes; (2, n) lists of (s, vec)
    or None where the p-k iteration has no fixed point. Where the two land on one root, the branch that
    moved more is re-solved in finer steps; if it still lands there it is left undefined at that speed and
    continues from its last own value."""
    w0, V0 = structural_modes(section)
    states = [[None] * len(grid) for _ in range(2)]
    seed = [(1j * w0[j], V0[:, j].astype(complex), None) for j in range(2)]
    for i, U in enumerate(grid):
        new = []
        for j in range(2):
            sp, v, Up = seed[j]
            new.append(pk_solve(section, aero, U, sp, v, amplitude) if Up is None
                       else _continue(section, aero, Up, U, sp, v, amplitude))
        (s0, _), (s1, _) = new
        if np.isfinite(s0) and np.isfinite(s1) and abs(s0 - s1) <= 1e-6 * abs(s0):
            moved = [abs(new[j][0] - seed[j][0]) / abs(seed[j][0]) for j in range(2)]
            jb = int(np.argmax(moved))
            sp, v, Up = seed[jb]
            s, vec = (np.nan + 0j, v) if Up is None else _continue(section, aero, Up, U, sp, v, amplitude, depth=-3)
            if np.isfinite(s) and abs(s - new[1 - jb][0]) <= 1e-6 * abs(s):
                s = np.nan + 0j
            new[jb] = (s, vec)
        for j in range(2):
            s, vec = new[j]
            if np.isfinite(s):
                states[j][i] = (s, vec)
                seed[j] = (s, vec, U)
            elif np.isfinite(new[1 - j][0]):
                s_real = overdamped_root(section, aero, U, amplitude)
                if s_real is not None:  # the heavily damped branch turned aperiodic: xi = +-1, f = 0
                    states[j][i] = (s_real, vec)
    return states


def overdamped_root(section: Section, aero, U, amplitude=None):
    """The slowest real (non-oscillatory) eigenvalue at speed U in the quasi-steady limit (reduced
    frequency 1e-3 of the lower mode's), or None unless there are exactly two real eigenvalues (the other
    branch being the oscillatory pair) or where the aerodynamic model is undefined there. A heavily damped
    branch whose p-k iteration loses its oscillatory fixed point ends here; past static divergence the
    slowest real root is positive (damping ratio -1)."""
    M, C, K = section.structural_matrices()
    omega = 1e-3 * structural_modes(section)[0].min()
    try:
        A = aero_matrix(section, aero, U, omega, amplitude)
    except ValueError:
        return None
    Minv = np.linalg.inv(M)
    S = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ (K - A.real), -Minv @ (C - A.imag / omega)]])
    lam = np.linalg.eigvals(S)
    real = lam[np.abs(lam.imag) <= 1e-9 * np.abs(lam)].real
    return complex(real.max()) if real.size == 2 else None  # the other branch is the oscillatory pair


def divergence_speed(section: Section, aero) -> float | None:
    """Static torsional divergence speed (m/s) of the 2-DOF section, closed form, or None (no divergence:
    the steady moment slope about the elastic axis is not positive, or the model gives no static slopes).

    Steady aerodynamics add no stiffness in heave and the moment about the elastic axis
    q (B^2 dC_M/dalpha + a b B dC_L/dalpha) alpha (q = rho U^2 / 2, B-based slopes, lift at mid-chord
    a b ahead of the elastic axis), so the static stiffness matrix is triangular and its determinant
    vanishes at I w_a^2 = q (B^2 dC_M/dalpha + a b B dC_L/dalpha). Flat plate, a = 0: U_D^2 = I w_a^2 /
    (pi rho b^2)."""
    slopes = getattr(aero, "static_slopes", lambda: (None, None))()
    if slopes[0] is None or slopes[1] is None:
        return None
    dCL, dCM = slopes
    e = section.B**2 * dCM + section.a * section.b * section.B * dCL
    if not e > 0:
        return None
    return float(np.sqrt(2 * section.I * (2 * np.pi * section.fa) ** 2 / (section.rho * e)))


def flutter_analysis(section: Section, aero, speeds, amplitude=None) -> FlutterResult:
    """p-k sweep over ``speeds`` (ascending, m/s), the critical speed (first zero of a branch's damping,
    refined by Brent's method) and the status (:data:`FLUTTER`, :data:`STABLE`, :data:`UNSTABLE_FROM_START`,
    :data:`DIVERGENCE`). The branches are followed on :func:`tracking_grid` (from near still air, in steps of
    at most 5 %) and reported at ``speeds``."""
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or len(speeds) < 1 or np.any(np.diff(speeds) <= 0) or speeds[0] <= 0:
        raise ValueError(f"speeds must be positive and strictly ascending (got {speeds[:5]}...)")
    _, V0 = structural_modes(section)
    nb = 2
    grid, idx = tracking_grid(section, aero, speeds)
    states = _track(section, aero, grid, amplitude)
    names = ["heave" if abs(V0[0, j]) / section.b > abs(V0[1, j]) else "torsion" for j in range(nb)]
    if names[0] == names[1]:
        names = ["branch-1", "branch-2"]
    fg = np.full((nb, len(grid)), np.nan)
    dg = np.full((nb, len(grid)), np.nan)
    for j in range(nb):
        for i, st in enumerate(states[j]):
            if st is not None:
                fg[j, i] = st[0].imag / (2 * np.pi)
                dg[j, i] = damping_ratio(st[0])
    crossings = []  # (U, frequency, branch)
    for j in range(nb):
        d = dg[j]
        for i in range(len(grid) - 1):
            if np.isfinite(d[i]) and np.isfinite(d[i + 1]) and d[i] > 0 >= d[i + 1] and fg[j, i] > 0:
                s_i, v_i = states[j][i]

                def xi_of(U, s_i=s_i, v_i=v_i, U_i=grid[i]):
                    s, _ = _continue(section, aero, U_i, U, s_i, v_i, amplitude)
                    return damping_ratio(s)

                try:
                    Uc = grid[i + 1] if d[i + 1] == 0 else brentq(
                        xi_of, grid[i], grid[i + 1], xtol=1e-9 * grid[i], rtol=1e-11)
                except ValueError:  # no continuous crossing (branch jump): not a flutter point
                    continue
                s, _ = _continue(section, aero, grid[i], Uc, s_i, v_i, amplitude)
                crossings.append((float(Uc), float(s.imag / (2 * np.pi)), j))
    d_first = dg[:, idx[0]]
    below = [c for c in crossings if c[0] < speeds[0]]
    inside = sorted(c for c in crossings if speeds[0] <= c[0] <= speeds[-1])
    crit, below_U = (None, None, None), None
    U_div = divergence_speed(section, aero)
    if np.any(d_first < 0):
        status = UNSTABLE_FROM_START
        below_U = min(c[0] for c in below) if below else None
    elif inside and (U_div is None or inside[0][0] <= U_div):
        status, crit = FLUTTER, inside[0]
    elif U_div is not None and speeds[0] <= U_div <= speeds[-1]:
        status = DIVERGENCE
    else:
        status = STABLE
    return FlutterResult(speeds, fg[:, idx], dg[:, idx], crit[0], crit[1], crit[2], names, status, below_U,
                         U_div)


def default_speeds(section: Section, aero, n: int = 80) -> np.ndarray:
    """A speed grid covering the aerodynamic model's reduced-velocity range (tables) or
    0.5 f_h B .. 30 f_a B (closed-form models)."""
    rng = getattr(aero, "Vr_range", None)
    if rng is not None:
        lo = rng[0] * section.fh * section.B * 1.001
        hi = rng[1] * section.fa * section.B * 1.5
    else:
        lo, hi = 0.5 * section.fh * section.B, 30 * section.fa * section.B
    return np.linspace(lo, hi, n)


# ---------------------------------------------------------------------------------------------------
@dataclass
class LCOResult:
    speeds: np.ndarray  # (n_U,)
    amplitudes: np.ndarray  # (n_A,) rad, the scanned amplitude grid
    damping: np.ndarray  # (n_A, n_U) damping ratio of the critical branch
    frequency: np.ndarray  # (n_A, n_U) Hz
    stable_amplitude: np.ndarray  # (n_U,) rad, smallest stable LCO amplitude (nan: none found)
    unstable_amplitude: np.ndarray  # (n_U,) rad, smallest unstable LCO amplitude (nan: none)
    lco_frequency: np.ndarray  # (n_U,) Hz at the stable LCO
    branch: int
    note: str


def lco_frequency_domain(section: Section, aero, speeds, amplitudes) -> LCOResult:
    """Stable LCO amplitude vs speed by the zero-damping search in the (amplitude, speed) plane
    (the paper's Sect. 2.2.2, step 13, for a 2-DOF section).

    For each amplitude of ``amplitudes`` (rad, ascending; FDs interpolated between levels, Eq. 33) a p-k
    sweep over ``speeds`` gives the damping of the critical branch (the branch of least damping over
    the map). At each speed a stable LCO is an amplitude where this damping crosses zero from negative
    (growth below) to positive (decay above), found by linear interpolation between grid amplitudes.
    """
    amplitudes = np.asarray(amplitudes, dtype=float)
    speeds = np.asarray(speeds, dtype=float)
    res = [flutter_analysis(section, aero, speeds, amplitude=A) for A in amplitudes]
    D = np.array([r.damping for r in res])  # (n_A, nb, n_U)
    F = np.array([r.frequency for r in res])
    branch = int(np.nanargmin(np.nanmin(D, axis=(0, 2)) if D.size else [0]))
    d, f = D[:, branch, :], F[:, branch, :]
    stable = np.full(len(speeds), np.nan)
    unstable = np.full(len(speeds), np.nan)
    flco = np.full(len(speeds), np.nan)
    for i in range(len(speeds)):
        col = d[:, i]
        for k in range(len(amplitudes) - 1):
            d0, d1 = col[k], col[k + 1]
            if not (np.isfinite(d0) and np.isfinite(d1)):
                continue
            if d0 < 0 <= d1 and np.isnan(stable[i]):
                t = d0 / (d0 - d1)
                stable[i] = amplitudes[k] + t * (amplitudes[k + 1] - amplitudes[k])
                flco[i] = f[k, i] + t * (f[k + 1, i] - f[k, i])
            if d0 > 0 >= d1 and np.isnan(unstable[i]):
                t = d0 / (d0 - d1)
                unstable[i] = amplitudes[k] + t * (amplitudes[k + 1] - amplitudes[k])
    note = ("stable LCO: damping of the critical branch crosses zero from - to + with amplitude; "
            "nan where none in the scanned amplitude range (decaying at all amplitudes, or growing beyond "
            "the largest)")
    return LCOResult(speeds, amplitudes, d, f, stable, unstable, flco, branch, note)


def reference_section(B: float, rho: float = 1.225) -> Section:
    """Reference 2-DOF bridge section for RF-fit checks: m = 30 rho B^2, I = 4 rho B^4 (about mid-chord),
    f_a = 1 Hz, f_h = f_a / 1.5, no damping, no offsets. Results scale as U / (f_a B)."""
    return Section(B=B, m=30 * rho * B**2, I=4 * rho * B**4, fh=1 / 1.5, fa=1.0, rho=rho)


def rf_flutter_check(section: Section, rf, table, speeds=None) -> list[dict]:
    """Critical speed of the fitted RF model vs the raw FDs, level by level, on ``section``."""
    out = []
    levels = [None] if table.amplitudes is None else list(table.amplitudes)
    speeds = default_speeds(section, table) if speeds is None else speeds
    for A in levels:
        r_fd = flutter_analysis(section, table, speeds, amplitude=A)
        r_rf = flutter_analysis(section, rf, speeds, amplitude=A)
        rel = None
        if r_fd.critical_speed is not None and r_rf.critical_speed is not None:
            rel = r_rf.critical_speed / r_fd.critical_speed - 1
        out.append({"amplitude_deg": None if A is None else float(np.rad2deg(A)),
                    "critical_speed_fd": r_fd.critical_speed, "critical_speed_rf": r_rf.critical_speed,
                    "critical_frequency_fd": r_fd.critical_frequency,
                    "critical_frequency_rf": r_rf.critical_frequency, "relative_difference": rel})
    return out
