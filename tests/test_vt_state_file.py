"""state.json has one writer and one vocabulary (fleet.mission.records.MissionRecorder.state,
daemon.service.persistence): every write is numbered where its state is read, and a write
whose number is not newer than the state on disk is not written, whatever thread runs it.

It had two writers: the fleet's phase changes (on the event loop, fleet phase names such as
``landing``) and the daemon's states (queued to the status I/O thread): a queued older daemon
state could land after a newer phase, and a crash-recovery reader saw two vocabularies."""

from __future__ import annotations

import json
import sys
import threading
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from vt_daemon_helpers import VtDaemon

from daemon.service import MissionLog, MissionState
from fleet.mission import MissionRecorder

PLAN = {"params": {"search": {"max_rounds": 1}}, "request_id": "plan-1"}


def test_an_older_state_write_never_replaces_a_newer_one(tmp_path: Path) -> None:
    rec = MissionRecorder.create(tmp_path, "m")
    older = rec.state_seq()  # taken first (e.g. a periodic write queued in the I/O thread)
    newer = rec.state_seq()
    assert rec.state("paused", 4.0, seq=newer)
    late = threading.Thread(target=rec.state, args=("executing", 3.0), kwargs={"seq": older})
    late.start()
    late.join()
    doc = json.loads((rec.dir / "state.json").read_text())
    assert doc["state"] == "paused" and doc["write_seq"] == newer, doc
    assert rec.state("returning", 5.0)  # no number given: the next one, newest
    assert json.loads((rec.dir / "state.json").read_text())["state"] == "returning"
    rec.close()
    # the daemon's mission log: its final state is never replaced by a write queued before
    ml = MissionLog.create(tmp_path, "d", {}, None)
    queued = ml.state_seq()
    ml.state("LANDED", 9.0, final=True, seq=ml.state_seq())
    ml.state("RETURNING", 8.0, seq=queued)
    assert json.loads((ml.directory / "state.json").read_text())["state"] == "landed"
    assert ml.recorder.phase_states is False  # the fleet's phases do not write it
    ml.close()


def test_state_json_holds_only_the_daemons_states_in_order_through_a_flight(
        tmp_path: Path) -> None:
    vd = VtDaemon(tmp_path, n=2)
    seen: list[tuple[int, str]] = []

    def look() -> None:
        ml = vd.ctx.mission_log
        if ml is None:
            return
        try:
            doc = json.loads((ml.directory / "state.json").read_text())
        except (OSError, ValueError):
            return  # not written yet
        if not seen or seen[-1][0] != doc["write_seq"]:
            seen.append((doc["write_seq"], doc["state"]))

    async def scenario(vd: VtDaemon) -> None:
        vd.sim.on_step.append(look)
        await vd.plan_and_fly(PLAN, 1.0)
        assert (await vd.command("land")).ok
        await vd.flight_done()
        look()

    vd.run(scenario)
    daemon_words = {s.value.lower() for s in MissionState}
    states = [s for _, s in seen]
    assert set(states) <= daemon_words, states  # never a fleet phase such as "landing"
    assert [n for n, _ in seen] == sorted(n for n, _ in seen), seen  # newer each time
    assert states[-1] == "landed" and "executing" in states and "returning" in states, states
