"""The daemon's stop: SIGINT/SIGTERM (or ``request``) while vehicles may fly.

Never exit with vehicles in offboard and a stale stream. ``Shutdown.run`` (after the first stop
request) stops planning, then by state: PREFLIGHT (not armed yet) cancels the flight; RECOVERING
and SWAP bring the fleet down (``return`` / ``land``); TAKEOFF, EXECUTING and PAUSED pause the
mission clock (vehicles hold on their trajectory), wait ``daemon.signal_hold_s`` (or a second
request), then land (``on_signal: land``) or fly the return legs and land (``return``; TAKEOFF
always lands). It then waits until the flight task has ended (the fleet is down), at most
``flight.land_timeout_s`` + ``LAND_GRACE_S`` on the injected clock (then the flight task is
cancelled); a second request during the return legs lands at once. Whatever ended the flight,
a vehicle still in the air with its link up is then landed by the daemon itself, again and
again, until it is down (daemon.service.keep_landing: never given up silently); one without a
link is named and left to PX4's failsafe. The return / land is chosen as the state is after
the hold (an operator's abort or land meanwhile is what is flown); a command that no longer
fits is logged, never raised out of the sequence (``Shutdown._bring_down``). The exit status:
0, or 1 when a vehicle is not confirmed down (no link: left to its failsafe).

The clock is the daemon's (daemon.service.fleet_backend.FleetBackend.time_source): a daemon
driven in virtual time runs this same sequence in virtual time (tests/test_vt_daemon_*.py).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
from collections.abc import Callable

from daemon.config import ReconfleetConfig
from daemon.errors import CommandRejected
from daemon.service.keep_landing import keep_landing
from daemon.service.mission_context import MissionContext, MissionOutput
from daemon.service.mission_ops import MissionController
from daemon.service.planning_ops import PlanningController
from daemon.service.state import MissionState

log = logging.getLogger(__name__)
S = MissionState
SHUTDOWN_POLL_S = 0.5  # how often the wait for the fleet looks at a second stop request
LAND_GRACE_S = 60.0  # beyond flight.land_timeout_s before the daemon gives up on the fleet


class Shutdown:
    """Stop requests and the safe stop sequence (see the module docstring)."""

    def __init__(self, cfg: ReconfleetConfig, ctx: MissionContext, out: MissionOutput,
                 planning: PlanningController, missions: MissionController,
                 now: Callable[[], float]) -> None:
        self.cfg = cfg
        self.ctx = ctx
        self.out = out
        self.planning = planning
        self.missions = missions
        self._now = now
        self.requests = 0
        self.requested = asyncio.Event()
        self._more = asyncio.Event()

    @property
    def stopping(self) -> bool:
        return self.requested.is_set()

    def request(self, signum: int | None = None) -> None:
        """A stop request (a signal, or the API); the second one lands at once."""
        self.requests += 1
        if self.requests == 1:
            log.warning("stop requested (%s)", signal.Signals(signum).name if signum else "api")
        else:
            log.warning("second stop request: landing now")
            self._more.set()
        self.requested.set()

    async def run(self) -> int:
        """The stop sequence; returns the exit status (0, or 1: a vehicle not down)."""
        missions = self.missions
        ft = missions.flight_task
        self.planning.stop()
        if self.ctx.mission is None or ft is None:
            return 0
        if ft.done():  # a flight that ended may have left a vehicle in the air
            return await self._wait_down(ft)
        st = self.ctx.sm.state
        how = self.cfg.daemon.on_signal
        self.out.event("shutdown", f"stop requested in {st.value}: pause, hold, then {how}",
                       level="warning")
        if st is S.PREFLIGHT:
            ft.cancel()  # not armed yet: stop connecting/preflight
        elif st is S.RECOVERING:  # a recovered mission: its vehicles hold; bring them down
            verb = "return" if how == "return" and self.requests < 2 else "land"
            await self._bring_down(verb)
        elif st is S.SWAP:  # between sorties, every vehicle on the ground: end the mission
            await self._bring_down("land")
        elif st in (S.TAKEOFF, S.EXECUTING, S.PAUSED):
            missions.pause_for_shutdown()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._more.wait(), self.cfg.daemon.signal_hold_s)
            verb = "return" if how == "return" and self.requests < 2 and \
                st is not S.TAKEOFF else "land"
            await self._bring_down(verb)
        return await self._wait_down(ft)

    async def _bring_down(self, verb: str) -> None:
        """``verb`` (return / land) to the flight, as things are NOW: during the hold an
        operator's abort / land (accepted while stopping) or the fleet itself may have moved
        the state on, so a command that no longer fits is never raised out of the stop
        sequence (that cancelled the flight task: vehicles left in Hold in the air). Already
        RETURNING: a ``return`` is what is flown; in SWAP (every vehicle down) it is ``land``;
        a refused ``return`` falls back to ``land``; a flight that ended needs nothing."""
        st = self.ctx.sm.state
        if not self.missions.flight_running() or (st is S.RETURNING and verb == "return"):
            return
        for v in dict.fromkeys((verb if st is not S.SWAP else "land", "land")):
            try:
                await self.missions.command(v, "daemon stopping")
                return
            except CommandRejected as err:
                log.warning("stop sequence: %s refused in %s: %s", v, st.value, err)
        self.out.event("shutdown", f"{verb} refused in {st.value}: waiting for the fleet",
                       level="warning")

    async def land_now(self, reason: str) -> int:
        """The failure path's stop (daemon.service.failure): no hold, land at once, then the
        same wait as ``run``; the exit status as ``run``'s."""
        ft = self.missions.flight_task
        if self.ctx.mission is None or ft is None:
            return 0
        if ft.done():
            return await self._wait_down(ft)
        self.out.event("shutdown", f"{reason}: landing every vehicle now", level="error")
        if self.ctx.sm.state is S.PREFLIGHT:
            ft.cancel()  # not armed yet
        else:
            await self._bring_down("land")
        return await self._wait_down(ft)

    async def _wait_down(self, ft: asyncio.Task[None]) -> int:
        """Until the flight task ended (at most ``land_timeout_s`` + ``LAND_GRACE_S``; then it
        is cancelled: its vehicles hold), then every vehicle still in the air with a link is
        landed by the daemon itself (daemon.service.keep_landing). 1 when a vehicle is not
        confirmed down (no link: left to PX4's failsafe)."""
        limit = self.cfg.flight.land_timeout_s + LAND_GRACE_S
        t0 = self._now()
        landed_now = False
        while not ft.done() and self._now() - t0 < limit:
            if self.requests >= 2 and not landed_now and self.ctx.sm.state is S.RETURNING:
                landed_now = True
                with contextlib.suppress(CommandRejected):
                    await self.missions.command("land", "second stop request")
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(asyncio.shield(ft), SHUTDOWN_POLL_S)
        if not ft.done():
            log.error("fleet not down %.0f s after the stop request: the daemon lands each "
                      "vehicle itself", limit)
            self.out.event("shutdown", f"fleet not down {limit:.0f} s after the stop request: "
                           "the flight is stopped, the daemon lands each vehicle itself",
                           level="error")
            ft.cancel()
            await asyncio.gather(ft, return_exceptions=True)
        stuck = await keep_landing(self.ctx, self.out, self.cfg.flight.land_retry_s,
                                   self._now)
        if stuck:
            log.error("exiting with vehicles not down: %s", stuck)
            return 1
        return 0


__all__ = ["LAND_GRACE_S", "SHUTDOWN_POLL_S", "Shutdown"]
