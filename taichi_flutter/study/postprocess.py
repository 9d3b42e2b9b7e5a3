"""Post-processing of a study's time-domain runs with :mod:`taichi_flutter.analysis` (paper Sect. 5):
stable amplitude and mean at mid-span and along the span, harmonic components, time-frequency spectra and
aerodynamic work per component."""

from __future__ import annotations

import numpy as np

from taichi_flutter.analysis.amplitude import lco_extrapolation, stable_amplitude
from taichi_flutter.analysis.harmonics import DEFAULT_TRIM_CYCLES, harmonic_components
from taichi_flutter.analysis.spectra import fundamental_frequency, stft_amplitude, stft_parameters
from taichi_flutter.analysis.work import component_work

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


#: the step channels of the study's ``deck_forces`` recorder (runs.recorders.STEP_DOFS): force, mid-step velocity
_FORCE = {"lift": 0, "drag": 1, "moment": 2}
_VELOCITY = {"h": 3, "p": 4, "alpha": 5}
SIGN_SIGMAS = 3.0
"""A component's sign is resolved when its mean work exceeds this many standard errors of the per-period works."""
WORKS = (("lift_on_h", "lift", "h"), ("drag_on_p", "drag", "p"), ("moment_on_alpha", "moment", "alpha"))
"""The works of Eqs. 40-41 (and the drag's on the lateral motion): (name, force, motion)."""


def energy_balance(run, case: int, window) -> dict:
    """The solver's energy account of one case over ``window`` (s; the samples nearest its ends): the wind's
    work ``aero_work_J``, the structural damping's ``damping_J``, the change of kinetic + strain energy
    ``energy_change_J`` and ``relative_error`` = ``|W - D - dE|`` / the sum of the absolute works of lift,
    drag and moment (docs/explicit-solver.md, "Energy")."""
    from taichi_flutter.time.explicit import energy_balance_of

    eb = energy_balance_of(run.energy_t, run.energy[case:case + 1], window[0], window[1])
    return {"aero_work_J": float(eb.aero_work[0]), "damping_J": float(eb.damping[0]),
            "energy_change_J": float(eb.energy_change[0]), "residual_J": float(eb.residual[0]),
            "aero_scale_J": float(eb.aero_scale[0]), "relative_error": float(eb.relative_error()[0]),
            "window_s": [eb.t1, eb.t2]}


def aerodynamic_work(run, case: int, f0: float, window, model) -> dict:
    """Work per period of lift on the vertical, drag on the lateral and moment on the torsional harmonic
    components 0..5 f0, integrated over the span (Eqs. 40-41, Fig. 30), at one case, from the forces the
    solver applied and the mid-step velocities of the same steps (``run.deck_forces``; no replay): the
    velocity histories are decomposed (:func:`~taichi_flutter.analysis.harmonics.harmonic_components`;
    differentiation commutes with the band-pass) and each component's work is the force times its velocity
    (:func:`~taichi_flutter.analysis.work.component_work`). The forces are nodal (tributary length
    included): the sum over the nodes is the span integral. Per component: the mean over the periods
    inside the filters' valid interior, the per-period standard deviation, and ``sign_resolved`` (|mean| >
    :data:`SIGN_SIGMAS` standard errors of the mean over the periods). ``energy_balance``: the solver's
    account over the same periods."""
    if run.deck_forces is None or run.energy is None:
        raise ValueError(f"{run.geometry}: the run has no recorded self-excited forces (a results file written "
                         "before they were recorded): rerun the batch")
    fs = 1.0 / (run.t_forces[1] - run.t_forces[0])
    rec = run.deck_forces[case]  # (T, n, 6)
    t0 = float(run.t_forces[0])
    win = (window[0] - t0, window[1] - t0)
    out = {"speed": float(run.speeds[case]), "geometry": run.geometry, "orders": list(ORDERS), "sampling_hz": fs,
           "source": "forces applied by the solver (step channels), no replay"}
    total = None
    for name, force, motion in WORKS:
        vel = rec[:, :, _VELOCITY[motion]]
        hc = harmonic_components(vel, fs, f0, ORDERS, axis=0, window=win)
        cw = component_work(rec[:, :, _FORCE[force]], hc, velocity_components=hc.components,
                            lengths=np.ones(vel.shape[1]), node_axis=1)
        per = np.compress(cw.valid, cw.span_work, axis=1)  # (orders, periods) J
        n = per.shape[1]
        mean, std = per.mean(axis=1), per.std(axis=1, ddof=1) if n > 1 else np.full(len(ORDERS), np.inf)
        out[name] = {"mean_work_J": mean.tolist(), "std_work_J": std.tolist(),
                     "sign": np.sign(mean).astype(int).tolist(),
                     "sign_resolved": (np.abs(mean) > SIGN_SIGMAS * std / np.sqrt(max(n, 1))).tolist(),
                     "t_start_s": (cw.t_start[cw.valid] + t0).tolist(), "span_work_J": per.tolist()}
        total = per if total is None else total + per
    starts = out["moment_on_alpha"]["t_start_s"]
    if starts:
        t_end = starts[-1] + float(np.mean(np.diff(starts))) if len(starts) > 1 else starts[0] + 1.0 / f0
        out["energy_balance"] = energy_balance(run, case, (starts[0], t_end))
        out["sum_of_components_J"] = float(total.sum(axis=0).mean())
        out["sum_of_abs_components_J"] = float(np.abs(total).sum(axis=0).mean())
    return out
