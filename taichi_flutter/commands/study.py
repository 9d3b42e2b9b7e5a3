"""``taichi-flutter study``: the end-to-end post-flutter study of a bridge model (the paper's Table 7).

    taichi-flutter study models/paper_1650m/model.toml --fd models/aero/truss_girder_synthetic.csv \\
        --speeds 24:44:2 -o OUTDIR [--quick]

Cases 1-2: frequency domain (full-mode, nonlinear LCO branch) at xi = 0 and 0.3 %; cases 3-6: one batched
explicit run per geometry (stress stiffening, large deformation) with every speed and both dampings as
cases, self-excited forces with a live amplitude tracker, each speed started in the frequency-domain LCO's
flutter-branch motion (``--start perturbation``: from a small perturbation in T-S-1). Then the
analysis (stable amplitudes, means, spans, spectra, harmonics, aerodynamic work) and OUTDIR/ with
summary.json, report.md, figures (PNG) and results_<geometry>.h5. ``--quick``: three speeds of the list,
100 s per case, xi = 0 only (cases 1, 3, 4: a smoke run of a few minutes on 2 cores). The expected run
time is printed first. The time-domain batches run concurrently,
``--workers`` at a time, each in its own ``taichi-flutter run --spec`` process (``--workers 1``: one after
another in this process); the results are the same bit for bit.
Details: ``docs/study.md``.
"""

from __future__ import annotations

import sys

import numpy as np

from taichi_flutter.errors import UserError

#: simulated time per case of --quick (s): the harmonic components need 5 trimmed cycles at each end plus
#: the stable window (paper_1650m: 0.18 Hz, 100 s = 18 cycles)
QUICK_DURATION = 100.0


def register(sub):
    p = sub.add_parser("study", help="end-to-end post-flutter study (frequency + time domain, analysis, report)",
                       description=__doc__)
    p.add_argument("model", help="model file (TOML) with a 'deck' node group in span order and a 'dead' load case")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--fd", help="FD table (.csv): an RF model is fitted to it (2 shared lags, A3, quasi-steady)")
    src.add_argument("--rf", help="RF model (.toml)")
    p.add_argument("--speeds", required=True, help="wind speeds start:stop:step or a comma list (m/s)")
    p.add_argument("-o", "--out", required=True, help="output directory")
    p.add_argument("--quick", action="store_true",
                   help=f"a smoke run: three of the speeds, {QUICK_DURATION:g} s per case, xi = 0 only (unless --dampings)")
    p.add_argument("--duration", type=float, default=None,
                   help=f"simulated time per case (s; default 600, quick {QUICK_DURATION:g})")
    p.add_argument("--dampings", default=None,
                   help="structural damping ratios (comma list; default 0,0.003; quick: 0)")
    p.add_argument("--geometries", default="stress-stiffening,large-deformation",
                   help="time-domain geometries (comma list)")
    p.add_argument("--rayleigh-modes", default="V-S-1,T-S-1", help="the two Rayleigh modes (labels)")
    p.add_argument("--branch", default="T-S-1", help="flutter branch (mode label)")
    p.add_argument("--perturbation", type=float, default=0.5, help="initial torsional amplitude in the branch's mode (deg)")
    p.add_argument("--start", default="lco", metavar="lco[:FACTOR]|perturbation",
                   help="initial state: 'lco' (default) starts each speed with a stable frequency-domain LCO in that "
                        "LCO's flutter-branch motion (x FACTOR, default 1) with steady lag states, the other speeds "
                        "from --perturbation; 'perturbation' starts every speed from --perturbation")
    p.add_argument("--damped-speeds", default=None,
                   help="wind speeds of the damped batches (start:stop:step or comma list; default --speeds)")
    p.add_argument("--amplitudes", default="1:14:1", help="frequency-domain amplitude grid (deg)")
    p.add_argument("--modes", type=int, default=30, help="structural modes computed (labels, branch start)")
    p.add_argument("--rho", type=float, default=1.225, help="air density (kg/m^3)")
    p.add_argument("--reuse", action="store_true",
                   help="take each time-domain batch from its results file in OUTDIR when it was run with the same "
                        "run spec (re-analysis), or resume it from its checkpoint (an interrupted study)")
    p.add_argument("--checkpoint-every", type=float, default=60.0, metavar="SECONDS",
                   help="simulated seconds between the checkpoints of a time-domain batch (default 60)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="time-domain batches at a time, each a 'taichi-flutter run --spec' process on a local Dask "
                        "cluster with the cores split between them (default: the cores when every batch's time "
                        "loop is expected to last a minute or more, else 1; at most the batches; 1: one after "
                        "another in this process)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the batches on the workers of an existing Dask scheduler (OUTDIR and the model and "
                        "aerodynamic files on a shared file system; docs/sweeps.md)")
    p.add_argument("--no-progress", action="store_true", help="no progress line")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from taichi_flutter.commands._common import parse_range
    from taichi_flutter.io.output_guard import RunGuard, check_dir_target
    from taichi_flutter.runs.dask_executor import DaskExecutor
    from taichi_flutter.study.batches import BatchesFailed
    from taichi_flutter.study.config import StudyConfig
    from taichi_flutter.study.runner import run_study

    check_dir_target(args.out, "-o")
    DaskExecutor(workers=args.workers, scheduler=args.scheduler)  # checks --workers/--scheduler; starts nothing
    speeds = parse_range(args.speeds, "--speeds")
    if args.quick and len(speeds) > 3:
        speeds = speeds[np.unique(np.round(np.linspace(0, len(speeds) - 1, 3)).astype(int))]
    duration = args.duration if args.duration is not None else (QUICK_DURATION if args.quick else 600.0)
    dampings_arg = args.dampings if args.dampings is not None else ("0" if args.quick else "0,0.003")
    try:
        dampings = tuple(float(v) for v in dampings_arg.split(","))
    except ValueError:
        raise UserError(f"--dampings {dampings_arg!r}: give a comma list of damping ratios, e.g. 0,0.003") from None
    rmodes = tuple(m.strip() for m in args.rayleigh_modes.split(","))
    start, _, factor = args.start.partition(":")
    try:
        start_factor = float(factor) if factor else 1.0
    except ValueError:
        raise UserError(f"--start {args.start!r}: the factor after ':' must be a number, e.g. lco:0.9") from None
    damped = parse_range(args.damped_speeds, "--damped-speeds") if args.damped_speeds else None
    try:
        cfg = StudyConfig(args.model, args.rf or args.fd, speeds, dampings=dampings,
                          geometries=tuple(g.strip() for g in args.geometries.split(",")), rayleigh_modes=rmodes,
                          branch=args.branch, duration=duration, perturbation_deg=args.perturbation,
                          amplitudes_deg=parse_range(args.amplitudes, "--amplitudes"), rho=args.rho,
                          n_modes=args.modes, quick=args.quick, start=start, start_factor=start_factor,
                          damped_speeds=damped, reuse=args.reuse, checkpoint_every=args.checkpoint_every)
        with RunGuard(directory=(args.out, "-o"), resume_hint="--reuse"):
            summary = run_study(cfg, args.out, progress=not args.no_progress, workers=args.workers,
                                scheduler=args.scheduler)
    except (ValueError, KeyError) as exc:
        raise UserError(str(exc)) from None
    except BatchesFailed as exc:
        for name, why in exc.failures.items():
            print(f"taichi-flutter study: batch {name} failed: {why}", file=sys.stderr)
        print(f"taichi-flutter study: {len(exc.failures)} batches failed, the others' results files are in "
              f"{args.out} (a rerun with --reuse reads them back and runs only the failed ones)", file=sys.stderr)
        return 1
    print(f"wrote {args.out}/report.md, summary.json, {len(summary['figures'])} figures, "
          f"{len(summary['runs'])} results files ({summary['wall_s']:.0f} s)")
    for w in summary["warnings"]:
        print(f"warning: {w}")
    return 0
