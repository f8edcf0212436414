"""The re-planner a fleet mission gets for its dropouts (issue 14, part 2), over one planning
executor interface (issue 12; fleet.mission.planning_worker._PlanningExecutor).

``Replanner`` is what the fleet asks of it (fleet.mission.dropout's in-flight re-plan,
fleet.mission.refine, fleet.mission.sortie_dropout's re-split in SWAP). ``LocalReplanner`` is
its implementation for every driver: the plan's scene is prepared once in its planning worker
(``worker_prepare``: ``warm``), each re-plan (``worker_replan``) and re-split
(``worker_resplit``) runs there. Where that worker is, the driver chooses by the executor it
hands over:

- ``reconfleet fly``: ``ProcessPlanningExecutor``, one spawned process of its own (the
  default);
- the daemon: its planning worker process (daemon.service.planning.WorkerPlanningExecutor; no
  planning run is in progress while a mission flies);
- virtual-time tests: ``InlinePlanningExecutor``.

Worker-side state: one prepared scene per process that runs the worker functions (the last one
prepared: a daemon flies one plan at a time), under the re-planner's token. When it is gone (the
worker process was restarted after a timeout, or another re-planner prepared since), a re-plan
or re-split prepares again from the re-planner's plan first (a scene reloadable from the plan:
``planner.yardstick.scene_of_plan``).
"""

from __future__ import annotations

import asyncio
import logging
import os
import uuid
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from fleet.mission.planning_worker import _PlanningExecutor, _ProcessPlanningExecutor
from planner.params import ReplanParams

if TYPE_CHECKING:
    from planner.io import Plan
    from planner.mission import ReplanResult, SortieReplan

log = logging.getLogger(__name__)


@runtime_checkable
class _Replanner(Protocol):
    """What a fleet mission asks of its re-planner (``MissionCore.replanner``; None: a drop
    pauses the fleet). Requests are plain dicts built by fleet.mission.dropout (``plan``,
    ``done``, ``states``, ``t_splice_s``, ``dropped``, ``keepouts``[, ``params``]) and
    fleet.mission.sortie_dropout (``plan``, ``dropped``, ``next_sortie``, ``from_s``,
    ``keepouts``). Both calls raise on failure (the caller reports it and pauses or flies on)."""

    rp: ReplanParams

    async def warm(self) -> None:
        """Prepare the plan's scene ahead of the first re-plan (never raises: logged)."""
        ...

    async def __call__(self, req: dict[str, Any]) -> ReplanResult:
        """One in-flight re-plan (planner.mission.replan)."""
        ...

    async def resplit(self, req: dict[str, Any]) -> SortieReplan:
        """The re-split of a sortie mission's remaining sorties in SWAP
        (planner.mission.replan_sorties)."""
        ...

    def close(self) -> None: ...


#: the worker side's prepared scene (in the process that runs the worker functions: its
#: planning process, or this one inline): the re-planner's token -> prepared scene and base
_worker_state: dict[str, dict[str, Any]] = {}


def _worker_prepare(plan: Plan | str | os.PathLike[str], scene: Any = None, key: str = ""
                   ) -> bool:
    """In the planning worker: prepare the plan's scene (``scene``: the plan's scene when it is
    not reloadable from the plan) and keep it under ``key``, replacing any other. ``plan``: the
    plan, or its file (read here: the daemon's re-planner)."""
    from planner.io import read_plan
    from planner.mission import ReplanBase, prepare, warm_imports
    from planner.yardstick import plan_params, scene_of_plan

    warm_imports()
    if isinstance(plan, str | os.PathLike):
        plan = read_plan(plan)

    params = plan_params(plan)
    prep = prepare(scene if scene is not None else scene_of_plan(plan, params), params)
    _worker_state.clear()  # one prepared scene per worker (see the module docstring)
    _worker_state[key] = {"prep": prep, "base": ReplanBase.build(plan, prep)}
    return True


def _prepared(key: str, plan: Plan | str | os.PathLike[str]) -> dict[str, Any]:
    got = _worker_state.get(key)
    if got is None:
        log.info("the re-planner's scene is not prepared in this worker: preparing it again")
        _worker_prepare(plan, None, key)
        got = _worker_state[key]
    return got


def _worker_replan(req: dict[str, Any], rp: ReplanParams, key: str,
                  plan: Plan | str | os.PathLike[str]) -> ReplanResult:
    """In the planning worker: one re-plan (the scene prepared under ``key``, else from
    ``plan``, the re-planner's own)."""
    from planner.mission.replan import replan

    got = _prepared(key, plan)
    return replan(req["plan"], got["prep"], req["done"], req["states"], req["t_splice_s"],
                  req["dropped"], req["keepouts"], rp, base=got["base"])


def _worker_resplit(req: dict[str, Any], key: str, plan: Plan | str | os.PathLike[str]
                   ) -> SortieReplan:
    """In the planning worker: the re-split of the remaining sorties
    (planner.mission.sortie_replan, the prepared scene's checker; fleet.mission.sortie_dropout)."""
    from planner.mission import prepared_context, replan_sorties
    from planner.yardstick import plan_params

    ctx = prepared_context(_prepared(key, plan)["prep"], plan_params(req["plan"]))
    return replan_sorties(req["plan"], req["dropped"], req["next_sortie"], req["from_s"], ctx,
                          req["keepouts"])


class LocalReplanner:
    """The ``Replanner`` of every driver (see the module docstring). ``executor``: where the
    planner work runs, chosen by the caller (default: one spawned process of its own, so the
    planner never shares the GIL with the setpoint loop). ``scene``: the plan's scene when it
    is not reloadable from the plan file (tests' scenes). ``plan``: the plan, or its file (read in
the worker). ``close()`` releases the executor."""

    def __init__(self, plan: Plan | str | os.PathLike[str], rp: ReplanParams | None = None,
                 scene: Any = None, executor: _PlanningExecutor | None = None) -> None:
        self.plan = plan
        self.rp = rp or ReplanParams()
        self.scene = scene
        self.executor: _PlanningExecutor = executor or _ProcessPlanningExecutor()
        self._key = uuid.uuid4().hex  # its state in the worker
        self._warm: asyncio.Future[bool] | None = None

    def _prepared(self) -> asyncio.Future[bool]:
        """The preparation, started once (again after one that failed)."""
        w = self._warm
        if w is None or (w.done() and (w.cancelled() or w.exception() is not None)):
            w = self._warm = asyncio.ensure_future(self.executor.run(
                _worker_prepare, self.plan, self.scene, self._key))
        return w

    async def warm(self) -> None:
        try:
            await self._prepared()
        except Exception as err:  # reported by the re-plan that needs it (it prepares again)
            log.warning("re-planner warm-up failed: %s: %s", type(err).__name__, err)

    async def __call__(self, req: dict[str, Any]) -> ReplanResult:
        await self._prepared()
        return await self.executor.run(_worker_replan, req, req.get("params") or self.rp,
                                       self._key, self.plan)

    async def resplit(self, req: dict[str, Any]) -> SortieReplan:
        await self._prepared()
        return await self.executor.run(_worker_resplit, req, self._key, self.plan)

    def close(self) -> None:
        self.executor.close()
        _worker_state.pop(self._key, None)  # inline: held in this process


__all__ = ["LocalReplanner"]
