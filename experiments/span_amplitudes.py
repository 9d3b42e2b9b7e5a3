"""Span-wise stable amplitudes at one wind speed, both geometries and the frequency domain (paper Fig. 15),
on models/paper_1650m with the shipped synthetic truss RF.

    python experiments/span_amplitudes.py [--speed 40] [--damping 0] [--study-dir out/paper_study]
        [--out out/span_amplitudes] [--quick] [--no-run]

What it does
------------
Reads the paper's study (``paper_study.load_or_run``) and, at ``--speed`` (default 40 m/s: the paper
shows 32 m/s, where its frequency-domain LCO is 8.8 deg; on this model 8.8 deg is reached at ~38 m/s and
40 m/s gives 10.1 deg, the large-amplitude regime the figure is about), plots along the deck the stable
torsional and vertical amplitude of cases 3 and 4 (stress stiffening, large deformation: per-node stable
amplitude over the same window of cycles as the mid-span, ``study.postprocess.analyse_run``) with the
frequency-domain LCO's span-wise shape at that speed (case 1: the nonlinear full-mode branch's node
amplitudes at the LCO, ``fullmode.NonlinearResult.lco[...]["span"]``). The plot is
``taichi_flutter.study.figures.span_shapes``. Where the study's summary does not store that shape
(studies before ``lco_span`` was added to it), the frequency-domain case is recomputed once (~1-2 min)
and cached in the study directory.

JSON: the arrays plotted, and per curve the mid-span value, the maximum and where it is, and the shape
correlation with the frequency-domain shape (cosine of the two span-wise amplitude vectors interpolated
on the time-domain nodes: 1 = the same shape).

Cost: a few seconds (plus the frequency-domain recomputation where needed).

Output (``--out``): ``fig15_span_amplitudes_U<speed>_xi<damping>.png``, ``span_amplitudes.json``.
"""

from __future__ import annotations

import sys

import numpy as np
import paper_study as ps

from taichi_flutter.study import figures as fg

NAME = "span_amplitudes"


def describe(x, y, ref=None) -> dict:
    y = np.asarray(y, dtype=float)
    k = int(np.nanargmax(np.abs(y)))
    d = {"mid_span": float(np.interp(0.5 * (x[0] + x[-1]), x, y)), "max": float(y[k]), "x_of_max": float(x[k])}
    if ref is not None:
        r = np.interp(x, ref[0], ref[1])
        d["shape_correlation_with_fd"] = float(np.dot(y, r) / (np.linalg.norm(y) * np.linalg.norm(r)))
        d["mid_span_vs_fd"] = d["mid_span"] / float(np.interp(0.5 * (x[0] + x[-1]), x, r))
    return d


def main(argv=None):
    args, st, out, t0 = ps.start(NAME, __doc__, argv, speed=40.0)
    U, xi = ps.chosen(st, args)
    x = st.deck_x()
    span = st.fd_lco_span(U, xi)
    fd = None if span is None else {"alpha_amp": (span["x"], span["alpha_deg"]), "h_amp": (span["x"], span["h_m"])}
    analyses = {g: st.analysis(g) for g in st.geometries if st.oscillating(g, U, xi)}
    runs = {g: st.runs[g] for g in analyses}
    figures: list = []
    payload = {"speed": U, "damping": xi, "x_m": x,
               "frequency_domain": None if span is None else
               {"x_m": span["x"], "alpha_amplitude_deg": span["alpha_deg"], "h_amplitude_m": span["h_m"],
                "alpha": describe(span["x"], span["alpha_deg"]), "h": describe(span["x"], span["h_m"])},
               "time_domain": {}}
    if not analyses:
        print(f"no oscillating time-domain case at {U:g} m/s, xi = {xi:g}")
    else:
        case = st.case(next(iter(analyses)), U, xi)
        fg.span_shapes(out, runs, analyses, case, x, fd, figures, panels=("alpha_amp", "h_amp"),
                       name=f"fig15_span_amplitudes_U{U:g}_xi{xi:g}.png")
        for g, an in analyses.items():
            c = st.case(g, U, xi)
            a, h = an["arrays"]["span_alpha_deg"][c], an["arrays"]["span_h_amp"][c]
            payload["time_domain"][g] = {
                "case": ps.table7_case(g, xi), "alpha_amplitude_deg": a, "h_amplitude_m": h,
                "alpha": describe(x, a, fd and fd["alpha_amp"]), "h": describe(x, h, fd and fd["h_amp"])}
            d = payload["time_domain"][g]
            print(f"{g:18s} alpha mid-span {d['alpha']['mid_span']:.3f} deg (max {d['alpha']['max']:.3f} at "
                  f"{d['alpha']['x_of_max']:.0f} m), h mid-span {d['h']['mid_span']:.4f} m (max {d['h']['max']:.4f} at "
                  f"{d['h']['x_of_max']:.0f} m)" + ("" if fd is None else
                  f"; vs FD: alpha x{d['alpha']['mid_span_vs_fd']:.3f} "
                  f"(shape corr {d['alpha']['shape_correlation_with_fd']:.4f}),"
                  f" h x{d['h']['mid_span_vs_fd']:.3f} (shape corr {d['h']['shape_correlation_with_fd']:.4f})"))
    if span is not None:
        d = payload["frequency_domain"]
        print(f"{'frequency domain':18s} alpha mid-span {d['alpha']['mid_span']:.3f} deg "
              f"(max {d['alpha']['max']:.3f}), "
              f"h mid-span {d['h']['mid_span']:.4f} m (max {d['h']['max']:.4f} at {d['h']['x_of_max']:.0f} m)")
    ps.finish(out, NAME, st, payload, figures, t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
