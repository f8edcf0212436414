"""Authentication, TLS and the access-control list, with real certificates and sessions
(tests/security_helpers.py). ACL denials are silent: a viewer's command gets zero replies. That
no session but the daemon's speaks for the fleet: tests/test_daemon_spoofing.py.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest
import zenoh
from daemon_helpers import free_tcp_port
from daemon_waits import DAEMON_UP_GUARD_S, PLAN_GUARD_S
from process_helpers import REPO, running_daemon
from security_helpers import (
    OP_PW,
    VIEW_PW,
    client,
    make_certs,
    needs_openssl,
    secure_config,
    wait_secure_daemon,
)

from daemon.config import ReconfleetConfig
from daemon.ground import NO_REPLY, DaemonClient, DaemonUnreachable
from daemon.service import acl_rules, read_usernames

pytestmark = [pytest.mark.timeout(600), needs_openssl]


@pytest.fixture
def certs(tmp_path: Path) -> Path:
    return make_certs(tmp_path)


def test_viewer_watches_operator_commands_wrong_password_fails(tmp_path: Path,
                                                               certs: Path) -> None:
    zport = free_tcp_port()
    cfg = secure_config(tmp_path, certs, zport)
    with running_daemon(cfg, tmp_path / "daemon.log") as d:
        wait_secure_daemon(zport, certs, d)
        op = client(zport, certs, "operator", OP_PW).open()
        try:
            with client(zport, certs, "viewer", VIEW_PW) as viewer:
                seen: list[dict] = []
                planned, idle = threading.Event(), threading.Event()

                def on_status(st: dict) -> None:
                    seen.append(st)
                    if st.get("state") == "PLANNED":
                        planned.set()
                    if st.get("state") == "IDLE":
                        idle.set()
                viewer.subscribe_status(on_status)
                # the daemon listens before its first status (STARTING): wait for IDLE
                assert idle.wait(DAEMON_UP_GUARD_S), seen[-1:]
                st = viewer.status()
                assert st is not None and st["state"] == "IDLE"
                assert viewer.daemon_alive()
                # a viewer cannot command: zero replies, nothing changes
                for verb, payload in (("start", {}), ("plan", {}), ("abort", {})):
                    r = viewer.command(verb, payload, timeout_s=1.5)
                    assert not r.replied and not r.ok and r.error == NO_REPLY, r
                assert viewer.status()["state"] == "IDLE"
                assert op.status()["state"] == "IDLE"
                # the operator can
                r = op.command("plan", {"params": {"search": {"max_rounds": 1}}})
                assert r.ok and r.state == "PLANNING", r
                assert planned.wait(PLAN_GUARD_S), seen[-1:]  # the viewer sees the plan end
                assert viewer.status()["state"] == "PLANNED"
                assert viewer.plan() is not None  # viewers may read the plan
                r = viewer.command("start", timeout_s=1.5)
                assert not r.replied
                assert viewer.status()["state"] == "PLANNED"
                assert seen, "viewer got no status samples"
            # wrong password, unknown user, no credentials, no TLS: cannot connect
            for user, pw in (("operator", "wrong"), ("mallory", OP_PW), (None, None)):
                with pytest.raises(DaemonUnreachable):
                    client(zport, certs, user, pw).open()
            with pytest.raises(DaemonUnreachable):
                DaemonClient("test", [f"tcp/127.0.0.1:{zport}"], mode="client",
                             user="operator", password=OP_PW).open()
            # the certificate's SAN covers localhost too
            with client(zport, certs, "operator", OP_PW, host="localhost") as op2:
                assert op2.status() is not None
            status_text = json.dumps(op.status())
        finally:
            op.close()
    log = (tmp_path / "daemon.log").read_text()
    for secret in (OP_PW, VIEW_PW):
        assert secret not in log and secret not in status_text
    mission_files = "".join(p.read_text() for p in (tmp_path / "missions").rglob("*.json"))
    assert OP_PW not in mission_files


def test_acl_and_users_file(tmp_path: Path) -> None:
    users = tmp_path / "u.txt"
    users.write_text("a:1\n\nb:2\n")
    assert read_usernames(users) == ["a", "b"]
    users.write_text("# comment\na:1\n")
    with pytest.raises(Exception, match="comments"):
        read_usernames(users)
    users.write_text("nocolon\n")
    with pytest.raises(Exception, match="line 1"):
        read_usernames(users)
    users.write_text("a:1\nb:2\n")
    cfg = ReconfleetConfig.model_validate({"fleet_id": "f1", "zenoh": {"security": {
        "users_file": str(users), "operators": ["a"], "viewers": ["b"]}}})
    assert cfg.zenoh.security is not None
    acl = acl_rules("f1", cfg.zenoh.security)
    assert acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    cmd_rules = [r for r in rules.values() if "reconfleet/f1/cmd/**" in r["key_exprs"]]
    assert {r["id"] for r in cmd_rules} == {"command-query", "command-reply"}
    viewer_policy = next(p for p in acl["policies"] if p["subjects"] == ["viewers"])
    assert not {r["id"] for r in cmd_rules} & set(viewer_policy["rules"])
    # receive-only: nothing that speaks for the fleet is allowed in from anyone
    for r in rules.values():
        assert r["permission"] == "allow"
        if "ingress" in r["flows"]:
            assert not {"put", "delete", "liveliness_token", "declare_queryable",
                        "reply"} & set(r["messages"]), r
    # the documented deploy file carries the same ACL as the generated one (zenoh parses both)
    users.write_text("operator:1\nviewer:2\n")
    sec = ReconfleetConfig.model_validate({"zenoh": {"security": {
        "users_file": str(users), "operators": ["operator"], "viewers": ["viewer"]}}})
    assert sec.zenoh.security is not None
    generated = zenoh.Config()
    generated.insert_json5("access_control", json.dumps(acl_rules("default", sec.zenoh.security)))
    deploy = zenoh.Config.from_file(str(REPO / "deploy" / "zenoh-daemon-secure.json5"))
    assert json.loads(deploy.get_json("access_control")) == \
        json.loads(generated.get_json("access_control"))
    with pytest.raises(Exception, match="both operator and viewer"):
        ReconfleetConfig.model_validate({"zenoh": {"security": {
            "users_file": "x", "operators": ["a"], "viewers": ["a"]}}})
    with pytest.raises(Exception, match="not tls"):
        ReconfleetConfig.model_validate({"zenoh": {"security": {
            "users_file": "x", "operators": ["a"], "tls": {"root_ca_certificate": "ca.pem"}}}})
    with pytest.raises(Exception, match="loopback"):
        ReconfleetConfig.model_validate({"zenoh": {"listen": ["tcp/0.0.0.0:7447"]}})
    ok = ReconfleetConfig.model_validate({"zenoh": {"listen": ["tcp/0.0.0.0:7447"],
                                                    "allow_remote": True}})
    assert ok.zenoh.allow_remote


def test_session_config_file_then_overrides(tmp_path: Path) -> None:
    from daemon.config import ZenohConfig
    from daemon.wire import session_config

    f = tmp_path / "z.json5"
    f.write_text('{ mode: "client", timestamping: { enabled: true },\n'
                 '  scouting: { multicast: { enabled: true } } }\n')
    conf = session_config(ZenohConfig(config_file=str(f), listen=["tcp/127.0.0.1:17999"]))
    assert json.loads(conf.get_json("mode")) == "peer"  # ours win
    assert json.loads(conf.get_json("timestamping/enabled")) is True  # the file's stay
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False  # always off
    assert json.loads(conf.get_json("scouting/gossip/enabled")) is False
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:17999"]
    assert json.loads(conf.get_json("transport/link/tx/lease")) == 2000
