"""The command objects 0x2010-0x2013 (reset, zone set, FFC, teach-in), written by SDO or by RPDO1.

Each path keeps its own edge (a reset is a rising edge of 0x2010; an SDO write of 1 and an RPDO carrying 1 are
separate requests). A command goes to the gateway through `GatewayCommands`; a refused SDO write raises
`SdoAbort` with the reason (the RPDO path has no answer and ignores it). Every command is logged as a
`command` event.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from gateway.events import EventSink
from gateway.fieldbus import sdo_server as abort
from gateway.fieldbus.od import FFC_REQUEST, RESET_REQUEST, TEACH, ZONE_SET
from gateway.fieldbus.sdo_server import SdoAbort
from gateway.view import GatewayCommands

SOURCE = "canopen"
TEACH_START, TEACH_CANCEL = 1, 2


class CommandObjects:
    """What the controller last wrote to each command object, per path, and what it asked of the gateway."""

    def __init__(self, commands: GatewayCommands, events: EventSink | None,
                 zone_set_count: Callable[[], int]) -> None:
        self.commands = commands
        self.events = events
        self.zone_set_count = zone_set_count
        self._last: dict[tuple[str, int], int] = {}  # (via, index) -> last value
        self._rpdo_last: dict[int, int] = {}  # index -> value of the last RPDO1 (a cyclic RPDO repeats)

    def clear(self) -> None:
        """Reset node: every command object reads 0 again and the next 1 is a new edge."""
        self._last.clear()
        self._rpdo_last.clear()

    def value(self, index: int) -> int:
        """What an SDO upload of the object reads: the last value written by SDO (0 = none)."""
        return self._last.get(("sdo", index), 0)

    def on_rpdo(self, values: dict[tuple[int, int], int]) -> None:
        """RPDO1's values: only the objects that changed since the last RPDO1 are commands."""
        for (index, _sub), value in values.items():
            if self._rpdo_last.get(index) == value:
                continue
            self._rpdo_last[index] = value
            try:
                self.write(index, value, via="rpdo")
            except SdoAbort:
                pass  # the RPDO has no answer; the safety logic was told what it needs (CONFIG_ERROR)

    def write(self, index: int, value: int, via: str) -> None:
        """A write by SDO (`via` "sdo") or RPDO1 ("rpdo"). Raises SdoAbort for a refused write."""
        handler = _HANDLERS.get(index)
        if handler is None:
            raise SdoAbort(abort.UNSUPPORTED_ACCESS)
        handler(self, value, via)

    # --- the objects --------------------------------------------------------------------------------

    def _edge(self, index: int, value: int, via: str, what: str) -> None:
        """0x2010 reset, 0x2012 FFC: 0 or 1; a request on the rising edge."""
        if value > 1 and via == "sdo":
            raise SdoAbort(abort.VALUE_TOO_HIGH)
        value = 1 if value else 0
        previous = self._last.get((via, index), 0)
        self._last[(via, index)] = value
        if not value or previous:
            return
        source = f"{SOURCE} {via}"
        if what == "reset":
            refusal = self.commands.reset_refusal() if via == "sdo" else ""
            if refusal:  # the SDO answer says why; the edge is dropped, so the next write of 1 is a new request
                self._last[(via, index)] = 0
                self._event(what, value, via, refused=refusal)
                raise SdoAbort(abort.DEVICE_STATE, refusal)
            self.commands.request_reset(source)
        else:
            self.commands.request_ffc(source)
        self._event(what, value, via)

    def _reset(self, value: int, via: str) -> None:
        self._edge(RESET_REQUEST, value, via, "reset")

    def _ffc(self, value: int, via: str) -> None:
        self._edge(FFC_REQUEST, value, via, "ffc")

    def _zone_set(self, value: int, via: str) -> None:
        self._last[(via, ZONE_SET)] = value
        # forwarded even when the set does not exist: the safety logic raises CONFIG_ERROR (STOP)
        self.commands.select_zone_set(value, f"{SOURCE} {via}")
        self._event("zone_set", value, via)
        if value >= self.zone_set_count():
            raise SdoAbort(abort.VALUE_RANGE, "no such zone set")

    def _teach(self, value: int, via: str) -> None:
        if value not in (0, TEACH_START, TEACH_CANCEL):
            raise SdoAbort(abort.VALUE_RANGE)
        self._last[(via, TEACH)] = value
        if value == 0:
            return
        action = "start" if value == TEACH_START else "cancel"
        refusal = self.commands.teach_refusal() if action == "start" else ""
        if refusal:
            self._event("teach", value, via, refused=refusal)
            raise SdoAbort(abort.DEVICE_STATE, refusal)
        self.commands.request_teach(action, f"{SOURCE} {via}")
        self._event("teach", value, via)

    def _event(self, what: str, value: int, via: str, **extra: Any) -> None:
        if self.events is not None:
            self.events.emit("command", source=f"{SOURCE} {via}", command=what, value=value, via=via, **extra)


# index -> handler(objects, value, via)
_HANDLERS: dict[int, Callable[[CommandObjects, int, str], None]] = {
    RESET_REQUEST: CommandObjects._reset,
    ZONE_SET: CommandObjects._zone_set,
    FFC_REQUEST: CommandObjects._ffc,
    TEACH: CommandObjects._teach,
}
