"""Topology and design geometry of a suspension bridge (:class:`BridgeLayout`) from its parameters, and
the validated :class:`~taichi_flutter.model.model.Model` of a layout (:func:`layout_to_model`).

Layout (global axes of :mod:`taichi_flutter.conventions`): x along the bridge with the origin at mid-main-span,
y across, z up. Towers at ``x = -main/2`` and ``x = +main/2``; anchorages at ``-main/2 - side[0]`` and
``main/2 + side[1]``. The girder is a spine beam on the deck centreline (y = 0) at its design elevation;
hanger anchor points (rigid-link slaves of the spine nodes) sit under each cable at ``anchor_offset_z``
above the spine; hangers are vertical; every cable lies in the vertical plane ``y = cable y``; saddle
nodes are rigid-link slaves of the tower-leg tops (or the leg-top node itself, ``saddle = "shared"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_flutter.bridge.params import BridgeParams
from taichi_flutter.model.model_builder import ModelBuilder

# ------------------------------------------------------------------------------------------------------
# layout: nodes and elements at the design geometry
# ------------------------------------------------------------------------------------------------------
@dataclass
class BridgeLayout:
    """Topology and design geometry (plain arrays) of a suspension bridge; the form finder fills in the
    prestress. Node ``kind``: 'deck', 'anchor' (hanger anchor point), 'cable', 'saddle', 'anchorage',
    'tower'. Truss ``kind``: 'cable' or 'hanger'; ``cable`` the cable index; ``span`` 'main', 'left',
    'right' for cable segments."""

    params: BridgeParams
    coords: np.ndarray                 # (N, 3) design positions
    kind: list
    deck: np.ndarray                   # spine node indices in x order
    deck_support: np.ndarray           # bearing node indices
    stations: list                     # per hanger station: dict(x, spine, anchors[c], cable_nodes[c], hangers[c])
    cable_paths: list                  # per cable: node indices from the left anchorage to the right one
    cable_seg: list                    # per cable: truss indices along the path
    cable_span: list                   # per cable: span tag of each segment
    beams: list                        # (n1, n2, section, orientation)
    trusses: list                      # dict(nodes, A, E, m, kind, cable, span)
    links: dict                        # master -> [slaves]
    fixed: dict                        # node -> list of DOF names
    springs: dict                      # node -> {dof: k}
    tower_nodes: np.ndarray
    leg_tops: dict                     # (tower 0/1, side -1/+1) -> node index
    saddles: dict                      # (tower 0/1, cable) -> node index
    groups: dict


def make_layout(p: BridgeParams) -> BridgeLayout:
    """Nodes and elements of the bridge at its design geometry (cables on their chords: the form finder
    sets their profile)."""
    return _LayoutBuilder(p).build()


class _LayoutBuilder:
    """Builds a :class:`BridgeLayout` part by part, in a fixed node order: girder spine, towers, then per
    cable its saddles, anchorages, cable nodes and hanger anchor points."""

    def __init__(self, p: BridgeParams):
        self.p = p
        L = p.main_span
        self.xT = (-L / 2.0, L / 2.0)  # towers
        self.xA = (-L / 2.0 - p.side_spans[0], L / 2.0 + p.side_spans[1])  # anchorages
        self.coords: list = []
        self.kind: list = []
        self.beams: list = []
        self.trusses: list = []
        self.links: dict = {}
        self.fixed: dict = {}
        self.springs: dict = {}
        self.saddles: dict = {}
        self.tower_nodes: list = []
        self.leg_tops: dict = {}
        self.cable_paths, self.cable_seg, self.cable_span = [], [], []

    def node(self, x, y, z, k) -> int:
        self.coords.append((float(x), float(y), float(z)))
        self.kind.append(k)
        return len(self.coords) - 1

    def z_girder(self, x) -> float:
        p, L = self.p, self.p.main_span
        if abs(x) <= L / 2:
            return p.deck_elevation + p.camber * (1.0 - (2.0 * x / L) ** 2)
        return p.deck_elevation

    def build(self) -> BridgeLayout:
        self.girder()
        self.towers()
        for ci, c in enumerate(self.p.cables):
            self.cable(ci, c)
        self.bearings()
        return BridgeLayout(params=self.p, coords=np.array(self.coords), kind=self.kind, deck=self.deck,
                            deck_support=self.deck_support, stations=self.stations, cable_paths=self.cable_paths,
                            cable_seg=self.cable_seg, cable_span=self.cable_span, beams=self.beams,
                            trusses=self.trusses, links=self.links, fixed=self.fixed, springs=self.springs,
                            tower_nodes=np.array(self.tower_nodes), leg_tops=self.leg_tops, saddles=self.saddles,
                            groups=self.groups())

    def girder(self):
        """Hanger stations (whole panels between the end panels of each hung span) and the girder spine
        (``elements_per_panel`` beams per panel), its bearings."""
        p, xT, xA, node = self.p, self.xT, self.xA, self.node
        s, e = p.hanger_spacing, p.end_panel

        def span_stations(a, b):
            n = int(round((b - a - 2 * e) / s))
            return [a + e + (b - a - 2 * e) * k / n for k in range(n + 1)]

        st_x = span_stations(xT[0], xT[1])
        if p.girder_layout == "continuous":
            st_x = span_stations(xA[0], xT[0]) + st_x + span_stations(xT[1], xA[1])
            support_x = [xA[0], xT[0], xT[1], xA[1]]
        else:
            support_x = [xT[0], xT[1]]
        key_x = sorted(set([round(v, 9) for v in st_x + support_x]))
        spine_x = []
        for a, b in zip(key_x[:-1], key_x[1:]):
            for k in range(p.elements_per_panel):
                spine_x.append(a + (b - a) * k / p.elements_per_panel)
        spine_x.append(key_x[-1])
        deck = np.array([node(x, 0.0, self.z_girder(x), "deck") for x in spine_x])
        spine_at = {round(x, 6): int(i) for x, i in zip(spine_x, deck)}
        self.beams += [(int(deck[k]), int(deck[k + 1]), "girder", (0.0, 0.0, 1.0)) for k in range(len(deck) - 1)]
        self.deck = deck
        self.deck_support = np.array([spine_at[round(x, 6)] for x in support_x])
        self.st_x = st_x
        self.stations = [{"x": x, "spine": spine_at[round(x, 6)], "anchors": [], "cable_nodes": [], "hangers": []}
                         for x in st_x]

    def towers(self):
        """Two legs per tower (clamped at the base), split at the cross-beam elevations, and the cross
        beams."""
        p, node = self.p, self.node
        z_levels = sorted(set([p.tower_base, p.tower_top, *p.cross_beam_elevations]))
        zs = [z_levels[0]]
        for a, b in zip(z_levels[:-1], z_levels[1:]):
            n = max(1, int(math.ceil((b - a) / p.tower_element_length - 1e-9)))
            zs += [a + (b - a) * k / n for k in range(1, n + 1)]
        for t, x in enumerate(self.xT):
            leg_nodes = {}
            for sgn in (-1, 1):
                ids = [node(x, sgn * p.leg_y, z, "tower") for z in zs]
                self.tower_nodes += ids
                leg_nodes[sgn] = dict(zip([round(z, 6) for z in zs], ids))
                for a, b in zip(ids[:-1], ids[1:]):
                    self.beams.append((a, b, "tower_leg", (1.0, 0.0, 0.0)))
                self.fixed[ids[0]] = ["ux", "uy", "uz", "rx", "ry", "rz"]
                self.leg_tops[(t, sgn)] = ids[-1]
            for zc in p.cross_beam_elevations:
                a, b = leg_nodes[-1][round(zc, 6)], leg_nodes[1][round(zc, 6)]
                chain = [a]
                for k in range(1, p.cross_beam_elements):
                    yk = -p.leg_y + 2 * p.leg_y * k / p.cross_beam_elements
                    chain.append(node(x, yk, zc, "tower"))
                    self.tower_nodes.append(chain[-1])
                chain.append(b)
                for n1, n2 in zip(chain[:-1], chain[1:]):
                    self.beams.append((n1, n2, "cross_beam", (0.0, 0.0, 1.0)))

    def cable(self, ci, c):
        """Cable ``ci``: saddles, anchorages, nodes of the side and main spans on their chords (1 m below:
        a first guess), its segments, and a hanger at every station."""
        p, xT, xA, node, st_x = self.p, self.xT, self.xA, self.node, self.st_x
        sgn = 1 if c.y > 0 else -1
        z_saddle = p.tower_top + p.saddle_height
        sad = []
        for t, x in enumerate(xT):
            if p.saddle == "shared":
                nid = self.leg_tops[(t, sgn)]
            else:
                nid = node(x, c.y, z_saddle, "saddle")
                self.links.setdefault(self.leg_tops[(t, sgn)], []).append(nid)
            self.saddles[(t, ci)] = nid
            sad.append(nid)
        anch = [node(xA[k], c.y, p.anchorage_elevation[k], "anchorage") for k in (0, 1)]
        for a in anch:
            self.fixed[a] = ["ux", "uy", "uz", "rx", "ry", "rz"]

        def chord(x0, z0, x1, z1, x):
            return z0 + (z1 - z0) * (x - x0) / (x1 - x0)

        def span_nodes(x0, x1, z0, z1, xs):
            return [node(x, c.y, chord(x0, z0, x1, z1, x) - 1.0, "cable") for x in xs]

        main_st = [x for x in st_x if xT[0] < x < xT[1]]
        path = [anch[0]]
        span_tags = []
        if p.girder_layout == "continuous":
            xs_left = [x for x in st_x if x < xT[0]]
        else:
            n = max(2, int(round(p.side_spans[0] / p.side_segment_length)))
            xs_left = [xA[0] + p.side_spans[0] * k / n for k in range(1, n)]
        path += span_nodes(xA[0], xT[0], p.anchorage_elevation[0], z_saddle, xs_left)
        span_tags += ["left"] * (len(xs_left) + 1)
        path.append(sad[0])
        path += span_nodes(xT[0], xT[1], z_saddle, z_saddle, main_st)
        span_tags += ["main"] * (len(main_st) + 1)
        path.append(sad[1])
        if p.girder_layout == "continuous":
            xs_right = [x for x in st_x if x > xT[1]]
        else:
            n = max(2, int(round(p.side_spans[1] / p.side_segment_length)))
            xs_right = [xT[1] + p.side_spans[1] * k / n for k in range(1, n)]
        path += span_nodes(xT[1], xA[1], z_saddle, p.anchorage_elevation[1], xs_right)
        span_tags += ["right"] * (len(xs_right) + 1)
        path.append(anch[1])
        segs = []
        for a, b in zip(path[:-1], path[1:]):
            self.trusses.append({"nodes": (a, b), "A": c.A, "E": c.E, "m": c.mass_per_length, "kind": "cable",
                                 "cable": ci})
            segs.append(len(self.trusses) - 1)
        self.cable_paths.append(np.array(path))
        self.cable_seg.append(np.array(segs))
        self.cable_span.append(np.array(span_tags))
        node_at_x = {round(self.coords[n][0], 6): n for n in path}
        for stn in self.stations:
            cn = node_at_x[round(stn["x"], 6)]
            an = node(stn["x"], c.y, self.z_girder(stn["x"]) + p.anchor_offset_z, "anchor")
            self.links.setdefault(stn["spine"], []).append(an)
            self.trusses.append({"nodes": (cn, an), "A": p.hanger_A, "E": p.hanger_E, "m": p.hanger_mass_per_length,
                                 "kind": "hanger", "cable": ci})
            stn["anchors"].append(an)
            stn["cable_nodes"].append(cn)
            stn["hangers"].append(len(self.trusses) - 1)

    def bearings(self):
        """Supports of the girder at its bearings ([bearings]: fixed DOFs, longitudinal spring)."""
        b = self.p.bearings
        for n in self.deck_support:
            dofs = [d for d, on in (("uz", b["vertical"]), ("uy", b["lateral"]), ("rx", b["torsional"])) if on]
            if b["longitudinal"] == "restrained":
                dofs.append("ux")
            elif isinstance(b["longitudinal"], (int, float)):
                self.springs[int(n)] = {"ux": float(b["longitudinal"])}
            if dofs:
                self.fixed[int(n)] = dofs

    def groups(self) -> dict:
        groups = {"deck": [int(i) for i in self.deck]}
        for ci in range(len(self.p.cables)):
            groups[f"cable_{ci + 1}"] = [int(i) for i in self.cable_paths[ci]]
        groups["towers"] = [int(i) for i in self.tower_nodes] + sorted(
            {int(v) for v in self.saddles.values()} - set(int(i) for i in self.tower_nodes))
        groups["hanger_anchors"] = [int(a) for stn in self.stations for a in stn["anchors"]]
        return groups


# ------------------------------------------------------------------------------------------------------
# model assembly
# ------------------------------------------------------------------------------------------------------
def layout_to_model(layout: BridgeLayout, coords: np.ndarray, unstressed_length: np.ndarray,
                    initial_displacement: np.ndarray | None = None, metadata: dict | None = None):
    """A validated :class:`Model` of the layout with reference ``coords`` and truss unstressed lengths
    (node ids are index + 1; beams, trusses numbered in layout order)."""
    p = layout.params
    b = ModelBuilder(p.name)
    b.material("girder_steel", p.girder.E, p.girder.G, 0.0)
    b.material("tower_leg", p.leg.E, p.leg.G, 0.0)
    b.material("tower_cross_beam", p.cross_beam.E, p.cross_beam.G, 0.0)
    g = p.girder
    extra = {}
    if g.rotary_inertia_per_length is not None:
        extra["rotary_inertia_per_length"] = g.rotary_inertia_per_length
    m_girder, polar = g.mass_per_length + p.girder_secondary_dead_load, g.polar_mass_per_length
    if p.polar_mass_at == "anchors":  # a part of the girder's mass moves to the anchor points (girder_masses_at_anchors)
        from taichi_flutter.bridge.params import anchor_mass_fraction

        extra.setdefault("rotary_inertia_per_length", m_girder * g.Iy / g.A)
        m_girder, polar = (1.0 - anchor_mass_fraction(p)) * m_girder, 0.0
    b.section("girder", A=g.A, Iy=g.Iy, Iz=g.Iz, J=g.J, material="girder_steel",
              mass_per_length=m_girder, polar_mass_per_length=polar, **extra)
    for name, sec, mat in (("tower_leg", p.leg, "tower_leg"), ("cross_beam", p.cross_beam, "tower_cross_beam")):
        extra = {} if sec.rotary_inertia_per_length is None else {"rotary_inertia_per_length": sec.rotary_inertia_per_length}
        b.section(name, A=sec.A, Iy=sec.Iy, Iz=sec.Iz, J=sec.J, material=mat, mass_per_length=sec.mass_per_length,
                  polar_mass_per_length=sec.polar_mass_per_length, **extra)
    for i, (x, y, z) in enumerate(coords):
        b.node(x, y, z, id=i + 1)
    for n1, n2, sec, ori in layout.beams:
        b.beam(n1 + 1, n2 + 1, sec, ori)
    for k, t in enumerate(layout.trusses):
        b.truss(t["nodes"][0] + 1, t["nodes"][1] + 1, A=t["A"], E=t["E"], mass_per_length=t["m"],
                tension_only=True, unstressed_length=float(unstressed_length[k]))
    for m, slaves in layout.links.items():
        b.rigid_link(m + 1, [s + 1 for s in slaves])
    for n, dofs in layout.fixed.items():
        b.fix(n + 1, dofs)
    for n, spr in layout.springs.items():
        b.spring(n + 1, **spr)
    if p.polar_mass_at == "anchors":
        for n, mass, inertia in girder_masses_at_anchors(layout, coords):
            b.mass(n + 1, mass, inertia)
    for gname, nodes in layout.groups.items():
        b.group(gname, [n + 1 for n in nodes])
    b.load_case("dead", gravity=1.0)
    if metadata:
        b.data["metadata"] = metadata
    if initial_displacement is not None:
        rows = [{"node": i + 1, "u": [float(v) for v in initial_displacement[i]]}
                for i in range(len(coords)) if np.any(initial_displacement[i] != 0)]
        b.data["initial_state"] = {"displacements": rows}
    return b.build(source=p.source)


def girder_masses_at_anchors(layout: BridgeLayout, coords: np.ndarray) -> list:
    """``deck.polar_mass_at = "anchors"``: the part ``phi`` (:func:`~taichi_flutter.bridge.params.anchor_mass_fraction`)
    of the girder's mass that carries its polar inertia, lumped as ``fem.mass.lumped_mass`` lumps the spine's
    (half of each girder element's mass at each end node), each hanger station's share at its anchor points
    in the cables' load shares, as (node index, mass kg, (I_xx, I_yy, I_zz) kg m^2) rows. A spine node without
    hangers (a bearing, a node inside a panel) keeps its share, with the polar inertia ``M sum_c share_c
    (y_c^2 + anchor_offset_z^2)`` it would have had at anchors. With the spine section's ``(1 - phi) m`` and no
    polar mass, the deck's total translational and polar mass are those of ``"spine"`` exactly."""
    from taichi_flutter.bridge.params import anchor_mass_fraction

    p = layout.params
    m = anchor_mass_fraction(p) * (p.girder.mass_per_length + p.girder_secondary_dead_load)
    lumped: dict = {}
    for n1, n2, sec, _ in layout.beams:
        if sec == "girder":
            half = 0.5 * m * float(np.linalg.norm(coords[n2] - coords[n1]))
            lumped[n1] = lumped.get(n1, 0.0) + half
            lumped[n2] = lumped.get(n2, 0.0) + half
    shares = [c.load_share for c in p.cables]
    r2 = sum(s * (c.y**2 + p.anchor_offset_z**2) for s, c in zip(shares, p.cables))
    rows, at_station = [], set()
    for stn in layout.stations:
        M = lumped.get(stn["spine"], 0.0)
        at_station.add(stn["spine"])
        rows += [(int(a), s * M, (0.0, 0.0, 0.0)) for a, s in zip(stn["anchors"], shares)]
    rows += [(int(n), M, (M * r2, 0.0, 0.0)) for n, M in sorted(lumped.items()) if n not in at_station]
    return rows
