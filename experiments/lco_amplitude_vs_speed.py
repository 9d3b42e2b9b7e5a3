"""Stable torsional amplitude at mid-span against wind speed, Table 7 cases 1-6 (paper Fig. 14), on
models/paper_1650m with the shipped synthetic truss RF.

    python experiments/lco_amplitude_vs_speed.py [--study-dir out/paper_study] [--out out/lco_amplitude_vs_speed]
        [--quick] [--no-run]

What it does
------------
Reads the paper's study (``paper_study.load_or_run``: runs it only if the directory does not hold it) and
plots, per damping ratio, the frequency domain's stable LCO amplitude at x_max (cases 1-2: the full-mode
nonlinear branch of T-S-1, RF back-calculated FDs) and the time domain's stable amplitude at mid-span
(cases 3-6: mean of the last cycles' half peak-to-peak, ``analysis.amplitude.stable_amplitude``,
recomputed by ``study.postprocess.analyse_run`` from the records (``PaperStudy.time_domain``; the JSON
also gives summary.json's values, which for studies run before the repeated-sample fix differ) with
its settled flag (filled = every cycle of the window within 1 % of their mean; open = not settled) and
A_inf, the LCO amplitude its cycle envelope is heading for (``alpha_amplitude_inf_deg``: fit
``A_inf + b exp(-t/tau)``, ``analysis.amplitude.lco_extrapolation``; drawn light where the record is
shorter than one attraction time tau). The plot is ``taichi_flutter.study.figures.lco_amplitude`` (the
study command's Fig. 14).

JSON: per speed, the frequency-domain amplitudes and, per time-domain case, amplitude, A_inf, tau, record
coverage (record / tau), drift per cycle, settled, f0 and the difference to the frequency domain (%) at
the same damping; the paper's reading (agreement below ~4 deg; large deformation < stress stiffening <
frequency domain above) is left to the numbers.

Cost: reading the study, a few seconds (the study itself: ~10 min, see paper_study.py).

Output (``--out``): ``fig14_lco_amplitude.png``, ``lco_amplitude_vs_speed.json``.
"""

from __future__ import annotations

import sys

import paper_study as ps

from taichi_flutter.study import figures as fg

NAME = "lco_amplitude_vs_speed"


def table(st) -> list:
    rows = []
    fd = {float(k): {r["speed"]: r for r in v["lco"] if r["stable"]} for k, v in st.summary["frequency_domain"].items()}
    for geom in st.geometries:
        for e, stored in zip(st.time_domain[geom], st.summary["time_domain"][geom]):
            xi, U = e["damping"], e["speed"]
            a_fd = fd.get(xi, {}).get(U, {}).get("amplitude_deg")
            a = e.get("alpha_amplitude_deg")
            rows.append({"case": ps.table7_case(geom, xi), "geometry": geom, "damping": xi, "speed": U,
                         "alpha_amplitude_deg": a, "alpha_amplitude_inf_deg": e.get("alpha_amplitude_inf_deg"),
                         "attraction_time_s": e.get("attraction_time_s"),
                         "extrapolation_covered": e.get("extrapolation_covered"),
                         "drift_per_cycle": e.get("drift_per_cycle"), "settled": e.get("settled"),
                         "oscillating": e.get("oscillating"), "unstable": e.get("unstable"),
                         "frequency_hz": e.get("frequency"), "fd_amplitude_deg": a_fd,
                         "vs_fd_percent": None if a is None or not a_fd else 100.0 * (a / a_fd - 1.0),
                         "a_inf_vs_fd_percent": None if e.get("alpha_amplitude_inf_deg") is None or not a_fd
                         else 100.0 * (e["alpha_amplitude_inf_deg"] / a_fd - 1.0),
                         # as summary.json has them (the analysis of the code that ran the study)
                         "summary_alpha_amplitude_deg": stored.get("alpha_amplitude_deg"),
                         "summary_alpha_amplitude_inf_deg": stored.get("alpha_amplitude_inf_deg"),
                         "summary_frequency_hz": stored.get("frequency"), "summary_settled": stored.get("settled")})
    return rows


def main(argv=None):
    args, st, out, t0 = ps.start(NAME, __doc__, argv)
    figures: list = []
    fd_tables = {float(k): v["lco"] for k, v in st.summary["frequency_domain"].items()}
    fg.lco_amplitude(out, fd_tables, st.time_domain, figures, name="fig14_lco_amplitude.png")
    rows = table(st)
    fd_out = {f"case {ps.table7_case('frequency', float(k))} (xi = {float(k):g})":
              {"critical_speed": v["critical_speed"], "critical_frequency": v["critical_frequency"],
               "lco": [r for r in v["lco"] if r["stable"]]}
              for k, v in st.summary["frequency_domain"].items()}
    print(f"{'case':>4} {'geometry':18s} {'xi %':>5} {'U':>4} {'amp':>7} {'A_inf':>7} {'cover':>6} {'drift %':>8} "
          f"{'settled':>7} {'FD':>7} {'vs FD %':>8}")
    for r in rows:
        f = lambda v, s="{:7.3f}": "      -" if v is None else s.format(v)  # noqa: E731
        print(f"{r['case']:>4} {r['geometry']:18s} {100 * r['damping']:5.1f} {r['speed']:4.0f} "
              f"{f(r['alpha_amplitude_deg'])} {f(r['alpha_amplitude_inf_deg'])} "
              f"{f(r['extrapolation_covered'], '{:6.2f}')} "
              f"{f(None if r['drift_per_cycle'] is None else 100 * r['drift_per_cycle'], '{:+8.3f}')} "
              f"{str(r['settled']):>7} {f(r['fd_amplitude_deg'])} {f(r['vs_fd_percent'], '{:+8.2f}')}")
    ps.finish(out, NAME, st, {"frequency_domain": fd_out, "time_domain": rows,
                              "units": {"amplitude": "deg (time domain: mid-span; frequency domain: at x_max)",
                                        "drift_per_cycle": "relative change of the cycle amplitude per cycle"}},
              figures, t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
