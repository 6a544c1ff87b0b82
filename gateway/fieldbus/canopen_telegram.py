"""The status telegram as CANopen object values, and back: what the node maps into its TPDOs and what a
controller (or the web page) reads out of one.

Pure code. `telegram_values(t)` gives every telegram-carrying object's value by (index, sub-index), saturated
to the object's size; `decode_tpdo(pdo_map, payload, node_id)` checks a TPDO's check value and names its
fields as the Telegram does. The web page decodes `CanopenStats.tpdo_payloads` with `decode_tpdo` and the
mappings of `CanopenStats.tpdo_maps`.
"""

from __future__ import annotations

from typing import Any

from gateway.faults import error_register
from gateway.fieldbus import pdo
from gateway.fieldbus.od import (
    COUNTER,
    ERROR_REGISTER,
    FAULTS,
    FENCE_COUNTS,
    FLAGS,
    FRAME_AGE,
    MAX_FENCES,
    MAX_ZONES,
    PEOPLE,
    PROCESSING,
    PROFILE_CRC,
    STATE,
    TEACH_CRC,
    ZONE_CLEAR,
    ZONE_PEOPLE,
    ZONE_SET,
    ZONE_STATES,
)
from gateway.telegram import Telegram

# objects that carry a field of the status telegram (Telegram attribute names); zone people are 0x2020 sub i+1
TELEGRAM_OBJECTS: dict[int, str] = {STATE: "state", ZONE_CLEAR: "zone_clear_bits", FAULTS: "fault_bits",
                                    COUNTER: "counter", PEOPLE: "people", FLAGS: "flags",
                                    FRAME_AGE: "frame_age_ms", PROCESSING: "processing_us",
                                    PROFILE_CRC: "profile_crc", TEACH_CRC: "teach_crc"}


def _sat(value: float, bits: int) -> int:
    return min((1 << bits) - 1, max(0, int(value)))


def telegram_values(t: Telegram) -> dict[tuple[int, int], int]:
    """Every object the telegram sets, by (index, sub-index): counts saturate, bit fields are masked."""
    v = {
        (STATE, 0): int(t.state),
        (ZONE_CLEAR, 0): t.zone_clear_bits & 0xFFFF,
        (FAULTS, 0): t.fault_bits & 0xFFFF,
        (COUNTER, 0): t.counter & 0xFFFF,
        (PEOPLE, 0): _sat(t.people, 8),
        (FLAGS, 0): t.flags & 0xFF,
        (FRAME_AGE, 0): _sat(t.frame_age_ms, 16),
        (PROCESSING, 0): _sat(t.processing_us, 16),
        (PROFILE_CRC, 0): t.profile_crc & 0xFFFFFFFF,
        (TEACH_CRC, 0): t.teach_crc & 0xFFFFFFFF,
        (ZONE_SET, 0): t.active_zone_set & 0xFF,
        (ERROR_REGISTER, 0): error_register(t.fault_bits),
    }
    counts = t.fence_counts
    for i in range(MAX_FENCES):
        fence = counts[i] if i < len(counts) else (0, 0)
        v[(FENCE_COUNTS, 2 * i + 1)] = _sat(fence[0], 16)
        v[(FENCE_COUNTS, 2 * i + 2)] = _sat(fence[1], 16)
    for i in range(MAX_ZONES):
        v[(ZONE_PEOPLE, i + 1)] = _sat(t.zone_people[i] if i < len(t.zone_people) else 0, 8)
        v[(ZONE_STATES, i + 1)] = (t.zone_clear_bits >> i) & 1
    return v


def decode_tpdo(pdo_map: pdo.PdoMap, data: bytes | bytearray, node_id: int) -> dict[str, Any]:
    """What a controller reads from a TPDO: telegram fields by name (zone people as {zone: count}, fence counts
    as {fence: (in, out)}, the error register as `error_register`).

    Raises ValueError when the frame is shorter than its mapping or its check value does not match.
    """
    if not pdo.check_ok(pdo_map, data, node_id):
        raise ValueError(f"{pdo_map.name}: check value does not match (corrupt, or from another node)")
    out: dict[str, Any] = {}
    for (index, subindex), value in pdo.unpack(pdo_map, data).items():
        if index in TELEGRAM_OBJECTS:
            out[TELEGRAM_OBJECTS[index]] = value
        elif index == ZONE_PEOPLE:
            out.setdefault("zone_people", {})[subindex - 1] = value
        elif index == FENCE_COUNTS:  # {fence: (in, out)}, with 0 for a direction not mapped
            fence, direction = divmod(subindex - 1, 2)
            counts = list(out.setdefault("fence_counts", {}).get(fence, (0, 0)))
            counts[direction] = value
            out["fence_counts"][fence] = tuple(counts)
        elif index == ERROR_REGISTER:
            out["error_register"] = value
    return out
