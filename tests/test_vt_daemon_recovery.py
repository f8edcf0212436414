"""The daemon's recoveries, in virtual time (tests/vt_daemon_helpers.py: the daemon's controllers
on an in-process simulated fleet).

In flight: a 4 s link drop of uav2 lets its autopilot's offboard-loss failsafe hold it and the
daemon pauses; an operator ``resume`` takes it back (fresh in-air preflight, OFFBOARD, the leg
back to its planned position) and the mission goes on. An RC pilot's switch of uav1 to the very
same mode (Hold) stays final: resume is refused.

Killed in SWAP (issue 14): two vehicles fly sortie 1 of a mission split for a small battery
(tests/sortie_helpers.py), land and wait in SWAP; the daemon dies there (what it left on disk at
that moment is what a restarted daemon finds). The restarted daemon goes RECOVERING -> SWAP with
the mission, its next sortie and its mission clock in the status, refuses ``start``, and
``next_sortie`` flies sortie 2: the capture manifest numbers on from sortie 1's rows, sortie 2's
captures come later on the same mission clock, the mission lands and its summary covers both
sorties (run 2, recovered).

Over real processes (SIGKILL of the daemon mid-flight, a restarted daemon recovering the vehicles
in the air): tests/test_daemon_recovery.py.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from daemon_helpers import assert_recovered_records
from vt_daemon_helpers import VtDaemon, copy_tree

from fleet.sim import InProcessVehicle

PLAN = {"params": {"search": {"max_rounds": 1}}, "request_id": "plan-1"}


def test_link_drop_hold_then_resume_rejoins_and_an_rc_hold_stays(tmp_path: Path) -> None:
    vd = VtDaemon(tmp_path, n=2, flight={"deadman_stall_s": 2.0})

    def seen(kind: str, vid: str | None = None) -> bool:
        m = vd.ctx.mission
        return m is not None and any(e.kind == kind and (vid is None or e.vehicle_id == vid)
                                     for e in m.events)

    async def scenario(vd: VtDaemon) -> None:
        m = await vd.plan_and_fly(PLAN, 1.0)
        uav1, uav2 = vd.sim.vehicle(1), vd.sim.vehicle(2)
        uav2.link_drop(4.0)
        await vd.state_is("PAUSED")
        await vd.until(lambda: seen("failsafe_hold", "uav2"), "uav2's failsafe hold")
        assert uav2.true_state().mode.name == "LOITER"
        await vd.until(lambda: seen("link_regained", "uav2"), "uav2's link back")
        # the operator resumes (refused while a monitor condition is still active)
        tries = 0
        while not (r := await vd.resume("link back")).ok:
            tries += 1
            assert tries < 40, r
            t0 = vd.vt.now()
            await vd.until(lambda t0=t0: vd.vt.now() >= t0 + 0.5, "0.5 s")
        await vd.until(lambda: seen("rejoined") or seen("resume_failed"), "the rejoin")
        assert seen("rejoin_preflight_ok") and seen("rejoined"), \
            [e.message for e in m.events if e.kind == "resume_failed"]
        assert uav2.true_state().mode.name == "OFFBOARD"
        await vd.until(lambda: (vd.status().get("clock_rate") or 0) > 0.9, "clock rate 1")
        assert vd.state == "EXECUTING"
        # an RC pilot switches uav1 to Hold: no failsafe, so it stays the pilot's
        n_paused = vd.states().count("PAUSED")
        uav1.operator_mode("HOLD")
        await vd.until(lambda: vd.states().count("PAUSED") > n_paused, "paused again")
        await vd.until(lambda: seen("left_offboard", "uav1"), "uav1 left offboard")
        assert not seen("failsafe_hold", "uav1")
        r = await vd.resume()
        assert not r.ok and "uav1 not under mission control" in (r.error or ""), r
        assert vd.state == "PAUSED"

    vd.run(scenario)


def _state(mdir: Path) -> dict:
    return json.loads((mdir / "state.json").read_text())


def _captures(mdir: Path) -> list[dict]:
    return json.loads((mdir / "captures.json").read_text())["captures"]


@pytest.mark.parametrize("last_state", ["swap", "returning"])
def test_killed_in_swap_restarts_into_swap_and_flies_the_next_sortie(tmp_path: Path,
                                                                    last_state: str) -> None:
    """``last_state`` "swap": killed once state.json says SWAP; "returning": killed after the
    fleet wrote sorties.json but before the daemon's SWAP reached state.json (two threads write
    them; the CI saw it), so state.json still holds sortie 1's RETURNING: SWAP all the same."""
    worker = {"planning_worker": "sortie_helpers:sortie_plan_worker"}
    vd = VtDaemon(tmp_path, n=2, daemon=worker, flight={"deadman_stall_s": 2.0})
    seen: dict[str, object] = {}

    async def second(vd2: VtDaemon) -> None:
        await vd2.state_is("SWAP")
        assert "RECOVERING" in vd2.states()
        st = vd2.status()
        assert st["state"] == "SWAP" and st["mission_id"] == seen["mid"]
        rec = seen["rec"]
        assert isinstance(rec, dict)
        assert st["recovery"]["next_sortie"] == 2
        assert st["recovery"]["mission_clock_s"] == pytest.approx(rec["mission_clock_s"])
        r = await vd2.command("start")
        assert not r.ok and r.state == "SWAP", r
        r = await vd2.command("next_sortie", {"reason": "batteries swapped"})
        assert r.ok and r.state == "PREFLIGHT", r
        await vd2.state_is("LANDED")
        await vd2.flight_done()

    async def first(vd: VtDaemon) -> None:
        assert (await vd.command("plan", {"request_id": "plan-1"})).ok
        await vd.state_is("PLANNED")
        assert (await vd.command("start")).ok
        await vd.state_is("SWAP")
        mdir = vd.mission_dir
        await vd.until(lambda: (mdir / "sorties.json").exists(), "sorties.json")
        await vd.until(lambda: _state(mdir)["state"] == "swap", "state.json: swap")
        rec = json.loads((mdir / "sorties.json").read_text())
        rows1 = _captures(mdir)
        assert rec["next_sortie"] == 2 and rec["sorties"] == 2 and rows1
        assert rec["captures_recorded"] == len(rows1)
        assert all(not v.true_state().armed for v in vd.sim.vehicles)
        seen.update(mid=mdir.name, mdir=mdir, rec=rec, rows1=rows1)
        # the daemon dies here: what is on disk now is what the next one finds
        left = tmp_path / "left-on-disk"
        copy_tree(mdir, left)
        await vd.stop_flight()
        copy_tree(left, mdir)
        assert not (mdir / "summary.json").exists()
        st = _state(mdir)
        assert st["sortie"] == 1, st
        if last_state == "returning":  # what the last write before SWAP's left on disk
            (mdir / "state.json").write_text(json.dumps({**st, "state": "returning",
                                                         "fleet_phase": "landing"}))
        vd2 = VtDaemon(tmp_path, n=2, sim=vd.sim, vt=vd.vt, daemon=worker,
                       flight={"deadman_stall_s": 2.0})
        await vd2.serve(second)

    vd.run(first)
    mdir, rows1, rec = seen["mdir"], seen["rows1"], seen["rec"]
    assert isinstance(mdir, Path) and isinstance(rows1, list) and isinstance(rec, dict)
    rows = _captures(mdir)
    assert [r["index"] for r in rows] == list(range(len(rows)))  # one numbering
    assert rows[:len(rows1)] == rows1 and len(rows) > len(rows1)
    later = rows[len(rows1):]
    assert min(r["mission_time_s"] for r in later) >= rec["mission_clock_s"]
    assert all(abs(r["mission_time_s"] - r["planned_time_s"]) < 0.5 for r in later)
    summary = json.loads((mdir / "summary.json").read_text())
    assert summary["outcome"] == "landed" and summary["run"] == 2 and summary["recovered"]
    assert [f["sortie"] for f in summary["sorties"]] == [1, 2]
    assert summary["captures_taken"] == len(rows) == summary["captures_planned"]
    kinds = [json.loads(line)["kind"] for line in
             (mdir / "events.jsonl").read_text().splitlines()
             if json.loads(line).get("run") == 2]
    assert "swap_resumed" in kinds and "sortie_start" in kinds and "landed" in kinds


RECORDS = ("events.jsonl", "telemetry-uav1.jsonl", "telemetry-uav2.jsonl")
#: how long (virtual s) the "killed" daemon's links stay cut: longer than the cancelled
#: flight's clean-up takes, so nothing it sends reaches the vehicles (asserted)
KILLED_LINKS_S = 30.0


def test_killed_mid_flight_restart_recovers_and_returns(tmp_path: Path) -> None:
    """A daemon dies mid-flight: its links go silent (the vehicles' offboard-loss failsafe
    holds them in the air), what it had written is what the next daemon finds. The restarted
    daemon goes RECOVERING, reconnects and reports each vehicle, refuses plan/start/pause/
    resume, and ``return`` flies every vehicle's return legs down to its launch point; both
    runs' records are in the mission directory (run 1 a prefix, run 2 appended)."""
    vd = VtDaemon(tmp_path, n=2, flight={"deadman_stall_s": 2.0})
    seen: dict[str, object] = {}

    def holding(v: InProcessVehicle) -> bool:
        st = v.true_state()
        return bool(st.in_air and st.mode.name in ("HOLD", "LOITER", "AUTO_LOITER"))

    async def second(vd2: VtDaemon) -> None:
        sim = vd2.sim

        def recovered() -> bool:
            s = vd2.status()
            return s["state"] == "RECOVERING" and all(
                v["connected"] and v["in_air"] and v["state"] == "hold"
                for v in s["vehicles"].values())

        await vd2.until(recovered, "RECOVERING with every vehicle reconnected, holding")
        st = vd2.status()
        assert st["mission_id"] == seen["mid"] and st["fleet_phase"] == "recovering"
        assert st["recovery"]["active"] and st["recovery"]["run"] == 2
        assert st["recovery"]["interrupted_state"] == "EXECUTING"
        mt = seen["mt"]
        assert isinstance(mt, float)
        assert st["recovery"]["interrupted_mission_time_s"] >= mt - 1.0
        assert set(st["recovery"]["vehicles"]) == {"uav1", "uav2"}
        assert [u["mission_id"] for u in st["unfinished"]] == [seen["mid"]]
        assert all(holding(v) for v in sim.vehicles)  # nothing is streamed meanwhile
        for verb in ("plan", "start", "pause", "resume"):
            r = await vd2.command(verb)
            assert not r.ok and r.state == "RECOVERING", (verb, r)
        r = await vd2.command("return", {"reason": "recover the fleet"})
        assert r.ok and r.state == "RETURNING", r
        await vd2.state_is("LANDED")
        await vd2.flight_done()
        assert vd2.recorded_states(run=2) == vd2.states()[1:], vd2.recorded_states(run=2)
        assert vd2.states()[-3:] == ["RECOVERING", "RETURNING", "LANDED"], vd2.states()
        assert vd2.recorded_states(run=2) == vd2.states()[1:], vd2.recorded_states(run=2)
        for v in sim.vehicles:
            ts = v.true_state()
            assert not ts.in_air and not ts.armed, ts
            # the planned return legs: down at its launch point (its home, NED origin)
            assert float((ts.pos_ned[:2] ** 2).sum() ** 0.5) < 1.5, ts.pos_ned
        assert vd2.status()["unfinished"] == []

    async def first(vd: VtDaemon) -> None:
        m = await vd.plan_and_fly(PLAN, 3.0)
        mdir = vd.mission_dir
        seen.update(mid=mdir.name, mdir=mdir, mt=float(m.mission_time_s))
        # the daemon dies here: its links go silent, its files stay as they are now
        left = tmp_path / "left-on-disk"
        copy_tree(mdir, left)
        for v in vd.sim.vehicles:
            v.link_drop(KILLED_LINKS_S)
        await vd.stop_flight()
        assert not any(v.link_up for v in vd.sim.vehicles), "clean-up outlived the cut"
        copy_tree(left, mdir)
        seen["run1"] = {name: (mdir / name).read_bytes() for name in RECORDS}
        await vd.until(lambda: all(holding(v) for v in vd.sim.vehicles), "failsafe holds")
        await vd.until(lambda: all(v.link_up for v in vd.sim.vehicles), "links back")
        assert all(holding(v) for v in vd.sim.vehicles)
        vd2 = VtDaemon(tmp_path, n=2, sim=vd.sim, vt=vd.vt, flight={"deadman_stall_s": 2.0})
        await vd2.serve(second)

    vd.run(first)
    mdir, run1 = seen["mdir"], seen["run1"]
    assert isinstance(mdir, Path) and isinstance(run1, dict)
    assert all(run1.values()), {k: len(v) for k, v in run1.items()}
    assert_recovered_records(mdir, run1)


def test_a_recovery_whose_return_fails_lands_the_vehicles(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The restarted daemon's ``return`` fails (here: the planned return legs raise as when
    PX4 refuses OFFBOARD because no setpoint got through in time, seen under load): the
    vehicles it took over in the air are landed where they are, the mission ends FAILED, and
    none is left in Hold in the air (the guide: after the first arm, every failure path ends
    on the ground; a recovery owns vehicles that are flying)."""
    import fleet.mission.recovery as recovery
    from fleet.errors import FleetError

    vd = VtDaemon(tmp_path, n=2, flight={"deadman_stall_s": 2.0})

    def holding(v: InProcessVehicle) -> bool:
        st = v.true_state()
        return bool(st.in_air and st.mode.name in ("HOLD", "LOITER", "AUTO_LOITER"))

    async def refused(m: object, **kw: object) -> None:
        raise FleetError("uav1: offboard start denied (COMMAND_DENIED)")

    async def second(vd2: VtDaemon) -> None:
        def recovered() -> bool:
            s = vd2.status()
            return s["state"] == "RECOVERING" and all(
                v["connected"] and v["in_air"] for v in s["vehicles"].values())

        await vd2.until(recovered, "RECOVERING with every vehicle reconnected in the air")
        monkeypatch.setattr(recovery, "_fly_return", refused)
        r = await vd2.command("return", {"reason": "recover the fleet"})
        assert r.ok, r
        await vd2.state_is("FAILED")
        await vd2.flight_done()
        for v in vd2.sim.vehicles:
            ts = v.true_state()
            assert not ts.in_air and not ts.armed, ts
        kinds = [e["kind"] for e in vd2.recorded_events() if e.get("run") == 2]
        assert "safe_end" in kinds and "landed" in kinds, kinds

    async def first(vd: VtDaemon) -> None:
        await vd.plan_and_fly(PLAN, 3.0)
        mdir = vd.mission_dir
        left = tmp_path / "left-on-disk"  # the daemon dies here: its files stay as they are
        copy_tree(mdir, left)
        for v in vd.sim.vehicles:
            v.link_drop(KILLED_LINKS_S)
        await vd.stop_flight()
        copy_tree(left, mdir)
        await vd.until(lambda: all(holding(v) for v in vd.sim.vehicles), "failsafe holds")
        await vd.until(lambda: all(v.link_up for v in vd.sim.vehicles), "links back")
        vd2 = VtDaemon(tmp_path, n=2, sim=vd.sim, vt=vd.vt, flight={"deadman_stall_s": 2.0})
        await vd2.serve(second)

    vd.run(first)
