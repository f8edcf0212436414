"""Commands cannot be flooded, delayed or replayed (issue 10, part 5), against the real daemon
process, the simulated fleet and real zenoh sessions on loopback. Figures (loop lag, abort
latency during a 1000-command burst) are in bench/bench_daemon.py, not asserted here.

- junk (deep nesting, wrong types, oversize) is refused as malformed, no traceback in the log;
- an expired or far-future command is refused and changes nothing;
- a burst gets every query answered: per-client rate limit, out-of-state refused on arrival,
  "busy" from a full queue (when the burst outruns the loop; the bound itself is
  tests/test_command_gate.py's);
- in flight: a pause sent in the middle of a junk burst is honoured; a resume must name the
  pause it answers; one naming an older pause (sent before a safety pause) cannot lift it;
  no link-loss event from the bursts.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from daemon_helpers import daemon_config, free_tcp_port, free_udp_base, sim_fleet
from daemon_waits import start_flying, wait_daemon_up
from process_helpers import running_daemon

from daemon.ground import DaemonClient, StatusTracker

pytestmark = pytest.mark.timeout(600)  # a hang guard (busy machines)

NESTED = b'{"params": ' + b"[" * 30000 + b"]" * 30000 + b"}"


class Burst:
    """Queries sent without waiting; every answer collected (kind from the reply)."""

    def __init__(self, c: DaemonClient) -> None:
        self.c = c
        self.kinds: list[str] = []
        self.sent = 0
        self._cv = threading.Condition()

    def _on_reply(self, r: Any) -> None:
        sample = r.ok if r.ok is not None else r.err
        try:
            body = json.loads(sample.payload.to_bytes())
            kind = (body.get("data") or {}).get("refused") or ("ok" if body.get("ok") else
                                                               "refused")
        except (ValueError, AttributeError):
            kind = "no daemon reply"
        with self._cv:
            self.kinds.append(kind)
            self._cv.notify_all()

    def send(self, verb: str, body: bytes, client_id: str) -> None:
        self.sent += 1
        self.c.session.get(self.c.keys.cmd(verb), self._on_reply, payload=body, timeout=20.0,
                           attachment=client_id.encode())

    def wait_all(self, timeout_s: float = 30.0) -> list[str]:
        with self._cv:
            assert self._cv.wait_for(lambda: len(self.kinds) >= self.sent, timeout_s), \
                (len(self.kinds), self.sent)
            return list(self.kinds)


def test_junk_expiry_and_bursts_without_flying(tmp_path: Path) -> None:
    zport = free_tcp_port()
    cfg = daemon_config(tmp_path, zport, free_udp_base(3), daemon={
        "planning_worker": "daemon_helpers:quick_plan_worker",
        "commands": {"queue_max": 1, "rate_hz": 1.0, "burst": 10, "total_rate_hz": 1000.0}})
    with running_daemon(cfg, tmp_path / "daemon.log") as d, \
            DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]) as c:
        tr = StatusTracker(c).start()
        wait_daemon_up(tr, d)
        # malformed: deep nesting (under the size cap), wrong types, oversize
        for verb, body, needle in [("plan", NESTED, "more than 256 arrays"),
                                   ("plan", b'{"params": ' + b'{"a": ' * 19 + b"1" + b"}" * 20,
                                    "nested deeper than 16"),
                                   ("plan", b'{"n_uavs": true}', "n_uavs"),
                                   ("plan", b'{"params": {"search": {"max_rounds": true}}}',
                                    "max_rounds"),
                                   ("start", b"x" * 5000, "larger than 4096")]:
            r = c.command(verb, body)
            assert r.replied and not r.ok and needle in (r.error or ""), (verb, r.error)
        # expired (delayed or replayed) and far-future commands change nothing
        r = c.command("plan", {"expires_unix": time.time() - 2.0})
        assert not r.ok and "expired" in (r.error or "") and r.data["refused"] == "expired"
        r = c.command("plan", {"expires_unix": time.time() + 3600})
        assert not r.ok and "ahead" in (r.error or "")
        assert c.status()["state"] == "IDLE"

        # one client's burst: rate limited beyond its burst of 10, every query answered
        b = Burst(c)
        for _ in range(40):
            b.send("start", b"{}", "one-client")
        kinds = b.wait_all()
        assert kinds.count("rate_limited") >= 20 and "no daemon reply" not in kinds, kinds
        # many client ids: commands that cannot fit the state are refused on arrival
        b = Burst(c)
        for k in range(100):
            b.send("start", b"{}", f"id-{k}")
        kinds = b.wait_all()
        assert set(kinds) == {"state"}, kinds
        # counted in the status (published at 4 Hz: wait for the next one)
        assert tr.wait_for(lambda t: ((t.latest or {}).get("commands") or {}).get(
            "refused", {}).get("state", 0) >= 100, 10), tr.latest
        assert c.status()["state"] == "IDLE"
        # the operator's client is not affected by the others' limits
        r = c.command("plan", {"params": {"search": {"max_rounds": 1}}})
        assert r.ok and r.state == "PLANNING", r
    log = d.output()
    assert "Traceback" not in log and "RecursionError" not in log


@pytest.mark.slow  # a whole flight: about 60 s
def test_resume_names_its_pause_and_safety_verbs_win_a_burst(tmp_path: Path) -> None:
    zport, ubase = free_tcp_port(), free_udp_base(3)
    cfg = daemon_config(tmp_path, zport, ubase, daemon={
        "planning_worker": "daemon_helpers:quick_plan_worker",
        "commands": {"queue_max": 2, "total_rate_hz": 1000.0}})
    with sim_fleet(3, ubase) as sim, running_daemon(cfg, tmp_path / "daemon.log") as d, \
            DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]) as c:
        tr = StatusTracker(c).start()
        start_flying(c, tr, d, plan={"params": {"search": {"max_rounds": 1}}})
        pid0 = c.status()["pause_id"]

        # a junk burst from many ids, an operator pause in the middle: the pause is honoured
        b = Burst(c)
        junk = [("plan", NESTED), ("start", b"{}"), ("plan", b'{"n_uavs": true}'),
                ("resume", json.dumps({"pause_id": pid0}).encode()), ("pause", b'{"x": 1}')]
        for k in range(200):
            verb, body = junk[k % len(junk)]
            b.send(verb, body, f"flood-{k % 37}")
            if k == 100:
                r = c.command("pause", {"reason": "operator pause in a burst"})
                assert r.ok and r.state == "PAUSED", r
        kinds = b.wait_all()
        assert "no daemon reply" not in kinds and "ok" not in kinds, kinds
        st = c.status()
        assert st["state"] == "PAUSED" and st["pause_id"] == pid0 + 1, st
        assert "operator" in str(st["pause_reason"])

        # stale resumes from many ids while paused: they fit the state, so they queue; a full
        # queue of two says "busy", the others are refused as stale; none lifts the pause.
        # Whether the queue fills depends on how fast the burst arrives against the daemon's
        # loop (on a loaded machine the loop may drain it as fast: CI saw 150 "refused"), so
        # the queue's bound is checked deterministically in tests/test_command_gate.py and
        # here every answer must be one of the two
        b = Burst(c)
        for k in range(150):
            b.send("resume", json.dumps({"pause_id": pid0}).encode(), f"stale-{k}")
        kinds = b.wait_all()
        assert "refused" in kinds and set(kinds) <= {"busy", "refused"}, kinds
        assert c.status()["state"] == "PAUSED"

        # resume must name the pause it answers
        r = c.command("resume", {})
        assert not r.ok and f"pause_id {pid0 + 1}" in (r.error or ""), r
        r = c.command("resume", {"pause_id": pid0})
        assert not r.ok and f"held by pause {pid0 + 1}" in (r.error or ""), r
        assert c.status()["state"] == "PAUSED"
        r = c.resume()
        assert r.ok and r.state == "EXECUTING", r

        # a safety pause (uav2's battery below the mission minimum, above PX4's own thresholds)
        # after an operator saw pause pid0 + 1: a resume of that older pause (e.g. queued
        # before) cannot lift the new one
        n_ev = len(tr.events)
        sim.vehicle("uav2").low_battery(25.0)
        assert tr.wait_for(lambda t: any(e["kind"] == "battery_low" for e in t.events[n_ev:]),
                           30), [e["kind"] for e in tr.events[n_ev:]]
        assert tr.wait_for(lambda t: t.latest is not None
                           and t.latest.get("pause_id", 0) >= pid0 + 2, 10)
        r = c.command("resume", {"pause_id": pid0 + 1})
        assert not r.ok and "held by pause" in (r.error or "") and "battery_low" in r.error, r
        r = c.command("land", {"reason": "test done"})
        assert r.ok, r
        assert tr.wait_state("LANDED", 150), (tr.states, d.output()[-3000:])
        lost = [e for e in tr.events if e["kind"] == "link_lost"]
        assert lost == [], lost  # the bursts caused no (false) link loss
    assert "Traceback" not in d.output()
