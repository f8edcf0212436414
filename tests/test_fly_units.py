"""Monitor vs its reference, setpoint time scaling, frames with different origins, records."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fleet.mission import MissionRecorder, find_unfinished
from fleet.params import FlightTolerances
from fleet.safety import (
    SafetyMonitor,
    VehicleSample,
    pairwise_separation,
    reference_pairwise_separation,
)
from fleet.stream import (
    Clock,
    ClockState,
    FakeTime,
    LegPath,
    SetpointGenerator,
    kinematics_at,
    leg_duration_s,
)
from planner.frames import VehicleFrame, enu_to_geodetic
from planner.params import GeoOrigin, SafetyParams

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import ORIGIN, synthetic_plan

coords = st.floats(-50, 50, allow_nan=False)
vels = st.floats(-8, 8, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 5).flatmap(lambda n: st.tuples(
    arrays(np.float64, (n, 3), elements=coords), arrays(np.float64, (n, 3), elements=vels))),
    st.floats(0.0, 3.0))
def test_vectorised_separation_matches_reference(pv: tuple[np.ndarray, np.ndarray],
                                                 horizon: float) -> None:
    pos, vel = pv
    d, dp, tp = pairwise_separation(pos, vel, horizon)
    rd, rdp, _ = reference_pairwise_separation(pos, vel, horizon, n_samples=801)
    n = len(pos)
    vmax = float(np.max(np.linalg.norm(vel[:, None] - vel[None], axis=-1)))
    tol = vmax * horizon / 800 + 1e-9
    off = ~np.eye(n, dtype=bool)
    assert np.allclose(d[off], rd[off], atol=1e-9)
    assert np.all(dp[off] <= rdp[off] + 1e-9)  # exact minimum is never above the sampled one
    assert np.all(dp[off] >= rdp[off] - tol)
    assert np.all(dp[off] <= d[off] + 1e-9)
    assert np.all((tp >= 0) & (tp <= horizon))
    assert np.allclose(d, d.T) and np.allclose(dp, dp.T)


def _sample(vid: str, pos: list[float], vel: list[float], **kw: object) -> VehicleSample:
    return VehicleSample(vid, np.array(pos, float), np.array(vel, float), **kw)  # type: ignore[arg-type]


def test_monitor_pause_hold_and_edges() -> None:
    mon = SafetyMonitor(["a", "b"], SafetyParams(d_safe_m=5, separation_margin_m=2,
                                                 prediction_horizon_s=2), FlightTolerances())
    far = {"a": _sample("a", [0, 0, 10], [0, 0, 0]), "b": _sample("b", [20, 0, 10], [0, 0, 0])}
    assert mon.check(0.0, far, None, 0.0) == []
    closing = {"a": _sample("a", [0, 0, 10], [3, 0, 0]), "b": _sample("b", [10, 0, 10], [-3, 0, 0])}
    ev = mon.check(1.0, closing, None, 1.0)
    assert [e.kind for e in ev] == ["separation_warning"]  # predicted 0 m within 2 s
    assert ev[0].action == "pause" and ev[0].vehicles == ("a", "b")
    assert ev[0].data["distance_m"] == pytest.approx(10.0)
    assert mon.check(1.1, closing, None, 1.1) == []  # edge-triggered: no repeat
    close = {"a": _sample("a", [0, 0, 10], [0, 0, 0]), "b": _sample("b", [4, 0, 10], [0, 0, 0])}
    ev = mon.check(2.0, close, None, 2.0)
    assert [e.kind for e in ev] == ["separation_violation"] and ev[0].action == "hold"
    assert mon.min_separation_m == pytest.approx(4.0)
    ev = mon.check(3.0, far, None, 3.0)
    assert [e.kind for e in ev] == ["separation_clear"]
    assert not mon.blocking_reasons()


def test_monitor_fence_vehicle_faults() -> None:
    safety = SafetyParams(fence_distance_m=8, fence_time_s=2)
    mon = SafetyMonitor(["a"], safety, FlightTolerances(battery_min_pct=30))
    mon.expect_offboard["a"] = True
    plan = {"a": np.array([0.0, 0, 10])}
    s = {"a": _sample("a", [9, 0, 10], [0, 0, 0])}
    assert mon.check(0, s, plan, 100.0) == []
    assert mon.check(0, s, plan, 101.9) == []
    ev = mon.check(0, s, plan, 102.1)
    assert [e.kind for e in ev] == ["fence_breach"] and ev[0].action == "pause"
    bad = {"a": _sample("a", [0, 0, 10], [0, 0, 0], gps_ok=False, battery_pct=20,
                        flight_mode="POSCTL")}
    kinds = {e.kind for e in mon.check(0, bad, plan, 103)}
    assert kinds == {"gps_lost", "battery_low", "left_offboard", "fence_clear"}
    lost = {"a": _sample("a", [0, 0, 10], [0, 0, 0], link_ok=False)}
    kinds = {e.kind for e in mon.check(0, lost, plan, 104)}
    assert "link_lost" in kinds


def test_setpoints_follow_time_scaling_exactly() -> None:
    plan = synthetic_plan(1)
    traj = plan.vehicles[0].trajectory
    ft = FakeTime(0.0)
    c = Clock(ft, pause_decel_s=2.0)
    c.start()
    ft.advance(3.0)
    c.pause()
    ft.advance(0.7)
    s = c.state()
    _, vel, acc, _, _ = kinematics_at(traj, s)
    # numerical chain rule: d/dt p(tau(t)) and d2/dt2
    h = 1e-4
    p = [traj.position(c.state_at(s.t_s + k * h).tau_s) for k in (-1, 0, 1)]
    assert np.allclose(vel, (p[2] - p[0]) / (2 * h), atol=1e-5)
    assert np.allclose(acc, (p[2] - 2 * p[1] + p[0]) / h ** 2, atol=1e-3)
    assert 0 < s.rate < 1 and s.rate_dot < 0
    end = kinematics_at(traj, ClockState(0, traj.duration_s + 5, 1.0, 0.0))
    assert np.allclose(end[0], traj.position(traj.duration_s)) and not end[1].any()


def test_frames_with_different_vehicle_origins() -> None:
    """The same plan point reaches two vehicles as different local NED coordinates that both
    map back to it; a vehicle at its own origin is at its home in the plan frame."""
    home_a = np.array([0.0, -5.0, 0.0])
    home_b = np.array([120.0, 40.0, 3.0])
    oa, ob = (GeoOrigin(lat=g[0], lon=g[1], alt=g[2])
              for g in enu_to_geodetic(np.array([home_a, home_b]), ORIGIN))
    fa, fb = VehicleFrame(ORIGIN, oa), VehicleFrame(ORIGIN, ob)
    target = np.array([60.0, 20.0, 12.0])
    na, nb = fa.plan_enu_to_ned(target), fb.plan_enu_to_ned(target)
    assert np.allclose(na, [25.0, 60.0, -12.0], atol=0.01)
    assert np.allclose(nb, [-20.0, -60.0, -9.0], atol=0.01)
    assert np.allclose(fa.ned_to_plan_enu(na), target, atol=1e-6)
    assert np.allclose(fb.ned_to_plan_enu(nb), target, atol=1e-6)
    assert np.allclose(fb.ned_to_plan_enu(np.zeros(3)), home_b, atol=1e-6)
    gen = SetpointGenerator("b", LegPath([home_b + np.array([0, 0, 5.0]), target], [10.0], 0.3), fb)
    sp = gen.at(ClockState(0, 5.0, 1.0, 0.0))
    assert np.allclose(sp.vel_ned, [sp.vel_enu[1], sp.vel_enu[0], -sp.vel_enu[2]])
    assert sp.yaw_deg == pytest.approx(math.degrees(0.3))


def test_leg_path_limits_and_rest_ends() -> None:
    T = leg_duration_s(20.0, 3.0, 2.0)
    path = LegPath([[0, 0, 0], [20, 0, 0]], [T], 0.0)
    ts = np.linspace(0, T, 2001)
    v = np.array([np.linalg.norm(path.derivative(t, 1)) for t in ts])
    a = np.array([np.linalg.norm(path.derivative(t, 2)) for t in ts])
    assert v.max() <= 3.0 + 1e-6 and a.max() <= 2.0 + 1e-3
    assert v[0] == 0 and v[-1] < 1e-9
    assert np.allclose(path.position(T), [20, 0, 0])


def test_recorder_files_atomic_state_and_unfinished(tmp_path: Path) -> None:
    rec = MissionRecorder.create(tmp_path, "t 1/bad")
    assert rec.dir.parent == tmp_path and rec.dir.name.endswith("-t-1-bad")
    rec.write_plan({"schema": "x", "v": np.arange(3)})
    rec.event({"kind": "phase", "t_s": 1.0})
    rec.telemetry({"vehicle_id": "uav1", "t_s": 0.1, "pos_enu": np.zeros(3)})
    rec.capture({"index": 0, "vehicle": "uav1", "mission_time_s": 1.0, "actual_e_m": 1.5})
    rec.state("executing", 3.2)
    assert json.loads((rec.dir / "plan.json").read_text())["v"] == [0, 1, 2]
    assert json.loads((rec.dir / "events.jsonl").read_text().splitlines()[0])["kind"] == "phase"
    assert (rec.dir / "captures.csv").read_text().splitlines()[0].startswith("index,vehicle")
    assert json.loads((rec.dir / "captures.json").read_text())["captures"][0]["actual_e_m"] == 1.5
    un = find_unfinished(tmp_path)
    assert len(un) == 1 and un[0]["state"] == "executing" and un[0]["mission_time_s"] == 3.2
    rec.finish({"ok": True, "x": float("nan")})
    assert json.loads((rec.dir / "summary.json").read_text())["x"] is None
    assert (rec.dir / "telemetry-uav1.jsonl").read_text().count("\n") == 1
    assert find_unfinished(tmp_path) == []


def test_monitor_hysteresis_and_plan_aware_threshold() -> None:
    tol = FlightTolerances(separation_hysteresis_m=0.5)
    mon = SafetyMonitor(["a", "b"], SafetyParams(d_safe_m=5, separation_margin_m=2,
                                                 prediction_horizon_s=2), tol)
    assert mon.pause_threshold_m(None) == 7.0
    assert mon.pause_threshold_m(20.0) == 7.0
    assert mon.pause_threshold_m(6.5) == pytest.approx(5.5)  # planned close pass
    assert mon.pause_threshold_m(5.2) == 5.0
    strict = SafetyMonitor(["a", "b"], SafetyParams(), FlightTolerances(
        plan_aware_separation=False))
    assert strict.pause_threshold_m(6.5) == 7.0

    def at(d: float) -> dict[str, VehicleSample]:
        return {"a": _sample("a", [0, 0, 10], [0, 0, 0]), "b": _sample("b", [d, 0, 10], [0, 0, 0])}

    kinds = [e.kind for d in (6.9, 7.1, 7.3, 6.95, 7.6) for e in mon.check(0, at(d), None, 0)]
    assert kinds == ["separation_warning", "separation_clear"]  # no flapping around 7 m
    # the plan itself passes at 6.5 m: holding 6.6 m is as planned, 5.9 m is not
    plan = {("a", "b"): 6.5}
    mon2 = SafetyMonitor(["a", "b"], SafetyParams(), tol)
    assert mon2.check(0, at(6.6), None, 0, plan) == []
    ev = mon2.check(0, at(5.4), None, 0, plan)
    assert [e.kind for e in ev] == ["separation_warning"]
    assert ev[0].data["threshold_m"] == pytest.approx(5.5)


def test_hung_mavsdk_call_is_given_up_with_command_timeout() -> None:
    """A blocking MAVSDK call that never returns (seen once in CI: the fleet hovered after
    takeoff until the test killed ``fly``) raises CommandTimeout naming the call and the
    vehicle after ``command_timeout_s``; the mission can then go on or land."""
    import asyncio
    import threading

    from fleet.errors import CommandFailed, CommandTimeout
    from fleet.link import Vehicle, VehicleConfig

    release = threading.Event()

    class HungParam:
        def get_param_float(self, name: str) -> float:
            release.wait(30.0)
            return 0.0

    v = Vehicle(VehicleConfig(id="uav1", url="udpin://127.0.0.1:1", system_id=1),
                FlightTolerances(command_timeout_s=0.2))
    v.param = HungParam()  # type: ignore[assignment]

    async def run() -> BaseException:
        try:
            await v.get_param("SIH_KDV", "float")
        except CommandFailed as err:
            return err
        finally:
            release.set()  # lets the executor thread end (asyncio.run waits for it)
        raise AssertionError("a hung call returned")

    err = asyncio.run(run())
    assert isinstance(err, CommandTimeout)
    assert err.vehicle_id == "uav1" and "reading SIH_KDV did not return" in err.reason


def test_a_hung_blocking_call_does_not_keep_the_process_alive(tmp_path: Path) -> None:
    """A MAVSDK call that never returns must not keep ``fly`` from exiting after the landing:
    call_blocking's thread is a daemon thread, not a pool thread joined at loop close and exit."""
    import subprocess

    script = tmp_path / "hang.py"
    script.write_text(
        "import asyncio, threading\n"
        "from fleet.link.mavsdk_runtime import call_blocking\n"
        "async def main():\n"
        "    try:\n"
        "        await call_blocking(threading.Event().wait, 0.1)\n"
        "    except TimeoutError:\n"
        "        print('timed out')\n"
        "asyncio.run(main())\n")
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=60, env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "timed out"


@settings(max_examples=60, deadline=None)
@given(st.floats(-5.0, 200.0), st.floats(0.0, 1.0), st.floats(-0.6, 0.6))
def test_precomputed_kinematics_match_the_reference(tau_s: float, rate: float,
                                                    rate_dot: float) -> None:
    """fleet.stream.fast_eval (the setpoint thread's per-tick path) against kinematics_at
    through the Trajectory interface, before, inside and after the plan."""
    from fleet.stream import QuinticKinematics

    traj = synthetic_plan(1).vehicles[0].trajectory
    fast = QuinticKinematics(traj)
    for tau in (tau_s, traj.duration_s * min(1.0, tau_s / 200.0), traj.duration_s + 1.0):
        st_ = ClockState(0.0, tau, rate, rate_dot)
        got, ref = fast.at(st_), kinematics_at(traj, st_)
        for a, b in zip(got, ref, strict=True):
            assert np.allclose(a, b, atol=1e-9, rtol=1e-9)
