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


@pytest.mark.parametrize("geometry", ["large-deformation", "stress-stiffening"])
def test_layouts_are_bitwise_equal(cable_model, geometry):
    """Same final state, recorder samples (step channels of the plug-in force included), energy account (to
    1e-12 of its largest value across kernels, bitwise across thread counts) and instability report (a case pushed off by a huge load) in every layout, with low-pass stiffness damping
    (per-case coefficients) and a nodal-force plug-in.

    ``cooperative`` on 1 and on 2 threads and ``parallel`` are bitwise equal (``array_equal``: the same
    operations in the same order). ``blocks`` (today's thread-per-block path) agrees to 1e-10 of the
    largest displacement, not bitwise: Taichi compiles with fast math, so LLVM contracts multiply-adds into
    FMAs where it sees fit in each kernel (1-ulp differences after the first step on a few nodes, ~3e-17 m;
    with ``fast_math=False`` the two are bitwise equal over these 500 steps, measured). A 1-ulp (2e-16)
    difference per step grows here through the slack/taut switching of the tension-only hangers and the
    case pushed off the bound: measured 2.3e-11 of the largest displacement after 500 steps."""
    system = StructuralSystem(cable_model)
    node = int(cable_model.groups["deck"][3])
    C = 3
    F = np.zeros((C, 1, 6))
    F[:, 0, 2] = [-2e4, 3e4, 0.0]
    F[2, 0, 2] = 1e12  # case 2 leaves the bound
    out = {}
    for layout, threads in (("blocks", 1), ("cooperative", 1), ("cooperative", 2), ("parallel", 2)):
        rec = Recorder([node], ("uz", "rx", "vz", "lift", "hdot"), every=7)
        solver = ExplicitSolver(system, C, geometry, load_case="dead", rayleigh=([0.05, 0.1, 0.05], [1e-3, 2e-3, 1e-3]),
                                plugins=[ConstantNodalForce([node], F)], recorders=[rec], bound=5.0, layout=layout,
                                threads=threads, energy_every=5)
        assert solver.layout == layout
        dt = solver.resolve_dt("auto")
        res = solver.run(500, dt, state=solver.initial_state(mode=0, amplitude=0.05))
        out[layout, threads] = (res.state.u, res.state.R, res.state.v, rec.data, [(i.case, i.step, i.node) for i in res.instabilities],
                                solver.energy_history()[1][:2])
        assert len(res.instabilities) == 1 and res.instabilities[0].case == 2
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


def test_auto_layout(cable_model):
    """``auto`` on the CPU: ``blocks`` whatever the number of blocks (``cooperative`` was slower than
    ``blocks`` on the shared 2-core machine, docs/explicit-solver.md); ``cooperative`` on request."""
    system = StructuralSystem(cable_model)
    assert ExplicitSolver(system, 8, "linear", threads=2).layout == "blocks"
    assert ExplicitSolver(system, 16, "linear", threads=2).layout == "blocks"
    assert ExplicitSolver(system, 8, "linear", threads=2, layout="cooperative").layout == "cooperative"
    with pytest.raises(ValueError, match="layout must be"):
        ExplicitSolver(system, 8, "linear", layout="threads")
