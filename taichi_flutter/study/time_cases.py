"""Time-domain cases of a study (paper Table 7 cases 3-6): one batched explicit run per geometry mode with
every wind speed and every structural damping as a case, self-excited forces with a live amplitude
tracker, started in the frequency-domain LCO's flutter-branch motion where there is a stable LCO (or from
a small perturbation in the branch's structural mode: ``StudyConfig.start``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_flutter import conventions as cv
from taichi_flutter.runs.recorders import STEP_DOFS
from taichi_flutter.runs.spec import check_spec
from taichi_flutter.time.flutter_start import BranchMotion

#: recorded DOFs (vertical, lateral, torsion): the aerodynamic kinematics (conventions.AERO_KINEMATICS)
RECORDED_DOFS = ("uz", "uy", "rx")


@dataclass(kw_only=True)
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
    # the applied self-excited forces on the deck (C, T2', n_deck, 6): lift, drag, moment (N, N m) and the
    # mid-step h', p', alpha' of the same solver step, at t_forces (T2',) s (the deck rate, one step before
    # the deck samples); the solver's energy account (C, n, N_ENERGY) J at energy_t (n,) s. None: files
    # written before the forces were recorded
    t_forces: np.ndarray | None = None
    deck_forces: np.ndarray | None = None
    energy_t: np.ndarray | None = None
    energy: np.ndarray | None = None


def _to_aero(data: np.ndarray) -> np.ndarray:
    """(..., 3) recorded (uz, uy, rx) -> (h, p, alpha)."""
    out = np.empty_like(data)
    for k, name in enumerate(cv.AERO_MOTIONS):
        sign, dof = cv.AERO_KINEMATICS[name]
        out[..., k] = sign * data[..., RECORDED_DOFS.index(cv.DOF_NAMES[dof])]
    return out


@dataclass
class BatchPlan:
    """One study batch as the run layer runs it: its run spec (the LCO starts' motions in the file it names)
    and the frequency-domain modes its perturbation was chosen in."""

    spec: object
    modes: object  # the frequency-domain problem's modes (the perturbation's mode number is one of them)


def study_load_case(model) -> str | None:
    """The study's dead-load case: ``dead`` where the model defines it."""
    return "dead" if "dead" in model.load_cases else None


def rayleigh_frequencies(prob, damping: float) -> tuple | None:
    """The two circular frequencies (rad/s) of the frequency-domain problem's Rayleigh modes (Eqs. 14-15),
    which the explicit solver's low-pass damping keeps exact; None for an undamped batch."""
    return tuple(float(prob.modes.omega[i]) for i in prob.rayleigh["modes"]) if damping > 0 else None


def auto_dt(model, geometry, alpha, beta, load_case, frequencies=None) -> float:
    """The explicit solver's dt='auto' of the run layer's stability rule
    (:func:`taichi_flutter.runs.batch.stability_of`) before a batch is built (the recorder rates depend on it).
    ``frequencies``: the two Rayleigh frequencies (rad/s) of a damped batch, as the batch gives the solver."""
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.runs.batch import stability_of

    system = StructuralSystem(model)
    st = StructuralState.initial(model)
    system.dofs.place_slaves(st)
    return stability_of(system, st, geometry, system.external_force(load_case), alpha, beta,
                        frequencies=frequencies).dt_auto


def plan_batch(model, rf_path: str, config, geometry: str, fd_cases: dict, damping: float, outdir) -> BatchPlan:
    """The run spec of every speed of ``config`` at one structural ``damping`` in ``geometry``.

    One batch per damping ratio: the damped step is set by the low-pass stiffness damping's limit
    (paper_1650m: 0.98 ms undamped, 0.95 ms at 0.3 %; 0.19 ms with ``damping_model = "rayleigh"``), so
    the undamped cases run with their own step. Both batches sample on the same
    grid (dt = the sampling interval / a whole number of steps, just below dt='auto'). The Rayleigh
    coefficients and the perturbation's mode are the frequency-domain problem's (both domains damp and
    start alike). The LCO starts' flutter-branch motions go to ``OUTDIR/starts_<geometry>_xi<damping>.npz``
    (:mod:`taichi_flutter.runs.starts`): the spec runs alone (``taichi-flutter run --spec``)."""
    from taichi_flutter.runs.cases import Case, CaseTable, Perturbation
    from taichi_flutter.runs.starts import write_start_motions
    from taichi_flutter.runs.recorders import RecorderSpec
    from taichi_flutter.runs.spec import IntegratorSpec, RunSpec, WindSpec
    from taichi_flutter.time.results import file_sha256

    fd = fd_cases[damping]
    speeds = np.asarray(config.speeds_at(damping), dtype=float)
    prob, j = fd["problem"], fd["branch_index"]
    r = prob.rayleigh
    alpha, beta = np.full(len(speeds), r["alpha"]), np.full(len(speeds), r["beta"])
    load_case = study_load_case(model)
    dt_auto = auto_dt(model, geometry, alpha, beta, load_case, rayleigh_frequencies(prob, damping))
    f_branch = float(prob.modes.omega[j]) / (2 * np.pi)
    # at least 50 samples per flutter cycle at mid-span, 12 on the deck (harmonics to 5 f0 below Nyquist)
    d_mid = 1.0 / max(config.mid_rate, 50.0 * f_branch)
    m_deck = max(1, int(np.floor((1.0 / max(config.deck_rate, 12.0 * f_branch)) / d_mid)))
    every_mid = int(np.ceil(d_mid / dt_auto))
    dt = d_mid / every_mid
    every_deck = every_mid * m_deck
    n_steps = int(np.ceil(config.duration / dt / every_deck)) * every_deck
    # the perturbation: the branch's mode, torsion = perturbation_deg where it is largest over the model
    rx = np.abs(prob.modes.shapes[j][:, 3])
    pert = Perturbation(mode=str(j + 1), amplitude=float(np.deg2rad(config.perturbation_deg)), unit="rad", dof="rx",
                        node_id=int(model.node_ids[int(np.argmax(rx))]))
    motions = lco_motions(fd, speeds, config.start_factor) if config.start == "lco" else [None] * len(speeds)
    cases = tuple(Case(wind_speed=float(U), damping_ratio=float(damping), rayleigh_alpha=float(r["alpha"]),
                       rayleigh_beta=float(r["beta"]), perturbation=pert, start="perturbation" if m is None else "lco",
                       start_amplitude=pert.amplitude if m is None else
                       float(config.start_factor * np.deg2rad(lco_at(fd, U)["amplitude_deg"])))
                  for U, m in zip(speeds, motions))
    starts = None
    if any(m is not None for m in motions):
        starts = write_start_motions(Path(outdir) / f"starts_{geometry}_xi{damping:g}.npz", motions)
    spec = RunSpec(model=str(Path(config.model_path).resolve()), model_sha256=file_sha256(config.model_path),
                   duration=n_steps * dt, cases=CaseTable(cases), geometry=geometry, integrator=IntegratorSpec(),
                   dt=dt, load_case=load_case,
                   wind=WindSpec(rf=str(Path(rf_path).resolve()), rf_sha256=file_sha256(rf_path), air_density=config.rho,
                                 mean_angle=config.rf_mean_angle),
                   rayleigh_stiffness=config.rayleigh_stiffness if damping > 0 else None,
                   damping_modes=tuple(config.rayleigh_modes) if damping > 0 else None,
                   recorders=(RecorderSpec("mid", RECORDED_DOFS, every_mid, "mid_span"),
                              RecorderSpec("deck", RECORDED_DOFS, every_deck, "deck"),
                              # the forces the solver applied, for the exact aerodynamic work (and the
                              # solver's energy account at this rate)
                              RecorderSpec("deck", STEP_DOFS, every_deck, "deck_forces")),
                   modes=int(len(prob.modes.omega)), checkpoint_every=config.checkpoint_every,
                   start_motions=str(starts.resolve()) if starts else None,
                   start_motions_sha256=file_sha256(starts) if starts else None)
    return BatchPlan(check_spec(spec), prob.modes)


def time_case(model, config, plan: BatchPlan, path, progress=None, log=None) -> TimeRun:
    """Run one study batch through the run layer's explicit driver (checkpoints every
    ``config.checkpoint_every`` s; with ``config.reuse`` a checkpoint of the same spec is resumed) and read
    it back from its results file ``path``."""
    from taichi_flutter.io.output_guard import RunGuard
    from taichi_flutter.runs.batch import prepare
    from taichi_flutter.runs.explicit_driver import checkpoint_spec_sha256, run_explicit

    spec = plan.spec
    geometry, damping = spec.geometry, float(spec.cases[0].damping_ratio)
    resume = bool(config.reuse) and checkpoint_spec_sha256(path) == spec.sha256()
    if resume and log:
        log(f"{geometry} xi = {damping:g}: resuming the batch from its checkpoint")
    batch = prepare(spec)  # its own modal analysis, as `run --spec` of the spec: the same records either way
    if log:
        log(f"{geometry} xi = {damping:g} starts: " + ", ".join(
            f"{c.wind_speed:g} m/s {c.start} {np.rad2deg(c.start_amplitude):.3g} deg" for c in spec.cases))

    def on_progress(done, total, last=[0]):  # noqa: B006 - the steps reported so far
        if progress is not None:
            progress(done - last[0], f"{geometry} xi={damping:g} t = {done * float(spec.dt):.0f}/{config.duration:.0f} s")
        last[0] = done

    # the batch file's own lock (the study holds OUTDIR/.lock, another file: no conflict); interrupted, it
    # says the checkpoint reached and to rerun the study with --reuse
    with RunGuard(files=[(path, "-o")], resume_hint="--reuse") as guard:
        run_explicit(batch, path, resume=resume, log=log, progress=False, on_progress=on_progress,
                     attrs={"title": f"taichi-flutter study run of {model.name} ({geometry})",
                            "start_factor": float(config.start_factor)}, guard=guard)
    run = load_time_run(path, model, config, geometry, damping, spec=spec)
    if run is None:
        raise RuntimeError(f"{path}: the batch just written does not read back as its spec")
    return run


def lco_at(fd_case: dict, speed: float):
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
    return TimeRun(geometry=runs[0].geometry, speeds=cat("speeds"), dampings=cat("dampings"),
                   t_mid=runs[0].t_mid[:T1], mid=np.concatenate([r.mid[:, :T1] for r in runs]),
                   t_deck=runs[0].t_deck[:T2], deck=np.concatenate([r.deck[:, :T2] for r in runs]),
                   deck_nodes=runs[0].deck_nodes, mid_node=runs[0].mid_node, dt=min(r.dt for r in runs),
                   instabilities=insts, tracked_amplitude=cat("tracked_amplitude"), plugin_report=rep,
                   extrapolation=sum((r.extrapolation for r in runs), []), wall_s=wall,
                   throughput=steps / max(wall, 1e-12), memory="; ".join(r.memory for r in runs),
                   recorders=sum((r.recorders for r in runs), []),
                   rayleigh=(np.concatenate([r.rayleigh[0] for r in runs]),
                             np.concatenate([r.rayleigh[1] for r in runs])),
                   start_kind=sum((list(r.start_kind) for r in runs), []), start_amplitude=cat("start_amplitude"),
                   **_merged_forces(runs))


def _merged_forces(runs: list) -> dict:
    """The applied forces and energy accounts of damping batches, cases concatenated (shortest record), or
    None where a batch lacks them."""
    if any(r.deck_forces is None for r in runs) or any(r.energy is None for r in runs):
        return {}
    T = min(len(r.t_forces) for r in runs)
    n = min(len(r.energy_t) for r in runs)
    return {"t_forces": runs[0].t_forces[:T], "deck_forces": np.concatenate([r.deck_forces[:, :T] for r in runs]),
            "energy_t": runs[0].energy_t[:n], "energy": np.concatenate([r.energy[:, :n] for r in runs])}


def batch_path(outdir, geometry: str, damping: float):
    """OUTDIR/results_<geometry>_xi<damping>.h5: the results file of one batch."""
    return Path(outdir) / f"results_{geometry}_xi{damping:g}.h5"


def load_time_run(path, model, config, geometry: str, damping: float, spec=None) -> TimeRun | None:
    """The batch stored in results file ``path`` (written by the study) as a :class:`TimeRun`, or None when
    the file is missing, incomplete or was run with other settings: with ``spec`` (the batch's run spec)
    another spec hash; without, other model or aerodynamics content, geometry, speeds, damping, duration or
    start (files of any version). A study re-analyses finished batches without running them again."""
    from taichi_flutter.time.results import file_sha256, read_results

    if not Path(path).is_file():
        return None
    res = read_results(path)
    a, cs = res.attrs, res.cases
    speeds = np.asarray(config.speeds_at(damping), dtype=float)
    same = (a.get("complete") and a.get("spec_sha256") == spec.sha256()) if spec is not None else (a.get("model_sha256") == file_sha256(config.model_path) and a.get("rf_sha256") == file_sha256(config.aero_path)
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
    forces = {}
    if "deck_forces" in res.recorders and "energy_account" in plugin:
        frec = _unique_samples(res.recorders["deck_forces"])
        dt = float(a["dt"])
        shape = (C, len(frec.t), len(deck_nodes), len(STEP_DOFS))
        forces = {"t_forces": frec.t - dt, "deck_forces": frec.data.reshape(shape),
                  "energy_t": np.asarray(plugin["energy_account_t"]), "energy": np.asarray(plugin["energy_account"])}
    return TimeRun(geometry=geometry, speeds=speeds, dampings=np.full(C, float(damping)), t_mid=mid_rec.t,
                   mid=_to_aero(mid_rec.data[:, :, :3]), t_deck=deck_rec.t, deck=_to_aero(deck),
                   deck_nodes=deck_nodes, mid_node=mid, dt=float(a["dt"]), instabilities=insts,
                   tracked_amplitude=np.asarray(plugin["tracked_amplitude"]), plugin_report=report,
                   extrapolation=warnings, wall_s=float(a.get("run_wall_s", 0.0)),
                   throughput=float(a.get("case_steps_per_s", 0.0)), memory=str(a.get("memory_report", "")),
                   recorders=[mid_rec, deck_rec],
                   rayleigh=(np.asarray(cs["rayleigh_alpha"], float), np.asarray(cs["rayleigh_beta"], float)),
                   start_kind=[str(k) for k in cs["start"]], start_amplitude=np.asarray(cs["start_amplitude"], float),
                   **forces)


def _unique_samples(rec):
    """A recorder's history without repeated samples: files written before the explicit solver stopped
    recording the end state of one ``run()`` call again at the start of the next hold ~49 copies per
    record (same time, same data), which shift every later sample in an analysis that takes the sampling
    interval from ``t[1] - t[0]`` (300 s at 5 Hz: 3 %)."""
    from dataclasses import replace

    keep = np.concatenate([[True], np.diff(rec.t) > 0])
    return rec if keep.all() else replace(rec, t=rec.t[keep], data=rec.data[:, keep])
