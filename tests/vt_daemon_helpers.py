"""The daemon's mission side in virtual time: its controllers, publisher, command handler and
shutdown sequence, composed as ``daemon.service.service.Daemon`` composes them, flying an
in-process simulated fleet (fleet.sim.inprocess) on one ``VirtualTime``
(fleet.stream.virtual_time).

``VtDaemon(tmp_path, n)`` makes the config of tests/daemon_helpers.py (the same quick planning
worker, tolerances and daemon settings), a ``FleetBackend`` over the in-process fleet's links and
the virtual time, and an ``InlineWorker`` (planning and the plan check run on the loop, taking
no virtual time). ``vd.run(scenario)`` runs ``scenario(vd)`` on a ``VirtualTimeLoop`` with the
fleet stepping and the publisher's status and telemetry loops running, like the daemon's
lifetime; every task the controllers spawn runs in the one TaskGroup (a failure fails the test).

Commands go through ``vd.command(verb, payload)``: parsed and validated as over zenoh
(daemon.wire.commands.parse_command), carried out by ``daemon.service.commands.CommandHandler``;
the reply is a ``Reply`` (ok, state, error). Not under test here: zenoh (the interface is made
but not opened, nothing goes on the wire; its own tests and the few real end-to-end tests in
tests/test_daemon_e2e.py and tests/test_daemon_recovery.py cover it) and process lifetime.

Waits are futures resolved after a physics step (``until``): nothing polls, and virtual time does
not move while the loop works, so a scenario is the same on a busy machine as on an idle one.
"""

from __future__ import annotations

import asyncio
import json
import shutil
import sys
import time
from collections.abc import Awaitable, Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).parent))
from daemon_helpers import daemon_config, free_tcp_port, free_udp_base, launch_points
from vt_helpers import VT_SIM, until_stepped

from daemon.config import ReconfleetConfig, load_config
from daemon.errors import CommandRejected
from daemon.service import (
    CommandHandler,
    FleetBackend,
    InlineWorker,
    MissionContext,
    MissionController,
    PlanningController,
    Publisher,
    Shutdown,
    StateMachine,
    daemon_zenoh,
    default_plan_loader,
    unfinished_missions,
)
from daemon.wire import parse_command
from fleet.params import SimParams
from fleet.sim import FaultSpec, InProcessFleet, links_for, sim_specs_for
from fleet.stream import VirtualTime, run_virtual
from planner.params import GeoOrigin

#: virtual seconds a scenario's wait may take by default (a bound on the simulated flight)
WAIT_S = 300.0


@dataclass(frozen=True)
class Reply:
    """What the daemon would reply to a command."""

    ok: bool
    state: str
    error: str | None
    data: dict[str, Any]


class VtDaemon:
    """The daemon's mission side on an in-process fleet in virtual time (module docstring)."""

    def __init__(self, tmp: Path, n: int = 2, *, sim: InProcessFleet | None = None,
                 vt: VirtualTime | None = None, faults: Iterable[FaultSpec] = (),
                 sim_params: SimParams = VT_SIM, **cfg_extra: Any) -> None:
        self.tmp = tmp
        path = daemon_config(tmp, free_tcp_port(), free_udp_base(n), n=n, **cfg_extra)
        self.cfg: ReconfleetConfig = load_config(path)
        self.vt = vt or VirtualTime()
        self.sim = sim or InProcessFleet(sim_specs_for(launch_points(n), GeoOrigin()),
                                         self.vt, params=sim_params, faults=faults)
        self.backend = FleetBackend(links_for(self.sim), self.vt)
        self._tg: asyncio.TaskGroup | None = None
        self._io = ThreadPoolExecutor(max_workers=1, thread_name_prefix="vt-daemon-io")
        cfg = self.cfg
        self.missions_dir = Path(cfg.missions_dir)
        self.ctx = MissionContext(StateMachine(), [v.id for v in cfg.fleet.vehicles])
        self.iface = daemon_zenoh(cfg)  # not opened: nothing goes on the wire
        self.worker = InlineWorker(cfg.daemon.planning_worker)
        self.publisher = Publisher(cfg, self.ctx, self.iface, self._io, lambda _m: None,
                                   self.vt)
        self.planning = PlanningController(cfg, self.ctx, self.publisher, self.worker,
                                           self.spawn, default_plan_loader, self.missions_dir)
        self.missions = MissionController(
            cfg, self.ctx, self.publisher, self.worker, self.spawn, self.missions_dir,
            mission_factory=self.backend.mission, recovery_factory=self.backend.recovery,
            plan_loader=default_plan_loader)
        self.shutdown = Shutdown(cfg, self.ctx, self.publisher, self.planning, self.missions,
                                 self.vt.now)
        self.handler = CommandHandler(self.ctx, self.planning, self.missions,
                                      lambda: self.shutdown.stopping)
        self.cpu_s = 0.0

    # ---- lifetime ---------------------------------------------------------------------------
    def spawn(self, coro: Any, name: str) -> asyncio.Task[None]:
        assert self._tg is not None, "not running"
        return self._tg.create_task(coro, name=name)

    def run(self, scenario: Callable[[VtDaemon], Awaitable[Any]]) -> Any:
        """``scenario(self)`` with the fleet stepping and the daemon's loops running; at the
        end the connections are closed (as at the daemon's exit)."""
        cpu0, t0 = time.process_time(), self.vt.now()
        try:
            return run_virtual(self._main(scenario), self.vt)
        finally:
            self._io.shutdown(wait=True)
            self.cpu_s = time.process_time() - cpu0
            print(f"virtual-time daemon: {self.vt.now() - t0:.1f} s simulated in "
                  f"{self.cpu_s:.2f} s CPU")

    async def _main(self, scenario: Callable[[VtDaemon], Awaitable[Any]]) -> Any:
        async with self.sim.running():
            return await self.serve(scenario)

    async def serve(self, scenario: Callable[[VtDaemon], Awaitable[Any]]) -> Any:
        """The daemon's lifetime around ``scenario(self)`` on a loop where the fleet already
        steps (a second daemon of the same fleet: a restart). A flight still running when the
        scenario returns is cancelled, as by the end of the daemon's TaskGroup."""
        self.ctx.unfinished = unfinished_missions(self.missions_dir)
        async with asyncio.TaskGroup() as tg:
            self._tg = tg
            loops = [tg.create_task(self.publisher.status_loop(), name="status loop"),
                     tg.create_task(self.publisher.telemetry_loop(self.missions.follow_phase),
                                    name="telemetry loop")]
            try:
                self.publisher.report_unfinished()
                await self.missions.start_recovery()
                return await scenario(self)
            finally:
                for t in loops:
                    t.cancel()
                await self.stop_flight()
                self._io.shutdown(wait=True)  # the state.json writes queued

    async def stop_flight(self) -> None:
        """Cancel a flight still running and release the vehicle connections."""
        ft = self.missions.flight_task
        if ft is not None and not ft.done():
            ft.cancel()
            await asyncio.gather(ft, return_exceptions=True)
        await self.missions.close_mission()

    # ---- commands ---------------------------------------------------------------------------
    async def command(self, verb: str, payload: dict[str, Any] | None = None) -> Reply:
        """One command as the daemon's command loop carries it out (module docstring)."""
        state = self.ctx.sm.state.value
        try:
            cmd = parse_command(verb, json.dumps(payload or {}).encode(), state)
            data = await self.handler.apply(verb, cmd)
        except CommandRejected as err:
            return Reply(False, self.ctx.sm.state.value, str(err), {})
        return Reply(True, self.ctx.sm.state.value, None, data)

    async def resume(self, reason: str = "resume") -> Reply:
        """``resume`` naming the pause the status shows (as daemon.ground's client does)."""
        return await self.command("resume", {"pause_id": self.ctx.pause_id, "reason": reason})

    # ---- waits (futures resolved after physics steps) ----------------------------------------
    async def until(self, cond: Callable[[], bool], what: str, timeout_s: float = WAIT_S) -> None:
        """Until ``cond()`` holds, checked now and after every physics step."""
        await until_stepped(self.sim, cond, what, timeout_s, self.describe)

    def describe(self) -> str:
        """The last state seen: state, mission time, states, recent events (a failed wait)."""
        m = self.ctx.mission
        mt = f", mission time {m.mission_time_s:.1f} s" if m is not None else ""
        return (f"state {self.state}{mt}; states {self.states()}; "
                f"recent events {self.event_kinds()[-12:]}")

    async def plan_and_fly(self, plan_cmd: dict[str, Any], after_s: float) -> Any:
        """``plan`` then ``start`` (both accepted), until the mission is EXECUTING past mission
        time ``after_s``; the mission."""
        assert (await self.command("plan", plan_cmd)).ok
        await self.state_is("PLANNED")
        assert (await self.command("start")).ok
        await self.state_is("EXECUTING")
        m = self.ctx.mission
        assert m is not None
        await self.until(lambda: m.mission_time_s > after_s, f"mission time {after_s:.0f} s")
        return m

    async def state_is(self, state: str, timeout_s: float = WAIT_S) -> None:
        await self.until(lambda: self.state == state, f"state {state}", timeout_s)

    async def flight_done(self, timeout_s: float = WAIT_S) -> None:
        """Until the flight task (summary, final state) has ended."""
        await self.until(lambda: not self.missions.flight_running(), "the end of the flight",
                         timeout_s)

    # ---- what the status / records show -----------------------------------------------------
    @property
    def state(self) -> str:
        return self.ctx.sm.state.value

    def states(self) -> list[str]:
        """Every state the daemon was in, in order (from IDLE)."""
        out = ["IDLE"]
        for tr in self.ctx.sm.history:
            if tr.applied and tr.after is not tr.before:
                out.append(tr.after.value)
        return out

    def status(self) -> dict[str, Any]:
        """The status the daemon would publish now (its wire form)."""
        return self.publisher.status().wire()

    @property
    def mission_dir(self) -> Path:
        ml = self.ctx.mission_log
        assert ml is not None, "no mission"
        return ml.directory

    def recorded_events(self) -> list[dict[str, Any]]:
        """The mission's events.jsonl (the daemon's and the fleet's events)."""
        path = self.mission_dir / "events.jsonl"
        return [json.loads(line) for line in path.read_text().splitlines() if line]

    def recorded_states(self, run: int | None = None) -> list[str]:
        """The states the daemon's ``state`` events in events.jsonl moved to, in order
        (``run``: that run's only): every change from PREFLIGHT (or RECOVERING) to the end."""
        return [e["data"]["to"] for e in self.recorded_events()
                if e["kind"] == "state" and "state_seq" in e
                and (run is None or e.get("run") == run)]

    def event_kinds(self) -> list[str]:
        m = self.ctx.mission
        return [e.kind for e in m.events] if m is not None else []

    def on_ground(self) -> bool:
        return all(not v.true_state().armed and not v.true_state().in_air
                   for v in self.sim.vehicles)


def copy_tree(src: Path, dst: Path) -> None:
    """``src`` copied to ``dst`` (replacing it): what a daemon killed at that moment leaves."""
    if dst.exists():
        shutil.rmtree(dst)
    # an atomic write's temporary (".NAME.XXXX.tmp") can vanish mid-copy (renamed into place):
    # a killed daemon's left-over temporaries are ignored by the next one anyway
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".*.tmp"))
