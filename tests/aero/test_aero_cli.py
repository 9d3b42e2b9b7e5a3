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


def test_fit_rf_poor_fit_warns(tmp_path, capsys):
    """Level lags without A3 on the exact-Theodorsen table: worst FD error 54 % (limit 5 %) and no flutter
    of the RF model on the reference section: both named on stderr and in the JSON; the defaults (shared
    lags, A3) fit the same table within the limits (worst FD error 4.2 %, flutter -0.64 %)."""
    from taichi_flutter.aero.rational_function import MAX_FD_ERROR, MAX_FLUTTER_DIFFERENCE

    table, js = str(MODELS / "flat_plate_theodorsen.csv"), tmp_path / "fit.json"
    assert main(["fit-rf", table, "-o", str(tmp_path / "rf.toml"), "--lag-layout", "level", "--no-A3",
                 "--json", str(js)]) == 0
    err = capsys.readouterr().err
    d = json.loads(js.read_text())
    assert len(d["warnings"]) == 2 and all(f"warning: {w}" in err for w in d["warnings"])
    assert "poor RF fit: H4 error" in d["warnings"][0] and "limit 5 %" in d["warnings"][0]
    assert "no flutter" in d["warnings"][1]
    assert main(["fit-rf", table, "-o", str(tmp_path / "rf.toml"), "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    assert d["warnings"] == [] and "warning" not in capsys.readouterr().err
    assert d["lag_layout"] == "shared" and d["use_A3"] is True
    worst = max(e["rms_rel"] for e in d["levels"][0]["fd_errors"].values())
    assert worst < MAX_FD_ERROR and abs(d["flutter_check"][0]["relative_difference"]) < MAX_FLUTTER_DIFFERENCE


def test_fit_warnings_thresholds():
    """The limits themselves: 5 % FD error and 2 % flutter speed are flagged just above, not just below."""
    from taichi_flutter.aero.rational_function import FitReport, LevelReport, fit_warnings

    def report(err):
        lv = LevelReport(amplitude=np.deg2rad(2.0), fd_errors={"A2": {"rms_rel": err, "max_abs": 0.0}},
                         lags={}, lags_at_bound=[("Malpha", 5.0)], residual=0.0)
        return FitReport([lv], "shared", (0.02, 5.0), 2, True, "quasi-steady")

    def check(rel):
        return [{"amplitude_deg": 2.0, "critical_speed_fd": 100.0, "critical_speed_rf": 100.0 * (1 + rel),
                 "relative_difference": rel}]

    assert fit_warnings(report(0.049), check(0.019)) == []
    w = fit_warnings(report(0.051), check(-0.021))
    assert w == ["level 2 deg: poor RF fit: A2 error 5.1 % of its largest value (limit 5 %), 1 lags at their bounds",
                 "level 2 deg: RF flutter speed 97.9 m/s vs 100 m/s of the FDs (-2.1 %, limit 2 %)"]
    assert fit_warnings(None, [{**check(0)[0], "critical_speed_rf": None}]) == [
        "level 2 deg: the RF model has no flutter in the check's range, the FDs flutter at 100 m/s"]


def test_section_time_domain_divergence_detected():
    """paper_1650m's equivalent section with the shipped truss RF model: static divergence at 120.1 m/s
    (closed form of frequency.section.divergence_speed with the file's slopes 2 pi, pi/2); at 125 m/s the
    time response leaves 1 rad and is called divergent (no amplitude, the time named), at 40 m/s it is an
    LCO of a few degrees."""
    from taichi_flutter.aero.rational_function import load_rf_toml
    from taichi_flutter.frequency.section import Section, divergence_speed
    from taichi_flutter.time.section import lco_time_domain

    sec = Section(B=32, m=43500, I=9.95e6, fh=0.1211, fa=0.1902, rho=1.225)
    rf = load_rf_toml(MODELS / "truss_girder_synthetic_rf.toml")
    k_a = sec.I * (2 * np.pi * sec.fa) ** 2
    assert divergence_speed(sec, rf) == pytest.approx(np.sqrt(k_a / (np.pi * sec.rho * sec.b**2)), rel=1e-12)
    td = lco_time_domain(sec, rf, [40.0, 125.0], cycles=60, backend="numpy")
    assert list(td["diverged"]) == [False, True]
    assert np.isnan(td["stable_amplitude"][1]) and 0 < td["divergence_time"][1] < td["duration"]
    assert td["divergence_amplitude"][1] > 1.0 and 0 < np.rad2deg(td["stable_amplitude"][0]) < 14


@pytest.mark.slow  # the RF-vs-FD flutter check of 14 levels on this section: ~15 s
def test_section_lco_reports_divergence_and_rf_check(tmp_path, capsys):
    """section-lco --method time with the shipped RF file: at 125 m/s (above the 120.1 m/s static
    divergence, closed form) the response is called divergent on stderr and in the JSON, with the
    section's divergence speed; the RF file is checked against the FD table on this section (within
    fit-rf's 2 %: no fit warning)."""
    js = tmp_path / "lco.json"
    assert main(["section-lco", "--B", "32", "--m", "43500", "--I", "9.95e6", "--fh", "0.1211", "--fa", "0.1902",
                 "--fd", str(MODELS / "truss_girder_synthetic.csv"), "--rf",
                 str(MODELS / "truss_girder_synthetic_rf.toml"), "--speeds", "40,125", "--method", "time",
                 "--cycles", "60", "--json", str(js)]) == 0
    err = capsys.readouterr().err
    d = json.loads(js.read_text())
    assert d["divergence_speed"] == pytest.approx(120.0989, rel=1e-5)
    assert d["time_domain"]["diverged"] == [False, True]
    assert len(d["warnings"]) == 1 and d["warnings"][0].startswith("U = 125 m/s: divergent response")
    assert f"warning: {d['warnings'][0]}" in err
    assert len(d["time_domain"]["flutter_check"]) == 14
    assert all(abs(c["relative_difference"]) < 0.02 for c in d["time_domain"]["flutter_check"])
