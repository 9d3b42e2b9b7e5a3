"""Post-processing of a study's time-domain runs with :mod:`taichi_flutter.analysis` (paper Sect. 5):
stable amplitude and mean at mid-span and along the span, harmonic components, time-frequency spectra and
aerodynamic work per component."""

from __future__ import annotations

import numpy as np

from taichi_flutter.aero.timedomain import TimeDomainRF
from taichi_flutter.analysis.amplitude import lco_extrapolation, stable_amplitude
from taichi_flutter.analysis.harmonics import DEFAULT_TRIM_CYCLES, harmonic_components
from taichi_flutter.analysis.spectra import fundamental_frequency, stft_amplitude, stft_parameters
from taichi_flutter.analysis.work import component_work, derivative
from taichi_flutter.model.deck import deck_arc_length, tributary_lengths

H, P, ALPHA = 0, 1, 2
ORDERS = (0, 1, 2, 3, 4, 5)


def _settle_cycles(duration: float, f0: float) -> int:
    """Cycles of the stable-stage window: 20 (the analysis default) or a third of the record if shorter."""
    return int(max(3, min(20, np.floor(duration * f0 / 3.0))))


def harmonic_window(t_end: float, f0: float, window, trim_cycles: float = DEFAULT_TRIM_CYCLES):
    """The stable-stage ``window`` (s) moved inside the harmonic filters' valid interior (``trim_cycles``
    fundamental cycles from each end of a record of ``t_end`` s; analysis.harmonics): shifted back, its
    length kept, where it reaches into the trimmed end (always, for a window that ends with the record),
    clipped at the start; None when the interior is shorter than one cycle (a record under ~11 cycles)."""
    lo, hi = trim_cycles / f0, t_end - trim_cycles / f0
    if hi - lo < 1.0 / f0:
        return None
    w0, w1 = float(window[0]), float(window[1])
    if w1 > hi:
        w0, w1 = w0 - (w1 - hi), hi
    return (max(w0, lo), w1)


def analyse_run(run, config, rf) -> dict:
    """Per-case results of one geometry's run (JSON-ready) plus arrays for the figures."""
    C = len(run.speeds)
    fs_mid = 1.0 / (run.t_mid[1] - run.t_mid[0])
    fs_deck = 1.0 / (run.t_deck[1] - run.t_deck[0])
    half = len(run.t_mid) // 2
    atol = 1e-3 * np.deg2rad(config.perturbation_deg)
    cases, arrays = [], {"span_alpha_deg": [], "span_h_mean": [], "span_h_amp": []}
    failed = {i["case"] for i in run.instabilities}
    for c in range(C):
        alpha, h = run.mid[c, :, ALPHA], run.mid[c, :, H]
        entry = {"speed": float(run.speeds[c]), "damping": float(run.dampings[c]), "geometry": run.geometry,
                 "unstable": c in failed}
        if c in failed or not np.all(np.isfinite(alpha)):
            cases.append(entry)
            for k in arrays:
                arrays[k].append(np.full(len(run.deck_nodes), np.nan))
            continue
        f0 = float(fundamental_frequency(alpha[half:], fs_mid))
        n_cyc = _settle_cycles(run.t_mid[-1], f0)
        sa = stable_amplitude(alpha, fs_mid, f0, n_cycles=n_cyc, atol=atol)
        sh = stable_amplitude(h, fs_mid, f0, n_cycles=n_cyc, atol=atol)
        grown = float(sa.amplitude) > 0.1 * np.deg2rad(config.perturbation_deg)  # not decayed to rest
        entry.update({"frequency": f0, "alpha_amplitude_deg": float(np.rad2deg(sa.amplitude)),
                      "alpha_mean_deg": float(np.rad2deg(sa.mean)), "h_amplitude_m": float(sh.amplitude),
                      "h_mean_m": float(sh.mean), "settled": bool(sa.settled), "variation": float(sa.variation),
                      "drift_per_cycle": float(sa.drift), "settle_time": float(sa.settle_time),
                      "window_s": [float(sa.window[0]), float(sa.window[1])], "n_cycles": n_cyc,
                      "oscillating": bool(grown)})
        if grown:
            env = sa.envelope
            try:  # the LCO the run is heading for: its cycle envelope fitted by A_inf + b exp(-t/tau)
                ex = lco_extrapolation(env.t_center, env.amplitude)
                entry.update({"alpha_amplitude_inf_deg": float(np.rad2deg(ex.amplitude)),
                              "attraction_time_s": ex.tau, "extrapolation_covered": ex.covered,
                              "extrapolation_residual_deg": float(np.rad2deg(ex.residual)),
                              # the record covers at least one attraction time and heads for an LCO (> 0)
                              "extrapolation_reliable": bool(ex.covered >= 1.0 and ex.amplitude > 0)})
            except ValueError:
                pass
            win = harmonic_window(float(run.t_mid[-1]), f0, sa.window)
            entry["harmonic_window_s"] = None if win is None else [win[0], win[1]]
            for name, x in (("alpha", alpha), ("h", h)):
                if win is None:  # too short for the band-pass filters' trimmed ends: no harmonics
                    continue
                hc = harmonic_components(x, fs_mid, f0, ORDERS, window=win)
                entry[f"{name}_harmonics"] = {"orders": list(ORDERS), "amplitude": hc.amplitude.tolist(),
                                              "reconstruction_error": float(hc.reconstruction_error)}
        deck = run.deck[c]
        sd = stable_amplitude(deck[:, :, ALPHA], fs_deck, f0, axis=0, n_cycles=n_cyc, atol=atol)
        sdh = stable_amplitude(deck[:, :, H], fs_deck, f0, axis=0, n_cycles=n_cyc, atol=atol)
        arrays["span_alpha_deg"].append(np.rad2deg(sd.amplitude))
        arrays["span_h_mean"].append(sdh.mean)
        arrays["span_h_amp"].append(sdh.amplitude)
        cases.append(entry)
    return {"cases": cases, "arrays": {k: np.array(v) for k, v in arrays.items()}}


def spectrogram(run, case: int, f0: float):
    """STFT amplitude of the mid-span torsion and vertical motion of one case (paper Figs. 20-24)."""
    fs = 1.0 / (run.t_mid[1] - run.t_mid[0])
    return (stft_amplitude(run.mid[case, :, ALPHA], fs, f0), stft_amplitude(run.mid[case, :, H], fs, f0))


def spectrogram_window(run, f0: float) -> int:
    """Samples of one window of :func:`spectrogram` (``stft_parameters``: 12 cycles of ``f0``) at the
    mid-span sampling rate: a shorter record has no spectrogram."""
    return int(stft_parameters(f0, 1.0 / (run.t_mid[1] - run.t_mid[0]))["nperseg"])


def self_excited_history(rf, motion: np.ndarray, fs: float, U: float, B: float, rho: float, amplitude):
    """Self-excited forces (T, n, 3) (L, D, M per unit span) of recorded deck motions (T, n, 3) with the RF
    model at per-node amplitudes ``amplitude`` (n,) held fixed (the stable stage), replaying the lag states
    with the exponential update between samples (:mod:`taichi_flutter.aero.timedomain`, the reference of
    the solvers' Taichi code)."""
    td = TimeDomainRF(rf)
    T, n, _ = motion.shape
    vel = derivative(motion, fs, axis=0)
    acc = derivative(vel, fs, axis=0)
    k, g1, _ = td.bracket(np.asarray(amplitude, dtype=float))
    Uv = np.full(n, float(U))
    Ma, Ca, Ka = td.matrices(k, g1, Uv, B, rho)
    phi = np.zeros((n, td.n_states))
    F = np.zeros((T, n, 3))
    dt = 1.0 / fs
    for i in range(T):
        F[i] = (np.einsum("nij,nj->ni", Ma, acc[i]) + np.einsum("nij,nj->ni", Ca, vel[i])
                + np.einsum("nij,nj->ni", Ka, motion[i]) + td.lag_force(phi, k, g1, Uv, B, rho))
        if i + 1 < T:
            phi = td.advance(phi, motion[i], motion[i + 1], Uv, B, dt)
    return F


def aerodynamic_work(run, case: int, f0: float, window, rf, model, B: float, rho: float) -> dict:
    """Work per cycle of lift on the vertical and moment on the torsional harmonic components, integrated
    over the span (Eqs. 40-41, Fig. 30), at one case; forces replayed from the recorded deck motion."""
    fs = 1.0 / (run.t_deck[1] - run.t_deck[0])
    motion = run.deck[case]
    sd = stable_amplitude(motion[:, :, ALPHA], fs, f0, axis=0, n_cycles=_settle_cycles(run.t_deck[-1], f0))
    F = self_excited_history(rf, motion, fs, float(run.speeds[case]), B, rho, np.abs(sd.amplitude))
    lengths = tributary_lengths(deck_arc_length(model, run.deck_nodes))
    out = {"speed": float(run.speeds[case]), "geometry": run.geometry, "orders": list(ORDERS),
           "sampling_hz": fs}
    for name, m, f in (("lift_on_h", H, 0), ("moment_on_alpha", ALPHA, 2)):
        hc = harmonic_components(motion[:, :, m], fs, f0, ORDERS, axis=0, window=window)
        cw = component_work(F[:, :, f], hc, lengths=lengths, node_axis=1)
        out[name] = {"mean_work_J": cw.mean_work().tolist(), "sign": np.sign(cw.mean_work()).astype(int).tolist(),
                     # per period T_n inside the filters' valid interior (Fig. 30): t_n (s), work (orders, n) J
                     "t_start_s": cw.t_start[cw.valid].tolist(),
                     "span_work_J": np.compress(cw.valid, cw.span_work, axis=1).tolist()}
    return out
