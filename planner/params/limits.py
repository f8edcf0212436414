"""The limits every plan and flight keeps, documented: the vehicles' kinematic limits
(``VehicleLimits``), separation and clearance (``SafetyParams``: d_safe, the margins, the fence),
what scene is accepted (``SceneLimits``) and the battery that splits a mission into sorties
(``BatteryParams``). ``planner.params.PlannerParams`` holds one of each; the fleet and the
daemon read the same objects from the plan.

Pydantic models (validated, immutable): a wrong value in a config file gives an error that
names the field. Units are in the field names (``_m``, ``_s``, ``_mps``, ``_mps2``, ``_dps``,
``_deg``, ``_wh``, ``_pct``).
"""

from __future__ import annotations

import math

from pydantic import Field

from planner.params.base import _Model


class VehicleLimits(_Model):
    """Kinematic limits the plan respects and PX4 offboard can follow."""

    v_xy_mps: float = Field(5.0, gt=0, le=12)
    v_up_mps: float = Field(2.0, gt=0, le=3)
    v_down_mps: float = Field(1.0, gt=0, le=1.5)
    a_max_mps2: float = Field(2.0, gt=0, le=6)
    yaw_rate_dps: float = Field(45.0, gt=0, le=360)
    # planner-traj (helper B) additions: time allocation of quintic trajectories
    min_segment_s: float = Field(
        0.2, gt=0, le=10, description="shortest quintic segment time allocation may give")
    alloc_target: float = Field(
        0.97, gt=0.5, le=1.0,
        description="time allocation aims at this fraction of each limit (sampling margin)")

    @property
    def v_max_mps(self) -> float:
        """Largest speed within the limits: horizontal and the faster vertical limit at once."""
        return math.hypot(self.v_xy_mps, max(self.v_up_mps, self.v_down_mps))


class SafetyParams(_Model):
    """Separation and clearance, in planning and in flight."""

    d_safe_m: float = Field(5.0, gt=0, description="minimum distance between vehicles")
    d_clear_m: float = Field(3.0, gt=0, description="minimum distance from the mesh")
    separation_margin_m: float = Field(
        2.0, ge=0, description="monitor pauses below d_safe+this"
    )
    # The planner plans d_safe + max(plan_separation_margin_m, separation_margin_m) (property
    # planned_separation_m) so that a nominal flight never trips the monitor's pause: the extra
    # 1 m over the monitor's margin covers tracking error (RMS 0.25 m in bench_fleet) and the
    # monitor's 2 s straight-line closest-approach prediction on curving paths. A plan is still
    # *valid* down to d_safe (planner.yardstick.evaluate); the search and the return legs keep the
    # margin.
    plan_separation_margin_m: float = Field(
        3.0, ge=0, description="planned separation >= d_safe + this (never below the monitor's "
        "separation_margin_m)")
    prediction_horizon_s: float = Field(2.0, ge=0)
    fence_distance_m: float = Field(8.0, gt=0, description="path-deviation fence")
    fence_time_s: float = Field(2.0, ge=0)
    launch_stagger_m: float = Field(3.0, ge=0, description="start altitude step between vehicles")
    start_alt_m: float = Field(10.0, gt=0, description="start altitude of the first vehicle")
    return_over_top_m: float = Field(
        3.0, ge=0, description="the return home's routes over the scene climb to the scene's "
        "top + d_clear + this before flying across")
    # The safety test passes a segment on its sampled lower bound of the distance, which sits up
    # to about a sample spacing (0.5 m) below the true one: at exactly the planned separation over
    # a dropped vehicle's column (8 m) the bound read 7.8 m and every return route was refused
    # (planner.mission.legs, tests/test_return_route.py).
    return_top_slack_m: float = Field(
        1.0, ge=0, description="the return home's last-resort route flies this much above the "
        "planned separation over the other vehicles and the keep-out columns")

    @property
    def planned_separation_m(self) -> float:
        """Separation the planner keeps between vehicles (and from launch columns): d_safe plus
        the larger of ``plan_separation_margin_m`` and the monitor's ``separation_margin_m``."""
        return self.d_safe_m + max(self.plan_separation_margin_m, self.separation_margin_m)


class SceneLimits(_Model):
    max_extent_m: float = Field(3000.0, gt=0, description="largest accepted scene side")
    max_faces: int = Field(2_000_000, gt=0)
    recentre_threshold_m: float = Field(10000.0, gt=0, description="recentre larger coordinates")
    # planner-scene (helper A1) additions; see planner.scene.scene, planner.scene.mesh_io.
    ground_tolerance_m: float = Field(
        0.5, ge=0, description="a flat face within this of the ground height is ground")
    ground_max_tilt_deg: float = Field(
        10.0, ge=0, le=45, description="ground faces are at most this far from horizontal")
    ground_report_m: float = Field(
        0.5, ge=0, description="warn when a loaded mesh's ground is farther than this from z=0")


class BatteryParams(_Model):
    """Missions longer than a battery (planner.mission.sorties, fleet.mission.sorties): off
    (capacity_wh None)
    the plan is one flight per vehicle, as before. Energy: planner.energy's power model."""

    capacity_wh: float | None = Field(
        None, gt=0, description="battery capacity per vehicle; None: no sorties (one flight)")
    reserve_pct: float = Field(
        20.0, ge=0, lt=100, description="never planned: landing and contingency reserve")
    swap_s: float = Field(
        300.0, ge=0, description="ground time between sorties (batteries, SD cards): estimate")
    takeoff_mps: float = Field(
        1.5, gt=0, description="climb to the start point (PX4 MPC_TKO_SPEED)")
    land_mps: float = Field(0.7, gt=0, description="final descent (PX4 MPC_LAND_SPEED)")
    cut_step_s: float = Field(5.0, gt=0, description="resolution of the sortie end times")
    live_margin_pct: float = Field(
        10.0, gt=0, le=50, description="in flight: a battery this many % of capacity below "
        "its planned state returns that vehicle early (fleet.mission.sorties)")
    replan_task_s: float = Field(
        30.0, gt=0, description="after a dropout: the dropped vehicle's remaining work is "
        "re-allocated in pieces of its trajectory at most this long (planner.mission."
        "sortie_replan)")

    @property
    def usable_wh(self) -> float:
        """What one sortie may use: capacity minus the reserve (0 when off)."""
        return 0.0 if self.capacity_wh is None else self.capacity_wh * (1 - self.reserve_pct / 100)
