"""The paper's study settings (study.paper, study.config; used by experiments/paper_study.py) and the
study figures on synthetic data (fast: no solver, no model)."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_flutter.study.config import config_differences
from taichi_flutter.study.figures import table7_case
from taichi_flutter.study.paper import paper_config
from tests.helpers.paths import PAPER_MODEL, SYNTHETIC_RF


def test_config_differences_names_what_differs():
    cfg = paper_config(PAPER_MODEL, SYNTHETIC_RF)
    stored = cfg.to_json()
    assert config_differences(dict(stored, reuse=False), cfg) == []
    diff = config_differences(dict(stored, duration_s=130.0, speeds=[40.0]), cfg)
    assert [d.split(":")[0] for d in diff] == ["duration_s", "speeds"]
    quick = paper_config(PAPER_MODEL, SYNTHETIC_RF, quick=True)
    assert quick.dampings == (0.0,) and len(quick.speeds) == 3 and config_differences(stored, quick)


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
    assert fg.TABLE7[("large-deformation", 0.003)] == 6 and table7_case("frequency", 0.003) == 2


@dataclass
class _Speeds:
    speeds: np.ndarray
    dampings: np.ndarray
