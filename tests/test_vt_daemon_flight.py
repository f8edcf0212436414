"""The daemon's state machine through a whole mission, in virtual time (tests/vt_daemon_helpers.py:
the daemon's controllers, publisher, command handler and shutdown sequence on an in-process
simulated fleet).

plan -> start -> EXECUTING; out-of-state commands in flight change nothing; pause stops the
mission clock, a resume must name its pause, abort returns and lands the fleet (ABORTED) with the
summary and the mission directory written. A stop request (SIGTERM) mid-flight pauses, holds,
then lands where the vehicles are (``on_signal: land``) or flies the return legs (``return``),
refusing all but land/abort meanwhile. The same over real processes, real MAVSDK and real zenoh:
tests/test_daemon_e2e.py.
"""

from __future__ import annotations

import asyncio
import json
import signal
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from vt_daemon_helpers import VtDaemon

PLAN = {"params": {"search": {"max_rounds": 1}}, "request_id": "plan-1"}


def test_plan_fly_pause_resume_abort(tmp_path: Path) -> None:
    vd = VtDaemon(tmp_path, n=2)  # three vehicles: the same flight over MAVSDK (e2e)

    async def scenario(vd: VtDaemon) -> None:
        r = await vd.command("plan", PLAN)
        assert r.ok and r.state == "PLANNING" and r.data["n_uavs"] == 2, r
        await vd.state_is("PLANNED")
        meta = vd.status()["plan"]
        assert meta["n_vehicles"] == 2 and sum(meta["captures_planned"].values()) > 0
        r = await vd.command("start")
        assert r.ok and r.state == "PREFLIGHT" and r.data["mission_id"], r
        await vd.state_is("EXECUTING")
        # out-of-state commands in flight change nothing
        for verb in ("start", "resume", "plan", "next_sortie"):
            r = await vd.command(verb)
            assert not r.ok and r.state == "EXECUTING", (verb, r)
        st = vd.status()
        assert st["state"] == "EXECUTING" and set(st["vehicles"]) == {"uav1", "uav2"}
        assert st["min_separation_m"] is not None

        m = vd.ctx.mission
        assert m is not None
        await vd.until(lambda: m.mission_time_s >= 2.0, "mission time 2 s")
        r = await vd.command("pause", {"reason": "test pause"})
        assert r.ok and r.state == "PAUSED", r
        mt, t0 = m.mission_time_s, vd.vt.now()
        await vd.until(lambda: vd.vt.now() >= t0 + 2.5, "2.5 s paused")  # ramp: 1 s
        assert m.mission_time_s - mt < 1.0, (mt, m.mission_time_s)
        # a resume names the pause it answers
        r = await vd.command("resume")
        assert not r.ok and "pause_id" in (r.error or "") and r.state == "PAUSED", r
        r = await vd.command("resume", {"pause_id": vd.ctx.pause_id + 1})
        assert not r.ok and r.state == "PAUSED", r
        r = await vd.resume()
        assert r.ok and r.state == "EXECUTING", r
        t1 = vd.vt.now()
        await vd.until(lambda: vd.vt.now() >= t1 + 1.5, "1.5 s executing")
        assert m.mission_time_s > mt + 0.5
        r = await vd.command("abort", {"reason": "test abort"})
        assert r.ok and r.state == "RETURNING", r
        r = await vd.command("abort")
        assert not r.ok, r  # already aborting: refused
        await vd.state_is("ABORTED")
        await vd.flight_done()
        assert vd.on_ground()
        st = vd.status()  # the state's number: one per change since IDLE (0)
        assert st["state"] == "ABORTED" and st["state_seq"] == len(vd.states()) - 1, st

    vd.run(scenario)
    assert vd.states() == ["IDLE", "PLANNING", "PLANNED", "PREFLIGHT", "TAKEOFF", "EXECUTING",
                           "PAUSED", "EXECUTING", "RETURNING", "ABORTED"], vd.states()
    mdir = vd.mission_dir
    summary = json.loads((mdir / "summary.json").read_text())
    assert summary["outcome"] == "aborted" and summary["final_state"] == "ABORTED"
    assert summary["flown_length_m"] > 10 and summary["min_separation_m"] > 5
    assert summary["jerk_energy"] > 0 and summary["flight_time_s"] > 5
    for name in ("plan.json", "config.json", "events.jsonl", "captures.json",
                 "telemetry-uav1.jsonl", "state.json"):
        assert (mdir / name).exists(), name
    assert json.loads((mdir / "state.json").read_text())["state"].upper() == "ABORTED"
    events = vd.recorded_events()
    # the whole way down is on disk, the final RETURNING -> ABORTED included (recorded after
    # the summary, before the mission log closed)
    assert vd.recorded_states() == vd.states()[3:], (vd.recorded_states(), vd.states())
    last = [e["kind"] for e in events if "state_seq" in e][-2:]
    assert last == ["summary", "state"], last
    kinds = {e["kind"] for e in events}
    assert {"state", "phase"} <= kinds, kinds
    seq = [e["seq"] for e in events if "seq" in e]
    assert seq == sorted(seq) and len(set(seq)) == len(seq)
    # every event names its state's number (state_seq), in the events' order; a state event
    # the number of the state it announces, one more than the one before
    daemon_events = [e for e in events if "state_seq" in e]
    numbers = [e["state_seq"] for e in daemon_events]
    assert numbers == sorted(numbers) and {"state"} <= {e["kind"] for e in daemon_events}
    changes = [e for e in daemon_events if e["kind"] == "state"]
    assert all(e["state"] == e["data"]["to"] for e in changes), changes
    assert [e["state_seq"] for e in changes] == list(range(
        changes[0]["state_seq"], changes[0]["state_seq"] + len(changes))), changes
    states = vd.states()  # the number of a state: its place among the states since IDLE
    assert all(states[e["state_seq"]] == e["state"] for e in changes), (states, changes)


@pytest.mark.parametrize("how", ["land", "return"])
def test_stop_request_mid_flight_lands_the_fleet(tmp_path: Path, how: str) -> None:
    vd = VtDaemon(tmp_path, n=2, daemon={"on_signal": how, "signal_hold_s": 1.0})

    async def scenario(vd: VtDaemon) -> int:
        await vd.plan_and_fly(PLAN, 1.0)
        vd.shutdown.request(signal.SIGTERM)
        r = await vd.command("pause")
        assert not r.ok and "shutting down" in (r.error or ""), r
        return await vd.shutdown.run()

    assert vd.run(scenario) == 0
    assert vd.on_ground()
    assert vd.states()[-3:] == ["PAUSED", "RETURNING", "LANDED"], vd.states()
    if how == "return":  # flew the return legs: down at its launch point (its home)
        for v in vd.sim.vehicles:
            pos = v.true_state().pos_ned
            assert float((pos[:2] ** 2).sum() ** 0.5) < 1.5, (v.id, pos)
    events = vd.recorded_events()
    assert any(e["kind"] == "shutdown" and how in e["message"] for e in events)
    assert vd.recorded_states() == vd.states()[3:], (vd.recorded_states(), vd.states())
    summary = json.loads((vd.mission_dir / "summary.json").read_text())
    assert summary["outcome"] == "landed"
    # one summary format with `reconfleet fly` (daemon.service.fly_runner.flight_summary)
    assert summary["phase"] == "landed" and summary["error"] is None
    assert summary["captures_taken"] <= summary["captures_planned"] > 0
    assert set(summary["vehicle_state"].values()) == {"landed"}
    assert summary["success"] is (summary["captures_taken"] == summary["captures_planned"])
    assert not (vd.mission_dir / "report.png").exists()  # daemon.mission_report: false


def test_failed_preflight_ends_failed_and_events_jsonl_says_so(tmp_path: Path) -> None:
    """A vehicle below the battery minimum: the preflight refuses, the mission ends FAILED
    (nobody armed), and the mission directory's events.jsonl ends on PREFLIGHT -> FAILED."""
    vd = VtDaemon(tmp_path, n=2)

    async def scenario(vd: VtDaemon) -> None:
        assert (await vd.command("plan", PLAN)).ok
        await vd.state_is("PLANNED")
        vd.sim.vehicle("uav2").low_battery(vd.cfg.flight.battery_min_pct - 5.0)
        assert (await vd.command("start")).ok
        await vd.state_is("FAILED")
        await vd.flight_done()
        assert vd.on_ground()

    vd.run(scenario)
    assert vd.states()[-2:] == ["PREFLIGHT", "FAILED"], vd.states()
    summary = json.loads((vd.mission_dir / "summary.json").read_text())
    assert summary["outcome"] == "failed" and "battery" in summary["error"], summary
    assert vd.recorded_states() == ["PREFLIGHT", "FAILED"], vd.recorded_states()
    kinds = [e["kind"] for e in vd.recorded_events()]
    assert "preflight_failed" in kinds and kinds.index("summary") < len(kinds) - 1, kinds


def test_an_operator_abort_during_the_stop_hold_still_brings_the_fleet_down(
        tmp_path: Path) -> None:
    """``on_signal: return``: an operator's abort (or land) during the stop request's hold
    (both accepted while stopping) moves the state to RETURNING first; the shutdown's own
    ``return`` then does not fit. The stop sequence must not fail on it (a failure there
    cancelled the flight task: the vehicles were left in Hold in the air): it waits until the
    fleet is down, and the operator's command is what it flew."""
    vd = VtDaemon(tmp_path, n=2, daemon={"on_signal": "return", "signal_hold_s": 3.0})

    async def scenario(vd: VtDaemon) -> int:
        await vd.plan_and_fly(PLAN, 1.0)
        vd.shutdown.request(signal.SIGTERM)
        stop = asyncio.ensure_future(vd.shutdown.run())
        await vd.state_is("PAUSED")
        r = await vd.command("abort", {"reason": "operator during the stop hold"})
        assert r.ok and r.state == "RETURNING", r
        return await stop

    assert vd.run(scenario) == 0
    assert vd.on_ground()
    assert vd.states()[-3:] == ["PAUSED", "RETURNING", "ABORTED"], vd.states()
    summary = json.loads((vd.mission_dir / "summary.json").read_text())
    assert summary["final_state"] == "ABORTED" and set(summary["vehicle_state"].values()) == {
        "landed"}, summary


def test_the_mission_directory_records_the_plan_flown_not_the_file_as_it_is_now(
        tmp_path: Path) -> None:
    """The plan file changes on disk between ``plan`` and ``start`` (tampered, or rewritten):
    the daemon flies the plan it loaded and checked, so that is the plan.json its mission
    directory keeps (a crash recovery flies its return legs from it). It copied the file."""
    vd = VtDaemon(tmp_path, n=2)

    async def scenario(vd: VtDaemon) -> None:
        assert (await vd.command("plan", PLAN)).ok
        await vd.state_is("PLANNED")
        assert vd.ctx.plan_meta is not None
        path = Path(vd.ctx.plan_meta["path"])
        doc = json.loads(path.read_text())
        doc["vehicles"][0]["launch"][0] += 50.0  # someone else's edit
        path.write_text(json.dumps(doc))
        assert (await vd.command("start")).ok
        assert (await vd.command("abort")).ok  # in PREFLIGHT: nothing armed
        await vd.flight_done()

    vd.run(scenario)
    assert vd.ctx.plan is not None
    kept = json.loads((vd.mission_dir / "plan.json").read_text())
    flown = [float(x) for x in vd.ctx.plan.vehicles[0].launch_enu]
    assert kept["vehicles"][0]["launch"] == flown, (kept["vehicles"][0]["launch"], flown)


def test_a_phase_read_before_a_pause_does_not_undo_it(tmp_path: Path) -> None:
    """The telemetry loop reads the fleet's phase in its snapshot, then awaits (the vehicles'
    liveliness tokens: zenoh calls on a thread) before it hands that phase to ``follow_phase``;
    the fleet may have paused meanwhile. A phase read before the pause ("executing") moved the
    state machine from PAUSED back to EXECUTING: a status saying executing for a paused fleet.
    The state follows the fleet's phase as it is when it is followed."""
    vd = VtDaemon(tmp_path, n=2)

    async def scenario(vd: VtDaemon) -> None:
        m = await vd.plan_and_fly(PLAN, 1.0)
        stale = str(m.phase)  # what a telemetry tick read before its await
        assert stale == "executing"
        r = await vd.command("pause", {"reason": "operator"})
        assert r.ok and vd.state == "PAUSED", r
        vd.missions.follow_phase(stale)  # the tick, after its await
        assert vd.state == "PAUSED", vd.states()
        assert (await vd.command("land")).ok
        await vd.flight_done()

    vd.run(scenario)
    assert vd.on_ground()
    states = vd.states()
    assert states[states.index("PAUSED") + 1] == "RETURNING", states
