"""Free decay of V-S-1 and T-S-1 of models/paper_1650m (paper Sect. 5.4, Figs. 16-17): damping ratio and
frequency against amplitude, stress stiffening vs large deformation, Rayleigh 0.3 % on V-S-1 and T-S-1.

    python experiments/free_decay.py [--out out/free_decay] [--duration 90] [--quick]

What it does
------------
For each geometry, one ``taichi-flutter run`` (the CLI, so the results files are the ones a user gets):
8 cases advanced together (cases are SIMD lanes: a block costs about what one case does), four initial
displacements along V-S-1 (``--v-amplitudes``, m at the mid-span) and four along T-S-1
(``--t-amplitudes``, deg at the mid-span), released from rest at the dead-load equilibrium, no wind,
Rayleigh damping 0.3 % at both modes (Eqs. 14-15). The mid-span deck node is recorded (uz, rx) every
0.05 s. The paper releases one large excitation and reads the damping along its slow decay; with 0.3 %
damping the amplitude falls by 2 % a cycle, so here each case starts at its own amplitude level and the
few cycles of each case give the damping and frequency at that level.

Identification (``taichi_flutter.analysis.decay.log_decrement``): peaks of the perturbed DOF about the
dead-load equilibrium, without a band-pass (the release is in the exact mode shape of the stress-stiffened
tangent, so the record holds that mode alone in stress stiffening, and very nearly so in large
deformation); the decrement over all cycles of the record gives one damping ratio and frequency per case
at the geometric mean of its first and last peak, positive and negative peaks averaged (this cancels a
shift of the centre of oscillation to first order); cycle-by-cycle decrements give the dots of the
figures. The Hilbert estimator of the same module needs ~3 cycles trimmed at each end for its band-pass
(its module notes), too many for records of 7-11 cycles.

Checks written to the summary: the damping identified at the smallest amplitude against the 0.3 % target
(``tolerance``: 5 % relative, the issue's), stress stiffening being amplitude-independent (it is a linear
system: f_int = f0 + K_t dq), and in large deformation the change of damping and frequency with amplitude.

Cost: dt = 0.188 ms (0.8 x the critical step, which the Rayleigh beta term lowers 5x at the highest
frequency), 318 930 steps per geometry for 60 s: measured 212 s (stress stiffening) and 192 s (large
deformation) for the 8 cases, 12-13k case-steps/s, 7 min in all with the modal analyses and compiles, on
the 2-core machine shared with other jobs (then one block of 8 lanes, on one thread; today two blocks
of 4 lanes, a thread each).

Measured (60 s, Rayleigh 0.3 %): stress stiffening 0.3000 % and the modal frequency (0.12109 / 0.19022 Hz)
at every amplitude; large deformation 0.2996-0.2992 % for V-S-1 (0.47-1.84 m) and 0.3000-0.2993 % for T-S-1
(0.45-3.14 deg), frequencies down by 0.04 % / 0.016 % at the largest amplitude. The paper's rise of the
T-S-1 damping with amplitude in large deformation (0.3 % within 0.5 deg, 1.7 % at 2.7 deg) is not
reproduced by this model (also not at 10 deg: 0.30 %); see the summary's ``checks``.

Output (``--out``): ``results_<geometry>.h5`` (the run files), ``free_decay.json`` (summary),
``fig16_vs1.png`` and ``fig17_ts1.png`` (damping ratio and frequency against amplitude, and time histories).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TARGET = 0.003
TOLERANCE = 0.05  # relative, on the damping at the smallest amplitude


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default=str(ROOT / "models/paper_1650m/model.toml"))
    p.add_argument("--out", default=str(ROOT / "out/free_decay"))
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds per case (default 60)")
    p.add_argument("--v-amplitudes", default="0.5:2:0.5", help="V-S-1 amplitudes at mid-span (m), start:stop:step")
    p.add_argument("--t-amplitudes", default="0.5:3.5:1", help="T-S-1 amplitudes at mid-span (deg), start:stop:step")
    p.add_argument("--geometries", default="stress-stiffening,large-deformation")
    p.add_argument("--damping", type=float, default=TARGET)
    p.add_argument("--quick", action="store_true", help="20 s (a smoke run)")
    p.add_argument("--reuse", action="store_true", help="analyse existing results files, run nothing")
    return p.parse_args(argv)


def run_geometry(args, geometry, mid_id, out):
    from taichi_flutter.cli import main

    path = out / f"results_{geometry}.h5"
    if args.reuse and path.exists():
        return path, None
    argv = ["run", args.model, "--geometry", geometry, "--duration", str(args.duration), "--dt", "auto",
            "--perturb", f"mode=V-S-1,amplitude={args.v_amplitudes}m,node={mid_id}",
            "--perturb", f"mode=T-S-1,amplitude={args.t_amplitudes}deg,node={mid_id}",
            "--damping", str(args.damping), "--damping-modes", "V-S-1,T-S-1",
            "--record", f"nodes={mid_id},dofs=uz+rx,every=0.05s,name=mid",
            "-o", str(path), "--json", str(out / f"run_{geometry}.json")]
    t0 = time.perf_counter()
    rc = main(argv)
    if rc != 0:
        raise SystemExit(f"taichi-flutter run failed for {geometry} (exit code {rc})")
    return path, time.perf_counter() - t0


def identify(res, args, x_eq):
    """Per case: logarithmic decrement of the perturbed DOF about the dead-load equilibrium ``x_eq``
    ({dof: value}), from its positive and from its negative peaks (the mean of the two cancels, to first
    order, a shift of the centre of oscillation in large deformation): over the whole record (one value per
    case) and cycle by cycle (damping against amplitude within the case)."""
    from taichi_flutter.analysis.decay import log_decrement

    rec = res.recorders["mid"]
    fs = 1.0 / float(np.median(np.diff(rec.t)))
    f_modes = json.loads(res.attrs["damping_mode_frequencies_hz"])  # V-S-1, T-S-1 (stress-stiffened modal)
    node = int(rec.node_id[0])
    out = []
    for c in range(res.n_cases):
        label = str(res.cases["perturb_mode"][c])
        dof, f_mode = ("uz", f_modes[0]) if label == "V-S-1" else ("rx", f_modes[1])
        y = rec.series(node, dof)[c] - x_eq[dof]
        whole, cycles = [], {"amplitude": [], "damping_ratio": [], "frequency_hz": []}
        for sign in (1.0, -1.0):
            one = log_decrement(sign * y, fs, f_mode, band=None, m_cycles=1)
            n_peaks = len(one.amplitude) + 1
            all_ = log_decrement(sign * y, fs, f_mode, band=None, m_cycles=n_peaks - 1)
            whole.append(all_)
            cycles["amplitude"] += one.amplitude.tolist()
            cycles["damping_ratio"] += one.damping_ratio.tolist()
            cycles["frequency_hz"] += one.natural_frequency.tolist()
        xi = 0.5 * (whole[0].damping_ratio[0] + whole[1].damping_ratio[0])
        f = 0.5 * (whole[0].natural_frequency[0] + whole[1].natural_frequency[0])
        pos, neg = whole[0].amplitude[0], whole[1].amplitude[0]
        out.append({"case": c, "mode": label, "dof": dof, "initial_amplitude": float(res.cases["perturb_amplitude"][c]),
                    "amplitude": float(0.5 * (pos + neg)), "damping_ratio": float(xi), "frequency_hz": float(f),
                    "damping_ratio_positive_peaks": float(whole[0].damping_ratio[0]),
                    "damping_ratio_negative_peaks": float(whole[1].damping_ratio[0]),
                    "cycles_used": int(round(whole[0].params["m_cycles"])), "f_modal_hz": f_mode,
                    "centre_offset": float(np.mean(y)), "windows": cycles})
    return out


def plot(results, histories, out, args):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for mode, unit, scale, fname, fig_no in (("V-S-1", "m", 1.0, "fig16_vs1.png", 16),
                                             ("T-S-1", "deg", 180.0 / np.pi, "fig17_ts1.png", 17)):
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
        for geometry, marker, colour in (("stress-stiffening", "o", "tab:blue"), ("large-deformation", "s", "tab:red")):
            if geometry not in results:
                continue
            pts = [e for e in results[geometry] if e["mode"] == mode]
            for k, e in enumerate(pts):
                w = e["windows"]
                axes[0].plot(np.array(w["amplitude"]) * scale, 100 * np.array(w["damping_ratio"]), ".",
                             color=colour, alpha=0.35, ms=3)
                axes[1].plot(np.array(w["amplitude"]) * scale, w["frequency_hz"], ".", color=colour, alpha=0.35, ms=3)
            a = np.array([e["amplitude"] for e in pts]) * scale
            axes[0].plot(a, [100 * e["damping_ratio"] for e in pts], marker, color=colour, label=geometry)
            axes[1].plot(a, [e["frequency_hz"] for e in pts], marker, color=colour, label=geometry)
            t, x = histories[geometry][mode]
            axes[2].plot(t, x * scale, color=colour, lw=0.8, label=geometry)
        axes[0].axhline(100 * args.damping, color="k", ls=":", lw=1, label=f"Rayleigh target {100 * args.damping:g} %")
        axes[0].set_xlabel(f"amplitude at mid-span ({unit})")
        axes[0].set_ylabel("damping ratio (%)")
        axes[1].set_xlabel(f"amplitude at mid-span ({unit})")
        axes[1].set_ylabel("frequency (Hz)")
        axes[2].set_xlabel("t (s)")
        axes[2].set_ylabel(f"mid-span {'uz' if mode == 'V-S-1' else 'rx'} from equilibrium ({unit}), largest case")
        for ax in axes:
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.suptitle(f"Free decay of {mode}, paper_1650m (cf. paper Fig. {fig_no}): markers one case each (decrement "
                     f"over the record), dots cycle by cycle (positive and negative peaks)", fontsize=10)
        fig.tight_layout()
        p = out / fname
        fig.savefig(p, dpi=130)
        plt.close(fig)
        paths.append(str(p))
    return paths


def main(argv=None):
    args = parse(argv)
    if args.quick:
        args.duration = min(args.duration, 20.0)
        args.v_amplitudes, args.t_amplitudes = "0.5:2:0.5", "0.5:3.5:1"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from taichi_flutter.runs.recorders import mid_span_node
    from taichi_flutter.model import load_model
    from taichi_flutter.time.results import read_results

    model = load_model(args.model)
    deck = np.asarray(model.groups["deck"])
    mid = mid_span_node(model, deck)
    mid_id = int(model.node_ids[mid])
    from taichi_flutter.fem.state import StructuralState

    d0 = StructuralState.initial(model).displacements()[mid]  # dead-load equilibrium of the mid-span node
    x_eq = {"uz": float(d0[2]), "rx": float(d0[3])}
    geometries = [g.strip() for g in args.geometries.split(",") if g.strip()]
    results, histories, runs = {}, {}, {}
    t_start = time.perf_counter()
    for g in geometries:
        path, wall = run_geometry(args, g, mid_id, out)
        res = read_results(path)
        results[g] = identify(res, args, x_eq)
        rec = res.recorders["mid"]
        histories[g] = {}
        for mode, dof in (("V-S-1", "uz"), ("T-S-1", "rx")):
            cs = [c for c in range(res.n_cases) if res.cases["perturb_mode"][c] == mode]
            c = max(cs, key=lambda k: res.cases["perturb_amplitude"][k])
            histories[g][mode] = (rec.t, rec.series(mid_id, dof)[c] - x_eq[dof])
        a = res.attrs
        runs[g] = {"results": str(path), "wall_s": wall, "run_wall_s": a["run_wall_s"], "n_steps": a["n_steps"],
                   "dt": a["dt"], "dt_limit": a["dt_limit"], "n_cases": a["n_cases"],
                   "case_steps_per_s": a["case_steps_per_s"], "compile_s": a["compile_s"],
                   "rayleigh_alpha": float(res.cases["rayleigh_alpha"][0]),
                   "rayleigh_beta": float(res.cases["rayleigh_beta"][0]),
                   "modes": a.get("damping_modes"), "f_modes_hz": json.loads(a["damping_mode_frequencies_hz"])}

    checks = {}
    for g, entries in results.items():
        for mode in ("V-S-1", "T-S-1"):
            pts = sorted((e for e in entries if e["mode"] == mode), key=lambda e: e["amplitude"])
            xi = np.array([e["damping_ratio"] for e in pts])
            f = np.array([e["frequency_hz"] for e in pts])
            small = pts[0]
            err = small["damping_ratio"] / args.damping - 1.0
            checks[f"{g} {mode}"] = {
                "smallest_amplitude": small["amplitude"], "damping_at_smallest": small["damping_ratio"],
                "relative_error_vs_target": err, "within_tolerance": bool(abs(err) <= TOLERANCE),
                "damping_range": [float(xi.min()), float(xi.max())],
                "damping_at_largest": pts[-1]["damping_ratio"], "largest_amplitude": pts[-1]["amplitude"],
                "frequency_at_smallest_hz": float(f[0]), "frequency_at_largest_hz": float(f[-1]),
                "frequency_change": float(f[-1] / f[0] - 1.0), "f_modal_hz": small["f_modal_hz"],
            }
    figures = plot(results, histories, out, args)
    summary = {
        "model": args.model, "target_damping": args.damping, "tolerance_relative": TOLERANCE,
        "duration_s": args.duration, "quick": args.quick,
        "units": {"amplitude": "m (V-S-1) or rad (T-S-1) at mid-span: geometric mean of the first and last peak "
                               "of the record, positive and negative peaks averaged", "frequency": "Hz"},
        "runs": runs, "checks": checks, "cases": results, "figures": figures,
        "wall_s": time.perf_counter() - t_start,
    }
    (out / "free_decay.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"free decay of paper_1650m, Rayleigh {100 * args.damping:g} % on V-S-1 and T-S-1, {args.duration:g} s")
    for key, c in checks.items():
        unit, s = ("deg", 180 / np.pi) if "T-S-1" in key else ("m", 1.0)
        print(f"  {key:32s} xi = {100 * c['damping_at_smallest']:.4f} % at {s * c['smallest_amplitude']:.3g} {unit} "
              f"({100 * c['relative_error_vs_target']:+.2f} % vs target) ... {100 * c['damping_at_largest']:.4f} % at "
              f"{s * c['largest_amplitude']:.3g} {unit}; f {c['frequency_at_smallest_hz']:.5f} -> "
              f"{c['frequency_at_largest_hz']:.5f} Hz (modal {c['f_modal_hz']:.5f})")
    for g, r in runs.items():
        print(f"  {g}: {r['n_cases']} cases x {r['n_steps']} steps (dt {1e3 * r['dt']:.4f} ms) in {r['run_wall_s']:.1f} s, "
              f"{r['case_steps_per_s']:.4g} case-steps/s")
    print(f"  summary {out / 'free_decay.json'}, figures {', '.join(figures)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
