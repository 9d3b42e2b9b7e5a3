"""The three kernel layouts of the explicit solver (``blocks``: a thread per case block; ``cooperative``:
every thread shares the elements and nodes of each step; ``parallel``: one launch per step over blocks x
elements and blocks x nodes, the GPU layout) call the same element and node functions on the same data,
each node gathers its element ends in the same fixed order (no atomics in the sums), and the only atomic
(the lowest failing node of a step) is a min: the result does not depend on the number of threads or on
the order the items are done in."""

import numpy as np
import pytest

from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.time.explicit import ExplicitSolver, Recorder
from taichi_flutter.time.explicit_plugins import ConstantNodalForce

from test_explicit_solver import cable_beam


@pytest.fixture(scope="module")
def cable_model():
    return cable_beam()


def run_layout(model, geometry: str, layout: str, threads: int) -> tuple:
    """500 steps of three cases (one pushed off the bound) in ``layout`` on ``threads`` threads: final u, R,
    v, the recorder's samples, the instabilities and the first energy samples."""
    system = StructuralSystem(model)
    node = int(model.groups["deck"][3])
    C = 3
    F = np.zeros((C, 1, 6))
    F[:, 0, 2] = [-2e4, 3e4, 0.0]
    F[2, 0, 2] = 1e12  # case 2 leaves the bound
    rec = Recorder([node], ("uz", "rx", "vz", "lift", "hdot"), every=7)
    solver = ExplicitSolver(system, C, geometry, load_case="dead", rayleigh=([0.05, 0.1, 0.05], [1e-3, 2e-3, 1e-3]),
                            plugins=[ConstantNodalForce([node], F)], recorders=[rec], bound=5.0, layout=layout,
                            threads=threads, energy_every=5)
    assert solver.layout == layout
    res = solver.run(500, solver.resolve_dt("auto"), state=solver.initial_state(mode=0, amplitude=0.05))
    assert len(res.instabilities) == 1 and res.instabilities[0].case == 2
    return (res.state.u, res.state.R, res.state.v, rec.data, [(i.case, i.step, i.node) for i in res.instabilities],
            solver.energy_history()[1][:2])


@pytest.mark.parametrize("geometry", ["large-deformation", "stress-stiffening"])
def test_layouts_are_bitwise_equal(cable_model, geometry):
    """Same final state, recorder samples (step channels of the plug-in force included), energy account (to
    1e-12 of its largest value across kernels, bitwise across thread counts) and instability report (a case pushed off by a huge load) in every layout, with low-pass stiffness damping
    (per-case coefficients) and a nodal-force plug-in.

    ``cooperative`` on 1 and on 2 threads and ``parallel`` are bitwise equal (``array_equal``: the same
    operations in the same order; the session's Taichi may have one thread, then the next test races two). ``blocks`` (today's thread-per-block path) agrees to 1e-10 of the
    largest displacement, not bitwise: Taichi compiles with fast math, so LLVM contracts multiply-adds into
    FMAs where it sees fit in each kernel (1-ulp differences after the first step on a few nodes, ~3e-17 m;
    with ``fast_math=False`` the two are bitwise equal over these 500 steps, measured). A 1-ulp (2e-16)
    difference per step grows here through the slack/taut switching of the tension-only hangers and the
    case pushed off the bound: measured 2.3e-11 of the largest displacement after 500 steps."""
    out = {(layout, threads): run_layout(cable_model, geometry, layout, threads)
           for layout, threads in (("blocks", 1), ("cooperative", 1), ("cooperative", 2), ("parallel", 2))}
    ref = out["cooperative", 1]
    for key in (("cooperative", 2), ("parallel", 2)):
        for a, b in zip(ref[:4], out[key][:4]):
            assert np.array_equal(a, b), key
        assert ref[4] == out[key][4]
        # the energy account does not feed back into the state: its node sums are bitwise equal across
        # thread counts, and across kernels to round-off (LLVM's FMA contraction differs per kernel, above)
        np.testing.assert_allclose(ref[5], out[key][5], rtol=0, atol=1e-12 * np.abs(ref[5]).max())
        if key[0] == "cooperative":
            assert np.array_equal(ref[5], out[key][5]), key
    scale = np.abs(ref[0]).max()
    for a, b in zip(ref[:4], out["blocks", 1][:4]):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * max(scale, np.abs(a).max()))
    assert ref[4] == out["blocks", 1][4]
    np.testing.assert_allclose(ref[5], out["blocks", 1][5], rtol=0, atol=1e-10 * np.abs(ref[5]).max())


def test_auto_layout_and_lanes(cable_model):
    """``auto`` on the CPU: ``blocks`` of 4 lanes, narrowed to 2 while the batch has fewer blocks than
    threads (so that each thread runs a block of its own) or fits in 2; a single case 1 lane; 8 on CUDA;
    the default threads are Taichi's thread cap (:func:`taichi_flutter.backend.cpu_threads`)."""
    from taichi_flutter import backend
    from taichi_flutter.time.explicit import default_lanes

    assert [default_lanes(8, t) for t in (1, 2, 4, 8)] == [4, 4, 2, 2]
    assert [default_lanes(16, t) for t in (1, 2, 4, 8)] == [4, 4, 4, 2]
    assert [default_lanes(n, 1) for n in (2, 3, 11)] == [2, 4, 4]
    assert default_lanes(3, 2) == 2 and default_lanes(1, 2) == 1 and default_lanes(8, 2, "cuda") == 8
    system = StructuralSystem(cable_model)
    two = ExplicitSolver(system, 8, "linear", threads=2)
    assert (two.layout, two.lanes, two.n_blocks) == ("blocks", 4, 2)
    assert ExplicitSolver(system, 8, "linear", threads=1).lanes == 4
    assert ExplicitSolver(system, 8, "linear", threads=2, lanes=8).lanes == 8
    coop = ExplicitSolver(system, 8, "linear", threads=2, layout="cooperative")
    assert (coop.layout, coop.lanes) == ("cooperative", 4)  # (blocks that every thread shares)
    default = ExplicitSolver(system, 8, "linear")
    assert default.threads == backend.cpu_threads() and default.lanes == default_lanes(8, backend.cpu_threads())
    with pytest.raises(ValueError, match="layout must be"):
        ExplicitSolver(system, 8, "linear", layout="threads")


def test_narrowed_lanes_give_the_8_lane_result(cable_model):
    """8 cases as two blocks of 4 lanes (the default on 2 threads) and as one block of 8: the same per-lane
    operations, so the same result to round-off. Not bitwise by construction: a block takes the general
    branch of the frame-rotation formulas when any of its lanes needs it (docs/explicit-solver.md), so
    another grouping of the cases may take the series branch, equal to round-off (measured bitwise on
    paper_1650m at small amplitude, AMD EPYC). Held to 1e-10 of the response, as ``blocks`` against
    ``cooperative`` above."""
    system = StructuralSystem(cable_model)
    modes_amp = np.linspace(0.01, 0.08, 8)
    out = []
    for lanes in (8, 4):
        s = ExplicitSolver(system, 8, "large-deformation", load_case="dead", lanes=lanes, threads=2)
        r = s.run(500, s.resolve_dt("auto"), state=s.initial_state(mode=0, amplitude=modes_amp))
        out.append((r.state.u - s.initial.u, r.state.v))
    for a, b in zip(*out):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * np.abs(a).max())


_TWO_THREADS = """
import sys
import numpy as np
sys.path[:0] = [{root!r}, {tests!r}]
from taichi_flutter import backend
backend.init("cpu", cpu_max_num_threads=2)
from test_explicit_layouts import run_layout
from test_explicit_solver import cable_beam
model = cable_beam()
one, two = (run_layout(model, "large-deformation", "cooperative", threads) for threads in (1, 2))
for a, b in zip(one[:4], two[:4]):
    assert np.array_equal(a, b)
assert one[4] == two[4] and np.array_equal(one[5], two[5])
print("bitwise equal on a 2-thread runtime")
"""


def test_cooperative_on_a_two_thread_runtime_is_bitwise_equal_to_one_thread():
    """The test session gives each pytest-xdist worker its share of the cores, so that ``cooperative`` above
    may run its two threads' items on one: here a process of its own with Taichi on 2 threads, where the
    threads really race for the items of every step, gives the 1-thread result bit for bit."""
    import subprocess
    import sys
    from pathlib import Path

    from taichi_flutter import backend

    if backend.machine_cores() < 2:
        pytest.skip("one core: two threads cannot run at once")
    here = Path(__file__).resolve().parent
    code = _TWO_THREADS.format(root=str(here.parents[1]), tests=str(here))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "bitwise equal" in r.stdout
