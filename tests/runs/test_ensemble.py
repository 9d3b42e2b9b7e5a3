"""The sweep's ensemble file (``taichi_flutter.runs.ensemble``): batch results files stacked along ``case``
into one netCDF-4 file that xarray opens with the per-case coordinates; batches on different sampling
grids are refused, naming both files. Synthetic results files (no solver): the values are compared
bitwise with what ``read_results`` reads from each batch (stacking copies float64 data unchanged)."""

import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_flutter.errors import UserError
from taichi_flutter.runs.ensemble import CASE_COORDINATES, build_ensemble
from taichi_flutter.time.results import read_results, write_results

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "time"))
from test_results_file import _results  # noqa: E402  (the synthetic results of the results-file tests)

xr = pytest.importorskip("xarray")


def _batches(tmp_path, n=2):
    paths = []
    for k in range(n):
        res = _results(seed=k)
        res.attrs.update(spec_sha256=f"{k:064x}", integrator="explicit", rf_sha256="ef" * 32)
        res.cases["perturbation"] = np.array([f"V-S-1 {k}.{c}" for c in range(3)], dtype=object)
        paths.append(write_results(tmp_path / f"batches/b{k:03d}.h5", res))
    return paths


def test_ensemble_stacks_batches_along_case(tmp_path):
    paths = _batches(tmp_path)
    out = build_ensemble(paths, tmp_path / "ensemble.nc", attrs={"sweep_command": "taichi-flutter sweep ..."})
    with xr.open_dataset(out, engine="h5netcdf") as ens:
        assert ens["data"].dims == ("case", "time", "channel") and ens.sizes["case"] == 6
        assert set(CASE_COORDINATES) <= set(ens.coords) and ens.attrs["recorder"] == "mid"
        assert ens.attrs["sweep_command"] == "taichi-flutter sweep ..."
        assert list(ens["batch"].values) == ["b000"] * 3 + ["b001"] * 3
        assert list(ens["case_in_batch"].values) == [0, 1, 2, 0, 1, 2]
        assert ens["wind_speed"].attrs["units"] == "m/s" and ens["time"].attrs["units"] == "s"
        assert list(ens["geometry"].values) == ["large-deformation"] * 6
        assert list(ens["spec_sha256"].values) == [f"{0:064x}"] * 3 + [f"{1:064x}"] * 3
        assert list(ens["unstable"].values) == [0, 0, 1, 0, 0, 1]  # the fixture's instability in case 2
        assert ens["perturbation"].values[4] == "V-S-1 1.1"
        for k, p in enumerate(paths):
            res = read_results(p)
            assert np.array_equal(ens["data"].values[3 * k:3 * k + 3], res.recorders["mid"].data)
            assert np.array_equal(ens["wind_speed"].values[3 * k:3 * k + 3], res.cases["wind_speed"], equal_nan=True)
        assert list(ens["channel_label"].values) == read_results(paths[0]).recorders["mid"].labels
    with xr.open_dataset(out, engine="h5netcdf", group="recorders/deck") as deck:
        assert deck["data"].dims == ("case", "time", "channel") and deck.sizes["time"] == 3
        assert np.array_equal(deck["data"].values[3:], read_results(paths[1]).recorders["deck"].data)
        assert list(deck["batch"].values)[-1] == "b001"


def test_batches_on_different_sampling_grids_are_refused(tmp_path):
    paths = _batches(tmp_path)
    res = read_results(paths[1])
    res.recorders["mid"].t = res.recorders["mid"].t * 1.5  # another dt
    write_results(paths[1], res)
    with pytest.raises(UserError, match=r"recorder 'mid'.*b000\.h5 has 7 samples.*every 0\.01 s.*b001\.h5 has "
                                        r"7 samples.*every 0\.015 s"):
        build_ensemble(paths, tmp_path / "ensemble.nc")
    assert not (tmp_path / "ensemble.nc").exists()
