"""Time-frequency spectra (STFT) of the mid-span torsion and vertical motion, both geometries (paper
Figs. 20-24), on models/paper_1650m with the shipped synthetic truss RF.

    python experiments/spectra.py [--cases 28:0,40:0] [--study-dir out/paper_study] [--out out/spectra]
        [--quick] [--no-run]

What it does
------------
Reads the paper's study (``paper_study.load_or_run``) and, for each ``U:xi`` of ``--cases`` (default 28
and 40 m/s undamped: the paper's Figs. 20-21 are at 28 m/s, 23-24 at 32 m/s, its ~8.8 deg regime, which
is 40 m/s on this model), computes the amplitude-scaled STFT of the mid-span alpha and h of each
geometry (``study.postprocess.spectrogram`` -> ``analysis.spectra.stft_amplitude``: Hann window of 12
fundamental cycles, 87.5 % overlap, x4 zero padding; a sinusoid reads its amplitude, the mean shows at
0 Hz) and plots them up to 6 f0 (``taichi_flutter.study.figures.spectrograms``, the study command's
figure), plus the harmonic tracks read from the spectrogram (``analysis.spectra.harmonic_tracks``:
amplitude at 0, f0, ..., 5 f0 against time), which show the super-harmonics the paper discusses (3 f0 in
torsion; 2-4 f0 in vertical with large deformation) as numbers.

JSON: STFT parameters, and per case, geometry and DOF the harmonic tracks (frame times, amplitude per
order) and their values in the last frame, also relative to the fundamental.

Cost: a few seconds.

Output (``--out``): ``spectrograms_U<U>_xi<xi>.png``, ``harmonic_tracks_U<U>_xi<xi>.png``, ``spectra.json``.
"""

from __future__ import annotations

import sys

import numpy as np
import paper_study as ps

from taichi_flutter.study import figures as fg

NAME = "spectra"
ORDERS = (0, 1, 2, 3, 4, 5)
ORDER_MARK = {1: "", 2: "o", 3: "s", 4: "^", 5: "x"}
DOFS = (("alpha", "torsion (deg)", 180.0 / np.pi), ("h", "vertical (m)", 1.0))


def plot_tracks(out, title, tracks, name, written):
    plt = fg._plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for (dof, label, scale), ax in zip(DOFS, axes):
        for g, tr in tracks.items():
            color = fg.STYLE.get(g, ("k", "x"))[0]
            for k, order in enumerate(ORDERS):
                if order == 0:
                    continue
                ax.semilogy(tr["t_s"], scale * np.abs(tr[dof][k]), color=color, lw=0.9, marker=ORDER_MARK[order],
                            ms=3, markevery=max(1, len(tr["t_s"]) // 12), label=f"{g}, {order} f0")
        ax.set_title(f"{label}: harmonic tracks", fontsize=9)
        ax.set_xlabel("t (s, frame centre)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=5, ncol=2)
    fig.suptitle(title, fontsize=10)
    fg._save(fig, out / name, written)


def main(argv=None):
    args, st, out, t0 = ps.start(NAME, __doc__, argv, cases="28:0,40:0")
    from taichi_flutter.analysis.spectra import harmonic_tracks
    from taichi_flutter.study.postprocess import spectrogram

    figures, cases = [], []
    for U, xi in ps.case_list(st, args.cases):
        specs, tracks, entry = {}, {}, {"speed": U, "damping": xi, "geometries": {}}
        for g in st.geometries:
            if not st.oscillating(g, U, xi):
                print(f"U = {U:g} m/s, xi = {xi:g}, {g}: not oscillating, no spectrum")
                continue
            f0 = st.entry(g, U, xi)["frequency"]
            sa, sh = spectrogram(st.runs[g], st.case(g, U, xi), f0)
            specs[g] = (sa, sh, f0)
            (aa, _), (ah, _) = harmonic_tracks(sa, f0, ORDERS), harmonic_tracks(sh, f0, ORDERS)
            tracks[g] = {"t_s": sa.t, "alpha": aa, "h": ah}
            last = {"alpha_deg": np.rad2deg(aa[:, -1]), "h_m": ah[:, -1]}
            entry["geometries"][g] = {
                "case": ps.table7_case(g, xi), "f0_hz": f0, "stft": {k: v for k, v in sa.params.items()},
                "frame_t_s": sa.t, "alpha_tracks_deg": np.rad2deg(aa), "h_tracks_m": ah, "last_frame": last,
                "last_frame_relative_to_f0": {k: np.abs(v) / abs(v[1]) for k, v in last.items()}}
            rel = entry["geometries"][g]["last_frame_relative_to_f0"]
            print(f"U = {U:g} m/s, xi = {100 * xi:g} %, {g:18s} f0 = {f0:.4f} Hz; last frame, relative to f0 "
                  f"(orders 2..5): alpha " + " ".join(f"{v:.2e}" for v in rel["alpha_deg"][2:])
                  + ", h " + " ".join(f"{v:.2e}" for v in rel["h_m"][2:]))
        if specs:
            tag = f"U{U:g}_xi{xi:g}"
            fg.spectrograms(out, specs, figures, name=f"spectrograms_{tag}.png",
                            title=f"mid-span STFT amplitude, U = {U:g} m/s, xi = {100 * xi:g} %")
            plot_tracks(out, f"harmonic amplitudes from the STFT, mid-span, U = {U:g} m/s, xi = {100 * xi:g} %",
                        tracks, f"harmonic_tracks_{tag}.png", figures)
        cases.append(entry)
    ps.finish(out, NAME, st, {"orders": ORDERS, "cases": cases}, figures, t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
