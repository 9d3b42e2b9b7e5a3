"""Implicit transient of a small 3D frame against OpenSees' Newmark on the same model.

OpenSees (openseespy) is driven here through ``io.opensees.build`` (the same structure: elastic beams
with ``Corotational`` or ``Linear`` transformation, the package's lumped masses handed over as nodal
masses) with ``integrator('Newmark', 0.5, 0.25)``, ``algorithm('Newton')`` and a tight displacement test.
Free sway from an initial velocity field, no loads, so both start with zero acceleration (OpenSees takes
the committed acceleration, zero, as its initial one).
"""

import numpy as np
import pytest

ops = pytest.importorskip("openseespy.opensees", reason="openseespy cannot import (needs libblas3 liblapack3)")

from taichi_flutter.fem.system import StructuralSystem  # noqa: E402
from taichi_flutter.io import opensees as tos  # noqa: E402
from taichi_flutter.model.model_builder import ModelBuilder  # noqa: E402
from taichi_flutter.time.implicit import ImplicitSolver, Recorder, newmark  # noqa: E402

H, BX, BY, NE = 4.0, 6.0, 4.0, 4


def portal_frame():
    """Four fixed-base columns (H = 4 m) and four top beams, NE elements per member, 5 t at each top corner."""
    b = ModelBuilder("portal")
    b.material("steel", E=2.0e11, G=7.7e10, density=7850.0)
    b.section("col", A=1.0e-2, Iy=1.2e-4, Iz=0.8e-4, J=1.0e-5, material="steel")
    b.section("beam", A=1.2e-2, Iy=2.0e-4, Iz=0.6e-4, J=1.0e-5, material="steel")
    corners = [(0.0, 0.0), (BX, 0.0), (BX, BY), (0.0, BY)]
    tops = []
    for x, y in corners:
        nodes = [b.node(x, y, H * k / NE) for k in range(NE + 1)]
        b.fix(nodes[0])
        for k in range(NE):
            b.beam(nodes[k], nodes[k + 1], "col", orientation=(1.0, 0.0, 0.0))
        tops.append(nodes[-1])
        b.mass(nodes[-1], mass=5000.0)
    for i in range(4):
        a, c = tops[i], tops[(i + 1) % 4]
        (xa, ya), (xc, yc) = corners[i], corners[(i + 1) % 4]
        mids = [b.node(xa + (xc - xa) * k / NE, ya + (yc - ya) * k / NE, H) for k in range(1, NE)]
        chain = [a] + mids + [c]
        for k in range(NE):
            b.beam(chain[k], chain[k + 1], "beam", orientation=(0.0, 0.0, 1.0))
    return b.build(), tops


def opensees_newmark(model, masses, v0, dt, n_steps, node, linear):
    om = tos.build(model, nodal_masses=masses, linear=linear)
    tos.set_initial_velocity(om, model, v0)
    tos.define_newmark(tol=1e-12)
    u = np.zeros((n_steps + 1, 6))
    for k in range(1, n_steps + 1):
        assert ops.analyze(1, float(dt)) == 0, f"OpenSees step {k} failed"
        u[k] = ops.nodeDisp(om.node_tag(node))
    ops.wipe()
    return u


@pytest.mark.parametrize("geometry", ["large-deformation", "linear"])
def test_frame_sway_matches_opensees_newmark(geometry):
    """Sway (10 % drift, twist) from a velocity field growing with height: top-corner displacement
    history over 1.3 periods. Peak within 0.1 % (1 % asked; 1e-5 measured) and the whole history within
    0.1 % of the peak (2e-4 measured); linear geometry (both sides linear) agrees to 1e-6 (1e-13). The
    large-deformation response differs from the linear one by more than three times that. Linear: the same
    linear Newmark recursion on both sides, so only round-off (and OpenSees' NormDispIncr test at 1e-12 m,
    1e-11 of the peak) separates them; 1e-6 of the peak is kept as a bound that no CPU's round-off
    (120 solves at ~cond(K_eff) eps each: 3e-9 even at cond 1e5) or test tolerance comes near."""
    model, tops = portal_frame()
    system = StructuralSystem(model)
    z = model.coords[:, 2] / H
    v0 = np.zeros((model.n_nodes, 6))
    v0[:, 1] = 9.0 * z
    v0[:, 0] = 3.0 * z * (model.coords[:, 1] - BY / 2) / BY  # twist about the vertical axis
    dt, n_steps = 2.5e-3, 120
    node = model.node_index(tops[2])
    solver = ImplicitSolver(system, dt, newmark(), geometry=geometry)
    ours = solver.run(solver.initial(velocity=v0), n_steps, Recorder([node])).displacement[:, 0, :3]
    peer = opensees_newmark(model, system.mass, v0, dt, n_steps, node, linear=(geometry == "linear"))[:, :3]
    peak = np.abs(peer[:, 1]).max()
    assert peak > 0.1 * H * 0.9  # ~10 % drift
    if geometry == "linear":
        np.testing.assert_allclose(ours, peer, atol=1e-6 * peak)
        return
    k = np.argmax(np.abs(peer[:, 1]))
    assert np.abs(ours[:, 1]).max() == pytest.approx(peak, rel=1e-3)
    assert abs(ours[k, 1] - peer[k, 1]) < 1e-3 * peak
    assert np.abs(ours - peer).max() < 1e-3 * peak
    lin = ImplicitSolver(system, dt, newmark(), geometry="linear")
    linear = lin.run(lin.initial(velocity=v0), n_steps, Recorder([node])).displacement[:, 0, :3]
    assert np.abs(linear - peer).max() > 1e-2 * peak  # 5.7 % measured
