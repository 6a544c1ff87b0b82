"""A safety telegram laid out like a CiA 304 SRDO: the data on COB-ID 1 and its bitwise inverse on COB-ID 2.

NOT certified. This borrows the SRDO frame layout and its timing checks so that a controller can apply them;
it is not a CiA 304 / EN 50325-5 safety stack, it claims no SIL or PL, and the gateway stays a supplementary,
non-certified sensor. Pure code: `frames()` builds the pair, `SrdoCheck` is what a receiver verifies
(refresh time / safeguard cycle time and SRVT), used by the tests and usable by a controller-side script.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from canopen import objectdictionary

from gateway.fieldbus import pdo
from gateway.fieldbus.eds import od_variable

COMM_INDEX = 0x1301
MAP_INDEX = 0x1381
CONFIG_VALID_INDEX = 0x13FE
CONFIG_VALID = 0xA5
DIRECTION_TRANSMIT = 1
MAX_NODE_ID = 64  # COB-IDs 0x100 + ID and 0x140 + ID stay in the SRDO range 0x101..0x180


@dataclass(frozen=True, slots=True)
class SrdoMap:
    """The SRDO: its two COB-IDs and the objects of the normal frame (the inverted frame maps the same)."""

    cob_id_normal: int
    cob_id_inverted: int
    normal: pdo.PdoMap


def _value(od: objectdictionary.ObjectDictionary, index: int, subindex: int) -> int:
    var = od_variable(od, index, subindex)
    return int(var.value if var.value is not None else var.default or 0)


def read_map(od: objectdictionary.ObjectDictionary) -> SrdoMap:
    """SRDO1 from 0x1301/0x1381; odd mapping entries are the normal frame, even ones the inverted frame."""
    count = _value(od, MAP_INDEX, 0)
    entries = [pdo.MappedObject.from_entry(_value(od, MAP_INDEX, n)) for n in range(1, count + 1)]
    normal, inverted = tuple(entries[0::2]), tuple(entries[1::2])
    if normal != inverted:
        raise ValueError("SRDO1: the inverted frame must map the same objects as the normal frame")
    cob1, cob2 = _value(od, COMM_INDEX, 5) & 0x7FF, _value(od, COMM_INDEX, 6) & 0x7FF
    srdo = SrdoMap(cob1, cob2, pdo.PdoMap("SRDO1", cob1, normal))
    if srdo.normal.length > 8:
        raise ValueError("SRDO1: maps more than 8 bytes")
    return srdo


def invert(data: bytes | bytearray) -> bytes:
    return bytes(b ^ 0xFF for b in data)


def frames(srdo: SrdoMap, value_of: Callable[[int, int], int], node_id: int) -> tuple[bytes, bytes]:
    """(normal, inverted) payloads; they go out back to back, normal first."""
    normal = pdo.pack(srdo.normal, value_of, node_id)
    return normal, invert(normal)


@dataclass
class SrdoCheck:
    """Receiver side: a pair is valid when the second frame is the exact inverse of the first and follows it
    within `srvt_s`; the data is stale when no valid pair came for `sct_s` (safeguard cycle time)."""

    sct_s: float
    srvt_s: float
    normal: bytes | None = None
    normal_t: float = 0.0
    last_valid_t: float | None = None
    last_data: bytes | None = None
    errors: int = 0
    last_error: str = ""

    def on_normal(self, data: bytes | bytearray, t: float) -> None:
        if self.normal is not None:
            self._error("normal frame without its inverse")
        self.normal, self.normal_t = bytes(data), t

    def on_inverted(self, data: bytes | bytearray, t: float) -> bytes | None:
        """The validated data of the pair, or None (and an error counted)."""
        normal, self.normal = self.normal, None
        if normal is None:
            self._error("inverted frame without a normal frame")
            return None
        if t - self.normal_t > self.srvt_s:
            self._error(f"SRVT exceeded: {1000 * (t - self.normal_t):.1f} ms")
            return None
        if len(data) != len(normal) or invert(data) != normal:
            self._error("the second frame is not the bitwise inverse of the first")
            return None
        self.last_valid_t, self.last_data = t, normal
        return normal

    def stale(self, now: float) -> bool:
        """True when no valid pair arrived within the safeguard cycle time: the receiver must go to STOP."""
        return self.last_valid_t is None or now - self.last_valid_t > self.sct_s

    def _error(self, message: str) -> None:
        self.errors += 1
        self.last_error = message
        return None
