"""``run_explicit(..., extra_plugins=...)``: a nodal-force plugin added beside the spec's forces acts on the
structure. Reference: a cantilever with a constant tip force F, mass-proportional damping of 20 % on its
first mode, settles on the Euler-Bernoulli static deflection F L^3 / (3 EI) (the mean over the last two
first-mode periods; what is left of the start transient after 8 periods of 20 % damping is
exp(-2 pi 0.2 x 8) = 4e-5 of it, the higher modes, less damped, oscillate about their static share and
average out over the window to ~1e-3 of the deflection; the shear-free beam element is exact for a tip
load at nodes: tolerance 0.5 %)."""

import numpy as np
import pytest

from taichi_flutter.model.toml_io import save_model
from taichi_flutter.runs.batch import prepare
from taichi_flutter.runs.cases import Case, CaseTable
from taichi_flutter.runs.explicit_driver import run_explicit
from taichi_flutter.runs.recorders import RecorderSpec
from taichi_flutter.runs.spec import RunSpec
from taichi_flutter.time.explicit_plugins import ConstantNodalForce
from taichi_flutter.time.results import file_sha256, read_results
from tests.helpers.models import unit_cantilever


def test_extra_constant_force_gives_the_static_tip_deflection(tmp_path):
    n, F = 10, 0.03
    model = unit_cantilever(n)  # L = 1, EI = 1, mass 10 per length
    path = tmp_path / "cantilever.toml"
    save_model(model, path)
    w1 = 1.8751**2 * np.sqrt(1.0 / 10.0)  # first bending mode (rad/s)
    T1 = 2 * np.pi / w1
    tip = int(model.node_ids[-1])
    spec = RunSpec(model=str(path), model_sha256=file_sha256(path), duration=10 * T1, geometry="linear",
                   cases=CaseTable((Case(damping_ratio=None, rayleigh_alpha=2 * 0.2 * w1, rayleigh_beta=0.0),)),
                   recorders=(RecorderSpec(str(tip), ("uz",), 0.01, "tip"),))
    batch = prepare(spec)
    load = ConstantNodalForce([model.n_nodes - 1], np.array([[[0.0, 0.0, F, 0.0, 0.0, 0.0]]]))
    run_explicit(batch, tmp_path / "r.h5", progress=False, extra_plugins=(load,))
    rec = read_results(tmp_path / "r.h5").recorders["tip"]
    t, uz = rec.t, rec.data[0, :, 0]
    last = t >= t[-1] - 2 * T1
    assert uz[last].mean() == pytest.approx(F / 3.0, rel=5e-3)
    # without the plugin nothing moves (no perturbation, no load case)
    run_explicit(batch, tmp_path / "r0.h5", progress=False)
    assert np.abs(read_results(tmp_path / "r0.h5").recorders["tip"].data).max() == 0.0
