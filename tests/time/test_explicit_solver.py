"""Explicit central-difference solver: closed forms, published values and self-consistency with stated
references and tolerances (each test's docstring). Small models, a few seconds each (compile included)."""

from dataclasses import replace

import numpy as np
import pytest

from taichi_flutter.fem.modal import modal_analysis
from taichi_flutter.fem.state import StructuralState
from taichi_flutter.fem.static import solve_static
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.model.model_builder import ModelBuilder
from taichi_flutter.time.explicit import ExplicitSolver, Recorder
from taichi_flutter.time.explicit_plugins import ConstantNodalForce
from taichi_flutter.time.explicit_stability import SAFETY, power_iteration_omega_max
from tests.helpers.models import unit_cantilever
from tests.helpers.paths import SMALL_MODEL

def cable_beam():
    """A prestressed cable-beam: a 60 m steel girder (6 elements) on two pinned ends, hung from a sagging
    prestressed cable (12 trusses) through hangers attached at rigid-link arms 4 m to each side, under
    gravity; the dead-load equilibrium (Newton) is saved as the model's initial state."""
    b = ModelBuilder("cable_beam")
    b.material("steel", E=2.0e11, G=8.0e10, density=7850.0)
    b.section("girder", A=0.05, Iy=0.02, Iz=0.2, J=0.01, material="steel", mass_per_length=2000.0,
              polar_mass_per_length=4000.0)
    span, n = 60.0, 6
    deck = [b.node(span * i / n, 0.0, 0.0) for i in range(n + 1)]
    for i in range(n):
        b.beam(deck[i], deck[i + 1], "girder", orientation=(0.0, 0.0, 1.0))
    b.fix(deck[0], ["ux", "uy", "uz", "rx"])
    b.fix(deck[-1], ["uy", "uz", "rx"])
    for side, y in ((0, -4.0), (1, 4.0)):
        xs = np.linspace(0.0, span, 2 * n + 1)
        zs = 8.0 + 6.0 * (2 * xs / span - 1.0) ** 2 - 6.0
        cab = [b.node(x, y, z) for x, z in zip(xs, zs)]
        for i in range(2 * n):
            b.truss(cab[i], cab[i + 1], A=0.01, E=2.0e11, mass_per_length=80.0, tension_only=True, tension=4.0e5)
        b.fix(cab[0], ["ux", "uy", "uz"])
        b.fix(cab[-1], ["ux", "uy", "uz"])
        for i in range(1, n):
            arm = b.node(span * i / n, y, 0.0)
            b.rigid_link(deck[i], [arm])
            b.truss(arm, cab[2 * i], A=0.001, E=2.0e11, mass_per_length=10.0, tension_only=True, tension=5.0e4)
    b.group("deck", deck)
    b.load_case("dead", gravity=1.0)
    model = b.build()
    system = StructuralSystem(model)
    eq = solve_static(system, "dead", n_steps=4, force_tol=1e-12)
    return replace(model, initial_displacement=eq.displacements)


@pytest.fixture(scope="module")
def cable_model():
    return cable_beam()


def test_mattiasson_dynamic_relaxation():
    """Large-deformation dynamic relaxation (mass-proportional damping near critical for mode 1) under
    the dead tip load alpha = P L^2/EI = 5 reaches Mattiasson's (1981) tip w/L = 0.71379, u/L = 0.38763
    (docs/references.md) within 0.5 % (20 elements, as the static test)."""
    model = unit_cantilever(20, tip_force=-5.0)
    system = StructuralSystem(model)
    w1 = modal_analysis(system, 1).omega[0]
    solver = ExplicitSolver(system, 1, "large-deformation", load_case="tip", rayleigh=(2.0 * w1, 0.0))
    res = solver.run(int(25.0 / solver.resolve_dt("auto")), "auto")
    tip = res.state.displacements(0)[-1]
    assert not solver.info["equilibrated"]  # the reference state is not in equilibrium: no correction
    assert -tip[2] == pytest.approx(0.71379, rel=5e-3)
    assert -tip[0] == pytest.approx(0.38763, rel=5e-3)
    assert np.abs(res.state.v).max() < 1e-6  # at rest


def test_saved_equilibrium_does_not_drift(cable_model):
    """From the saved dead-load equilibrium, no wind, no perturbation: every node moves < 1e-6 m over 1e4
    steps, in all three geometries (the initial residual, Newton tolerance and round-off, is cancelled by
    equilibrate="auto" and reported)."""
    system = StructuralSystem(cable_model)
    for geometry in ("large-deformation", "stress-stiffening", "linear"):
        solver = ExplicitSolver(system, 2, geometry, load_case="dead")
        assert solver.info["equilibrated"] and solver.info["initial_residual"] < 1e-9
        res = solver.run(10_000, "auto")
        drift = np.abs(res.state.u - solver.initial.u[None]).max()
        assert drift < 1e-6, (geometry, drift)


def test_small_suspension_does_not_drift():
    """models/small_suspension at its saved equilibrium: deck drift < 1e-6 m over 1e4 steps (large
    deformation)."""
    from taichi_flutter.model.toml_io import load_model

    model = load_model(SMALL_MODEL)
    solver = ExplicitSolver(model, 1, "large-deformation", load_case="dead",
                            recorders=[Recorder(model.groups["deck"], ("uy", "uz"), every=500)])
    res = solver.run(10_000, "auto")
    deck = res.recorders[0].data[0]
    assert np.abs(deck - deck[0]).max() < 1e-6
    # a second run() call goes on from the last sample without recording it again (the samples stay
    # uniform: a repeated one shifts every later sample's time in an analysis that takes dt from t[1] - t[0])
    solver.run(1_000, "auto")
    t = res.recorders[0].t
    assert len(t) == 23 and np.allclose(np.diff(t), t[1] - t[0], rtol=1e-9, atol=0.0)


def test_case_alone_equals_case_in_batch(cable_model):
    """Case i run alone equals case i inside a batch of 16 (per-case damping and perturbation amplitudes).

    Alone on the batch's lanes (default: 4): the same code on the same lanes as the batch (lanes do not mix),
    so equal to round-off of nothing; held to 1e-12 relative (measured 0, bitwise).

    The default single-case path (1 lane, scalar code) is different arithmetic: LLVM targets the host CPU,
    so FMA contraction and vector width differ from the multi-lane code and by machine. Its tolerance is
    derived from this run's sensitivity to round-off, measured here: the same alone run with the
    perturbation amplitude changed by one ulp gives ``s1`` (relative to the response; 3.6e-11 on an AVX-512
    Xeon, an amplification of 1.6e5 over 2000 steps of
    this nonlinear cable-beam response). One step of the two codes differs by about c = 10 ulps of the state (the
    update's two multiply-adds plus the force's difference, scaled by (omega dt)^2 <= 1 at half the
    critical step). Differences made at different steps do not align (the measured difference is a few
    times ``s1``, far below ``n c s1``), so they add as a random walk: ``sqrt(n) c s1`` (1.6e-8 with the
    value above). Measured: 2e-12 (development machine), 1.06e-10 (CI machine), 2.9e-10 (AVX-512 Xeon). The
    discretisation error is orders above either: halving dt changes this response by 6e-4 of its
    amplitude. The multi-lane singles use the batch's kernel
    layout (``blocks``): a single block could otherwise get the ``cooperative`` layout, another kernel,
    contracted differently (tests/time/test_explicit_layouts.py). ``damping_model="rayleigh"``: with the
    low-pass model the mesh's highest modes are lightly damped instead of overdamped, so the 1-lane
    round-off, amplified at the first slack/taut switch of a hanger (steps 200-500), reaches 5.7e-8 of the
    response after 2000 steps (measured, the same in every layout)."""
    C = 16
    n_steps = 2000
    amps = np.linspace(0.01, 0.3, C)
    alpha = np.linspace(0.0, 0.05, C)
    beta = np.linspace(0.0, 2e-4, C)
    system = StructuralSystem(cable_model)
    modes = modal_analysis(system, 2, state=StructuralState.initial(cable_model),
                           f_ext=system.external_force("dead"))
    batch = ExplicitSolver(system, C, "large-deformation", load_case="dead", rayleigh=(alpha, beta),
                           damping_model="rayleigh")
    dt = 0.5 * batch.critical_dt()
    rb = batch.run(n_steps, dt, state=batch.initial_state(mode=1, amplitude=amps, modes=modes))

    def alone(i, lanes, amplitude):
        one = ExplicitSolver(system, 1, "large-deformation", load_case="dead", rayleigh=(alpha[i], beta[i]),
                             lanes=lanes, layout="blocks" if lanes else "auto", damping_model="rayleigh")
        r1 = one.run(n_steps, dt, state=one.initial_state(mode=1, amplitude=amplitude, modes=modes))
        return r1.state.u[0] - one.initial.u

    du9 = rb.state.u[9] - batch.initial.u
    W = batch.lanes
    s1 = np.abs(alone(9, W, amps[9] * (1 + np.finfo(float).eps)) - du9).max() / np.abs(du9).max()
    scalar_tol = np.sqrt(n_steps) * 10 * max(s1, np.finfo(float).eps)  # no amplification: s1 = eps
    for i, lanes, tol in ((0, W, 1e-12), (9, W, 1e-12), (15, W, 1e-12), (9, None, scalar_tol)):
        du = rb.state.u[i] - batch.initial.u
        np.testing.assert_allclose(alone(i, lanes, amps[i]), du, rtol=0, atol=tol * np.abs(du).max())


def test_dt_above_limit_is_refused_and_bound_is_conservative(cable_model):
    """The Gershgorin bound of omega_max is >= sqrt of the largest eigenvalue of M^-1 K (power iteration
    on the reduced tangent at the initial state) and within 1.5x of it (the element bound is >= too); dt above the damped limit
    (2/omega_max)(sqrt(1 + xi^2) - xi) is refused naming both numbers; dt='auto' = SAFETY x the limit
    (``damping_model="rayleigh"``: beta K unfiltered, the model this limit is for)."""
    system = StructuralSystem(cable_model)
    st0 = StructuralState.initial(cable_model)
    f = system.external_force("dead")
    K = system.initial_tangent(st0, "large-deformation", f_ext=f)
    M = system.mass_matrix(st0)
    w_power = power_iteration_omega_max(K, M)
    beta = 2e-4
    solver = ExplicitSolver(system, 2, "large-deformation", load_case="dead", rayleigh=([0.0, 0.0], [0.0, beta]),
                            damping_model="rayleigh")
    sb = solver.stability()
    assert w_power <= sb.omega_max <= 1.5 * w_power
    assert solver.stability("element").omega_max >= w_power  # the element bound: rigorous too, looser
    xi = beta * sb.omega_max / 2.0
    limit = (2.0 / sb.omega_max) * (np.sqrt(1.0 + xi**2) - xi)
    assert solver.critical_dt() == pytest.approx(limit, rel=1e-12)
    assert solver.resolve_dt("auto") == pytest.approx(SAFETY * limit, rel=1e-12)
    with pytest.raises(ValueError, match=r"dt = .* exceeds the critical time step") as err:
        solver.run(10, 1.01 * limit)
    assert f"{1.01 * limit:.6g}" in str(err.value) and f"{limit:.6g}" in str(err.value)


def test_power_iteration_against_lumped_beam_closed_form():
    """Power iteration on a free-free lumped beam element pair vs docs/references.md's omega_max^2 =
    EI/(m L^4) max(48 + 6/a, 2/a) for a single element with nodal rotary inertia J = a m L^3 (1e-8),
    checking the oracle used by the test above."""
    L, EI, m, a = 2.0, 3.0, 5.0, 0.05
    k = EI / L**3 * np.array([[12, 6 * L, -12, 6 * L], [6 * L, 4 * L**2, -6 * L, 2 * L**2],
                              [-12, -6 * L, 12, -6 * L], [6 * L, 2 * L**2, -6 * L, 4 * L**2]])
    M = np.diag([m * L / 2, a * m * L**3, m * L / 2, a * m * L**3])
    import scipy.sparse as sp

    w = power_iteration_omega_max(sp.csr_matrix(k), sp.csr_matrix(M), tol=1e-14)
    assert w**2 == pytest.approx(EI / (m * L**4) * max(48 + 6 / a, 2 / a), rel=1e-8)


def test_unstable_case_is_reported_and_others_finish(cable_model):
    """Case 2 gets a huge nodal load at a deck node (it leaves the displacement bound); it is reported
    (case, time, node) and frozen, and the other cases equal a run without it to 1e-12."""
    system = StructuralSystem(cable_model)
    deck = cable_model.groups["deck"]
    node = int(deck[3])
    F = np.zeros((3, 1, 6))
    F[2, 0, 2] = 1e12
    kw = dict(load_case="dead", rayleigh=(0.02, 0.0), bound=5.0)
    bad = ExplicitSolver(system, 3, "large-deformation", plugins=[ConstantNodalForce([node], F)], **kw)
    good = ExplicitSolver(system, 3, "large-deformation", **kw)
    dt = 0.5 * good.critical_dt()
    rb = bad.run(3000, dt)
    rg = good.run(3000, dt)
    assert len(rb.instabilities) == 1
    inst = rb.instabilities[0]
    assert inst.case == 2 and 0.0 < inst.t < 3000 * dt and inst.node == node
    assert str(inst).startswith("case 2: unstable at t =")
    np.testing.assert_allclose(rb.state.u[:2], rg.state.u[:2], rtol=0, atol=1e-12)
    assert np.all(np.isfinite(rb.state.u))


def test_rayleigh_free_decay_log_decrement():
    """Free decay of the first mode of a cantilever with Rayleigh damping xi = 2 % at modes 1 and 3:
    logarithmic decrement over 8 cycles delta = 2 pi xi / sqrt(1 - xi^2) within 5 % (linear geometry:
    the damping ratio is amplitude-independent)."""
    model = unit_cantilever(10)
    system = StructuralSystem(model)
    modes = modal_analysis(system, 4, geometry="linear")
    w = modes.omega
    xi = 0.02
    rec = Recorder([10], ("uz",), every=5)
    solver = ExplicitSolver(system, 1, "linear", damping=(xi, w[0], w[2]), recorders=[rec])
    period = 2 * np.pi / w[0]
    dt = solver.resolve_dt("auto")
    solver.run(int(8.5 * period / dt), dt, state=solver.initial_state(mode=0, amplitude=0.01, modes=modes))
    z = rec.data[0, :, 0]
    peaks = [i for i in range(1, len(z) - 1) if z[i] > z[i - 1] and z[i] >= z[i + 1] and z[i] > 0]
    delta = np.log(z[peaks[0]] / z[peaks[-1]]) / (len(peaks) - 1)
    assert len(peaks) >= 7
    assert delta == pytest.approx(2 * np.pi * xi / np.sqrt(1 - xi**2), rel=0.05)


def test_linear_energy_is_conserved():
    """Undamped linear run over 1e5 steps: the leapfrog energy E = 1/2 v(n-1/2) M v(n+1/2) + 1/2 q K q
    (conserved exactly by central differences for a linear system) stays within 0.1 % of its initial
    value (measured ~1e-12); a frame perturbed in modes 1 and 3 (displacement) plus an initial velocity."""
    model = unit_cantilever(8)
    system = StructuralSystem(model)
    modes = modal_analysis(system, 4, geometry="linear")
    solver = ExplicitSolver(system, 1, "linear")
    st = solver.initial_state(mode=2, amplitude=0.002, modes=modes)
    st.v[0, -1, 1] = 0.01
    st.u[0] += 0.01 * modes.shapes[0][:, :3]
    dt = solver.resolve_dt("auto")
    K = solver.plan.constant.K_red
    M = system.mass_matrix(StructuralState.reference(model.n_nodes))
    dm = system.dofs

    def energy(s_prev, s_next):
        q = dm.restrict(np.concatenate([s_prev.u[0] - solver.initial.u, rotations_log(s_prev.R[0])], axis=1))
        v0 = dm.restrict(np.concatenate([s_prev.v[0], s_prev.omega[0]], axis=1))
        v1 = dm.restrict(np.concatenate([s_next.v[0], s_next.omega[0]], axis=1))
        return 0.5 * v0 @ (M @ v1) + 0.5 * q @ (K @ q)

    solver.run(1, dt, state=st)  # velocities now at half steps
    energies = []
    for _ in range(5):
        s0 = solver.get_state()
        s1 = solver.run(1, dt).state
        energies.append(energy(s0, s1))
        solver.run(20_000 - 1, dt)
    energies = np.array(energies)
    assert np.abs(energies / energies[0] - 1.0).max() < 1e-3


def rotations_log(R):
    from taichi_flutter.fem.rotations import np_log_so3

    return np_log_so3(R)


def test_gravity_step_load_on_pinned_cable_beam_matches_static(cable_model):
    """Dynamic relaxation of the cable-beam from its saved state with 20 % more gravity (a per-case
    constant load through ConstantNodalForce) reaches the static Newton solution under 1.2 g within
    0.1 % of the extra sag (large deformation; heavy mass damping)."""
    system = StructuralSystem(cable_model)
    st0 = StructuralState.initial(cable_model)
    extra = 0.2 * system.external_force("dead").reshape(-1, 6)
    nodes = np.flatnonzero(np.abs(extra).max(axis=1) > 0)
    nodes = nodes[system.dofs.master_of[nodes] < 0]
    # loads at rigid-link slaves move to their masters with r x F (the plug-in nodes must be masters)
    F = extra[nodes].copy()
    for s, m in zip(system.dofs.slaves, system.dofs.masters):
        k = int(np.flatnonzero(nodes == m)[0])
        r = cable_model.coords[s] + st0.u[s] - cable_model.coords[m] - st0.u[m]
        F[k, :3] += extra[s, :3]
        F[k, 3:] += np.cross(r, extra[s, :3])
    w1 = modal_analysis(system, 1, state=st0, f_ext=system.external_force("dead")).omega[0]
    solver = ExplicitSolver(system, 1, "large-deformation", load_case="dead", rayleigh=(1.5 * w1, 0.0),
                            plugins=[ConstantNodalForce(nodes, F[None])])
    dt = solver.resolve_dt("auto")
    res = solver.run(int(30 * 2 * np.pi / w1 / dt / 4), dt)
    ref = solve_static(system, None, state0=st0, f_ext=1.2 * system.external_force("dead"), n_steps=2)
    deck = cable_model.groups["deck"]
    extra_sag = ref.state.u[deck, 2] - st0.u[deck, 2]
    got = res.state.u[0, deck, 2] - st0.u[deck, 2]
    np.testing.assert_allclose(got, extra_sag, rtol=0, atol=1e-3 * np.abs(extra_sag).max())


def test_compile_before_a_run_changes_nothing():
    """The run layer calls ``ExplicitSolver.compile()`` before its timed loop (so ``run_wall_s`` and
    ``case_steps_per_s`` exclude the JIT compile): a run after ``compile()`` must equal the same run without
    it bitwise (same kernels, same lanes): state, clock, recorder samples and the energy account. A linear
    cantilever: the zero-step launch is the same code in every geometry, and this one compiles in seconds."""
    model = unit_cantilever(10)
    system = StructuralSystem(model)
    modes = modal_analysis(system, 6, geometry="linear")
    w = modes.omega

    def run(compile_first):
        rec = Recorder([10], ("uy", "uz"), every=7)
        solver = ExplicitSolver(system, 2, "linear", damping=(np.array([0.0, 0.02]), w[0], w[4]),
                                recorders=[rec], energy_every=1)
        solver.set_state(solver.initial_state(mode=0, amplitude=1e-3, modes=modes))
        if compile_first:
            solver.compile()
        r = solver.run(300, solver.resolve_dt("auto"))
        return r, solver.step, solver.time, solver.energy_history()

    (ra, sa, ta, ea), (rb, sb, tb, eb) = run(False), run(True)
    assert (sa, ta) == (sb, tb) == (300, ra.state.t)
    np.testing.assert_array_equal(ra.state.u, rb.state.u)
    np.testing.assert_array_equal(ra.state.v, rb.state.v)
    np.testing.assert_array_equal(ra.recorders[0].data, rb.recorders[0].data)
    np.testing.assert_array_equal(ea[0], eb[0])
    np.testing.assert_array_equal(ea[1], eb[1])
    assert ra.recorders[0].data.shape[1] == 300 // 7 + 1
