"""Energy account of the explicit solver (``ExplicitSolver(energy_every=...)``, docs/explicit-solver.md,
"Energy"): closed forms of a damped free vibration, the aerodynamic work of a frozen-amplitude flutter mode
against the frequency domain's damping, and the balance on a bridge with the self-excited forces."""

import numpy as np
import pytest

from taichi_flutter.fem.modal import modal_analysis
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.time.explicit import ExplicitSolver, Recorder

from tests.helpers.models import unit_cantilever

N_PERIODS = 4


def _mode_energy(system, modes, m, amplitude, state):
    """Closed-form energy of a displacement ``amplitude x phi`` (phi scaled to a unit largest translation,
    as ``initial_state``): ``E0 = (a w)^2 phi^T M phi / 2`` (K phi = w^2 M phi), M the solver's lumped mass."""
    phi = modes.shapes[m]
    phi = phi / phi[:, :3].reshape(-1)[np.argmax(np.abs(phi[:, :3]))]
    M = system.mass_matrix(state)  # on the free DOFs
    x = amplitude * system.dofs.restrict(phi)
    return 0.5 * modes.omega[m] ** 2 * float(x @ (M @ x))


@pytest.mark.parametrize("geometry", ["linear", "large-deformation"])
def test_damped_free_vibration_energy_closed_form(geometry):
    """First bending mode of a cantilever (10 um tip amplitude on 1 m), undamped and with Rayleigh damping
    xi = 2 % on modes 1 and 5 (low-pass model), four damped periods T_d from rest:

    * the initial energy is ``E0 = (a w)^2 phi^T M phi / 2``; undamped, the largest kinetic energy of the
      record equals it within 1e-4 (the lumped-mass modes are the solver's own; (w dt)^2 ~ 1e-6 of
      central differences' frequency error; large deformation: the axial strain of the linear mode's
      second-order shortening, 1.4 % of E0 at 1 mm, ~1e-6 at 10 um);
    * damped, ``x(k T_d) = x0 e^{-xi w k T_d}`` with zero velocity, so the energy lost over 4 T_d is
      ``E0 (1 - exp(-8 pi xi / sqrt(1 - xi^2)))``: the dissipated work D equals it within 1e-3 (the
      discrete damping ratio's lag, O(w1 dt) with w1 dt = 3.7e-4, the low-pass filter's (w1/w_c)^2 = 8e-6
      and the sample nearest 4 T_d, where dE/dt ~ 0);
    * the balance ``-D - dE`` closes to round-off for ``linear`` (the discrete identity is exact: 1e-9 of E0)
      and to the body-frame rotation terms for ``large-deformation`` (second order in w dt: 1e-6 of E0).

    Measured: kinetic maximum / E0 - 1 = 6e-12 (linear), 1.2e-6 (large deformation); D / closed form - 1 =
    3.8e-6, 6.1e-6; residual / E0 = 2.5e-15, 6.2e-13.
    """
    model = unit_cantilever(10)
    system = StructuralSystem(model)
    modes = modal_analysis(system, 6, geometry="linear")
    w = modes.omega
    xi = 0.02
    a = 1e-5  # large deformation: the linear mode's second-order axial strain stores ~(a/1e-3)^2 1.4 % of E0
    solver = ExplicitSolver(system, 2, geometry, damping=(np.array([0.0, xi]), w[0], w[4]), energy_every=1)
    dt = solver.resolve_dt("auto")
    Td = 2 * np.pi / (w[0] * np.sqrt(1 - xi**2))
    state = solver.initial_state(mode=0, amplitude=a, modes=modes)
    solver.run(int(N_PERIODS * Td / dt) + 10, dt, state=state)
    E0 = _mode_energy(system, modes, 0, a, solver.initial)
    t, e = solver.energy_history()
    assert e[0, :, 0].max() == pytest.approx(E0, rel=1e-4)
    eb = solver.energy_balance(0.0, N_PERIODS * Td)
    lost = E0 * (1 - np.exp(-2 * xi * w[0] * N_PERIODS * Td))
    assert eb.damping[1] == pytest.approx(lost, rel=1e-3), (eb.damping[1], lost)
    assert abs(eb.damping[0]) <= 1e-12 * E0
    tol = 1e-9 if geometry == "linear" else 1e-6
    assert np.all(np.abs(eb.residual) <= tol * E0), eb.residual
    assert np.all(eb.aero_work == 0.0)


def test_frozen_amplitude_aerodynamic_work_matches_frequency_domain_damping():
    """A uniform deck (linear geometry, no structural damping) in its flutter-branch mode at 0.85 and 1.1
    U_c with the RF forces frozen at A = 4 deg (the start and the frequency-domain branch of
    tests/time/test_self_excited.py). For the motion ``Re(x e^{lam t})`` the energy is ``e^{2 Re(lam) t}``
    times a periodic function, so over whole periods the wind's work is ``W = int dE = 2 Re(lam) int E dt``
    (averaged over the window's start phase; to O((Re lam / Im lam)^2) ~ 1e-4): ``W / (|lam| int E dt) =
    -2 zeta_aero``, zeta the full-mode (p-k) damping ratio of the branch at A. E is absolute: the solver's
    kinetic energy plus the initial strain
    energy ``x0 K x0 / 2`` (K the linear stiffness, on the host) plus the internal work since. Within 3 %
    of zeta: the time domain and p-k differ by 0.84 % / 1.5 % in the decay rate at these speeds (the p-k
    harmonic assumption, test_self_excited.py), sampling of E every 10 steps adds < 1e-5 (measured: 0.2721 %
    vs 0.2744 %, -0.2958 % vs -0.3002 %: -0.85 % and -1.5 %, the decay-rate test's figures). The balance
    ``W - dE`` closes to 1e-9 of |W| (linear: the discrete identity is exact; measured 2e-14)."""
    from taichi_flutter.aero.rational_function import load_rf_toml
    from taichi_flutter.frequency.fullmode import FullModeSolver, build_problem, linear_flutter, track_branch
    from taichi_flutter.time.flutter_start import BranchMotion, explicit_start
    from taichi_flutter.time.self_excited import SelfExcitedForces
    from tests.helpers import decks
    from tests.helpers.paths import SYNTHETIC_RF

    rf = load_rf_toml(SYNTHETIC_RF)
    deck = decks.uniform_deck(n_el=20, rotary_inertia=1.0e6)
    A = np.deg2rad(4.0)
    prob = build_problem(deck, decks.B, n_modes=12, geometry="linear", load_case=None)
    fs = FullModeSolver(prob, rf)
    j = prob.resolve_mode(int(np.argmax([k == "T" for k in prob.kinds])) + 1)
    Uc = linear_flutter(fs, np.arange(10.0, 61.0, 5.0), [j], amplitude=A).critical_speed
    speeds = [0.85 * Uc, 1.1 * Uc]
    points = track_branch(fs, j, np.array([10.0] + speeds), A).points[1:]
    mid = prob.deck.nodes[len(prob.deck.nodes) // 2]
    pl = SelfExcitedForces(deck, rf, speeds, frozen_amplitude=A)
    solver = ExplicitSolver(deck, len(speeds), "linear", plugins=[pl], energy_every=10,
                            recorders=[Recorder([mid], ("rx", "moment", "alphadot"), every=10)])
    state = explicit_start(solver, pl, [BranchMotion.from_point(fs, p, mid, 1e-3) for p in points])
    period = max(2 * np.pi / p.lam.imag for p in points)
    dt = solver.resolve_dt("auto")
    solver.run(int(6.2 * period / dt), dt, state=state)
    system = StructuralSystem(deck)
    K = system.initial_tangent(solver.initial, "linear")
    t, e = solver.energy_history()
    for c, p in enumerate(points):
        x0 = np.concatenate([state.u[c] - solver.initial.u, np.zeros_like(state.u[c])], axis=1)
        x0[:, 3:] = _rotation_vectors(state.R[c])
        q0 = system.dofs.restrict(x0)
        S0 = 0.5 * float(q0 @ (K @ q0))
        E = e[c, :, 0] + S0 + e[c, :, 2] - e[c, :, 3]
        # windows of 4 periods starting at every sample of the 2nd period: the energy's within-cycle
        # fluctuation (the aerodynamic stiffness moves the frequency off the structural one, so kinetic +
        # strain energy is not constant over a cycle) averages out of W(t1) / int E over the start phases
        w_period = 2 * np.pi / p.lam.imag
        n = int(round(4 * w_period / (t[1] - t[0])))
        starts = np.flatnonzero((t >= w_period) & (t < 2 * w_period))
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (E[1:] + E[:-1]) * np.diff(t))])
        W = e[c, starts + n, 4:].sum(axis=1) - e[c, starts, 4:].sum(axis=1)
        zeta = -W.mean() / (2 * abs(p.lam) * (cum[starts + n] - cum[starts]).mean())
        eb = solver.energy_balance(t[starts[0]], t[starts[0] + n])
        assert zeta == pytest.approx(p.damping, rel=0.03), (speeds[c], zeta, p.damping)
        assert abs(eb.residual[c]) <= 1e-9 * abs(eb.aero_work[c])


def _rotation_vectors(R):
    from taichi_flutter.fem import rotations

    return rotations.np_log_so3(R)


def _small_suspension_run(geometry, speeds, dampings, duration, amplitude_deg):
    """models/small_suspension with the shipped RF (live tracker), started in its first torsional mode."""
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.runs.recorders import deck_nodes
    from taichi_flutter.study.runner import load_rf
    from taichi_flutter.time.self_excited import SelfExcitedForces
    from tests.helpers.paths import SMALL_MODEL, SYNTHETIC_RF

    model = load_model(str(SMALL_MODEL))
    rf = load_rf(str(SYNTHETIC_RF), log=lambda s: None)
    deck = deck_nodes(model)
    modes = ExplicitSolver(model, 1, geometry, load_case="dead").modes(12)
    jt = int(np.argmax([abs(s[deck, 3]).max() / max(abs(s[deck, 2]).max(), 1e-30) for s in modes.shapes]))
    amp = np.deg2rad(amplitude_deg)
    pl = SelfExcitedForces(model, rf, speeds, initial_amplitude=amp)
    solver = ExplicitSolver(model, len(speeds), geometry, load_case="dead", plugins=[pl], energy_every=100,
                            damping=(np.asarray(dampings), modes.omega[0], modes.omega[jt]))
    solver.run(int(duration / solver.resolve_dt("auto")), "auto",
               state=solver.initial_state(mode=jt, amplitude=amp, mode_dof="rx", modes=modes))
    return solver


@pytest.mark.parametrize("geometry", ["stress-stiffening", "large-deformation"])
def test_small_suspension_balance_while_growing(geometry):
    """models/small_suspension with the RF forces (live tracker) at 95 and 105 m/s (above its flutter speed,
    undamped and 0.3 %), from 3 deg of torsion in its first torsional mode: over the growth of the first
    5 s (to ~20 deg) ``|W_aero - D - dE|`` is within 1 % of the sum of the absolute per-DOF aerodynamic works
    (the issue's requirement), and within 1e-7, what the discrete identity holds (docs/explicit-solver.md,
    "Energy"): round-off of works summed over ~1e4 steps, and in large deformation the fixed-point truncation
    of the midpoint gyroscopic force (~(omega dt)^4 per step) while the imposed linear mode shape puts ~5e10
    J into fast cable and hanger motion. Measured: stress stiffening 3e-14 to 1.4e-13, large deformation
    2.4e-11 (0.3 %) to 3.2e-9 (undamped); the rigid-cluster update before 2026-12-23 (explicit gyroscopic
    term) gave 1.4e-4 to 3.8e-3 and fails the second bound."""
    solver = _small_suspension_run(geometry, [95.0, 95.0, 105.0, 105.0], [0.0, 0.003, 0.0, 0.003], 5.0, 3.0)
    eb = solver.energy_balance(0.5, 5.0)
    assert not solver.instabilities()
    assert np.all(np.abs(eb.aero_work) > 0) and np.all(eb.kinetic_change != 0)
    assert np.all(eb.relative_error() <= 1e-7), eb.relative_error()
    solver.close()


@pytest.mark.slow  # 60 s of small_suspension in large deformation, 4 cases: ~4-6 min on the shared 2 cores
def test_small_suspension_balance_at_lco():
    """As above in large deformation over 60 s with 0.3 % damping: the 95 and 105 m/s cases grow to ~23 deg
    and fall back toward an LCO (largest |rx| 3.0 / 5.7 deg in 50-60 s, still falling 5-15 % per 10 s);
    over 40-60 s, where the wind's work and the damping's nearly cancel, the balance holds to 1e-7 of the
    absolute aerodynamic works as above (measured 1.1e-9 / 1.2e-10, wind 4.8e6 / 2.2e7 J against damping
    7.3e7 / 8.8e7 J; 8.1e-7 / 4.8e-7 with the rigid-cluster update before 2026-12-23)."""
    solver = _small_suspension_run("large-deformation", [95.0, 105.0], [0.003, 0.003], 60.0, 3.0)
    eb = solver.energy_balance(40.0, 60.0)
    assert not solver.instabilities()
    assert np.all(eb.damping > 0) and np.all(eb.aero_work > 0)
    assert np.all(eb.relative_error() <= 1e-7), eb.relative_error()
    solver.close()
