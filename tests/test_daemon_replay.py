"""A replayed command (its ``request_id`` seen already from that client) is refused "duplicate
request_id" and does not act twice (daemon.service.seen_requests, through
daemon.service.command_gate), over a real zenoh session on loopback: the real ``Daemon`` runs
in-process on its own thread (no vehicles needed: nothing flies), a ``DaemonClient`` commands
it. The table is bounded (daemon.config.CommandLimits.request_ids_per_client,
request_id_ttl_s); its size and expiry rules are checked on ``SeenRequests`` itself."""

from __future__ import annotations

import asyncio
import sys
import threading
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).parent))
from daemon_helpers import daemon_config, free_tcp_port, free_udp_base

from daemon.config import load_config
from daemon.ground import DaemonClient, StatusTracker
from daemon.service import Daemon, InlineWorker, SeenRequests

UP_S = 60.0  # hang guards (a busy machine), not figures
PLAN = {"params": {"search": {"max_rounds": 1}}}


def test_a_replayed_request_id_is_refused_and_does_not_act_twice(tmp_path: Path) -> None:
    zport = free_tcp_port()
    cfg = load_config(daemon_config(tmp_path, zport, free_udp_base(2), n=2))
    d = Daemon(cfg, worker=InlineWorker(cfg.daemon.planning_worker))
    held: dict[str, Any] = {}

    async def serve() -> int:
        held["loop"] = asyncio.get_running_loop()
        return await d.run()

    th = threading.Thread(target=lambda: held.setdefault("rc", asyncio.run(serve())))
    th.start()
    try:
        with DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]) as c:
            tr = StatusTracker(c).start()
            assert tr.wait_state("IDLE", UP_S), tr.states
            r = c.command("plan", {**PLAN, "request_id": "plan-7"})
            assert r.ok and r.state == "PLANNING", r
            assert tr.wait_state("PLANNED", UP_S), tr.states
            # the same request again (a replay: new expiry, same request_id): refused, and
            # the daemon does not plan again
            r = c.command("plan", {**PLAN, "request_id": "plan-7"})
            assert not r.ok and "duplicate request_id" in (r.error or ""), r
            assert r.data["refused"] == "duplicate" and r.state == "PLANNED", r
            planning = [tr for tr in d.ctx.sm.history if tr.applied and
                        tr.after.value == "PLANNING"]
            assert len(planning) == 1, d.ctx.sm.history
            # another client may use that id; this client a new one
            with DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]) as other:
                r = other.command("land", {"request_id": "plan-7"})
                assert not r.ok and r.data["refused"] == "state", r  # not "duplicate"
            r = c.command("plan", {**PLAN, "request_id": "plan-8"})
            assert r.ok and r.state == "PLANNING", r
    finally:
        loop = held.get("loop")
        if loop is not None:
            loop.call_soon_threadsafe(d.request_stop)
        th.join(UP_S)
    assert not th.is_alive() and held.get("rc") == 0, held


def test_the_seen_table_is_bounded_in_size_clients_and_time() -> None:
    seen = SeenRequests(max_clients=2, per_client=3, ttl_s=10.0)
    assert seen.first("a", "r1", 0.0) and not seen.first("a", "r1", 5.0)
    assert seen.first("a", None, 0.0) and seen.first("a", None, 0.0)  # no id: never a replay
    assert seen.first("a", "r1", 10.5)  # older than ttl_s: forgotten
    for rid in ("r2", "r3", "r4"):
        assert seen.first("a", rid, 11.0)
    assert len(seen) == 3 and seen.first("a", "r1", 11.0)  # pushed out by the newer three
    assert seen.first("b", "r1", 11.0) and seen.first("c", "r1", 11.0)  # "a" forgotten
    assert len(seen) == 2 and seen.first("a", "r4", 11.0)
    seen.forget("c", "r1")  # refused busy: it never ran, may come again
    assert seen.first("c", "r1", 12.0)
