"""What makes large deformation matter: the large-deformation minus stress-stiffening (LD - SS) difference of
the stable mid-span torsional amplitude, the mean mid-span uplift and the 2 f0 / 3 f0 components at 32-40
m/s (xi = 0; the damping variants at 0.3 %), as one modelling choice at a time is changed from the shipped
paper_1650m model (issue 13).

    python experiments/geometric_nonlinearity_sensitivity.py [--variants baseline,hangers_tc]
        [--speeds 32:40:2] [--duration 150] [--out out/geometric_nonlinearity_sensitivity] [--quick] [--no-run]

What it does
------------
For each variant (``VARIANTS``) it writes the variant's model into ``OUT/<variant>/model.toml`` and runs the
study's own pipeline on it (:func:`taichi_flutter.study.runner.run_study`: the frequency-domain LCO first,
then one explicit batch per geometry with every speed as a case, each speed started in the frequency-domain
LCO's flutter-branch motion, as the paper study does; ``reuse``: a variant whose results files match is
read back, not rerun). Then, per speed, the time-domain entries of
:func:`taichi_flutter.study.postprocess.analyse_run` (stable amplitude over the last cycles, the settled
flag and drift per cycle, A_inf and the attraction time, the mid-span mean and the harmonic components
0..5 f0) of both geometries and their LD - SS differences.

Variants (one choice changed at a time):

* ``baseline`` -- the shipped model (hangers tension-only, polar mass on the spine, no static wind load);
* ``hangers_tc`` -- every hanger tension-compression (:func:`taichi_flutter.bridge.variants.with_hanger_tension_only`):
  a slack hanger pushes instead of going slack; this variant tells whether the tension-only law is what
  drives LD away from SS (docs/results.md: it was not; and the LD growth above ~11 deg it was first meant to
  explain was the old LD integrator's energy error, gone since 2026-12-23);
* ``static_wind_+3``, ``static_wind_-3`` -- a per-speed static wind load (:mod:`taichi_flutter.time.static_wind`,
  added beside the self-excited forces through ``run_explicit(extra_plugins=...)``) at a +-3 deg mean angle of
  attack: the shipped synthetic data have no static coefficients, so C_L = 2 pi a and C_M = pi/2 a (the RF
  file's quasi-steady slopes, Eq. 37's constant-term limit) and C_D = 0 (no drag data); at 0 deg the load is
  zero. Nose-up (+) lifts the deck and unloads the hangers, nose-down loads them;
* ``polar_anchors`` -- the girder's polar mass carried by translational masses at the hanger anchor points
  (bridge builder ``deck.polar_mass_at = "anchors"``, rebuilt from ``bridge.toml``; same total and polar mass,
  same small-amplitude modes);
* ``spine_yaw_inertia`` -- the baseline (polar mass on the spine) plus, at each spine node, the inertia about y
  and z that the ``polar_anchors`` variant's anchor masses carry about it
  (:func:`taichi_flutter.bridge.variants.with_cluster_bending_inertia`; on paper_1650m, whose anchors lie at
  the spine's level, yaw inertia m y^2 only): whether that yaw inertia is what makes ``polar_anchors``
  differ in large deformation (the rigid cluster's body-frame inertia turns with the twist, so the yaw
  inertia enters the rotation about the deck's vertical-bending axis as sin^2 of the twist);
* ``rf_mean_excluded`` -- the RF constant terms (the stiffness term ``Ka x``, whose limit is the quasi-
  steady static load of Eqs. 35-37) act on the twist about the tracker's running mean instead of on the
  total twist (``wind.mean_angle = "excluded"``): the self-excited forces have no mean part, so the mean
  twist the motion produces gets no aerodynamic stiffness;
* ``damped_0.3`` -- the baseline at xi = 0.3 % (the paper's cases 5-6; the reference of the next one);
* ``damped_0.3_initial_tangent`` -- the same with the Rayleigh stiffness term on the initial (dead-load)
  tangent, ``beta K_0 v``, instead of the current one (``rayleigh_stiffness = "initial"``; large
  deformation only: stress stiffening has one tangent, so its rows equal ``damped_0.3``'s).

Settling: every speed starts in its frequency-domain LCO, so the run only has to move from there to its
own LCO; each row carries the settled flag (the last cycles' amplitudes within 1 %), the drift per cycle
and A_inf with the record's coverage of the attraction time, and the markdown table marks unsettled rows.

``--quick``: models/small_suspension, 95 and 105 m/s, 30 s (a smoke run for the tests, ~2-4 min per variant);
its numbers are not the paper bridge's.

Cost (paper_1650m, 5 speeds): per variant ~1 min frequency domain + 2 batches (two at a time; the
static-wind variants in this process, one after another). With ``--duration 200`` (the table in
docs/results.md) the five took 59 min on the 2-core Intel Xeon at 2.6 GHz (2026-12-23, warm cache for
the study's kernels, partly beside other jobs), most of it the static-wind variants' 400 s and their
cold compiles; the default 150 s takes about three quarters of that. On the 2-core AMD EPYC (4-lane
kernels, 2026-12-25), 36-40 m/s, 200 s: a xi = 0 variant 2.5-4.5 min, a damped one 5.5-6 min (with a cold
compile of its LD kernel), beside the test suite. A variant whose results match is read back (its
frequency domain still runs: ~20-60 s); ``--no-run`` only reads them (seconds).

Output (``--out``): ``geometric_nonlinearity_sensitivity.json`` and ``.md`` (the table),
``geometric_nonlinearity_sensitivity.png``, and per variant its study directory.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "experiments"))

import paper_study as ps  # noqa: E402

NAME = "geometric_nonlinearity_sensitivity"
SMALL_MODEL = ROOT / "models" / "small_suspension" / "model.toml"
GEOMS = ("stress-stiffening", "large-deformation")


@dataclass(frozen=True)
class Variant:
    name: str
    description: str
    hangers_tension_only: bool = True
    static_wind_angle_deg: float | None = None  # mean angle of attack of the static wind load (None: no load)
    polar_mass_at: str = "spine"  # the bridge builder's deck.polar_mass_at
    anchor_yaw_inertia: bool = False  # + the "anchors" clusters' inertia about y, z at the spine nodes
    duration_factor: float = 1.0  # x --duration (the static wind's step load needs a longer settling)
    damping: float = 0.0  # structural damping ratio of the Rayleigh modes
    rf_mean_angle: str | None = None  # the batches' wind.mean_angle (None: "included")
    rayleigh_stiffness: str | None = None  # the damped batches' rayleigh_stiffness (None: "committed")


VARIANTS = {
    "baseline": Variant("baseline", "shipped model: hangers tension-only, no static wind load"),
    "hangers_tc": Variant("hangers_tc", "hangers tension-compression", hangers_tension_only=False),
    "static_wind_+3": Variant("static_wind_+3", "static wind load at a +3 deg (nose-up) mean angle: C_L = 2 pi a, "
                              "C_M = pi/2 a (the data's quasi-steady slopes), C_D = 0", static_wind_angle_deg=3.0,
                              duration_factor=2.0),
    "static_wind_-3": Variant("static_wind_-3", "static wind load at a -3 deg (nose-down) mean angle",
                              static_wind_angle_deg=-3.0, duration_factor=2.0),
    "polar_anchors": Variant("polar_anchors", "girder polar mass as translational masses at the hanger anchor points "
                             "(bridge builder deck.polar_mass_at = \"anchors\"; rebuilt from bridge.toml)",
                             polar_mass_at="anchors"),
    "spine_yaw_inertia": Variant("spine_yaw_inertia", "baseline plus, at the spine nodes, the yaw (and pitch) "
                                 "inertia of polar_anchors' anchor masses", anchor_yaw_inertia=True),
    "rf_mean_excluded": Variant("rf_mean_excluded", "RF stiffness term (constant terms, Eq. 37) on the twist about "
                                "its mean over the last whole cycle, not on the total twist", rf_mean_angle="excluded"),
    "damped_0.3": Variant("damped_0.3", "baseline at xi = 0.3 % (Rayleigh stiffness term on the current tangent)",
                          damping=0.003),
    "damped_0.3_initial_tangent": Variant("damped_0.3_initial_tangent", "xi = 0.3 %, Rayleigh stiffness term on "
                                          "the initial (dead-load) tangent", damping=0.003,
                                          rayleigh_stiffness="initial"),
}


def variant_model(base_model_path: Path, variant: Variant, outdir: Path) -> Path:
    """The variant's model file: the shipped one for the baseline, else written to ``outdir/model.toml`` (the
    polar-mass variant rebuilt by the bridge builder from the ``bridge.toml`` beside the model)."""
    from dataclasses import replace

    from taichi_flutter.bridge.variants import with_hanger_tension_only
    from taichi_flutter.model.toml_io import load_model, save_model

    if variant.hangers_tension_only and variant.polar_mass_at == "spine" and not variant.anchor_yaw_inertia:
        return base_model_path
    outdir.mkdir(parents=True, exist_ok=True)
    path = outdir / "model.toml"

    def rebuilt(at):
        from taichi_flutter.bridge.builder import build_bridge
        from taichi_flutter.bridge.params import load_bridge_params

        params = load_bridge_params(base_model_path.parent / "bridge.toml")
        return build_bridge(replace(params, polar_mass_at=at))[0]

    model = rebuilt(variant.polar_mass_at) if variant.polar_mass_at != "spine" else load_model(base_model_path)
    if variant.anchor_yaw_inertia:
        from taichi_flutter.bridge.variants import with_cluster_bending_inertia

        model = with_cluster_bending_inertia(model, rebuilt("anchors"))
    save_model(with_hanger_tension_only(model, variant.hangers_tension_only), path)
    return path


def run_variant(variant: Variant, model_path: Path, speeds, duration: float, outdir: Path, n_modes: int | None,
                allow_run: bool = True):
    """The study (xi = 0, both geometries, LCO starts) of one variant in ``outdir`` (reused when it matches):
    ({geometry: per-case entries of ``analyse_run``}, wall s). ``allow_run=False``: only read the results
    files ``outdir`` holds (model, aerodynamics, speeds, duration and start checked; no frequency domain)."""
    from taichi_flutter.study.config import StudyConfig
    from taichi_flutter.study.runner import run_study

    kw = {} if n_modes is None else {"n_modes": n_modes}
    path = variant_model(model_path, variant, outdir) if allow_run else (
        outdir / "model.toml" if (outdir / "model.toml").is_file() else model_path)
    config = StudyConfig(str(path), str(ps.RF), np.asarray(speeds, float),
                         dampings=(variant.damping,), duration=duration * variant.duration_factor, start="lco",
                         reuse=True, rf_mean_angle=variant.rf_mean_angle,
                         rayleigh_stiffness=variant.rayleigh_stiffness, **kw)
    t0 = time.perf_counter()
    if not allow_run:
        return read_variant(config, outdir), time.perf_counter() - t0
    if variant.static_wind_angle_deg is not None:
        entries = run_static_wind(config, variant.static_wind_angle_deg, outdir)
        return entries, time.perf_counter() - t0
    run_study(config, outdir, progress=False)
    study = ps.load_or_run(outdir, any_study=True, log=lambda s: None)
    return study.time_domain, time.perf_counter() - t0


def read_variant(config, outdir: Path) -> dict:
    """{geometry: per-case entries} of the results files a variant's directory holds (``--no-run``)."""
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.study.postprocess import analyse_run
    from taichi_flutter.study.runner import load_rf
    from taichi_flutter.study.time_cases import batch_path, load_time_run

    model, rf = load_model(config.model_path), load_rf(config.aero_path, lambda s: None)
    out = {}
    xi = config.dampings[0]
    for geom in GEOMS:
        run = load_time_run(batch_path(outdir, geom, xi), model, config, geom, xi)
        if run is None:
            raise SystemExit(f"{batch_path(outdir, geom, xi)} is missing or was run with other settings; "
                             f"not running it (--no-run)")
        out[geom] = analyse_run(run, config, rf)["cases"]
    return out


def run_static_wind(config, angle_deg: float, outdir: Path) -> dict:
    """The study's batches (same frequency-domain LCO starts, same specs) with a per-speed static wind load
    (:func:`taichi_flutter.time.static_wind.static_wind_load`) added to the self-excited forces:
    C_L = dC_L/dalpha a, C_M = dC_M/dalpha a at the mean angle a (the RF file's quasi-steady slopes; the
    shipped data have no static coefficients, so C_L = C_M = 0 at 0 deg), C_D = 0 (no drag data). The load is
    applied at t = 0 on top of the LCO start (a step: the mean deformation it causes is part of the transient
    the settling check sees; hence twice the duration). A results file is reused when ``static_wind.json``
    beside it names the same load and the spec matches; a shorter finished run of the same load is extended
    from its checkpoint (``run_explicit(resume=True)``)."""
    import json

    from taichi_flutter.commands._common import write_json
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.runs.batch import prepare
    from taichi_flutter.runs.explicit_driver import checkpoint_spec_sha256, run_explicit
    from taichi_flutter.study.frequency_cases import frequency_cases
    from taichi_flutter.study.postprocess import analyse_run
    from taichi_flutter.study.runner import load_rf, rf_file
    from taichi_flutter.study.time_cases import batch_path, load_time_run, plan_batch
    from taichi_flutter.time.static_wind import static_wind_load

    outdir.mkdir(parents=True, exist_ok=True)
    model = load_model(config.model_path)
    rf = load_rf(config.aero_path, lambda s: None)
    dCL, dCM = rf.static_slopes()
    if dCL is None or dCM is None:
        raise SystemExit(f"{config.aero_path}: no quasi-steady slopes dCL_dalpha, dCM_dalpha in [meta]")
    a = np.deg2rad(angle_deg)
    coeffs = {"C_D": 0.0, "C_L": float(dCL * a), "C_M": float(dCM * a), "mean_angle_deg": float(angle_deg)}
    rf_path = rf_file(config.aero_path, rf, outdir)
    B = float(model.metadata["bridge"]["deck_width"])
    fd = frequency_cases(model, rf, config, B)
    marker = outdir / "static_wind.json"
    same = marker.is_file() and json.loads(marker.read_text()) == coeffs
    entries = {}
    for geom in GEOMS:
        plan = plan_batch(model, rf_path, config, geom, fd, 0.0, outdir)
        path = batch_path(outdir, geom, 0.0)
        run = load_time_run(path, model, config, geom, 0.0, spec=plan.spec) if same else None
        if run is None:
            resume = same and checkpoint_spec_sha256(path) is not None
            batch = prepare(plan.spec)
            load = static_wind_load(model, batch.speeds(), coeffs["C_D"], coeffs["C_L"], coeffs["C_M"], B,
                                    rho=config.rho, reference_u=batch.initial.u)
            print(f"  {geom}: static wind C_L = {coeffs['C_L']:.4f}, C_M = {coeffs['C_M']:.4f} at {angle_deg:g} deg",
                  flush=True)
            run_explicit(batch, path, resume=resume, progress=False, extra_plugins=(load,), log=print,
                         attrs={"static_wind_json": json.dumps(coeffs)})
            run = load_time_run(path, model, config, geom, 0.0, spec=plan.spec)
        entries[geom] = analyse_run(run, config, rf)["cases"]
    write_json(marker, coeffs)
    return entries


def _entry_numbers(e: dict) -> dict:
    """The numbers of one case the table compares (None where the case does not oscillate)."""
    if not e or not e.get("oscillating") or e.get("unstable"):
        return {"oscillating": bool(e and e.get("oscillating")), "unstable": bool(e and e.get("unstable"))}
    ah, hh = e.get("alpha_harmonics") or {}, e.get("h_harmonics") or {}
    amp_a, amp_h = ah.get("amplitude"), hh.get("amplitude")
    return {"oscillating": True, "unstable": False, "alpha_amplitude_deg": e["alpha_amplitude_deg"],
            "alpha_amplitude_inf_deg": e.get("alpha_amplitude_inf_deg"), "attraction_time_s": e.get("attraction_time_s"),
            "extrapolation_covered": e.get("extrapolation_covered"), "settled": bool(e.get("settled")),
            "drift_per_cycle": e.get("drift_per_cycle"), "h_mean_m": e["h_mean_m"], "alpha_mean_deg": e.get("alpha_mean_deg"),
            "frequency_hz": e.get("frequency"),
            "alpha_2f0_deg": None if amp_a is None else float(np.rad2deg(abs(amp_a[2]))),
            "alpha_3f0_deg": None if amp_a is None else float(np.rad2deg(abs(amp_a[3]))),
            "h_2f0_m": None if amp_h is None else float(abs(amp_h[2])),
            "h_3f0_m": None if amp_h is None else float(abs(amp_h[3]))}


DIFF_KEYS = ("alpha_amplitude_deg", "h_mean_m", "alpha_2f0_deg", "alpha_3f0_deg", "h_2f0_m", "h_3f0_m")


def variant_rows(td: dict, variant: Variant) -> list:
    """Per speed: SS and LD numbers (``td``: {geometry: per-case entries}) and LD - SS of ``DIFF_KEYS``."""
    rows = []
    for k, e_ss in enumerate(td[GEOMS[0]]):
        U = e_ss["speed"]
        per = {g: _entry_numbers(td[g][k]) for g in GEOMS}
        ss, ld = per[GEOMS[0]], per[GEOMS[1]]
        diff = {k: (ld[k] - ss[k]) if ss.get(k) is not None and ld.get(k) is not None else None for k in DIFF_KEYS}
        rel = (100.0 * diff["alpha_amplitude_deg"] / ss["alpha_amplitude_deg"]
               if diff["alpha_amplitude_deg"] is not None and ss["alpha_amplitude_deg"] else None)
        rows.append({"variant": variant.name, "damping": variant.damping, "speed": float(U),
                     "stress_stiffening": ss, "large_deformation": ld,
                     "ld_minus_ss": diff, "ld_minus_ss_amplitude_percent": rel,
                     "both_settled": bool(ss.get("settled") and ld.get("settled"))})
    return rows


def markdown(rows: list, variants: dict) -> str:
    f = lambda v, s="{:.4g}": "-" if v is None else s.format(v)  # noqa: E731
    out = ["# LD - SS per modelling choice (mid-span; xi = 0 unless the variant says)", "",
           "alpha: stable torsional amplitude (deg); h mean: mean vertical displacement (m, + up); "
           "2f0, 3f0: harmonic components of the torsion (deg). `*`: a geometry not settled (last cycles not "
           "within 1 %; its A_inf is in the JSON).", "",
           "| variant | U (m/s) | alpha SS | alpha LD | LD A_inf | LD-SS (deg) | LD-SS (%) | h mean SS | h mean LD | "
           "alpha 2f0 SS | alpha 2f0 LD | alpha 3f0 SS | alpha 3f0 LD | settled |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ss, ld, d = r["stress_stiffening"], r["large_deformation"], r["ld_minus_ss"]
        out.append(f"| {r['variant']} | {r['speed']:g} | {f(ss.get('alpha_amplitude_deg'))} | "
                   f"{f(ld.get('alpha_amplitude_deg'))} | {f(ld.get('alpha_amplitude_inf_deg'))} | "
                   f"{f(d['alpha_amplitude_deg'], '{:+.4g}')} | "
                   f"{f(r['ld_minus_ss_amplitude_percent'], '{:+.3g}')} | {f(ss.get('h_mean_m'))} | "
                   f"{f(ld.get('h_mean_m'))} | {f(ss.get('alpha_2f0_deg'))} | {f(ld.get('alpha_2f0_deg'))} | "
                   f"{f(ss.get('alpha_3f0_deg'))} | {f(ld.get('alpha_3f0_deg'))} | "
                   f"{'yes' if r['both_settled'] else '*'} |")
    out += ["", "Variants:", ""] + [f"- `{v.name}`: {v.description}" for v in variants.values()]
    return "\n".join(out) + "\n"


def plot(out: Path, rows: list, variants: dict, written: list):
    """LD - SS of the amplitude (%) per variant; the mean uplift and the 2 f0 / 3 f0 torsion components of both
    geometries (SS dashed, LD solid); open markers: a geometry not settled."""
    from taichi_flutter.study import figures as fg

    plt = fg._plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, v in enumerate(variants.values()):
        c = colors[k % len(colors)]
        rs = [r for r in rows if r["variant"] == v.name]
        pts = [(r["speed"], r["ld_minus_ss_amplitude_percent"], r["both_settled"]) for r in rs
               if r["ld_minus_ss_amplitude_percent"] is not None]
        axes[0, 0].plot([p[0] for p in pts], [p[1] for p in pts], "-", color=c, lw=1.0, label=v.name)
        for u, y, settled in pts:
            axes[0, 0].plot(u, y, "o", color=c, ms=4, mfc=c if settled else "none")
        for ax, key in ((axes[0, 1], "h_mean_m"), (axes[1, 0], "alpha_2f0_deg"), (axes[1, 1], "alpha_3f0_deg")):
            for g, ls, mk in (("stress_stiffening", "--", "s"), ("large_deformation", "-", "o")):
                pts = [(r["speed"], r[g].get(key), r[g].get("settled")) for r in rs if r[g].get(key) is not None]
                ax.plot([p[0] for p in pts], [p[1] for p in pts], ls, color=c, lw=1.0,
                        label=f"{v.name}, {g.replace('_', ' ')}")
                for u, y, settled in pts:
                    ax.plot(u, y, mk, color=c, ms=4, mfc=c if settled else "none")
    labels = ("LD - SS stable alpha amplitude (%)", "mean h at mid-span (m, + up)", "alpha 2 f0 component (deg)",
              "alpha 3 f0 component (deg)")
    for ax, label in zip(axes.flat, labels):
        ax.set_xlabel("U (m/s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0, 0].axhline(0.0, color="k", lw=0.6)
    axes[0, 0].legend(fontsize=7)
    axes[0, 1].legend(fontsize=5, ncol=2)
    fig.suptitle("paper_1650m, LCO starts (xi = 0 unless the variant says): large deformation vs stress "
                 "stiffening per modelling choice (SS dashed, LD solid; open = not settled)", fontsize=9)
    fg._save(fig, out / f"{NAME}.png", written)


def main(argv=None):
    from taichi_flutter.runs.ranges import parse_range

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated, of {', '.join(VARIANTS)}")
    p.add_argument("--speeds", default=None, help="wind speeds start:stop:step (m/s; default 32:40:2)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time per case (s; default 150; the static-wind variants twice that)")
    p.add_argument("--out", default=None, help=f"output directory (default out/{NAME}, with --quick out/{NAME}_quick)")
    p.add_argument("--quick", action="store_true", help="small_suspension, 2 speeds, 30 s: a smoke run")
    p.add_argument("--no-run", action="store_true", help="only read the variants' results files; run nothing")
    args = p.parse_args(argv)
    from taichi_flutter.errors import UserError

    t0 = time.perf_counter()
    names = [s.strip() for s in args.variants.split(",") if s.strip()]
    bad = [n for n in names if n not in VARIANTS]
    if bad or not names:
        raise UserError(f"--variants {args.variants!r}: unknown {', '.join(bad) or '(none given)'}; "
                         f"use {', '.join(VARIANTS)}")
    variants = {n: VARIANTS[n] for n in names}
    if args.quick:
        model_path, speeds_text, duration, n_modes = SMALL_MODEL, args.speeds or "95:105:10", args.duration or 30.0, 50
    else:
        model_path, speeds_text, duration, n_modes = ps.MODEL, args.speeds or "32:40:2", args.duration or 150.0, None
    speeds = parse_range(speeds_text, "--speeds")
    if not duration > 0:
        raise UserError(f"--duration {duration!r}: must be positive")
    out = Path(args.out or ROOT / "out" / (NAME + ("_quick" if args.quick else "")))
    out.mkdir(parents=True, exist_ok=True)
    rows, walls = [], {}
    for v in variants.values():
        vdir = out / v.name
        print(f"{NAME}: variant {v.name} ({v.description}) into {vdir}", flush=True)
        td, walls[v.name] = run_variant(v, model_path, speeds, duration, vdir, n_modes, allow_run=not args.no_run)
        rows += variant_rows(td, v)
    figures: list = []
    plot(out, rows, variants, figures)
    (out / f"{NAME}.md").write_text(markdown(rows, variants))
    from taichi_flutter.commands._common import write_json

    write_json(out / f"{NAME}.json", {
        "experiment": NAME, "model": str(model_path), "rf": str(ps.RF), "speeds": list(map(float, speeds)),
        "duration_s": duration, "start": "lco",
        "variants": {k: {"description": v.description, "hangers_tension_only": v.hangers_tension_only,
                         "static_wind_angle_deg": v.static_wind_angle_deg, "polar_mass_at": v.polar_mass_at,
                         "anchor_yaw_inertia": v.anchor_yaw_inertia, "damping": v.damping,
                         "rf_mean_angle": v.rf_mean_angle or "included",
                         "rayleigh_stiffness": v.rayleigh_stiffness or "committed",
                         "duration_s": duration * v.duration_factor, "wall_s": walls[k]}
                     for k, v in variants.items()},
        "rows": rows, "figures": figures, "wall_s": time.perf_counter() - t0,
        "units": {"alpha": "deg", "h": "m (+ up)", "drift_per_cycle": "relative change of the cycle amplitude"}})
    print(markdown(rows, variants))
    print(f"{NAME}: wrote {out / (NAME + '.json')}, .md and {len(figures)} figure(s) in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    from taichi_flutter.errors import UserError

    try:
        sys.exit(main())
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
