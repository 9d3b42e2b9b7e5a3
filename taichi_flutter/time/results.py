"""Results files of explicit runs: HDF5, self-describing, readable without this package.

Layout (``docs/results-file.md``): root attributes with the metadata (format, package version, model path
and SHA-256, geometry, dt, timing, ...); ``/cases`` per-case parameters; ``/recorders/<name>`` with
``data`` of dims (case, time, channel), the time vector and the channel labels (node id, dof, units) as
HDF5 dimension scales; ``/instabilities``; ``/plugins/<k>`` (the plug-in reports); ``/model`` (node ids and
reference coordinates); and, in checkpoint files only, ``/checkpoint`` (the full solver state).

SI units and radians; every dataset carries a ``units`` attribute.

``write_results(path, results)`` / ``read_results(path)`` round-trip a :class:`RunResults` exactly
(float64 data are stored as float64). ``write_checkpoint`` / ``read_checkpoint`` add the solver state of
:meth:`taichi_flutter.time.explicit.ExplicitSolver.checkpoint`. Files are written to a temporary name and
renamed, so an interrupted write never leaves a half-written file behind.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["FORMAT", "FORMAT_VERSION", "RecorderData", "RunResults", "write_results", "read_results",
           "write_checkpoint", "read_checkpoint", "file_sha256", "DOF_UNITS"]

FORMAT = "taichi-flutter-results"
FORMAT_VERSION = 1

DOF_UNITS = {"ux": "m", "uy": "m", "uz": "m", "rx": "rad", "ry": "rad", "rz": "rad",
             "vx": "m/s", "vy": "m/s", "vz": "m/s", "wx": "rad/s", "wy": "rad/s", "wz": "rad/s",
             "lift": "N", "drag": "N", "moment": "N m", "hdot": "m/s", "pdot": "m/s", "alphadot": "rad/s"}
DOF_MEANING = ("ux uy uz: displacement from the reference geometry (m); rx ry rz: components of the rotation "
               "vector log(R) from the reference (rad); vx vy vz: velocity (m/s); wx wy wz: spatial angular "
               "velocity (rad/s); velocities at the half step before the sample (central differences)")

_STR = None  # h5py string dtype, set on first use


def _h5py():
    import h5py

    global _STR
    if _STR is None:
        _STR = h5py.string_dtype("utf-8")
    return h5py


def file_sha256(path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass
class RecorderData:
    """One recorder's history: ``data`` (C, T, K) sampled at ``t`` (T,) s; channel k is DOF ``dof[k]`` of
    node ``node_id[k]`` (user id; ``node_index`` 0-based); sampled every ``every`` steps."""

    name: str
    t: np.ndarray
    data: np.ndarray
    node_index: np.ndarray
    node_id: np.ndarray
    dof: list
    every: int = 1

    @classmethod
    def from_recorder(cls, rec, model) -> "RecorderData":
        """The history of an explicit-solver :class:`~taichi_flutter.time.explicit.Recorder` after a run."""
        from taichi_flutter.time.explicit import channel_dof_name

        nodes = np.array([n for n, _ in rec.channels], dtype=np.int64)
        return cls(rec.name, rec.t, rec.data, nodes, model.node_ids[nodes].astype(np.int64),
                   [channel_dof_name(c) for _, c in rec.channels], rec.every)

    @property
    def labels(self) -> list:
        return [f"node {int(n)} {d}" for n, d in zip(self.node_id, self.dof)]

    @property
    def units(self) -> list:
        return [DOF_UNITS[d] for d in self.dof]

    def channel(self, node_id: int, dof: str) -> int:
        """Index of the channel of (user node id, dof)."""
        for k, (n, d) in enumerate(zip(self.node_id, self.dof)):
            if int(n) == int(node_id) and d == dof:
                return k
        raise KeyError(f"recorder {self.name!r} has no channel node {node_id} {dof}")

    def series(self, node_id: int, dof: str) -> np.ndarray:
        """(C, T) history of one channel."""
        return self.data[:, :, self.channel(node_id, dof)]


@dataclass
class RunResults:
    """Everything a results file holds (see the module docstring and ``docs/results-file.md``).

    attrs : scalar metadata (str, int, float, bool; None values are not written)
    cases : per-case parameters, each a (C,) array (numbers or strings); ``case_units`` their units
    recorders : name -> :class:`RecorderData`
    instabilities : ``case``, ``step``, ``time`` (s), ``node_id``, ``node_index``: (I,) arrays
    plugins : one dict per plug-in: ``name`` (class), ``report`` (its JSON-serialisable ``report()``),
        optional array entries (e.g. ``tracked_amplitude`` (C, n_deck)) and ``units`` {entry: units}
    node_ids, coords : (N,) user node ids and (N, 3) reference coordinates (m)
    """

    attrs: dict
    cases: dict
    recorders: dict
    instabilities: dict = field(default_factory=dict)
    plugins: list = field(default_factory=list)
    case_units: dict = field(default_factory=dict)
    node_ids: np.ndarray | None = None
    coords: np.ndarray | None = None

    @property
    def n_cases(self) -> int:
        return int(self.attrs.get("n_cases", 0))


# ------------------------------------------------------------------------------------------------------
# writing
# ------------------------------------------------------------------------------------------------------
def _attr(obj, key, value):
    if value is None:
        return
    if isinstance(value, (dict, list, tuple)):
        obj.attrs[key] = json.dumps(value, default=_json_default)
    elif isinstance(value, (bool, np.bool_)):
        obj.attrs[key] = np.bool_(value)
    elif isinstance(value, str):
        obj.attrs[key] = value
    else:
        obj.attrs[key] = value


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _dataset(group, name, value, units=None, description=None, big=False):
    _h5py()
    a = np.asarray(value)
    if a.dtype.kind in "UO":
        ds = group.create_dataset(name, data=np.array([str(x) for x in a.reshape(-1)], dtype=object).reshape(a.shape),
                                  dtype=_STR)
    elif big and a.size > 0:
        ds = group.create_dataset(name, data=a, chunks=True, compression="gzip", compression_opts=1, shuffle=True)
    else:
        ds = group.create_dataset(name, data=a)
    if units is not None:
        ds.attrs["units"] = units
    if description:
        ds.attrs["description"] = description
    return ds


def _scale(group, name, values, units, description):
    """The dimension ``name`` of ``group`` (an HDF5 dimension scale, i.e. a netCDF-4 coordinate variable),
    created on first use. Each group holds the scales of its own dimensions: netCDF sees a dimension only
    in the group that defines it and in that group's subgroups, never in a sibling."""
    if name in group:
        return group[name]
    ds = _dataset(group, name, values, units=units, description=description)
    ds.make_scale(name)
    return ds


def _index_scale(group, name, n, description=None):
    return _scale(group, name, np.arange(n, dtype=np.int64), "1", description or f"{name} index (0-based)")


def _attach(ds, scales):
    """Attach one dimension scale per axis of ``ds`` (dims labelled with the scales' names)."""
    for i, sc in enumerate(scales):
        ds.dims[i].attach_scale(sc)
        ds.dims[i].label = sc.name.rsplit("/", 1)[-1]


def _generic_dims(group, key, shape, n_cases, named=None):
    """Scales for an array without a fixed layout (plug-in entries, checkpoint states): the names in
    ``named`` when given, else 'case' for a first axis of the number of cases and '<key>_dim<i>' otherwise."""
    names = list(named) if named else ["case" if (i == 0 and n == n_cases) else f"{key}_dim{i}"
                                       for i, n in enumerate(shape)]
    out = []
    for name, n in zip(names, shape):
        sc = _index_scale(group, name, n, "case index" if name == "case" else None)
        if sc.shape != (n,):
            sc = _index_scale(group, f"{key}_{name}", n)
        out.append(sc)
    return out


def _write_tree(group, tree: dict, n_cases: int):
    """Nested dict of arrays/scalars -> groups and datasets (for plug-in states), each axis a dimension."""
    for key, value in tree.items():
        if isinstance(value, dict):
            _write_tree(group.create_group(str(key)), value, n_cases)
        else:
            a = np.asarray(value)
            ds = _dataset(group, str(key), a, big=a.size > 4096)
            _attach(ds, _generic_dims(group, str(key), a.shape, n_cases))


def _is_scale(ds) -> bool:
    """A dimension (coordinate) dataset this module added for netCDF: skipped when reading arrays back."""
    return ds.attrs.get("CLASS") == b"DIMENSION_SCALE"


def _read_tree(group) -> dict:
    h5py = _h5py()
    out = {}
    for key, obj in group.items():
        if isinstance(obj, h5py.Group):
            out[key] = _read_tree(obj)
        elif not _is_scale(obj):
            out[key] = _read_dataset(obj)
    return out


def _read_dataset(ds):
    if ds.dtype.kind == "O" or (ds.dtype.kind == "S"):
        a = ds.asstr()[()]
        return np.asarray(a, dtype=object) if np.ndim(a) else str(a)
    return ds[()]


PLUGIN_DIMS = {"tracked_amplitude": ("case", "deck_node"), "deck_node_id": ("deck_node",)}
"""Dimension names of the plug-in entries this package writes (others: :func:`_generic_dims`)."""

CASE_DESCRIPTION = "case index (0-based), the same in every group"


def _write(f, res: RunResults):
    _attr(f, "format", FORMAT)
    _attr(f, "format_version", FORMAT_VERSION)
    for key, value in res.attrs.items():
        if key in ("format", "format_version"):
            continue
        _attr(f, key, value)
    C = int(res.attrs.get("n_cases", len(next(iter(res.cases.values()))) if res.cases else 0))

    cases = f.create_group("cases")
    cases.attrs["description"] = "per-case parameters, one entry per case (index along the 'case' dimension)"
    case_ds = _index_scale(cases, "case", C, CASE_DESCRIPTION)
    for key, value in res.cases.items():
        if key == "case":
            continue
        a = np.asarray(value)
        if a.shape[:1] != (C,):
            raise ValueError(f"case parameter {key!r} has shape {a.shape}, expected ({C}, ...)")
        ds = _dataset(cases, key, a, units=res.case_units.get(key))
        _attach(ds, [case_ds] + _generic_dims(cases, key, a.shape[1:], -1))

    recs = f.create_group("recorders")
    recs.attrs["description"] = DOF_MEANING
    for name, rec in res.recorders.items():
        _write_recorder(recs.create_group(name), rec, C)

    ins = f.create_group("instabilities")
    ins.attrs["description"] = ("cases stopped because their state left the bounds (non-finite, displacement "
                                "or angular velocity too large): reset to the initial state and frozen")
    units = {"case": "1", "step": "1", "time": "s", "node_id": "1", "node_index": "1"}
    columns = {key: np.asarray(res.instabilities.get(key, []), dtype=np.float64 if key == "time" else np.int64)
               for key in units}
    ins_dim = _index_scale(ins, "instability", len(columns["case"]), "instability index (0-based)")
    for key, a in columns.items():
        _attach(_dataset(ins, key, a, units=units[key]), [ins_dim])

    pg = f.create_group("plugins")
    pg.attrs["description"] = "external-force plug-ins: report_json is each plug-in's report() as JSON"
    for k, pl in enumerate(res.plugins):
        g = pg.create_group(str(k))
        _attr(g, "name", pl.get("name", ""))
        g.attrs["report_json"] = json.dumps(pl.get("report", {}), default=_json_default)
        units = pl.get("units", {})
        for key, value in pl.items():
            if key in ("name", "report", "units"):
                continue
            a = np.asarray(value)
            ds = _dataset(g, key, a, units=units.get(key))
            named = PLUGIN_DIMS.get(key) if len(PLUGIN_DIMS.get(key, ())) == a.ndim else None
            _attach(ds, _generic_dims(g, key, a.shape, C, named))

    if res.node_ids is not None:
        m = f.create_group("model")
        m.attrs["description"] = "node ids and reference coordinates of the model (x along the bridge, z up)"
        node = _index_scale(m, "node", len(res.node_ids), "0-based node index")
        axis = _scale(m, "axis", np.array(["x", "y", "z"], dtype=object), "1",
                      "global axis: x along the bridge, y across (wind along +y), z up")
        _attach(_dataset(m, "node_ids", np.asarray(res.node_ids, dtype=np.int64), units="1",
                         description="user node id"), [node])
        _attach(_dataset(m, "coords", np.asarray(res.coords, dtype=np.float64), units="m",
                         description="reference coordinates"), [node, axis])


def _write_recorder(g, rec: RecorderData, C: int):
    """One ``/recorders/<name>`` group, self-contained for netCDF: its own case, time and channel
    dimensions; the channel labels are coordinates of ``data``."""
    g.attrs["every"] = int(rec.every)
    data = np.asarray(rec.data, dtype=np.float64)
    T, K = len(rec.t), len(rec.dof)
    if data.shape != (C, T, K):
        raise ValueError(f"recorder {rec.name!r}: data shape {data.shape}, expected {(C, T, K)}")
    case = _index_scale(g, "case", C, CASE_DESCRIPTION)
    t = _scale(g, "time", np.asarray(rec.t, dtype=np.float64), "s", "sample times")
    ch = _index_scale(g, "channel", K, "channel index")
    labels = {
        "node_id": (np.asarray(rec.node_id, dtype=np.int64), "1", "user node id of the channel"),
        "node_index": (np.asarray(rec.node_index, dtype=np.int64), "1", "0-based node index of the channel"),
        "dof": (np.array(list(rec.dof), dtype=object), "1", DOF_MEANING),
        "label": (np.array(rec.labels, dtype=object), "1", "'node <id> <dof>'"),
        "units": (np.array(rec.units, dtype=object), "1", "units of each channel"),
    }
    for key, (arr, unit, desc) in labels.items():
        _attach(_dataset(g, "channel_" + key, arr, units=unit, description=desc), [ch])
    d = _dataset(g, "data", data, units="per channel: see channel_units", big=True,
                 description="recorded history, dims (case, time, channel)")
    d.attrs["dims"] = "case,time,channel"
    d.attrs["coordinates"] = " ".join("channel_" + key for key in labels)
    _attach(d, [case, t, ch])


def _atomic(path, writer):
    h5py = _h5py()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    # built in memory, then written with plain file I/O: a full disk is then an OSError of ours, not an
    # HDF5 write failure (which leaves h5py objects that cannot be closed and crashes the process at exit)
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as f:
        writer(f)
    try:
        with open(tmp, "wb") as out:
            out.write(buffer.getbuffer())
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_results(path, res: RunResults) -> Path:
    """Write ``res`` to ``path`` (HDF5; replaced atomically)."""
    _atomic(path, lambda f: _write(f, res))
    return Path(path)


# ------------------------------------------------------------------------------------------------------
# reading
# ------------------------------------------------------------------------------------------------------
def _read(f) -> RunResults:
    h5py = _h5py()
    if f.attrs.get("format") != FORMAT:
        raise ValueError(f"{f.filename}: not a {FORMAT} file (format attribute {f.attrs.get('format')!r})")
    attrs = {}
    for key, value in f.attrs.items():
        if isinstance(value, bytes):
            value = value.decode()
        if isinstance(value, np.generic):
            value = value.item()
        attrs[key] = value
    cases, case_units = {}, {}
    for key, ds in f["cases"].items():
        if key == "case":
            continue
        cases[key] = _read_dataset(ds)
        if "units" in ds.attrs:
            case_units[key] = ds.attrs["units"]
    recorders = {}
    for name, g in f["recorders"].items():
        recorders[name] = RecorderData(
            name=name, t=g["time"][()], data=g["data"][()], node_index=g["channel_node_index"][()],
            node_id=g["channel_node_id"][()], dof=[str(d) for d in g["channel_dof"].asstr()[()]],
            every=int(g.attrs["every"]))
    ins = {key: ds[()] for key, ds in f["instabilities"].items() if not _is_scale(ds)}
    plugins = []
    for k in sorted(f["plugins"].keys(), key=int):
        g = f["plugins"][k]
        entry = {"name": g.attrs.get("name", ""), "report": json.loads(g.attrs["report_json"])}
        units = {}
        for key, ds in g.items():
            if isinstance(ds, h5py.Dataset) and not _is_scale(ds):
                entry[key] = _read_dataset(ds)
                if "units" in ds.attrs:
                    units[key] = ds.attrs["units"]
        if units:
            entry["units"] = units
        plugins.append(entry)
    node_ids = f["model/node_ids"][()] if "model" in f else None
    coords = f["model/coords"][()] if "model" in f else None
    return RunResults(attrs=attrs, cases=cases, recorders=recorders, instabilities=ins, plugins=plugins,
                      case_units=case_units, node_ids=node_ids, coords=coords)


def read_results(path) -> RunResults:
    """Read a results (or checkpoint) file written by :func:`write_results`."""
    h5py = _h5py()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such results file")
    with h5py.File(path, "r") as f:
        return _read(f)


# ------------------------------------------------------------------------------------------------------
# checkpoints
# ------------------------------------------------------------------------------------------------------
def write_checkpoint(path, res: RunResults, checkpoint: dict, config: dict) -> Path:
    """A results file of the run so far (``attrs['complete']`` False) plus ``/checkpoint``: the solver
    state (``ExplicitSolver.checkpoint()``: ``state``, ``fields``, ``plugins``) and ``config`` (the run's
    options, JSON: a resume checks them)."""

    def writer(f):
        _write(f, res)
        g = f.create_group("checkpoint")
        st = checkpoint["state"]
        g.attrs["t"] = float(st.t)
        g.attrs["step"] = int(st.step)
        g.attrs["started"] = bool(st.started)
        g.attrs["config_json"] = json.dumps(config, sort_keys=True, default=_json_default)
        g.attrs["description"] = ("full explicit-solver state at step 'step' (time 't'): translations u (m), "
                                  "rotations R, velocities v (m/s) and spatial angular velocities omega (rad/s) "
                                  "at the previous half step, device fields and plug-in states; the recorders "
                                  "hold every sample of a step < 'step'")
        s = g.create_group("state")
        C = int(np.shape(st.u)[0])
        for key, unit, dims in (("u", "m", ("case", "node", "component")), ("R", "1", ("case", "node", "row", "column")),
                                ("v", "m/s", ("case", "node", "component")),
                                ("omega", "rad/s", ("case", "node", "component"))):
            a = np.asarray(getattr(st, key))
            _attach(_dataset(s, key, a, units=unit, big=True), _generic_dims(s, key, a.shape, C, dims))
        _write_tree(g.create_group("fields"), checkpoint.get("fields", {}), C)
        pg = g.create_group("plugins")
        for k, pst in enumerate(checkpoint.get("plugins", [])):
            _write_tree(pg.create_group(str(k)), pst, C)

    _atomic(path, writer)
    return Path(path)


def read_checkpoint(path):
    """``(results_so_far, checkpoint, config)`` from a file of :func:`write_checkpoint`; ``checkpoint`` is
    what ``ExplicitSolver.restore`` takes."""
    h5py = _h5py()
    from .explicit import ExplicitState

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint file")
    with h5py.File(path, "r") as f:
        res = _read(f)
        if "checkpoint" not in f:
            raise ValueError(f"{path}: no /checkpoint group (not a checkpoint file)")
        g = f["checkpoint"]
        s = g["state"]
        state = ExplicitState(s["u"][()], s["R"][()], s["v"][()], s["omega"][()], float(g.attrs["t"]),
                              int(g.attrs["step"]), bool(g.attrs["started"]))
        ckpt = {"state": state, "fields": _read_tree(g["fields"]),
                "plugins": [_read_tree(g["plugins"][k]) for k in sorted(g["plugins"].keys(), key=int)]}
        config = json.loads(g.attrs["config_json"])
    return res, ckpt, config
