"""Suspension-bridge parameters (``bridge.toml``, ``docs/bridge-builder.md``): the frozen
:class:`BridgeParams` read and checked from a TOML file or a dictionary.

Every parameter is checked; errors are :class:`~taichi_flutter.model.validation.ModelError` naming the
parameters file and the key (``bridge.toml: cables[2].sag_ratio: ...``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from taichi_flutter.model.toml_io import read_text
from taichi_flutter.model.validation import Checker, ModelError

PARAMS_FORMAT = "taichi-flutter-suspension-bridge"
PARAMS_VERSION = 1


# ------------------------------------------------------------------------------------------------------
# parameters
# ------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BeamSectionParams:
    E: float
    G: float
    A: float
    Iy: float
    Iz: float
    J: float
    mass_per_length: float
    polar_mass_per_length: float
    rotary_inertia_per_length: float | None = None


@dataclass(frozen=True)
class CableParams:
    name: str
    y: float
    sag_ratio: float           # sag / main span (f / L)
    A: float
    E: float
    mass_per_length: float
    load_share: float          # share of the girder dead load carried by this cable's hangers
    anchor_y: float


@dataclass(frozen=True)
class BridgeParams:
    name: str
    description: str
    source: str
    main_span: float
    side_spans: tuple
    girder_layout: str          # "main" | "continuous"
    deck_elevation: float
    camber: float
    deck_width: float
    truss_depth: float
    anchor_offset_z: float
    hanger_spacing: float
    end_panel: float
    elements_per_panel: int
    side_segment_length: float
    girder: BeamSectionParams
    girder_secondary_dead_load: float
    bearings: dict
    cables: tuple
    hanger_A: float
    hanger_E: float
    hanger_mass_per_length: float
    hanger_min_length: float
    tower_base: float
    tower_top: float
    saddle_height: float
    saddle: str
    leg_y: float
    tower_element_length: float
    leg: BeamSectionParams
    cross_beam: BeamSectionParams
    cross_beam_elevations: tuple
    cross_beam_elements: int
    anchorage_elevation: tuple
    form_finding: dict
    polar_mass_at: str = "spine"  # "spine" | "anchors": where the girder's torsional mass sits (docs/bridge-builder.md)
    raw: dict = field(default_factory=dict, compare=False)


class _Table:
    """A parameters table bound to its file and key path: every read is checked and errors name both."""

    def __init__(self, data, source: str, path: str):
        self.source, self.path = source, path
        if not isinstance(data, dict):
            self.fail("", f"expected a table, got {data!r}")
        self.data = data
        self.used: set = set()

    def key(self, k: str) -> str:
        return f"{self.path}.{k}" if self.path else k

    def fail(self, k: str, msg: str):
        raise ModelError(self.source, self.key(k) if k else (self.path or "top level"), msg)

    def has(self, k):
        return k in self.data

    def sub(self, k: str, required: bool = True) -> "_Table":
        self.used.add(k)
        if k not in self.data:
            if required:
                self.fail(k, "missing required table")
            return _Table({}, self.source, self.key(k))
        return _Table(self.data[k], self.source, self.key(k))

    def raw(self, k, default=None):
        self.used.add(k)
        return self.data.get(k, default)

    def num(self, k: str, default=None, *, positive=False, nonnegative=False, required=None) -> float:
        self.used.add(k)
        if k not in self.data:
            if default is None:
                self.fail(k, "missing required parameter")
            return default
        return Checker(self.source).number(self.data[k], self.key(k), positive=positive, nonnegative=nonnegative)

    def integer(self, k: str, default=None, minimum: int = 1) -> int:
        self.used.add(k)
        if k not in self.data:
            if default is None:
                self.fail(k, "missing required parameter")
            return default
        v = self.data[k]
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(k, f"expected an integer, got {v!r}")
        if v < minimum:
            self.fail(k, f"must be at least {minimum}, got {v!r}")
        return int(v)

    def choice(self, k: str, options, default=None) -> str:
        self.used.add(k)
        v = self.data.get(k, default)
        if v is None:
            self.fail(k, "missing required parameter")
        if v not in options:
            self.fail(k, f"expected one of {', '.join(map(repr, options))}, got {v!r}")
        return v

    def done(self):
        extra = sorted(set(self.data) - self.used)
        if extra:
            self.fail("", f"unknown parameter(s) {', '.join(map(repr, extra))}")


def _ratio(tab: _Table, k: str) -> float:
    """A sag ratio f/L given as a number (0.0927) or a string '1/10.79'."""
    tab.used.add(k)
    if k not in tab.data:
        tab.fail(k, "missing required parameter")
    v = tab.data[k]
    if isinstance(v, str):
        try:
            num, den = v.split("/")
            v = float(num) / float(den)
        except (ValueError, ZeroDivisionError):
            tab.fail(k, f"expected a number or a ratio like '1/10.79', got {v!r}")
    elif isinstance(v, bool) or not isinstance(v, (int, float)):
        tab.fail(k, f"expected a number or a ratio like '1/10.79', got {v!r}")
    v = float(v)
    if not (0.0 < v < 0.5):
        tab.fail(k, f"sag/span ratio must lie in (0, 0.5), got {v!r} (write '1/10.79' for 1:10.79)")
    return v


def _section(tab: _Table, *, mass_default=None) -> BeamSectionParams:
    density = tab.num("density", 0.0, nonnegative=True)
    A = tab.num("A", positive=True)
    Iy, Iz, J = (tab.num(k, positive=True) for k in ("Iy", "Iz", "J"))
    m = tab.num("mass_per_length", density * A if density > 0 else mass_default, nonnegative=True)
    if m is None:
        tab.fail("mass_per_length", "missing (give mass_per_length or density)")
    pm = tab.num("polar_mass_per_length", (m / A) * (Iy + Iz), positive=True)
    rot = tab.num("rotary_inertia_per_length", -1.0)
    if tab.has("rotary_inertia_per_length") and not rot > 0:
        tab.fail("rotary_inertia_per_length", f"must be positive, got {rot!r}")
    return BeamSectionParams(tab.num("E", positive=True), tab.num("G", positive=True), A, Iy, Iz, J, m, pm,
                             rot if rot > 0 else None)


def load_bridge_params(path: str | Path) -> BridgeParams:
    """Read and check a ``bridge.toml`` parameters file."""
    path = Path(path)
    try:
        data = tomllib.loads(read_text(path))
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(str(path), "TOML", f"syntax error: {exc}") from None
    return bridge_params_from_dict(data, str(path))


def bridge_params_from_dict(data: dict, source: str = "<bridge parameters>") -> BridgeParams:
    """Check a parsed parameters table (the structure of ``bridge.toml``) -> :class:`BridgeParams`.
    Each table is read by its own function, in the order of the file format; unknown keys are errors."""
    top = _Table(data, source, "")
    fmt = top.raw("format", PARAMS_FORMAT)
    if fmt != PARAMS_FORMAT:
        top.fail("format", f"expected {PARAMS_FORMAT!r}, got {fmt!r}")
    ver = top.raw("version", PARAMS_VERSION)
    if ver != PARAMS_VERSION:
        top.fail("version", f"unsupported version {ver!r} (this package reads version {PARAMS_VERSION})")
    spans = _read_spans(top)
    deck, deck_table = _read_deck(top, spans)
    girder = _read_girder(top)
    bearings = _read_bearings(top)
    cables = _read_cables(top, deck["hanger_spacing"])
    hangers = _read_hangers(top)
    towers = _read_towers(top)
    if not towers["tower_base"] < deck["deck_elevation"] < towers["tower_top"]:
        deck_table.fail("elevation", f"{deck['deck_elevation']} m is not between the tower base "
                                     f"({towers['tower_base']} m) and top ({towers['tower_top']} m)")
    anchorages = _read_anchorages(top)
    form_finding = _read_form_finding(top)
    top.used |= {"format", "version", "name", "description"}
    top.done()
    p = BridgeParams(name=str(top.raw("name", Path(source).parent.name or "bridge")),
                     description=str(top.raw("description", "")), source=source, **spans, **deck, **girder,
                     bearings=bearings, **cables, **hangers, **towers, anchorage_elevation=anchorages,
                     form_finding=form_finding, raw=data)
    _check_geometry(p)
    return p


def _read_spans(top: _Table) -> dict:
    """[spans]: main, side (one number or [left, right]), girder layout."""
    source = top.source
    sp = top.sub("spans")
    L = sp.num("main", positive=True)
    side = sp.raw("side")
    if side is None:
        sp.fail("side", "missing required parameter (a number or [left, right], m)")
    if isinstance(side, (int, float)) and not isinstance(side, bool):
        side = [side, side]
    if not isinstance(side, list) or len(side) != 2:
        sp.fail("side", f"expected a number or [left, right], got {side!r}")
    side_t = _Table({"left": side[0], "right": side[1]}, source, sp.key("side"))
    sides = (side_t.num("left", positive=True), side_t.num("right", positive=True))
    layout = sp.choice("girder", ("main", "continuous"), "main")
    sp.done()
    return {"main_span": L, "side_spans": sides, "girder_layout": layout}


def _read_deck(top: _Table, spans: dict):
    """[deck]: elevation, camber, width, hanger panels; the hanger spacing must divide the hung spans."""
    L, sides, layout = spans["main_span"], spans["side_spans"], spans["girder_layout"]
    dk = top.sub("deck")
    z_deck = dk.num("elevation")
    camber = dk.num("camber", 0.0)
    width = dk.num("width", positive=True)
    depth = dk.num("truss_depth", positive=True)
    anchor_dz = dk.num("anchor_offset_z", depth / 2.0)
    s = dk.num("hanger_spacing", positive=True)
    e = dk.num("end_panel", s, positive=True)
    n_el = dk.integer("elements_per_panel", 1)
    polar_at = dk.choice("polar_mass_at", ("spine", "anchors"), "spine")
    dk.done()
    if 2 * e >= L:
        dk.fail("end_panel", f"{e} m leaves no room for hangers in the {L} m main span")
    for span_name, span in [("main", L)] + ([("side[0]", sides[0]), ("side[1]", sides[1])]
                                            if layout == "continuous" else []):
        n_p = (span - 2 * e) / s
        if n_p < 0.999 or abs(n_p - round(n_p)) * s > 0.01:
            dk.fail("hanger_spacing", f"{s} m does not divide the {span_name} span less two end panels "
                                      f"({span} - 2 x {e} = {span - 2 * e} m) into whole panels")
    if abs(camber) > 0.05 * L:
        dk.fail("camber", f"{camber} m is not a plausible vertical curve for a {L} m span")
    return {"deck_elevation": z_deck, "camber": camber, "deck_width": width, "truss_depth": depth,
            "anchor_offset_z": anchor_dz, "hanger_spacing": s, "end_panel": e, "elements_per_panel": n_el,
            "polar_mass_at": polar_at}, dk


def _read_girder(top: _Table) -> dict:
    gt = top.sub("girder")
    sec_dead = gt.num("secondary_dead_load", 0.0, nonnegative=True)
    girder = _section(gt)
    gt.done()
    if girder.mass_per_length + sec_dead <= 0:
        gt.fail("mass_per_length", "the girder has no mass")
    return {"girder": girder, "girder_secondary_dead_load": sec_dead}


def _read_bearings(top: _Table) -> dict:
    """[bearings]: longitudinal 'floating' / 'restrained' / a spring (N/m); vertical, lateral, torsional."""
    bt = top.sub("bearings", required=False)
    lon = bt.raw("longitudinal", "floating")
    if isinstance(lon, bool) or not (lon in ("floating", "restrained") or isinstance(lon, (int, float))):
        bt.fail("longitudinal", f"expected 'floating', 'restrained' or a spring stiffness (N/m), got {lon!r}")
    if isinstance(lon, (int, float)) and not lon > 0:
        bt.fail("longitudinal", f"spring stiffness must be positive, got {lon!r}")
    bearings = {"longitudinal": lon}
    for k in ("vertical", "lateral", "torsional"):
        v = bt.raw(k, True)
        if not isinstance(v, bool):
            bt.fail(k, f"expected true or false, got {v!r}")
        bearings[k] = v
    bt.done()
    return bearings


def _read_cables(top: _Table, hanger_spacing: float) -> dict:
    """[cable_defaults] and [[cables]]: one CableParams per cable; load shares given for all (summing to 1)
    or for none (then in proportion to A x sag)."""
    source, s = top.source, hanger_spacing
    cd = top.sub("cable_defaults", required=False)
    defaults = {k: cd.raw(k) for k in ("A", "E", "mass_per_length")}
    side_seg = cd.num("side_segment_length", s, positive=True)
    cd.done()
    raw_cables = top.raw("cables")
    if not isinstance(raw_cables, list) or not raw_cables:
        top.fail("cables", "expected a non-empty list of [[cables]] tables (y, sag_ratio, ...)")
    cables = []
    shares_given = []
    for i, c in enumerate(raw_cables):
        ct = _Table(c, source, f"cables[{i}]")
        merged = {**{k: v for k, v in defaults.items() if v is not None}, **c}
        ct.data = merged
        y = ct.num("y")
        sag = _ratio(ct, "sag_ratio")
        A = ct.num("A", positive=True)
        E = ct.num("E", positive=True)
        m = ct.num("mass_per_length", positive=True)
        share = ct.num("load_share", -1.0)
        if ct.has("load_share") and not share > 0:
            ct.fail("load_share", f"must be positive, got {share!r}")
        shares_given.append(ct.has("load_share"))
        anchor_y = ct.num("anchor_y", y)
        if abs(anchor_y - y) > 1e-9:
            ct.fail("anchor_y", "cables must lie in a vertical plane: anchor_y must equal y")
        cname = str(ct.raw("name", f"cable_{i + 1}"))
        ct.done()
        cables.append(CableParams(name=cname, y=y, sag_ratio=sag, A=A, E=E, mass_per_length=m, load_share=share,
                                  anchor_y=anchor_y))
    ys = [c.y for c in cables]
    for i in range(len(ys)):
        for j in range(i):
            if abs(ys[i] - ys[j]) < 0.1:
                top.fail(f"cables[{i}].y", f"{ys[i]} m is within 0.1 m of cables[{j}].y = {ys[j]} m")
    if any(shares_given) and not all(shares_given):
        top.fail("cables", "give load_share for every cable or for none")
    if all(shares_given):
        tot = sum(c.load_share for c in cables)
        if abs(tot - 1.0) > 1e-6:
            top.fail("cables", f"load_share values must sum to 1, got {tot:.6g}")
    else:  # default: share in proportion to A * f, i.e. about the same H / A (dead-load stress) in every cable
        w = np.array([c.A * c.sag_ratio for c in cables])
        w = w / w.sum()
        cables = [replace(c, load_share=float(wi)) for c, wi in zip(cables, w)]
    names = [c.name for c in cables]
    if len(set(names)) != len(names):
        top.fail("cables", f"cable names must be unique, got {names}")
    return {"cables": tuple(cables), "side_segment_length": side_seg}


def _read_hangers(top: _Table) -> dict:
    ht = top.sub("hangers")
    hA = ht.num("A", positive=True)
    hE = ht.num("E", positive=True)
    hm = ht.num("mass_per_length", 0.0, nonnegative=True)
    hmin = ht.num("min_length", 1.0, positive=True)
    ht.done()
    return {"hanger_A": hA, "hanger_E": hE, "hanger_mass_per_length": hm, "hanger_min_length": hmin}


def _read_towers(top: _Table) -> dict:
    """[towers]: elevations, saddles, legs and cross beams."""
    source = top.source
    tt = top.sub("towers")
    base = tt.num("base_elevation", 0.0)
    ztop = tt.num("top_elevation")
    saddle_h = tt.num("saddle_height", 0.0, nonnegative=True)
    saddle = tt.choice("saddle", ("rigid_link", "shared"), "rigid_link")
    leg_y = tt.num("leg_y", positive=True)
    el_len = tt.num("element_length", 10.0, positive=True)
    leg = _section(tt.sub("leg"))
    cross = _section(tt.sub("cross_beam"))
    cbe = tt.raw("cross_beam_elevations", [])
    if not isinstance(cbe, list):
        tt.fail("cross_beam_elevations", f"expected a list of elevations (m), got {cbe!r}")
    cb_t = _Table({str(k): v for k, v in enumerate(cbe)}, source, tt.key("cross_beam_elevations"))
    cb_z = tuple(sorted(cb_t.num(str(k)) for k in range(len(cbe))))
    n_cb = tt.integer("cross_beam_elements", 2)
    tt.done()
    if ztop <= base:
        tt.fail("top_elevation", f"{ztop} m must be above base_elevation = {base} m")
    for k, z in enumerate(cb_z):
        if not base < z <= ztop:
            tt.fail("cross_beam_elevations", f"{z} m is not between the tower base ({base} m) and top ({ztop} m)")
    return {"tower_base": base, "tower_top": ztop, "saddle_height": saddle_h, "saddle": saddle, "leg_y": leg_y,
            "tower_element_length": el_len, "leg": leg, "cross_beam": cross, "cross_beam_elevations": cb_z,
            "cross_beam_elements": n_cb}


def _read_anchorages(top: _Table) -> tuple:
    """[anchorages]: elevation, one number or [left, right]."""
    source = top.source
    at = top.sub("anchorages")
    ae = at.raw("elevation")
    if isinstance(ae, (int, float)) and not isinstance(ae, bool):
        ae = [ae, ae]
    if not isinstance(ae, list) or len(ae) != 2:
        at.fail("elevation", f"expected a number or [left, right] (m), got {ae!r}")
    ae_t = _Table({"left": ae[0], "right": ae[1]}, source, at.key("elevation"))
    anchor_z = (ae_t.num("left"), ae_t.num("right"))
    at.done()
    return anchor_z


def _read_form_finding(top: _Table) -> dict:
    ft = top.sub("form_finding", required=False)
    ff = {
        "max_iterations": ft.integer("max_iterations", 8),
        "girder_tolerance": ft.num("girder_tolerance", 0.001, positive=True),
        "sag_tolerance": ft.num("sag_tolerance", 0.001, positive=True),
        "unbalance_tolerance": ft.num("unbalance_tolerance", 1.0e-4, positive=True),  # relative to cable H
        "tower_precamber": bool(ft.raw("tower_precamber", True)),
    }
    ft.done()
    return ff


def _check_geometry(p: BridgeParams):
    """Consistency checks that need several parameters together (sag vs tower height, hanger lengths...)."""
    src = p.source
    z_saddle = p.tower_top + p.saddle_height
    z_anchor_pts = p.deck_elevation + p.camber + p.anchor_offset_z  # highest anchor point (mid-span)
    if z_saddle - (p.deck_elevation + p.anchor_offset_z) < p.hanger_min_length:
        raise ModelError(src, "towers.top_elevation",
                         f"saddles at {z_saddle:g} m are not above the hanger anchor points "
                         f"({p.deck_elevation + p.anchor_offset_z:g} m) by hangers.min_length = {p.hanger_min_length:g} m")
    for i, c in enumerate(p.cables):
        f = c.sag_ratio * p.main_span
        low = z_saddle - f
        if low - z_anchor_pts < p.hanger_min_length:
            raise ModelError(src, f"cables[{i}].sag_ratio",
                             f"sag {f:.2f} m (1/{1 / c.sag_ratio:.2f} of {p.main_span:g} m) does not fit the tower: the "
                             f"cable low point ({low:.2f} m) would be {low - z_anchor_pts:.2f} m above the hanger anchor "
                             f"points at mid-span ({z_anchor_pts:.2f} m), less than hangers.min_length = "
                             f"{p.hanger_min_length:g} m; raise towers.top_elevation or reduce the sag")
        if low <= p.tower_base:
            raise ModelError(src, f"cables[{i}].sag_ratio", f"the cable low point ({low:.2f} m) is below the tower base")
        side_leg = [k for k in (-1, 1) if k * c.y > 0]
        if not side_leg:
            raise ModelError(src, f"cables[{i}].y", "a cable on the centreline (y = 0) has no tower leg under it")
        if p.saddle == "shared" and (abs(abs(c.y) - p.leg_y) > 1e-9 or p.saddle_height != 0.0):
            raise ModelError(src, "towers.saddle", f"'shared' needs every cable on a leg top (|y| = leg_y = {p.leg_y} "
                                                   f"and saddle_height = 0); cables[{i}].y = {c.y}")
    if p.saddle == "shared":
        for sgn in (-1, 1):
            if sum(1 for c in p.cables if sgn * c.y > 0) > 1:
                raise ModelError(src, "towers.saddle", "'shared' allows one cable per tower leg")
    for k, za in enumerate(p.anchorage_elevation):
        if za >= z_saddle:
            raise ModelError(src, f"anchorages.elevation[{k}]",
                             f"{za:g} m is not below the saddles ({z_saddle:g} m): the side-span cable would rise "
                             "away from the tower")
        if p.girder_layout == "continuous" and za >= p.deck_elevation + p.anchor_offset_z - p.hanger_min_length:
            pass  # checked on the funicular (side-span hangers) in form finding
    for i, c in enumerate(p.cables):
        if abs(c.y) > 3.0 * p.deck_width:
            raise ModelError(src, f"cables[{i}].y", f"{c.y} m is far outside the {p.deck_width} m deck")
    if p.leg_y > 3.0 * p.deck_width:
        raise ModelError(src, "towers.leg_y", f"{p.leg_y} m is far outside the {p.deck_width} m deck")
    # torsion-free dead load: the share-weighted moment of the cable positions about the centreline
    mom = sum(c.load_share * c.y for c in p.cables)
    if abs(mom) > 1e-6 * max(abs(c.y) for c in p.cables):
        raise ModelError(src, "cables", f"load shares times y do not balance about the deck centreline (sum = "
                                        f"{mom:.4g} m): the dead load would twist the girder")
    if p.polar_mass_at == "anchors":
        phi = anchor_mass_fraction(p)
        if not phi <= 1.0:
            raise ModelError(src, "deck.polar_mass_at",
                             f"'anchors': girder.polar_mass_per_length = {p.girder.polar_mass_per_length:.4g} kg m^2/m "
                             f"needs {phi:.4g} x the girder's mass at the hanger anchor points (radius of gyration "
                             f"{np.sqrt(p.girder.polar_mass_per_length / _girder_mass(p)):.3g} m beyond the anchors' "
                             f"{np.sqrt(_anchor_r2(p)):.3g} m); use 'spine'")


def _girder_mass(p: BridgeParams) -> float:
    return p.girder.mass_per_length + p.girder_secondary_dead_load


def _anchor_r2(p: BridgeParams) -> float:
    """Load-share-weighted squared distance of the hanger anchor points from the spine (m^2)."""
    return float(sum(c.load_share * (c.y**2 + p.anchor_offset_z**2) for c in p.cables))


def anchor_mass_fraction(p: BridgeParams) -> float:
    """``deck.polar_mass_at = "anchors"``: the fraction ``phi`` of the girder's mass per length m (``girder.
    mass_per_length + secondary_dead_load``) that, lumped at the hanger anchor points in the cables' load
    shares, gives the girder's polar mass: ``phi m sum_c share_c (y_c^2 + anchor_offset_z^2) =
    girder.polar_mass_per_length`` (at most 1: the check of :func:`bridge_params_from_dict`)."""
    return float(p.girder.polar_mass_per_length / (_girder_mass(p) * _anchor_r2(p)))
