"""The fleet layer's parameter models: flight execution (FlightTolerances) and the simulated
vehicles (SimParams). The planner's models, and those every layer shares (GeoOrigin,
SafetyParams, VehicleLimits, ...), are in planner.params.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class FlightTolerances(_Model):
    """Tolerances of flight execution (fleet layer). Separation limits are in SafetyParams."""

    setpoint_rate_hz: float = Field(20.0, ge=1.0, le=50.0)
    telemetry_rate_hz: float = Field(10.0, gt=0, le=50.0, description="logging and publishing")
    heartbeat_timeout_s: float = Field(1.5, gt=0, description="a position sample older than "
                                       "this is stale (separation and fence skip it)")
    link_timeout_s: float = Field(
        1.5, gt=0, description="no MAVLink message of any kind (telemetry or HEARTBEAT) for this "
        "long: link lost. PX4 streams position at 30-50 Hz and HEARTBEAT at 1 Hz (~1.01 s "
        "apart), so 1.5 s is dozens of missed messages, never one late heartbeat")
    armable_timeout_s: float = Field(
        15.0, ge=0, description="the preflight waits this long for a vehicle to be armable "
        "(PX4 SIH: armable ~10 s after boot, a few seconds after its position is healthy)")
    param_apply_s: float = Field(
        1.2, ge=0, description="wait after the last parameter write before a command that uses "
        "it: PX4's navigator reads parameter updates at most once a second")
    drag_ff_per_s: float | None = Field(
        None, ge=0, le=5.0, description="linear drag / mass (1/s) for the acceleration "
        "feed-forward (fleet.stream.setpoints); None: the autopilot's SIH_KDV / SIH_MASS "
        "when it has them (PX4 SIH: 1.0), else 0")
    setpoint_lead_s: float = Field(
        0.0, ge=0, le=0.5, description="setpoints are the trajectory this far ahead in path "
        "time: the autopilot's own response lag (PX4 SIH, with the feed-forward model: 0.14 s at "
        "2.5 m/s, ~0 at 4 m/s; 0.06 in deploy/px4-sitl.yaml)")
    tracking_correction: bool = Field(
        False, description="a slow, bounded integral of the observed tracking error added to "
        "the plan's position setpoints (fleet.stream.setpoint_correction; velocity and "
        "acceleration feed-forward unchanged), while the plan streams at full clock rate; "
        "faded on a pause, reset on Hold / mode change / landing / link loss")
    tracking_correction_gain_per_s: float = Field(
        0.3, ge=0, le=2.0, description="its integral gain (1/s): an error of 1 m moves the "
        "setpoint by this much per second")
    tracking_correction_p: float = Field(
        0.0, ge=0, le=1.0, description="a proportional part on top of the integral (the "
        "setpoint moved by this times the error; 0: integral only)")
    tracking_correction_max_m: float = Field(
        0.5, ge=0, le=2.0, description="bound of the correction's length (m)")
    tracking_correction_leak_s: float = Field(
        20.0, gt=0, description="its leak time constant (s): a correction no error sustains "
        "fades with it")
    tracking_correction_release_s: float = Field(
        1.0, gt=0, description="fade time constant (s) while the clock is below full rate "
        "(pause, resume)")
    tracking_correction_max_age_s: float = Field(
        0.2, gt=0, description="a position sample older than this is not integrated (the "
        "correction only leaks)")
    takeoff_alt_tolerance_m: float = Field(
        0.3, gt=0, description="PX4's announced takeoff altitude vs the one set")
    deadman_stall_s: float = Field(0.5, gt=0, description="event-loop stall before Hold")
    stall_bridge_after_ticks: float = Field(
        1.5, ge=0, description="the setpoint loop this many tick periods late (and less than "
        "deadman_stall_s): the dead-man thread sends fresh setpoints itself until the loop runs "
        "again (fleet.safety.deadman; MAVSDK's re-send of the last one, frozen in time, made "
        "PX4 brake and fall behind: +0.31 m after a 200 ms stall); 0: off")
    setpoint_thread: bool = Field(
        True, description="stream setpoints from a thread of their own sleeping to absolute "
        "deadlines (fleet.stream.ticker) instead of from an event-loop task: on the event loop "
        "a tick waits for whatever callback runs there (measured p99 8.5 ms late against a "
        "0.84 ms bare-timer floor, docs/benchmarks.md)")
    gil_switch_interval_s: float | None = Field(
        0.0002, gt=0, le=0.005, description="sys.setswitchinterval while the setpoint thread "
        "runs (restored after): the longest the woken setpoint thread waits for the GIL "
        "before CPython makes the holder (the event loop, a MAVSDK callback) drop it; None: "
        "left as it is (CPython: 5 ms). At load 18 on PX4 SIH 0.2 ms and 5 ms measured alike "
        "(tick p99 / floor 1.69 vs 1.56: a holder preempted by the OS dominates); the bound "
        "matters where the holder is running, i.e. on an idle machine")
    setpoint_prepare: bool = Field(
        True, description="the setpoint thread computes the plan's next setpoints before it "
        "sleeps and only sends them at the wake-up (when on time and nothing they came from "
        "changed; fleet.mission.setpoint_round), so the send follows the wake-up directly")
    setpoint_prepared_max_late_s: float = Field(
        0.025, ge=0, le=0.1, description="a prepared setpoint is sent only by a tick at most "
        "this late (it is then this much older than one computed at the wake-up: 0.1 m at 4 "
        "m/s, and the path's own velocity / acceleration go with it); later ticks compute it "
        "for the time they run. Computing it late costs more than the age it saves on a "
        "loaded machine: measured there, 14-24 ms (p50) from wake-up to the last send when "
        "computed live, docs/benchmarks.md")
    setpoint_sched_policy: Literal["normal", "fifo", "rr"] = Field(
        "fifo", description="scheduling class the setpoint thread asks for itself "
        "(fleet.stream.thread_priority): 'fifo' / 'rr' real time at setpoint_sched_priority "
        "(needs CAP_SYS_NICE or RLIMIT_RTPRIO; refused: setpoint_sched_fallback_nice, then "
        "normal, logged once); 'normal': left alone")
    setpoint_sched_priority: int = Field(
        10, ge=1, le=99, description="the real-time priority with 'fifo' / 'rr' (PX4 SITL run as "
        "root puts its own threads at 40-99: stay below them)")
    setpoint_sched_fallback_nice: int | None = Field(
        -10, ge=-20, le=19, description="the setpoint thread's nice value when real time is "
        "refused (None: not tried)")
    setpoint_sched_others: bool = Field(
        True, description="with a real-time setpoint_sched_policy: the process's other "
        "threads (event loop, MAVSDK's) at SCHED_RR one below it while the stream runs, so a "
        "thread holding the GIL the setpoint thread waits for is not preempted by other "
        "processes (fleet.stream.thread_priority.raise_other_threads)")
    setpoint_send_gil_held: bool = Field(
        True, description="prepared setpoints go to MAVSDK through a ctypes.PyDLL view of the "
        "same C function (fleet.link.offboard_direct), packed into C structs before the sleep: "
        "the round's sends keep the GIL instead of giving it up and taking it back once per "
        "vehicle")
    loop_off_beat: bool = Field(
        True, description="with the setpoint thread: the event loop's periodic tasks (safety "
        "monitor, telemetry records, the loop's beat) wake half way between two setpoint "
        "deadlines instead of drifting across them (fleet.stream.off_beat): a tick then rarely "
        "wakes while the loop runs Python and waits for its GIL")
    setpoint_gc_freeze: bool = Field(
        False, description="with the setpoint thread: one full garbage collection, then "
        "gc.freeze(), before the stream starts (gc.unfreeze() after): a collection the "
        "thread's own allocations start then walks only the objects made since, not the "
        "planner's and MAVSDK's")
    virtual_capture_at_planned_time: bool = Field(
        True, description="a virtual camera (none on the vehicle: PX4 SIH) fires at the "
        "capture's planned time and records the pose interpolated there from the telemetry "
        "samples around it (fleet.mission.captures); off: it fires when the event loop gets "
        "to it (measured p95 150-190 ms late at load 16-22 on 2 cores) with the pose read then")
    virtual_capture_window_s: float = Field(
        0.0, ge=0, le=1.0, description="with virtual_capture_at_planned_time: a virtual camera "
        "fires at the vehicle's closest approach to the viewpoint within this much mission time "
        "either side of the planned time (the recorded poses, fleet.mission.capture_closest), "
        "camera_min_interval_s kept to both neighbours; 0: at the planned time")
    camera_min_interval_s: float = Field(
        2.0, gt=0, description="the camera's shortest interval between two photos (as the "
        "planner's SearchParams.min_capture_interval_s): a closest-approach capture keeps it")
    global_position_rate_hz: float | None = Field(
        10.0, gt=0, le=50.0, description="GLOBAL_POSITION_INT rate asked of the autopilot at "
        "connect (MAVSDK set_rate_position; None: the autopilot's, PX4: 50 Hz). It feeds the "
        "latitude / longitude / altitude and heading (records, capture rows, hold yaw), none of "
        "which the monitor or the tracking use (they read LOCAL_POSITION_NED, 30 Hz on PX4); "
        "each message is two Python callbacks (position and heading) holding the GIL the "
        "setpoint thread needs: 300 of the ~400 callbacks a second for three vehicles at 50 Hz")
    # the single-autopilot guard (fleet.safety.single_autopilot): before the first arm
    single_autopilot_guard: bool = Field(
        True, description="the preflight refuses to arm when a vehicle's link hears more "
        "than one autopilot with its system id (DuplicateAutopilot); off: not looked at "
        "(logged as a warning)")
    single_autopilot_window_s: float = Field(
        2.0, gt=0, le=30.0, description="the guard's observation: the link records from the "
        "fleet's connection on (the health wait and the camera set-up count) and the "
        "preflight ends no earlier than this after the recording started. In 2 s: 200 "
        "ATTITUDE reports per PX4 (100 at the simulator's 50 Hz), 20 positions at 10 Hz; "
        "measured, two autopilots gave 36-253 impossible steps where the threshold was 5-25, "
        "one gave none (bench/bench_single_autopilot.py). The connection of already healthy "
        "PX4 SIH vehicles took 1.1-1.9 s: the guard adds at most the rest to the preflight")
    single_autopilot_speed_mps: float = Field(
        20.0, gt=0, description="two consecutive position reports farther apart than this "
        "speed times their boot-time difference (plus single_autopilot_noise_m) are not "
        "one vehicle's: above PX4's MPC_XY_VEL_MAX (12 m/s) and any speed of a vehicle on "
        "the ground before its first arm")
    single_autopilot_noise_m: float = Field(
        1.0, gt=0, description="what one estimate may step between two reports without "
        "moving (GPS noise: 0.15 m random walk in the simulator, cm on PX4 SIH; home "
        "altitude varies 0.5 m between runs, not within one)")
    single_autopilot_min_steps: int = Field(
        5, ge=1, description="impossible steps (boot time back or a jump) in one stream that "
        "flag a vehicle, at least: one autopilot's reboot, estimator reset or reordered "
        "datagram gives one each (all three in one window: 3); two autopilots give tens")
    single_autopilot_min_fraction: float = Field(
        0.05, gt=0, le=1, description="... and at least this fraction of the stream's steps "
        "(a lossy network's reordered datagrams give a few per thousand; two interleaved "
        "autopilots a quarter to all of them)")
    single_autopilot_heartbeat_hz: float = Field(
        1.0, gt=0, description="one autopilot's HEARTBEAT rate (PX4 and the simulator: 1 Hz)")
    single_autopilot_heartbeat_factor: float = Field(
        1.5, gt=1, description="more heartbeats than this factor times the rate times the "
        "recorded span, plus 2 (a late one and the first), flag a vehicle: two autopilots "
        "send twice the rate (catches a second autopilot whose boot clock is within one "
        "report period of the first at one place, on a recording longer than ~8 s)")
    # ... and in flight (fleet.mission.flight_watch): GLOBAL_POSITION_INT only
    single_autopilot_in_flight: bool = Field(
        True, description="with single_autopilot_guard: from the end of the preflight to the "
        "landing every vehicle's link records its GLOBAL_POSITION_INT reports (boot time, "
        "position; ATTITUDE is not watched in flight: ~8 % of a core on PX4) and its "
        "heartbeats, and the same rule is read over the last single_autopilot_flight_window_s; "
        "a vehicle whose link hears two autopilots is landed at once, leaves mission control, "
        "and the others hold, then fly the planned return above its column (event "
        "duplicate_autopilot); off: a second autopilot that starts talking after the "
        "preflight is not seen")
    single_autopilot_flight_window_s: float = Field(
        10.0, gt=1.0, le=60.0, description="the in-flight rule reads the reports that arrived "
        "in the last this many seconds (100 GLOBAL_POSITION_INT at 10 Hz: threshold "
        "max(min_steps, min_fraction x steps) = 5; two autopilots at 10 Hz each give ~20 "
        "impossible steps a second, one autopilot gave none in whole simulated and PX4 SIH "
        "flights: docs/benchmarks.md). A ground stall or a link loss leaves a gap, which the "
        "rule bounds by the boot-time difference (a longer step is allowed a longer jump)")
    single_autopilot_flight_check_s: float = Field(
        1.0, gt=0, le=10.0, description="the in-flight rule is read this often (on the event "
        "loop, off the setpoint beat)")
    single_autopilot_down_quiet_s: float = Field(
        3.0, gt=0, description="a vehicle whose link hears two autopilots counts as down only "
        "when neither reported armed or in the air for this long (its armed / in-air values "
        "are a mix of both: the latest may be the parked twin's; PX4 sends them at >= 1 Hz)")
    connect_timeout_s: float = Field(20.0, gt=0)
    health_timeout_s: float = Field(40.0, gt=0)
    battery_min_pct: float = Field(30.0, ge=0, le=100, description="preflight and in flight")
    home_tolerance_m: float = Field(3.0, gt=0, description="home vs plan launch point")
    takeoff_timeout_s: float = Field(60.0, gt=0)
    hover_tolerance_m: float = Field(1.0, gt=0, description="at start point before the clock")
    rejoin_tolerance_m: float = Field(
        1.0, gt=0, description="on resume, a vehicle farther than this from its planned position "
        "(at the stopped mission time: e.g. carried on by its last setpoint before a freeze's "
        "Hold) first flies a smooth rejoin leg back to it, then the clock resumes")
    land_timeout_s: float = Field(120.0, gt=0)
    land_retry_s: float = Field(3.0, gt=0, description="land commanded again this often to a "
                                "vehicle still holding in the air while the fleet lands")
    takeover_land_after_s: float | None = Field(
        60.0, gt=0, description="a vehicle that left offboard in the air (an autopilot failsafe "
        "or a mode switch that is not a pilot's manual mode) and still holds there this long "
        "later, with no operator action bringing it back, is commanded to Land, and the "
        "mission ends: the others fly the planned return and land (fleet.mission.takeover; "
        "announced in the left_offboard event); None: the fleet waits for an operator")
    pause_decel_s: float = Field(3.0, gt=0, description="clock rate ramp 1 -> 0 on pause")
    resume_accel_s: float = Field(3.0, gt=0, description="clock rate ramp 0 -> 1 on resume")
    late_tick_s: float = Field(0.005, gt=0, description="a setpoint tick later than this is late")
    capture_timeout_s: float = Field(2.0, gt=0)
    command_timeout_s: float = Field(
        20.0, gt=0, description="deadline of one blocking MAVSDK call (command, parameter "
        "read or write): MAVSDK's own retries end in ~3-6 s; past this the call is given up "
        "as hung (CommandTimeout) so a native call that never returns cannot freeze a phase "
        "with the vehicles in the air")
    thread_pool_size: int = Field(32, ge=4, description="asyncio default executor for MAVSDK")
    # fleet-fly (helper E) additions
    monitor_rate_hz: float = Field(20.0, gt=0, le=100.0,
                                   description="separation/fence/failsafe checks per second")
    wait_recheck_s: float = Field(
        0.5, gt=0, le=5.0, description="a fleet-wide wait (fleet.mission.phases._wait_until) is "
        "woken by every vehicle's telemetry and by operator requests; it also looks again "
        "after this long without either, for the parts of its condition a clock drives (the "
        "return legs' end, a hover held 1 s) while no telemetry comes in")
    offboard_stream_first_s: float = Field(1.2, gt=1.0,
                                           description="setpoints streamed before offboard start")
    offboard_confirm_timeout_s: float = Field(3.0, gt=0,
                                              description="OFFBOARD must show in telemetry by")
    hover_timeout_s: float = Field(30.0, gt=0, description="all at start points within")
    hover_speed_max_mps: float = Field(0.5, gt=0, description="'hovering' speed bound")
    offboard_loss_timeout_s: float = Field(
        1.0, gt=0, le=1.3, description="COM_OF_LOSS_T the preflight sets: PX4 holds this long "
        "after the last setpoint (+~0.1 s); <= 1.3 keeps a frozen ground within 1.5 s of Hold")
    datalink_loss_action: int = Field(1, ge=1, le=3,
                                      description="NAV_DLL_ACT set: 1 Hold, 2 Return, 3 Land")
    return_speed_mps: float = Field(3.0, gt=0, le=12, description="commanded return legs")
    tracking_error_max_m: float = Field(1.0, gt=0, description="RMS target (report only)")
    separation_hysteresis_m: float = Field(0.5, ge=0, description="a separation event clears "
                                           "this far above its threshold (no flapping)")
    plan_aware_separation: bool = Field(True, description="pause threshold follows a planned "
                                        "close pass (see fleet.monitor.pause_threshold_m)")
    # re-planning when a vehicle drops out (fleet.mission.dropout, planner.mission.replan); None
    # keeps today's
    # behaviour: a lost link pauses the fleet and an operator decides
    dropout_link_timeout_s: float | None = Field(
        None, gt=0, description="a vehicle without link this long (after link_timeout_s) leaves "
        "the mission for good and the others are re-planned; None: never (the fleet pauses)")
    dropout_on_takeover: bool = Field(
        False, description="a vehicle that leaves offboard (autopilot failsafe, RC pilot) or "
        "reports a low battery also leaves the mission for good and the others are re-planned")
    replan_splice_lead_s: float = Field(
        4.0, gt=0.5, le=30.0, description="the new trajectories start this far ahead of the drop "
        "(mission time): the re-plan must be ready by then, else the fleet pauses")
    replan_timeout_s: float = Field(60.0, gt=0, description="a re-plan taking longer fails")
    replan_refine_lead_s: float = Field(
        60.0, gt=0.5, description="a re-plan stopped by its work budget is refined (a second "
        "re-plan with ReplanParams.refine_max_expansions_total) from this far ahead of when the "
        "first is applied; one not ready by then is dropped (the first one flies on)")


class SimParams(_Model):
    """The simulated PX4-compatible vehicles (fleet.sim): physics, sensors, battery, boot.

    PX4 parameters the simulated autopilot exposes over MAVLink (MPC_XY_P, COM_OF_LOSS_T, ...)
    keep PX4's names and defaults in fleet.sim.params; these are the simulator's own constants.

    ``timing_profile`` picks how long boot, takeoff and landing take (fleet.sim.profiles):
    "px4_sih" (default) as measured on PX4 v1.16 SIH (healthy after 10 s, "Takeoff detected"
    1.9 s after the command, 10 m in ~12 s, landing from 5 m ~13.5 s to detection, home
    altitude jitter ~0.5 m); "fast" the simulator's quick profile for tests whose subject is not
    takeoff/landing timing (healthy after 3 s, 1 s spool-up then MPC_TKO_SPEED, 1 s land
    detection); "quick" quicker still for end-to-end tests that are about neither (healthy after
    1 s, 0.3 s spool-up, climb at 3 m/s and land at 1.5 m/s all the way, 0.3 s land detection:
    ~9 s less per 10 m flight than "fast"). ``boot_s`` / ``land_detect_s`` / ``spool_up_s`` /
    ``climb_mps`` / ``land_mps`` override the profile's value.
    ``battery_profile``: "realistic" (default: drains with flight over ~28 min, so the battery
    failsafes fire at their thresholds) or "sih" (PX4 SIH: 100 -> 50 % in 30 s armed, holds at
    50 %, refills within 8 s of disarm).
    """

    timing_profile: Literal["px4_sih", "fast", "quick"] = Field(
        "px4_sih", description="boot / takeoff / landing timing: measured PX4 SIH, fast, or "
        "quick (fleet.sim.profiles)")
    battery_profile: Literal["realistic", "sih"] = Field(
        "realistic", description="battery model: realistic drain, or PX4 SIH's")
    physics_rate_hz: float = Field(100.0, ge=50.0, le=1000.0, description="fixed integration step")
    boot_s: float | None = Field(None, ge=0, description="not healthy until this after start; "
                                 "None: the timing profile's (px4_sih 10 s, fast 3 s, quick 1 s)")
    vel_p_xy: float = Field(1.8, gt=0, description="velocity loop P (PX4 MPC_XY_VEL_P_ACC)")
    vel_i_xy: float = Field(0.4, ge=0, description="velocity loop I (PX4 MPC_XY_VEL_I_ACC)")
    vel_p_z: float = Field(4.0, gt=0, description="velocity loop P (PX4 MPC_Z_VEL_P_ACC)")
    vel_i_z: float = Field(2.0, ge=0, description="velocity loop I (PX4 MPC_Z_VEL_I_ACC)")
    accel_tau_s: float = Field(0.05, gt=0, description="attitude/thrust response time constant")
    yaw_p: float = Field(2.8, gt=0, description="heading P gain (PX4 MC_YAW_P), 1/s")
    yaw_rate_max_dps: float = Field(200.0, gt=0, description="PX4 MC_YAWRATE_MAX")
    gps_noise_m: float = Field(0.15, ge=0, description="std of the GPS position random walk")
    gps_noise_tau_s: float = Field(5.0, gt=0, description="correlation time of the GPS walk")
    wind_mean_ned_mps2: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="steady disturbance acceleration (wind drag), NED")
    gust_std_mps2: float = Field(0.25, ge=0, description="std of the gust acceleration")
    gust_tau_s: float = Field(2.0, gt=0, description="correlation time of gusts")
    battery_drain_pct_s: float = Field(
        0.06, ge=0, description="realistic battery: drain while armed at hover (100% in ~28 min)")
    battery_drain_speed_pct_s: float = Field(
        0.004, ge=0, description="realistic battery: extra drain per m/s of speed while armed")
    land_detect_s: float | None = Field(
        None, gt=0, description="on the ground this long -> landed; None: the profile's")
    spool_up_s: float | None = Field(
        None, ge=0, description="fast profile: takeoff command to lift-off; None: the profile's")
    climb_mps: float | None = Field(
        None, gt=0, description="takeoff climb rate, overriding the profile's (tests whose "
        "subject is not the takeoff); still clamped to the vehicle's MPC_Z_VEL_MAX_UP")
    land_mps: float | None = Field(
        None, gt=0, description="landing descent rate all the way down (no slow band, no "
        "crawl), overriding the profile's (tests whose subject is not the landing); still "
        "clamped to the vehicle's MPC_Z_VEL_MAX_DN (PX4 parameters: SimVehicleSpec.params)")


__all__ = ["FlightTolerances", "SimParams"]
