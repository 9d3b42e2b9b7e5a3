"""`taichi-flutter static` and `modal`: JSON keys, closed-form values, clear errors (exit code 2)."""

import json

import numpy as np
import pytest

from taichi_flutter.cli import main
from taichi_flutter.model import save_model
from taichi_flutter.model.model_builder import ModelBuilder

L, E, I = 10.0, 2.0e11, 4.0e-4


@pytest.fixture()
def cantilever_file(tmp_path):
    b = ModelBuilder("cli_cantilever")
    b.material("steel", E=E, G=7.7e10, density=7850.0)
    b.section("s", A=0.02, Iy=I, Iz=I, J=2 * I, material="steel")
    ids = [b.node(L * i / 20, 0.0, 0.0) for i in range(21)]
    for a, c in zip(ids[:-1], ids[1:]):
        b.beam(a, c, "s")
    b.fix(ids[0])
    b.load_case("tip", nodal=[{"node": ids[-1], "force": [0.0, 0.0, -1.0e3]}])
    path = tmp_path / "cantilever.toml"
    save_model(b.build(), path)
    return path


def test_static_json(cantilever_file, tmp_path):
    out = tmp_path / "static.json"
    assert main(["static", str(cantilever_file), "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert {"displacements", "reactions", "steps", "node_ids", "units"} <= set(data)
    tip = np.array(data["displacements"])[-1]
    assert tip[2] == pytest.approx(-1.0e3 * L**3 / (3 * E * I), rel=1e-3)  # w = P L^3 / 3EI
    assert data["reactions"]["1"][2] == pytest.approx(1.0e3, rel=1e-9)


def test_modal_json(cantilever_file, tmp_path):
    out = tmp_path / "modal.json"
    assert main(["modal", str(cantilever_file), "--modes", "4", "--json", str(out)]) == 0
    modes = json.loads(out.read_text())["modes"]
    assert [m["index"] for m in modes] == [1, 2, 3, 4]
    f1 = 1.8751041**2 * np.sqrt(E * I / (7850.0 * 0.02 * L**4)) / (2 * np.pi)  # cantilever, both planes
    assert modes[0]["frequency"] == pytest.approx(f1, rel=5e-3)
    assert modes[0]["period"] == pytest.approx(1.0 / modes[0]["frequency"], rel=1e-12)


def test_bad_model_file_exit_code_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('format = "taichi-flutter-model"\nversion = 1\nnodes = [{id = 1, x = 0.0, y = 0.0}]\n')
    assert main(["modal", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.toml: nodes[0] (id 1): missing required field 'z'" in err or "nodes[0]: missing required field 'z'" in err


def test_unknown_load_case(cantilever_file, capsys):
    assert main(["static", str(cantilever_file), "--load-case", "wind"]) == 2
    assert "no load case 'wind' (defined: tip)" in capsys.readouterr().err


def _cantilever(path, E=E, density=7850.0):
    b = ModelBuilder("cli_cantilever")
    b.material("steel", E=E, G=7.7e10, density=density)
    b.section("s", A=0.02, Iy=I, Iz=I, J=2 * I, material="steel")
    ids = [b.node(L * i / 4, 0.0, 0.0) for i in range(5)]
    for a, c in zip(ids[:-1], ids[1:]):
        b.beam(a, c, "s")
    b.fix(ids[0])
    b.load_case("tip", nodal=[{"node": ids[-1], "force": [0.0, 0.0, -1.0e3]}])
    save_model(b.build(), path)
    return path


def test_static_load_below_roundoff_is_an_error(tmp_path, capsys):
    """E = 1e20 Pa: the 1 kN tip load is below the round-off of the internal forces (eps x 1e20 x ...);
    the solve used to 'converge' at residual 1.00 with zero displacement and exit 0."""
    path = _cantilever(tmp_path / "stiff.toml", E=1e20)
    assert main(["static", str(path)]) == 2
    err = capsys.readouterr().err
    assert "stiff.toml: the load is below the round-off of the internal forces" in err and "units of E" in err


def test_static_steps_zero(cantilever_file, capsys):
    assert main(["static", str(cantilever_file), "--steps", "0"]) == 2
    assert "--steps 0: give at least 1 load step" in capsys.readouterr().err


def test_run_without_mass_is_a_model_error(tmp_path, capsys):
    """Zero density: a time integration is refused naming the file and a node (was a traceback); building
    the system for statics gives no divide-by-zero warning (fem.mass rotary floor)."""
    import warnings

    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model import load_model

    path = _cantilever(tmp_path / "massless.toml", density=0.0)
    assert main(["run", str(path), "--duration", "0.1", "-o", str(tmp_path / "r.h5"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "massless.toml: node 2: no mass (4 free nodes without mass)" in err and "density" in err
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        StructuralSystem(load_model(path))


def test_unwritable_json_refused_before_computing(cantilever_file, tmp_path, capsys):
    """Every command's --json is checked first (a directory, a path under a regular file)."""
    (tmp_path / "d").mkdir()
    assert main(["static", str(cantilever_file), "--json", str(tmp_path / "d")]) == 2
    assert "--json " in (err := capsys.readouterr().err) and "d: is a directory" in err
    assert main(["section-flutter", "--B", "2", "--m", "100", "--I", "20", "--fh", "0.4", "--fa", "1", "--fd",
                 "theodorsen", "--json", str(cantilever_file / "x.json")]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err
