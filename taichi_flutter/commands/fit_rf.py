"""``taichi-flutter fit-rf``: fit rational functions (Roger form, Eqs. 23-24, 37) to an FD table.

Writes the RF coefficient file (TOML, ``docs/aero-data.md``), a fit report (per level: the error of
every FD, the lags, lags at their bounds, and the flutter speed of the fitted model vs the raw FDs on a
reference 2-DOF section) and optional plots like the paper's Fig. 9. JSON keys: ``docs/aero-cli.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from taichi_flutter.commands._common import write_json
from taichi_flutter.commands.section_flutter import load_aero
from taichi_flutter.errors import UserError


def plot_fit(table, rf, out_dir, convention="B-down", max_levels=5):
    """FDs vs reduced velocity, data (markers) and RF fit (lines), one panel per FD (Fig. 9 style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from taichi_flutter import conventions as cv

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = [n for n in ("H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4") if n in table.available]
    levels = list(range(len(table.levels)))
    if len(levels) > max_levels:
        levels = sorted(set(np.linspace(0, len(levels) - 1, max_levels).round().astype(int)))
    fig, axes = plt.subplots(2, (len(names) + 1) // 2, figsize=(3.2 * ((len(names) + 1) // 2), 6.4), squeeze=False)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(levels)))
    for ci, j in enumerate(levels):
        lv = table.levels[j]
        amp = lv.amplitude
        Vr = np.linspace(lv.Vr[0], lv.Vr[-1], 200)
        data = cv.convert_fds(lv.fds, cv.CANONICAL_FD_CONVENTION, convention)
        fit = cv.convert_fds(rf.fds(Vr=Vr, amplitude=amp), cv.CANONICAL_FD_CONVENTION, convention)
        label = "" if amp is None else f"{np.rad2deg(amp):.3g} deg"
        for ax, n in zip(axes.flat, names):
            ax.plot(lv.Vr, data[n], "o", ms=3, color=colors[ci], label=f"data {label}")
            ax.plot(Vr, fit[n], "-", lw=1, color=colors[ci], label=f"RF {label}")
    for ax, n in zip(axes.flat, names):
        ax.set_title(f"{n}* ({convention})")
        ax.set_xlabel("U/(fB)")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=6)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.tight_layout()
    path = out / "rf_fit.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def run(args) -> int:
    from taichi_flutter.aero.fd import FDTable
    import sys

    from taichi_flutter.aero.rational_function import fit_rf, fit_warnings, save_rf_toml
    from taichi_flutter.frequency.section import reference_section, rf_flutter_check

    table = load_aero(args.fd)
    if not isinstance(table, FDTable):
        raise UserError(f"{args.fd}: fit-rf needs an FD table (.csv)")
    try:
        lo, hi = (float(v) for v in args.lag_bounds.split(":"))
    except ValueError:
        raise UserError(f"--lag-bounds {args.lag_bounds!r}: use lo:hi (B-based, > 0)") from None
    if args.lags < 0:
        raise UserError(f"--lags {args.lags}: must be >= 0")
    try:
        rf, report = fit_rf(table, n_lags=args.lags, lag_layout=args.lag_layout,
                            use_A3=args.A3, lag_bounds=(lo, hi),
                            constraints="none" if args.no_constraints else "quasi-steady")
    except ValueError as exc:
        raise UserError(str(exc)) from None
    header = (f"RF coefficients fitted by taichi-flutter fit-rf to {args.fd}\n"
              f"lags: {args.lags}, layout: {rf.lag_layout}, A3: {args.A3}, lag bounds: {lo}:{hi}")
    save_rf_toml(args.output, rf, header=header)
    summary = report.summary()
    section = reference_section(table.B)
    summary["reference_section"] = section.to_dict()
    summary["flutter_check"] = rf_flutter_check(section, rf, table)
    summary["rf_file"] = str(args.output)
    summary["warnings"] = fit_warnings(report, summary["flutter_check"])
    if args.plot:
        summary["plot"] = plot_fit(table, rf, args.plot)
    write_json(args.json, summary)
    for lv, chk in zip(summary["levels"], summary["flutter_check"]):
        worst = max(lv["fd_errors"].items(), key=lambda kv: kv[1]["rms_rel"])
        amp = "" if lv["amplitude_deg"] is None else f"{lv['amplitude_deg']:6.3g} deg  "
        rel = chk["relative_difference"]
        print(f"{amp}worst FD {worst[0]} rms/max {worst[1]['rms_rel']:.2e}  lags at bound: "
              f"{len(lv['lags_at_bound'])}  U_cr FD {chk['critical_speed_fd']}  RF {chk['critical_speed_rf']}"
              + ("" if rel is None else f" ({100 * rel:+.3f} %)"))
    for w in summary["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    return 0


def register(subparsers):
    p = subparsers.add_parser("fit-rf", help="fit rational functions to flutter derivatives", description=__doc__)
    p.add_argument("fd", help="FD table (.csv, docs/aero-data.md)")
    p.add_argument("-o", "--output", required=True, help="RF coefficient file to write (.toml)")
    p.add_argument("--lags", type=int, default=2, help="number of lag terms (2: m = 5 in the paper)")
    p.add_argument("--lag-layout", choices=("shared", "level"), default="shared",
                   help="shared (default): one set of lags for all levels and components; level: lags per level "
                        "and component")
    p.add_argument("--shared-lags", dest="lag_layout", action="store_const", const="shared",
                   help="the same as --lag-layout shared (the default)")
    p.add_argument("--A3", action=__import__("argparse").BooleanOptionalAction, default=True,
                   help="fit the acceleration (apparent-mass) term A3 (default: on; --no-A3 holds it at zero, as "
                        "the paper)")
    p.add_argument("--lag-bounds", default="0.02:5.0", help="B-based lag bounds lo:hi")
    p.add_argument("--no-constraints", action="store_true", help="free A1 (no quasi-steady constraints, Eq. 37)")
    p.add_argument("--plot", default=None, help="write rf_fit.png into this folder")
    p.add_argument("--json", default=None, help="write the fit report to this JSON file")
    p.set_defaults(func=run)
