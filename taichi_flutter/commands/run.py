"""``taichi-flutter run``: time integration of a batch of cases of one model (docs/cli.md): explicit (Taichi,
all cases in one kernel; the default) or implicit (``--integrator newmark|hht|generalized-alpha``: SciPy, one
case per process).

    taichi-flutter run MODEL.toml --geometry large-deformation --duration 600 --dt auto \\
        --perturb mode=T-S-1,amplitude=0.5:4:0.5deg --damping 0.003 --damping-modes V-S-1,T-S-1 \\
        [--rf RF.toml --speeds 30:44:2] [--record nodes=mid,dofs=uz+rx+vz,every=0.02s] \\
        -o RESULTS.h5 [--json SUMMARY.json] [--checkpoint-every 60] [--resume] [--arch cpu|cuda]
    taichi-flutter run MODEL.toml --integrator newmark|hht|generalized-alpha --dt 0.01 [--hht-alpha 0.05]
        [--rho-inf 0.8] [--processes N] ... (the same cases, recorders and results file; no checkpoints)
    taichi-flutter run --spec BATCH.toml -o RESULTS.h5 [--resume] [--processes N]  (docs/run-spec.md)
    taichi-flutter run MODEL.toml ... --write-spec BATCH.toml   (write the options' spec, run nothing)

The cases are every combination of the wind speeds (``--speeds``), damping ratios (``--damping``) and
perturbation amplitudes (each ``--perturb``, each of its amplitudes), in that order (speed slowest).
Results: HDF5 (``docs/results-file.md``); checkpoints in ``RESULTS.ckpt.h5``.

The options build a run specification (:class:`taichi_flutter.runs.spec.RunSpec`), the same a ``--spec``
file gives, and the run layer runs it (``docs/run-layer.md``).
"""

from __future__ import annotations

import argparse
import sys
import time

from taichi_flutter.commands._common import write_json
from taichi_flutter.errors import UserError
from taichi_flutter.runs.options import given_batch_options, register_batch_options, spec_from_args


def register(sub):
    p = sub.add_parser("run", help="time integration of many cases (explicit: Taichi, all at once; implicit: SciPy)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = register_batch_options(p)
    p.add_argument("--spec", default=None, metavar="BATCH.toml",
                   help="run this run specification (docs/run-spec.md) instead of MODEL and the batch options")
    p.add_argument("--write-spec", default=None, metavar="BATCH.toml",
                   help="write the run specification of the options to this file and stop (nothing runs)")
    p.add_argument("-o", "--output", default=None, metavar="RESULTS.h5", help="results file (HDF5)")
    p.add_argument("--json", default=None, metavar="SUMMARY", help="write a JSON summary (docs/cli.md)")
    p.add_argument("--resume", action="store_true",
                   help="continue from RESULTS.ckpt.h5 (same model and options; --duration may be longer)")
    g.add_argument("--processes", type=int, default=None, metavar="N",
                   help="worker processes, one case per fresh process (default: min(cases, CPU cores); 1: the "
                        "cases one after the other in this process)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, memory report or summary lines")
    p.set_defaults(func=run)


def spec_of(args):
    """The run spec of the command line: ``--spec FILE`` (alone with the batch options) or the options."""
    from taichi_flutter.runs.spec import load_spec

    if args.spec is None:
        return spec_from_args(args)
    given = given_batch_options(args)
    if given:
        raise UserError(f"--spec {args.spec}: {', '.join(given)} cannot be combined with a spec (the batch is "
                        f"defined in the spec file; edit it or run without --spec)")
    if args.write_spec is not None:
        raise UserError("--write-spec: give the batch options, not --spec")
    return load_spec(args.spec)


def run(args):
    t_wall0 = time.perf_counter()
    log = (lambda *a: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    spec = spec_of(args)
    if args.write_spec is not None:
        from taichi_flutter.runs.spec import dump_spec

        path = dump_spec(spec, args.write_spec)
        log(f"wrote the run spec of {len(spec.cases)} cases to {path} (spec_sha256 {spec.sha256()})")
        return 0
    if args.output is None:
        raise UserError("-o/--output RESULTS.h5 is required")
    implicit = spec.integrator.implicit
    if args.processes is not None and not implicit:
        raise UserError(f"--processes {args.processes}: applies to the implicit integrators only (give --integrator "
                        f"newmark|hht|generalized-alpha)")
    if args.processes is not None and args.processes < 1:
        raise UserError(f"--processes {args.processes}: must be at least 1")
    from taichi_flutter.io.output_guard import RunGuard
    from taichi_flutter.runs.driver import run_spec
    from taichi_flutter.runs.executor import LocalExecutor
    from taichi_flutter.runs.summary import run_summary

    executor = LocalExecutor(args.processes, progress=not args.quiet, stream=sys.stderr) if implicit else None
    resumable = None if implicit else "--resume"  # (implicit runs write no checkpoints)
    with RunGuard(files=[(args.output, "-o"), (args.json, "--json")], resume_hint=resumable) as guard:
        result = run_spec(spec, args.output, resume=args.resume, executor=executor, log=log,
                          progress=not args.quiet, t_wall0=t_wall0, guard=guard)
        for w in result.warnings:
            print(f"warning: {w}", file=sys.stderr)
        log(result.line)
        with guard.writing(args.json or args.output, "JSON summary"):
            write_json(args.json, run_summary(result.results, result.path, result.checkpoint,
                                              result.checkpoints_written, result.summary_extra, result.failures))
    return 0
