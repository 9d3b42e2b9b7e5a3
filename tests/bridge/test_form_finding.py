"""Dead-load form finding on small_suspension: the targets of docs/bridge-builder.md."""

import numpy as np
import pytest

from taichi_flutter.fem.state import StructuralState
from taichi_flutter.fem.static import solve_static
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.model import load_model
from taichi_flutter.bridge.form_finding import continuous_beam_reactions, simple_beam_moment

from tests.helpers.paths import SMALL_MODEL


def test_form_finding_targets(small_built):
    model, rep = small_built
    assert rep["girder_elevation_error_max"] < 0.01          # target: girder within 1 cm
    assert rep["girder_elevation_error_max"] < 0.002         # what the builder reaches (tolerance 1 mm)
    assert rep["cable_sag_error_max"] < 0.002
    assert rep["hanger_force_sum_error"] < 1e-3               # target: 0.1 % of the deck weight
    H = min(rep["cable_H"])
    assert rep["tower_top_horizontal_unbalance_max"] < 1e-3 * H
    assert rep["initial_state_residual"] < 1e-6
    assert 1 <= rep["iterations"] <= 8
    # FE cable H = the design-state (funicular) H
    np.testing.assert_allclose(rep["cable_H"], rep["design_H"], rtol=1e-3)
    # parabolic sanity check: hangers from 60 m to 540 m of a 600 m span (end panels unloaded) make
    # H = W (2L - a)/(8 f) for a load W spread over the central a = L - 2e: about 1 + 2e/L = 1.2 times
    # w L^2/(8 f); the discrete point loads bring it down a little
    assert 0.05 < rep["cable_H_parabolic_error_max"] < 0.2


def test_saved_state_is_equilibrium(small_built):
    model, _ = small_built
    system = StructuralSystem(model)
    res = solve_static(system, "dead", n_steps=1)
    assert sum(s.iterations for s in res.steps) <= 2
    d = np.abs(res.displacements[:, :3] - model.initial_displacement[:, :3]).max()
    assert d < 1e-6


def test_shipped_model_matches_params(small_built):
    """models/small_suspension/model.toml is what the builder makes from bridge.toml."""
    model, _ = small_built
    shipped = load_model(SMALL_MODEL)
    assert shipped.n_nodes == model.n_nodes and len(shipped.trusses) == len(model.trusses)
    np.testing.assert_allclose(shipped.trusses.unstressed_length, model.trusses.unstressed_length, rtol=1e-9)
    np.testing.assert_allclose(shipped.initial_displacement, model.initial_displacement, atol=1e-6)
    st = StructuralState.initial(shipped)
    x = shipped.coords + st.u
    deck = shipped.groups["deck"]
    # girder at its design elevation (40 m at the towers, no camber)
    assert np.abs(x[deck, 2] - 40.0).max() < 0.01
    assert "form_finding" in shipped.metadata and shipped.metadata["bridge"]["mid_span_x"] == 0.0


def test_continuous_beam_reactions_closed_form():
    # two equal spans, uniform load lumped at many nodes: middle reaction 10/8 w l (here within lumping)
    n = 41
    x = np.linspace(0.0, 20.0, n)
    w = 1000.0
    loads = np.full(n, w * 0.5)
    loads[[0, -1]] = w * 0.25
    sup = np.zeros(n, dtype=bool)
    sup[[0, 20, 40]] = True
    R = continuous_beam_reactions(x, loads, sup, 1e6)
    assert R.sum() == pytest.approx(loads.sum())
    assert R[20] == pytest.approx(1.25 * w * 10.0, rel=2e-3)
    assert R[0] == pytest.approx(0.375 * w * 10.0, rel=5e-3)


def test_simple_beam_moment():
    M = simple_beam_moment(np.array([5.0]), np.array([10.0]), 0.0, 10.0, [5.0, 2.5])
    np.testing.assert_allclose(M, [25.0, 12.5])


def test_continuous_girder_layout_builds():
    """girder = 'continuous' (hangers in the side spans, bearings at the towers and the girder ends)."""
    import tomllib

    from taichi_flutter.bridge.builder import build_bridge
    from taichi_flutter.bridge.params import bridge_params_from_dict

    from tests.helpers.paths import SMALL_PARAMS

    d = tomllib.loads(SMALL_PARAMS.read_text())
    d["spans"]["girder"] = "continuous"
    d["spans"]["side"] = [240.0, 240.0]
    d["anchorages"]["elevation"] = [52.0, 52.0]
    model, rep = build_bridge(bridge_params_from_dict(d, "continuous.toml"))
    assert rep["girder_elevation_error_max"] < 0.01
    assert rep["hanger_force_sum_error"] < 1e-3
    assert len(model.groups["deck"]) == 1 + (240 + 600 + 240) // 60
