"""The machine's own timer floor: how late does a process that does nothing but wait wake up?

    .venv/bin/python bench/bench_timer.py [--seconds 60] [--rates 20,50] [--spin 10]

A setpoint tick cannot be earlier than the operating system (and, on a virtual machine, the host)
lets the process run. This measures that floor with no MAVSDK, no asyncio and no work at all:

- ``timer``: a bare loop sleeping to absolute deadlines ``t0 + k / rate`` (``time.sleep`` is
  ``clock_nanosleep`` on Linux) and recording how late each wake-up is, the same measure as the
  mission clock's tick lateness;
- ``spin``: a loop reading ``CLOCK_MONOTONIC`` as fast as it can for ``--spin`` seconds; every gap
  between two consecutive readings longer than 1 ms is time the process was not running at all
  (preempted by another process or, on a VM, by the host), whatever its priority.

bench/bench_fleet.py runs ``timer`` beside every flight, at the same moments as the setpoint
thread (``aligned_timer_child``, ``paired_ratios``): a child process whose only thread sleeps to
the same absolute deadlines as the setpoint thread (the flight sends it the grid, ``t0 + k /
rate``, once executing), in the same scheduling class (``raise_thread_priority`` with the
setpoint thread's arguments), so every host steal or preemption that makes one wake late is
there for the other too. The kernel schedules threads, not processes: a thread of another
process at the same class and deadline wakes as a native thread of ours would; what it does not
have is our GIL, which is what the ratio is meant to show. Ticks are paired by deadline and the
run is cut into windows (``--window-s`` of bench_fleet, 20 s): per window p99 ours / p99 floor,
reported as the median and spread (p25-p75, min-max) over the windows, beside the pooled p99
ratio of all paired ticks and the per-tick excess (ours - floor at the same deadline). A floor
measured in another stretch of time (or over a whole run, as before) varies between runs as much
as the margin: on this VM its p99 is a handful of host steals.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fleet.stream import (
    percentile,  # the mission clock's own tick percentile
    raise_thread_priority,
)


def timer_lateness(rate_hz: float, seconds: float, stop: Any = None) -> list[float]:
    """Lateness (s) of every wake-up of a bare absolute-deadline loop; ``stop``: an optional
    connection whose first message ends the loop early."""
    period = 1.0 / rate_hz
    t0 = time.monotonic()
    out: list[float] = []
    k = 1
    while k * period <= seconds:
        deadline = t0 + k * period
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        out.append(max(0.0, time.monotonic() - deadline))
        k += 1
        if stop is not None and stop.poll():
            break
    return out


def timer_child(rate_hz: float, seconds: float, conn: Any,
                sched: tuple[Any, ...] = ("normal",)) -> None:
    """Child-process entry: run ``timer_lateness`` until told to stop, send the samples back.
    ``sched``: ``raise_thread_priority``'s arguments, the setpoint thread's own treatment, so
    the floor gets the same (ours / floor stays like for like)."""
    raise_thread_priority(*sched)
    conn.send(timer_lateness(rate_hz, seconds, conn))


#: the floor's stand-in for one setpoint: MAVSDK sends SET_POSITION_TARGET_LOCAL_NED as one
#: MAVLink 2 datagram (10 header + 53 payload + 2 checksum bytes) with one sendto per vehicle
SETPOINT_DATAGRAM_BYTES = 65
_DRAIN_BYTES = 4096  # the sink's receive buffer per read (a datagram is far smaller)


def _loopback_sink() -> tuple[Any, Any]:
    """A UDP socket on 127.0.0.1 drained by a daemon thread (as PX4's receiver drains its
    port), started before the caller raises its own class, so the drain runs at the normal
    class; returns (socket, its address)."""
    import socket
    import threading
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))

    def drain() -> None:
        while True:
            try:
                sink.recv(_DRAIN_BYTES)
            except OSError:
                return

    threading.Thread(target=drain, name="floor-sink", daemon=True).start()
    return sink, sink.getsockname()


def aligned_timer_child(rate_hz: float, conn: Any, sched: tuple[Any, ...] = ("normal",),
                        sends: int = 0) -> None:
    """Child-process entry: wait for ``("grid", t0_s)`` (a deadline of the setpoint thread,
    CLOCK_MONOTONIC), then wake at ``t0_s + k / rate_hz`` (the setpoint thread's own deadlines,
    from the next one on) until any further message; send back ``(deadlines_s, lateness_s,
    sent_lateness_s)``. A first message that is not a grid ends it with nothing measured.
    ``sched``: as ``timer_child``.

    ``sends``: after each wake-up the floor does what the setpoint thread's round must do at
    least, ``sends`` datagrams of ``SETPOINT_DATAGRAM_BYTES`` built before the sleep, one
    ``sendto`` each from a socket of its own (MAVSDK's one connection per vehicle), to a
    drained loopback sink; ``sent_lateness_s`` is the deadline until the last one left (the
    like-for-like yardstick of the send lateness, ``TickStats.sent_samples_s``). 0: no send,
    ``sent_lateness_s`` is the wake-up lateness (the floor's wake-up is its send)."""
    import socket
    sink, addr = _loopback_sink() if sends > 0 else (None, None)
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(sends)]
    payload = bytes(SETPOINT_DATAGRAM_BYTES)
    raise_thread_priority(*sched)
    msg = conn.recv()
    if not (isinstance(msg, tuple) and msg and msg[0] == "grid"):
        conn.send(([], [], []))
        return
    period = 1.0 / rate_hz
    t0 = float(msg[1])
    k = max(1, int((time.monotonic() - t0) // period) + 1)
    deadlines: list[float] = []
    late: list[float] = []
    sent_late: list[float] = []
    while not conn.poll():
        deadline = t0 + k * period
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)  # what MonotonicTime.sleep_until_blocking does
        woke = time.monotonic()
        for s in socks:
            s.sendto(payload, addr)
        sent = time.monotonic() if socks else woke
        late.append(max(0.0, woke - deadline))
        sent_late.append(max(0.0, sent - deadline))
        deadlines.append(deadline)
        k += 1 + max(0, int((time.monotonic() - (t0 + (k + 1) * period)) // period))
    conn.send((deadlines, late, sent_late))
    for s in socks:
        s.close()
    if sink is not None:
        sink.close()


def paired_ratios(ours_deadlines_s: Any, ours_s: Any, floor_deadlines_s: Any, floor_s: Any,
                  rate_hz: float, window_s: float = 20.0) -> dict[str, Any]:
    """Ours against the floor tick by tick (same deadline) and per window of ``window_s``.

    Returns ``pairs`` (ticks with both), ``pooled`` (p99 ours / p99 floor over the pairs),
    ``windows`` (per window: p99 ours, p99 floor (s), ratio), the ratios' ``median``, ``p25``,
    ``p75``, ``min``, ``max``, ``within_1_1`` (windows with ratio <= 1.1), and the per-tick
    ``excess_p50_s`` / ``excess_p99_s`` (ours - floor at the same deadline)."""
    period = 1.0 / rate_hz
    floor_by_k: dict[int, float] = {}
    t0 = 0.0
    if len(floor_deadlines_s):
        t0 = float(floor_deadlines_s[0])
        for d, x in zip(floor_deadlines_s, floor_s, strict=True):
            floor_by_k[round((d - t0) / period)] = float(x)
    pairs: list[tuple[int, float, float]] = []
    for d, x in zip(ours_deadlines_s, ours_s, strict=True):
        k = round((d - t0) / period)
        if k in floor_by_k:
            pairs.append((k, float(x), floor_by_k[k]))
    out: dict[str, Any] = {"pairs": len(pairs), "windows": []}
    if not pairs:
        return out
    per_window = max(1, round(window_s * rate_hz))
    groups: dict[int, list[tuple[float, float]]] = {}
    for k, o, f in pairs:
        groups.setdefault(k // per_window, []).append((o, f))
    for g in sorted(groups):
        rows = groups[g]
        if len(rows) < per_window // 2:  # a partial last window: too few for its p99
            continue
        po, pf = percentile([o for o, _ in rows], 99), percentile([f for _, f in rows], 99)
        out["windows"].append((po, pf, po / pf if pf > 0 else math.inf))
    ratios = sorted(r for _, _, r in out["windows"])
    po = percentile([o for _, o, _ in pairs], 99)
    pf = percentile([f for _, _, f in pairs], 99)
    excess = [o - f for _, o, f in pairs]
    out.update(pooled=po / pf if pf > 0 else math.inf, ours_p99_s=po, floor_p99_s=pf,
               excess_p50_s=percentile(excess, 50), excess_p99_s=percentile(excess, 99))
    if ratios:
        out.update(median=percentile(ratios, 50), p25=percentile(ratios, 25),
                   p75=percentile(ratios, 75), min=ratios[0], max=ratios[-1],
                   within_1_1=sum(r <= 1.1 for r in ratios))
    return out


def summary(samples: list[float], late_s: float = 0.005) -> dict[str, float]:
    return {"n": len(samples), "p50_ms": percentile(samples, 50) * 1e3,
            "p99_ms": percentile(samples, 99) * 1e3,
            "max_ms": max(samples, default=0.0) * 1e3,
            "late_pct": 100.0 * sum(x > late_s for x in samples) / max(1, len(samples))}


def spin_gaps(seconds: float) -> dict[str, float]:
    """Gaps between consecutive clock readings of a busy loop (time the process did not run)."""
    t_end = time.monotonic() + seconds
    prev = time.monotonic()
    gaps: list[float] = []
    while prev < t_end:
        now = time.monotonic()
        if now - prev > 1e-3:
            gaps.append(now - prev)
        prev = now
    return {"gaps_over_1ms": len(gaps), "gaps_over_5ms": sum(g > 5e-3 for g in gaps),
            "gaps_over_20ms": sum(g > 20e-3 for g in gaps),
            "max_gap_ms": max(gaps, default=0.0) * 1e3, "not_running_pct":
            100.0 * sum(gaps) / seconds}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="per rate")
    ap.add_argument("--rates", default="20,50")
    ap.add_argument("--spin", type=float, default=10.0, help="seconds of busy loop (0: none)")
    args = ap.parse_args()
    for rate in (float(r) for r in args.rates.split(",")):
        s = summary(timer_lateness(rate, args.seconds))
        print(f"bare timer {rate:.0f} Hz, {s['n']} wake-ups: lateness p50 {s['p50_ms']:.2f} ms, "
              f"p99 {s['p99_ms']:.2f} ms, max {s['max_ms']:.1f} ms, "
              f"{s['late_pct']:.1f} % later than 5 ms", flush=True)
    if args.spin > 0:
        g = spin_gaps(args.spin)
        print(f"busy loop {args.spin:.0f} s: not running {g['not_running_pct']:.2f} % of the time; "
              f"gaps > 1 ms {g['gaps_over_1ms']}, > 5 ms {g['gaps_over_5ms']}, "
              f"> 20 ms {g['gaps_over_20ms']}, longest {g['max_gap_ms']:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
