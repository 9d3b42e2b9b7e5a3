"""Closed-form amplification of the implicit schemes (:mod:`taichi_flutter.time.implicit`): the numerical
damping and period elongation a scheme adds at a given step, before running anything.

For an undamped SDOF ``x'' + w^2 x = 0`` and step h (``Omega = w h``), the displacements of Newmark, HHT-alpha
and generalised-alpha obey a linear recurrence with the characteristic polynomial (Chung & Hulbert 1993,
Eq. 17 ff., written out from the three step equations ``(1-am) a1 + am a0 + (1-af) k x1 + af k x0 = 0`` and
the Newmark relations)

    (z - 1)^2 [(1 - am) z + am] + Omega^2 [(1 - af) z + af] {(1 - gamma) + gamma z + (z - 1)[(1/2 - beta) + beta z]} = 0.

Its principal roots ``z = rho e^{+-i Omega_bar}`` give the spectral radius rho, the algorithmic damping
ratio ``-ln(rho) / Omega_bar`` and the period elongation ``Omega / Omega_bar - 1``. Checked against the
closed forms of average acceleration (rho = 1, Omega_bar = 2 atan(Omega/2)), HHT (rho_inf =
(1 - alpha)/(1 + alpha)) and generalised-alpha (rho_inf) in tests/time/test_implicit.py, which also checks
the solver's own amplification against it.
"""

from __future__ import annotations

import math

import numpy as np


def characteristic_roots(scheme, Omega: float) -> np.ndarray:
    """Roots z of the scheme's characteristic polynomial at ``Omega = omega h`` (``scheme``: an
    ``implicit.Scheme`` with ``alpha_m, alpha_f, gamma, beta``)."""
    am, af, g, b = scheme.alpha_m, scheme.alpha_f, scheme.gamma, scheme.beta
    P = np.polynomial.Polynomial
    z = P([0.0, 1.0])
    poly = (z - 1) ** 2 * ((1 - am) * z + am) + Omega**2 * ((1 - af) * z + af) * (
        (1 - g) + g * z + (z - 1) * ((0.5 - b) + b * z))
    return poly.roots()


def principal_root(roots) -> complex:
    """The principal root: the largest modulus among the roots with a positive imaginary part."""
    roots = np.asarray(roots)
    c = roots[np.imag(roots) > 1e-12]
    if len(c) == 0:
        raise ValueError("no oscillatory root: the step is beyond the scheme's bifurcation point")
    return complex(c[np.argmax(np.abs(c))])


def numerical_damping(scheme, Omega: float) -> dict:
    """Spectral radius, algorithmic damping ratio ``-ln(rho)/Omega_bar`` and period elongation
    ``Omega/Omega_bar - 1`` of the principal roots at ``Omega = omega h`` (NaN damping and elongation where
    no root is oscillatory)."""
    lam = characteristic_roots(scheme, Omega)
    try:
        p = principal_root(lam)
    except ValueError:
        return {"spectral_radius": float(np.abs(lam).max()), "damping_ratio": float("nan"),
                "period_elongation": float("nan")}
    rho, wbar = abs(p), abs(np.angle(p))
    return {"spectral_radius": float(rho), "damping_ratio": float(-math.log(rho) / wbar),
            "period_elongation": float(Omega / wbar - 1.0)}
