"""experiments/paper_study.py helpers and the study figures on synthetic data (fast: no solver, no model)."""

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "experiments"))

import paper_study as ps  # noqa: E402


@dataclass
class _Run:  # the TimeRun fields drop_repeated_samples touches
    t_mid: np.ndarray
    mid: np.ndarray
    t_deck: np.ndarray
    deck: np.ndarray


def test_drop_repeated_samples_restores_the_uniform_record():
    t = np.arange(0.0, 10.0 + 1e-9, 0.1)
    x = np.sin(2 * np.pi * 0.3 * t)
    rep = np.sort(np.r_[0, 25, 50, 75])  # a chunked run records these samples twice
    idx = np.sort(np.r_[np.arange(t.size), rep])
    t_rep, x_rep = t[idx], x[idx]
    run = _Run(t_rep, x_rep[None, :, None], t_rep[::2], x_rep[None, ::2, None, None])
    fixed, n_mid, n_deck = ps.drop_repeated_samples(run)
    assert n_mid == 4 and n_deck == int(np.sum(np.diff(t_rep[::2]) == 0))
    np.testing.assert_array_equal(fixed.t_mid, t)
    np.testing.assert_array_equal(fixed.mid[0, :, 0], x)
    assert np.all(np.diff(fixed.t_deck) > 0)
    same, n0, n1 = ps.drop_repeated_samples(fixed)
    assert same is fixed and n0 == n1 == 0


def test_config_differences_names_what_differs():
    cfg = ps.paper_config()
    stored = cfg.to_json()
    assert ps.config_differences(dict(stored, reuse=False), cfg) == []
    diff = ps.config_differences(dict(stored, duration_s=130.0, speeds=[40.0]), cfg)
    assert [d.split(":")[0] for d in diff] == ["duration_s", "speeds"]
    quick = ps.paper_config(quick=True)
    assert quick.dampings == (0.0,) and len(quick.speeds) == 3 and ps.config_differences(stored, quick)


def test_study_figures_keep_the_study_commands_calls(tmp_path):
    from taichi_flutter.study import figures as fg

    fd = {0.0: [{"speed": u, "amplitude_deg": a, "frequency": 0.18, "stable": True}
                for u, a in ((28, 1.9), (32, 4.7), (36, 7.4))]}
    td = {"large-deformation": [
        {"speed": 28.0, "damping": 0.0, "alpha_amplitude_deg": 1.8, "settled": True, "oscillating": True,
         "alpha_amplitude_inf_deg": 1.85, "extrapolation_covered": 2.0},
        {"speed": 32.0, "damping": 0.0, "alpha_amplitude_deg": 4.0, "settled": False, "oscillating": True,
         "alpha_amplitude_inf_deg": 4.6, "extrapolation_covered": 0.5},
        {"speed": 32.0, "damping": 0.003, "alpha_amplitude_deg": 2.0, "settled": True, "oscillating": True}]}
    written = []
    fg.lco_amplitude(tmp_path, fd, td, written)  # as study.runner calls them
    x = np.linspace(0.0, 100.0, 11)
    an = {"large-deformation": {"arrays": {"span_alpha_deg": np.sin(np.pi * x / 100)[None],
                                           "span_h_mean": 0.01 * np.sin(np.pi * x / 100)[None],
                                           "span_h_amp": 0.1 * np.abs(np.sin(2 * np.pi * x / 100))[None]}}}
    runs = {"large-deformation": _Speeds(np.array([32.0]), np.array([0.0]))}
    fg.span_shapes(tmp_path, runs, an, 0, x, (x, np.sin(np.pi * x / 100)), written)
    fg.span_shapes(tmp_path, runs, an, 0, x, {"h_amp": (x, an["large-deformation"]["arrays"]["span_h_amp"][0])},
                   written, panels=("alpha_amp", "h_amp", "h_mean"), name="three.png")
    assert [Path(p).name for p in written] == ["lco_amplitude.png", "span_amplitude_and_mean.png", "three.png"]
    assert all(Path(p).stat().st_size > 1000 for p in written)
    assert fg.TABLE7[("large-deformation", 0.003)] == 6 and ps.table7_case("frequency", 0.003) == 2


@dataclass
class _Speeds:
    speeds: np.ndarray
    dampings: np.ndarray
