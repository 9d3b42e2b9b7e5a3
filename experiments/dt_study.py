"""Time-step study of the implicit post-flutter response (paper Sect. 5.1, Fig. 12).

    python experiments/dt_study.py [--speed 40] [--dts 0.06,0.02,0.01,0.005] [--duration 400]
        [--geometry stress-stiffening] [--scheme newmark] [--processes 1] [--out DIR] [--quick]
        [--explicit-dt auto] [--explicit-from DIR] [--compare DIR,...] [--reanalyse]

The paper's ANSYS transient gives a stable torsional amplitude that depends on dt (3.7 deg at dt = 0.06 s,
4.6 at 0.02, 4.91 at 0.01, 4.96 at 0.005). Here: ``models/paper_1650m`` with the RF model of the shipped
synthetic truss FD set (``models/aero/truss_girder_synthetic_rf.toml``) at one wind speed with a stable LCO,
integrated

* implicitly (:class:`~taichi_flutter.time.implicit.ImplicitSolver` + the fully implicit self-excited-force
  hook :class:`~taichi_flutter.time.self_excited_implicit.ImplicitSelfExcited`) at each dt of ``--dts``,
* explicitly (:class:`~taichi_flutter.time.explicit.ExplicitSolver` + :class:`~taichi_flutter.time.
  self_excited.SelfExcitedForces`) at its own stable dt (0.98 ms in stress stiffening), the dt -> 0
  reference (first order in dt through its lagged aerodynamic velocity and apparent-mass terms),

all from the same state: the frequency-domain flutter-branch mode at the full-mode LCO (nonlinear scan at
that speed, node amplitudes of the LCO's span shape), scaled to ``--start`` x the LCO amplitude at x_max
(mid-span for T-S-1), with the steady lag states of that mode and the amplitude tracker at the mode's node
amplitudes (tracker live, no frozen amplitude): no lag-state transient, and the run starts next to the LCO
(the LCO attracts with a time constant tau = 1 / (omega A dxi/dA), ~120 s at 40 m/s on this bridge).

Per run: per-cycle amplitudes of mid-span torsion (half peak-to-peak between successive up-crossings,
extrema refined by a parabola), the stable amplitude (mean of the last ``--cycles`` cycles) and the LCO
amplitude ``A_inf`` of an exponential approach ``A(t) = A_inf + b exp(-t/tau)`` fitted to the cycles after
the first 2, with tau the frequency domain's attraction time (linear least squares: the table's estimate)
and with tau free (a check of that tau). Numerical damping: the closed-form algorithmic damping ratio
``-ln(rho)/Omega_bar`` and period elongation of the scheme at Omega = omega_LCO dt (principal roots of its
characteristic polynomial, the closed form tests/time/test_implicit.py checks the solver against), and the
LCO shift that damping alone would cause, ``-xi_num / (dxi/dA)`` with the frequency domain's damping slope.
``--scheme ansys`` (Newmark gamma = 0.505, ANSYS's default amplitude decay) shows that effect;
``--explicit-from DIR`` takes the explicit reference run of an earlier call instead of running it again.

Writes ``OUT/dt_study.json`` (table + settings), ``OUT/fig12_dt_study.png`` (amplitude vs dt, like Fig. 12,
and the envelopes), ``OUT/histories.npz`` and every finished case at once to ``OUT/cases/`` (an interrupted
or repeated call reuses the cases whose model, RF file, settings and start are unchanged).
``--geometry large-deformation`` is accepted but too slow on this model for this machine: ~105 ms per
implicit step with the aerodynamic hook (paper_1650m, 2-core box; 2.5 Newton corrections a step), i.e.
~2.3 h for the 400 s at dt = 0.005 alone. The default ``stress-stiffening`` (the tangent at the dead-load
state, as in the frequency domain) costs 9-20 ms per step, most of it in the hook (its Taichi kernels
and kinematics, ~8 ms per force evaluation; the LU is reused while the tracker amplitudes stay put).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "models" / "paper_1650m" / "model.toml"
RF = ROOT / "models" / "aero" / "truss_girder_synthetic_rf.toml"
PAPER_FIG12 = {"dt_s": [0.06, 0.02, 0.01, 0.005], "amplitude_deg": [3.7, 4.6, 4.91, 4.96]}


# ------------------------------------------------------------------------------------------------------
# schemes (their closed-form numerical damping: taichi_flutter.time.algorithmic_damping)
# ------------------------------------------------------------------------------------------------------
def make_scheme(name: str):
    """``newmark`` (average acceleration), ``ansys`` (Newmark gamma = 0.505, beta = 0.2525: ANSYS's
    default amplitude-decay factor 0.005), ``hht:ALPHA``, ``generalized-alpha:RHO``."""
    from taichi_flutter.time.implicit import generalized_alpha, hht, newmark

    key, _, arg = name.partition(":")
    if key == "newmark":
        return newmark()
    if key == "ansys":
        g = 0.005
        return newmark(0.5 + g, 0.25 * (1.0 + g) ** 2)
    if key == "hht":
        return hht(float(arg or 0.05))
    if key in ("generalized-alpha", "genalpha"):
        return generalized_alpha(float(arg or 0.8))
    raise SystemExit(f"--scheme {name!r}: use newmark, ansys, hht:ALPHA or generalized-alpha:RHO")


# ------------------------------------------------------------------------------------------------------
# frequency domain: the LCO and the flutter-branch mode to start from
# ------------------------------------------------------------------------------------------------------
def flutter_start(model_path, rf_path, speed, branch="T-S-1", n_modes=30, amplitudes_deg=None, ramp_from=24.0,
                  ramp_step=2.0):
    from taichi_flutter.aero.rational_function import load_rf_toml
    from taichi_flutter.frequency.fullmode import FullModeSolver, build_problem, nonlinear_scan
    from taichi_flutter.model.toml_io import load_model

    t0 = time.perf_counter()
    model = load_model(model_path)
    rf = load_rf_toml(rf_path)
    prob = build_problem(model, float(rf.B), n_modes=n_modes)
    fs = FullModeSolver(prob, rf)
    j = prob.resolve_mode(branch)
    if amplitudes_deg is None:
        amplitudes_deg = np.rad2deg(np.asarray(rf.amplitudes, dtype=float))
    A = np.deg2rad(np.asarray(amplitudes_deg, dtype=float))
    # a speed ramp as the flutter command's scan (warm starts): started at the LCO speed directly, the
    # branch search can land on a neighbouring mode (measured at 40 m/s: a 0.188 Hz branch, not T-S-1)
    speeds = np.append(np.arange(float(ramp_from), float(speed) - 1e-9, float(ramp_step)), float(speed))
    nl = nonlinear_scan(fs, speeds, A, j, progress=False)
    lcos = [lc for lc in nl.lco if lc["stable"] and lc["speed"] == float(speed)]
    if not lcos:
        raise SystemExit(f"no stable LCO of {branch} at {speed} m/s within {amplitudes_deg[0]:g}-"
                         f"{amplitudes_deg[-1]:g} deg (frequency domain): choose another --speed")
    k = nl.lco.index(lcos[0])
    lc, p = nl.lco[k], nl.lco_points[k]
    A_lco = np.deg2rad(lc["amplitude_deg"])
    xi = nl.damping[:, -1]
    ok = np.isfinite(xi)
    slope = float(np.interp(A_lco, A[ok], np.gradient(xi[ok], A[ok])))  # per rad
    if p is None or not p.converged:
        raise SystemExit(f"{branch} at {speed} m/s: no branch point at the LCO")
    i_max = int(nl.x_max["index"])
    node = int(prob.deck.nodes[i_max])
    omega = float(p.lam.imag)
    return {
        "branch": branch, "mode": j + 1, "speed": float(speed), "lco_amplitude_deg": float(lc["amplitude_deg"]),
        "lco_frequency_hz": float(lc["frequency"]), "damping_slope_per_deg": slope * math.pi / 180.0,
        "attraction_time_s": float(1.0 / (omega * A_lco * slope)) if slope > 0 else float("inf"),
        "x_max": nl.x_max, "node": node, "lam": complex(p.lam), "x": np.asarray(p.x),
        "deck_motion": np.asarray(fs.deck_motion(p.x)),
        "branch_damping_at_lco": float(p.damping), "B": float(rf.B), "seconds": time.perf_counter() - t0,
        "scan": {"amplitudes_deg": list(map(float, amplitudes_deg)), "damping_ratio": xi.tolist()},
    }


# ------------------------------------------------------------------------------------------------------
# one case (runs in a worker process with --processes > 1)
# ------------------------------------------------------------------------------------------------------
def file_digest(path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def case_key(cfg: dict, kind: str, dt) -> dict:
    """What a stored case result must match to be reused (files by content, settings, the start)."""
    return {"kind": kind, "dt": dt, "model_sha": file_digest(cfg["model"]), "rf_sha": file_digest(cfg["rf"]),
            "speed": cfg["start"]["speed"], "lco_amplitude_deg": round(cfg["start"]["lco_amplitude_deg"], 9),
            "geometry": cfg["geometry"], "scheme": cfg["scheme"] if kind == "implicit" else None,
            "duration": cfg["duration"], "start_factor": cfg["start_factor"],
            "explicit_dt": cfg["explicit_dt"] if kind == "explicit" else None}


def case_path(cfg: dict, kind: str, dt) -> Path:
    """OUT/cases/<name> (no suffix; .json and .npz are appended), e.g. implicit_dt5ms_stress-stiffening_newmark."""
    name = f"{kind}_{'auto' if dt is None else f'dt{1e3 * dt:g}ms'.replace('.', 'p')}_{cfg['geometry']}"
    if kind == "implicit":
        name += "_" + cfg["scheme"].replace(":", "-").replace(".", "p")
    return Path(cfg["case_dir"]) / name


def run_case(cfg: dict, i: int) -> dict:
    """Case i of ``cfg["cases"]`` (("explicit", None) or ("implicit", dt)); a result stored by an earlier
    call with the same settings (:func:`case_key`) is read back instead of run again. Every finished case
    is stored at once (OUT/cases/), so an interrupted study resumes where it stopped."""
    kind, dt_case = cfg["cases"][i]
    path = case_path(cfg, kind, dt_case)
    key = case_key(cfg, kind, dt_case)
    meta_file, data_file = Path(str(path) + ".json"), Path(str(path) + ".npz")
    if meta_file.exists() and data_file.exists():
        meta = json.loads(meta_file.read_text())
        if meta.get("key") == key:
            arrays = np.load(data_file)
            return {**meta["result"], **{k: arrays[k] for k in arrays.files}, "reused": str(path)}
    result = _run_case(cfg, kind, dt_case)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.asarray(result[k]) for k in ("t", "rx", "uz")}
    np.savez_compressed(data_file, **arrays)
    meta_file.write_text(json.dumps({"key": key, "result": {k: v for k, v in result.items() if k not in arrays}},
                                    indent=1, default=float) + "\n")
    return result


def _run_case(cfg: dict, kind: str, dt_case) -> dict:
    from taichi_flutter import backend

    backend.init("cpu")
    from taichi_flutter.aero.rational_function import load_rf_toml
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.time.flutter_start import BranchMotion, explicit_start, implicit_start
    from taichi_flutter.time.implicit_pool import report

    model = load_model(cfg["model"])
    rf = load_rf_toml(cfg["rf"])
    system = StructuralSystem(model)
    st = cfg["start"]
    node, U = st["node"], st["speed"]
    motion = BranchMotion.from_vector(system.dofs, st["lam"], st["x"], st["deck_motion"], U, node,
                                      cfg["start_factor"] * np.deg2rad(st["lco_amplitude_deg"]))
    duration = float(cfg["duration"])
    t0 = time.perf_counter()
    if kind == "implicit":
        from taichi_flutter.time.implicit import ImplicitSolver, Recorder
        from taichi_flutter.time.self_excited_implicit import ImplicitSelfExcited

        dt = float(dt_case)
        hook = ImplicitSelfExcited(model, rf, U)
        solver = ImplicitSolver(system, dt, make_scheme(cfg["scheme"]), geometry=cfg["geometry"], dead_load="dead",
                                external=hook)
        ds = implicit_start(solver, hook, motion)
        n = int(math.ceil(duration / dt - 1e-9))
        every = max(1, n // 100)

        def cb(d, info, k=[0]):  # noqa: B006 - step counter
            k[0] += 1
            if k[0] % every == 0:
                report(k[0] / n)

        t_build = time.perf_counter() - t0
        res = solver.run(ds, n, Recorder([node]), callback=cb)
        wall = time.perf_counter() - t0 - t_build
        below, above = hook.range_counts()
        return {"kind": "implicit", "dt": dt, "t": res.t, "rx": res.displacement[:, 0, 3],
                "uz": res.displacement[:, 0, 2], "steps": n, "wall_s": wall, "build_s": t_build,
                "ms_per_step": 1e3 * wall / n, "newton_iterations_per_step": float(res.iterations.mean()),
                "factorizations": int(res.factorizations), "timing_s": {k: float(v) for k, v in res.timing.items()},
                "steps_above_rf_range": int(above.max()), "steps_below_rf_range": int(below.max())}

    from taichi_flutter.time.explicit import ExplicitSolver, Recorder
    from taichi_flutter.time.self_excited import SelfExcitedForces

    pl = SelfExcitedForces(model, rf, [U])
    every = int(cfg.get("explicit_every", 10))  # ~5 ms between samples at the ~0.5 ms explicit step
    rec = Recorder([node], ("rx", "uz"), every=every)
    solver = ExplicitSolver(system, 1, cfg["geometry"], load_case="dead", plugins=[pl], recorders=[rec])
    dt = solver.resolve_dt(cfg.get("explicit_dt", "auto"))
    state = explicit_start(solver, pl, [motion])
    n = int(math.ceil(duration / dt))
    piece = max(every, (n // 50) // every * every)
    t_build = time.perf_counter() - t0
    done = 0
    while done < n:
        k = min(piece, n - done)
        solver.run(k, dt, state=state)
        state = None
        done += k
        report(done / n)
    wall = time.perf_counter() - t0 - t_build
    t, idx = np.unique(np.round(rec.t / dt).astype(np.int64), return_index=True)  # pieces share end samples
    data = rec.data[0][idx]
    insts = [str(s) for s in solver.instabilities(dt)]
    below, above = pl.range_counts()
    return {"kind": "explicit", "dt": dt, "t": t * dt, "rx": data[:, 0], "uz": data[:, 1], "steps": n,
            "wall_s": wall, "build_s": t_build, "steps_per_s": n / wall, "instabilities": insts,
            "steps_above_rf_range": int(above.max()), "steps_below_rf_range": int(below.max())}


# ------------------------------------------------------------------------------------------------------
# analysis
# ------------------------------------------------------------------------------------------------------
def analyse(run: dict, tau_fd: float, n_cycles: int) -> dict:
    """Envelope, stable amplitude of the last ``n_cycles`` cycles, and the LCO amplitude A_inf of
    ``A(t) = A_inf + b exp(-t/tau)`` fitted after the first 2 cycles: with tau the frequency domain's
    attraction time (linear least squares, the estimate used in the table) and with tau free
    (analysis.amplitude.lco_extrapolation)."""
    from taichi_flutter.analysis.amplitude import lco_extrapolation, upcrossing_cycles

    tm, a, up = upcrossing_cycles(run["t"], run["rx"])
    a = np.rad2deg(a)
    if len(a) == 0:  # shorter than a cycle (smoke runs): half the peak-to-peak of the record
        x = np.rad2deg(np.asarray(run["rx"]))
        return {"frequency_hz": float("nan"), "n_cycles": 0, "envelope_t": [], "envelope_deg": [],
                "amplitude_end_deg": float(0.5 * np.ptp(x)), "end_cycles": 0, "amplitude_end_variation": float("nan"),
                "amplitude_start_deg": float(0.5 * np.ptp(x)), "amplitude_inf_deg": None, "fit_residual_deg": None,
                "amplitude_inf_free_tau_deg": None, "tau_free_s": None}
    f0 = (len(up) - 1) / (up[-1] - up[0])
    m = min(n_cycles, len(a))
    out = {"frequency_hz": float(f0), "n_cycles": int(len(a)), "envelope_t": tm.tolist(), "envelope_deg": a.tolist(),
           "amplitude_end_deg": float(a[-m:].mean()), "end_cycles": int(m),
           "amplitude_end_variation": float(np.abs(a[-m:] - a[-m:].mean()).max() / a[-m:].mean()),
           "amplitude_start_deg": float(a[0])}
    out.update({"amplitude_inf_deg": None, "fit_residual_deg": None, "amplitude_inf_free_tau_deg": None,
                "tau_free_s": None})
    if len(a) - 2 >= 4 and np.isfinite(tau_fd):
        ex = lco_extrapolation(tm, a, tau=tau_fd, skip=2)
        out.update({"amplitude_inf_deg": ex.amplitude, "fit_residual_deg": ex.residual})
    if len(a) - 2 >= 6:
        ex = lco_extrapolation(tm, a, skip=2)
        if np.isfinite(ex.tau):
            out.update({"amplitude_inf_free_tau_deg": ex.amplitude, "tau_free_s": ex.tau})
    return out


def make_figure(path, summary, others=()):
    """Fig. 12 analogue: stable amplitude vs dt (this study and ``others``: summaries of other calls, e.g.
    another scheme), relative to the explicit reference next to the paper's ANSYS values, and the
    envelopes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fd = summary["frequency_domain"]
    rows = [r for r in summary["table"] if r["kind"] == "implicit"]
    ex = next((r for r in summary["table"] if r["kind"] == "explicit"), None)
    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(15, 4.6))
    dts = [r["dt_s"] for r in rows]
    colors = {}
    (ln,) = ax1.semilogx(dts, [r["amplitude_end_deg"] for r in rows], "o-", label=f"{summary['scheme']}: last cycles")
    colors[summary["scheme"]] = ln.get_color()
    if all(r["amplitude_inf_deg"] is not None for r in rows):
        ax1.semilogx(dts, [r["amplitude_inf_deg"] for r in rows], "s--", mfc="none",
                     label=f"{summary['scheme']}: A_inf (fit)")
    for o in others:
        orow = [r for r in o["table"] if r["kind"] == "implicit"]
        if orow:
            (ln,) = ax1.semilogx([r["dt_s"] for r in orow], [r["amplitude_end_deg"] for r in orow], "o-",
                                 label=f"{o['scheme']}: last cycles")
            colors[o["scheme"]] = ln.get_color()
        for r in (r for r in o["table"] if r["kind"] == "explicit"):
            if ex is None or abs(r["dt_s"] - ex["dt_s"]) > 1e-12:
                ax1.axhline(r["amplitude_end_deg"], color="k", lw=1, ls="--",
                            label=f"explicit (dt = {1e3 * r['dt_s']:.2f} ms)")
    if ex is not None:
        ax1.axhline(ex["amplitude_end_deg"], color="k", lw=1, label=f"explicit (dt = {1e3 * ex['dt_s']:.2f} ms)")
    ax1.axhline(fd["lco_amplitude_deg"], color="g", ls=":", label="frequency domain (full mode)")
    ax1.ticklabel_format(axis="y", useOffset=False)
    ax1.set_xlabel("implicit dt (s)")
    ax1.set_ylabel("stable torsional amplitude at mid-span (deg)")
    ax1.set_title(f"{summary['scheme']}, {summary['geometry']}, U = {fd['speed']:g} m/s")
    ax1.legend(fontsize=8)
    ax1.invert_xaxis()
    ref = ex["amplitude_end_deg"] if ex is not None else rows[-1]["amplitude_end_deg"]
    ax2.semilogx(dts, [r["amplitude_end_deg"] / ref for r in rows], "o-", color=colors[summary["scheme"]],
                 label=f"{summary['scheme']} / explicit")
    for o in others:
        orow = [r for r in o["table"] if r["kind"] == "implicit"]
        if orow:
            ax2.semilogx([r["dt_s"] for r in orow], [r["amplitude_end_deg"] / ref for r in orow], "o-",
                         color=colors.get(o["scheme"]), label=f"{o['scheme']} / explicit")
    pa = np.asarray(PAPER_FIG12["amplitude_deg"])
    ax2.semilogx(PAPER_FIG12["dt_s"], pa / pa[-1], "^:", color="r", label="paper Fig. 12 (ANSYS) / its dt = 0.005")
    ax2.set_xlabel("dt (s)")
    ax2.set_ylabel("relative stable amplitude")
    ax2.legend(fontsize=8)
    ax2.invert_xaxis()
    for r in summary["table"]:
        lab = f"{r['kind']} dt = {r['dt_s']:.3g} s"
        ax3.plot(r["envelope_t"], r["envelope_deg"], lw=1, label=lab)
    ticks = sorted(set(dts) | set(PAPER_FIG12["dt_s"]))
    for ax in (ax1, ax2):
        ax.set_xticks(ticks)
        ax.set_xticklabels([f"{v:g}" for v in ticks])
        ax.minorticks_off()
    ax3.ticklabel_format(axis="y", useOffset=False)
    ax3.set_xlabel("t (s)")
    ax3.set_ylabel("cycle amplitude (deg)")
    ax3.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------------------
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=str(MODEL))
    ap.add_argument("--rf", default=str(RF))
    ap.add_argument("--branch", default="T-S-1")
    ap.add_argument("--speed", type=float, default=40.0, help="wind speed (m/s) with a stable LCO (default 40)")
    ap.add_argument("--dts", default="0.06,0.02,0.01,0.005", help="implicit time steps (s)")
    ap.add_argument("--explicit-dt", default="auto", help="explicit time step (s) or auto (default)")
    ap.add_argument("--no-explicit", action="store_true", help="skip the explicit reference run")
    ap.add_argument("--explicit-from", default=None, metavar="DIR",
                    help="take the explicit run from an earlier call's output DIR (implies --no-explicit)")
    ap.add_argument("--duration", type=float, default=400.0, help="simulated time of every run (s)")
    ap.add_argument("--start", type=float, default=1.0, help="start amplitude / frequency-domain LCO amplitude")
    ap.add_argument("--geometry", default="stress-stiffening",
                    choices=("stress-stiffening", "large-deformation", "linear"))
    ap.add_argument("--scheme", default="newmark", help="newmark | ansys | hht:ALPHA | generalized-alpha:RHO")
    ap.add_argument("--cycles", type=int, default=10, help="cycles averaged for the stable amplitude")
    ap.add_argument("--processes", type=int, default=1, help="cases run side by side (default 1: serially)")
    ap.add_argument("--out", default=str(ROOT / "out" / "dt_study"))
    ap.add_argument("--quick", action="store_true", help="smoke run: dt 0.06 and 0.02, 30 s")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--compare", default=None, metavar="DIR[,DIR]",
                    help="also plot the implicit rows of earlier calls' outputs (e.g. another --scheme)")
    ap.add_argument("--reanalyse", action="store_true",
                    help="redo the analysis and figure of the runs already in --out (no runs)")
    args = ap.parse_args(argv)

    dts = [float(v) for v in args.dts.split(",") if v.strip()]
    duration = args.duration
    if args.quick:
        dts, duration = [0.06, 0.02], min(duration, 30.0)
    scheme = make_scheme(args.scheme)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from taichi_flutter import backend

    backend.init("cpu")
    from taichi_flutter.time.implicit_pool import run_cases

    t_all = time.perf_counter()
    if args.reanalyse:
        # the runs of an earlier call (OUT/dt_study.json + OUT/histories.npz): analysis and figure only
        runs, old = load_runs(out)
        fd, settings = old["frequency_domain"], {k: old[k] for k in ("model", "rf", "geometry", "scheme", "duration_s",
                                                                      "start_factor", "processes")}
        scheme = make_scheme(settings["scheme"])
        run_wall = old.get("run_wall_s", old.get("wall_s"))
    else:
        st = flutter_start(args.model, args.rf, args.speed, args.branch)
        print(f"frequency domain: {st['branch']} at {st['speed']:g} m/s: LCO {st['lco_amplitude_deg']:.4f} deg at "
              f"x = {st['x_max']['x']:.1f} m, {st['lco_frequency_hz']:.4f} Hz, dxi/dA = "
              f"{st['damping_slope_per_deg']:.3e} /deg, attraction time {st['attraction_time_s']:.0f} s "
              f"({st['seconds']:.1f} s)", file=sys.stderr)
        if args.geometry == "large-deformation":
            est = sum(duration / dt for dt in dts) * 0.105 / 60
            print(f"large deformation: ~105 ms per implicit step with the aerodynamic hook on paper_1650m, "
                  f"~{est:.0f} min for these runs", file=sys.stderr)
        # the explicit reference first (the cheapest, and the one every implicit run is compared with)
        cases = [] if args.no_explicit or args.explicit_from else [("explicit", None)]
        cases += [("implicit", d) for d in dts]
        cfg = {"model": str(args.model), "rf": str(args.rf), "cases": cases, "duration": duration,
               "geometry": args.geometry, "scheme": args.scheme, "start": st, "start_factor": args.start,
               "explicit_dt": args.explicit_dt if args.explicit_dt == "auto" else float(args.explicit_dt),
               "case_dir": str(out / "cases")}
        runs = run_cases(functools.partial(run_case, cfg), len(cases), processes=args.processes,
                         progress=not args.no_progress, label="dt study")
        for r in runs:
            if r.get("reused"):
                print(f"reused {r['reused']}", file=sys.stderr)
        runs = [r for r in runs if r["kind"] == "implicit"] + [r for r in runs if r["kind"] == "explicit"]
        if args.explicit_from:
            runs += [r for r in load_runs(Path(args.explicit_from))[0] if r["kind"] == "explicit"]
        run_wall = time.perf_counter() - t_all
        np.savez_compressed(out / "histories.npz", **{f"{r['kind']}_{r['dt']:.6g}_{k}": np.asarray(r[k])
                                                     for r in runs for k in ("t", "rx", "uz")})
        fd = {k: v for k, v in st.items() if k not in ("x", "deck_motion", "lam")}
        fd["lambda"] = [st["lam"].real, st["lam"].imag]

        def rel(p):
            p = Path(p).resolve()
            return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)

        settings = {"model": rel(args.model), "rf": rel(args.rf), "geometry": args.geometry, "scheme": args.scheme,
                    "duration_s": duration, "start_factor": args.start, "processes": args.processes}
    summary = summarise(runs, fd, settings, scheme, args.cycles)
    summary["run_wall_s"] = run_wall
    text = json.dumps(summary, indent=1, default=float)
    (out / "dt_study.json").write_text(text + "\n")
    others = [json.loads((Path(d) / "dt_study.json").read_text()) for d in (args.compare or "").split(",") if d]
    make_figure(out / "fig12_dt_study.png", summary, others)
    cols = ("kind", "dt_s", "amplitude_end_deg", "amplitude_inf_deg", "frequency_hz", "algorithmic_damping_ratio",
            "period_elongation")
    print("  ".join(f"{c:>18s}" for c in cols))
    for r in summary["table"]:
        print("  ".join(f"{r.get(c)!s:>18.18s}" if not isinstance(r.get(c), float) else f"{r.get(c):18.6g}"
                        for c in cols))
    print(f"wrote {out / 'dt_study.json'}, {out / 'fig12_dt_study.png'}", file=sys.stderr)


def load_runs(directory: Path):
    """The runs (histories + per-run figures) and the summary of an earlier call writing to ``directory``."""
    old = json.loads((directory / "dt_study.json").read_text())
    hist = np.load(directory / "histories.npz")
    runs = []
    for r in old["table"]:
        key = f"{r['kind']}_{r['dt_s']:.6g}"
        meta = {k: r[k] for k in RUN_META if k in r}
        runs.append({**meta, "kind": r["kind"], "dt": r["dt_s"], **{k: hist[f"{key}_{k}"] for k in ("t", "rx", "uz")}})
    return runs, old


RUN_META = ("steps", "wall_s", "build_s", "ms_per_step", "newton_iterations_per_step", "factorizations", "timing_s",
            "steps_per_s", "instabilities", "steps_above_rf_range", "steps_below_rf_range")


def summarise(runs, fd, settings, scheme, n_cycles) -> dict:
    """The JSON summary: settings, the frequency-domain LCO, and one table row per run."""
    import platform

    from taichi_flutter.time.algorithmic_damping import numerical_damping

    w = 2 * math.pi * fd["lco_frequency_hz"]
    tau = float(fd["attraction_time_s"])
    table = []
    for run in runs:
        row = {"kind": run["kind"], "dt_s": float(run["dt"])}
        row.update({k: run[k] for k in RUN_META if k in run})
        if run["kind"] == "implicit":
            Om = w * run["dt"]
            nd = numerical_damping(scheme, Om)
            row.update({"Omega": Om, "steps_per_period": 1.0 / (fd["lco_frequency_hz"] * run["dt"]),
                        "algorithmic_damping_ratio": nd["damping_ratio"], "spectral_radius": nd["spectral_radius"],
                        "period_elongation": nd["period_elongation"],
                        "lco_shift_from_algorithmic_damping_deg": -nd["damping_ratio"] / fd["damping_slope_per_deg"]})
        row.update(analyse(run, tau, n_cycles))
        table.append(row)
    ex = next((r for r in table if r["kind"] == "explicit"), None)
    for r in table:
        if ex is not None and r["kind"] == "implicit":
            r["difference_to_explicit_end_deg"] = r["amplitude_end_deg"] - ex["amplitude_end_deg"]
            if r["amplitude_inf_deg"] is not None and ex["amplitude_inf_deg"] is not None:
                r["difference_to_explicit_inf_deg"] = r["amplitude_inf_deg"] - ex["amplitude_inf_deg"]
                r["relative_difference_to_explicit_inf"] = r["amplitude_inf_deg"] / ex["amplitude_inf_deg"] - 1.0
    return {
        "experiment": "dt study (paper Fig. 12)", **settings,
        "scheme_parameters": {"gamma": scheme.gamma, "beta": scheme.beta, "alpha_m": scheme.alpha_m,
                              "alpha_f": scheme.alpha_f},
        "structural_damping": 0.0, "frequency_domain": fd, "paper_fig12": PAPER_FIG12,
        "amplitude_estimates": {
            "amplitude_end_deg": f"mean cycle amplitude of the last {n_cycles} cycles (up-crossing to up-crossing)",
            "amplitude_inf_deg": "A_inf of A(t) = A_inf + b exp(-t/tau), tau = the frequency domain's attraction "
                                 "time 1/(omega A dxi/dA), least squares over the cycles after the first 2",
            "amplitude_inf_free_tau_deg": "the same with tau fitted too (tau_free_s)"},
        "units": {"amplitude": "deg (mid-span torsion, half peak-to-peak per cycle)", "dt": "s", "Omega": "omega dt"},
        "table": table, "machine": f"{platform.processor() or platform.machine()}, shared",
    }


if __name__ == "__main__":
    main()
