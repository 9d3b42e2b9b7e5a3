"""Low-pass stiffness damping of the explicit solver (``damping_model="lowpass"``, docs/explicit-solver.md)
against the closed-form Rayleigh ratio ``xi = alpha/(2 w) + beta w/2`` and the stability limit against
its closed forms."""

import numpy as np
import pytest

from taichi_flutter.fem.damping import (lowpass_coefficients, lowpass_cutoff, lowpass_damping_ratio,
                                        rayleigh_coefficients, rayleigh_damping_ratio)
from taichi_flutter.fem.modal import modal_analysis
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.time.explicit import ExplicitSolver, Recorder
from taichi_flutter.time.explicit_stability import damped_limit, lowpass_limit, lowpass_step_matrix

from tests.helpers.decay import log_decrement_ratio
from tests.helpers.models import unit_cantilever


def _discrete_ratio(omega, dt, alpha, beta, cutoff):
    """Damping ratio of the oscillatory eigenvalue pair of one step of the solver's modal recursion:
    lambda = exp((-xi + i sqrt(1 - xi^2)) w_d dt) -> xi = -ln|lambda| / |ln lambda|."""
    lam = np.linalg.eigvals(lowpass_step_matrix(omega, dt, alpha, beta, cutoff))
    lam = lam[np.argmax(np.abs(lam.imag))]
    z = np.log(lam)
    return -z.real / abs(z)


def test_lowpass_keeps_rayleigh_ratios_below_cutoff():
    """Eigenvalues of the discrete step (paper_1650m-like: V-S-1 0.6 rad/s, T-S-1 1.6 rad/s, xi = 0.3 %,
    dt = 1 ms): at both Rayleigh modes the corrected coefficients give the Rayleigh ratio within 0.1 %
    (the rest is the O(w dt) lag of central differences, ~1e-3 w dt relative); every mode up to the
    higher Rayleigh frequency within (w/w_c)^2 + 0.1 % (w_c = 20 x 1.6 rad/s: <= 0.35 %); above, the ratio
    follows the filter's closed form within 0.5 % up to w_c/3 and stays positive (no undamped mode)."""
    w1, w2, xi, dt = 0.6, 1.6, 0.003, 1e-3
    a, b = rayleigh_coefficients(w1, w2, xi, xi)
    cut = lowpass_cutoff(a, b, (w1, w2))
    assert cut[0] == pytest.approx(20 * w2)
    a2, b2 = lowpass_coefficients(a, b, (w1, w2), cut)
    for w in (w1, w2):
        assert _discrete_ratio(w, dt, a2[0], b2[0], cut[0]) == pytest.approx(xi, rel=1e-3)
    for w in np.linspace(0.3, w2, 12):
        ref = rayleigh_damping_ratio(w, a, b)
        got = _discrete_ratio(w, dt, a2[0], b2[0], cut[0])
        assert abs(got / ref - 1) <= (w / cut[0]) ** 2 + 1e-3, w
    for w in np.geomspace(w2, cut[0] / 3, 10):
        got = _discrete_ratio(w, dt, a2[0], b2[0], cut[0])
        assert got == pytest.approx(lowpass_damping_ratio(w, a2[0], b2[0], cut[0]), rel=5e-3)
    for w in np.geomspace(cut[0] / 3, 1500.0, 20):
        assert _discrete_ratio(w, dt, a2[0], b2[0], cut[0]) > 0


def test_lowpass_limit_closed_forms():
    """No filter (cut-off inf): the bisection gives the closed form (2/w)(sqrt(1 + xi^2) - xi) within its
    tolerance 1e-6. With the filter, far above the cut-off (w_max = 1600, w_c = 32 rad/s) the stiffness
    the filter's lag adds is beta w_c K, so the limit tends to 2/(w_max sqrt(1 + beta w_c)) (the damping
    there, (alpha + beta w_c^2)/(2 w) ~ 1e-4, changes it by less than 0.1 %): within 0.5 % (the
    remaining in-phase term beta w^2 w_c/(w_c^2 + w^2) differs from beta w_c by (w_c/w)^2 = 4e-4)."""
    a, b = rayleigh_coefficients(0.6, 1.6, 0.003, 0.003)
    wmax = 1600.0
    xi = rayleigh_damping_ratio(wmax, a, b)
    assert lowpass_limit(wmax, a, b, np.inf)[0] == pytest.approx(damped_limit(wmax, xi), rel=1e-6)
    got = lowpass_limit(wmax, a, b, 32.0)[0]
    assert got == pytest.approx(2 / (wmax * np.sqrt(1 + b * 32.0)), rel=5e-3)
    assert got > 4 * damped_limit(wmax, xi)  # the beta K term no longer sets the step (4.4x here)


@pytest.mark.parametrize("model", ["lowpass", "rayleigh"])
def test_free_decay_of_three_modes(model):
    """Free decay of the 1st, 2nd and 3rd bending modes of a cantilever (linear geometry: modes decouple)
    with Rayleigh damping xi = 2 % at the 1st and 3rd: the log decrement over the recorded cycles gives
    the closed-form Rayleigh ratio alpha/(2 w) + beta w/2 within 2 % for all three (both Rayleigh modes
    and the one between them; lowpass: w_c = 20 x w_3, so (w/w_c)^2 <= 0.25 % and the two Rayleigh modes
    are exact by the correction; the rest is the central-difference lag, O(w dt)); the low-pass run takes
    a step at least 3x longer than the Rayleigh one."""
    model_ = unit_cantilever(10)
    system = StructuralSystem(model_)
    modes = modal_analysis(system, 6, geometry="linear")
    w = modes.omega
    bend = [0, 2, 4]  # the y/z pairs are degenerate (Iy = Iz): one of each pair
    xi = 0.02
    a, b = rayleigh_coefficients(w[0], w[4], xi, xi)
    rec = Recorder([10], ("uy", "uz"), every=1)
    solver = ExplicitSolver(system, 1, "linear", damping=(xi, w[0], w[4]), recorders=[rec], damping_model=model)
    dt = solver.resolve_dt("auto")
    for m in bend:
        period = 2 * np.pi / w[m]
        rec.clear()
        n = int(6.5 * period / dt)
        solver.run(n, dt, state=solver.initial_state(mode=m, amplitude=1e-3, modes=modes))
        got, n_peaks = log_decrement_ratio(rec.data[0])
        assert n_peaks >= 5
        assert got == pytest.approx(rayleigh_damping_ratio(w[m], a, b), rel=0.02), (m, got)
    if model == "lowpass":
        ref = ExplicitSolver(system, 1, "linear", damping=(xi, w[0], w[4]), damping_model="rayleigh")
        assert dt > 3 * ref.resolve_dt("auto")


@pytest.mark.slow  # paper_1650m, 2 geometries x 2 damping models x 150 s (Rayleigh at 0.19 ms): 2 min 51 s (-n 2)
@pytest.mark.parametrize("geometry", ["stress-stiffening", "large-deformation"])
def test_paper_damped_lco_lowpass_equals_rayleigh(geometry):
    """Paper Table 7 cases 5-6 (xi = 0.3 % on V-S-1 and T-S-1) at 40 m/s, started in the frequency-domain
    LCO (the study's start): the mid-span torsional amplitude over the last 5 cycles of 150 s with the
    low-pass model is within 0.5 % of the Rayleigh model's (issue 17). The two differ in the damping of
    the flutter mode by at most (w/w_c)^2 = (1.2/24)^2 of the beta part (~1e-5 absolute) and in the
    modes above ~6 Hz (stiffened by beta w_c = 7 %, lightly damped instead of overdamped), none of which
    carries a flutter motion."""
    from taichi_flutter.analysis.amplitude import upcrossing_cycles
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.study.config import StudyConfig
    from taichi_flutter.study.frequency_cases import frequency_cases
    from taichi_flutter.study.runner import load_rf
    from taichi_flutter.runs.recorders import mid_span_node
    from taichi_flutter.study.time_cases import lco_motions
    from taichi_flutter.time.flutter_start import explicit_start
    from taichi_flutter.time.self_excited import SelfExcitedForces
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    mpath, apath = root / "models/paper_1650m/model.toml", root / "models/aero/truss_girder_synthetic_rf.toml"
    model = load_model(str(mpath))
    rf = load_rf(str(apath), log=lambda s: None)
    xi, U, duration = 0.003, 40.0, 150.0
    config = StudyConfig(str(mpath), str(apath), [U], dampings=(xi,), duration=duration, start="lco")
    fd = frequency_cases(model, rf, config, rf.B)[xi]
    prob = fd["problem"]
    r = prob.rayleigh
    freqs = tuple(float(prob.modes.omega[k]) for k in r["modes"])
    mid = mid_span_node(model, prob.deck.nodes)
    motion = lco_motions(fd, [U])
    assert motion[0] is not None, "no stable frequency-domain LCO at 40 m/s to start from"
    amp = {}
    for damping_model in ("lowpass", "rayleigh"):
        pl = SelfExcitedForces(model, rf, [U], rho=config.rho)
        rec = Recorder([mid], ("rx",), every=20)
        solver = ExplicitSolver(model, 1, geometry, load_case="dead", rayleigh=(r["alpha"], r["beta"]),
                                damping_frequencies=freqs, damping_model=damping_model, plugins=[pl],
                                recorders=[rec])
        solver.set_state(explicit_start(solver, pl, motion))
        dt = solver.resolve_dt("auto")
        solver.run(int(duration / dt), dt)
        t, a = upcrossing_cycles(rec.t, rec.data[0, :, 0])[:2]
        amp[damping_model] = float(np.mean(a[-5:]))
        solver.close()
    assert amp["lowpass"] == pytest.approx(amp["rayleigh"], rel=5e-3), amp
