"""``taichi-flutter sweep``: an ensemble of cases (wind speeds x damping ratios x perturbations, per geometry
and integrator) in batches on a Dask cluster, stacked into ``OUTDIR/ensemble.nc`` (docs/sweeps.md).

    taichi-flutter sweep MODEL.toml --rf RF.toml --speeds 85:105:5 --dampings 0,0.003 \
        --geometries stress-stiffening,large-deformation --duration 5 [--perturb ...] [--integrator ...] \
        [--batch-size 8] [--workers N | --scheduler tcp://HOST:PORT] -o OUTDIR [--json SUMMARY.json] [--resume]
"""

from __future__ import annotations

import sys
from pathlib import Path


def register(sub):
    import argparse

    from taichi_flutter.runs.sweep import DEFAULT_BATCH_SIZE

    p = sub.add_parser("sweep", help="an ensemble of cases in batches on a Dask cluster (one netCDF ensemble file)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--rf", default=None, metavar="RF.toml", help="rational-function aerodynamic model (with --speeds)")
    p.add_argument("--speeds", default=None, help="mean wind speeds (m/s): start:stop:step or a comma list")
    p.add_argument("--dampings", default=None, metavar="XI,XI",
                   help="Rayleigh damping ratios of the two --damping-modes (0.003 or 0.3%%), a comma list")
    p.add_argument("--damping-modes", default=None, metavar="M1,M2", help="default V-S-1,T-S-1")
    p.add_argument("--geometries", default="large-deformation",
                   help="comma list of linear, stress-stiffening, large-deformation (default large-deformation)")
    p.add_argument("--integrator", default="explicit",
                   help="explicit (default), newmark, hht, generalized-alpha, or a comma list (implicit: give --dt)")
    p.add_argument("--duration", type=float, required=True, metavar="SECONDS", help="simulated time per case (s)")
    p.add_argument("--dt", default="auto",
                   help="time step (s) or auto: the smallest automatic step of the sweep's geometries, the same "
                        "for every batch (one sampling grid)")
    p.add_argument("--perturb", action="append", default=[], metavar="SPEC", help="as taichi-flutter run --perturb")
    p.add_argument("--record", action="append", default=None, metavar="SPEC", help="as taichi-flutter run --record")
    p.add_argument("--rho", type=float, default=None, help="air density (kg/m^3; default 1.225)")
    p.add_argument("--modes", type=int, default=None, help="as taichi-flutter run --modes")
    p.add_argument("--load-case", default=None, help="as taichi-flutter run --load-case")
    p.add_argument("--batch-size", type=int, default=DEFAULT_BATCH_SIZE,
                   help=f"most cases per batch (default {DEFAULT_BATCH_SIZE}, one SIMD block)")
    p.add_argument("--checkpoint-every", type=float, default=None, metavar="SECONDS",
                   help="checkpoint of each explicit batch every SECONDS of simulated time (default duration/10): "
                        "a retried batch resumes from it")
    p.add_argument("--workers", type=int, default=None, help="local Dask workers (default: the cores of this machine)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="an existing Dask scheduler")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="output directory")
    p.add_argument("--json", default=None, metavar="SUMMARY", help="write a JSON summary (docs/cli.md)")
    p.add_argument("--resume", action="store_true", help="go on with OUTDIR's batches (a plain rerun does the same)")
    p.add_argument("--plan-only", action="store_true",
                   help="write the batch specs (OUTDIR/batches/b*.toml) and stop (a job array runs them)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def options_from_args(args):
    from taichi_flutter.runs.sweep import SweepOptions

    def listed(text):
        return tuple(v.strip() for v in text.split(",") if v.strip())

    return SweepOptions(model=args.model, outdir=Path(args.output), duration=args.duration, rf=args.rf,
                        speeds=args.speeds, dampings=args.dampings, damping_modes=args.damping_modes,
                        geometries=listed(args.geometries), integrators=listed(args.integrator), dt=args.dt,
                        perturb=tuple(args.perturb), record=tuple(args.record) if args.record else None,
                        rho=args.rho, modes=args.modes, load_case=args.load_case, batch_size=args.batch_size,
                        checkpoint_every=args.checkpoint_every, workers=args.workers, scheduler=args.scheduler,
                        resume=args.resume, plan_only=args.plan_only, quiet=args.quiet)


def run(args) -> int:
    from taichi_flutter.commands._common import write_json
    from taichi_flutter.io.output_guard import RunGuard
    from taichi_flutter.runs.sweep import as_json, batch_problems, run_sweep

    # OUTDIR and --json checked before anything runs, OUTDIR locked (a second sweep on it is refused; the
    # batches lock their own results files in it); interrupted, finished batches are kept
    with RunGuard(files=[(args.json, "--json")], directory=(args.output, "-o"), resume_hint="the same command"):
        summary = run_sweep(options_from_args(args))
        write_json(args.json, as_json(summary))
    failed = batch_problems(summary)
    if not args.quiet:
        print(f"sweep: {summary.cases} cases in {summary.batches} batches ({len(summary.skipped_batches)} done "
              f"before), {summary.wall_s:.1f} s, ensemble {summary.ensemble}"
              + (f"; FAILED batches: {', '.join(failed)} (logs in {Path(args.output) / 'batches'})" if failed else ""))
    if failed:
        print(f"taichi-flutter sweep: {len(failed)} batches failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0
