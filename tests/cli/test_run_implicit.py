"""`taichi-flutter run --integrator newmark|hht|generalized-alpha`: the implicit solver through the CLI.

* Against the explicit path (an independent integrator: central differences in Taichi, at its 0.17 ms
  stability limit the dt -> 0 reference): the same options on models/small_suspension, large deformation,
  Rayleigh damping 1 %, V-S-1 displaced 0.2 and 0.4 m at mid-span, 3 periods. Newmark at h = T/50: cycle
  amplitudes within 1 %, frequency within 0.5 %, and the frequency difference equal to Newmark's closed-form
  period elongation ``Omega / (2 atan(Omega / 2)) - 1`` (1.31e-3) within 1e-4. The explicit run uses the
  options of tests/cli/test_run_cli.py (2 cases, large deformation, damping, the same recorder) so that its
  kernels come from the offline cache; the implicit runs compile nothing new. The explicit side applies
  Rayleigh damping as the implicit solver does (``--damping-model rayleigh``): the default low-pass model
  delays the ``beta K v`` force, which raises a mode's frequency by about ``beta omega^2 / (2 omega_c)``
  (1.5e-4 here, measured), the size of this test's 1e-4 budget (docs/explicit-solver.md).
* The results file: the explicit file's reader, layout and per-case parameters, plus the integrator and its
  parameters as attributes; the JSON summary.
* A 2-case HHT run through the process pool equals the two cases run singly (bitwise).
* A case whose Newton iteration fails is reported (case, time, step, node) and the other case goes on.
* Wind (--rf/--speeds): each case equals ImplicitSolver + ImplicitSelfExcited built directly (1e-12); the
  hook's small kernels are the file's only new compile (~5 s cold).
* Bad input: exit code 2 and one line naming the option and the value.

Cost: ~22 s with a warm offline cache, ~31 s when only test_run_cli.py's explicit kernels are cached.
"""

import json

import h5py
import numpy as np
import pytest

from taichi_flutter.cli import main
from taichi_flutter.time.results import read_results
from tests.helpers.paths import SMALL_MODEL as MODEL, SYNTHETIC_RF as RF

MID = 6  # deck node at mid-span
PERIODS, PER = 3, 50  # Newmark at h = T/50 over 3 periods of V-S-1



def cli(out, geometry, duration, *extra, record_every="10", amplitudes="0.2:0.4:0.2m"):
    """The options of tests/cli/test_run_cli.py (its explicit kernels are in the offline cache)."""
    return ["run", str(MODEL), "--geometry", geometry, "--duration", str(duration),
            "--perturb", f"mode=V-S-1,amplitude={amplitudes},node={MID}", "--damping", "1%",
            "--damping-modes", "V-S-1,V-A-1", "--record", f"nodes={MID},dofs=uz+rx+vz,every={record_every},name=mid",
            "-o", str(out), "--quiet", *extra]


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """The explicit run and the Newmark run of the same options (3 periods of V-S-1)."""
    from taichi_flutter.analysis.mode_labels import find_mode, label_modes
    from taichi_flutter.fem.modal import modal_analysis
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model import load_model

    model = load_model(MODEL)
    system = StructuralSystem(model)
    st = StructuralState.initial(model)
    res = modal_analysis(system, 8, state=st, geometry="stress-stiffening", f_ext=system.external_force("dead"))
    period = 1.0 / float(res.frequency[find_mode(label_modes(model, res), "V-S-1")])
    d = tmp_path_factory.mktemp("pair")
    duration = round(PERIODS * period, 3)
    h = period / PER
    ex, im = d / "explicit.h5", d / "newmark.h5"
    assert main(cli(ex, "large-deformation", duration, "--dt", "auto", "--damping-model", "rayleigh")) == 0
    assert main(cli(im, "large-deformation", duration, "--integrator", "newmark", "--dt", f"{h:.9g}",
                    "--processes", "1", "--json", str(d / "newmark.json"), record_every="1")) == 0
    return {"explicit": read_results(ex), "implicit": read_results(im), "h": float(f"{h:.9g}"), "file": im,
            "json": json.loads((d / "newmark.json").read_text())}


def crossings(t, x):
    """Zero crossings (linear interpolation between samples)."""
    i = np.flatnonzero(np.signbit(x[1:]) != np.signbit(x[:-1]))
    return t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])


def half_cycle_peaks(t, x, tc):
    """|extremum| between successive crossings, refined by a parabola through the sample and its neighbours."""
    out = []
    for a, b in zip(tc[:-1], tc[1:]):
        k = np.flatnonzero((t > a) & (t < b))
        k = k[np.argmax(np.abs(x[k]))]
        y0, y1, y2 = x[k - 1], x[k], x[k + 1]
        curv = y0 - 2 * y1 + y2
        out.append(abs(y1 - 0.125 * (y0 - y2) ** 2 / curv if curv else y1))
    return np.array(out)


def test_newmark_matches_explicit_free_vibration(pair):
    """Mid-span uz about the dead-load equilibrium (the recorded start minus the perturbation), each case:
    measured at h = T/50: amplitudes 4e-4, frequency 1.3e-3 of which all but 7e-6 is the closed form."""
    ex, im, h = pair["explicit"], pair["implicit"], pair["h"]
    re_, ri = ex.recorders["mid"], im.recorders["mid"]
    k = re_.dof.index("uz")
    for c, amp in enumerate(im.cases["perturb_amplitude"]):
        xe = re_.data[c, :, k] - (re_.data[c, 0, k] - amp)
        xi = ri.data[c, :, k] - (ri.data[c, 0, k] - amp)
        assert xi[0] == pytest.approx(xe[0], abs=1e-12)  # the same initial state
        ce, ci = crossings(re_.t, xe), crossings(ri.t, xi)
        n = min(len(ce), len(ci))
        assert n >= 2 * PERIODS
        fe, fi = (0.5 * (n - 1) / (c_[n - 1] - c_[0]) for c_ in (ce, ci))
        assert fi == pytest.approx(fe, rel=5e-3)
        om = 2 * np.pi * fi * h
        elongation = om / (2 * np.arctan(om / 2)) - 1.0
        assert abs(fe / fi - 1.0 - elongation) < 1e-4, (fe / fi - 1.0, elongation)
        pe, pi = half_cycle_peaks(re_.t, xe, ce[:n]), half_cycle_peaks(ri.t, xi, ci[:n])
        np.testing.assert_allclose(pi, pe, rtol=1e-2)
        assert pe[-1] < 0.92 * pe[0]  # damped: 1 % of critical at V-S-1, ~17 % over 3 periods


def test_implicit_results_file_like_the_explicit_one(pair):
    ex, im = pair["explicit"], pair["implicit"]
    a = im.attrs
    assert a["integrator"] == "newmark" and ex.attrs["integrator"] == "explicit"
    assert a["scheme_gamma"] == 0.5 and a["scheme_beta"] == 0.25 and a["scheme_alpha_f"] == 0.0
    assert a["newton"] == "full" and a["predictor"] == "displacement" and a["processes"] == 1
    assert a["dt"] == pair["h"] and a["n_steps"] == round(a["duration"] / a["dt"]) and a["complete"] is True
    assert "dt_limit" not in a and a["model_sha256"] == ex.attrs["model_sha256"] and a["ms_per_step"] > 0
    assert a["damping_modes"] == ex.attrs["damping_modes"]
    assert set(ex.cases) - {"dt_critical"} <= set(im.cases)
    for key in ("damping_ratio", "perturb_amplitude", "perturb_mode", "perturb_node_id", "perturbation"):
        assert list(im.cases[key]) == list(ex.cases[key]), key
    np.testing.assert_allclose(im.cases["rayleigh_beta"], ex.cases["rayleigh_beta"], rtol=1e-9)
    assert list(im.cases["failure"]) == ["", ""] and np.all(im.cases["newton_iterations_per_step"] >= 1)
    ri, re_ = im.recorders["mid"], ex.recorders["mid"]
    assert ri.dof == re_.dof and list(ri.node_id) == list(re_.node_id) and ri.units == re_.units
    assert ri.data.shape == (2, a["n_steps"] + 1, 3) and ri.every == 1
    np.testing.assert_allclose(ri.t, np.arange(a["n_steps"] + 1) * a["dt"], rtol=1e-12)
    assert len(im.instabilities["case"]) == 0 and im.plugins == []
    with h5py.File(pair["file"], "r") as f:  # without this package
        assert f["recorders/mid/data"].attrs["dims"] == "case,time,channel" and f.attrs["scheme_beta"] == 0.25
    js = pair["json"]
    assert js["integrator"] == "newmark" and js["scheme_parameters"]["scheme_gamma"] == 0.5
    assert js["n_cases"] == 2 and js["instabilities"] == [] and js["ms_per_step"] > 0
    assert js["cases"][1]["amplitude"]["mid"]["node 6 uz"] > js["cases"][0]["amplitude"]["mid"]["node 6 uz"] > 0.15


@pytest.fixture()
def one_modal_analysis(monkeypatch):
    """The modes of the first run for every later run of this process (it saves the repeated eigensolves;
    ARPACK's start vector is fixed, so the modes are the same with or without it)."""
    from taichi_flutter.runs.modes import ModeBook

    compute, seen = ModeBook._compute, {}

    def once(book, n):
        if (book.geometry, n) not in seen:
            compute(book, n)
            seen[book.geometry, n] = book.res, book.labels
        book.res, book.labels = seen[book.geometry, n]

    monkeypatch.setattr(ModeBook, "_compute", once)


def test_pool_equals_the_cases_run_alone(tmp_path, one_modal_analysis):
    """HHT (alpha 0.1), stress stiffening: 2 cases in 2 fresh worker processes = each case alone in this one."""
    hht = ["--integrator", "hht", "--hht-alpha", "0.1", "--dt", "0.05"]
    assert main(cli(tmp_path / "pool.h5", "stress-stiffening", 1.0, *hht, "--processes", "2", record_every="1")) == 0
    pool = read_results(tmp_path / "pool.h5")
    assert pool.attrs["processes"] == 2 and pool.attrs["hht_alpha"] == 0.1 and pool.attrs["scheme_alpha_f"] == 0.1
    for c, amp in enumerate(("0.2m", "0.4m")):
        out = tmp_path / f"alone{c}.h5"
        assert main(cli(out, "stress-stiffening", 1.0, *hht, "--processes", "1", record_every="1",
                        amplitudes=amp)) == 0
        alone = read_results(out)
        assert np.array_equal(alone.recorders["mid"].data[0], pool.recorders["mid"].data[c])
        assert alone.cases["perturbation"][0] == pool.cases["perturbation"][c]


def test_a_failed_case_is_reported_and_the_others_go_on(tmp_path, monkeypatch, capsys):
    """Newton is made to fail from t = 0.15 s in the case displaced 0.5 m (generalised-alpha, stress
    stiffening, in this process): after the solver's 4 step cuts that case stops at t = 0.2 s (step 4) with
    the node of the largest residual entry; the case displaced 0.1 m runs to the end."""
    from taichi_flutter.time import implicit

    real = implicit.ImplicitSolver._step_constant

    def flaky(solver, ds, h):
        if ds.t > 0.12 and np.abs(ds.q).max() > 0.3:
            r = np.zeros(solver.dofs.n_free)
            r[solver.dofs.free_index[solver.model.node_index(9), 2]] = 1.0
            raise implicit._step_failed("no convergence (made to fail by the test)", r)
        return real(solver, ds, h)

    monkeypatch.setattr(implicit.ImplicitSolver, "_step_constant", flaky)
    out, js = tmp_path / "f.h5", tmp_path / "f.json"
    argv = cli(out, "stress-stiffening", 0.5, "--integrator", "generalized-alpha", "--rho-inf", "0.9", "--dt", "0.05",
               "--processes", "1", "--json", str(js), record_every="1", amplitudes="0.1:0.5:0.4m")
    argv.remove("--quiet")
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "warning: case 1: stopped at t = 0.2 s (step 4), node 9: Newton iteration failed" in err, err
    assert "after 4 step cuts" in err
    res = read_results(out)
    assert list(res.instabilities["case"]) == [1] and list(res.instabilities["node_id"]) == [9]
    assert list(res.instabilities["step"]) == [4] and res.instabilities["time"][0] == pytest.approx(0.2)
    data = res.recorders["mid"].data
    assert np.all(np.isfinite(data[0])) and np.all(np.isfinite(data[1, :4])) and np.all(np.isnan(data[1, 4:]))
    assert res.cases["failure"][0] == "" and "made to fail" in res.cases["failure"][1]
    assert res.attrs["rho_inf"] == 0.9
    summary = json.loads(js.read_text())
    assert [c["unstable"] for c in summary["cases"]] == [False, True]
    assert summary["instabilities"][0]["node_id"] == 9 and "made to fail" in summary["instabilities"][0]["reason"]


BAD = [
    (["--integrator", "newmark"], ["--integrator newmark needs --dt VALUE", "--dt auto"]),
    (["--integrator", "hht", "--dt", "auto"], ["--integrator hht needs --dt VALUE"]),
    (["--integrator", "newmark", "--dt", "-0.1"], ["--dt '-0.1'", "positive"]),
    (["--integrator", "newmark", "--dt", "soon"], ["--dt 'soon'", "seconds"]),
    (["--integrator", "hht", "--dt", "0.01", "--hht-alpha", "0.5"], ["--hht-alpha 0.5", "[0, 1/3]"]),
    (["--integrator", "generalized-alpha", "--dt", "0.01", "--rho-inf", "1.5"], ["--rho-inf 1.5", "[0, 1]"]),
    (["--integrator", "newmark", "--dt", "0.01", "--rho-inf", "0.8"], ["--rho-inf 0.8", "generalized-alpha"]),
    (["--integrator", "newmark", "--dt", "0.01", "--newmark-gamma", "0.4"], ["--newmark-gamma 0.4", ">= 0.5"]),
    (["--integrator", "newmark", "--dt", "0.01", "--newmark-beta", "0"], ["--newmark-beta 0", "(0, 1]"]),
    (["--hht-alpha", "0.1"], ["--hht-alpha 0.1", "implicit integrators only"]),
    (["--processes", "2"], ["--processes 2", "implicit integrators only"]),
    (["--integrator", "newmark", "--dt", "0.01", "--checkpoint-every", "1"], ["--checkpoint-every 1", "not available"]),
    (["--integrator", "newmark", "--dt", "0.01", "--resume"], ["--resume", "not available"]),
    (["--integrator", "newmark", "--dt", "0.01", "--arch", "cuda"], ["--arch cuda", "CPU"]),
    (["--integrator", "newmark", "--dt", "0.01", "--processes", "0"], ["--processes 0", "at least 1"]),
    (["--integrator", "newmark", "--dt", "1"], ["--duration 0.1", "shorter than one time step"]),
    (["--integrator", "newmark", "--dt", "0.01", "--perturb", "mode=T-X-1,amplitude=1deg"], ["unknown mode 'T-X-1'"]),
    (["--integrator", "newmark", "--dt", "0.01", "--speeds", "30:40:2"], ["--speeds needs --rf"]),
]


@pytest.mark.parametrize("extra, needles", BAD, ids=[" ".join(b[0]) for b in BAD])
def test_bad_input_names_the_option_and_value(tmp_path, capsys, extra, needles):
    out = tmp_path / "never.h5"
    code = main(["run", str(MODEL), "--geometry", "stress-stiffening", "--duration", "0.1", "--modes", "10", "-o", str(out),
                 "--quiet", *extra])
    message = capsys.readouterr().err
    assert (code, out.exists()) == (2, False), message
    assert message.startswith("taichi-flutter run: error: ") and message.count("\n") == 1
    assert all(n in message for n in needles), (needles, message)


def test_unknown_integrator_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", str(MODEL), "--duration", "1", "-o", "x.h5", "--integrator", "rk4"])
    assert exc.value.code == 2 and "--integrator" in capsys.readouterr().err


def test_wind_cases_through_the_cli_equal_the_solver_and_hook(tmp_path, one_modal_analysis):
    """--rf/--speeds with Newmark (stress stiffening, 1 s): one ImplicitSelfExcited per case, the plug-in
    report in the file (per-case speeds, tracked amplitudes); mid-span uz and rx of each case equal the same
    case built directly with ImplicitSolver + ImplicitSelfExcited (the set-up of experiments/dt_study.py) to
    1e-12 of their peaks."""
    from taichi_flutter.aero.rational_function import load_rf_toml
    from taichi_flutter.runs.modes import ModeBook
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model import load_model
    from taichi_flutter.time.implicit import ImplicitSolver, Recorder, newmark
    from taichi_flutter.time.self_excited_implicit import ImplicitSelfExcited

    out = tmp_path / "wind.h5"
    argv = cli(out, "stress-stiffening", 1.0, "--integrator", "newmark", "--dt", "0.05", "--processes", "1",
               "--rf", str(RF), "--speeds", "20,40", record_every="1", amplitudes="0.2m")
    argv[argv.index("--damping"):argv.index("--damping") + 4] = []
    assert main(argv) == 0
    res = read_results(out)
    assert list(res.cases["wind_speed"]) == [20.0, 40.0] and res.attrs["rf_sha256"]
    pl = res.plugins[0]
    assert pl["name"] == "ImplicitSelfExcited" and [c["speed"] for c in pl["report"]["cases"]] == [20, 40]
    assert pl["tracked_amplitude"].shape == (2, len(pl["deck_node_id"]))

    model = load_model(MODEL)
    system = StructuralSystem(model)
    st0 = StructuralState.initial(model)
    system.dofs.place_slaves(st0)
    mid = model.node_index(MID)
    book = ModeBook(system, st0, "stress-stiffening", system.external_force("dead"), 20)  # the CLI's (cached)
    j = book.resolve("V-S-1", "test")
    phi = book.res.shapes[j] / book.res.shapes[j][mid, 2]
    rec = res.recorders["mid"]
    for c, speed in enumerate((20.0, 40.0)):
        hook = ImplicitSelfExcited(model, load_rf_toml(RF), speed, reference_u=st0.u)
        solver = ImplicitSolver(system, 0.05, newmark(), geometry="stress-stiffening", dead_load="dead", state0=st0,
                                external=hook)
        direct = solver.run(solver.initial(displacement=0.2 * phi), 20, Recorder([mid])).displacement[:, 0, [2, 3]]
        cli_uz_rx = rec.data[c][:, [rec.dof.index("uz"), rec.dof.index("rx")]]
        assert np.all(np.abs(cli_uz_rx - direct).max(axis=0) <= 1e-12 * np.abs(direct).max(axis=0))
    # the wind acts: the torsion it drives grows with the speed
    rx = rec.data[:, :, rec.dof.index("rx")]
    assert np.abs(rx[1]).max() > 2 * np.abs(rx[0]).max() > 0
