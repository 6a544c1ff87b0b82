"""The publisher interface and the one table of publishers (as python-can's table of interfaces).

The runtime builds every publisher whose profile section is enabled from this table, hands it a
`PublisherContext` and otherwise knows none of them by name. Adding a publisher is one module and one
entry here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from gateway.plugins import load
from gateway.profile import Profile
from gateway.view import GatewayCommands, GatewayView, PublisherStats

if TYPE_CHECKING:
    from gateway.events import EventLog
    from gateway.telegram import Telegram


@dataclass(frozen=True, slots=True)
class PublisherContext:
    """What a publisher is built with."""

    profile: Profile
    commands: GatewayCommands
    events: EventLog
    view: GatewayView


class Publisher(Protocol):
    """Carries telegrams to the outside and commands from it."""

    name: str

    @classmethod
    def from_context(cls, context: PublisherContext) -> Publisher: ...

    async def start(self) -> None: ...

    def publish(self, telegram: Telegram) -> None:
        """Called on the loop for every telegram; must not block (O(1), no I/O wait)."""

    async def stop(self) -> None: ...

    def stats(self) -> PublisherStats: ...

    def linger_s(self) -> float:
        """How long the final STOP telegram must still be served before `stop()` (0 = no need)."""

    def apply_profile(self, profile: Profile) -> None:
        """A changed profile took effect (zone editor, SDO write): follow it."""


@dataclass(frozen=True, slots=True)
class PublisherEntry:
    """One row of the table: where the class is and when the profile enables it."""

    target: str  # "package.module:Class"
    enabled: Callable[[Profile], bool]


PUBLISHERS: dict[str, PublisherEntry] = {
    "modbus": PublisherEntry("gateway.fieldbus.modbus:ModbusPublisher", lambda p: p.modbus.enabled),
    "canopen": PublisherEntry("gateway.fieldbus.canopen:CanopenPublisher", lambda p: p.canopen.enabled),
    "opcua": PublisherEntry("gateway.fieldbus.opcua:OpcuaPublisher", lambda p: p.opcua.enabled),
    "mqtt": PublisherEntry("gateway.fieldbus.mqtt:MqttPublisher", lambda p: p.mqtt.enabled),
    "web": PublisherEntry("gateway.web.server:WebServer", lambda p: p.web.enabled),
}


def build_publishers(context: PublisherContext, enabled: dict[str, bool] | None = None) -> list[Publisher]:
    """Every publisher the profile enables (`enabled` overrides the profile per name), in table order."""
    out: list[Publisher] = []
    for name, entry in PUBLISHERS.items():
        on = entry.enabled(context.profile) if enabled is None or name not in enabled else enabled[name]
        if on:
            out.append(load(entry.target).from_context(context))
    return out
