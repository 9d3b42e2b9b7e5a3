"""Amplitude-dependent self-excited (flutter) forces on the deck nodes: a plug-in of the explicit solver.

Per deck node and case (paper Eqs. 23-33):

* kinematics ``x = (h, p, alpha)`` of the node relative to the dead-load state, from the solver's nodal
  displacement and rotation vector (``conventions.AERO_KINEMATICS``: h = uz, p = uy, alpha = -rx);
* lag states of the rational-function model (:class:`~taichi_flutter.aero.timedomain.TimeDomainRF`: for
  every lag of every amplitude level in the ``level`` layout, 2 lags x 2 motions in the ``shared`` layout),
  advanced by the exponential update exact for motion linear over the step (Eq. 24);
* a per-node amplitude tracker of the torsion (peak tracking, ``aero.timedomain`` docstring) sampled every
  ``tracker_interval`` seconds of simulated time (rounded up to whole steps: sampling every step would let
  high-frequency ripple of the hangers and cables produce spurious extrema near the peaks), or a frozen
  amplitude per case (verification: the frequency-domain damping at that amplitude);
* forces per unit span ``F = Ma x'' + Ca x' + Ka x + q Df W phi`` interpolated between the bracketing
  amplitude levels (Eq. 33), times the node's tributary length (:func:`taichi_flutter.model.deck.
  tributary_lengths`, the same lumping as the frequency domain), applied in the fixed wind frame
  (``conventions.AERO_LOADS``: L -> +FZ, D -> +FY, M -> -MX). The stiffness term ``Ka x`` (the RF
  constant terms, whose limit is the quasi-steady static load of Eqs. 35-37) acts on the total twist,
  mean included (``mean_angle="included"``, the paper's model), or on the twist about its mean over the
  last whole cycle (``"excluded"``: a self-excited force with no mean part; a sensitivity option;
  ``timedomain.cycle_mean_step``, docs/self-excited-forces.md).

The velocity and acceleration terms in an explicit step
--------------------------------------------------------
Central differences know the velocity at the previous half step ``v(n-1/2)`` when the force at step n is
needed. ``x'`` is taken as ``v(n-1/2) + dt/2 a(n-1)``, second order in dt; the apparent-mass term A3 uses
``a(n-1) = (v(n-1/2) - v(n-3/2)) / dt`` (lagged one step). Both are O(dt) corrections to terms that are
themselves small: with dt = 0.5 ms and a 0.2 Hz flutter mode, omega dt = 6e-4, and the apparent mass of a
bridge deck is a few per cent of its mass. The lagged apparent mass is stable while the spectral radius of
``M_node^-1 Ma`` is below 1; :meth:`SelfExcitedForces.validate` refuses a model where it exceeds 0.5
(naming the node) and records the largest value.

Amplitudes outside the RF levels hold the end level; the steps spent below and above the range are
counted per case and node and reported (:meth:`report`), never silent.

Reference: Zhang et al., nonlinear flutter and post-flutter of long-span suspension bridges (the seed
paper), Eqs. 23-33; docs/self-excited-forces.md.
"""

from __future__ import annotations

import numpy as np

from .. import backend  # noqa: F401
import taichi as ti

from .. import conventions as cv
from ..aero import ti_funcs as tf
from ..aero.fd import MOTION_INDEX
from ..aero.timedomain import CYCLE_MEAN_SIZE, MEAN_ANGLE, TRACKER_SIZE, TimeDomainRF
from ..model.deck import deck_arc_length, deck_nodes, tributary_lengths
from .explicit_plugins import NodalForcePlugin, cases_from_lanes, lanes_from_cases

#: largest spectral radius of M_node^-1 Ma accepted for the lagged apparent-mass term
ADDED_MASS_LIMIT = 0.5
#: default sampling interval of the amplitude tracker (s): 50 samples a cycle at 1 Hz, 250 at 0.2 Hz
TRACKER_INTERVAL = 0.02

# aux fields per row: velocity at the last half step (3), acceleration estimate (3), tracker clock (s),
# advance count, steps below / above the amplitude range, last dt
_AUX = 11
_XD, _ACC, _TAU, _NADV, _BELOW, _ABOVE, _DT = 0, 3, 6, 7, 8, 9, 10

_SH, _DH = cv.AERO_KINEMATICS["h"]
_SP, _DP = cv.AERO_KINEMATICS["p"]
_SA, _DA = cv.AERO_KINEMATICS["alpha"]
_SL, _DL = cv.AERO_LOADS["L"]
_SD, _DD = cv.AERO_LOADS["D"]
_SM, _DM = cv.AERO_LOADS["M"]


@ti.data_oriented
class SelfExcitedForces(NodalForcePlugin):
    """Self-excited forces of an RF model on the deck nodes of every case.

    Parameters
    ----------
    model : Model
    rf : RFModel (``taichi_flutter.aero.rational_function``), B-up normalisation, lags B-based
    speeds : (C,) mean wind speed of each case (m/s, > 0)
    rho : air density (kg/m^3)
    group : node group of the deck (span order)
    frozen_amplitude : None (track) or (C,) amplitude held per case (rad for torsion)
    initial_amplitude : amplitude used before the tracker's first estimate: scalar or (C,) or (C, n_deck)
    smoothing : tracker weight of each new half-cycle estimate, in (0, 1]
    tracker_interval : sampling interval of the tracker (s)
    reference_u : (N, 3) displacement of the dead-load state (the tributary lengths are taken there)
    mean_angle : ``"included"`` (default): the stiffness term ``Ka x`` acts on the total twist;
        ``"excluded"``: on the twist about its mean over the last whole cycle (needs a torsion-tracked RF model;
        explicit solver only: the implicit hook and driver refuse it)
    """

    def __init__(self, model, rf, speeds, *, rho: float = cv.AIR_DENSITY, group: str = "deck",
                 frozen_amplitude=None, initial_amplitude=0.0, smoothing: float = 0.5,
                 tracker_interval: float = TRACKER_INTERVAL, reference_u=None, mean_angle: str = "included"):
        super().__init__(deck_nodes(model, group))
        self.model = model
        self.rf = rf
        self.td = TimeDomainRF(rf)
        self.B = float(rf.B)
        self.rho = float(rho)
        self.speeds = np.atleast_1d(np.asarray(speeds, dtype=np.float64))
        C = len(self.speeds)
        if self.speeds.ndim != 1 or not np.all(np.isfinite(self.speeds)) or np.any(self.speeds <= 0):
            raise ValueError(f"wind speeds must be finite and > 0 m/s, got {self.speeds.tolist()} (a case "
                             "without wind runs without this plug-in)")
        if not (self.B > 0 and self.rho > 0):
            raise ValueError(f"{rf.source_path}: deck width B = {self.B!r} and air density {self.rho!r} must be > 0")
        if not (0.0 < smoothing <= 1.0):
            raise ValueError(f"tracker smoothing {smoothing!r} must be in (0, 1]")
        if not tracker_interval > 0:
            raise ValueError(f"tracker_interval {tracker_interval!r} must be > 0 s")
        self.smoothing = float(smoothing)
        self.tracker_interval = float(tracker_interval)
        self.amp_motion = MOTION_INDEX[rf.amplitude_dof]
        if mean_angle not in MEAN_ANGLE:
            raise ValueError(f"mean_angle {mean_angle!r}: use {' or '.join(MEAN_ANGLE)}")
        if mean_angle == "excluded" and self.amp_motion != MOTION_INDEX["alpha"]:
            raise ValueError(f"{rf.source_path}: mean_angle 'excluded' needs the torsion tracked (the RF levels "
                             f"are in {rf.amplitude_dof}, whose tracker has no mean twist)")
        self.mean_angle = mean_angle
        nk = len(self.nodes)
        if frozen_amplitude is None:
            self.frozen = None
        else:
            self.frozen = np.broadcast_to(np.asarray(frozen_amplitude, dtype=np.float64), (C,)).copy()
            if not np.all(np.isfinite(self.frozen)) or np.any(self.frozen < 0):
                raise ValueError(f"frozen amplitudes must be finite and >= 0, got {self.frozen.tolist()}")
        a0 = np.asarray(initial_amplitude, dtype=np.float64)
        a0 = a0[:, None] if a0.ndim == 1 else a0
        self.initial_amplitude = np.broadcast_to(a0, (C, nk)).copy()
        if np.any(self.initial_amplitude < 0):
            raise ValueError("initial amplitudes must be >= 0")
        self.x = deck_arc_length(model, self.nodes, reference_u, group)
        self.tributary = tributary_lengths(self.x)
        self.nk = nk
        cycle_mean = CYCLE_MEAN_SIZE if mean_angle == "excluded" else 0
        self.state_size = self.td.n_states + TRACKER_SIZE + _AUX + cycle_mean
        self.rf_fields = tf.TiRF(self.td)  # before the solver opens its FieldsBuilder
        self.added_mass_ratio = None

    @property
    def n_cases(self) -> int:
        return len(self.speeds)

    # --- set-up ------------------------------------------------------------------------------------
    def level_added_mass(self) -> np.ndarray:
        """Apparent-mass matrices per unit span (n_levels, 3, 3) (kg/m, kg m/m, kg m^2/m; independent of U)."""
        L = self.td.n_levels
        k = np.minimum(np.arange(L), L - 2)  # level j as bracket (j, g1 = 0), the top one as (L - 2, 1)
        g1 = (np.arange(L) == L - 1).astype(float)
        return self.td.matrices(k, g1, np.ones(L), self.B, self.rho)[0]

    def validate(self, plan):
        minv = np.asarray(plan.minv)
        Ma = self.level_added_mass()
        dofs = (_DH, _DP, _DA)
        signs = np.array([_SH, _SP, _SA])
        worst, where = 0.0, 0
        for k, n in enumerate(self.nodes):
            for lvl in range(Ma.shape[0]):
                M6 = np.zeros((6, 6))
                # force in DOF d_f from acceleration in DOF d_x: F_f = s_f Ma_fx s_x a_x
                M6[np.ix_(dofs, dofs)] = self.tributary[k] * signs[:, None] * Ma[lvl] * signs[None, :]
                r = float(np.abs(np.linalg.eigvals(minv[n] @ M6)).max())
                if r > worst:
                    worst, where = r, k
        self.added_mass_ratio = worst
        if worst > ADDED_MASS_LIMIT:
            nid = int(self.model.node_ids[self.nodes[where]])
            raise ValueError(f"{self.rf.source_path}: the aerodynamic apparent mass (A3) at deck node {nid} is "
                             f"{worst:.3g} of the node's mass (spectral radius of M^-1 Ma), above "
                             f"{ADDED_MASS_LIMIT}: the explicit solver's lagged apparent-mass term would not be "
                             "stable; refit the RF without A3 or add the deck mass")

    def allocate(self, fb, n_blocks, lanes):
        super().allocate(fb, n_blocks, lanes)
        if self.n_cases > n_blocks * lanes:
            raise ValueError(f"{self.n_cases} wind speeds given, the solver has {n_blocks * lanes} case lanes")
        rows = n_blocks * len(self.nodes) * lanes
        self.phi = ti.field(ti.f64)
        self.trk = ti.field(ti.f64)
        self.aux = ti.field(ti.f64)
        fb.dense(ti.ij, (rows, self.td.n_states)).place(self.phi)
        fb.dense(ti.ij, (rows, TRACKER_SIZE)).place(self.trk)
        fb.dense(ti.ij, (rows, _AUX)).place(self.aux)
        if self.mean_angle == "excluded":  # the cycle-mean estimator of the tracked coordinate
            self.cm = ti.field(ti.f64)
            fb.dense(ti.ij, (rows, CYCLE_MEAN_SIZE)).place(self.cm)
        self.U = ti.field(ti.f64)
        self.frz = ti.field(ti.f64)
        fb.dense(ti.i, (n_blocks * lanes,)).place(self.U, self.frz)
        self.trib = ti.field(ti.f64)
        fb.dense(ti.i, (len(self.nodes),)).place(self.trib)

    def _rows(self, per_case: np.ndarray) -> np.ndarray:
        """(C, nk, m) per case and node -> (rows, m) in row order ((b nk + k) W + w)."""
        a = lanes_from_cases(per_case, self.n_blocks, self.lanes)  # (nb, nk, m, W)
        return np.ascontiguousarray(np.moveaxis(a, -1, 2).reshape(-1, per_case.shape[-1]))

    def _cases(self, rows: np.ndarray) -> np.ndarray:
        nb, nk, W = self.n_blocks, len(self.nodes), self.lanes
        a = np.moveaxis(rows.reshape(nb, nk, W, -1), 2, -1)
        return cases_from_lanes(a, self.n_cases)

    def initialise(self):
        C, nk = self.n_cases, len(self.nodes)
        self.phi.fill(0.0)
        trk = np.zeros((C, nk, TRACKER_SIZE))
        trk[:, :, 4] = self.initial_amplitude
        self.trk.from_numpy(self._rows(trk))
        self.aux.fill(0.0)
        if self.mean_angle == "excluded":
            self.cm.fill(0.0)
        U = lanes_from_cases(self.speeds, self.n_blocks, self.lanes).reshape(-1)
        self.U.from_numpy(np.ascontiguousarray(U))
        frz = np.full(C, -1.0) if self.frozen is None else self.frozen
        self.frz.from_numpy(np.ascontiguousarray(lanes_from_cases(frz, self.n_blocks, self.lanes).reshape(-1)))
        self.trib.from_numpy(self.tributary)

    # --- kernel side -------------------------------------------------------------------------------
    @ti.func
    def _amplitude(self, row, lane):
        amp = self.trk[row, 4]
        if self.frz[lane] >= 0.0:
            amp = self.frz[lane]
        return amp

    @ti.func
    def _motion(self, q, w):
        """(h, p, alpha) of lane ``w`` of a 6 x W nodal matrix (conventions.AERO_KINEMATICS)."""
        return ti.Vector([_SH * q[_DH, w], _SP * q[_DP, w], _SA * q[_DA, w]], ti.f64)

    @ti.func
    def force(self, b, k, t, q, qd):
        F = ti.Matrix.zero(ti.f64, 6, self.lanes)
        rf = self.rf_fields
        for w in range(self.lanes):
            row = (b * self.nk + k) * self.lanes + w
            lane = b * self.lanes + w
            U = self.U[lane]
            x = self._motion(q, w)
            xd = self._motion(qd, w)
            acc = ti.Vector([self.aux[row, _ACC], self.aux[row, _ACC + 1], self.aux[row, _ACC + 2]], ti.f64)
            xd += 0.5 * self.aux[row, _DT] * acc  # v(n - 1/2) + dt/2 a(n - 1)
            kk, g1, flag = tf.rf_bracket(rf, self._amplitude(row, lane))
            Ma, Ca, Ka = tf.rf_matrices(rf, kk, g1, U, self.B, self.rho)
            if ti.static(self.mean_angle == "excluded"):
                x = tf.about_mean(x, self.amp_motion, self.cm[row, 2])
            f = self.trib[k] * (Ma @ acc + Ca @ xd + Ka @ x + tf.rf_lag_force(rf, self.phi, row, kk, g1, U,
                                                                             self.B, self.rho))
            F[_DL, w] = _SL * f[0]
            F[_DD, w] = _SD * f[1]
            F[_DM, w] = _SM * f[2]
        return F

    @ti.func
    def advance(self, b, k, t, dt, q_old, q_new, qd_new):
        rf = self.rf_fields
        for w in range(self.lanes):
            row = (b * self.nk + k) * self.lanes + w
            lane = b * self.lanes + w
            U = self.U[lane]
            x0 = self._motion(q_old, w)
            x1 = self._motion(q_new, w)
            xd = self._motion(qd_new, w)
            kk, g1, flag = tf.rf_bracket(rf, self._amplitude(row, lane))
            if flag < 0:
                self.aux[row, _BELOW] += 1.0
            if flag > 0:
                self.aux[row, _ABOVE] += 1.0
            first = self.aux[row, _NADV] == 0.0
            for i in ti.static(range(3)):
                a = (xd[i] - self.aux[row, _XD + i]) / dt
                self.aux[row, _ACC + i] = ti.select(first, 0.0, a)
                self.aux[row, _XD + i] = xd[i]
            self.aux[row, _NADV] += 1.0
            self.aux[row, _DT] = dt
            tf.rf_lag_advance(rf, self.phi, row, U, self.B, dt, x0, x1)
            tau = self.aux[row, _TAU] + dt
            if tau >= self.tracker_interval * (1.0 - 1e-9):
                tau = 0.0
                before = self.trk[row, 3]  # the kind of the last extremum (-1 minimum, +1 maximum)
                tf.tracker_update(self.trk, row, x1[self.amp_motion], self.smoothing)
                if ti.static(self.mean_angle == "excluded"):
                    new_min = 0
                    if self.trk[row, 3] == -1.0 and before != -1.0:
                        new_min = 1
                    tf.cycle_mean_update(self.cm, row, x1[self.amp_motion], new_min, self.trk[row, 5])
            self.aux[row, _TAU] = tau

    # --- host side ---------------------------------------------------------------------------------
    def get_state(self) -> dict:
        st = {"lag_states": self._cases(self.phi.to_numpy()), "tracker": self._cases(self.trk.to_numpy()),
              "aux": self._cases(self.aux.to_numpy())}
        if self.mean_angle == "excluded":
            st["cycle_mean"] = self._cases(self.cm.to_numpy())
        return st

    def set_state(self, state: dict):
        self.phi.from_numpy(self._rows(np.asarray(state["lag_states"], dtype=np.float64)))
        self.trk.from_numpy(self._rows(np.asarray(state["tracker"], dtype=np.float64)))
        self.aux.from_numpy(self._rows(np.asarray(state["aux"], dtype=np.float64)))
        if self.mean_angle == "excluded":
            if "cycle_mean" not in state:
                raise ValueError("the plug-in state has no cycle_mean (saved with mean_angle 'included')")
            self.cm.from_numpy(self._rows(np.asarray(state["cycle_mean"], dtype=np.float64)))

    def set_mode_lag_states(self, lam, deck_motion):
        """Start every case from the steady lag states of a complex-exponential deck motion.

        lam : (C,) or scalar complex eigenvalue (1/s); deck_motion : (C, n_deck, 3) or (n_deck, 3) complex
        (h, p, alpha) amplitudes (m, m, rad) of the motion ``Re(x e^{lam t})`` the structure starts in (e.g.
        a flutter mode of :mod:`taichi_flutter.frequency.fullmode`): no lag-state transient."""
        C = self.n_cases
        lam = np.broadcast_to(np.asarray(lam, dtype=complex), (C,))
        x = np.broadcast_to(np.asarray(deck_motion, dtype=complex), (C, self.nk, 3))
        st = self.get_state()
        for c in range(C):
            st["lag_states"][c] = self.td.steady_lag_states(lam[c], x[c], self.speeds[c], self.B)
        self.set_state(st)

    def tracked_amplitude(self) -> np.ndarray:
        """(C, n_deck) amplitude estimate of the tracker (rad for torsion), even when the force uses a
        frozen amplitude."""
        return self._cases(self.trk.to_numpy())[:, :, 4]

    def tracked_mean(self) -> np.ndarray:
        """(C, n_deck) running-mean estimate of the tracked coordinate (midpoint of successive extrema)."""
        return self._cases(self.trk.to_numpy())[:, :, 5]

    def stiffness_mean(self) -> np.ndarray:
        """(C, n_deck) the mean the stiffness term is taken about: the last whole cycle's mean of the tracked
        coordinate with ``mean_angle="excluded"`` (rad for torsion), zero with ``"included"``."""
        if self.mean_angle != "excluded":
            return np.zeros((self.n_cases, self.nk))
        return self._cases(self.cm.to_numpy())[:, :, 2]

    def range_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """(C, n_deck) steps whose amplitude was below / above the RF levels (end level held)."""
        aux = self._cases(self.aux.to_numpy())
        return aux[:, :, _BELOW], aux[:, :, _ABOVE]

    def report(self) -> dict:
        below, above = self.range_counts()
        amp = self.tracked_amplitude()
        lo, hi = float(self.td.amplitudes[0]), float(self.td.amplitudes[-1])
        return {"rf": str(self.rf.source_path), "rho": self.rho, "B": self.B, "deck_nodes": len(self.nodes),
                "mean_angle": self.mean_angle,
                "lag_states_per_node": int(self.td.n_states), "amplitude_levels": [lo, hi],
                "added_mass_ratio_max": self.added_mass_ratio,
                "cases": [{"speed": float(self.speeds[c]),
                           "frozen_amplitude": None if self.frozen is None else float(self.frozen[c]),
                           "tracked_amplitude_max": float(amp[c].max()),
                           "steps_below_range_max": int(below[c].max()),
                           "steps_above_range_max": int(above[c].max())} for c in range(self.n_cases)]}

    def extrapolation_warnings(self) -> list[str]:
        """One line per case that held the top RF level (the FD table extrapolated beyond its range)."""
        _, above = self.range_counts()
        hi = np.rad2deg(self.td.amplitudes[-1]) if self.amp_motion == 2 else self.td.amplitudes[-1]
        unit = "deg" if self.amp_motion == 2 else "m"
        out = []
        for c in range(self.n_cases):
            n = int(above[c].max())
            if n:
                k = int(np.argmax(above[c]))
                out.append(f"case {c} (U = {self.speeds[c]:g} m/s): amplitude above the top RF level {hi:.4g} {unit} "
                           f"for {n} steps at deck node {int(self.model.node_ids[self.nodes[k]])}: the top level "
                           "was held (FD table extrapolated)")
        return out
