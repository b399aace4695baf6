"""The JSON-RPC parser and parameter getters, unit and fuzz (hypothesis): whatever the
bytes, parse_request returns a Request or raises RpcError -- nothing else escapes."""

from __future__ import annotations

import contextlib
import json
import math
import socket
from typing import Any

import pytest
from daemon_harness import Harness
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aicd.daemon import rpc
from aicd.daemon.rpc import Params, RpcError, dumps_line, parse_request

JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(), inner, max_size=5),
    max_leaves=20,
)
METHODS = st.sampled_from(
    ["status", "move", "run", "stop", "map.get", "subscribe", "record.start", "x", "", "Move"]
)


def test_valid_request() -> None:
    req = parse_request(b'{"jsonrpc":"2.0","id":7,"method":"move","params":{"reference":5}}\n')
    assert req.method == "move" and req.id == 7 and not req.is_notification
    assert req.params.get_int("reference") == 5
    note = parse_request('{"jsonrpc":"2.0","method":"status"}')
    assert note.is_notification and note.id is None


@pytest.mark.parametrize(
    "line",
    [
        b'{"jsonrpc":"2.0","id":1,"method":"m","params":{"x":NaN}}',
        b'{"jsonrpc":"2.0","id":1,"method":"m","params":{"x":-Infinity}}',
        b'{"jsonrpc":"2.0","id":1,"method":"m","params":{"x":1e400}}',
        b'{"jsonrpc":"2.0","id":1,"method":"m","params":{"x":-1e400}}',
        b'{"jsonrpc":"2.0","id":1,"method":"m","params":{"x":' + b"9" * 5000 + b"}}",
        b'{"jsonrpc":"2.0","id":1,"method":"m"} trailing',
        b"[" * 100_000,
    ],
)
def test_parse_errors(line: bytes) -> None:
    with pytest.raises(RpcError) as exc:
        parse_request(line)
    assert exc.value.code == rpc.PARSE_ERROR


@pytest.mark.parametrize("digits", [101, 5001, 100_000])
def test_huge_integer_is_a_clean_parse_error(digits: int) -> None:
    line = b'{"jsonrpc":"2.0","id":1,"method":"move","params":{"reference":-' + b"7" * digits
    with pytest.raises(RpcError) as exc:
        parse_request(line + b"}}")
    assert exc.value.code == rpc.PARSE_ERROR
    assert exc.value.message == (
        f"parse error: integer literal of {digits} digits is too long (expected at most 100 digits)"
    )


def test_longest_allowed_integer_reaches_the_param_check() -> None:
    req = parse_request(
        b'{"jsonrpc":"2.0","id":1,"method":"move","params":{"reference":' + b"9" * 100 + b"}}"
    )
    with pytest.raises(RpcError, match=r"param 'reference': expected an integer in \[-10, 10\]"):
        req.params.get_int("reference", minval=-10, maxval=10)


def test_huge_integer_on_the_live_socket(daemon: Harness) -> None:
    before = len(daemon.link.posted)
    with daemon.client() as c:
        c.sock.sendall(
            b'{"jsonrpc":"2.0","id":1,"method":"move","params":{"reference":'
            + b"1" * 5001
            + b"}}\n"
        )
        answer = c.read_message()
        assert answer["error"]["code"] == rpc.PARSE_ERROR
        assert "5001 digits is too long" in answer["error"]["message"]
        assert "set_int_max_str_digits" not in json.dumps(answer)
        assert c.call("status")["state"] == "ready"  # the connection still works
    assert len(daemon.link.posted) == before


def test_error_id_is_kept_when_readable() -> None:
    with pytest.raises(RpcError) as exc:
        parse_request(b'{"jsonrpc":"2.0","id":"abc","method":5}')
    assert exc.value.to_response()["id"] == "abc"


def test_getters_name_param_and_expectation() -> None:
    p = Params("move", {"reference": 1.5, "tolerance": -2, "x": 1, "wait": 1})
    with pytest.raises(RpcError, match=r"move: param 'reference': expected an integer"):
        p.get_int("reference")
    with pytest.raises(RpcError, match=r"param 'tolerance': expected an integer >= 0"):
        p.get_int("tolerance", minval=0)
    with pytest.raises(RpcError, match=r"param 'wait': expected true or false"):
        p.get_bool("wait")
    with pytest.raises(RpcError, match=r"unknown param\(s\) 'x'"):
        p.finish()
    assert Params("m", {}).get_float("f", 2.5) == 2.5
    with pytest.raises(RpcError, match="finite"):
        Params("m", {"f": True}).get_float("f")
    with pytest.raises(RpcError, match=r"param 'r\[1\]'"):
        Params("m", {"r": [1, "2"]}).get_int_list("r")


def test_dumps_line_never_emits_nan() -> None:
    line = dumps_line({"a": math.nan, "b": [math.inf, 1.0], "c": (1, 2)})
    assert json.loads(line) == {"a": None, "b": [None, 1.0], "c": [1, 2]}
    assert line.endswith(b"\n") and line.count(b"\n") == 1


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=300))
def test_fuzz_bytes(data: bytes) -> None:
    try:
        parse_request(data)
    except RpcError as exc:
        assert exc.code in (-32700, -32600, -32601, -32602)


@settings(max_examples=400, deadline=None)
@given(JSON)
def test_fuzz_any_json_value(value: Any) -> None:
    with contextlib.suppress(RpcError):
        parse_request(json.dumps(value))


@settings(max_examples=300, deadline=None)
@given(METHODS, st.dictionaries(st.text(max_size=12), JSON, max_size=4), JSON)
def test_fuzz_request_shapes(method: str, params: dict[str, Any], rid: Any) -> None:
    msg = {"jsonrpc": "2.0", "method": method, "params": params, "id": rid}
    try:
        req = parse_request(json.dumps(msg))
    except RpcError:
        return
    for getter in (
        lambda: req.params.get_int("reference", minval=-10, maxval=10),
        lambda: req.params.get_float("f", 0.0, minval=0.0),
        lambda: req.params.get_str("method", None, choices=["aic"], nullable=True),
        lambda: req.params.get_int_list("references", [], max_len=3),
        lambda: req.params.get_bool("wait", True),
        req.params.finish,
    ):
        try:
            getter()
        except RpcError as exc:
            assert exc.code == rpc.INVALID_PARAMS and "expected" in exc.message


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.lists(st.binary(max_size=200).filter(lambda b: b"\n" not in b), max_size=5))
def test_fuzz_the_live_socket(daemon: Harness, lines: list[bytes]) -> None:
    """Random lines at the real server: every non-empty line is answered or the line is a
    notification; the connection and the daemon keep working; the engine never sees a
    command from garbage (only these well-formed-looking lines could post one)."""
    before = len(daemon.link.posted)
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(10)
    s.connect(daemon.socket)
    s.sendall(
        b"".join(line + b"\n" for line in lines)
        + b'{"jsonrpc":"2.0","id":"end","method":"status"}\n'
    )
    buf = b""
    while b'"id":"end"' not in buf:
        chunk = s.recv(65536)
        assert chunk, "the daemon closed the connection"
        buf += chunk
    s.close()
    for line in buf.splitlines():
        assert json.loads(line)["jsonrpc"] == "2.0"
    assert len(daemon.link.posted) == before
