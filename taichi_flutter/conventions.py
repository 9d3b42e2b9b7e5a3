"""The one conventions module of taichi-flutter: units, axes, degrees of freedom, aerodynamic kinematics.

Units
-----
SI throughout (m, kg, s, N, Pa, rad). Degrees appear only at documented edges (CLI options, FD-table
amplitude columns, printed tables); convert there with :func:`deg` / :func:`to_deg`.

Global axes
-----------
x along the bridge, y horizontal across it (the mean wind blows along +y), z up. Gravity is -z.

Nodal degrees of freedom
------------------------
Six per node, in this order: ``UX, UY, UZ`` (translations, m) and ``RX, RY, RZ`` (rotations, rad; a
rotation increment is a *spin* vector in global axes, and finite rotations are kept as rotation matrices,
never as summed rotation vectors).

Aerodynamic kinematics of a deck node
-------------------------------------
``h`` vertical, positive up (= UZ); ``p`` lateral, positive downwind (= UY); ``alpha`` torsion, positive
nose-up, i.e. the windward (upstream, -y) edge rising. With the wind along +y a nose-up twist is a
rotation about -x, so ``alpha = -RX``. Aerodynamic forces inside the package are per unit span:
lift ``L`` positive up (+z), drag ``D`` positive downwind (+y), moment ``M`` positive nose-up (about -x).
Sources that use other signs (Scanlan's h and L positive downward, for instance) are converted at the
edge, in the flutter-derivative converters below, never inside solvers.
"""

from __future__ import annotations

import numpy as np

# --- units --------------------------------------------------------------------------------------------
GRAVITY = 9.80665  # m/s^2, standard gravity
AIR_DENSITY = 1.225  # kg/m^3, ISA sea level (default only; every analysis takes rho explicitly)


def deg(value):
    """Degrees -> radians (for documented input edges)."""
    return np.deg2rad(value)


def to_deg(value):
    """Radians -> degrees (for documented output edges)."""
    return np.rad2deg(value)


# --- degrees of freedom -------------------------------------------------------------------------------
DOFS_PER_NODE = 6
UX, UY, UZ, RX, RY, RZ = range(6)
DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")
DOF_INDEX = {name: i for i, name in enumerate(DOF_NAMES)}

AXIS_ALONG = np.array([1.0, 0.0, 0.0])  # x: along the bridge
AXIS_WIND = np.array([0.0, 1.0, 0.0])  # y: mean wind direction
AXIS_UP = np.array([0.0, 0.0, 1.0])  # z: up


def dof_index(node: int, dof: int | str) -> int:
    """Global index of DOF ``dof`` (0-5 or a name in DOF_NAMES) of node index ``node``."""
    if isinstance(dof, str):
        dof = DOF_INDEX[dof]
    return DOFS_PER_NODE * node + dof


# --- aerodynamic kinematics (structural DOFs <-> h, p, alpha) -----------------------------------------
# Each aerodynamic coordinate is (sign, structural DOF). One table, used by every solver.
AERO_KINEMATICS = {"h": (+1.0, UZ), "p": (+1.0, UY), "alpha": (-1.0, RX)}
# Aerodynamic force per unit span -> structural nodal load: lift -> +FZ, drag -> +FY, moment -> -MX.
AERO_LOADS = {"L": (+1.0, UZ), "D": (+1.0, UY), "M": (-1.0, RX)}


def aero_kinematics(u6: np.ndarray) -> dict[str, np.ndarray]:
    """Map nodal structural displacements (..., 6) to aerodynamic coordinates h, p, alpha (...)."""
    u6 = np.asarray(u6)
    return {name: sign * u6[..., dof] for name, (sign, dof) in AERO_KINEMATICS.items()}


def aero_loads_to_nodal(L, D, M) -> np.ndarray:
    """Map aerodynamic loads (lift up, drag downwind, moment nose-up) to nodal loads (..., 6)."""
    L = np.asarray(L, dtype=float)
    out = np.zeros(L.shape + (6,))
    for name, value in (("L", L), ("D", D), ("M", M)):
        sign, dof = AERO_LOADS[name]
        out[..., dof] = sign * np.asarray(value, dtype=float)
    return out


# --- flutter-derivative (FD) conventions ---------------------------------------------------------------
# (Appended section: self-excited force conventions and converters; the one place FD signs and scalings
#  are defined. Design notes: docs/aero-conventions.md.)
#
# Every FD multiplies one motion term of one force component. A convention fixes
#   * the reference length ``l`` and the reduced frequency: "B" (Scanlan: l = B, K = B omega / U) or
#     "b" (the paper's Eq. 2, half-width: l = b = B/2, k = b omega / U);
#   * the force normalisation: lift/drag per unit span = 0.5 rho U^2 * c_F * [...], moment
#     0.5 rho U^2 * c_M * [...] with (c_F, c_M) = (B, B^2) for "B" and (2b, 2b^2) for "b" (Eq. 2);
#   * the vertical sign: "down" (Scanlan, docs/references.md: h and L positive downward) or "up" (h and L
#     positive upward, the package's internal sense). alpha and M are nose-up, p and D downwind in all.
# A term then reads  F = 0.5 rho U^2 c_F * kappa^n * FD * (l^e * motion-term), with
#   velocity terms: kappa h'/U, kappa p'/U, kappa l alpha'/U   (n = 1; e = 0, 0, 1)
#   displacement terms: kappa^2 h/l, kappa^2 p/l, kappa^2 alpha (n = 2; e = -1, -1, 0).
# The canonical internal form is "B-up": Scanlan's B-based normalisation with h and L positive up
# (so that FDs multiply the package's own h = +UZ, L = +FZ without further signs).

FD_NAMES = tuple(f"{letter}{i}" for letter in "HPA" for i in range(1, 7))

# name -> (force, motion, kind); force in {"L", "D", "M"}, motion in {"h", "p", "alpha"},
# kind "velocity" (damping-type, multiplies the motion's rate) or "displacement" (stiffness-type).
FD_TERMS = {
    "H1": ("L", "h", "velocity"), "H2": ("L", "alpha", "velocity"), "H3": ("L", "alpha", "displacement"),
    "H4": ("L", "h", "displacement"), "H5": ("L", "p", "velocity"), "H6": ("L", "p", "displacement"),
    "P1": ("D", "p", "velocity"), "P2": ("D", "alpha", "velocity"), "P3": ("D", "alpha", "displacement"),
    "P4": ("D", "p", "displacement"), "P5": ("D", "h", "velocity"), "P6": ("D", "h", "displacement"),
    "A1": ("M", "h", "velocity"), "A2": ("M", "alpha", "velocity"), "A3": ("M", "alpha", "displacement"),
    "A4": ("M", "h", "displacement"), "A5": ("M", "p", "velocity"), "A6": ("M", "p", "displacement"),
}

# Order of the normalised aerodynamic transfer matrices Q (forces x motions), see taichi_flutter.aero.fd.
AERO_FORCES = ("L", "D", "M")
AERO_MOTIONS = ("h", "p", "alpha")

FD_CONVENTIONS = {
    "B-down": ("B", "down"),  # Scanlan & Tomko / docs/references.md form
    "B-up": ("B", "up"),  # canonical internal form
    "b-down": ("b", "down"),  # the paper's Eq. 2 with h, L positive downward
    "b-up": ("b", "up"),  # the paper's Eq. 2 with h, L positive upward
}
FD_CONVENTION_ALIASES = {
    "scanlan": "B-down",
    "canonical": "B-up",
    "paper": "b-up",
    "half-width-up": "b-up",
    "half-width-down": "b-down",
}
CANONICAL_FD_CONVENTION = "B-up"


def fd_convention(name: str) -> str:
    """Resolve an FD convention name or alias to one of ``FD_CONVENTIONS``; ValueError if unknown."""
    key = FD_CONVENTION_ALIASES.get(str(name).strip(), str(name).strip())
    if key not in FD_CONVENTIONS:
        known = sorted(FD_CONVENTIONS) + sorted(FD_CONVENTION_ALIASES)
        raise ValueError(f"unknown flutter-derivative convention {name!r}; known: {', '.join(known)}")
    return key


def _fd_term_factor(name: str, convention: str) -> float:
    """Physical weight of FD ``name`` in ``convention`` for B = 1 (so b = 1/2), omega/U = 1.

    The weight is c_F * l^(n+e) (reduced-frequency power included) times the vertical sign; the ratio of
    two conventions' weights converts the FD between them, independently of B, omega and U.
    """
    basis, vertical = FD_CONVENTIONS[fd_convention(convention)]
    force, motion, kind = FD_TERMS[name]
    ell = 1.0 if basis == "B" else 0.5
    if force == "M":
        c_force = 1.0 if basis == "B" else 2.0 * ell**2
    else:
        c_force = 1.0 if basis == "B" else 2.0 * ell
    n = 1 if kind == "velocity" else 2
    if kind == "velocity":
        e = 1 if motion == "alpha" else 0
    else:
        e = 0 if motion == "alpha" else -1
    sign = 1.0
    if vertical == "down":
        sign *= -1.0 if force == "L" else 1.0
        sign *= -1.0 if motion == "h" else 1.0
    return sign * c_force * ell ** (n + e)


def fd_scale(name: str, from_convention: str, to_convention: str) -> float:
    """Factor s with FD_to = s * FD_from for FD ``name`` (e.g. "H1") between two conventions.

    Examples: B-down -> b-up gives H1: 2, H2: -4, H3: -4, H4: 2, A1: -4, A2: 8, A3: 8, A4: -4.
    """
    if name not in FD_TERMS:
        raise ValueError(f"unknown flutter derivative {name!r}; known: {', '.join(FD_NAMES)}")
    return _fd_term_factor(name, from_convention) / _fd_term_factor(name, to_convention)


def convert_fds(fds: dict, from_convention: str, to_convention: str = CANONICAL_FD_CONVENTION) -> dict:
    """Convert a mapping ``{"H1": values, ...}`` of FDs between conventions (same physical forces).

    Values may be scalars or arrays; the reduced frequency they are tabulated at is a separate matter
    (K = B omega / U = 2 k; see :func:`reduced_frequency_K`).
    """
    return {name: fd_scale(name, from_convention, to_convention) * np.asarray(v, dtype=float)
            for name, v in fds.items()}


# Reduced-frequency columns accepted by FD tables: name -> function giving K = B omega / U.
REDUCED_FREQUENCY_COLUMNS = {
    "Vr": lambda v: 2.0 * np.pi / np.asarray(v, dtype=float),  # U / (f B)
    "K": lambda v: np.asarray(v, dtype=float),  # B omega / U
    "k": lambda v: 2.0 * np.asarray(v, dtype=float),  # b omega / U
    "Ur_b": lambda v: 2.0 / np.asarray(v, dtype=float),  # U / (b omega) (paper's U*): K = 2 / U*
}


def reduced_frequency_K(column: str, values):
    """K = B omega / U from a reduced-frequency/velocity column ``column`` (see REDUCED_FREQUENCY_COLUMNS)."""
    if column not in REDUCED_FREQUENCY_COLUMNS:
        raise ValueError(f"unknown reduced-frequency column {column!r}; known: "
                         f"{', '.join(REDUCED_FREQUENCY_COLUMNS)}")
    return REDUCED_FREQUENCY_COLUMNS[column](values)


def reduced_velocity(K):
    """Reduced velocity U / (f B) = 2 pi / K."""
    return 2.0 * np.pi / np.asarray(K, dtype=float)
