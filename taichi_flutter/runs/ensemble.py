"""The ensemble file of a sweep, ``OUTDIR/ensemble.nc``: every case of every batch results file in one
netCDF-4 file (xarray + h5netcdf), stacked along ``case``.

    import xarray as xr
    ens = xr.open_dataset("out/ensemble.nc", engine="h5netcdf")               # the primary recorder
    ens["data"].sel(channel=ens.channel_label == "node 6 rx")                 # (case, time, 1) rad
    ens.where(ens.geometry == "large-deformation", drop=True)                 # per-case coordinates
    deck = xr.open_dataset("out/ensemble.nc", engine="h5netcdf", group="recorders/deck")

Layout (``docs/sweeps.md``): the root holds the primary recorder (``mid`` when there is one, else the
first by name) as ``data`` (case, time, channel); every other recorder is the group ``recorders/<name>``
with the same variables. Each group carries the per-case coordinates (``wind_speed``, ``damping_ratio``,
``geometry``, ``integrator``, ``rf_sha256``, ``perturbation``, ``batch``, ``spec_sha256``,
``case_in_batch``, ``model_sha256``, ``dt``, ``unstable`` and the per-case parameters every batch has) and
the channel coordinates of the results file (``channel_label``, ``channel_units``, ...).

Batches stack along ``case`` only when they share each recorder's sampling grid (the same sample times, to
round-off: :data:`GRID_RTOL`; the ensemble's ``time`` is the first batch's) and channels; otherwise :func:`build_ensemble` refuses, naming the two batch files and what
differs (a sweep with ``--dt auto`` over geometries whose critical steps differ: give ``--dt``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_flutter.errors import UserError
from taichi_flutter.time.results import RunResults, read_results

__all__ = ["build_ensemble", "PRIMARY_RECORDER", "CASE_COORDINATES"]

PRIMARY_RECORDER = "mid"
"""The recorder placed at the root of the ensemble when the batches have it (the default mid-span one)."""

CASE_COORDINATES = ("wind_speed", "damping_ratio", "geometry", "integrator", "rf_sha256", "perturbation",
                    "batch", "spec_sha256", "case_in_batch", "model_sha256", "dt", "unstable")
"""Per-case coordinates every group of the ensemble carries (others: the per-case parameters every batch
file has, e.g. rayleigh_alpha)."""

_UNITS = {"wind_speed": "m/s", "damping_ratio": "1", "dt": "s", "case_in_batch": "1", "unstable": "1"}
_DESCRIPTIONS = {
    "wind_speed": "mean wind speed (NaN: no wind)",
    "damping_ratio": "Rayleigh damping ratio at the two damping modes (NaN: coefficients given directly)",
    "geometry": "linear, stress-stiffening or large-deformation",
    "integrator": "explicit, newmark, hht or generalized-alpha",
    "rf_sha256": "SHA-256 of the rational-function aerodynamic model ('' without wind)",
    "perturbation": "initial perturbation of the case",
    "batch": "batch (results file stem under OUTDIR/batches) the case ran in",
    "spec_sha256": "SHA-256 of the batch's run specification ('' when the file records none)",
    "case_in_batch": "index of the case in its batch results file",
    "model_sha256": "SHA-256 of the model file",
    "dt": "time step of the case's batch",
    "unstable": "1: the solver stopped the case (state out of bounds, see the batch file's /instabilities)",
}


@dataclass(frozen=True)
class _Batch:
    path: Path
    name: str
    res: RunResults


def _per_case(batch: _Batch) -> dict:
    """The coordinates of CASE_COORDINATES for one batch, each a (C,) array."""
    res, C = batch.res, batch.res.n_cases
    a = res.attrs

    def full(value):
        return np.array([value] * C, dtype=object if isinstance(value, str) else None)

    unstable = np.zeros(C, dtype=np.int8)
    unstable[np.asarray(res.instabilities.get("case", []), dtype=np.int64)] = 1
    cases = res.cases
    return {
        "wind_speed": np.asarray(cases.get("wind_speed", np.full(C, np.nan)), dtype=float),
        "damping_ratio": np.asarray(cases.get("damping_ratio", np.full(C, np.nan)), dtype=float),
        "geometry": full(str(a.get("geometry", ""))),
        "integrator": full(str(a.get("integrator", "explicit"))),
        "rf_sha256": full(str(a.get("rf_sha256", ""))),
        "perturbation": np.asarray(cases.get("perturbation", full("")), dtype=object),
        "batch": full(batch.name),
        "spec_sha256": full(str(a.get("spec_sha256", ""))),
        "case_in_batch": np.arange(C, dtype=np.int64),
        "model_sha256": full(str(a.get("model_sha256", ""))),
        "dt": full(float(a["dt"])).astype(float),
        "unstable": unstable,
    }


GRID_RTOL = 1e-6
"""Sample times of two batches are one grid when they agree to this fraction of the sampling interval: the
solver accumulates time per kernel-launch segment (checkpoints split a run into segments), so the same
steps can carry times that differ in the last bits (measured: 1.4e-17 s at dt = 8.4e-5 s)."""


def same_grid(t0, t1) -> bool:
    t0, t1 = np.asarray(t0), np.asarray(t1)
    if t0.shape != t1.shape:
        return False
    if t0.size < 2:
        return bool(np.array_equal(t0, t1))
    return bool(np.abs(t0 - t1).max() <= GRID_RTOL * float(np.min(np.diff(t0))))


def _check_grids(batches: list[_Batch]) -> list[str]:
    """The recorder names common to all batches, after checking each shares its sampling grid and channels."""
    ref = batches[0]
    names = sorted(ref.res.recorders)
    for b in batches[1:]:
        if sorted(b.res.recorders) != names:
            raise UserError(f"ensemble: {ref.path} has recorders {', '.join(names)} but {b.path} has "
                            f"{', '.join(sorted(b.res.recorders))}: the batches of one ensemble need the same recorders")
        for name in names:
            r0, r1 = ref.res.recorders[name], b.res.recorders[name]
            if r0.labels != r1.labels:
                raise UserError(f"ensemble: recorder {name!r}: {ref.path} records {r0.labels} but {b.path} "
                                f"records {r1.labels}: the batches need the same channels")
            if not same_grid(r0.t, r1.t):
                def grid(r):
                    step = (r.t[1] - r.t[0]) if len(r.t) > 1 else float("nan")
                    return f"{len(r.t)} samples, {r.t[0]:.9g} to {r.t[-1]:.9g} s, every {step:.9g} s"
                raise UserError(f"ensemble: recorder {name!r}: {ref.path} has {grid(r0)} but {b.path} has "
                                f"{grid(r1)}: batches stack along 'case' only on one sampling grid (give the sweep "
                                f"one --dt for all geometries, or record every N steps of the same dt)")
    return names


def _case_parameters(batches: list[_Batch]) -> dict:
    """Per-case parameters of /cases that every batch has (besides CASE_COORDINATES), concatenated."""
    keys = set(batches[0].res.cases)
    for b in batches[1:]:
        keys &= set(b.res.cases)
    out = {}
    for key in sorted(keys - set(CASE_COORDINATES)):
        parts = [np.asarray(b.res.cases[key]) for b in batches]
        if len({p.shape[1:] for p in parts}) != 1 or len({p.dtype.kind == "O" for p in parts}) != 1:
            continue  # shapes or kinds that do not stack (not a per-case scalar in every batch)
        out[key] = (np.concatenate(parts), batches[0].res.case_units.get(key))
    return out


def _dataset(batches: list[_Batch], name: str, coords: dict, params: dict):
    import xarray as xr

    recs = [b.res.recorders[name] for b in batches]
    r0 = recs[0]
    data = np.concatenate([np.asarray(r.data, dtype=np.float64) for r in recs], axis=0)
    units = sorted(set(r0.units))
    case_coords = {}
    for key, values in coords.items():
        attrs = {"description": _DESCRIPTIONS[key]}
        if key in _UNITS:
            attrs["units"] = _UNITS[key]
        case_coords[key] = ("case", values, attrs)
    for key, (values, unit) in params.items():
        case_coords[key] = (("case",) + tuple(f"{key}_dim{i}" for i in range(values.ndim - 1)), values,
                            {"units": unit} if unit else {})
    ds = xr.Dataset(
        {"data": (("case", "time", "channel"), data,
                  {"units": units[0] if len(units) == 1 else "per channel: see channel_units",
                   "description": f"recorder {name!r}: recorded history, dims (case, time, channel)"})},
        coords={
            "case": ("case", np.arange(data.shape[0], dtype=np.int64), {"units": "1", "description": "case index"}),
            "time": ("time", np.asarray(r0.t, dtype=np.float64), {"units": "s", "description": "sample times"}),
            "channel": ("channel", np.arange(len(r0.dof), dtype=np.int64), {"units": "1"}),
            "channel_label": ("channel", np.array(r0.labels, dtype=object), {"description": "'node <id> <dof>'"}),
            "channel_units": ("channel", np.array(r0.units, dtype=object)),
            "channel_dof": ("channel", np.array(r0.dof, dtype=object)),
            "channel_node_id": ("channel", np.asarray(r0.node_id, dtype=np.int64), {"units": "1"}),
            **case_coords,
        },
        attrs={"recorder": name, "every": int(r0.every)},
    )
    return ds


def build_ensemble(batch_files, out, attrs: dict | None = None) -> Path:
    """Write ``out`` (netCDF-4, atomically) from the batch results files, in the given order (the case
    order of the ensemble). ``attrs``: root attributes to add (e.g. the sweep's command line)."""
    files = [Path(p) for p in batch_files]
    if not files:
        raise UserError(f"ensemble {out}: no batch results files")
    batches = []
    for p in files:
        try:
            batches.append(_Batch(p, p.stem, read_results(p)))
        except (OSError, ValueError) as exc:
            raise UserError(f"ensemble: {p}: {exc}") from None
    names = _check_grids(batches)
    per_case = [_per_case(b) for b in batches]
    coords = {key: np.concatenate([pc[key] for pc in per_case]) for key in CASE_COORDINATES}
    params = _case_parameters(batches)
    primary = PRIMARY_RECORDER if PRIMARY_RECORDER in names else names[0]
    a0 = batches[0].res.attrs
    root_attrs = {"title": "taichi-flutter sweep ensemble", "Conventions": "CF-1.8",
                  "package": "taichi-flutter", "package_version": str(a0.get("package_version", "")),
                  "model_name": str(a0.get("model_name", "")), "batches": len(batches),
                  "recorders": ",".join([primary] + [n for n in names if n != primary]),
                  **(attrs or {})}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    try:
        mode = "w"
        for name in [primary] + [n for n in names if n != primary]:
            ds = _dataset(batches, name, coords, params)
            if name == primary:
                ds.attrs.update(root_attrs)
            ds.to_netcdf(tmp, mode=mode, engine="h5netcdf", group=None if name == primary else f"recorders/{name}",
                         encoding={"data": {"zlib": True, "complevel": 1, "shuffle": True}})
            mode = "a"
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out
