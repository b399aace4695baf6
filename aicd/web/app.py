"""The web view's HTTP side (aiohttp): the page, its static files, the JSON API, the stream.

Routes::

    GET  /                    the page (static/index.html); /static/* its scripts and styles
    GET  /api/status          the daemon's ``status`` + {"web": this process's state}
    GET  /api/map             ``map.get``
    GET  /api/pulses?limit=N  the last N (1..1000, default 200) pulses and move results
    POST /api/move            ``move``        body = the method's params (JSON object)
    POST /api/run             ``run``
    POST /api/stop            ``stop``
    POST /api/method          ``method.set``
    POST /api/reset           ``reset``
    POST /api/record/start    ``record.start``;  POST /api/record/stop  ``record.stop``
    GET  /api/stream          websocket: {"type": "hello" | "daemon" | "status" | "map"
                              | "event" | "samples", ...} (see aicd.web.daemonlink)

Errors are JSON ``{"error": {"code", "message", "data"?}}`` with an HTTP status: the
daemon's JSON-RPC code maps by :data:`HTTP_STATUS` (its message is passed on as is);
this process's own refusals use string codes (``read_only`` 403, ``unauthorized`` 401,
``bad_request`` 400, ``daemon_unavailable`` 503, ...). A POST is checked here (access,
JSON object body) and then by the daemon (every parameter), and a refused request
changes nothing. Control (every POST) needs the token (see aicd.web.access); stop too,
so that a read-only page cannot even stop a motion someone else started.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from importlib import resources
from pathlib import Path
from typing import Any

import structlog
from aiohttp import WSMsgType, web

from aicd.client import RemoteError
from aicd.web.access import Access, is_loopback
from aicd.web.daemonlink import DaemonLink, DaemonUnavailable
from aicd.web.hub import Hub

log = structlog.get_logger("aicd.web")

STATIC_DIR = Path(str(resources.files("aicd.web") / "static"))
MAX_BODY_BYTES = 4 << 20  # a 100 000-reference run is ~1 MB of JSON

#: the daemon's JSON-RPC error codes (docs/protocol.md) as HTTP statuses
HTTP_STATUS: dict[int, int] = {
    -32700: 400,  # parse error
    -32600: 400,  # invalid request
    -32601: 404,  # method not found
    -32602: 400,  # invalid params
    -32000: 403,  # permission denied
    -32001: 409,  # busy
    -32002: 409,  # engine fault
    -32003: 503,  # not ready
    -32004: 422,  # the engine refused the command
    -32005: 429,  # too many clients / requests
    -32006: 413,  # line too long
    -32007: 409,  # no usable map
    -32008: 503,  # shutting down
    -32009: 409,  # recording error
    -32010: 409,  # the actuator is disabled
    -32603: 500,  # internal error
}

#: POST path -> daemon method
CONTROL_METHODS: dict[str, str] = {
    "move": "move",
    "run": "run",
    "stop": "stop",
    "method": "method.set",
    "reset": "reset",
    "record/start": "record.start",
    "record/stop": "record.stop",
}

LINK_KEY = web.AppKey("link", DaemonLink)
HUB_KEY = web.AppKey("hub", Hub)
ACCESS_KEY = web.AppKey("access", Access)
LOOPBACK_ONLY_KEY = web.AppKey("loopback_only", bool)


def error_response(status: int, code: int | str, message: str, data: Any = None) -> web.Response:
    err: dict[str, Any] = {"code": code, "message": message}
    if data is not None:
        err["data"] = data
    return web.json_response({"error": err}, status=status)


@web.middleware
async def json_errors(request: web.Request, handler: Any) -> web.StreamResponse:
    if request.app[LOOPBACK_ONLY_KEY]:
        # DNS rebinding: a page of another site resolved to 127.0.0.1 carries its own Host
        host = (request.host or "").rsplit(":", 1)[0].strip("[]")
        if host and not is_loopback(host):
            return error_response(
                403, "bad_host", f"Host {request.host!r} is not a loopback name; use 127.0.0.1"
            )
    try:
        response: web.StreamResponse = await handler(request)
        return response
    except web.HTTPException as exc:
        if exc.status < 400:
            raise
        return error_response(exc.status, "http", exc.reason)


def _remote_error(exc: RemoteError) -> web.Response:
    return error_response(HTTP_STATUS.get(exc.code, 502), exc.code, exc.message, exc.data)


async def _daemon_call(request: web.Request, method: str, params: Any = None) -> web.Response:
    link = request.app[LINK_KEY]
    try:
        result = await link.call(method, params)
    except RemoteError as exc:
        return _remote_error(exc)
    except DaemonUnavailable as exc:
        return error_response(503, "daemon_unavailable", str(exc))
    return web.json_response(result)


def web_info(app: web.Application) -> dict[str, Any]:
    access = app[ACCESS_KEY]
    return {
        "mode": access.mode,
        "daemon": app[LINK_KEY].daemon_info(),
        "viewers": app[HUB_KEY].status(),
        "samples_received": app[LINK_KEY].samples_received,
    }


async def get_status(request: web.Request) -> web.Response:
    link = request.app[LINK_KEY]
    try:
        status = await link.call("status")
    except RemoteError as exc:
        return _remote_error(exc)
    except DaemonUnavailable as exc:
        return error_response(503, "daemon_unavailable", str(exc), {"web": web_info(request.app)})
    return web.json_response({**status, "web": web_info(request.app)})


async def get_map(request: web.Request) -> web.Response:
    return await _daemon_call(request, "map.get")


async def get_pulses(request: web.Request) -> web.Response:
    text = request.query.get("limit", "200")
    if not text.isdigit() or not 1 <= int(text) <= 1000:
        return error_response(
            400, "bad_request", f"limit: expected an integer in [1, 1000], got {text!r}"
        )
    link = request.app[LINK_KEY]
    n = int(text)
    motion = (link.status or {}).get("motion")
    return web.json_response(
        {"pulses": list(link.pulses)[-n:], "dones": list(link.dones)[-n:], "motion": motion}
    )


async def post_control(request: web.Request) -> web.Response:
    name = request.match_info["name"]
    method = CONTROL_METHODS.get(name)
    if method is None:
        known = ", ".join(f"/api/{n}" for n in CONTROL_METHODS)
        return error_response(404, "not_found", f"no such control {name!r} (known: {known})")
    access = request.app[ACCESS_KEY]
    if access.token is None:
        return error_response(
            403,
            "read_only",
            "this web view is read-only (started without --token-file): control is off",
        )
    if not access.authorized(request.headers.get("Authorization")):
        return error_response(
            401, "unauthorized", "control needs 'Authorization: Bearer <token>' (the token file)"
        )
    raw = await request.read()
    if raw.strip():
        try:
            params = json.loads(raw, parse_constant=_no_constant)
        except ValueError as exc:
            return error_response(400, "bad_request", f"body: not JSON ({exc})")
        if not isinstance(params, dict):
            return error_response(
                400, "bad_request", f"body: expected a JSON object, got {type(params).__name__}"
            )
    else:
        params = {}
    log.info("control", method=method, peer=request.remote)
    return await _daemon_call(request, method, params or None)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON (expected a finite number)")


async def stream(request: web.Request) -> web.StreamResponse:
    ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=1 << 16)
    await ws.prepare(request)
    hub = request.app[HUB_KEY]
    link = request.app[LINK_KEY]
    viewer = hub.add(ws)
    hub.send_to(viewer, {"type": "hello", "mode": request.app[ACCESS_KEY].mode, **link.snapshot()})
    writer = asyncio.create_task(viewer.writer_loop())
    try:
        async for msg in ws:  # the page sends nothing we act on; this notices the close
            if msg.type in (WSMsgType.ERROR, WSMsgType.CLOSE):
                break
    finally:
        hub.remove(viewer)
        writer.cancel()
        with contextlib.suppress(BaseException):
            await writer
    return ws


async def index(request: web.Request) -> web.FileResponse:
    return web.FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})


def make_app(link: DaemonLink, hub: Hub, access: Access, loopback_only: bool) -> web.Application:
    app = web.Application(middlewares=[json_errors], client_max_size=MAX_BODY_BYTES)
    app[LINK_KEY] = link
    app[HUB_KEY] = hub
    app[ACCESS_KEY] = access
    app[LOOPBACK_ONLY_KEY] = loopback_only
    app.router.add_get("/", index)
    app.router.add_get("/api/status", get_status)
    app.router.add_get("/api/map", get_map)
    app.router.add_get("/api/pulses", get_pulses)
    app.router.add_get("/api/stream", stream)
    app.router.add_post("/api/{name:.+}", post_control)
    app.router.add_static("/static/", STATIC_DIR)

    async def start_link(app: web.Application) -> Any:
        task = asyncio.create_task(link.run())
        yield
        task.cancel()
        with contextlib.suppress(BaseException):
            await task

    app.cleanup_ctx.append(start_link)
    return app
