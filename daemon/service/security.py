"""Authentication, TLS and access control for the daemon's zenoh session.

With ``zenoh.security`` configured, the daemon's session (the listening side):

- authenticates every link with user/password (zenoh ``transport/auth/usrpwd`` with the
  ``users_file`` dictionary, ``user:password`` a line); a wrong password cannot connect (in client
  mode opening fails; a peer-mode session would open with zero peers, so clients use client mode);
- optionally runs the links over TLS (``tls/...`` endpoints, certificates from
  ``deploy/make-certs.sh``, SAN 127.0.0.1 and localhost), mutual TLS if ``tls.mutual``;
- enforces an access-control list, default deny (``acl_rules``): viewers and operators are
  receive-only on the fleet's keys: they may subscribe to everything under
  ``reconfleet/<fleet_id>/``, watch and query liveliness, and query ``status`` and ``plan``;
  only operators may also query ``cmd/**``. No remote may put, delete, declare a liveliness token
  or a queryable, or reply, on the fleet's keys: only the daemon's own session speaks for the
  fleet. Denials are silent in zenoh: a denied query gets zero replies (the client reports "no
  reply (daemon absent or not authorised)"), a denied put or token is dropped by the daemon and
  never forwarded to anyone.

Secrets (passwords) are never logged: ``SecretStr`` in the config, redacted in snapshots.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from daemon.config import SecurityConfig
from daemon.errors import ConfigError

log = logging.getLogger(__name__)


def read_usernames(users_file: str | Path) -> list[str]:
    """Usernames in a zenoh usrpwd dictionary file (passwords are not returned).

    The format zenoh accepts: ``user:password`` lines, blank lines allowed, no comments.
    """
    p = Path(users_file)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except OSError as err:
        raise ConfigError(str(p), f"cannot read the users file ({err.strerror})") from err
    names = []
    for i, line in enumerate(lines, 1):
        line = line.strip()
        if not line:
            continue
        if line.startswith("#"):  # zenoh rejects the whole file then: say so first
            raise ConfigError(str(p), f"line {i}: comments are not allowed in a zenoh users file")
        user, sep, pw = line.partition(":")
        if not sep or not user or not pw:
            raise ConfigError(str(p), f"line {i} is not user:password")
        names.append(user)
    return names


def acl_rules(fleet_id: str, cfg: SecurityConfig) -> dict[str, Any]:
    """The zenoh ``access_control`` section for the daemon's session (default deny).

    The daemon's session is the listening side: every rule applies to a remote session (an
    operator or a viewer) on its link. ``ingress`` is what a remote sends to the daemon,
    ``egress`` what the daemon forwards to it. Nobody but the daemon may speak for the fleet:
    no remote may put, delete, declare a liveliness token, declare a queryable or send a reply
    on the fleet's keys (default deny: those are simply not allowed on ingress). The daemon's
    own puts, deletes and tokens go out on egress; as nothing comes in, nothing a remote sent
    is ever forwarded to another one.

    - everyone (``receive``): ingress ``declare_subscriber``, ``declare_liveliness_subscriber``,
      ``liveliness_query`` on ``root/**``; egress ``put``, ``delete``, ``liveliness_token``;
    - everyone (``read-queries``): ingress ``query``, egress ``reply`` on ``status`` and ``plan``;
    - operators only (``commands``): ingress ``query``, egress ``reply`` on ``cmd/**``.
    """
    root = f"reconfleet/{fleet_id}"
    read_keys = [f"{root}/status", f"{root}/plan"]
    rules = [
        {"id": "receive-declare", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
         "key_exprs": [f"{root}/**"]},
        {"id": "receive-data", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "delete", "liveliness_token"], "key_exprs": [f"{root}/**"]},
        {"id": "read-query", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": read_keys},
        {"id": "read-reply", "permission": "allow", "flows": ["egress"],
         "messages": ["reply"], "key_exprs": read_keys},
        {"id": "command-query", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": [f"{root}/cmd/**"]},
        {"id": "command-reply", "permission": "allow", "flows": ["egress"],
         "messages": ["reply"], "key_exprs": [f"{root}/cmd/**"]},
    ]
    watch = ["receive-declare", "receive-data", "read-query", "read-reply"]
    subjects = [{"id": "operators", "usernames": list(cfg.operators)}]
    policies = [{"rules": [*watch, "command-query", "command-reply"],
                 "subjects": ["operators"]}]
    if cfg.viewers:
        subjects.append({"id": "viewers", "usernames": list(cfg.viewers)})
        policies.append({"rules": watch, "subjects": ["viewers"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def daemon_security_entries(fleet_id: str, cfg: SecurityConfig) -> dict[str, Any]:
    """zenoh config entries (path -> JSON value) for the daemon's listening session."""
    users = read_usernames(cfg.users_file)
    missing = [u for u in (*cfg.operators, *cfg.viewers) if u not in users]
    if missing:
        raise ConfigError(cfg.users_file, f"users named in the config but not in the file: "
                          f"{sorted(missing)}")
    usrpwd: dict[str, Any] = {"dictionary_file": str(Path(cfg.users_file))}
    if cfg.user and cfg.password is not None:
        usrpwd["user"] = cfg.user
        usrpwd["password"] = cfg.password.get_secret_value()
    entries: dict[str, Any] = {
        "transport/auth/usrpwd": usrpwd,
        "access_control": acl_rules(fleet_id, cfg),
    }
    if cfg.tls is not None:
        entries["transport/link/tls"] = tls_entries(
            cfg.tls.root_ca_certificate, cfg.tls.certificate, cfg.tls.private_key,
            listening=True, mutual=cfg.tls.mutual)
    log.info("zenoh security: usrpwd auth, ACL (%d operators, %d viewers), TLS %s",
             len(cfg.operators), len(cfg.viewers), "on" if cfg.tls else "off")
    return entries


def tls_entries(root_ca: str, certificate: str | None, private_key: str | None,
                listening: bool, mutual: bool = False) -> dict[str, Any]:
    """The ``transport/link/tls`` object. Files are checked so errors name them."""
    for path in (root_ca, certificate, private_key):
        if path is not None and not Path(path).is_file():
            raise ConfigError(path, "TLS file not found")
    tls: dict[str, Any] = {"root_ca_certificate": root_ca}
    if listening:
        if certificate is None or private_key is None:
            raise ConfigError(root_ca, "a TLS listener needs certificate and private_key")
        tls["listen_certificate"] = certificate
        tls["listen_private_key"] = private_key
        if mutual:
            tls["enable_mtls"] = True
    elif certificate and private_key:
        tls["connect_certificate"] = certificate
        tls["connect_private_key"] = private_key
        tls["enable_mtls"] = True
    return tls


def client_auth_entries(user: str | None, password: str | None, root_ca: str | None = None,
                        certificate: str | None = None,
                        private_key: str | None = None) -> dict[str, Any]:
    """zenoh config entries for a ground-station client (credentials and TLS)."""
    entries: dict[str, Any] = {}
    if user is not None:
        if password is None:
            raise ConfigError("client", "a username needs a password")
        entries["transport/auth/usrpwd"] = {"user": user, "password": password}
    if root_ca is not None:
        entries["transport/link/tls"] = tls_entries(root_ca, certificate, private_key,
                                                    listening=False)
    return entries
