"""The daemon's planning: ``cmd/plan`` -> ``PlanRequest`` -> the planning worker process
(daemon.service.planning); progress into ``MissionContext.planning``; the plan file is read back
with
planner.io.plan_json.read_plan (``PlanLoader``) and served by the ``plan`` queryable. ``abort``
while PLANNING cancels it.
"""

from __future__ import annotations

import asyncio
import logging
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from daemon.config import ReconfleetConfig
from daemon.errors import CommandRejected
from daemon.service.flight_gate import plan_safety_info, weaker_than_config
from daemon.service.mission_context import MissionContext, MissionOutput, Spawn
from daemon.service.planning import PlanRequest
from daemon.service.workers import Worker
from daemon.wire.commands import PlanCommand, merged_planner_params

if TYPE_CHECKING:
    from planner.io import Plan

log = logging.getLogger(__name__)
# planner.scene.builtin.SCENE_NAMES, without importing the planner (trimesh) into the daemon process
BUILTIN_SCENES = ("demo", "school", "town", "castle", "tower", "statue", "school4")

PlanLoader = Callable[[str], "Plan"]


def default_plan_loader(path: str) -> Plan:
    from planner.io import read_plan

    return read_plan(path)


def plan_info(plan: Plan, path: str) -> dict[str, Any]:
    """What the status says about a plan (from a ``planner.io.planfile.Plan``)."""
    vehicles = list(plan.vehicles)
    return {
        "path": path,
        "scene": plan.scene_name,
        "scene_sha256": plan.scene_sha256,
        "n_vehicles": len(vehicles),
        "vehicle_ids": [str(v.id) for v in vehicles],
        "captures_planned": {str(v.id): len(v.captures) for v in vehicles},
        "duration_s": max((float(v.trajectory.duration_s) for v in vehicles), default=0.0),
        "metrics": dict(plan.metrics or {}),
        **plan_safety_info(plan),
    }


class PlanningController:
    """Plans missions in the planning worker (see the module docstring)."""

    def __init__(self, cfg: ReconfleetConfig, ctx: MissionContext, out: MissionOutput,
                 worker: Worker, spawn: Spawn, plan_loader: PlanLoader,
                 missions_dir: Path) -> None:
        self.cfg = cfg
        self.ctx = ctx
        self.out = out
        self.worker = worker
        self._spawn = spawn
        self._plan_loader = plan_loader
        self._missions_dir = missions_dir
        self._task: asyncio.Task[None] | None = None

    def plan(self, cmd: PlanCommand) -> dict[str, Any]:
        """``cmd/plan``: validate, then plan in the background; the reply names the request."""
        ctx, cfg = self.ctx, self.cfg
        state = ctx.sm.state.value
        scene = cmd.scene or cfg.scene.source
        if scene not in BUILTIN_SCENES and scene != cfg.scene.source:
            raise CommandRejected("plan", f"unknown scene {scene!r}: use one of "
                                  f"{', '.join(BUILTIN_SCENES)} or the configured scene", state)
        params = merged_planner_params(cfg.planner, cmd.params, state)
        weaker = weaker_than_config(params, cfg.planner)  # one source of truth: the config
        if weaker:
            raise CommandRejected("plan", "; ".join(weaker), state)
        n_fleet = len(ctx.vehicle_ids)
        n = cmd.n_uavs or cfg.daemon.n_uavs or n_fleet
        if n > n_fleet:
            raise CommandRejected("plan", f"n_uavs {n} is more than the fleet's {n_fleet} "
                                  "vehicles", state)
        vehicles = cfg.fleet.vehicles[:n]
        launch = [list(v.launch_enu_m) for v in vehicles if v.launch_enu_m is not None]
        rid = uuid.uuid4().hex[:8]
        plans_dir = self._missions_dir / "plans"
        try:
            plans_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise CommandRejected("plan", f"cannot create {plans_dir}: {err}", state) from err
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        origin = cfg.scene.origin
        req = PlanRequest(
            request_id=rid, scene=scene, origin=origin.model_dump() if origin else None,
            ground_z_m=cfg.scene.ground_z_m, params=params.model_dump(mode="json"),
            n_uavs=n, launch_enu_m=launch if len(launch) == n else None,
            seed=cmd.seed if cmd.seed is not None else params.seed,
            out_path=str(plans_dir / f"{stamp}-{scene.replace('/', '_')[-24:]}-{rid}.json"))
        self.out.transition(ctx.sm.command("plan", f"planning {scene} for {n} vehicles"))
        ctx.plan, ctx.plan_meta = None, None
        self.out.serve_plan(None)
        ctx.planning = {"running": True, "request_id": rid, "scene": scene, "n_uavs": n,
                        "round": 0, "coverage": 0.0, "elapsed_s": 0.0,
                        "message": "starting", "started_unix": time.time()}
        self._task = self._spawn(self._run(req), "planning")
        return {"request_id": rid, "scene": scene, "n_uavs": n}

    def cancel(self) -> dict[str, Any]:
        """``abort`` while PLANNING."""
        self.worker.kill()  # stops the worker process; the next plan starts a new one
        if self._task is not None:
            self._task.cancel()
        if self.ctx.planning is not None:
            self.ctx.planning.update(running=False, message="cancelled by the operator")
        self.out.transition(self.ctx.sm.command("abort", "planning cancelled by the operator"))
        self.out.publish_progress()
        return {}

    def stop(self) -> None:
        """At shutdown: kill the worker, cancel a running planning."""
        if self._task is not None and not self._task.done():
            self.worker.kill()
            self._task.cancel()

    async def _run(self, req: PlanRequest) -> None:
        ctx = self.ctx

        def on_progress(p: dict[str, Any]) -> None:
            if ctx.planning is not None:
                ctx.planning.update({k: p[k] for k in ("round", "coverage", "elapsed_s",
                                                       "message") if k in p})
                self.out.publish_progress()

        try:
            result = await self.worker.plan(req, on_progress, self.cfg.daemon.plan_timeout_s)
            path = str(result["path"])
            plan = await asyncio.to_thread(self._plan_loader, path)
            data = await asyncio.to_thread(Path(path).read_bytes)
        except asyncio.CancelledError:
            raise
        except Exception as err:
            reason = getattr(err, "reason", None) or f"{type(err).__name__}: {err}"
            ctx.last_error = f"planning failed: {reason}"
            if ctx.planning is not None:
                ctx.planning.update(running=False, message=ctx.last_error)
            self.out.event("planning", ctx.last_error, level="error")
            self.out.transition(ctx.sm.event("plan_failed", ctx.last_error))
            return
        meta = plan_info(plan, path)
        meta["metrics"] = dict(result.get("metrics") or {})
        ctx.plan, ctx.plan_meta = plan, meta
        self.out.serve_plan(data)
        if ctx.planning is not None:
            ctx.planning.update(running=False, message="done", path=path)
        done: dict[str, Any] = meta.get("completion") or {"complete": True}
        short = not done["complete"]
        self.out.event("planning", f"plan ready: {path}" + (
            f" (INCOMPLETE: coverage {done['coverage']:.1%} of {done['target']:.0%}, "
            f"{done['reason']}; start needs accept_incomplete)" if short else ""),
            data={"path": path, "duration_s": meta["duration_s"],
                  "captures_planned": meta["captures_planned"],
                  "completion": meta.get("completion")},
            level="warning" if short else "info")
        self.out.transition(ctx.sm.event("planned", "plan ready"))
        self.out.publish_progress()
