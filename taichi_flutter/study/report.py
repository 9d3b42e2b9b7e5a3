"""Short Markdown report of a study: what was run, the numbers, and what they say about the paper's claims
(each statement is computed from the results, not written in advance)."""

from __future__ import annotations

import numpy as np


def _fmt(v, f="{:.3g}"):
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f.format(v)


def _interp_fd(table, U):
    pts = sorted((r["speed"], r["amplitude_deg"]) for r in table if r["stable"])
    if len(pts) < 2 or not (pts[0][0] <= U <= pts[-1][0]):
        return None
    u, a = np.array(pts).T
    return float(np.interp(U, u, a))


def claims(summary: dict) -> list[str]:
    """Plain statements comparing time and frequency domain and the two geometries, from the numbers."""
    out = []
    fd = {float(k): v["lco"] for k, v in summary["frequency_domain"].items()}
    td = summary["time_domain"]
    for xi, table in fd.items():
        for geom, cases in td.items():
            rows = []
            open_ = [c for c in cases if c["damping"] == xi and "alpha_amplitude_deg" in c and c.get("oscillating")
                     and not c.get("settled")]
            if open_:
                drift = ", ".join("%+.2f" % (100 * c["drift_per_cycle"]) for c in open_)
                where = ", ".join("%g" % c["speed"] for c in open_)
                out.append(f"xi = {100 * xi:g} %, {geom}: {len(open_)} oscillating case(s) not settled at the end of the "
                           f"run (cycle-amplitude drift {drift} % per cycle at {where} m/s): their amplitudes are "
                           "not stable amplitudes yet (a longer --duration settles them)")
            for c in cases:
                if c["damping"] != xi or "alpha_amplitude_deg" not in c or not c.get("oscillating") \
                        or not c.get("settled"):
                    continue
                a_fd = _interp_fd(table, c["speed"])
                if a_fd:
                    rows.append((c["speed"], c["alpha_amplitude_deg"], a_fd))
            if rows:
                rel = [(a - b) / b for _, a, b in rows]
                out.append(f"xi = {100 * xi:g} %, {geom}, settled cases: time-domain stable amplitude differs from the "
                           f"frequency domain by {100 * min(rel):+.2f} % to {100 * max(rel):+.2f} % over "
                           f"{rows[0][0]:g}-{rows[-1][0]:g} m/s ({len(rows)} speeds).")
    if "stress-stiffening" in td and "large-deformation" in td:
        ss = {(c["speed"], c["damping"]): c for c in td["stress-stiffening"] if "alpha_amplitude_deg" in c}
        ld = {(c["speed"], c["damping"]): c for c in td["large-deformation"] if "alpha_amplitude_deg" in c}
        both = [k for k in ss if k in ld and ss[k].get("oscillating") and ld[k].get("oscillating")]
        if both:
            lower = sum(ld[k]["alpha_amplitude_deg"] < ss[k]["alpha_amplitude_deg"] for k in both)
            out.append(f"large deformation gives a smaller torsional amplitude (last cycles of the run) than stress stiffening in "
                       f"{lower} of {len(both)} oscillating cases.")
            up = [ld[k]["h_mean_m"] for k in both]
            out.append(f"mean vertical displacement at mid-span in large deformation: {min(up):+.3g} to "
                       f"{max(up):+.3g} m (positive = uplift); stress stiffening: "
                       f"{min(ss[k]['h_mean_m'] for k in both):+.3g} to {max(ss[k]['h_mean_m'] for k in both):+.3g} m.")
    for geom, w in summary.get("work", {}).items():
        kj = lambda v: "[" + ", ".join(f"{x / 1e3:+.3g}" for x in v) + "]"  # noqa: E731
        eb = w.get("energy_balance", {})
        res = (f"; energy balance over the same periods: wind {eb['aero_work_J'] / 1e3:+.4g} kJ, damping "
               f"{eb['damping_J'] / 1e3:+.4g} kJ, energy change {eb['energy_change_J'] / 1e3:+.4g} kJ, residual "
               f"{eb['relative_error']:.2g} of the absolute works") if eb else ""
        out.append(f"{geom}, U = {w['speed']:g} m/s, aerodynamic work per cycle on the components 0..5 f0 "
                   f"(kJ, + = the wind feeds it; from the forces the solver applied): moment on torsion "
                   f"{kj(w['moment_on_alpha']['mean_work_J'])}, lift on vertical {kj(w['lift_on_h']['mean_work_J'])}, "
                   f"drag on lateral {kj(w['drag_on_p']['mean_work_J'])}; the sum over the components "
                   f"{w.get('sum_of_components_J', float('nan')) / 1e3:+.3g} kJ per cycle{res}.")
    return out


def write_report(path, summary: dict, figures: list) -> None:
    cfg = summary["config"]
    lines = [f"# Post-flutter study: {cfg['model']}", "",
             f"Aerodynamics: `{cfg['aero']}`; speeds {cfg['speeds']} m/s; structural damping "
             f"{[100 * d for d in cfg['dampings']]} %; geometries {cfg['geometries']}; {cfg['duration_s']:g} s "
             f"per case, " + (f"started in the frequency-domain LCO's flutter-branch motion (x {cfg.get('start_factor', 1):g}) "
                              f"where there is one, else " if cfg.get("start", "perturbation") == "lco" else "")
             + f"from a {cfg['perturbation_deg']:g} deg perturbation in {cfg['branch']}.", "",
             "## Frequency domain (cases 1-2)", "", "| xi (%) | critical speed (m/s) | frequency (Hz) |",
             "|---|---|---|"]
    for xi, v in summary["frequency_domain"].items():
        lines.append(f"| {100 * float(xi):g} | {_fmt(v['critical_speed'], '{:.2f}')} | "
                     f"{_fmt(v['critical_frequency'], '{:.4f}')} |")
    lines += ["", "## Time domain (cases 3-6): mid-span stable stage", "",
              "alpha amp: mean of the last cycles' amplitudes; A_inf: the LCO their envelope is heading for "
              "(fit A_inf + b exp(-t/tau), analysis.amplitude.lco_extrapolation), tau its attraction time; A_inf is "
              "shown where the record covers at least one tau.", "",
              "| geometry | xi (%) | U (m/s) | alpha amp (deg) | A_inf (deg) | tau (s) | drift (%/cycle) | h amp (m) "
              "| h mean (m) | f0 (Hz) | settled |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for geom, cases in summary["time_domain"].items():
        for c in cases:
            if c.get("unstable"):
                lines.append(f"| {geom} | {100 * c['damping']:g} | {c['speed']:g} | unstable | | | | | | | |")
                continue
            drift = c.get("drift_per_cycle")
            a_inf = c.get("alpha_amplitude_inf_deg") if c.get("extrapolation_reliable") else None
            lines.append(f"| {geom} | {100 * c['damping']:g} | {c['speed']:g} | "
                         f"{_fmt(c.get('alpha_amplitude_deg'), '{:.4g}')} | {_fmt(a_inf, '{:.4g}')} "
                         f"| {_fmt(c.get('attraction_time_s'), '{:.0f}')} | "
                         f"{_fmt(None if drift is None else 100 * drift, '{:+.3f}')} | {_fmt(c.get('h_amplitude_m'))} | "
                         f"{_fmt(c.get('h_mean_m'))} | {_fmt(c.get('frequency'), '{:.4f}')} | {c.get('settled')} |")
    lines += ["", "## What the numbers say", ""] + [f"- {s}" for s in claims(summary)]
    if summary.get("warnings"):
        lines += ["", "## Warnings", ""] + [f"- {w}" for w in summary["warnings"]]
    lines += ["", "## Figures", ""] + [f"- `{f}`" for f in figures]
    lines += ["", f"Wall time: {summary['wall_s']:.0f} s.", ""]
    with open(path, "w") as fh:
        fh.write("\n".join(lines))
