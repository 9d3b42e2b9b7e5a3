"""Time-domain cases of a study (paper Table 7 cases 3-6): one batched explicit run per geometry mode with
every wind speed and every structural damping as a case, self-excited forces with a live amplitude
tracker, started in the frequency-domain LCO's flutter-branch motion where there is a stable LCO (or from
a small perturbation in the branch's structural mode: ``StudyConfig.start``)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from taichi_flutter import conventions as cv
from taichi_flutter.time.explicit import ExplicitSolver, Recorder
from taichi_flutter.time.flutter_start import BranchMotion, explicit_start
from taichi_flutter.time.self_excited import SelfExcitedForces

#: recorded DOFs (vertical, lateral, torsion): the aerodynamic kinematics (conventions.AERO_KINEMATICS)
RECORDED_DOFS = ("uz", "uy", "rx")


@dataclass
class TimeRun:
    """One geometry's batched run.

    speeds, dampings : (C,) per case; t_mid, mid : (T1,), (C, T1, 3) mid-span (h, p, alpha) (m, m, rad);
    t_deck, deck : (T2,), (C, T2, n_deck, 3) every deck node; dt : step (s); instabilities : list of
    dicts (case, time, node_id); tracked_amplitude : (C, n_deck) final tracker estimates (rad);
    plugin_report : the self-excited forces' report (range counts); wall_s, throughput (case-steps/s)
    """

    geometry: str
    speeds: np.ndarray
    dampings: np.ndarray
    t_mid: np.ndarray
    mid: np.ndarray
    t_deck: np.ndarray
    deck: np.ndarray
    deck_nodes: np.ndarray
    mid_node: int
    dt: float
    instabilities: list
    tracked_amplitude: np.ndarray
    plugin_report: dict
    extrapolation: list
    wall_s: float
    throughput: float
    memory: str
    recorders: list  # the solver's Recorders (raw DOFs), for the results file
    rayleigh: tuple  # (alpha (C,), beta (C,))
    start_kind: list  # (C,) "lco" (frequency-domain LCO motion) or "perturbation"
    start_amplitude: np.ndarray  # (C,) initial torsion (rad) at x_max (lco) or largest over the deck


def _to_aero(data: np.ndarray) -> np.ndarray:
    """(..., 3) recorded (uz, uy, rx) -> (h, p, alpha)."""
    out = np.empty_like(data)
    for k, name in enumerate(cv.AERO_MOTIONS):
        sign, dof = cv.AERO_KINEMATICS[name]
        out[..., k] = sign * data[..., RECORDED_DOFS.index(cv.DOF_NAMES[dof])]
    return out


def mid_span_node(model, deck_nodes) -> int:
    """Deck node nearest the middle of the deck's length."""
    x = model.coords[deck_nodes, 0]
    return int(deck_nodes[np.argmin(np.abs(x - 0.5 * (x.min() + x.max())))])


def _auto_dt(model, geometry, alpha, beta, load_case):
    """The explicit solver's dt='auto' (SAFETY x the damped Gershgorin limit) before building it (the
    recorder rates depend on it)."""
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.time.explicit_stability import SAFETY, stability_bound

    system = StructuralSystem(model)
    st = StructuralState.initial(model)
    f = system.external_force(load_case)
    system.dofs.place_slaves(st)
    K = system.tangent(st, "linear") if geometry == "linear" else system.tangent(st, geometry, f_ext=f)
    return SAFETY * stability_bound(system, alpha, beta, K=K, M=system.mass_matrix(st)).dt_limit


def time_case(model, rf, config, geometry: str, fd_cases: dict, damping: float, progress=None,
              log=None) -> TimeRun:
    """Run every speed of ``config`` at one structural ``damping`` in one batch in ``geometry``.

    One batch per damping ratio: the Rayleigh beta term shrinks the explicit step ~5x (paper_1650m: 0.98 ->
    0.19 ms), so the undamped cases run with their own, larger step. Both batches sample on the same
    grid (dt = the sampling interval / a whole number of steps, just below dt='auto')."""
    speeds = np.asarray(config.speeds_at(damping), dtype=float)
    dampings = np.full(len(speeds), float(damping))
    r = fd_cases[damping]["problem"].rayleigh
    alpha, beta = np.full(len(speeds), r["alpha"]), np.full(len(speeds), r["beta"])
    prob = fd_cases[damping]["problem"]
    j = fd_cases[damping]["branch_index"]
    deck_nodes = prob.deck.nodes
    mid = mid_span_node(model, deck_nodes)
    load_case = "dead" if "dead" in model.load_cases else None
    pl = SelfExcitedForces(model, rf, speeds, rho=config.rho, initial_amplitude=np.deg2rad(config.perturbation_deg))
    dt_auto = _auto_dt(model, geometry, alpha, beta, load_case)
    f_branch = float(prob.modes.omega[j]) / (2 * np.pi)
    # at least 50 samples per flutter cycle at mid-span, 12 on the deck (harmonics to 5 f0 below Nyquist)
    d_mid = 1.0 / max(config.mid_rate, 50.0 * f_branch)
    m_deck = max(1, int(np.floor((1.0 / max(config.deck_rate, 12.0 * f_branch)) / d_mid)))
    every_mid = int(np.ceil(d_mid / dt_auto))
    dt = d_mid / every_mid
    rec_mid = Recorder([mid], RECORDED_DOFS, every=every_mid, name="mid_span")
    rec_deck = Recorder(deck_nodes, RECORDED_DOFS, every=every_mid * m_deck, name="deck")
    solver = ExplicitSolver(model, len(speeds), geometry, load_case=load_case, rayleigh=(alpha, beta),
                            plugins=[pl], recorders=[rec_mid, rec_deck])
    dt = solver.resolve_dt(dt)  # refused if above the limit (it is below dt='auto' by construction)
    n_steps = int(np.ceil(config.duration / dt / rec_deck.every)) * rec_deck.every
    memory = solver.memory_report(n_steps)
    if log:
        log(memory)
    state = solver.initial_state(mode=j, amplitude=np.deg2rad(config.perturbation_deg), mode_dof="rx",
                                 modes=prob.modes)
    motions = lco_motions(fd_cases[damping], speeds, config.start_factor) if config.start == "lco" else [None] * len(speeds)
    state = explicit_start(solver, pl, motions, base=state)
    start_kind = ["perturbation" if m is None else "lco" for m in motions]
    start_amp = np.array([np.deg2rad(config.perturbation_deg) if m is None else
                          config.start_factor * np.deg2rad(_lco_at(fd_cases[damping], U)["amplitude_deg"])
                          for m, U in zip(motions, speeds)])
    if log:
        log(f"{geometry} xi = {damping:g} starts: " + ", ".join(
            f"{U:g} m/s {k} {np.rad2deg(a):.3g} deg" for U, k, a in zip(speeds, start_kind, start_amp)))
    solver.set_state(state)
    chunk = max(rec_deck.every, (max(1, n_steps // 50) // rec_deck.every) * rec_deck.every)
    t0 = time.perf_counter()
    done = 0
    while done < n_steps:
        k = min(chunk, n_steps - done)
        solver.run(k, dt)
        done += k
        if progress is not None:
            progress(k, f"{geometry} xi={damping:g} t = {done * dt:.0f}/{config.duration:.0f} s")
    wall = time.perf_counter() - t0
    insts = [{"case": i.case, "step": i.step, "time": i.t, "node_id": i.node_id, "node_index": i.node,
              "speed": float(speeds[i.case]), "damping": float(damping)} for i in solver.instabilities(dt)]
    nd = len(deck_nodes)
    deck = rec_deck.data.reshape(len(speeds), -1, nd, len(RECORDED_DOFS))
    run = TimeRun(geometry, speeds, dampings, rec_mid.t, _to_aero(rec_mid.data), rec_deck.t, _to_aero(deck),
                  np.asarray(deck_nodes), mid, dt, insts, pl.tracked_amplitude(), pl.report(),
                  pl.extrapolation_warnings(), wall, n_steps * len(speeds) / max(wall, 1e-12), memory,
                  [rec_mid, rec_deck], (alpha, beta), start_kind, start_amp)
    solver.close()
    return run


def _lco_at(fd_case: dict, speed: float):
    """The stable frequency-domain LCO at ``speed`` (dict of fullmode.NonlinearResult.lco) or None."""
    for lc in fd_case["nonlinear"].lco:
        if lc["stable"] and abs(lc["speed"] - speed) < 1e-9:
            return lc
    return None


def lco_motions(fd_case: dict, speeds, factor: float = 1.0) -> list:
    """(C,) BranchMotion per speed: the stable frequency-domain LCO's flutter-branch motion at ``factor`` x
    its amplitude at x_max, or None where the frequency domain has no stable LCO at that speed."""
    nl, fs = fd_case["nonlinear"], fd_case["solver"]
    node = int(fd_case["problem"].deck.nodes[nl.x_max["index"]])
    out = []
    for U in speeds:
        k = next((i for i, lc in enumerate(nl.lco) if lc["stable"] and abs(lc["speed"] - U) < 1e-9), None)
        if k is None or k >= len(nl.lco_points) or nl.lco_points[k] is None:
            out.append(None)
            continue
        out.append(BranchMotion.from_point(fs, nl.lco_points[k], node, factor * np.deg2rad(nl.lco[k]["amplitude_deg"])))
    return out


def merge_runs(runs: list) -> TimeRun:
    """One geometry's damping batches as one run (cases concatenated; common sampling grid, cut to the
    shortest record). ``dt``, ``wall_s`` and the recorders stay per batch in ``batches``."""
    if len(runs) == 1:
        return runs[0]
    T1 = min(len(r.t_mid) for r in runs)
    T2 = min(len(r.t_deck) for r in runs)
    for r in runs[1:]:
        if not (np.allclose(r.t_mid[:T1], runs[0].t_mid[:T1]) and np.allclose(r.t_deck[:T2], runs[0].t_deck[:T2])):
            raise RuntimeError("damping batches sampled on different grids")
    cat = lambda name: np.concatenate([getattr(r, name) for r in runs])  # noqa: E731
    insts = []
    off = 0
    for r in runs:
        insts += [dict(i, case=i["case"] + off) for i in r.instabilities]
        off += len(r.speeds)
    rep = dict(runs[0].plugin_report)
    rep["cases"] = sum((r.plugin_report["cases"] for r in runs), [])
    wall = sum(r.wall_s for r in runs)
    steps = sum(r.throughput * r.wall_s for r in runs)
    return TimeRun(runs[0].geometry, cat("speeds"), cat("dampings"), runs[0].t_mid[:T1],
                   np.concatenate([r.mid[:, :T1] for r in runs]), runs[0].t_deck[:T2],
                   np.concatenate([r.deck[:, :T2] for r in runs]), runs[0].deck_nodes, runs[0].mid_node,
                   min(r.dt for r in runs), insts, cat("tracked_amplitude"), rep,
                   sum((r.extrapolation for r in runs), []), wall, steps / max(wall, 1e-12),
                   "; ".join(r.memory for r in runs), sum((r.recorders for r in runs), []),
                   (np.concatenate([r.rayleigh[0] for r in runs]), np.concatenate([r.rayleigh[1] for r in runs])),
                   sum((list(r.start_kind) for r in runs), []), cat("start_amplitude"))


def batch_path(outdir, geometry: str, damping: float):
    """OUTDIR/results_<geometry>_xi<damping>.h5: the results file of one batch."""
    from pathlib import Path

    return Path(outdir) / f"results_{geometry}_xi{damping:g}.h5"


def load_time_run(path, model, config, geometry: str, damping: float) -> TimeRun | None:
    """The batch stored in results file ``path`` (written by the study) as a :class:`TimeRun`, or None when
    the file is missing or was run with other settings (model or aerodynamics content, geometry, speeds,
    damping, duration, start): a study re-analyses finished batches without running them again."""
    from pathlib import Path

    from taichi_flutter.time.results import file_sha256, read_results

    if not Path(path).is_file():
        return None
    res = read_results(path)
    a, cs = res.attrs, res.cases
    speeds = np.asarray(config.speeds_at(damping), dtype=float)
    same = (a.get("model_sha256") == file_sha256(config.model_path) and a.get("rf_sha256") == file_sha256(config.aero_path)
            and a.get("geometry") == geometry and a.get("complete") and "start" in cs
            and len(cs["wind_speed"]) == len(speeds) and np.allclose(cs["wind_speed"], speeds)
            and np.allclose(cs["damping_ratio"], damping)
            and abs(float(a.get("duration", -1)) - config.duration) <= float(a["dt"]) * 1e3
            and all(str(k) in ("lco", "perturbation") for k in cs["start"])
            and (config.start == "lco" or all(str(k) == "perturbation" for k in cs["start"]))
            and a.get("start_factor", 1.0) == config.start_factor)
    if not same:
        return None
    mid_rec, deck_rec = (_unique_samples(res.recorders[k]) for k in ("mid_span", "deck"))
    C = len(speeds)
    deck_nodes = np.asarray(deck_rec.node_index[::len(RECORDED_DOFS)], dtype=np.int64)
    mid = int(mid_rec.node_index[0])
    for rec in (mid_rec, deck_rec):
        if [str(d) for d in rec.dof[:len(RECORDED_DOFS)]] != list(RECORDED_DOFS):
            return None
    deck = deck_rec.data.reshape(C, len(deck_rec.t), len(deck_nodes), len(RECORDED_DOFS))
    ins = res.instabilities
    insts = [{"case": int(c), "step": int(st), "time": float(t), "node_id": int(n), "node_index": int(ni),
              "speed": float(speeds[int(c)]), "damping": float(damping)}
             for c, st, t, n, ni in zip(*(ins.get(k, []) for k in ("case", "step", "time", "node_id", "node_index")))]
    plugin = res.plugins[0] if res.plugins else {"report": {}, "tracked_amplitude": np.full((C, len(deck_nodes)), np.nan)}
    report = plugin["report"]
    warnings = a.get("self_excited_warnings_json")
    if warnings is not None:
        import json

        warnings = json.loads(warnings)
    else:  # files without the stored lines: one per case from the report's counts
        hi = report.get("amplitude_levels", [0.0, 0.0])[1]
        warnings = [f"case {c} (U = {e['speed']:g} m/s): amplitude above the top RF level {np.rad2deg(hi):.4g} deg for "
                    f"{e['steps_above_range_max']} steps at a deck node: the top level was held (FD table extrapolated)"
                    for c, e in enumerate(report.get("cases", [])) if e.get("steps_above_range_max")]
    return TimeRun(geometry, speeds, np.full(C, float(damping)), mid_rec.t, _to_aero(mid_rec.data[:, :, :3]),
                   deck_rec.t, _to_aero(deck), deck_nodes, mid, float(a["dt"]), insts,
                   np.asarray(plugin["tracked_amplitude"]), report, warnings, float(a.get("run_wall_s", 0.0)),
                   float(a.get("case_steps_per_s", 0.0)), str(a.get("memory_report", "")), [mid_rec, deck_rec],
                   (np.asarray(cs["rayleigh_alpha"], float), np.asarray(cs["rayleigh_beta"], float)),
                   [str(k) for k in cs["start"]], np.asarray(cs["start_amplitude"], float))


def _unique_samples(rec):
    """A recorder's history without repeated samples: files written before the explicit solver stopped
    recording the end state of one ``run()`` call again at the start of the next hold ~49 copies per
    record (same time, same data), which shift every later sample in an analysis that takes the sampling
    interval from ``t[1] - t[0]`` (300 s at 5 Hz: 3 %)."""
    from dataclasses import replace

    keep = np.concatenate([[True], np.diff(rec.t) > 0])
    return rec if keep.all() else replace(rec, t=rec.t[keep], data=rec.data[:, keep])
