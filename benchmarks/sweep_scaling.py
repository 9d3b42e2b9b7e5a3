"""Scaling of ``taichi-flutter sweep`` over Dask workers: 32 explicit cases of ``models/small_suspension``
(8 V-S-1 amplitudes x 2 damping ratios x 2 geometries: 4 batches of 8) on a
LocalCluster of 1 and of 2 workers, the same sweep into two fresh OUTDIRs, the kernel cache warmed first.

    python benchmarks/sweep_scaling.py --json OUT.json [--duration 0.2]

JSON keys ``seconds_1_worker``, ``seconds_2_workers`` (wall clock of the sweep, including the cluster's
start and each batch's subprocess start-up and kernel-cache load), ``efficiency`` =
seconds_1 / (2 seconds_2), plus ``load_average`` (the machine may be shared: a loaded machine lowers the
efficiency) and ``cores``. With 1 worker each batch gets every core as Taichi threads, with 2 workers half
each: the efficiency measures batch-level against thread-level parallelism, and is bounded by the
per-batch start-up (imports, modal analysis, cache load), which does not parallelise inside a batch.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODEL = ROOT / "models/small_suspension/model.toml"
CASES = ["--perturb", "mode=V-S-1,amplitude=0.05:0.4:0.05m", "--dampings", "0,0.01", "--damping-modes",
         "V-S-1,V-A-1", "--geometries", "stress-stiffening,large-deformation", "--record",
         "nodes=mid,dofs=uz+rx,every=20,name=mid"]  # 8 amplitudes x 2 dampings x 2 geometries = 32 cases


def sweep_seconds(workers: int, duration: float, outdir: Path) -> tuple[float, dict]:
    from taichi_flutter.cli import main

    summary = outdir / "summary.json"
    t0 = time.perf_counter()
    rc = main(["sweep", str(MODEL), "--duration", str(duration), *CASES, "--workers", str(workers), "-o",
               str(outdir), "--json", str(summary), "--quiet"])
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"sweep with {workers} workers failed (exit {rc}); logs in {outdir / 'batches'}")
    return wall, json.loads(summary.read_text())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", required=True)
    ap.add_argument("--duration", type=float, default=0.2)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="sweep_scaling_"))
    try:
        sweep_seconds(2, 0.05, tmp / "warm")  # compiles / loads every kernel into the offline cache
        load0 = os.getloadavg()
        s1, j1 = sweep_seconds(1, args.duration, tmp / "w1")
        s2, j2 = sweep_seconds(2, args.duration, tmp / "w2")
        load1 = os.getloadavg()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out = {"seconds_1_worker": s1, "seconds_2_workers": s2, "efficiency": s1 / (2.0 * s2),
           "cases": j1["cases"], "batches": j1["batches"], "duration": args.duration, "dt": j1["dt"],
           "case_steps_per_s_1_worker": j1["case_steps_per_s"], "case_steps_per_s_2_workers": j2["case_steps_per_s"],
           "cores": os.cpu_count(), "load_average_before": load0, "load_average_after": load1,
           "units": {"seconds_1_worker": "s", "seconds_2_workers": "s", "efficiency": "1", "dt": "s"}}
    Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
