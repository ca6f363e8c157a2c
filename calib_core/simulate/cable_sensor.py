"""A draw-wire encoder's reading of a cable length: noise, resolution, a linearity bow and the
exit eyelet's drift (sizes in :mod:`calib_core.simulate.presets`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CableSensor:
    """Errors of a draw-wire encoder (mm); see the module docstring for the sizes."""

    noise_sd: float = 0.05
    resolution: float = 0.02
    linearity: float = 0.1
    exit_radius: float = 1.0
    range: tuple = (150.0, 1150.0)

    def read(self, true_length: np.ndarray, direction: np.ndarray, exit_axis: np.ndarray,
             phase: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Readings (N,) for true lengths (N,), unit cable directions (N, 3), exit axis (3,)."""
        x = (true_length - self.range[0]) / (self.range[1] - self.range[0])
        bow = np.sin(np.pi * x + phase[0]) + 0.5 * np.sin(2 * np.pi * x + phase[1])
        bow = self.linearity * bow / 1.5
        drift = self.exit_radius * (1.0 - direction @ exit_axis)
        raw = true_length + bow + drift + rng.normal(0.0, self.noise_sd, size=true_length.shape)
        return np.round(raw / self.resolution) * self.resolution
