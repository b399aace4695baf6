"""The socket file: is another daemon serving it, clear a stale one, its owner and mode.

* :func:`socket_in_use`: a live listener answers ``connect()`` on the path;
* :func:`prepare_socket_path`: make the directory; remove a socket a dead daemon left;
  refuse a path that is not a socket, or one a live daemon serves;
* :func:`set_socket_access`: group (a missing group is a warning: the socket keeps the
  daemon's group) and mode, after the listener made it (born 0600 under umask 0177).
"""

from __future__ import annotations

import os
import socket
import stat
from pathlib import Path

import structlog

from aicd.daemon.roles import resolve_gid

log = structlog.get_logger("aicd.server")


def prepare_socket_path(p: Path) -> None:
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(
            f"cannot create socket directory {p.parent}: {exc.strerror or exc} "
            "(choose another with --socket PATH)"
        ) from None
    _remove_stale_socket(p)


def set_socket_access(p: Path, mode: int, group: str | None) -> None:
    if group is not None:
        gid = resolve_gid(group)
        if gid is None:
            log.warning(
                "socket group does not exist; the socket keeps the daemon's group",
                group=group,
                socket=str(p),
            )
        else:
            os.chown(p, -1, gid)
    os.chmod(p, mode)


def socket_in_use(path: str | Path, timeout_s: float = 0.5) -> bool:
    """True if a live listener answers ``connect()`` on the Unix socket ``path`` (another
    daemon serves it); False if there is no file, it is not a socket, or nobody listens."""
    p = Path(path)
    try:
        if not stat.S_ISSOCK(p.lstat().st_mode):
            return False
    except OSError:
        return False
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    probe.settimeout(timeout_s)
    try:
        probe.connect(str(p))
    except OSError:
        return False
    finally:
        probe.close()
    return True


def _remove_stale_socket(path: Path) -> None:
    """Remove a socket left by a dead daemon; refuse if a live daemon answers on it."""
    try:
        st = path.lstat()
    except FileNotFoundError:
        return
    if not stat.S_ISSOCK(st.st_mode):
        raise OSError(f"{path} exists and is not a socket; refusing to replace it")
    if socket_in_use(path):
        raise OSError(f"{path}: another aicd is already listening there")
    path.unlink(missing_ok=True)
