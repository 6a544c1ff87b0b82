"""Heartbeat (CiA 301): producer period (0x1017) and the consumer that watches the controller (0x1016).

Pure code: the publisher's asyncio tasks ask these objects when to send and whether the controller is lost.
"""

from __future__ import annotations

from dataclasses import dataclass

HEARTBEAT_BASE = 0x700


def heartbeat_cob_id(node_id: int) -> int:
    return HEARTBEAT_BASE + node_id


VALID_STATES = frozenset((0x00, 0x04, 0x05, 0x7F))


def is_heartbeat(data: bytes | bytearray) -> bool:
    """A heartbeat (or boot-up) frame: exactly one byte holding an NMT state. Others do not keep a node alive."""
    return len(data) == 1 and (data[0] & 0x7F) in VALID_STATES


def encode_consumer_entry(node_id: int | None, timeout_ms: int) -> int:
    """0x1016 sub-entry: node ID in bits 16-22, timeout in ms in bits 0-15 (0 = disabled)."""
    if not node_id or not timeout_ms:
        return 0
    return ((node_id & 0x7F) << 16) | (timeout_ms & 0xFFFF)


def decode_consumer_entry(value: int) -> tuple[int, int]:
    """(node ID, timeout ms) of a 0x1016 sub-entry; (0, 0) when disabled."""
    node_id = (value >> 16) & 0xFF
    timeout_ms = value & 0xFFFF
    if node_id == 0 or timeout_ms == 0:
        return 0, 0
    return node_id, timeout_ms


@dataclass
class HeartbeatSchedule:
    """Producer timing: beats on a fixed grid (start + k*period) so that jitter does not accumulate."""

    period_s: float
    next_t: float | None = None

    def restart(self, now: float) -> None:
        self.next_t = now + self.period_s if self.period_s > 0 else None

    def due(self, now: float) -> bool:
        return self.next_t is not None and now >= self.next_t

    def sent(self, now: float) -> None:
        if self.next_t is None:
            return
        self.next_t += self.period_s
        if self.next_t <= now:  # fell behind (a stalled loop): resume from now instead of bursting
            self.next_t = now + self.period_s


@dataclass
class HeartbeatConsumer:
    """Watches one producer's heartbeat; lost when nothing came for `timeout_s`.

    Fail-safe deviation from CiA 301 (which arms the consumer on the first heartbeat): the watch is armed
    from the moment it is configured, so a controller that never appears is a loss too.
    """

    node_id: int
    timeout_s: float
    armed_t: float = 0.0
    last_t: float | None = None
    lost: bool = False

    @property
    def enabled(self) -> bool:
        return self.node_id != 0 and self.timeout_s > 0

    def arm(self, now: float) -> None:
        self.armed_t = now
        self.last_t = None
        self.lost = False

    def heard(self, now: float) -> bool:
        """A heartbeat arrived; True when this ends a loss."""
        self.last_t = now
        was_lost, self.lost = self.lost, False
        return was_lost

    def deadline(self) -> float:
        return (self.last_t if self.last_t is not None else self.armed_t) + self.timeout_s

    def check(self, now: float) -> bool:
        """True when the heartbeat has just been declared lost (once per loss)."""
        if not self.enabled or self.lost:
            return False
        if now > self.deadline():
            self.lost = True
            return True
        return False
