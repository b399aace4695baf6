"""structlog set-up for the supervisor: JSON lines when stdout is not a terminal (the
journal captures stdout under systemd), coloured key=value in a terminal.

``log_format``: ``auto`` (the rule above), ``json`` or ``console``. Every line carries
``timestamp`` (UTC ISO 8601), ``level`` and ``event``; the JSON renderer never emits NaN.
"""

from __future__ import annotations

import json
import logging
import sys
from typing import Any, TextIO

import structlog


def _json_dumps(obj: Any, **kw: Any) -> str:
    from aicd.daemon.rpc import to_jsonable

    return json.dumps(to_jsonable(obj), **kw)


def configure_logging(
    log_format: str = "auto", level: str = "info", stream: TextIO | None = None
) -> None:
    out = stream if stream is not None else sys.stdout
    use_json = log_format == "json" or (log_format == "auto" and not out.isatty())
    renderer: Any = (
        structlog.processors.JSONRenderer(serializer=_json_dumps)
        if use_json
        else structlog.dev.ConsoleRenderer(colors=out.isatty())
    )
    processors: list[Any] = [
        structlog.contextvars.merge_contextvars,
        structlog.processors.add_log_level,
        structlog.processors.TimeStamper(fmt="iso", utc=True),
    ]
    if use_json:  # the console renderer formats exceptions itself (prettier)
        processors.append(structlog.processors.format_exc_info)
    structlog.configure(
        processors=[*processors, renderer],
        wrapper_class=structlog.make_filtering_bound_logger(
            logging.getLevelNamesMapping()[level.upper()]
        ),
        logger_factory=structlog.PrintLoggerFactory(file=out),
        cache_logger_on_first_use=False,
    )
