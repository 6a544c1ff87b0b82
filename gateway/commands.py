"""Commands from the PLC or the controller (Modbus, CANopen, web), collected between two frames.

Publishers write into a `CommandInbox` (one per cell, one per camera when there are several; docs/cells.md);
the runtime takes a `Commands` snapshot before each safety step.
Everything runs on the runtime's asyncio loop; a lock keeps it safe for the capture thread and tests too.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

TEACH_ACTIONS = ("start", "cancel")


@dataclass(frozen=True, slots=True)
class Commands:
    """What was asked since the last safety step."""

    reset: bool = False  # a rising edge of a reset request was seen
    reset_source: str = ""
    zone_set: int | None = None  # requested zone set index, None = no change requested
    zone_set_source: str = ""
    ffc_request: bool = False
    ffc_source: str = ""
    plc_lifesign: int | None = None  # latest PLC life-sign value, None = never written
    plc_lifesign_changed_t: float | None = None  # time of the last change of that value
    external_faults: int = 0  # fault bits raised by a publisher (e.g. CAN heartbeat consumer)
    teach: str | None = None  # "start" (the requester confirms the cell is empty, machinery cycling) or "cancel"
    teach_source: str = ""


class CommandInbox:
    """Thread-safe mailbox of commands; `take()` returns and clears the edge-triggered ones."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._reset = False
        self._reset_source = ""
        self._zone_set: int | None = None
        self._zone_set_source = ""
        self._ffc = False
        self._ffc_source = ""
        self._lifesign: int | None = None
        self._lifesign_t: float | None = None
        self._external: dict[str, int] = {}  # source -> the fault bits it reports now
        self._teach: str | None = None
        self._teach_source = ""

    def request_reset(self, source: str) -> None:
        with self._lock:
            self._reset = True
            self._reset_source = source

    def select_zone_set(self, index: int, source: str) -> None:
        with self._lock:
            self._zone_set = index
            self._zone_set_source = source

    def request_ffc(self, source: str) -> None:
        with self._lock:
            self._ffc = True
            self._ffc_source = source

    def request_teach(self, action: str, source: str) -> None:
        """A teach-in `start` (the requester confirms: the cell is empty, the machinery runs its normal cycle)
        or `cancel`. The latest request between two safety steps wins."""
        if action not in TEACH_ACTIONS:
            raise ValueError(f"teach action {action!r} is unknown; allowed: {', '.join(TEACH_ACTIONS)}")
        with self._lock:
            self._teach = action
            self._teach_source = source

    def set_lifesign(self, value: int, now: float) -> None:
        with self._lock:
            if value != self._lifesign:
                self._lifesign = value
                self._lifesign_t = now

    def set_external_fault(self, source: str, bits: int) -> None:
        """Fault bits that `source` currently reports (0 clears them)."""
        with self._lock:
            self._external[source] = bits

    def take(self) -> Commands:
        with self._lock:
            external = 0
            for bits in self._external.values():
                external |= bits
            cmds = Commands(
                reset=self._reset, reset_source=self._reset_source,
                zone_set=self._zone_set, zone_set_source=self._zone_set_source,
                ffc_request=self._ffc, ffc_source=self._ffc_source,
                plc_lifesign=self._lifesign, plc_lifesign_changed_t=self._lifesign_t,
                external_faults=external,
                teach=self._teach, teach_source=self._teach_source,
            )
            self._teach = None
            self._reset = False
            self._zone_set = None
            self._ffc = False
            return cmds
