"""experiments/geometric_nonlinearity_sensitivity.py --quick (small_suspension, 2 speeds, 30 s) end to end: every
promised file, one row per variant and speed, LD - SS differences that are the differences of the two
geometries' own numbers, and the variants' model files differing from the shipped model only in what the
variant changes. Slow (two small studies: ~3-5 min on the 2-core machine)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from taichi_flutter.model.toml_io import load_model
from tests.helpers.paths import ROOT, SMALL_MODEL

SCRIPT = ROOT / "experiments" / "geometric_nonlinearity_sensitivity.py"


def test_bad_variant_is_refused_before_running(tmp_path):
    r = subprocess.run([sys.executable, str(SCRIPT), "--variants", "baseline,nope", "--out", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--variants 'baseline,nope'" in r.stderr and "nope" in r.stderr
    r = subprocess.run([sys.executable, str(SCRIPT), "--duration", "-1", "--out", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--duration" in r.stderr


@pytest.mark.slow
def test_quick_sensitivity_writes_its_table(tmp_path):
    r = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--variants", "baseline,hangers_tc",
                        "--out", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    name = "geometric_nonlinearity_sensitivity"
    for suffix in (".json", ".md", ".png"):
        assert (tmp_path / f"{name}{suffix}").is_file()
    out = json.loads((tmp_path / f"{name}.json").read_text())
    rows = out["rows"]
    assert [(r["variant"], r["speed"]) for r in rows] == [(v, u) for v in ("baseline", "hangers_tc")
                                                          for u in out["speeds"]]
    for r in rows:
        ss, ld, d = r["stress_stiffening"], r["large_deformation"], r["ld_minus_ss"]
        if ss.get("alpha_amplitude_deg") is not None and ld.get("alpha_amplitude_deg") is not None:
            assert d["alpha_amplitude_deg"] == pytest.approx(ld["alpha_amplitude_deg"] - ss["alpha_amplitude_deg"])
    shipped, tc = load_model(SMALL_MODEL), load_model(tmp_path / "hangers_tc" / "model.toml")
    changed = np.flatnonzero(shipped.trusses.tension_only != tc.trusses.tension_only)
    assert len(changed) == len(shipped.groups["hanger_anchors"])
    np.testing.assert_array_equal(shipped.coords, tc.coords)
