"""``taichi-flutter flutter``: JSON keys and plots on a small deck (numbers checked in test_fullmode.py)."""

import json

import numpy as np
import pytest

from taichi_flutter.cli import main
from taichi_flutter.model import save_model
from tests.helpers.decks import B, TRUSS_DECK, uniform_deck
from tests.helpers.paths import SMALL_MODEL, SYNTHETIC_FD, SYNTHETIC_RF


@pytest.fixture(scope="module")
def deck_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("deck") / "deck.toml"
    save_model(uniform_deck(n_el=20, **TRUSS_DECK), path)  # the synthetic set's deck
    return path


def test_nonlinear_cli_json_and_plots(deck_file, tmp_path):
    out = tmp_path / "out.json"
    rc = main(["flutter", str(deck_file), "--fd", str(SYNTHETIC_FD),
               "--branch", "2", "--speeds", "28:36:4", "--amplitudes", "1:9:2", "--damping", "0.003",
               "--B", str(B), "--json", str(out), "--plot", str(tmp_path / "plots"), "--no-progress"])
    assert rc == 0
    d = json.loads(out.read_text())
    for key in ("critical_speed", "critical_frequency", "branches", "lco", "flutter_mode", "nonlinear"):
        assert key in d
    assert d["critical_speed"] is not None and 28 < d["critical_speed"] < 36
    assert d["branches"][0]["mode"] == 2 and len(d["branches"][0]["damping_ratio"]) == 3
    assert d["lco"], "soft flutter: stable LCOs above the critical speed"
    for e in d["lco"]:
        assert set(e) >= {"speed", "amplitude_deg", "frequency", "stable"}
        assert e["stable"] and e["speed"] > d["critical_speed"]
    assert d["structural_damping"]["ratio"] == 0.003
    assert np.array(d["nonlinear"]["damping_ratio"]).shape == (5, 3)
    for name in ("flutter_branches", "flutter_mode", "damping_map", "lco_amplitude", "lco_span"):
        assert (tmp_path / "plots" / f"{name}.png").is_file()


def test_linear_cli_with_rf_and_errors(deck_file, tmp_path, capsys):
    out = tmp_path / "lin.json"
    rc = main(["flutter", str(deck_file), "--rf", str(SYNTHETIC_RF),
               "--branch", "2", "--speeds", "24:40:4", "--linear", "--B", str(B), "--json", str(out)])
    assert rc == 0
    d = json.loads(out.read_text())
    assert d["lco"] == [] and d["critical_speed"] is not None and d["amplitude_deg"] == pytest.approx(1.0, abs=1e-3)
    assert main(["flutter", str(deck_file), "--fd", "theodorsen", "--branch", "X-Y-9", "--speeds", "20:30:5",
                 "--B", str(B)]) == 2
    assert "unknown mode" in capsys.readouterr().err
    assert main(["flutter", str(deck_file), "--fd", "theodorsen", "--branch", "2", "--speeds", "20:30:5",
                 "--B", str(B)]) == 2  # nonlinear scan without amplitude-dependent FDs


def test_branch_beyond_the_first_modes_raises_modes(tmp_path, capsys):
    """small_suspension's T-S-1 is not among its 30 lowest modes (cable modes first): the command computes
    more, as run does, and says so (was: 'unknown mode' with exit 2)."""
    out = tmp_path / "f.json"
    assert main(["flutter", str(SMALL_MODEL), "--rf", str(SYNTHETIC_RF), "--branch", "T-S-1", "--speeds",
                 "80:100:10", "--amplitude", "2", "--json", str(out)]) == 0
    assert "--branch T-S-1: a named mode is not among the lowest modes; computing 60" in capsys.readouterr().err
    d = json.loads(out.read_text())
    assert d["branches"][0]["name"] == "T-S-1" and d["branches"][0]["mode"] == 42
    labels = [m["label"] for m in d["structural_modes"]]
    assert "T-S-1" in labels and len(labels) == 60


def test_full_mode_status(deck_file, tmp_path, capsys):
    """The status word of the full-mode sweep, as section-flutter's: the deck flutters between 24 and 40 m/s
    (test_linear_cli_with_rf_and_errors); a range starting above that is 'unstable_from_start'."""
    rf = str(SYNTHETIC_RF)
    out = tmp_path / "lin.json"
    assert main(["flutter", str(deck_file), "--rf", rf, "--branch", "2", "--speeds", "24:40:4", "--linear",
                 "--B", str(B), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["status"] == "flutter" and "flutter: critical speed" in capsys.readouterr().out
    assert main(["flutter", str(deck_file), "--rf", rf, "--branch", "2", "--speeds", "44:48:4", "--linear",
                 "--B", str(B), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["status"] == "unstable_from_start" and d["critical_speed"] is None
    assert d["branches"][0]["damping_ratio"][0] < 0
    assert "unstable_from_start: critical speed none in range" in capsys.readouterr().out
