"""Errors for bad model input, always naming the file, the entry and the offending value."""

from __future__ import annotations

import math


class ModelError(ValueError):
    """Invalid model input. The message names the file, the entry (e.g. ``beams[12] (id 13).section``)
    and the value."""

    def __init__(self, source: str, entry: str, message: str):
        self.source = source
        self.entry = entry
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{entry}: {message}")


class Checker:
    """Small helper bound to one source file, so every check reports the same file name."""

    def __init__(self, source: str):
        self.source = source or "<model>"

    def fail(self, entry: str, message: str):
        raise ModelError(self.source, entry, message)

    def require(self, table: dict, key: str, entry: str):
        if not isinstance(table, dict):
            self.fail(entry, f"expected a table, got {table!r}")
        if key not in table:
            self.fail(entry, f"missing required field {key!r}")
        return table[key]

    def number(self, value, entry: str, *, positive: bool = False, nonnegative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(entry, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            self.fail(entry, f"value {value!r} is not finite")
        if positive and not value > 0.0:
            self.fail(entry, f"must be positive, got {value!r}")
        if nonnegative and value < 0.0:
            self.fail(entry, f"must be non-negative, got {value!r}")
        return value

    def vector(self, value, entry: str, length: int) -> list[float]:
        if not isinstance(value, (list, tuple)) or len(value) != length:
            self.fail(entry, f"expected a list of {length} numbers, got {value!r}")
        return [self.number(v, f"{entry}[{i}]") for i, v in enumerate(value)]

    def integer(self, value, entry: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(entry, f"expected an integer id, got {value!r}")
        return int(value)

    def unknown_keys(self, table: dict, allowed: set, entry: str):
        extra = sorted(set(table) - allowed)
        if extra:
            self.fail(entry, f"unknown field(s) {', '.join(map(repr, extra))}; allowed: {', '.join(sorted(allowed))}")


def check_dynamic_mass(model) -> None:
    """ModelError unless every node that can translate carries translational mass (from its elements, its
    own ``nodal_mass``, or, for a rigid-link slave, its master's group): a time integration divides by it.
    Statics need no mass, so this is checked by the dynamic commands, not when a model is read."""
    import numpy as np

    m = np.asarray(model.nodal_mass[:, :3], dtype=float).min(axis=1).copy()
    for nodes, mpl, L in ((model.beams.nodes, model.beam_properties()["mass_per_length"], model.beam_lengths()),
                          (model.trusses.nodes, model.trusses.mass_per_length, model.truss_lengths())):
        if len(L):
            half = 0.5 * np.asarray(mpl, dtype=float) * L
            np.add.at(m, nodes[:, 0], half)
            np.add.at(m, nodes[:, 1], half)
    links = model.rigid_links
    if len(links):  # a link group moves together: its mass is the sum over master and slaves
        group = np.arange(model.n_nodes)
        group[links.slave] = links.master
        total = np.zeros(model.n_nodes)
        np.add.at(total, group, m)
        m = total[group]
    free = ~model.fixed[:, :3].all(axis=1)
    bad = np.flatnonzero(free & ~(m > 0))
    if len(bad):
        node = int(model.node_ids[bad[0]])
        raise ModelError(model.source or model.name, f"node {node}",
                         f"no mass ({len(bad)} free nodes without mass): a dynamic analysis needs mass at every "
                         "free node; give the materials a density, the sections a mass_per_length or the node "
                         "a nodal mass")
