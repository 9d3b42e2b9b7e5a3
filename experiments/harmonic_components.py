"""Harmonic components 0, f0, ..., 5 f0 of the torsion and vertical motion at mid-span and their span-wise
shapes, with the reconstruction error of their sum (paper Eqs. 38-39, Figs. 27-29), on models/paper_1650m
with the shipped synthetic truss RF.

    python experiments/harmonic_components.py [--speed 40] [--damping 0] [--study-dir out/paper_study]
        [--out out/harmonic_components] [--quick] [--no-run]

What it does
------------
Reads the paper's study (``paper_study.load_or_run``) and, at ``--speed`` (default 40 m/s: the paper's
32 m/s case 4 has an 8.8 deg frequency-domain LCO; this model reaches that at ~38 m/s, 10.1 deg at 40),
for each geometry splits the mid-span alpha and h into components at 0 (the non-oscillatory part), f0,
2 f0, ..., 5 f0 by zero-phase band-pass filtering (``analysis.harmonics.harmonic_components``: bands
+-0.5 f0, Butterworth order 6, 5 fundamental cycles trimmed at each end; f0 = the case's fundamental),
averaged over the case's stable-stage window, and does the same at every deck node (the deck recorder,
>= 12 samples per cycle) for the span-wise shape of each component
(``analysis.harmonics.component_shapes``: complex amplitude by demodulation over the last whole cycles of
the valid interior, signed relative to the mid-span node's phase, the curves of Figs. 27c, 28c).

* ``fig27_torsion_components_U<U>_xi<xi>.png`` / ``fig28_vertical_components_...png``: per order, the
  mid-span component over the last cycles and its span-wise signed shape, both geometries;
* ``fig29_reconstruction_...png``: mid-span history against the sum of its components, with the
  reconstruction error rms(x - sum) / rms(x) over the stable window.

JSON: per geometry and DOF the mid-span amplitudes per order (also relative to f0), the reconstruction
error at mid-span and its largest value along the span, and each component's span-wise shape (signed
amplitude per node, the node and value of its largest amplitude).

Cost: a few seconds.

Output (``--out``): the three PNGs and ``harmonic_components.json``.
"""

from __future__ import annotations

import sys

import numpy as np
import paper_study as ps

from taichi_flutter.study import figures as fg

NAME = "harmonic_components"
DOFS = {"alpha": ("torsion alpha", "deg", 180.0 / np.pi), "h": ("vertical h", "m", 1.0)}
SHOW_CYCLES = 6  # fundamental cycles of history shown


def decompose(run, case: int, entry: dict) -> dict:
    """Mid-span and span-wise decomposition of alpha and h of one case (study.postprocess.ORDERS)."""
    from taichi_flutter.analysis.harmonics import component_shapes, harmonic_components
    from taichi_flutter.study.postprocess import ALPHA, H, ORDERS

    f0, win = entry["frequency"], tuple(entry["window_s"])
    fs_mid = 1.0 / (run.t_mid[1] - run.t_mid[0])
    fs_deck = 1.0 / (run.t_deck[1] - run.t_deck[0])
    i_mid = int(np.flatnonzero(run.deck_nodes == run.mid_node)[0])
    out = {}
    for dof, m in (("alpha", ALPHA), ("h", H)):
        hc = harmonic_components(run.mid[case, :, m], fs_mid, f0, ORDERS, window=win)
        hd = harmonic_components(run.deck[case, :, :, m], fs_deck, f0, ORDERS, axis=0, window=win)
        valid_cycles = int(np.floor(hd.valid.sum() / fs_deck * f0)) - 1
        sh = component_shapes(hd, n_cycles=max(1, min(entry["n_cycles"], valid_cycles)), reference=i_mid)
        out[dof] = {"mid": hc, "deck": hd, "shapes": sh, "fs_mid": fs_mid, "t": run.t_mid, "x": run.mid[case, :, m]}
    return out


def plot_components(out, dec, x_deck, dof, U, xi, name, written):
    plt = fg._plt()
    label, unit, scale = DOFS[dof]
    orders = next(iter(dec.values()))[dof]["mid"].orders
    fig, axes = plt.subplots(len(orders), 2, figsize=(12, 1.8 * len(orders) + 0.8), squeeze=False)
    for g, d in dec.items():
        color = fg.STYLE.get(g, ("k", "x"))[0]
        hc, sh, t = d[dof]["mid"], d[dof]["shapes"], d[dof]["t"]
        t1 = t[hc.valid][-1]
        sel = (t >= t1 - SHOW_CYCLES / hc.f0) & (t <= t1)
        for k, order in enumerate(orders):
            axes[k, 0].plot(t[sel], scale * hc.components[k][sel], color=color, lw=0.8,
                            label=f"{g}: {scale * hc.amplitude[k]:.3g} {unit}")
            axes[k, 1].plot(x_deck, scale * sh.signed[k], color=color, lw=0.9, label=g)
    for k, order in enumerate(orders):
        name_k = "non-oscillatory part (0)" if order == 0 else f"{order} f0"
        axes[k, 0].set_ylabel(f"{name_k}\n({unit})", fontsize=8)
        axes[k, 0].legend(fontsize=6, loc="upper right")
        for ax in axes[k]:
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
    axes[0, 0].set_title(f"mid-span components (last {SHOW_CYCLES} cycles of the valid interior)", fontsize=9)
    axes[0, 1].set_title("span-wise shape (signed amplitude; order 0: mean)", fontsize=9)
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("arc length along the deck (m)")
    fig.suptitle(f"{label} components, U = {U:g} m/s, xi = {100 * xi:g} % "
                 f"(cf. paper Fig. {27 if dof == 'alpha' else 28})", fontsize=10)
    fg._save(fig, out / name, written)


def plot_reconstruction(out, dec, U, xi, name, written):
    plt = fg._plt()
    fig, axes = plt.subplots(2, len(dec), figsize=(6 * len(dec), 5.5), squeeze=False)
    for j, (g, d) in enumerate(dec.items()):
        for i, dof in enumerate(DOFS):
            label, unit, scale = DOFS[dof]
            hc, t, x = d[dof]["mid"], d[dof]["t"], d[dof]["x"]
            t1 = t[hc.valid][-1]
            sel = (t >= t1 - SHOW_CYCLES / hc.f0) & (t <= t1)
            ax = axes[i, j]
            ax.plot(t[sel], scale * x[sel], "k-", lw=1.6, label="original")
            ax.plot(t[sel], scale * hc.reconstruction[sel], color="tab:orange", ls="--", lw=1.0,
                    label=f"sum of components 0..{max(hc.orders)} f0")
            ax.set_title(f"{g}: {label}, error {100 * float(hc.reconstruction_error):.2f} %", fontsize=9)
            ax.set_ylabel(unit)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        axes[-1, j].set_xlabel("t (s)")
    fig.suptitle(f"mid-span: original vs reconstructed, U = {U:g} m/s, xi = {100 * xi:g} % (cf. paper Fig. 29)",
                 fontsize=10)
    fg._save(fig, out / name, written)


def summarise(d, x_deck) -> dict:
    res = {}
    for dof, (_, unit, scale) in DOFS.items():
        hc, hd, sh = d[dof]["mid"], d[dof]["deck"], d[dof]["shapes"]
        amp = scale * np.asarray(hc.amplitude)
        shapes = {}
        for k, order in enumerate(sh.orders):
            j = int(np.argmax(np.abs(sh.signed[k])))
            shapes[str(order)] = {"signed": scale * sh.signed[k], "x_of_max_m": float(x_deck[j]),
                                  "max": float(scale * sh.signed[k][j])}
        res[dof] = {"unit": unit, "orders": list(hc.orders), "mid_span_amplitude": amp,
                    "relative_to_f0": np.abs(amp) / abs(amp[hc.orders.index(1)]),
                    "reconstruction_error_mid_span": float(hc.reconstruction_error),
                    "reconstruction_error_span_max": float(np.nanmax(hd.reconstruction_error)),
                    "shape_window_s": list(sh.window), "shapes": shapes}
    return res


def main(argv=None):
    args, st, out, t0 = ps.start(NAME, __doc__, argv, speed=40.0)
    U, xi = ps.chosen(st, args)
    x = st.deck_x()
    dec = {g: decompose(st.runs[g], st.case(g, U, xi), st.entry(g, U, xi))
           for g in st.geometries if st.oscillating(g, U, xi)}
    figures: list = []
    payload = {"speed": U, "damping": xi, "x_m": x, "geometries": {}}
    if dec:
        tag = f"U{U:g}_xi{xi:g}"
        plot_components(out, dec, x, "alpha", U, xi, f"fig27_torsion_components_{tag}.png", figures)
        plot_components(out, dec, x, "h", U, xi, f"fig28_vertical_components_{tag}.png", figures)
        plot_reconstruction(out, dec, U, xi, f"fig29_reconstruction_{tag}.png", figures)
    for g, d in dec.items():
        payload["geometries"][g] = {"case": ps.table7_case(g, xi), "f0_hz": st.entry(g, U, xi)["frequency"],
                                    **summarise(d, x)}
        for dof in DOFS:
            r = payload["geometries"][g][dof]
            print(f"U = {U:g} m/s, {g:18s} {dof:5s} amplitude per order 0..5 ({r['unit']}): "
                  + " ".join(f"{v:+.3e}" for v in r["mid_span_amplitude"])
                  + f"; reconstruction error {100 * r['reconstruction_error_mid_span']:.2f} % (span max "
                  f"{100 * r['reconstruction_error_span_max']:.2f} %)")
    ps.finish(out, NAME, st, payload, figures, t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
