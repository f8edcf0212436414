"""Where the setpoint round's time goes after the wake-up (bench/bench_fleet.py --send-probe), and
the A/B switches of bench_fleet.py (``--ab-send-first``, ``--ab-send-whole``).

``SendProbe.install(m)`` wraps the setpoint thread's first act after a wake-up
(``FleetMission._thread_send_first``: the prepared setpoints) and
``fleet.link.offboard_direct.DirectOffboard.send`` and what ``DirectOffboard.bind`` returns (the C
call of every prepared setpoint) with
``time.monotonic`` reads, and splits each round into: the wake-up (the clock's first read after
the sleep) to the round's entry, the entry to the first C call, every C call,
the gaps between them, and the last call's end to the round's return. ``table()`` gives each
segment's p50 / p90 / p99. Diagnosis only: the reads (~1 us each) delay the sends a little, so
figures of a probed run are not kept.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from fleet_figures import golden_arm  # bench/ is on sys.path: the script directory

from fleet.link import DirectOffboard


class SendProbe:
    def __init__(self) -> None:
        self.rounds: list[tuple[float, float, list[tuple[float, float]], float]] = []
        self._calls: list[tuple[float, float]] = []

    def install(self, m: Any) -> None:
        """Wrap ``m._thread_send_first``, ``DirectOffboard.send`` and ``bind`` (class-wide)."""
        real_send = DirectOffboard.send
        calls = self._calls

        def send(self_: DirectOffboard, packed: Any) -> None:
            t0 = time.monotonic()
            real_send(self_, packed)
            calls.append((t0, time.monotonic()))

        DirectOffboard.send = send  # type: ignore[method-assign]
        real_bind = DirectOffboard.bind

        def bind(self_: DirectOffboard, packed: Any) -> Callable[[], None]:
            c_send = real_bind(self_, packed)

            def timed() -> None:
                t0 = time.monotonic()
                c_send()
                calls.append((t0, time.monotonic()))

            return timed

        DirectOffboard.bind = bind  # type: ignore[method-assign]
        real_first: Callable[[float, float], float | None] = m._thread_send_first

        def first(deadline_s: float, woke_s: float) -> float | None:
            calls.clear()
            enter = time.monotonic()
            out = real_first(deadline_s, woke_s)
            self.rounds.append((woke_s, enter, list(calls), time.monotonic()))
            return out

        m._thread_send_first = first

    def table(self, since_s: float = 0.0) -> list[str]:
        """Per segment p50 / p90 / p99 (ms) over the rounds with 3 C calls after ``since_s``."""
        seg: dict[str, list[float]] = {"wake->enter": [], "enter->call1": [], "call": [],
                                       "between calls": [], "last call->return": [],
                                       "wake->last call end": []}
        for woke, enter, calls, ret in self.rounds:
            if woke < since_s or len(calls) < 2:
                continue
            seg["wake->enter"].append(enter - woke)
            seg["enter->call1"].append(calls[0][0] - enter)
            seg["call"].extend(b - a for a, b in calls)
            seg["between calls"].extend(calls[i + 1][0] - calls[i][1]
                                        for i in range(len(calls) - 1))
            seg["last call->return"].append(ret - calls[-1][1])
            seg["wake->last call end"].append(calls[-1][1] - woke)
        out = []
        for name, xs in seg.items():
            if xs:
                p = np.percentile(np.array(xs) * 1e3, [50, 90, 99])
                out.append(f"{name}: p50 {p[0]:.3f} ms, p90 {p[1]:.3f} ms, p99 {p[2]:.3f} ms "
                           f"({len(xs)})")
        return out


def ab_send_first(m: Any, rate_hz: float) -> None:
    """An A/B in one run (bench_fleet.py --ab-send-first): the ticks whose deadline index is
    odd skip ``m._thread_send_first`` (the round, ``_thread_round``, then sends the prepared
    setpoints after the tick's bookkeeping, as before send_first existed); the dump's series
    are split by the parity of the deadline index."""
    real_first: Callable[[float, float], float | None] = m._thread_send_first
    period_s = 1.0 / rate_hz

    def first(deadline_s: float, woke_s: float) -> float | None:
        if round(deadline_s / period_s) % 2:
            return None
        return real_first(deadline_s, woke_s)

    m._thread_send_first = first


def ab_send_whole(rate_hz: float) -> None:
    """An A/B in one run (bench_fleet.py --ab-send-whole): the ticks of arm 1
    (``fleet_figures.golden_arm`` of the deadline index: half of them, spread over every tick
    phase) skip ``PreparedRound.send_whole`` (class-wide: the one epoch check under the send
    gate, the bound sends), so their prepared setpoints go out through the dead-man's
    ``stream_round`` and each vehicle's checks (``send_first``), as before it; the report
    splits the series by the same arm."""
    from fleet.mission import PreparedRound
    real: Callable[[PreparedRound, float, float], bool] = PreparedRound.send_whole
    period_s = 1.0 / rate_hz

    def send_whole(self: PreparedRound, deadline_s: float, woke_s: float) -> bool:
        if golden_arm(round(deadline_s / period_s)):
            return False
        return real(self, deadline_s, woke_s)

    PreparedRound.send_whole = send_whole  # type: ignore[method-assign]
