"""The post-flutter study (issue: end-to-end study): frequency-domain cases 1-2, time-domain cases 3-6 (one
batched explicit run per geometry), analysis, figures, JSON summary, results files and a report."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from taichi_flutter.study.config import ESTIMATED_COMPILE_S, StudyConfig
from taichi_flutter.study.frequency_cases import frequency_cases, lco_table


class StudyProgress:
    """One progress line for the whole study (stages weighted by their expected seconds)."""

    def __init__(self, total_s: float, enabled: bool = True, stream=None):
        self.total = max(total_s, 1e-9)
        self.done = 0.0
        self.t0 = time.perf_counter()
        self.stream = stream or sys.stderr
        self.enabled = enabled and getattr(self.stream, "isatty", lambda: False)()
        self._last = 0.0

    def advance(self, expected_s: float, text: str = ""):
        self.done = min(self.total, self.done + expected_s)
        now = time.perf_counter()
        if not self.enabled or (now - self._last < 0.5 and self.done < self.total):
            return
        self._last = now
        el = now - self.t0
        f = self.done / self.total
        eta = el / f - el if f > 0 else float("nan")
        bar = "#" * int(30 * f) + "." * (30 - int(30 * f))
        self.stream.write(f"\rstudy [{bar}] {100 * f:5.1f} % {el:7.0f} s elapsed, eta {eta:7.0f} s  {text[:40]:40s}")
        self.stream.flush()

    def close(self):
        if self.enabled:
            self.stream.write("\n")


def load_rf(aero_path: str, log=print):
    """An RF model from ``.toml``, or fitted to an FD table ``.csv`` (2 shared lags, A3, quasi-steady
    constraints: the shipped set's settings)."""
    from taichi_flutter.aero.fd import read_fd_csv
    from taichi_flutter.aero.rational_function import fit_rf, load_rf_toml

    p = Path(aero_path)
    if p.suffix.lower() == ".toml":
        return load_rf_toml(p)
    rf, report = fit_rf(read_fd_csv(p), n_lags=2, lag_layout="shared", use_A3=True)
    rf.source_path = str(p)
    worst = max(e["rms_rel"] for lv in report.levels for e in lv.fd_errors.values())
    log(f"fitted RF to {p} (2 shared lags, A3, quasi-steady constraints): worst FD rms error {worst:.3g}")
    return rf


def _duration(seconds: float) -> str:
    return f"~{seconds:.0f} s" if seconds < 120 else f"~{seconds / 60:.0f} min"


def run_study(config: StudyConfig, outdir, *, progress: bool = True, log=None) -> dict:
    """Run the study and write ``outdir``; returns the JSON summary."""
    from taichi_flutter import backend
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.study import figures as fg
    from taichi_flutter.study.postprocess import aerodynamic_work, analyse_run, spectrogram
    from taichi_flutter.study.time_cases import _auto_dt, _lco_at, batch_path, load_time_run, merge_runs, time_case

    log = log or (lambda s: print(s, file=sys.stderr))
    t_start = time.perf_counter()
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    backend.init()
    model = load_model(config.model_path)
    rf = load_rf(config.aero_path, log)
    B = float(model.metadata.get("bridge", {}).get("deck_width", rf.B)) if isinstance(model.metadata, dict) else rf.B
    lc = "dead" if "dead" in model.load_cases else None
    est_fd = 60.0 * len(config.dampings)
    log(f"study of {model.name}: frequency domain first, then the time domain")
    bar = StudyProgress(est_fd, enabled=progress)
    fd = frequency_cases(model, rf, config, B, progress=lambda text: bar.advance(60.0, text))
    bar.close()
    dts = {}
    for xi in config.dampings:
        r = fd[xi]["problem"].rayleigh
        dts[xi] = _auto_dt(model, "large-deformation", np.array([r["alpha"]]), np.array([r["beta"]]), lc)
    dt0, dt1 = dts[min(dts)], dts[max(dts)]
    est_td = config.estimated_seconds(model.n_nodes, dt0, dt1)
    n_compiles = len(config.geometries) * len(config.dampings)  # (counted cold in est_td)
    sizes = "/".join(str(len(config.speeds_at(x))) for x in config.dampings)
    log(f"time domain: {len(config.geometries)} geometries x {len(config.dampings)} damping batches of {sizes} "
        f"cases x {config.duration:g} s (dt ~ " + ", ".join(f"{dts[x]:.3g} s at xi = {x:g}" for x in config.dampings)
        + f"); expected {_duration(est_td - n_compiles * ESTIMATED_COMPILE_S)} of time stepping on 2 cores (at the rate "
        f"measured on paper_1650m; smaller models run slower per node), plus up to "
        f"{_duration(n_compiles * ESTIMATED_COMPILE_S)} of kernel compiles where they are not in the cache yet")
    bar = StudyProgress(est_td, enabled=progress)
    runs, analyses = {}, {}
    for geom in config.geometries:
        batches = []
        for xi in config.dampings:
            path = batch_path(out, geom, xi)
            batch = load_time_run(path, model, config, geom, xi) if config.reuse else None
            if batch is not None:
                log(f"{geom} xi = {xi:g}: reused {path} (same model, aerodynamics and settings)")
                bar.advance(config.batch_seconds(model.n_nodes, dts[xi], xi), f"{geom} xi={xi:g}: reused")
            else:
                bar.advance(90.0, f"{geom} xi={xi:g}: compiling")
                per_step = len(config.speeds_at(xi)) * model.n_nodes / 3.0e7
                batch = time_case(model, rf, config, geom, fd, xi,
                                  progress=lambda k, text, ps=per_step: bar.advance(k * ps, text), log=log)
                _write_run(path, batch, config, model)
            batches.append(batch)
        runs[geom] = merge_runs(batches)
        analyses[geom] = analyse_run(runs[geom], config, rf)
    bar.close()
    summary = {"config": config.to_json(), "model_name": model.name, "deck_width": B, "warnings": [],
               "frequency_domain": {}, "time_domain": {}, "runs": {}, "work": {}}
    for xi, v in fd.items():
        lin = v["linear"]
        summary["frequency_domain"][str(xi)] = {
            "critical_speed": lin.critical_speed, "critical_frequency": lin.critical_frequency,
            "rayleigh": {k: v["problem"].rayleigh[k] for k in ("alpha", "beta")}, "lco": lco_table(v),
            "lco_span": lco_spans(v)}
        if lin.critical_branch is not None and lin.critical_branch != config.branch:
            summary["warnings"].append(
                f"xi = {xi:g}: the lowest zero-damping crossing is on branch {lin.critical_branch} "
                f"({lin.critical_speed:.4g} m/s), not on {config.branch}; the nonlinear scan follows {config.branch}")
    for geom, run in runs.items():
        summary["time_domain"][geom] = analyses[geom]["cases"]
        summary["runs"][geom] = {"dt": run.dt, "wall_s": run.wall_s, "case_steps_per_s": run.throughput,
                                 "instabilities": run.instabilities, "self_excited": run.plugin_report,
                                 "memory": run.memory}
        summary["warnings"] += [f"{geom}: {w}" for w in run.extrapolation]
        summary["warnings"] += [f"{geom}: case {i['case']} (U = {i['speed']:g} m/s, xi = {i['damping']:g}) "
                                f"unstable at t = {i['time']:.4g} s, node {i['node_id']}" for i in run.instabilities]
    # one case in detail: the work speed, first damping
    written: list = []
    fd_tables = {xi: lco_table(v) for xi, v in fd.items()}
    fg.lco_amplitude(out, fd_tables, summary["time_domain"], written)
    first = next(iter(runs.values()))
    case = detail_case(first, analyses, config)
    summary["detail_speed"] = float(first.speeds[case])
    if abs(first.speeds[case] - config.work_speed) > 1e-9:
        summary["warnings"].append(f"the detail figures and the aerodynamic work are at {first.speeds[case]:g} m/s, "
                                   f"the highest speed settled in every geometry, not at {config.work_speed:g} m/s")
    fg.time_histories(out, runs, case, written)
    x = fd[config.dampings[0]]["problem"].deck.x
    fd_span = None
    lc = _lco_at(fd[config.dampings[0]], float(first.speeds[case]))
    if lc is not None and "alpha_deg" in lc["span"]:
        fd_span = (np.asarray(lc["span"]["x"]), np.asarray(lc["span"]["alpha_deg"]))
    fg.span_shapes(out, runs, analyses, case, x, fd_span, written)
    specs, harm = {}, {}
    for geom, run in runs.items():
        c = analyses[geom]["cases"][case]
        if c.get("oscillating"):
            specs[geom] = (*spectrogram(run, case, c["frequency"]), c["frequency"])
        if c.get("oscillating") and c.get("harmonic_window_s"):
            harm[geom] = c
            summary["work"][geom] = aerodynamic_work(run, case, c["frequency"], tuple(c["harmonic_window_s"]), rf, model,
                                                     B, config.rho)
        elif c.get("oscillating"):
            summary["warnings"].append(f"{geom}, U = {c['speed']:g} m/s: the record is too short for the harmonic "
                                       "components (5 trimmed cycles at each end): no harmonics or work")
    if specs:
        fg.spectrograms(out, specs, written)
    if harm:
        fg.harmonics_and_work(out, harm, summary["work"], written)
    summary["wall_s"] = time.perf_counter() - t_start
    summary["figures"] = written
    from taichi_flutter.commands._common import write_json
    from taichi_flutter.study.report import write_report

    write_json(out / "summary.json", summary)
    write_report(out / "report.md", summary, written)
    return json.loads((out / "summary.json").read_text())


def detail_case(run, analyses: dict, config) -> int:
    """Case of the one-speed figures and the aerodynamic work: ``config.work_speed`` at the first damping,
    or, when a geometry has not settled there (e.g. large deformation growing past the RF range), the
    highest speed of that damping settled and oscillating in every geometry."""
    xi0 = config.dampings[0]
    cand = [c for c in range(len(run.speeds)) if run.dampings[c] == xi0]
    ok = [c for c in cand if all(a["cases"][c].get("settled") and a["cases"][c].get("oscillating")
                                 for a in analyses.values())]
    want = min(cand, key=lambda c: abs(run.speeds[c] - config.work_speed))
    if want in ok or not ok:
        return int(want)
    below = [c for c in ok if run.speeds[c] <= config.work_speed]
    return int(max(below or ok, key=lambda c: run.speeds[c]))


def lco_spans(fd_case: dict) -> list[dict]:
    """Span-wise shape of each stable frequency-domain LCO of one case (Fig. 15): speed, x (m, deck arc
    length), alpha_deg and h_m (amplitudes at each deck node)."""
    return [{"speed": float(lc["speed"]), **{k: np.asarray(lc["span"][k], dtype=float).tolist()
                                             for k in ("x", "alpha_deg", "h_m") if k in lc["span"]}}
            for lc in fd_case["nonlinear"].lco if lc["stable"]]


def _write_run(path: Path, run, config, model) -> None:
    """The run's histories in the package's results-file format (:mod:`taichi_flutter.time.results`,
    ``docs/results-file.md``): recorders ``mid_span`` and ``deck`` (uz, uy, rx), per-case parameters."""
    import taichi_flutter
    from taichi_flutter.time.results import RecorderData, RunResults, file_sha256, write_results

    C = len(run.speeds)
    attrs = {"title": f"taichi-flutter study run of {model.name} ({run.geometry})", "complete": True,
             "package": "taichi-flutter", "package_version": getattr(taichi_flutter, "__version__", ""),
             "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "model_name": model.name,
             "model_path": str(Path(config.model_path).resolve()), "model_sha256": file_sha256(config.model_path),
             "geometry": run.geometry, "dt": float(run.dt), "duration": float(run.t_mid[-1]), "n_cases": C,
             "rf_path": str(Path(config.aero_path).resolve()), "rf_sha256": file_sha256(config.aero_path),
             "air_density": config.rho, "run_wall_s": float(run.wall_s), "case_steps_per_s": float(run.throughput),
             "damping_modes": ",".join(config.rayleigh_modes), "start_factor": float(config.start_factor),
             "memory_report": str(run.memory), "self_excited_warnings_json": json.dumps(list(run.extrapolation))}
    cases = {"wind_speed": np.asarray(run.speeds, float), "damping_ratio": np.asarray(run.dampings, float),
             "rayleigh_alpha": np.asarray(run.rayleigh[0], float), "rayleigh_beta": np.asarray(run.rayleigh[1], float),
             "perturb_mode": np.array([config.branch] * C, dtype=object),
             "start": np.array(run.start_kind, dtype=object),
             "start_amplitude": np.asarray(run.start_amplitude, float)}
    units = {"wind_speed": "m/s", "damping_ratio": "1", "rayleigh_alpha": "1/s", "rayleigh_beta": "s",
             "start_amplitude": "rad"}
    ins = run.instabilities
    instab = {k: [i[k] for i in ins] for k in ("case", "step", "time", "node_id", "node_index")}
    plugin = {"name": "SelfExcitedForces", "report": run.plugin_report,
              "tracked_amplitude": np.asarray(run.tracked_amplitude),
              "deck_node_id": model.node_ids[run.deck_nodes].astype(np.int64),
              "units": {"tracked_amplitude": "rad"}}
    recs = {rec.name: RecorderData.from_recorder(rec, model) for rec in run.recorders}
    write_results(path, RunResults(attrs=attrs, cases=cases, recorders=recs, instabilities=instab, plugins=[plugin],
                                   case_units=units, node_ids=model.node_ids.astype(np.int64),
                                   coords=model.coords.copy()))
