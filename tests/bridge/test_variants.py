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


def _build(params_path, at):
    from dataclasses import replace

    from taichi_flutter.bridge.builder import build_bridge
    from taichi_flutter.bridge.params import load_bridge_params

    return build_bridge(replace(load_bridge_params(params_path), polar_mass_at=at))[0]


def test_polar_mass_at_anchors_keeps_the_deck_totals():
    """``deck.polar_mass_at = "anchors"`` on small_suspension: the anchor points' nodal masses times their squared
    distance from the spine, plus the polar inertia given to spine nodes without hangers, add up to
    girder.polar_mass_per_length x the girder's length (closed form, round-off: 1e-12); the spine section keeps
    (1 - phi) of the girder's mass and no polar mass; the lumped deck totals (spine + anchors, translational
    and polar about the spine) are those of "spine" (1e-12)."""
    from taichi_flutter.bridge.params import anchor_mass_fraction, load_bridge_params
    from taichi_flutter.fem.mass import lumped_mass
    from tests.helpers.paths import SMALL_PARAMS

    p = load_bridge_params(SMALL_PARAMS)
    spine, anchors = _build(SMALL_PARAMS, "spine"), _build(SMALL_PARAMS, "anchors")
    phi = anchor_mass_fraction(p)
    m = p.girder.mass_per_length + p.girder_secondary_dead_load
    sec = anchors.sections["girder"]
    assert sec.polar_mass_per_length == 0.0 and sec.mass_per_length == pytest.approx((1 - phi) * m, rel=1e-12)
    deck, anc = np.asarray(anchors.groups["deck"]), np.asarray(anchors.groups["hanger_anchors"])
    L_girder = float(np.sum(anchors.beam_lengths()[[s == anchors.section_list.index("girder")
                                                    for s in anchors.beams.section]]))
    r2 = anchors.coords[anc, 1] ** 2 + p.anchor_offset_z**2
    polar = float(np.sum(anchors.nodal_mass[anc, 2] * r2) + np.sum(anchors.nodal_mass[deck, 3]))
    assert polar == pytest.approx(p.girder.polar_mass_per_length * L_girder, rel=1e-12)

    def totals(model):
        lm = lumped_mass(model)
        dz = model.coords[anc, 2] - model.coords[[_master(model, a) for a in anc], 2]
        mass = lm.translational[deck, 2].sum() + lm.translational[anc, 2].sum()
        pol = lm.rotational[deck, 0, 0].sum() + np.sum(lm.translational[anc, 2] * (model.coords[anc, 1] ** 2 + dz**2))
        return mass, pol

    np.testing.assert_allclose(totals(anchors), totals(spine), rtol=1e-12)


def _master(model, slave):
    rl = model.rigid_links
    return int(rl.master[list(rl.slave).index(slave)])


def test_polar_mass_at_anchors_keeps_the_paper_bridge_frequencies():
    """paper_1650m: the polar mass carried by translational masses at the anchor points (phi = 0.994 of the girder's
    mass there) instead of the spine leaves T-S-1 and V-S-1 where they are. Hand estimate: T-S-1's frequency is
    sqrt(k_T / I_T) with I_T the deck's polar mass (the same both ways: previous test) plus the cables' lateral
    share (unchanged), and a rigid arm's condensed inertia m (y^2 + dz^2) is exact, so the change is the
    rotary inertia about the vertical axis (spine m I_z / A -> anchors m y^2) acting through T-S-1's small lateral
    bending: below 1e-4 (measured 5e-6); V-S-1 sees the same mass at every station: 1e-4."""
    from taichi_flutter.analysis.mode_labels import label_modes
    from taichi_flutter.fem.modal import modal_analysis
    from taichi_flutter.fem.system import StructuralSystem
    from tests.helpers.paths import PAPER_PARAMS

    f = {}
    for at in ("spine", "anchors"):
        model = _build(PAPER_PARAMS, at)
        system = StructuralSystem(model)
        res = modal_analysis(system, 30, f_ext=system.external_force("dead"))
        labels = label_modes(model, res)
        f[at] = {lab: res.frequency[labels.index(lab)] for lab in ("T-S-1", "V-S-1")}
    for lab in ("T-S-1", "V-S-1"):
        assert f["anchors"][lab] == pytest.approx(f["spine"][lab], rel=1e-4)


def test_cluster_bending_inertia_is_the_anchor_masses_yaw_and_pitch():
    """with_cluster_bending_inertia(spine, anchors) on small_suspension: at each station's spine node the added
    inertia about z is sum m_a y_a^2 and about y sum m_a dz_a^2 over its anchor masses (closed form from the
    anchors' masses and offsets, round-off 1e-12); about x nothing is added (the spine already carries the polar
    inertia); a model of another layout is refused, naming the node count."""
    from dataclasses import replace

    from taichi_flutter.bridge.variants import with_cluster_bending_inertia
    from tests.helpers.paths import SMALL_PARAMS

    spine, anchors = _build(SMALL_PARAMS, "spine"), _build(SMALL_PARAMS, "anchors")
    out = with_cluster_bending_inertia(spine, anchors)
    added = out.nodal_mass - spine.nodal_mass
    anc = np.asarray(anchors.groups["hanger_anchors"])
    masters = np.array([_master(anchors, a) for a in anc])
    r = anchors.coords[anc] - anchors.coords[masters]
    m = anchors.nodal_mass[anc, 0]
    assert np.all(m > 0) and np.any(r[:, 1] != 0.0)
    expect = np.zeros((spine.n_nodes, 2))
    np.add.at(expect, masters, np.c_[m * r[:, 2] ** 2, m * r[:, 1] ** 2])  # (I_yy, I_zz); r_x = 0
    np.testing.assert_allclose(added[:, 4:], expect, rtol=1e-12, atol=1e-9 * expect.max())
    assert np.all(added[:, :4] == 0.0)
    with pytest.raises(UserError, match="nodes"):
        with_cluster_bending_inertia(spine, replace(anchors, coords=anchors.coords[:-1], node_ids=anchors.node_ids[:-1]))
