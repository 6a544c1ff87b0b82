"""Frame sources behind one small interface, chosen by `source.kind` in the profile.

A source is opened once, then `read(timeout)` returns the next Frame, None when nothing came within
`timeout` seconds (the watchdog then stops the machine), or raises:
- `EndOfStream` when a finite recording is over,
- `SourceError` when the device failed (disconnect); the runtime counts it as a fault, not a crash.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from gateway.config import PluginConfig, PluginSections
from gateway.frame import Frame
from gateway.plugins import lookup

if TYPE_CHECKING:
    from gateway.events import EventLog


class SourceError(RuntimeError):
    """The source failed (device gone, I/O error). The gateway goes to STOP and may retry."""


class EndOfStream(Exception):
    """A finite recording has no more frames."""


class ZoneOutline(Protocol):
    """A zone as a source that reports ground truth per zone needs it (gateway.profile.ZoneConfig is one)."""

    name: str
    normalized: bool

    def points(self) -> list[tuple[float, float]]: ...


class FrameSource(Protocol):
    """What every source provides."""

    kind: str
    fps: float
    realtime: bool  # frame times are monotonic capture times (a camera, a paced replay); False = virtual time
    config_model: ClassVar[type[PluginConfig] | None]  # its own section, source.<kind>

    @classmethod
    def from_config(cls, config: Any, *, zones: Sequence[ZoneOutline] = (),
                    events: EventLog | None = None) -> FrameSource:
        """Build it (not open) from its section (an instance of `config_model`); `zones` for ground truth per
        zone, `events` for the gateway's event log."""

    @classmethod
    def frame_shape(cls, config: Any) -> tuple[int, int] | None:
        """(height, width) of the frames it will deliver, as far as its section tells before it opens (the
        layout check places the zones on it); None = not known until the first frame."""

    def open(self) -> None: ...

    def read(self, timeout: float) -> Frame | None: ...

    def close(self) -> None: ...

    def request_ffc(self) -> bool:
        """Start a flat-field correction now (a PLC's FFC request); False when this source cannot."""


# kind -> "module:Class"; adding a source is one new module and one entry here (the profile's
# source.kind and source.<kind> follow). The first is the default.
SOURCES: dict[str, str] = {
    "synthetic": "gateway.sources.synthetic:SyntheticSource",
    "replay": "gateway.sources.replay:ReplaySource",
    "purethermal": "gateway.sources.purethermal:PureThermalSource",
    "floor": "gateway.sources.multiview:FloorSource",
}


def source_class(kind: str) -> type[FrameSource]:
    """The class registered as `kind` (ValueError listing the allowed kinds when there is none)."""
    cls: type[FrameSource] = lookup(SOURCES, kind, "source")
    return cls


def make_source(config: PluginSections, zones: Sequence[ZoneOutline] | None = None,
                events: EventLog | None = None) -> FrameSource:
    """Build (not open) the source named by config.kind from its section.

    `zones` (the profile's zone list) goes to sources that report ground truth per zone (synthetic);
    `events` is the gateway's event log (the camera's discovery and recovery steps go there).
    """
    return source_class(config.kind).from_config(config.selected(), zones=tuple(zones or ()), events=events)
