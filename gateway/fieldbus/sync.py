"""SYNC consumer (CiA 301): COB-ID 0x1005 and what each PDO transmission type does on a SYNC.

Pure code. Transmission types: 0 = acyclic synchronous (sent on the SYNC after a change), 1-240 = cyclic
synchronous (every n-th SYNC), 241-251 reserved, 252/253 = RTR only (not supported: no remote frames),
254/255 = event-driven (on change and on the event timer; the SYNC plays no part).
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_COB_ID = 0x80
GENERATE_BIT = 1 << 30  # "this node produces SYNC": refused, the node is a consumer only
EVENT_TYPES = (254, 255)


def transmission_type_ok(value: int, tx: bool) -> bool:
    """Types the node supports: 0-240 and 254/255 (for RPDOs 0-240 mean: applied at the next SYNC)."""
    return 0 <= value <= 240 or value in EVENT_TYPES


def is_synchronous(transmission_type: int) -> bool:
    return 0 <= transmission_type <= 240


@dataclass
class SyncCounter:
    """Per TPDO: whether this SYNC is the one it goes out on."""

    transmission_type: int = 255
    count: int = 0

    def on_sync(self, changed: bool) -> bool:
        """True when the TPDO is to be sent on this SYNC."""
        t = self.transmission_type
        if t == 0:
            return changed
        if 1 <= t <= 240:
            self.count += 1
            if self.count >= t:
                self.count = 0
                return True
        return False

    def reset(self) -> None:
        self.count = 0


def sync_cob_id(value: int) -> int:
    return value & 0x7FF
