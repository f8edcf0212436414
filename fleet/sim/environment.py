"""Seeded disturbances: wind gusts (a disturbance acceleration) and GPS position noise.

Both are first-order Gauss-Markov (Ornstein-Uhlenbeck) processes stepped with the physics, so a
vehicle's noise sequence depends only on its seed and the number of steps taken.
"""

from __future__ import annotations

import math

import numpy as np

from fleet.params import SimParams


class GaussMarkov3:
    """x' = -x / tau + w, stationary std ``std`` on each axis; exact discretisation."""

    def __init__(self, rng: np.random.Generator, std: float, tau_s: float,
                 axes: int = 3) -> None:
        self._rng = rng
        self.std = std
        self.tau_s = tau_s
        self.value = np.zeros(axes)
        self._axes = axes

    def step(self, dt: float) -> np.ndarray:
        if self.std <= 0:
            return self.value
        a = math.exp(-dt / self.tau_s)
        self.value = a * self.value + self.std * math.sqrt(1 - a * a) * self._rng.standard_normal(
            self._axes)
        return self.value


class Environment:
    """Wind and GPS noise of one vehicle, from its own seeded generator."""

    def __init__(self, params: SimParams, seed: int, alt_jitter_m: float = 0.0) -> None:
        rng = np.random.default_rng(seed)
        # the altitude estimate's offset of this run (PX4 SIH: home altitude varies ~0.5 m
        # between runs); its own generator, so that the noise sequences do not depend on it
        jitter = np.random.default_rng([seed, 1]).uniform(-0.5, 0.5) * alt_jitter_m
        self.alt_offset_ned = np.array([0.0, 0.0, jitter])
        self.wind_mean_ned = np.asarray(params.wind_mean_ned_mps2, dtype=float)
        self._gust = GaussMarkov3(rng, params.gust_std_mps2, params.gust_tau_s)
        # GPS error: horizontal and vertical walk (vertical 1.5x, like a GNSS receiver).
        self._gps = GaussMarkov3(rng, params.gps_noise_m, params.gps_noise_tau_s)
        self._gps_scale = np.array([1.0, 1.0, 1.5])

    def step(self, dt: float) -> None:
        """Advance both processes (always, so the sequence does not depend on the flight)."""
        self._gust.step(dt)
        self._gps.step(dt)

    def disturbance_acc_ned(self) -> np.ndarray:
        """Wind as a disturbance acceleration on the airframe (NED, m/s^2)."""
        return self.wind_mean_ned + self._gust.value * np.array([1.0, 1.0, 0.3])

    def gps_error_ned(self) -> np.ndarray:
        """Current GPS position error (NED, m): what the estimate differs from the truth."""
        return self._gps.value * self._gps_scale + self.alt_offset_ned
