"""The self-excited forces of :mod:`taichi_flutter.time.self_excited` as an external-force hook of the
implicit solver (:class:`taichi_flutter.time.implicit.ImplicitSolver`), one case.

Same data, same Taichi functions (``aero/ti_funcs.py``), same kinematics mapping, tributary lengths,
tracker and range counting as the explicit plug-in; only the coupling to the step differs:

* ``force(kin)`` at a trial state: the lag states of the trial are advanced from the committed ones
  with the trial motion (the exponential update exact for motion linear over the step), the force uses
  the trial displacement, velocity and acceleration: fully implicit, no lag of the velocity or apparent-
  mass terms as in the explicit solver;
* ``tangent(kin)``: ``(K, C, M)`` of the force: ``trib (Ka + K_lag)``, ``trib Ca``, ``trib Ma`` per deck node
  (``K_lag`` the derivative of the trial lag force with respect to the trial motion), so Newton converges
  quadratically in the constant geometries;
* ``commit(kin)``: once per accepted step, advances the lag states for good and feeds the tracker (every
  ``tracker_interval`` seconds); the amplitude bracket of a step is the one committed at its start.

The hook takes its reference ``x_old`` from the first kinematics it sees (the solver's initial state).
"""


import numpy as np
import scipy.sparse as sp

from .. import backend  # noqa: F401
import taichi as ti

from .. import conventions as cv
from ..aero import ti_funcs as tf
from ..aero.timedomain import TRACKER_SIZE
from .self_excited import SelfExcitedForces

_MOTION_DOFS = [cv.AERO_KINEMATICS[m] for m in cv.AERO_MOTIONS]  # (sign, dof) of h, p, alpha
_LOAD_DOFS = [cv.AERO_LOADS[f] for f in cv.AERO_FORCES]  # (sign, dof) of L, D, M


def _aero(rows6: np.ndarray) -> np.ndarray:
    """(k, 6) nodal DOF values -> (k, 3) aerodynamic (h, p, alpha)."""
    return np.stack([s * rows6[:, d] for s, d in _MOTION_DOFS], axis=1)


@ti.data_oriented
class ImplicitSelfExcited:
    """External-force hook (``force``/``tangent``/``commit``) of the RF self-excited forces, one case.

    Parameters: as :class:`~taichi_flutter.time.self_excited.SelfExcitedForces`, with one ``speed``
    (m/s) and an optional scalar ``frozen_amplitude``.
    """

    def __init__(self, model, rf, speed: float, *, frozen_amplitude=None, **kw):
        self.config = SelfExcitedForces(model, rf, [float(speed)], frozen_amplitude=frozen_amplitude, **kw)
        cfg = self.config
        if cfg.mean_angle != "included":
            raise ValueError(f"mean_angle {cfg.mean_angle!r}: the implicit hook applies the stiffness term to the "
                             "total twist only (the explicit plug-in's sensitivity option)")
        self.model, self.nodes, self.nk = model, cfg.nodes, cfg.nk
        self.speed, self.B, self.rho = float(speed), cfg.B, cfg.rho
        self.rf_fields = cfg.rf_fields
        S, nk = cfg.td.n_states, cfg.nk
        self.phi = ti.field(ti.f64, shape=(nk, S))
        self.phi_trial = ti.field(ti.f64, shape=(nk, S))
        self.phi_unit = ti.field(ti.f64, shape=(nk, S))
        self.trk = ti.field(ti.f64, shape=(nk, TRACKER_SIZE))
        self.counts = ti.field(ti.f64, shape=(nk, 2))
        self.x_old = ti.field(ti.f64, shape=(nk, 3))
        self.trib = ti.field(ti.f64, shape=nk)
        self.trib.from_numpy(cfg.tributary)
        trk = np.zeros((nk, TRACKER_SIZE))
        trk[:, 4] = cfg.initial_amplitude[0]
        self.trk.from_numpy(trk)
        self.frozen = -1.0 if cfg.frozen is None else float(cfg.frozen[0])
        self.t_old = None
        self.tau = 0.0
        self._cache = None

    # --- kernels -----------------------------------------------------------------------------------
    @ti.func
    def _amplitude(self, k):
        amp = self.trk[k, 4]
        if ti.static(self.frozen >= 0.0):
            amp = self.frozen
        return amp

    @ti.kernel
    def _trial(self, x: ti.types.ndarray(), xd: ti.types.ndarray(), xdd: ti.types.ndarray(), dt: ti.f64,
               F: ti.types.ndarray(), K: ti.types.ndarray(), C: ti.types.ndarray(), M: ti.types.ndarray()):
        rf = self.rf_fields
        U = self.speed
        for k in range(self.nk):
            kk, g1, flag = tf.rf_bracket(rf, self._amplitude(k))
            Ma, Ca, Ka = tf.rf_matrices(rf, kk, g1, U, self.B, self.rho)
            xo = ti.Vector([self.x_old[k, 0], self.x_old[k, 1], self.x_old[k, 2]], ti.f64)
            xn = ti.Vector([x[k, 0], x[k, 1], x[k, 2]], ti.f64)
            v = ti.Vector([xd[k, 0], xd[k, 1], xd[k, 2]], ti.f64)
            a = ti.Vector([xdd[k, 0], xdd[k, 1], xdd[k, 2]], ti.f64)
            for s in range(rf.S):
                self.phi_trial[k, s] = self.phi[k, s]
            tf.rf_lag_advance(rf, self.phi_trial, k, U, self.B, dt, xo, xn)
            lag = tf.rf_lag_force(rf, self.phi_trial, k, kk, g1, U, self.B, self.rho)
            f = self.trib[k] * (Ma @ a + Ca @ v + Ka @ xn + lag)
            for i in ti.static(range(3)):
                F[k, i] = f[i]
            # d lag / d x_new[m]: the lag force of the states one unit of motion m puts in (linear update)
            for m in ti.static(range(3)):
                for s in range(rf.S):
                    self.phi_unit[k, s] = 0.0
                unit = ti.Vector([1.0 if m == 0 else 0.0, 1.0 if m == 1 else 0.0, 1.0 if m == 2 else 0.0],
                                 ti.f64)
                tf.rf_lag_advance(rf, self.phi_unit, k, U, self.B, dt, ti.Vector.zero(ti.f64, 3), unit)
                dl = tf.rf_lag_force(rf, self.phi_unit, k, kk, g1, U, self.B, self.rho)
                for i in ti.static(range(3)):
                    K[k, i, m] = self.trib[k] * (Ka[i, m] + dl[i])
                    C[k, i, m] = self.trib[k] * Ca[i, m]
                    M[k, i, m] = self.trib[k] * Ma[i, m]

    @ti.kernel
    def _commit(self, x: ti.types.ndarray(), dt: ti.f64, sample: ti.i32, w: ti.f64):
        rf = self.rf_fields
        for k in range(self.nk):
            kk, g1, flag = tf.rf_bracket(rf, self._amplitude(k))
            if flag < 0:
                self.counts[k, 0] += 1.0
            if flag > 0:
                self.counts[k, 1] += 1.0
            xo = ti.Vector([self.x_old[k, 0], self.x_old[k, 1], self.x_old[k, 2]], ti.f64)
            xn = ti.Vector([x[k, 0], x[k, 1], x[k, 2]], ti.f64)
            tf.rf_lag_advance(rf, self.phi, k, self.speed, self.B, dt, xo, xn)
            if sample != 0:
                tf.tracker_update(self.trk, k, xn[self.config.amp_motion], w)
            for i in ti.static(range(3)):
                self.x_old[k, i] = xn[i]

    # --- hook --------------------------------------------------------------------------------------
    def _motion(self, kin):
        x = _aero(kin.relative(self.nodes))
        v = _aero(kin.velocity[self.nodes])
        a = _aero(kin.acceleration[self.nodes])
        return np.ascontiguousarray(x), np.ascontiguousarray(v), np.ascontiguousarray(a)

    def _start(self, kin):
        if self.t_old is None:
            self.x_old.from_numpy(self._motion(kin)[0])
            self.t_old = float(kin.t)

    def _evaluate(self, kin):
        self._start(kin)
        x, v, a = self._motion(kin)
        key = (float(kin.t), x.tobytes(), v.tobytes(), a.tobytes())  # force and tangent of one iterate
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        nk = self.nk
        F = np.zeros((nk, 3))
        K, C, M = np.zeros((nk, 3, 3)), np.zeros((nk, 3, 3)), np.zeros((nk, 3, 3))
        dt = float(kin.t) - self.t_old
        if dt > 0:
            self._trial(x, v, a, dt, F, K, C, M)
        else:  # the initial state: no step taken, lag states as committed
            self._trial(x, v, a, 1e-300, F, K, C, M)
        out = (F, K, C, M)
        self._cache = (key, out)
        return out

    def force(self, kin) -> np.ndarray:
        F = self._evaluate(kin)[0]
        full = np.zeros((self.model.n_nodes, 6))
        full[self.nodes] = cv.aero_loads_to_nodal(F[:, 0], F[:, 1], F[:, 2])
        return full.reshape(-1)

    def tangent(self, kin):
        _, K, C, M = self._evaluate(kin)
        n6 = 6 * self.model.n_nodes
        rows, cols = [], []
        base = 6 * self.nodes
        for i, (sf, df) in enumerate(_LOAD_DOFS):
            for m, (sx, dx) in enumerate(_MOTION_DOFS):
                rows.append((base + df, base + dx, sf * sx, i, m))
        out = []
        for mat in (K, C, M):
            r = np.concatenate([e[0] for e in rows])
            c = np.concatenate([e[1] for e in rows])
            v = np.concatenate([e[2] * mat[:, e[3], e[4]] for e in rows])
            out.append(sp.csr_matrix((v, (r, c)), shape=(n6, n6)))
        return tuple(out)

    def commit(self, kin):
        self._start(kin)
        dt = float(kin.t) - self.t_old
        if dt <= 0:
            return
        self.tau += dt
        sample = self.tau >= self.config.tracker_interval * (1.0 - 1e-9)
        if sample:
            self.tau = 0.0
        x = self._motion(kin)[0]
        self._commit(x, dt, int(sample), self.config.smoothing)
        self.t_old = float(kin.t)
        self._cache = None

    # --- results -----------------------------------------------------------------------------------
    def tracked_amplitude(self) -> np.ndarray:
        """(n_deck,) tracker amplitude estimate (rad for torsion)."""
        return self.trk.to_numpy()[:, 4]

    def range_counts(self):
        c = self.counts.to_numpy()
        return c[:, 0], c[:, 1]

    def set_lag_states(self, phi: np.ndarray):
        """Lag states (n_deck, S), e.g. ``config.td.steady_lag_states(lam, x, U, B)``."""
        self.phi.from_numpy(np.ascontiguousarray(phi, dtype=np.float64))

    def set_tracker_amplitude(self, amplitude):
        trk = self.trk.to_numpy()
        trk[:, 4] = amplitude
        self.trk.from_numpy(trk)
