"""Frequency-domain cases of a study (paper Table 7 cases 1-2): linear flutter and the nonlinear full-mode
LCO branch at each structural damping, with the RF model's back-calculated FDs (the same aerodynamics as
the time domain)."""

from __future__ import annotations

import numpy as np

from taichi_flutter.frequency.fullmode import FullModeSolver, build_problem, linear_flutter, nonlinear_scan


def frequency_cases(model, rf, config, B: float, progress=None) -> dict:
    """``{damping: {"problem", "linear", "nonlinear", "branch_index", "solver"}}`` for every damping of
    ``config`` (``solver``: the FullModeSolver, for the LCO motions the time domain starts in).

    The problems also give the time domain its modes (branch start, perturbation shape) and its Rayleigh
    coefficients (Eqs. 14-15 on ``config.rayleigh_modes``), so both domains damp the same modes alike."""
    out = {}
    amps = np.deg2rad(config.amplitudes_deg)
    for xi in config.dampings:
        prob = build_problem(model, B, rho=config.rho, n_modes=config.n_modes, damping=xi,
                             rayleigh_modes=list(config.rayleigh_modes) if xi > 0 else None)
        solver = FullModeSolver(prob, rf)
        j = prob.resolve_mode(config.branch)
        # from half the lowest speed to the highest in steps no larger than the study's (and 2 m/s): coarse
        # steps let the branch jump to a neighbouring cable mode (paper_1650m: 4.7 m/s steps gave 28.0 m/s at
        # 0.188 Hz on a neighbour instead of T-S-1's 27.0 m/s at 0.184 Hz; speeds 26, 40 gave an "LCO" of
        # 7.85 deg at 0.188 Hz at 40 m/s instead of T-S-1's 10.15 deg at 0.180 Hz)
        sp = config.speeds_at(xi)
        step = min(2.0, float(np.min(np.diff(sp)))) if len(sp) > 1 else 2.0
        lin_speeds = np.unique(np.concatenate([np.arange(0.5 * sp[0], sp[-1], step), sp]))
        # the named branch and the other torsion-dominated deck modes within +-20 % in frequency: where the
        # deck's torsion is shared with cable modes (small_suspension), another branch may reach zero damping
        # first (tracking every neighbour of paper_1650m's dense cable spectrum would cost ~10x)
        w = prob.modes.omega
        near = [k for k in range(len(w)) if k != j and abs(w[k] - w[j]) <= 0.2 * w[j] and prob.kinds[k] == "T"]
        lin = linear_flutter(solver, lin_speeds, [j] + near)
        # the scan starts below the study's speeds: the branch is picked at the first speed as the eigenvalue
        # most like the structural mode, which is safest at low speed (fullmode.start_branch)
        nl = nonlinear_scan(solver, lin_speeds, amps, j, progress=False)
        out[xi] = {"problem": prob, "linear": lin, "nonlinear": nl, "branch_index": j, "solver": solver}
        if progress is not None:
            progress(f"frequency domain xi = {xi:g}")
    return out


def lco_table(fd_case: dict) -> list[dict]:
    """LCOs of one frequency-domain case: speed, amplitude (deg at x_max), frequency (Hz), stability."""
    return [{"speed": float(lc["speed"]), "amplitude_deg": float(lc["amplitude_deg"]),
             "frequency": float(lc["frequency"]), "stable": bool(lc["stable"])}
            for lc in fd_case["nonlinear"].lco]
