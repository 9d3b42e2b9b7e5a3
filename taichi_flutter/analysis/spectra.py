"""Fundamental frequency and amplitude-scaled time-frequency spectra (STFT) of response histories.

The paper's Figs. 20-24 and 33-35 show how super-harmonic components (2 f0, 3 f0, ...) appear as the
post-flutter amplitude grows. This module gives

* :func:`fundamental_frequency` -- f0 of a history: peak of a zero-padded Hann spectrum, refined by a
  parabola through the log-magnitudes of the three highest bins (Gaussian interpolation);
* :func:`stft_parameters` -- STFT window and hop chosen from f0 (a whole number of fundamental cycles);
* :func:`stft_amplitude` -- one-sided *amplitude* spectrogram: a sinusoid ``a cos(2 pi f t)`` reads ``a``
  at its frequency (a constant reads its value at 0 Hz), so harmonic levels can be read off in the units
  of the signal (m, rad);
* :func:`harmonic_tracks` -- amplitude of each harmonic ``i f0`` against time, from a spectrogram;
* :func:`morlet_scalogram` -- amplitude-scaled continuous wavelet transform (analytic Morlet, by FFT) on a
  log-spaced frequency grid: the same relative resolution at every harmonic (the paper's Figs. 34-35);
* :func:`scalogram_ridges` -- frequency and amplitude of each harmonic's ridge against time.

Choices (see ``docs/analysis.md``): Hann window of ``cycles = 12`` fundamental periods (8-20 is the usual
range; 12 resolves harmonics by 12 bins = 6 main-lobe half-widths and keeps 12 cycles of time
resolution), 87.5 % overlap (hop 1.5 cycles), zero padding x4 (scalloping loss <= 1 % before peak
interpolation). Frames are taken only where the window fits in the record (no zero extension at the
ends, which would halve the amplitude of the first and last frames).

References
----------
Harris, F.J. (1978), On the use of windows for harmonic analysis with the discrete Fourier transform,
Proc. IEEE 66(1) (Hann window: coherent gain 0.5, main lobe +-2 bins, scalloping loss 1.42 dB).
Smith, J.O., Spectral Audio Signal Processing (2011), "Quadratic interpolation of spectral peaks".
Oppenheim & Schafer, Discrete-Time Signal Processing, 3rd ed., Sect. 10.3 (time-dependent Fourier
transform).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "fundamental_frequency",
    "stft_parameters",
    "stft_amplitude",
    "harmonic_tracks",
    "Spectrogram",
    "parabolic_peak",
    "Scalogram",
    "morlet_scalogram",
    "scalogram_ridges",
]


def parabolic_peak(y_minus, y0, y_plus):
    """Vertex of the parabola through three equally spaced samples ``(-1, y_minus), (0, y0), (1, y_plus)``.

    Returns
    -------
    offset : ndarray
        Abscissa of the vertex in sample units, in [-0.5, 0.5] when ``y0`` is the largest.
    value : ndarray
        Ordinate of the vertex.
    """
    y_minus, y0, y_plus = (np.asarray(v, dtype=float) for v in (y_minus, y0, y_plus))
    den = y_minus - 2.0 * y0 + y_plus
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(den != 0.0, 0.5 * (y_minus - y_plus) / den, 0.0)
    p = np.clip(p, -1.0, 1.0)
    return p, y0 - 0.25 * (y_minus - y_plus) * p


def _next_pow2(n: int) -> int:
    return 1 << int(np.ceil(np.log2(max(int(n), 1))))


def fundamental_frequency(x, fs: float, *, fmin: float | None = None, fmax: float | None = None,
                          axis: int = -1, zero_pad: int = 8, detrend: str = "linear"):
    """Fundamental (dominant) frequency of a response history.

    Peak of the magnitude of the Hann-windowed, zero-padded FFT within ``[fmin, fmax]``, refined by a
    parabola through the logarithms of the three bins around the peak (exact for a Gaussian main lobe;
    the residual bias for Hann with x8 padding is below 1e-4 of a bin).

    Parameters
    ----------
    x : array_like
        History, time along ``axis`` (any units).
    fs : float
        Sampling frequency (Hz).
    fmin, fmax : float, optional
        Search band (Hz). Default ``fmin`` = 2 / record length (excludes the slow drift of the mean,
        e.g. the deck's uplift), ``fmax`` = Nyquist.
    axis : int
        Time axis.
    zero_pad : int
        FFT length = ``zero_pad`` x the next power of two of the record length.
    detrend : {"linear", "constant", "none"}
        Trend removed before windowing.

    Returns
    -------
    float or ndarray
        f0 (Hz); a float for 1-D input, else an array of the shape of ``x`` without ``axis``.

    Notes
    -----
    A history with several comparable peaks (e.g. two coupled modes before lock-in) returns the largest
    one; narrow ``[fmin, fmax]`` to pick another.
    """
    x = np.moveaxis(np.asarray(x, dtype=float), axis, -1)
    n = x.shape[-1]
    if n < 8:
        raise ValueError(f"need at least 8 samples to estimate a frequency, got {n}")
    if detrend == "linear":
        tt = np.arange(n) - 0.5 * (n - 1)
        slope = (x * tt).sum(-1, keepdims=True) / (tt * tt).sum()
        x = x - x.mean(-1, keepdims=True) - slope * tt
    elif detrend == "constant":
        x = x - x.mean(-1, keepdims=True)
    elif detrend != "none":
        raise ValueError(f"detrend must be 'linear', 'constant' or 'none', got {detrend!r}")
    nfft = int(zero_pad) * _next_pow2(n)
    spec = np.abs(np.fft.rfft(x * np.hanning(n), n=nfft, axis=-1))
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    lo = 2.0 * fs / n if fmin is None else float(fmin)
    hi = 0.5 * fs if fmax is None else float(fmax)
    band = (f >= lo) & (f <= hi)
    if band.sum() < 3:
        raise ValueError(f"search band [{lo}, {hi}] Hz holds fewer than 3 FFT bins")
    idx_band = np.flatnonzero(band)
    k = idx_band[np.argmax(spec[..., band], axis=-1)]
    k = np.clip(k, 1, spec.shape[-1] - 2)
    take = lambda j: np.take_along_axis(spec, np.asarray(j)[..., None], axis=-1)[..., 0]  # noqa: E731
    tiny = np.finfo(float).tiny
    ym, y0, yp = (np.log(np.maximum(take(k + d), tiny)) for d in (-1, 0, 1))
    p, _ = parabolic_peak(ym, y0, yp)
    f0 = (k + p) * fs / nfft
    return float(f0) if np.ndim(f0) == 0 else f0


def stft_parameters(f0: float, fs: float, *, cycles: float = 12.0, overlap: float = 0.875,
                    zero_pad: int = 4) -> dict:
    """STFT parameters from the fundamental frequency.

    Parameters
    ----------
    f0 : float
        Fundamental frequency (Hz).
    fs : float
        Sampling frequency (Hz).
    cycles : float
        Window length in fundamental periods (8-20 recommended; default 12).
    overlap : float
        Fraction of the window shared by consecutive frames (0.75-0.9 recommended; default 0.875).
    zero_pad : int
        FFT length / window length (default 4: worst-case Hann scalloping 1.0 % before interpolation).

    Returns
    -------
    dict
        ``nperseg`` (samples, = round(cycles fs / f0)), ``hop`` (samples), ``nfft``, ``df`` (Hz, bin
        spacing of the unpadded window = about f0 / cycles), ``frame_dt`` (s, hop / fs), ``window`` (s).
    """
    if not (f0 > 0 and fs > 0):
        raise ValueError(f"f0 and fs must be positive, got {f0!r}, {fs!r}")
    if not 0.0 <= overlap < 1.0:
        raise ValueError(f"overlap must lie in [0, 1), got {overlap!r}")
    if 2.0 * f0 >= fs:
        raise ValueError(f"f0 = {f0} Hz is not below the Nyquist frequency {fs / 2} Hz")
    nperseg = int(round(cycles * fs / f0))
    if nperseg < 8:
        raise ValueError(f"window of {cycles} cycles holds only {nperseg} samples")
    hop = max(1, int(round(nperseg * (1.0 - overlap))))
    nfft = int(zero_pad) * nperseg
    return {"nperseg": nperseg, "hop": hop, "nfft": nfft, "df": fs / nperseg, "frame_dt": hop / fs,
            "window": nperseg / fs, "cycles": cycles, "overlap": 1.0 - hop / nperseg}


@dataclass
class Spectrogram:
    """Amplitude spectrogram.

    Attributes
    ----------
    f : ndarray (n_freq,)
        Frequencies (Hz).
    t : ndarray (n_frames,)
        Frame centre times (s, from the first sample).
    amplitude : ndarray (..., n_freq, n_frames)
        One-sided amplitude (units of the signal): ``a cos(2 pi f t + phi)`` reads ``a``.
    params : dict
        The :func:`stft_parameters` used (and ``f0``).
    """

    f: np.ndarray
    t: np.ndarray
    amplitude: np.ndarray
    params: dict


def stft_amplitude(x, fs: float, f0: float | None = None, *, cycles: float = 12.0, overlap: float = 0.875,
                   zero_pad: int = 4, axis: int = -1, detrend: bool = False) -> Spectrogram:
    """Short-time Fourier transform, scaled to sinusoid amplitude.

    Each frame of ``nperseg`` samples is multiplied by a (symmetric) Hann window ``w`` and transformed;
    ``amplitude = 2 |X_k| / sum(w)`` (``|X_0| / sum(w)`` at 0 Hz and at Nyquist), so that a stationary
    sinusoid whose frequency falls on a bin reads its amplitude exactly and elsewhere at most 1 % low
    (x4 padding); :func:`harmonic_tracks` interpolates the peak.

    Parameters
    ----------
    x : array_like
        History, time along ``axis``.
    fs : float
        Sampling frequency (Hz).
    f0 : float, optional
        Fundamental frequency (Hz) that sets the window (default: :func:`fundamental_frequency` of the
        first series along the other axes).
    cycles, overlap, zero_pad
        See :func:`stft_parameters`.
    axis : int
        Time axis; the output puts (frequency, frame) last.
    detrend : bool
        Remove each frame's mean (hides the 0 Hz component; off by default so that the mean of a
        history shows at 0 Hz, as the paper's non-oscillatory vertical component).

    Returns
    -------
    Spectrogram
    """
    x = np.moveaxis(np.asarray(x, dtype=float), axis, -1)
    if f0 is None:
        f0 = fundamental_frequency(x.reshape(-1, x.shape[-1])[0], fs)
    prm = stft_parameters(f0, fs, cycles=cycles, overlap=overlap, zero_pad=zero_pad)
    prm["f0"] = float(f0)
    nper, hop, nfft = prm["nperseg"], prm["hop"], prm["nfft"]
    if x.shape[-1] < nper:
        raise ValueError(f"record of {x.shape[-1]} samples is shorter than one STFT window ({nper})")
    w = np.hanning(nper)
    frames = np.lib.stride_tricks.sliding_window_view(x, nper, axis=-1)[..., ::hop, :]
    if detrend:
        frames = frames - frames.mean(-1, keepdims=True)
    spec = np.abs(np.fft.rfft(frames * w, n=nfft, axis=-1)) / w.sum()
    spec[..., 1:] *= 2.0
    if nfft % 2 == 0:
        spec[..., -1] *= 0.5
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    t = (np.arange(spec.shape[-2]) * hop + 0.5 * (nper - 1)) / fs
    return Spectrogram(f=f, t=t, amplitude=np.swapaxes(spec, -1, -2), params=prm)


def harmonic_tracks(spec: Spectrogram, f0: float | None = None, orders=(1, 2, 3, 4, 5), *,
                    half_width: float = 0.25):
    """Amplitude of the harmonics ``i f0`` against time, read from a spectrogram.

    For each order the largest bin within ``(i -+ half_width) f0`` is refined by a parabola through the
    three bins around it (linear magnitudes); order 0 reads the 0 Hz bin.

    Parameters
    ----------
    spec : Spectrogram
        From :func:`stft_amplitude`.
    f0 : float, optional
        Fundamental frequency (Hz); default the one that set the window.
    orders : sequence of int
        Harmonic orders.
    half_width : float
        Search half-width in units of f0.

    Returns
    -------
    amplitude : ndarray (n_orders, ..., n_frames)
        Amplitude of each harmonic (signal units).
    frequency : ndarray (n_orders, ..., n_frames)
        Interpolated peak frequency (Hz).
    """
    f0 = spec.params["f0"] if f0 is None else float(f0)
    f, a = spec.f, spec.amplitude
    df = f[1] - f[0]
    amps, freqs = [], []
    for i in orders:
        if i == 0:
            amps.append(a[..., 0, :])
            freqs.append(np.zeros(a[..., 0, :].shape))
            continue
        band = np.flatnonzero(np.abs(f - i * f0) <= half_width * f0)
        if band.size == 0 or band[-1] >= f.size - 1:
            raise ValueError(f"harmonic {i} x {f0} Hz is outside the spectrum (0-{f[-1]} Hz)")
        k = band[0] + np.argmax(a[..., band, :], axis=-2)
        k = np.clip(k, 1, f.size - 2)
        take = lambda j: np.take_along_axis(a, j[..., None, :], axis=-2)[..., 0, :]  # noqa: E731
        p, val = parabolic_peak(take(k - 1), take(k), take(k + 1))
        amps.append(val)
        freqs.append((k + p) * df)
    return np.stack(amps), np.stack(freqs)


@dataclass
class Scalogram:
    """Amplitude scalogram (:func:`morlet_scalogram`).

    Attributes
    ----------
    f : ndarray (n_freq,)
        Centre frequencies (Hz), log-spaced.
    t : ndarray (n_t,)
        Sample times (s, from the first sample).
    amplitude : ndarray (..., n_freq, n_t)
        ``a cos(2 pi f t + phi)`` reads ``a`` at ``f``.
    valid : ndarray (n_freq, n_t) bool
        Outside the cone of influence: farther than ``edge_sigmas`` time widths from either end of the record.
    params : dict
        ``w0``, ``sigma_t`` (n_freq,) (s), ``sigma_f`` (n_freq,) (Hz), ``edge_sigmas``, ``fs``.
    """

    f: np.ndarray
    t: np.ndarray
    amplitude: np.ndarray
    valid: np.ndarray
    params: dict


def morlet_scalogram(x, fs: float, freqs, *, w0: float = 12.0, edge_sigmas: float = 4.0, axis: int = -1) -> Scalogram:
    """Continuous wavelet transform with the analytic Morlet wavelet, scaled to sinusoid amplitude.

    At centre frequency ``fc`` the filter is, in the frequency domain, ``2 exp(-(f - fc)^2 / (2 sigma_f^2))``
    for ``f > 0`` and 0 otherwise, ``sigma_f = fc / w0`` (``w0``: the wavelet's nondimensional frequency, the
    centre frequency over its bandwidth); in time a Gaussian envelope of standard deviation
    ``sigma_t = 1 / (2 pi sigma_f)`` (``w0 / (2 pi)`` cycles). ``|W|`` of ``a cos(2 pi fc t)`` is then ``a``
    (the analytic signal's modulus), so harmonic levels read in the units of the signal. The record is
    zero-padded to twice its length (no wrap-around); times within ``edge_sigmas sigma_t`` of an end are
    outside the cone of influence (``valid`` False: the padding lowers the amplitude there).

    Parameters
    ----------
    x : array_like
        History, time along ``axis``.
    fs : float
        Sampling frequency (Hz).
    freqs : array_like
        Centre frequencies (Hz), positive, below Nyquist; log-spaced for :func:`scalogram_ridges`.
    w0 : float
        Nondimensional frequency (default 12: harmonics i f0 and (i+1) f0 lie more than 6 bandwidths apart
        for i <= 5, and sigma_t is ~2 cycles of f0 at f0).
    edge_sigmas : float
        Cone of influence in time widths (default 4: the leakage of a tone cut off by the record's end,
        ~exp(-edge_sigmas^2 / 2) = 3e-4 of it, stays below the weak harmonics).
    axis : int
        Time axis; the output puts (frequency, time) last.
    """
    x = np.moveaxis(np.asarray(x, dtype=float), axis, -1)
    freqs = np.asarray(freqs, dtype=float)
    if not (fs > 0 and w0 > 0):
        raise ValueError(f"fs and w0 must be positive, got {fs!r}, {w0!r}")
    if freqs.ndim != 1 or freqs.size == 0 or not np.all(freqs > 0) or np.any(freqs >= fs / 2):
        raise ValueError(f"centre frequencies must be positive and below Nyquist {fs / 2} Hz")
    n = x.shape[-1]
    nfft = _next_pow2(2 * n)
    X = np.fft.fft(x, n=nfft, axis=-1)
    f = np.fft.fftfreq(nfft, 1.0 / fs)
    sigma_f = freqs / w0
    G = np.where(f[None, :] > 0, 2.0 * np.exp(-0.5 * ((f[None, :] - freqs[:, None]) / sigma_f[:, None]) ** 2), 0.0)
    W = np.fft.ifft(X[..., None, :] * G, axis=-1)[..., :n]
    t = np.arange(n) / fs
    sigma_t = 1.0 / (2.0 * np.pi * sigma_f)
    edge = edge_sigmas * sigma_t[:, None]
    valid = (t[None, :] >= edge) & (t[None, :] <= t[-1] - edge)
    return Scalogram(f=freqs, t=t, amplitude=np.abs(W), valid=valid,
                     params={"w0": float(w0), "sigma_t": sigma_t, "sigma_f": sigma_f, "edge_sigmas": float(edge_sigmas),
                             "fs": float(fs)})


def scalogram_ridges(sc: Scalogram, f0: float, orders=(1, 2, 3), *, half_width: float = 0.25):
    """Ridge of each harmonic ``i f0`` of a scalogram against time: the largest amplitude within
    ``(i -+ half_width) f0``, refined by a parabola through the log-amplitudes of the three grid points
    around it in log-frequency (a tone's Morlet response ``exp(-w0^2 (f / fc - 1)^2 / 2)`` is nearly
    Gaussian in ``ln fc``, so the refinement is close to exact on a log grid).

    Returns
    -------
    frequency, amplitude : ndarray (n_orders, ..., n_t)
        Ridge frequency (Hz) and amplitude (signal units); NaN outside the cone of influence.
    """
    lf, a = np.log(sc.f), sc.amplitude
    if sc.f.size < 3 or not np.allclose(np.diff(lf), lf[1] - lf[0], rtol=1e-6):
        raise ValueError("scalogram_ridges needs at least 3 log-spaced centre frequencies")
    du = lf[1] - lf[0]
    freqs, amps = [], []
    for i in orders:
        band = np.flatnonzero(np.abs(sc.f - i * f0) <= half_width * f0)
        if band.size < 3 or band[0] == 0 or band[-1] == sc.f.size - 1:
            raise ValueError(f"harmonic {i} x {f0} Hz +- {half_width} f0 is not inside the scalogram's "
                             f"{sc.f[0]:.4g}-{sc.f[-1]:.4g} Hz")
        k = band[0] + np.argmax(a[..., band, :], axis=-2)
        take = lambda j: np.take_along_axis(a, j[..., None, :], axis=-2)[..., 0, :]  # noqa: E731
        with np.errstate(divide="ignore", invalid="ignore"):
            logs = [np.log(take(k + d)) for d in (-1, 0, 1)]
            p, v = parabolic_peak(*logs)
        # a zero amplitude at one of the three points (no such component at all): no refinement, the grid
        # point itself (amplitude 0 where the peak is 0), never NaN
        flat = ~np.isfinite(logs[0] + logs[1] + logs[2])
        p, v = np.where(flat, 0.0, p), np.where(flat, logs[1], v)
        ok = np.take_along_axis(np.broadcast_to(sc.valid, a.shape), k[..., None, :], axis=-2)[..., 0, :]
        freqs.append(np.where(ok, np.exp(lf[0] + (k + p) * du), np.nan))
        amps.append(np.where(ok, np.exp(v), np.nan))
    return np.stack(freqs), np.stack(amps)
