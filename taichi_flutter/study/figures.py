"""Figures of a study (PNG; paper Figs. 13-15, 18-24, 27-30 in kind)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from taichi_flutter.study.postprocess import ALPHA, H

STYLE = {"stress-stiffening": ("tab:blue", "o"), "large-deformation": ("tab:red", "s"), "linear": ("tab:green", "^")}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, written: list):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _plt().close(fig)
    written.append(str(path))


#: Table 7 case numbers (paper): frequency domain 1, 2; stress stiffening 3, 5; large deformation 4, 6
TABLE7 = {("frequency", 0.0): 1, ("frequency", 0.003): 2, ("stress-stiffening", 0.0): 3,
          ("large-deformation", 0.0): 4, ("stress-stiffening", 0.003): 5, ("large-deformation", 0.003): 6}


def table7_case(kind: str, damping: float) -> int | None:
    """The paper's Table 7 case number of ("frequency" or a geometry, damping ratio), None if none."""
    return TABLE7.get((kind, round(float(damping), 6)))


def _case_label(kind: str, xi: float) -> str:
    n = table7_case(kind, xi)
    return (f"case {n}: " if n else "") + (f"{kind}, " if kind != "frequency" else "frequency domain, ") \
        + f"xi = {100 * xi:g} %"


#: least record length / attraction time for which :func:`lco_amplitude` draws A_inf
A_INF_MIN_COVERED = 0.1


def lco_amplitude(outdir, fd, td_cases, written, name="lco_amplitude.png"):
    """Stable torsional amplitude at mid-span vs wind speed: cases 1-6 (Fig. 14), one panel per damping.

    Time domain: filled markers = settled by the stated criterion, joined by a line; open = not settled
    (the mean of the last cycles); a short bar joined by a thin line = A_inf, the LCO the run's envelope is heading for
    (``alpha_amplitude_inf_deg``; lighter where the record covers less than one attraction time, not drawn
    below :data:`A_INF_MIN_COVERED` of it)."""
    plt = _plt()
    xis = sorted({float(x) for x in fd} | {c["damping"] for cs in td_cases.values() for c in cs})
    fig, axes = plt.subplots(1, len(xis), figsize=(6.2 * len(xis), 4.6), sharey=True, squeeze=False)
    for ax, xi in zip(axes[0], xis):
        table = next((t for x, t in fd.items() if abs(float(x) - xi) < 1e-12), [])
        pts = [(r["speed"], r["amplitude_deg"]) for r in table if r["stable"]]
        if pts:
            u, a = np.array(pts).T
            ax.plot(u, a, "k-", lw=1.2, label=_case_label("frequency", xi))
        for geom, cases in td_cases.items():
            color, marker = STYLE.get(geom, ("k", "x"))
            sel = [c for c in cases if c["damping"] == xi and "alpha_amplitude_deg" in c]
            if not sel:
                continue
            u = np.array([c["speed"] for c in sel])
            a = np.array([c["alpha_amplitude_deg"] for c in sel])
            ok = np.array([bool(c.get("settled")) for c in sel])
            ax.plot(u[ok], a[ok], color=color, lw=0.8, label=_case_label(geom, xi))  # line: settled cases
            ax.plot(u[ok], a[ok], marker, color=color, ls="none")
            ax.plot(u[~ok], a[~ok], marker, color=color, mfc="white", ls="none")
            for c, ui, ai in zip(sel, u, a):
                ainf, cov = c.get("alpha_amplitude_inf_deg"), c.get("extrapolation_covered")
                if ainf is None or not c.get("oscillating") or not (cov is not None and cov >= A_INF_MIN_COVERED):
                    continue  # a record of < 0.1 tau (a growing run, or far from its LCO): the fit says nothing
                light = not (cov >= 1.0)
                ax.plot([ui, ui], [ai, ainf], color=color, lw=0.6, alpha=0.4 if light else 0.9)
                ax.plot([ui], [ainf], "_", color=color, ms=9, mew=1.5, alpha=0.4 if light else 1.0)
        ax.plot([], [], "o", color="0.4", label="time domain: settled")
        ax.plot([], [], "o", color="0.4", mfc="white", label="time domain: not settled")
        ax.plot([], [], "_", color="0.4", ms=9, mew=1.5, label="A_inf (light: record < 1 attraction time tau; "
                f"none: < {A_INF_MIN_COVERED:g} tau)")
        ax.set_title(f"xi = {100 * xi:g} %")
        ax.set_xlabel("wind speed U (m/s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("stable torsional amplitude at mid-span (deg)")
    _save(fig, Path(outdir) / name, written)


def time_histories(outdir, runs, case, written, name="mid_span_histories.png"):
    """Mid-span torsion and vertical displacement histories at one case (Figs. 13, 22, 33)."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for geom, run in runs.items():
        color = STYLE.get(geom, ("k", "x"))[0]
        axes[0].plot(run.t_mid, np.rad2deg(run.mid[case, :, ALPHA]), color=color, lw=0.6, label=geom)
        axes[1].plot(run.t_mid, run.mid[case, :, H], color=color, lw=0.6, label=geom)
    run = next(iter(runs.values()))
    axes[0].set_title(f"mid-span, U = {run.speeds[case]:g} m/s, xi = {100 * run.dampings[case]:g} %")
    axes[0].set_ylabel("torsion alpha (deg)")
    axes[1].set_ylabel("vertical h (m)")
    axes[1].set_xlabel("t (s)")
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    _save(fig, Path(outdir) / name, written)


#: span-wise panels of :func:`span_shapes`: key of ``analyse_run``'s arrays, axis label
SPAN_PANELS = {"alpha_amp": ("span_alpha_deg", "torsional amplitude (deg)"),
               "h_amp": ("span_h_amp", "vertical amplitude (m)"),
               "h_mean": ("span_h_mean", "mean vertical displacement (m)")}


def span_shapes(outdir, runs, analyses, case, x, fd_span, written, panels=("alpha_amp", "h_mean"),
                name="span_amplitude_and_mean.png"):
    """Span-wise stable torsional amplitude (Fig. 15) and mean vertical displacement (Figs. 18-19) at one
    case (``panels``: keys of :data:`SPAN_PANELS`). ``fd_span``: the frequency-domain LCO's span-wise
    shape, (x, alpha_deg) or {panel: (x, values)}, or None."""
    plt = _plt()
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 1.5 + 2.0 * len(panels)), sharex=True, squeeze=False)
    axes = axes[:, 0]
    if fd_span is not None and not isinstance(fd_span, dict):
        fd_span = {"alpha_amp": fd_span}
    for ax, panel in zip(axes, panels):
        key, label = SPAN_PANELS[panel]
        for geom, an in analyses.items():
            color = STYLE.get(geom, ("k", "x"))[0]
            ax.plot(x, an["arrays"][key][case], color=color, label=f"time domain, {geom}")
        if fd_span and panel in fd_span:
            ax.plot(fd_span[panel][0], fd_span[panel][1], "k--", label="frequency domain (LCO at this speed)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    run = next(iter(runs.values()))
    axes[0].set_title(f"U = {run.speeds[case]:g} m/s, xi = {100 * run.dampings[case]:g} %, stable stage")
    axes[-1].set_xlabel("arc length along the deck (m)")
    _save(fig, Path(outdir) / name, written)


def spectrograms(outdir, specs, written, name="spectrograms.png", title=""):
    """STFT amplitude of mid-span torsion and vertical motion per geometry (Figs. 20-24)."""
    plt = _plt()
    fig, axes = plt.subplots(len(specs), 2, figsize=(10, 3.2 * len(specs)), squeeze=False)
    for r, (geom, (sa, sh, f0)) in enumerate(specs.items()):
        for k, (sp, label) in enumerate(((sa, "torsion (rad)"), (sh, "vertical (m)"))):
            ax = axes[r, k]
            fmax = 6 * f0
            sel = sp.f <= fmax
            m = ax.pcolormesh(sp.t, sp.f[sel], np.log10(np.maximum(sp.amplitude[sel], 1e-12)), shading="auto")
            fig.colorbar(m, ax=ax, label="log10 amplitude")
            ax.set_title(f"{geom}: {label}", fontsize=9)
            ax.set_xlabel("t (s)")
            ax.set_ylabel("f (Hz)")
    if title:
        fig.suptitle(title, fontsize=10)
    _save(fig, Path(outdir) / name, written)


def harmonics_and_work(outdir, harmonics, works, written):
    """Harmonic amplitudes at mid-span (Figs. 27-29) and span-integrated work per component (Fig. 30)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    width = 0.8 / max(len(harmonics), 1)
    for g, (geom, hm) in enumerate(harmonics.items()):
        color = STYLE.get(geom, ("k", "x"))[0]
        for ax, key, scale, lab in ((axes[0], "alpha_harmonics", 180 / np.pi, "torsion (deg)"),
                                    (axes[1], "h_harmonics", 1.0, "vertical (m)")):
            if key in hm:
                o = np.array(hm[key]["orders"])
                ax.bar(o + g * width, np.abs(np.array(hm[key]["amplitude"])) * scale, width, color=color,
                       label=geom)
                ax.set_yscale("log")
                ax.set_xlabel("harmonic order (0 = mean)")
                ax.set_ylabel(lab)
    for g, (geom, w) in enumerate(works.items()):
        color = STYLE.get(geom, ("k", "x"))[0]
        o = np.array(w["orders"])
        axes[2].bar(o + g * width, w["moment_on_alpha"]["mean_work_J"], width, color=color,
                    label=f"{geom}: moment on torsion")
        axes[2].bar(o + g * width, w["lift_on_h"]["mean_work_J"], width, color=color, alpha=0.4,
                    label=f"{geom}: lift on vertical")
    axes[2].axhline(0, color="k", lw=0.5)
    axes[2].set_yscale("symlog", linthresh=1.0)
    axes[2].set_xlabel("harmonic order")
    axes[2].set_ylabel("aerodynamic work per cycle over the span (J)")
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=6)
    _save(fig, Path(outdir) / "harmonics_and_work.png", written)
