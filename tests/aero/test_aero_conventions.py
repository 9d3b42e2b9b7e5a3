"""FD conventions: converters (taichi_flutter.conventions) and their physical consistency."""

import numpy as np
import pytest

from taichi_flutter import conventions as cv
from taichi_flutter.aero.fd import read_fd_csv, write_fd_csv, FDTable
from taichi_flutter.aero.theodorsen import flat_plate_fds
from taichi_flutter.frequency.section import flutter_analysis


def test_round_trip_all_conventions_unchanged():
    rng = np.random.default_rng(1)
    data = {n: rng.normal(size=7) for n in cv.FD_NAMES}
    for a in cv.FD_CONVENTIONS:
        for b in cv.FD_CONVENTIONS:
            back = cv.convert_fds(cv.convert_fds(data, a, b), b, a)
            for n in cv.FD_NAMES:
                np.testing.assert_allclose(back[n], data[n], rtol=0, atol=1e-14)


def test_scanlan_to_half_width_factors_closed_form():
    # Eq. 2 (B = 2b, k = K/2) against Scanlan's B-based form, same sense of h: H1^b = 2 H1^B, H2^b = 4 H2^B,
    # H3^b = 4 H3^B, H4^b = 2 H4^B, A1^b = 4 A1^B, A2^b = 8 A2^B, A3^b = 8 A3^B, A4^b = 4 A4^B
    # (derived by equating the two force expressions term by term).
    expect = {"H1": 2, "H2": 4, "H3": 4, "H4": 2, "A1": 4, "A2": 8, "A3": 8, "A4": 4}
    for n, f in expect.items():
        assert cv.fd_scale(n, "B-down", "b-down") == pytest.approx(f)
    # flipping h and L (down -> up): H1, H4, A2, A3 unchanged; H2, H3, A1, A4 change sign
    for n in ("H1", "H4", "A2", "A3", "P1", "P4", "A5", "A6"):
        assert cv.fd_scale(n, "B-down", "B-up") == 1.0
    for n in ("H2", "H3", "A1", "A4", "H5", "H6", "P5", "P6"):
        assert cv.fd_scale(n, "B-down", "B-up") == -1.0


def test_unknown_convention_named():
    with pytest.raises(ValueError, match="unknown flutter-derivative convention 'nonsense'"):
        cv.fd_convention("nonsense")


@pytest.mark.parametrize("conv", ["B-down", "b-up", "b-down", "B-up"])
def test_same_physical_data_same_flutter_speed(tmp_path, hodges_section, conv):
    """Theodorsen flat-plate FDs written in any convention give the Hodges-Pierce flutter speed
    U/(b w_a) = 2.1839 (docs/references.md) and the same value to 1e-6 whichever convention they were given in."""
    Vr = np.linspace(2.0, 40.0, 120)
    K = 2 * np.pi / Vr
    fds = flat_plate_fds(K, "theodorsen", conv)
    table = FDTable.from_arrays(Vr, fds, B=hodges_section.B, convention=conv)
    path = tmp_path / f"fp_{conv}.csv"
    write_fd_csv(path, table, convention=conv)
    back = read_fd_csv(path)
    assert back.convention == conv
    speeds = np.linspace(0.5, 3.5, 31)
    r = flutter_analysis(hodges_section, back, speeds)
    ref = flutter_analysis(hodges_section, FDTable.from_arrays(Vr, flat_plate_fds(K, "theodorsen", "B-down"),
                                                               B=hodges_section.B, convention="B-down"), speeds)
    assert r.critical_speed == pytest.approx(ref.critical_speed, rel=1e-6)
    assert r.critical_speed == pytest.approx(2.1839, rel=5e-3)
