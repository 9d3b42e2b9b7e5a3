"""The damping ratio of a free decay from its record (shared by the damping tests)."""

import numpy as np


def log_decrement_ratio(d: np.ndarray) -> tuple[float, int]:
    """(damping ratio, number of peaks) of a free decay: ``d`` (n_samples, n_channels), the channel with the
    largest motion; its positive peaks above 5 % (each refined by the parabola through its three samples),
    the log decrement from a straight-line fit of their logarithms, ``xi = delta / sqrt(4 pi^2 + delta^2)``."""
    z = d[:, np.argmax(np.abs(d).max(axis=0))]
    z = z / np.abs(z).max()
    pk = [i for i in range(1, len(z) - 1) if z[i] > z[i - 1] and z[i] >= z[i + 1] and z[i] > 0.05]
    amp = [z[i] - 0.125 * (z[i + 1] - z[i - 1]) ** 2 / (z[i + 1] - 2 * z[i] + z[i - 1]) for i in pk]
    slope = np.polyfit(np.arange(len(amp)), np.log(amp), 1)[0]
    return float(-slope / np.sqrt(4 * np.pi ** 2 + slope ** 2)), len(amp)
