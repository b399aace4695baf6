"""Who may control the axis through the web view: the token file, and the listen address.

Read-only is the default. ``aicd web --token-file PATH`` turns control on: the file holds
one secret (at least ``MIN_TOKEN_CHARS`` characters, whitespace stripped), and a request
that changes anything must carry it as ``Authorization: Bearer <token>`` (compared in
constant time). The file must not be readable or writable by "other" (mode & 0o007 == 0):
whoever can read it is meant to be exactly whoever may use the daemon's socket, so it
belongs to the socket's group (``chgrp aicd``, ``chmod 0640``); a group other than the
socket's is logged as a warning. A bearer header is never sent by a browser on its own,
so another site cannot make a visitor's browser post a move (no CSRF).

Listening: loopback addresses only, unless ``--allow-remote`` is given (then a warning).
"""

from __future__ import annotations

import hmac
import ipaddress
import os
import stat
from dataclasses import dataclass
from pathlib import Path

MIN_TOKEN_CHARS = 16


class AccessError(Exception):
    """The token file or the listen address is not acceptable (the message says why)."""


@dataclass(frozen=True)
class Access:
    token: str | None
    token_file: str | None = None
    group_warning: str | None = None

    @property
    def mode(self) -> str:
        return "control" if self.token is not None else "read-only"

    def authorized(self, header: str | None) -> bool:
        if self.token is None or header is None:
            return False
        scheme, _, given = header.partition(" ")
        if scheme.lower() != "bearer":
            return False
        return hmac.compare_digest(given.strip().encode(), self.token.encode())


def load_access(token_file: str | None, socket_path: str) -> Access:
    if token_file is None:
        return Access(None)
    path = Path(token_file)
    try:
        st = path.stat()
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise AccessError(f"--token-file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise AccessError(f"--token-file {path}: not UTF-8 text") from None
    if not stat.S_ISREG(st.st_mode):
        raise AccessError(f"--token-file {path}: not a regular file")
    if st.st_mode & 0o007:
        raise AccessError(
            f"--token-file {path}: mode {stat.S_IMODE(st.st_mode):04o} lets any user read it; "
            "expected no access for others (chgrp <socket group> and chmod 0640)"
        )
    token = text.strip()
    if len(token) < MIN_TOKEN_CHARS or any(c.isspace() for c in token):
        raise AccessError(
            f"--token-file {path}: expected one token of at least {MIN_TOKEN_CHARS} "
            f"characters without spaces, got {len(token)} characters"
        )
    warning = None
    try:
        sock_gid = os.stat(socket_path).st_gid
        if sock_gid != st.st_gid:
            warning = (
                f"token file {path} has group {st.st_gid}, the socket {socket_path} group "
                f"{sock_gid}: who can read the token is not who can use the socket"
            )
    except OSError:
        pass  # the daemon is not up yet: nothing to compare with
    return Access(token, str(path), warning)


def parse_listen(text: str, allow_remote: bool) -> tuple[str, int]:
    """``HOST:PORT`` (``[v6]:PORT`` for IPv6) -> (host, port); remote needs allow_remote."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise AccessError(f"--listen {text!r}: expected HOST:PORT, e.g. 127.0.0.1:8080")
    host = host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        raise AccessError(f"--listen {text!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise AccessError(f"--listen {text!r}: port {port} is not in 0..65535")
    if not is_loopback(host) and not allow_remote:
        raise AccessError(
            f"--listen {text!r}: {host} is not a loopback address; the view would be "
            "reachable from other machines (add --allow-remote if that is what you want)"
        )
    return host, port


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
