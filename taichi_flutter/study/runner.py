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


def rf_file(aero_path: str, rf, outdir: Path) -> str:
    """The RF model's TOML file: ``aero_path`` itself, or the model fitted to an FD table written to
    ``OUTDIR/rf_fitted.toml`` (a run spec names its RF model by file and SHA-256)."""
    if Path(aero_path).suffix.lower() == ".toml":
        return str(aero_path)
    from taichi_flutter.aero.rational_function import save_rf_toml

    path = outdir / "rf_fitted.toml"
    save_rf_toml(path, rf, header=f"fitted by taichi-flutter study to {aero_path}")
    return str(path)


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


BALANCE_TOL = 0.01
"""Largest relative residual of the work case's energy balance before the study warns (issue 13's 1 %)."""


def run_study(config: StudyConfig, outdir, *, progress: bool = True, log=None, workers: int | None = None,
              scheduler: str | None = None) -> dict:
    """Run the study and write ``outdir``; returns the JSON summary. ``workers`` time-domain batches at a time
    (default: :func:`taichi_flutter.study.batches.study_workers`; 1: one after another in this process) or the
    workers of the Dask ``scheduler`` (:mod:`taichi_flutter.study.batches`)."""
    from taichi_flutter import backend
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.runs.spec import dump_spec
    from taichi_flutter.study import figures as fg
    from taichi_flutter.study.postprocess import aerodynamic_work, analyse_run
    from taichi_flutter.study.batches import StudyBatch, run_batches
    from taichi_flutter.study.time_cases import (auto_dt, batch_path, lco_at, merge_runs, plan_batch,
                                                 rayleigh_frequencies, study_load_case)

    log = log or (lambda s: print(s, file=sys.stderr))
    t_start = time.perf_counter()
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    backend.init()
    model = load_model(config.model_path)
    rf = load_rf(config.aero_path, log)
    rf_path = rf_file(config.aero_path, rf, out)
    B = float(model.metadata.get("bridge", {}).get("deck_width", rf.B)) if isinstance(model.metadata, dict) else rf.B
    lc = study_load_case(model)
    est_fd = 60.0 * len(config.dampings)
    log(f"study of {model.name}: frequency domain first, then the time domain")
    bar = StudyProgress(est_fd, enabled=progress)
    fd = frequency_cases(model, rf, config, B, progress=lambda text: bar.advance(60.0, text))
    bar.close()
    dts = {}
    for xi in config.dampings:
        prob = fd[xi]["problem"]
        r = prob.rayleigh
        dts[xi] = auto_dt(model, "large-deformation", np.array([r["alpha"]]), np.array([r["beta"]]), lc,
                          rayleigh_frequencies(prob, xi))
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
    batches = []
    for geom in config.geometries:
        for xi in config.dampings:
            path = batch_path(out, geom, xi)
            plan = plan_batch(model, rf_path, config, geom, fd, xi, out)
            dump_spec(plan.spec, path.with_suffix(".spec.toml"))  # the batch alone: taichi-flutter run --spec
            batches.append(StudyBatch(geom, xi, plan, path))
    done = run_batches(model, config, batches, workers=workers, scheduler=scheduler, bar=bar, log=log)
    runs, analyses = {}, {}
    for geom in config.geometries:
        runs[geom] = merge_runs([done[(geom, xi)] for xi in config.dampings])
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
    lc = lco_at(fd[config.dampings[0]], float(first.speeds[case]))
    if lc is not None and "alpha_deg" in lc["span"]:
        fd_span = (np.asarray(lc["span"]["x"]), np.asarray(lc["span"]["alpha_deg"]))
    fg.span_shapes(out, runs, analyses, case, x, fd_span, written)
    specs, harm = detail_spectra(runs, analyses, case, summary["warnings"])
    for geom, c in harm.items():
        if runs[geom].deck_forces is None:
            summary["warnings"].append(f"{geom}: no recorded self-excited forces in the batch files: no work")
            continue
        summary["work"][geom] = aerodynamic_work(runs[geom], case, c["frequency"], tuple(c["harmonic_window_s"]),
                                                 model)
        eb = summary["work"][geom].get("energy_balance")
        if eb and eb["relative_error"] > BALANCE_TOL:
            summary["warnings"].append(
                f"{geom}: the energy balance of the work case does not close: |W - D - dE| = "
                f"{eb['relative_error']:.3g} of the absolute aerodynamic works over {eb['window_s'][0]:.4g}-{eb['window_s'][1]:.4g} s (above "
                f"{BALANCE_TOL:g}; docs/explicit-solver.md 'Energy'): its per-component works are not evidence")
    if specs:
        fg.spectrograms(out, specs, written)
    if harm:
        fg.harmonics_and_work(out, harm, summary["work"], written)
    summary["wall_s"] = time.perf_counter() - t_start
    summary["figures"] = written
    from taichi_flutter.io.json_output import write_json
    from taichi_flutter.study.report import write_report

    write_json(out / "summary.json", summary)
    write_report(out / "report.md", summary, written)
    return json.loads((out / "summary.json").read_text())


def detail_spectra(runs: dict, analyses: dict, case: int, warnings: list) -> tuple[dict, dict]:
    """The detail case's spectrograms per geometry (``{geometry: (torsion, vertical, f0)}``) and the analyses of
    the geometries whose record holds the harmonic components (``{geometry: case analysis}``). A record too
    short for one spectrogram window (12 cycles of f0) or for the harmonic components (5 trimmed cycles at
    each end) skips that figure with a line in ``warnings`` naming what is missing."""
    from taichi_flutter.study.postprocess import spectrogram, spectrogram_window

    specs, harm = {}, {}
    for geom, run in runs.items():
        c = analyses[geom]["cases"][case]
        if not c.get("oscillating"):
            continue
        f0, n = c["frequency"], len(run.t_mid)
        need = spectrogram_window(run, f0)
        if n >= need:
            specs[geom] = (*spectrogram(run, case, f0), f0)
        else:
            dt = float(run.t_mid[1] - run.t_mid[0])
            warnings.append(f"{geom}, U = {c['speed']:g} m/s: the mid-span record of {n} samples ({n * dt:.4g} s) is "
                            f"shorter than one spectrogram window ({need} samples, {need * dt:.4g} s = 12 cycles of "
                            f"{f0:.4g} Hz): no spectrogram")
        if c.get("harmonic_window_s"):
            harm[geom] = c
        else:
            warnings.append(f"{geom}, U = {c['speed']:g} m/s: the record is too short for the harmonic "
                            "components (5 trimmed cycles at each end): no harmonics or work")
    return specs, harm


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
