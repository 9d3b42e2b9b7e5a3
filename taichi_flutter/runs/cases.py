"""The typed case table of a batch: one frozen :class:`Case` per case, :class:`CaseTable` the tuple of cases
and the combination rule of ``taichi-flutter run`` (every wind speed x damping ratio x perturbation, speed
slowest). ``docs/run-layer.md``."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

PERTURBATION_KINDS = ("displacement", "velocity")
START_KINDS = ("perturbation", "lco")
"""``perturbation``: the initial state plus the case's perturbation (if any); ``lco``: the frequency-domain
LCO's flutter-branch motion (built by the study, which holds the frequency-domain solution)."""
TRANSLATIONS, ROTATIONS = ("ux", "uy", "uz"), ("rx", "ry", "rz")


@dataclass(frozen=True)
class Perturbation:
    """An initial perturbation along one mode.

    mode : a mode label (``V-S-1``) or a 1-based mode number, as text
    amplitude : SI (m or rad) at ``dof`` of node ``node_id``
    unit : ``"m"`` or ``"rad"``
    dof : the scaled DOF (ux..rz) or None (the mode's largest translation/rotation over the deck)
    node_id : the node (user id) of the scaling or None (where the mode's ``dof`` is largest on the deck)
    kind : ``displacement`` (u = a phi) or ``velocity`` (v = a omega phi)
    """

    mode: str
    amplitude: float
    unit: str
    dof: str | None = None
    node_id: int | None = None
    kind: str = "displacement"
    source: str = field(default="", compare=False, repr=False)
    """Where it was given (the ``--perturb`` text), for messages only."""

    def problem(self) -> str | None:
        """What is wrong with this perturbation (one phrase), or None."""
        if self.unit not in ("m", "rad"):
            return f"unit {self.unit!r}: use 'm' or 'rad'"
        if not math.isfinite(self.amplitude):
            return f"amplitude {self.amplitude!r} is not finite"
        if self.dof is not None and self.dof not in (TRANSLATIONS if self.unit == "m" else ROTATIONS):
            allowed = TRANSLATIONS if self.unit == "m" else ROTATIONS
            return f"dof={self.dof!r} does not match the amplitude unit {self.unit!r} (use one of {', '.join(allowed)})"
        if self.kind not in PERTURBATION_KINDS:
            return f"kind={self.kind!r}: use displacement or velocity"
        if not str(self.mode).strip():
            return "mode is empty: give a label (V-S-1) or a 1-based mode number"
        return None


@dataclass(frozen=True)
class Case:
    """One case of a batch.

    wind_speed : mean wind speed (m/s), None without wind
    damping_ratio : Rayleigh damping ratio at the batch's two damping modes; None when the Rayleigh
        coefficients are given directly (``rayleigh_alpha``, ``rayleigh_beta``); with them, the nominal
        ratio they were computed for (recorded, not used)
    rayleigh_alpha, rayleigh_beta : 1/s and s, or None (from ``damping_ratio``; 0 and 0 for an undamped
        case without damping modes)
    perturbation : :class:`Perturbation` or None (the initial state)
    start : one of :data:`START_KINDS`; start_amplitude: its amplitude (rad) where the start kind has one
    """

    wind_speed: float | None = None
    damping_ratio: float | None = 0.0
    rayleigh_alpha: float | None = None
    rayleigh_beta: float | None = None
    perturbation: Perturbation | None = None
    start: str = "perturbation"
    start_amplitude: float | None = None

    def problem(self) -> str | None:
        """What is wrong with this case (one phrase), or None."""
        if self.wind_speed is not None and not (math.isfinite(self.wind_speed) and self.wind_speed > 0):
            return f"wind_speed {self.wind_speed!r}: must be > 0 m/s"
        given = (self.rayleigh_alpha is not None, self.rayleigh_beta is not None)
        if given[0] != given[1]:
            return "give both rayleigh_alpha and rayleigh_beta, or neither"
        if self.damping_ratio is not None and not 0.0 <= self.damping_ratio < 1.0:
            return f"damping_ratio {self.damping_ratio!r} must be in [0, 1)"
        if given[0]:
            if not (min(self.rayleigh_alpha, self.rayleigh_beta) >= 0 and
                    math.isfinite(self.rayleigh_alpha + self.rayleigh_beta)):
                return f"rayleigh ({self.rayleigh_alpha!r}, {self.rayleigh_beta!r}): must be non-negative"
        elif self.damping_ratio is None:
            return "no damping: give damping_ratio or rayleigh_alpha and rayleigh_beta"
        if self.start not in START_KINDS:
            return f"start {self.start!r}: use {' or '.join(START_KINDS)}"
        if self.perturbation is not None:
            return self.perturbation.problem()
        return None


@dataclass(frozen=True)
class CaseTable:
    """The cases of one batch, in their order (the ``case`` index of the results file)."""

    cases: tuple[Case, ...]

    def __len__(self) -> int:
        return len(self.cases)

    def __iter__(self):
        return iter(self.cases)

    def __getitem__(self, i):
        return self.cases[i]

    @classmethod
    def combine(cls, speeds: Sequence[float | None] = (None,), dampings: Sequence[float | None] = (0.0,),
                perturbations: Sequence[Perturbation | None] = (None,), rayleigh: tuple | None = None,
                copies: int = 1) -> "CaseTable":
        """Every combination of ``speeds`` x ``dampings`` x ``perturbations``, speed slowest (the rule of
        ``taichi-flutter run``); ``rayleigh=(alpha, beta)`` instead of damping ratios gives every case those
        coefficients; ``copies`` repeats the whole table (``run --cases N`` of a single combination)."""
        if rayleigh is not None:
            damp = [dict(damping_ratio=None, rayleigh_alpha=float(rayleigh[0]), rayleigh_beta=float(rayleigh[1]))]
        else:
            damp = [dict(damping_ratio=None if d is None else float(d)) for d in dampings]
        cases = tuple(Case(wind_speed=None if u is None else float(u), perturbation=p, **d)
                      for u, d, p in itertools.product(speeds, damp, perturbations))
        return cls(cases * int(copies))

    def speeds(self) -> list:
        """The distinct wind speeds (m/s; None: no wind) in case order."""
        return _distinct(c.wind_speed for c in self.cases)

    def has_wind(self) -> bool:
        return any(c.wind_speed is not None for c in self.cases)


def _distinct(values: Iterable) -> list:
    out = []
    for v in values:
        if v not in out:
            out.append(v)
    return out
