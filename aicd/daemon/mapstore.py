"""The learned map on disk: versioned, fingerprinted, checksummed, written atomically.

File ``<state_dir>/map.json`` (schema ``aicd-map``, version 1)::

    {"schema": "aicd-map", "version": 1,
     "saved_at": "2026-12-12T08:00:00.000000+00:00", "saves": 17,
     "fingerprint": "<sha256 hex of belongs_to>",
     "belongs_to": {"driver.name": "sim", "driver.params": {...},
                    "controller.aic.d_grid": [...]},
     "checksum": "<sha256 hex of the canonical JSON of map>",
     "map": {...the engine's AICMap dict...}}

``belongs_to`` is the part of the config the map is only valid for (the plant: driver
name and validated params; the AIC grid ``controller.aic.d_grid``); its fingerprint must
match the running config, else the file is *mismatched*. ``map`` is what
``aicd.control.aicmap.AICMap.to_dict`` gives and ``from_dict`` accepts.

Write (crash-safe at every instant, after the first save there is always a valid
``map.json``): write ``map.json.tmp-<pid>``, ``fsync`` it; rotate backups by
hard-linking (``map.json`` -> ``map.json.1`` via a temporary link and ``rename``, the
older ones shifted up first) at most every ``backup_interval_s`` (0 = every save);
``rename`` the temp file over ``map.json``; ``fsync`` the directory.

The rotation clock survives restarts: ``map.json.rotated`` holds the UNIX time (wall
clock, s) of the last rotation, so a daemon in a crash loop (a save on every start)
cannot push the whole history out. A missing or unreadable stamp, or one in the future
(the clock was set back), counts as due. The first save of a fresh state directory
starts the clock (there is nothing to back up yet).

A failed save (``ENOSPC``, ``EIO``, ...) removes its temp file, leaves ``map.json`` as
it was, raises :class:`MapSaveError` (an ``OSError``) naming the directory and the
cause, and is kept in ``status()``: ``last_error``, ``last_error_at`` (UTC ISO 8601),
``failed_saves``. A later good save clears ``last_error``.

Read: a file that is not JSON, has the wrong schema or version, a bad checksum, an
invalid map, or a foreign fingerprint is *bad*: it is renamed to
``map.json.bad-<UTC time>`` (set aside, kept for the operator) and reported; then the
newest valid, matching backup is used if there is one (reported as such); else the
result says there is no usable map and the caller cold-starts or refuses, by config.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal

if TYPE_CHECKING:
    from aicd.config import LoadedConfig

SCHEMA: Final = "aicd-map"
VERSION: Final = 1
MAP_FILE: Final = "map.json"


ROTATED_STAMP: Final = f"{MAP_FILE}.rotated"


class MapFileError(ValueError):
    """A map file or an imported map document is unusable; the message says why."""


class MapSaveError(OSError):
    """The map could not be written; ``map.json`` is unchanged, no temp file is left."""


def canonical(value: Any) -> bytes:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def sha256_hex(value: Any) -> str:
    return hashlib.sha256(canonical(value)).hexdigest()


def belongs_to(loaded: LoadedConfig) -> dict[str, Any]:
    """What a map is only valid for: the plant (driver name and validated params, defaults
    included) and the AIC displacement grid of the validated config."""
    cfg = loaded.config
    return {
        "driver.name": cfg.driver.name,
        "driver.params": loaded.driver_params.model_dump(mode="json"),
        "controller.aic.d_grid": [float(x) for x in cfg.controller.aic.d_grid],
    }


def check_map(value: Any) -> dict[str, Any]:
    """A valid AICMap dict (``aicd.control.aicmap.AICMap.from_dict`` accepts it, every
    number finite); returned unchanged. Raises MapFileError naming the problem."""
    from aicd.control.aicmap import AICMap

    if not isinstance(value, dict) or not value:
        raise MapFileError("map: expected a non-empty object (an AIC map)")
    _check_finite(value, "map")
    try:
        AICMap.from_dict(value)
    except (TypeError, ValueError) as exc:
        raise MapFileError(
            f"map: not a valid AIC map ({exc}); expected what AICMap.to_dict() gives"
        ) from None
    return value


def _check_finite(value: Any, where: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise MapFileError(f"{where}: non-finite number")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, f"{where}[{i}]")


def make_document(
    map_dict: Mapping[str, Any], belongs: Mapping[str, Any], saves: int = 0
) -> dict[str, Any]:
    m = check_map(dict(map_dict))
    return {
        "schema": SCHEMA,
        "version": VERSION,
        "saved_at": datetime.now(UTC).isoformat(),
        "saves": saves,
        "fingerprint": sha256_hex(dict(belongs)),
        "belongs_to": dict(belongs),
        "checksum": sha256_hex(m),
        "map": m,
    }


def parse_document(doc: Any, fingerprint: str | None) -> dict[str, Any]:
    """Validate a map document; return its map. ``fingerprint=None`` skips the match."""
    if not isinstance(doc, dict):
        raise MapFileError("expected a JSON object (an aicd map document)")
    if doc.get("schema") != SCHEMA:
        raise MapFileError(f"schema is {doc.get('schema')!r}, expected {SCHEMA!r}")
    if doc.get("version") != VERSION:
        raise MapFileError(f"version is {doc.get('version')!r}, expected {VERSION}")
    m = check_map(doc.get("map"))
    if doc.get("checksum") != sha256_hex(m):
        raise MapFileError("checksum does not match the map (the file is corrupt)")
    belongs = doc.get("belongs_to")
    if not isinstance(belongs, dict) or doc.get("fingerprint") != sha256_hex(belongs):
        raise MapFileError("fingerprint does not match its belongs_to section (corrupt)")
    if fingerprint is not None and doc["fingerprint"] != fingerprint:
        raise MapFileError(
            "the map belongs to another configuration (fingerprint "
            f"{str(doc['fingerprint'])[:12]}, running config {fingerprint[:12]}; "
            f"it was made for {json.dumps(belongs, sort_keys=True)[:200]})"
        )
    return m


@dataclass
class LoadResult:
    status: Literal["loaded", "missing", "bad"]
    map: dict[str, Any] | None = None
    path: str | None = None
    problems: list[str] = field(default_factory=list)
    set_aside: list[str] = field(default_factory=list)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class MapStore:
    """Load and save the map of one config in one state directory."""

    def __init__(
        self,
        state_dir: str | Path,
        belongs: Mapping[str, Any],
        backups: int = 3,
        backup_interval_s: float = 3600.0,
    ) -> None:
        self.dir = Path(state_dir)
        self.path = self.dir / MAP_FILE
        self.belongs = dict(belongs)
        self.fingerprint = sha256_hex(self.belongs)
        self.backups = backups
        self.backup_interval_s = backup_interval_s
        self.saves = 0
        self.last_save_s: float | None = None
        self.last_error: str | None = None
        self.last_error_at: str | None = None
        self.failed_saves = 0
        self._write_lock = threading.Lock()  # saves come from worker threads

    def backup_path(self, n: int) -> Path:
        return self.dir / f"{MAP_FILE}.{n}"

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
        return parse_document(doc, self.fingerprint)

    def load(self) -> LoadResult:
        """Load the map; set aside a bad file; fall back to the newest good backup."""
        self._clean_temp_files()
        result = LoadResult(status="missing")
        if self.path.exists():
            try:
                result.map = self.read(self.path)
                result.status, result.path = "loaded", str(self.path)
                return result
            except MapFileError as exc:
                result.status = "bad"
                result.problems.append(f"{self.path}: {exc}")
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
        for pattern in (f"{MAP_FILE}.tmp-*", f"{MAP_FILE}.*.link-*"):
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
        """Write the map atomically (see the module docstring). ``now_s`` (monotonic) is
        when, for ``last_save_s``; ``wall_s`` (UNIX time) the rotation clock. Raises
        MapFileError (an invalid map) or MapSaveError (the disk refused)."""
        with self._write_lock:
            doc = make_document(map_dict, self.belongs, saves=self.saves + 1)
            try:
                return self._save(doc, now_s, time.time() if wall_s is None else wall_s)
            except OSError as exc:
                self.failed_saves += 1
                self.last_error = (
                    f"cannot save the map in {self.dir}: {exc.strerror or exc}"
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
        tmp = self.dir / f"{MAP_FILE}.tmp-{os.getpid()}"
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
        """UNIX time of the last backup rotation (from ``map.json.rotated``), if known."""
        try:
            value = float((self.dir / ROTATED_STAMP).read_text(encoding="ascii").strip())
        except (OSError, ValueError, UnicodeDecodeError):
            return None
        return value if math.isfinite(value) else None

    def _write_stamp(self, wall_s: float) -> None:
        # best effort: a stamp that cannot be written must not fail the save itself
        with contextlib.suppress(OSError):
            (self.dir / ROTATED_STAMP).write_text(f"{wall_s!r}\n", encoding="ascii")

    def _rotate(self) -> None:
        if not self.path.exists():
            return
        for n in range(self.backups - 1, 0, -1):
            src = self.backup_path(n)
            if src.exists():
                os.replace(src, self.backup_path(n + 1))
        link = self.dir / f"{MAP_FILE}.1.link-{os.getpid()}"
        with contextlib.suppress(FileNotFoundError):
            link.unlink()
        os.link(self.path, link)
        os.replace(link, self.backup_path(1))

    def status(self) -> dict[str, Any]:
        last_rotation = self.last_rotation_s()
        return {
            "path": str(self.path),
            "fingerprint": self.fingerprint,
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
