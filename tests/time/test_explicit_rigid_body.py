"""Rigid clusters of the explicit solver's large-deformation path against the closed forms of a free rigid
body (docs/explicit-solver.md, "Rotations"): the torque-free symmetric top (Euler's equations), and an
unsymmetric cluster whose centre of mass is off its master node (uniform motion of the centre of mass,
conserved kinetic energy and angular momentum)."""

import numpy as np
import pytest

from taichi_flutter.fem import rotations
from taichi_flutter.model.model_builder import ModelBuilder
from taichi_flutter.time.explicit import ExplicitSolver, ExplicitState

DT = 1e-3
DURATION = 10.0


def _body(slaves):
    """A master node at the origin (mass 2 kg, principal inertia (1, 1, 2.75) kg m^2 on the global axes)
    with rigid-link slaves ``[(x, y, z, m), ...]`` (isotropic point masses)."""
    b = ModelBuilder("free rigid body")
    master = b.node(0.0, 0.0, 0.0)
    b.mass(master, 2.0, (1.0, 1.0, 2.75))
    ids = []
    for x, y, z, m in slaves:
        ids.append(b.node(x, y, z))
        b.mass(ids[-1], m)
    b.rigid_link(master, ids)
    return b.build()


def _start(model, v, omega):
    """Rigid-body state at t = 0: the master's velocity ``v`` and spatial angular velocity ``omega``."""
    N = model.n_nodes
    r = model.coords - model.coords[0]
    vel = np.asarray(v, float)[None, :] + np.cross(np.asarray(omega, float)[None, :], r)
    return ExplicitState(np.zeros((1, N, 3)), np.tile(np.eye(3), (1, N, 1, 1)), vel[None],
                         np.tile(np.asarray(omega, float), (1, N, 1)))


def _half_step_body_velocity(state, dt):
    """Body angular velocity and frame of the master at the half step of the state's velocities
    (``R(t - dt/2) = R(t) exp(-dt/2 Omega)``)."""
    R = state.R[0, 0]
    Om = R.T @ state.omega[0, 0]
    return Om, R @ rotations.np_exp_so3(-0.5 * dt * Om)


def test_torque_free_symmetric_top_precesses_at_the_closed_form_rate():
    """Two slaves of 0.5 kg at +-0.5 m on the z axis make the cluster a symmetric top about the master (its
    centre of mass): J1 = J2 = 1.25, J3 = 2.75 kg m^2. Torque-free, Euler's equations give Omega_3 constant
    and ``Omega_1 + i Omega_2 = (Omega_1 + i Omega_2)(0) exp(i lambda t)``, ``lambda = (J3 - J1) Omega_3 /
    J1`` = 2.4 rad/s for Omega(0) = (0.3, 0, 2) rad/s; the spatial angular momentum ``R J Omega`` and the
    kinetic energy are constant.

    Tolerances: the precession phase error of the second-order scheme is ~lambda t (lambda dt)^2 / 12 =
    2e-5 rad after 10 s, so the transverse components are held to 1e-4 of their magnitude, Omega_3 and the
    angular momentum to 1e-6 relative. The kinetic energy changes by the work of the forces (none) and of
    the gyroscopic force at the fixed point's mid-step velocity: 1e-10 relative (round-off and the
    iteration's residual, ~(omega dt)^4 per step after 3 iterations). Measured: 1.2e-5 (phase), 7e-13 / 9e-8
    (Omega_3, momentum), 1e-15 (energy); the earlier integrator (explicit gyroscopic term) let the
    transverse spin grow by 2.9 % in the 10 s."""
    model = _body([(0.0, 0.0, 0.5, 0.5), (0.0, 0.0, -0.5, 0.5)])
    Om0 = np.array([0.3, 0.0, 2.0])
    J = np.diag([1.25, 1.25, 2.75])
    solver = ExplicitSolver(model, 1, "large-deformation", energy_every=100)
    n = int(round(DURATION / DT))
    solver.run(n, DT, state=_start(model, [0.0, 0.0, 0.0], Om0))
    st = solver.get_state()
    Om, R_half = _half_step_body_velocity(st, DT)
    t = st.t - 0.5 * DT
    lam = (J[2, 2] - J[0, 0]) * Om0[2] / J[0, 0]
    expect = 0.3 * np.exp(1j * lam * t)
    assert abs(complex(Om[0], Om[1]) - expect) <= 1e-4 * 0.3, (Om, expect)
    assert Om[2] == pytest.approx(Om0[2], rel=1e-6)
    L0 = J @ Om0
    np.testing.assert_allclose(R_half @ J @ Om, L0, rtol=0, atol=1e-6 * np.linalg.norm(L0))
    _, e = solver.energy_history()
    ke = e[0, :, 0]
    assert np.abs(ke / (0.5 * Om0 @ J @ Om0) - 1).max() <= 1e-10
    solver.close()


def test_offset_cluster_moves_its_centre_of_mass_uniformly_and_keeps_its_energy():
    """A 1.5 kg slave at (0.4, -0.2, 0.3) m puts the cluster's centre of mass off the master node (the 6x6
    mass has the translation-rotation coupling), inertia unsymmetric; free, from v = (0.1, -0.2, 0.05)
    m/s and omega = (1, -0.5, 2) rad/s (a tumbling motion). Closed forms: the centre of mass moves
    uniformly, ``x_c(t) = x_c(0) + v_c t``; the kinetic energy and the angular momentum about the centre
    of mass are constant.

    Tolerances: the centre of mass to 5e-5 m after 10 s (2.3 m of travel): the body-frame momentum turns by
    the midpoint (Cayley) rotation of the mid-step spin, the frames of the half steps by exponentials, which
    differ by ~(omega dt)^3 / 12 per step: 1e-5 of the velocity over 1e4 steps at omega dt = 2.3e-3 (a
    bridge deck turns at omega dt ~ 3e-4: 1e-8 over 1e6 steps); the angular momentum to 1e-6 relative, the
    energy to 1e-10 (as above). Measured: 1.2e-5 m, 3e-7, 1.6e-12."""
    r0 = np.array([0.4, -0.2, 0.3])
    model = _body([(*r0, 1.5)])
    v0, w0 = np.array([0.1, -0.2, 0.05]), np.array([1.0, -0.5, 2.0])
    m = np.array([2.0, 1.5])
    solver = ExplicitSolver(model, 1, "large-deformation", energy_every=100)
    n = int(round(DURATION / DT))
    start = _start(model, v0, w0)
    solver.run(n, DT, state=start)
    st = solver.get_state()
    xc0 = 1.5 * r0 / m.sum()
    vc0 = (m[:, None] * start.v[0]).sum(axis=0) / m.sum()
    x = model.coords + st.u[0]
    xc = (m[:, None] * x).sum(axis=0) / m.sum()
    np.testing.assert_allclose(xc, xc0 + st.t * vc0, rtol=0, atol=5e-5)
    # angular momentum about the centre of mass at the half step: body inertia about the centre of mass
    d = xc0  # centre of mass from the master in the reference (= body) frame
    Jm = np.diag([1.0, 1.0, 2.75]) + 1.5 * (r0 @ r0 * np.eye(3) - np.outer(r0, r0))
    Jc = Jm - m.sum() * (d @ d * np.eye(3) - np.outer(d, d))
    Om, R_half = _half_step_body_velocity(st, DT)
    L = R_half @ Jc @ Om
    np.testing.assert_allclose(L, Jc @ w0, rtol=0, atol=1e-6 * np.linalg.norm(Jc @ w0))
    ke0 = 0.5 * m.sum() * vc0 @ vc0 + 0.5 * w0 @ Jc @ w0
    _, e = solver.energy_history()
    assert np.abs(e[0, :, 0] / ke0 - 1).max() <= 1e-10
    solver.close()
