"""paper_1650m (Li et al., Sect. 4.1): the shipped model's Table-1 frequency ratios, and (slow) the build."""

import numpy as np
import pytest

from taichi_flutter.analysis.mode_labels import label_modes
from taichi_flutter.fem.modal import modal_analysis
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.model import load_model

from tests.helpers.paths import PAPER_MODEL, PAPER_PARAMS

# Li et al., Sect. 5.1: f(T-S-1)/f(V-S-1) = 1.548, f(T-A-1)/f(V-A-1) = 2.384, T-A-1 above T-S-1
TS_VS, TA_VA = 1.548, 2.384


def _table1(model, n=30):
    system = StructuralSystem(model)
    res = modal_analysis(system, n, f_ext=system.external_force("dead"))
    labels = label_modes(model, res)
    f = {lab: res.frequency[i] for i, lab in reversed(list(enumerate(labels))) if lab}
    return res, labels, f


def _check(model):
    res, labels, f = _table1(model)
    for lab in ("V-S-1", "V-A-1", "T-S-1", "T-A-1", "L-S-1", "LF-1"):
        assert lab in f, labels
    assert f["T-S-1"] / f["V-S-1"] == pytest.approx(TS_VS, rel=0.05)
    assert f["T-A-1"] / f["V-A-1"] == pytest.approx(TA_VA, rel=0.05)
    assert f["T-A-1"] > f["T-S-1"]
    return res, labels, f


def test_shipped_paper_model_table1():
    model = load_model(PAPER_MODEL)
    assert 1300 <= model.n_nodes <= 1500                       # the paper's spine model: 1368 nodes
    assert model.metadata["form_finding"]["girder_elevation_error_max"] < 0.01
    assert model.metadata["form_finding"]["hanger_force_sum_error"] < 1e-3
    _check(model)


@pytest.mark.slow  # builds and form-finds the 1,369-node model, then its 30 modes (~1 min)
def test_paper_model_builds_and_reports_table1():
    from taichi_flutter.bridge.builder import build_from_file

    model, rep = build_from_file(PAPER_PARAMS)
    assert rep["girder_elevation_error_max"] < 0.01
    assert rep["hanger_force_sum_error"] < 1e-3
    assert rep["cable_H_parabolic_error_max"] < 0.01          # fine hanger spacing: nearly uniform load
    res, labels, f = _check(model)
    shipped = load_model(PAPER_MODEL)
    np.testing.assert_allclose(shipped.trusses.unstressed_length, model.trusses.unstressed_length, rtol=1e-9)
