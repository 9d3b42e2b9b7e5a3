"""Rayleigh damping coefficients (paper Eqs. 14-15) against their defining property and docs/references.md."""

import numpy as np
import pytest

from taichi_flutter.fem.damping import rayleigh_coefficients, rayleigh_damping_ratio


@pytest.mark.parametrize("xi_i,xi_j", [(0.003, 0.003), (0.005, 0.02), (0.01, 0.0)])
def test_rayleigh_reproduces_both_target_ratios(xi_i, xi_j):
    wi, wj = 2 * np.pi * 0.105, 2 * np.pi * 0.163
    a, b = rayleigh_coefficients(wi, wj, xi_i, xi_j)
    np.testing.assert_allclose(rayleigh_damping_ratio([wi, wj], a, b), [xi_i, xi_j], rtol=1e-12, atol=1e-16)


def test_equal_ratios_closed_form():
    """docs/references.md: alpha = 2 xi w1 w2/(w1+w2), beta = 2 xi/(w1+w2)."""
    w1, w2, xi = 0.7, 1.9, 0.003
    a, b = rayleigh_coefficients(w1, w2, xi, xi)
    assert a == pytest.approx(2 * xi * w1 * w2 / (w1 + w2), rel=1e-14)
    assert b == pytest.approx(2 * xi / (w1 + w2), rel=1e-14)


def test_rayleigh_rejects_bad_input():
    with pytest.raises(ValueError, match="two distinct positive frequencies"):
        rayleigh_coefficients(1.0, 1.0, 0.01, 0.01)
    with pytest.raises(ValueError, match="non-negative"):
        rayleigh_coefficients(1.0, 2.0, -0.01, 0.01)
