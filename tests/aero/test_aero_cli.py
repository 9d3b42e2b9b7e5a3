"""CLI commands section-flutter, section-lco, fit-rf (docs/aero-cli.md)."""

import json

import numpy as np
import pytest

from taichi_flutter.cli import main
from tests.helpers.paths import AERO as MODELS

# Hodges & Pierce section in SI: b = 1 m, rho = 1.225, mu = 20, r^2 = 6/25, f_a = 1 Hz, sigma = 0.4:
# U_cr = 2.1839 b w_a = 13.722 m/s, f = 0.6490 f_a (docs/references.md, exact Theodorsen)
M = 20 * np.pi * 1.225
HP = ["--B", "2", "--m", f"{M}", "--I", f"{0.24 * M}", "--fh", "0.4", "--fa", "1.0", "--a", "-0.2", "--xa", "0.1"]


def test_section_flutter_theodorsen_json(tmp_path):
    out = tmp_path / "sf.json"
    assert main(["section-flutter", *HP, "--fd", "theodorsen", "--speeds", "2:22:1", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["critical_speed"] == pytest.approx(2.1839 * 2 * np.pi, rel=5e-3)
    assert d["critical_frequency"] == pytest.approx(0.6490, rel=5e-3)
    assert {"speed", "frequency", "damping_ratio", "name"} <= set(d["branches"][0])


def test_section_flutter_from_shipped_table_in_other_convention(tmp_path):
    """The shipped flat-plate table (B-down CSV) gives the same Hodges-Pierce speed as the closed form."""
    out = tmp_path / "sf.json"
    assert main(["section-flutter", *HP, "--fd", str(MODELS / "flat_plate_theodorsen.csv"), "--speeds", "4:20:1",
                 "--json", str(out)]) == 0
    assert json.loads(out.read_text())["critical_speed"] == pytest.approx(2.1839 * 2 * np.pi, rel=5e-3)


def test_bad_input_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("# B: 2\n# convention: upside\nVr,H1\n1,2\n2,3\n")
    assert main(["section-flutter", *HP, "--fd", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and "unknown flutter-derivative convention 'upside'" in err
    assert main(["section-flutter", *HP, "--fd", str(MODELS / "truss_girder_synthetic.csv")]) == 2
    assert "give --amplitude DEG" in capsys.readouterr().err


def test_fit_rf_cli(tmp_path):
    out, js = tmp_path / "rf.toml", tmp_path / "fit.json"
    assert main(["fit-rf", str(MODELS / "flat_plate_theodorsen.csv"), "-o", str(out), "--shared-lags", "--A3",
                 "--json", str(js), "--plot", str(tmp_path)]) == 0
    d = json.loads(js.read_text())
    lv = d["levels"][0]
    assert set(lv["fd_errors"]) == {"H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4"}
    # a 2-lag Roger fit of exact Theodorsen: flutter speed within 1 % of the raw FDs on the reference section
    assert abs(d["flutter_check"][0]["relative_difference"]) < 1e-2
    assert (tmp_path / "rf_fit.png").is_file() and out.is_file()


@pytest.mark.slow
def test_section_lco_cli(tmp_path):
    js = tmp_path / "lco.json"
    # paper_1650m's equivalent section (aero.synthetic.TRUSS_SECTION), which the synthetic set is made for
    assert main(["section-lco", "--B", "32", "--m", "43500", "--I", "9.95e6", "--fh", "0.1211", "--fa", "0.1902",
                 "--fd", str(MODELS / "truss_girder_synthetic.csv"), "--rf",
                 str(MODELS / "truss_girder_synthetic_rf.toml"), "--speeds", "32:40:8", "--cycles", "500",
                 "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    a_fd = np.array(d["frequency_domain"]["stable_amplitude_deg"])
    a_td = np.array(d["time_domain"]["stable_amplitude_deg"])
    np.testing.assert_allclose(a_td, a_fd, rtol=2e-2)
