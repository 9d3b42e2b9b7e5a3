"""Bad builder parameters give ModelError naming the parameters file and the key."""

import copy
import tomllib

import pytest

from taichi_flutter.model import ModelError
from taichi_flutter.bridge.params import bridge_params_from_dict, load_bridge_params

from tests.helpers.paths import SMALL_PARAMS

BASE = tomllib.loads(SMALL_PARAMS.read_text())


def _err(mutate, *expect):
    d = copy.deepcopy(BASE)
    mutate(d)
    with pytest.raises(ModelError) as ei:
        bridge_params_from_dict(d, "bad.toml")
    msg = str(ei.value)
    assert msg.startswith("bad.toml: "), msg
    for e in expect:
        assert e in msg, msg
    return msg


def test_shipped_params_are_valid():
    p = load_bridge_params(SMALL_PARAMS)
    assert p.main_span == 600.0 and len(p.cables) == 4
    assert abs(sum(c.load_share for c in p.cables) - 1.0) < 1e-12


def test_negative_span():
    _err(lambda d: d["spans"].__setitem__("main", -600.0), "spans.main", "positive")


def test_side_span_zero():
    _err(lambda d: d["spans"].__setitem__("side", [180.0, 0.0]), "spans.side.right", "positive")


def test_sag_does_not_fit_tower():
    _err(lambda d: d["cables"][0].__setitem__("sag_ratio", "1/5"), "cables[0].sag_ratio", "does not fit the tower")


def test_sag_ratio_syntax():
    _err(lambda d: d["cables"][1].__setitem__("sag_ratio", "one tenth"), "cables[1].sag_ratio")
    _err(lambda d: d["cables"][1].__setitem__("sag_ratio", 0.7), "cables[1].sag_ratio", "(0, 0.5)")


def test_tower_too_low_for_deck():
    def f(d):
        d["towers"]["top_elevation"] = 42.0
        d["towers"]["cross_beam_elevations"] = [34.0]
    _err(f, "towers.top_elevation")


def test_hanger_spacing_does_not_divide():
    _err(lambda d: d["deck"].__setitem__("hanger_spacing", 70.0), "deck.hanger_spacing", "whole panels")


def test_unknown_key():
    _err(lambda d: d["girder"].__setitem__("Ix", 3.0), "girder", "unknown parameter", "'Ix'")


def test_missing_key():
    _err(lambda d: d["hangers"].pop("A"), "hangers.A", "missing")


def test_negative_section_property():
    _err(lambda d: d["girder"].__setitem__("J", -1.0), "girder.J", "positive")
    _err(lambda d: d["towers"]["leg"].__setitem__("A", 0.0), "towers.leg.A", "positive")


def test_load_shares():
    def f(d):
        for c, s in zip(d["cables"], (0.3, 0.3, 0.3, 0.3)):
            c["load_share"] = s
    _err(f, "cables", "sum to 1")

    def g(d):
        for c, s in zip(d["cables"], (0.4, 0.1, 0.25, 0.25)):
            c["load_share"] = s
    _err(g, "cables", "twist")


def test_anchorage_above_saddle():
    _err(lambda d: d["anchorages"].__setitem__("elevation", [30.0, 120.0]), "anchorages.elevation[1]")


def test_bearing_option():
    _err(lambda d: d["bearings"].__setitem__("longitudinal", "sliding"), "bearings.longitudinal")


def test_deck_outside_tower():
    _err(lambda d: d["deck"].__setitem__("elevation", 200.0), "deck.elevation")


def test_duplicate_cable_position():
    _err(lambda d: d["cables"][1].__setitem__("y", -11.5), "cables[1].y")


def test_shared_saddle_needs_cable_on_leg():
    _err(lambda d: d["towers"].__setitem__("saddle", "shared"), "towers.saddle")


def test_cli_error_names_file(tmp_path, capsys):
    from taichi_flutter.cli import main

    bad = copy.deepcopy(BASE)
    bad["cables"][0]["sag_ratio"] = "1/4"
    text = SMALL_PARAMS.read_text().replace('sag_ratio = "1/10.79"', 'sag_ratio = "1/4"', 1)
    p = tmp_path / "bridge.toml"
    p.write_text(text)
    rc = main(["build", str(p), "-o", str(tmp_path / "m.toml")])
    assert rc == 2
    err = capsys.readouterr().err
    assert str(p) in err and "cables[0].sag_ratio" in err


def test_polar_mass_at_choice_and_feasibility():
    _err(lambda d: d["deck"].__setitem__("polar_mass_at", "edges"), "deck.polar_mass_at", "'spine', 'anchors'")
    # small_suspension's girder polar mass needs a third of its mass at the anchor points; 4x as much cannot be had
    def too_much(d):
        d["deck"]["polar_mass_at"] = "anchors"
        d["girder"]["polar_mass_per_length"] = 4 * BASE["girder"]["polar_mass_per_length"]
    _err(too_much, "deck.polar_mass_at", "'anchors'", "use 'spine'")
