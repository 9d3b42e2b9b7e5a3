"""``taichi-flutter study --quick`` on models/small_suspension end to end (one damping ratio: each ratio is its own
batch and compile): every promised file, a readable results file per geometry, the summary's keys; bad input
exits 2 naming the option."""

from __future__ import annotations

import json

import numpy as np
import pytest

from taichi_flutter.cli import main
from tests.helpers.paths import SMALL_MODEL as MODEL, SYNTHETIC_RF as RF


def test_quick_study_writes_every_file(tmp_path):
    from taichi_flutter.time.results import read_results

    out = tmp_path / "study"
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "85:105:5", "--modes", "50", "--quick",
               "--duration", "30", "--dampings", "0.003", "--no-progress", "-o", str(out)])
    assert rc == 0
    for name in ("summary.json", "report.md", "lco_amplitude.png", "mid_span_histories.png",
                 "span_amplitude_and_mean.png", "spectrograms.png", "harmonics_and_work.png",
                 "results_stress-stiffening_xi0.003.h5", "results_large-deformation_xi0.003.h5"):
        assert (out / name).stat().st_size > 0, name
    s = json.loads((out / "summary.json").read_text())
    assert s["config"]["speeds"] == [85.0, 95.0, 105.0]  # --quick: three of the five speeds
    assert set(s["time_domain"]) == {"stress-stiffening", "large-deformation"}
    cases = s["time_domain"]["large-deformation"]
    assert len(cases) == 3 and {c["damping"] for c in cases} == {0.003}
    top = [c for c in cases if c["speed"] == 105.0][0]
    assert top["oscillating"] and top["alpha_amplitude_deg"] > 0.5  # far above the flutter speed: grows
    assert s["frequency_domain"]["0.003"]["critical_speed"] < 105.0  # consistent: it grows in the time domain
    assert set(s["work"]) <= {"stress-stiffening", "large-deformation"}
    res = read_results(out / "results_large-deformation_xi0.003.h5")
    mid = res.recorders["mid_span"]
    assert mid.data.shape[0] == 3 and mid.dof == ["uz", "uy", "rx"] and mid.units == ["m", "m", "rad"]
    np.testing.assert_allclose(res.cases["wind_speed"], [85, 95, 105])
    np.testing.assert_allclose(res.cases["damping_ratio"], 0.003)
    assert res.recorders["deck"].data.shape[2] == 3 * len(res.plugins[0]["deck_node_id"])
    report = (out / "report.md").read_text()
    assert "## Frequency domain" in report and "## Time domain" in report and "## What the numbers say" in report
    # --start lco (default): a speed starts in the frequency-domain LCO exactly where that has a stable LCO,
    # at its amplitude at x_max (torsion there at t = 0, zero phase)
    lcos = {lc["speed"]: lc["amplitude_deg"] for lc in s["frequency_domain"]["0.003"]["lco"] if lc["stable"]}
    kinds = [str(k) for k in res.cases["start"]]
    assert kinds == ["lco" if U in lcos else "perturbation" for U in (85.0, 95.0, 105.0)]
    deck = res.recorders["deck"]
    for c, U in enumerate((85.0, 95.0, 105.0)):
        if U in lcos:
            assert np.rad2deg(res.cases["start_amplitude"][c]) == pytest.approx(lcos[U], rel=1e-12)
            assert np.rad2deg(np.abs(deck.data[c, 0, 2::3]).max()) >= lcos[U] * (1 - 1e-6)
    # --reuse: the batches come from the results files (no run): the same numbers
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "85:105:5", "--modes", "50", "--quick",
               "--duration", "30", "--dampings", "0.003", "--no-progress", "--reuse", "-o", str(out)])
    assert rc == 0
    again = json.loads((out / "summary.json").read_text())
    assert again["time_domain"] == s["time_domain"]


def test_study_bad_input_exits_2(tmp_path, capsys):
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "90:80:5", "-o", str(tmp_path)])
    assert rc == 2 and "--speeds" in capsys.readouterr().err
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "80:90:5", "--dampings", "zero", "-o", str(tmp_path)])
    assert rc == 2 and "--dampings 'zero'" in capsys.readouterr().err
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "80:90:5", "--start", "lco:x", "-o", str(tmp_path)])
    assert rc == 2 and "--start 'lco:x'" in capsys.readouterr().err
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "80:90:5", "--start", "random", "-o", str(tmp_path)])
    assert rc == 2 and "start 'random'" in capsys.readouterr().err
