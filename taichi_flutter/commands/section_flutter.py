"""``taichi-flutter section-flutter``: 2-DOF section flutter speed (p-k or time integration).

Keys of the JSON output and examples: ``docs/aero-cli.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from taichi_flutter.commands._common import parse_range, write_json  # noqa: F401 (parse_range re-exported)
from taichi_flutter.errors import UserError


def add_section_args(p, fd_help: str):
    g = p.add_argument_group("section (SI; a, xa in half-chords, Theodorsen notation)")
    g.add_argument("--B", type=float, required=True, help="deck width (m)")
    g.add_argument("--m", type=float, required=True, help="mass per unit span (kg/m)")
    g.add_argument("--I", type=float, required=True, help="polar mass moment about the elastic axis (kg m^2/m)")
    g.add_argument("--fh", type=float, required=True, help="heave natural frequency (Hz)")
    g.add_argument("--fa", type=float, required=True, help="torsional natural frequency (Hz)")
    g.add_argument("--xi", type=float, default=0.0, help="structural damping ratio of both DOFs (-)")
    g.add_argument("--rho", type=float, default=1.225, help="air density (kg/m^3)")
    g.add_argument("--a", type=float, default=0.0, help="elastic axis aft of mid-chord (half-chords)")
    g.add_argument("--xa", type=float, default=0.0, help="centre of mass aft of the elastic axis (half-chords)")
    p.add_argument("--fd", required=True, help=fd_help)
    p.add_argument("--extrapolate", action="store_true",
                   help="allow FD extrapolation outside the table (warns naming the range)")


def section_from_args(args):
    from taichi_flutter.frequency.section import Section

    try:
        return Section(B=args.B, m=args.m, I=args.I, fh=args.fh, fa=args.fa, xi_h=args.xi, xi_a=args.xi,
                       rho=args.rho, a=args.a, xa=args.xa)
    except ValueError as exc:
        raise UserError(str(exc)) from None


def load_aero(spec: str, extrapolate: bool = False):
    """'theodorsen' | 'jones' | path.csv (FD table) | path.toml (RF model) -> aerodynamic model."""
    from taichi_flutter.aero.fd import FDDataError, read_fd_csv
    from taichi_flutter.aero.rational_function import load_rf_toml
    from taichi_flutter.aero.theodorsen import FlatPlate

    if spec in ("theodorsen", "jones"):
        return FlatPlate(spec)
    path = Path(spec)
    try:
        if path.suffix.lower() == ".toml":
            return load_rf_toml(path, extrapolate=extrapolate)
        return read_fd_csv(path, extrapolate=extrapolate)
    except (FDDataError, ValueError) as exc:
        raise UserError(str(exc)) from None


def rf_for_time_domain(aero, n_lags=2):
    """An RF model for time integration: the model itself, or a 2-lag fit (A3 on) of its FDs."""
    from taichi_flutter.aero.rational_function import RFModel, fit_rf
    from taichi_flutter.aero.theodorsen import FlatPlate

    if isinstance(aero, RFModel):
        return aero, None
    K = 2 * np.pi / np.linspace(0.5, 40.0, 80) if isinstance(aero, FlatPlate) else None
    return fit_rf(aero, n_lags=n_lags, use_A3=True, lag_layout="shared", K=K)


def amplitude_arg(aero, amplitude_deg):
    if amplitude_deg is None:
        if getattr(aero, "amplitudes", None) is not None and len(aero.amplitudes) > 1:
            raise UserError(f"{aero.source_path}: amplitude-dependent data "
                              f"({np.rad2deg(aero.amplitudes[0]):.4g}..{np.rad2deg(aero.amplitudes[-1]):.4g} deg):"
                              " give --amplitude DEG")
        return None
    return float(np.deg2rad(amplitude_deg))


def run(args) -> int:
    from taichi_flutter.frequency.section import default_speeds, flutter_analysis

    section = section_from_args(args)
    aero = load_aero(args.fd, args.extrapolate)
    amp = amplitude_arg(aero, args.amplitude)
    speeds = parse_range(args.speeds, "--speeds") if args.speeds else default_speeds(section, aero)
    if np.any(speeds <= 0):
        raise UserError(f"--speeds: wind speeds must be positive (got {speeds.min()})")
    payload = {"method": args.method, "fd": args.fd, "section": section.to_dict(),
               "amplitude_deg": args.amplitude, "units": {"critical_speed": "m/s", "critical_frequency": "Hz",
                                                          "frequency": "Hz", "damping_ratio": "-"}}
    try:
        res = flutter_analysis(section, aero, speeds, amplitude=amp)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if args.method == "pk":
        payload.update(res.to_json())
    else:
        from taichi_flutter.time.section import time_flutter_speed

        rf, _ = rf_for_time_domain(aero)
        out = time_flutter_speed(section, rf, float(speeds[0]), float(speeds[-1]), amplitude=amp,
                                 n_speeds=12, rounds=3)
        payload.update({"critical_speed": out["critical_speed"], "critical_frequency": out["critical_frequency"],
                        "branches": res.to_json()["branches"],
                        "time_domain": {"growth_rate_history": out["history"], "note": out.get("note", "")},
                        "pk_critical_speed": res.critical_speed})
    write_json(args.json, payload)
    if args.method == "pk":
        print(res.describe())
    else:
        cs = payload["critical_speed"]
        print(f"time domain: critical speed {'none in range' if cs is None else f'{cs:.4f} m/s'}"
              + ("" if payload["critical_frequency"] is None else f", frequency {payload['critical_frequency']:.4f} Hz")
              + f" (p-k: {res.describe()})")
    return 0


def register(subparsers):
    p = subparsers.add_parser("section-flutter", help="2-DOF section flutter speed (p-k or time integration)",
                              description=__doc__)
    add_section_args(p, "aerodynamics: theodorsen, jones, an FD table (.csv) or an RF model (.toml)")
    p.add_argument("--amplitude", type=float, default=None,
                   help="torsional amplitude (deg) selecting/interpolating FD levels")
    p.add_argument("--method", choices=("pk", "time"), default="pk")
    p.add_argument("--speeds", default=None, help="wind speeds start:stop:step (m/s); default from the data")
    p.add_argument("--json", default=None, help="write results to this JSON file")
    p.set_defaults(func=run)
