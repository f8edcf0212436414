"""The long-running mission service: ``reconfleet daemon -c CONFIG.yaml``.

One ``Daemon`` owns, for its lifetime (one ``asyncio.TaskGroup``): the zenoh interface, the
planning worker process, the state machine, and while a mission flies the ``FleetMission`` and its
mission directory. Tasks: event pump, command loop, status loop (>= 2 Hz), telemetry loop
(>= 10 Hz, also syncs the state machine with the fleet phase and writes the records), and per
request a planning task or a flight task.

SIGINT/SIGTERM while vehicles may fly: never exit with vehicles in offboard and a stale stream.
The daemon pauses the mission clock (vehicles hold on their trajectory), waits
``daemon.signal_hold_s``, then lands (``on_signal: land``) or flies the return legs and lands
(``return``), waits until the fleet is down, then exits. A second signal lands at once.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import time
import uuid
from collections.abc import Awaitable, Callable, Coroutine
from pathlib import Path
from typing import Any

from daemon import payloads
from daemon.commands import (
    PlanCommand,
    ReasonCommand,
    merged_planner_params,
    parse_command,
    reply_body,
)
from daemon.config import ReconfleetConfig
from daemon.errors import CommandRejected, DaemonError
from daemon.persistence import MissionLog, unfinished_missions
from daemon.planning import PlanningWorker, PlanRequest
from daemon.security import daemon_security_entries
from daemon.state import PHASE_EVENTS, MissionState, StateMachine, Transition
from daemon.zenoh_iface import DaemonZenoh, PendingCommand
from fleet.errors import FleetError

log = logging.getLogger(__name__)
S = MissionState
BUILTIN_SCENES = ("demo", "school", "town", "castle")
TELEMETRY_POLL_S = 0.01
FRESH_S = 0.015
POSITION_STREAM = "position_velocity_ned"

MissionFactory = Callable[[Any, ReconfleetConfig, Any], Any]
PlanLoader = Callable[[str], Any]


def default_mission_factory(plan: Any, cfg: ReconfleetConfig, recorder: Any) -> Any:
    from fleet.flight import FleetMission

    return FleetMission(plan, cfg.fleet, cfg.flight, cfg.planner.safety, recorder)


def default_plan_loader(path: str) -> Any:
    from planner.planfile import read_plan

    return read_plan(path)


def plan_info(plan: Any, path: str) -> dict[str, Any]:
    """What the status says about a plan (from a ``planner.planfile.Plan``)."""
    vehicles = list(getattr(plan, "vehicles", []))
    return {
        "path": path,
        "scene": getattr(plan, "scene_name", None),
        "scene_sha256": getattr(plan, "scene_sha256", None),
        "n_vehicles": len(vehicles),
        "vehicle_ids": [str(v.id) for v in vehicles],
        "captures_planned": {str(v.id): len(v.captures) for v in vehicles},
        "duration_s": max((float(v.trajectory.duration_s) for v in vehicles), default=0.0),
        "metrics": dict(getattr(plan, "metrics", {}) or {}),
    }


class Daemon:
    def __init__(self, config: ReconfleetConfig, *, planning_worker: str | None = None,
                 mission_factory: MissionFactory = default_mission_factory,
                 plan_loader: PlanLoader = default_plan_loader,
                 notify: Callable[[str], None] | None = None) -> None:
        self.cfg = config
        self.sm = StateMachine()
        self.vehicle_ids = [v.id for v in config.fleet.vehicles]
        self.missions_dir = Path(config.missions_dir)
        self.planner = PlanningWorker(planning_worker or config.daemon.planning_worker)
        self._mission_factory = mission_factory
        self._plan_loader = plan_loader
        self._notify = notify or (lambda _msg: None)
        self.iface: DaemonZenoh | None = None
        self.mission: Any = None
        self.mission_log: MissionLog | None = None
        self.plan: Any = None
        self.plan_meta: dict[str, Any] | None = None
        self.planning: dict[str, Any] | None = None
        self.unfinished: list[dict[str, Any]] = []
        self.last_error: str | None = None
        self._tg: asyncio.TaskGroup | None = None
        self._flight_task: asyncio.Task[None] | None = None
        self._plan_task: asyncio.Task[None] | None = None
        self._action_tasks: set[asyncio.Task[None]] = set()
        self._stop = asyncio.Event()
        self._signals = 0
        self._seq = {"event": 0, "status": 0, "tm": 0}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._alive: set[str] = set()
        self._last_state_write = 0.0
        self._recovery_pending = False

    # ---- lifetime -------------------------------------------------------------------------
    def request_stop(self, signum: int | None = None) -> None:
        self._signals += 1
        if self._signals == 1:
            log.warning("stop requested (%s)", signal.Signals(signum).name if signum else "api")
        else:
            log.warning("second stop request: landing now")
        self._stop.set()

    async def run(self) -> int:
        """Serve until stopped; returns the exit status (0 clean, 1 if vehicles not down)."""
        self._loop = asyncio.get_running_loop()
        self.unfinished = unfinished_missions(self.missions_dir)
        sec = self.cfg.zenoh.security
        extra = daemon_security_entries(self.cfg.fleet_id, sec) if sec else {}
        self.iface = DaemonZenoh(self.cfg.zenoh, self.cfg.fleet_id, self.vehicle_ids, extra)
        await self.iface.open()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                self._loop.add_signal_handler(sig, self.request_stop, sig)
        self.planner.start()
        status = 0
        try:
            async with asyncio.TaskGroup() as tg:
                self._tg = tg
                forever = [tg.create_task(self._guard(c, n)) for c, n in (
                    (self.iface.pump_events(), "event pump"),
                    (self._command_loop(), "command loop"),
                    (self._status_loop(), "status loop"),
                    (self._telemetry_loop(), "telemetry loop"))]
                self._report_unfinished()
                self._publish_status()
                self._notify("READY=1")
                log.info("daemon ready: fleet %s, %d vehicles, state %s", self.cfg.fleet_id,
                         len(self.vehicle_ids), self.sm.state.value)
                await self._stop.wait()
                self._notify("STOPPING=1")
                status = await self._safe_shutdown()
                for t in forever:
                    t.cancel()
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(Exception):
                    self._loop.remove_signal_handler(sig)
            self.planner.kill()
            await self._close_mission()
            if self.mission_log is not None and not self.mission_log.finished:
                self.mission_log.close()
            await self.iface.flush_events()
            await self.iface.close()
        return status

    async def _guard(self, coro: Coroutine[Any, Any, None], name: str) -> None:
        """A lifetime task must not die silently: log, and stop the daemon safely."""
        try:
            await coro
        except asyncio.CancelledError:
            raise
        except Exception:
            log.exception("%s failed; stopping the daemon safely", name)
            self.last_error = f"internal error in {name}"
            self._stop.set()

    def _spawn(self, coro: Coroutine[Any, Any, None], name: str) -> asyncio.Task[None]:
        assert self._tg is not None
        task = self._tg.create_task(self._guard(coro, name), name=name)
        self._action_tasks.add(task)
        task.add_done_callback(self._action_tasks.discard)
        return task

    # ---- shutdown -------------------------------------------------------------------------
    async def _safe_shutdown(self) -> int:
        m, ft = self.mission, self._flight_task
        if self._plan_task is not None and not self._plan_task.done():
            self.planner.kill()
            self._plan_task.cancel()
        if m is None or ft is None or ft.done():
            return 0
        st = self.sm.state
        how = self.cfg.daemon.on_signal
        self._event("shutdown", f"stop requested in {st.value}: pause, hold, then {how}",
                    level="warning")
        if st is S.PREFLIGHT:
            ft.cancel()  # not armed yet: stop connecting/preflight
        elif st in (S.TAKEOFF, S.EXECUTING, S.PAUSED):
            with contextlib.suppress(Exception):
                m.pause()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wait_more_signals(1),
                                       self.cfg.daemon.signal_hold_s)
            verb = "return" if how == "return" and self._signals < 2 and \
                st is not S.TAKEOFF else "land"
            await self._do_flight_command(verb, "daemon stopping")
        limit = self.cfg.flight.land_timeout_s + 60.0
        t0 = time.monotonic()
        landed_now = False
        while not ft.done() and time.monotonic() - t0 < limit:
            if self._signals >= 2 and not landed_now and self.sm.state is S.RETURNING:
                landed_now = True
                await self._do_flight_command("land", "second stop request")
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(asyncio.shield(ft), 0.5)
        if not ft.done():
            log.error("fleet not down %.0f s after the stop request; exiting anyway", limit)
            self._event("shutdown", "fleet not down in time; vehicles left to their failsafe",
                        level="error")
            ft.cancel()
            return 1
        return 0

    async def _wait_more_signals(self, n: int) -> None:
        while self._signals <= n:
            await asyncio.sleep(0.05)

    # ---- events and status ----------------------------------------------------------------
    def _event(self, kind: str, message: str, *, vehicle_id: str | None = None,
               data: dict[str, Any] | None = None, level: str = "info",
               record: bool = True) -> None:
        self._seq["event"] += 1
        snap = self._snapshot()
        ev = payloads.event_payload(self._seq["event"], kind, message, state=self.sm.state.value,
                                    vehicle_id=vehicle_id, data=data, level=level,
                                    mission_time_s=(snap or {}).get("mission_time_s"))
        if self.iface is not None:
            self.iface.publish_event(ev)
        if record and self.mission_log is not None:
            self.mission_log.event(ev)
        logf = log.warning if level in ("warning", "error") else log.debug
        logf("event %s: %s", kind, message)

    def _on_transition(self, tr: Transition) -> None:
        if not tr.applied or tr.before is tr.after:
            return
        self._event("state", f"{tr.before.value} -> {tr.after.value}: {tr.reason}",
                    data={"from": tr.before.value, "to": tr.after.value, "trigger": tr.trigger,
                          "aborting": self.sm.aborting})
        self._write_state(force=True)
        self._publish_status()

    def _sm_event(self, name: str, reason: str = "") -> None:
        self._on_transition(self.sm.event(name, reason))

    def _snapshot(self) -> dict[str, Any] | None:
        m = self.mission
        if m is None:
            return None
        try:
            snap = m.snapshot()
        except Exception:
            log.debug("snapshot failed", exc_info=True)
            return None
        return snap if isinstance(snap, dict) else None

    def status(self) -> dict[str, Any]:
        self._seq["status"] += 1
        planning = dict(self.planning) if self.planning else None
        return payloads.status_payload(
            fleet_id=self.cfg.fleet_id, zid=self.iface.zid if self.iface else "",
            seq=self._seq["status"], state=self.sm.state.value, since_unix=self.sm.since_unix,
            reason=self.sm.reason, aborting=self.sm.aborting, snapshot=self._snapshot(),
            vehicle_ids=self.vehicle_ids,
            mission_id=self.mission_log.directory.name if self.mission_log else None,
            plan={k: v for k, v in self.plan_meta.items() if k != "metrics"}
            if self.plan_meta else None,
            planning=planning, unfinished=self.unfinished, last_error=self.last_error,
            d_safe_m=self.cfg.planner.safety.d_safe_m)

    def _publish_status(self) -> None:
        if self.iface is not None:
            self.iface.set_status(self.status())

    def _publish_progress(self) -> None:
        if self.iface is None:
            return
        caps = (self.plan_meta or {}).get("captures_planned", {})
        self.iface.publish_progress(payloads.progress_payload(
            self.sm.state.value, self._snapshot(), caps, self.planning))

    def _write_state(self, force: bool = False) -> None:
        ml = self.mission_log
        now = time.monotonic()
        if ml is None or ml.finished or (not force and now - self._last_state_write < 1.0):
            return
        self._last_state_write = now
        snap = self._snapshot() or {}
        try:
            ml.state(self.sm.state.value, float(snap.get("mission_time_s") or 0.0),
                     fleet_phase=snap.get("phase"), aborting=self.sm.aborting)
        except OSError as err:
            log.warning("cannot write state.json: %s", err)

    def _report_unfinished(self) -> None:
        """Log the missions that did not finish; the events go out once someone listens."""
        for u in self.unfinished:
            log.warning("mission %s did not finish: last state %s at mission time %s s",
                        u["mission_id"], u.get("state"), u.get("mission_time_s"))
        self._recovery_pending = bool(self.unfinished)

    def _publish_recovery(self) -> None:
        """The recovery events, sent when the first subscriber of ``events`` is matched (an
        event published before any client connected would reach nobody). The status carries
        the same list in ``unfinished`` for every client, at any time."""
        if not self._recovery_pending or self.iface is None or not self.iface.events_matched():
            return
        self._recovery_pending = False
        for u in self.unfinished:
            msg = (f"mission {u['mission_id']} did not finish: last state {u.get('state')} at "
                   f"mission time {u.get('mission_time_s')} s")
            self._event("recovery", msg, level="warning", data=u)

    async def _status_loop(self) -> None:
        period = 1.0 / self.cfg.daemon.status_rate_hz
        prog_period = 1.0 / self.cfg.daemon.progress_rate_hz
        nxt = time.monotonic()
        last_prog = 0.0
        while True:
            self._publish_status()
            self._publish_recovery()
            now = time.monotonic()
            if now - last_prog >= prog_period:
                last_prog = now
                self._publish_progress()
            self._notify("WATCHDOG=1")
            nxt += period
            await asyncio.sleep(max(0.0, nxt - time.monotonic()))

    async def _telemetry_loop(self) -> None:
        """Publish each vehicle's telemetry at ``telemetry_rate_hz``, on fresh samples.

        The loop polls at TELEMETRY_POLL_S; a vehicle is published at the first poll after its
        period elapsed where a position sample arrived within FRESH_S (so what is published is at
        most about one poll old: the bench measures arrival -> subscriber; PX4 and the simulator
        send positions at 30 to 50 Hz), or after 1.5 periods without one
        (a silent vehicle still shows up, with ``link_ok`` false). ``t_sample_unix`` is when the
        position sample arrived at the daemon, ``t_daemon_unix`` when it was published.
        """
        period = 1.0 / self.cfg.daemon.telemetry_rate_hz
        last_pub: dict[str, float] = {}
        last_stats = 0.0
        while True:
            await asyncio.sleep(TELEMETRY_POLL_S)
            m = self.mission
            if m is None:
                continue
            now = time.monotonic()
            ages = _position_ages(m)
            due = [vid for vid in (ages or {vid: 0.0 for vid in self.vehicle_ids})
                   if now - last_pub.get(vid, 0.0) >= 1.5 * period or (
                       now - last_pub.get(vid, 0.0) >= 0.95 * period
                       and (ages or {}).get(vid, 0.0) <= FRESH_S)]
            if not due:
                continue
            snap = self._snapshot()
            if snap is None:
                continue
            for vid in due:
                last_pub[vid] = now
            stats = now - last_stats >= 0.95 * period
            if stats:
                last_stats = now
            await self._telemetry_tick(snap, set(due), ages or {}, stats)

    async def _telemetry_tick(self, snap: dict[str, Any], due: set[str], ages: dict[str, float],
                              stats: bool) -> None:
        assert self.iface is not None
        t_now = time.time()
        mt = snap.get("mission_time_s")
        vs = payloads.vehicles_of(snap)
        records = []
        for vid, v in vs.items():
            if vid not in due:
                continue
            self._seq["tm"] += 1
            age = ages.get(vid)
            v = {**v, "t_unix": t_now - age} if age is not None and age < 5.0 else v
            tm = payloads.telemetry_payload(vid, v, mt, self._seq["tm"], t_now)
            self.iface.publish_telemetry(vid, tm)
            records.append(tm)
            if self.cfg.daemon.vehicle_liveliness:
                alive = bool(v.get("link_ok"))
                if alive != (vid in self._alive):
                    (self._alive.add if alive else self._alive.discard)(vid)
                    await self.iface.set_vehicle_alive(vid, alive)
        if stats and self.mission_log is not None:
            # wall (monotonic) time: mission time stands still while paused or returning
            self.mission_log.telemetry(time.monotonic(), vs, records)
        self._sync_phase(snap.get("phase") or getattr(self.mission, "phase", None))
        self._write_state()

    def _sync_phase(self, phase: Any) -> None:
        ev = PHASE_EVENTS.get(str(phase)) if phase else None
        if ev is None or (ev in ("landed", "aborted", "failed") and self._flight_running()):
            return  # terminal phases are taken from run()'s result, not from a snapshot
        self._sm_event(ev, f"fleet phase {phase}")

    def _flight_running(self) -> bool:
        return self._flight_task is not None and not self._flight_task.done()

    # ---- commands -------------------------------------------------------------------------
    async def _command_loop(self) -> None:
        assert self.iface is not None
        while True:
            pc = await self.iface.next_command()
            await self._handle(pc)

    async def _handle(self, pc: PendingCommand) -> None:
        assert self.iface is not None
        before = self.sm.state.value
        request_id = None
        try:
            if not pc.valid_key:
                raise CommandRejected(pc.verb, "not a command key: query cmd/<verb> exactly",
                                      before)
            cmd = parse_command(pc.verb, pc.payload, before)
            request_id = cmd.request_id
            data = await self.apply(pc.verb, cmd)
            ok, err = True, None
        except CommandRejected as e:
            ok, err, data = False, str(e), {}
        except Exception as e:  # a bug must not kill the command loop
            log.exception("command %s failed", pc.verb)
            ok, err, data = False, f"internal error: {type(e).__name__}", {}
        after = self.sm.state.value
        body = reply_body(pc.verb, ok, after, before, err, request_id, data)
        await self.iface.reply(pc, ok, body)
        self._event("command", f"{pc.verb}: {'ok' if ok else err}",
                    data={"verb": pc.verb, "ok": ok, "error": err, "state_before": before,
                          "state": after}, level="info" if ok else "warning")

    async def apply(self, verb: str, cmd: Any) -> dict[str, Any]:
        """Carry out a validated command; raises ``CommandRejected`` with nothing changed."""
        self.sm.check(verb)
        if verb == "plan":
            return self._cmd_plan(cmd)
        if verb == "start":
            return await self._cmd_start()
        if verb == "abort" and self.sm.state is S.PLANNING:
            return self._cancel_planning()
        reason = cmd.reason if isinstance(cmd, ReasonCommand) and cmd.reason else verb
        await self._do_flight_command(verb, f"operator: {reason}")
        return {}

    def _cmd_plan(self, cmd: PlanCommand) -> dict[str, Any]:
        state = self.sm.state.value
        scene = cmd.scene or self.cfg.scene.source
        if scene not in BUILTIN_SCENES and scene != self.cfg.scene.source:
            raise CommandRejected("plan", f"unknown scene {scene!r}: use one of "
                                  f"{', '.join(BUILTIN_SCENES)} or the configured scene", state)
        params = merged_planner_params(self.cfg.planner, cmd.params, state)
        n_fleet = len(self.vehicle_ids)
        n = cmd.n_uavs or self.cfg.daemon.n_uavs or n_fleet
        if n > n_fleet:
            raise CommandRejected("plan", f"n_uavs {n} is more than the fleet's {n_fleet} "
                                  "vehicles", state)
        vehicles = self.cfg.fleet.vehicles[:n]
        launch = [list(v.launch_enu_m) for v in vehicles if v.launch_enu_m is not None]
        rid = uuid.uuid4().hex[:8]
        plans_dir = self.missions_dir / "plans"
        try:
            plans_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise CommandRejected("plan", f"cannot create {plans_dir}: {err}", state) from err
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        origin = self.cfg.scene.origin
        req = PlanRequest(
            request_id=rid, scene=scene, origin=origin.model_dump() if origin else None,
            ground_z_m=self.cfg.scene.ground_z_m, params=params.model_dump(mode="json"),
            n_uavs=n, launch_enu_m=launch if len(launch) == n else None,
            seed=cmd.seed if cmd.seed is not None else params.seed,
            out_path=str(plans_dir / f"{stamp}-{scene.replace('/', '_')[-24:]}-{rid}.json"))
        self._on_transition(self.sm.command("plan", f"planning {scene} for {n} vehicles"))
        self.plan, self.plan_meta = None, None
        if self.iface is not None:
            self.iface.set_plan(None)
        self.planning = {"running": True, "request_id": rid, "scene": scene, "n_uavs": n,
                         "round": 0, "coverage": 0.0, "elapsed_s": 0.0,
                         "message": "starting", "started_unix": time.time()}
        self._plan_task = self._spawn(self._run_planning(req), "planning")
        return {"request_id": rid, "scene": scene, "n_uavs": n}

    def _cancel_planning(self) -> dict[str, Any]:
        self.planner.kill()  # stops the worker process; the next plan starts a new one
        if self._plan_task is not None:
            self._plan_task.cancel()
        if self.planning is not None:
            self.planning.update(running=False, message="cancelled by the operator")
        self._on_transition(self.sm.command("abort", "planning cancelled by the operator"))
        self._publish_progress()
        return {}

    async def _run_planning(self, req: PlanRequest) -> None:
        def on_progress(p: dict[str, Any]) -> None:
            if self.planning is not None:
                self.planning.update({k: p[k] for k in ("round", "coverage", "elapsed_s",
                                                        "message") if k in p})
                self._publish_progress()

        try:
            result = await self.planner.plan(req, on_progress, self.cfg.daemon.plan_timeout_s)
            path = str(result["path"])
            plan = await asyncio.to_thread(self._plan_loader, path)
            data = await asyncio.to_thread(Path(path).read_bytes)
        except asyncio.CancelledError:
            raise
        except Exception as err:
            reason = getattr(err, "reason", None) or f"{type(err).__name__}: {err}"
            self.last_error = f"planning failed: {reason}"
            if self.planning is not None:
                self.planning.update(running=False, message=self.last_error)
            self._event("planning", self.last_error, level="error")
            self._sm_event("plan_failed", self.last_error)
            return
        self.plan = plan
        self.plan_meta = plan_info(plan, path)
        self.plan_meta["metrics"] = dict(result.get("metrics") or {})
        assert self.iface is not None
        self.iface.set_plan(data)
        if self.planning is not None:
            self.planning.update(running=False, message="done", path=path)
        self._event("planning", f"plan ready: {path}", data={"path": path,
                    "duration_s": self.plan_meta["duration_s"],
                    "captures_planned": self.plan_meta["captures_planned"]})
        self._sm_event("planned", "plan ready")
        self._publish_progress()

    async def _cmd_start(self) -> dict[str, Any]:
        state = self.sm.state.value
        if self.plan is None or self.plan_meta is None:
            raise CommandRejected("start", "no plan loaded", state)
        if self.plan_meta["n_vehicles"] > len(self.vehicle_ids):
            raise CommandRejected("start", "the plan has more vehicles than the fleet", state)
        try:
            mlog = await asyncio.to_thread(
                MissionLog.create, self.missions_dir, self.cfg.fleet_id,
                {"config": self.cfg.redacted(), "plan_path": self.plan_meta["path"]},
                self.plan_meta["path"])
        except (OSError, FleetError) as err:
            raise CommandRejected("start", f"cannot create the mission directory: {err}",
                                  state) from err
        await self._close_mission()
        try:
            mission = self._mission_factory(self.plan, self.cfg, mlog.recorder)
        except Exception as err:
            mlog.close()
            raise CommandRejected("start", f"cannot set up the flight: {err}", state) from err
        mlog.write_telemetry = False  # FleetMission writes the 10 Hz telemetry log itself
        self.mission_log, self.mission = mlog, mission
        self.last_error = None
        if hasattr(mission, "on_event"):
            mission.on_event.append(self._on_flight_event)
        self._on_transition(self.sm.command("start", "mission started"))
        self._flight_task = self._spawn(self._fly(mission, mlog), "flight")
        return {"mission_id": mlog.directory.name, "mission_dir": str(mlog.directory)}

    async def _do_flight_command(self, verb: str, reason: str) -> None:
        """pause/resume (sync) or abort/return/land (awaited in their own task)."""
        m = self.mission
        st = self.sm.state.value
        if m is None or not self._flight_running():
            raise CommandRejected(verb, "no flight in progress", st)
        if verb == "abort" and self.sm.state is S.PREFLIGHT:
            self._on_transition(self.sm.command("abort", reason))
            assert self._flight_task is not None
            self._flight_task.cancel()
            return
        if verb in ("pause", "resume"):
            target = self.sm.check(verb)
            try:
                (m.pause if verb == "pause" else m.resume)()
            except (FleetError, DaemonError, ValueError, RuntimeError) as err:
                raise CommandRejected(verb, f"fleet refused: {err}", st) from err
            # The fleet's phase event may already have moved the state machine there.
            if self.sm.state is not target:
                self._on_transition(self.sm.command(verb, reason))
            return
        fn: Callable[[], Awaitable[Any]] = {"abort": m.abort, "return": m.return_home,
                                            "land": m.land}[verb]
        self._on_transition(self.sm.command(verb, reason))

        async def act() -> None:
            try:
                await fn()
            except (FleetError, DaemonError) as err:
                self._event("flight", f"{verb} failed: {err}", level="error")

        self._spawn(act(), f"{verb} action")

    def _on_flight_event(self, ev: Any) -> None:
        loop = self._loop
        if loop is None:
            return
        try:
            on_loop = asyncio.get_running_loop() is loop
        except RuntimeError:
            on_loop = False
        if on_loop:
            self._flight_event(ev)
        elif not loop.is_closed():
            loop.call_soon_threadsafe(self._flight_event, ev)

    def _flight_event(self, ev: Any) -> None:
        kind = str(getattr(ev, "kind", "flight"))
        data = dict(getattr(ev, "data", {}) or {})
        level = "warning" if kind in ("warning", "separation", "failsafe", "fence") else "info"
        self._event(kind, str(getattr(ev, "message", "")),
                    vehicle_id=getattr(ev, "vehicle_id", None), data=data, level=level,
                    record=False)  # FleetMission records its own events
        if kind == "phase":
            self._sync_phase(data.get("phase") or data.get("to"))

    async def _fly(self, m: Any, mlog: MissionLog) -> None:
        """connect, preflight, run; then the summary (atomic), then the final state."""
        result: Any = None
        final: tuple[str, str] = ("failed", "flight ended without a result")
        try:
            await m.connect()
            await m.preflight()
            result = await m.run()
            landed = getattr(result, "landed", None)
            all_down = all(landed.values()) if isinstance(landed, dict) else bool(landed)
            if all_down:
                final = ("landed", "fleet landed")
            else:
                down = [k for k, v in (landed or {}).items() if not v]
                self.last_error = f"not every vehicle landed: {down}"
                final = ("failed", self.last_error)
        except asyncio.CancelledError:
            final = ("aborted", "flight cancelled before take-off")
            raise
        except (FleetError, DaemonError) as err:
            self.last_error = str(err)
            self._event("flight", f"flight failed: {err}", level="error")
            final = ("failed", str(err))
        except Exception as err:
            log.exception("flight failed")
            self.last_error = f"{type(err).__name__}: {err}"
            final = ("failed", self.last_error)
        finally:
            ev, reason = final
            outcome = "aborted" if ev == "aborted" or (ev == "landed" and self.sm.aborting) \
                else ev
            snap = self._snapshot() or {}
            summary = {
                "mission_id": mlog.directory.name,
                "outcome": outcome,
                "final_state": {"landed": "LANDED", "aborted": "ABORTED"}.get(outcome, "FAILED"),
                "mission_time_s": snap.get("mission_time_s"),
                "error": self.last_error,
                "captures_taken": len(mlog.recorder.captures),
                "captures_planned": sum((self.plan_meta or {}).get("captures_planned",
                                                                   {}).values()),
                "flight_result": _result_dict(result),
            }
            try:
                full = mlog.finish(summary)
                self._event("summary", f"mission {mlog.directory.name} {outcome}",
                            data={k: full.get(k) for k in ("flown_length_m", "jerk_energy",
                                                           "min_separation_m", "outcome")})
            except OSError as err:
                log.error("cannot write the mission summary: %s", err)
            # summary first, then the final state: a client that sees LANDED/ABORTED/FAILED
            # finds the summary on disk. The vehicles stay connected (telemetry and liveliness
            # go on) until the next mission or the daemon's exit closes them.
            self._sm_event(ev, reason)

    async def _close_mission(self) -> None:
        """Release the last mission's vehicle connections (MAVSDK) and liveliness tokens."""
        m, self.mission = self.mission, None
        if m is None:
            return
        for vid in list(self._alive):
            self._alive.discard(vid)
            if self.iface is not None:
                await self.iface.set_vehicle_alive(vid, False)
        close = getattr(m, "close", None)
        vehicles = [] if close is not None else list(getattr(m, "vehicles", {}).values())
        with contextlib.suppress(Exception):
            if close is not None:
                await close()
            for v in vehicles:
                await v.close()


def _position_ages(m: Any) -> dict[str, float] | None:
    """Seconds since each vehicle's last position sample arrived (fleet.vehicle.Vehicle.age_s),
    or None when the mission object does not expose its vehicles."""
    vehicles = getattr(m, "vehicles", None)
    if not isinstance(vehicles, dict):
        return None
    out = {}
    for vid, v in vehicles.items():
        age_fn = getattr(v, "age_s", None)
        if age_fn is None:
            return None
        try:
            out[str(vid)] = float(age_fn(POSITION_STREAM))
        except Exception:
            out[str(vid)] = float("inf")
    return out


def _result_dict(result: Any) -> dict[str, Any] | None:
    if result is None:
        return None
    if isinstance(result, dict):
        return result
    if hasattr(result, "__dataclass_fields__"):
        import dataclasses

        return dataclasses.asdict(result)
    return {"repr": repr(result)}
