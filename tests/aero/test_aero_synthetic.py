"""Shipped aerodynamic data (models/aero): generated as documented, with the trends asked for."""

import numpy as np
import pytest

from taichi_flutter.aero.fd import read_fd_csv
from taichi_flutter.aero.rational_function import load_rf_toml
from taichi_flutter.aero.synthetic import TRUSS_SECTION, main
from taichi_flutter.frequency.section import Section, flutter_analysis, lco_frequency_domain
from tests.helpers.paths import AERO as MODELS, PAPER_MODEL


@pytest.mark.parametrize("kind,name", [("truss", "truss_girder_synthetic.csv"),
                                       ("flat-plate", "flat_plate_theodorsen.csv")])
def test_shipped_tables_are_what_the_documented_command_writes(tmp_path, kind, name):
    out = tmp_path / name
    assert main([kind, str(out)]) == 0
    assert out.read_text() == (MODELS / name).read_text()


def test_flat_plate_file_matches_closed_form():
    from taichi_flutter.aero.theodorsen import flat_plate_fds

    t = read_fd_csv(MODELS / "flat_plate_theodorsen.csv")
    d = t.fds_in("B-down", Vr=10.0)
    ref = flat_plate_fds(2 * np.pi / 10, "theodorsen", "B-down")
    for n in ("H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4"):
        assert d[n] == pytest.approx(float(ref[n]), rel=1e-8)


def test_truss_trends():
    t = read_fd_csv(MODELS / "truss_girder_synthetic.csv")
    Vr = np.linspace(2, 12, 11)
    lo = t.fds_in("B-down", Vr=Vr, amplitude=np.deg2rad(1))
    hi = t.fds_in("B-down", Vr=Vr, amplitude=np.deg2rad(14))
    for n in ("H1", "H4"):
        np.testing.assert_allclose(lo[n], hi[n], rtol=1e-12)
    for n in ("H2", "H3", "A1", "A2", "A3", "A4"):
        assert np.max(np.abs(lo[n] - hi[n])) > 0.02 * np.max(np.abs(lo[n])), n
    assert np.all(hi["A2"] < lo["A2"])  # more torsional aerodynamic damping at larger amplitude


def test_truss_soft_flutter_on_equivalent_section():
    """The bridge's equivalent 2-DOF section (TRUSS_SECTION, a proxy of paper_1650m: it flutters ~3 %
    above the full-mode bridge): flutter at 25-30 m/s (xi = 0) at the smallest amplitude, stable LCOs of
    several degrees at 32-42 m/s growing with speed (frequency-domain zero-damping search)."""
    t = read_fd_csv(MODELS / "truss_girder_synthetic.csv")
    sec = Section(**TRUSS_SECTION)
    r = flutter_analysis(sec, t, np.arange(16.0, 40.0, 2.0), amplitude=np.deg2rad(1.0))
    assert 25.0 <= r.critical_speed <= 30.0
    speeds = np.array([32.0, 37.0, 42.0])
    lco = lco_frequency_domain(sec, t, speeds, np.deg2rad(np.arange(1.0, 14.01, 0.5)))
    a = np.rad2deg(lco.stable_amplitude)
    assert np.all(np.isfinite(a)) and np.all(np.diff(a) > 0) and a[0] > 2.0 and a[-1] < 14.0


def test_shipped_rf_reproduces_table_and_time_domain_lco():
    """The shipped RF file reproduces the table's FDs (the set is of Roger form by construction), and the
    time-domain LCO at 34 m/s agrees with the frequency-domain zero-damping amplitude within 2 %
    (500 torsional cycles: the growth is slow this close above flutter; measured 0.06 %; after 250
    cycles it is still 3 % short)."""
    from taichi_flutter.time.section import lco_time_domain

    t = read_fd_csv(MODELS / "truss_girder_synthetic.csv")
    rf = load_rf_toml(MODELS / "truss_girder_synthetic_rf.toml")
    Vr = t.levels[0].Vr
    for A in np.deg2rad([1.0, 6.0, 14.0]):
        a, b = t.fds(Vr=Vr, amplitude=A), rf.fds(Vr=Vr, amplitude=A)
        for n in ("H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4"):
            np.testing.assert_allclose(b[n], a[n], rtol=1e-6, atol=1e-6 * np.max(np.abs(a[n])), err_msg=n)
    sec = Section(**TRUSS_SECTION)
    fd = lco_frequency_domain(sec, t, [34.0], np.deg2rad(np.arange(1.0, 14.01, 0.5)))
    td = lco_time_domain(sec, rf, [34.0], cycles=500)
    assert td["converged"][0]
    assert td["stable_amplitude"][0] == pytest.approx(fd.stable_amplitude[0], rel=2e-2)



@pytest.mark.parametrize("layout", ["level", "shared"])
def test_both_lag_layouts_recover_the_construction_lags(layout):
    """Every component of the construction is exactly of Roger form with Jones' B-based lags 0.091 and
    0.6 (d_s = 0.6), so a 2-lag fit in either layout (level-specific lags per level and component, the
    paper's Tables 3-6; or shared) must recover them (1e-5) with FD errors at round-off (rms/max < 1e-6;
    measured ~1e-9), none at a bound. Levels 1, 7, 14 deg of the shipped construction."""
    from taichi_flutter.aero.rational_function import fit_rf
    from taichi_flutter.aero.synthetic import truss_girder_table

    table = truss_girder_table(amplitudes_deg=np.array([1.0, 7.0, 14.0]))
    _, rep = fit_rf(table, n_lags=2, lag_layout=layout, use_A3=True)
    for lv in rep.levels:
        assert not lv.lags_at_bound
        for comp, lags in lv.lags.items():
            np.testing.assert_allclose(sorted(lags), [0.091, 0.6], rtol=1e-5, err_msg=comp)
        assert max(e["rms_rel"] for e in lv.fd_errors.values()) < 1e-6

# --- the requirement on the shipped bridge (issue 5: paper_1650m, T-S-1 branch) ---------------------------


class Construction:
    """The documented construction (file header, docs/aero-data.md) evaluated directly at any K, at one
    amplitude level, with the parameters read from the file's ``parameters`` key: a reference that
    involves neither the table's PCHIP interpolation nor the RF fit."""

    amplitudes = None
    amplitude_dof = "alpha"

    def __init__(self, table, amplitude_deg):
        from taichi_flutter.aero.theodorsen import FlatPlate

        text = dict(kv.split("=") for kv in table.meta["parameters"].replace(" ", "").split(","))
        self.p = {k: float(v) for k, v in text.items()}
        self.A, self.B, self.jones = amplitude_deg, table.B, FlatPlate("jones")

    def transfer(self, K, amplitude=None):
        p, A = self.p, self.A
        K = np.atleast_1d(np.asarray(K, dtype=float))
        Q = self.jones.transfer(K)
        R = 1j * K / (1j * K + p["d_s"])
        s = (A - 1.0) / 13.0
        Q[..., 0, 2] -= p["c_L"] * s * 2 * np.pi * R
        Q[..., 2, 0] *= 1 - p["c_M"] * s
        Q[..., 2, 2] += p["a_0"] / (1 + p["kappa"] * (A - 1.0)) * R
        return Q


@pytest.fixture(scope="module")
def bridge():
    from taichi_flutter.frequency.fullmode import build_problem
    from taichi_flutter.model import load_model

    model = load_model(PAPER_MODEL)
    probs = {xi: build_problem(model, B=32.0, n_modes=30, damping=xi) for xi in (0.0, 0.003)}
    assert "T-S-1" in probs[0.0].labels, probs[0.0].labels
    return probs, probs[0.0].resolve_mode("T-S-1")


def test_bridge_flutters_in_paper_range_rf_and_raw_fds_agree(bridge):
    """Requirement: paper_1650m (full mode, T-S-1, xi_s = 0, 1 deg) flutters at 25-30 m/s (measured
    27.0 m/s, 0.184 Hz). The shipped RF and the raw table give the flutter speed of the construction
    evaluated directly: RF within 1e-6 (the construction is of Roger form with the fitted lags, FD error
    ~1e-9, frequency iteration 1e-7; measured 1e-11), the table within 1e-3 (PCHIP in Vr on a 0.5 grid;
    measured 1.7e-4). With Rayleigh damping 0.3 % on V-S-1/T-S-1 (case 2): higher (measured 33.0 m/s),
    RF and table agreeing within 1e-3 (measured 3e-5)."""
    from taichi_flutter.frequency.fullmode import FullModeSolver, linear_flutter

    probs, j = bridge
    t = read_fd_csv(MODELS / "truss_girder_synthetic.csv")
    rf = load_rf_toml(MODELS / "truss_girder_synthetic_rf.toml")
    speeds = np.arange(20.0, 36.1, 4.0)
    one = np.deg2rad(1.0)
    u = {}
    for xi, prob in probs.items():
        for name, aero in (("exact", Construction(t, 1.0)), ("table", t), ("rf", rf)):
            if xi and name == "exact":
                continue
            r = linear_flutter(FullModeSolver(prob, aero), speeds, [j], amplitude=one)
            assert r.critical_branch == "T-S-1"
            u[xi, name] = r.critical_speed
    assert 25.0 <= u[0.0, "exact"] <= 30.0
    assert u[0.0, "rf"] == pytest.approx(u[0.0, "exact"], rel=1e-6)
    assert u[0.0, "table"] == pytest.approx(u[0.0, "exact"], rel=1e-3)
    assert u[0.003, "rf"] == pytest.approx(u[0.003, "table"], rel=1e-3)
    assert u[0.003, "rf"] > u[0.0, "rf"] + 1.0


def test_bridge_soft_flutter_lcos(bridge):
    """Requirement: stable LCOs of several degrees at 32-42 m/s on paper_1650m (xi_s = 0, full-mode
    nonlinear scan with the shipped RF, amplitude at mid-span), growing with speed, inside the
    1-14 deg levels (measured 4.7 deg at 32 m/s, 8.1 at 37, 11.5 at 42)."""
    from taichi_flutter.frequency.fullmode import FullModeSolver, nonlinear_scan

    probs, j = bridge
    rf = load_rf_toml(MODELS / "truss_girder_synthetic_rf.toml")
    speeds = np.array([32.0, 37.0, 42.0])
    nl = nonlinear_scan(FullModeSolver(probs[0.0], rf), speeds, np.deg2rad(np.arange(1.0, 14.01, 1.0)), j,
                        progress=False)
    assert nl.converged.all()
    assert [e["speed"] for e in nl.lco] == list(speeds) and all(e["stable"] for e in nl.lco)
    a = np.array([e["amplitude_deg"] for e in nl.lco])
    assert np.all(np.diff(a) > 0) and a[0] > 2.0 and a[-1] < 14.0
