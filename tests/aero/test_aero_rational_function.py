"""Rational-function fits (Roger form, Eqs. 23-24, 37) against R.T. Jones' exact-Roger flat plate."""

import numpy as np
import pytest

from taichi_flutter.aero.rational_function import fit_rf, load_rf_toml, save_rf_toml
from taichi_flutter.aero.theodorsen import FlatPlate, flat_plate_fds
from taichi_flutter.aero.fd import FDTable


@pytest.mark.parametrize("fixture", ["jones_rf_level", "jones_rf_shared"])
def test_two_lag_fit_recovers_jones_lags(request, fixture):
    # docs/references.md: Jones' Wagner approximation makes the flat plate exactly of Roger form with B-based
    # lags 0.091 and 0.6 (= 2 x 0.0455, 2 x 0.3)
    model, report = request.getfixturevalue(fixture)
    for comp, lags in report.levels[0].lags.items():
        assert lags == pytest.approx([0.091, 0.6], abs=1e-3), comp
    assert report.levels[0].lags_at_bound == []
    for name, e in report.levels[0].fd_errors.items():
        assert e["rms_rel"] < 1e-6, name


def test_quasi_steady_constraints_eq37(jones_rf_level):
    model, _ = jones_rf_level
    P = model.poly[0]  # [force, motion, (A1, A2, A3)]; forces L, D, M; motions h, p, alpha
    assert P[0, 0, 0] == 0.0 and P[2, 0, 0] == 0.0  # A_Lh1 = A_Mh1 = 0
    assert P[0, 2, 0] == pytest.approx(2 * np.pi)  # A_La1 = dC_L/dalpha (B-based)
    assert P[2, 2, 0] == pytest.approx(np.pi / 2)  # A_Ma1 = dC_M/dalpha


def test_back_calculated_fds_equal_closed_form(jones_rf_shared):
    model, _ = jones_rf_shared
    K = 2 * np.pi / np.array([3.0, 8.0, 17.0, 33.0])
    fit = model.fds(K)
    ref = flat_plate_fds(K, "jones", "B-up")
    for n, v in ref.items():
        np.testing.assert_allclose(fit[n], v, rtol=1e-7, atol=1e-9, err_msg=n)


def test_toml_round_trip(tmp_path, jones_rf_level, jones_rf_shared):
    for model, _ in (jones_rf_level, jones_rf_shared):
        p = tmp_path / f"{model.lag_layout}.toml"
        save_rf_toml(p, model, header="test")
        back = load_rf_toml(p)
        K = np.geomspace(0.1, 6, 9)
        np.testing.assert_allclose(back.transfer(K), model.transfer(K), rtol=1e-14, atol=1e-14)
        assert back.lag_layout == model.lag_layout


def test_toml_errors_named(tmp_path, jones_rf_level):
    model, _ = jones_rf_level
    p = tmp_path / "rf.toml"
    save_rf_toml(p, model)
    p.write_text(p.read_text().replace("lag_layout = \"level\"", "lag_layout = \"sometimes\""))
    with pytest.raises(ValueError, match="lag_layout = 'sometimes'"):
        load_rf_toml(p)


def test_toml_unknown_keys_and_components_name_the_file(tmp_path, jones_rf_shared):
    """Unknown top-level and level keys are refused, as in model and bridge files (a misspelt key was
    silently ignored); an unknown component names the file."""
    model, _ = jones_rf_shared
    p = tmp_path / "rf.toml"
    save_rf_toml(p, model)
    text = p.read_text()
    p.write_text("lag_layuot = \"shared\"\n" + text)
    with pytest.raises(ValueError, match=r"rf.toml: unknown top-level key\(s\) 'lag_layuot'; allowed: B, "):
        load_rf_toml(p)
    p.write_text(text.replace("[level.Lh]", "[level.Lhh]"))
    with pytest.raises(ValueError, match=r"rf.toml: level 1: unknown key\(s\) 'Lhh'"):
        load_rf_toml(p)
    p.write_text(text.replace('"Lh",', '"Xh",', 1))
    with pytest.raises(ValueError, match=r"rf.toml: components: unknown RF component 'Xh'"):
        load_rf_toml(p)


def test_amplitude_levels_and_flagged_bounds():
    # two levels of differently scaled flat plates; a tight lag upper bound must be flagged
    Vr = np.linspace(2, 30, 40)
    K = 2 * np.pi / Vr
    f1 = flat_plate_fds(K, "jones", "B-down")
    fds = {n: np.stack([v, 1.2 * v]) for n, v in f1.items()}
    t = FDTable.from_arrays(Vr, fds, B=1.0, convention="B-down", amplitudes=np.deg2rad([1.0, 5.0]))
    model, rep = fit_rf(t, lag_bounds=(0.02, 0.3), lag_layout="shared", use_A3=True, constraints="none")
    assert any(abs(l - 0.3) < 1e-6 for _, l in rep.levels[0].lags_at_bound)
    # Eq. 33: the RF model at 3 deg is the mean of the two levels
    Q = model.transfer(K, np.deg2rad(3.0))
    np.testing.assert_allclose(Q, 0.5 * (model.transfer(K, np.deg2rad(1.0)) + model.transfer(K, np.deg2rad(5.0))))
    with pytest.raises(ValueError, match="outside the RF levels 1..5 deg"):
        model.transfer(K, np.deg2rad(6.0))
