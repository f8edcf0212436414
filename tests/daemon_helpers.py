"""What a daemon test gives the daemon and what it checks the daemon left: ports, configs, a
quick planning worker, the simulated fleet, the mission records of a recovered run.

The end-to-end tests run the real daemon (``python -m daemon.cli daemon -c CONFIG``,
tests/process_helpers.py) in its own process, the real simulated fleet (fleet.sim.SimFleet,
threads of the test process) reached by real MAVSDK from the daemon over UDP on 127.0.0.1, and
real zenoh sessions on loopback (the waits on them: tests/daemon_waits.py).

``quick_plan_worker`` is a planning worker for tests that need a plan fast: it runs in the
daemon's planning process like the real one, reports progress, and writes a real plan file
(planner.io.planfile) with one small square per vehicle (a few tens of seconds of flight). The real
planner (plan_in_worker on the demo scene) is used by ``test_daemon_e2e_planner``.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from sim_helpers import QUICK_BRISK_SIM, with_vertical_limits

from daemon.cli.processes import free_tcp_port, free_udp_base  # noqa: F401
from fleet.sim.profiles import QUICK_CLIMB_MPS, QUICK_LAND_MPS

LAUNCH_SPACING_M = 25.0
#: the vertical speed limits of every daemon test's config (``planner.limits``): the simulated
#: vehicles' quick timing profile climbs and lands at PX4's defaults (MPC_Z_VEL_MAX_UP/DN), and
#: the return legs' climbs and descents (fleet.mission.phases._build_return_legs) fly at the
#: plan's limits, 1.0 m/s down by default: with these, a three-vehicle return takes ~20 s less
QUICK_LIMITS: dict[str, float] = {"v_up_mps": QUICK_CLIMB_MPS, "v_down_mps": QUICK_LAND_MPS}


def launch_points(n: int) -> np.ndarray:
    return np.array([[i * LAUNCH_SPACING_M, -5.0, 0.0] for i in range(n)])


def demo_launch_points(n: int) -> np.ndarray:
    """The built-in demo scene's launch points (those the real planner uses by default)."""
    from planner.scene import default_launch_points

    return np.asarray(default_launch_points("demo", n))


def daemon_config(tmp: Path, zport: int, udp_base: int, n: int = 3, worker: str | None = None,
                  launch: bool = True, **extra: Any) -> Path:
    """A config file for a daemon flying n simulated vehicles; returns its path.

    launch=False leaves the launch points to the plan (the real planner: the scene's defaults).
    """
    vehicles = []
    for i in range(n):
        v: dict[str, Any] = {"id": f"uav{i + 1}", "url": f"udpin://127.0.0.1:{udp_base + i}",
                             "system_id": i + 1}
        if launch:
            v["launch_enu_m"] = [float(x) for x in launch_points(n)[i]]
        vehicles.append(v)
    cfg: dict[str, Any] = {
        "fleet_id": "test",
        "missions_dir": str(tmp / "missions"),
        "fleet": {"vehicles": vehicles},
        # the dead-man is not under test through the daemon (tests/test_fly_stall_*.py): on a
        # shared 2-core machine with busy loops beside it, 0.5 s stalls of the daemon's loop
        # happen, and a dead-man Hold pauses the mission for the operator
        "flight": {"connect_timeout_s": 15.0, "health_timeout_s": 30.0,
                   "takeoff_timeout_s": 60.0, "land_timeout_s": 90.0,
                   "pause_decel_s": 1.0, "resume_accel_s": 1.0, "deadman_stall_s": 2.0},
        "zenoh": {"listen": [f"tcp/127.0.0.1:{zport}"]},
        "planner": {"limits": dict(QUICK_LIMITS)},
        # the mission report (matplotlib, seconds of CPU) is tested through the demo
        # (tests/test_ops_demo.py) and ``reconfleet report`` (tests/test_ops_report.py)
        "daemon": {"signal_hold_s": 1.0, "mission_report": False,
                   "planning_worker": worker or "daemon_helpers:quick_plan_worker"},
    }
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(cfg.get(key), dict):
            cfg[key] = {**cfg[key], **value}
        else:
            cfg[key] = value
    path = tmp / "reconfleet.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def quick_plan_worker(req: dict[str, Any]) -> dict[str, Any]:
    """A planning worker for tests: progress, then a small square per vehicle (real plan file).

    ``params.search.max_rounds`` = number of progress rounds (0.3 s each: planning takes a
    while, so tests can watch status flowing meanwhile); seed 666 fails like a planner would.
    """
    from daemon.service import report_progress
    from planner.errors import PlanningError
    from planner.io import Capture, Plan, VehiclePlan, plan_params_dict, write_plan
    from planner.params import GeoOrigin, PlannerParams, VehicleLimits
    from planner.traj import min_jerk_through

    params = PlannerParams.model_validate(req["params"])
    rounds = params.search.max_rounds
    for r in range(1, rounds + 1):
        time.sleep(0.3)
        report_progress({"round": r, "coverage": r / rounds, "elapsed_s": 0.3 * r,
                         "message": f"quick round {r}"})
    if req["seed"] == 666:
        raise PlanningError("no valid plan (seed 666 always fails)")
    n = int(req["n_uavs"])
    launch = np.asarray(req["launch_enu_m"]) if req["launch_enu_m"] else launch_points(n)
    limits = VehicleLimits(v_xy_mps=3.0, a_max_mps2=1.5)
    side = 8.0
    vehicles = []
    for i in range(n):
        start = launch[i] + [0.0, 0.0, 5.0 + 2.0 * i]
        square = np.array([[0, 0, 0], [0, side, 0], [side, side, 0], [side, 0, 0], [0, 0, 0]])
        wps = start + square
        yaw = np.array([0.0, 0.0, math.pi / 2, math.pi, math.pi])
        traj = min_jerk_through(wps, None, limits=limits, yaw_rad=yaw)
        caps = [Capture(float(t), traj.position(t), float(traj.yaw(t)), -0.5)
                for t in traj.duration_s * np.array([0.25, 0.5, 0.75])]
        vehicles.append(VehiclePlan(f"uav{i + 1}", launch[i], traj, caps))
    origin = GeoOrigin(**req["origin"]) if req["origin"] else GeoOrigin()
    plan = Plan(origin=origin, scene_path=None, scene_sha256="0" * 64,
                params=plan_params_dict(params), vehicles=vehicles,
                metrics={"quick": True}, scene_name=f"quick-{req['scene']}")
    # not the requested scene's name: squares that were not planned in that scene (the plan
    # check before start rebuilds a named built-in scene and would refuse its sha256)
    write_plan(plan, req["out_path"])
    return {"path": req["out_path"], "metrics": {"quick": True}}


def sim_fleet(n: int, udp_base: int, launch: np.ndarray | None = None, **kw: Any) -> Any:
    """n simulated vehicles standing at ``launch`` (default: ``launch_points(n)``)."""
    from fleet.sim import SimFleet, sim_specs_for
    from planner.params import GeoOrigin

    pts = launch_points(n) if launch is None else launch
    # the quick timing profile (fleet.sim.profiles), climbing and landing briskly
    # (sim_helpers.QUICK_BRISK_SIM): no daemon test is about takeoff/landing timing
    kw.setdefault("params", QUICK_BRISK_SIM)
    return SimFleet(with_vertical_limits(sim_specs_for(pts, GeoOrigin()), kw["params"]),
                    base_port=udp_base, **kw)


def record_runs(path: Path) -> set[int]:
    """The ``run`` numbers of the JSON lines in ``path``."""
    return {json.loads(line).get("run") for line in path.read_text().splitlines() if line}


def assert_recovered_records(mdir: Path, run1: dict[str, bytes]) -> None:
    """A mission directory after a recovered, landed second run: run 1's records untouched (a
    prefix of each file ``run1`` names), run 2 appended; summary, state and run-2 events say
    recovered, returned and landed."""
    for name, before in run1.items():
        after = (mdir / name).read_bytes()
        assert after.startswith(before) and len(after) > len(before), name
        assert record_runs(mdir / name) == {1, 2}, name
    summary = json.loads((mdir / "summary.json").read_text())
    assert summary["outcome"] == "landed" and summary["final_state"] == "LANDED"
    assert summary["run"] == 2 and summary["recovered"] is True
    assert summary["flown_length_m"] > 1.0
    state = json.loads((mdir / "state.json").read_text())
    assert state["run"] == 2 and state["state"] == "landed"
    run2 = [e for e in map(json.loads, (mdir / "events.jsonl").read_text().splitlines())
            if e.get("run") == 2]
    kinds = [e["kind"] for e in run2]
    assert "recovered" in kinds and "return" in kinds and "landed" in kinds, kinds
    # the daemon's state changes, the final one included (recorded before the log closed)
    states = [e["data"]["to"] for e in run2 if e["kind"] == "state" and "state_seq" in e]
    assert states == ["RECOVERING", "RETURNING", "LANDED"], states
