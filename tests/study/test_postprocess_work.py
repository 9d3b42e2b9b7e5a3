"""The study's aerodynamic work per harmonic component from the recorded applied forces
(``study.postprocess.aerodynamic_work``) against the closed form of a harmonic force on a harmonic motion,
and its energy balance read from the solver's account."""

import numpy as np
import pytest

from taichi_flutter.study.postprocess import ORDERS, aerodynamic_work
from taichi_flutter.study.time_cases import TimeRun
from taichi_flutter.time.explicit import N_ENERGY


def _run(t, forces, energy_t, energy):
    C = forces.shape[0]
    z = np.zeros(C)
    return TimeRun(geometry="large-deformation", speeds=np.full(C, 40.0), dampings=z, t_mid=t, mid=None, t_deck=t,
                   deck=None, deck_nodes=np.arange(forces.shape[2]), mid_node=0, dt=1e-3, instabilities=[],
                   tracked_amplitude=None, plugin_report={}, extrapolation=[], wall_s=0.0, throughput=0.0,
                   memory="", recorders=[], rayleigh=(z, z), start_kind=["lco"] * C, start_amplitude=z,
                   t_forces=t, deck_forces=forces, energy_t=energy_t, energy=energy)


def test_component_work_of_harmonic_forces_and_energy_balance():
    """Two deck nodes, f0 = 0.2 Hz, 5 Hz samples (the study's deck rate), 60 periods: the torsional velocity
    alpha' = w A1 cos(w t) + 2 w A2 cos(2 w t) and the moment M = M1 cos(w t + psi1) + M2 cos(2 w t + psi2)
    (per node, N m). The work per period 1/f0 on component i is ``(1/f0) M_i (i w A_i) cos(psi_i) / 2 =
    i pi M_i A_i cos(psi_i)`` (Clough & Penzien 3-7: the in-phase part of force and velocity), summed over
    the nodes (1 + 0.5); the recorded means equal
    them within 1e-3 of the fundamental's work (measured 3.5e-4 on 2 f0, i.e. 2.3 % of that component):
    Eqs. 40-41 take the whole force times the component's velocity, and the band-pass lets 2.4e-4 of the
    fundamental's velocity into the 2 f0 band (analysis.harmonics), whose in-phase work with the
    fundamental's force lands on 2 f0. The signs (+ on 1 f0, - on 2 f0) are resolved; lift and drag zero.
    The energy balance is read from the account's samples nearest the periods' ends."""
    f0, fs, n_per = 0.2, 5.0, 60
    t = np.arange(int(n_per / f0 * fs)) / fs
    w = 2 * np.pi * f0
    A1, A2, M1, M2, psi1, psi2 = 0.05, 0.004, 2e6, 3e5, 0.3, 2.0
    adot = w * A1 * np.cos(w * t) + 2 * w * A2 * np.cos(2 * w * t)
    M = M1 * np.cos(w * t + psi1) + M2 * np.cos(2 * w * t + psi2)
    forces = np.zeros((1, len(t), 2, 6))
    for node, scale in ((0, 1.0), (1, 0.5)):
        forces[0, :, node, 2] = scale * M
        forces[0, :, node, 5] = adot
    et = np.linspace(0.0, t[-1], 101)
    energy = np.zeros((1, len(et), N_ENERGY))
    energy[0, :, 1] = 10.0 * et  # damping dissipates 10 W, the wind supplies 11 W (about x), 1 W stored
    energy[0, :, 7] = 11.0 * et
    energy[0, :, 0] = 1.0 * et
    out = aerodynamic_work(_run(t, forces, et, energy), 0, f0, (10 / f0, 50 / f0), None)
    m = out["moment_on_alpha"]
    per = 1.5 * np.pi * np.array([M1 * A1 * np.cos(psi1), 2 * M2 * A2 * np.cos(psi2)])
    assert m["mean_work_J"][1] == pytest.approx(per[0], abs=1e-3 * abs(per[0]))
    assert m["mean_work_J"][2] == pytest.approx(per[1], abs=1e-3 * abs(per[0]))
    assert m["sign"][1:3] == [1, -1] and m["sign_resolved"][1:3] == [True, True]
    assert np.abs(out["lift_on_h"]["mean_work_J"]).max() == 0.0
    eb = out["energy_balance"]
    span = eb["window_s"][1] - eb["window_s"][0]
    assert eb["aero_work_J"] == pytest.approx(11.0 * span) and eb["damping_J"] == pytest.approx(10.0 * span)
    assert eb["energy_change_J"] == pytest.approx(span) and eb["relative_error"] < 1e-12
    assert len(ORDERS) == len(m["mean_work_J"])
