"""PDO (CiA 301 process data): mappings read from the object dictionary, packing, the TPDO1 check value and
the transmit timing (inhibit time, event timer).

Pure code. The mapping lives in the EDS (0x1600, 0x1A00, 0x1A01); nothing here hard-codes a layout except
the rule that a TPDO check object (0x2004) covers the node ID and every byte mapped before it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from canopen import objectdictionary

CHECK_INDEX = 0x2004  # "TPDO1 check": CRC-8 over node ID + the bytes mapped before it

# the COB-ID entry of a PDO communication parameter (sub 1)
PDO_INVALID = 1 << 31  # the PDO is disabled
PDO_EXTENDED = 1 << 29  # a 29-bit COB-ID (the node uses 11-bit identifiers only)
COB_MASK = 0x7FF

RESTRICTED_COB_IDS = ((0x000, 0x07F), (0x101, 0x180), (0x581, 0x5FF), (0x601, 0x67F), (0x6E0, 0x6FF),
                      (0x701, 0x77F), (0x780, 0x7FF))


def restricted_cob_id(cob_id: int) -> bool:
    """CiA 301's restricted COB-IDs (NMT, SYNC/EMCY range start, SRDO, SDO, LSS, heartbeat): no PDO may use them."""
    return any(lo <= cob_id <= hi for lo, hi in RESTRICTED_COB_IDS)


@dataclass(frozen=True, slots=True)
class MappedObject:
    """One entry of a PDO mapping: object index, sub-index and size in bits."""

    index: int
    subindex: int
    bits: int

    @classmethod
    def from_entry(cls, value: int) -> MappedObject:
        return cls((value >> 16) & 0xFFFF, (value >> 8) & 0xFF, value & 0xFF)


@dataclass(frozen=True, slots=True)
class PdoMap:
    """A PDO: its COB-ID and the objects it carries, in order, little-endian."""

    name: str
    cob_id: int
    entries: tuple[MappedObject, ...]

    @property
    def length(self) -> int:
        return sum(e.bits for e in self.entries) // 8


def _value(od: objectdictionary.ObjectDictionary, index: int, subindex: int) -> int:
    entry = od[index]
    var = entry if isinstance(entry, objectdictionary.ODVariable) else entry[subindex]
    value = var.value if var.value is not None else var.default
    return int(value or 0)


def read_map(od: objectdictionary.ObjectDictionary, name: str, comm_index: int, map_index: int) -> PdoMap:
    """The PDO described by communication parameter `comm_index` and mapping `map_index` of `od`."""
    count = _value(od, map_index, 0)
    entries = tuple(MappedObject.from_entry(_value(od, map_index, n)) for n in range(1, count + 1))
    for e in entries:
        if e.bits % 8:
            raise ValueError(f"{name}: 0x{e.index:04X}sub{e.subindex} maps {e.bits} bits; only whole bytes")
    pdo = PdoMap(name, _value(od, comm_index, 1) & 0x7FF, entries)
    if pdo.length > 8:
        raise ValueError(f"{name}: maps {pdo.length} bytes, a CAN frame carries 8")
    return pdo


def _crc8_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8 = _crc8_table()


def crc8(data: bytes | bytearray) -> int:
    """CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF); crc8(b"123456789") == 0x4B."""
    crc = 0xFF
    for b in data:
        crc = _CRC8[crc ^ b]
    return crc ^ 0xFF


def pack(pdo: PdoMap, value_of: Callable[[int, int], int], node_id: int) -> bytes:
    """The PDO payload with each mapped object's value; a check object gets the CRC-8 of what precedes it."""
    out = bytearray()
    for e in pdo.entries:
        if e.index == CHECK_INDEX:
            value = crc8(bytes([node_id]) + bytes(out))
        else:
            value = value_of(e.index, e.subindex)
        size = e.bits // 8
        out += (int(value) & ((1 << e.bits) - 1)).to_bytes(size, "little")
    return bytes(out)


def unpack(pdo: PdoMap, data: bytes | bytearray) -> dict[tuple[int, int], int]:
    """Values by (index, sub-index). Raises ValueError when `data` is shorter than the mapping."""
    if len(data) < pdo.length:
        raise ValueError(f"{pdo.name}: {len(data)} bytes, the mapping needs {pdo.length}")
    values = {}
    offset = 0
    for e in pdo.entries:
        size = e.bits // 8
        values[(e.index, e.subindex)] = int.from_bytes(data[offset:offset + size], "little")
        offset += size
    return values


def check_ok(pdo: PdoMap, data: bytes | bytearray, node_id: int) -> bool:
    """True when every check object in `data` matches the bytes before it (what a controller verifies)."""
    if len(data) < pdo.length:
        return False
    offset = 0
    for e in pdo.entries:
        size = e.bits // 8
        if e.index == CHECK_INDEX and data[offset] != crc8(bytes([node_id]) + bytes(data[:offset])):
            return False
        offset += size
    return True


@dataclass
class TransmitTimer:
    """When an event-driven TPDO goes out: on change (but not within `inhibit_s` of the last one) and at least
    every `event_s` (0 = only on change)."""

    inhibit_s: float
    event_s: float
    last_sent: float | None = None
    pending: bool = False

    def change(self) -> None:
        self.pending = True

    def due(self, now: float) -> bool:
        if self.last_sent is None:
            return self.pending or self.event_s > 0
        since = now - self.last_sent
        if since < self.inhibit_s:
            return False
        return self.pending or (self.event_s > 0 and since >= self.event_s)

    def sent(self, now: float) -> None:
        self.last_sent = now
        self.pending = False

    def next_wake(self, now: float) -> float | None:
        """The earliest time `due` may turn true; None when only a change can make it so."""
        if self.last_sent is None:
            return now if (self.pending or self.event_s > 0) else None
        times = []
        if self.pending:
            times.append(self.last_sent + self.inhibit_s)
        if self.event_s > 0:
            times.append(self.last_sent + max(self.event_s, self.inhibit_s))
        return min(times) if times else None

    def restart(self) -> None:
        self.last_sent = None
