"""The one-step schemes of the implicit solver (:mod:`taichi_flutter.time.implicit`): Newmark, HHT-alpha
and generalised-alpha as coefficients (gamma, beta, am, af) of

    (1 - am) f_I(n+1) + am f_I(n) + (1 - af) [f_int + f_D - f_ext](n+1) + af [f_int + f_D - f_ext](n) = 0

with the Newmark relations ``a(n+1) = (D - h v(n) - h^2 (1/2 - beta) a(n)) / (beta h^2)``,
``v(n+1) = v(n) + h ((1 - gamma) a(n) + gamma a(n+1))`` for the increment D over a step h.
:func:`newmark` (am = af = 0; average acceleration gamma = 1/2, beta = 1/4 by default), :func:`hht`
(am = 0, af = alpha in [0, 1/3]; Hilber, Hughes & Taylor 1977 write alpha_H = -alpha),
:func:`generalized_alpha` (Chung & Hulbert 1993 with rho_inf: am = (2 rho - 1)/(rho + 1), af = rho/(rho + 1),
gamma = 1/2 - am + af, beta = (1 - am + af)^2 / 4). Their numerical damping and period elongation:
:mod:`taichi_flutter.time.algorithmic_damping`.
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class Scheme:
    """Integration parameters. ``alpha_m``, ``alpha_f``: weights of the old step on the inertia and on
    the other forces (Chung & Hulbert's convention)."""

    name: str
    gamma: float
    beta: float
    alpha_m: float = 0.0
    alpha_f: float = 0.0

    def __post_init__(self):
        if not self.beta > 0.0:
            raise ValueError(f"{self.name}: beta must be positive, got {self.beta!r}")
        if not (self.alpha_m < 1.0 and 0.0 <= self.alpha_f < 1.0):
            raise ValueError(f"{self.name}: need alpha_m < 1 and 0 <= alpha_f < 1")


def newmark(gamma: float = 0.5, beta: float = 0.25) -> Scheme:
    """Newmark; the default is the average-acceleration (trapezoidal) rule: unconditionally stable, no
    numerical damping, period elongation ``Omega / (2 atan(Omega / 2)) - 1`` (Omega = omega h)."""
    return Scheme(f"newmark(gamma={gamma:g}, beta={beta:g})", float(gamma), float(beta))


def hht(alpha: float = 0.05) -> Scheme:
    """Hilber-Hughes-Taylor alpha method, ``alpha`` in [0, 1/3] (HHT 1977 write alpha_H = -alpha):
    gamma = 1/2 + alpha, beta = (1 + alpha)^2 / 4; spectral radius at infinity (1 - alpha)/(1 + alpha)."""
    a = float(alpha)
    if not 0.0 <= a <= 1.0 / 3.0 + 1e-15:
        raise ValueError(f"HHT alpha must be in [0, 1/3], got {alpha!r}")
    return Scheme(f"hht(alpha={a:g})", 0.5 + a, 0.25 * (1.0 + a) ** 2, 0.0, a)


def generalized_alpha(rho_inf: float = 0.8) -> Scheme:
    """Chung-Hulbert generalised-alpha with spectral radius ``rho_inf`` in [0, 1] at infinite frequency."""
    r = float(rho_inf)
    if not 0.0 <= r <= 1.0:
        raise ValueError(f"rho_inf must be in [0, 1], got {rho_inf!r}")
    am = (2.0 * r - 1.0) / (r + 1.0)
    af = r / (r + 1.0)
    return Scheme(f"generalized-alpha(rho_inf={r:g})", 0.5 - am + af, 0.25 * (1.0 - am + af) ** 2, am, af)
