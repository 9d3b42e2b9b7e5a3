"""Full-mode and multimode flutter against the 2-DOF section model (frequency/section.py, itself verified
against Lee-Price-Wong and Hodges-Pierce in tests/aero).

Reference identity used throughout: a uniform, simply supported deck (uniform mass m and polar inertia I,
centroid = shear centre, the aerodynamic centre on the beam axis) has vertical and torsional modes of the
same shape sin(pi x / L) (exactly, at the nodes of a uniform mesh with lumped mass). Its generalised
equations on (V-S-1, T-S-1) are the section model's, with the FE frequencies, multiplied by
sum_i L_i sin^2(pi x_i/L) (lumped aerodynamics with the same tributary lengths as the lumped mass), and
the aerodynamic load of this motion, proportional to sin(pi x/L), is orthogonal to every other mode:
full mode = two-mode = section, to round-off and iteration tolerances.
"""

import numpy as np
import pytest

from taichi_flutter.aero.fd import FDTable, read_fd_csv
from taichi_flutter.aero.theodorsen import FlatPlate, flat_plate_fds
from taichi_flutter.frequency.aero_matrices import NodeTransfer
from taichi_flutter.frequency.fullmode import (FullModeSolver, build_problem, deck_mac, linear_flutter,
                                               nonlinear_scan)
from taichi_flutter.frequency.multimode import MultiModeSolver
from taichi_flutter.frequency.section import Section, flutter_analysis, lco_frequency_domain
from tests.helpers.decks import B, I_DECK, M_DECK, TRUSS_DECK, uniform_deck
from tests.helpers.paths import PAPER_MODEL, SYNTHETIC_FD

TIGHT = {"tol_omega": 1e-11, "tol_shape": 1e-8}  # iteration tolerances for the exact identities


@pytest.fixture(scope="module")
def pinned():
    prob = build_problem(uniform_deck(), B=B, n_modes=12)
    iv, it = prob.kinds.index("V"), prob.kinds.index("T")
    return prob, iv, it


def section_of(prob, iv, it, xi=0.0, m=M_DECK, Ip=I_DECK):
    """The equivalent section: FE frequencies, and m, I divided by the share of each mode's (unit)
    generalised mass carried by the deck's translation / polar inertia (the rest, 1.3e-5 of the vertical
    mode, is the bending rotary inertia that the lumped-mass floor adds at the nodes)."""
    f = prob.modes.frequency
    w = prob.deck.tributary
    uh = prob.deck.deck_motion(prob.modes.reduced_shapes[:, iv])[:, 0]
    ua = prob.deck.deck_motion(prob.modes.reduced_shapes[:, it])[:, 2]
    share_h, share_a = np.sum(w * m * uh**2), np.sum(w * Ip * ua**2)
    return Section(B=B, m=m / share_h, I=Ip / share_a, fh=f[iv], fa=f[it], xi_h=xi, xi_a=xi)


@pytest.fixture(scope="module")
def truss():
    """The uniform pinned deck with paper_1650m's equivalent section (decks.TRUSS_DECK), which the
    synthetic truss FD set is made for: its LCOs then stay inside the 1-14 deg levels up to 44 m/s."""
    prob = build_problem(uniform_deck(**TRUSS_DECK), B=B, n_modes=12)
    iv, it = prob.kinds.index("V"), prob.kinds.index("T")
    return prob, iv, it


def truss_section(prob, iv, it):
    return section_of(prob, iv, it, m=TRUSS_DECK["m"], Ip=TRUSS_DECK["Ip"])


@pytest.fixture(scope="module")
def synthetic():
    return read_fd_csv(SYNTHETIC_FD)


# --- (a), (b): linear flutter ------------------------------------------------------------------------
@pytest.mark.parametrize("xi", [0.0, 0.003])
def test_two_mode_and_full_mode_equal_section_model(pinned, xi):
    """(a) two-mode reduction and (b) full mode vs section p-k, Theodorsen flat plate, Rayleigh damping
    on V-S-1/T-S-1 = the section's modal damping. Required 1 %; the identity gives ~1e-5 (Brent and
    frequency-iteration tolerances)."""
    prob0, iv, it = pinned
    prob = build_problem(prob0.model, B=B, n_modes=12, damping=xi) if xi else prob0
    aero = FlatPlate("theodorsen", B=B)
    speeds = np.arange(20.0, 100.0, 5.0)
    ref = flutter_analysis(section_of(prob, iv, it, xi), aero, speeds)
    assert 30 < ref.critical_speed < 90
    two = linear_flutter(MultiModeSolver(prob, aero, modes=[iv, it]), speeds, [iv, it])
    full = linear_flutter(FullModeSolver(prob, aero), speeds, [iv, it])
    for r in (two, full):
        assert r.critical_speed == pytest.approx(ref.critical_speed, rel=1e-4)
        assert r.critical_frequency == pytest.approx(ref.critical_frequency, rel=1e-4)
    # the complex flutter mode (Eqs. 10-12): h and alpha both ~ sin(pi x/L), one phase along the span
    m = full.flutter_mode
    x = m["x"] / m["x"][-1]
    np.testing.assert_allclose(m["alpha_amplitude"], np.sin(np.pi * x), atol=1e-6)
    hs = m["h_amplitude"] / m["h_amplitude"].max()
    np.testing.assert_allclose(hs, np.sin(np.pi * x), atol=1e-6)
    inner = slice(1, -1)
    assert np.ptp(m["h_phase_deg"][inner]) < 1e-4


def test_consistent_aero_matrices_within_one_percent(pinned):
    """Consistent (linear-interpolation) aerodynamic matrices: an O(h^2) change of the generalised
    aerodynamic force on a 40-element mesh: within 1 % of the section model (lumped is exact)."""
    prob0, iv, it = pinned
    prob = build_problem(prob0.model, B=B, n_modes=12, formulation="consistent")
    aero = FlatPlate("theodorsen", B=B)
    speeds = np.arange(20.0, 100.0, 5.0)
    ref = flutter_analysis(section_of(prob, iv, it), aero, speeds).critical_speed
    r = linear_flutter(FullModeSolver(prob, aero), speeds, [it])
    assert r.critical_speed == pytest.approx(ref, rel=1e-2)
    assert r.critical_speed != pytest.approx(ref, rel=1e-6)  # it is a different discretisation


def test_multimode_converges_to_full_mode():
    """Clamped deck (bending shapes no longer the torsion's sine, so aerodynamic forces couple all
    symmetric modes): multimode -> full mode as N grows; N >= 20 within 1 % (measured ~4e-7)."""
    prob = build_problem(uniform_deck(ends="clamped"), B=B, n_modes=40)
    aero = FlatPlate("theodorsen", B=B)
    iv, it = prob.kinds.index("V"), prob.kinds.index("T")
    speeds = np.arange(30.0, 90.0, 5.0)
    full = linear_flutter(FullModeSolver(prob, aero), speeds, [it]).critical_speed
    err = {}
    for N in (2, 8, 20, 40):
        mm = MultiModeSolver(prob, aero, modes=[iv, it] if N == 2 else N)
        err[N] = abs(linear_flutter(mm, speeds, [it]).critical_speed / full - 1)
    assert err[2] > err[8] > err[20] >= err[40] - 1e-9
    assert err[2] > 1e-5  # the coupling is real
    assert err[20] < 1e-2 and err[40] < 1e-4


def test_multimode_converges_on_paper_model():
    """paper_1650m: multimode of the 20 lowest modes within 1 % of full mode (measured
    0.11 %; 0.013 % at 40 modes), synthetic truss FDs at 1 deg."""
    path = PAPER_MODEL
    from taichi_flutter.model import load_model

    model = load_model(path)
    prob = build_problem(model, B=32.0, n_modes=40)
    assert "T-S-1" in prob.labels, prob.labels
    aero = read_fd_csv(SYNTHETIC_FD)
    j = prob.resolve_mode("T-S-1")
    speeds = np.arange(22.0, 31.0, 2.0)  # brackets the 27.0 m/s of the synthetic set's 1 deg level
    full = linear_flutter(FullModeSolver(prob, aero), speeds, [j]).critical_speed
    assert full is not None
    for N, tol in ((20, 1e-2), (40, 1e-3)):
        u = linear_flutter(MultiModeSolver(prob, aero, modes=N), speeds, [j]).critical_speed
        assert u == pytest.approx(full, rel=tol)


def test_tracking_through_cable_modes_on_paper_model():
    """paper_1650m: T-S-1 (0.190 Hz) sits in a cluster of cable and lateral modes (0.180-0.197
    Hz) that it crosses as the wind lowers its frequency. Regressions of three failures seen there:
    the start at 20 m/s must find the same branch as at 24 m/s (same critical speed, 1e-6), and the
    nonlinear scan at 34-38 m/s (where the branch crosses the 0.1798 Hz cable mode C-L-S-3 at 1-6 deg)
    must not land on the undamped cable mode (|xi| > 1e-5, and the damping still falling with speed at
    every amplitude)."""
    path = PAPER_MODEL
    from taichi_flutter.model import load_model

    prob = build_problem(load_model(path), B=32.0, n_modes=30)
    assert "T-S-1" in prob.labels, prob.labels
    aero = read_fd_csv(SYNTHETIC_FD)
    j = prob.resolve_mode("T-S-1")
    s = FullModeSolver(prob, aero)
    a = linear_flutter(s, np.arange(20.0, 33.0, 4.0), [j]).critical_speed
    b = linear_flutter(s, np.arange(24.0, 33.0, 4.0), [j]).critical_speed
    assert a is not None and a == pytest.approx(b, rel=1e-6)
    nl = nonlinear_scan(s, np.array([34.0, 36.0, 38.0]), np.deg2rad([1.0, 2.0, 4.0, 6.0]), j, progress=False)
    assert nl.converged.all()
    assert np.all(np.abs(nl.damping) > 1e-5)
    assert np.all(np.diff(nl.damping, axis=1) < 0)  # the flutter branch: damping falls with speed
    # the branch does cross the cable mode in this window (at 1-6 deg: 0.1803-0.1815 -> 0.1781-0.1792 Hz)
    f_cable = prob.modes.frequency[prob.resolve_mode("C-L-S-3")]
    assert np.all(nl.frequency[:, 0] > f_cable) and np.all(nl.frequency[:, -1] < f_cable)


# --- (c): tracking through a frequency crossing -------------------------------------------------------
def test_tracking_survives_frequency_crossing():
    """V-A-1 (sin 2 pi x/L, 4 f_V1) sits 6 % below T-S-1; with wind the torsional branch falls through it
    between 30 and 40 m/s (a true crossing: the shapes are orthogonal, the local aerodynamics cannot
    couple them). The full-mode T-S-1 branch must stay the section model's torsional branch at every
    speed (frequency 1e-4, damping 1e-5: no swap at the crossing), keep MAC < 1e-3 with V-A-1 and
    > 0.8 with T-S-1 through the crossing (U <= 40 m/s; it turns heave-like after flutter, f_T/f_V = 4.3, as the
    section's), and V-A-1 its own shape; same critical speed as the section (1e-4)."""
    prob = build_problem(uniform_deck(fh=0.038), B=B, n_modes=12)
    f = prob.modes.frequency
    it, iv = prob.kinds.index("T"), prob.kinds.index("V")
    iva = [j for j in range(len(f)) if prob.kinds[j] == "V"][1]
    assert 0.9 * f[it] < f[iva] < f[it]
    aero = FlatPlate("theodorsen", B=B)
    speeds = np.arange(20.0, 200.0, 10.0)
    solver = FullModeSolver(prob, aero)
    res = linear_flutter(solver, speeds, [it, iva], tol=1e-11)
    bt, bva = res.branches
    ft, fva = bt.frequency, bva.frequency
    ok = np.isfinite(ft) & np.isfinite(fva)
    assert (ft[ok][0] > fva[ok][0]) and np.any(ft[ok] < fva[ok]), "the branches must cross"
    ref = flutter_analysis(section_of(prob, iv, it), aero, speeds)
    jt = int(np.argmin(np.abs(ref.frequency[:, 0] - f[it])))
    np.testing.assert_allclose(ft, ref.frequency[jt], rtol=1e-4)
    np.testing.assert_allclose(bt.damping, ref.damping[jt], atol=1e-5)
    xt, xva = prob.modes.reduced_shapes[:, it], prob.modes.reduced_shapes[:, iva]
    for U, p in zip(speeds, bt.points):
        assert deck_mac(solver, p.x, xva) < 1e-3
        if U <= 40:
            assert deck_mac(solver, p.x, xt) > (0.9 if U <= 30 else 0.8)
    for p in bva.points:
        if p is not None:
            assert deck_mac(solver, p.x, xt) < 1e-3 and deck_mac(solver, p.x, xva) > 0.9
    assert res.critical_speed == pytest.approx(ref.critical_speed, rel=1e-4)
    assert res.critical_branch == prob.mode_name(it)


# --- (d): nonlinear --------------------------------------------------------------------------------------
def test_amplitude_independent_fds_give_linear_speed_at_every_amplitude(pinned):
    """A table of three identical flat-plate levels (1, 5, 10 deg): the nonlinear scan (amplitude-shape
    iteration and all) must give xi(A, U) = the linear damping at every amplitude (1e-7), hence the same
    critical speed at every amplitude."""
    prob, iv, it = pinned
    Vr = np.linspace(1.0, 40.0, 80)
    fds = flat_plate_fds(2 * np.pi / Vr, "theodorsen", "B-down")
    table = FDTable.from_arrays(Vr, {k: np.stack([v] * 3) for k, v in fds.items()}, B=B, convention="B-down",
                                amplitudes=np.deg2rad([1.0, 5.0, 10.0]))
    speeds = np.arange(30.0, 70.0, 5.0)
    solver = FullModeSolver(prob, table)
    lin = linear_flutter(solver, speeds, [it])
    nl = nonlinear_scan(solver, speeds, np.deg2rad([1.0, 3.0, 7.0, 10.0]), it, progress=False)
    assert nl.converged.all()
    for k in range(len(nl.amplitudes)):
        np.testing.assert_allclose(nl.damping[k], lin.branches[0].damping, atol=1e-7)
    d = nl.damping
    i = int(np.argmax(d[0] < 0))
    U0 = [speeds[i - 1] + d[k, i - 1] / (d[k, i - 1] - d[k, i]) * (speeds[i] - speeds[i - 1]) for k in range(len(d))]
    assert np.ptp(U0) < 1e-5 and abs(U0[0] - lin.critical_speed) < 0.5


def test_uniform_amplitude_shape_equals_section_lco(truss, synthetic):
    """Exact equivalence: with every deck node at the amplitude A (shape "uniform"), all nodes see the
    FDs at (U*, A); the deck's generalised equations are then the section model's at A, so
    xi_j(A, U) = the section's damping map (1e-7) and the LCO amplitudes found by the same linear
    interpolation agree to 1e-6 deg (with Brent refinement: the same zeros of a finer interpolant)."""
    prob, iv, it = truss
    speeds = np.arange(30.0, 46.0, 2.0)
    amps = np.deg2rad(np.arange(1.0, 15.0, 1.0))
    sec = lco_frequency_domain(truss_section(prob, iv, it), synthetic, speeds, amps)
    for solver in (MultiModeSolver(prob, synthetic, modes=[iv, it]), FullModeSolver(prob, synthetic)):
        nl = nonlinear_scan(solver, speeds, amps, it, shape_mode="uniform", refine=False, progress=False, **TIGHT)
        np.testing.assert_allclose(nl.damping, sec.damping, atol=1e-7)
        got = np.array([e["amplitude_deg"] for e in nl.lco if e["stable"]])
        np.testing.assert_allclose(got, np.rad2deg(sec.stable_amplitude), atol=1e-6)
        assert all(e["stable"] for e in nl.lco)  # soft flutter: every LCO stable
    few = speeds[::3]
    nl = nonlinear_scan(MultiModeSolver(prob, synthetic, modes=[iv, it]), few, amps, it, shape_mode="uniform",
                        progress=False)
    fine = lco_frequency_domain(truss_section(prob, iv, it), synthetic, few, np.deg2rad(np.arange(1.0, 14.01, 0.1)))
    np.testing.assert_allclose([e["amplitude_deg"] for e in nl.lco], np.rad2deg(fine.stable_amplitude), atol=5e-3)


class WeightedAero:
    """The section-model aerodynamics equivalent to a deck with amplitude shape |phi| (phi the common
    sine mode): Q_eq(K, A) = sum_i w_i Q(K, A |phi_i|) / sum_i w_i, w_i = L_i phi_i^2 (tributary length
    times the mode squared: the generalised-force weight), node amplitudes clamped to the FD levels as
    the deck's."""

    def __init__(self, aero, w, shape):
        self.nt = NodeTransfer(aero)
        self.w, self.shape = w / w.sum(), shape
        self.amplitudes = aero.amplitudes
        self.B = aero.B

    def transfer(self, K, amplitude=None):
        K = np.atleast_1d(K)
        out = [np.einsum("i,iab->ab", self.w, self.nt(k, amplitude * self.shape)) for k in K]
        return np.array(out)


def test_mode_shape_amplitude_equals_weighted_section(truss, synthetic):
    """Eqs. 16-18 per node: the two-mode reduction with the amplitude shape held at the structural mode's
    (Eq. 18) is exactly the section model with FDs averaged along the span with weight L_i phi_i^2 at
    amplitudes A |phi_i| (damping maps to 1e-7). With the shape iterated (the paper's full method) the
    full-mode LCOs stay within 1 % of it: the span-wise variation of the FDs couples higher modes only
    weakly (measured < 0.05 %). Sect. 2.2 reading: the 3D LCO amplitude at x_max is *larger* than the
    section's at the same speed, because the deck away from x_max vibrates at smaller amplitudes where
    the synthetic FDs are more unstable (mean weighting 8/(3 pi) of A for a sine shape)."""
    prob, iv, it = truss
    speeds = np.arange(30.0, 46.0, 2.0)
    amps = np.deg2rad(np.arange(1.0, 15.0, 1.0))
    deck = prob.deck
    phi = np.abs(deck.deck_motion(prob.modes.reduced_shapes[:, it])[:, 2])
    shape = phi / phi.max()
    eq = WeightedAero(synthetic, deck.tributary * shape**2, shape)
    sec = lco_frequency_domain(truss_section(prob, iv, it), eq, speeds, amps)
    two = nonlinear_scan(MultiModeSolver(prob, synthetic, modes=[iv, it]), speeds, amps, it, shape_mode="fixed",
                         refine=False, progress=False, **TIGHT)
    np.testing.assert_allclose(two.damping, sec.damping, atol=1e-7)
    full = nonlinear_scan(FullModeSolver(prob, synthetic), speeds, amps, it, progress=False)
    a_full = np.array([e["amplitude_deg"] for e in full.lco])
    a_two = np.array([e["amplitude_deg"] for e in nonlinear_scan(
        MultiModeSolver(prob, synthetic, modes=[iv, it]), speeds, amps, it, shape_mode="fixed",
        progress=False).lco])
    np.testing.assert_allclose(a_full, a_two, rtol=1e-2)
    uniform = lco_frequency_domain(truss_section(prob, iv, it), synthetic, speeds, amps)
    assert np.all(a_full > np.rad2deg(uniform.stable_amplitude))
    # span-wise amplitude of an LCO (Fig. 15): A_r at x_max, the shape elsewhere, zero at the supports
    e = full.lco[len(full.lco) // 2]
    span = e["span"]["alpha_deg"]
    assert span.max() == pytest.approx(e["amplitude_deg"], rel=1e-9)
    assert span[0] == pytest.approx(0.0, abs=1e-9) and span[-1] == pytest.approx(0.0, abs=1e-9)


def test_unstable_lco_is_classified(truss, synthetic):
    """Stability: damping increasing with amplitude = stable LCO. Reversing the amplitude order of the
    synthetic levels (FDs of level 15 - A at A) turns every soft-flutter LCO into an unstable one."""
    prob, iv, it = truss
    lv = synthetic.levels
    names = synthetic.available
    Vr = lv[0].Vr
    fds = {n: np.stack([lv[-1 - k].fds[n] for k in range(len(lv))]) for n in names}
    reversed_table = FDTable.from_arrays(Vr, fds, B=B, convention="B-up", amplitudes=synthetic.amplitudes)
    speeds = np.arange(30.0, 40.0, 4.0)
    amps = np.deg2rad(np.arange(1.0, 15.0, 1.0))
    nl = nonlinear_scan(MultiModeSolver(prob, reversed_table, modes=[iv, it]), speeds, amps, it,
                        shape_mode="uniform", progress=False)
    assert nl.lco and not any(e["stable"] for e in nl.lco)


def test_nested_and_merged_schemes_agree(truss, synthetic):
    """The paper's double loop (frequency converged before each shape update) and the merged iteration
    have the same fixed point: xi within 1e-6, fewer solves merged."""
    prob, iv, it = truss
    speeds = np.array([32.0, 36.0])
    amps = np.deg2rad([2.0, 6.0, 10.0])
    a = nonlinear_scan(FullModeSolver(prob, synthetic), speeds, amps, it, scheme="merged", refine=False,
                       progress=False, **TIGHT)
    b = nonlinear_scan(FullModeSolver(prob, synthetic), speeds, amps, it, scheme="nested", refine=False,
                       progress=False, **TIGHT)
    np.testing.assert_allclose(a.damping, b.damping, atol=1e-6)
    assert a.iterations.sum() <= b.iterations.sum()


def test_rayleigh_damping_of_the_chosen_modes(pinned):
    """Eqs. 13-15: the two Rayleigh modes get exactly the given ratios (branch starts)."""
    prob0, iv, it = pinned
    prob = build_problem(prob0.model, B=B, n_modes=12, damping=(0.002, 0.005), rayleigh_modes=(iv + 1, it + 1))
    s = FullModeSolver(prob, FlatPlate("theodorsen", B=B))
    for j, xi in ((iv, 0.002), (it, 0.005)):
        lam, _ = s.start(j)
        assert -lam.real / abs(lam) == pytest.approx(xi, rel=1e-9)
