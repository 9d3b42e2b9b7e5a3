"""Results files (HDF5, ``taichi_flutter.time.results``): exact round trip, a layout readable with plain h5py,
and the solver checkpoint: restoring it continues a run exactly (1e-12) where set_state alone would not (the
stiffness-damping memory)."""

from dataclasses import replace

import h5py
import numpy as np
import pytest

from taichi_flutter.fem.static import solve_static
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.model.model_builder import ModelBuilder
from taichi_flutter.time.explicit import ExplicitSolver, ExplicitState, Recorder
from taichi_flutter.time.progress import RunProgress, format_duration
from taichi_flutter.time.results import (FORMAT, RecorderData, RunResults, file_sha256, read_checkpoint,
                                         read_results, write_checkpoint, write_results)


def _results(C=3, T=7, K=4, seed=0):
    rng = np.random.default_rng(seed)
    rec = RecorderData("mid", np.arange(T) * 0.01, rng.standard_normal((C, T, K)), np.array([4, 4, 9, 9]),
                       np.array([105, 105, 110, 110]), ["uz", "rx", "uz", "wx"], every=5)
    deck = RecorderData("deck", np.arange(3) * 0.05, rng.standard_normal((C, 3, 2)), np.array([1, 2]),
                        np.array([11, 12]), ["uy", "uy"], every=25)
    attrs = {"n_cases": C, "geometry": "large-deformation", "dt": 1.234e-4, "complete": True, "model_sha256": "ab" * 32,
             "damping_mode_frequencies_hz": [0.12, 0.19], "missing": None}
    cases = {"wind_speed": np.array([30.0, 32.0, np.nan]), "damping_ratio": np.full(C, 0.003),
             "perturb_mode": np.array(["T-S-1", "V-S-1", ""], dtype=object),
             "perturb_mode_number": np.array([13, 5, 0])}
    ins = {"case": np.array([2]), "step": np.array([17]), "time": np.array([0.0021]), "node_id": np.array([110]),
           "node_index": np.array([9])}
    plugins = [{"name": "SelfExcitedForces", "report": {"rho": 1.225, "cases": [{"speed": 30.0, "frozen": None}]},
                "tracked_amplitude": rng.random((C, 5)), "units": {"tracked_amplitude": "rad"}}]
    return RunResults(attrs=attrs, cases=cases, recorders={"mid": rec, "deck": deck}, instabilities=ins,
                      plugins=plugins, case_units={"wind_speed": "m/s", "damping_ratio": "1"},
                      node_ids=np.arange(1, 13), coords=rng.random((12, 3)))


def test_round_trip_gives_the_same_arrays(tmp_path):
    res = _results()
    path = write_results(tmp_path / "r.h5", res)
    back = read_results(path)
    for name, rec in res.recorders.items():
        got = back.recorders[name]
        assert np.array_equal(got.data, rec.data) and got.data.dtype == np.float64
        assert np.array_equal(got.t, rec.t) and got.every == rec.every
        assert np.array_equal(got.node_id, rec.node_id) and np.array_equal(got.node_index, rec.node_index)
        assert got.dof == rec.dof and got.labels == rec.labels and got.units == rec.units
    assert np.array_equal(back.cases["wind_speed"], res.cases["wind_speed"], equal_nan=True)
    assert list(back.cases["perturb_mode"]) == ["T-S-1", "V-S-1", ""]
    assert np.array_equal(back.cases["perturb_mode_number"], [13, 5, 0])
    assert back.case_units["wind_speed"] == "m/s"
    for k, v in res.instabilities.items():
        assert np.array_equal(back.instabilities[k], v)
    assert back.plugins[0]["report"] == res.plugins[0]["report"]
    assert np.array_equal(back.plugins[0]["tracked_amplitude"], res.plugins[0]["tracked_amplitude"])
    assert back.plugins[0]["units"] == {"tracked_amplitude": "rad"}
    assert np.array_equal(back.node_ids, res.node_ids) and np.array_equal(back.coords, res.coords)
    assert back.attrs["geometry"] == "large-deformation" and back.attrs["dt"] == 1.234e-4
    assert back.attrs["complete"] is True and "missing" not in back.attrs
    assert back.recorders["mid"].series(110, "wx").shape == (3, 7)


def test_layout_is_readable_with_plain_h5py(tmp_path):
    """What a MATLAB/h5py user sees: units and dimension labels on the data, channel labels, scales."""
    res = _results()
    write_results(tmp_path / "r.h5", res)
    with h5py.File(tmp_path / "r.h5", "r") as f:
        assert f.attrs["format"] == FORMAT and f.attrs["format_version"] == 1
        d = f["recorders/mid/data"]
        assert d.shape == (3, 7, 4) and d.attrs["dims"] == "case,time,channel"
        assert [dim.label for dim in d.dims] == ["case", "time", "channel"]
        assert np.array_equal(d.dims[1][0][()], res.recorders["mid"].t)  # the time scale attached to dim 1
        assert list(f["recorders/mid/channel_units"].asstr()[()]) == ["m", "rad", "m", "rad/s"]
        assert list(f["recorders/mid/channel_label"].asstr()[()])[1] == "node 105 rx"
        assert f["recorders/mid/time"].attrs["units"] == "s"
        assert f["cases/wind_speed"].attrs["units"] == "m/s"
        assert f["instabilities/time"].attrs["units"] == "s"


def test_checkpoint_file_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    C, N = 3, 5
    st = ExplicitState(rng.random((C, N, 3)), rng.random((C, N, 3, 3)), rng.random((C, N, 3)), rng.random((C, N, 3)),
                       t=0.125, step=1000, started=True)
    ckpt = {"state": st, "fields": {"fprev": rng.random((C, N, 6)), "fail_step": np.array([-1, 4, -1], np.int32)},
            "plugins": [{"lag_states": rng.random((C, 2, 7)), "nested": {"a": rng.random(C)}}, {}]}
    write_checkpoint(tmp_path / "c.h5", _results(C), ckpt, {"dt": 1e-4, "n_cases": C})
    res, back, config = read_checkpoint(tmp_path / "c.h5")
    assert config == {"dt": 1e-4, "n_cases": C}
    for key in ("u", "R", "v", "omega"):
        assert np.array_equal(getattr(back["state"], key), getattr(st, key))
    assert (back["state"].t, back["state"].step, back["state"].started) == (0.125, 1000, True)
    assert np.array_equal(back["fields"]["fprev"], ckpt["fields"]["fprev"])
    assert np.array_equal(back["fields"]["fail_step"], [-1, 4, -1])
    assert np.array_equal(back["plugins"][0]["lag_states"], ckpt["plugins"][0]["lag_states"])
    assert np.array_equal(back["plugins"][0]["nested"]["a"], ckpt["plugins"][0]["nested"]["a"])
    assert back["plugins"][1] == {}
    assert np.array_equal(res.recorders["mid"].data, _results(C).recorders["mid"].data)


def test_sha256_of_the_model_file(tmp_path):
    p = tmp_path / "m.toml"
    p.write_bytes(b"abc")
    assert file_sha256(p) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"  # FIPS 180-2 "abc"


def test_not_a_results_file(tmp_path):
    with h5py.File(tmp_path / "x.h5", "w") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(ValueError, match="not a taichi-flutter-results file"):
        read_results(tmp_path / "x.h5")


def hung_beam():
    """A 40 m beam on two pins hung from a prestressed cable through two hangers at rigid-link arms, dead
    load in equilibrium (Newton): prestress, rigid links and tension-only members in a few nodes."""
    b = ModelBuilder("hung_beam")
    b.material("steel", E=2.0e11, G=8.0e10, density=7850.0)
    b.section("girder", A=0.05, Iy=0.02, Iz=0.2, J=0.01, material="steel", mass_per_length=2000.0,
              polar_mass_per_length=4000.0)
    deck = [b.node(10.0 * i, 0.0, 0.0) for i in range(5)]
    for i in range(4):
        b.beam(deck[i], deck[i + 1], "girder", orientation=(0.0, 0.0, 1.0))
    b.fix(deck[0], ["ux", "uy", "uz", "rx"])
    b.fix(deck[-1], ["uy", "uz", "rx"])
    cab = [b.node(10.0 * i, 3.0, z) for i, z in enumerate((8.0, 5.0, 4.0, 5.0, 8.0))]
    for i in range(4):
        b.truss(cab[i], cab[i + 1], A=0.01, E=2.0e11, mass_per_length=80.0, tension_only=True, tension=4.0e5)
    b.fix(cab[0], ["ux", "uy", "uz"])
    b.fix(cab[-1], ["ux", "uy", "uz"])
    for i in (1, 2, 3):
        arm = b.node(10.0 * i, 3.0, 0.0)
        b.rigid_link(deck[i], [arm])
        b.truss(arm, cab[i], A=0.001, E=2.0e11, mass_per_length=10.0, tension_only=True, tension=5.0e4)
    b.group("deck", deck)
    b.load_case("dead", gravity=1.0)
    model = b.build()
    eq = solve_static(StructuralSystem(model), "dead", n_steps=4, force_tol=1e-12)
    return replace(model, initial_displacement=eq.displacements)


@pytest.fixture(scope="module")
def hung_model():
    return hung_beam()


@pytest.mark.parametrize("geometry", ["large-deformation", "stress-stiffening"])
def test_solver_checkpoint_restores_exactly(hung_model, geometry):
    """Rayleigh damping with a beta term, 4 cases: run 2n steps taking a checkpoint after n (between launches),
    restore it, run n again: the same history and final state to 1e-12 (in fact bitwise: the checkpoint holds
    the solver's own variables). set_state alone re-evaluates the damping memory at the state and misses the
    stiffness damping of the first step after it (> 1e-9): the test would see a restart that forgot it. The
    energy account's accumulators are restored too: its last sample equals the uninterrupted run's bitwise."""
    model = hung_model
    rec = Recorder([2], ("uz", "rx", "vz"), every=7)
    solver = ExplicitSolver(model, 4, geometry, load_case="dead",
                            rayleigh=(np.full(4, 0.05), np.linspace(1e-4, 4e-4, 4)), recorders=[rec], energy_every=50)
    modes = solver.modes(1)
    state = solver.initial_state(mode=0, amplitude=np.linspace(0.05, 0.2, 4), modes=modes)
    n = 1000
    saved = {}

    def at_n(slv, done, total):
        if done == n:  # between two launches, as the CLI's checkpoints
            saved.update(ckpt=slv.checkpoint(), t=rec.t.copy(), data=rec.data.copy())

    ref = solver.run(2 * n, "auto", state=state, chunk=250, callback=at_n)
    ref_t, ref_data, ref_state = rec.t.copy(), rec.data.copy(), ref.state
    ref_energy = solver.energy_history()[1][:, -1]
    ckpt = saved["ckpt"]
    assert ckpt["state"].step == n and len(saved["t"]) == (n + rec.every - 1) // rec.every

    solver.restore(ckpt)
    rec.clear()
    rec.append(saved["t"], saved["data"])
    got = solver.run(n, "auto", chunk=250)
    assert np.array_equal(solver.energy_history()[1][:, -1], ref_energy)
    scale = np.abs(ref_data).max(axis=(0, 1))
    assert np.array_equal(rec.t, ref_t)
    assert np.all(np.abs(rec.data - ref_data).max(axis=(0, 1)) <= 1e-12 * scale)  # per channel (m, rad, m/s)
    for key in ("u", "v", "omega"):
        a, b = getattr(got.state, key), getattr(ref_state, key)
        assert np.abs(a - b).max() <= 1e-12 * max(np.abs(b).max(), 1e-30), key
    assert got.state.step == ref_state.step and got.state.t == ref_state.t

    solver.set_state(ckpt["state"])  # without the damping memory
    plain = solver.run(n, "auto", chunk=250)
    dv = np.abs(plain.state.v - ref_state.v).max() / np.abs(ref_state.v).max()
    assert dv > 1e-9


def test_progress_line_and_tty_detection():
    import io

    class Tty(io.StringIO):
        def isatty(self):
            return True

    s = io.StringIO()
    p = RunProgress(100, 16, stream=s)
    p.update(50)
    p.close()
    assert not p.enabled and s.getvalue() == ""  # not a terminal: nothing
    t = Tty()
    p = RunProgress(100, 16, stream=t, min_interval=0.0)
    p.update(50)
    p.close()
    out = t.getvalue()
    assert "50.0%" in out and "case-steps/s" in out and "ETA" in out and out.endswith("\n")
    assert not RunProgress(10, 1, stream=Tty(), enabled=False).enabled  # --quiet
    assert format_duration(3725) == "1:02:05" and format_duration(65) == "1:05"


def _h5_groups(path):
    out = []
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.append(name) if isinstance(obj, h5py.Group) else None)
    return [None] + out


def test_every_group_opens_with_xarray(tmp_path):
    """netCDF-4 readers (xarray + h5netcdf) open every group of a results and a checkpoint file with named
    dimensions and coordinates (no phony dimensions, no 'case' looked up in a sibling group), and see the
    same values read_results reads (bitwise: the same HDF5 datasets)."""
    import xarray as xr
    res = _results()
    rng = np.random.default_rng(1)
    C, N = 3, 12
    st = ExplicitState(rng.random((C, N, 3)), rng.random((C, N, 3, 3)), rng.random((C, N, 3)), rng.random((C, N, 3)),
                       t=0.5, step=10, started=True)
    ckpt = {"state": st, "fields": {"alive": np.ones(C, np.int32), "qd": rng.random((C, N, 6))},
            "plugins": [{"lag_states": rng.random((C, 2, 7)), "tracker": {"a": rng.random(C)}}]}
    write_checkpoint(tmp_path / "c.h5", res, ckpt, {})
    for group in _h5_groups(tmp_path / "c.h5"):
        with xr.open_dataset(tmp_path / "c.h5", engine="h5netcdf", group=group) as ds:
            assert not any(str(d).startswith("phony_dim") for d in ds.sizes), group
            for name in ds.sizes:  # every dimension has a coordinate with units
                assert "units" in ds[name].attrs, (group, name)
    back = read_results(tmp_path / "c.h5")
    for name, rec in back.recorders.items():
        with xr.open_dataset(tmp_path / "c.h5", engine="h5netcdf", group=f"recorders/{name}") as ds:
            assert ds["data"].dims == ("case", "time", "channel")
            assert np.array_equal(ds["data"].values, rec.data) and np.array_equal(ds["time"].values, rec.t)
            assert ds["time"].attrs["units"] == "s" and list(ds["channel_label"].values) == rec.labels
            assert list(ds["channel_units"].values) == rec.units and np.array_equal(ds["case"].values, np.arange(C))
            assert ds.attrs["every"] == rec.every
    with xr.open_dataset(tmp_path / "c.h5", engine="h5netcdf", group="cases") as ds:
        assert ds["wind_speed"].dims == ("case",) and ds["wind_speed"].attrs["units"] == "m/s"
        assert np.array_equal(ds["wind_speed"].values, back.cases["wind_speed"], equal_nan=True)
        assert list(ds["perturb_mode"].values) == list(back.cases["perturb_mode"])
    with xr.open_dataset(tmp_path / "c.h5", engine="h5netcdf", group="model") as ds:
        assert ds["coords"].dims == ("node", "axis") and list(ds["axis"].values) == ["x", "y", "z"]
        assert np.array_equal(ds["coords"].values, back.coords) and np.array_equal(ds["node_ids"].values, back.node_ids)
    with xr.open_dataset(tmp_path / "c.h5", engine="h5netcdf", group="instabilities") as ds:
        assert ds["time"].dims == ("instability",) and np.array_equal(ds["step"].values, back.instabilities["step"])
    with xr.open_dataset(tmp_path / "c.h5", engine="h5netcdf", group="plugins/0") as ds:
        assert ds["tracked_amplitude"].dims == ("case", "deck_node")
        assert np.array_equal(ds["tracked_amplitude"].values, back.plugins[0]["tracked_amplitude"])
    with xr.open_dataset(tmp_path / "c.h5", engine="h5netcdf", group="checkpoint/state") as ds:
        assert ds["R"].dims == ("case", "node", "row", "column") and np.array_equal(ds["R"].values, st.R)
    with xr.open_dataset(tmp_path / "c.h5", engine="h5netcdf") as ds:
        assert ds.attrs["format"] == FORMAT and ds.attrs["geometry"] == "large-deformation"
    _, got, _ = read_checkpoint(tmp_path / "c.h5")  # the added dimensions are not read back as state
    assert sorted(got["fields"]) == ["alive", "qd"] and sorted(got["plugins"][0]) == ["lag_states", "tracker"]
    assert sorted(back.instabilities) == ["case", "node_id", "node_index", "step", "time"]
