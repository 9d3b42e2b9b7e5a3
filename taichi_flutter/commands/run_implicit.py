"""``taichi-flutter run --integrator newmark|hht|generalized-alpha``: the implicit solver through the CLI.

The same cases as the explicit path of :mod:`taichi_flutter.commands.run` (speeds x damping ratios x
perturbation amplitudes, parsed and resolved there: :func:`~taichi_flutter.commands.run.prepare`), the same
initial states (the mode shape scaled as ``ExplicitSolver.initial_state`` does), Rayleigh damping, wind
(:class:`~taichi_flutter.time.self_excited_implicit.ImplicitSelfExcited`, one hook per case), recorders and
results file (:mod:`taichi_flutter.time.results`), integrated by
:class:`~taichi_flutter.time.implicit.ImplicitSolver` (docs/implicit-solver.md), one case per fresh process
(:func:`taichi_flutter.time.implicit_pool.run_cases`, with its progress line).

Decisions:

* **The parent resolves everything, the workers only integrate.** Mode shapes, Rayleigh coefficients,
  recorder channels and tracker starts are computed once in the parent and handed to every case as
  arrays (a job per case), so a case's initial state does not depend on a modal analysis repeated in its
  process (ARPACK's random start vector): a case gives the same result in the pool as alone.
* **Failures are per case.** A step whose Newton iteration fails after the solver's step cuts
  (``ConvergenceError``, a singular Newton matrix) or a state that leaves the explicit solver's bounds
  (non-finite, a displacement above 10 x the model's extent, an angular velocity above 1e4 rad/s) stops
  that case: it is reported (case, time, step, the node of the largest residual entry) on stderr, in
  ``/instabilities`` and ``/cases/failure`` and in the JSON; its recorder samples after the failure are
  NaN; the other cases go on.
* **Recorded values**: displacements and rotation vectors as the explicit recorders (from the reference
  geometry, ``log R``); velocities are those of the sample's step (the explicit ones are half a step
  earlier: central differences).
* No checkpoints, no ``--resume``, no CUDA: an implicit case is a SciPy loop on the CPU (refused with a
  message naming the option).
"""

from __future__ import annotations

import functools
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

INTEGRATORS = ("newmark", "hht", "generalized-alpha")
OMEGA_BOUND = 1e4
"""rad/s: an angular velocity above this stops a case (as the explicit solver's default ``omega_bound``)."""

_SCHEME_OPTIONS = {"newmark_gamma": ("--newmark-gamma", "newmark"), "newmark_beta": ("--newmark-beta", "newmark"),
                   "hht_alpha": ("--hht-alpha", "hht"), "rho_inf": ("--rho-inf", "generalized-alpha")}
_IMPLICIT_OPTIONS = {"newton": "--newton", "predictor": "--predictor", "processes": "--processes"}


def _err(msg):
    from taichi_flutter.errors import UserError

    return UserError(msg)


def register_options(p):
    """The implicit integrators' options of ``taichi-flutter run`` (all None unless given)."""
    g = p.add_argument_group("implicit integrators (--integrator newmark|hht|generalized-alpha)")
    g.add_argument("--newmark-gamma", type=float, default=None, metavar="G",
                   help="Newmark gamma (default 0.5: average acceleration); needs --integrator newmark")
    g.add_argument("--newmark-beta", type=float, default=None, metavar="B",
                   help="Newmark beta (default 0.25); needs --integrator newmark")
    g.add_argument("--hht-alpha", type=float, default=None, metavar="A",
                   help="HHT alpha in [0, 1/3] (default 0.05; rho_inf = (1-alpha)/(1+alpha)); needs --integrator hht")
    g.add_argument("--rho-inf", type=float, default=None, metavar="R",
                   help="spectral radius at infinite frequency in [0, 1] (default 0.8); needs --integrator "
                        "generalized-alpha")
    g.add_argument("--newton", choices=("full", "modified"), default=None,
                   help="full Newton (default) or modified (the step-start Newton matrix, refreshed when slow)")
    g.add_argument("--predictor", choices=("displacement", "auto"), default=None,
                   help="first iterate of a step: D = 0 (displacement, default: robust) or a(n+1) = a(n) where "
                        "that lowers the first residual (auto)")
    g.add_argument("--processes", type=int, default=None, metavar="N",
                   help="worker processes, one case per fresh process (default: min(cases, CPU cores); 1: the "
                        "cases one after the other in this process)")


# ------------------------------------------------------------------------------------------------------
# options (no model needed)
# ------------------------------------------------------------------------------------------------------
def check_options(args):
    """The implicit scheme of the options (a :class:`~taichi_flutter.time.implicit.Scheme`), or None for
    ``--integrator explicit``; options that do not apply to the chosen integrator are refused."""
    integ = args.integrator
    given = {k: getattr(args, k) for k in list(_SCHEME_OPTIONS) + list(_IMPLICIT_OPTIONS)
             if getattr(args, k, None) is not None}
    if integ == "explicit":
        for k, v in given.items():
            opt = _SCHEME_OPTIONS[k][0] if k in _SCHEME_OPTIONS else _IMPLICIT_OPTIONS[k]
            raise _err(f"{opt} {v}: applies to the implicit integrators only (give --integrator "
                       f"{_SCHEME_OPTIONS[k][1] if k in _SCHEME_OPTIONS else 'newmark|hht|generalized-alpha'})")
        return None
    for k, v in given.items():
        if k in _SCHEME_OPTIONS and _SCHEME_OPTIONS[k][1] != integ:
            opt, wants = _SCHEME_OPTIONS[k]
            raise _err(f"{opt} {v}: a parameter of --integrator {wants}, not of --integrator {integ}")
    if args.dt == "auto":
        raise _err(f"--integrator {integ} needs --dt VALUE (s): --dt auto (the default) is the explicit solver's "
                   f"stability rule; an implicit step is chosen for accuracy, e.g. --dt 0.01")
    try:
        dt = float(args.dt)
    except ValueError:
        raise _err(f"--dt {args.dt!r}: give a time step in seconds (--integrator {integ} has no 'auto')") from None
    if not (dt > 0 and math.isfinite(dt)):
        raise _err(f"--dt {args.dt!r}: must be positive")
    if args.checkpoint_every is not None:
        raise _err(f"--checkpoint-every {args.checkpoint_every:g}: not available with --integrator {integ} "
                   f"(implicit runs are not checkpointed; run shorter pieces or use --integrator explicit)")
    if args.resume:
        raise _err(f"--resume: not available with --integrator {integ} (implicit runs write no checkpoints)")
    if args.arch != "cpu":
        raise _err(f"--arch {args.arch}: --integrator {integ} runs on the CPU (SciPy sparse LU); use --arch cpu "
                   f"or --integrator explicit")
    if args.processes is not None and args.processes < 1:
        raise _err(f"--processes {args.processes}: must be at least 1")

    from taichi_flutter.time.implicit import generalized_alpha, hht, newmark

    if integ == "newmark":
        gamma = 0.5 if args.newmark_gamma is None else args.newmark_gamma
        beta = 0.25 if args.newmark_beta is None else args.newmark_beta
        if not (math.isfinite(gamma) and gamma >= 0.5):
            raise _err(f"--newmark-gamma {gamma:g}: must be >= 0.5 (below it the scheme amplifies the motion)")
        if not (math.isfinite(beta) and 0.0 < beta <= 1.0):
            raise _err(f"--newmark-beta {beta:g}: must be in (0, 1] (unconditionally stable for beta >= "
                       f"(gamma + 1/2)^2 / 4 = {0.25 * (gamma + 0.5) ** 2:g})")
        return newmark(gamma, beta)
    if integ == "hht":
        a = 0.05 if args.hht_alpha is None else args.hht_alpha
        if not (math.isfinite(a) and 0.0 <= a <= 1.0 / 3.0):
            raise _err(f"--hht-alpha {a:g}: must be in [0, 1/3] (0: Newmark average acceleration; 1/3 the most "
                       f"numerical damping, rho_inf = 1/2)")
        return hht(a)
    r = 0.8 if args.rho_inf is None else args.rho_inf
    if not (math.isfinite(r) and 0.0 <= r <= 1.0):
        raise _err(f"--rho-inf {r:g}: must be in [0, 1] (1: no numerical damping; 0: asymptotic annihilation)")
    return generalized_alpha(r)


def scheme_parameters(args, scheme) -> dict:
    """The integrator and its parameters (results-file attributes and JSON)."""
    out = {"integrator": args.integrator, "scheme": scheme.name, "scheme_gamma": scheme.gamma,
           "scheme_beta": scheme.beta, "scheme_alpha_m": scheme.alpha_m, "scheme_alpha_f": scheme.alpha_f}
    if args.integrator == "hht":
        out["hht_alpha"] = scheme.alpha_f
    if args.integrator == "generalized-alpha":
        out["rho_inf"] = 0.8 if args.rho_inf is None else float(args.rho_inf)
    out["newton"] = args.newton or "full"
    out["predictor"] = args.predictor or "displacement"
    return out


# ------------------------------------------------------------------------------------------------------
# one case (in a worker process, or in this one)
# ------------------------------------------------------------------------------------------------------
def _out_of_bounds(solver, ds, bound):
    """Index of the first node whose state is non-finite or beyond the bounds, or None."""
    n = solver.model.n_nodes
    if ds.state is not None:
        u = ds.state.u
    else:
        u = (solver.T0 @ ds.q).reshape(n, 6)[:, :3]
    vel = solver.nodal_motion(ds, np.arange(n))[0]
    bad = (~np.isfinite(u).all(axis=1) | (np.abs(u).max(axis=1) > bound) | ~np.isfinite(vel).all(axis=1)
           | ((vel[:, 3:] ** 2).sum(axis=1) > OMEGA_BOUND ** 2))
    idx = np.flatnonzero(bad)
    return int(idx[0]) if len(idx) else None


def _failure_node(system, exc) -> int:
    """Node of the largest entry of the failed step's residual (-1: unknown)."""
    r = getattr(exc, "residual", None)
    if r is None or np.size(r) != system.dofs.n_free:
        return -1
    mag = np.abs(np.asarray(r, dtype=float))
    mag[~np.isfinite(mag)] = np.inf
    return int(np.argmax(system.dofs.expand(mag).max(axis=1)))


def run_case(jobs, i: int) -> dict:
    """Build and integrate case ``i`` of ``jobs`` (module level: the pool pickles it by name)."""
    job = jobs[i]
    from taichi_flutter import backend

    backend.init("cpu")
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model import load_model
    from taichi_flutter.time.implicit import ImplicitSolver
    from taichi_flutter.time.implicit_pool import report

    t0 = time.perf_counter()
    model = load_model(job["model"])
    system = StructuralSystem(model)
    state0 = StructuralState.initial(model)
    system.dofs.place_slaves(state0)
    hook = None
    w = job["wind"]
    if w is not None:
        from taichi_flutter.aero.rational_function import load_rf_toml
        from taichi_flutter.time.self_excited_implicit import ImplicitSelfExcited

        hook = ImplicitSelfExcited(model, load_rf_toml(w["rf"]), w["speed"], frozen_amplitude=w["frozen"],
                                   rho=w["rho"], group="deck", initial_amplitude=w["tracker0"],
                                   reference_u=state0.u)
    solver = ImplicitSolver(system, job["dt"], job["scheme"], geometry=job["geometry"], dead_load=job["load_case"],
                            state0=state0, rayleigh=job["rayleigh"], external=hook, newton=job["newton"],
                            predictor=job["predictor"])
    ds = solver.initial(displacement=job["displacement"], velocity=job["velocity"])
    n, dt = int(job["n_steps"]), float(job["dt"])
    recs = job["recorders"]
    data = [np.full((n // every + 1, len(nodes)), np.nan) for nodes, _, every in recs]

    def sample(d, k):
        for r, (nodes, codes, every) in enumerate(recs):
            if k % every:
                continue
            x = solver.nodal_displacements(d, nodes)
            if np.any(codes >= 6):
                x = np.concatenate([x, solver.nodal_motion(d, nodes)[0]], axis=1)
            data[r][k // every] = x[np.arange(len(nodes)), codes]

    sample(ds, 0)
    build_s = time.perf_counter() - t0
    iters = cuts = 0
    failure = None
    every_report = max(1, n // 200)
    k = 0
    t1 = time.perf_counter()
    while k < n:
        try:
            ds, info = solver.step(ds)
        except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as exc:
            failure = {"step": k + 1, "time": (k + 1) * dt, "node": _failure_node(system, exc),
                       "reason": f"Newton iteration failed: {exc}"}
            break
        k += 1
        iters += info["iterations"]
        cuts += info["cuts"]
        bad = _out_of_bounds(solver, ds, job["bound"])
        if bad is not None:
            failure = {"step": k, "time": k * dt, "node": bad,
                       "reason": f"state left the bounds (non-finite, |u| > {job['bound']:g} m or |w| > "
                                 f"{OMEGA_BOUND:g} rad/s)"}
            break
        sample(ds, k)
        if k % every_report == 0:
            report(k / n)
    wall = time.perf_counter() - t1
    out = {"recorders": data, "failure": failure, "steps": k, "wall_s": wall, "build_s": build_s,
           "ms_per_step": 1e3 * wall / max(k, 1), "newton_iterations_per_step": iters / max(k, 1),
           "factorizations": int(solver.factorizations), "step_cuts": int(cuts),
           "timing_s": {key: float(v) for key, v in solver.timing.items()}, "hook": None}
    if hook is not None:
        below, above = hook.range_counts()
        cfg = hook.config
        out["hook"] = {"tracked_amplitude": hook.tracked_amplitude(), "below": below, "above": above,
                       "B": cfg.B, "n_states": int(cfg.td.n_states), "levels": [float(cfg.td.amplitudes[0]),
                                                                              float(cfg.td.amplitudes[-1])],
                       "added_mass_ratio": cfg.added_mass_ratio, "amp_motion": int(cfg.amp_motion),
                       "nodes": np.asarray(hook.nodes, dtype=np.int64)}
    return out


# ------------------------------------------------------------------------------------------------------
# the command
# ------------------------------------------------------------------------------------------------------
def _jobs(args, setup, scheme, dt, n_steps, recorders, wind) -> list:
    """One picklable job per case: everything a worker needs, resolved here."""
    from taichi_flutter.time.explicit import _mode_scale

    model, book = setup.model, setup.book
    extent = float(np.ptp(model.coords, axis=0).max()) if model.n_nodes > 1 else 1.0
    recs = [(np.array([nd for nd, _ in r.channels], dtype=np.int64), np.array([c for _, c in r.channels]), r.every)
            for r in recorders]
    jobs = []
    for c, (si, di, pi) in enumerate(setup.combos):
        pc = setup.pert_cases[pi]
        disp = vel = None
        if pc["mode"] is not None:
            phi = book.res.shapes[pc["mode"]]
            phi = phi / _mode_scale(phi, pc["mode_dof"])
            if pc["kind"] == "velocity":
                vel = pc["amplitude"] * float(book.res.omega[pc["mode"]]) * phi
            else:
                disp = pc["amplitude"] * phi
        jobs.append({
            "model": str(Path(args.model).resolve()), "geometry": args.geometry, "dt": dt, "n_steps": n_steps,
            "scheme": scheme, "newton": args.newton or "full", "predictor": args.predictor or "displacement",
            "load_case": setup.load_case, "rayleigh": (float(setup.alpha[c]), float(setup.beta[c])),
            "displacement": disp, "velocity": vel, "recorders": recs, "bound": 10.0 * max(extent, 1.0),
            "wind": None if wind is None else {"rf": str(Path(args.rf).resolve()), "speed": float(setup.speed_list[si]),
                                               "rho": float(args.rho), "frozen": wind[1],
                                               "tracker0": float(wind[2][c])},
        })
    return jobs


def _plugin_entry(args, setup, outs, frozen):
    """The results file's plug-in entry of the per-case RF hooks (the explicit plug-in's report keys)."""
    model = setup.model
    h0 = outs[0]["hook"]
    amp = np.stack([o["hook"]["tracked_amplitude"] for o in outs])
    report = {"rf": str(Path(args.rf).resolve()), "rho": float(args.rho), "B": h0["B"],
              "deck_nodes": len(h0["nodes"]), "lag_states_per_node": h0["n_states"], "amplitude_levels": h0["levels"],
              "added_mass_ratio_max": h0["added_mass_ratio"],
              "cases": [{"speed": float(setup.speed_list[s]), "frozen_amplitude": frozen,
                         "tracked_amplitude_max": float(o["hook"]["tracked_amplitude"].max()),
                         "steps_below_range_max": int(o["hook"]["below"].max()),
                         "steps_above_range_max": int(o["hook"]["above"].max())}
                        for (s, _, _), o in zip(setup.combos, outs)]}
    warnings = []
    top = h0["levels"][1]
    shown, unit = (np.rad2deg(top), "deg") if h0["amp_motion"] == 2 else (top, "m")
    for c, (entry, o) in enumerate(zip(report["cases"], outs)):
        steps = entry["steps_above_range_max"]
        if steps:
            node = int(model.node_ids[h0["nodes"][int(np.argmax(o["hook"]["above"]))]])
            warnings.append(f"case {c} (U = {entry['speed']:g} m/s): {steps} steps above the top RF level "
                            f"{shown:.4g} {unit} at deck node {node} (level held: FD table extrapolated)")
    return {"name": "ImplicitSelfExcited", "report": report, "tracked_amplitude": amp,
            "deck_node_id": model.node_ids[h0["nodes"]].astype(np.int64),
            "units": {"tracked_amplitude": "rad (torsion) or m"}}, warnings


def run_implicit(args, setup, t_wall0, log) -> int:
    """``taichi-flutter run --integrator newmark|hht|generalized-alpha`` after :func:`run.prepare`."""
    from taichi_flutter.commands._common import write_json
    from taichi_flutter.commands.run import (_default_records, _make_recorder, _summary, case_table, common_attrs,
                                             tracker_start, wind_options)
    from taichi_flutter.time.explicit import Recorder
    from taichi_flutter.time.implicit_pool import run_cases
    from taichi_flutter.time.results import RecorderData, RunResults, file_sha256, write_results

    model, scheme, dt = setup.model, setup.scheme, float(setup.dt_opt)
    n_steps = int(round(args.duration / dt))
    if n_steps < 1:
        raise _err(f"--duration {args.duration}: shorter than one time step ({dt:.4g} s)")
    specs = setup.records if setup.records is not None else _default_records(model, setup.deck)
    recorders = [_make_recorder(Recorder, s, model, setup.deck, dt, setup.system.dofs.master_of) for s in specs]
    wind, rf_sha = None, None
    if args.rf is not None:
        rf, frozen = wind_options(model, args)
        wind = (rf, frozen, tracker_start(setup, rf))
        rf_sha = file_sha256(args.rf)
    jobs = _jobs(args, setup, scheme, dt, n_steps, recorders, wind)
    C = len(jobs)
    processes = min(C, args.processes or os.cpu_count() or 1)
    log(f"{model.name}: {C} cases, {args.geometry}, {scheme.name}, dt = {dt:.6g} s, {n_steps} steps to "
        f"t = {n_steps * dt:.6g} s, {processes} process{'es' if processes > 1 else ''}")

    run_t0 = time.perf_counter()
    outs = run_cases(functools.partial(run_case, tuple(jobs)), C, processes=processes, progress=not args.quiet,
                     stream=sys.stderr, label="run")
    run_wall = time.perf_counter() - run_t0

    # --- results file ------------------------------------------------------------------------------
    for r, rec in enumerate(recorders):
        rec._t = [np.arange(n_steps // rec.every + 1) * rec.every * dt]
        rec._data = [np.stack([o["recorders"][r] for o in outs])]
    steps_done = sum(o["steps"] for o in outs)
    attrs = common_attrs(args, setup, file_sha256(args.model), rf_sha, True)
    attrs.update(scheme_parameters(args, scheme))
    attrs.update({
        "dt": dt, "duration": float(n_steps * dt), "n_steps": n_steps, "n_cases": C, "step": n_steps,
        "time": float(n_steps * dt), "processes": processes,
        "wall_s_total": float(time.perf_counter() - t_wall0), "run_wall_s": float(run_wall),
        "case_steps_per_s": float(steps_done / max(run_wall, 1e-12)),
        "case_setup_s": float(sum(o["build_s"] for o in outs)),
        "ms_per_step": float(np.mean([o["ms_per_step"] for o in outs])),
        "newton_iterations_per_step": float(np.mean([o["newton_iterations_per_step"] for o in outs])),
    })
    cases, case_units = case_table(setup)
    cases.update({
        "steps": np.array([o["steps"] for o in outs], dtype=np.int64),
        "ms_per_step": np.array([o["ms_per_step"] for o in outs]),
        "newton_iterations_per_step": np.array([o["newton_iterations_per_step"] for o in outs]),
        "factorizations": np.array([o["factorizations"] for o in outs], dtype=np.int64),
        "step_cuts": np.array([o["step_cuts"] for o in outs], dtype=np.int64),
        "failure": np.array([o["failure"]["reason"] if o["failure"] else "" for o in outs], dtype=object),
    })
    case_units.update({"steps": "1", "ms_per_step": "ms", "newton_iterations_per_step": "1", "factorizations": "1",
                       "step_cuts": "1"})
    fails = [(c, o["failure"]) for c, o in enumerate(outs) if o["failure"]]
    ids = model.node_ids

    def node_id(f):
        return int(ids[f["node"]]) if f["node"] >= 0 else -1

    instab = {"case": [c for c, _ in fails], "step": [f["step"] for _, f in fails],
              "time": [f["time"] for _, f in fails], "node_id": [node_id(f) for _, f in fails],
              "node_index": [f["node"] for _, f in fails]}
    plugins, warnings = [], []
    if wind is not None:
        entry, warnings = _plugin_entry(args, setup, outs, wind[1])
        plugins.append(entry)
    res = RunResults(attrs=attrs, cases=cases, recorders={r.name: RecorderData.from_recorder(r, model) for r in recorders},
                     instabilities=instab, plugins=plugins, case_units=case_units,
                     node_ids=model.node_ids.astype(np.int64), coords=model.coords.copy())
    write_results(setup.out, res)

    # --- report ------------------------------------------------------------------------------------
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    for c, f in fails:
        print(f"warning: case {c}: stopped at t = {f['time']:.6g} s (step {f['step']}), node {node_id(f)}: "
              f"{f['reason']}", file=sys.stderr)
    log(f"{model.name}: {C} cases x {n_steps} steps ({scheme.name}) in {run_wall:.2f} s "
        f"({attrs['ms_per_step']:.3g} ms/step, {attrs['newton_iterations_per_step']:.2f} Newton corrections/step); "
        f"{len(fails)} failed; results {setup.out}")
    extra = {key: attrs[key] for key in ("scheme", "ms_per_step", "newton_iterations_per_step", "processes",
                                         "case_setup_s")}
    extra["scheme_parameters"] = {k: v for k, v in scheme_parameters(args, scheme).items()
                                  if k not in ("integrator", "scheme")}
    summary = _summary(res, setup.out, None, 0, extra)
    for entry, (_, f) in zip(summary["instabilities"], fails):
        entry["step"], entry["reason"] = f["step"], f["reason"]
    write_json(args.json, summary)
    return 0
