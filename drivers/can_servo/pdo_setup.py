"""PDO mapping of can-servo, written by SDO and read back (see ``od_setup`` for the layout).

Write (canopen ``PdoMap.save``: COB-ID invalid, communication record, count 0, entries,
count, COB-ID valid), then read every written value back by SDO and compare:

    0x1400+n / 0x1800+n :1  COB-ID (valid bit clear for PDO 1, set for the others)
                        :2  transmission type
                        :3  inhibit time (TPDO1: 0, when the record has sub 3)
                        :5  event timer  (TPDO1: 0, when the record has sub 5)
    0x1600 / 0x1A00     :0  entry count, :k  index << 16 | sub << 8 | bits

A difference raises DriverError naming the object, what was written and what came back.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from drivers.base import DriverError

RPDO_EVENT = 255
RPDO_SYNC = 1
TPDO_SYNC = 1


def _entries(index_subs: list[tuple[int, int]], od: Any) -> list[int]:
    return [i << 16 | s << 8 | len(od[i]) for i, s in index_subs]


def _read(node: Any, index: int, sub: int) -> int | None:
    try:
        return int(node.sdo[index][sub].raw)
    except Exception:
        return None


def _verify(node: Any, pdo: Any, name: str, entries: list[int], trans: int) -> None:
    comm, mapping = pdo.com_record.od.index, pdo.map_array.od.index
    problems: list[str] = []
    cob = _read(node, comm, 1)
    if cob is None or cob & 0x7FF != pdo.cob_id or bool(cob & 0x8000_0000) == pdo.enabled:
        problems.append(f"0x{comm:04X}:1 COB-ID reads {cob} (expected 0x{pdo.cob_id:X})")
    got_trans = _read(node, comm, 2)
    if got_trans != trans:
        problems.append(f"0x{comm:04X}:2 transmission type reads {got_trans} (wrote {trans})")
    subs = getattr(pdo.com_record.od, "subindices", {})
    for sub, what in ((3, "inhibit time"), (5, "event timer")):
        if name.startswith("TPDO") and sub in subs and (got := _read(node, comm, sub)) != 0:
            problems.append(f"0x{comm:04X}:{sub} {what} reads {got} (wrote 0)")
    count = _read(node, mapping, 0)
    if count != len(entries):
        problems.append(f"0x{mapping:04X}:0 reads {count} entries (wrote {len(entries)})")
    for k, want in enumerate(entries, start=1):
        got = _read(node, mapping, k)
        if got != want:
            shown = "nothing (SDO abort)" if got is None else f"0x{got:08X}"
            problems.append(f"0x{mapping:04X}:{k} reads {shown} (wrote 0x{want:08X})")
    if problems:
        raise DriverError(
            f"can-servo: {name} mapping did not stick (truncated or changed by the drive): "
            + "; ".join(problems)
        )


def layout(with_torque: bool) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """(TPDO1 variables, RPDO1 variables) as (index, sub-index)."""
    tpdo = [(0x6041, 0), (0x6064, 0)] + ([(0x6077, 0)] if with_torque else [])
    return tpdo, [(0x6040, 0), (0x6071, 0)]


def check_capacity(od: Any, with_torque: bool, product: str) -> None:
    """Refuse an EDS whose mapping records have fewer entries than the layout needs
    (canopen's ``save()`` would silently write only as many)."""
    for (index, name), variables in zip(
        ((0x1A00, "TPDO1"), (0x1600, "RPDO1")), layout(with_torque), strict=True
    ):
        slots = len(getattr(od[index], "subindices", {})) - 1
        if slots < len(variables):
            shown = ", ".join(f"0x{i:04X}" for i, _s in variables)
            raise DriverError(
                f"can-servo: the EDS (product {product!r}) gives {name} (0x{index:04X}) "
                f"{slots} mapping entries; can-servo maps {len(variables)} ({shown})"
            )


def _read_map(node: Any, pdo: Any) -> None:
    """The drive's current map (so that save() can disable it); a map the EDS cannot
    describe is only disabled: its COB-ID is read alone."""
    try:
        pdo.read()
    except Exception:
        pdo.clear()
        cob = _read(node, pdo.com_record.od.index, 1)
        pdo.cob_id = None if cob is None else cob & 0x7FF


def _record_has(pdo: Any, sub: int) -> bool:
    return sub in getattr(pdo.com_record.od, "subindices", {})


def _set_map(pdo: Any, variables: list[tuple[int, int]], cob_id: int, trans: int) -> None:
    pdo.clear()
    for index, sub in variables:
        pdo.add_variable(index, sub)
    pdo.cob_id = cob_id
    pdo.trans_type = trans
    pdo.enabled = True


def map_pdos(
    node: Any,
    node_id: int,
    with_torque: bool,
    rpdo_every_sync: bool,
    on_tpdo: Callable[[Any], None],
) -> None:
    od = node.object_dictionary
    tpdo_vars, rpdo_vars = layout(with_torque)
    rpdo_trans = RPDO_SYNC if rpdo_every_sync else RPDO_EVENT
    for pdo in [*node.tpdo.map.values(), *node.rpdo.map.values()]:
        _read_map(node, pdo)
    for n, pdo in node.tpdo.map.items():
        pdo.enabled = False
        if n == 1:
            _set_map(pdo, tpdo_vars, 0x180 + node_id, TPDO_SYNC)
            # a drive's default inhibit time (iPOS: 30 ms) would thin the 1-per-SYNC stream
            pdo.inhibit_time = 0 if _record_has(pdo, 3) else None
            pdo.event_timer = 0 if _record_has(pdo, 5) else None
            pdo.add_callback(on_tpdo)
    for n, pdo in node.rpdo.map.items():
        pdo.enabled = False
        if n == 1:
            _set_map(pdo, rpdo_vars, 0x200 + node_id, rpdo_trans)
    try:
        node.tpdo.save()
        node.rpdo.save()
    except Exception as exc:
        raise DriverError(f"can-servo: the drive refused the PDO mapping: {exc}") from exc
    _verify(node, node.tpdo[1], "TPDO1", _entries(tpdo_vars, od), TPDO_SYNC)
    _verify(node, node.rpdo[1], "RPDO1", _entries(rpdo_vars, od), rpdo_trans)
