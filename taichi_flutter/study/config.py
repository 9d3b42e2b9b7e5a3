"""Settings of a post-flutter study (the paper's Table 7 cases on one model), checked once."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from taichi_flutter.fem.geometry import Geometry

#: the paper's time-domain geometry modes (Table 7 cases 3-6)
PAPER_GEOMETRIES = (Geometry.STRESS_STIFFENING.value, Geometry.LARGE_DEFORMATION.value)
#: measured explicit-solver rate on this project's 2-core machine (node-case-steps/s: paper_1650m,
#: 30,000 case-steps/s at 16 cases x 1,369 nodes, with 112 lag states per deck node); for the estimate
ESTIMATED_NODE_CASE_STEPS_PER_S = 3.0e7
#: compile time of one explicit configuration (s), cold cache, for the estimate
ESTIMATED_COMPILE_S = 90.0
#: cost of a step relative to stress stiffening, for the estimate and the study's batch order (the
#: study's loops, paper_1650m, one thread: large deformation 1.40-1.43x on an AMD EPYC, 1.12-1.13x on an
#: Intel Xeon; docs/results.md, Run time)
ESTIMATED_GEOMETRY_COST = {Geometry.LINEAR.value: 1.0, Geometry.STRESS_STIFFENING.value: 1.0,
                           Geometry.LARGE_DEFORMATION.value: 1.3}


@dataclass
class StudyConfig:
    """What a study runs.

    model_path, aero_path : model (TOML) and aerodynamic data (RF .toml, or FD .csv fitted on the fly)
    speeds : (n,) wind speeds (m/s)
    dampings : structural damping ratios of the Rayleigh modes (paper: 0 and 0.003)
    geometries : time-domain geometry modes (paper: stress-stiffening and large-deformation)
    rayleigh_modes : the two modes of Eqs. 14-15
    branch : flutter branch (mode label)
    duration : simulated time per case (s)
    perturbation_deg : initial torsional amplitude (deg, largest over the deck) in the branch's mode
    start : "lco" (default): a speed with a stable frequency-domain LCO starts in that LCO's flutter-branch
        motion at ``start_factor`` x its amplitude, with steady lag states (time.flutter_start), the others
        from the perturbation; "perturbation": every speed from the perturbation (the paper's way: the
        growth near U_c takes thousands of seconds)
    start_factor : scale of the LCO start (1: at the frequency-domain LCO)
    damped_speeds : wind speeds of the damped batches (default: ``speeds``)
    amplitudes_deg : amplitude grid of the frequency-domain nonlinear scan (deg)
    deck_rate, mid_rate : least sampling rates (Hz) of the deck-wide and of the mid-span recorder (raised to
        12 and 50 samples per cycle of the branch's structural frequency)
    work_speed : wind speed whose aerodynamic work per harmonic is computed (default: the highest)
    reuse : take a batch from its results file in the output directory when that file was run with the
        same run spec (re-analysis), or resume it from its checkpoint (a study interrupted inside a batch)
    checkpoint_every : simulated seconds between a batch's checkpoints (``results_*.ckpt.h5``)
    rf_mean_angle : the batches' ``wind.mean_angle`` (None: the RF stiffness term acts on the mean twist too)
    rayleigh_stiffness : the damped batches' ``rayleigh_stiffness`` (None: the current tangent in large
        deformation); both modelling options of the sensitivity study (docs/run-spec.md)
    """

    model_path: str
    aero_path: str
    speeds: np.ndarray
    dampings: tuple = (0.0, 0.003)
    geometries: tuple = PAPER_GEOMETRIES
    rayleigh_modes: tuple = ("V-S-1", "T-S-1")
    branch: str = "T-S-1"
    duration: float = 600.0
    perturbation_deg: float = 0.5
    start: str = "lco"
    start_factor: float = 1.0
    damped_speeds: np.ndarray | None = None
    amplitudes_deg: np.ndarray = field(default_factory=lambda: np.arange(1.0, 14.5, 1.0))
    deck_rate: float = 5.0
    mid_rate: float = 50.0
    rho: float = 1.225
    n_modes: int = 30
    work_speed: float | None = None
    quick: bool = False
    reuse: bool = False
    checkpoint_every: float = 60.0
    rf_mean_angle: str | None = None
    rayleigh_stiffness: str | None = None

    def __post_init__(self):
        self.speeds = np.atleast_1d(np.asarray(self.speeds, dtype=float))
        self.amplitudes_deg = np.atleast_1d(np.asarray(self.amplitudes_deg, dtype=float))
        if self.speeds.size == 0 or np.any(self.speeds <= 0) or np.any(np.diff(self.speeds) <= 0):
            raise ValueError(f"speeds must be positive and ascending, got {self.speeds.tolist()}")
        for g in self.geometries:
            Geometry.of(g)
        if any(not (0.0 <= d < 0.2) for d in self.dampings):
            raise ValueError(f"damping ratios must be in [0, 0.2), got {list(self.dampings)}")
        if not self.duration > 0:
            raise ValueError(f"duration {self.duration!r} must be > 0 s")
        if self.damped_speeds is not None:
            self.damped_speeds = np.atleast_1d(np.asarray(self.damped_speeds, dtype=float))
            if (self.damped_speeds.size == 0 or np.any(self.damped_speeds <= 0)
                    or np.any(np.diff(self.damped_speeds) <= 0)):
                raise ValueError(f"damped speeds must be positive and ascending, got {self.damped_speeds.tolist()}")
        if self.start not in ("lco", "perturbation"):
            raise ValueError(f"start {self.start!r}: use 'lco' or 'perturbation'")
        if not 0.0 < self.start_factor <= 2.0:
            raise ValueError(f"start factor {self.start_factor!r} must be in (0, 2]")
        if not self.perturbation_deg > 0:
            raise ValueError(f"perturbation {self.perturbation_deg!r} deg must be > 0")
        if len(self.rayleigh_modes) != 2:
            raise ValueError(f"give two Rayleigh modes, got {self.rayleigh_modes!r}")
        if np.any(self.amplitudes_deg <= 0) or np.any(np.diff(self.amplitudes_deg) <= 0):
            raise ValueError("amplitudes must be positive and ascending")
        if not self.checkpoint_every > 0:
            raise ValueError(f"checkpoint interval {self.checkpoint_every!r} s must be > 0")
        from taichi_flutter.aero.timedomain import MEAN_ANGLE
        from taichi_flutter.fem.damping import RAYLEIGH_STIFFNESS

        if self.rf_mean_angle not in (None,) + MEAN_ANGLE:
            raise ValueError(f"rf_mean_angle {self.rf_mean_angle!r}: use {' or '.join(MEAN_ANGLE)}")
        if self.rayleigh_stiffness not in (None,) + RAYLEIGH_STIFFNESS:
            raise ValueError(f"rayleigh_stiffness {self.rayleigh_stiffness!r}: use {' or '.join(RAYLEIGH_STIFFNESS)}")
        if self.work_speed is None:
            self.work_speed = float(self.speeds[-1])

    def speeds_at(self, damping: float) -> np.ndarray:
        """Wind speeds of the batch at structural ``damping``."""
        return self.speeds if damping == 0 or self.damped_speeds is None else self.damped_speeds

    @property
    def n_cases(self) -> int:
        """Time-domain cases per geometry (every damping batch's speeds)."""
        return sum(len(self.speeds_at(xi)) for xi in self.dampings)

    def estimated_seconds(self, n_nodes: int, dt_undamped: float, dt_damped: float) -> float:
        """Expected wall time of the time-domain part (s) on this project's 2-core machine: one batch per
        geometry and damping ratio, the damped ones at their smaller step."""
        return sum(self.batch_seconds(n_nodes, dt_damped if xi > 0 else dt_undamped, xi, g)
                   for g in self.geometries for xi in self.dampings)

    def batch_seconds(self, n_nodes: int, dt: float, damping: float, geometry: str) -> float:
        """Expected wall time of one batch (s): compile + steps."""
        return self.loop_seconds(n_nodes, dt, damping, geometry) + ESTIMATED_COMPILE_S

    def loop_seconds(self, n_nodes: int, dt: float, damping: float, geometry: str) -> float:
        """Expected wall time of one batch's time loop (s) at step ``dt``."""
        return (self.duration / dt * len(self.speeds_at(damping)) * n_nodes * ESTIMATED_GEOMETRY_COST[geometry]
                / ESTIMATED_NODE_CASE_STEPS_PER_S)

    def to_json(self) -> dict:
        return {"model": str(self.model_path), "aero": str(self.aero_path), "speeds": self.speeds.tolist(),
                "dampings": list(self.dampings), "geometries": list(self.geometries),
                "rayleigh_modes": list(self.rayleigh_modes), "branch": self.branch, "duration_s": self.duration,
                "perturbation_deg": self.perturbation_deg, "start": self.start, "start_factor": self.start_factor,
                "damped_speeds": None if self.damped_speeds is None else self.damped_speeds.tolist(),
                "amplitudes_deg": self.amplitudes_deg.tolist(),
                "deck_rate_hz": self.deck_rate, "mid_rate_hz": self.mid_rate, "rho": self.rho,
                "work_speed": self.work_speed, "quick": self.quick, "reuse": self.reuse,
                "rf_mean_angle": self.rf_mean_angle, "rayleigh_stiffness": self.rayleigh_stiffness,
                "checkpoint_every_s": self.checkpoint_every}


def config_differences(stored: dict, config: StudyConfig) -> list[str]:
    """Keys whose stored value (a ``to_json()`` dictionary) differs from ``config``; ``reuse`` is how a
    study ran, not what it ran, and is not compared."""
    want = config.to_json()
    diff = []
    for k in sorted(set(want) | set(stored)):
        if k == "reuse":
            continue
        a, b = stored.get(k), want.get(k)
        if isinstance(a, list) and isinstance(b, list) and len(a) == len(b) and all(
                isinstance(v, (int, float)) for v in a + b):
            same = np.allclose(a, b, rtol=0, atol=1e-9)
        elif isinstance(a, (int, float)) and isinstance(b, (int, float)):
            same = abs(a - b) <= 1e-9 * max(1.0, abs(b))
        else:
            same = a == b
        if not same:
            diff.append(f"{k}: stored {a!r}, wanted {b!r}")
    return diff
