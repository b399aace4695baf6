"""The console scripts answer --help, every shipped config validates, and aicctl's client
side against a scripted peer: a real asyncio Unix-socket server that records each request
line and answers from a per-method script (the daemon's new motion-queue protocol, which
no daemon in this tree speaks yet: what aicctl sends, how it waits, times out, shows
progress and stops on Ctrl-C)."""

from __future__ import annotations

import asyncio
import io
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from aicd.client.cli import main

ROOT = Path(__file__).resolve().parents[2]
AICCTL = [sys.executable, "-m", "aicd.cli.aicctl_main"]


@pytest.mark.parametrize(
    "module", ["aicd.cli.aicd_main", "aicd.cli.aicctl_main", "aicd.cli.aicbench_main"]
)
def test_help(module: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", module, "--help"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert "usage:" in proc.stdout


def test_unknown_subcommand_is_a_usage_error() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "aicd.cli.aicd_main", "frobnicate"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2 and "unknown command 'frobnicate'" in proc.stderr


SHIPPED = sorted(p for p in (ROOT / "config").glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_configs_validate(path: Path) -> None:
    from aicd.config import load_config

    loaded = load_config(path)
    assert loaded.config.driver.name


# --- the scripted peer ---------------------------------------------------------------

Request = dict[str, Any]


class Conn:
    def __init__(self, number: int, writer: asyncio.StreamWriter) -> None:
        self.number = number
        self.writer = writer

    def send(self, msg: dict[str, Any]) -> None:
        self.writer.write((json.dumps(msg) + "\n").encode())

    def answer(self, req: Request, result: Any) -> None:
        self.send({"jsonrpc": "2.0", "id": req["id"], "result": result})

    def error(self, req: Request, code: int, message: str) -> None:
        self.send({"jsonrpc": "2.0", "id": req["id"], "error": {"code": code, "message": message}})

    def notify(self, params: dict[str, Any]) -> None:
        self.send({"jsonrpc": "2.0", "method": "event", "params": params})


Handler = Callable[[Request, Conn], Awaitable[None]]
STATUS = {"state": "ready", "engine_state": "idle", "method": "aic", "fault": None}


async def answer_status(req: Request, conn: Conn) -> None:
    conn.answer(req, STATUS)


async def never(req: Request, conn: Conn) -> None:
    """No answer at all (a hung daemon)."""


class Peer:
    """A real Unix-socket server in a thread; ``script[method]`` answers each request."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.script: dict[str, Handler] = {"status": answer_status}
        self.requests: list[tuple[int, Request]] = []  # (connection number, request)
        self.closed: set[int] = set()
        self.refuse: dict[str, Any] | None = None
        self._cond = threading.Condition()
        self._conns = 0
        self._ready = threading.Event()
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        assert self._ready.wait(10)

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        server = self.loop.run_until_complete(asyncio.start_unix_server(self._serve, self.path))
        self._ready.set()
        self.loop.run_forever()
        server.close()

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        conn = Conn(self._conns, writer)
        self._conns += 1
        if self.refuse is not None:  # as the daemon at max_clients: one error line, close
            conn.send({"jsonrpc": "2.0", "id": None, "error": self.refuse})
            await writer.drain()
            writer.close()
            await writer.wait_closed()
            with self._cond:
                self.closed.add(conn.number)
                self._cond.notify_all()
            return
        tasks = []
        while line := await reader.readline():
            req = json.loads(line)
            with self._cond:
                self.requests.append((conn.number, req))
                self._cond.notify_all()
            handler = self.script.get(req["method"], never)
            tasks.append(asyncio.ensure_future(handler(req, conn)))
        with self._cond:
            self.closed.add(conn.number)
            self._cond.notify_all()
        writer.close()

    def wait_for(self, pred: Callable[[], bool], timeout_s: float = 20.0) -> None:
        with self._cond:
            assert self._cond.wait_for(pred, timeout_s), f"peer never saw it: {self.requests}"

    def sent(self, method: str) -> list[Request]:
        with self._cond:
            return [r for _, r in self.requests if r["method"] == method]

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)


@pytest.fixture
def peer() -> Iterator[Peer]:
    d = tempfile.mkdtemp(prefix="aicctl-")
    p = Peer(os.path.join(d, "s"))
    yield p
    p.close()
    for name in os.listdir(d):
        os.unlink(os.path.join(d, name))
    os.rmdir(d)


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def ctl(
    peer: Peer, *args: str, err: io.StringIO | None = None, stdin: io.StringIO | None = None
) -> tuple[int, str, str]:
    out, err = io.StringIO(), err if err is not None else io.StringIO()
    rc = main([*args, "--socket", peer.path], out=out, err=err, stdin=stdin or io.StringIO())
    return rc, out.getvalue(), err.getvalue()


def answers(result: Any) -> Handler:
    async def handler(req: Request, conn: Conn) -> None:
        conn.answer(req, result)

    return handler


MET = {"cmd_id": 7, "met": True, "y": 2000, "reference": 2000, "pulses": 3, "settling_s": 0.1}


# --- options and parameters ----------------------------------------------------------


def test_global_options_before_or_after_the_subcommand(peer: Peer) -> None:
    for argv in (
        ["--socket", peer.path, "--json", "--timeout", "5", "status"],
        ["status", "--socket", peer.path, "--json", "--timeout", "5"],
        ["--json", "status", "--socket", peer.path],
    ):
        out = io.StringIO()
        assert main(argv, out=out, err=io.StringIO()) == 0, argv
        assert json.loads(out.getvalue())["state"] == "ready"
    peer.script["map.train"] = answers({"cmd_id": 1, "met": True, "reason": "trained"})
    out = io.StringIO()
    argv = ["map", "train", "--yes", "--socket", peer.path, "--json"]
    assert main(argv, out=out, err=io.StringIO()) == 0
    assert json.loads(out.getvalue())["reason"] == "trained"


@pytest.mark.parametrize(
    ("argv", "complaint"),
    [
        (["jog", "0"], "expected a nonzero integer (counts), got 0"),
        (["jog", "1.5"], "expected a nonzero integer (counts), got '1.5'"),
        (["--timeout", "-1", "status"], "expected seconds (a number >= 0), got '-1'"),
        (["status", "--timeout", "nan"], "expected seconds (a number >= 0), got 'nan'"),
        (["position", "set"], "the following arguments are required: N"),
    ],
)
def test_usage_errors_exit_2_and_send_nothing(
    peer: Peer, argv: list[str], complaint: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*argv, "--socket", peer.path]) == 2
    assert complaint in capsys.readouterr().err
    assert peer.requests == []


@pytest.mark.parametrize(
    ("argv", "method", "params"),
    [
        (["move", "2000"], "move", {"reference": 2000, "tolerance": 0}),
        (["move", "-5", "--tol", "2", "--method", "pid"], "move",
         {"reference": -5, "tolerance": 2, "method": "pid"}),
        (["move", "5", "--no-wait"], "move", {"reference": 5, "tolerance": 0, "queue": False}),
        (["jog", "-50"], "jog", {"counts": -50}),
        (["jog", "30", "--tol", "3", "--no-wait"], "jog",
         {"counts": 30, "tolerance": 3, "queue": False}),
        (["position", "set", "-1200"], "position.set", {"position": -1200}),
        (["position", "zero"], "position.set", {"position": 0}),
        (["enable"], "enable", None),
        (["disable"], "disable", None),
        (["map", "train"], "map.train", {}),  # stdin is not a terminal: no question
        (["map", "reset", "--yes"], "map.reset", {}),
        (["map", "train", "--no-wait"], "map.train", {"queue": False}),
    ],
)  # fmt: skip
def test_what_aicctl_sends(
    peer: Peer, argv: list[str], method: str, params: dict[str, Any] | None
) -> None:
    result = {**MET, "position_counts": 0, "offset_counts": 5, "enabled": method == "enable"}
    peer.script[method] = answers(result)
    rc, _, err = ctl(peer, *argv)
    assert rc == 0, err
    [req] = peer.sent(method)
    assert req.get("params") == params


def test_run_sends_references_and_a_default_request_has_no_new_options(
    peer: Peer, tmp_path: Path
) -> None:
    peer.script["subscribe"] = answers({"events": ["done"]})
    peer.script["run"] = answers({"cmd_id": 8, "met": True, "count": 2, "met_count": 2})
    f = tmp_path / "t.txt"
    f.write_text("10\n# back\n-10\n")
    rc, out, _ = ctl(peer, "run", str(f), "--tol", "1")
    assert rc == 0 and out == "2/2 met\n"
    [req] = peer.sent("run")
    assert req["params"] == {"references": [10, -10], "tolerance": 1}


def test_detach_is_answered_at_once(peer: Peer) -> None:
    peer.script["move"] = answers({"cmd_id": 9, "accepted": True, "queued": True})
    rc, out, _ = ctl(peer, "move", "100", "--detach")
    assert rc == 0 and out == "accepted: move #9 (queued)\n"
    assert peer.sent("move")[0]["params"] == {"reference": 100, "tolerance": 0, "detach": True}
    rc, out, _ = ctl(peer, "--json", "move", "100", "--detach")
    assert json.loads(out) == {"cmd_id": 9, "accepted": True, "queued": True}
    peer.script["map.train"] = answers({"cmd_id": 10, "accepted": True, "queued": False})
    rc, out, _ = ctl(peer, "map", "train", "--detach", "--yes")
    assert rc == 0 and out == "accepted: map train #10\n"
    assert peer.sent("map.train")[0]["params"] == {"detach": True}


def test_answers_for_position_enable_disable(peer: Peer) -> None:
    peer.script["position.set"] = answers({"position_counts": 0, "offset_counts": -2000})
    assert ctl(peer, "position", "zero")[1] == "position 0 counts (offset -2000)\n"
    peer.script["status"] = answers({**STATUS, "position_counts": 17, "offset_counts": 0})
    assert ctl(peer, "position")[1] == "position 17 counts\n"
    peer.script["status"] = answers({**STATUS, "position_counts": 9, "position_offset_counts": 4})
    assert ctl(peer, "position")[1] == "position 9 counts (offset 4)\n"
    peer.script["disable"] = answers({"enabled": False})
    rc, out, _ = ctl(peer, "disable")
    assert rc == 0 and out == "disabled (driver inactive, output zero)\n"
    peer.script["enable"] = answers({"enabled": False})  # the daemon did not enable
    assert ctl(peer, "enable")[0] == 1


@pytest.mark.parametrize(
    ("answer", "text"),
    [
        ({"cmd_id": 3, "stopped": 2, "dequeued": [4, 5]},
         "stopped (output zero): #2 stopped, 2 queued dropped"),
        ({"cmd_id": 3, "stopped": None, "dequeued": []},
         "stopped (output zero): nothing was running"),
        ({"cmd_id": 3, "stopped": 7}, "stopped (output zero): #7 stopped"),
    ],
)  # fmt: skip
def test_stop_says_what_it_stopped(peer: Peer, answer: dict[str, Any], text: str) -> None:
    peer.script["stop"] = answers(answer)
    rc, out, _ = ctl(peer, "stop")
    assert rc == 0 and out == text + "\n"
    assert peer.sent("stop")[0].get("params") is None  # the e-stop: no cmd_id


def test_daemon_errors_print_one_prefix_once(peer: Peer) -> None:
    async def busy(req: Request, conn: Conn) -> None:
        conn.error(req, -32001, "busy: train #1 is running (stop it or wait)")

    async def doubled(req: Request, conn: Conn) -> None:
        conn.error(req, -32009, "record.start: record.start: a recording is already running")

    peer.script["move"] = busy
    peer.script["record.start"] = doubled
    rc, _, err = ctl(peer, "move", "1", "--no-wait")
    assert rc == 1 and err == "aicctl: busy: train #1 is running (stop it or wait)\n"
    rc, _, err = ctl(peer, "record", "start")
    assert rc == 1 and err == "aicctl: record.start: a recording is already running\n"


TOO_MANY = {"code": -32005, "message": "too many clients (64); closing"}


def test_a_refused_connection_reports_the_daemons_reason(peer: Peer) -> None:
    from aicd.client import AicdClient, RemoteError

    peer.refuse = TOO_MANY
    rc, _, err = ctl(peer, "stop")
    assert rc == 1 and err == "aicctl: too many clients (64); closing\n"
    c = AicdClient(peer.path)  # the send comes after the close: a broken pipe
    peer.wait_for(lambda: len(peer.closed) == 2)
    with pytest.raises(RemoteError, match="too many clients"):
        c.call("stop")
    c.close()


@pytest.mark.parametrize(
    ("fault_before", "answer", "text"),
    [
        (None, {"confirmed": True, "fault": None}, "no fault to clear"),
        ({"reason": "runaway"}, {"confirmed": True, "fault": None}, "fault cleared"),
        ({"reason": "runaway"}, {"confirmed": True, "was_fault": False}, "no fault to clear"),
        (None, {"confirmed": True, "was_fault": True}, "fault cleared"),
        (None, {"confirmed": False}, "reset not confirmed"),
    ],
)
def test_reset_says_whether_there_was_a_fault(
    peer: Peer, fault_before: Any, answer: dict[str, Any], text: str
) -> None:
    peer.script["status"] = answers({**STATUS, "fault": fault_before})
    peer.script["reset"] = answers(answer)
    rc, out, _ = ctl(peer, "reset")
    assert out == text + "\n" and rc == (0 if answer["confirmed"] else 1)


# --- waiting: timeouts, progress, Ctrl-C ---------------------------------------------


def _waiting_to_connect(thread: threading.Thread) -> bool:
    frame = sys._current_frames().get(thread.ident or 0)
    while frame is not None:
        if frame.f_code.co_name == "__init__" and "deadline" in frame.f_locals:
            return True  # in AicdClient's retry loop
        frame = frame.f_back
    return False


def test_wait_daemon_waits_for_a_starting_daemons_socket() -> None:
    d = tempfile.mkdtemp(prefix="aicctl-")
    path = os.path.join(d, "s")
    err = io.StringIO()
    assert main(["status", "--socket", path], out=io.StringIO(), err=err) == 2
    assert err.getvalue() == f"aicctl: status: {path}: no such socket (is aicd running?)\n"
    err = io.StringIO()
    assert main(["--wait-daemon", "0.2", "status", "--socket", path], err=err) == 2
    assert "no such socket" in err.getvalue()  # nobody came within 0.2 s
    out, rc = io.StringIO(), []
    argv = ["--wait-daemon", "60", "--json", "status", "--socket", path]
    t = threading.Thread(target=lambda: rc.append(main(argv, out=out, err=io.StringIO())))
    t.start()
    deadline = time.monotonic() + 30
    while not _waiting_to_connect(t):
        assert t.is_alive() and time.monotonic() < deadline
        time.sleep(0.01)
    peer = Peer(path)  # the daemon is ready now
    try:
        t.join(30)
        assert rc == [0] and json.loads(out.getvalue())["state"] == "ready"
    finally:
        peer.close()
        os.unlink(path)
        os.rmdir(d)


def test_a_quick_call_times_out(peer: Peer) -> None:
    peer.script["status"] = never
    rc, _, err = ctl(peer, "--timeout", "0.2", "status")
    assert rc == 2 and err == f"aicctl: status: {peer.path}: no answer in 0.2 s\n"


def test_a_waiting_motion_fails_when_the_daemon_answers_nothing(peer: Peer) -> None:
    peer.script["status"] = never
    rc, _, err = ctl(peer, "move", "5", "--timeout", "0.2", "--wait-daemon", "0")
    assert rc == 2
    assert err == (
        f"aicctl: move: {peer.path}: nothing from the daemon for 0.4 s (a status probe went "
        "unanswered too) (a motion may go on; aicctl stop stops it)\n"
    )
    assert len(peer.sent("status")) == 1  # one probe, then it gave up


def test_a_waiting_motion_waits_as_long_as_the_daemon_answers_probes(peer: Peer) -> None:
    async def slow_move(req: Request, conn: Conn) -> None:
        while len(peer.sent("status")) < 3:  # a long motion on a live daemon
            await asyncio.sleep(0.01)
        conn.answer(req, MET)

    peer.script["move"] = slow_move
    rc, out, err = ctl(peer, "--timeout", "0.1", "move", "2000")
    assert rc == 0 and out.startswith("met: y=2000 r=2000"), err


def progress(state: str, **kw: Any) -> dict[str, Any]:
    return {"kind": "progress", "cmd_id": 12, "motion": "move", "state": state,
            "waiting_for": None, "ahead": 0, "progress": None, "reference": None, **kw}  # fmt: skip


TRAINING_3_OF_10 = {"done": 3, "count": 10, "what": "training pulse"}


def test_progress_is_one_updating_line_on_a_terminal_only(peer: Peer) -> None:
    async def queued_move(req: Request, conn: Conn) -> None:
        conn.notify(progress("queued", waiting_for="train #1", progress=TRAINING_3_OF_10))
        conn.notify(progress("queued", waiting_for="train #1", ahead=2, progress=None))
        run = {"done": 0, "count": 1, "what": "reference"}
        conn.notify(progress("running", progress=run, reference=2000))
        conn.answer(req, MET)

    peer.script["move"] = queued_move
    rc, out, err = ctl(peer, "move", "2000", err=Tty())
    assert rc == 0 and out.startswith("met: y=2000")
    assert err == (
        "\rwaiting for train #1: training pulse 3/10\x1b[K"
        "\rwaiting for train #1 (2 ahead)\x1b[K"
        "\rmove #12: reference 0/1: 2000\x1b[K\n"
    )
    assert ctl(peer, "move", "2000")[2] == ""  # not a terminal: quiet
    assert ctl(peer, "move", "2000", "--no-progress", err=Tty())[2] == ""


@pytest.mark.parametrize(
    ("argv", "method"),
    [
        (["move", "2000"], "move"),
        (["jog", "-40"], "jog"),
        (["run", "-"], "run"),
        (["map", "train", "--yes"], "map.train"),
    ],
)
def test_ctrl_c_before_any_progress_sends_the_estop(
    peer: Peer, argv: list[str], method: str
) -> None:
    peer.script["subscribe"] = answers({"events": ["done"]})
    peer.script["stop"] = answers({"cmd_id": 2, "stopped": 1})
    p = subprocess.Popen(
        [*AICCTL, "--socket", peer.path, *argv],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert p.stdin is not None
    p.stdin.write("100\n-100\n")
    p.stdin.close()
    peer.wait_for(lambda: bool(peer.sent(method)))
    p.send_signal(signal.SIGINT)
    assert p.wait(timeout=30) == 130, p.stderr.read() if p.stderr else ""
    assert p.stdout is not None and p.stdout.read() == "stopped\n"
    [stop] = peer.sent("stop")
    assert stop["params"] == {}
    [(motion_conn, _)] = [(n, r) for n, r in peer.requests if r["method"] == method]
    [(stop_conn, _)] = [(n, r) for n, r in peer.requests if r["method"] == "stop"]
    assert stop_conn != motion_conn  # a fresh connection
    peer.wait_for(lambda: motion_conn in peer.closed)


def test_ctrl_c_when_stop_fails_says_so(peer: Peer) -> None:
    async def refuse(req: Request, conn: Conn) -> None:
        conn.error(req, -32603, "internal error")

    peer.script["stop"] = refuse
    p = subprocess.Popen(
        [*AICCTL, "--socket", peer.path, "move", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    peer.wait_for(lambda: bool(peer.sent("move")))
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 1 and out == ""
    assert err == (
        "aicctl: move: interrupted, but stop was refused: internal error (the motion may go on)\n"
    )


def test_ctrl_c_on_a_detached_request_does_not_stop(peer: Peer) -> None:
    p = subprocess.Popen(
        [*AICCTL, "--socket", peer.path, "move", "1", "--detach"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    peer.wait_for(lambda: bool(peer.sent("move")))
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130 and "a detached motion runs on" in err
    assert peer.sent("stop") == []


# --- training asks first on a terminal -----------------------------------------------


def test_training_on_a_terminal_wants_yes(peer: Peer) -> None:
    from aicd.client.motion import CONFIRM_TRAINING

    peer.script["map.reset"] = answers({"cmd_id": 4, "met": True, "reason": "trained"})
    for typed in ("no\n", "y\n", ""):
        rc, _, err = ctl(peer, "map", "reset", stdin=Tty(typed))
        assert rc == 1 and err.startswith(CONFIRM_TRAINING), typed
        assert "aicctl: map reset: not confirmed, nothing done" in err
    assert peer.sent("map.reset") == []
    rc, out, err = ctl(peer, "map", "reset", stdin=Tty(" yes \n"))
    assert rc == 0 and out == "map reset: trained (#4)\n"
    rc, _, err = ctl(peer, "map", "reset", "--yes", stdin=Tty(""))
    assert rc == 0 and err == ""
    assert len(peer.sent("map.reset")) == 2


def test_training_prompt_on_a_real_terminal(peer: Peer) -> None:
    master, slave = os.openpty()
    p = subprocess.Popen(
        [*AICCTL, "--socket", peer.path, "map", "train"],
        stdin=slave, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    os.close(slave)
    try:
        os.write(master, b"nope\n")
        _, err = p.communicate(timeout=30)
    finally:
        os.close(master)
    assert p.returncode == 1 and "type yes" in err and "not confirmed" in err
    assert peer.requests == []


# --- watch ---------------------------------------------------------------------------

EVENTS = [
    {"kind": "pulse", "ev": "pulse", "cmd_id": 3, "r": 55, "y_i": 0, "e_i": 55.0,
     "p_us": 4235.961234567, "e_f": 0.5, "t_f_s": 0.11639259900000001, "late": False,
     "t": 1889.6000001},
    {"kind": "map", "pulses_us": [float(i) / 3 for i in range(20)], "t": 1.0},
    {"kind": "status", "state": "ready", "engine_state": "idle", "position_counts": 55,
     "motion": None},
]  # fmt: skip


def test_watch_json_prints_whole_lines_and_human_one_rounded_line(peer: Peer) -> None:
    async def subscribe(req: Request, conn: Conn) -> None:
        conn.answer(req, {"events": ["pulse", "map", "status"]})
        for ev in EVENTS:
            conn.notify(ev)
        conn.writer.close()  # the daemon goes away: watch ends

    peer.script["subscribe"] = subscribe
    rc, out, err = ctl(peer, "--json", "watch")
    assert [json.loads(line) for line in out.splitlines()] == EVENTS
    assert rc == 2 and "the daemon closed the connection" in err
    rc, out, _ = ctl(peer, "watch", "--events", "pulse,map,status")
    assert out.splitlines() == [
        "pulse    r=55 y_i=0 e_i=55 p=4236 us e_f=0.5 t_f=0.116 s t=1889.600",
        "map      pulses_us=[0,0.333,0.667,1,1.33,1.67,2,2.33 +12 more] t=1.000",
        "status   ready engine=idle y=55",
    ]
    assert peer.sent("subscribe")[-1]["params"] == {"events": ["pulse", "map", "status"]}


def test_a_stale_socket_is_connection_refused() -> None:
    import socket

    path = tempfile.mkdtemp(prefix="aicctl-") + "/s"
    stale = socket.socket(socket.AF_UNIX)
    stale.bind(path)  # a socket file nobody listens on (a daemon that died)
    stale.close()
    err = io.StringIO()
    assert main(["--wait-daemon", "0.2", "stop", "--socket", path], err=err) == 2
    assert err.getvalue() == f"aicctl: stop: {path}: connection refused (is aicd running?)\n"
    os.unlink(path)
    os.rmdir(os.path.dirname(path))


def test_a_motion_waits_for_a_daemon_that_is_still_starting(peer: Peer) -> None:
    starting = {"n": 0}

    async def status(req: Request, conn: Conn) -> None:
        starting["n"] += 1
        if starting["n"] < 3:
            conn.error(req, -32003, "the daemon is starting, not ready")
        else:
            conn.answer(req, {"state": "ready"})

    peer.script["status"] = status
    peer.script["move"] = answers(MET)
    rc, out, err = ctl(peer, "move", "2000", "--timeout", "5")
    assert rc == 0 and out.startswith("met: y=2000 r=2000"), err
    assert starting["n"] == 3 and len(peer.sent("move")) == 1
