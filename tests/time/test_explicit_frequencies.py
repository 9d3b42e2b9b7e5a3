"""Free-vibration frequencies from explicit histories against fem.modal (shift-invert Lanczos on the
stress-stiffened tangent at the initial state), within 0.5 %.

Each case of one batch starts displaced (1e-4 of the model size) in one mode; the frequency is the mean
rate of zero crossings of the recorded modal DOF over >= 8 cycles (linear interpolation between
samples). Large deformation at small amplitude reproduces the linearised modes; the residual
difference is the central-difference period elongation (omega dt)^2/24 and the crossing estimate."""

import numpy as np

from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.model.model_builder import ModelBuilder
from taichi_flutter.time.explicit import ExplicitSolver, ExplicitState, Recorder
from tests.helpers.paths import SMALL_MODEL


def crossing_frequency(t, x):
    x = x - 0.5 * (x.max() + x.min())
    s = np.signbit(x)
    idx = np.flatnonzero(s[1:] != s[:-1])
    tc = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    return 0.5 * (len(tc) - 1) / (tc[-1] - tc[0])


def modal_histories(model, mode_ids, load_case=None, cycles=10, geometry="large-deformation"):
    system = StructuralSystem(model)
    probe = ExplicitSolver(system, len(mode_ids), geometry, load_case=load_case)
    res = probe.modes(max(mode_ids) + 1)
    extent = float(np.ptp(model.coords, axis=0).max())
    picks = []
    for m in mode_ids:
        phi = res.shapes[m]
        n, d = np.unravel_index(int(np.argmax(np.abs(phi[:, :3]))), phi[:, :3].shape)
        picks.append((int(n), int(d)))
    recs = [Recorder([n], ("ux", "uy", "uz")[d], every=4) for n, d in picks]
    solver = ExplicitSolver(system, len(mode_ids), geometry, load_case=load_case, recorders=recs)
    states = [solver.initial_state(mode=m, amplitude=1e-4 * extent, modes=res) for m in mode_ids]
    st = ExplicitState(*(np.concatenate([getattr(s, k)[i:i + 1] for i, s in enumerate(states)])
                         for k in ("u", "R", "v", "omega")))
    dt = solver.resolve_dt("auto")
    f_low = res.frequency[min(mode_ids)]
    solver.run(int(cycles / f_low / dt), dt, state=st)
    got = np.array([crossing_frequency(r.t, r.data[i, :, 0]) for i, r in enumerate(recs)])
    return got, res.frequency[list(mode_ids)], dt


def test_beam_frequencies_match_modal():
    """Simply supported 3D beam (24 elements, torsion restrained): first three bending modes of both
    planes and the first torsional mode, 0.5 %."""
    b = ModelBuilder("ss_beam")
    b.material("steel", E=2.0e11, G=8.0e10, density=7850.0)
    b.section("s", A=1e-2, Iy=2e-6, Iz=5e-6, J=3e-6, material="steel", polar_mass_per_length=1.0)
    n = 24
    ids = [b.node(10.0 * i / n, 0.0, 0.0) for i in range(n + 1)]
    for i in range(n):
        b.beam(ids[i], ids[i + 1], "s")
    b.fix(ids[0], ["ux", "uy", "uz", "rx"])
    b.fix(ids[-1], ["uy", "uz", "rx"])
    got, ref, _ = modal_histories(b.build(), [0, 1, 2, 3], cycles=8)
    np.testing.assert_allclose(got, ref, rtol=5e-3)


def test_small_suspension_frequencies_match_modal():
    """models/small_suspension (four cables, hangers, rigid-link arms, towers) about its saved dead-load
    equilibrium: modes 1-4, 0.5 %."""
    from taichi_flutter.model.toml_io import load_model

    model = load_model(SMALL_MODEL)
    got, ref, _ = modal_histories(model, [0, 1, 2, 3], load_case="dead", cycles=8)
    np.testing.assert_allclose(got, ref, rtol=5e-3)
