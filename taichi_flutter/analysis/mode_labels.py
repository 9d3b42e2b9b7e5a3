"""Mode labels as in the paper's Table 1: ``V-S-1``, ``T-A-1``, ``L-S-1``, ``LF-1``, and ``C-...`` for
cable-dominated modes (docs/bridge-builder.md, "Mode labels").

Classification of each mode, from its shape in all nodal DOFs and the model's lumped masses:

1. Kinetic-energy weights of the deck group (``groups.deck``): ``E_L = sum m uy^2`` (lateral),
   ``E_V = sum m uz^2`` (vertical), ``E_T = sum I_xx rx^2`` (torsion, the deck's polar mass moment),
   ``E_LF = sum m ux^2`` (longitudinal); and the whole model's ``E_tot = phi^T M phi`` (all nodes).
2. Deck-dominated (``(E_L + E_V + E_T + E_LF) / E_tot >= DECK_SHARE_MIN``): the family is the largest of
   the four: L, V, T or LF.
3. Symmetry about mid-span (``metadata.bridge.mid_span_x``, else the middle of the deck's x range): the
   family's component ``c(x)`` (uy, uz or rx) is correlated with its mirror ``c(2 x_mid - x)``:
   ``rho = sum w c c_mirror / sum w c^2``; S if ``rho > 0``, A otherwise. (uy, uz and the torsion rx are all
   even functions of x for a mode symmetric about the mid-span plane.) LF modes (rigid longitudinal deck
   motion, antisymmetric by nature) are labelled ``LF-k`` without S/A.
4. Order: the k-th mode of its family and symmetry in ascending frequency (``V-S-1``, ``V-S-2``, ...).
5. Otherwise, if the cable groups (``metadata.bridge.cable_groups``, else groups named ``cable*``) carry at
   least ``CABLE_SHARE_MIN`` of the energy: ``C-V-...`` (in-plane: uz and ux) or ``C-L-...`` (lateral), with
   S/A from the same mirror correlation over the cable nodes when ``|rho| >= 0.5`` (e.g. a mode of one side
   span only has none: ``C-V-1``). Anything else (tower modes): ``None``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DECK_SHARE_MIN = 0.2
CABLE_SHARE_MIN = 0.5
SYMMETRY_MIN_CABLE = 0.5

_FAMILY_DOF = {"L": 1, "V": 2, "T": 3, "LF": 0}


@dataclass
class ModeClass:
    """Classification details of one mode (what the label is made of)."""

    label: str | None
    family: str | None         # L, V, T, LF, C-V, C-L or None
    symmetry: str | None       # S, A or None
    order: int | None
    deck_share: float          # deck kinetic-energy share of the mode
    cable_share: float
    deck_energy: dict          # L, V, T, LF fractions of the deck energy
    correlation: float         # mirror correlation rho of the family component


def _mirror_correlation(x, c, w, x_mid):
    """rho = sum w c c(2 x_mid - x) / sum w c^2 (the mirror sampled by linear interpolation; zero outside)."""
    order = np.argsort(x)
    xs, cs = x[order], c[order]
    xm = 2.0 * x_mid - x
    cm = np.interp(xm, xs, cs, left=0.0, right=0.0)
    outside = (xm < xs[0] - 1e-9) | (xm > xs[-1] + 1e-9)
    cm[outside] = 0.0
    den = float(np.sum(w * c * c))
    return float(np.sum(w * c * cm) / den) if den > 0 else 0.0


def _masses(model):
    from taichi_flutter.fem.mass import lumped_mass

    lm = lumped_mass(model)
    return lm.translational, lm.rotational


def _deck_masses(model, mt, mr, deck):
    """(vertical mass, polar inertia about x) per deck node, with the masses of its rigid-link slaves (hanger
    anchor points) condensed onto it: a slave mass m at offset (dy, dz) adds m to the first and
    m (dy^2 + dz^2) to the second (a deck whose mass sits at the anchor points, ``deck.polar_mass_at =
    "anchors"``, is classified as the same deck with its mass on the spine)."""
    m_d, I_d = mt[deck, 2].copy(), mr[deck, 0, 0].copy()
    pos = {int(n): k for k, n in enumerate(deck)}
    rl = model.rigid_links
    for master, slave in zip(np.asarray(rl.master), np.asarray(rl.slave)):
        k = pos.get(int(master))
        if k is None:
            continue
        dy, dz = model.coords[slave, 1:] - model.coords[master, 1:]
        m_d[k] += mt[slave, 2]
        I_d[k] += mt[slave, 2] * (dy**2 + dz**2) + mr[slave, 0, 0]
    return m_d, I_d


def classify_modes(model, modal_result, deck_group: str = "deck") -> list[ModeClass]:
    """Classify every mode of ``modal_result`` (a :class:`~taichi_flutter.fem.modal.ModalResult`)."""
    shapes = np.asarray(modal_result.shapes)
    n_modes = shapes.shape[0]
    if deck_group not in model.groups or len(model.groups[deck_group]) < 2:
        return [ModeClass(None, None, None, None, 0.0, 0.0, {}, 0.0) for _ in range(n_modes)]
    mt, mr = _masses(model)
    deck = np.asarray(model.groups[deck_group])
    meta = (model.metadata or {}).get("bridge", {}) if isinstance(model.metadata, dict) else {}
    x = model.coords[:, 0]
    xd = x[deck]
    x_mid = float(meta.get("mid_span_x", 0.5 * (xd.min() + xd.max())))
    cable_names = meta.get("cable_groups") or [g for g in model.groups if g.startswith("cable")]
    cable_nodes = np.unique(np.concatenate([np.asarray(model.groups[g]) for g in cable_names if g in model.groups]
                                           or [np.zeros(0, dtype=int)])).astype(int)
    m_d, I_d = _deck_masses(model, mt, mr, deck)
    out = []
    counters: dict = {}
    for k in range(n_modes):
        phi = shapes[k]
        e_node = np.einsum("ni,ni->n", mt, phi[:, :3] ** 2) + np.einsum("ni,nij,nj->n", phi[:, 3:], mr, phi[:, 3:])
        E_tot = float(e_node.sum())
        E = {"L": float(np.sum(m_d * phi[deck, 1] ** 2)), "V": float(np.sum(m_d * phi[deck, 2] ** 2)),
             "T": float(np.sum(I_d * phi[deck, 3] ** 2)), "LF": float(np.sum(m_d * phi[deck, 0] ** 2))}
        E_deck = sum(E.values())
        deck_share = E_deck / E_tot if E_tot > 0 else 0.0
        cable_share = float(e_node[cable_nodes].sum() / E_tot) if (E_tot > 0 and len(cable_nodes)) else 0.0
        fr = {f: (v / E_deck if E_deck > 0 else 0.0) for f, v in E.items()}
        family = sym = None
        rho = 0.0
        if deck_share >= DECK_SHARE_MIN:
            family = max(E, key=E.get)
            if family != "LF":
                dof = _FAMILY_DOF[family]
                w = I_d if family == "T" else m_d
                rho = _mirror_correlation(xd, phi[deck, dof], w, x_mid)
                sym = "S" if rho > 0 else "A"
        elif cable_share >= CABLE_SHARE_MIN:
            mc = mt[cable_nodes]
            ev = float(np.sum(mc[:, 2] * phi[cable_nodes, 2] ** 2 + mc[:, 0] * phi[cable_nodes, 0] ** 2))
            el = float(np.sum(mc[:, 1] * phi[cable_nodes, 1] ** 2))
            family = "C-V" if ev >= el else "C-L"
            dof = 2 if family == "C-V" else 1
            num = den = 0.0
            for g in cable_names:
                if g not in model.groups:
                    continue
                nodes = np.asarray(model.groups[g])
                c = phi[nodes, dof]
                w = mt[nodes, dof]
                d = float(np.sum(w * c * c))
                if d > 0:
                    num += _mirror_correlation(x[nodes], c, w, x_mid) * d
                    den += d
            rho = num / den if den > 0 else 0.0
            if abs(rho) >= SYMMETRY_MIN_CABLE:
                sym = "S" if rho > 0 else "A"
        if family is None:
            out.append(ModeClass(None, None, None, None, deck_share, cable_share, fr, rho))
            continue
        key = (family, sym)
        counters[key] = counters.get(key, 0) + 1
        label = "-".join([family] + ([sym] if sym else []) + [str(counters[key])])
        out.append(ModeClass(label, family, sym, counters[key], deck_share, cable_share, fr, rho))
    return out


def label_modes(model, modal_result) -> list[str | None]:
    """Table-1 labels (``V-S-1``, ``T-A-1``, ``L-S-1``, ``LF-1``, ``C-V-S-1``, or None) of every mode."""
    return [c.label for c in classify_modes(model, modal_result)]


def find_mode(labels: list, label: str) -> int | None:
    """0-based index of the first mode with ``label`` (None if absent)."""
    try:
        return labels.index(label)
    except ValueError:
        return None
