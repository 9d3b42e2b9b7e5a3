"""The settings of the paper's post-flutter study (Table 7, cases 1-6) on a bridge model.

Speeds 24:44:2 m/s undamped and 30:44:2 m/s at xi = 0.3 %, 300 s per case, each speed started in the frequency-domain LCO's flutter-branch motion.
``quick``: 24, 34 and 44 m/s, 120 s, xi = 0 only, a smoke run. 120 s and not the 60 s of the study
command's ``--quick``: at f0 ~ 0.18 Hz a 60 s record holds 11 cycles, and the stable-stage window (its
last 3) lies inside the 5 cycles the harmonic filters trim at each end.
"""

import numpy as np

from taichi_flutter.study.config import StudyConfig

SPEEDS = np.arange(24.0, 44.5, 2.0)
DAMPED_SPEEDS = np.arange(30.0, 44.5, 2.0)
DAMPINGS = (0.0, 0.003)
DURATION = 300.0
QUICK_SPEEDS = np.array([24.0, 34.0, 44.0])
QUICK_DURATION = 120.0


def paper_config(model_path, aero_path, quick: bool = False) -> StudyConfig:
    """The paper's study of the model at ``model_path`` with the aerodynamics at ``aero_path``."""
    if quick:
        return StudyConfig(str(model_path), str(aero_path), QUICK_SPEEDS, dampings=(0.0,), duration=QUICK_DURATION,
                           start="lco", quick=True, reuse=True)
    return StudyConfig(str(model_path), str(aero_path), SPEEDS, dampings=DAMPINGS, duration=DURATION, start="lco",
                       damped_speeds=DAMPED_SPEEDS, reuse=True)
