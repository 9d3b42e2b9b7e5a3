"""Fundamental frequency and amplitude-scaled STFT (spectra.py) against signals of known content.

Reference values are the amplitudes and frequencies the synthetic signals are built with; the window
scaling is Harris (1978) (Hann coherent gain 0.5), the chirp's instantaneous frequency is that of
scipy.signal.chirp (linear: f(t) = f_a + (f_b - f_a) t / t_b).
"""

import numpy as np
import pytest
from scipy.signal import chirp

from taichi_flutter.analysis.spectra import (fundamental_frequency, harmonic_tracks, parabolic_peak,
                                             stft_amplitude, stft_parameters)

FS = 20.0
F0 = 0.2317  # Hz, not a round number of bins of anything


def two_harmonics(t, a1=1.0, a3=0.07, mean=0.3):
    return mean + a1 * np.cos(2 * np.pi * F0 * t + 0.3) + a3 * np.cos(2 * np.pi * 3 * F0 * t + 1.1)


def test_parabolic_peak_exact_for_parabola():
    """Vertex of y = 2 - 3 (x - 0.2)^2 sampled at -1, 0, 1."""
    y = lambda x: 2 - 3 * (x - 0.2) ** 2  # noqa: E731
    p, v = parabolic_peak(y(-1.0), y(0.0), y(1.0))
    assert p == pytest.approx(0.2, abs=1e-14) and v == pytest.approx(2.0, abs=1e-14)


def test_fundamental_frequency_of_harmonic_signal_and_arrays():
    t = np.arange(0, 600, 1 / FS)
    x = two_harmonics(t)
    assert fundamental_frequency(x, FS) == pytest.approx(F0, rel=1e-5)
    # (series, time) and (time, series) layouts, one f0 per series
    xs = np.stack([x, 0.5 * two_harmonics(t * 1.1)])
    f = fundamental_frequency(xs, FS)
    np.testing.assert_allclose(f, [F0, 1.1 * F0], rtol=1e-5)
    np.testing.assert_allclose(fundamental_frequency(xs.T, FS, axis=0), f, rtol=1e-12)
    # a search band picks the third harmonic
    assert fundamental_frequency(x, FS, fmin=2 * F0) == pytest.approx(3 * F0, rel=1e-5)


def test_stft_parameters_follow_f0():
    prm = stft_parameters(F0, FS)
    assert prm["nperseg"] == round(12 * FS / F0)
    assert 0.75 <= prm["overlap"] <= 0.9
    assert prm["df"] == pytest.approx(F0 / 12, rel=1e-3)
    with pytest.raises(ValueError, match="overlap"):
        stft_parameters(F0, FS, overlap=1.0)


def test_stft_amplitude_scaling_1f0_3f0():
    """1 f0 + 3 f0 at known amplitudes (and a known mean): raw spectrum within 2 %, tracks within 0.1 %."""
    t = np.arange(0, 800, 1 / FS)
    spec = stft_amplitude(two_harmonics(t), FS, F0)
    a = spec.amplitude  # (n_freq, n_frames)
    for freq, amp in ((F0, 1.0), (3 * F0, 0.07)):
        k = np.argmin(np.abs(spec.f - freq))
        np.testing.assert_allclose(a[k], amp, rtol=0.02)
    np.testing.assert_allclose(a[0], 0.3, rtol=0.02)  # the mean reads at 0 Hz
    tracks, freqs = harmonic_tracks(spec, orders=(0, 1, 3))
    np.testing.assert_allclose(tracks[1], 1.0, rtol=1e-3)
    np.testing.assert_allclose(tracks[2], 0.07, rtol=1e-3)
    np.testing.assert_allclose(freqs[1], F0, rtol=1e-4)
    np.testing.assert_allclose(freqs[2], 3 * F0, rtol=1e-4)


@pytest.mark.parametrize("bin_offset", [0.25, 0.5])
def test_stft_amplitude_off_bin(bin_offset):
    """A line between bins (window of 12 cycles of a slightly different f0): scalloping of the x4-padded
    Hann <= 1 % (Harris 1978: 1.42 dB unpadded), removed to 0.1 % by the parabolic peak."""
    t = np.arange(0, 800, 1 / FS)
    f_true = F0 * (1 + bin_offset / 12 / 4)  # offset in padded bins
    spec = stft_amplitude(0.5 * np.cos(2 * np.pi * f_true * t), FS, F0)
    assert spec.amplitude.max() == pytest.approx(0.5, rel=0.02)
    tracks, freqs = harmonic_tracks(spec, f0=f_true, orders=(1,))
    np.testing.assert_allclose(tracks[0], 0.5, rtol=1e-3)
    np.testing.assert_allclose(freqs[0], f_true, rtol=1e-4)


def test_stft_chirp_ridge():
    """Linear chirp 0.15 -> 0.45 Hz over 3000 s, amplitude 0.8: the ridge follows the instantaneous
    frequency at each frame centre within a tenth of the unpadded bin, the amplitude within 2 %."""
    t = np.arange(0, 3000, 1 / FS)
    fa, fb = 0.15, 0.45
    x = 0.8 * chirp(t, f0=fa, t1=t[-1], f1=fb, method="linear")
    spec = stft_amplitude(x, FS, f0=fa)
    f_inst = fa + (fb - fa) * spec.t / t[-1]
    a = spec.amplitude
    k = np.argmax(a, axis=0)
    cols = np.arange(a.shape[1])
    p, peak = parabolic_peak(a[k - 1, cols], a[k, cols], a[k + 1, cols])
    ridge = (k + p) * (spec.f[1] - spec.f[0])
    assert np.max(np.abs(ridge - f_inst)) < 0.1 * spec.params["df"]
    np.testing.assert_allclose(a.max(axis=0), 0.8, rtol=0.02)
    np.testing.assert_allclose(peak, 0.8, rtol=0.01)


def test_stft_layout_and_errors():
    t = np.arange(0, 400, 1 / FS)
    x = np.stack([two_harmonics(t), 2 * two_harmonics(t)], axis=-1)  # (time, 2)
    spec = stft_amplitude(x, FS, F0, axis=0)
    assert spec.amplitude.shape == (2, spec.f.size, spec.t.size)
    np.testing.assert_allclose(spec.amplitude[1], 2 * spec.amplitude[0], rtol=1e-12)
    with pytest.raises(ValueError, match="shorter than one STFT window"):
        stft_amplitude(x[:100], FS, F0, axis=0)


def test_morlet_scalogram_two_tones_read_their_frequencies_and_amplitudes():
    """1 f0 + 2 f0 + 3 f0 at 1, 0.01, 0.07 (and a mean): each ridge reads its tone's frequency within 2 % of
    the frequency resolution sigma_f = i f0 / w0 and its amplitude within 0.3 %. Why these sizes: the
    log-parabola refinement on a 0.9 % grid is near exact for the near-Gaussian response, the steady-state
    leakage of the strongest tone into the next harmonic, exp(-w0^2 / 8) = 1.5e-8, is negligible, and what
    is left is the 1 f0 tone's leakage from the record's ends at the cone of influence, ~exp(-4^2 / 2) =
    3e-4 of 1 against the 0.01 of 2 f0 (3 %: measured 1.3 % of sigma_f and 0.1 % in amplitude there)."""
    from taichi_flutter.analysis.spectra import morlet_scalogram, scalogram_ridges

    t = np.arange(0, 400, 1 / FS)
    x = two_harmonics(t) + 0.01 * np.cos(2 * np.pi * 2 * F0 * t)
    sc = morlet_scalogram(x, FS, np.geomspace(0.5 * F0, 4 * F0, 240))
    f, a = scalogram_ridges(sc, F0, (1, 2, 3))
    for k, (order, amp) in enumerate(((1, 1.0), (2, 0.01), (3, 0.07))):
        inside = np.isfinite(f[k])
        assert inside.mean() > 0.8  # the cone of influence leaves most of a 400 s record
        assert np.max(np.abs(f[k][inside] - order * F0)) < 0.02 * order * F0 / sc.params["w0"]
        np.testing.assert_allclose(a[k][inside], amp, rtol=3e-3)


def test_morlet_scalogram_chirp_ridge_follows_instantaneous_frequency():
    """Linear chirp 0.15 -> 0.45 Hz over 400 s (scipy.signal.chirp): the ridge lies within 5 % of the
    frequency resolution sigma_f = f / w0 of the instantaneous frequency f(t) = f_a + k t (the Morlet
    window's width changes with frequency, which biases a chirp's ridge by a few % of sigma_f; 2.2 % here),
    and its amplitude is the Gaussian-window closed form (1 + (2 pi k sigma_t^2)^2)^(-1/4) (sigma_t =
    1 / (2 pi sigma_f) at the ridge; the window is fixed over a frame only to first order: 1 %)."""
    from taichi_flutter.analysis.spectra import morlet_scalogram, scalogram_ridges

    t = np.arange(0, 400, 1 / FS)
    k_rate = (0.45 - 0.15) / 400
    x = chirp(t, f0=0.15, t1=400, f1=0.45, method="linear")
    sc = morlet_scalogram(x, FS, np.geomspace(0.08, 0.7, 300))
    f, a = scalogram_ridges(sc, 0.3, (1,), half_width=0.6)
    inside = np.isfinite(f[0])
    assert inside.mean() > 0.8
    fi = 0.15 + k_rate * t[inside]
    sigma_f = fi / sc.params["w0"]
    assert np.max(np.abs(f[0][inside] - fi) / sigma_f) < 0.05
    sigma_t = 1 / (2 * np.pi * sigma_f)
    np.testing.assert_allclose(a[0][inside], (1 + (2 * np.pi * k_rate * sigma_t**2) ** 2) ** -0.25, rtol=0.01)


def test_morlet_scalogram_errors():
    from taichi_flutter.analysis.spectra import morlet_scalogram, scalogram_ridges

    x = np.zeros(1000)
    with pytest.raises(ValueError, match="Nyquist"):
        morlet_scalogram(x, FS, [0.1, FS])
    sc = morlet_scalogram(x, FS, np.linspace(0.1, 1.0, 20))  # linear grid: no log-parabola refinement
    with pytest.raises(ValueError, match="log-spaced"):
        scalogram_ridges(sc, 0.3)
    sc = morlet_scalogram(x, FS, np.geomspace(0.1, 0.5, 20))
    with pytest.raises(ValueError, match="harmonic 3"):
        scalogram_ridges(sc, 0.3, (1, 3))
    # a signal without the component: amplitude 0 on a grid frequency inside the band, not NaN
    f, a = scalogram_ridges(morlet_scalogram(np.zeros(8000), FS, np.geomspace(0.1, 1.0, 40)), 0.3, (1,))
    inside = np.isfinite(f)
    assert inside.any() and np.all(a[inside] == 0.0) and np.all(np.abs(f[inside] - 0.3) <= 0.25 * 0.3)
