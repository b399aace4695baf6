"""Port-I/O layer: backends, claims, and the errors a lab engineer will meet."""

from __future__ import annotations

import os

import pytest

from drivers.emulators.bus import EmulatedPortIO
from drivers.isa_driver import open_portio
from drivers.portio import (
    DevPortIO,
    IopermPortIO,
    PortIOError,
    PortIOParams,
    PortPermissionError,
    PortRangeError,
    ioports_conflicts,
    parse_ioports,
)


class Regs:
    size = 4

    def __init__(self) -> None:
        self.mem = [0, 0, 0, 0]
        self.times: list[int] = []

    def read(self, offset: int, t_ns: int) -> int:
        self.times.append(t_ns)
        return self.mem[offset]

    def write(self, offset: int, value: int, t_ns: int) -> None:
        self.times.append(t_ns)
        self.mem[offset] = value


def test_emulated_dispatch_and_floating_bus(vclock):
    io = EmulatedPortIO(vclock)
    r = Regs()
    io.attach(0x300, r, "regs")
    io.outb(0x302, 0x1AB)  # masked to 8 bits
    assert r.mem[2] == 0xAB
    assert io.inb(0x302) == 0xAB
    assert io.inb(0x304) == 0xFF  # unmapped: floating bus
    io.outb(0x2FF, 1)  # unmapped write is ignored
    assert r.mem == [0, 0, 0xAB, 0]


def test_emulated_bus_clock_advances_per_access(vclock):
    io = EmulatedPortIO(vclock, io_cycle_ns=1000)
    r = Regs()
    io.attach(0x300, r, "regs")
    for _ in range(3):
        io.inb(0x300)
    t0 = vclock.now_ns()
    assert r.times == [t0, t0 + 1000, t0 + 2000] or r.times[1] - r.times[0] == 1000
    vclock.advance_us(100)
    io.inb(0x300)
    assert r.times[-1] == vclock.now_ns()  # never behind the engine clock


def test_emulator_overlap_is_refused(vclock):
    io = EmulatedPortIO(vclock)
    io.attach(0x300, Regs(), "a")
    with pytest.raises(PortRangeError, match="overlaps emulator a"):
        io.attach(0x303, Regs(), "b")


def test_claim_overlap_names_both_owners():
    io = EmulatedPortIO()
    io.claim(0x300, 8, "pc7166")
    with pytest.raises(PortRangeError, match=r"das08: .*overlap pc7166 at 0x0300-0x0307"):
        io.claim(0x304, 8, "das08")
    assert len(io.claims) == 1  # the refused claim changed nothing
    io.claim(0x308, 8, "das08")


@pytest.mark.parametrize(("base", "length"), [(-1, 2), (0xFFFF, 2), (0x300, 0)])
def test_claim_out_of_range(base, length):
    with pytest.raises(PortRangeError):
        EmulatedPortIO().claim(base, length, "card")


def test_parse_ioports_skips_bus_windows_and_hidden():
    text = (
        "0000-0cf7 : PCI Bus 0000:00\n  0000-001f : dma1\n  0300-031f : parport0\n"
        "  03f8-03ff : serial\n0000-0000 : hidden\n"
    )
    assert parse_ioports(text) == [
        (0x0, 0x1F, "dma1"),
        (0x300, 0x31F, "parport0"),
        (0x3F8, 0x3FF, "serial"),
    ]
    assert ioports_conflicts(0x310, 8, text) == ["0x0300-0x031f (parport0)"]
    assert ioports_conflicts(0x320, 8, text) == []


def test_dev_port_absent_is_a_clear_error(tmp_path):
    with pytest.raises(PortIOError, match=r"does not exist .*CONFIG_DEVPORT"):
        DevPortIO(str(tmp_path / "port"))


def test_dev_port_permission_error(tmp_path, monkeypatch):
    def denied(*args: object) -> int:
        raise PermissionError(13, "Operation not permitted")

    monkeypatch.setattr(os, "open", denied)  # what a process without CAP_SYS_RAWIO gets
    with pytest.raises(PortPermissionError, match="CAP_SYS_RAWIO"):
        DevPortIO(str(tmp_path / "port"))


def test_dev_port_reads_one_byte_at_the_port_offset(tmp_path):
    # a regular file stands in for /dev/port: offset = port number
    f = tmp_path / "port"
    f.write_bytes(bytes(range(256)) * 4)
    io = DevPortIO(str(f), ioports_path=None)
    assert io.inb(0x300) == 0x00 and io.inb(0x301) == 0x01
    io.outb(0x302, 0x5A)
    assert f.read_bytes()[0x302] == 0x5A
    assert f.read_bytes()[0x303] == 0x03  # exactly one byte written
    io.close()
    io.close()  # idempotent
    with pytest.raises(PortIOError, match="closed"):
        io.inb(0x300)


def test_dev_port_refuses_kernel_owned_range(tmp_path):
    f = tmp_path / "port"
    f.write_bytes(b"\0" * 1024)
    ioports = tmp_path / "ioports"
    ioports.write_text("  0300-0307 : some_driver\n")
    io = DevPortIO(str(f), ioports_path=str(ioports))
    with pytest.raises(PortRangeError, match="some_driver"):
        io.claim(0x300, 8, "pc7166")
    io.claim(0x310, 8, "das08")


class FakeLibc:
    def __init__(self, rc: int) -> None:
        self.rc = rc
        self.calls: list[tuple[str, tuple[object, ...]]] = []

    def ioperm(self, *args: object) -> int:
        self.calls.append(("ioperm", args))
        return self.rc

    def iopl(self, *args: object) -> int:
        self.calls.append(("iopl", args))
        return self.rc


class FakePortio:
    def __init__(self) -> None:
        self.out: list[tuple[int, int]] = []

    def inb(self, port: int) -> int:
        return 0x42

    def outb(self, value: int, port: int) -> None:
        self.out.append((value, port))


def test_ioperm_backend_argument_order_and_permission():
    pio = FakePortio()
    libc = FakeLibc(0)
    io = IopermPortIO(ioports_path=None, libc=libc, portio_module=pio)
    io.claim(0x300, 8, "pc7166")
    io.outb(0x301, 0x20)
    assert pio.out == [(0x20, 0x301)]  # portio's order is (value, port)
    assert io.inb(0x300) == 0x42
    io.claim(0x1000, 8, "high")  # above 0x3ff: iopl(3)
    assert [c[0] for c in libc.calls] == ["ioperm", "iopl"]


def test_ioperm_without_permission_is_refused(monkeypatch):
    import ctypes
    import errno

    monkeypatch.setattr(ctypes, "get_errno", lambda: errno.EPERM)
    io = IopermPortIO(ioports_path=None, libc=FakeLibc(-1), portio_module=FakePortio())
    with pytest.raises(PortPermissionError, match="CAP_SYS_RAWIO"):
        io.claim(0x300, 8, "pc7166")
    assert io.claims == []


def test_ioperm_without_portio_package_says_how_to_get_it(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_portio(name, *args, **kwargs):
        if name == "portio":
            raise ImportError("no module named portio")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_portio)
    with pytest.raises(PortIOError, match="pip install portio"):
        IopermPortIO(ioports_path=None, libc=FakeLibc(0))


def test_open_portio_from_params(tmp_path):
    assert isinstance(open_portio(PortIOParams(backend="emulated")), EmulatedPortIO)
    with pytest.raises(PortIOError, match="does not exist"):
        open_portio(PortIOParams(backend="dev_port", dev_port_path=str(tmp_path / "nope")))


def test_params_reject_unknown_backend_and_keys():
    with pytest.raises(ValueError, match="backend"):
        PortIOParams.model_validate({"backend": "inpout32"})
    with pytest.raises(ValueError, match="Extra inputs"):
        PortIOParams.model_validate({"bakend": "emulated"})
