"""Throughput of the paper study's own time-domain batches (issue 17) on paper_1650m: the study's run specs
(:func:`taichi_flutter.study.time_cases.plan_batch`: the shipped truss RF model with the live amplitude
tracker, the study's recorders and applied-force recording, every case started in the frequency-domain
LCO at 4-13 deg), each run as the study runs a batch concurrently (:func:`taichi_flutter.runs.dask_executor.
run_batch`: ``taichi-flutter run --spec`` in a subprocess), stress stiffening and large deformation,
undamped and at 0.3 %.

    python benchmarks/study_throughput.py --json OUT.json [--duration 10] [--repeat 2] [--threads 2]
        [--geometries stress-stiffening large-deformation] [--warm-cache] [--workdir DIR]

Batches (the study's own, ``experiments/paper_study.py``'s configuration with ``--duration`` simulated
seconds instead of 300):

* ``one_block``, C = 8: the paper's damped speeds 30:44:2 m/s, undamped and at 0.3 % (the study's damped
  batch), three ways, alternately ``--repeat`` times (ratios measured under the same load): the solver's
  default on ``--threads`` threads (two blocks of 4 lanes on 2 threads, a thread each), the default on one
  thread (the same two blocks one after another, as the study's workers run it) and ``cooperative`` on
  ``--threads`` threads;
* ``study``, C = 11: the study's undamped batch, 24:44:2 m/s (three blocks of 4 lanes: the cost of C = 12,
  since idle lanes compute as the others), the default on ``--threads`` threads (a thread per block).

(Until 2026-12-25 the default was one 8-lane block per 8 cases; docs/explicit-solver.md, "Why 4 lanes",
has that width against these.)

``--model``, ``--aero``, ``--speeds``, ``--damped-speeds``, ``--dampings``, ``--modes`` run the same on
another model (the test suite's smoke run: models/small_suspension, a fraction of a second).

The kernels compile before the time loop (the driver's :meth:`ExplicitSolver.compile`), so ``run_wall_s``
of each results file is the time loop alone and ``compile_s`` the solver build and compile. The first run
of each configuration gets a fresh, empty Taichi offline cache (cold ``compile_s``; ``--warm-cache``: the
user's cache instead), the repeats reuse it (warm).

JSON keys (large deformation, ``one_block``, the default on ``--threads``, median of the repeats):
``undamped_s_per_sim_s``, ``damped_s_per_sim_s``, ``damped_cost_ratio``; ``single_block_speedup`` (one
thread / all threads wall time of the one-block batch, median of the alternating pairs; per geometry and
damping in ``single_block_speedups``, and the same for ``cooperative`` in ``cooperative_speedups``);
``rayleigh_damped_s_per_sim_s_predicted`` (the damped batch with ``damping_model = "rayleigh"``: its
stability limit's step at the cost per step measured here); ``full_study_minutes_predicted`` (below);
``compile_s`` (cold, per configuration); ``per_configuration``.

The prediction of ``experiments/paper_study.py``: the frequency domain (timed here: the same configuration)
plus the four batches of 300 s on ``machine_cores()`` workers of one Taichi thread each, longest first (the
study's Dask executor), each batch its lane slots (blocks x lanes of the one-thread default) at the
one-thread cost per lane slot of the ``one_block`` batch, times the slowdown of a block beside another
running block (the ``study`` run with its blocks at once against the same rate alone), plus the batch's
process overhead (subprocess, modal analysis, kernel-cache load, results write: the warm runs' wall time
outside the time loop). The study's post-processing (analysis, figures) is not in it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODEL = ROOT / "models" / "paper_1650m" / "model.toml"
RF = ROOT / "models" / "aero" / "truss_girder_synthetic_rf.toml"


def load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def run_one(plan, layout, name: str, workdir: Path, threads: int, cache: str) -> dict:
    """One batch through the study's concurrent path; the timing attributes of its results file."""
    from taichi_flutter.runs.dask_executor import BatchTask, run_batch
    from taichi_flutter.runs.spec import check_spec, dump_spec
    from taichi_flutter.time.results import read_results

    spec = check_spec(plan.spec.with_(layout=layout)) if layout else plan.spec
    spec_path = dump_spec(spec, workdir / f"{name}.spec.toml")
    out = workdir / f"{name}.h5"
    out.unlink(missing_ok=True)
    before = os.environ.get("TI_OFFLINE_CACHE_FILE_PATH")
    os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = cache
    try:
        load0 = os.getloadavg()[0]
        outcome = run_batch(BatchTask(name, spec_path, spec.sha256(), out, len(spec.cases)), threads=threads)
    finally:
        if before is None:
            os.environ.pop("TI_OFFLINE_CACHE_FILE_PATH", None)
        else:
            os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = before
    if not outcome.ok:
        raise RuntimeError(f"{name}: {outcome.error or outcome.returncode} (log {out.with_suffix('.log')})")
    a = read_results(out).attrs
    sim = float(a["n_steps"]) * float(a["dt"])
    return dict(layout=str(a["layout"]), threads=int(a["threads"]), lanes=int(a["lanes"]), dt=float(a["dt"]),
                steps=int(a["n_steps"]),
                simulated_s=sim, run_wall_s=float(a["run_wall_s"]), compile_s=float(a["compile_s"]),
                process_wall_s=float(outcome.wall_s), case_steps_per_s=float(a["case_steps_per_s"]),
                wall_s_per_sim_s=float(a["run_wall_s"]) / sim,
                wall_s_per_sim_s_per_case=float(a["run_wall_s"]) / sim / len(spec.cases),
                damping_model=str(a["damping_model"]), load_average_before=load0,
                load_average_after=os.getloadavg()[0],
                start_amplitude_deg=[round(float(np.rad2deg(c.start_amplitude)), 2) for c in spec.cases],
                start=[c.start for c in spec.cases])


def rayleigh_dt(model, plan) -> float:
    """dt='auto' of ``plan``'s batch with ``damping_model = "rayleigh"`` (the same stability rule)."""
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.runs.batch import stability_of

    spec = plan.spec
    system = StructuralSystem(model)
    st = StructuralState.initial(model)
    system.dofs.place_slaves(st)
    alpha = np.array([c.rayleigh_alpha for c in spec.cases])
    beta = np.array([c.rayleigh_beta for c in spec.cases])
    return stability_of(system, st, spec.geometry, system.external_force(spec.load_case), alpha, beta,
                        damping_model="rayleigh").dt_auto


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", required=True)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per batch (default 10)")
    ap.add_argument("--geometries", nargs="+", default=["stress-stiffening", "large-deformation"])
    ap.add_argument("--repeat", type=int, default=2, help="alternating runs of the one-block batch's variants")
    ap.add_argument("--threads", type=int, default=None, help="Taichi threads per batch (default: the cores)")
    ap.add_argument("--warm-cache", action="store_true", help="the user's kernel cache instead of cold ones")
    ap.add_argument("--workdir", default=None, help="specs, results and logs (default: a temporary directory)")
    ap.add_argument("--model", default=str(MODEL), help="model (default paper_1650m)")
    ap.add_argument("--aero", default=str(RF), help="RF model (default the shipped truss RF)")
    ap.add_argument("--speeds", default=None, help="undamped batch's speeds, comma list (default the paper's)")
    ap.add_argument("--damped-speeds", default=None, help="one-block batch's speeds (default the paper's damped)")
    ap.add_argument("--dampings", type=float, nargs="+", default=None, help="default the paper's 0 and 0.003")
    ap.add_argument("--modes", type=int, default=None, help="frequency-domain modes (default the study's)")
    args = ap.parse_args(argv)

    from taichi_flutter import backend
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.study.config import StudyConfig
    from taichi_flutter.study.frequency_cases import frequency_cases
    from taichi_flutter.study.paper import DAMPED_SPEEDS, DAMPINGS, DURATION, SPEEDS
    from taichi_flutter.study.runner import load_rf, rf_file
    from taichi_flutter.study.time_cases import plan_batch

    threads = args.threads or backend.machine_cores()
    workdir = Path(args.workdir or tempfile.mkdtemp(prefix="study_throughput_"))
    workdir.mkdir(parents=True, exist_ok=True)
    print(f"start: {load()}; {threads} Taichi threads per batch; work directory {workdir}", flush=True)
    backend.init("cpu")
    model = load_model(args.model)
    rf = load_rf(args.aero, log=lambda s: None)
    B = float(model.metadata.get("bridge", {}).get("deck_width", rf.B)) if isinstance(model.metadata, dict) else rf.B
    speeds = SPEEDS if args.speeds is None else np.array([float(v) for v in args.speeds.split(",")])
    one_block = DAMPED_SPEEDS if args.damped_speeds is None else np.array([float(v) for v in args.damped_speeds.split(",")])
    extra = {} if args.modes is None else {"n_modes": args.modes}
    # experiments/paper_study.py's configuration (taichi_flutter.study.paper), --duration s per batch
    study = StudyConfig(args.model, args.aero, speeds, dampings=tuple(args.dampings or DAMPINGS),
                        duration=args.duration, start="lco", damped_speeds=one_block, **extra)
    t0 = time.perf_counter()
    fd = frequency_cases(model, rf, study, B)
    fd_s = time.perf_counter() - t0
    print(f"frequency domain (the study's: {len(study.dampings)} dampings): {fd_s:.0f} s; {load()}", flush=True)
    rf_path = rf_file(str(RF), rf, workdir)
    # "one_block": the study's damped speeds (its damped batch, and the same speeds undamped); "study": its
    # undamped batch
    batches = {"one_block": replace(study, speeds=one_block), "study": study}
    rows, plans, caches = [], {}, {}
    for geometry in args.geometries:
        for xi in study.dampings:
            for kind in ("one_block", "study"):
                if kind == "study" and xi > 0:
                    continue  # the study's damped batch is the one-block one
                sub = workdir / kind  # (each plan its own start-motion files)
                sub.mkdir(exist_ok=True)
                plan = plan_batch(model, rf_path, batches[kind], geometry, fd, xi, sub)
                C = len(plan.spec.cases)
                plans[geometry, xi, kind] = plan
                # (layout, threads): the default on every core (a block per thread: the lanes narrowed),
                # the default on one thread (the study's workers), cooperative on every core
                variants = ([(None, threads), (None, 1), ("cooperative", threads)] if kind == "one_block"
                            else [(None, threads)])
                for rep in range(args.repeat if kind == "one_block" else 1):
                    for layout, n_threads in variants:
                        key = (geometry, xi, kind, layout, n_threads)
                        cold = key not in caches and not args.warm_cache
                        if key not in caches:
                            caches[key] = (tempfile.mkdtemp(prefix="ti_cold_cache_") if not args.warm_cache
                                           else backend.default_cache_dir())
                        name = f"{geometry}_xi{xi:g}_{kind}_{layout or 'auto'}_{n_threads}t_{rep}"
                        row = dict(geometry=geometry, damping=xi, batch=kind, cases=C, requested_layout=layout or "auto",
                                   repeat=rep, cache="cold" if cold else "warm",
                                   **run_one(plan, layout, name, workdir, n_threads, caches[key]))
                        rows.append(row)
                        Path(args.json).write_text(json.dumps(dict(partial=True, per_configuration=rows,
                                                                   frequency_domain_s=fd_s), indent=2))
                        print(f"{geometry:18s} xi={xi:<6g} C={C:2d} {row['layout']:11s} {row['threads']}t "
                              f"{row['lanes']} lanes ({row['cache']}): dt "
                              f"{row['dt'] * 1e3:.3f} ms, {row['case_steps_per_s']:8.0f} case-steps/s, "
                              f"{row['wall_s_per_sim_s']:.3f} wall s per sim s "
                              f"({row['wall_s_per_sim_s_per_case']:.4f} per case), compile {row['compile_s']:.1f} s, "
                              f"process {row['process_wall_s']:.1f} s; {load()}", flush=True)
    out = summarise(rows, fd_s, args.geometries, threads, backend.machine_cores(), DURATION)
    ld = "large-deformation" if "large-deformation" in args.geometries else args.geometries[-1]
    damped = plans.get((ld, max(study.dampings), "one_block"))
    if damped is not None and out["damped_s_per_sim_s"]:
        dt_r = rayleigh_dt(model, damped)
        out["rayleigh_dt"] = dt_r
        out["rayleigh_damped_s_per_sim_s_predicted"] = out["damped_s_per_sim_s"] * out["damped_dt"] / dt_r
    out.update(per_configuration=rows, frequency_domain_s=fd_s, threads=threads, duration=args.duration,
               model=args.model, aero=args.aero, load_average_end=os.getloadavg(), cpu=cpu_name(),
               cache="warm (the user's)" if args.warm_cache else "cold: a fresh directory per configuration")
    Path(args.json).write_text(json.dumps(out, indent=2))
    keys = ("undamped_s_per_sim_s", "damped_s_per_sim_s", "damped_cost_ratio", "single_block_speedup",
            "full_study_minutes_predicted", "rayleigh_damped_s_per_sim_s_predicted")
    print("; ".join(f"{k} {out.get(k)}" for k in keys))
    print(f"end: {load()}")
    return out


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def summarise(rows, fd_s, geometries, threads, cores, study_duration) -> dict:
    """The JSON keys of the module docstring from the per-configuration rows."""
    def pick(geometry, xi, kind, requested=None, n_threads=None):
        return [r for r in rows if r["geometry"] == geometry and r["damping"] == xi and r["batch"] == kind
                and (requested is None or r["requested_layout"] == requested)
                and (n_threads is None or r["threads"] == n_threads)]

    def median(sel, key):
        return float(np.median([r[key] for r in sel])) if sel else None

    ld = "large-deformation" if "large-deformation" in geometries else geometries[-1]
    dampings = sorted({r["damping"] for r in rows})
    damped = max(dampings)
    out = {}
    u, d = pick(ld, 0.0, "one_block", "auto", threads), pick(ld, damped, "one_block", "auto", threads)
    out["undamped_s_per_sim_s"] = median(u, "wall_s_per_sim_s")
    out["damped_s_per_sim_s"] = median(d, "wall_s_per_sim_s")
    out["damped_dt"] = d[0]["dt"] if d else None
    out["damped_cost_ratio"] = (out["damped_s_per_sim_s"] / out["undamped_s_per_sim_s"]
                                if u and d else None)
    speedups, coop = {}, {}
    for geometry in geometries:
        for xi in dampings:
            a, b = pick(geometry, xi, "one_block", "auto", threads), pick(geometry, xi, "one_block", "auto", 1)
            c = pick(geometry, xi, "one_block", "cooperative", threads)
            pairs = [rb["run_wall_s"] / ra["run_wall_s"] for ra, rb in zip(a, b)]
            if pairs and threads > 1:
                speedups[f"{geometry} xi={xi:g}"] = dict(pairs=pairs, median=float(np.median(pairs)))
            pairs = [rb["run_wall_s"] / rc["run_wall_s"] for rc, rb in zip(c, b)]
            if pairs and threads > 1:
                coop[f"{geometry} xi={xi:g}"] = dict(pairs=pairs, median=float(np.median(pairs)))
    out["single_block_speedups"] = speedups
    out["single_block_speedup"] = speedups.get(f"{ld} xi=0", {}).get("median")
    out["cooperative_speedups"] = coop
    out["compile_s"] = {f"{r['geometry']} xi={r['damping']:g} C={r['cases']} {r['layout']}": r["compile_s"]
                        for r in rows if r["cache"] == "cold"}
    # the paper study: per geometry its undamped batch and its damped one, one thread each
    jobs, ok = [], True
    warm = [r for r in rows if r["cache"] == "warm"] or rows
    overhead = float(np.median([r["process_wall_s"] - r["run_wall_s"] - (r["compile_s"] if r["cache"] == "cold" else 0)
                                for r in warm]))
    from taichi_flutter.time.explicit import default_lanes

    def slots(cases, lanes):
        return -(-cases // lanes) * lanes

    for geometry in geometries:
        sel = pick(geometry, 0.0, "study")
        # the study batch's blocks at once on its threads: a block's cost beside the others
        many = median(sel, "wall_s_per_sim_s")
        u1, d1 = pick(geometry, 0.0, "one_block", "auto", 1), pick(geometry, damped, "one_block", "auto", 1)
        one_u, one_d = median(u1, "wall_s_per_sim_s"), median(d1, "wall_s_per_sim_s")
        if None in (many, one_u, one_d):
            ok = False
            continue
        # one thread's cost per lane slot and simulated second (idle lanes compute as the others)
        slot_u, slot_d = one_u / slots(u1[0]["cases"], u1[0]["lanes"]), one_d / slots(d1[0]["cases"], d1[0]["lanes"])
        C, lanes = sel[0]["cases"], sel[0]["lanes"]
        n_blocks = -(-C // lanes)
        # a block beside other running blocks / alone (its blocks in ceil(n_blocks / threads) rounds)
        beside = (many / (slot_u * lanes * -(-n_blocks // threads)) if n_blocks > 1 and threads > 1 else 1.0)
        study_slots = slots(C, default_lanes(C, 1))  # the study's worker: one thread
        jobs += [study_slots * slot_u * study_duration * beside + overhead,
                 slots(d1[0]["cases"], d1[0]["lanes"]) * slot_d * study_duration * beside + overhead]
    out["batch_overhead_s"] = overhead
    out["full_study_batches_s_predicted"] = jobs
    if ok and jobs:
        ends = [0.0] * max(1, min(cores, len(jobs)))
        for j in sorted(jobs, reverse=True):
            k = int(np.argmin(ends))
            ends[k] += j
        out["full_study_minutes_predicted"] = (fd_s + max(ends)) / 60.0
    else:
        out["full_study_minutes_predicted"] = None
    return out


if __name__ == "__main__":
    main()
