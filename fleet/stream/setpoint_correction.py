"""A bounded outer loop on the plan's position setpoints: the integral of the observed
tracking error, with an optional proportional part (``FlightTolerances.tracking_correction*``).

PX4's position controller leaves a slowly wandering tracking error on the plan (PX4 SIH:
autocorrelation 0.8 at 1 s, 0.5 at 2 s, docs/benchmarks.md). A slow integral of that error
added to the position setpoint removes its slow part, the way an integrator in the vehicle's
own loop would:

    e = p_plan - p_est
    I(t + dt) = clamp( I(t) * (1 - dt / leak_s) + gain_per_s * dt * e, max_m )
    c = clamp( I + p_gain * e, max_m )
    pos_setpoint = p_plan(tau + lead) + c

``p_plan`` is the plan's position at the time of the telemetry sample ``p_est`` (plan ENU);
the velocity and acceleration feed-forward are left as they are. ``clamp`` bounds the
correction's length (the whole vector is scaled), so it cannot move a setpoint by more than
``max_m``; the leak makes an error that is not there any more fade away. The optional
proportional part ``p_gain`` (0: integral only) raises the position loop's gain through the
ground loop (PX4 SIH, measured: most of the wander left by the integral goes with P 0.4;
docs/benchmarks.md).

``update`` is called by the event loop (fleet.mission.tracking_correction) once per monitor
period with the error, or ``None`` when there is no fresh sample (the correction is then held,
leaking only); ``release`` fades it towards zero with the time constant ``release_s`` (a pause
ramping the clock down). Without a fresh error (``None``, ``release``) the proportional part of
the last update is kept and decays with the integral by the same factor, so the correction's
length never grows then (dropping it at once would leave the integral alone, longer than
``I + p_gain * e`` where the two point opposite ways). ``reset`` sets it to zero (the
vehicle not streaming the plan: Hold, a mode change, landing, a stall). The setpoint thread
reads ``offset_enu`` (``SetpointGenerator.at``): a new array is assigned at every update,
never mutated, so a reader sees one whole vector.
"""

from __future__ import annotations

import math

import numpy as np

from planner.arrays import FloatArray

#: a gap between two updates longer than this (s) is not integrated over (a stalled loop)
MAX_STEP_S = 0.25


class TrackingCorrection:
    """One vehicle's integral correction (see the module docstring).

    gain_per_s: integral gain (1/s); max_m: bound of the correction's length (m); leak_s:
    leak time constant (s); release_s: fade time constant while released (s).
    """

    def __init__(self, gain_per_s: float, max_m: float, leak_s: float,
                 release_s: float, p_gain: float = 0.0) -> None:
        if gain_per_s < 0 or max_m < 0 or leak_s <= 0 or release_s <= 0:
            raise ValueError("tracking correction: gain and bound >= 0, time constants > 0")
        self.gain_per_s = gain_per_s
        self.max_m = max_m
        self.leak_s = leak_s
        self.release_s = release_s
        self.p_gain = p_gain  # a proportional part on top (dimensionless; 0: integral only)
        self._integral: FloatArray = np.zeros(3)  # the integral part (m), bounded as the sum
        self._p_part: FloatArray = np.zeros(3)  # the last update's proportional part, as sent (m)
        self.offset_enu: FloatArray = np.zeros(3)  # (3,) m plan ENU, added to the setpoint
        self._last_s: float | None = None
        self.resets = 0  # times reset from a non-zero correction (figures)

    def _step(self, t_s: float) -> float:
        last, self._last_s = self._last_s, t_s
        if last is None:
            return 0.0
        return min(max(t_s - last, 0.0), MAX_STEP_S)

    def _bound(self, c: FloatArray) -> FloatArray:
        n = float(np.linalg.norm(c))
        if not math.isfinite(n):
            return np.zeros(3)
        return c * (self.max_m / n) if n > self.max_m else c

    def _set(self, c: FloatArray, p_part: FloatArray) -> None:
        self._integral = self._bound(c)
        self.offset_enu = self._bound(self._integral + p_part) if np.any(p_part) \
            else self._integral
        # the proportional part as sent (after the bound): the two add up to the offset
        self._p_part = self.offset_enu - self._integral

    def _decay(self, factor: float) -> None:
        """No fresh error: both parts scaled by ``factor`` (in [0, 1]), the length never grows."""
        self._set(self._integral * factor, self._p_part * factor)

    def update(self, t_s: float, error_enu: FloatArray | None) -> FloatArray:
        """One step at ``t_s`` (s) with the tracking error ``p_plan - p_est`` ((3,) m plan ENU),
        or None (no fresh sample: leak only). Returns the new correction."""
        dt = self._step(t_s)
        leak = 1.0 - min(dt / self.leak_s, 1.0)
        e = None if error_enu is None else np.asarray(error_enu, dtype=np.float64).reshape(3)
        if e is None or not np.all(np.isfinite(e)):
            self._decay(leak)
        else:
            self._set(self._integral * leak + self.gain_per_s * dt * e, self.p_gain * e)
        return self.offset_enu

    def release(self, t_s: float) -> FloatArray:
        """Fade towards zero (time constant ``release_s``), nothing integrated."""
        self._decay(math.exp(-self._step(t_s) / self.release_s))
        return self.offset_enu

    def reset(self) -> None:
        """Zero, and the next update starts a new integration."""
        if np.any(self.offset_enu):
            self.resets += 1
        self.offset_enu = self._integral = self._p_part = np.zeros(3)
        self._last_s = None
