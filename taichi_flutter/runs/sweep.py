"""Ensemble sweeps: the case table of wind speeds x damping ratios x perturbations, for each geometry and
integrator, split into batches (at most ``batch_size`` cases sharing geometry, dt and integrator), each
written as a run specification ``OUTDIR/batches/bNNN.toml`` and run on a Dask cluster
(:mod:`taichi_flutter.runs.dask_executor`), then stacked into ``OUTDIR/ensemble.nc``
(:mod:`taichi_flutter.runs.ensemble`). ``docs/sweeps.md``.

Rules a newcomer may question (``docs/sweeps.md``):

* **One time step for the whole sweep.** With ``dt = auto`` the sweep takes the smallest automatic step
  of its geometries (each over all its cases) and writes that number into every batch: every batch then
  samples its recorders on the same grid (the ensemble stacks them along ``case``) and a batch equals the
  same cases run by one ``taichi-flutter run --dt`` that step, bitwise.
* **Resume.** A batch whose results file is complete and records the ``spec_sha256`` of its spec is not
  run again (a rerun into the same OUTDIR, or ``--resume``); an OUTDIR holding batch specs of other
  options is refused instead of overwritten (finished work is never deleted).
"""

from __future__ import annotations

import argparse
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from taichi_flutter.errors import UserError

__all__ = ["SweepOptions", "SweepBatch", "SweepSummary", "FailedCase", "plan_batches", "run_sweep", "DEFAULT_BATCH_SIZE"]

DEFAULT_BATCH_SIZE = 8
"""One SIMD block of the explicit solver."""

CHECKPOINTS_PER_BATCH = 10
"""Explicit batches checkpoint every duration / 10 of simulated time unless --checkpoint-every is given."""


@dataclass(frozen=True)
class SweepOptions:
    model: str
    outdir: Path
    duration: float
    rf: str | None = None
    speeds: str | None = None
    dampings: str | None = None
    damping_modes: str | None = None
    geometries: tuple = ("large-deformation",)
    integrators: tuple = ("explicit",)
    dt: str = "auto"
    perturb: tuple = ()
    record: tuple | None = None
    rho: float | None = None
    modes: int | None = None
    load_case: str | None = None
    batch_size: int = DEFAULT_BATCH_SIZE
    checkpoint_every: float | None = None
    workers: int | None = None
    scheduler: str | None = None
    resume: bool = False
    plan_only: bool = False
    quiet: bool = False


@dataclass(frozen=True)
class SweepBatch:
    name: str
    spec: object  # RunSpec
    spec_path: Path
    output: Path

    @property
    def n_cases(self) -> int:
        return len(self.spec.cases)


@dataclass(frozen=True)
class FailedCase:
    """A case that did not finish: ``case`` is its index in the ensemble (None: its batch failed, so it is
    not in the ensemble)."""

    batch: str
    case_in_batch: int
    case: int | None
    reason: str


@dataclass
class SweepSummary:
    """The ``--json`` of ``taichi-flutter sweep`` (docs/cli.md)."""

    cases: int
    batches: int
    workers: int
    wall_s: float
    case_steps_per_s: float
    ensemble: str | None
    skipped_batches: list = field(default_factory=list)
    failed_cases: list = field(default_factory=list)
    dt: float | None = None
    outdir: str = ""


# ------------------------------------------------------------------------------------------------------
# planning: options -> batch specs
# ------------------------------------------------------------------------------------------------------
def _geometry_spec(opts: SweepOptions, geometry: str, integrator: str):
    """The RunSpec of every case of one geometry and integrator (the options of ``run``, checked there)."""
    from taichi_flutter.runs.options import BATCH_OPTIONS, spec_from_args

    given = {"model": opts.model, "geometry": geometry, "integrator": integrator, "duration": float(opts.duration),
             "dt": opts.dt, "perturb": list(opts.perturb), "damping": opts.dampings,
             "damping_modes": opts.damping_modes, "rf": opts.rf, "speeds": opts.speeds,
             "record": list(opts.record) if opts.record else None, "load_case": opts.load_case}
    if opts.rho is not None:
        given["rho"] = opts.rho
    if opts.modes is not None:
        given["modes"] = opts.modes
    if integrator == "explicit":
        given["checkpoint_every"] = (opts.checkpoint_every if opts.checkpoint_every is not None
                                     else float(opts.duration) / CHECKPOINTS_PER_BATCH)
    return spec_from_args(argparse.Namespace(**{**BATCH_OPTIONS, **given}))


def _check_options(opts: SweepOptions):
    from taichi_flutter.fem.geometry import GEOMETRIES
    from taichi_flutter.runs.spec import INTEGRATORS

    for g in opts.geometries:
        if g not in GEOMETRIES:
            raise UserError(f"--geometries {','.join(opts.geometries)}: unknown geometry {g!r} "
                            f"(use {', '.join(GEOMETRIES)})")
    for i in opts.integrators:
        if i not in INTEGRATORS:
            raise UserError(f"--integrator {','.join(opts.integrators)}: unknown integrator {i!r} "
                            f"(use {', '.join(INTEGRATORS)})")
    for name, values in (("--geometries", opts.geometries), ("--integrator", opts.integrators)):
        if not values or len(set(values)) != len(values):
            raise UserError(f"{name} {','.join(values)}: give each value once")
    if not (isinstance(opts.batch_size, int) and opts.batch_size >= 1):
        raise UserError(f"--batch-size {opts.batch_size!r}: must be a whole number >= 1")
    if not Path(opts.model).is_file():
        raise UserError(f"MODEL {opts.model}: no such file")
    if opts.rf is not None and not Path(opts.rf).is_file():
        raise UserError(f"--rf {opts.rf}: no such file")


def common_time_step(specs) -> float:
    """The smallest automatic step (s) of the explicit specs (each over all its cases)."""
    from taichi_flutter.runs.batch import prepare
    from taichi_flutter.runs.explicit_driver import time_step

    return min(float(time_step(prepare(s))[0]) for s in specs)


def _planned_time_step(outdir: Path) -> float | None:
    """The time step of an earlier plan in ``outdir`` (its first batch spec), None when there is none. A
    rerun takes it instead of recomputing the automatic step (a modal analysis whose last bits may depend on
    the BLAS threads of the process); the specs are then compared whole, so a rerun with other options is
    still refused (:func:`write_batch_specs`)."""
    import tomllib

    first = outdir / "batches" / "b000.toml"
    try:
        dt = tomllib.loads(first.read_text()).get("dt")
    except (OSError, tomllib.TOMLDecodeError):
        return None
    return float(dt) if isinstance(dt, (int, float)) and not isinstance(dt, bool) else None


def plan_batches(opts: SweepOptions, *, dt: float | None = None) -> tuple[list[SweepBatch], float | None]:
    """The batches of the sweep (UserError for bad options, before anything runs) and the sweep's dt (None
    when given per integrator). ``dt``: skip the automatic step's computation (tests, a known step)."""
    _check_options(opts)
    whole = [_geometry_spec(opts, g, i) for g in opts.geometries for i in opts.integrators]
    if any(s.dt == "auto" for s in whole):
        if dt is None:
            dt = _planned_time_step(Path(opts.outdir))
        if dt is None:
            dt = common_time_step([s for s in whole if s.dt == "auto"])
        whole = [s.with_(dt=dt) if s.dt == "auto" else s for s in whole]
    elif len({s.dt for s in whole}) == 1:
        dt = float(whole[0].dt)
    from taichi_flutter.runs.cases import CaseTable

    batches_dir = Path(opts.outdir) / "batches"
    out = []
    for spec in whole:
        cases = spec.cases.cases
        for start in range(0, len(cases), opts.batch_size):
            name = f"b{len(out):03d}"
            part = spec.with_(cases=CaseTable(cases[start:start + opts.batch_size]))
            out.append(SweepBatch(name, part, batches_dir / f"{name}.toml", batches_dir / f"{name}.h5"))
    return out, dt


def write_batch_specs(batches: list[SweepBatch]):
    """Write each batch's spec TOML; an existing spec of other options is refused (never overwritten)."""
    from taichi_flutter.runs.spec import dump_spec, load_spec

    for b in batches:
        text = b.spec.to_toml()
        if b.spec_path.is_file() and b.spec_path.read_text() != text:
            raise UserError(f"-o {b.spec_path.parent.parent}: {b.spec_path} is a batch of other sweep options "
                            f"(model, cases, geometry, dt, duration or files changed); give another -o OUTDIR or "
                            f"delete that directory")
        if not b.spec_path.is_file():
            dump_spec(b.spec, b.spec_path)
        load_spec(b.spec_path)  # what the worker reads: the same checks (files, hashes) before anything runs


# ------------------------------------------------------------------------------------------------------
# running
# ------------------------------------------------------------------------------------------------------
def _failed_cases(batches: list[SweepBatch], outcomes: dict) -> list:
    """One entry per case that did not finish: the cases of failed batches, cases the solver stopped."""
    from taichi_flutter.time.results import read_results

    out, first = [], 0
    for b in batches:
        o = outcomes.get(b.name)
        if o is not None and not o.ok:
            reason = o.error.strip().splitlines()[-1] if o.error.strip() else "failed"
            out += [FailedCase(b.name, c, None, reason) for c in range(b.n_cases)]
            continue
        res = read_results(b.output)
        stopped = {int(c): f"instability at t = {t:.6g} s, node {int(n)}" for c, t, n in
                   zip(res.instabilities.get("case", []), res.instabilities.get("time", []),
                       res.instabilities.get("node_id", []))}
        for c, why in enumerate(res.cases.get("failure", [""] * b.n_cases)):
            if why:
                stopped.setdefault(c, str(why))
        out += [FailedCase(b.name, c, first + c, why) for c, why in sorted(stopped.items())]
        first += b.n_cases
    return out


def _checkpoint_case_steps(b: SweepBatch) -> int | None:
    """Cases x steps that batch ``b``'s checkpoint holds (None: no readable checkpoint)."""
    import h5py

    from taichi_flutter.runs.explicit_driver import checkpoint_path

    try:
        with h5py.File(checkpoint_path(b.output), "r") as f:  # written elsewhere and renamed into place
            return int(f.attrs.get("step", 0)) * int(f.attrs.get("n_cases", 0))
    except OSError:
        return None


def _watch_checkpoints(batches: list[SweepBatch], outcomes: dict, progress, stop, interval: float = 2.0):
    """Report the steps of running batches from their checkpoint files until ``stop`` is set."""
    from taichi_flutter.runs.explicit_driver import checkpoint_path

    seen: dict = {}
    while not stop.wait(interval):
        for b in batches:
            path = checkpoint_path(b.output)
            if b.name in outcomes or not path.is_file():
                continue
            try:
                mtime = path.stat().st_mtime_ns
            except OSError:
                continue
            if seen.get(b.name) == mtime:
                continue
            steps = _checkpoint_case_steps(b)
            if steps is not None:
                seen[b.name] = mtime
                progress.running(b.name, steps)


def run_sweep(opts: SweepOptions, *, stream=None, dt: float | None = None) -> SweepSummary:
    """Plan, run the batches not done yet, write the ensemble (``docs/sweeps.md``)."""
    from taichi_flutter.runs.dask_executor import BatchTask, DaskExecutor, batch_is_done
    from taichi_flutter.runs.ensemble import build_ensemble
    from taichi_flutter.runs.sweep_progress import SweepProgress

    t0 = time.perf_counter()
    outdir = Path(opts.outdir)
    executor = DaskExecutor(workers=opts.workers, scheduler=opts.scheduler)  # checks the options; starts nothing
    if opts.resume and not (outdir / "batches").is_dir():
        raise UserError(f"--resume: {outdir / 'batches'} does not exist (nothing to resume; omit --resume)")
    batches, dt = plan_batches(opts, dt=dt)
    write_batch_specs(batches)
    n_cases = sum(b.n_cases for b in batches)
    if opts.plan_only:
        return SweepSummary(cases=n_cases, batches=len(batches), workers=0, wall_s=time.perf_counter() - t0,
                            case_steps_per_s=0.0, ensemble=None, dt=dt, outdir=str(outdir))
    todo, skipped = [], []
    for b in batches:
        (skipped if batch_is_done(b.output, b.spec.sha256())[0] else todo).append(b)
    from taichi_flutter.runs.batch import n_steps_of

    progress = SweepProgress(n_cases, cases_done=sum(b.n_cases for b in skipped), stream=stream,
                             enabled=not opts.quiet,
                             total_case_steps=sum(b.n_cases * n_steps_of(b.spec, float(b.spec.dt)) for b in todo))
    for b in todo:
        before = _checkpoint_case_steps(b)
        if before:
            progress.resumed(b.name, before)
    outcomes, workers = {}, 0
    if todo:
        tasks = [BatchTask(b.name, b.spec_path, b.spec.sha256(), b.output, b.n_cases,
                           implicit=b.spec.integrator.implicit, checkpointed=b.spec.checkpoint_every is not None)
                 for b in todo]
        with executor as ex:
            workers = ex.workers
            if ex.dashboard:
                progress.note(f"sweep: Dask dashboard {ex.dashboard}")
            progress.note(f"sweep: {len(todo)} batches of {n_cases - progress.skipped} cases on {workers} workers"
                          + (f" ({len(skipped)} batches done before)" if skipped else ""))

            def done(o):
                outcomes[o.name] = o
                progress.batch_done(o.name, o.n_cases, 0 if o.skipped else o.case_steps, failed=not o.ok)

            stop = threading.Event()
            watcher = threading.Thread(target=_watch_checkpoints, args=(todo, outcomes, progress, stop), daemon=True)
            watcher.start()
            try:
                ex.run_batches(tasks, on_done=done)
            finally:
                stop.set()
                watcher.join()
        progress.close()
    finished = [b for b in batches if b.name not in outcomes or outcomes[b.name].ok]
    ensemble = None
    if finished:
        ensemble = build_ensemble([b.output for b in finished], outdir / "ensemble.nc",
                                  attrs={"sweep_outdir": str(outdir.resolve()), **({"dt": float(dt)} if dt else {})})
    return SweepSummary(cases=n_cases, batches=len(batches), workers=workers, wall_s=time.perf_counter() - t0,
                        case_steps_per_s=progress.rate() if todo else 0.0, ensemble=str(ensemble) if ensemble else None,
                        skipped_batches=[b.name for b in skipped], failed_cases=_failed_cases(batches, outcomes),
                        dt=dt, outdir=str(outdir))


def batch_problems(summary: SweepSummary) -> list:
    """The failed batches' names (their cases have ``case`` None in ``failed_cases``)."""
    return sorted({f.batch for f in summary.failed_cases if f.case is None})


def as_json(summary: SweepSummary) -> dict:
    d = {k: getattr(summary, k) for k in ("cases", "batches", "workers", "wall_s", "case_steps_per_s", "ensemble",
                                          "skipped_batches", "failed_cases", "dt", "outdir")}
    d["failed_cases"] = [asdict(f) for f in summary.failed_cases]
    d["units"] = {"wall_s": "s", "dt": "s"}
    d["failed_batches"] = batch_problems(summary)
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in d.items()}
