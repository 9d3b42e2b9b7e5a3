"""Closed-form aerodynamic models: Theodorsen's function, flat-plate FDs, R.T. Jones' approximation,
quasi-steady FDs from static coefficients.

References
----------
Theodorsen, T. (1935), NACA Report 496. Scanlan, R.H. & Tomko, J.J. (1971), J. Eng. Mech. Div. 97
(flat-plate FDs in B-based form; docs/references.md lists them with h and L positive downward). Jones, R.T.
(1940), NACA Report 681 (two-exponential approximation of Wagner's function).
"""

from __future__ import annotations

import numpy as np
from scipy.special import hankel2

from taichi_flutter import conventions as cv
from taichi_flutter.aero.fd import transfer_from_fds

# R.T. Jones' Wagner approximation phi(s) = 1 - sum a_n exp(-beta_n s), s = U t / b
JONES_A = (0.165, 0.335)
JONES_BETA_b = (0.0455, 0.3)  # half-chord based
JONES_BETA_B = tuple(2 * x for x in JONES_BETA_b)  # B-based lags: 0.091, 0.6

FLAT_PLATE_DCL = 2 * np.pi  # dC_L/dalpha, B-based, per rad
FLAT_PLATE_DCM = np.pi / 2  # dC_M/dalpha about mid-chord, B-based, per rad


def theodorsen(k):
    """Theodorsen's function C(k) = H1(2)(k) / (H1(2)(k) + i H0(2)(k)) = F + i G.

    Parameters
    ----------
    k : array_like
        Reduced frequency b omega / U (half-chord based), > 0.

    Returns
    -------
    complex ndarray, same shape as k (G < 0 for k > 0).
    """
    k = np.asarray(k, dtype=float)
    h1, h0 = hankel2(1, k), hankel2(0, k)
    return h1 / (h1 + 1j * h0)


def jones_theodorsen(k):
    """R.T. Jones' approximation C(k) ~ 1 - 0.165 k/(k - 0.0455 i) - 0.335 k/(k - 0.3 i), k = b omega / U."""
    k = np.asarray(k, dtype=float)
    c = np.ones(k.shape, dtype=complex)
    for a, beta in zip(JONES_A, JONES_BETA_b):
        c = c - a * k / (k - 1j * beta)
    return c


CIRCULATION = {"theodorsen": theodorsen, "jones": jones_theodorsen}


def flat_plate_fds(K, circulation: str = "theodorsen", convention: str = "B-down") -> dict:
    """Flat-plate FDs H1*-H4*, A1*-A4* about mid-chord (Theodorsen / Scanlan-Tomko).

    Parameters
    ----------
    K : array_like
        Reduced frequency B omega / U (= 2 k).
    circulation : {"theodorsen", "jones"}
        Exact C(k) or Jones' approximation.
    convention : str
        Output FD convention (``conventions.FD_CONVENTIONS``); the formulas are those of docs/references.md in
        "B-down" form, converted with :func:`taichi_flutter.conventions.convert_fds`.
    """
    if circulation not in CIRCULATION:
        raise ValueError(f"unknown circulation function {circulation!r}; use theodorsen or jones")
    K = np.asarray(K, dtype=float)
    C = CIRCULATION[circulation](K / 2)
    F, G = C.real, C.imag
    pi = np.pi
    d = {
        "H1": -2 * pi * F / K,
        "H2": -(pi / (2 * K)) * (1 + F + 4 * G / K),
        "H3": -(2 * pi / K**2) * (F - K * G / 4),
        "H4": (pi / 2) * (1 + 4 * G / K),
        "A1": pi * F / (2 * K),
        "A2": -(pi / (8 * K)) * (1 - F - 4 * G / K),
        "A3": (pi / (2 * K**2)) * (K**2 / 32 + F - K * G / 4),
        "A4": -pi * G / (2 * K),
    }
    return cv.convert_fds(d, "B-down", convention)


class FlatPlate:
    """Flat-plate aerodynamics as an FD provider (``transfer(K, amplitude=None)``; amplitude ignored).

    Static slopes for the quasi-steady constraints: dC_L/dalpha = 2 pi, dC_M/dalpha = pi/2 (B-based).
    """

    amplitudes = None
    amplitude_dof = "alpha"
    available = ("H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4")

    def __init__(self, circulation: str = "theodorsen", B: float = 1.0):
        if circulation not in CIRCULATION:
            raise ValueError(f"unknown circulation function {circulation!r}; use theodorsen or jones")
        self.circulation = circulation
        self.B = float(B)
        self.source_path = f"flat plate ({circulation})"
        self.meta = {"dCL_dalpha": FLAT_PLATE_DCL, "dCM_dalpha": FLAT_PLATE_DCM,
                     "source": f"flat plate, {circulation} circulation function"}

    def static_slopes(self):
        return (FLAT_PLATE_DCL, FLAT_PLATE_DCM)

    def fds(self, K=None, amplitude=None, *, Vr=None) -> dict:
        if Vr is not None:
            K = 2 * np.pi / np.asarray(Vr, dtype=float)
        return flat_plate_fds(K, self.circulation, cv.CANONICAL_FD_CONVENTION)

    def transfer(self, K, amplitude=None):
        return transfer_from_fds(K, self.fds(K))


def quasi_steady_fds(K, dCL_dalpha: float, dCM_dalpha: float, CL: float = 0.0, CD: float = 0.0,
                     CM: float = 0.0, dCD_dalpha: float = 0.0, convention: str = cv.CANONICAL_FD_CONVENTION
                     ) -> dict:
    """Quasi-steady FDs from static coefficients (all B-based: L = q B C_L, M = q B^2 C_M, D = q B C_D).

    Linearised about the mean angle of attack with the effective angle alpha - h'/U ("B-up" h), the
    relative wind speed U - p', and lift/drag rotated with the relative wind:

        L = q B [dC_L alpha - (dC_L + C_D) h'/U - 2 C_L p'/U]
        D = q B [dC_D alpha - (dC_D - C_L) h'/U - 2 C_D p'/U]
        M = q B^2 [dC_M alpha - dC_M h'/U - 2 C_M p'/U]

    i.e. (canonical) H1 = -(dC_L + C_D)/K, H3 = dC_L/K^2, H5 = -2 C_L/K, P1 = -2 C_D/K, P3 = dC_D/K^2,
    P5 = -(dC_D - C_L)/K, A1 = -dC_M/K, A3 = dC_M/K^2, A5 = -2 C_M/K; the others zero.
    Slopes per rad. The reference point is that of C_M (no alpha' term).
    """
    K = np.asarray(K, dtype=float)
    d = {
        "H1": -(dCL_dalpha + CD) / K, "H2": 0 * K, "H3": dCL_dalpha / K**2, "H4": 0 * K,
        "H5": -2 * CL / K, "H6": 0 * K,
        "P1": -2 * CD / K, "P2": 0 * K, "P3": dCD_dalpha / K**2, "P4": 0 * K,
        "P5": -(dCD_dalpha - CL) / K, "P6": 0 * K,
        "A1": -dCM_dalpha / K, "A2": 0 * K, "A3": dCM_dalpha / K**2, "A4": 0 * K,
        "A5": -2 * CM / K, "A6": 0 * K,
    }
    return cv.convert_fds(d, cv.CANONICAL_FD_CONVENTION, convention)


class QuasiSteady:
    """Quasi-steady aerodynamics as an FD provider (see :func:`quasi_steady_fds`)."""

    amplitudes = None
    amplitude_dof = "alpha"
    available = cv.FD_NAMES

    def __init__(self, dCL_dalpha, dCM_dalpha, CL=0.0, CD=0.0, CM=0.0, dCD_dalpha=0.0, B=1.0):
        self.coef = dict(dCL_dalpha=float(dCL_dalpha), dCM_dalpha=float(dCM_dalpha), CL=float(CL),
                         CD=float(CD), CM=float(CM), dCD_dalpha=float(dCD_dalpha))
        self.B = float(B)
        self.source_path = "quasi-steady"
        self.meta = dict(self.coef)

    def static_slopes(self):
        return (self.coef["dCL_dalpha"], self.coef["dCM_dalpha"])

    def fds(self, K=None, amplitude=None, *, Vr=None) -> dict:
        if Vr is not None:
            K = 2 * np.pi / np.asarray(Vr, dtype=float)
        return quasi_steady_fds(K, **self.coef)

    def transfer(self, K, amplitude=None):
        return transfer_from_fds(K, self.fds(K))
