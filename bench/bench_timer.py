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

bench/bench_fleet.py runs ``timer`` in a child process beside every flight, so each tick-lateness
figure is printed next to the floor measured at the same time.
"""

from __future__ import annotations

import argparse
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
