"""The daemon's command handler: what a validated operator command does.

``CommandHandler.apply(verb, command)`` is the one place a command admitted by the gate
(daemon.service.command_gate, on arrival over zenoh) is carried out: the state machine's check
first (``daemon.service.state.COMMAND_TABLE``: a command that does not fit the state raises
``CommandRejected`` and nothing changes), then the planning controller (``plan``, ``abort``
while PLANNING) or the mission controller (``start``, ``drop``, and the flight commands). While
the daemon shuts down only ``land`` and ``abort`` are accepted. The reply and the ``command``
event are the daemon's (daemon.service.service.Daemon); this handler is also what a daemon
driven in virtual time is commanded through (tests/vt_daemon_helpers.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from daemon.errors import CommandRejected
from daemon.service.mission_context import MissionContext
from daemon.service.mission_ops import MissionController
from daemon.service.planning_ops import PlanningController
from daemon.service.state import MissionState
from daemon.wire.commands import (
    DropCommand,
    PlanCommand,
    ReasonCommand,
    ResumeCommand,
    StartCommand,
)

S = MissionState
#: what a daemon that is shutting down still accepts
WHILE_STOPPING = ("land", "abort")


class CommandHandler:
    """Carries out validated commands (see the module docstring); ``stopping()`` says whether
    the daemon is shutting down."""

    def __init__(self, ctx: MissionContext, planning: PlanningController,
                 missions: MissionController, stopping: Callable[[], bool]) -> None:
        self.ctx = ctx
        self.planning = planning
        self.missions = missions
        self._stopping = stopping

    async def apply(self, verb: str, cmd: Any = None) -> dict[str, Any]:
        """Carry out a validated command; raises ``CommandRejected`` with nothing changed."""
        sm = self.ctx.sm
        sm.check(verb)
        if self._stopping() and verb not in WHILE_STOPPING:
            raise CommandRejected(verb, "the daemon is shutting down (only land and abort are "
                                  "accepted)", sm.state.value)
        if verb == "plan" and isinstance(cmd, PlanCommand):
            return self.planning.plan(cmd)
        if verb == "start":
            return await self.missions.start(cmd if isinstance(cmd, StartCommand) else None)
        if verb == "abort" and sm.state is S.PLANNING:
            return self.planning.cancel()
        if verb == "drop" and isinstance(cmd, DropCommand):
            from daemon.service.replan_ops import drop_command

            return drop_command(self.ctx.mission, cmd.vehicle,
                                f"operator: {cmd.reason or 'drop'}", sm.state.value)
        if verb == "resume" and isinstance(cmd, ResumeCommand):
            self.missions.check_resume(cmd)
        if verb == "next_sortie":  # only in SWAP (checked above): the resume that flies it
            verb = "resume"
        reason = cmd.reason if isinstance(cmd, ReasonCommand) and cmd.reason else verb
        await self.missions.command(verb, f"operator: {reason}")
        return {}


__all__ = ["WHILE_STOPPING", "CommandHandler"]
