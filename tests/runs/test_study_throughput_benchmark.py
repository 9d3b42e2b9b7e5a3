"""``benchmarks/study_throughput.py`` runs (a smoke run on models/small_suspension: the study's own batches
through the run layer's concurrent path, both layouts of one block, the summary's keys). What it measures
is the benchmark's business, never a timed test's: only that the numbers exist and are consistent."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_study_throughput_smoke(tmp_path):
    out = tmp_path / "bench.json"
    cmd = [sys.executable, str(ROOT / "benchmarks/study_throughput.py"), "--json", str(out), "--model",
           str(ROOT / "models/small_suspension/model.toml"), "--aero", str(ROOT / "models/aero/truss_girder_synthetic_rf.toml"),
           "--speeds", "85,95,105", "--damped-speeds", "95,105", "--dampings", "0", "--modes", "50",
           "--geometries", "stress-stiffening", "--duration", "0.5", "--repeat", "1", "--threads", "2",
           "--warm-cache", "--workdir", str(tmp_path / "work")]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    res = json.loads(out.read_text())
    rows = res["per_configuration"]
    assert {(row["batch"], row["requested_layout"], row["threads"]) for row in rows} == {
        ("one_block", "auto", 2), ("one_block", "auto", 1), ("one_block", "cooperative", 2), ("study", "auto", 2)}
    for row in rows:
        # (default_lanes: 2 lanes hold 2 cases; 3 cases on 2 threads: two blocks of 2, a thread each)
        lanes = {("auto", 2, 2): 2, ("auto", 1, 2): 2, ("auto", 2, 3): 2, ("cooperative", 2, 2): 2}
        assert row["lanes"] == lanes[row["requested_layout"], row["threads"], row["cases"]], row
        assert row["layout"] == ("cooperative" if row["requested_layout"] == "cooperative" else "blocks")
        assert row["run_wall_s"] > 0 and row["compile_s"] >= 0
        assert row["simulated_s"] == pytest.approx(0.5, rel=0.05)
        assert row["wall_s_per_sim_s"] == pytest.approx(row["run_wall_s"] / row["simulated_s"])
    assert {row["cases"] for row in rows} == {2, 3}
    assert res["undamped_s_per_sim_s"] > 0  # (of the last geometry given: stress stiffening here)
    assert res["single_block_speedup"] == res["single_block_speedups"]["stress-stiffening xi=0"]["median"] > 0
    assert res["cooperative_speedups"]["stress-stiffening xi=0"]["median"] > 0
    assert res["full_study_minutes_predicted"] > res["frequency_domain_s"] / 60.0
