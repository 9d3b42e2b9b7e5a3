"""Exact aerodynamic work per harmonic component and the energy balance on models/paper_1650m (issue 13):
one speed (default 40 m/s), stress stiffening and large deformation, undamped and 0.3 %, every case started
in the frequency-domain LCO (the study's start: ``study.time_cases.lco_motions``), the forces the solver
applied recorded at the study's deck rate with the mid-step velocities of the same steps, and the solver's
energy account.

    python experiments/energy_balance_paper.py [--speed 40] [--duration 150] [--out out/energy_balance_paper]

Per geometry and damping: the work per period of lift on h, drag on p and moment on alpha on the
components 0..5 f0 summed over the deck (``study.postprocess.aerodynamic_work``: mean over the periods of
the last 2/3 of the record inside the filters' valid interior, per-period scatter, sign resolved when |mean|
> 3 standard errors), and the energy balance over the same periods (wind, damping, energy change, residual
relative to the sum of the absolute works of lift, drag and moment). JSON ``energy_balance_paper.json``
and a bar figure ``work_components_U<U>.png``.

Cost: the frequency domain at one speed and two dampings (~2-5 min), 2 batches of 2 cases x ``--duration``
s (a few minutes each on 2 cores), the compiles.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODEL = ROOT / "models" / "paper_1650m" / "model.toml"
RF = ROOT / "models" / "aero" / "truss_girder_synthetic_rf.toml"
DAMPINGS = (0.0, 0.003)


@dataclass
class _Run:
    """What ``study.postprocess.aerodynamic_work`` reads of a study run."""

    geometry: str
    speeds: np.ndarray
    t_forces: np.ndarray
    deck_forces: np.ndarray
    energy_t: np.ndarray
    energy: np.ndarray


def run_geometry(model, rf, config, fd, geometry, U, duration, log):
    from taichi_flutter.analysis.spectra import fundamental_frequency
    from taichi_flutter.runs.recorders import STEP_DOFS, deck_nodes, mid_span_node
    from taichi_flutter.study.postprocess import aerodynamic_work, harmonic_window
    from taichi_flutter.study.time_cases import lco_motions
    from taichi_flutter.time.explicit import ExplicitSolver, Recorder
    from taichi_flutter.time.flutter_start import explicit_start
    from taichi_flutter.time.self_excited import SelfExcitedForces

    deck = deck_nodes(model)
    mid = mid_span_node(model, deck)
    probs = [fd[xi]["problem"] for xi in DAMPINGS]
    alpha = np.array([p.rayleigh["alpha"] if xi > 0 else 0.0 for p, xi in zip(probs, DAMPINGS)])
    beta = np.array([p.rayleigh["beta"] if xi > 0 else 0.0 for p, xi in zip(probs, DAMPINGS)])
    r = probs[1].rayleigh
    freqs = tuple(float(probs[1].modes.omega[k]) for k in r["modes"])
    motions = [lco_motions(fd[xi], [U])[0] for xi in DAMPINGS]
    if any(m is None for m in motions):
        raise SystemExit(f"no stable frequency-domain LCO at {U} m/s for every damping {DAMPINGS}")
    pl = SelfExcitedForces(model, rf, [U] * len(DAMPINGS), rho=config.rho)
    f_branch = float(probs[0].modes.omega[fd[0.0]["branch_index"]]) / (2 * np.pi)
    dt_guess = 9e-4
    every_mid = int(np.ceil(1.0 / (50 * f_branch) / dt_guess))
    every_deck = every_mid * max(1, int(np.floor((1.0 / (12 * f_branch)) / (every_mid * dt_guess))))
    rec_mid = Recorder([mid], ("rx",), every_mid, "mid")
    rec_f = Recorder(deck, STEP_DOFS, every_deck, "deck_forces")
    solver = ExplicitSolver(model, len(DAMPINGS), geometry, load_case="dead", rayleigh=(alpha, beta),
                            damping_frequencies=freqs, plugins=[pl], recorders=[rec_mid, rec_f],
                            energy_every=every_deck)
    solver.set_state(explicit_start(solver, pl, motions))
    dt = min(solver.resolve_dt("auto"), dt_guess)
    t0 = time.perf_counter()
    solver.run(int(duration / dt), dt)
    log(f"{geometry}: {int(duration / dt)} steps of {dt:.4g} s in {time.perf_counter() - t0:.0f} s")
    t_e, e = solver.energy_history()
    C = len(DAMPINGS)
    forces = rec_f.data.reshape(C, len(rec_f.t), len(deck), len(STEP_DOFS))
    run = _Run(geometry, np.full(C, U), rec_f.t - dt, forces, t_e, e)
    out = {}
    for c, xi in enumerate(DAMPINGS):
        a = -rec_mid.data[c, :, 0]  # alpha = -rx
        fs_mid = 1.0 / (rec_mid.t[1] - rec_mid.t[0])
        f0 = float(fundamental_frequency(a[len(a) // 3:], fs_mid))
        win = harmonic_window(float(run.t_forces[-1] - run.t_forces[0]), f0, (duration / 3, duration))
        w = aerodynamic_work(run, c, f0, win, model)
        last = a[-int(5 / f0 * fs_mid):]
        w.update({"damping": xi, "frequency": f0,
                  "alpha_amplitude_last_5_cycles_deg": float(np.rad2deg(np.ptp(last) / 2)),
                  "start_amplitude_deg": float(np.rad2deg(np.abs(a[: int(fs_mid / f0)]).max())), "dt": dt})
        out[f"xi{xi:g}"] = w
        eb = w["energy_balance"]
        log(f"{geometry} xi={xi:g}: f0 {f0:.4f} Hz, amplitude {w['alpha_amplitude_last_5_cycles_deg']:.3f} deg; "
            f"balance wind {eb['aero_work_J']:.4e} damping {eb['damping_J']:.4e} dE {eb['energy_change_J']:.4e} "
            f"rel {eb['relative_error']:.2e}")
        for k in ("moment_on_alpha", "lift_on_h", "drag_on_p"):
            log(f"   {k:16s} " + " ".join(f"{m / 1e3:+9.3f}" for m in w[k]["mean_work_J"]) + " kJ  resolved "
                + "".join("y" if s else "n" for s in w[k]["sign_resolved"]))
    solver.close()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speed", type=float, default=40.0)
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--geometries", nargs="+", default=["stress-stiffening", "large-deformation"])
    ap.add_argument("--out", default="out/energy_balance_paper")
    args = ap.parse_args(argv)
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.study.config import StudyConfig
    from taichi_flutter.study.frequency_cases import frequency_cases
    from taichi_flutter.study.runner import load_rf

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = lambda s: print(s, flush=True)  # noqa: E731
    model = load_model(str(MODEL))
    rf = load_rf(str(RF), log=lambda s: None)
    config = StudyConfig(str(MODEL), str(RF), [args.speed], dampings=DAMPINGS, duration=args.duration, start="lco")
    t0 = time.perf_counter()
    meta = model.metadata if isinstance(model.metadata, dict) else {}
    B = float(meta.get("bridge", {}).get("deck_width", rf.B))  # the study's deck width (study.runner)
    fd = frequency_cases(model, rf, config, B)
    log(f"frequency domain in {time.perf_counter() - t0:.0f} s")
    result = {"speed": args.speed, "duration_s": args.duration, "units": "J per period 1/f0 over the deck",
              "geometries": {g: run_geometry(model, rf, config, fd, g, args.speed, args.duration, log)
                             for g in args.geometries}}
    (out / "energy_balance_paper.json").write_text(json.dumps(result, indent=1))
    plot(out, result)
    return 0


def plot(out, result):
    from taichi_flutter.study import figures as fg

    plt = fg._plt()
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2), sharey=True)
    for ax, xi in zip(axes, DAMPINGS):
        for j, (g, per) in enumerate(result["geometries"].items()):
            w = per[f"xi{xi:g}"]
            o = np.array(w["orders"], dtype=float)
            for i, k in enumerate(("moment_on_alpha", "lift_on_h", "drag_on_p")):
                ax.bar(o - 0.4 + (3 * j + i + 0.5) * 0.8 / 6, w[k]["mean_work_J"], 0.8 / 6,
                       color=fg.STYLE.get(g, ("k", "x"))[0], alpha=(1.0, 0.55, 0.25)[i], label=f"{g}: {k}")
        ax.set_yscale("symlog", linthresh=1e3)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_title(f"xi = {100 * xi:g} %", fontsize=9)
        ax.set_xlabel("harmonic order i")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("work per period over the deck (J; + = the wind feeds it)")
    axes[0].legend(fontsize=6)
    fig.suptitle(f"paper_1650m, U = {result['speed']:g} m/s: work of the applied self-excited forces per component",
                 fontsize=10)
    written = []
    fg._save(fig, out / f"work_components_U{result['speed']:g}.png", written)


if __name__ == "__main__":
    sys.exit(main())
