"""The law-state store on disk: one file per law, fingerprinted, checksummed, atomic.

Each law's file holds one document (aicd.daemon.lawdoc: ``aicd-law-state`` version 2, a
record ``{method, fingerprint, schema, state}``): AIC's is ``<state_dir>/map.json`` (the
file it always had), any other law's ``<state_dir>/law-<method>.json``. An AIC
``map.json`` of the older ``aicd-map`` version 1 is read as AIC's record and rewritten
in version 2 on its first load (:attr:`LoadResult.migrated`; the old file is kept as
``map.json.v1``).

Write (crash-safe at every instant, after the first save there is always a valid
file): write ``<file>.tmp-<pid>``, ``fsync`` it; rotate backups by hard-linking
(``<file>`` -> ``<file>.1`` via a temporary link and ``rename``, the older ones shifted
up first) at most every ``backup_interval_s`` (0 = every save); ``rename`` the temp file
over ``<file>``; ``fsync`` the directory.

The rotation clock survives restarts: ``<file>.rotated`` holds the UNIX time (wall
clock, s) of the last rotation, so a daemon in a crash loop (a save on every start)
cannot push the whole history out. A missing or unreadable stamp, or one in the future
(the clock was set back), counts as due. The first save of a fresh state directory
starts the clock (there is nothing to back up yet).

A failed save (``ENOSPC``, ``EIO``, ...) removes its temp file, leaves the file as it
was, raises :class:`MapSaveError` (an ``OSError``) naming the directory and the cause,
and is kept in ``status()``: ``last_error``, ``last_error_at`` (UTC ISO 8601),
``failed_saves``. A later good save clears ``last_error``.

Read: a file that is not JSON, has the wrong schema or version, a bad checksum, an
invalid state, a foreign config fingerprint, or a law fingerprint other than the
configured law's is *bad*: it is renamed to ``<file>.bad-<UTC time>`` (set aside, kept
for the operator) and reported (a law mismatch names both fingerprints); then the newest
valid, matching backup is used if there is one (reported as such); else the result says
there is no usable state and the caller cold-starts or refuses, by config.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Final, Literal

from aicd.daemon.lawdoc import (
    LawKey,
    LawMismatchError,
    MapFileError,
    aic_key,
    belongs_to,
    check_map,
    is_legacy,
    make_document,
    parse_document,
    sha256_hex,
)

__all__ = [
    "LawKey",
    "LawMismatchError",
    "LoadResult",
    "MapFileError",
    "MapSaveError",
    "MapStore",
    "belongs_to",
    "check_map",
    "make_document",
    "parse_document",
    "state_file_name",
]

MAP_FILE: Final = "map.json"

ROTATED_SUFFIX: Final = ".rotated"
_METHOD_RE = re.compile(r"^[a-z0-9][a-z0-9_.-]{0,63}$")


class MapSaveError(OSError):
    """The state could not be written; the file is unchanged, no temp file is left."""


def state_file_name(method: str) -> str:
    """The file of ``method``'s state in the state dir (AIC keeps ``map.json``)."""
    if not _METHOD_RE.fullmatch(method):
        raise ValueError(f"method {method!r}: expected a law name ({_METHOD_RE.pattern})")
    return MAP_FILE if method == "aic" else f"law-{method}.json"


@dataclass
class LoadResult:
    status: Literal["loaded", "missing", "bad"]
    map: dict[str, Any] | None = None  # the law's state (AIC: its map)
    path: str | None = None
    problems: list[str] = field(default_factory=list)
    set_aside: list[str] = field(default_factory=list)
    #: a law fingerprint other than the configured law's was met (and set aside)
    mismatched: list[str] = field(default_factory=list)
    #: set: the state came from an older format, rewritten (message for the log)
    migrated: str | None = None


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class MapStore:
    """Load and save one law's state (AIC's by default) of one config in one state dir."""

    def __init__(
        self,
        state_dir: str | Path,
        belongs: Mapping[str, Any],
        backups: int = 3,
        backup_interval_s: float = 3600.0,
        key: LawKey | None = None,
    ) -> None:
        self.dir = Path(state_dir)
        self.belongs = dict(belongs)
        self.key = key if key is not None else aic_key(self.belongs)
        self.file_name = state_file_name(self.key.method)
        self.path = self.dir / self.file_name
        self.fingerprint = sha256_hex(self.belongs)
        self.backups = backups
        self.backup_interval_s = backup_interval_s
        self.saves = 0
        self.last_save_s: float | None = None
        self.last_error: str | None = None
        self.last_error_at: str | None = None
        self.failed_saves = 0
        self._write_lock = threading.Lock()  # saves come from worker threads

    @property
    def stamp_path(self) -> Path:
        return self.dir / f"{self.file_name}{ROTATED_SUFFIX}"

    def backup_path(self, n: int) -> Path:
        return self.dir / f"{self.file_name}.{n}"

    # --- reading -----------------------------------------------------------------------

    def read(self, path: Path) -> dict[str, Any]:
        """Parse and validate one file; raise MapFileError naming what is wrong."""
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise MapFileError(f"cannot read: {exc.strerror or exc}") from None
        if not data.strip():
            raise MapFileError("empty file")
        try:
            doc = json.loads(data.decode("utf-8"), parse_constant=_no_constant)
        except (UnicodeDecodeError, ValueError) as exc:
            raise MapFileError(f"not valid JSON ({exc})") from None
        return parse_document(doc, self.fingerprint, self.key)

    def _read_doc(self, path: Path) -> Any:
        with contextlib.suppress(OSError, ValueError, UnicodeDecodeError):
            return json.loads(path.read_bytes().decode("utf-8"), parse_constant=_no_constant)
        return None

    def load(self) -> LoadResult:
        """Load the state; set aside a bad file; fall back to the newest good backup;
        rewrite a state of the older format in the current one (migrated)."""
        self._clean_temp_files()
        result = LoadResult(status="missing")
        if self.path.exists():
            try:
                result.map = self.read(self.path)
                result.status, result.path = "loaded", str(self.path)
                if is_legacy(self._read_doc(self.path)):
                    self._migrate(result)
                return result
            except MapFileError as exc:
                result.status = "bad"
                result.problems.append(f"{self.path}: {exc}")
                if isinstance(exc, LawMismatchError):
                    result.mismatched.append(str(exc))
                aside = self._set_aside(self.path)
                if aside:
                    result.set_aside.append(aside)
        for n in range(1, self.backups + 1):
            bpath = self.backup_path(n)
            if not bpath.exists():
                continue
            try:
                m = self.read(bpath)
            except MapFileError as exc:
                result.problems.append(f"{bpath}: {exc} (backup left in place, not used)")
                continue
            result.map, result.path = m, str(bpath)
            result.status = "loaded"
            return result
        return result

    def _migrate(self, result: LoadResult) -> None:
        """Keep the old file as ``<file>.v1``, write the state in the current format."""
        assert result.map is not None
        old = self.dir / f"{self.file_name}.v1"
        try:
            shutil.copy2(self.path, old)
            self.save(result.map)
        except (OSError, MapFileError) as exc:
            result.migrated = f"{self.path} is of the older format; rewriting it failed: {exc}"
            return
        result.migrated = (
            f"{self.path} migrated from aicd-map version 1 to aicd-law-state version 2 "
            f"(the old file is kept as {old})"
        )

    def set_aside(self, tag: str = "bad") -> str | None:
        """Rename ``map.json`` to ``map.json.<tag>-<UTC time>`` (kept for the operator)."""
        return self._set_aside(self.path, tag) if self.path.exists() else None

    def _set_aside(self, path: Path, tag: str = "bad") -> str | None:
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")
        target = path.with_name(f"{path.name}.{tag}-{stamp}")
        try:
            os.replace(path, target)
            _fsync_dir(self.dir)
        except OSError as exc:
            self.last_error = f"cannot set aside {path}: {exc.strerror or exc}"
            return None
        return str(target)

    def _clean_temp_files(self) -> None:
        """Remove temp files left by writers that died (a live writer's are its own)."""
        for pattern in (f"{self.file_name}.tmp-*", f"{self.file_name}.*.link-*"):
            for tmp in self.dir.glob(pattern):
                pid = tmp.name.rsplit("-", 1)[-1]
                if pid.isdigit() and (int(pid) == os.getpid() or _alive(int(pid))):
                    continue
                with contextlib.suppress(OSError):
                    tmp.unlink()

    # --- writing -----------------------------------------------------------------------

    def save(
        self, map_dict: Mapping[str, Any], now_s: float | None = None, wall_s: float | None = None
    ) -> Path:
        """Write the state atomically (see the module docstring). ``now_s`` (monotonic) is
        when, for ``last_save_s``; ``wall_s`` (UNIX time) the rotation clock. Raises
        MapFileError (an invalid map) or MapSaveError (the disk refused)."""
        with self._write_lock:
            doc = make_document(map_dict, self.belongs, saves=self.saves + 1, key=self.key)
            try:
                return self._save(doc, now_s, time.time() if wall_s is None else wall_s)
            except OSError as exc:
                self.failed_saves += 1
                self.last_error = (
                    f"cannot save the {self.key.method} state in {self.dir}: {exc.strerror or exc}"
                    f"{f' (errno {exc.errno})' if exc.errno else ''}; "
                    f"{self.path.name} is unchanged"
                )
                self.last_error_at = datetime.now(UTC).isoformat()
                err = MapSaveError(self.last_error)
                err.errno = exc.errno  # str(err) stays the message, without "[Errno N]"
                raise err from None

    def _save(self, doc: dict[str, Any], now_s: float | None, wall_s: float) -> Path:
        now = time.monotonic() if now_s is None else now_s
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = self.dir / f"{self.file_name}.tmp-{os.getpid()}"
        data = json.dumps(doc, indent=1, sort_keys=True, allow_nan=False).encode() + b"\n"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o640)
            try:
                view = memoryview(data)
                while view:
                    n = os.write(fd, view)
                    view = view[n:]
                os.fsync(fd)
            finally:
                os.close(fd)
            if self.backups > 0 and self._rotation_due(wall_s):
                self._rotate()
                self._write_stamp(wall_s)
            os.replace(tmp, self.path)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        _fsync_dir(self.dir)
        self.saves += 1
        self.last_save_s = now
        self.last_error = None
        return self.path

    def _rotation_due(self, wall_s: float) -> bool:
        last = self.last_rotation_s()
        if last is None:
            if not self.path.exists():  # a fresh directory: start the clock, nothing to keep
                self._write_stamp(wall_s)
                return False
            return True
        age = wall_s - last
        return age < 0 or age >= self.backup_interval_s

    def last_rotation_s(self) -> float | None:
        """UNIX time of the last backup rotation (from ``<file>.rotated``), if known."""
        try:
            value = float(self.stamp_path.read_text(encoding="ascii").strip())
        except (OSError, ValueError, UnicodeDecodeError):
            return None
        return value if math.isfinite(value) else None

    def _write_stamp(self, wall_s: float) -> None:
        # best effort: a stamp that cannot be written must not fail the save itself
        with contextlib.suppress(OSError):
            self.stamp_path.write_text(f"{wall_s!r}\n", encoding="ascii")

    def _rotate(self) -> None:
        if not self.path.exists():
            return
        for n in range(self.backups - 1, 0, -1):
            src = self.backup_path(n)
            if src.exists():
                os.replace(src, self.backup_path(n + 1))
        link = self.dir / f"{self.file_name}.1.link-{os.getpid()}"
        with contextlib.suppress(FileNotFoundError):
            link.unlink()
        os.link(self.path, link)
        os.replace(link, self.backup_path(1))

    def status(self) -> dict[str, Any]:
        last_rotation = self.last_rotation_s()
        return {
            "path": str(self.path),
            "method": self.key.method,
            "fingerprint": self.fingerprint,
            "law_fingerprint": self.key.fingerprint,
            "saves": self.saves,
            "failed_saves": self.failed_saves,
            "last_error": self.last_error,
            "last_error_at": self.last_error_at,
            "backups": self.backups,
            "backup_interval_s": self.backup_interval_s,
            "last_backup_rotation_at": None
            if last_rotation is None
            else datetime.fromtimestamp(last_rotation, UTC).isoformat(),
        }


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _no_constant(name: str) -> Any:
    raise ValueError(f"non-finite literal {name}")
