"""EMCY (CiA 301 emergency): messages for fault changes, the error register and the error history 0x1003.

Pure code: `fault_change_messages(old, new)` says what to send when the telegram's fault bits change;
`ErrorHistory` is the content of 0x1003 (newest first).
"""

from __future__ import annotations

import struct
from collections import deque
from dataclasses import dataclass, field

from gateway.faults import FAULT_INFO, Fault, error_register

EMCY_BASE = 0x080
ERROR_RESET = 0x0000
PDO_LENGTH_ERROR = 0x8210  # CiA 301: PDO not processed due to length error
HISTORY_DEPTH = 8


def emcy_cob_id(node_id: int) -> int:
    return EMCY_BASE + node_id


@dataclass(frozen=True, slots=True)
class EmcyMessage:
    """One emergency message: error code, error register, and our 5 manufacturer bytes (fault bits)."""

    code: int
    register: int
    fault_bits: int = 0  # all faults active after this change
    changed_bits: int = 0  # the faults this message is about

    def payload(self) -> bytes:
        """8 bytes: code u16, register u8, then fault bits u16, changed bits u16, 0 (all little-endian)."""
        return struct.pack("<HBHHB", self.code & 0xFFFF, self.register & 0xFF,
                           self.fault_bits & 0xFFFF, self.changed_bits & 0xFFFF, 0)


def decode_payload(data: bytes | bytearray) -> EmcyMessage:
    """The inverse of `EmcyMessage.payload` (for controllers and tests)."""
    code, register, faults, changed, _ = struct.unpack("<HBHHB", bytes(data))
    return EmcyMessage(code, register, faults, changed)


def emcy_code(bit: int) -> int:
    """EMCY code of one fault bit; an unknown bit is a generic error (0x1000)."""
    try:
        return FAULT_INFO[Fault(bit)].emcy_code
    except (ValueError, KeyError):
        return 0x1000


def fault_change_messages(old_bits: int, new_bits: int) -> list[EmcyMessage]:
    """The EMCY messages for a change of fault bits, lowest bit first.

    Faults that cleared send one 0x0000 "error reset" with the error register of what remains (CiA 301),
    so it reads 0x0000 with register 0 when all are gone; then each raised fault sends its own code.
    """
    messages = []
    raised = new_bits & ~old_bits
    cleared = old_bits & ~new_bits
    if cleared:  # first, so that a consumer that forgets all active errors on a reset keeps the new ones
        remaining = old_bits & new_bits
        messages.append(EmcyMessage(ERROR_RESET, error_register(remaining), remaining, cleared))
    register = error_register(new_bits)
    for n in range(16):
        bit = 1 << n
        if raised & bit:
            messages.append(EmcyMessage(emcy_code(bit), register, new_bits, bit))
    return messages


@dataclass
class ErrorHistory:
    """0x1003 pre-defined error field: up to 8 entries, sub-index 1 the newest."""

    depth: int = HISTORY_DEPTH
    entries: list[int] = field(default_factory=list)

    def record(self, message: EmcyMessage) -> bool:
        """Keep an error (not an error reset): bits 0-15 the code, bits 16-31 the fault bits then active.

        An entry identical to the newest one is not entered again (False), so a repeating error cannot
        push the earlier, different errors out of the history.
        """
        if message.code == ERROR_RESET:
            return False
        entry = ((message.fault_bits & 0xFFFF) << 16) | (message.code & 0xFFFF)
        if self.entries and self.entries[0] == entry:
            return False
        self.entries.insert(0, entry)
        del self.entries[self.depth:]
        return True

    def clear(self) -> None:
        self.entries.clear()

    def __len__(self) -> int:
        return len(self.entries)

    def entry(self, subindex: int) -> int | None:
        """Value of sub-index 1..depth, None when there is no such entry."""
        if 1 <= subindex <= len(self.entries):
            return self.entries[subindex - 1]
        return None


QUEUE_DEPTH = 32  # EMCYs waiting for the inhibit time; beyond it the oldest waiting one is dropped (counted)


@dataclass
class EmcyProducer:
    """EMCY transmission with the inhibit time of 0x1015: messages wait, in order, none closer than it."""

    inhibit_s: float = 0.0
    last_sent: float | None = None
    queue: deque = field(default_factory=lambda: deque(maxlen=QUEUE_DEPTH))
    dropped: int = 0

    def offer(self, message: EmcyMessage) -> None:
        if len(self.queue) == self.queue.maxlen:
            self.dropped += 1
        self.queue.append(message)

    def due(self, now: float) -> EmcyMessage | None:
        """The next message to send now, if the inhibit time allows one."""
        if not self.queue:
            return None
        if self.last_sent is not None and now - self.last_sent < self.inhibit_s:
            return None
        self.last_sent = now
        return self.queue.popleft()

    def next_wake(self) -> float | None:
        if not self.queue:
            return None
        return (self.last_sent or 0.0) + self.inhibit_s
