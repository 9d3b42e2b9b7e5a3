"""Implicit integrators (taichi_flutter.time.implicit) against closed forms and independent references.

Amplification of a linear step: for an undamped SDOF x'' + w^2 x = 0 and step h (Omega = w h), the
displacements of every scheme here obey a linear recurrence whose characteristic polynomial is
(Chung & Hulbert 1993, Eq. 17 ff., written out from the three step equations)

    (z - 1)^2 [(1 - am) z + am] + Omega^2 [(1 - af) z + af] {(1 - gamma) + gamma z + (z - 1)[(1/2 - beta) + beta z]} = 0.

Its principal roots z = rho e^{+-i Omega_bar} give the spectral radius rho and the numerical frequency
Omega_bar / h. Closed forms used below: average acceleration rho = 1, Omega_bar = 2 atan(Omega / 2)
(period elongation Omega / Omega_bar); HHT (Hilber, Hughes & Taylor 1977, am = 0, af = alpha,
gamma = 1/2 + alpha, beta = (1 + alpha)^2 / 4): rho(Omega -> inf) = (1 - alpha)/(1 + alpha);
generalised-alpha (Chung & Hulbert 1993): rho(Omega -> inf) = rho_inf. The solver's own roots are read
from its displacement history by an exact linear-prediction (Prony) fit of the recurrence order.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import ellipk

from taichi_flutter.conventions import GRAVITY
from taichi_flutter.fem import rotations
from taichi_flutter.fem.modal import modal_analysis
from taichi_flutter.fem.static import solve_static
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.model.model_builder import ModelBuilder
from taichi_flutter.time.algorithmic_damping import characteristic_roots, principal_root as principal
from taichi_flutter.time.implicit import (ImplicitSolver, Recorder, generalized_alpha, hht, newmark)
from tests.helpers.models import unit_cantilever


# ------------------------------------------------------------------------------------------------------
# models
# ------------------------------------------------------------------------------------------------------
def sdof(m=2.0, k=50.0):
    """Mass m on an axial spring k (a truss of EA = k, L = 1 along x): exactly linear even with
    large-deformation kinematics as long as it moves along x."""
    b = ModelBuilder("sdof")
    g = b.node(0.0, 0.0, 0.0)
    b.fix(g)
    n = b.node(1.0, 0.0, 0.0)
    b.fix(n, ["uy", "uz"])
    b.truss(g, n, A=1.0, E=k)
    b.mass(n, mass=m)
    return b.build()


def prony_roots(x, order):
    """Roots of the order-``order`` linear recurrence that ``x`` obeys (least squares)."""
    X = np.stack([x[order - 1 - j: len(x) - 1 - j] for j in range(order)], axis=1)
    c = np.linalg.lstsq(X, x[order:], rcond=None)[0]
    return np.roots(np.concatenate([[1.0], -c]))


def run_sdof(scheme, Omega, geometry="linear", n_steps=14, m=2.0, k=50.0):
    w = np.sqrt(k / m)
    solver = ImplicitSolver(StructuralSystem(sdof(m, k)), Omega / w, scheme, geometry=geometry)
    res = solver.run(solver.initial(displacement=np.array([1e-3]), velocity=np.array([2e-3 * w])), n_steps,
                     Recorder([1]))
    return res.displacement[:, 0, 0]


# ------------------------------------------------------------------------------------------------------
# linear amplification: closed forms
# ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("geometry", ["linear", "large-deformation"])
@pytest.mark.parametrize("Omega", [0.1, 0.5, 1.0, 2.0])
def test_average_acceleration_period_elongation(Omega, geometry):
    """Average acceleration: no amplitude decay, numerical frequency 2 atan(Omega/2)/h: within 1e-6
    (the 1 % asked for is far looser; the recurrence is exact)."""
    z = prony_roots(run_sdof(newmark(), Omega, geometry), 2)
    zp = principal(z)
    assert abs(zp) == pytest.approx(1.0, abs=1e-8)
    elongation = Omega / np.angle(zp)
    assert elongation == pytest.approx(Omega / (2.0 * np.arctan(Omega / 2.0)), rel=1e-6)


def test_closed_form_polynomial_against_known_amplification():
    """time.algorithmic_damping (the closed form the solver is checked against below and experiments/
    dt_study.py uses) against independent closed forms: average acceleration rho = 1 and period elongation
    Omega / (2 atan(Omega/2)) - 1; HHT rho(inf) = (1 - alpha)/(1 + alpha); generalised-alpha rho(inf) =
    rho_inf (approached monotonically, within 2e-4 at Omega = 1e6); Newmark with gamma = 1/2 + g,
    beta = (1 + g)^2/4: damping ratio g Omega / 2 for small Omega (Hughes 1987, Sect. 9.3) -- to 1e-9 and
    1 % (the last a first-order expansion)."""
    from taichi_flutter.time.algorithmic_damping import numerical_damping

    for Om in (0.1, 1.0, 3.0):
        nd = numerical_damping(newmark(), Om)
        assert nd["spectral_radius"] == pytest.approx(1.0, abs=1e-9)
        assert nd["period_elongation"] == pytest.approx(Om / (2 * np.arctan(Om / 2)) - 1, rel=1e-9)
    for scheme, rho in ((hht(0.1), 0.9 / 1.1), (hht(1 / 3), 0.5), (generalized_alpha(0.5), 0.5),
                        (generalized_alpha(0.8), 0.8)):
        # where the roots coincide at infinity (rho_inf = 0.5: a triple root) they converge as Omega^(-2/3):
        # measured 1.6e-2 ... 1.6e-4 of rho_inf from Omega = 1e3 to 1e6 (HHT 0.1: as Omega^-2, 2.7e-12)
        err = [abs(np.abs(characteristic_roots(scheme, Om)).max() / rho - 1) for Om in (1e3, 1e4, 1e5, 1e6)]
        assert all(a > b for a, b in zip(err, err[1:])) and err[-1] < 2e-4, (scheme.name, err)
    g = 0.005
    nd = numerical_damping(newmark(0.5 + g, 0.25 * (1 + g) ** 2), 0.02)
    assert nd["damping_ratio"] == pytest.approx(g * 0.02 / 2, rel=0.01)


SCHEMES = [hht(0.05), hht(0.1), hht(1.0 / 3.0), generalized_alpha(0.5), generalized_alpha(0.8),
           generalized_alpha(0.3)]


@pytest.mark.parametrize("scheme", SCHEMES, ids=lambda s: s.name)
@pytest.mark.parametrize("Omega", [0.3, 1.0, 3.0])
def test_alpha_methods_spectral_radius_and_frequency(scheme, Omega):
    """HHT and generalised-alpha: spectral radius and numerical frequency of the principal roots equal
    those of the closed-form characteristic polynomial (1 % asked; 1e-6 met)."""
    z = principal(prony_roots(run_sdof(scheme, Omega), 3))
    ref = principal(characteristic_roots(scheme, Omega))
    assert abs(z) == pytest.approx(abs(ref), rel=1e-6)
    assert np.angle(z) == pytest.approx(np.angle(ref), rel=1e-6)


@pytest.mark.parametrize("scheme,rho_inf", [(hht(0.1), 0.9 / 1.1), (hht(1.0 / 3.0), 0.5),
                                            (generalized_alpha(0.5), 0.5), (generalized_alpha(0.8), 0.8)],
                         ids=lambda v: v.name if hasattr(v, "name") else f"{v:.3f}")
def test_spectral_radius_at_infinity(scheme, rho_inf):
    """Omega = 1e4: spectral radius of the solver's amplification (largest root modulus) within 1 % of
    (1 - alpha)/(1 + alpha) (HHT) and rho_inf (Chung & Hulbert)."""
    x = run_sdof(scheme, 1.0e4, n_steps=10)
    rho = np.abs(prony_roots(x / np.abs(x).max(), 3)).max()
    assert rho == pytest.approx(rho_inf, rel=1e-2)


def test_rayleigh_damping_decay_sdof():
    """Mass- and stiffness-proportional damping: the decay per cycle of the average-acceleration
    response matches xi = alpha/(2 w) + beta w / 2 (0.5 %; h = T/200: the scheme's own damping error is
    O(Omega^2) ~ 1e-3 relative)."""
    m, k = 2.0, 50.0
    w = np.sqrt(k / m)
    xi_a, xi_b = 0.01, 0.02
    rayleigh = (2 * xi_a * w, 2 * xi_b / w)
    h = 2 * np.pi / w / 200
    solver = ImplicitSolver(StructuralSystem(sdof(m, k)), h, newmark(), geometry="linear", rayleigh=rayleigh)
    res = solver.run(solver.initial(displacement=np.array([1e-3])), 60, Recorder([1]))
    z = principal(prony_roots(res.displacement[:, 0, 0], 2))
    xi_num = -np.log(abs(z)) / np.hypot(np.log(abs(z)), np.angle(z))
    assert xi_num == pytest.approx(xi_a + xi_b, rel=5e-3)


# ------------------------------------------------------------------------------------------------------
# linear beam: modal frequencies, energy
# ------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def beam():
    system = StructuralSystem(unit_cantilever(12, mass_per_length=1.0))
    modes = modal_analysis(system, 4, geometry="linear")
    return system, modes


@pytest.mark.parametrize("mode", [0, 1, 2])
@pytest.mark.parametrize("scheme", [newmark(), hht(0.1), generalized_alpha(0.6)], ids=lambda s: s.name)
def test_linear_beam_free_vibration_matches_modal_frequency(beam, mode, scheme):
    """Cantilever released from a mode shape: the response stays in that mode, oscillating at the modal
    frequency as the scheme transforms it (closed-form roots at Omega = omega_k h): 1e-6 (the
    uncorrected modal frequency is matched within the scheme's elongation, ~0.3 % here)."""
    system, modes = beam
    w = modes.omega[mode]
    h = 2 * np.pi / modes.omega[0] / 40
    solver = ImplicitSolver(system, h, scheme, geometry="linear")
    shape = modes.reduced_shapes[:, mode]
    res = solver.run(solver.initial(displacement=1e-3 * shape / np.abs(shape).max()), 24, Recorder([12]))
    order = 2 if scheme.alpha_f == 0 and scheme.alpha_m == 0 else 3
    z = principal(prony_roots(res.displacement[:, 0, 2], order))
    ref = principal(characteristic_roots(scheme, w * h))
    assert np.angle(z) / h == pytest.approx(np.angle(ref) / h, rel=1e-6)
    assert abs(z) == pytest.approx(abs(ref), rel=1e-6)
    if mode == 0:
        assert np.angle(z) / h == pytest.approx(w, rel=1e-2)


def test_average_acceleration_conserves_energy_linear_undamped(beam):
    """Linear, undamped, several modes excited by an initial velocity field, 400 steps with Omega_max
    far above 1: E = v^T M v / 2 + q^T K q / 2 constant to 1e-10 (trapezoidal rule: exact in exact
    arithmetic); HHT dissipates (its decrease need not be monotonic in this norm)."""
    system, modes = beam
    h = 2 * np.pi / modes.omega[0] / 30
    v0 = np.zeros((system.model.n_nodes, 6))
    v0[:, 2] = np.linspace(0.0, 1.0, system.model.n_nodes) ** 2
    v0[:, 1] = 0.3 * np.sin(np.linspace(0.0, 3 * np.pi, system.model.n_nodes))
    energies = {}
    for scheme in (newmark(), hht(0.1)):
        solver = ImplicitSolver(system, h, scheme, geometry="linear")
        ds = solver.initial(velocity=v0)
        E = []
        for _ in range(400):
            E.append(0.5 * ds.v @ (solver.M0 @ ds.v) + 0.5 * ds.q @ (solver.K_ref @ ds.q))
            ds, _ = solver.step(ds)
        energies[scheme.name] = np.array(E)
    E_nm = energies[newmark().name]
    assert np.abs(E_nm / E_nm[0] - 1.0).max() < 1e-10
    E_h = energies[hht(0.1).name]
    assert E_h[-1] < 0.99 * E_h[0]


def test_stress_stiffening_taut_string_frequency():
    """Prestressed cable (20 trusses, tension H, fixed ends): stress-stiffening transient from mode 1
    oscillates at omega_1 = (pi/L) sqrt(H/m) (lumped-string discretisation: 2 n sin(pi/2n) correction,
    0.1 %), with the average-acceleration elongation taken out; large deformation at small amplitude
    gives the same frequency (0.1 %)."""
    L, H, mpl, n = 10.0, 1.0e4, 2.0, 20
    b = ModelBuilder("string")
    ids = [b.node(L * i / n, 0.0, 0.0) for i in range(n + 1)]
    for i in range(n):
        b.truss(ids[i], ids[i + 1], A=1e-4, E=2e11, mass_per_length=mpl, tension=H)
    b.fix(ids[0]), b.fix(ids[-1])
    for i in ids[1:-1]:
        b.fix(i, ["ux", "uy"])
    system = StructuralSystem(b.build())
    eq = solve_static(system, None, n_steps=1)  # the prestressed state (already in equilibrium)
    w_exact = np.pi / L * np.sqrt(H / mpl) * (2 * n / np.pi) * np.sin(np.pi / (2 * n))  # lumped string
    h = 2 * np.pi / w_exact / 50
    shape = np.zeros((system.model.n_nodes, 6))
    shape[:, 2] = 1e-4 * np.sin(np.pi * system.model.coords[:, 0] / L)
    for geometry in ("stress-stiffening", "large-deformation"):
        solver = ImplicitSolver(system, h, newmark(), geometry=geometry, state0=eq.state)
        res = solver.run(solver.initial(displacement=shape), 30, Recorder([n // 2]))
        z = principal(prony_roots(res.displacement[:, 0, 2], 2))
        w_num = 2.0 * np.tan(np.angle(z) / 2.0) / h  # undo the elongation: Omega = 2 tan(Omega_bar / 2)
        assert w_num == pytest.approx(w_exact, rel=1e-3), geometry


# ------------------------------------------------------------------------------------------------------
# finite rotations
# ------------------------------------------------------------------------------------------------------
def rigid_pendulum(d, theta0, m=3.0):
    """Point mass m on a rigid (rigid-link) arm of length d from a pivot with free rotation about y,
    released from theta0 (measured from hanging down)."""
    b = ModelBuilder("pendulum")
    p = b.node(0.0, 0.0, 0.0)
    b.fix(p, ["ux", "uy", "uz", "rx", "rz"])
    s = b.node(d * np.sin(theta0), 0.0, -d * np.cos(theta0))
    b.rigid_link(p, [s])
    b.mass(s, mass=m)
    b.load_case("gravity", gravity=1.0)
    return b.build()


def zero_crossing_times(t, x):
    i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    return t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])


@pytest.mark.parametrize("theta0", [1.0, 2.5])
def test_rigid_pendulum_large_amplitude_period(theta0):
    """Rigid pendulum, amplitude 1 and 2.5 rad: period 4 sqrt(d/g) K(sin^2(theta0/2)) (complete elliptic
    integral) within 0.1 % at h = T/100 (the scheme's own error is O(h^2): 3e-4 for the linear case);
    the mass stays on its circle (exact rigid-link kinematics) to 1e-12."""
    d = 2.0
    T = 4.0 * np.sqrt(d / GRAVITY) * ellipk(np.sin(theta0 / 2.0) ** 2)
    system = StructuralSystem(rigid_pendulum(d, theta0))
    solver = ImplicitSolver(system, T / 100, newmark(), dead_load="gravity")
    res = solver.run(solver.initial(), 125, Recorder([1]))
    x = res.displacement[:, 0, 0] + d * np.sin(theta0)
    z = res.displacement[:, 0, 2] - d * np.cos(theta0)
    tc = zero_crossing_times(res.t, x)
    assert len(tc) >= 1
    # first upward crossing at 3T/4 from the release (at rest at +theta0: swings through -x first)
    assert tc[0] == pytest.approx(0.75 * T, rel=1e-3)
    assert np.abs(np.hypot(x, z) - d).max() < 1e-12
    assert res.iterations.max() <= 4


def test_full_and_modified_newton_agree_and_full_converges_quadratically():
    """Rigid pendulum at 2.5 rad: full and modified Newton (the default) give the same history to 1e-7
    of the arm (same convergence test); full Newton's residual falls quadratically (each relative
    residual below 10 x the square of the previous, once below 1e-2) and needs at most 3 corrections;
    HHT (alpha = 0.05) runs the same problem and dissipates: after half a period the mass turns back
    lower than with Newmark (which returns to within 1e-6 d of the mirror height), by less than 5 % of d."""
    d, th = 2.0, 2.5
    system = StructuralSystem(rigid_pendulum(d, th))
    T = 4.0 * np.sqrt(d / GRAVITY) * ellipk(np.sin(th / 2.0) ** 2)
    runs = {}
    for newton in ("full", "modified"):
        solver = ImplicitSolver(system, T / 100, newmark(), dead_load="gravity", newton=newton)
        ds = solver.initial()
        hist = []
        for _ in range(50):
            ds, info = solver.step(ds)
            hist.append(info["history"])
        runs[newton] = (ds.state.u[1].copy(), hist)
    np.testing.assert_allclose(runs["full"][0], runs["modified"][0], atol=1e-7 * d)
    for h in runs["full"][1]:
        assert len(h) - 1 <= 3
        for a, b in zip(h[:-1], h[1:]):
            if a < 1e-2:
                assert b < 10 * a * a + 1e-12
    solver = ImplicitSolver(system, T / 100, hht(0.05), dead_load="gravity")
    ds = solver.initial()
    for _ in range(50):
        ds, _ = solver.step(ds)
    z_nm, z_hht = runs["full"][0][2], ds.state.u[1][2]
    assert abs(z_nm) < 1e-6 * d  # u_z = 0: the mirror image of the release height
    assert -5e-2 * d < z_hht < z_nm


def test_step_cuts_reach_the_step_end():
    """A step that does not converge in max_iterations (here 2, at h = T/20 and 2.5 rad) is split into
    half steps: the run still reaches t = T/2 exactly, with cuts reported, and the mass turns back within
    1 % of d of its mirror height."""
    d, th = 2.0, 2.5
    system = StructuralSystem(rigid_pendulum(d, th))
    T = 4.0 * np.sqrt(d / GRAVITY) * ellipk(np.sin(th / 2.0) ** 2)
    solver = ImplicitSolver(system, T / 20, newmark(), dead_load="gravity", max_iterations=2)
    ds, cuts = solver.initial(), 0
    for _ in range(10):
        ds, info = solver.step(ds)
        cuts += info["cuts"]
    assert cuts > 0
    assert ds.t == pytest.approx(T / 2, rel=1e-12)
    assert abs(ds.state.u[1, 2]) < 1e-2 * d


def test_torque_free_rigid_body_against_euler_equations():
    """Asymmetric rigid body (principal inertias 1, 2, 3 kg m^2 along rotated axes) spinning freely at
    ~2 rad/s about an axis near the unstable middle axis: R(t) after 1.5 s against an independent RK
    integration of Euler's equations (body frame, rtol 1e-12). Second-order convergence (the error
    falls by 4 +- 20 % when h halves) and an error below 2e-3 rad at h = 0.01 s; angular momentum
    R J0 R^T w stays within 1e-3 of its initial value."""
    Q = rotations.np_exp_so3(np.array([0.3, -0.2, 0.5]))
    Jb = np.diag([1.0, 2.0, 3.0])
    J0 = Q @ Jb @ Q.T  # inertia tensor in global axes at the reference
    b = ModelBuilder("body")
    c = b.node(0.0, 0.0, 0.0)
    s = b.node(1.0, 0.0, 0.0)
    b.rigid_link(c, [s])
    model = b.build()
    system = StructuralSystem(model)
    system.mass.rotational[0] = J0  # full tensor (ModelBuilder nodal masses are diagonal)
    system.mass.translational[0] = 1.0
    w0 = Q @ np.array([0.1, 2.0, 0.05])
    v0 = np.zeros((2, 6))
    v0[0, 3:] = w0
    t_end = 1.5

    def body_rhs(t, y):  # body angular velocity W, rotation matrix R (9)
        W = y[:3]
        R = y[3:].reshape(3, 3)
        dW = np.linalg.solve(Jb, -np.cross(W, Jb @ W))
        dR = R @ rotations.np_skew(W)
        return np.concatenate([dW, dR.ravel()])

    ref = solve_ivp(body_rhs, (0.0, t_end), np.concatenate([Q.T @ w0, Q.ravel()]), rtol=1e-12, atol=1e-12)
    R_ref = ref.y[3:, -1].reshape(3, 3) @ Q.T  # body frame at t -> rotation from the reference
    errors = []
    for h in (0.02, 0.01):
        solver = ImplicitSolver(system, h, newmark())
        ds = solver.initial(velocity=v0)
        pi0 = J0 @ w0
        for _ in range(int(round(t_end / h))):
            ds, _ = solver.step(ds)
            R = ds.state.R[0]
            pi = R @ J0 @ R.T @ ds.kin.velocity[0, 3:]
            assert np.linalg.norm(pi - pi0) < 1e-3 * np.linalg.norm(pi0)
        errors.append(np.linalg.norm(rotations.np_log_so3(ds.state.R[0] @ R_ref.T)))
    assert errors[1] < 2e-3
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.2)


def pinned_rod(L, n, theta0, EI, EA=1.0e6, m=1.0):
    """Uniform beam pinned at its top (translations fixed; rotation free about y only), straight at
    theta0 from hanging down, in the x-z plane."""
    b = ModelBuilder("rod pendulum")
    E = EA
    b.material("m", E=E, G=E / 2.6, density=0.0)
    b.section("s", A=EA / E, Iy=EI / E, Iz=EI / E, J=2 * EI / E, material="m", mass_per_length=m,
              polar_mass_per_length=1e-3 * m)
    s, c = np.sin(theta0), np.cos(theta0)
    ids = [b.node(L * i / n * s, 0.0, -L * i / n * c) for i in range(n + 1)]
    for i in range(n):
        b.beam(ids[i], ids[i + 1], "s", orientation=(c, 0.0, s))
    b.fix(ids[0], ["ux", "uy", "uz", "rx", "rz"])
    b.load_case("gravity", gravity=1.0)
    return b.build()


def test_stiff_rod_pendulum_against_elliptic_closed_form():
    """Stiff uniform rod (8 beam elements, EI = 1e3, EA = 1e6; bending 130 times faster than the swing)
    released from 1.2 rad: a physical pendulum with the lumped masses' I and first moment m d, period
    4 sqrt(I/(m g d)) K(sin^2(theta0/2)). The first upward zero crossing of the tip (at 3T/4) within
    0.2 % at h = T/100, and second-order convergence of its error (ratio 4 +- 20 % from T/50)."""
    L, n, th = 1.0, 8, 1.2
    model = pinned_rod(L, n, th, EI=1.0e3)
    system = StructuralSystem(model)
    mt = system.mass.translational[:, 0]
    r = np.linalg.norm(model.coords, axis=1)
    I = float((mt * r**2).sum() + system.mass.rotational[:, 1, 1].sum())
    md = float((mt * r).sum())
    T = 4.0 * np.sqrt(I / (md * GRAVITY)) * ellipk(np.sin(th / 2) ** 2)
    errors = []
    for div in (50, 100):
        solver = ImplicitSolver(system, T / div, newmark(), dead_load="gravity")
        res = solver.run(solver.initial(), int(0.8 * div), Recorder([n]))
        tc = zero_crossing_times(res.t, res.displacement[:, 0, 0] + model.coords[n, 0])
        errors.append(tc[0] / (0.75 * T) - 1.0)
    assert abs(errors[1]) < 2e-3
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.2)


def test_flexible_beam_swing_converges_at_second_order():
    """Flexible beam (10 elements, EI = 0.1, EA = 1e6) hanging from a pin, set spinning rigidly at
    6 rad/s: it swings through 3 rad, bending on the way. Generalised-alpha (rho_inf = 0.7: the
    unresolved axial modes are damped; average acceleration is not energy-stable for such stiff
    nonlinear problems, Simo & Tarnow 1992). Tip position at t = 0.8 s against the same scheme at h/8:
    errors C h^2 give |x_h - x_h/8| / |x_h/2 - x_h/8| = (63/64)/(15/64) = 4.2 (+- 25 %); error at
    h = 0.04 s below 4 % of the length."""
    L, n = 1.0, 10
    model = pinned_rod(L, n, 0.0, EI=0.1)
    system = StructuralSystem(model)
    w0 = np.array([0.0, 6.0, 0.0])
    v0 = np.zeros((n + 1, 6))
    v0[:, 3:] = w0
    v0[:, :3] = np.cross(w0, model.coords)
    t_end, h0 = 0.8, 0.04
    tips, swing = {}, 0.0
    for div in (1, 2, 8):
        h = h0 / div
        solver = ImplicitSolver(system, h, generalized_alpha(0.7), dead_load="gravity")
        res = solver.run(solver.initial(velocity=v0), int(round(t_end / h)), Recorder([n], every=div))
        tips[div] = res.displacement[-1, 0, :3] + model.coords[n]
        swing = max(swing, np.abs(res.displacement[:, 0, 4]).max())
    e1 = np.linalg.norm(tips[1] - tips[8])
    e2 = np.linalg.norm(tips[2] - tips[8])
    assert swing > 2.5
    assert e1 < 4e-2 * L
    assert e1 / e2 == pytest.approx(63.0 / 15.0, rel=0.25)


def test_mattiasson_by_dynamic_relaxation():
    """Mattiasson's cantilever, alpha = P L^2/EI = 5, the tip load applied at t = 0 and the motion
    damped out (mass-proportional Rayleigh damping critical for the unloaded first mode, generalised-alpha
    rho_inf = 0.5 to kill the unresolved axial modes; average acceleration is energy-unstable here and
    diverges after ~100 steps): w/L = 0.71379, u/L = 0.38763 within 0.5 % (20 elements)."""
    model = unit_cantilever(20, tip_force=-5.0, mass_per_length=1.0)
    system = StructuralSystem(model)
    w1 = 3.516  # first bending frequency of the unloaded beam, EI = m = L = 1
    solver = ImplicitSolver(system, 0.1, generalized_alpha(0.5), dead_load="tip", rayleigh=(2.0 * w1, 0.0))
    res = solver.run(solver.initial(), 80, Recorder([20]))
    tip = res.displacement[-1, 0]
    assert -tip[2] == pytest.approx(0.71379, rel=5e-3)
    assert -tip[0] == pytest.approx(0.38763, rel=5e-3)
    assert np.abs(res.velocity[-1, 0, :3]).max() < 1e-6


# ------------------------------------------------------------------------------------------------------
# external-force hook
# ------------------------------------------------------------------------------------------------------
class MaxwellLag:
    """A Maxwell element (spring k2 in series with a dashpot c) on node 1, DOF ux, written as a lag
    state the way aerodynamic lag states are: phi' = -lam phi + x', F = -k2 phi, lam = k2/c, advanced by
    the exponential integrator exact for motion linear over the step. ``force`` uses the committed phi
    and the trial x only; ``commit`` stores the new phi."""

    def __init__(self, k2, c, x0):
        self.k2, self.lam = k2, k2 / c
        self.phi, self.x_old, self.t_old, self.calls, self.commits = 0.0, x0, 0.0, 0, 0

    def _advance(self, kin):
        x, dt = kin.state.u[1, 0], kin.t - self.t_old  # the step length from the committed time
        if dt <= 0.0:
            return self.phi
        e = np.exp(-self.lam * dt)
        return e * self.phi + (1 - e) / (self.lam * dt) * (x - self.x_old)

    def force(self, kin):
        self.calls += 1
        f = np.zeros((kin.state.u.shape[0], 6))
        f[1, 0] = -self.k2 * self._advance(kin)
        return f

    def commit(self, kin):
        self.commits += 1
        self.phi = self._advance(kin)
        self.x_old, self.t_old = kin.state.u[1, 0], kin.t


@pytest.mark.parametrize("geometry", ["linear", "large-deformation"])
def test_external_lag_state_hook_against_closed_form(geometry):
    """SDOF (m, k) plus a Maxwell element through the hook: the 3-state linear system
    (x, v, phi) has the exact solution expm(A t) y0; h = T/100, two periods: within 1 % of the initial
    displacement (the scheme's phase error is ~4e-3 here), and the hook is committed once per step."""
    m, k, k2, c = 2.0, 50.0, 20.0, 1.5
    w = np.sqrt(k / m)
    h = 2 * np.pi / w / 100
    x0 = 1e-3
    hook = MaxwellLag(k2, c, x0)
    solver = ImplicitSolver(StructuralSystem(sdof(m, k)), h, newmark(), geometry=geometry, external=hook)
    res = solver.run(solver.initial(displacement=np.array([x0])), 200, Recorder([1]))
    from scipy.linalg import expm
    A = np.array([[0.0, 1.0, 0.0], [-k / m, 0.0, -k2 / m], [0.0, 1.0, -k2 / c]])
    exact = np.array([(expm(A * t) @ np.array([x0, 0.0, 0.0]))[0] for t in res.t])
    assert np.abs(res.displacement[:, 0, 0] - exact).max() < 1e-2 * x0
    assert hook.commits == 200
    assert abs(exact[-1]) < 0.8 * x0  # the element really damps


def test_time_dependent_callable_load():
    """A plain callable f(t, state): harmonic force on the SDOF from rest, undamped, below resonance:
    x(t) = F/k / (1 - r^2) (sin(W t) - r sin(w t)) with r = W/w; h = T/200: 1 % of the peak."""
    m, k = 2.0, 50.0
    w = np.sqrt(k / m)
    W, F = 0.6 * w, 3.0
    n_nodes = 2

    def load(t, state):
        f = np.zeros((n_nodes, 6))
        f[1, 0] = F * np.sin(W * t)
        return f

    h = 2 * np.pi / w / 200
    solver = ImplicitSolver(StructuralSystem(sdof(m, k)), h, newmark(), geometry="linear", external=load)
    res = solver.run(solver.initial(), 600, Recorder([1]))
    r = W / w
    exact = F / k / (1 - r**2) * (np.sin(W * res.t) - r * np.sin(w * res.t))
    assert np.abs(res.displacement[:, 0, 0] - exact).max() < 1e-2 * np.abs(exact).max()
