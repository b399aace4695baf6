"""The shared-memory SPSC channels under a producer running flat out in another process."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from aicd.engine import kernels as K
from aicd.engine.channels import ByteRing, Channels, SharedChannels, require_ordered_stores

SIZES = {"samples": 1024, "command_bytes": 4096, "event_bytes": 4096}
N = 200_000


def _producer(script: str, name: str) -> subprocess.Popen[bytes]:
    code = textwrap.dedent(
        f"""
        import json, sys
        import numpy as np
        from aicd.engine import kernels as K
        from aicd.engine.channels import SharedChannels
        sizes = {SIZES!r}
        sc = SharedChannels.attach({name!r}, sizes)
        ch = sc.channels
        """
    ) + textwrap.dedent(script)
    return subprocess.Popen([sys.executable, "-c", code])


def test_byte_ring_flat_out_producer_in_another_process() -> None:
    sc = SharedChannels.create(SIZES)
    ch = sc.channels
    assert ch is not None
    try:
        prod = _producer(
            f"""
            ring = ch.events
            for i in range({N}):
                ring.push(b"%d:" % i + b"x" * (i % 37))
            ch.si[K.I_HB_SUP] = 1  # done
            """,
            sc.name,
        )
        got: list[int] = []
        while True:
            done = int(ch.si[K.I_HB_SUP]) == 1
            for blob in ch.events.pop_all():
                head, _, pad = blob.partition(b":")
                i = int(head)
                assert pad == b"x" * (i % 37), "a record arrived torn"
                got.append(i)
            if done and not ch.events.pending():
                break
        assert prod.wait(60) == 0
        drops = ch.events.drops
        assert len(got) + drops == N, "every record arrived or was counted as dropped"
        assert all(b > a for a, b in itertools.pairwise(got)), "in order, no repeats"
        assert got[0] == 0 and len(got) > 1000
    finally:
        sc.close()


def test_sample_ring_flat_out_tick_producer_never_blocks_and_counts_drops() -> None:
    sc = SharedChannels.create(SIZES)
    ch = sc.channels
    assert ch is not None
    try:
        ch.si[K.I_MODE] = K.M_IDLE
        ch.si[K.I_PERIOD] = 100_000
        ch.si[K.I_HOLD_DEADLINE] = K.NEVER
        prod = _producer(
            f"""
            d = np.zeros(16)
            si, sf, ring = ch.si, ch.sf, ch.ring
            for i in range({N}):
                t = i * 100_000
                si[K.I_T_NEXT] = t
                K.tick(si, sf, ring, d, d, t, i, -i, 0.5)
            si[K.I_HB_SUP] = 1
            """,
            sc.name,
        )
        rows = []
        while True:
            done = int(ch.si[K.I_HB_SUP]) == 1
            s = ch.samples.read(10_000)
            if len(s):
                rows.append(s)
            if done and int(ch.si[K.I_RING_HEAD]) == int(ch.si[K.I_RING_TAIL]):
                break
        assert prod.wait(60) == 0
        data = np.concatenate(rows)
        seq = data[:, 1]
        assert np.all(np.diff(seq) > 0), "in order, no repeats"
        assert np.array_equal(data[:, 2], -seq), "rows are never torn"
        assert np.allclose(data[:, 0], seq * 1e-4)
        assert len(data) + ch.samples.drops == N
        assert int(ch.si[K.I_SAMPLES]) == N, "the producer never waited for the consumer"
    finally:
        sc.close()


def test_seqlock_block_never_shows_a_torn_document() -> None:
    sc = SharedChannels.create(SIZES)
    ch = sc.channels
    assert ch is not None
    try:
        prod = _producer(
            """
            for i in range(20_000):
                ch.map.write({"i": i, "pad": "y" * (i % 500), "sum": i * 3})
            ch.si[K.I_HB_SUP] = 1
            """,
            sc.name,
        )
        seen = 0
        last = -1
        while int(ch.si[K.I_HB_SUP]) != 1:
            doc = ch.map.read()
            if doc is None:
                continue
            assert doc["sum"] == doc["i"] * 3 and doc["pad"] == "y" * (doc["i"] % 500)
            assert doc["i"] >= last
            last = doc["i"]
            seen += 1
        assert prod.wait(60) == 0
        assert ch.map.read()["i"] == 19_999
        assert seen > 10
    finally:
        sc.close()


def test_command_ring_full_is_refused_not_blocked() -> None:
    ch = Channels.local(SIZES)
    ring = ch.commands
    blob = json.dumps({"cmd": "move", "pad": "z" * 100}).encode()
    pushed = 0
    while ring.push(blob):
        pushed += 1
    assert pushed == 4096 // (len(blob) + 4)
    assert ring.drops == 1
    assert len(ring.pop_all()) == pushed
    assert ring.push(blob)


def test_byte_ring_wraps_records_across_the_end() -> None:
    hdr = np.zeros(4, dtype=np.int64)
    ring = ByteRing(hdr, np.zeros(64, dtype=np.uint8))
    for i in range(100):
        payload = bytes([i]) * (i % 29)
        assert ring.push(payload)
        assert ring.pop_all() == [payload]


def test_byte_ring_rejects_bad_sizes() -> None:
    with pytest.raises(ValueError, match="power of two"):
        ByteRing(np.zeros(4, dtype=np.int64), np.zeros(100, dtype=np.uint8))
    ring = ByteRing(np.zeros(4, dtype=np.int64), np.zeros(64, dtype=np.uint8))
    with pytest.raises(ValueError, match="exceeds"):
        ring.push(b"x" * 100)


def test_a_weakly_ordered_cpu_is_refused_by_name() -> None:
    require_ordered_stores("x86_64")  # this machine's kind: accepted
    with pytest.raises(RuntimeError, match=r"'aarch64'.*x86 store ordering|TSO.*'aarch64'"):
        require_ordered_stores("aarch64")


def test_shared_channels_refuse_to_open_on_a_weakly_ordered_cpu(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import aicd.engine.channels as ch

    monkeypatch.setattr(ch.platform, "machine", lambda: "aarch64")
    with pytest.raises(RuntimeError, match="aarch64"):
        SharedChannels.create({"commands": 4096, "events": 4096, "samples": 64, "map": 4096})
