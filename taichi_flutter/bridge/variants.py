"""Modelling variants of a built suspension bridge, for sensitivity studies
(``experiments/geometric_nonlinearity_sensitivity.py``): each returns a new :class:`~taichi_flutter.model.Model`
that differs from the given one in one modelling choice only.

* :func:`hanger_elements` -- the truss elements that are hangers: those with a node in the builder's
  ``hanger_anchors`` group (the cable-side node is a cable node, the other the deck's anchor point);
* :func:`with_hanger_tension_only` -- hangers tension-only (the builder's choice) or tension-compression
  (a hanger that shortens below its unstressed length pushes, with the same axial stiffness EA/L_u).

The dead-load equilibrium the builder saved stays an equilibrium of the variant: every hanger is in
tension there, where both laws give the same force and tangent.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from taichi_flutter.errors import UserError


def hanger_elements(model) -> np.ndarray:
    """Indices of the truss elements with a node in the model's ``hanger_anchors`` group (UserError when
    the model has no such group: it was not made by the bridge builder)."""
    if "hanger_anchors" not in model.groups:
        raise UserError(f"{model.source or model.name}: groups.hanger_anchors: missing (the bridge builder's "
                        f"group of hanger anchor points); cannot tell the hangers from the cables")
    anchors = np.asarray(model.groups["hanger_anchors"], dtype=int)
    nodes = np.asarray(model.trusses.nodes)
    return np.flatnonzero(np.isin(nodes, anchors).any(axis=1))


def with_hanger_tension_only(model, tension_only: bool):
    """``model`` with every hanger tension-only (``True``) or tension-compression (``False``); cables and
    everything else unchanged."""
    hangers = hanger_elements(model)
    flags = np.array(model.trusses.tension_only, dtype=bool, copy=True)
    flags[hangers] = bool(tension_only)
    return replace(model, trusses=replace(model.trusses, tension_only=flags),
                   name=model.name if tension_only else f"{model.name}_hangers_tension_compression", source="")
