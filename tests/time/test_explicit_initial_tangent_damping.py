"""Stiffness damping on the initial tangent in large deformation (``rayleigh_stiffness="initial"``: ``beta
K_0 v``, docs/explicit-solver.md, "Damping") against closed forms: the energy a taut string dissipates at a
large amplitude (explicit and implicit solvers), and the Rayleigh ratio of a cantilever's modes."""

import numpy as np
import pytest

from taichi_flutter.fem.damping import rayleigh_coefficients, rayleigh_damping_ratio
from taichi_flutter.fem.modal import modal_analysis
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.model.model_builder import ModelBuilder
from taichi_flutter.time.explicit import ExplicitSolver, Recorder

from tests.helpers.decay import log_decrement_ratio
from tests.helpers.models import unit_cantilever

L, N0, EA, MASS = 10.0, 1.0e4, 1.0e6, 1.0  # half length (m), pretension (N), axial stiffness (N), mass (kg)


def _string():
    """A mass on a taut string between two supports: two trusses of length L, tension N0; the mass moves in
    its plane only (y fixed). Initial tangent at the mass: 2 N0 / L across, 2 EA / L along the string."""
    b = ModelBuilder("taut_string")
    a, m, c = b.node(0.0, 0.0, 0.0), b.node(L, 0.0, 0.0), b.node(2 * L, 0.0, 0.0)
    b.truss(a, m, A=1.0, E=EA, tension=N0)
    b.truss(m, c, A=1.0, E=EA, tension=N0)
    b.fix(a, ["ux", "uy", "uz"])
    b.fix(c, ["ux", "uy", "uz"])
    b.fix(m, ["uy"])
    b.mass(m, MASS)
    return b.build(), m


def _string_run(rayleigh_stiffness, z0, beta, duration=1.5):
    model, mid_id = _string()
    mid = int(np.flatnonzero(model.node_ids == mid_id)[0])
    rec = Recorder([mid], ("uz", "vx", "vz"), every=1)
    solver = ExplicitSolver(model, 1, "large-deformation", rayleigh=(0.0, beta), damping_model="rayleigh",
                            rayleigh_stiffness=rayleigh_stiffness, recorders=[rec], energy_every=1)
    state = solver.initial_state()
    state.u[0, mid, 2] += z0
    dt = 0.5 * solver.resolve_dt("auto")  # the half step: see the test's tolerance
    solver.run(int(duration / dt), dt, state=state)
    bal = solver.energy_balance()
    solver.close()
    return rec, bal, dt


def test_string_dissipates_initial_tangent_energy_at_large_amplitude():
    """Released from 0.2 L across (the tension triples on the way: strongly nonlinear), the damping force of
    the initial tangent is the constant ``beta K_0 v``: the solver's dissipated energy equals ``beta (2 N0/L
    int vz^2 dt + 2 EA/L int vx^2 dt)`` of the recorded velocities (the mass stays on the symmetry line, so
    vx ~ 0) within 1 %: the difference is the central differences' O((w dt)^2 / 6) (the half-step velocity
    in the force, the mid-step one in the account): 0.26 % at half the automatic step with w up to 77 rad/s
    at the amplitude (measured 1.09 / 0.28 / 0.07 % at 1, 1/2, 1/4 of it). The current tangent dissipates
    more (measured +17 %: its stiffness along the motion grows with the stretch, but is back to 2 N0 / L
    where the mass passes the middle fastest), so the option is what decides it (> 10 %)."""
    beta = 2 * 0.01 / np.sqrt(2 * N0 / (L * MASS))  # 1 % of critical at the small-amplitude frequency
    rec, bal, dt = _string_run("initial", 0.2 * L, beta)
    d = rec.data[0]
    vx, vz = d[:, 1], d[:, 2]
    integral = lambda y: float(np.sum(0.5 * (y[1:] + y[:-1])) * dt)  # noqa: E731
    expected = beta * (2 * N0 / L * integral(vz ** 2) + 2 * EA / L * integral(vx ** 2))
    assert abs(d[:, 0]).max() > 0.15 * L  # it did swing at a large amplitude
    assert bal.damping[0] == pytest.approx(expected, rel=1e-2)
    _, bal_current, _ = _string_run("committed", 0.2 * L, beta)
    assert bal_current.damping[0] > 1.1 * bal.damping[0]


def test_cantilever_modes_decay_at_the_rayleigh_ratio():
    """Small free vibrations (1e-4 of the length) of a cantilever in large deformation (nodes with rotations
    in the body frame) with the stiffness damping on the initial tangent: the log decrement of the 1st and
    3rd bending modes gives the closed-form Rayleigh ratio alpha/(2 w) + beta w/2 within 2 % (as the
    linear geometry in test_explicit_damping; at this amplitude K_0 is the tangent to 1e-4)."""
    model = unit_cantilever(10)
    system = StructuralSystem(model)
    modes = modal_analysis(system, 6, geometry="linear")
    w = modes.omega
    xi = 0.02
    a, b = rayleigh_coefficients(w[0], w[4], xi, xi)
    rec = Recorder([10], ("uy", "uz"), every=1)
    solver = ExplicitSolver(system, 1, "large-deformation", damping=(xi, w[0], w[4]), recorders=[rec],
                            damping_model="rayleigh", rayleigh_stiffness="initial")
    dt = solver.resolve_dt("auto")
    for m in (0, 2):
        rec.clear()
        solver.run(int(6.5 * 2 * np.pi / w[m] / dt), dt, state=solver.initial_state(mode=m, amplitude=1e-4,
                                                                                        modes=modes))
        got, n_peaks = log_decrement_ratio(rec.data[0])
        assert n_peaks >= 5
        assert got == pytest.approx(rayleigh_damping_ratio(w[m], a, b), rel=0.02), m
    solver.close()


def test_initial_tangent_damping_is_the_same_in_every_layout():
    """Two string cases (0.1 L and 0.2 L) with the low-pass filter: the layouts give bitwise equal records
    (the K_0 v pass reads the start-of-step velocities before any node moves)."""
    model, mid_id = _string()
    mid = int(np.flatnonzero(model.node_ids == mid_id)[0])
    out = {}
    for layout in ("blocks", "cooperative", "parallel"):
        rec = Recorder([mid], ("ux", "uz"), every=5)
        solver = ExplicitSolver(model, 2, "large-deformation", rayleigh=(0.0, 1e-3), rayleigh_stiffness="initial",
                                damping_cutoff=200.0, recorders=[rec], layout=layout, lanes=2)
        state = solver.initial_state()
        state.u[:, mid, 2] += np.array([0.1, 0.2]) * L
        dt = solver.resolve_dt("auto")
        solver.run(400, dt, state=state)
        out[layout] = rec.data.copy()
        solver.close()
    assert np.array_equal(out["blocks"], out["cooperative"])
    assert np.array_equal(out["blocks"], out["parallel"])


def test_rayleigh_stiffness_is_checked():
    model, _ = _string()
    with pytest.raises(ValueError, match="rayleigh_stiffness"):
        ExplicitSolver(model, 1, "large-deformation", rayleigh=(0.0, 1e-3), rayleigh_stiffness="current")


def _string_energy(model, mid, u, v):
    """Kinetic + strain energy (J) of the string's mass at displacement u (3,), velocity v (3,): the two
    trusses' strain energy EA / (2 L0) (l - L0)^2 from their unstressed length L0 = L / (1 + N0 / EA)."""
    L0 = L / (1.0 + N0 / EA)
    x = model.coords[mid] + u
    e = 0.5 * MASS * float(v @ v)
    for end in (np.zeros(3), np.array([2 * L, 0.0, 0.0])):
        e += 0.5 * EA / L0 * (np.linalg.norm(x - end) - L0) ** 2
    return e


@pytest.mark.parametrize("rayleigh_stiffness", ["initial", "committed"])
def test_implicit_string_dissipation_against_the_closed_form_energy(rayleigh_stiffness):
    """The implicit solver's option of the same name (Newmark average acceleration, h = T/100 at the large
    amplitude): the energy the string loses (kinetic + strain energy in closed form, no solver account)
    equals ``beta int v . K_0 v dt`` of the recorded velocities (trapezoid) within 1 % with the initial
    tangent (the scheme's energy identity holds to O((w h)^2) for the nonlinear string: measured -0.14 %,
    -0.034 % at T/200); the committed tangent loses more than 10 % beyond that (7.23 kJ against 6.16 kJ, as
    the explicit solver's 7.20 against 6.14 kJ)."""
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.time.implicit import ImplicitSolver, Recorder as ImplicitRecorder, newmark

    model, mid_id = _string()
    mid = int(np.flatnonzero(model.node_ids == mid_id)[0])
    beta = 2 * 0.01 / np.sqrt(2 * N0 / (L * MASS))
    h, duration = 2 * np.pi / 77.0 / 100, 1.5
    solver = ImplicitSolver(StructuralSystem(model), h, newmark(), geometry="large-deformation",
                            rayleigh=(0.0, beta), rayleigh_stiffness=rayleigh_stiffness)
    d = np.zeros((model.n_nodes, 6))
    d[mid, 2] = 0.2 * L
    res = solver.run(solver.initial(displacement=d), int(duration / h), ImplicitRecorder([mid]))
    u, v = res.displacement[:, 0, :3], res.velocity[:, 0, :3]
    lost = _string_energy(model, mid, u[0], v[0]) - _string_energy(model, mid, u[-1], v[-1])
    k0 = np.array([2 * EA / L, 0.0, 2 * N0 / L])
    power = (k0 * v ** 2).sum(axis=1)
    expected = beta * float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(res.t)))
    if rayleigh_stiffness == "initial":
        assert lost == pytest.approx(expected, rel=1e-2)
    else:
        assert lost > 1.1 * expected
