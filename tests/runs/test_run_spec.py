"""The run specification (taichi_flutter.runs.spec, docs/run-spec.md): ``run`` with options and ``run --spec`` of
the spec those options write give the same recorded data bit for bit (one code path: options -> spec ->
driver); the TOML round trip is exact and the hash stable; every malformed spec is refused with one line
naming the file, the field and the value, before anything runs.

The explicit runs use the options of tests/cli/test_run_cli.py (2 cases, large deformation, Rayleigh damping,
one recorder) so that their kernels come from the offline cache."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from taichi_flutter.cli import main
from taichi_flutter.runs.cases import Case, CaseTable, Perturbation
from taichi_flutter.runs.spec import RunSpec, dump_spec, load_spec
from taichi_flutter.time.results import file_sha256, read_results

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models/small_suspension/model.toml"
RF = ROOT / "models/aero/truss_girder_synthetic_rf.toml"
MID = 6


def options(*extra):
    return ["run", str(MODEL), "--geometry", "large-deformation", "--duration", "0.3", "--dt", "auto",
            "--perturb", f"mode=V-S-1,amplitude=0.2:0.4:0.2m,node={MID}", "--damping", "1%",
            "--damping-modes", "V-S-1,V-A-1", "--record", f"nodes={MID},dofs=uz+rx+vz,every=10,name=mid",
            "--quiet", *extra]


def test_options_and_their_spec_give_identical_records(tmp_path):
    """Bitwise: the same spec (equal hash) through the same driver; the results file names the spec hash."""
    spec_file = tmp_path / "batch.toml"
    assert main(options("--write-spec", str(spec_file))) == 0
    spec = load_spec(spec_file)
    a, b = tmp_path / "options.h5", tmp_path / "spec.h5"
    assert main(options("-o", str(a))) == 0
    assert main(["run", "--spec", str(spec_file), "-o", str(b), "--quiet"]) == 0
    ra, rb = read_results(a), read_results(b)
    assert ra.attrs["spec_sha256"] == rb.attrs["spec_sha256"] == spec.sha256()
    assert ra.recorders.keys() == rb.recorders.keys() == {"mid"}
    for name in ra.recorders:
        assert np.array_equal(ra.recorders[name].t, rb.recorders[name].t)
        assert np.array_equal(ra.recorders[name].data, rb.recorders[name].data)
    for key in ("rayleigh_alpha", "rayleigh_beta", "perturb_amplitude", "perturbation"):
        assert list(ra.cases[key]) == list(rb.cases[key]), key
    assert ra.attrs["dt"] == rb.attrs["dt"] and ra.attrs["n_cases"] == 2


def test_damping_model_option_is_carried_by_the_spec_to_the_solver(tmp_path):
    """``--damping-model rayleigh`` is a spec field (and changes the spec hash); the results file names the
    model the solver ran with; without the option the spec leaves it to the solver's default."""
    default, rayleigh = tmp_path / "default.toml", tmp_path / "rayleigh.toml"
    assert main(options("--write-spec", str(default))) == 0
    assert main(options("--damping-model", "rayleigh", "--write-spec", str(rayleigh))) == 0
    a, b = load_spec(default), load_spec(rayleigh)
    assert a.damping_model is None and b.damping_model == "rayleigh" and a.sha256() != b.sha256()
    out = tmp_path / "rayleigh.h5"
    assert main(["run", "--spec", str(rayleigh), "-o", str(out), "--quiet"]) == 0
    assert read_results(out).attrs["damping_model"] == "rayleigh"


def test_rayleigh_stiffness_and_mean_angle_are_carried_by_the_spec(tmp_path, capsys):
    """``--rayleigh-stiffness initial`` and ``--mean-angle excluded`` are spec fields (absent by default, so
    earlier hashes stand); the results file names the tangent the run's damping used; a bad
    ``wind.mean_angle`` is refused naming the field and the value."""
    default, initial = tmp_path / "default.toml", tmp_path / "initial.toml"
    assert main(options("--write-spec", str(default))) == 0
    assert main(options("--rayleigh-stiffness", "initial", "--write-spec", str(initial))) == 0
    a, b = load_spec(default), load_spec(initial)
    assert a.rayleigh_stiffness is None and "rayleigh_stiffness" not in default.read_text()
    assert b.rayleigh_stiffness == "initial" and a.sha256() != b.sha256()
    out = tmp_path / "initial.h5"
    assert main(["run", "--spec", str(initial), "-o", str(out), "--quiet"]) == 0
    assert read_results(out).attrs["rayleigh_stiffness"] == "initial"
    wind = tmp_path / "wind.toml"
    assert main(["run", str(MODEL), "--duration", "0.3", "--rf", str(RF), "--speeds", "40", "--mean-angle",
                 "excluded", "--write-spec", str(wind), "--quiet"]) == 0
    assert load_spec(wind).wind.mean_angle == "excluded"
    bad = _edit(wind, 'mean_angle = "excluded"', 'mean_angle = "halved"')
    capsys.readouterr()
    assert main(["run", "--spec", str(bad), "-o", str(tmp_path / "never.h5"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "wind.mean_angle = 'halved'" in err and "included or excluded" in err, err
    assert main(["run", str(MODEL), "--duration", "0.3", "--mean-angle", "excluded", "--quiet"]) == 2
    assert "--mean-angle needs --rf" in capsys.readouterr().err


def test_layout_option_is_carried_by_the_spec_to_the_solver(tmp_path, capsys):
    """``--layout cooperative`` is a spec field (another hash; absent, the TOML has no ``layout`` key, so the
    hashes of earlier specs stand); the results file names the layout and threads the solver ran."""
    default, coop = tmp_path / "default.toml", tmp_path / "coop.toml"
    assert main(options("--write-spec", str(default))) == 0
    assert main(options("--layout", "cooperative", "--write-spec", str(coop))) == 0
    a, b = load_spec(default), load_spec(coop)
    assert a.layout is None and "layout" not in default.read_text()
    assert b.layout == "cooperative" and a.sha256() != b.sha256()
    out = tmp_path / "coop.h5"
    assert main(["run", "--spec", str(coop), "-o", str(out), "--quiet"]) == 0
    attrs = read_results(out).attrs
    assert attrs["layout"] == "cooperative" and attrs["threads"] >= 1
    capsys.readouterr()
    hht = options("--integrator", "hht", "--dt", "0.05", "--layout", "blocks", "--write-spec", str(tmp_path / "h.toml"))
    assert main(hht) == 2
    err = capsys.readouterr().err
    assert "--layout blocks" in err and "has none" in err, err


def test_implicit_options_and_their_spec_give_identical_records(tmp_path):
    """The same for an implicit integrator (HHT, its parameters in the spec; cases in this process)."""
    spec_file = tmp_path / "hht.toml"
    hht = ["--geometry", "stress-stiffening", "--integrator", "hht", "--hht-alpha", "0.1", "--dt", "0.05"]
    argv = options(*hht)
    argv[argv.index("--duration") + 1] = "0.5"
    argv.remove("--geometry"), argv.remove("large-deformation")
    argv = [a.replace("every=10", "every=1") for a in argv]
    assert main(argv + ["--write-spec", str(spec_file)]) == 0
    assert load_spec(spec_file).integrator.hht_alpha == 0.1
    a, b = tmp_path / "options.h5", tmp_path / "spec.h5"
    assert main(argv + ["--processes", "1", "-o", str(a)]) == 0
    assert main(["run", "--spec", str(spec_file), "--processes", "1", "-o", str(b), "--quiet"]) == 0
    ra, rb = read_results(a), read_results(b)
    assert ra.attrs["spec_sha256"] == rb.attrs["spec_sha256"] and rb.attrs["hht_alpha"] == 0.1
    assert np.array_equal(ra.recorders["mid"].data, rb.recorders["mid"].data)
    assert np.all(np.isfinite(rb.recorders["mid"].data)) and rb.recorders["mid"].data.shape[1] == 11


def test_round_trip_is_exact_and_the_hash_stable(tmp_path):
    """dump -> load gives an equal spec with the same hash; the hash changes with any field; the case table is
    speed x damping x perturbation, speed slowest (the rule of `run`)."""
    perts = [Perturbation("T-S-1", float(np.deg2rad(a)), "rad", dof="rx") for a in (0.5, 1.0)]
    table = CaseTable.combine([20.0, 40.0], [0.0, 0.003], perts)
    assert [(c.wind_speed, c.damping_ratio, c.perturbation.amplitude) for c in table][:3] == [
        (20.0, 0.0, perts[0].amplitude), (20.0, 0.0, perts[1].amplitude), (20.0, 0.003, perts[0].amplitude)]
    assert len(table) == 8 and table[4].wind_speed == 40.0
    from taichi_flutter.runs.spec import WindSpec

    spec = RunSpec(model=str(MODEL.resolve()), model_sha256=file_sha256(MODEL), duration=2.5, cases=table,
                   geometry="stress-stiffening", dt=1e-3 / 3, checkpoint_every=1.0,
                   wind=WindSpec(str(RF.resolve()), file_sha256(RF), frozen_amplitude=float(np.deg2rad(2)),
                                 frozen_amplitude_unit="rad"))
    path = dump_spec(spec, tmp_path / "s.toml")
    back = load_spec(path)
    assert back == spec and back.sha256() == spec.sha256()
    assert back.dt == 1e-3 / 3 and back.cases[7].perturbation.amplitude == float(np.deg2rad(1.0))
    assert spec.with_(duration=2.6).sha256() != spec.sha256()
    # relative paths are relative to the spec file
    text = path.read_text().replace(str(MODEL.resolve()), "model.toml")
    (tmp_path / "model.toml").write_bytes(MODEL.read_bytes())
    (tmp_path / "rel.toml").write_text(text)
    assert load_spec(tmp_path / "rel.toml").model == str((tmp_path / "model.toml").resolve())


def test_start_motions_file_is_reproducible(tmp_path):
    """The same motions give the same bytes (a stable SHA-256, hence a stable spec hash), read back exactly."""
    from taichi_flutter.runs.starts import read_start_motions, write_start_motions
    from taichi_flutter.time.flutter_start import BranchMotion

    rng = np.random.default_rng(1)
    z = lambda *shape: rng.normal(size=shape) + 1j * rng.normal(size=shape)  # noqa: E731
    motions = [None, BranchMotion(-0.01 + 3.7j, z(12), z(4, 6), z(3, 3), 40.0), None,
               BranchMotion(0.02 + 3.9j, z(12), z(4, 6), z(3, 3), 44.0)]
    a = write_start_motions(tmp_path / "a.npz", motions)
    b = write_start_motions(tmp_path / "b.npz", motions)
    assert a.read_bytes() == b.read_bytes()
    back = read_start_motions(a, 4, [1, 3], "test")
    assert back[0] is None and back[2] is None and back[3].speed == 44.0 and back[1].lam == motions[1].lam
    for key in ("x", "x6", "deck_motion"):
        assert np.array_equal(getattr(back[3], key), getattr(motions[3], key))
    with pytest.raises(Exception, match=r"test: holds the motions of cases \[1, 3\]"):
        read_start_motions(a, 4, [1], "test")


def _good(tmp_path) -> Path:
    path = tmp_path / "good.toml"
    assert main(options("--write-spec", str(path))) == 0
    return path


def _edit(path: Path, old: str, new: str, name: str = "bad.toml") -> Path:
    text = path.read_text()
    assert old in text, old
    out = path.with_name(name)
    out.write_text(text.replace(old, new, 1))
    return out


BAD = [
    ('geometry = "large-deformation"', 'geometry = "curved"', ["geometry = 'curved'", "unknown geometry"]),
    ('name = "explicit"', 'name = "rk4"', ["integrator.name = 'rk4'", "unknown integrator"]),
    ('dt = "auto"', 'dt = "soon"', ["dt = 'soon'"]),
    ('duration = 0.3', 'duration = -1.0', ["duration = -1.0", "positive"]),
    ('modes = 20', 'modes = 20\ncolour = "red"', ["colour: unknown key"]),
    ('damping_ratio = 0.01', 'damping_ratio = 0.01\ngeometry = "linear"',
     ["cases[0].geometry: unknown key", "batch-level", "cannot mix"]),
    ('damping_ratio = 0.01', 'damping_ratio = 0.01\ndt = 0.001', ["cases[0].dt: unknown key", "batch-level"]),
    ('unit = "m"', 'unit = "furlong"', ["cases[0]", "unit 'furlong'"]),
    ('damping_ratio = 0.01', 'damping_ratio = 1.5', ["cases[0]", "damping_ratio 1.5"]),
    ('name = "explicit"', 'name = "explicit"\nhht_alpha = 0.1', ["integrator.hht_alpha = 0.1", "implicit integrators"]),
    ('name = "explicit"', 'name = "hht"', ["integrator.name", "needs", "dt"]),
    ('every_steps = 10', 'every_steps = 0', ["recorders[0]", "every=0"]),
    ('spec_version = 1', 'spec_version = 7', ["spec_version = 7"]),
    ('dt = "auto"', 'dt = 0.01', ["dt = 0.01", "above the critical time step", "or dt = 'auto'"]),
    ('mode = "V-S-1"', 'mode = "T-X-1"', ["cases[0].perturbation", "unknown mode 'T-X-1'"]),
    ('nodes = "6"', 'nodes = "9999"', ["recorders[0]", "no node with id 9999"]),
    ('start = "perturbation"', 'start = "lco"', ["cases[0]", "start 'lco' needs start_motions"]),
    ('modes = 20', 'modes = 20\nstart_motions = "none.npz"\nstart_motions_sha256 = "x"',
     ["start_motions = 'none.npz'", "no such file"]),
    ('modes = 20', 'modes = 20\ndamping_model = "viscous"', ["damping_model = 'viscous'", "unknown damping model"]),
    ('modes = 20', 'modes = 20\nlayout = "diagonal"', ["layout = 'diagonal'", "unknown kernel layout"]),
    ('modes = 20', 'modes = 20\nrayleigh_stiffness = "current"', ["rayleigh_stiffness = 'current'",
                                                                   "use committed or initial"]),
]


@pytest.mark.parametrize("old, new, needles", BAD, ids=[b[1].replace("\n", " ") for b in BAD])
def test_bad_spec_is_refused_naming_file_field_and_value(tmp_path, capsys, old, new, needles):
    bad = _edit(_good(tmp_path), old, new)
    capsys.readouterr()
    out = tmp_path / "never.h5"
    assert main(["run", "--spec", str(bad), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"taichi-flutter run: error: {bad}") and err.count("\n") == 1, err
    for needle in needles:
        assert needle in err, (needle, err)
    assert not out.exists()


def test_missing_files_and_hash_mismatch(tmp_path, capsys):
    """A missing model or RF file, a model or RF whose SHA-256 differs from the spec's, a missing spec file,
    and batch options given with --spec."""
    good = _good(tmp_path)
    copy = tmp_path / "model.toml"
    copy.write_bytes(MODEL.read_bytes())
    moved = _edit(good, f'model = "{MODEL.resolve()}"', f'model = "{copy}"', "moved.toml")
    assert load_spec(moved).model == str(copy)
    copy.write_text(copy.read_text() + "\n# edited\n")
    cases = [
        (moved, ["model_sha256", "has SHA-256", "changed"]),
        (_edit(good, f'model = "{MODEL.resolve()}"', 'model = "nowhere/model.toml"'),
         ["model = 'nowhere/model.toml'", "no such file"]),
    ]
    for path, needles in cases:
        with pytest.raises(Exception) as info:
            load_spec(path)
        assert type(info.value).__name__ == "UserError" and str(info.value).startswith(str(path))
        for needle in needles:
            assert needle in str(info.value), (needle, str(info.value))
    wind = tmp_path / "wind.toml"
    assert main(options("--rf", str(RF), "--speeds", "20", "--write-spec", str(wind))) == 0
    rf_copy = tmp_path / "rf.toml"
    rf_copy.write_bytes(RF.read_bytes())
    spec = load_spec(wind)
    assert spec.wind.rf == str(RF.resolve()) and all(c.wind_speed == 20.0 for c in spec.cases)
    rf_moved = _edit(wind, f'rf = "{RF.resolve()}"', f'rf = "{rf_copy}"', "rf_moved.toml")
    rf_copy.write_text(rf_copy.read_text() + "\n")
    for path, needles in ((rf_moved, ["wind.rf_sha256", "has SHA-256"]),
                          (_edit(wind, f'rf = "{RF.resolve()}"', 'rf = "no_rf.toml"'), ["wind.rf = 'no_rf.toml'",
                                                                                       "no such file"])):
        capsys.readouterr()
        assert main(["run", "--spec", str(path), "-o", str(tmp_path / "x.h5"), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert all(n in err for n in needles), (needles, err)
    capsys.readouterr()
    assert main(["run", "--spec", str(tmp_path / "absent.toml"), "-o", str(tmp_path / "x.h5")]) == 2
    assert "absent.toml: no such run spec file" in capsys.readouterr().err
    assert main(["run", "--spec", str(good), "--duration", "5", "-o", str(tmp_path / "x.h5")]) == 2
    assert "--duration cannot be combined with a spec" in capsys.readouterr().err


def test_a_case_without_wind_in_a_wind_batch(tmp_path, capsys):
    """Cases are typed: a batch with an RF model and a case without a wind speed (or the reverse) is refused."""
    table = CaseTable((Case(wind_speed=30.0), Case()))
    from taichi_flutter.runs.spec import WindSpec, check_spec

    spec = RunSpec(model=str(MODEL), model_sha256="x", duration=1.0, cases=table,
                   wind=WindSpec(str(RF), "y"), origin="b.toml")
    with pytest.raises(Exception, match=r"b.toml: wind.rf = .*every case needs a wind speed"):
        check_spec(spec)
    with pytest.raises(Exception, match=r"b.toml: cases\[0\]: wind_speed 30 needs a \[wind\] table"):
        check_spec(spec.with_(wind=None))
