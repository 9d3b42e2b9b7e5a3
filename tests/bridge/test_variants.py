"""Modelling variants of a built bridge (taichi_flutter.bridge.variants) against independent references: the
hangers found are exactly the trusses between a cable node and a hanger anchor point (counted from the
builder's layout: one hanger per cable per station), and a tension-compression hanger pushed shorter than
its unstressed length carries the closed-form compression N = EA (l - L_u) / L_u, where the shipped
tension-only hanger carries none."""

import numpy as np
import pytest

from taichi_flutter.bridge.variants import hanger_elements, with_hanger_tension_only
from taichi_flutter.errors import UserError
from taichi_flutter.model.toml_io import load_model
from tests.helpers.paths import SMALL_MODEL


@pytest.fixture(scope="module")
def small():
    return load_model(SMALL_MODEL)


def test_hangers_are_the_trusses_at_the_anchor_points(small):
    h = hanger_elements(small)
    anchors = set(int(a) for a in small.groups["hanger_anchors"])
    cable_nodes = set(int(n) for g, v in small.groups.items() if g.startswith("cable_") for n in v)
    # one hanger per anchor point, each from a cable node to that anchor
    assert len(h) == len(anchors)
    for e in h:
        a, b = (int(n) for n in small.trusses.nodes[e])
        assert (a in anchors) != (b in anchors) and ({a, b} - anchors) <= cable_nodes
    # the rest are cable elements: both ends on a cable
    rest = np.setdiff1d(np.arange(len(small.trusses)), h)
    assert all(set(int(n) for n in small.trusses.nodes[e]) <= cable_nodes for e in rest)


def test_tension_compression_hanger_carries_compression(small):
    """Shorten one hanger to 0.9 L_u: N = EA (0.9 - 1) = -0.1 EA (closed form; the corotational truss's axial
    force is exact for a straight element, so the tolerance is round-off, 1e-9 relative); the tension-only
    hanger in the same state carries 0; every other flag unchanged."""
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem

    tc = with_hanger_tension_only(small, False)
    h = hanger_elements(small)
    assert not tc.trusses.tension_only[h].any() and tc.trusses.tension_only[np.setdiff1d(np.arange(len(small.trusses)), h)].all()
    assert with_hanger_tension_only(small, True).trusses.tension_only.all()
    e = int(h[len(h) // 2])
    i, j = (int(n) for n in small.trusses.nodes[e])
    L_u, EA = float(small.trusses.unstressed_length[e]), float(small.trusses.E[e] * small.trusses.A[e])
    forces = {}
    for name, model in (("tension-compression", tc), ("tension-only", small)):
        st = StructuralState.reference(model.n_nodes)
        chord = model.coords[j] - model.coords[i]
        st.u[j, :3] = chord * (0.9 * L_u / np.linalg.norm(chord) - 1.0)  # node j moved along the chord
        forces[name] = float(StructuralSystem(model).evaluate(st, tangent=False).truss_axial_force[e])
    assert forces["tension-compression"] == pytest.approx(-0.1 * EA, rel=1e-9)
    assert forces["tension-only"] == 0.0


def test_no_hanger_group_is_a_user_error(small):
    from dataclasses import replace

    bare = replace(small, groups={k: v for k, v in small.groups.items() if k != "hanger_anchors"})
    with pytest.raises(UserError, match="hanger_anchors"):
        hanger_elements(bare)
