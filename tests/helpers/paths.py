"""Paths of the files shipped in the repository that the tests use. They must exist: a test of a shipped
file fails (it does not skip) when the file is missing."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "models"
SMALL_PARAMS = MODELS / "small_suspension" / "bridge.toml"
SMALL_MODEL = MODELS / "small_suspension" / "model.toml"
PAPER_PARAMS = MODELS / "paper_1650m" / "bridge.toml"
PAPER_MODEL = MODELS / "paper_1650m" / "model.toml"
AERO = MODELS / "aero"
SYNTHETIC_FD = AERO / "truss_girder_synthetic.csv"
SYNTHETIC_RF = AERO / "truss_girder_synthetic_rf.toml"
