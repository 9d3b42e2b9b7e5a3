"""Section-model branch tracking whatever speed grid is given, and the sweep's status (issue 14).

Reference: the exact harmonic flutter condition of the 2-DOF section with Theodorsen's aerodynamics,
written here from the textbook form (Hodges & Pierce, "Introduction to structural dynamics and
aeroelasticity", Sect. 5.5; h positive down, docs/references.md) and solved for (U, omega) by Newton,
independently of the p-k tracking, of ``aero_matrix`` and of the package's sign conventions. At zero
damping of a branch the p-k eigenvalue is exactly s = i omega with viscous structural damping included, so
both give the same root; the tolerance 1e-8 is Brent's speed tolerance (1e-9 relative; the frequency fixed
point is converged to 1e-11) with a margin of 10 (measured: 2e-11), far below any physical effect and
independent of the CPU (NumPy/SciPy in float64, round-off ~1e-14).
"""

import json

import numpy as np
import pytest
from scipy.optimize import fsolve
from scipy.special import hankel2

from taichi_flutter.aero.theodorsen import FlatPlate
from taichi_flutter.cli import main
from taichi_flutter.frequency.section import (DIVERGENCE, FLUTTER, STABLE, UNSTABLE_FROM_START, Section,
                                              divergence_speed, flutter_analysis)

# the issue's section: B 31 m, 22,740 kg/m, 2.47e6 kg m^2/m, 0.10 / 0.278 Hz, 0.3 %, rho 1.22
ISSUE = dict(B=31.0, m=22740.0, I=2.47e6, fh=0.10, fa=0.278, xi_h=0.003, xi_a=0.003, rho=1.22)
ARGS = ["--B", "31", "--m", "22740", "--I", "2.47e6", "--fh", "0.10", "--fa", "0.278", "--xi", "0.003",
        "--rho", "1.22", "--fd", "theodorsen"]


def theodorsen_flutter(sec: Section, U0, w0):
    """(U, omega) where det D(U, omega) = 0, D the harmonic 2-DOF flutter matrix (h down)."""
    b, rho, a, m, I = sec.b, sec.rho, sec.a, sec.m, sec.I
    S = m * sec.xa * b
    wh, wa = 2 * np.pi * sec.fh, 2 * np.pi * sec.fa
    kh, ka = m * wh**2, I * wa**2
    ch, ca = 2 * sec.xi_h * m * wh, 2 * sec.xi_a * I * wa

    def det(x):
        U, w = x
        k = w * b / U
        C = hankel2(1, k) / (hankel2(1, k) + 1j * hankel2(0, k))
        iw = 1j * w
        circ_h, circ_a = 2 * np.pi * rho * U * b * C * iw, 2 * np.pi * rho * U * b * C * (U + b * (0.5 - a) * iw)
        L_h = np.pi * rho * b**2 * (-(w**2)) + circ_h
        L_a = np.pi * rho * b**2 * (iw * U + b * a * w**2) + circ_a
        M_h = np.pi * rho * b**2 * (-b * a * w**2) + b * (a + 0.5) * circ_h
        M_a = np.pi * rho * b**2 * (-U * b * (0.5 - a) * iw + b**2 * (1 / 8 + a**2) * w**2) + b * (a + 0.5) * circ_a
        D = np.array([[-(w**2) * m + iw * ch + kh + L_h, -(w**2) * S + L_a],
                      [-(w**2) * S - M_h, -(w**2) * I + iw * ca + ka - M_a]])
        d = np.linalg.det(D) / (kh * ka)
        return [d.real, d.imag]

    U, w = fsolve(det, [U0, w0], xtol=1e-13)
    assert np.max(np.abs(det([U, w]))) < 1e-10
    return U, w


@pytest.fixture(scope="module")
def reference():
    return theodorsen_flutter(Section(**ISSUE), 75.0, 2 * np.pi * 0.19)


@pytest.mark.parametrize("speeds", [np.arange(10.0, 95.5, 1.0), np.arange(60.0, 96.0, 5.0),
                                    np.array([10.0, 30.0, 50.0, 70.0, 90.0])])
def test_crossing_found_whatever_the_grid(reference, speeds):
    """The torsion crossing near 77.24 m/s on fine, coarse and very coarse grids, both branches defined at
    every speed (the heave branch turns aperiodic near 75.5 m/s: frequency 0, damping ratio +-1)."""
    U_ref, w_ref = reference
    r = flutter_analysis(Section(**ISSUE), FlatPlate("theodorsen"), speeds)
    assert r.status == FLUTTER
    assert r.critical_speed == pytest.approx(U_ref, rel=1e-8)
    assert 2 * np.pi * r.critical_frequency == pytest.approx(w_ref, rel=1e-8)
    assert r.branch_names[r.critical_branch] == "torsion"
    assert np.all(np.isfinite(r.damping)) and np.all(np.isfinite(r.frequency))


def test_issue_command_unstable_from_start(tmp_path, capsys, reference):
    """The issue's command (80:95:1, flutter at 77.2 m/s is below it): status unstable_from_start in the
    JSON and in the printed line, the crossing below the range named, both branches present."""
    js = tmp_path / "sf.json"
    assert main(["section-flutter", *ARGS, "--speeds", "80:95:1", "--json", str(js)]) == 0
    out = capsys.readouterr().out
    d = json.loads(js.read_text())
    assert d["status"] == UNSTABLE_FROM_START and out.startswith(UNSTABLE_FROM_START)
    assert d["critical_speed"] is None
    assert d["crossing_below_range"] == pytest.approx(reference[0], rel=1e-8)
    by_name = {b["name"]: b for b in d["branches"]}
    assert set(by_name) == {"heave", "torsion"}
    assert by_name["torsion"]["damping_ratio"][0] < 0
    for b in d["branches"]:
        assert all(v is not None for v in b["damping_ratio"]) and all(v is not None for v in b["frequency"])


def test_stable_status(capsys):
    assert main(["section-flutter", *ARGS, "--speeds", "5:60:5"]) == 0
    assert capsys.readouterr().out.startswith(STABLE)


def test_divergence_speed_closed_form():
    """Static divergence of the flat-plate section against the classical U_D = sqrt(k_a / (2 pi rho b^2
    (a + 1/2))) (Hodges & Pierce Sect. 5.3), and the real root of the p-k state matrix changing sign there
    (the aperiodic heave branch: damping ratio +1 below U_D, -1 above)."""
    for a in (0.0, -0.2, 0.3):
        sec = Section(**{**ISSUE, "a": a})
        k_a = sec.I * (2 * np.pi * sec.fa) ** 2
        U_D = np.sqrt(k_a / (2 * np.pi * sec.rho * sec.b**2 * (a + 0.5)))
        assert divergence_speed(sec, FlatPlate("theodorsen")) == pytest.approx(U_D, rel=1e-12)
    sec = Section(**ISSUE)
    U_D = divergence_speed(sec, FlatPlate("theodorsen"))
    r = flutter_analysis(sec, FlatPlate("theodorsen"), np.array([0.99, 1.01]) * U_D)
    j = r.branch_names.index("heave")
    assert list(r.frequency[j]) == [0.0, 0.0] and list(r.damping[j]) == [1.0, -1.0]
    # heave above torsion and the elastic axis aft: no flutter before divergence; the real root that
    # changes sign there is what the status reports
    sec = Section(**{**ISSUE, "fh": 0.3, "a": 0.3})
    U_D = divergence_speed(sec, FlatPlate("theodorsen"))
    speeds = np.linspace(0.5 * U_D, 1.2 * U_D, 8)
    r = flutter_analysis(sec, FlatPlate("theodorsen"), speeds)
    assert r.status == DIVERGENCE and r.critical_speed is None
    real = r.frequency == 0
    assert np.all(r.damping[real & (speeds > U_D)] == -1) and np.all(r.damping[real & (speeds < U_D)] == 1)
    assert np.any(real & (speeds > U_D))
