"""The figures bench_fleet.py prints and derives from a run: the tracking-error growth after a
ground stall against the same path phase (``phase_growth``), the loop period of its long plan
(``loop_period_s``), the wake-up-to-send gap (``send_gap``), and the report of one run beside
its bare-timer floor (``report``)."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np
from bench_timer import paired_ratios  # bench/ is on sys.path: the script directory

from planner.io import Plan

STALL_WINDOW_S = 2.0  # the tracking error is compared over this long after a stall
PLACEBO_STEP_S = 1.37  # placebo instants this far apart (path time, s; off the loop period)
PLACEBO_CLEAR_S = 6.0  # and at least this far from a stall and from the run's ends (s)


def loop_period_s(plan: Plan) -> float:
    """Path time of one 4-leg loop of ``long_plan`` once it is periodic (the first loop's
    timing differs; after it, the loops repeat within ~1 cm)."""
    t0 = plan.vehicles[0].trajectory._t0  # PiecewiseQuintic's segment start times
    return float(t0[9] - t0[5]) if len(t0) > 9 else math.nan  # a plan too short to repeat


def phase_growth(errs_tau: list[tuple[float, dict[str, float]]], stall_tau: list[float],
                 period_s: float) -> list[float]:
    """Per stall: the largest, over the vehicles, of (max tracking error in the
    ``STALL_WINDOW_S`` of path time after the stall) - (the median of the same max on the other
    loops at the same path phase, windows near a stall left out). The loops are flown alike, so
    this removes what the path itself does to the error (corners), which the "2 s before"
    comparison does not."""
    if not errs_tau:
        return []
    tau = np.array([t for t, _ in errs_tau])
    vids = sorted(errs_tau[0][1])
    err = {v: np.array([e.get(v, np.nan) for _, e in errs_tau]) for v in vids}

    def wmax(v: str, t0: float) -> float:
        sel = (tau >= t0) & (tau < t0 + STALL_WINDOW_S)
        return float(np.nanmax(err[v][sel])) if sel.any() else math.nan

    def near_stall(t0: float) -> bool:
        return any(s - STALL_WINDOW_S <= t0 <= s + 2.0 * STALL_WINDOW_S for s in stall_tau)

    out = []
    for ts in stall_tau:
        growth = []
        for v in vids:
            base = [wmax(v, ts + j * period_s) for j in range(-200, 201)
                    if j and tau[0] <= ts + j * period_s <= tau[-1] - STALL_WINDOW_S
                    and not near_stall(ts + j * period_s)]
            base = [b for b in base if math.isfinite(b)]
            if base:
                growth.append(wmax(v, ts) - float(np.median(base)))
        if growth:
            out.append(max(growth))
    return out


def placebo_growth(errs_tau: list[tuple[float, dict[str, float]]], stall_tau: list[float],
                   period_s: float, step_s: float = PLACEBO_STEP_S) -> list[float]:
    """``phase_growth`` at instants with no stall (every ``step_s`` of path time, at least
    ``PLACEBO_CLEAR_S`` from any stall): the statistic's own spread without a stall. It is a
    max over the vehicles of a max over a window, less a median: positive on average, and the
    tracking error's slow wander alone moves it by tenths of a metre; a stall's growth is read
    against this."""
    if not errs_tau:
        return []
    t0, t1 = errs_tau[0][0] + PLACEBO_CLEAR_S, errs_tau[-1][0] - PLACEBO_CLEAR_S
    out = []
    for c in np.arange(t0, t1, step_s):
        if all(abs(c - s) > PLACEBO_CLEAR_S for s in stall_tau):
            g = phase_growth(errs_tau, [*stall_tau, float(c)], period_s)
            if len(g) == len(stall_tau) + 1:
                out.append(g[-1])
    return out


#: the golden ratio's fractional part: ``ab_arm``'s sequence
_GOLDEN_FRAC = 0.6180339887498949


def parity_arm(k: int) -> int:
    """Tick ``k``'s A/B arm by its parity (--ab-send-first: 1 = the odd ticks, without)."""
    return k % 2


def golden_arm(k: int) -> int:
    """Tick ``k``'s A/B arm (--ab-send-whole; 1: without the change): 1 when the fractional
    part of ``k`` times the golden ratio is >= 0.5. Half the ticks, spread evenly over every
    residue of ``k`` (the multiples of an irrational number are equidistributed in each one),
    unlike the parity: in two A/B runs by parity the odd deadlines' floor woke p99 2.9 / 7.2 ms
    late against 0.7 ms for the even ones (a disturbance every other deadline, the floor's too),
    so the two arms did not see the same machine."""
    return 1 if (k * _GOLDEN_FRAC) % 1.0 >= 0.5 else 0


Arm = Callable[[int], int]


def _arm_keep(deadlines_s: Any, rate_hz: float, arm: Arm | None, side: int) -> list[bool]:
    period = 1.0 / rate_hz
    return [arm is None or arm(round(float(d) / period)) == side for d in deadlines_s]


def send_gap(wake: tuple[Any, Any], sent: tuple[Any, Any], rate_hz: float,
             arm: Arm | None = None, side: int = 0) -> dict[str, float]:
    """Per tick with a send: send lateness - wake-up lateness at the same deadline (the time
    from the wake-up's clock read to the clock read after the last send), p50 / p90 / p99 in
    ms and the count; ``arm``: only the ticks of the A/B arm ``side`` (an A/B run)."""
    woke = dict(zip(map(float, wake[0]), map(float, wake[1]), strict=True))
    gaps = [(float(x) - woke[float(d)]) * 1e3 for d, x, keep in zip(
        sent[0], sent[1], _arm_keep(sent[0], rate_hz, arm, side), strict=True)
        if keep and float(d) in woke]
    if not gaps:
        return {"n": 0}
    p = np.percentile(gaps, [50, 90, 99])
    return {"p50_ms": float(p[0]), "p90_ms": float(p[1]), "p99_ms": float(p[2]), "n": len(gaps)}


def _subset(series: tuple[Any, Any], rate_hz: float, arm: Arm, side: int
            ) -> tuple[list[Any], list[Any]]:
    keep = _arm_keep(series[0], rate_hz, arm, side)
    return ([d for d, k in zip(series[0], keep, strict=True) if k],
            [x for x, k in zip(series[1], keep, strict=True) if k])


def report_ab(r: dict[str, Any], f: dict[str, Any], window_s: float, arm: Arm) -> None:
    """An A/B run (``--ab-*``): the send figures of arm 0 (the change on) and arm 1 (off),
    windows twice as long (each arm has half the ticks); the floor paired by deadline."""
    rate = r["rate_hz"]
    for side, what in ((0, "A (the change)"), (1, "B (without it)")):
        g = send_gap(r["wake_series_s"], r["sent_series_s"], rate, arm, side)
        pr = paired_ratios(*_subset(r["sent_series_s"], rate, arm, side), *f["sent_series_s"],
                           rate, 2.0 * window_s)
        r[f"ab_{side}"] = {"gap": g} | {k: v for k, v in pr.items() if k != "windows"}
        if "median" not in pr or not g["n"]:
            print(f"A/B {what}: no paired ticks")
            continue
        print(f"A/B {what}: send p99 / floor (sends too), {len(pr['windows'])} windows of "
              f"{2.0 * window_s:.0f} s: median {pr['median']:.2f} (p25-p75 {pr['p25']:.2f}-"
              f"{pr['p75']:.2f}, min-max {pr['min']:.2f}-{pr['max']:.2f}); pooled "
              f"{pr['pooled']:.2f} ({pr['ours_p99_s'] * 1e3:.2f} / {pr['floor_p99_s'] * 1e3:.2f}"
              f" ms); excess p99 {pr['excess_p99_s'] * 1e3:+.3f} ms; gap p50 / p90 / p99 "
              f"{g['p50_ms']:.3f} / {g['p90_ms']:.3f} / {g['p99_ms']:.3f} ms ({g['n']})")


def report(name: str, r: dict[str, Any], f: dict[str, Any], window_s: float,
           ab: Arm | None = None) -> None:
    """Print the figures of one run ``r`` (fleet_flight.fly) beside its floor ``f``, the
    per-window ratios over windows of ``window_s`` (``ab``: and split by that A/B arm,
    ``report_ab``)."""
    print(f"\n== {name}: {r['rate_hz']:.0f} Hz, {r['mission_s']:.0f} s executing ==")
    print(f"tick lateness p99 {r['tick_p99_ms']:.2f} ms (<= 5), max {r['tick_max_ms']:.1f} ms "
          f"(<= 50); late {r['late_ticks']}/{r['ticks']}, skipped {r['skipped_ticks']}")
    print(f"machine floor at the same moments (bare timer in another process at the setpoint "
          f"thread's deadlines and class, no work): p99 {f['p99_ms']:.2f} ms, max "
          f"{f['max_ms']:.1f} ms, {f['late_pct']:.1f} % of wake-ups later than 5 ms (ours: "
          f"{100.0 * r['late_ticks'] / r['ticks']:.1f} %)")
    # the send against the floor's own send (``sends`` loopback datagrams after its wake-up:
    # like for like), and, as before that floor existed, against the floor's bare wake-up
    sends = f.get("sends", 0)
    rows = [("wake-up", "wake_series_s", "series_s", "wake"),
            (f"send (floor: wake-up + {sends} loopback sends)", "sent_series_s",
             "sent_series_s", "sent"),
            ("send against the floor's bare wake-up (as before)", "sent_series_s", "series_s",
             "sent_vs_wake")] if sends else [
        ("wake-up", "wake_series_s", "series_s", "wake"),
        ("send", "sent_series_s", "series_s", "sent")]
    for what, key, fkey, name in rows:
        pr = paired_ratios(*r[key], *f[fkey], r["rate_hz"], window_s)
        r[f"{name}_paired"] = {k: v for k, v in pr.items() if k != "windows"}
        if "median" not in pr:
            print(f"{what} lateness vs floor: no paired ticks ({pr['pairs']} pairs)")
            continue
        print(f"{what} lateness p99 ours / floor, {len(pr['windows'])} windows of {window_s:.0f} s "
              f"({pr['pairs']} ticks paired by deadline): median {pr['median']:.2f} (p25-p75 "
              f"{pr['p25']:.2f}-{pr['p75']:.2f}, min-max {pr['min']:.2f}-{pr['max']:.2f}; "
              f"{pr['within_1_1']}/{len(pr['windows'])} windows <= 1.1); pooled "
              f"{pr['ours_p99_s'] * 1e3:.2f} / {pr['floor_p99_s'] * 1e3:.2f} ms = "
              f"{pr['pooled']:.2f}; per tick ours - floor p50 {pr['excess_p50_s'] * 1e3:+.3f} ms, "
              f"p99 {pr['excess_p99_s'] * 1e3:+.3f} ms")
    if r["sent_ticks"]:
        g = send_gap(r["wake_series_s"], r["sent_series_s"], r["rate_hz"])
        r["gap"] = g
        fg = send_gap(f["series_s"], f["sent_series_s"], r["rate_hz"]) if sends else {"n": 0}
        if g["n"]:
            print(f"wake-up to last send (gap) p50 / p90 / p99 {g['p50_ms']:.3f} / "
                  f"{g['p90_ms']:.3f} / {g['p99_ms']:.3f} ms over {g['n']} rounds"
                  + (f"; the floor's {fg['p50_ms']:.3f} / {fg['p90_ms']:.3f} / "
                     f"{fg['p99_ms']:.3f} ms" if fg["n"] else ""))
        if ab is not None:
            report_ab(r, f, window_s, ab)
        print(f"send lateness (the tick's last setpoint handed to MAVSDK, which sends it at "
              f"once): p50 {r['sent_p50_ms']:.2f} ms, p99 "
              f"{r['sent_p99_ms']:.2f} ms, max {r['sent_max_ms']:.1f} ms over "
              f"{r['sent_ticks']} rounds; the floor's (after {sends} sends) p50 "
              f"{f.get('sent_p50_ms', f['p50_ms']):.2f} ms, p99 "
              f"{f.get('sent_p99_ms', f['p99_ms']):.2f} ms")
        print(f"wake-up lateness p50 {r['tick_p50_ms']:.2f} ms; floor p50 {f['p50_ms']:.2f} ms; "
              f"setpoints sent as prepared before the sleep {r['sent_prepared']}, computed at "
              f"the wake-up {r['sent_live']}")
    where = (f"setpoint thread, switch interval {r['switch_interval_s']} s"
             if r["setpoint_thread"] else "event-loop ticks")
    print(f"setpoints from: {where}; thread priority: {r['priority']}")
    if r["setpoint_thread"] and r["loop_ticks"]:
        print(f"the event loop's own ticks at the same rate, same run: p99 "
              f"{r['loop_tick_p99_ms']:.2f} ms, max {r['loop_tick_max_ms']:.1f} ms "
              f"(ours / floor {r['loop_tick_p99_ms'] / f['p99_ms']:.2f})")
    print(f"CPU work per tick p50 {r['work_p50_ms']:.2f} ms, p99 {r['work_p99_ms']:.2f} ms, "
          f"max {r['work_max_ms']:.1f} ms "
          f"(load average {r['load_avg']:.1f} on {os.cpu_count()} cores)")
    print(f"clock drift {r['clock_drift_s'] * 1e6:.3f} us; setpoints sent / nominal "
          f"{r['setpoints_per_vehicle_vs_nominal']:.4f}")
    print(f"tracking RMS {r['tracking_rms_m']:.3f} m, max {r['tracking_max_m']:.2f} m")
    print(f"capture position error p95 {r['capture_p95_m']:.3f} m, {r['captures']} captures "
          f"(at the planned times: {r.get('capture_p95_at_plan_m', math.nan):.3f} m)")
    print(f"tracking correction: max {r.get('correction_max_m', 0.0):.3f} m, rms "
          f"{r.get('correction_rms_m', 0.0):.3f} m")
    print(f"separation pause latency {r['pause_latency_ms']:.0f} ms (<= 200; negative: the "
          "monitor acted before the 200 Hz observer saw it)")
    print(f"ground-side CPU {r['cpu_pct']:.1f} % of one core (<= 25 at 20 Hz)")
    if r["stall_growth_m"]:
        g = r["stall_growth_m"]
        print(f"200 ms ground stalls: tracking error growth (2 s after - 2 s before) "
              f"max {max(g):+.2f} m, mean {float(np.mean(g)):+.2f} m over {len(g)} stalls "
              "(goal < 0.3)")
        gp = r["stall_growth_phase_m"]
        if gp:
            print(f"  the same against the other loops at the same path phase (median): max "
                  f"{max(gp):+.2f} m, mean {float(np.mean(gp)):+.2f} m "
                  f"({', '.join(f'{x:+.2f}' for x in gp)})")
        pl = r.get("stall_placebo_m") or []
        if pl and gp:
            print(f"  the same statistic at {len(pl)} instants without a stall (placebo): mean "
                  f"{float(np.mean(pl)):+.2f} m, p90 {float(np.percentile(pl, 90)):+.2f} m, max "
                  f"{max(pl):+.2f} m; stalls' mean - placebo mean "
                  f"{float(np.mean(gp)) - float(np.mean(pl)):+.2f} m")
    who = "the setpoint thread" if r["setpoint_thread"] else "the dead-man's thread"
    print(f"stall bridge: {r['bridged_rounds']} setpoint rounds sent by {who} while the event "
          "loop was late")
    print(f"link_lost events: {r['link_lost_events']}; all landed: {r['landed']}")
    if "watch_margin" in r:  # the single-autopilot watch in flight (fleet.mission.flight_watch)
        print(f"single-autopilot watch in flight: duplicate_autopilot events "
              f"{r['duplicate_events']}; per vehicle, most impossible steps in one reading "
              "(its threshold), most heartbeats (bound), readings, most reports in a reading: "
              + "; ".join(f"{vid} {w['most_steps']} ({w['threshold_then']:.1f}), "
                          f"{w['most_heartbeats']} ({w['heartbeats_max_then']:.1f}), "
                          f"{w['reads']}, {w['reports']}"
                          for vid, w in sorted(r["watch_margin"].items())))
    for line in r["gil_probe"]:
        print(f"gil probe: {line}")
