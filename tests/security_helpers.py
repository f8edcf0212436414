"""The secured daemon of the security tests: certificates, its config (TLS, users, the
access-control list), client sessions and the waits until it listens.

Certificates come from deploy/make-certs.sh (openssl). Clients use zenoh CLIENT mode: there a
wrong password makes opening the session fail (in peer mode it would open silently with zero
peers).
"""

from __future__ import annotations

import shutil
import subprocess
import threading
from pathlib import Path

import pytest
from daemon_helpers import daemon_config, free_udp_base
from daemon_waits import queryable_matched, wait_event_or_exit
from process_helpers import REPO, DaemonProcess

from daemon.ground import DaemonClient

OP_PW = "op-Secret-81"
VIEW_PW = "view-Secret-27"
#: the security tests need openssl (deploy/make-certs.sh)
needs_openssl = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")


def make_certs(tmp_path: Path) -> Path:
    """A CA and the daemon's, an operator's and a viewer's certificates, in ``tmp_path/certs``."""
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


def wait_matched(c: DaemonClient, d: DaemonProcess) -> DaemonClient:
    """``c`` (open in peer mode, which opens without the daemon) once its session reaches the
    daemon's status queryable: zenoh's matching status (``queryable_matched``)."""
    with queryable_matched(c.session, c.keys.status) as matched:
        wait_event_or_exit(matched, d, "match of the daemon's status queryable")
    return c


def wait_secure_daemon(zport: int, certs: Path, d: DaemonProcess) -> None:
    """Return once the daemon with the ACL (``secure_config``) listens, so that client-mode
    sessions open at once. Client mode cannot open before, and the ACL declares no queryable
    outwards (egress ``declare_queryable`` is not allowed), so no querier of ours ever matches
    the daemon's: a peer-mode operator session (it opens without the daemon) waits for the
    daemon's liveliness token instead, which the ACL lets out."""
    probe = DaemonClient("test", [f"tls/127.0.0.1:{zport}"], user="operator", password=OP_PW,
                         root_ca=str(certs / "ca.pem")).open()
    try:
        up = threading.Event()
        probe.watch_liveliness(lambda key, alive: up.set() if alive and key.endswith(
            "/alive/daemon") else None)
        wait_event_or_exit(up, d, "liveliness token of the daemon")
    finally:
        probe.close()
