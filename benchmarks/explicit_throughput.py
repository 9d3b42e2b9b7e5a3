"""Throughput of the explicit solver on a bridge model, large deformation, with aerodynamic-size
per-node state (``SyntheticLagStates``: 112 lag states per deck node per case), against OpenSees'
``CentralDifference`` on the same structural model, measured in the same run.

    python benchmarks/explicit_throughput.py --json OUT.json [--model models/paper_1650m/model.toml]
        [--cases 1 8 16 32] [--steps 400] [--opensees-steps 20] [--threads 2]
        [--arch cuda --lanes 1 --cases 64 256 1024 4096 --device-bandwidth 3.35e12]

Reported per C: case-steps/s (wall clock) and per CPU-second of this process (the machine may be shared:
the load average is printed), estimated flops and bytes per case-step (operation counts of the kernel's
parts, bytes of the fields it streams) and the fractions of the machine bounds of docs/taichi-performance.md
(FP64 150 GFLOP/s, L3 42 GB/s, 2 cores) and of this CPU's nominal FP64 peak. JSON keys
``case_steps_per_s`` (C = 16), ``opensees_case_steps_per_s``, ``ratio``, plus the per-C table (with the
kernel layout the solver chose: ``cooperative`` for one block on several threads, ``blocks``, or
``parallel`` on CUDA, where ``fraction_device_bandwidth`` is the streamed bytes over
``--device-bandwidth``; ``--opensees-steps 0`` skips OpenSees).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

NOTES_FLOPS = 150e9  # docs/taichi-performance.md: FP64 peak, 2 cores, AVX-512 FMA
NOTES_L3 = 42e9  # docs/taichi-performance.md: L3 bandwidth, 2 cores

# floating-point operations per lane of the kernel's parts (counted from the code: a multiply-add is 2)
FLOPS = {
    "beam": 520,  # frame (2 R F0, 2 Rr^T T: 216), chord/e3 (30), 2 series logs (100), local forces (20),
                  # J^-T M (80), B^T f (20), to global (54)
    "truss": 25,
    "node_translation": 30,  # cable nodes: gather, a = F/m, leapfrog, bound check
    "node_rotation": 300,  # R^T F, gyroscopic and centripetal terms, 6x6 solve, R a, exp series, R exp
    "slave": 50,  # r = R r0, r x F, placement
    "beta_term": 18,
    "plugin_node": 2 * 85 + 5 * 112,  # two kinematics (relative rotation + log), force (3 FMA) + advance per state
}


def cpu_peak_flops(threads: int) -> tuple[float, str]:
    """Nominal FP64 peak of this CPU: 2 FMA units x SIMD doubles x 2 flops x clock x threads."""
    try:
        info = open("/proc/cpuinfo").read()
    except OSError:
        return float("nan"), "unknown"
    flags = next((ln for ln in info.splitlines() if ln.startswith("flags")), "")
    mhz = [float(ln.split(":")[1]) for ln in info.splitlines() if ln.startswith("cpu MHz")]
    name = next((ln.split(":")[1].strip() for ln in info.splitlines() if ln.startswith("model name")), "?")
    width = 8 if "avx512f" in flags else (4 if "avx2" in flags else 2)
    ghz = (mhz[0] if mhz else 2000.0) / 1000.0
    return 2 * width * 2 * ghz * 1e9 * threads, f"{name}, {'AVX-512' if width == 8 else 'AVX2' if width == 4 else 'SSE'}, {ghz:.2f} GHz"


def model_counts(solver):
    from taichi_flutter.time.explicit_plan import BODY, CONSTRAINED, SLAVE, TRANSLATIONS_ONLY

    p = solver.plan
    kind = p.kind
    deck = sum(len(pl.nodes) for pl in solver.plugins)
    return dict(beams=len(p.corotational.b_nodes), trusses=len(p.corotational.t_nodes),
                translation_nodes=int((kind == TRANSLATIONS_ONLY).sum()),
                rotation_nodes=int(((kind == BODY) | (kind == CONSTRAINED)).sum()), slaves=int((kind == SLAVE).sum()),
                plugin_nodes=deck, nodes=int(len(kind)))


def flops_per_case_step(c, with_beta):
    f = (c["beams"] * FLOPS["beam"] + c["trusses"] * FLOPS["truss"]
         + c["translation_nodes"] * FLOPS["node_translation"] + c["rotation_nodes"] * FLOPS["node_rotation"]
         + c["slaves"] * FLOPS["slave"] + c["plugin_nodes"] * FLOPS["plugin_node"])
    if with_beta:
        f += (c["translation_nodes"] + c["rotation_nodes"]) * FLOPS["beta_term"]
    return f


def bytes_per_case_step(solver):
    """Streamed bytes per case-step: lane state read + written once per step, element buffers written and
    read, plug-in state read twice (force, advance) and written once; shared constants once per block."""
    b = solver.program.bytes
    W = solver.lanes
    B = solver.n_blocks
    lane_state = sum(v for k, v in b.items() if k in ("u", "R", "v", "w", "fprev"))
    buffers = sum(v for k, v in b.items() if k in ("fbuf", "tbuf", "facc"))
    plugin = sum(v for k, v in b.items() if k.startswith("plugin") and k.endswith("_state"))
    consts = sum(v for k, v in b.items() if k in ("minv", "b_frame", "b_props", "b_d0", "t_d0", "t_props", "jb",
                                                  "mc", "fdead", "fcorr", "r0", "ib", "it", "b_nodes", "t_nodes"))
    per_block = (2 * lane_state + 2 * buffers + 3 * plugin) / B + consts
    return per_block / W


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", required=True)
    ap.add_argument("--model", default=str(ROOT / "models/paper_1650m/model.toml"))
    ap.add_argument("--cases", type=int, nargs="+", default=[1, 8, 16, 32])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--opensees-steps", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--lanes", type=int, default=8)
    ap.add_argument("--assembly", default="gather")
    ap.add_argument("--states", type=int, default=112)
    ap.add_argument("--arch", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--layout", default="auto")
    ap.add_argument("--device-bandwidth", type=float, default=3.35e12, help="B/s (default: H100 SXM HBM3)")
    args = ap.parse_args(argv)

    from taichi_flutter import backend

    backend.init(args.arch, cpu_max_num_threads=args.threads if args.arch == "cpu" else None)
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.time.explicit import ExplicitSolver
    from taichi_flutter.time.explicit_plugins import SyntheticLagStates

    model = load_model(args.model)
    system = StructuralSystem(model)
    deck = model.groups["deck"]
    rows = []
    dt = None
    peak, cpu_name = cpu_peak_flops(args.threads)
    for C in args.cases:
        plug = SyntheticLagStates(deck, n_states=args.states)
        t0 = time.perf_counter()
        solver = ExplicitSolver(system, C, "large-deformation", load_case="dead", plugins=[plug],
                                rayleigh=(0.005, 2e-4), lanes=args.lanes, assembly=args.assembly, arch=args.arch,
                                layout=args.layout, threads=args.threads if args.arch == "cpu" else None)
        if dt is None:
            dt = solver.resolve_dt("auto")
        solver.run(5, dt)
        build = time.perf_counter() - t0
        best_wall, best_cpu = 0.0, 0.0
        for _ in range(args.repeat):
            w0, c0 = time.perf_counter(), time.process_time()
            solver.run(args.steps, dt)
            w, c = time.perf_counter() - w0, time.process_time() - c0
            best_wall = max(best_wall, args.steps * C / w)
            best_cpu = max(best_cpu, args.steps * C / c)
        counts = model_counts(solver)
        fl = flops_per_case_step(counts, True)
        by = bytes_per_case_step(solver)
        rows.append(dict(
            cases=C, case_steps_per_s=best_wall, case_steps_per_cpu_s=best_cpu, flops_per_case_step=fl,
            bytes_per_case_step=by, gflops=best_wall * fl / 1e9, gbytes_per_s=best_wall * by / 1e9,
            fraction_notes_fp_peak=best_wall * fl / NOTES_FLOPS, fraction_notes_l3=best_wall * by / NOTES_L3,
            fraction_this_cpu_fp_peak=best_wall * fl / peak, build_and_compile_s=build, layout=solver.layout,
            fraction_device_bandwidth=best_wall * by / args.device_bandwidth if args.arch == "cuda" else None,
            load_average=os.getloadavg()[0], memory=solver.memory_report(args.steps)))
        print(f"C={C:3d} ({solver.layout}): {best_wall:9.0f} case-steps/s wall, {best_cpu:9.0f} per CPU-s, "
              f"{fl / 1e3:.0f} kflop and {by / 1e6:.2f} MB per case-step, {best_wall * fl / 1e9:.1f} GFLOP/s "
              f"(load {os.getloadavg()[0]:.1f})", flush=True)
        solver.close()

    # OpenSees CentralDifference on the same structural model (its masses: the package's lumped masses)
    os_rate = None
    os_note = ""
    try:
        if args.opensees_steps < 2:
            raise RuntimeError("--opensees-steps < 2")
        from taichi_flutter.io import opensees as osp

        mid = int(deck[len(deck) // 2])
        n_os = args.opensees_steps
        t0 = time.perf_counter()
        osp.explicit_transient(model, dt, n_os, record_nodes=[mid], load_case="dead", nodal_masses=system.mass)
        w = time.perf_counter() - t0
        # subtract the build (model set-up without stepping)
        t1 = time.perf_counter()
        osp.explicit_transient(model, dt, 1, record_nodes=[mid], load_case="dead", nodal_masses=system.mass)
        w1 = time.perf_counter() - t1
        os_rate = (n_os - 1) / max(w - w1, 1e-9)
        os_note = f"{n_os} steps in {w:.2f} s, set-up + 1 step {w1:.2f} s"
    except Exception as exc:  # pragma: no cover - openseespy missing
        os_note = f"OpenSees not run: {exc}"
    print(f"OpenSees CentralDifference: {os_rate if os_rate is None else round(os_rate, 1)} case-steps/s ({os_note})")

    c16 = next((r for r in rows if r["cases"] == 16), rows[-1])
    out = dict(
        model=str(args.model), geometry="large-deformation", plugin=f"SyntheticLagStates {args.states}/deck node",
        deck_nodes=len(deck), dt=dt, lanes=args.lanes, assembly=args.assembly, threads=args.threads, arch=args.arch,
        cpu=cpu_name, cpu_nominal_fp64_peak=peak, python=platform.python_version(),
        case_steps_per_s=c16["case_steps_per_s"], case_steps_per_cpu_s=c16["case_steps_per_cpu_s"],
        opensees_case_steps_per_s=os_rate, ratio=(c16["case_steps_per_s"] / os_rate) if os_rate else None,
        opensees_note=os_note, per_cases=rows, counts=model_counts_dict(model, system),
        notes_bounds=dict(fp64=NOTES_FLOPS, l3=NOTES_L3), flops_model=FLOPS,
    )
    Path(args.json).write_text(json.dumps(out, indent=2))
    print(f"C=16: {out['case_steps_per_s']:.0f} case-steps/s; OpenSees {os_rate}; ratio {out['ratio']}")
    return out


def model_counts_dict(model, system):
    return dict(nodes=model.n_nodes, beams=len(model.beams), trusses=len(model.trusses),
                rigid_link_slaves=len(model.rigid_links), independent_dofs=system.dofs.n_free)


if __name__ == "__main__":
    main()
