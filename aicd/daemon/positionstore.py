"""The position offset (``aicctl position set``), kept beside the map in the state dir.

``<state_dir>/position.json``: ``{"schema": 1, "offset_counts": N, "saved_at": ISO}``.
Written to a temporary file, fsync'ed, renamed over the old one and the directory
fsync'ed; on a failure the temporary file is removed. The offset is the engine's
``POS_OFFSET`` (reported position = driver count + offset). It is not part of the map's
fingerprint: homing the axis does not change what the map has learned.

On a machine with incremental encoders the driver's count restarts at power-up, so a
restored offset is right only if the axis was not moved while the daemon was down and
the card kept its count; bring-up homes the axis again (docs/operations.md).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import structlog

from aicd.daemon.mapstore import _fsync_dir

log = structlog.get_logger("aicd.supervisor")

POSITION_FILE = "position.json"
SCHEMA = 1


class PositionFileError(ValueError):
    """position.json is unreadable or not what it should be."""


def load_offset(state_dir: str | Path) -> int | None:
    """The saved offset [counts], None if there is none; PositionFileError if bad."""
    path = Path(state_dir) / POSITION_FILE
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise PositionFileError(f"{path}: {exc}") from None
    off = doc.get("offset_counts") if isinstance(doc, dict) else None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise PositionFileError(f"{path}: expected schema {SCHEMA}, got {doc!r:.80}")
    if isinstance(off, bool) or not isinstance(off, int) or abs(off) >= 2**53:
        raise PositionFileError(f"{path}: offset_counts must be an integer, got {off!r}")
    return off


def save_offset(state_dir: str | Path, offset_counts: int) -> Path:
    d = Path(state_dir)
    path = d / POSITION_FILE
    tmp = d / f"{POSITION_FILE}.tmp-{os.getpid()}"
    stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    data = json.dumps({"schema": SCHEMA, "offset_counts": offset_counts, "saved_at": stamp})
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o640)
        try:
            os.write(fd, data.encode() + b"\n")
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        _fsync_dir(d)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
    return path


class PositionOffset:
    """The supervisor's copy of the engine's offset [counts] and the trouble saving it."""

    def __init__(self, state_dir: str | Path) -> None:
        self.state_dir = Path(state_dir)
        self.offset_counts = 0
        self.error: str | None = None

    def changed(self, offset_counts: int) -> None:
        """The engine took a new offset (its ``position.set`` ack): save it."""
        self.offset_counts = offset_counts
        try:
            save_offset(self.state_dir, offset_counts)
            self.error = None
        except OSError as exc:
            self.error = f"saving the position offset failed: {exc}"
            log.error("position offset not saved", error=str(exc))

    def saved(self) -> int | None:
        """The saved offset to give the engine at start-up (None or 0: nothing to do)."""
        try:
            return load_offset(self.state_dir)
        except PositionFileError as exc:
            self.error = f"position offset not restored: {exc}"
            log.error("position offset not restored", error=str(exc))
            return None
