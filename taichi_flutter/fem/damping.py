"""Rayleigh damping C = alpha M + beta K (paper Eqs. 13-15)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DAMPING_MODELS = ("lowpass", "rayleigh")
"""How the explicit solver applies the stiffness-proportional term (``docs/explicit-solver.md``): through a
first-order low-pass filter (``lowpass``, the default) or as ``beta K v`` (``rayleigh``)."""
DEFAULT_DAMPING_MODEL = "lowpass"
#: the tangent K of the Rayleigh stiffness term beta K v in large deformation: the current one ("committed":
#: the explicit solver's directional derivative of the internal force, the implicit solver's step-start
#: tangent) or the initial (dead-load) one; the constant geometries have only the latter
RAYLEIGH_STIFFNESS = ("committed", "initial")


def rayleigh_coefficients(omega_i: float, omega_j: float, xi_i: float, xi_j: float) -> tuple[float, float]:
    """Mass and stiffness coefficients giving damping ratio ``xi_i`` at ``omega_i`` and ``xi_j`` at
    ``omega_j`` (rad/s), paper Eqs. (14)-(15) (Clough & Penzien):

    ``alpha = 2 w_i w_j (w_j xi_i - w_i xi_j) / (w_j^2 - w_i^2)``,
    ``beta  = 2 (w_j xi_j - w_i xi_i) / (w_j^2 - w_i^2)``.

    With ``xi_i = xi_j = xi`` this is ``alpha = 2 xi w_i w_j/(w_i + w_j)``, ``beta = 2 xi/(w_i + w_j)``.
    """
    wi, wj = float(omega_i), float(omega_j)
    if not (wi > 0 and wj > 0) or np.isclose(wi, wj, rtol=1e-12):
        raise ValueError(f"Rayleigh damping needs two distinct positive frequencies, got {wi!r} and {wj!r} rad/s")
    if xi_i < 0 or xi_j < 0:
        raise ValueError(f"damping ratios must be non-negative, got {xi_i!r} and {xi_j!r}")
    den = wj**2 - wi**2
    alpha = 2.0 * wi * wj * (wj * xi_i - wi * xi_j) / den
    beta = 2.0 * (wj * xi_j - wi * xi_i) / den
    return alpha, beta


def rayleigh_damping_ratio(omega, alpha: float, beta: float):
    """Damping ratio of Rayleigh damping at circular frequency ``omega``: alpha/(2 w) + beta w/2."""
    omega = np.asarray(omega, dtype=float)
    return alpha / (2.0 * omega) + beta * omega / 2.0


LOWPASS_CUTOFF_FACTOR = 20.0
"""Default cut-off of the low-pass stiffness damping: this many times the higher Rayleigh frequency
(``docs/explicit-solver.md``): modes up to it keep their Rayleigh ratio within (1/20)^2 = 0.25 % before
the correction of :func:`lowpass_coefficients`."""


def lowpass_damping_ratio(omega, alpha, beta, cutoff):
    """Damping ratio of mass-proportional damping ``alpha`` plus stiffness-proportional damping ``beta``
    through a first-order low-pass filter of cut-off ``cutoff`` (rad/s):
    ``alpha/(2 w) + (beta w/2) / (1 + (w/w_c)^2)`` (the filter's in-phase part; Rayleigh for w << w_c)."""
    omega = np.asarray(omega, dtype=float)
    return alpha / (2.0 * omega) + 0.5 * beta * omega / (1.0 + (omega / cutoff) ** 2)


def lowpass_cutoff(alpha, beta, frequencies=None, factor: float = LOWPASS_CUTOFF_FACTOR) -> np.ndarray:
    """Default cut-off (rad/s) per case: ``factor`` x the higher of the two Rayleigh ``frequencies``
    (omega_i, omega_j) when known, else ``factor`` x 2 sqrt(alpha/beta) (for equal ratios at the two modes
    sqrt(alpha/beta) = sqrt(omega_i omega_j), so 2 sqrt(alpha/beta) >= omega_j while omega_j/omega_i <= 4).
    Cases without stiffness damping get ``inf`` (no filter)."""
    alpha = np.atleast_1d(np.asarray(alpha, dtype=float))
    beta = np.broadcast_to(np.asarray(beta, dtype=float), alpha.shape)
    out = np.full(alpha.shape, np.inf)
    damped = beta > 0
    if frequencies is not None:
        ref = max(float(frequencies[0]), float(frequencies[1]))
        out[damped] = factor * ref
    else:
        if np.any(damped & ~(alpha > 0)):
            raise ValueError("low-pass stiffness damping without mass-proportional damping (alpha = 0): give the "
                             "Rayleigh frequencies or the cut-off (damping_frequencies= / damping_cutoff=)")
        out[damped] = factor * 2.0 * np.sqrt(alpha[damped] / beta[damped])
    return out


def lowpass_coefficients(alpha, beta, frequencies, cutoff) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients (alpha', beta') per case such that the low-pass model
    (:func:`lowpass_damping_ratio`) has at the two ``frequencies`` exactly the Rayleigh ratios of
    (alpha, beta) (a 2x2 linear system per case; ``cutoff`` inf: unchanged)."""
    alpha = np.atleast_1d(np.asarray(alpha, dtype=float)).copy()
    beta = np.broadcast_to(np.asarray(beta, dtype=float), alpha.shape).copy()
    cutoff = np.broadcast_to(np.asarray(cutoff, dtype=float), alpha.shape)
    w = np.array([float(frequencies[0]), float(frequencies[1])])
    for c in np.flatnonzero(np.isfinite(cutoff) & (beta > 0)):
        target = rayleigh_damping_ratio(w, alpha[c], beta[c])
        A = np.stack([1.0 / (2.0 * w), 0.5 * w / (1.0 + (w / cutoff[c]) ** 2)], axis=1)
        alpha[c], beta[c] = np.linalg.solve(A, target)
    return alpha, beta


@dataclass(frozen=True)
class KernelDamping:
    """The damping an explicit run applies, per case (C,): ``alpha`` (1/s) and ``beta`` (s) as the kernel
    uses them (the low-pass model's corrected coefficients), the low-pass ``cutoff`` (rad/s; inf: ``beta K``
    unfiltered) and the ``model`` (:data:`DAMPING_MODELS`)."""

    model: str
    alpha: np.ndarray
    beta: np.ndarray
    cutoff: np.ndarray


def kernel_damping(alpha, beta, model: str = DEFAULT_DAMPING_MODEL, cutoff=None, frequencies=None) -> KernelDamping:
    """The damping the explicit kernel applies for Rayleigh coefficients ``alpha``, ``beta`` (C,): unchanged
    with cut-off inf (``rayleigh``, or no stiffness damping), else the low-pass model's: ``cutoff`` (rad/s,
    default :func:`lowpass_cutoff`) and, when the two Rayleigh ``frequencies`` (rad/s) are known, the
    coefficients of :func:`lowpass_coefficients` (the two modes keep their Rayleigh ratios exactly). The one
    rule behind both the solver and its stability bound (so dt='auto' is the step the solver can take)."""
    a = np.atleast_1d(np.asarray(alpha, dtype=float)).copy()
    b = np.broadcast_to(np.asarray(beta, dtype=float), a.shape).copy()
    if model not in DAMPING_MODELS:
        raise ValueError(f"damping_model must be one of {DAMPING_MODELS}, got {model!r}")
    if model == "rayleigh" or not np.any(b > 0):
        return KernelDamping(model, a, b, np.full(a.shape, np.inf))
    if cutoff is None:
        cut = lowpass_cutoff(a, b, frequencies)
    else:
        cut = np.broadcast_to(np.asarray(cutoff, dtype=float), a.shape).copy()
        if not np.all(cut > 0):
            raise ValueError(f"damping_cutoff must be > 0 rad/s, got {cut.tolist()}")
        cut[b == 0] = np.inf
    if frequencies is not None:
        a, b = lowpass_coefficients(a, b, frequencies, cut)
    return KernelDamping(model, a, b, cut)
