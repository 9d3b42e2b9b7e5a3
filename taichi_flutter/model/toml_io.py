"""Model files: TOML, versioned (format ``taichi-flutter-model``, version 1). See ``docs/model-format.md``.

:func:`load_model` validates everything and raises :class:`~taichi_flutter.model.validation.ModelError`
naming the file, the entry and the value. :func:`save_model` writes the same format (one element per
line, so that a 2,000-element bridge stays readable and diffable).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from taichi_flutter.conventions import DOF_INDEX, DOF_NAMES
from taichi_flutter.model.model import BeamSet, LoadCase, Material, Model, RigidLinks, Section, TrussSet
from taichi_flutter.model.validation import Checker, ModelError

FORMAT_NAME = "taichi-flutter-model"
FORMAT_VERSION = 1

_TOP_KEYS = {
    "format", "version", "name", "units", "metadata", "nodes", "groups", "materials", "sections", "beams",
    "trusses", "rigid_links", "supports", "nodal_masses", "load_cases", "initial_state",
}


def load_model(path: str | Path) -> Model:
    """Read and validate a model file."""
    path = Path(path)
    return loads_model(read_text(path), source=str(path))


def read_text(path: Path) -> str:
    """The text of an input file; an unreadable one is a ModelError naming it."""
    try:
        return path.read_text()
    except OSError as exc:
        raise ModelError(str(path), "file", f"cannot be read ({exc.strerror})") from None


def loads_model(text: str, source: str = "<string>") -> Model:
    """Parse and validate model-file text. ``source`` names the file in error messages."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(source, "TOML", f"syntax error: {exc}") from None
    return model_from_dict(data, source)


def model_from_dict(data: dict, source: str = "<dict>") -> Model:
    """Build a validated :class:`Model` from the parsed TOML structure (each table read and checked by
    :class:`_ModelReader`, in the order of the format)."""
    r = _ModelReader(data, source)
    name = r.header()
    node_ids, coords = r.nodes()
    groups = r.groups()
    materials = r.materials()
    sections = r.sections(materials)
    beams = r.beams(sections)
    trusses = r.trusses(materials)
    rigid_links = r.rigid_links()
    fixed, springs = r.supports(rigid_links)
    nodal_mass = r.nodal_masses()
    load_cases = r.load_cases()
    initial_displacement = r.initial_state()
    model = Model(name=name, node_ids=node_ids, coords=coords, groups=groups, materials=materials, sections=sections,
                  section_list=tuple(sections), beams=beams, trusses=trusses, rigid_links=rigid_links, fixed=fixed,
                  springs=springs, nodal_mass=nodal_mass, load_cases=load_cases,
                  initial_displacement=initial_displacement, metadata=dict(data.get("metadata") or {}), source=source)
    _check_connected(r.ck, model)
    return model


class _ModelReader:
    """Reads the tables of one model dictionary, checking every value (errors name ``source``, the entry
    and the value); node references resolve against the nodes read first."""

    def __init__(self, data: dict, source: str):
        self.data, self.source = data, source
        self.ck = Checker(source)
        self.node_ids = self.coords = None
        self.index_of: dict = {}

    def header(self) -> str:
        """Check format, version and units; the model's name."""
        ck, data, source = self.ck, self.data, self.source
        ck.unknown_keys(data, _TOP_KEYS, "top level")
        fmt = data.get("format")
        if fmt != FORMAT_NAME:
            ck.fail("format", f"expected {FORMAT_NAME!r}, got {fmt!r}")
        version = data.get("version")
        if version != FORMAT_VERSION:
            ck.fail("version", f"unsupported version {version!r} (this package reads version {FORMAT_VERSION})")
        units = data.get("units", "SI")
        if units != "SI":
            ck.fail("units", f"only 'SI' is supported, got {units!r}")
        return str(data.get("name", Path(source).stem))

    def nodes(self):
        """(node ids (N,), coordinates (N, 3)); unique ids."""
        ck, data = self.ck, self.data
        nodes = ck.require(data, "nodes", "top level")
        if not isinstance(nodes, list) or not nodes:
            ck.fail("nodes", "expected a non-empty list of {id, x, y, z} tables")
        node_ids = np.empty(len(nodes), dtype=np.int64)
        coords = np.empty((len(nodes), 3))
        for i, nd in enumerate(nodes):
            entry = f"nodes[{i}]"
            ck.unknown_keys(nd, {"id", "x", "y", "z"}, entry)
            node_ids[i] = ck.integer(ck.require(nd, "id", entry), f"{entry}.id")
            for j, key in enumerate("xyz"):
                coords[i, j] = ck.number(ck.require(nd, key, entry), f"{entry} (id {node_ids[i]}).{key}")
        uniq, counts = np.unique(node_ids, return_counts=True)
        if np.any(counts > 1):
            ck.fail("nodes", f"duplicate node id {int(uniq[counts > 1][0])}")
        index_of = {int(nid): i for i, nid in enumerate(node_ids)}
        self.node_ids, self.coords, self.index_of = node_ids, coords, index_of
        return node_ids, coords

    def node_ref(self, value, entry) -> int:
        """The index of the node whose id is ``value``."""
        nid = self.ck.integer(value, entry)
        if nid not in self.index_of:
            self.ck.fail(entry, f"unknown node id {nid}")
        return self.index_of[nid]

    def element_nodes(self, nn, entry) -> list:
        """The two node indices of an element's ``nodes = [id, id]``."""
        if not isinstance(nn, list) or len(nn) != 2:
            self.ck.fail(f"{entry}.nodes", f"expected two node ids, got {nn!r}")
        return [self.node_ref(v, f"{entry}.nodes[{k}]") for k, v in enumerate(nn)]

    def groups(self) -> dict:
        """{name: node indices}."""
        ck, data, node_ref = self.ck, self.data, self.node_ref
        groups = {}
        for gname, ids in (data.get("groups") or {}).items():
            if not isinstance(ids, list):
                ck.fail(f"groups.{gname}", f"expected a list of node ids, got {ids!r}")
            groups[gname] = np.array([node_ref(v, f"groups.{gname}[{k}]") for k, v in enumerate(ids)], dtype=np.int64)
        return groups

    def materials(self) -> dict:
        ck, data = self.ck, self.data
        materials = {}
        for mname, m in (data.get("materials") or {}).items():
            entry = f"materials.{mname}"
            ck.unknown_keys(m, {"E", "G", "density"}, entry)
            materials[mname] = Material(
                mname,
                E=ck.number(ck.require(m, "E", entry), f"{entry}.E", positive=True),
                G=ck.number(ck.require(m, "G", entry), f"{entry}.G", positive=True),
                density=ck.number(m.get("density", 0.0), f"{entry}.density", nonnegative=True),
            )
        return materials

    def sections(self, materials: dict) -> dict:
        ck, data = self.ck, self.data
        sections = {}
        for sname, s in (data.get("sections") or {}).items():
            entry = f"sections.{sname}"
            ck.unknown_keys(s, {"A", "Iy", "Iz", "J", "material", "mass_per_length", "polar_mass_per_length",
                                "rotary_inertia_per_length"}, entry)
            mat = ck.require(s, "material", entry)
            if mat not in materials:
                ck.fail(f"{entry}.material", f"unknown material {mat!r}")
            props = {k: ck.number(ck.require(s, k, entry), f"{entry}.{k}", positive=True)
                     for k in ("A", "Iy", "Iz", "J")}
            rho = materials[mat].density
            mpl = ck.number(s.get("mass_per_length", rho * props["A"]), f"{entry}.mass_per_length", nonnegative=True)
            pmpl = ck.number(s.get("polar_mass_per_length", rho * (props["Iy"] + props["Iz"])),
                             f"{entry}.polar_mass_per_length", nonnegative=True)
            rot = s.get("rotary_inertia_per_length")
            if rot is not None:
                rot = ck.number(rot, f"{entry}.rotary_inertia_per_length", positive=True)
            sections[sname] = Section(sname, material=mat, mass_per_length=mpl, polar_mass_per_length=pmpl,
                                      rotary_inertia_per_length=rot, **props)
        return sections

    def beams(self, sections: dict) -> BeamSet:
        ck, data, coords = self.ck, self.data, self.coords
        section_index = {s: i for i, s in enumerate(sections)}
        beams_in = data.get("beams") or []
        nb = len(beams_in)
        b_ids = np.empty(nb, dtype=np.int64)
        b_nodes = np.empty((nb, 2), dtype=np.int64)
        b_sec = np.empty(nb, dtype=np.int64)
        b_ori = np.empty((nb, 3))
        for i, b in enumerate(beams_in):
            entry = f"beams[{i}]"
            ck.unknown_keys(b, {"id", "nodes", "section", "orientation"}, entry)
            b_ids[i] = ck.integer(ck.require(b, "id", entry), f"{entry}.id")
            entry = f"beams[{i}] (id {b_ids[i]})"
            nn = ck.require(b, "nodes", entry)
            b_nodes[i] = self.element_nodes(nn, entry)
            sec = ck.require(b, "section", entry)
            if sec not in section_index:
                ck.fail(f"{entry}.section", f"unknown section {sec!r}")
            b_sec[i] = section_index[sec]
            b_ori[i] = ck.vector(ck.require(b, "orientation", entry), f"{entry}.orientation", 3)
            chord = coords[b_nodes[i, 1]] - coords[b_nodes[i, 0]]
            length = float(np.linalg.norm(chord))
            if length <= 1e-9:
                ck.fail(f"{entry}.nodes", f"zero-length element (nodes {nn[0]} and {nn[1]} coincide)")
            ori_norm = float(np.linalg.norm(b_ori[i]))
            if ori_norm == 0.0 or np.linalg.norm(np.cross(chord / length, b_ori[i] / ori_norm)) < 1e-6:
                ck.fail(f"{entry}.orientation", f"orientation vector {b[ 'orientation']!r} is parallel to the element "
                                                f"axis {chord.round(6).tolist()} (or zero)")
        _check_unique(ck, b_ids, "beams")
        return BeamSet(ids=b_ids, nodes=b_nodes, section=b_sec, orientation=b_ori)

    def trusses(self, materials: dict) -> TrussSet:
        """Trusses and cables; the prestress (tension, initial strain or unstressed length) as the
        unstressed length."""
        ck, data, coords = self.ck, self.data, self.coords
        tr_in = data.get("trusses") or []
        nt = len(tr_in)
        t_ids = np.empty(nt, dtype=np.int64)
        t_nodes = np.empty((nt, 2), dtype=np.int64)
        t_A, t_E, t_m, t_Lu = (np.empty(nt) for _ in range(4))
        t_tens = np.zeros(nt, dtype=bool)
        for i, t in enumerate(tr_in):
            entry = f"trusses[{i}]"
            ck.unknown_keys(t, {"id", "nodes", "A", "E", "material", "mass_per_length", "tension_only", "tension",
                                "initial_strain", "unstressed_length"}, entry)
            t_ids[i] = ck.integer(ck.require(t, "id", entry), f"{entry}.id")
            entry = f"trusses[{i}] (id {t_ids[i]})"
            nn = ck.require(t, "nodes", entry)
            t_nodes[i] = self.element_nodes(nn, entry)
            length = float(np.linalg.norm(coords[t_nodes[i, 1]] - coords[t_nodes[i, 0]]))
            if length <= 1e-9:
                ck.fail(f"{entry}.nodes", f"zero-length element (nodes {nn[0]} and {nn[1]} coincide)")
            t_A[i] = ck.number(ck.require(t, "A", entry), f"{entry}.A", positive=True)
            mat = t.get("material")
            if mat is not None and mat not in materials:
                ck.fail(f"{entry}.material", f"unknown material {mat!r}")
            if "E" in t:
                t_E[i] = ck.number(t["E"], f"{entry}.E", positive=True)
            elif mat is not None:
                t_E[i] = materials[mat].E
            else:
                ck.fail(entry, "needs 'E' or 'material'")
            rho = materials[mat].density if mat is not None else 0.0
            t_m[i] = ck.number(t.get("mass_per_length", rho * t_A[i]), f"{entry}.mass_per_length", nonnegative=True)
            t_tens[i] = bool(t.get("tension_only", False))
            given = [k for k in ("tension", "initial_strain", "unstressed_length") if k in t]
            if len(given) > 1:
                ck.fail(entry, f"give at most one of tension, initial_strain, unstressed_length (got {given})")
            EA = t_E[i] * t_A[i]
            if not given:
                t_Lu[i] = length
            elif given[0] == "tension":
                tension = ck.number(t["tension"], f"{entry}.tension")
                if tension <= -EA:
                    ck.fail(f"{entry}.tension", f"compression {tension!r} N exceeds EA = {EA:g} N")
                t_Lu[i] = length / (1.0 + tension / EA)
            elif given[0] == "initial_strain":
                eps = ck.number(t["initial_strain"], f"{entry}.initial_strain")
                if eps <= -1.0:
                    ck.fail(f"{entry}.initial_strain", f"strain {eps!r} must be > -1")
                t_Lu[i] = length / (1.0 + eps)
            else:
                t_Lu[i] = ck.number(t["unstressed_length"], f"{entry}.unstressed_length", positive=True)
        _check_unique(ck, t_ids, "trusses")
        return TrussSet(ids=t_ids, nodes=t_nodes, A=t_A, E=t_E, mass_per_length=t_m, unstressed_length=t_Lu,
                        tension_only=t_tens)

    def rigid_links(self) -> RigidLinks:
        """One (link, master, slave) row per slave; no slave of two links, no chained links."""
        ck, data, node_ref, node_ids = self.ck, self.data, self.node_ref, self.node_ids
        rl_id, rl_m, rl_s = [], [], []
        for i, rl in enumerate(data.get("rigid_links") or []):
            entry = f"rigid_links[{i}]"
            ck.unknown_keys(rl, {"id", "master", "slaves"}, entry)
            lid = ck.integer(rl.get("id", i + 1), f"{entry}.id")
            m = node_ref(ck.require(rl, "master", entry), f"{entry}.master")
            slaves = ck.require(rl, "slaves", entry)
            if not isinstance(slaves, list) or not slaves:
                ck.fail(f"{entry}.slaves", f"expected a non-empty list of node ids, got {slaves!r}")
            for k, sv in enumerate(slaves):
                s = node_ref(sv, f"{entry}.slaves[{k}]")
                if s == m:
                    ck.fail(f"{entry}.slaves[{k}]", f"node {sv} is the master of its own link")
                rl_id.append(lid), rl_m.append(m), rl_s.append(s)
        rl_s_arr = np.array(rl_s, dtype=np.int64)
        if len(rl_s_arr):
            uniq, counts = np.unique(rl_s_arr, return_counts=True)
            if np.any(counts > 1):
                ck.fail("rigid_links", f"node {int(node_ids[uniq[counts > 1][0]])} is the slave of two links")
            masters_that_are_slaves = set(rl_m) & set(rl_s)
            if masters_that_are_slaves:
                ck.fail("rigid_links", f"node {int(node_ids[min(masters_that_are_slaves)])} is both a master and a "
                                       "slave (chained links are not supported)")
        return RigidLinks(link_id=np.array(rl_id, dtype=np.int64), master=np.array(rl_m, dtype=np.int64),
                          slave=rl_s_arr)

    def supports(self, rigid_links: RigidLinks):
        """(fixed (N, 6) bool, springs (N, 6)); a rigid-link slave cannot be supported."""
        ck, data, node_ref, node_ids = self.ck, self.data, self.node_ref, self.node_ids
        rl_s_arr = rigid_links.slave
        n = len(node_ids)
        fixed = np.zeros((n, 6), dtype=bool)
        springs = np.zeros((n, 6))
        for i, sp in enumerate(data.get("supports") or []):
            entry = f"supports[{i}]"
            ck.unknown_keys(sp, {"node", "fixed", "springs"}, entry)
            k = node_ref(ck.require(sp, "node", entry), f"{entry}.node")
            fx = sp.get("fixed", [])
            if fx == "all":
                fx = list(DOF_NAMES)
            if not isinstance(fx, list):
                ck.fail(f"{entry}.fixed", f"expected 'all' or a list of DOF names, got {fx!r}")
            for d in fx:
                if d not in DOF_INDEX:
                    ck.fail(f"{entry}.fixed", f"unknown DOF {d!r}; use {', '.join(DOF_NAMES)}")
                fixed[k, DOF_INDEX[d]] = True
            for d, val in (sp.get("springs") or {}).items():
                if d not in DOF_INDEX:
                    ck.fail(f"{entry}.springs", f"unknown DOF {d!r}; use {', '.join(DOF_NAMES)}")
                springs[k, DOF_INDEX[d]] += ck.number(val, f"{entry}.springs.{d}", positive=True)
        if len(rl_s_arr) and (fixed[rl_s_arr].any() or springs[rl_s_arr].any()):
            bad = rl_s_arr[np.flatnonzero(fixed[rl_s_arr].any(axis=1) | (springs[rl_s_arr] != 0).any(axis=1))[0]]
            ck.fail("supports", f"node {int(node_ids[bad])} is a rigid-link slave and cannot be supported: "
                                "support its master instead")
        return fixed, springs

    def nodal_masses(self) -> np.ndarray:
        """(N, 6): translational masses and rotary inertias added at nodes."""
        ck, data, node_ref, n = self.ck, self.data, self.node_ref, len(self.node_ids)
        nodal_mass = np.zeros((n, 6))
        for i, nm in enumerate(data.get("nodal_masses") or []):
            entry = f"nodal_masses[{i}]"
            ck.unknown_keys(nm, {"node", "mass", "inertia"}, entry)
            k = node_ref(ck.require(nm, "node", entry), f"{entry}.node")
            mass = nm.get("mass", 0.0)
            if isinstance(mass, list):
                nodal_mass[k, :3] += [ck.number(v, f"{entry}.mass[{j}]", nonnegative=True) for j, v in enumerate(mass)]
                if len(mass) != 3:
                    ck.fail(f"{entry}.mass", f"expected a number or 3 numbers, got {mass!r}")
            else:
                nodal_mass[k, :3] += ck.number(mass, f"{entry}.mass", nonnegative=True)
            inertia = nm.get("inertia", [0.0, 0.0, 0.0])
            nodal_mass[k, 3:] += [ck.number(v, f"{entry}.inertia[{j}]", nonnegative=True)
                                  for j, v in enumerate(ck.vector(inertia, f"{entry}.inertia", 3))]
        return nodal_mass

    def load_cases(self) -> dict:
        ck, data, node_ref, n = self.ck, self.data, self.node_ref, len(self.node_ids)
        load_cases = {}
        for lname, lc in (data.get("load_cases") or {}).items():
            entry = f"load_cases.{lname}"
            ck.unknown_keys(lc, {"gravity", "nodal"}, entry)
            grav = ck.number(lc.get("gravity", 0.0), f"{entry}.gravity")
            nodal = np.zeros((n, 6))
            for j, nl in enumerate(lc.get("nodal") or []):
                e2 = f"{entry}.nodal[{j}]"
                ck.unknown_keys(nl, {"node", "force", "moment"}, e2)
                k = node_ref(ck.require(nl, "node", e2), f"{e2}.node")
                nodal[k, :3] += ck.vector(nl.get("force", [0.0, 0.0, 0.0]), f"{e2}.force", 3)
                nodal[k, 3:] += ck.vector(nl.get("moment", [0.0, 0.0, 0.0]), f"{e2}.moment", 3)
            load_cases[lname] = LoadCase(lname, grav, nodal)
        return load_cases

    def initial_state(self):
        """(N, 6) displacements of the saved state, or None."""
        ck, data, node_ref, n = self.ck, self.data, self.node_ref, len(self.node_ids)
        init = None
        if "initial_state" in data:
            entry = "initial_state"
            ck.unknown_keys(data[entry], {"displacements"}, entry)
            init = np.zeros((n, 6))
            for j, dv in enumerate(data[entry].get("displacements") or []):
                e2 = f"{entry}.displacements[{j}]"
                ck.unknown_keys(dv, {"node", "u"}, e2)
                k = node_ref(ck.require(dv, "node", e2), f"{e2}.node")
                init[k] = ck.vector(ck.require(dv, "u", e2), f"{e2}.u", 6)
        return init


def _check_unique(ck: Checker, ids: np.ndarray, what: str):
    if len(ids):
        uniq, counts = np.unique(ids, return_counts=True)
        if np.any(counts > 1):
            ck.fail(what, f"duplicate {what[:-1]} id {int(uniq[counts > 1][0])}")


def _check_connected(ck: Checker, model: Model):
    """Every node must carry an element, a link, a support or a mass (else it is a free mechanism)."""
    used = np.zeros(model.n_nodes, dtype=bool)
    used[model.beams.nodes.ravel()] = True
    used[model.trusses.nodes.ravel()] = True
    used[model.rigid_links.master] = True
    used[model.rigid_links.slave] = True
    if not used.all():
        nid = int(model.node_ids[np.flatnonzero(~used)[0]])
        ck.fail("nodes", f"node {nid} is connected to no element or rigid link")


# ------------------------------------------------------------------------------------------------------
# writing
# ------------------------------------------------------------------------------------------------------
def _val(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"cannot write non-finite number {v!r}")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_val(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _val(k)


def _table_lines(name: str, table: dict) -> list[str]:
    lines = [f"[{name}]"]
    for k, v in table.items():
        lines.append(f"{_key(k)} = {_val(v)}")
    return lines + [""]


def _array_lines(name: str, rows: list[dict]) -> list[str]:
    if not rows:
        return []
    return [f"{name} = ["] + [f"  {_val(r)}," for r in rows] + ["]", ""]


def dumps_model(model: Model) -> str:
    """Model -> TOML text in format version 1 (prestress written as unstressed lengths)."""
    ids = model.node_ids
    out = [
        f"format = {_val(FORMAT_NAME)}",
        f"version = {FORMAT_VERSION}",
        f"name = {_val(model.name)}",
        'units = "SI"',
        "",
    ]
    out += _array_lines("nodes", [{"id": int(i), "x": c[0], "y": c[1], "z": c[2]} for i, c in zip(ids, model.coords)])
    beams = model.beams
    out += _array_lines("beams", [
        {"id": int(beams.ids[e]), "nodes": [int(ids[a]) for a in beams.nodes[e]],
         "section": model.section_list[beams.section[e]], "orientation": beams.orientation[e].tolist()}
        for e in range(len(beams))
    ])
    tr = model.trusses
    out += _array_lines("trusses", [
        {"id": int(tr.ids[e]), "nodes": [int(ids[a]) for a in tr.nodes[e]], "A": tr.A[e], "E": tr.E[e],
         "mass_per_length": tr.mass_per_length[e], "unstressed_length": tr.unstressed_length[e],
         "tension_only": bool(tr.tension_only[e])}
        for e in range(len(tr))
    ])
    rl = model.rigid_links
    links: dict[int, dict] = {}
    for lid, m, s in zip(rl.link_id, rl.master, rl.slave):
        links.setdefault(int(lid), {"id": int(lid), "master": int(ids[m]), "slaves": []})["slaves"].append(int(ids[s]))
    out += _array_lines("rigid_links", list(links.values()))
    sup = []
    for k in range(model.n_nodes):
        row = {}
        if model.fixed[k].any():
            row["fixed"] = [DOF_NAMES[d] for d in range(6) if model.fixed[k, d]]
        if (model.springs[k] != 0).any():
            row["springs"] = {DOF_NAMES[d]: model.springs[k, d] for d in range(6) if model.springs[k, d] != 0}
        if row:
            sup.append({"node": int(ids[k]), **row})
    out += _array_lines("supports", sup)
    nm = [{"node": int(ids[k]), "mass": model.nodal_mass[k, :3].tolist(), "inertia": model.nodal_mass[k, 3:].tolist()}
          for k in range(model.n_nodes) if (model.nodal_mass[k] != 0).any()]
    out += _array_lines("nodal_masses", nm)
    for mname, m in model.materials.items():
        out += _table_lines(f"materials.{_key(mname)}", {"E": m.E, "G": m.G, "density": m.density})
    for sname, s in model.sections.items():
        tab = {"A": s.A, "Iy": s.Iy, "Iz": s.Iz, "J": s.J, "material": s.material,
               "mass_per_length": s.mass_per_length, "polar_mass_per_length": s.polar_mass_per_length}
        if s.rotary_inertia_per_length is not None:
            tab["rotary_inertia_per_length"] = s.rotary_inertia_per_length
        out += _table_lines(f"sections.{_key(sname)}", tab)
    if model.groups:
        out += _table_lines("groups", {g: [int(ids[k]) for k in v] for g, v in model.groups.items()})
    for lname, lc in model.load_cases.items():
        out.append(f"[load_cases.{_key(lname)}]")
        out.append(f"gravity = {_val(lc.gravity)}")
        rows = [{"node": int(ids[k]), "force": lc.nodal[k, :3].tolist(), "moment": lc.nodal[k, 3:].tolist()}
                for k in range(model.n_nodes) if (lc.nodal[k] != 0).any()]
        if rows:
            out += ["nodal = ["] + [f"  {_val(r)}," for r in rows] + ["]"]
        out.append("")
    if model.initial_displacement is not None:
        out.append("[initial_state]")
        rows = [{"node": int(ids[k]), "u": model.initial_displacement[k].tolist()}
                for k in range(model.n_nodes) if (model.initial_displacement[k] != 0).any()]
        out += ["displacements = ["] + [f"  {_val(r)}," for r in rows] + ["]", ""]
    if model.metadata:  # tables last: a table header before the top-level arrays would swallow them
        out += _nested_table_lines("metadata", model.metadata)
    return "\n".join(out)


def _nested_table_lines(name: str, table: dict) -> list[str]:
    flat = {k: v for k, v in table.items() if not isinstance(v, dict)}
    lines = _table_lines(name, flat)
    for k, v in table.items():
        if isinstance(v, dict):
            lines += _nested_table_lines(f"{name}.{_key(k)}", v)
    return lines


def save_model(model: Model, path: str | Path) -> None:
    """Write ``model`` to ``path`` (TOML, format version 1)."""
    Path(path).write_text(dumps_model(model))
