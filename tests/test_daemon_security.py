"""Authentication, TLS and the access-control list, with real certificates and sessions.

Certificates come from deploy/make-certs.sh (openssl) into tmp_path. Clients use zenoh CLIENT
mode: there a wrong password makes opening the session fail (in peer mode it would open silently
with zero peers). ACL denials are silent: a viewer's command gets zero replies.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from pathlib import Path

import pytest
from daemon_helpers import REPO, daemon_config, free_tcp_port, free_udp_base, running_daemon

from daemon.client import NO_REPLY, DaemonClient, DaemonUnreachable
from daemon.config import ReconfleetConfig
from daemon.security import acl_rules, read_usernames

pytestmark = [pytest.mark.timeout(120),
              pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")]

OP_PW = "op-Secret-81"
VIEW_PW = "view-Secret-27"


@pytest.fixture
def certs(tmp_path: Path) -> Path:
    out = tmp_path / "certs"
    subprocess.run(["bash", str(REPO / "deploy" / "make-certs.sh"), str(out)], check=True,
                   capture_output=True)
    for name in ("ca", "daemon", "operator", "viewer"):
        assert (out / f"{name}.pem").exists()
    return out


def secure_config(tmp_path: Path, certs: Path, zport: int) -> Path:
    users = tmp_path / "users.txt"
    users.write_text(f"operator:{OP_PW}\nviewer:{VIEW_PW}\n")
    users.chmod(0o600)
    return daemon_config(tmp_path, zport, free_udp_base(3), zenoh={
        "listen": [f"tls/127.0.0.1:{zport}"],
        "security": {"users_file": str(users), "operators": ["operator"], "viewers": ["viewer"],
                     "tls": {"root_ca_certificate": str(certs / "ca.pem"),
                             "certificate": str(certs / "daemon.pem"),
                             "private_key": str(certs / "daemon-key.pem")}}})


def client(zport: int, certs: Path, user: str | None, pw: str | None,
           host: str = "127.0.0.1") -> DaemonClient:
    return DaemonClient("test", [f"tls/{host}:{zport}"], mode="client", user=user, password=pw,
                        root_ca=str(certs / "ca.pem"))


def wait_open(c: DaemonClient, timeout_s: float = 20.0) -> DaemonClient:
    end = time.monotonic() + timeout_s
    while True:
        try:
            return c.open()
        except DaemonUnreachable:
            if time.monotonic() > end:
                raise
            time.sleep(0.3)


def test_viewer_watches_operator_commands_wrong_password_fails(tmp_path: Path,
                                                               certs: Path) -> None:
    zport = free_tcp_port()
    cfg = secure_config(tmp_path, certs, zport)
    with running_daemon(cfg, tmp_path / "daemon.log"):
        op = wait_open(client(zport, certs, "operator", OP_PW))
        try:
            with client(zport, certs, "viewer", VIEW_PW) as viewer:
                seen: list[dict] = []
                viewer.subscribe_status(seen.append)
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
                deadline = time.monotonic() + 60
                while viewer.status()["state"] != "PLANNED" and time.monotonic() < deadline:
                    time.sleep(0.2)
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
    cmd_rule = next(r for r in acl["rules"] if r["id"] == "commands")
    assert cmd_rule["key_exprs"] == ["reconfleet/f1/cmd/**"]
    viewer_policy = next(p for p in acl["policies"] if p["subjects"] == ["viewers"])
    assert "commands" not in viewer_policy["rules"]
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
    from daemon.zenoh_iface import session_config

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
