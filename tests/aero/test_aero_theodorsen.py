"""Closed-form aerodynamics against docs/references.md (Theodorsen 1935; Scanlan & Tomko 1971; Jones 1940)."""

import numpy as np
import pytest

from taichi_flutter.aero.theodorsen import (FlatPlate, flat_plate_fds, jones_theodorsen, quasi_steady_fds,
                                            theodorsen)


@pytest.mark.parametrize("k,F,G", [(0.1, 0.8319, -0.1723), (0.5, 0.5979, -0.1507), (1.0, 0.5394, -0.1003)])
def test_theodorsen_function_table(k, F, G):
    C = theodorsen(k)
    assert C.real == pytest.approx(F, abs=1e-4)
    assert C.imag == pytest.approx(G, abs=1e-4)


def test_flat_plate_fds_scanlan_table_at_Vr_10():
    # docs/references.md: U/(fB) = 10, Scanlan B-based, h and L down
    ref = {"H1": -6.582, "H2": -1.322, "H3": -10.920, "H4": -0.203,
           "A1": 1.646, "A2": -0.919, "A3": 2.779, "A4": 0.444}
    d = flat_plate_fds(2 * np.pi / 10, "theodorsen", "B-down")
    for n, v in ref.items():
        assert float(d[n]) == pytest.approx(v, abs=1e-3), n


def test_jones_approximation_close_to_theodorsen():
    # Jones' approximation is within ~1.5 % of |C(k)| over 0.01..2 (its known accuracy)
    k = np.geomspace(0.01, 2, 50)
    assert np.max(np.abs(jones_theodorsen(k) - theodorsen(k))) < 0.015
    assert jones_theodorsen(1e-9).real == pytest.approx(1.0, abs=1e-6)


def test_quasi_steady_is_flat_plate_low_frequency_limit():
    # K -> 0: C(k) -> 1, so the flat-plate H1, H3, A1, A3 tend to the quasi-steady values with
    # dC_L = 2 pi, dC_M = pi/2 (B-based, mid-chord): relative difference O(k ln k)
    K = 1e-4
    fp = flat_plate_fds(K, "theodorsen", "B-up")
    qs = quasi_steady_fds(K, 2 * np.pi, np.pi / 2)
    for n in ("H1", "H3", "A1", "A3"):
        assert fp[n] == pytest.approx(qs[n], rel=2e-3), n


def test_flat_plate_provider_static_slopes():
    assert FlatPlate().static_slopes() == pytest.approx((2 * np.pi, np.pi / 2))
    with pytest.raises(ValueError, match="unknown circulation"):
        FlatPlate("wagner")
