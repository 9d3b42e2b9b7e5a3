"""CLI: build (with --json form_finding report) and modal --json labels / --plot on small_suspension."""

import json

from taichi_flutter.cli import main

from tests.helpers.paths import SMALL_MODEL, SMALL_PARAMS


def test_build_cli(tmp_path, capsys):
    out, js = tmp_path / "model.toml", tmp_path / "build.json"
    assert main(["build", str(SMALL_PARAMS), "-o", str(out), "--json", str(js)]) == 0
    rep = json.loads(js.read_text())
    ff = rep["form_finding"]
    for key in ("girder_elevation_error_max", "cable_sag_error_max", "tower_top_horizontal_unbalance_max",
                "hanger_force_sum_error", "iterations"):
        assert key in ff
    assert ff["girder_elevation_error_max"] < 0.01 and ff["hanger_force_sum_error"] < 1e-3
    assert rep["counts"]["nodes"] <= 150
    from taichi_flutter.model import load_model

    m = load_model(out)
    assert m.initial_displacement is not None and "form_finding" in m.metadata


def test_modal_cli_labels_and_plots(tmp_path, capsys):
    js, plots = tmp_path / "modal.json", tmp_path / "plots"
    assert main(["modal", str(SMALL_MODEL), "--modes", "4", "--json", str(js), "--plot", str(plots)]) == 0
    modes = json.loads(js.read_text())["modes"]
    labels = [m.get("label") for m in modes]
    assert "V-A-1" in labels and "L-S-1" in labels
    assert len(list(plots.glob("mode_*.png"))) == 4
    assert "V-A-1" in capsys.readouterr().out
