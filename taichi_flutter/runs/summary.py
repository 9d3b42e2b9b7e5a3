"""The JSON summary of a run's results file (``taichi-flutter run --json``, keys in ``docs/cli.md``)."""

from __future__ import annotations

import numpy as np


def _plain(x):
    """A JSON-friendly scalar (NaN -> None)."""
    x = x.item() if hasattr(x, "item") else x
    return None if isinstance(x, float) and not np.isfinite(x) else x


def _half_range(x) -> float:
    """Half the peak-to-peak range of the finite samples (an implicit case that failed has NaN after)."""
    x = x[np.isfinite(x)]
    return float(0.5 * np.ptp(x)) if x.size else None


def run_summary(res, out, ckpt_path=None, n_ckpt: int = 0, extra: dict | None = None, failures=()) -> dict:
    """The summary of results ``res`` written to ``out``; ``failures`` (CaseFailure, in the order of
    ``res.instabilities``) add each instability's step and reason."""
    a = res.attrs
    C = res.n_cases
    unstable = set(int(i) for i in res.instabilities.get("case", []))
    cases = []
    for c in range(C):
        entry = {k: _plain(v[c]) for k, v in res.cases.items()}
        amp, amp_end = {}, {}
        for name, rd in res.recorders.items():
            if len(rd.dof) <= 12 and rd.data.shape[1]:
                x = rd.data[c]
                tail = x[-max(1, x.shape[0] // 4):]
                amp[name] = {lab: _half_range(x[:, k]) for k, lab in enumerate(rd.labels)}
                amp_end[name] = {lab: _half_range(tail[:, k]) for k, lab in enumerate(rd.labels)}
        entry["amplitude"] = amp
        entry["amplitude_last_quarter"] = amp_end
        entry["unstable"] = c in unstable
        cases.append(entry)
    summary = {
        "results": str(out), "checkpoint": str(ckpt_path) if ckpt_path else None, "checkpoints_written": n_ckpt,
        "model": a["model_name"], "model_path": a["model_path"], "model_sha256": a["model_sha256"],
        "spec_sha256": a.get("spec_sha256"),
        "geometry": a["geometry"], "integrator": a.get("integrator", "explicit"), "dt": a["dt"],
        "dt_limit": a.get("dt_limit"), "n_steps": a["n_steps"],
        "duration": a["duration"], "n_cases": C, "wall_s": a["wall_s_total"], "run_wall_s": a["run_wall_s"],
        "compile_s": a.get("compile_s"), "case_steps_per_s": a["case_steps_per_s"],
        "memory_device_bytes": a.get("memory_device_bytes"), "resumed_from_time": a.get("resumed_from_time"),
        "units": {"dt": "s", "duration": "s", "wind_speed": "m/s (null: no wind)",
                  "amplitude": "half the peak-to-peak range of each channel over the record (m, rad, m/s, rad/s)"},
        "recorders": {name: {"channels": rd.labels, "n_samples": int(len(rd.t)), "every": rd.every}
                      for name, rd in res.recorders.items()},
        "instabilities": [{"case": int(c), "time": float(t), "node_id": int(n)} for c, t, n in
                          zip(res.instabilities["case"], res.instabilities["time"], res.instabilities["node_id"])],
        "plugins": [p["report"] for p in res.plugins],
        "cases": cases,
    }
    for entry, f in zip(summary["instabilities"], failures):
        entry["step"], entry["reason"] = f.step, f.reason
    summary.update(extra or {})
    return summary
