"""The damping a batch hands the explicit solver (``runs.batch``, ``fem.damping.kernel_damping``): the two
Rayleigh modes' frequencies reach the low-pass model, so each damped case keeps its damping ratio exactly at
both modes (the closed form ``alpha/(2 w) + (beta w/2)/(1 + (w/w_c)^2) = xi``), and the stability bound of
the batch (dt='auto') is taken with the coefficients the solver applies. Nothing here compiles a kernel."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from taichi_flutter.fem.damping import (LOWPASS_CUTOFF_FACTOR, kernel_damping, lowpass_damping_ratio,
                                        rayleigh_damping_ratio)
from taichi_flutter.runs.batch import prepare, stability_of
from taichi_flutter.runs.cases import Case, CaseTable
from taichi_flutter.runs.spec import RunSpec
from taichi_flutter.time.explicit_stability import lowpass_limit
from taichi_flutter.time.results import file_sha256

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models/small_suspension/model.toml"


def _batch():
    cases = CaseTable((Case(damping_ratio=0.0), Case(damping_ratio=0.003), Case(damping_ratio=0.01)))
    spec = RunSpec(model=str(MODEL.resolve()), model_sha256=file_sha256(MODEL), duration=1.0, cases=cases,
                   geometry="stress-stiffening", damping_modes=("V-S-1", "T-S-1"))
    return prepare(spec)


def test_batch_gives_the_rayleigh_frequencies_and_the_ratios_hold_exactly():
    """Round-off only (a 2x2 solve per case): 1e-12 relative on the ratio at both modes. Without the
    frequencies the filter alone would leave T-S-1 low by (1/20)^2 / (1 + (1/20)^2) ~ 0.25 % of its beta
    part, which this tolerance would catch."""
    batch = _batch()
    w = batch.damping_frequencies
    j = batch.damp_modes
    assert w == pytest.approx(tuple(float(batch.book.res.omega[i]) for i in j), rel=0, abs=0)
    kd = kernel_damping(batch.alpha, batch.beta, "lowpass", frequencies=w)
    assert kd.cutoff[0] == np.inf and kd.cutoff[1] == pytest.approx(LOWPASS_CUTOFF_FACTOR * max(w), rel=1e-15)
    for c, xi in ((1, 0.003), (2, 0.01)):
        for wk in w:
            assert rayleigh_damping_ratio(wk, batch.alpha[c], batch.beta[c]) == pytest.approx(xi, rel=1e-12)
            assert lowpass_damping_ratio(wk, kd.alpha[c], kd.beta[c], kd.cutoff[c]) == pytest.approx(xi, rel=1e-12)
    plain = kernel_damping(batch.alpha, batch.beta, "lowpass", cutoff=kd.cutoff)  # the filter, no correction
    assert lowpass_damping_ratio(max(w), plain.alpha[1], plain.beta[1], plain.cutoff[1]) < 0.003 * (1 - 1e-4)


def test_stability_of_the_batch_uses_the_applied_coefficients():
    """dt='auto' of the batch is the bound of the coefficients the solver applies: the low-pass limit
    (closed-form recursion, bisected to 1e-9) of the corrected coefficients at omega_max; ``rayleigh``
    keeps the coefficients and no filter."""
    batch = _batch()
    sb = stability_of(batch.system, batch.initial, "stress-stiffening", batch.f_dead, batch.alpha, batch.beta,
                      None, batch.damping_frequencies)
    kd = kernel_damping(batch.alpha, batch.beta, "lowpass", frequencies=batch.damping_frequencies)
    np.testing.assert_allclose(sb.cutoff, kd.cutoff, rtol=1e-15)
    np.testing.assert_allclose(sb.dt_critical, lowpass_limit(sb.omega_max, kd.alpha, kd.beta, kd.cutoff), rtol=1e-9)
    ray = stability_of(batch.system, batch.initial, "stress-stiffening", batch.f_dead, batch.alpha, batch.beta,
                       "rayleigh", batch.damping_frequencies)
    assert np.all(np.isinf(ray.cutoff)) and ray.dt_limit < sb.dt_limit
