"""The sweep's ensemble file (``taichi_flutter.runs.ensemble``): batch results files stacked along ``case``
into one netCDF-4 file that xarray opens with the per-case coordinates; batches on different sampling
grids are refused, naming both files. Synthetic results files (no solver): the values are compared
bitwise with what ``read_results`` reads from each batch (stacking copies float64 data unchanged)."""

import numpy as np
import pytest
import xarray as xr

from taichi_flutter.errors import UserError
from taichi_flutter.runs.ensemble import CASE_COORDINATES, build_ensemble
from taichi_flutter.time.results import RecorderData, RunResults, read_results, write_results


def _batch(k, C=3):
    """A synthetic batch results file's content: two recorders on their own grids, one instability (case 2)."""
    rng = np.random.default_rng(k)
    mid = RecorderData("mid", np.arange(7) * 0.01, rng.standard_normal((C, 7, 4)), np.array([4, 4, 9, 9]),
                       np.array([105, 105, 110, 110]), ["uz", "rx", "uz", "wx"], every=5)
    deck = RecorderData("deck", np.arange(3) * 0.05, rng.standard_normal((C, 3, 2)), np.array([1, 2]),
                        np.array([11, 12]), ["uy", "uy"], every=25)
    attrs = {"n_cases": C, "geometry": "large-deformation", "dt": 2e-3, "complete": True, "model_sha256": "ab" * 32,
             "spec_sha256": f"{k:064x}", "integrator": "explicit", "rf_sha256": "ef" * 32}
    cases = {"wind_speed": np.array([30.0, 32.0, 34.0]) + k, "damping_ratio": np.full(C, 0.003),
             "perturbation": np.array([f"V-S-1 {k}.{c}" for c in range(C)], dtype=object),
             "rayleigh_beta": rng.random(C)}
    ins = {"case": np.array([2]), "step": np.array([17]), "time": np.array([0.034]), "node_id": np.array([110]),
           "node_index": np.array([9])}
    return RunResults(attrs=attrs, cases=cases, recorders={"mid": mid, "deck": deck}, instabilities=ins,
                      case_units={"wind_speed": "m/s", "damping_ratio": "1", "rayleigh_beta": "s"},
                      node_ids=np.arange(1, 13), coords=rng.random((12, 3)))


def _batches(tmp_path, n=2):
    return [write_results(tmp_path / f"batches/b{k:03d}.h5", _batch(k)) for k in range(n)]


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
        assert ens["perturbation"].values[4] == "V-S-1 1.1" and ens["rayleigh_beta"].attrs["units"] == "s"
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


def test_sample_times_equal_to_round_off_are_one_grid(tmp_path):
    """Checkpoint segments make the same steps' times differ in the last bits (measured 1.4e-17 s): one grid;
    the ensemble keeps the first batch's times."""
    paths = _batches(tmp_path)
    res = read_results(paths[1])
    t0 = res.recorders["mid"].t.copy()
    res.recorders["mid"].t = t0 + np.where(np.arange(t0.size) % 2, 1.4e-17, 0.0)
    write_results(paths[1], res)
    out = build_ensemble(paths, tmp_path / "ensemble.nc")
    with xr.open_dataset(out, engine="h5netcdf") as ens:
        assert np.array_equal(ens["time"].values, read_results(paths[0]).recorders["mid"].t)
