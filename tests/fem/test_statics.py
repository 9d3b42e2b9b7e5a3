"""Large-deflection statics of the corotational beam against closed forms (docs/references.md)."""

import numpy as np
import pytest

from taichi_flutter.fem.static import SingularStiffnessError, solve_static
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.model.model_builder import ModelBuilder
from tests.helpers.models import unit_cantilever

L, EI = 1.0, 1.0  # those of unit_cantilever


@pytest.fixture(scope="module")
def rollup_system():
    return {t: StructuralSystem(unit_cantilever(tip_moment=t * EI / L)) for t in (np.pi / 2, np.pi, 2 * np.pi)}


@pytest.mark.parametrize("theta", [np.pi / 2, np.pi, 2 * np.pi])
def test_cantilever_rollup_under_end_moment(rollup_system, theta):
    """Euler elastica (Simo & Vu-Quoc 1986): u_x/L = sin t/t - 1, u_z/L = (1 - cos t)/t, tip rotation t.
    Tolerance: tip within 0.5 % of L; the answer must not depend on the number of load steps."""
    system = rollup_system[theta]
    tips = []
    for n_steps in (4, 8, 16):
        res = solve_static(system, "tip", n_steps=n_steps)
        tip = res.displacements[-1]
        tips.append(tip[:3])
        assert tip[0] / L == pytest.approx(np.sin(theta) / theta - 1.0, abs=5e-3)
        assert tip[2] / L == pytest.approx((1.0 - np.cos(theta)) / theta, abs=5e-3)
        # the tip frame has turned by theta about -y: compare rotation matrices (log is ambiguous at 2 pi)
        c, s = np.cos(theta), np.sin(theta)
        R_expected = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
        np.testing.assert_allclose(res.state.R[-1], R_expected, atol=1e-6)
    # load-step independence (a known bug class): 4, 8, 16 steps agree far below the tolerance
    np.testing.assert_allclose(tips[0], tips[1], atol=1e-8)
    np.testing.assert_allclose(tips[0], tips[2], atol=1e-8)


MATTIASSON = {  # alpha = P L^2 / EI: tip rotation, w/L, u/L (Mattiasson 1981, elliptic integrals)
    1: (0.46135, 0.30172, 0.05643),
    2: (0.78175, 0.49346, 0.16064),
    5: (1.21537, 0.71379, 0.38763),
    10: (1.43029, 0.81061, 0.55500),
}


@pytest.mark.parametrize("alpha", sorted(MATTIASSON))
def test_mattiasson_tip_load(alpha):
    """Dead vertical tip load, 20 elements: w/L and u/L within 0.5 % (relative)."""
    rot, w, u = MATTIASSON[alpha]
    res = solve_static(StructuralSystem(unit_cantilever(tip_force=-alpha * EI / L**2)), "tip", n_steps=10)
    tip = res.displacements[-1]
    assert -tip[2] / L == pytest.approx(w, rel=5e-3)
    assert -tip[0] / L == pytest.approx(u, rel=5e-3)
    assert tip[4] == pytest.approx(rot, rel=5e-3)


def test_small_load_linear_and_nonlinear_agree_with_beam_theory():
    """Small tip load: w = P L^3 / (3 EI) for all three geometries (1e-6 relative; 1e-3 with large
    deformation, which includes the tiny nonlinearity of the 1e-4 load)."""
    P = 1e-4
    system = StructuralSystem(unit_cantilever(tip_force=P))
    for geometry in ("linear", "stress-stiffening", "large-deformation"):
        res = solve_static(system, "tip", geometry=geometry, n_steps=1)
        tol = 1e-3 if geometry == "large-deformation" else 1e-6
        assert res.displacements[-1, 2] == pytest.approx(P * L**3 / (3 * EI), rel=tol)
        # reaction at the clamp balances the load
        assert res.reactions[0, 2] == pytest.approx(-P, rel=1e-6)


def test_mechanism_is_named():
    b = ModelBuilder("mech")
    b.material("m", E=1e4, G=4e3, density=1.0)
    b.section("s", A=1.0, Iy=1e-2, Iz=1e-2, J=2e-2, material="m")
    n = [b.node(i, 0, 0) for i in range(3)]
    b.beam(n[0], n[1], "s")
    b.beam(n[1], n[2], "s")
    b.fix(n[0], ["ux", "uy", "uz", "ry", "rz"])  # torsion left free: a mechanism about x
    b.load_case("p", nodal=[{"node": n[2], "force": [0, 0, -1.0]}])
    with pytest.raises(SingularStiffnessError, match=r"mechanism.*node \d rx"):
        solve_static(StructuralSystem(b.build()), "p")
