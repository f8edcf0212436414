"""Mission operations of the daemon: planning, starting, flight commands, the flight task.

``MissionOps`` is mixed into ``daemon.service.Daemon`` (split out to keep modules small); it
uses the daemon's state machine, zenoh interface and event helpers declared below.

- ``plan``: validated request -> ``PlanRequest`` -> the planning worker process
  (daemon.planning); progress into ``planning``; the plan file is read back with
  planner.planfile.read_plan and served by the ``plan`` queryable.
- ``start``: the plan check (daemon.flight_gate: refused with every reason, nothing written or
  connected), then the mission directory (daemon.persistence.MissionLog over fleet.records), a
  ``fleet.flight.FleetMission`` (connect, preflight, run) in the flight task.
- ``pause``/``resume`` are synchronous on the FleetMission; ``abort``/``return``/``land`` are
  awaited in their own tasks (they return once the fleet switched phase).
- At the end of a flight: summary.json first, then the final state.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
import uuid
from collections.abc import Awaitable, Callable, Coroutine
from pathlib import Path
from typing import Any

from daemon.commands import PlanCommand, merged_planner_params
from daemon.config import ReconfleetConfig
from daemon.errors import CommandRejected, DaemonError
from daemon.flight_gate import gate_for_start, plan_safety_info, weaker_than_config
from daemon.persistence import MissionLog
from daemon.planning import PlanningWorker, PlanRequest
from daemon.state import MissionState, StateMachine, Transition
from daemon.zenoh_iface import DaemonZenoh
from fleet.errors import FleetError

log = logging.getLogger(__name__)
S = MissionState
# planner.scenes.SCENE_NAMES, without importing the planner (trimesh) into the daemon process
BUILTIN_SCENES = ("demo", "school", "town", "castle", "tower", "statue")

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
        **plan_safety_info(plan),
    }


class MissionOps:
    """Planning and flight operations (see the module docstring)."""

    cfg: ReconfleetConfig
    sm: StateMachine
    iface: DaemonZenoh | None
    planner: PlanningWorker
    vehicle_ids: list[str]
    missions_dir: Path
    mission: Any
    mission_log: MissionLog | None
    plan: Any
    plan_meta: dict[str, Any] | None
    planning: dict[str, Any] | None
    last_error: str | None
    _mission_factory: MissionFactory
    _plan_loader: PlanLoader
    _loop: asyncio.AbstractEventLoop | None
    _plan_task: asyncio.Task[None] | None
    _flight_task: asyncio.Task[None] | None
    _alive: set[str]
    _last_phase: str | None

    # provided by daemon.service.Daemon
    def _event(self, kind: str, message: str, *, vehicle_id: str | None = None,
               data: dict[str, Any] | None = None, level: str = "info",
               record: bool = True) -> None:
        raise NotImplementedError

    def _on_transition(self, tr: Transition) -> None:
        raise NotImplementedError

    def _sm_event(self, name: str, reason: str = "") -> None:
        raise NotImplementedError

    def _spawn(self, coro: Coroutine[Any, Any, None], name: str) -> asyncio.Task[None]:
        raise NotImplementedError

    def _publish_progress(self) -> None:
        raise NotImplementedError

    def _snapshot(self) -> dict[str, Any] | None:
        raise NotImplementedError

    def _sync_phase(self, phase: Any) -> None:
        raise NotImplementedError

    def _flight_running(self) -> bool:
        return self._flight_task is not None and not self._flight_task.done()

    def _cmd_plan(self, cmd: PlanCommand) -> dict[str, Any]:
        state = self.sm.state.value
        scene = cmd.scene or self.cfg.scene.source
        if scene not in BUILTIN_SCENES and scene != self.cfg.scene.source:
            raise CommandRejected("plan", f"unknown scene {scene!r}: use one of "
                                  f"{', '.join(BUILTIN_SCENES)} or the configured scene", state)
        params = merged_planner_params(self.cfg.planner, cmd.params, state)
        weaker = weaker_than_config(params, self.cfg.planner)  # one source of truth: the config
        if weaker:
            raise CommandRejected("plan", "; ".join(weaker), state)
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
        done: dict[str, Any] = self.plan_meta.get("completion") or {"complete": True}
        short = not done["complete"]
        self._event("planning", f"plan ready: {path}" + (
            f" (INCOMPLETE: coverage {done['coverage']:.1%} of {done['target']:.0%}, "
            f"{done['reason']}; start needs accept_incomplete)" if short else ""),
            data={"path": path, "duration_s": self.plan_meta["duration_s"],
                  "captures_planned": self.plan_meta["captures_planned"],
                  "completion": self.plan_meta.get("completion")},
            level="warning" if short else "info")
        self._sm_event("planned", "plan ready")
        self._publish_progress()

    async def _cmd_start(self, cmd: Any = None) -> dict[str, Any]:
        state = self.sm.state.value
        if self.plan is None or self.plan_meta is None:
            raise CommandRejected("start", "no plan loaded", state)
        if self.plan_meta["n_vehicles"] > len(self.vehicle_ids):
            raise CommandRejected("start", "the plan has more vehicles than the fleet", state)
        check = await gate_for_start(self.planner, self.plan, self.plan_meta["path"], self.cfg,
                                     bool(getattr(cmd, "accept_incomplete", False)),
                                     self.cfg.daemon.plan_timeout_s)
        self.plan_meta["check"] = check.to_dict()
        if not check.ok:
            raise CommandRejected("start", "plan refused: " + "; ".join(check.reasons), state)
        for note in check.notes:
            self._event("plan_check", note, level="warning", record=False)
        try:
            mlog = await asyncio.to_thread(
                MissionLog.create, self.missions_dir, self.cfg.fleet_id,
                {"config": self.cfg.redacted(), "plan_path": self.plan_meta["path"],
                 "plan_check": check.to_dict()},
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
        self._last_phase = None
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
            if ev == "failed":
                await self._release_if_grounded(m)
        # Reached only when the flight was not cancelled: the report (report.png/html) comes
        # after the final state, so LANDED is shown as soon as it is true.
        await self._write_report(mlog.directory)

    async def _write_report(self, directory: Path) -> None:
        from daemon.report import build_report

        try:
            png = await asyncio.to_thread(build_report, directory)
        except Exception as err:  # a report never fails a landed mission
            log.warning("mission report failed: %s", err)
            self._event("report", f"mission report failed: {err}", level="warning")
            return
        self._event("report", f"report {png}", data={"path": str(png)})

    async def _release_if_grounded(self, m: Any) -> None:
        """After a failed mission with no vehicle armed or in the air, release the vehicle
        connections now (their UDP ports, e.g. 14540-14542, stayed bound until the next
        mission otherwise, so no other ground tool could reach the vehicles). A vehicle still
        armed or airborne keeps its connection: its telemetry is still needed."""
        vehicles = list(getattr(m, "vehicles", {}).values())
        if any(getattr(v, "armed", False) or getattr(v, "in_air", False) for v in vehicles):
            return
        if self.mission is m:
            await self._close_mission()
            self._event("flight", "vehicle connections released after the failed mission")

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


def _result_dict(result: Any) -> dict[str, Any] | None:
    if result is None:
        return None
    if isinstance(result, dict):
        return result
    if hasattr(result, "__dataclass_fields__"):
        import dataclasses

        return dataclasses.asdict(result)
    return {"repr": repr(result)}
