"""Throughput of the paper study's own time-domain batches (issue 17): paper_1650m, the shipped truss RF
model with the live amplitude tracker, the study's recorders, every case started in the frequency-domain
LCO (4-13 deg), stress stiffening and large deformation, undamped and at 0.3 %, C = 8 and 16.

    python benchmarks/study_throughput.py --json OUT.json [--duration 10] [--cases 8 16]
        [--geometries stress-stiffening large-deformation] [--dampings 0 0.003] [--repeat 2] [--threads 2]

Every batch runs through :func:`taichi_flutter.study.time_cases.time_case` (the study's own code: RF
plug-in, tracker, recorders, LCO start via :mod:`taichi_flutter.time.flutter_start`); the frequency domain
through :func:`taichi_flutter.study.frequency_cases.frequency_cases` (16 speeds, 29-44 m/s; C = 8 takes
every other one, 30-44 m/s, the paper's damped speeds). The solver the study builds is wrapped to compile
its kernels before the timed run (:meth:`ExplicitSolver.compile`) and, for C = 8, to force the layout:
``cooperative`` (both cores on one block) and ``blocks`` (the default: one thread per block), run
alternately ``--repeat`` times, so ``single_block_speedup`` is a ratio measured under the same load.
CPU seconds of this process are recorded too (``case_steps_per_cpu_s``: less sensitive to the load of a
shared machine than the wall clock; for ``cooperative`` they include the waiting threads' spinning).

``compile_s``: solver build + kernel compile of each configuration in this process, whose Taichi offline
cache is a fresh temporary directory (cold: kernels shared with an earlier configuration, Taichi's small
helpers, are not compiled twice); ``--warm-cache`` uses ``$TI_OFFLINE_CACHE_FILE_PATH`` instead.

Reported per configuration: case-steps/s, wall seconds per simulated second (the batch) and per case,
dt, compile_s and the load average. JSON keys (large deformation, C = 8, ``blocks``, best of the repeats):
``undamped_s_per_sim_s``, ``damped_s_per_sim_s``, ``damped_cost_ratio``, ``single_block_speedup`` (C = 8,
cooperative / blocks, the median of the alternating pairs; per geometry and damping in
``single_block_speedups``), ``damped_cost_ratio_cpu`` (the same from CPU seconds), ``full_study_minutes_predicted``
(``experiments/paper_study.py``: per geometry an 11-case undamped batch -- 2 blocks, timed as C = 16 -- and
an 8-case damped batch, 300 s each, plus their compile and the frequency domain measured here),
``rayleigh_damped_s_per_sim_s_predicted`` (the same batch with ``damping_model="rayleigh"``: its step
from the Rayleigh limit, the cost per step measured here), ``per_configuration``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODEL = ROOT / "models" / "paper_1650m" / "model.toml"
RF = ROOT / "models" / "aero" / "truss_girder_synthetic_rf.toml"
SPEEDS_16 = np.arange(29.0, 44.5, 1.0)
PAPER_DURATION = 300.0
PAPER_UNDAMPED_CASES = 11  # 24:44:2 m/s (experiments/paper_study.py): 2 blocks of 8 lanes


def load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


class SolverFactory:
    """Stands in for ``ExplicitSolver`` inside ``time_cases``: the study's own arguments, plus ``extra``
    (layout), and the kernels compiled before the study times its run."""

    def __init__(self, solver_class, **extra):
        self.solver_class = solver_class
        self.extra = extra
        self.compile_s = None
        self.solver = None

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        solver = self.solver_class(*args, **kwargs, **self.extra)
        solver.compile()
        self.compile_s = time.perf_counter() - t0
        self.cpu0 = time.process_time()
        self.solver = solver
        return solver


OUT_OF_DATE = ("benchmarks/study_throughput.py predates the study's run layer: it swaps "
               "time_cases.ExplicitSolver and calls the old time_case(model, rf, config, geometry, fd, xi), "
               "while the study now runs each batch from a BatchPlan spec through run_explicit. It must be "
               "rewritten on the study's BatchPlans before it measures anything (issue 17, goals 2-3).")


def main(argv=None):
    sys.exit(OUT_OF_DATE)  # the code below is kept as the outline of the rewrite, not run
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", required=True)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per batch (default 10)")
    ap.add_argument("--cases", type=int, nargs="+", default=[8, 16], choices=[8, 16])
    ap.add_argument("--geometries", nargs="+", default=["stress-stiffening", "large-deformation"])
    ap.add_argument("--dampings", type=float, nargs="+", default=[0.0, 0.003])
    ap.add_argument("--repeat", type=int, default=2, help="alternating auto/blocks runs at C = 8")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warm-cache", action="store_true")
    ap.add_argument("--summarise", default=None, metavar="JSON", help="recompute the summary of a finished run")
    args = ap.parse_args(argv)
    if args.summarise:
        old = json.loads(Path(args.summarise).read_text())
        old.pop("partial", None)
        out = dict(old, **summarise(old["per_configuration"], old["frequency_domain_s"], args))
        Path(args.json).write_text(json.dumps(out, indent=2, default=float))
        print(json.dumps({k: v for k, v in out.items() if k != "per_configuration"}, indent=1, default=float))
        return out

    if not args.warm_cache:
        os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = tempfile.mkdtemp(prefix="ti_cold_cache_")
    from taichi_flutter import backend

    backend.init("cpu", cpu_max_num_threads=args.threads)
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.study import time_cases
    from taichi_flutter.study.config import StudyConfig
    from taichi_flutter.study.frequency_cases import frequency_cases
    from taichi_flutter.study.runner import load_rf
    from taichi_flutter.time.explicit import ExplicitSolver
    from taichi_flutter.fem.damping import rayleigh_damping_ratio
    from taichi_flutter.time.explicit_stability import SAFETY, damped_limit

    print(f"start: {load()}", flush=True)
    model = load_model(str(MODEL))
    rf = load_rf(str(RF), log=lambda s: None)
    B = float(model.metadata.get("bridge", {}).get("deck_width", rf.B)) if isinstance(model.metadata, dict) else rf.B
    config16 = StudyConfig(str(MODEL), str(RF), SPEEDS_16, dampings=tuple(args.dampings), duration=args.duration,
                           start="lco")
    t0 = time.perf_counter()
    fd = frequency_cases(model, rf, config16, B)
    fd_s = time.perf_counter() - t0
    print(f"frequency domain ({len(args.dampings)} dampings, {len(SPEEDS_16)} speeds): {fd_s:.0f} s; {load()}",
          flush=True)
    configs = {16: config16,
               8: StudyConfig(str(MODEL), str(RF), SPEEDS_16[1::2], dampings=tuple(args.dampings),
                              duration=args.duration, start="lco")}
    rows = []
    for geometry in args.geometries:
        for xi in args.dampings:
            for C in args.cases:
                layouts = ["cooperative", "blocks"] if C == 8 else ["blocks"]
                for rep in range(args.repeat if C == 8 else 1):
                    for layout in layouts:
                        factory = SolverFactory(ExplicitSolver, layout=layout, threads=args.threads)
                        time_cases.ExplicitSolver = factory
                        try:
                            run = time_cases.time_case(model, rf, configs[C], geometry, fd, xi)
                            cpu_s = time.process_time() - factory.cpu0
                        finally:
                            time_cases.ExplicitSolver = ExplicitSolver
                        sim = run.t_mid[-1] - run.t_mid[0] if len(run.t_mid) > 1 else args.duration
                        n_steps = run.throughput * run.wall_s / C
                        row = dict(geometry=geometry, damping=xi, cases=C, layout=factory.solver.layout,
                                   requested_layout=layout, repeat=rep, dt=run.dt, steps=int(round(n_steps)),
                                   simulated_s=float(n_steps * run.dt), wall_s=run.wall_s,
                                   case_steps_per_s=run.throughput, cpu_s=cpu_s,
                                   case_steps_per_cpu_s=n_steps * C / cpu_s,
                                   wall_s_per_sim_s=run.wall_s / (n_steps * run.dt),
                                   wall_s_per_sim_s_per_case=run.wall_s / (n_steps * run.dt) / C,
                                   compile_s=factory.compile_s if rep == 0 else None,
                                   damping_model=factory.solver.damping_model,
                                   start_amplitude_deg=np.rad2deg(run.start_amplitude).round(2).tolist(),
                                   start_kind=run.start_kind, instabilities=len(run.instabilities),
                                   load_average=os.getloadavg()[0], recorded_span_s=float(sim))
                        if xi > 0 and factory.solver.damping_model == "lowpass":
                            sb = factory.solver.stability()  # the same omega_max bound, Rayleigh's limit
                            row["rayleigh_dt_auto"] = SAFETY * float(np.min(
                                damped_limit(sb.omega_max, rayleigh_damping_ratio(sb.omega_max,
                                                                                  *factory.solver.rayleigh))))
                        rows.append(row)
                        Path(args.json).write_text(json.dumps(dict(partial=True, per_configuration=rows,
                                                                   frequency_domain_s=fd_s), indent=2, default=float))
                        print(f"{geometry:18s} xi={xi:<6g} C={C:2d} {row['layout']:11s}: dt {run.dt * 1e3:.3f} ms, "
                              f"{run.throughput:8.0f} case-steps/s, {row['wall_s_per_sim_s']:.3f} wall s per sim s "
                              f"({row['wall_s_per_sim_s_per_case']:.4f} per case), compile "
                              f"{row['compile_s'] if row['compile_s'] is None else round(row['compile_s'], 1)} s; "
                              f"{load()}", flush=True)
    out = summarise(rows, fd_s, args)
    out.update(per_configuration=rows, frequency_domain_s=fd_s, threads=args.threads, duration=args.duration,
               model=str(MODEL), aero=str(RF), load_average_end=os.getloadavg(),
               cache="warm" if args.warm_cache else "cold (fresh temporary directory)")
    Path(args.json).write_text(json.dumps(out, indent=2, default=float))
    keys = ("undamped_s_per_sim_s", "damped_s_per_sim_s", "damped_cost_ratio", "single_block_speedup",
            "full_study_minutes_predicted", "rayleigh_damped_s_per_sim_s_predicted")
    print("; ".join(f"{k} {out.get(k)}" for k in keys))
    print(f"end: {load()}")
    return out


def summarise(rows, fd_s, args) -> dict:
    def pick(geometry, xi, C, layout="blocks"):
        return [r for r in rows if r["geometry"] == geometry and r["damping"] == xi and r["cases"] == C
                and r["layout"] == layout]

    def best(sel, key):
        return min(r[key] for r in sel) if sel else None

    out = {}
    ld = "large-deformation" if "large-deformation" in args.geometries else args.geometries[-1]
    damped = max(args.dampings)
    u, d = best(pick(ld, 0.0, 8), "wall_s_per_sim_s"), best(pick(ld, damped, 8), "wall_s_per_sim_s")
    out["undamped_s_per_sim_s"] = u
    out["damped_s_per_sim_s"] = d
    out["damped_cost_ratio"] = d / u if (u and d) else None
    uc, dc = pick(ld, 0.0, 8), pick(ld, damped, 8)
    if uc and dc and all("cpu_s" in r for r in uc + dc):  # CPU seconds per simulated second
        cpu_per_sim = lambda sel: min(r["cpu_s"] / r["simulated_s"] for r in sel)  # noqa: E731
        out["damped_cost_ratio_cpu"] = cpu_per_sim(dc) / cpu_per_sim(uc)
    speedups = {}
    for geometry in args.geometries:
        for xi in args.dampings:
            a, b = pick(geometry, xi, 8, "cooperative"), pick(geometry, xi, 8, "blocks")
            pairs = [ra["case_steps_per_s"] / rb["case_steps_per_s"] for ra, rb in zip(a, b)]
            if pairs:
                speedups[f"{geometry} xi={xi:g}"] = dict(pairs=pairs, median=float(np.median(pairs)))
    out["single_block_speedups"] = speedups
    key = f"{ld} xi={0.0:g}"
    out["single_block_speedup"] = speedups.get(key, {}).get("median")
    # rayleigh: the same per-step cost at the Rayleigh step
    dr = pick(ld, damped, 8)
    if dr and "rayleigh_dt_auto" in dr[0]:
        out["rayleigh_damped_s_per_sim_s_predicted"] = best(dr, "wall_s_per_sim_s") * dr[0]["dt"] / dr[0]["rayleigh_dt_auto"]
    # the paper study: per geometry, 11 undamped cases (2 blocks: timed as C = 16) + 8 damped, 300 s each
    total = fd_s
    ok = True
    for geometry in args.geometries:
        und, dam = pick(geometry, 0.0, 16), pick(geometry, damped, 8)
        if not (und and dam):
            ok = False
            continue
        total += PAPER_DURATION * (best(und, "wall_s_per_sim_s") + best(dam, "wall_s_per_sim_s"))
        total += und[0]["compile_s"] + dam[0]["compile_s"]
    out["full_study_minutes_predicted"] = total / 60.0 if ok else None
    return out


if __name__ == "__main__":
    main()
