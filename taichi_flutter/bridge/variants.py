"""Modelling variants of a built suspension bridge, for sensitivity studies
(``experiments/geometric_nonlinearity_sensitivity.py``): each returns a new :class:`~taichi_flutter.model.Model`
that differs from the given one in one modelling choice only.

* :func:`hanger_elements` -- the truss elements that are hangers: those with a node in the builder's
  ``hanger_anchors`` group (the cable-side node is a cable node, the other the deck's anchor point);
* :func:`with_hanger_tension_only` -- hangers tension-only (the builder's choice) or tension-compression
  (a hanger that shortens below its unstressed length pushes, with the same axial stiffness EA/L_u);
* :func:`with_cluster_bending_inertia` -- the rotational inertia about the other two axes that another model's
  rigid clusters carry (the bridge builder's ``deck.polar_mass_at = "anchors"``: masses at the anchors'
  +-y offsets add yaw and pitch inertia about the spine), added at the same master nodes.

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


def cluster_inertia(model) -> np.ndarray:
    """(N, 3) rotational inertia (kg m^2) about the axes x, y, z through each rigid-link master node that its
    slaves' nodal masses carry, as a diagonal: ``sum_s m_s (|r|^2 - r_k^2)``, ``r`` the slave's offset from
    the master in the reference coordinates (the slaves' own rotational inertia and the products of
    inertia are not in it; they are zero for the builder's anchors, which lie symmetric in y)."""
    master, slave = np.asarray(model.rigid_links.master, int), np.asarray(model.rigid_links.slave, int)
    r = model.coords[slave] - model.coords[master]
    out = np.zeros((model.n_nodes, 3))
    np.add.at(out, master, model.nodal_mass[slave, :1] * (np.sum(r * r, axis=1, keepdims=True) - r * r))
    return out


def with_cluster_bending_inertia(model, donor):
    """``model`` with, at every rigid-link master of ``donor``, the inertia about y and z that ``donor``'s
    slave masses carry there (:func:`cluster_inertia`) added to its nodal masses; x (the polar inertia) and
    everything else unchanged. Built to test whether the yaw inertia of the anchors' masses is what makes
    ``polar_mass_at = "anchors"`` differ from ``"spine"`` in large deformation (docs/results.md): the two
    models must be the same layout (node coordinates within 1 um: the form finding of two mass
    distributions converges to ~1e-8 m apart; a UserError names the first node that differs)."""
    if model.n_nodes != donor.n_nodes or not np.allclose(model.coords, donor.coords, rtol=0.0, atol=1e-6):
        bad = 0 if model.n_nodes != donor.n_nodes else int(np.flatnonzero(
            np.abs(model.coords - donor.coords).max(axis=1) > 1e-6)[0])
        raise UserError(f"{donor.source or donor.name}: not the layout of {model.source or model.name} "
                        f"({model.n_nodes} vs {donor.n_nodes} nodes; first differing node index {bad})")
    added = cluster_inertia(donor)
    added[:, 0] = 0.0
    nodal = np.array(model.nodal_mass, dtype=float, copy=True)
    nodal[:, 4:] += added[:, 1:]
    return replace(model, nodal_mass=nodal, name=f"{model.name}_cluster_bending_inertia", source="")
