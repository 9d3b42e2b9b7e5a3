"""Implicit (Newmark, SciPy) against explicit (central differences, Taichi) on the same model, the same
initial state and the same physics (issue 7).

The two integrators share nothing but the element library, the lumped masses and (for the LCO) the
aerodynamic model and its Taichi functions: their time discretisations, rotation updates, constraint
handling and force coupling are independent. The explicit solver runs at its stability limit (~1 ms), so
its discretisation error is negligible at the scales compared here: it is the dt -> 0 reference the
implicit solver must converge to. The closed forms used: Newmark average acceleration lengthens the period
by ``Omega / (2 atan(Omega / 2)) - 1`` (Omega = omega dt) and has no amplitude error on linear motion.
"""

from __future__ import annotations

import numpy as np
import pytest

from taichi_flutter.analysis.amplitude import lco_extrapolation, upcrossing_cycles
from taichi_flutter.fem import rotations
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.time.flutter_start import BranchMotion, explicit_start, implicit_start
from tests.helpers import decks
from tests.helpers.paths import SMALL_MODEL as SMALL, SYNTHETIC_RF as RF_FILE



# ------------------------------------------------------------------------------------------------------
# (a) free vibration of small_suspension, large deformation
# ------------------------------------------------------------------------------------------------------
def test_free_vibration_small_suspension_large_deformation():
    """models/small_suspension about its dead-load equilibrium (load case "dead" held), large deformation,
    no damping, started at rest displaced 2 m at mid-span (1/300 of the 600 m span) in V-S-1 (0.240 Hz,
    found by ``analysis.mode_labels``): 20 periods, explicit at its ``dt="auto"`` (1.4 ms) and Newmark
    average acceleration at h = T/50 (21 ms: ~15 x fewer steps).

    Against each other: every cycle's amplitude within 1 % (measured 0.15 %), the frequency over the 20
    periods within 0.5 % (measured 0.13 %), and the frequency difference equal to the closed-form Newmark
    period elongation at Omega = 2 pi/50 (1.31e-3) within 1e-4 (measured 2.2e-5): what remains after the
    closed form is below the explicit scheme's own error plus the finite-amplitude effects on the
    elongation. The motion is nonlinear: its frequency is 0.12 % below the linearised mode's, and it
    oscillates about a mean 5.3 cm above the equilibrium (geometric nonlinearity of cables and hangers),
    which the two integrators give within 3 % of each other (measured 1.3 % at T/50, 0.5 % at T/100: the
    implicit mean converges to the explicit one with h). Cost: ~1,000 implicit steps of ~25 ms."""
    from taichi_flutter.analysis.mode_labels import find_mode, label_modes
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.time.explicit import ExplicitSolver, Recorder
    from taichi_flutter.time.implicit import ImplicitSolver, Recorder as ImplicitRecorder, newmark

    model = load_model(SMALL)
    system = StructuralSystem(model)
    deck = np.asarray(model.groups["deck"])
    mid = int(deck[np.argmin(np.abs(model.coords[deck, 0] - np.median(model.coords[deck, 0])))])
    rec = Recorder([mid], ("uz",), every=10)
    ex = ExplicitSolver(system, 1, "large-deformation", load_case="dead", recorders=[rec])
    modes = ex.modes(8)
    k = find_mode(label_modes(model, modes), "V-S-1")
    assert k is not None
    f_mode = float(modes.frequency[k])
    T = 1.0 / f_mode
    A = 2.0
    n_periods, per = 20, 50
    dt = ex.resolve_dt("auto")
    ex.run(int(n_periods * T / dt), dt, state=ex.initial_state(mode=k, amplitude=A, mode_dof=(mid, "uz"), modes=modes))
    te, xe = rec.t, rec.data[0][:, 0]

    phi = modes.shapes[k]
    h = T / per
    im = ImplicitSolver(system, h, newmark(), geometry="large-deformation", dead_load="dead")
    res = im.run(im.initial(displacement=A * phi / phi[mid, 2]), n_periods * per, ImplicitRecorder([mid]))
    ti, xi = res.t, res.displacement[:, 0, 2]
    u0 = ex.initial.u[mid, 2]
    assert xi[0] - u0 == pytest.approx(A, rel=1e-9) and xe[0] - u0 == pytest.approx(A, rel=1e-9)

    def frequency(t, x):
        up = upcrossing_cycles(t, x)[2]
        return (len(up) - 1) / (up[-1] - up[0])

    fe, fi = frequency(te, xe), frequency(ti, xi)
    Om = 2 * np.pi / per
    elongation = Om / (2 * np.arctan(Om / 2)) - 1.0
    assert fi == pytest.approx(fe, rel=5e-3)
    assert abs(fe / fi - 1.0 - elongation) < 1e-4, (fe / fi - 1.0, elongation)
    assert abs(fe / f_mode - 1.0) > 5e-4  # finite amplitude: not the linearised frequency
    ae, ai = upcrossing_cycles(te, xe)[1], upcrossing_cycles(ti, xi)[1]
    n = min(len(ae), len(ai))
    assert n >= 18
    np.testing.assert_allclose(ai[:n], ae[:n], rtol=1e-2)
    assert ae.min() > 0.9 * A
    me, mi = xe.mean() - u0, xi.mean() - u0
    assert abs(me) > 0.01  # a visible nonlinear mean offset (m)
    assert mi == pytest.approx(me, rel=0.03)


# ------------------------------------------------------------------------------------------------------
# (b) LCO with the self-excited forces: implicit -> explicit as dt -> 0
# ------------------------------------------------------------------------------------------------------
def _lco_setup(rf, factor=1.45):
    """Uniform deck, its torsional flutter branch and the full-mode LCO at ``factor`` x U_c."""
    from taichi_flutter.frequency.fullmode import (FullModeSolver, build_problem, linear_flutter, nonlinear_scan,
                                                   track_branch)

    deck = decks.uniform_deck(n_el=20, rotary_inertia=1.0e6)
    prob = build_problem(deck, decks.B, n_modes=12, geometry="linear", load_case=None)
    fs = FullModeSolver(prob, rf)
    j = int(np.argmax([k == "T" for k in prob.kinds]))
    Uc = linear_flutter(fs, np.arange(10.0, 61.0, 5.0), [j]).critical_speed
    U = factor * Uc
    A = np.deg2rad(np.arange(1.0, 14.5, 0.5))
    nl = nonlinear_scan(fs, np.array([U]), A, j, progress=False)
    lco = [lc for lc in nl.lco if lc["stable"]]
    assert len(lco) == 1
    lco = lco[0]
    A_lco = np.deg2rad(lco["amplitude_deg"])
    xi = nl.damping[:, 0]
    slope = float(np.interp(A_lco, A, np.gradient(xi, A)))
    p = track_branch(fs, j, np.array([10.0, U]), np.deg2rad(np.asarray(lco["span"]["alpha_deg"]))).points[-1]
    assert p is not None and p.converged and abs(p.damping) < 1e-4  # the branch at the LCO: neutral
    node = int(prob.deck.nodes[nl.x_max["index"]])
    motion = BranchMotion.from_point(fs, p, node, A_lco)  # torsion A_lco at x_max (mid-span), at rest there at t = 0
    tau = 1.0 / (p.lam.imag * A_lco * slope)  # attraction time of the LCO, 1 / (omega A dxi/dA)
    return dict(deck=deck, prob=prob, fs=fs, U=U, Uc=Uc, A_lco=A_lco, f_lco=lco["frequency"], p=p, node=node,
                motion=motion, tau=tau)


def _explicit_lco(s, rf, duration):
    from taichi_flutter.time.explicit import ExplicitSolver, Recorder
    from taichi_flutter.time.self_excited import SelfExcitedForces

    pl = SelfExcitedForces(s["deck"], rf, [s["U"]])
    rec = Recorder([s["node"]], ("rx",), every=8)
    ex = ExplicitSolver(s["prob"].system, 1, "linear", plugins=[pl], recorders=[rec])
    state = explicit_start(ex, pl, [s["motion"]])
    dt = ex.resolve_dt("auto")
    ex.run(int(duration / dt), dt, state=state)
    assert not ex.instabilities()
    return rec.t, rec.data[0][:, 0], dt


def _implicit_lco(s, rf, h, duration):
    from taichi_flutter.time.implicit import ImplicitSolver, Recorder, newmark
    from taichi_flutter.time.self_excited_implicit import ImplicitSelfExcited

    hook = ImplicitSelfExcited(s["deck"], rf, s["U"])
    solver = ImplicitSolver(s["prob"].system, h, newmark(), geometry="linear", external=hook)
    ds = implicit_start(solver, hook, s["motion"])
    n = int(round(duration / h))
    res = solver.run(ds, n, Recorder([s["node"]]))
    # the hook's tangent changes only when a tracker amplitude does: the solver reuses the LU in between
    assert res.factorizations < 0.5 * n
    return res.t, res.displacement[:, 0, 3]


def lco_amplitude(t, x, tau, skip_cycles=2):
    """LCO amplitude of a run that starts next to it: per-cycle amplitudes (cycles cut at the run's own
    up-crossings) fitted by ``A_inf + b exp(-t/tau)`` with the frequency domain's attraction time tau
    (linear least squares; the approach to a stable LCO is exponential near it). Returns A_inf, the mean
    of the last 5 cycles and the fit's largest residual."""
    tm, a, _ = upcrossing_cycles(t, x)
    ex = lco_extrapolation(tm, a, tau=tau, skip=skip_cycles)
    return ex.amplitude, float(a[-5:].mean()), ex.residual


def test_lco_implicit_converges_to_explicit():
    """Self-excited forces (RF model of models/aero/truss_girder_synthetic_rf.toml, tracker live) on the
    uniform deck of tests/helpers/decks.py (20 elements, rotary inertia 1e6 kg m^2/m, linear geometry) at
    1.45 U_c (U_c ~ 22.4 m/s): both integrators start in the frequency domain's flutter-branch mode at the
    full-mode LCO (9.61 deg at mid-span, 0.146 Hz), with its steady lag states and the tracker at the
    mode's node amplitudes, and run 240 s (~3 attraction times tau = 1/(omega A dxi/dA) = 81 s of the
    LCO, from the frequency-domain damping slope; a free fit of an explicit run started at 0.85 A gives
    81.4 s). The LCO amplitude of each run is its cycle envelope extrapolated with that tau
    (``lco_amplitude``).

    Why this deck and not small_suspension: its torsional branch is clean (no structural mode near it), so
    the LCO is a single-mode one the frequency domain predicts (an independent check of the explicit
    reference: within 1 %, measured 0.02 %); small_suspension's T-S-1 lies among cable modes (above the
    first 40 modes, all of them C-L-... from 0.36 Hz up), which the aerodynamic forces couple in: a multi-
    mode response with beats, whose stable amplitude needs far longer runs to settle. The implicit runs
    cost ~10 ms a step here (aero hook), the explicit one 0.7 ms steps: ~45 s for the test.

    Implicit (Newmark average acceleration, fully implicit aero hook) at h = T/12.5, T/25, T/50: the
    difference of its LCO amplitude to the explicit one shrinks at every halving of h, by more than 2x
    (measured -0.68 %, -0.16 %, -0.03 %), and is below 0.1 % at T/50. Its difference to the frequency-
    domain LCO shrinks at second order (more than 3x per halving; measured -0.69 %, -0.18 %, -0.044 %:
    3.9x, 4.0x): at an LCO the motion is harmonic, for which the full-mode method is exact, and the
    implicit runs converge to it; the explicit reference sits 0.016 % below it, its own first-order error
    (velocity and apparent-mass terms lagged by a step; on paper_1650m halving its dt halves that gap,
    experiments/dt_study.py). The coarse steps lower the LCO; average acceleration has no algorithmic
    damping of its own, so this is the discretisation error of the coupled structure + lag-state response.
    """
    from taichi_flutter.aero.rational_function import load_rf_toml

    rf = load_rf_toml(RF_FILE)
    s = _lco_setup(rf)
    duration = 240.0
    te, xe, dt_e = _explicit_lco(s, rf, duration)
    A_e, end_e, res_e = lco_amplitude(te, xe, s["tau"])
    assert np.rad2deg(A_e) == pytest.approx(np.rad2deg(s["A_lco"]), rel=0.01)
    period = 1.0 / s["f_lco"]
    diffs, to_fd = [], []
    for per in (12.5, 25.0, 50.0):
        ti, xi = _implicit_lco(s, rf, period / per, duration)
        A_i, end_i, res_i = lco_amplitude(ti, xi, s["tau"])
        diffs.append(A_i / A_e - 1.0)
        to_fd.append(A_i / s["A_lco"] - 1.0)
    d = np.abs(diffs)
    assert d[0] > 2 * d[1] > 4 * d[2], diffs
    assert d[2] < 1e-3, diffs
    e = np.abs(to_fd)
    assert e[0] > 3 * e[1] and e[1] > 3 * e[2] and e[2] < 1e-3, to_fd


# ------------------------------------------------------------------------------------------------------
# the implicit solver's fixed-pattern matrices are the shared library's
# ------------------------------------------------------------------------------------------------------
def test_implicit_fixed_pattern_matrices_equal_the_shared_library():
    """The large-deformation implicit step assembles its reduced matrices into one fixed pattern (speed);
    at a perturbed state of small_suspension (every rigid-link arm turned, 44 slaves) they equal the
    products of the shared library to round-off (1e-13 of the largest entry): the constraint map T, the tangent
    ``StructuralSystem.evaluate(...).K`` (element matrices, springs, ``T^T K T``, rigid-link term), the
    mass ``T^T M(R) T``, the rigid-link term of another force, ``A P`` with ``P = J_l(theta)^-1`` on every
    independent rotation, and ``T^T A T`` of a full-DOF external (aerodynamic) tangent. The internal force
    is the same code on both sides (the same element kernels and assembler): bitwise. The matrices are the
    same products summed in another order (element contributions straight into the pattern vs sparse
    products): an entry is a sum of at most ~50 products of element entries (12x12 blocks, a node joined by
    up to 6 elements, T with rigid-link arms), so the orders differ by at most ~50 eps = 1.1e-14 of the sum
    of the magnitudes, itself at most a few times the largest entry: 1e-13."""
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.time.implicit import ImplicitSolver

    model = load_model(SMALL)
    system = StructuralSystem(model)
    solver = ImplicitSolver(system, 0.01, geometry="large-deformation", dead_load="dead")
    pat = solver._pat
    rng = np.random.default_rng(1)
    st = system.dofs.apply_increment(StructuralState.initial(model), 0.05 * rng.standard_normal(system.dofs.n_free))
    T = system.dofs.transformation(st)

    def close(a, b):
        a, b = (m.toarray() if hasattr(m, "toarray") else np.asarray(m) for m in (a, b))
        assert np.abs(a - b).max() <= 1e-13 * np.abs(b).max()

    close(pat.transformation(st), T)
    f, K = pat.evaluate(st)
    ev = system.evaluate(st, tangent=True)
    np.testing.assert_array_equal(f, ev.f_int)
    close(pat.matrix(K), ev.K)
    close(pat.matrix(pat.mass(solver, st)), T.T @ solver.mass_matrix_full(st.R) @ T)
    g = rng.standard_normal(6 * model.n_nodes)
    close(pat.matrix(pat.link(st, g)), system.dofs.link_geometric_stiffness(st, g))
    theta = 0.3 * rng.standard_normal((model.n_nodes, 3))
    own = system.dofs.free_index[:, 3:]
    nodes = np.flatnonzero((own >= 0).any(axis=1))
    Jinv = rotations.np_left_jacobian_inv(theta[nodes])
    P = np.eye(system.dofs.n_free)
    for k, nd in enumerate(nodes):
        idx = own[nd]
        ok = idx >= 0
        P[np.ix_(idx[ok], idx[ok])] = Jinv[k][np.ix_(ok, ok)]
    A = pat.matrix(K)
    close(pat.matrix(pat.times_theta_jacobian(pat.data_of(A), theta)), A @ P)
    # an external (aerodynamic) tangent on full DOFs: node blocks of a few nodes, slaves and masters
    nodes_ext = np.concatenate([system.dofs.masters[:3], system.dofs.slaves[:3], [mid_node(model)]])
    r_, c_, v_ = [], [], []
    for nd in nodes_ext:
        for a in range(6):
            for b in range(6):
                r_.append(6 * nd + a), c_.append(6 * nd + b), v_.append(rng.standard_normal())
    import scipy.sparse as sp

    Aext = sp.csr_matrix((v_, (r_, c_)), shape=(6 * model.n_nodes, 6 * model.n_nodes))
    close(pat.matrix(pat.reduce_full(Aext, st)), T.T @ Aext @ T)


def mid_node(model):
    deck = np.asarray(model.groups["deck"])
    return int(deck[np.argmin(np.abs(model.coords[deck, 0] - np.median(model.coords[deck, 0])))])
