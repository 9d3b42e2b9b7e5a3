"""Starting a time-domain run in a flutter-branch motion of the frequency domain.

A branch point of :mod:`taichi_flutter.frequency.fullmode` (eigenvalue ``lam``, eigenvector ``x``) is the
motion ``Re(x e^{lam t})``. Starting a run in it, with the self-excited forces' lag states at their steady
values for that motion (:meth:`taichi_flutter.aero.timedomain.TimeDomainRF.steady_lag_states`) and the
amplitude tracker at its node amplitudes, removes the start-up transient: a run started at a stable
frequency-domain LCO stays there if the time domain has the same LCO, and moves to its own otherwise
(geometric nonlinearity), at the LCO's attraction rate instead of the slow growth from a small perturbation.

One implementation for the explicit solver (:func:`explicit_start`), the implicit solver
(:func:`implicit_start`), the study and the experiments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taichi_flutter.fem import rotations


@dataclass
class BranchMotion:
    """A flutter-branch motion ``Re(x e^{lam t})``.

    lam : complex eigenvalue (1/s); x : (n_dof,) complex reduced-DOF vector (m, rad);
    x6 : (N, 6) complex nodal amplitudes (translations m, rotation vector rad); deck_motion : (n_deck, 3)
    complex deck (h, p, alpha) (m, m, rad); speed : wind speed (m/s)."""

    lam: complex
    x: np.ndarray
    x6: np.ndarray
    deck_motion: np.ndarray
    speed: float

    @classmethod
    def from_point(cls, fm_solver, point, node: int, amplitude: float) -> "BranchMotion":
        """The branch point ``point`` (fullmode.BranchPoint) scaled so that the torsion at model node index
        ``node`` has amplitude ``amplitude`` (rad) and zero phase (a maximum at t = 0)."""
        return cls.from_vector(fm_solver.problem.system.dofs, point.lam, point.x, fm_solver.deck_motion(point.x),
                               point.U, node, amplitude)

    @classmethod
    def from_vector(cls, dofs, lam, x, deck_motion, speed: float, node: int, amplitude: float) -> "BranchMotion":
        """From an eigenpair (``lam``, reduced ``x``) and its deck motion, scaled as :meth:`from_point`
        (``dofs``: the structural system's DOF map, ``StructuralSystem.dofs``)."""
        x = np.asarray(x, dtype=complex)
        x6 = dofs.expand(x.real) + 1j * dofs.expand(x.imag)
        if abs(x6[node, 3]) == 0.0:
            raise ValueError(f"the branch motion has no torsion at node index {node}: cannot scale it there")
        scale = float(amplitude) / x6[node, 3]
        return cls(complex(lam), x * scale, x6 * scale, np.asarray(deck_motion, dtype=complex) * scale, float(speed))

    @property
    def torsion_amplitudes(self) -> np.ndarray:
        """(n_deck,) |alpha| of the deck nodes (rad): the tracker's starting amplitudes."""
        return np.abs(self.deck_motion[:, 2])


def explicit_start(solver, plugin, motions, base=None):
    """Initial :class:`~taichi_flutter.time.explicit.ExplicitState` of every case of ``solver``.

    motions : (C,) list of :class:`BranchMotion` or None; a case with None keeps ``base`` (an ExplicitState,
        e.g. :meth:`ExplicitSolver.initial_state` with a small perturbation; default: at rest).
    plugin : the solver's :class:`~taichi_flutter.time.self_excited.SelfExcitedForces` (or None): lag states
        set to the steady values of each case's motion (zero for None cases), tracker at its amplitudes.

    Displacements ``Re x`` (rotations exactly, ``R = exp(Re x_r) R0``), velocities ``Re(lam x)``."""
    from taichi_flutter.time.explicit import ExplicitState

    C = solver.n_cases
    if len(motions) != C:
        raise ValueError(f"{len(motions)} motions for {C} cases")
    base = base if base is not None else solver.initial_state()
    u, R, v, w = (np.array(a, dtype=float, copy=True) for a in (base.u, base.R, base.v, base.omega))
    for c, m in enumerate(motions):
        if m is None:
            continue
        u[c] = solver.initial.u + m.x6.real[:, :3]
        R[c] = rotations.np_exp_so3(m.x6.real[:, 3:]) @ solver.initial.R
        vel = (m.lam * m.x6).real
        v[c], w[c] = vel[:, :3], vel[:, 3:]
    if plugin is not None:
        nk = plugin.nk
        lam = np.array([0.0 if m is None else m.lam for m in motions], dtype=complex)
        deck = np.array([np.zeros((nk, 3)) if m is None else m.deck_motion for m in motions], dtype=complex)
        plugin.set_mode_lag_states(lam, deck)
        st = plugin.get_state()
        for c, m in enumerate(motions):
            if m is not None:
                st["tracker"][c, :, 4] = m.torsion_amplitudes
        plugin.set_state(st)
    return ExplicitState(u, R, v, w)


def implicit_start(solver, hook, motion: BranchMotion):
    """Initial displacement/velocity state of an :class:`~taichi_flutter.time.implicit.ImplicitSolver` in
    ``motion``, with the :class:`~taichi_flutter.time.self_excited_implicit.ImplicitSelfExcited` hook's lag
    states steady and its tracker at the motion's amplitudes (``hook`` may be None)."""
    if hook is not None:
        hook.set_lag_states(hook.config.td.steady_lag_states(motion.lam, motion.deck_motion, hook.speed, hook.B))
        hook.set_tracker_amplitude(motion.torsion_amplitudes)
    return solver.initial(displacement=motion.x.real, velocity=(motion.lam * motion.x).real)
