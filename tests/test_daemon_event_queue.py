"""The daemon's event queue (daemon.service.event_queue, in daemon.service.zenoh_iface) is bounded
by ``zenoh.event_queue_max``: a full queue drops the oldest info event (counted, WARNING once
then DEBUG), never a state change or a warning / error (safety) event. It was unbounded: a zenoh
session that blocked (BLOCK congestion control, a slow subscriber) let it grow without end."""

from __future__ import annotations

import asyncio
import json
import logging
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from daemon_helpers import daemon_config, free_tcp_port, free_udp_base

from daemon.config import ZenohConfig, load_config
from daemon.service import EventQueue, daemon_zenoh
from daemon.wire import payloads

MAX = 16


def _event(seq: int, kind: str, level: str = "info") -> payloads.EventPayload:
    return payloads.build_event(seq, kind, f"{kind} {seq}", state="EXECUTING", state_seq=5,
                                vehicle_id=None, data={}, level=level,  # type: ignore[arg-type]
                                mission_time_s=1.0)


def test_a_full_event_queue_drops_the_oldest_info_events_never_safety_or_state(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    cfg = load_config(daemon_config(tmp_path, free_tcp_port(), free_udp_base(2), n=2,
                                    zenoh={"event_queue_max": MAX}))
    iface = daemon_zenoh(cfg)  # not opened: the events wait in its queue
    assert iface.events.max_len == MAX
    sent_info: list[int] = []
    with caplog.at_level(logging.DEBUG, logger="daemon.service.event_queue"):
        seq = 0
        for k in range(3 * MAX):  # a burst: info events, a state change and a warning between
            seq += 1
            sent_info.append(seq)
            iface.publish_event(_event(seq, "status_text"))
            if k % 4 == 0:
                seq += 1
                iface.publish_event(_event(seq, "state"))
                seq += 1
                iface.publish_event(_event(seq, "separation", "warning"))
    q = iface.events
    waiting = [json.loads(q.get_nowait()) for _ in range(len(q))]
    kinds = [e["kind"] for e in waiting]
    n_safety = 3 * MAX // 4
    assert kinds.count("state") == kinds.count("separation") == n_safety, kinds  # all kept
    seqs = [e["seq"] for e in waiting]
    assert seqs == sorted(seqs), seqs  # in order
    info = [e["seq"] for e in waiting if e["kind"] == "status_text"]
    assert info == sent_info[len(sent_info) - len(info):], info  # the newest kept
    assert q.dropped == len(sent_info) - len(info) > 0, (q.dropped, info)
    drops = [r for r in caplog.records if "event queue full" in r.getMessage()]
    assert len(drops) == q.dropped and drops[0].levelno == logging.WARNING, drops[:2]
    assert all(r.levelno == logging.DEBUG for r in drops[1:])


def test_the_oldest_droppable_goes_first_and_a_queue_of_safety_events_grows() -> None:
    q = EventQueue(3)
    q.put(b"a", "status_text", "info")
    q.put(b"b", "state", "info")
    q.put(b"c", "flight_mode", "info")
    q.put(b"d", "fence", "error")  # full: the oldest droppable ("a") goes
    assert q.kinds() == ["state", "flight_mode", "fence"] and q.dropped == 1
    q.put(b"e", "link_lost", "warning")  # "c" goes
    assert q.kinds() == ["state", "fence", "link_lost"] and q.dropped == 2
    q.put(b"f", "capture", "info")  # nothing droppable waits: the newcomer is dropped
    assert q.kinds() == ["state", "fence", "link_lost"] and q.dropped == 3
    q.put(b"g", "separation", "warning")  # safety: kept, the queue grows past its bound
    assert q.kinds() == ["state", "fence", "link_lost", "separation"] and q.dropped == 3

    async def drain() -> list[bytes]:
        return [await q.get() for _ in range(len(q))]

    assert asyncio.run(drain()) == [b"b", b"d", b"e", b"g"] and q.empty()


def test_the_bound_is_in_the_config_model() -> None:
    assert ZenohConfig().event_queue_max == 1000
    with pytest.raises(ValueError, match="event_queue_max"):
        ZenohConfig(event_queue_max=0)
