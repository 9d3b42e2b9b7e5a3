"""What a batch records, and the one rule each for the deck's mid-span node and the default recorders.

A :class:`RecorderSpec` names nodes (a node group, ``mid``, ``all`` or user ids joined by ``+``), DOFs and a
sampling interval (seconds or steps); :func:`make_recorder` turns it into the solvers' recorder once the
time step is known (both integrators record through :class:`taichi_flutter.time.explicit.Recorder`'s
channels)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from taichi_flutter.errors import UserError

DOFS = ("ux", "uy", "uz", "rx", "ry", "rz", "vx", "vy", "vz", "wx", "wy", "wz",
        "lift", "drag", "moment", "hdot", "pdot", "alphadot")
"""Recordable DOFs: displacements (translation, rotation vector), velocities (translational, angular) and, at
the deck nodes of a run with wind, the step channels of the explicit solver (the self-excited force it applied
and the mid-step velocity of the last step: :class:`taichi_flutter.time.explicit.Recorder`; a recorder with
them also turns the solver's energy account on, sampled at its rate)."""
STEP_DOFS = ("lift", "drag", "moment", "hdot", "pdot", "alphadot")
"""The step channels of :data:`DOFS`."""
ALL_DISPLACEMENTS = ("ux", "uy", "uz", "rx", "ry", "rz")


@dataclass(frozen=True)
class RecorderSpec:
    """nodes : group name | ``mid`` | ``all`` | user ids joined by ``+``; dofs : names of :data:`DOFS`;
    every : seconds (float) or steps (int); name : the results file's group name; source : where it was
    given (an option's text or a spec file's field), for messages only."""

    nodes: str
    dofs: tuple
    every: float | int
    name: str
    source: str = field(default="", compare=False, repr=False)

    def problem(self) -> str | None:
        bad = [d for d in self.dofs if d not in DOFS]
        if bad or not self.dofs:
            return f"unknown dof {bad[0] if bad else ''!r} (use {'+'.join(DOFS)})"
        if isinstance(self.every, bool) or not isinstance(self.every, (int, float)) or not self.every > 0:
            return f"every={self.every!r}: give seconds (0.02s) or a whole number of steps (> 0)"
        if not self.nodes:
            return "nodes is empty"
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", self.name or ""):
            return f"name {self.name!r}: letters, digits, '_', '.', '-' only"
        return None


def mid_span_node(model, deck) -> int:
    """The deck node nearest mid-span: ``metadata.bridge.mid_span_x`` where the model has it, else the
    middle of the deck's x range (the rule of the mode labels, :mod:`taichi_flutter.analysis.mode_labels`)."""
    meta = (model.metadata or {}).get("bridge", {}) if isinstance(model.metadata, dict) else {}
    x = model.coords[deck, 0]
    mid = 0.5 * (x.min() + x.max())
    xm = float(meta.get("mid_span_x", mid)) if isinstance(meta, dict) else mid
    return int(deck[np.argmin(np.abs(x - xm))])


def deck_nodes(model):
    """Node indices of the ``deck`` group, or None."""
    return np.asarray(model.groups["deck"], dtype=np.int64) if "deck" in model.groups else None


def default_recorders(model) -> list[RecorderSpec]:
    """The deck mid-span node, all displacements every 0.02 s, and the deck uy+uz+rx every 0.5 s; a model
    without a ``deck`` group: every node's displacements every 0.1 s."""
    if "deck" in model.groups:
        return [RecorderSpec("mid", ALL_DISPLACEMENTS, 0.02, "mid", "default recorder"),
                RecorderSpec("deck", ("uy", "uz", "rx"), 0.5, "deck", "default recorder")]
    return [RecorderSpec("all", ALL_DISPLACEMENTS, 0.1, "all", "default recorder")]


def recorder_nodes(spec: RecorderSpec, model, where: str) -> list:
    """Node indices of a recorder spec (UserError naming ``where``)."""
    deck = deck_nodes(model)
    if spec.nodes == "mid":
        if deck is None:
            raise UserError(f"{where}: nodes=mid needs a 'deck' node group")
        return [mid_span_node(model, deck)]
    if spec.nodes == "all":
        return list(range(model.n_nodes))
    if spec.nodes in model.groups:
        return list(model.groups[spec.nodes])
    ids = {int(n): i for i, n in enumerate(model.node_ids)}
    try:
        wanted = [int(v) for v in spec.nodes.split("+")]
    except ValueError:
        groups = ", ".join(model.groups) or "none"
        raise UserError(f"{where}: nodes={spec.nodes!r} is no group (groups: {groups}), 'mid', 'all' or node ids "
                        f"joined by '+'") from None
    missing = [n for n in wanted if n not in ids]
    if missing:
        raise UserError(f"{where}: no node with id {missing[0]}")
    return [ids[n] for n in wanted]


def make_recorder(spec: RecorderSpec, model, dt: float, master_of, where: str, wind_nodes=None):
    """The solvers' recorder of ``spec`` at time step ``dt`` (an interval in seconds rounds to whole steps);
    ``wind_nodes``: the nodes with self-excited forces (None: no wind), where the step channels exist."""
    from taichi_flutter.time.explicit import Recorder

    nodes = recorder_nodes(spec, model, where)
    step = [d for d in spec.dofs if d in STEP_DOFS]
    if step:
        if wind_nodes is None:
            raise UserError(f"{where}: {'+'.join(step)} (the applied self-excited forces) need a run with wind "
                            "(--rf and --speeds) in the explicit solver")
        off = [int(model.node_ids[n]) for n in nodes if n not in set(int(k) for k in wind_nodes)]
        if off:
            raise UserError(f"{where}: {'+'.join(step)} exist at the deck nodes only (node {off[0]} has no "
                            "self-excited force): use nodes=deck or nodes=mid")
    every = spec.every if isinstance(spec.every, int) else max(1, int(round(spec.every / dt)))
    vel = [d for d in spec.dofs if d[0] in "vw" and d not in STEP_DOFS]
    if vel:
        slaves = [int(model.node_ids[n]) for n in nodes if master_of[n] >= 0]
        if slaves:
            raise UserError(f"{where}: velocities ({'+'.join(vel)}) of rigid-link slave nodes are not recorded "
                            f"(node {slaves[0]}): record its master")
    return Recorder(nodes, spec.dofs, every, spec.name)


def check_history_fits(guard, recorders, n_cases: int, n_steps: int, out, spec) -> None:
    """Refuse (UserError, before compiling) recorder histories of ``n_cases`` x ``n_steps`` that do not fit in
    memory or whose results file ``out`` does not fit on its disk (:class:`taichi_flutter.io.output_guard.RunGuard`)."""
    history = sum(r.nbytes(n_cases, n_steps) for r in recorders)
    reduce = (f"record fewer nodes or dofs ({spec.where('recorders')}: nodes=...,dofs=...), a larger every=, or a "
              f"shorter duration ({spec.where('duration')})")
    guard.check_memory(history, "recorder histories", reduce)
    guard.check_disk(out, history, "the results file", reduce)
