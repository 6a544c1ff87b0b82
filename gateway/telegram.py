"""The status telegram: one per processed frame (and on every fault), and its one codec.

The register layout is a contract (docs/architecture, docs/modbus.md): Modbus input registers 0-27 are
exactly `Telegram.registers()`, and CANopen TPDOs are built from the same values. Zero is safe: an all-zero
block decodes as STOP, no zone clear, and fails its CRC check.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag

from gateway.config import MAX_ZONES  # the one definition (zones per set = zone slots of the telegram)

REGISTER_COUNT = 28
CRC_WORDS = 26  # registers 0..25 are covered by the CRC in 26..27


class SafetyState(IntEnum):
    """What the robot may do. 0 = STOP so that an all-zero register means stop."""

    STOP = 0
    SLOW = 1
    RUN = 2


class Flag(IntFlag):
    """Bits of register 5."""

    NONE = 0
    WAITING_FOR_RESET = 1 << 0
    FFC_IN_PROGRESS = 1 << 1
    WARMING_UP = 1 << 2
    FFC_IMMINENT = 1 << 3
    ZONE_SET_SWITCHING = 1 << 4
    TEACHING = 1 << 5  # a teach-in is running; the state is STOP meanwhile


@dataclass(frozen=True, slots=True)
class RegisterField:
    """One entry of the status block: where it is, how wide, what it means."""

    name: str
    address: int
    words: int
    meaning: str


# The one definition of the status block; the Modbus server, the CANopen mapping and docs/modbus.md use it.
STATUS_BLOCK: tuple[RegisterField, ...] = (
    RegisterField("state", 0, 1, "safety state: 0 = STOP, 1 = SLOW, 2 = RUN"),
    RegisterField("zone_clear_bits", 1, 1, "bit i = 1 when zone i (profile order) is clear; 0 = occupied or unknown"),
    RegisterField("fault_bits", 2, 1, "fault bits, 0 = no fault (see the fault table)"),
    RegisterField("counter", 3, 1, "sequence counter: +1 per telegram, wraps 65535 -> 1; 0 only before the first telegram"),
    RegisterField("people", 4, 1, "people count, all zones"),
    RegisterField("flags", 5, 1, "bit 0 waiting for reset, bit 1 FFC in progress, bit 2 warming up, bit 3 FFC imminent, bit 4 zone set switching, bit 5 teach-in running"),
    RegisterField("frame_age_ms", 6, 1, "age of the frame behind this telegram, ms (saturating at 65535)"),
    RegisterField("processing_us", 7, 1, "processing time of that frame, microseconds (saturating at 65535)"),
    RegisterField("profile_crc", 8, 2, "configuration identity: CRC-32 of the active profile, combined with the "
                  "taught cell model's SHA-256 when one is in use (config_identity), high word first"),
    RegisterField("zone_people", 10, 16, "people count per zone, zone i at register 10 + i"),
    RegisterField("crc", 26, 2, "CRC-32 (IEEE, zlib.crc32) of registers 0-25 as big-endian bytes, high word first"),
)


def _sat16(value: float) -> int:
    return max(0, min(0xFFFF, int(value)))


def next_counter(counter: int) -> int:
    """The sequence counter after `counter`: 1..65535, wrapping to 1 (0 only before the first telegram)."""
    return 1 if counter >= 0xFFFF else counter + 1


def registers_crc(words: list[int] | tuple[int, ...]) -> int:
    """CRC-32 of 16-bit words as they travel on the wire (big-endian)."""
    return zlib.crc32(struct.pack(f">{len(words)}H", *words)) & 0xFFFFFFFF


@dataclass(frozen=True, slots=True)
class Telegram:
    """What a cobot controller acts on: state, zone-clear bits, faults, counts, counter and CRC."""

    state: SafetyState = SafetyState.STOP
    zone_clear_bits: int = 0
    fault_bits: int = 0
    counter: int = 0
    people: int = 0
    flags: int = 0
    frame_age_ms: int = 0
    processing_us: int = 0
    profile_crc: int = 0
    zone_people: tuple[int, ...] = field(default=(0,) * MAX_ZONES)
    # Not on the wire: context for logs, the web page and metrics.
    reason: str = ""
    t: float = 0.0
    # Not in registers 0-27 nor in their CRC; publishers map them to registers/objects of their own.
    teach_crc: int = 0  # CRC-32 of the taught cell model in use, 0 = none
    active_zone_set: int = 0  # the zone set the safety logic uses now (the one source for every read-back)
    fence_counts: tuple[tuple[int, int], ...] = ()  # per profile fence: (in, out) since start, saturating 65535
    # Not on the wire: the cell this telegram is for (index into the profile's cells, profile order; 0 in a
    # one-cell profile). Every publisher gets every cell's telegrams and routes them by this index.
    cell: int = 0

    def data_words(self) -> list[int]:
        """Registers 0..25 (everything the CRC covers)."""
        zp = list(self.zone_people[:MAX_ZONES]) + [0] * (MAX_ZONES - len(self.zone_people))
        return [
            int(self.state) & 0xFFFF,
            self.zone_clear_bits & 0xFFFF,
            self.fault_bits & 0xFFFF,
            self.counter & 0xFFFF,
            _sat16(self.people),
            self.flags & 0xFFFF,
            _sat16(self.frame_age_ms),
            _sat16(self.processing_us),
            (self.profile_crc >> 16) & 0xFFFF,
            self.profile_crc & 0xFFFF,
            *(_sat16(n) for n in zp),
        ]

    def registers(self) -> list[int]:
        """The 28-register status block, CRC included."""
        words = self.data_words()
        crc = registers_crc(words)
        return words + [(crc >> 16) & 0xFFFF, crc & 0xFFFF]

    @property
    def crc(self) -> int:
        return registers_crc(self.data_words())


def config_identity(profile_crc: int, teach_sha256: bytes | None) -> int:
    """What registers 8-9 carry: the profile CRC, combined with the taught model's SHA-256 when there is one.

    A PLC that compares registers 8-9 with the value it was commissioned with sees a re-teach as a change.
    """
    if not teach_sha256:
        return profile_crc & 0xFFFFFFFF
    return zlib.crc32((profile_crc & 0xFFFFFFFF).to_bytes(4, "big") + bytes(teach_sha256)) & 0xFFFFFFFF


class TelegramError(ValueError):
    """A register block that is not a valid telegram (wrong length or CRC)."""


def decode(registers: list[int] | tuple[int, ...], *, check_crc: bool = True) -> Telegram:
    """Telegram from a 28-register block. Raises TelegramError on a bad length or CRC.

    With check_crc=False a block is decoded as it stands; an all-zero block then reads as STOP, nothing clear.
    """
    regs = list(registers)
    if len(regs) < REGISTER_COUNT:
        raise TelegramError(f"need {REGISTER_COUNT} registers, got {len(regs)}")
    regs = regs[:REGISTER_COUNT]
    if check_crc:
        expected = (regs[26] << 16) | regs[27]
        actual = registers_crc(regs[:CRC_WORDS])
        if expected != actual:
            raise TelegramError(f"CRC mismatch: block says {expected:#010x}, data gives {actual:#010x}")
    try:
        state = SafetyState(regs[0])
    except ValueError:
        state = SafetyState.STOP  # unknown is STOP
    return Telegram(
        state=state,
        zone_clear_bits=regs[1],
        fault_bits=regs[2],
        counter=regs[3],
        people=regs[4],
        flags=regs[5],
        frame_age_ms=regs[6],
        processing_us=regs[7],
        profile_crc=(regs[8] << 16) | regs[9],
        zone_people=tuple(regs[10:26]),
    )


def stop_telegram(reason: str, fault_bits: int = 0, flags: int = 0, profile_crc: int = 0,
                  counter: int = 0, t: float = 0.0) -> Telegram:
    """A STOP telegram with nothing clear (start-up, faults, shutdown)."""
    return Telegram(state=SafetyState.STOP, fault_bits=fault_bits, flags=flags, profile_crc=profile_crc,
                    counter=counter, reason=reason, t=t)
