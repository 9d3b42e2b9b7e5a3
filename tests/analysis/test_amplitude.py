"""Cycle envelope, stable amplitude/mean and the settled criterion (amplitude.py).

References: the Stuart-Landau amplitude equation dA/dt = s A (1 - A^2/A_inf^2), closed form
A(t) = A_inf / sqrt(1 + (A_inf^2/A_0^2 - 1) exp(-2 s t)) (Stuart 1960): the growing-then-saturating
envelope of an LCO; the means, amplitudes and harmonic contents the signals are built with; the peak of
a two-harmonic waveform by dense evaluation (10^6 points per period).
"""

import numpy as np
import pytest

from taichi_flutter.analysis.amplitude import (cycle_envelope, lco_extrapolation, stable_amplitude, upcrossing_cycles,
                                               upcrossing_times)

FS = 20.0
F0 = 0.2317
A_INF, A_0, S = 0.08, 0.001, 0.02  # rad, rad, 1/s


def landau(t):
    return A_INF / np.sqrt(1 + (A_INF**2 / A_0**2 - 1) * np.exp(-2 * S * t))


def settle_time_closed_form(tol):
    """Time at which A(t) = (1 - tol) A_inf."""
    return np.log((A_INF**2 / A_0**2 - 1) / (1 / (1 - tol) ** 2 - 1)) / (2 * S)


def lco(t, mean=0.01, c3=0.0, phase=0.3):
    a = landau(t)
    w = 2 * np.pi * F0
    return mean + a * np.sin(w * t + phase) + c3 * a * np.sin(3 * w * t)


def test_stable_amplitude_mean_and_settle_time():
    """Saturating LCO with a mean: amplitude within 1e-4, mean within 1e-4 of A_inf, settled, settle
    time within one period of the closed form."""
    t = np.arange(0, 1500, 1 / FS)
    x = np.stack([lco(t, 0.01), lco(t, -0.02) * 0.5], axis=-1)  # (time, dofs)
    res = stable_amplitude(x, FS, F0, axis=0)
    np.testing.assert_allclose(res.amplitude, [A_INF, 0.5 * A_INF], rtol=1e-4)
    np.testing.assert_allclose(res.mean, [0.01, -0.01], atol=1e-4 * A_INF)
    np.testing.assert_allclose(res.maximum, [0.01 + A_INF, -0.01 + 0.5 * A_INF], rtol=1e-4)
    assert res.settled.all() and res.variation.max() < 1e-4 and np.abs(res.drift).max() < 1e-6
    assert np.all(np.abs(res.settle_time - settle_time_closed_form(0.01)) < 1 / F0)
    assert "last 20 cycles within 1 %" in res.report()


def test_growth_envelope_follows_closed_form():
    """Per-cycle amplitude vs the Stuart-Landau A at the cycle centre: within 0.2 % of A_inf (the
    envelope grows by up to 0.8 % of A_inf within a cycle), mean within 0.6 % of A_inf."""
    t = np.arange(0, 1500, 1 / FS)
    env = cycle_envelope(lco(t, 0.01), FS, F0)
    assert env.t_center.ndim == 1 and env.amplitude.shape == env.t_center.shape
    assert np.abs(env.amplitude - landau(env.t_center)).max() < 2e-3 * A_INF
    assert np.abs(env.mean - 0.01).max() < 6e-3 * A_INF
    assert env.t_start[1] - env.t_start[0] == pytest.approx(1 / F0)


def test_harmonic_content_and_asymmetry():
    """With a 3 f0 component (c3 = 0.1) the stable amplitude is half the peak-to-peak of the waveform
    (dense evaluation), not the fundamental's amplitude."""
    t = np.arange(0, 1500, 1 / FS)
    res = stable_amplitude(lco(t, 0.0, c3=0.1, phase=0.0), FS, F0)
    th = np.linspace(0, 2 * np.pi, 1_000_001)
    wave = np.sin(th) + 0.1 * np.sin(3 * th)
    assert res.amplitude == pytest.approx(A_INF * 0.5 * (wave.max() - wave.min()), rel=1e-4)
    assert res.amplitude < 0.95 * A_INF


def test_arrays_cases_time_nodes_dofs_with_per_case_f0():
    """(cases, time, nodes, dofs), axis=1, one f0 per case: node/dof scaling and means recovered."""
    t = np.arange(0, 1500, 1 / FS)
    f0s = np.array([F0, 1.07 * F0])
    scale = np.array([1.0, 0.3, 0.6])[:, None] * np.array([1.0, 2.0])[None, :]  # (nodes, dofs)
    means = 0.001 * np.arange(6).reshape(3, 2)
    x = np.empty((2, t.size, 3, 2))
    for c, f in enumerate(f0s):
        a = landau(t)[:, None, None]
        x[c] = means + scale * a * np.sin(2 * np.pi * f * t + 0.3)[:, None, None]
    res = stable_amplitude(x, FS, f0s[:, None, None], axis=1)
    assert res.amplitude.shape == (2, 3, 2)
    np.testing.assert_allclose(res.amplitude, np.broadcast_to(A_INF * scale, (2, 3, 2)), rtol=1e-4)
    np.testing.assert_allclose(res.mean, np.broadcast_to(means, (2, 3, 2)), atol=1e-5 * A_INF)
    assert res.settled.all()
    env = cycle_envelope(x, FS, f0s[:, None, None], axis=1)
    assert env.amplitude.shape[1] == int(np.floor(t[-1] * f0s.max()))  # padded to the larger count
    assert np.isnan(env.amplitude[0, -1]).all() and not np.isnan(env.amplitude[1, -1]).any()
    # f0 estimated per series when not given
    res_auto = stable_amplitude(x[0], FS, axis=0)
    np.testing.assert_allclose(res_auto.amplitude, A_INF * scale, rtol=1e-3)


def test_unsettled_growth_is_reported():
    """Exponential growth (no saturation): not settled, no settle time, positive drift s/f0 per cycle."""
    t = np.arange(0, 600, 1 / FS)
    x = 1e-3 * np.exp(0.005 * t) * np.sin(2 * np.pi * F0 * t)
    res = stable_amplitude(x, FS, F0)
    assert not res.settled and np.isnan(res.settle_time)
    assert res.drift == pytest.approx(0.005 / F0, rel=0.02)
    assert "settled: 0 of 1" in res.report()


def test_decay_to_rest_needs_atol():
    t = np.arange(0, 800, 1 / FS)
    x = 1e-2 * np.exp(-0.05 * t) * np.sin(2 * np.pi * F0 * t)
    assert not stable_amplitude(x, FS, F0).settled
    assert stable_amplitude(x, FS, F0, atol=1e-6).settled


def test_upcrossings():
    t = np.arange(0, 200, 1 / FS)
    w = 2 * np.pi * F0
    up = upcrossing_times(0.5 + np.sin(w * t - 1.0), FS, level=0.5)
    np.testing.assert_allclose(np.diff(up), 1 / F0, rtol=1e-4)
    np.testing.assert_allclose(up[0], 1.0 / w, rtol=1e-3)  # sin(w t - 1) rises through 0 at t = 1/w
    assert upcrossing_times(0.5 + np.sin(w * t - 1.0), FS).size == up.size  # level = mean


def test_input_checks():
    t = np.arange(0, 50, 1 / FS)
    with pytest.raises(ValueError, match="fewer than n_cycles"):
        stable_amplitude(np.sin(2 * np.pi * F0 * t), FS, F0)
    with pytest.raises(ValueError, match="positive"):
        cycle_envelope(np.sin(t), FS, -1.0)


@pytest.mark.parametrize("start", [0.9, 1.12])
def test_lco_extrapolation_of_an_unsettled_record(start):
    """A Stuart-Landau envelope started at 0.9 / 1.12 A_inf and cut at 70 s (2.8 attraction times
    tau = 1/(2 s) = 25 s; the last cycle still more than 0.5 % from A_inf): the extrapolated A_inf is within
    0.2 % of A_inf (the accuracy of the cycle amplitudes themselves while the envelope moves within a cycle,
    test above; measured +0.13 % / +0.11 %), tau within 20 % (measured 27.6 / 22.7 s: Landau's approach is
    exponential only near A_inf), and likewise with tau given."""
    a0 = start * A_INF

    def landau0(t):
        return A_INF / np.sqrt(1 + (A_INF**2 / a0**2 - 1) * np.exp(-2 * S * t))

    t = np.arange(0, 70, 1 / FS)
    env = cycle_envelope(landau0(t) * np.sin(2 * np.pi * F0 * t + 0.3), FS, F0)
    last = env.amplitude[np.isfinite(env.amplitude)][-1]
    assert abs(last / A_INF - 1) > 5e-3
    free = lco_extrapolation(env.t_center, env.amplitude)
    assert free.tau_fitted and free.amplitude == pytest.approx(A_INF, rel=2e-3)
    assert free.tau == pytest.approx(1 / (2 * S), rel=0.2) and free.covered > 1.0
    given = lco_extrapolation(env.t_center, env.amplitude, tau=1 / (2 * S))
    assert not given.tau_fitted and given.amplitude == pytest.approx(A_INF, rel=2e-3)
    with pytest.raises(ValueError, match="at least 4"):
        lco_extrapolation(env.t_center[:5], env.amplitude[:5])


def test_upcrossing_cycles_of_a_saturating_lco():
    """The record's own cycles: a Stuart-Landau envelope with a mean, 20 samples per period: the cycle count
    is the record's, each cycle's half peak-to-peak within 0.3 % of A_inf of the closed-form envelope at
    its centre (it grows by up to 0.8 % within a cycle), the up-crossing period 1/F0 within 1e-3."""
    t = np.arange(0, 600, 1 / FS)
    tm, a, up = upcrossing_cycles(t, lco(t, 0.01))
    assert len(a) == len(up) - 1 and abs(len(up) - 600 * F0) <= 2
    assert np.abs(a - landau(tm)).max() < 3e-3 * A_INF
    assert np.median(np.diff(up)) == pytest.approx(1 / F0, rel=1e-3)
