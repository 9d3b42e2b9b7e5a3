"""2-DOF section flutter: p-k (frequency domain) and time integration with RF lag states.

References (docs/references.md): Lee, Price & Wong (1999) U/(b w_a) = 6.2851 with Jones aerodynamics
(w/w_a = 0.5282), exact Theodorsen 6.2566; Hodges & Pierce: Theodorsen 2.1839 (0.6490), Jones 2.1704
(0.6443). Tolerance 0.5 % as asked of the method.
"""

import numpy as np
import pytest

from taichi_flutter.aero.theodorsen import FlatPlate
from taichi_flutter.frequency.section import Section, flutter_analysis
from taichi_flutter.time.section import simulate_section, time_flutter_speed


@pytest.mark.parametrize("circ,U_ref,w_ref", [("jones", 6.2851, 0.5282), ("theodorsen", 6.2566, None)])
def test_lee_price_wong_pk(lpw_section, circ, U_ref, w_ref):
    r = flutter_analysis(lpw_section, FlatPlate(circ), np.linspace(1.0, 9.0, 33))
    assert r.critical_speed == pytest.approx(U_ref, rel=5e-3)
    if w_ref:
        assert 2 * np.pi * r.critical_frequency == pytest.approx(w_ref, rel=5e-3)


@pytest.mark.parametrize("circ,U_ref,w_ref", [("theodorsen", 2.1839, 0.6490), ("jones", 2.1704, 0.6443)])
def test_hodges_pierce_pk(hodges_section, circ, U_ref, w_ref):
    r = flutter_analysis(hodges_section, FlatPlate(circ), np.linspace(0.3, 3.5, 33))
    assert r.critical_speed == pytest.approx(U_ref, rel=5e-3)
    assert 2 * np.pi * r.critical_frequency == pytest.approx(w_ref, rel=5e-3)


def test_lee_price_wong_time_integration(lpw_section, jones_rf_shared):
    """Growth/decay bracketing of time integrations (Jones RF lag states, Taichi) gives 6.2851 within 0.5 %."""
    model, _ = jones_rf_shared
    out = time_flutter_speed(lpw_section, model, 6.0, 6.6, n_speeds=4, rounds=2, cycles=40)
    assert out["critical_speed"] == pytest.approx(6.2851, rel=5e-3)


def test_taichi_time_integration_matches_numpy(lpw_section, jones_rf_level):
    """The Taichi kernel and the NumPy loop of the same scheme agree to their round-off grown over the run.

    Derivation of the tolerance. The two sides do not run the same arithmetic: NumPy solves the 2x2 step
    by LU (``np.linalg.solve``), Taichi by the closed-form inverse, and LLVM contracts products into FMAs
    according to the host CPU. One step can therefore differ by about ``2 cond(A)`` ulps from the solve
    (``A = M_eff/dt^2 + ...``, cond(A) ~ cond(M) = 6.2 here) plus ~8 ulps from the right-hand side (four
    2x2 matrix-vector products and their sum, terms of the size of the state): ``c = 2 cond(M) + 8`` ~ 20
    ulps of the state per step. The scheme is linear at a fixed amplitude level and the response is one
    dominant mode, so a difference introduced at step k grows (7 m/s, above flutter at 6.29) or decays
    (5 m/s) like the response itself: after n steps it is at most ``n c eps`` of the response's peak
    (a systematic, not random, per-step difference, hence n and not sqrt(n)). Here n = 955, so the
    tolerance is 4.3e-12 of the peak. Measured: 1.28e-12 (alpha) and 7.5e-13 (h) of the peak on an AVX-512
    Xeon (about 6 ulps per step), below 1e-12 on the development machine; a bound of 1e-12 failed on the
    former. The time-step error of the scheme (second order, dt = T_a/200: frequency error (w dt)^2/24 =
    4e-5, ~1e-3 of the amplitude in phase after the 4.8 periods) is eight orders larger, so this still proves the two implementations integrate the same equations."""
    model, _ = jones_rf_level
    a = simulate_section(lpw_section, model, [5.0, 7.0], duration=30.0, backend="taichi")
    b = simulate_section(lpw_section, model, [5.0, 7.0], duration=30.0, backend="numpy")
    n_steps = int(round(30.0 / b.dt))
    per_step_ulps = 2.0 * np.linalg.cond(lpw_section.structural_matrices()[0]) + 8.0
    tol = n_steps * per_step_ulps * np.finfo(float).eps
    np.testing.assert_allclose(a.alpha, b.alpha, rtol=0, atol=tol * np.max(np.abs(b.alpha)))
    np.testing.assert_allclose(a.h, b.h, rtol=0, atol=tol * np.max(np.abs(b.h)))


def test_elastic_axis_transfer_consistent():
    """Same physical section described about a different elastic axis: with x_a = 0, moving the EA
    changes the system, but a = 0 and the mid-chord transfer must reduce to the identity."""
    s = Section(B=2.0, m=100.0, I=50.0, fh=1.0, fa=2.0)
    T = s.aero_transform()
    np.testing.assert_allclose(T, [[1, 0], [0, 0], [0, 1]])


def test_section_parameter_errors():
    with pytest.raises(ValueError, match="section parameter m = -1"):
        Section(B=2.0, m=-1.0, I=50.0, fh=1.0, fa=2.0)
    with pytest.raises(ValueError, match="mass matrix not positive definite"):
        Section(B=2.0, m=100.0, I=1.0, fh=1.0, fa=2.0, xa=0.5)
