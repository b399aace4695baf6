"""sd_notify(3) spoken directly over ``$NOTIFY_SOCKET`` (no libsystemd dependency).

The protocol: one datagram of newline-separated ``KEY=VALUE`` assignments sent to the
``AF_UNIX`` datagram socket named by ``$NOTIFY_SOCKET`` (a leading ``@`` means the Linux
abstract namespace). We send ``READY=1``, ``STATUS=...``, ``STOPPING=1``, ``RELOADING=1``
(with ``MONOTONIC_USEC``) and ``WATCHDOG=1``.

WATCHDOG policy (see :class:`WatchdogGate`): a ping is sent only when the engine's own
cycle counter advanced since the previous ping. A bare timer would keep systemd happy
while the real-time loop is dead, which is exactly the failure the watchdog exists for.
"""

from __future__ import annotations

import os
import socket
import time


class Notifier:
    """Sends sd_notify messages; a no-op when not started by systemd (no NOTIFY_SOCKET)."""

    def __init__(self, address: str | None = None) -> None:
        addr = os.environ.get("NOTIFY_SOCKET") if address is None else address
        self.address: str | None = addr or None
        self.sent = 0
        self.errors = 0
        self._sock: socket.socket | None = None
        if self.address is not None:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.setblocking(False)

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, **fields: str | int) -> bool:
        """Send ``KEY=VALUE`` lines (keys upper-cased); return whether the datagram went."""
        if self._sock is None or self.address is None:
            return False
        text = "\n".join(f"{k.upper()}={_one_line(str(v))}" for k, v in fields.items())
        target = "\0" + self.address[1:] if self.address.startswith("@") else self.address
        try:
            self._sock.sendto(text.encode("utf-8"), target)
        except OSError:
            self.errors += 1
            return False
        self.sent += 1
        return True

    def ready(self, status: str) -> bool:
        return self.notify(READY=1, STATUS=status)

    def status(self, status: str) -> bool:
        return self.notify(STATUS=status)

    def stopping(self, status: str = "stopping") -> bool:
        return self.notify(STOPPING=1, STATUS=status)

    def reloading(self) -> bool:
        return self.notify(RELOADING=1, MONOTONIC_USEC=time.monotonic_ns() // 1000)

    def watchdog(self) -> bool:
        return self.notify(WATCHDOG=1)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def _one_line(text: str) -> str:
    return text.replace("\n", " ")[:400]


def watchdog_interval_s() -> float | None:
    """Half of systemd's ``WatchdogSec`` (``$WATCHDOG_USEC``) if it is meant for us, else None."""
    usec = os.environ.get("WATCHDOG_USEC")
    pid = os.environ.get("WATCHDOG_PID")
    if not usec:
        return None
    if pid and pid.isdigit() and int(pid) != os.getpid():
        return None
    try:
        value = int(usec)
    except ValueError:
        return None
    return value / 2e6 if value > 0 else None


class WatchdogGate:
    """Decides when a WATCHDOG=1 may be sent: only if ``engine_heartbeat`` advanced.

    ``offer(counter, now_s)`` returns True when a ping is due (interval elapsed) *and* the
    counter differs from the value at the previous ping. A stuck counter returns False
    forever, so systemd's watchdog fires and the unit is restarted (and safe-stopped).
    """

    def __init__(self, interval_s: float) -> None:
        self.interval_s = interval_s
        self._last_counter: int | None = None
        self._last_ping_s = -float("inf")
        self.pings = 0
        self.withheld = 0

    def offer(self, counter: int, now_s: float) -> bool:
        if now_s - self._last_ping_s < self.interval_s:
            return False
        if self._last_counter is not None and counter == self._last_counter:
            self.withheld += 1
            return False
        self._last_counter = counter
        self._last_ping_s = now_s
        self.pings += 1
        return True
