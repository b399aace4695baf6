"""Socket access and roles: who may connect (``SO_PEERCRED``) and what each peer may call.

Two roles, ordered ``observe`` < ``control``:

* ``observe``: read-only, exactly :data:`OBSERVE_METHODS` (status, watching events,
  reading and exporting the map), and ``stop``: a stop only ever zeroes the output and
  ends motion, so anyone who can see the axis may stop it (an e-stop on the lab bench).
* ``control``: every method.

A method not listed in :data:`OBSERVE_METHODS` needs ``control``: new methods (jog,
position.set, enable, disable, ...) are control until someone lists them here on purpose
(default deny).

Who gets which role (:meth:`AccessPolicy.role`, from the peer's pid/uid/gid):

* ``control``: root, the daemon's own uid, ``allowed_uids``, members of ``socket_group``
  and ``allowed_groups``;
* ``observe``: ``observer_uids``, members of ``observer_groups``;
* control wins when a peer matches both; anyone else is refused at connect.

Group membership = the peer's primary gid, its supplementary groups (read from
``/proc/<pid>/status``, the groups the process really has), or the group database's
member list for its user name.
"""

from __future__ import annotations

import contextlib
import grp
import os
import pwd
import socket
import struct
from collections.abc import Iterable
from typing import TYPE_CHECKING, Final, Literal

if TYPE_CHECKING:
    from aicd.daemon.config import DaemonConfig

Role = Literal["observe", "control"]

OBSERVE: Final[Role] = "observe"
CONTROL: Final[Role] = "control"

#: the only methods an observer may call; everything else needs control. ``stop`` is here
#: on purpose: it is always safe (output zero, motion ended), never a way to move
OBSERVE_METHODS: Final = frozenset(
    {"status", "subscribe", "unsubscribe", "map.get", "map.export", "law.get", "stop"}
)

_RANK: Final = {OBSERVE: 0, CONTROL: 1}


def required_role(method: str) -> Role:
    """The role a method needs: ``observe`` for :data:`OBSERVE_METHODS`, else ``control``."""
    return OBSERVE if method in OBSERVE_METHODS else CONTROL


def may_call(role: Role, method: str) -> bool:
    return _RANK[role] >= _RANK[required_role(method)]


def peer_credentials(sock: socket.socket) -> tuple[int, int, int]:
    """(pid, uid, gid) of the peer of a connected AF_UNIX socket (SO_PEERCRED)."""
    creds = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    pid, uid, gid = struct.unpack("3i", creds)
    return pid, uid, gid


def supplementary_gids(pid: int) -> set[int]:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Groups:"):
                    return {int(g) for g in line.split()[1:]}
    except (OSError, ValueError):
        pass
    return set()


def resolve_gid(group: str | int) -> int | None:
    if isinstance(group, int):
        return group
    try:
        return grp.getgrnam(group).gr_gid
    except KeyError:
        return None


class _Members:
    """A set of uids and groups; :meth:`matches` a peer."""

    def __init__(self, uids: Iterable[int], groups: Iterable[str | int]) -> None:
        self.uids = set(uids)
        self.gids: set[int] = set()
        self.names: set[str] = set()
        self.unknown_groups: list[str] = []
        for g in groups:
            gid = resolve_gid(g)
            if gid is None:
                self.unknown_groups.append(str(g))
                continue
            self.gids.add(gid)
            with contextlib.suppress(KeyError):
                self.names.update(grp.getgrgid(gid).gr_mem)

    def matches(self, pid: int, uid: int, gid: int) -> bool:
        if uid in self.uids or gid in self.gids:
            return True
        if not self.gids:
            return False
        if self.gids & supplementary_gids(pid):
            return True
        try:
            return pwd.getpwuid(uid).pw_name in self.names
        except KeyError:
            return False


class AccessPolicy:
    """``role(pid, uid, gid)``: ``"control"``, ``"observe"`` or None (refused)."""

    def __init__(
        self,
        uids: Iterable[int],
        groups: Iterable[str | int],
        observer_uids: Iterable[int] = (),
        observer_groups: Iterable[str | int] = (),
    ) -> None:
        self.control = _Members({0, os.getuid(), *uids}, groups)
        self.observe = _Members(observer_uids, observer_groups)
        self.unknown_groups = self.control.unknown_groups + self.observe.unknown_groups

    @classmethod
    def from_config(cls, d: DaemonConfig) -> AccessPolicy:
        """The policy of a daemon config (``socket_group`` members are control)."""
        groups = [*d.allowed_groups, *([d.socket_group] if d.socket_group is not None else [])]
        return cls(d.allowed_uids, groups, d.observer_uids, d.observer_groups)

    def role(self, pid: int, uid: int, gid: int) -> Role | None:
        if self.control.matches(pid, uid, gid):
            return CONTROL
        if self.observe.matches(pid, uid, gid):
            return OBSERVE
        return None

    def allows(self, pid: int, uid: int, gid: int) -> bool:
        return self.role(pid, uid, gid) is not None
