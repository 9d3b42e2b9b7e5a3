"""The structural core against OpenSees on the same small 3D model (beams + prestressed cables + rigid
links): eigenfrequencies about the prestressed equilibrium and a large-deflection static solution.

OpenSees (openseespy) is the independent peer: `elasticBeamColumn` with `Corotational` transformation,
`corotTruss` with `InitStrainMaterial` prestress, `rigidLink beam` (io/opensees.py). Both models get the
same lumped masses (the package's, handed to OpenSees), so the comparison isolates stiffness and solver.
"""

import numpy as np
import pytest

ops = pytest.importorskip("openseespy.opensees", reason="openseespy cannot import (needs libblas3 liblapack3)")

from taichi_flutter.fem.modal import modal_analysis  # noqa: E402
from taichi_flutter.fem.static import solve_static  # noqa: E402
from taichi_flutter.fem.system import StructuralSystem  # noqa: E402
from taichi_flutter.io import opensees as tos  # noqa: E402
from taichi_flutter.model.model_builder import ModelBuilder  # noqa: E402


def cable_supported_cantilever(tip_load=0.0, rigid_arms=True):
    """A 20 m steel girder cantilevered from a clamp, hung at its tip from two prestressed cables through
    rigid arms (+-2 m across) to anchors 10 m up at the clamp: a miniature of a deck on hangers.
    ``rigid_arms=False`` attaches the cables to the girder tip itself."""
    b = ModelBuilder("peer")
    b.material("steel", E=2.0e11, G=7.7e10, density=7850.0)
    b.section("girder", A=0.02, Iy=4.0e-4, Iz=1.5e-3, J=2.0e-4, material="steel",
              mass_per_length=500.0, polar_mass_per_length=300.0)
    n = 10
    g = [b.node(2.0 * i, 0.0, 0.0) for i in range(n + 1)]
    for i in range(n):
        b.beam(g[i], g[i + 1], "girder")
    b.fix(g[0])
    if rigid_arms:
        arms = [b.node(20.0, y, 0.0) for y in (2.0, -2.0)]
        b.rigid_link(g[-1], arms)
    else:
        arms = [g[-1], g[-1]]
    for arm, y in zip(arms, (2.0, -2.0)):
        top = b.node(0.0, y, 10.0)
        b.fix(top, ["ux", "uy", "uz"])
        b.truss(arm, top, A=2.0e-3, E=1.9e11, mass_per_length=16.0, tension=2.0e5)
    b.mass(g[-1], mass=200.0, inertia=(50.0, 10.0, 10.0))
    b.load_case("prestress")
    b.load_case("tip", nodal=[{"node": g[-1], "force": [0.0, 0.5 * tip_load, -tip_load]}])
    return b.build()


def test_first_10_frequencies_match_opensees():
    """About the prestressed equilibrium (no external load): first 10 frequencies within 0.5 % (the bound
    asked of a peer with another corotational formulation; measured 1.1e-8: at this small-strain state
    the two tangents agree to the equilibrium solves' tolerances). No round-off growth is involved, so the
    bound holds on any CPU."""
    model = cable_supported_cantilever()
    system = StructuralSystem(model)
    eq = solve_static(system, "prestress", n_steps=1)
    ours = modal_analysis(system, 10, state=eq.state).frequency
    masses = system.mass
    peer = tos.eigen_frequencies(model, 10, load_case="prestress", nodal_masses=masses)
    np.testing.assert_allclose(ours, peer, rtol=5e-3)


@pytest.mark.parametrize("rigid_arms,tip_load", [(True, 3.0e5), (False, 1.2e6)])
def test_large_deflection_static_tip_matches_opensees(rigid_arms, tip_load):
    """Tip loads (down and sideways) that swing the tip by metres: tip displacement within 0.5 % of
    OpenSees, where the nonlinear answer differs from the linear one by more than 4 times that.
    OpenSees rigid links are small-rotation constraints (ours are exact): with the arms the load is kept
    to a 0.17 rad twist (arm-offset error r theta^2/2 ~ 3 cm vs 1.2 m); without arms it goes to 10 m."""
    model = cable_supported_cantilever(tip_load=tip_load, rigid_arms=rigid_arms)
    system = StructuralSystem(model)
    ours = solve_static(system, "tip", n_steps=10).displacements
    linear = solve_static(system, "tip", geometry="linear").displacements
    peer = tos.static_solve(model, "tip", n_steps=20, nodal_masses=system.mass)
    tip = 10
    size = np.linalg.norm(peer[tip, :3])
    assert size > 1.0  # really large deflection
    assert np.linalg.norm(linear[tip, :3] - ours[tip, :3]) > 4 * 5e-3 * size  # nonlinearity >> tolerance
    np.testing.assert_allclose(ours[tip, :3], peer[tip, :3], atol=5e-3 * size)
