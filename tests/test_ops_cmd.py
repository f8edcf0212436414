"""``reconfleet cmd``: replies printed, exit status 0 / 1 (refused) / 3 (no reply), the
confirmation of abort and land. Against a real daemon (subprocess) over zenoh on loopback."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from ops_helpers import PY, REPO, child_env, write_config

from daemon.cli.processes import DaemonProcess, free_tcp_port, free_udp_base


@pytest.fixture(scope="module")
def daemon(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, int]]:
    from daemon.ground import DaemonClient, StatusTracker

    tmp = tmp_path_factory.mktemp("cmd")
    zport = free_tcp_port()
    cfg = write_config(tmp, zport, free_udp_base(2), 2)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PYTHONPATH", child_env()["PYTHONPATH"])
        d = DaemonProcess(cfg, tmp / "daemon.log").start()
    try:
        with DaemonClient("ops", connect=[f"tcp/127.0.0.1:{zport}"]) as c:
            assert StatusTracker(c).start().wait_for(lambda t: t.latest is not None, 60), \
                d.tail()  # its first status published
        yield cfg, zport
    finally:
        d.terminate()
        d.wait_exit(60)  # woken by its exit (a pidfd)
        d.reap_group()


def _cmd(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([PY, "-m", "daemon.cli", "cmd", *args], capture_output=True,
                          text=True, cwd=REPO, env=child_env(), timeout=60, input=stdin)


def test_refused_command_prints_the_reason_and_exits_1(daemon: tuple[Path, int]) -> None:
    cfg, _ = daemon
    r = _cmd("start", "-c", str(cfg))
    assert r.returncode == 1, r.stdout + r.stderr
    assert "start: refused:" in r.stderr and "IDLE" in r.stderr


def test_resume_names_the_pause_it_answers(daemon: tuple[Path, int]) -> None:
    cfg, _ = daemon
    r = _cmd("resume", "-c", str(cfg), "--json")
    assert "resume: answering pause 0" in r.stderr, r.stderr  # the status's pause_id
    reply = json.loads(r.stdout)
    assert r.returncode == 1 and "can only resume" in reply["error"], reply
    r = _cmd("resume", "-c", str(cfg), "--pause-id", "7", "--ttl", "2")
    assert r.returncode == 1 and "answering pause" not in r.stderr, r.stderr


def test_plan_ok_then_json_reply(daemon: tuple[Path, int]) -> None:
    cfg, zport = daemon
    bad = _cmd("plan", "-c", str(cfg), "--json", "--params", '{"search": {"max_rounds": 0}}')
    assert bad.returncode == 1
    reply = json.loads(bad.stdout)
    assert reply["ok"] is False and "max_rounds" in reply["error"]
    assert reply["state"] == reply["state_before"] == "IDLE"  # nothing changed
    r = _cmd("plan", "--connect", f"tcp/127.0.0.1:{zport}", "--fleet-id", "ops", "--uavs", "2",
             "--seed", "3")
    assert r.returncode == 0, r.stderr
    assert "plan: ok, state IDLE -> PLANNING" in r.stdout


def test_abort_and_land_need_confirmation(daemon: tuple[Path, int]) -> None:
    cfg, _ = daemon
    for verb in ("abort", "land"):
        r = _cmd(verb, "-c", str(cfg), stdin="")  # not a terminal: refuses without --yes
        assert r.returncode == 2
        assert "needs confirmation" in r.stderr and "not sent" in r.stderr
    r = _cmd("land", "-c", str(cfg), "--yes")
    assert r.returncode == 1  # sent, and refused: nothing is flying
    assert "land: refused" in r.stderr


def test_drop_names_its_vehicle_and_needs_confirmation(daemon: tuple[Path, int]) -> None:
    cfg, _ = daemon
    r = _cmd("drop", "-c", str(cfg), "--yes")
    assert r.returncode == 2 and "drop needs --vehicle" in r.stderr
    r = _cmd("drop", "-c", str(cfg), "--vehicle", "uav2", stdin="")
    assert r.returncode == 2 and "needs confirmation" in r.stderr
    r = _cmd("drop", "-c", str(cfg), "--vehicle", "uav2", "--yes")
    assert r.returncode == 1 and "drop: refused" in r.stderr  # sent; nothing is flying


def test_no_daemon_is_no_reply_exit_3(tmp_path: Path) -> None:
    port = free_tcp_port()
    r = _cmd("pause", "--connect", f"tcp/127.0.0.1:{port}", "--timeout", "2")
    assert r.returncode == 3
    assert "no reply" in r.stderr and f"127.0.0.1:{port}" in r.stderr
