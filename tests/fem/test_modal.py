"""Natural frequencies against closed forms (docs/references.md; Blevins, Formulas for natural frequency)."""

import numpy as np
import pytest

from taichi_flutter.conventions import GRAVITY
from taichi_flutter.fem.modal import modal_analysis
from taichi_flutter.fem.state import StructuralState
from taichi_flutter.fem.static import solve_static
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.model.model_builder import ModelBuilder

L = 10.0
E, G, RHO = 2.0e11, 8.0e10, 7850.0
A, IY, IZ, J = 1.0e-2, 2.0e-6, 5.0e-6, 3.0e-6  # slender: r/L ~ 2e-3, rotary inertia negligible
IP = 1.0  # polar mass moment per length, kg m^2/m (chosen independently of A to separate torsion)


def beam_model(n, supports):
    b = ModelBuilder("beam")
    b.material("steel", E=E, G=G, density=RHO)
    b.section("s", A=A, Iy=IY, Iz=IZ, J=J, material="steel", polar_mass_per_length=IP)
    ids = [b.node(L * i / n, 0.0, 0.0) for i in range(n + 1)]
    for i in range(n):
        b.beam(ids[i], ids[i + 1], "s", orientation=(0.0, 0.0, 1.0))
    for node, dofs in supports(ids):
        b.fix(node, dofs)
    return b.build()


def frequencies(model, n_modes, geometry="stress-stiffening"):
    return modal_analysis(StructuralSystem(model), n_modes, geometry=geometry).omega


def closest(values, target):
    return values[np.argmin(np.abs(values - target))]


def test_cantilever_bending_both_planes_torsion_axial():
    """Cantilever, 40 lumped elements: 0.5 %. Bending beta_n L = 1.87510, 4.69409 (both planes, Iy about
    local y bends in x-z, Iz in x-y); torsion and axial (2n-1) pi/(2L) sqrt(GJ/Ip), sqrt(EA/m)."""
    model = beam_model(40, lambda ids: [(ids[0], "all")])
    w = frequencies(model, 12)
    m = RHO * A
    for I in (IY, IZ):
        for bl in (1.8751041, 4.6940911):
            target = bl**2 * np.sqrt(E * I / (m * L**4))
            assert closest(w, target) == pytest.approx(target, rel=5e-3)
    wt = np.pi / (2 * L) * np.sqrt(G * J / IP)
    assert closest(w, wt) == pytest.approx(wt, rel=5e-3)
    wa = np.pi / (2 * L) * np.sqrt(E * A / m)
    w_axial = frequencies(model, 30)
    assert closest(w_axial, wa) == pytest.approx(wa, rel=5e-3)


def test_simply_supported_bending_both_planes():
    """Simply supported (pinned-pinned, torsion restrained at both ends), 40 elements:
    omega_n = (n pi / L)^2 sqrt(EI/m), n = 1, 2, 3, both planes: 0.5 %."""
    model = beam_model(40, lambda ids: [(ids[0], ["ux", "uy", "uz", "rx"]), (ids[-1], ["uy", "uz", "rx"])])
    w = frequencies(model, 8)
    m = RHO * A
    expected = sorted((n * np.pi / L) ** 2 * np.sqrt(E * I / m) for I in (IY, IZ) for n in (1, 2, 3))
    bending = np.sort(w)[:6]
    np.testing.assert_allclose(bending, expected, rtol=5e-3)


def test_modes_are_mass_normalised_and_effective_masses_sum_up():
    model = beam_model(20, lambda ids: [(ids[0], "all")])
    system = StructuralSystem(model)
    res = modal_analysis(system, 60)
    M = system.mass_matrix(StructuralState.reference(model.n_nodes))
    gram = res.reduced_shapes.T @ (M @ res.reduced_shapes)
    np.testing.assert_allclose(gram, np.eye(60), atol=1e-9)
    # effective masses in z over many modes approach the free mass (clamped node excluded)
    assert res.effective_mass[:, 2].sum() / res.total_mass[2] > 0.95


def irvine_cable(lambda2, n=50, span=100.0, sag=2.0, m=100.0):
    """A sagging cable of prestressed trusses between fixed anchors at equal height, with EA set to give
    Irvine's parameter lambda^2 = (8 d/L)^2 EA L / (H L_e)."""
    H = m * GRAVITY * span**2 / (8 * sag)
    Le = span * (1 + 8 * (sag / span) ** 2)
    EA = lambda2 * H * Le / ((8 * sag / span) ** 2 * span)
    b = ModelBuilder("irvine")
    xs = np.linspace(0.0, span, n + 1)
    zs = -4 * sag * xs * (span - xs) / span**2
    ids = [b.node(x, 0.0, z) for x, z in zip(xs, zs)]
    for i in range(n):
        slope = (zs[i + 1] - zs[i]) / (xs[i + 1] - xs[i])
        b.truss(ids[i], ids[i + 1], A=1.0, E=EA, mass_per_length=m, tension=H * np.sqrt(1 + slope**2))
    b.fix(ids[0], ["ux", "uy", "uz"])
    b.fix(ids[-1], ["ux", "uy", "uz"])
    b.load_case("dead", gravity=1.0)
    return b.build(), H


@pytest.mark.parametrize("lambda2,beta1", [(1.0, 3.2679), (10.0, 4.2258), (100.0, 8.1593)])
def test_irvine_caughey_sagging_cable(lambda2, beta1):
    """Irvine & Caughey (1974): first symmetric in-plane mode beta = omega L / sqrt(H/m) solves
    tan(beta/2) = beta/2 - (4/lambda^2)(beta/2)^3; antisymmetric in-plane 2 pi; out-of-plane n pi
    (taut string). Modes about the dead-load equilibrium (stress stiffening), H from the solved
    cable. Tolerance 1 %."""
    model, _ = irvine_cable(lambda2)
    system = StructuralSystem(model)
    eq = solve_static(system, "dead", n_steps=2)
    chords = np.diff(model.coords + eq.state.u, axis=0)  # nodes are in span order
    H = float(np.mean(eq.truss_axial_force * chords[:, 0] / np.linalg.norm(chords, axis=1)))
    res = modal_analysis(system, 8, state=eq.state, f_ext=system.external_force("dead"))
    c = np.sqrt(H / 100.0) / 100.0  # sqrt(H/m)/L
    shapes = res.shapes
    out_of_plane = np.abs(shapes[:, :, 1]).max(axis=1) > np.abs(shapes[:, :, 2]).max(axis=1)
    w_in, w_out = res.omega[~out_of_plane], res.omega[out_of_plane]
    mid = model.n_nodes // 2
    sym = np.abs(shapes[~out_of_plane, mid, 2]) > 0.1 * np.abs(shapes[~out_of_plane, :, 2]).max(axis=1)
    assert w_in[sym][0] / c == pytest.approx(beta1, rel=1e-2)
    assert w_in[~sym][0] / c == pytest.approx(2 * np.pi, rel=1e-2)
    np.testing.assert_allclose(w_out[:3] / c, np.pi * np.arange(1, 4), rtol=1e-2)


def test_rotary_inertia_floor_leaves_low_modes_alone():
    """The floor on bending rotary inertia (fem/mass.py) changes none of the first 20 modes of a 3D
    frame by more than 0.1 %, compared with (almost) no rotary inertia, while it bounds the explicit
    time step (J -> 0 would give dt -> 0)."""
    b = ModelBuilder("frame")
    b.material("steel", E=E, G=G, density=RHO)
    tiny = 1e-9  # kg m^2/m: a user who gave (almost) no rotary inertia
    b.section("col", A=0.05, Iy=4e-4, Iz=2e-4, J=3e-4, material="steel", rotary_inertia_per_length=tiny)
    b.section("gird", A=0.08, Iy=1e-3, Iz=5e-3, J=1e-3, material="steel", mass_per_length=2000.0,
              rotary_inertia_per_length=tiny)
    nodes = {}
    for ix, x in enumerate((0.0, 12.0)):
        for iy, y in enumerate((0.0, 8.0)):
            col = [b.node(x, y, 4.0 * k) for k in range(5)]
            b.fix(col[0])
            for k in range(4):
                b.beam(col[k], col[k + 1], "col", orientation=(1.0, 0.0, 0.0))
            nodes[ix, iy] = col[-1]
    for (p, q) in (((0, 0), (1, 0)), ((0, 1), (1, 1)), ((0, 0), (0, 1)), ((1, 0), (1, 1))):
        b.beam(nodes[p], nodes[q], "gird", orientation=(0.0, 0.0, 1.0))
    model = b.build()
    with_floor = StructuralSystem(model, rotary_floor=True)
    assert with_floor.mass.rotary_floor_raised.all()
    w_floor = modal_analysis(with_floor, 20).omega
    w_bare = modal_analysis(StructuralSystem(model, rotary_floor=False), 20).omega
    np.testing.assert_allclose(w_floor, w_bare, rtol=1e-3)
