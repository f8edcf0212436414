"""Live safety monitor: separation, path-deviation fence, lost / GPS-less / low / taken-over
vehicles.

Separation: every pair from telemetry in the plan ENU frame. For a pair with relative position
``p`` and relative velocity ``v`` the straight-line closest approach over ``[0, H]`` is at
``t* = clip(-p.v / |v|^2, 0, H)`` with distance ``|p + v t*|`` (constant-velocity prediction,
``H = prediction_horizon_s``). Under ``d_safe + margin`` (measured or predicted) the action is
``pause`` (the mission clock ramps down); measured under ``d_safe`` the action is ``hold`` (every
vehicle is commanded to Hold at once). ``pairwise_separation`` is the vectorised version and
``reference_pairwise_separation`` the plain-loop, brute-force-sampled one the tests compare it to.
Two refinements (FlightTolerances): ``separation_hysteresis_m`` (a condition clears only that far
above its threshold, so a pair hovering near it does not flap), and ``plan_aware_separation``:
where the plan itself passes a pair closer than ``d_safe + margin``, the pause threshold follows
the plan (``pause_threshold_m``), since pausing would only freeze the pair at its close pass.

The monitor does not act; it returns ``MonitorEvent``s (kind, action, vehicles, distance, time)
and ``fleet.mission.fleet_mission`` acts on them. Conditions are edge-triggered: an event when a
condition
starts (and an ``info`` event when it clears), not one per tick.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from fleet.params import FlightTolerances
from planner.arrays import FloatArray
from planner.params import SafetyParams

Action = Literal["info", "pause", "hold"]
log = logging.getLogger(__name__)


def _check_pv(pos_enu: FloatArray, vel_enu: FloatArray) -> tuple[FloatArray, FloatArray]:
    p = np.asarray(pos_enu, dtype=np.float64)
    v = np.asarray(vel_enu, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or v.shape != p.shape:
        raise ValueError(f"positions and velocities must be (n, 3), got {p.shape} {v.shape}")
    return p, v


def pairwise_separation(pos_enu: FloatArray, vel_enu: FloatArray, horizon_s: float
                        ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Distances now and predicted.

    pos_enu, vel_enu: (n, 3) metres / m/s, plan ENU. Returns ``d_now (n, n)``, ``d_pred (n, n)``
    (closest approach within [0, horizon_s], <= d_now) and ``t_pred (n, n)`` seconds from now.
    Diagonals are +inf.
    """
    p, v = _check_pv(pos_enu, vel_enu)
    dp = p[:, None, :] - p[None, :, :]
    dv = v[:, None, :] - v[None, :, :]
    d_now = np.linalg.norm(dp, axis=-1)
    vv = np.einsum("ijk,ijk->ij", dv, dv)
    pv = np.einsum("ijk,ijk->ij", dp, dv)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(vv > 0.0, -pv / vv, 0.0)
    t = np.clip(t, 0.0, horizon_s)
    d_pred = np.linalg.norm(dp + dv * t[..., None], axis=-1)
    n = len(p)
    idx = np.arange(n)
    d_now[idx, idx] = np.inf
    d_pred[idx, idx] = np.inf
    t[idx, idx] = 0.0
    return d_now, d_pred, t


def reference_pairwise_separation(pos_enu: FloatArray, vel_enu: FloatArray, horizon_s: float,
                                  n_samples: int = 2001
                                  ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Obviously-correct reference: plain loops, prediction by sampling [0, horizon] densely.

    The sampled minimum overestimates the exact one by at most |v_rel| * dt / 2.
    """
    p, v = _check_pv(pos_enu, vel_enu)
    n = len(p)
    d_now = np.full((n, n), math.inf)
    d_pred = np.full((n, n), math.inf)
    t_pred = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            rel = [p[i][k] - p[j][k] for k in range(3)]
            vrel = [v[i][k] - v[j][k] for k in range(3)]
            d_now[i, j] = math.sqrt(sum(c * c for c in rel))
            best, best_t = math.inf, 0.0
            for s in range(n_samples):
                tt = horizon_s * s / (n_samples - 1) if n_samples > 1 else 0.0
                d = math.sqrt(sum((rel[k] + vrel[k] * tt) ** 2 for k in range(3)))
                if d < best:
                    best, best_t = d, tt
            d_pred[i, j] = best
            t_pred[i, j] = best_t
    return d_now, d_pred, t_pred


@dataclass(frozen=True)
class VehicleSample:
    """What the monitor needs from one vehicle's latest telemetry (plan ENU)."""

    vehicle_id: str
    pos_enu: FloatArray  # (3,)
    vel_enu: FloatArray  # (3,)
    link_ok: bool = True
    gps_ok: bool = True
    battery_pct: float = 100.0
    flight_mode: str = "OFFBOARD"
    in_air: bool = True
    fresh: bool = True  # a position newer than the heartbeat timeout


@dataclass(frozen=True)
class MonitorEvent:
    kind: str
    action: Action
    message: str
    vehicles: tuple[str, ...]
    t_s: float  # mission time
    data: dict[str, float | str] = field(default_factory=dict)


@dataclass
class _Deviation:
    since_s: float | None = None
    tripped: bool = False


class SafetyMonitor:
    """Edge-triggered safety checks over the fleet's latest telemetry."""

    def __init__(self, vehicle_ids: list[str], safety: SafetyParams,
                 tol: FlightTolerances) -> None:
        self.ids = list(vehicle_ids)
        self.safety = safety
        self.tol = tol
        self.active: set[tuple[str, tuple[str, ...]]] = set()
        self.min_separation_m = math.inf
        self.min_separation_pair: tuple[str, str] | None = None
        self._dev = {vid: _Deviation() for vid in self.ids}
        self.expect_offboard: dict[str, bool] = dict.fromkeys(self.ids, False)
        # vehicles that left the mission (fleet.mission.dropout): no vehicle conditions, no fence;
        # their fresh telemetry still counts for separation
        self.ignored: set[str] = set()

    # --- helpers -------------------------------------------------------------------------
    def _edge(self, key: tuple[str, tuple[str, ...]], on: bool, make_on: MonitorEvent,
              make_off: MonitorEvent | None, out: list[MonitorEvent]) -> None:
        if on and key not in self.active:
            self.active.add(key)
            out.append(make_on)
        elif not on and key in self.active:
            self.active.discard(key)
            if make_off is not None:
                out.append(make_off)

    def is_active(self, kind: str) -> bool:
        return any(k == kind for k, _ in self.active)

    def blocking_reasons(self) -> list[str]:
        """Active conditions that forbid resuming."""
        return [f"{k} ({', '.join(v)})" for k, v in sorted(self.active)]

    # --- checks --------------------------------------------------------------------------
    def pause_threshold_m(self, planned_min_m: float | None) -> float:
        """Separation under which the clock pauses, for a pair whose plan keeps it at least
        ``planned_min_m`` apart over the prediction horizon (None: no plan information).

        ``d_safe + margin`` normally. With ``plan_aware_separation`` and a plan that itself
        brings the pair closer than that, pausing would freeze the pair at its planned close
        pass, so the threshold becomes ``max(d_safe, planned_min - margin / 2)``: the pause
        catches a pair more than half the margin closer than planned; Hold under d_safe stays.
        """
        warn = self.safety.d_safe_m + self.safety.separation_margin_m
        if planned_min_m is None or not self.tol.plan_aware_separation:
            return warn
        return min(warn, max(self.safety.d_safe_m,
                             planned_min_m - 0.5 * self.safety.separation_margin_m))

    def check(self, tau_s: float, samples: dict[str, VehicleSample],
              planned_enu: dict[str, FloatArray] | None, now_s: float,
              planned_min_m: dict[tuple[str, str], float] | None = None) -> list[MonitorEvent]:
        """One monitor step. ``planned_enu``: where each vehicle should be now (None: no fence);
        ``planned_min_m``: per pair (sorted ids), the plan's own minimum separation over the
        prediction horizon (see ``pause_threshold_m``)."""
        out: list[MonitorEvent] = []
        self._check_vehicles(tau_s, samples, out)
        self._check_separation(tau_s, samples, out, planned_min_m or {})
        if planned_enu is not None:
            self._check_fence(tau_s, samples, planned_enu, now_s, out)
        for ev in out:
            level = logging.INFO if ev.action == "info" else logging.WARNING
            log.log(level, "%s: %s", ev.kind, ev.message)
        return out

    def _check_vehicles(self, tau: float, samples: dict[str, VehicleSample],
                        out: list[MonitorEvent]) -> None:
        for vid, s in samples.items():
            if vid in self.ignored:
                continue
            v = (vid,)
            self._edge(("link_lost", v), not s.link_ok,
                       MonitorEvent("link_lost", "pause", f"{vid}: no MAVLink message for "
                                    f"{self.tol.link_timeout_s:.1f} s", v, tau),
                       MonitorEvent("link_regained", "info", f"{vid}: link regained", v, tau),
                       out)
            self._edge(("gps_lost", v), s.link_ok and not s.gps_ok,
                       MonitorEvent("gps_lost", "pause", f"{vid}: global position lost", v, tau),
                       MonitorEvent("gps_regained", "info", f"{vid}: global position back",
                                    v, tau), out)
            low = s.link_ok and s.battery_pct < self.tol.battery_min_pct
            self._edge(("battery_low", v), low,
                       MonitorEvent("battery_low", "pause",
                                    f"{vid}: battery {s.battery_pct:.0f} % below "
                                    f"{self.tol.battery_min_pct:.0f} %", v, tau,
                                    {"battery_pct": s.battery_pct}), None, out)
            off = s.link_ok and self.expect_offboard.get(vid, False) \
                and s.flight_mode != "OFFBOARD"
            self._edge(("left_offboard", v), off,
                       MonitorEvent("left_offboard", "pause",
                                    f"{vid}: switched out of offboard to {s.flight_mode} "
                                    "(operator or autopilot failsafe); not forcing it back",
                                    v, tau, {"flight_mode": s.flight_mode}), None, out)

    def _check_separation(self, tau: float, samples: dict[str, VehicleSample],
                          out: list[MonitorEvent],
                          planned_min: dict[tuple[str, str], float]) -> None:
        live = [s for s in samples.values() if s.fresh]
        if len(live) < 2:
            return
        pos = np.array([s.pos_enu for s in live])
        vel = np.array([s.vel_enu for s in live])
        d_now, d_pred, t_pred = pairwise_separation(pos, vel, self.safety.prediction_horizon_s)
        d_safe = self.safety.d_safe_m
        hyst = self.tol.separation_hysteresis_m
        for i, j in itertools.combinations(range(len(live)), 2):
            a, b = live[i], live[j]
            if not (a.in_air or b.in_air):
                continue
            pair = (a.vehicle_id, b.vehicle_id)
            key = pair if pair[0] <= pair[1] else (pair[1], pair[0])
            warn = self.pause_threshold_m(planned_min.get(key))
            dn, dp, tp = float(d_now[i, j]), float(d_pred[i, j]), float(t_pred[i, j])
            if dn < self.min_separation_m:
                self.min_separation_m = dn
                self.min_separation_pair = pair
            data: dict[str, float | str] = {"distance_m": dn, "predicted_m": dp,
                                            "predicted_in_s": tp}
            # hysteresis: a condition clears only ``separation_hysteresis_m`` above its threshold
            viol_on = dn < d_safe + (hyst if ("separation_violation", pair) in self.active
                                     else 0.0)
            warn_on = min(dn, dp) < warn + (hyst if ("separation_warning", pair) in self.active
                                            else 0.0)
            data["threshold_m"] = warn
            self._edge(("separation_violation", pair), viol_on,
                       MonitorEvent("separation_violation", "hold",
                                    f"{pair[0]}-{pair[1]} {dn:.2f} m < d_safe {d_safe:.1f} m",
                                    pair, tau, data), None, out)
            self._edge(("separation_warning", pair), warn_on,
                       MonitorEvent("separation_warning", "pause",
                                    f"{pair[0]}-{pair[1]} {dn:.2f} m now, {dp:.2f} m predicted "
                                    f"in {tp:.1f} s < {warn:.1f} m", pair, tau, data),
                       MonitorEvent("separation_clear", "info",
                                    f"{pair[0]}-{pair[1]} clear at {dn:.2f} m", pair, tau,
                                    data), out)

    def _check_fence(self, tau: float, samples: dict[str, VehicleSample],
                     planned: dict[str, FloatArray], now_s: float,
                     out: list[MonitorEvent]) -> None:
        for vid, s in samples.items():
            if vid not in planned or not s.fresh or vid in self.ignored:
                continue
            dev = float(np.linalg.norm(np.asarray(s.pos_enu) - np.asarray(planned[vid])))
            st = self._dev[vid]
            if dev > self.safety.fence_distance_m:
                if st.since_s is None:
                    st.since_s = now_s
                breach = now_s - st.since_s >= self.safety.fence_time_s
            else:
                st.since_s = None
                breach = False
            self._edge(("fence_breach", (vid,)), breach,
                       MonitorEvent("fence_breach", "pause",
                                    f"{vid}: {dev:.1f} m from its planned position for more "
                                    f"than {self.safety.fence_time_s:.1f} s", (vid,), tau,
                                    {"deviation_m": dev}),
                       MonitorEvent("fence_clear", "info", f"{vid}: back on its path", (vid,),
                                    tau, {"deviation_m": dev}), out)
