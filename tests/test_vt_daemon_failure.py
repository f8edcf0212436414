"""The service's failure path (daemon.service.failure), in virtual time: the real
``daemon.service.service.Daemon`` (its TaskGroup, real zenoh on loopback) flies an in-process
simulated fleet (tests/vt_daemon_helpers.py gives the config, the fleet backend and the inline
planning worker) on one ``VirtualTime``.

The fault is injected through the daemon's public ``notify`` hook (the systemd notifier, called
in the TaskGroup's body and by the status loop): a notifier that raises on ``STOPPING=1`` (a stop
requested mid-flight) is an exception escaping the body. That cancelled the whole TaskGroup, the
flight included: the vehicles were left in Hold in the air and the daemon exited. Now the
failure path owns them: every vehicle lands, the summary and state.json say FAILED with the
exception's type and message, and the exception is raised out of ``Daemon.run``."""

from __future__ import annotations

import asyncio
import json
import signal
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from vt_daemon_helpers import VtDaemon
from vt_helpers import until_stepped

from daemon.service import Daemon
from daemon.wire import parse_command
from fleet.stream import run_virtual

PLAN = {"params": {"search": {"max_rounds": 1}}, "request_id": "plan-1"}
WAIT_S = 300.0


class NotifierBroke(RuntimeError):
    """The injected fault."""


def test_an_exception_in_the_service_body_lands_the_fleet_and_is_recorded(
        tmp_path: Path) -> None:
    vd = VtDaemon(tmp_path, n=2)
    notes: list[str] = []

    def notify(msg: str) -> None:
        notes.append(msg)
        if msg == "STOPPING=1":
            raise NotifierBroke("sd_notify socket gone")

    d = Daemon(vd.cfg, backend=vd.backend, worker=vd.worker, notify=notify)

    def describe() -> str:
        return f"state {d.ctx.sm.state.value}, notes {notes[-3:]}"

    async def until(cond: Any, what: str) -> None:
        await until_stepped(vd.sim, cond, what, WAIT_S, describe)

    async def command(verb: str, payload: dict[str, Any] | None = None) -> None:
        cmd = parse_command(verb, json.dumps(payload or {}).encode(), d.ctx.sm.state.value)
        await d.apply(verb, cmd)

    async def main() -> BaseException | None:
        async with vd.sim.running():
            run = asyncio.ensure_future(d.run())
            await until(lambda: "READY=1" in notes or run.done(), "the daemon ready")
            await command("plan", PLAN)
            await until(lambda: d.ctx.sm.state.value == "PLANNED", "PLANNED")
            await command("start")
            await until(lambda: d.ctx.mission is not None and
                        d.ctx.mission.mission_time_s > 1.0, "mission time 1 s")
            d.request_stop(signal.SIGTERM)
            try:
                await run
            except BaseException as err:  # what Daemon.run raised is checked below
                return err
            return None

    err = run_virtual(main(), vd.vt)
    assert err is not None, "Daemon.run returned: the failure was swallowed"
    leaves = err.exceptions if isinstance(err, BaseExceptionGroup) else (err,)
    assert any(isinstance(e, NotifierBroke) for e in leaves), err
    assert vd.on_ground(), [v.true_state() for v in vd.sim.vehicles]
    ml = d.ctx.mission_log
    assert ml is not None
    summary = json.loads((ml.directory / "summary.json").read_text())
    assert summary["outcome"] == "failed" and summary["final_state"] == "FAILED", summary
    assert summary["daemon_error"] == {"where": "service", "type": "NotifierBroke",
                                       "message": "sd_notify socket gone"}, summary
    assert "NotifierBroke: sd_notify socket gone" in summary["error"], summary
    assert set(summary["vehicle_state"].values()) == {"landed"}, summary
    state = json.loads((ml.directory / "state.json").read_text())
    assert state["state"].upper() == "FAILED", state
    assert d.ctx.last_error is not None and "NotifierBroke" in d.ctx.last_error


def test_a_failed_lifetime_task_is_recorded_and_the_exit_status_is_not_zero(
        tmp_path: Path) -> None:
    """A lifetime task that fails (here the status loop: its notifier raises) stops the daemon
    through its stop sequence; the failure is named with its type and message, and the exit
    status says it (it was 0: "internal error in status loop" and a clean exit)."""
    vd = VtDaemon(tmp_path, n=2)

    def notify(msg: str) -> None:
        if msg == "WATCHDOG=1":
            raise NotifierBroke("watchdog socket gone")

    d = Daemon(vd.cfg, backend=vd.backend, worker=vd.worker, notify=notify)

    async def main() -> int:
        async with vd.sim.running():
            return await d.run()

    assert run_virtual(main(), vd.vt) == 1
    assert d.ctx.last_error == "status loop: NotifierBroke: watchdog socket gone", \
        d.ctx.last_error
    assert d.failure.error == d.ctx.last_error


@pytest.fixture(autouse=True)
def _restore_signals() -> Any:
    """Daemon.run installs SIGINT/SIGTERM handlers on its loop and removes them at its end."""
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, h in old.items():
        signal.signal(s, h)
