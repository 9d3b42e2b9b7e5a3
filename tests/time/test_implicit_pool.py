"""taichi_flutter.time.implicit_pool: implicit cases in a process pool give the results of the same cases
run one after the other in this process (bitwise), report progress, and name a failing case."""

from __future__ import annotations

import io

import numpy as np
import pytest

from taichi_flutter.time.implicit_pool import CaseError, report, run_cases
from tests.helpers import decks
from tests.helpers.models import unit_cantilever
from tests.helpers.paths import SYNTHETIC_RF as RF_FILE


def make_case(i: int) -> dict:
    """Cases 0, 1: a cantilever swinging (large deformation, tip speed 1 and 2 m/s, Newmark and HHT);
    case 2: the uniform deck of tests/helpers/decks.py with the RF self-excited-force hook (Taichi
    kernels in the worker) at 30 m/s, linear geometry. Every case reports its progress."""
    from taichi_flutter import backend

    backend.init("cpu")
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.time.implicit import ImplicitSolver, Recorder, hht, newmark

    n_steps = 40
    done = [0]

    def cb(ds, info):  # returns None: a true value would stop the run
        done[0] += 1
        report(done[0] / n_steps)
    if i < 2:
        model = unit_cantilever(8, mass_per_length=1.0, name="pool-cantilever")
        system = StructuralSystem(model)
        v0 = np.zeros((model.n_nodes, 6))
        v0[:, 2] = (1.0 + i) * model.coords[:, 0]
        solver = ImplicitSolver(system, 0.01, newmark() if i == 0 else hht(0.1), geometry="large-deformation")
        res = solver.run(solver.initial(velocity=v0), n_steps, Recorder([model.n_nodes - 1]), callback=cb)
    else:
        from taichi_flutter.aero.rational_function import load_rf_toml
        from taichi_flutter.time.self_excited_implicit import ImplicitSelfExcited

        deck = decks.uniform_deck(n_el=10, rotary_inertia=1.0e6)
        system = StructuralSystem(deck)
        hook = ImplicitSelfExcited(deck, load_rf_toml(RF_FILE), 30.0, initial_amplitude=np.deg2rad(2.0))
        v0 = np.zeros((deck.n_nodes, 6))
        v0[:, 3] = 0.02 * np.sin(np.pi * deck.coords[:, 0] / deck.coords[:, 0].max())
        solver = ImplicitSolver(system, 0.2, newmark(), geometry="linear", external=hook)
        res = solver.run(solver.initial(velocity=v0), n_steps, Recorder([deck.n_nodes // 2]), callback=cb)
    return {"t": res.t, "displacement": res.displacement, "velocity": res.velocity, "iterations": res.iterations}


def failing_case(i: int):
    if i == 1:
        raise ValueError("bad case on purpose")
    return i


def test_pool_results_equal_serial_and_progress_is_reported():
    """Three cases, 2 worker processes (spawned) vs the serial path in this process: identical arrays
    (the same code on the same inputs; nothing is shared between cases). The progress line names every
    case and ends at 3/3 done."""
    serial = run_cases(make_case, 3, processes=1, progress=False)
    buf = io.StringIO()
    pooled = run_cases(make_case, 3, processes=2, stream=buf, label="pool test")
    assert len(pooled) == 3
    for a, b in zip(serial, pooled):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
    assert np.abs(serial[0]["displacement"]).max() > 0.1  # the cantilever really swings (large rotation)
    assert not np.array_equal(serial[0]["displacement"], serial[1]["displacement"])
    lines = buf.getvalue().strip().splitlines()
    assert len(lines) == 3 and lines[-1].startswith("pool test: cases 3/3 done, 100 %")
    assert all(f"{i}:" in lines[-1] for i in range(3))


def test_failing_case_is_named_and_serial_path_reports():
    """A case that raises stops the run with CaseError naming it (serial and pooled); the serial path
    shows the progress line too; processes < 1 is refused."""
    with pytest.raises(CaseError, match=r"case 1: ValueError: bad case on purpose"):
        run_cases(failing_case, 3, processes=1, progress=False)
    with pytest.raises(CaseError, match=r"case 1: ValueError: bad case on purpose") as info:
        run_cases(failing_case, 3, processes=2, progress=False)
    assert "Traceback" in info.value.worker_traceback
    buf = io.StringIO()
    assert run_cases(failing_case, 1, processes=1, stream=buf) == [0]
    assert "cases 1/1 done" in buf.getvalue()
    assert run_cases(failing_case, 0) == []
    with pytest.raises(ValueError, match="processes must be >= 1"):
        run_cases(failing_case, 2, processes=0)
