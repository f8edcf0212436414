"""``reconfleet demo``: the whole system on one machine, with nothing but the package installed.

What it does, in order (everything on loopback, free ports picked at start):

1. builds the demo scene (``planner.scene.builtin``) and writes its mesh to
``<out>/demo-scene.ply``;
2. writes ``<out>/demo-config.yaml``: fleet id ``demo``, N simulated vehicles at the scene's
   default launch points (``udpin://127.0.0.1:<base+i>``), the daemon's zenoh session listening
   on ``tcp/127.0.0.1:<free port>``, missions under ``<out>/missions``, and planner settings that
   keep the mission short (``DEMO_PLANNER``: at most ``mission_time_budget_s`` of flight; with
   ``--quick`` one search per vehicle and its return, about 30 s of flight (``QUICK_PLANNER``),
   with the simulator's quick timing profile);
3. starts ``reconfleet daemon -c <out>/demo-config.yaml`` as a subprocess in its own process
   group (log in ``<out>/daemon.log``; on Linux it also gets SIGTERM if the demo itself dies);
4. starts the simulated PX4-compatible vehicles (``fleet.sim.SimFleet``, threads of this
   process, so they keep flying while the daemon lands them after a Ctrl-C);
5. acts as a ground station over zenoh (``daemon.ground.client.DaemonClient``): ``cmd/plan`` (the
daemon
   plans in its worker process), then ``cmd/start``; shows the ``watch`` view (or plain lines
   with ``--no-live``) until the mission ends;
6. builds the report (``daemon.reports.report.build_report``) unless the daemon already wrote it,
and
   prints the mission directory, the summary figures and the report paths;
7. stops the daemon (SIGTERM), the vehicles and the client.

Ctrl-C or SIGTERM at any point: the daemon gets SIGTERM (pause, hold, land the fleet, exit: see
daemon.service.service) while the view keeps showing the fleet coming down; a second Ctrl-C asks the
daemon to land at once; a third kills the daemon's process group. The vehicles stop after the
daemon has exited. No process the demo started outlives it.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from daemon.cli.file_events import FileEvents
from daemon.cli.processes import DaemonProcess, free_tcp_port, free_udp_base, write_yaml
from daemon.errors import DaemonError

log = logging.getLogger(__name__)

FLEET_ID = "demo"
#: Planner settings of the demo config (merged over PlannerParams defaults): planning takes
#: seconds and the flight two to three minutes. Short on purpose (work budgets: the same plan on
#: any machine), so the plan is marked incomplete and the demo starts it with an explicit
#: accept_incomplete.
DEMO_PLANNER: dict[str, Any] = {"search": {"mission_time_budget_s": 100.0, "max_rounds": 4}}
#: --quick: one search per vehicle and its return, about 30 s of flight (10 photos) instead of
#: the one-round plan's 114 s. One round alone is not short: its allocation gives uav1 two
#: tasks, and every search (the return leg's too: planner.mission.legs.return_home) flies on
#: until it has ``min_views_per_task`` (3) viewpoints within d_end of its goal, so the return
#: legs toured the scene (50-80 s each) and a mission-time budget of 30-45 s, which is checked
#: only before each outbound search, cut nothing. Here the budget (5 s) stops each vehicle
#: after its first search, and one viewpoint ends a search, the return's included.
QUICK_PLANNER: dict[str, Any] = {"search": {"max_rounds": 1, "mission_time_budget_s": 5.0,
                                            "min_views_per_task": 1}}
DAEMON_START_TIMEOUT_S = 60.0
PLAN_TIMEOUT_S = 180.0
FLIGHT_TIMEOUT_S = 600.0
SHUTDOWN_TIMEOUT_S = 180.0
PAUSE_RESUME_S = 15.0
SUMMARY_WAIT_S = 30.0  # after the final state: the daemon's summary.json
REPORT_WAIT_S = 60.0  # then its report (report.html last); else the demo builds it


class DemoError(DaemonError):
    """The demo could not run; the reason says which step failed."""


@dataclass
class DemoOptions:
    out_dir: str | Path = "reconfleet-demo"
    live: bool = True
    n_uavs: int = 3
    quick: bool = False
    keep_going: bool = False


def demo_config(out: Path, n: int, zenoh_port: int, udp_base: int, launch_enu: Any,
                quick: bool) -> dict[str, Any]:
    """The daemon config of the demo (plain data, written as YAML)."""
    return {
        "fleet_id": FLEET_ID,
        "missions_dir": str(out / "missions"),
        "scene": {"source": "demo"},
        "planner": QUICK_PLANNER if quick else DEMO_PLANNER,
        "fleet": {"vehicles": [
            {"id": f"uav{i + 1}", "url": f"udpin://127.0.0.1:{udp_base + i}",
             "system_id": i + 1, "launch_enu_m": [float(x) for x in launch_enu[i]]}
            for i in range(n)]},
        "zenoh": {"listen": [f"tcp/127.0.0.1:{zenoh_port}"]},
        "daemon": {"signal_hold_s": 1.0, "plan_timeout_s": PLAN_TIMEOUT_S},
    }


class DemoRun:
    """One run of the demo; ``run()`` returns the exit status (see ``run_demo``)."""

    def __init__(self, opts: DemoOptions, console: Any = None) -> None:
        from rich.console import Console

        from daemon.ground.watch import PlainPrinter

        self.opts = opts
        self.out = Path(opts.out_dir).resolve()
        self.console = console or Console()
        self.printer = PlainPrinter(self.console)
        self.daemon: DaemonProcess | None = None
        self.sim: Any = None
        self.client: Any = None
        self.model: Any = None
        self.interrupts = 0
        self.mission_dir: Path | None = None
        self.report: Path | None = None

    def say(self, msg: str, style: str = "bold") -> None:
        from rich.markup import escape

        self.console.print(f"[{style}]demo:[/] {escape(msg)}", highlight=False)

    # ---- lifetime ---------------------------------------------------------------------------
    def run(self) -> int:
        def on_term(_signum: int, _frame: Any) -> None:
            raise KeyboardInterrupt

        old = signal.signal(signal.SIGTERM, on_term)
        try:
            try:
                return self._main()
            except KeyboardInterrupt:
                self.interrupts += 1
                return self._interrupted()
        finally:
            try:
                self._cleanup()
            finally:
                signal.signal(signal.SIGTERM, old)

    def _interrupted(self) -> int:
        d = self.daemon
        if d is None or not d.running:
            self.say("interrupted", "bold red")
            return 130
        self.say("interrupted: the daemon pauses, holds and lands the fleet, then exits "
                 "(Ctrl-C again: land at once; a third time: kill)", "bold red")
        d.terminate()
        deadline = time.monotonic() + SHUTDOWN_TIMEOUT_S
        while d.running and time.monotonic() < deadline:
            try:
                if self.client is not None:
                    self._show(lambda _m: not d.running, deadline - time.monotonic(),
                               transient=False)
                else:
                    d.wait_exit(deadline - time.monotonic())
            except KeyboardInterrupt:
                self.interrupts += 1
                if self.interrupts == 2:
                    self.say("second interrupt: the daemon lands the fleet now", "bold red")
                    d.terminate()
                else:
                    self.say("third interrupt: killing the daemon", "bold red")
                    d.kill_group()
                    break
        if d.running:
            self.say("the daemon did not exit in time: killing it", "bold red")
            d.kill_group()
        else:
            self.say(f"the daemon exited (status {d.proc.returncode if d.proc else '?'})")
        return 130

    def _cleanup(self) -> None:
        if self.client is not None:
            with contextlib.suppress(Exception):
                self.client.close()
            self.client = None
        d = self.daemon
        if d is not None:
            if d.running:
                d.terminate()
                try:
                    assert d.proc is not None
                    d.proc.wait(60)
                except (subprocess.TimeoutExpired, KeyboardInterrupt):
                    d.kill_group()
            d.reap_group()
        if self.sim is not None:
            with contextlib.suppress(Exception):
                self.sim.stop()
            self.sim = None

    # ---- the steps --------------------------------------------------------------------------
    def _show(self, stop: Any, timeout_s: float, transient: bool = False) -> None:
        from daemon.ground.watch import run_watch

        run_watch(self.client, self.model, live=self.opts.live, console=self.console,
                  stop=stop, duration_s=max(0.0, timeout_s), transient=transient,
                  printer=self.printer)

    def _main(self) -> int:
        from daemon.ground.client import DaemonClient
        from daemon.ground.watch import WatchModel, attach
        from fleet.sim import SimFleet, sim_specs_for
        from planner.scene import build_scene, default_launch_points, write_scene_mesh

        n = self.opts.n_uavs
        if not 1 <= n <= 9:
            raise DemoError(f"--uavs must be 1 to 9, got {n}")
        t0 = time.monotonic()
        self.out.mkdir(parents=True, exist_ok=True)
        scene = build_scene("demo")
        mesh_path = write_scene_mesh(scene, self.out / "demo-scene.ply")
        launch = default_launch_points("demo", n)
        zport, udp_base = free_tcp_port(), free_udp_base(n)
        cfg_path = self.out / "demo-config.yaml"
        write_yaml(cfg_path, demo_config(self.out, n, zport, udp_base, launch, self.opts.quick))
        self.say(f"scene 'demo' ({len(scene.mesh.faces)} faces) -> {mesh_path}; config "
                 f"-> {cfg_path}")
        self.daemon = DaemonProcess(cfg_path, self.out / "daemon.log").start()
        from fleet.params import SimParams

        # --quick: the simulator's quick timing profile (1 s boot, 3 m/s climb, 1.5 m/s
        # landing: fleet.sim.profiles), what the end-to-end tests fly
        timing = "quick" if self.opts.quick else "px4_sih"
        self.sim = SimFleet(sim_specs_for(launch, scene.origin), base_port=udp_base,
                            params=SimParams(timing_profile=timing))
        self.sim.start()
        endpoint = f"tcp/127.0.0.1:{zport}"
        self.say(f"{n} simulated vehicles on udp 127.0.0.1:{udp_base}..{udp_base + n - 1}; "
                 f"daemon pid {self.daemon.proc.pid if self.daemon.proc else '?'} on {endpoint} "
                 f"(log {self.daemon.log_path})")
        self.client = DaemonClient(FLEET_ID, connect=[endpoint]).open()
        self.model = WatchModel(FLEET_ID, endpoint=endpoint)
        attach(self.client, self.model)
        d = self.daemon
        if not self.model.wait_for(lambda m: (m.daemon_alive and m.status is not None)
                                   or not d.running, DAEMON_START_TIMEOUT_S) or not d.running:
            raise DemoError(f"the daemon did not come up; its log ends:\n{d.tail()}")
        self.say(f"daemon up after {time.monotonic() - t0:.1f} s; planning (cmd/plan)")
        # no separation override: the planner keeps d_safe plus more than the flight monitor's
        # pause margin (SafetyParams.planned_separation_m), so the fleet flies without pauses
        self._command("plan", {"scene": "demo", "n_uavs": n})
        self._show(lambda m: m.state in ("PLANNED", "FAILED") or not d.running,
                   PLAN_TIMEOUT_S, transient=self.opts.live)
        st = self.model.copy()["status"] or {}
        if st.get("state") != "PLANNED":
            raise DemoError(f"planning did not finish: state {st.get('state')}, "
                            f"{st.get('last_error') or st.get('reason')}")
        plan = st.get("plan") or {}
        self.say(f"plan ready: {sum((plan.get('captures_planned') or {}).values())} captures, "
                 f"{plan.get('duration_s', 0):.0f} s of flight; starting (cmd/start)")
        self._command("start", {"accept_incomplete": True})  # short by design (see above)
        done = self._fly(d)
        if not done and d.running:
            self.say(f"the mission is not done after {FLIGHT_TIMEOUT_S:.0f} s: cmd/return",
                     "bold red")
            self.client.command("return", {"reason": "demo: flight timeout"}, timeout_s=10.0)
            self._show(self._ended, SHUTDOWN_TIMEOUT_S)
        if not d.running:
            raise DemoError(f"the daemon exited during the mission; its log ends:\n{d.tail()}")
        st = self.model.copy()["status"] or {}
        status = self._finish(st, time.monotonic() - t0)
        if self.opts.keep_going:
            self.say("--keep: the daemon and vehicles keep running; Ctrl-C stops")
            self._show(lambda _m: not d.running, 1e9)
        return status

    def _ended(self, m: Any) -> bool:
        st = m.status or {}
        return (st.get("state") in ("LANDED", "ABORTED", "FAILED") and bool(st.get("mission_id"))
                ) or self.daemon is None or not self.daemon.running

    def _fly(self, d: DaemonProcess) -> bool:
        """Show the flight until it ends; acts like an operator when the fleet stays paused
        (a separation or fence pause waits for an operator): resume after PAUSE_RESUME_S, up to
        three times, then cmd/return. Returns whether the mission ended."""
        sup: dict[str, Any] = {"paused_since": None, "last": 0.0, "resumes": 0, "returned": False}

        def stop(m: Any) -> bool:
            if self._ended(m):
                return True
            st = m.status or {}
            now = time.monotonic()
            if st.get("state") != "PAUSED":
                sup["paused_since"] = None
                return False
            if sup["paused_since"] is None:
                sup["paused_since"] = now
            if now - sup["paused_since"] < PAUSE_RESUME_S or now - sup["last"] < PAUSE_RESUME_S:
                return False
            sup["last"] = now
            if sup["resumes"] < 3:
                sup["resumes"] += 1
                # answers the pause it watched (a newer one refuses this resume)
                pid = st.get("pause_id")
                r = self.client.resume(pid if isinstance(pid, int) else None, "demo operator",
                                       timeout_s=10.0)
                self.say(f"the fleet stayed paused ({st.get('reason')}): cmd/resume -> "
                         f"{'ok' if r.ok else r.error}", "yellow")
            elif not sup["returned"]:
                sup["returned"] = True
                r = self.client.command("return", {"reason": "demo operator"}, timeout_s=10.0)
                self.say(f"still paused: cmd/return -> {'ok' if r.ok else r.error}", "yellow")
            return False

        self._show(stop, FLIGHT_TIMEOUT_S)
        return self._ended(self.model)

    def _command(self, verb: str, body: dict[str, Any]) -> None:
        reply = self.client.command(verb, body, timeout_s=10.0)
        if not reply.ok:
            raise DemoError(f"cmd/{verb} failed: {reply.error}")
        self.say(f"cmd/{verb}: ok, {reply.state_before} -> {reply.state}")

    def _finish(self, st: dict[str, Any], elapsed_s: float) -> int:
        from rich.table import Table

        from daemon.reports import (
            REPORT_HTML,
            REPORT_PNG,
            build_report,
            load_mission,
            summary_figures,
        )

        mid = st.get("mission_id")
        self.mission_dir = self.out / "missions" / str(mid)
        md = self.mission_dir
        self.say(f"mission {mid} ended {st.get('state')}"
                 + (f": {st.get('last_error')}" if st.get("last_error") else ""))
        # woken by the daemon's writes below missions/ (inotify), not by looking again
        with FileEvents(self.out / "missions") as wrote:
            if not wrote.wait(lambda: (md / "summary.json").exists(), SUMMARY_WAIT_S):
                self.say(f"no summary.json after {SUMMARY_WAIT_S:.0f} s", "bold red")
            # The daemon writes the report after the final state (report.html last).
            if not wrote.wait(lambda: (md / REPORT_HTML).exists(), REPORT_WAIT_S):
                build_report(md)
        self.report = md / REPORT_PNG
        data = load_mission(md)
        tab = Table(title=f"mission {mid}", show_header=False)
        for k, v in summary_figures(data):
            tab.add_row(k, v)
        self.console.print(tab)
        self.say(f"mission directory {md}")
        self.say(f"report {md / REPORT_PNG} and {md / REPORT_HTML}")
        self.say(f"demo took {elapsed_s:.0f} s")
        s = data.summary or {}
        ok = st.get("state") == "LANDED" and s.get("captures_taken") == s.get("captures_planned")
        return 0 if ok else 1


def run_demo(opts: DemoOptions) -> int:
    """Run the demo (see the module doc). Exit status: 0 when the mission landed with every
    capture taken, 1 when it ended otherwise, 130 when interrupted."""
    return DemoRun(opts).run()
