"""End to end: the daemon in its own process, the simulated fleet, real MAVSDK and real zenoh.

The client (this process) plans, starts, pauses, resumes and aborts a mission and sees every
state; a late client gets the status at once; out-of-state commands during flight change nothing;
SIGTERM mid-flight lands the fleet. SIGKILL mid-flight and the recovery by a restarted daemon:
test_daemon_recovery. The same state machine scenarios, with every out-of-state command, the
stopped mission clock and the stop sequence's variants, run in virtual time against the daemon's
controllers: tests/test_vt_daemon_flight.py and tests/test_vt_daemon_recovery.py.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
from daemon_helpers import (
    daemon_config,
    demo_launch_points,
    free_tcp_port,
    free_udp_base,
    sim_fleet,
)
from daemon_waits import (
    COMMAND_GUARD_S,
    PLAN_GUARD_S,
    TAKEOFF_GUARD_S,
    client_for,
    mission_time_s,
    start_flying,
    vehicles_alive,
    wait_daemon_up,
)
from process_helpers import running_daemon

from daemon.ground import StatusTracker

#: mission time flown before the pause, and after the resume before the abort (the mission
#: clock moving again shows the resume took effect)
FLY_BEFORE_PAUSE_S = 2.0
FLY_BEFORE_ABORT_S = 0.5


# the timeout is a hang guard: ~2 min a test on an idle machine, more beside busy loops
pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def test_plan_fly_pause_resume_abort(tmp_path: Path) -> None:
    """The real planner (demo scene, one round) in the daemon's worker process, then the flight."""
    zport, ubase = free_tcp_port(), free_udp_base(3)
    cfg = daemon_config(tmp_path, zport, ubase, worker="daemon.service.planning:plan_in_worker",
                        launch=False)
    with sim_fleet(3, ubase, launch=demo_launch_points(3)) as sim, \
            running_daemon(cfg, tmp_path / "daemon.log") as d, client_for(zport) as c:
        tr = StatusTracker(c).start()
        progress: list[dict] = []
        telemetry: dict[str, list[dict]] = {}
        c.subscribe_progress(progress.append)
        c.subscribe_telemetry(lambda vid, t: telemetry.setdefault(vid, []).append(t))
        wait_daemon_up(tr, d)

        # planning runs in a worker process: status keeps flowing and progress is published
        during: list[str] = []
        c.subscribe_status(lambda s: during.append(s["state"]))
        r = c.command("plan", {"scene": "demo", "request_id": "plan-1", "params": {
            "search": {"max_rounds": 1}}})
        assert r.ok and r.state == "PLANNING" and r.raw["request_id"] == "plan-1", r
        assert tr.wait_state("PLANNED", 2 * PLAN_GUARD_S), (tr.states, c.status())
        # the status (4 Hz) kept flowing meanwhile (see also test_daemon_service)
        assert during.count("PLANNING") >= 2, during
        rounds = [p["planning"]["round"] for p in progress if p.get("planning")]
        assert max(rounds) >= 1, rounds
        assert any(p["planning"]["coverage"] > 0 for p in progress if p.get("planning"))
        plan = c.plan()
        assert plan is not None and plan["schema"] == "reconfleet.plan/1"
        assert len(plan["vehicles"]) == 3 and plan["scene"]["name"] == "demo"

        # one round is short of the coverage target: start needs the operator's explicit yes
        r = c.command("start", timeout_s=60.0)
        assert not r.ok and "INCOMPLETE" in (r.error or "") and r.state == "PLANNED", r
        r = c.command("start", {"accept_incomplete": True}, timeout_s=60.0)
        assert r.ok, r
        assert tr.wait_state("EXECUTING", TAKEOFF_GUARD_S), (tr.states, d.output()[-3000:])
        # the vehicles' liveliness tokens (their PUT events)
        assert tr.wait_for(lambda t: vehicles_alive(t) == {"uav1", "uav2", "uav3"}, 30), \
            tr.liveliness

        # an out-of-state command in flight is refused over zenoh and changes nothing (every
        # verb and state: tests/test_vt_daemon_flight.py, in virtual time)
        r = c.command("start")
        assert not r.ok and r.replied and r.state == "EXECUTING", r
        assert c.status()["state"] == "EXECUTING"

        # a late client gets the current status at once: by a query, answered by the daemon
        # (no wait for the next periodic status; its latency is a figure of bench/bench_daemon)
        with client_for(zport) as late:
            got: list[dict] = []
            current = late.watch_status(got.append, timeout_s=30.0)
            assert current is not None and current["state"] == "EXECUTING"
            assert set(current["vehicles"]) == {"uav1", "uav2", "uav3"}
            assert current["min_separation_m"] is not None

        # pause, resume (naming the pause) and abort over zenoh; that the mission clock stops
        # while paused, and the resume refusals: tests/test_vt_daemon_flight.py
        # (after FLY_BEFORE_PAUSE_S of mission time, then FLY_BEFORE_ABORT_S more: the daemon's
        # published mission clock, not the wall clock, which the steps above already used)
        assert tr.wait_for(lambda t: mission_time_s(t) >= FLY_BEFORE_PAUSE_S,
                           COMMAND_GUARD_S), tr.latest
        r = c.command("pause", {"reason": "test pause"})
        assert r.ok and r.state == "PAUSED", (r, [e["message"] for e in tr.events][-10:])
        assert tr.wait_state("PAUSED", 5)
        paused_at_s = mission_time_s(tr)
        r = c.resume()
        assert r.ok and r.state == "EXECUTING", r
        assert tr.wait_for(lambda t: mission_time_s(t) >= paused_at_s + FLY_BEFORE_ABORT_S,
                           COMMAND_GUARD_S), tr.latest
        r = c.command("abort", {"reason": "test abort"})
        assert r.ok and r.state == "RETURNING", r
        assert c.command("abort").ok is False  # already aborting: refused
        assert tr.wait_state("ABORTED", TAKEOFF_GUARD_S), (tr.states, d.output()[-3000:])
        for k in range(3):
            st = sim.vehicle(k + 1).true_state()
            assert not st.in_air and not st.armed

        expected = ["IDLE", "PLANNING", "PLANNED", "PREFLIGHT", "TAKEOFF", "EXECUTING",
                    "PAUSED", "EXECUTING", "RETURNING", "ABORTED"]
        # the state events, in their order (one reliable publisher); tr.states also merges the
        # status samples, which a loaded machine can deliver out of order with the events
        assert tr.wait_for(lambda t: any(e["kind"] == "state" and e["data"]["to"] == "ABORTED"
                                         for e in t.events), 30), tr.states
        states = ["IDLE"] + [e["data"]["to"] for e in tr.events if e["kind"] == "state"]
        assert states == expected, (states, tr.states)
        # telemetry: every vehicle, in order, with the documented fields (its rate against the
        # wall clock is a figure of bench/bench_daemon.py, not asserted here)
        for vid in ("uav1", "uav2", "uav3"):
            tms = telemetry[vid]
            stamps = [tm["t_daemon_unix"] for tm in tms]
            assert len(tms) >= 20 and stamps == sorted(stamps), (vid, len(tms))
            last = tms[-1]
            for key in ("lat_deg", "lon_deg", "alt_m", "pos_enu_m", "vel_enu_mps",
                        "heading_deg", "battery_pct", "flight_mode", "armed", "link_quality",
                        "tracking_error_m"):
                assert key in last
        kinds = {e["kind"] for e in tr.events}
        assert {"state", "command", "phase"} <= kinds, kinds
        seq = [e["seq"] for e in tr.events]
        assert seq == sorted(seq) and len(set(seq)) == len(seq)

        # the mission directory
        status = c.status()
        mdir = tmp_path / "missions" / status["mission_id"]
        summary = json.loads((mdir / "summary.json").read_text())
        assert summary["outcome"] == "aborted" and summary["final_state"] == "ABORTED"
        assert summary["flown_length_m"] > 10 and summary["min_separation_m"] > 5
        assert summary["jerk_energy"] > 0 and summary["flight_time_s"] > 5
        for name in ("plan.json", "config.json", "events.jsonl", "captures.json",
                     "telemetry-uav1.jsonl", "state.json"):
            assert (mdir / name).exists(), name


def test_sigterm_mid_flight_lands_the_fleet(tmp_path: Path) -> None:
    """SIGTERM to the daemon process, ``on_signal: return`` (``land``, and the commands refused
    while stopping: tests/test_vt_daemon_flight.py, in virtual time)."""
    how = "return"
    zport, ubase = free_tcp_port(), free_udp_base(2)
    cfg = daemon_config(tmp_path, zport, ubase, n=2, daemon={
        "on_signal": how, "signal_hold_s": 1.0,
        "planning_worker": "daemon_helpers:quick_plan_worker"})
    with sim_fleet(2, ubase) as sim, client_for(zport) as c:
        tr = StatusTracker(c).start()
        with running_daemon(cfg, tmp_path / "daemon.log") as d:
            start_flying(c, tr, d)
            d.signal(signal.SIGTERM)
            assert tr.wait_state("PAUSED", 30), tr.states
            assert d.wait(TAKEOFF_GUARD_S) == 0, d.output()[-3000:]
            for k in range(2):
                st = sim.vehicle(k + 1).true_state()
                assert not st.in_air and not st.armed, st
                # flew the return legs: down at its launch point
                assert float((st.pos_ned[:2] ** 2).sum() ** 0.5) < 1.5, st.pos_ned
            assert tr.states[-3:] == ["PAUSED", "RETURNING", "LANDED"], tr.states
            assert any(e["kind"] == "shutdown" and how in e["message"] for e in tr.events)
            assert any(e["kind"] == "shutdown" for e in tr.events)
            mdirs = [p for p in (tmp_path / "missions").iterdir() if p.name != "plans"]
            assert len(mdirs) == 1
            summary = json.loads((mdirs[0] / "summary.json").read_text())
            assert summary["outcome"] == "landed"
            # one summary format with `reconfleet fly` (daemon.service.fly_runner.flight_summary)
            assert summary["phase"] == "landed" and summary["error"] is None
            assert summary["captures_taken"] <= summary["captures_planned"] > 0
            assert set(summary["vehicle_state"].values()) == {"landed"}
            assert summary["success"] is (summary["captures_taken"] ==
                                          summary["captures_planned"])
            assert not (mdirs[0] / "report.png").exists()  # daemon.mission_report: false
