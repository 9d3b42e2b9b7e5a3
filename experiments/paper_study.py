"""The paper's post-flutter study on models/paper_1650m (Table 7 cases 1-6), shared by the experiment
scripts of issue 8 (lco_amplitude_vs_speed.py, span_amplitudes.py, time_histories.py,
mean_displacement.py, spectra.py, harmonic_components.py, aerodynamic_work.py, deck_shapes.py).

    python experiments/paper_study.py [--study-dir out/paper_study] [--quick] [--no-run]

What it is
----------
* :func:`paper_config` -- the study's configuration: the shipped synthetic truss RF model
  (``models/aero/truss_girder_synthetic_rf.toml``), speeds 24:44:2 m/s undamped and 30:44:2 m/s at
  xi = 0.3 % (Rayleigh on V-S-1 and T-S-1, low-pass stiffness damping: docs/explicit-solver.md), 300 s
  per case, each speed started in the frequency-domain LCO's flutter-branch motion (``start = "lco"``),
  stress stiffening and large deformation; ``quick``: 24, 34, 44 m/s, 120 s, xi = 0 only (a smoke run;
  60 s, the study command's ``--quick``, is too short on this bridge: see taichi_flutter/study/paper.py).
* :func:`load_or_run` -- the study in a directory: :func:`taichi_flutter.study.runner.run_study` (with
  ``reuse=True``: batches whose results files match are read back) only when ``summary.json`` is missing,
  was written with another configuration, or a results file does not match it; otherwise the summary and
  the time runs (:func:`~taichi_flutter.study.time_cases.load_time_run` per geometry and damping,
  :func:`~taichi_flutter.study.time_cases.merge_runs`) are loaded and nothing runs. The study's logic
  lives in :mod:`taichi_flutter.study`; this module only picks the paper's settings and reads the result.
* :class:`PaperStudy` -- what the scripts use: the summary, the runs, the model and RF, case look-up, the
  per-run analysis arrays (:func:`~taichi_flutter.study.postprocess.analyse_run`) and the frequency-domain
  LCO's span-wise shape (from the summary where the study stored it, else recomputed once with
  :func:`~taichi_flutter.study.frequency_cases.frequency_cases` and cached in the study directory).

Cost: the full study 10 min 32 s on a quiet 2-core Intel Xeon (2.6 GHz), warm kernel cache, two batches at
a time (the default; 7 min 30 s on an AMD EPYC before the energy-consistent large-deformation update;
docs/results.md, Run time); a cold cache adds the compiles (~20 min in all there); ``--quick`` a few
minutes; loading a finished study a few seconds.

Output: this module writes only what :func:`run_study` writes (``summary.json``, ``report.md``, figures,
``results_<geometry>_xi<damping>.h5``) and, when recomputed, ``fd_lco_span_xi<damping>.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

MODEL = ROOT / "models" / "paper_1650m" / "model.toml"
RF = ROOT / "models" / "aero" / "truss_girder_synthetic_rf.toml"

from taichi_flutter.study import paper as study_paper  # noqa: E402
from taichi_flutter.study.config import config_differences  # noqa: E402,F401 (used by the scripts as ps.*)
from taichi_flutter.study.figures import table7_case  # noqa: E402,F401

DEFAULT_DIR = ROOT / "out" / "paper_study"
QUICK_DIR = ROOT / "out" / "paper_study_quick"


def paper_config(quick: bool = False):
    """The paper's study (Table 7) on paper_1650m with the shipped truss RF (``taichi_flutter.study.paper``)."""
    return study_paper.paper_config(MODEL, RF, quick)


@dataclass
class PaperStudy:
    """A finished study: summary (summary.json), runs ({geometry: merged TimeRun}), model, RF and config."""

    study_dir: Path
    config: object
    summary: dict
    runs: dict
    model: object
    rf: object
    ran: bool
    seconds: float
    _analyses: dict = field(default_factory=dict, repr=False)
    _fd_spans: dict = field(default_factory=dict, repr=False)

    @property
    def geometries(self) -> list:
        return list(self.runs)

    @property
    def deck_width(self) -> float:
        return float(self.summary["deck_width"])

    def deck_x(self, geometry: str | None = None) -> np.ndarray:
        """Arc length (m) of the recorded deck nodes (undeformed)."""
        from taichi_flutter.model.deck import deck_arc_length

        run = self.runs[geometry or self.geometries[0]]
        return deck_arc_length(self.model, run.deck_nodes)

    def case(self, geometry: str, speed: float, damping: float = 0.0) -> int | None:
        """Index of the case at (speed, damping) in the merged run of ``geometry``, or None."""
        run = self.runs[geometry]
        k = np.flatnonzero((np.abs(run.speeds - speed) < 1e-9) & (np.abs(run.dampings - damping) < 1e-12))
        return int(k[0]) if k.size else None

    @property
    def time_domain(self) -> dict:
        """{geometry: per-case entries} as the summary's ``time_domain``, recomputed from the loaded records
        (``analyse_run``, seconds): the analysis of the code at hand. Studies written before the explicit
        solver stopped recording repeated samples (2026-12-14) have a summary.json whose f0 reads 0.3 % low
        and whose deck-based numbers are off; ``load_time_run`` drops those repeats, so these are right."""
        return {g: self.analysis(g)["cases"] for g in self.geometries}

    def entry(self, geometry: str, speed: float, damping: float = 0.0) -> dict | None:
        """The time-domain entry of a case (stable amplitude, mean, f0, window, ...; :attr:`time_domain`)."""
        c = self.case(geometry, speed, damping)
        return None if c is None else self.analysis(geometry)["cases"][c]

    def oscillating(self, geometry: str, speed: float, damping: float = 0.0) -> bool:
        e = self.entry(geometry, speed, damping)
        return bool(e and e.get("oscillating") and not e.get("unstable"))

    def analysis(self, geometry: str) -> dict:
        """:func:`taichi_flutter.study.postprocess.analyse_run` of a geometry's run (cached): per-case
        entries and the span-wise arrays (``span_alpha_deg``, ``span_h_mean``, ``span_h_amp``; (C, n_deck))."""
        from taichi_flutter.study.postprocess import analyse_run

        if geometry not in self._analyses:
            self._analyses[geometry] = analyse_run(self.runs[geometry], self.config, self.rf)
        return self._analyses[geometry]

    def fd_lco(self, damping: float) -> list:
        """The frequency domain's LCO table at ``damping`` (speed, amplitude_deg at x_max, frequency, stable)."""
        return self.summary["frequency_domain"][_key(self.summary["frequency_domain"], damping)]["lco"]

    def fd_lco_span(self, speed: float, damping: float = 0.0, log=print) -> dict | None:
        """Span-wise shape of the stable frequency-domain LCO at ``speed``: {"x" (m, arc length), "alpha_deg",
        "h_m"} or None where there is none. From the summary when the study stored it (``lco_span``),
        else the frequency-domain case is recomputed (~1-2 min; the study's own code and settings) and
        cached in ``study_dir/fd_lco_span_xi<damping>.json``."""
        fd = self.summary["frequency_domain"][_key(self.summary["frequency_domain"], damping)]
        spans = fd.get("lco_span")
        if spans is None:
            spans = self._fd_spans.get(damping)
        if spans is None:
            cache = self.study_dir / f"fd_lco_span_xi{damping:g}.json"
            if cache.is_file() and json.loads(cache.read_text()).get("config") == self.summary["config"]:
                spans = json.loads(cache.read_text())["lco_span"]
            else:
                spans = self._compute_fd_spans(damping, log)
                from taichi_flutter.commands._common import write_json

                write_json(cache, {"config": self.summary["config"], "lco_span": spans})
            self._fd_spans[damping] = spans
        for s in spans:
            if abs(s["speed"] - speed) < 1e-9:
                return {k: np.asarray(v) if isinstance(v, list) else v for k, v in s.items()}
        return None

    def _compute_fd_spans(self, damping: float, log) -> list:
        from dataclasses import replace

        from taichi_flutter.study.frequency_cases import frequency_cases
        from taichi_flutter.study.runner import lco_spans

        log(f"frequency domain at xi = {damping:g} for the LCO span shapes (not in this summary; ~1-2 min)")
        t0 = time.perf_counter()
        cfg = replace(self.config, dampings=(damping,))
        fd = frequency_cases(self.model, self.rf, cfg, self.deck_width)
        log(f"  done in {time.perf_counter() - t0:.0f} s")
        return lco_spans(fd[damping])


def _key(table: dict, damping: float) -> str:
    for k in table:
        if abs(float(k) - damping) < 1e-12:
            return k
    raise KeyError(f"the study has no frequency-domain case at xi = {damping:g}")


def stored_config(stored: dict):
    """The StudyConfig a summary's ``config`` was written with (``n_modes``, not stored, at its default)."""
    from taichi_flutter.study.config import StudyConfig

    return StudyConfig(stored["model"], stored["aero"], stored["speeds"], dampings=tuple(stored["dampings"]),
                       geometries=tuple(stored["geometries"]), rayleigh_modes=tuple(stored["rayleigh_modes"]),
                       branch=stored["branch"], duration=stored["duration_s"],
                       perturbation_deg=stored["perturbation_deg"], start=stored.get("start", "perturbation"),
                       start_factor=stored.get("start_factor", 1.0), damped_speeds=stored.get("damped_speeds"),
                       amplitudes_deg=stored["amplitudes_deg"], deck_rate=stored["deck_rate_hz"],
                       mid_rate=stored["mid_rate_hz"], rho=stored["rho"], work_speed=stored["work_speed"],
                       quick=stored["quick"], reuse=True, rf_mean_angle=stored.get("rf_mean_angle"),
                       rayleigh_stiffness=stored.get("rayleigh_stiffness"))


def load_or_run(study_dir=None, quick: bool = False, *, allow_run: bool = True, any_study: bool = False,
                log=print) -> PaperStudy:
    """The paper's study in ``study_dir``: loaded when ``summary.json`` was written with
    :func:`paper_config` (``quick``) and every results file matches it, else run (``run_study(config,
    study_dir, reuse=True)``: matching batches are read back, the rest run). ``allow_run=False`` raises
    instead of running; ``any_study=True`` loads whatever study ``study_dir`` holds, with the configuration
    it was written with (a study of the ``taichi-flutter study`` command; nothing runs)."""
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.study.runner import load_rf, run_study
    from taichi_flutter.study.time_cases import batch_path, load_time_run, merge_runs

    t0 = time.perf_counter()
    study_dir = Path(study_dir or (QUICK_DIR if quick else DEFAULT_DIR))
    path = study_dir / "summary.json"
    if any_study:  # whatever study the directory holds, with its own configuration; nothing runs
        if not path.is_file():
            raise SystemExit(f"{path} is missing")
        config, allow_run = stored_config(json.loads(path.read_text())["config"]), False
    else:
        config = paper_config(quick)
    why = None
    if not path.is_file():
        why = f"{path} is missing"
    else:
        diff = config_differences(json.loads(path.read_text())["config"], config)
        if diff:
            why = f"{path} was written with another configuration ({'; '.join(diff)})"
    model = load_model(config.model_path)
    rf = load_rf(config.aero_path, log)
    runs = {}
    if why is None:
        for geom in config.geometries:
            batches = [load_time_run(batch_path(study_dir, geom, xi), model, config, geom, xi)
                       for xi in config.dampings]
            if any(b is None for b in batches):
                why = f"a results file of {geom} in {study_dir} is missing or does not match the configuration"
                break
            runs[geom] = merge_runs(batches)
    ran = why is not None
    if ran:
        if not allow_run:
            raise SystemExit(f"{why}; not running the study (--no-run)")
        log(f"{why}: running the study into {study_dir} (results files that match are reused)")
        run_study(config, study_dir)  # config.reuse: matching results files are read back
        st = load_or_run(study_dir, quick, allow_run=False, log=log)
        st.ran, st.seconds = True, time.perf_counter() - t0
        return st
    summary = json.loads(path.read_text())
    return PaperStudy(study_dir, config, summary, runs, model, rf, ran, time.perf_counter() - t0)


# ------------------------------------------------------------------------------------------------------
# the scripts' common command line and output
# ------------------------------------------------------------------------------------------------------
def parser(name: str, doc: str, *, speed: float | None = None, cases: str | None = None) -> argparse.ArgumentParser:
    """``--study-dir``, ``--out``, ``--quick``, ``--no-run``, ``--any-study`` for experiment ``name``; with
    ``speed`` also ``--speed`` (that default) and ``--damping``, with ``cases`` ``--cases`` (U:xi pairs)."""
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    if speed is not None:
        p.add_argument("--speed", type=float, default=speed, help=f"wind speed (m/s; default {speed:g})")
        p.add_argument("--damping", type=float, default=0.0, help="structural damping ratio (default 0)")
    if cases is not None:
        p.add_argument("--cases", default=cases, help=f"U:xi pairs, comma-separated (default {cases})")
    p.add_argument("--study-dir", default=None,
                   help=f"the study (default {DEFAULT_DIR.relative_to(ROOT)}, with --quick "
                        f"{QUICK_DIR.relative_to(ROOT)}); run there first if it does not hold the paper's study")
    p.add_argument("--out", default=None, help=f"output directory (default out/{name}, with --quick out/{name}_quick)")
    p.add_argument("--quick", action="store_true", help="the quick study (24, 34, 44 m/s, 120 s, xi = 0)")
    p.add_argument("--no-run", action="store_true", help="only load the study; fail if it is not there")
    p.add_argument("--any-study", action="store_true",
                   help="read whatever study --study-dir holds (any `taichi-flutter study` output), with its own "
                        "configuration; nothing runs")
    return p


def start(name: str, doc: str, argv=None, *, speed: float | None = None, cases: str | None = None,
          options: tuple = ()):
    """(args, study, out directory, t0) of a script: its command line (:func:`parser`, plus ``options``:
    (flag, add_argument keywords) pairs) parsed and the study loaded (or run)."""
    p = parser(name, doc, speed=speed, cases=cases)
    for flag, kw in options:
        p.add_argument(flag, **kw)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    st = load_or_run(args.study_dir, args.quick, allow_run=not args.no_run, any_study=args.any_study)
    out = Path(args.out or ROOT / "out" / (name + ("_quick" if args.quick else "")))
    out.mkdir(parents=True, exist_ok=True)
    return args, st, out, t0


def finish(out: Path, name: str, st: PaperStudy, payload: dict, figures: list, t0: float) -> dict:
    """Write ``out/<name>.json`` (the study it read, the figures, wall time) and print where."""
    from taichi_flutter.commands._common import write_json

    summary = {"experiment": name, "study_dir": str(st.study_dir), "study_config": st.summary["config"],
               "study_ran": st.ran, "load_s": st.seconds,
               **payload, "figures": figures,
               "wall_s": time.perf_counter() - t0}
    write_json(out / f"{name}.json", summary)
    print(f"{name}: wrote {out / (name + '.json')} and {len(figures)} figure(s) in {summary['wall_s']:.1f} s")
    for f in figures:
        print(f"  {f}")
    return summary


def pick_speed(st: PaperStudy, speed: float, damping: float = 0.0) -> float:
    """``speed`` if the study has it at ``damping``, else the nearest speed it has (with a note)."""
    run = st.runs[st.geometries[0]]
    have = run.speeds[np.abs(run.dampings - damping) < 1e-12]
    if have.size == 0:
        raise SystemExit(f"the study has no case at xi = {damping:g}")
    u = float(have[np.argmin(np.abs(have - speed))])
    if abs(u - speed) > 1e-9:
        print(f"note: no case at {speed:g} m/s, xi = {damping:g}; using {u:g} m/s")
    return u


def chosen(st: PaperStudy, args) -> tuple:
    """(speed, damping) of ``--speed``/``--damping``: the nearest speed the study has."""
    return pick_speed(st, args.speed, args.damping), args.damping


def case_list(st: PaperStudy, text: str) -> list:
    """(speed, damping) pairs of ``--cases`` ("U:xi,..."): dampings the study lacks left out (with a note),
    each speed the nearest the study has, repeats dropped."""
    out = []
    for item in text.split(","):
        u, _, xi = item.partition(":")
        xi = float(xi or 0.0)
        if not any(abs(d - xi) < 1e-12 for d in st.config.dampings):
            print(f"note: the study has no xi = {xi:g}; {item} left out")
            continue
        pair = (pick_speed(st, float(u), xi), xi)
        if pair not in out:
            out.append(pair)
    return out


def main(argv=None):
    p = parser("paper_study", __doc__)
    args = p.parse_args(argv)
    st = load_or_run(args.study_dir, args.quick, allow_run=not args.no_run, any_study=args.any_study)
    print(f"{st.study_dir}: {'ran' if st.ran else 'loaded'} in {st.seconds:.1f} s; geometries {st.geometries}")
    for geom in st.geometries:
        for e in st.time_domain[geom]:
            print(f"  {geom:18s} xi = {100 * e['damping']:.1f} % U = {e['speed']:4.0f} m/s: "
                  f"alpha {e.get('alpha_amplitude_deg', float('nan')):7.3f} deg, A_inf "
                  f"{e.get('alpha_amplitude_inf_deg', float('nan')):7.3f} deg, settled {e.get('settled')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
