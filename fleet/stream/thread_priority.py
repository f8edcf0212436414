"""Scheduling priority of the calling thread: a real-time class for the setpoint thread.

``raise_thread_priority(policy, rt_priority, fallback_nice)`` gives the calling thread (Linux:
``sched_setscheduler(0, ...)`` acts on the calling thread only, not on the process)

- ``"fifo"`` / ``"rr"``: SCHED_FIFO / SCHED_RR at ``rt_priority`` (1-99). A woken real-time thread
  runs at once on its core, ahead of every normal (SCHED_OTHER) thread of every process. PX4 SITL
  run as root puts its own threads at SCHED_FIFO 40-99, so a low ``rt_priority`` keeps PX4 ahead.
  The setpoint thread sleeps almost all the time (about 1 ms of work every 50 ms) and the
  kernel's real-time throttling caps any runaway, so it cannot starve the machine. With
  SCHED_RESET_ON_FORK: threads and processes it creates start at the normal class.
- when that is not permitted (no CAP_SYS_NICE, RLIMIT_RTPRIO 0) or not available (not Linux):
  the thread's nice value ``fallback_nice`` (``os.setpriority`` on its native thread id; a
  negative value needs the same privilege, so this often fails too);
- ``"normal"``: nothing.

It returns what it did, as one line for the log and the figures (the same call gives the
bare-timer floor of bench/bench_timer.py the same treatment, so ours / floor stays a fair
ratio). It never raises for a refused request: a refusal is logged once per process at WARNING
(later ones at DEBUG) and the thread runs on at its normal priority.
"""

from __future__ import annotations

import logging
import os
import threading
from typing import Literal

log = logging.getLogger(__name__)
SchedPolicy = Literal["normal", "fifo", "rr"]
RT_PRIORITY_MIN, RT_PRIORITY_MAX = 1, 99  # Linux's SCHED_FIFO / SCHED_RR range
_refusal_logged = False
#: Linux: whatever a real-time thread creates (a thread, a process: the planning worker) starts
#: at the normal class, so nothing inherits real time unasked
_RESET_ON_FORK = getattr(os, "SCHED_RESET_ON_FORK", 0)


def _log_refusal(what: str) -> None:
    global _refusal_logged
    level = logging.DEBUG if _refusal_logged else logging.WARNING
    _refusal_logged = True
    log.log(level, "thread priority: %s; the thread runs at its normal priority", what)


def raise_thread_priority(policy: SchedPolicy, rt_priority: int = 10,
                          fallback_nice: int | None = None) -> str:
    """Apply ``policy`` to the calling thread (see the module docstring); what was done."""
    if policy == "normal":
        return "normal"
    if not RT_PRIORITY_MIN <= rt_priority <= RT_PRIORITY_MAX:
        raise ValueError(f"real-time priority must be in [{RT_PRIORITY_MIN}, "
                         f"{RT_PRIORITY_MAX}], got {rt_priority}")
    name = {"fifo": "SCHED_FIFO", "rr": "SCHED_RR"}[policy]
    cls = getattr(os, name, None)
    setter = getattr(os, "sched_setscheduler", None)
    refused = f"{name} not available on this system"
    if cls is not None and setter is not None:
        try:
            setter(0, cls | _RESET_ON_FORK, os.sched_param(rt_priority))
            return f"{name} {rt_priority}"
        except OSError as err:
            refused = f"{name} {rt_priority} refused ({err.strerror})"
    if fallback_nice is None:
        _log_refusal(refused)
        return f"normal ({refused})"
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), fallback_nice)
        log.info("thread priority: %s; nice %d instead", refused, fallback_nice)
        return f"nice {fallback_nice} ({refused})"
    except OSError as err:
        _log_refusal(f"{refused}, nice {fallback_nice} refused ({err.strerror})")
        return f"normal ({refused}, nice {fallback_nice} refused)"


def _tasks() -> list[int]:
    """The native ids of this process's threads (Linux: /proc/self/task), [] elsewhere."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return []


def raise_other_threads(rt_priority: int, skip: set[int]) -> list[int]:
    """Every thread of this process but ``skip`` (native ids) to SCHED_RR at ``rt_priority``:
    while the setpoint thread is real time, a normal thread holding the GIL it waits for can be
    preempted by any other process, and the real-time wake-up then waits for it. Threads and
    processes created later start normal (SCHED_RESET_ON_FORK). Returns the ids changed; none when
    refused (logged once, as ``raise_thread_priority``)."""
    if not RT_PRIORITY_MIN <= rt_priority <= RT_PRIORITY_MAX:
        raise ValueError(f"real-time priority must be in [{RT_PRIORITY_MIN}, "
                         f"{RT_PRIORITY_MAX}], got {rt_priority}")
    rr = getattr(os, "SCHED_RR", None)
    if rr is None:
        _log_refusal("SCHED_RR not available on this system")
        return []
    done = []
    for tid in _tasks():
        if tid in skip or os.sched_getscheduler(tid) != os.SCHED_OTHER:
            continue
        try:
            os.sched_setscheduler(tid, rr | _RESET_ON_FORK, os.sched_param(rt_priority))
            done.append(tid)
        except ProcessLookupError:  # ended meanwhile
            continue
        except OSError as err:
            _log_refusal(f"SCHED_RR {rt_priority} for the other threads refused "
                         f"({err.strerror})")
            break
    return done


def restore_other_threads(rt_priority: int, skip: set[int]) -> int:
    """Every thread of this process but ``skip`` at SCHED_RR ``rt_priority`` (what
    ``raise_other_threads`` set, or inherited from it) back to SCHED_OTHER; how many."""
    rr = getattr(os, "SCHED_RR", None)
    n = 0
    for tid in _tasks():
        try:
            if tid in skip or os.sched_getscheduler(tid) & ~_RESET_ON_FORK != rr or \
                    os.sched_getparam(tid).sched_priority != rt_priority:
                continue
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            n += 1
        except OSError:  # ended meanwhile
            continue
    return n
