"""Self-excited forces in the explicit solver (taichi_flutter.time.self_excited), checked against the
frequency domain (taichi_flutter.frequency.fullmode: an independent assembly of the same RF model's FDs,
complex eigen analysis) and against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from taichi_flutter.aero.rational_function import load_rf_toml
from taichi_flutter.frequency.fullmode import FullModeSolver, build_problem, linear_flutter, nonlinear_scan, track_branch
from taichi_flutter.time.explicit import ExplicitSolver, Recorder
from taichi_flutter.time.flutter_start import BranchMotion, explicit_start, implicit_start
from taichi_flutter.time.self_excited import SelfExcitedForces
from tests.helpers import decks
from tests.helpers.paths import SYNTHETIC_RF as RF_FILE



@pytest.fixture(scope="module")
def rf():
    return load_rf_toml(RF_FILE)


@pytest.fixture(scope="module")
def deck():
    # rotary inertia about the bending axes m r^2 with r ~ 5 m (a deck's, and a 10x larger stable step
    # than the helper's default 1e3)
    return decks.uniform_deck(n_el=20, rotary_inertia=1.0e6)


def _fit_exponential(t, x, lam0):
    """x(t) = e^{s (t - t0)} (a cos w t + b sin w t): returns s + i w (least squares)."""
    t0 = t[0]

    def res(z):
        a, b, s, w = z
        return np.exp(s * (t - t0)) * (a * np.cos(w * t) + b * np.sin(w * t)) - x

    amp = np.abs(x).max()
    sol = least_squares(res, [x[0], 0.0, lam0.real, lam0.imag], x_scale=[amp, amp, 0.01, 1.0], xtol=1e-14,
                        ftol=1e-14)
    return complex(sol.x[2], sol.x[3]), float(np.abs(sol.fun).max() / amp)


def test_frozen_amplitude_growth_rate_matches_full_mode(deck, rf):
    """Issue 6 cross-check: explicit run (linear geometry, tracker frozen at A = 4 deg) started in the
    frequency domain's flutter-branch mode, with its steady lag states: the decay (U = 0.85 U_c) and
    growth (1.1 U_c) of mid-span torsion give the full-mode damping ratio within 2 % and the frequency
    within 0.5 % (measured, U_c = 26.6 m/s on this deck with the shipped set: 0.84 % / 1.5 % and 2e-5 / 4e-5; unchanged at a 4x smaller dt). The remaining
    damping difference is the p-k method's: it evaluates the FDs for harmonic motion, the time domain sees
    the decaying or growing motion (at U = 40 m/s, xi = -3.2 %, it is 3.3 %)."""
    A = np.deg2rad(4.0)
    prob = build_problem(deck, decks.B, n_modes=12, geometry="linear", load_case=None)
    fs = FullModeSolver(prob, rf)
    j = prob.resolve_mode(int(np.argmax([k == "T" for k in prob.kinds])) + 1)
    Uc = linear_flutter(fs, np.arange(10.0, 61.0, 5.0), [j], amplitude=A).critical_speed
    speeds = [0.85 * Uc, 1.1 * Uc]
    hist = track_branch(fs, j, np.array([10.0] + speeds), A)
    points = hist.points[1:]
    assert all(p is not None and p.converged for p in points)
    assert points[0].damping > 0.0 and points[1].damping < 0.0  # one decaying, one growing case
    nodes = prob.deck.nodes
    mid = nodes[len(nodes) // 2]
    pl = SelfExcitedForces(deck, rf, speeds, frozen_amplitude=A)
    rec = Recorder([mid], ("rx",), every=10)
    solver = ExplicitSolver(deck, len(speeds), "linear", plugins=[pl], recorders=[rec])
    # 1 mrad of torsion at mid-span (linear geometry: any scale)
    state = _start_in_branch(solver, pl, fs, points, mid, [1e-3] * len(speeds))
    period = 2 * np.pi / points[0].lam.imag
    n = int(6 * period / solver.resolve_dt("auto"))
    solver.run(n, "auto", state=state)
    t = rec.t
    for c, p in enumerate(points):
        lam, resid = _fit_exponential(t, rec.data[c][:, 0], p.lam)
        xi = -lam.real / abs(lam)
        assert resid < 1e-3, resid
        assert xi == pytest.approx(p.damping, rel=0.02), (speeds[c], xi, p.damping)
        assert lam.imag / (2 * np.pi) == pytest.approx(p.frequency, rel=0.005)


def test_tracker_follows_free_vibration_and_out_of_range_is_reported(deck, rf):
    """Torsional free vibration (U = 0.5 m/s: aerodynamic forces ~1e-4 of the 40 m/s ones) of 2 deg at
    mid-span: the in-solver tracker's amplitude there is the recorded signal's half peak-to-peak within
    1 % after 3 cycles. A frozen amplitude above the top RF level is counted every step and reported as
    an extrapolation naming the case and a node; below the lowest level is counted too."""
    prob_modes = ExplicitSolver(deck, 1, "linear").modes(12)
    jt = int(np.argmax([abs(s[:, 3]).max() / max(abs(s[:, 2]).max(), 1e-30) for s in prob_modes.shapes]))
    top = float(rf.amplitudes[-1])
    pl = SelfExcitedForces(deck, rf, [0.5, 0.5, 0.5], frozen_amplitude=[1.5 * top, 0.0, 0.0])
    nodes = pl.nodes
    mid = nodes[len(nodes) // 2]
    rec = Recorder([mid], ("rx",), every=5)
    solver = ExplicitSolver(deck, 3, "linear", plugins=[pl], recorders=[rec])
    st = solver.initial_state(mode=jt, amplitude=np.deg2rad(2.0), mode_dof="rx", modes=prob_modes)
    period = 2 * np.pi / prob_modes.omega[jt]
    n = int(3.2 * period / solver.resolve_dt("auto"))
    solver.run(n, "auto", state=st)
    x = rec.data[0][:, 0]
    k = len(nodes) // 2
    measured = 0.5 * (x[-int(len(x) / 3.2):].max() - x[-int(len(x) / 3.2):].min())
    assert pl.tracked_amplitude()[0, k] == pytest.approx(measured, rel=0.01)
    below, above = pl.range_counts()
    assert above[0].min() == n and above[1:].max() == 0
    assert below[1].min() == n and below[0].max() == 0
    warn = pl.extrapolation_warnings()
    assert len(warn) == 1 and warn[0].startswith("case 0 (U = 0.5 m/s)") and "deck node" in warn[0]
    rep = pl.report()
    assert rep["cases"][0]["steps_above_range_max"] == n and rep["lag_states_per_node"] == pl.td.n_states


def test_plugin_state_round_trip_and_bad_input(deck, rf):
    """get_state/set_state restore the lag states, tracker and step memory exactly; bad speeds, frozen
    amplitudes and a deck too light for the lagged apparent mass are refused with the value named."""
    with pytest.raises(ValueError, match=r"> 0 m/s, got \[10.0, 0.0\]"):
        SelfExcitedForces(deck, rf, [10.0, 0.0])
    with pytest.raises(ValueError, match="frozen amplitudes"):
        SelfExcitedForces(deck, rf, [10.0], frozen_amplitude=-0.1)
    with pytest.raises(ValueError, match="no node group 'girder'"):
        SelfExcitedForces(deck, rf, [10.0], group="girder")
    light = decks.uniform_deck(n_el=20, m=200.0, Ip=2.0e4, rotary_inertia=1.0e3)
    with pytest.raises(ValueError, match=r"apparent mass \(A3\) at deck node \d+ is .* of the node's mass"):
        ExplicitSolver(light, 1, "linear", plugins=[SelfExcitedForces(light, rf, [10.0])])
    pl = SelfExcitedForces(deck, rf, [15.0, 25.0], initial_amplitude=np.deg2rad(1.0))
    solver = ExplicitSolver(deck, 2, "linear", plugins=[pl])
    assert 0.0 < pl.added_mass_ratio < 0.5
    modes = solver.modes(6)
    solver.run(300, "auto", state=solver.initial_state(mode=2, amplitude=0.01, modes=modes))
    saved = pl.get_state()
    assert np.abs(saved["lag_states"]).max() > 0
    pl.set_state({k: np.zeros_like(v) for k, v in saved.items()})
    pl.set_state(saved)
    again = pl.get_state()
    for key in saved:
        np.testing.assert_array_equal(again[key], saved[key])


def _start_in_branch(solver, pl, fs, points, node, amplitudes):
    """Each case in the flutter-branch mode ``points[c]`` scaled to ``amplitudes[c]`` of torsion at ``node``
    (time.flutter_start: steady lag states, tracker at the mode's node amplitudes)."""
    motions = [BranchMotion.from_point(fs, p, node, a) for p, a in zip(points, amplitudes)]
    return explicit_start(solver, pl, motions)


def test_linear_geometry_lco_matches_frequency_domain(deck, rf):
    """Issue 6 cross-check: with geometry ``linear`` and the tracker live, the time-domain stable LCO at
    1.15, 1.3 and 1.45 U_c lies within 5 % of the frequency-domain (nonlinear full-mode) LCO amplitude at
    x_max: a run started at 0.95 A_LCO grows and one started at 1.05 A_LCO decays (a stable LCO attracts
    monotonically, so the time-domain LCO is between them)."""
    prob = build_problem(deck, decks.B, n_modes=12, geometry="linear", load_case=None)
    fs = FullModeSolver(prob, rf)
    j = int(np.argmax([k == "T" for k in prob.kinds]))
    Uc = linear_flutter(fs, np.arange(10.0, 61.0, 5.0), [j]).critical_speed
    nl = nonlinear_scan(fs, np.array([1.15, 1.3, 1.45]) * Uc, np.deg2rad(np.arange(1.0, 14.5, 0.5)), j,
                        progress=False)
    lcos = [lc for lc in nl.lco if lc["stable"]]
    assert len(lcos) == 3
    node = prob.deck.nodes[nl.x_max["index"]]
    speeds, start, points = [], [], []
    for lc in lcos:
        A = np.deg2rad(lc["amplitude_deg"])
        p = track_branch(fs, j, np.array([10.0, lc["speed"]]), A).points[-1]
        for f in (0.95, 1.05):
            speeds.append(lc["speed"])
            start.append(f * A)
            points.append(p)
    pl = SelfExcitedForces(deck, rf, speeds)
    rec = Recorder([node], ("rx",), every=20)
    solver = ExplicitSolver(deck, len(speeds), "linear", plugins=[pl], recorders=[rec])
    state = _start_in_branch(solver, pl, fs, points, node, start)
    period = 2 * np.pi / points[0].lam.imag
    solver.run(int(14 * period / solver.resolve_dt("auto")), "auto", state=state)
    t = rec.t
    for c in range(len(speeds)):
        x = rec.data[c][:, 0]
        early = np.ptp(x[(t >= 1 * period) & (t < 3 * period)]) / 2
        late = np.ptp(x[(t >= 12 * period) & (t < 14 * period)]) / 2
        grows = c % 2 == 0
        assert (late > early) if grows else (late < early), (speeds[c], np.rad2deg([start[c], early, late]))


def test_static_wind_load_resultants_and_signs(deck):
    """Static wind load: resultants q B C_D l (+y), q B C_L l (+z), q B^2 C_M l nose-up (= -MX) over the
    deck length l (closed form), zero at U = 0, bad coefficients refused."""
    from taichi_flutter.time.static_wind import static_wind_forces

    nodes, F = static_wind_forces(deck, [0.0, 30.0], 0.8, -0.1, 0.02, 32.0, rho=1.2)
    q, l = 0.5 * 1.2 * 30.0**2, 1000.0
    tot = F[1].sum(axis=0)
    assert tot[1] == pytest.approx(q * 32 * 0.8 * l, rel=1e-12)
    assert tot[2] == pytest.approx(q * 32 * -0.1 * l, rel=1e-12)
    assert tot[3] == pytest.approx(-q * 32**2 * 0.02 * l, rel=1e-12)
    assert np.all(F[0] == 0) and tot[0] == 0 and tot[4] == 0 and tot[5] == 0
    with pytest.raises(ValueError, match="C_L = nan"):
        static_wind_forces(deck, [30.0], 0.8, float("nan"), 0.0, 32.0)


def test_implicit_hook_growth_rate_matches_full_mode_and_converges_in_dt(deck, rf):
    """Issue 7: the same self-excited forces as an implicit-solver hook (Newmark average acceleration,
    linear geometry, frozen A = 4 deg, started in the flutter-branch mode with steady lag states): at
    h = T/200 the growth rate at 1.1 U_c equals the full-mode damping within 2 % and the frequency within
    0.5 %, like the explicit solver; at T/25 and T/50 the damping error is larger and shrinks with h
    (the implicit result converges to the explicit one as dt -> 0)."""
    from taichi_flutter.time.implicit import ImplicitSolver, Recorder as ImplicitRecorder, newmark
    from taichi_flutter.time.self_excited_implicit import ImplicitSelfExcited

    A = np.deg2rad(4.0)
    prob = build_problem(deck, decks.B, n_modes=12, geometry="linear", load_case=None)
    fs = FullModeSolver(prob, rf)
    j = int(np.argmax([k == "T" for k in prob.kinds]))
    Uc = linear_flutter(fs, np.arange(10.0, 61.0, 5.0), [j], amplitude=A).critical_speed
    U = 1.1 * Uc
    p = track_branch(fs, j, np.array([10.0, U]), A).points[-1]
    nodes = prob.deck.nodes
    mid = nodes[len(nodes) // 2]
    motion = BranchMotion.from_point(fs, p, mid, 1e-3)
    period = 2 * np.pi / p.lam.imag
    errors = []
    for per in (25, 50, 200):
        hook = ImplicitSelfExcited(deck, rf, U, frozen_amplitude=A)
        solver = ImplicitSolver(prob.system, period / per, newmark(), geometry="linear", external=hook)
        ds = implicit_start(solver, hook, motion)
        res = solver.run(ds, 6 * per, ImplicitRecorder([mid]))
        lam, resid = _fit_exponential(np.asarray(res.t), res.displacement[:, 0, 3], p.lam)
        xi = -lam.real / abs(lam)
        errors.append(abs(xi / p.damping - 1.0))
        if per == 200:
            assert resid < 1e-3
            assert xi == pytest.approx(p.damping, rel=0.02)
            assert lam.imag / (2 * np.pi) == pytest.approx(p.frequency, rel=0.005)
    assert errors[0] > errors[1] > errors[2], errors


def test_mean_angle_excluded_leaves_the_static_twist_structural(deck, rf):
    """A static wind moment (C_M = 0.01, a step at t = 0) on the uniform deck at 0.8 U_c, 5 % damping, RF
    frozen at 2 deg, linear geometry: the settled mean mid-span twist (the last 3 torsional periods of 16)
    equals the static solution ``(K - K_aero) x = F`` with the RF stiffness term on the nodes
    (``mean_angle="included"``, Eqs. 35-37: the quasi-steady aerodynamic stiffness acts on the mean) and
    ``K x = F`` (``"excluded"``: the stiffness term acts on the twist about its cycle mean, so the mean
    sees no aerodynamic stiffness, and that cycle mean is the record's), each within 0.5 % (what is left of the step's oscillation after 16
    periods at 5 %, e^-5 = 0.7 % of the mean, averaged over whole periods; the tracker's mean of a decaying
    oscillation lags by a fraction of that; measured 1e-4). The two differ by the aerodynamic share of the
    torsional stiffness (7.6 % here)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from taichi_flutter import conventions as cv
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.time.static_wind import static_wind_forces, static_wind_load

    A, xi = np.deg2rad(2.0), 0.05
    prob = build_problem(deck, decks.B, n_modes=12, geometry="linear", load_case=None)
    j = prob.resolve_mode(int(np.argmax([k == "T" for k in prob.kinds])) + 1)
    Uc = linear_flutter(FullModeSolver(prob, rf), np.arange(10.0, 61.0, 5.0), [j], amplitude=A).critical_speed
    U = 0.8 * Uc
    w_t, w_v = float(prob.modes.omega[j]), float(prob.modes.omega[0])
    # reference: the linear static solution with and without the RF stiffness term at A on the deck nodes
    system = StructuralSystem(deck)
    state0 = StructuralState.initial(deck)
    K = system.initial_tangent(state0, "linear")
    T0 = system.dofs.transformation(state0)
    nodes, forces = static_wind_forces(deck, [U], 0.0, 0.0, 0.01, decks.B)
    F = np.zeros(6 * deck.n_nodes)
    F[(6 * nodes[:, None] + np.arange(6)).ravel()] = forces[0].ravel()
    pl0 = SelfExcitedForces(deck, rf, [U], frozen_amplitude=A)
    amps = pl0.td.amplitudes
    k = min(int(np.searchsorted(amps, A, side="right")) - 1, len(amps) - 2)
    Ka = pl0.td.matrices(np.array([k]), np.array([(A - amps[k]) / (amps[k + 1] - amps[k])]), np.array([U]),
                         decks.B, pl0.rho)[2][0]
    sgn = {m: cv.AERO_KINEMATICS[m] for m in cv.AERO_MOTIONS}
    lds = {f: cv.AERO_LOADS[f] for f in cv.AERO_FORCES}
    rows, cols, vals = [], [], []
    for n, trib in zip(pl0.nodes, pl0.tributary):
        for fi, f in enumerate(cv.AERO_FORCES):
            for xi_, m in enumerate(cv.AERO_MOTIONS):
                rows.append(6 * n + lds[f][1])
                cols.append(6 * n + sgn[m][1])
                vals.append(trib * lds[f][0] * Ka[fi, xi_] * sgn[m][0])
    Kaero = sp.csr_matrix((vals, (rows, cols)), shape=(6 * deck.n_nodes,) * 2)
    mid = nodes[len(nodes) // 2]
    ref = {}
    for name, Kt in (("included", K - T0.T @ Kaero @ T0), ("excluded", K)):
        ref[name] = (T0 @ spla.spsolve(sp.csc_matrix(Kt), T0.T @ F))[6 * mid + 3]
    got = {}
    for name in ("included", "excluded"):
        pl = SelfExcitedForces(deck, rf, [U], frozen_amplitude=A, mean_angle=name)
        rec = Recorder([mid], ("rx",), every=5)
        solver = ExplicitSolver(deck, 1, "linear", damping=(xi, w_v, w_t), recorders=[rec],
                                plugins=[pl, static_wind_load(deck, [U], 0.0, 0.0, 0.01, decks.B)])
        dt = solver.resolve_dt("auto")
        period = 2 * np.pi / w_t
        solver.run(int(16 * period / dt), dt)
        last = rec.t >= rec.t[-1] - 3 * period
        got[name] = float(np.mean(rec.data[0, last, 0]))
        if name == "excluded":  # the mean the stiffness term was taken about (alpha = -rx at mid-span)
            k = int(np.flatnonzero(pl.nodes == mid)[0])
            assert -pl.stiffness_mean()[0, k] == pytest.approx(got[name], rel=5e-3)
        solver.close()
    for name in got:
        assert got[name] == pytest.approx(ref[name], rel=5e-3), (name, got, ref)
    assert abs(ref["included"] / ref["excluded"] - 1) > 0.05
    with pytest.raises(ValueError, match="mean_angle"):
        SelfExcitedForces(deck, rf, [U], mean_angle="none")
