"""``taichi-flutter section-lco``: stable LCO amplitude vs wind speed of a 2-DOF section from
amplitude-dependent FDs: frequency-domain zero-damping search and time integration with RFs.

Keys of the JSON output: ``docs/aero-cli.md``.
"""

from __future__ import annotations

import sys

import numpy as np

from taichi_flutter.commands._common import write_json
from taichi_flutter.commands.section_flutter import (add_section_args, load_aero, parse_range,
                                                     rf_for_time_domain, section_from_args)
from taichi_flutter.errors import UserError


def run(args) -> int:
    from taichi_flutter.aero.fd import FDTable
    from taichi_flutter.aero.rational_function import RFModel, fit_warnings
    from taichi_flutter.frequency.section import divergence_speed, lco_frequency_domain, rf_flutter_check
    from taichi_flutter.time.section import DIVERGED_ALPHA

    section = section_from_args(args)
    aero = load_aero(args.fd, args.extrapolate)
    if getattr(aero, "amplitudes", None) is None or len(aero.amplitudes) < 2:
        raise UserError(f"{args.fd}: LCO analysis needs amplitude-dependent data (two levels or more)")
    speeds = parse_range(args.speeds, "--speeds")
    lo, hi = np.rad2deg(aero.amplitudes[[0, -1]])
    amps_deg = parse_range(args.amplitudes, "--amplitudes") if args.amplitudes else np.arange(lo, hi + 1e-9, 0.25)
    payload = {"fd": args.fd, "section": section.to_dict(), "speeds": speeds,
               "units": {"speeds": "m/s", "stable_amplitude_deg": "deg", "frequency": "Hz"}}
    if args.method in ("both", "pk"):
        if isinstance(aero, RFModel):
            note = "frequency domain on the RF model's back-calculated FDs"
        else:
            note = "frequency domain on the FD table"
        try:
            fd = lco_frequency_domain(section, aero, speeds, np.deg2rad(amps_deg))
        except ValueError as exc:
            raise UserError(str(exc)) from None
        payload["frequency_domain"] = {
            "stable_amplitude_deg": np.rad2deg(fd.stable_amplitude),
            "unstable_amplitude_deg": np.rad2deg(fd.unstable_amplitude),
            "frequency": fd.lco_frequency, "amplitudes_deg": amps_deg,
            "damping_ratio": fd.damping, "note": note + "; " + fd.note}
    warnings = []
    payload["divergence_speed"] = divergence_speed(section, aero)
    if args.method in ("both", "time"):
        from taichi_flutter.time.section import lco_time_domain

        rf, fit = (load_aero(args.rf), None) if args.rf else rf_for_time_domain(aero, n_lags=args.lags)
        td = lco_time_domain(section, rf, speeds, cycles=args.cycles, alpha0=np.deg2rad(args.alpha0))
        payload["time_domain"] = {
            "stable_amplitude_deg": np.rad2deg(td["stable_amplitude"]), "converged": td["converged"],
            "mean_alpha_deg": np.rad2deg(td["mean_alpha"]), "steps_below_range": td["steps_below_range"],
            "steps_above_range": td["steps_above_range"], "dt": td["dt"], "duration": td["duration"],
            "diverged": td["diverged"], "divergence_time": td["divergence_time"],
            "divergence_amplitude_deg": np.rad2deg(td["divergence_amplitude"]),
            "rf": args.rf or f"fitted to {args.fd} ({args.lags} shared lags, A3)",
            "note": "amplitude = mean half peak-to-peak over the last 10 % of the record; below the lowest "
                    "RF level the lowest level is held (counted in steps_below_range); a response beyond "
                    f"{np.rad2deg(DIVERGED_ALPHA):.3g} deg is divergent (no amplitude)"}
        if isinstance(aero, FDTable):  # the RF model of the time domain against the FDs on this section
            check = rf_flutter_check(section, rf, aero)
            payload["time_domain"]["flutter_check"] = check
            if fit is not None:
                payload["time_domain"]["rf_fit"] = fit.summary()
            warnings += fit_warnings(fit, check)
        for c in np.flatnonzero(td["diverged"]):
            div = payload["divergence_speed"]
            amp_deg, t_div = np.rad2deg(td["divergence_amplitude"][c]), td["divergence_time"][c]
            warnings.append(f"U = {speeds[c]:g} m/s: divergent response (|alpha| = {amp_deg:.4g} deg at t = "
                            f"{t_div:.4g} s)"
                            + ("" if div is None else f"; static divergence speed of the section {div:.4g} m/s"))
        if np.any((td["steps_above_range"] > 0) & ~td["diverged"]):
            warnings.append("amplitude exceeded the highest RF level at some speeds (held; see steps_above_range)")
    payload["warnings"] = warnings
    write_json(args.json, payload)
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    for i, U in enumerate(speeds):
        parts = [f"U = {U:7.3f} m/s"]
        if "frequency_domain" in payload:
            parts.append(f"pk: {payload['frequency_domain']['stable_amplitude_deg'][i]:7.3f} deg")
        if "time_domain" in payload:
            parts.append(f"time: {payload['time_domain']['stable_amplitude_deg'][i]:7.3f} deg")
        print("  ".join(parts))
    return 0


def register(subparsers):
    p = subparsers.add_parser("section-lco", help="2-DOF section LCO amplitude vs wind speed", description=__doc__)
    add_section_args(p, "amplitude-dependent FD table (.csv) or RF model (.toml)")
    p.add_argument("--speeds", required=True, help="wind speeds start:stop:step (m/s)")
    p.add_argument("--amplitudes", default=None, help="torsional amplitudes to scan, start:stop:step (deg)")
    p.add_argument("--method", choices=("both", "pk", "time"), default="both")
    p.add_argument("--rf", default=None, help="RF model (.toml) for the time domain (default: fit the FDs)")
    p.add_argument("--lags", type=int, default=2, help="lags of the on-the-fly RF fit")
    p.add_argument("--cycles", type=float, default=300.0, help="time-domain duration in torsional periods")
    p.add_argument("--alpha0", type=float, default=1.0, help="initial torsional displacement (deg)")
    p.add_argument("--json", default=None)
    p.set_defaults(func=run)
