"""What a publisher may see of the running gateway and what it may ask of it.

A publisher (Modbus, CANopen, web, OPC UA, MQTT) gets one `PublisherContext`: the profile, the event log,
a read-only `GatewayView` whose `snapshot()` returns immutable dataclasses, and `GatewayCommands`, the
explicit command callables. Nothing else of the runtime is reachable from a publisher: no attribute
reflection, no private member of another class. The snapshot is built on the runtime's loop, cheaply
(no copies of frames: the pixels of `frame` must be treated as read-only).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from gateway.commands import CommandInbox
from gateway.faults import fault_names
from gateway.profile import Profile, ProfileError
from gateway.telegram import SafetyState

if TYPE_CHECKING:
    from gateway.frame import Frame
    from gateway.telegram import Telegram


@dataclass(frozen=True, slots=True)
class PublisherStats:
    """Base of every publisher's counters (each publisher subclasses it with its own fields)."""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True, slots=True)
class ProfileIdentity:
    """Which configuration is in force: what the PLC sees in registers 8-9 and the teach-in model."""

    name: str
    crc32: int  # Profile.crc32()
    teach_crc: int  # CRC-32 of the taught cell model's sha256, 0 = none
    teach_sha256: str | None
    path: str | None  # where the zone editor saves; None = in memory only


@dataclass(frozen=True, slots=True)
class ZoneView:
    """One zone of the active set, placed on the frame (telegram bit order)."""

    index: int
    name: str
    role: str  # protective / warning / monitor
    points: tuple[tuple[float, float], ...]  # pixel polygon


@dataclass(frozen=True, slots=True)
class BlobView:
    """One tracked warm blob of the last detection."""

    track_id: int
    x: float
    y: float
    bbox: tuple[int, int, int, int]
    peak_c: float
    people: int


@dataclass(frozen=True, slots=True)
class TeachView:
    """Teach-in: the taught model in use and a run in progress."""

    running: bool
    started_t: float | None  # safety-clock time the running teach-in started
    duration_s: float  # detector.presence.teach_duration_s
    elapsed_s: float
    info: Mapping[str, Any]  # Pipeline.teach_info(): mode, sha256, crc32, frames, duration_s, taught_at, path, problem


@dataclass(frozen=True, slots=True)
class LoopStats:
    """Counters and rates of the running loop."""

    frames: int = 0
    telegrams: int = 0
    captured: int = 0
    dropped: int = 0
    watchdog_stops: int = 0
    late_telegrams: int = 0
    source_errors: int = 0
    fps: float = 0.0
    uptime_s: float = 0.0
    processing_p99_us: float = 0.0
    last_publish: float | None = None  # monotonic time of the last telegram, None = none yet


@dataclass(frozen=True, slots=True)
class CameraHealth:
    """One camera's stream health, as the PLC reads it (the per-camera Modbus block, /metrics, the web
    page). Cheap to build: no pixels. `fault_bits` are the camera's own (its image path: NO_FRAME,
    FROZEN_STREAM, CAMERA_LOST, ...), latched as a cell latches them."""

    index: int  # profile order of `cameras:` (0 in a one-camera profile)
    name: str
    fps: float = 0.0
    frame_age_ms: float = 0.0  # now - capture time of its last frame (0 before the first frame)
    frames: int = 0  # frames processed
    dropped: int = 0  # frames the loop never took (the newest won)
    fault_bits: int = 0
    ready: bool = False  # its detector has warmed up
    serial: str = ""  # the board's serial when the source knows it ("" = unknown)
    source_kind: str = ""


@dataclass(frozen=True, slots=True)
class CameraView:
    """One camera as the web page shows it: its health, image, zones of its active set, blobs, teach-in."""

    health: CameraHealth
    shape: tuple[int, int]  # (height, width) of its frames
    frame: Frame | None  # its last frame (read-only)
    active_zone_set: int  # the camera's zone set in use (docs/cells.md: which one a shared camera uses)
    zones: tuple[ZoneView, ...]
    blobs: tuple[BlobView, ...]
    teach: TeachView
    cells: tuple[str, ...]  # the cells it covers (a fault of this camera STOPs exactly these)


@dataclass(frozen=True, slots=True)
class CellView:
    """One cell: its addresses, the cameras it is made of and its last telegram."""

    index: int  # profile order of `cells:` (Telegram.cell)
    name: str
    modbus_unit_id: int
    canopen_node_id: int
    cameras: tuple[str, ...]
    telegram: Telegram | None
    active_zone_set: int
    zone_names: tuple[str, ...]  # cell zones of the active set, telegram bit order
    zone_roles: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class GatewaySnapshot:
    """Everything a publisher may read, taken at one instant."""

    now: float  # the safety clock
    telegram: Telegram | None
    profile: Profile
    identity: ProfileIdentity
    shape: tuple[int, int]  # (height, width) of the frames the zones are placed on
    frame: Frame | None  # the last frame (read-only)
    active_zone_set: int
    zones: tuple[ZoneView, ...]  # of the active set
    blobs: tuple[BlobView, ...]
    teach: TeachView
    stats: LoopStats
    publishers: Mapping[str, PublisherStats] = field(default_factory=dict)
    # Several cameras and cells (docs/cells.md). `telegram`, `frame`, `zones`, `blobs`, `teach` and
    # `active_zone_set` above are those of cell 0 / camera 0, as in a one-camera profile.
    cameras: tuple[CameraView, ...] = ()
    cells: tuple[CellView, ...] = ()


class GatewayView(Protocol):
    """Read-only access to the running gateway."""

    def snapshot(self) -> GatewaySnapshot: ...

    def camera_health(self) -> tuple[CameraHealth, ...]:
        """Every camera's stream health now, in profile order (cheap: for a Modbus read, a TPDO)."""
        ...


def telegram_dict(t: Telegram) -> dict[str, Any]:
    """A telegram as JSON-ready data: the fields, the registers, and decoded names (/status, the web page)."""
    return {
        "state": SafetyState(t.state).name,
        "zone_clear_bits": t.zone_clear_bits,
        "fault_bits": t.fault_bits,
        "faults": fault_names(t.fault_bits),
        "counter": t.counter,
        "people": t.people,
        "flags": t.flags,
        "frame_age_ms": t.frame_age_ms,
        "processing_us": t.processing_us,
        "profile_crc": f"{t.profile_crc:#010x}",
        "zone_people": list(t.zone_people),
        "crc": f"{t.crc:#010x}",
        "registers": t.registers(),
        "reason": t.reason,
    }


def status_dict(snap: GatewaySnapshot) -> dict[str, Any]:
    """/status as plain data: the telegram, the loop figures, the profile identity, every publisher's stats
    (Gateway.status() and the web page's /status both use this; the web adds its own keys)."""
    t = snap.telegram
    return {
        "telegram": telegram_dict(t) if t else None,
        "fps": round(snap.stats.fps, 2),
        "frames": snap.stats.frames,
        "dropped": snap.stats.dropped,
        "telegrams": snap.stats.telegrams,
        "uptime_s": round(snap.stats.uptime_s, 1),
        "profile": {"name": snap.identity.name, "crc32": f"{snap.identity.crc32:#010x}"},
        "publishers": {name: stats.as_dict() for name, stats in snap.publishers.items()},
        "cameras": [camera_health_dict(c.health) for c in snap.cameras],
        "cells": [cell_dict(c) for c in snap.cells],
    }


def camera_health_dict(h: CameraHealth) -> dict[str, Any]:
    """One camera's stream health as JSON-ready data (/status "cameras")."""
    return {"index": h.index, "name": h.name, "fps": round(h.fps, 2), "frame_age_ms": round(h.frame_age_ms, 1),
            "frames": h.frames, "dropped": h.dropped, "fault_bits": h.fault_bits,
            "faults": fault_names(h.fault_bits), "ready": h.ready, "serial": h.serial,
            "source_kind": h.source_kind}


def cell_dict(c: CellView) -> dict[str, Any]:
    """One cell as JSON-ready data (/status "cells"): its addresses, cameras, zones and last telegram."""
    return {"index": c.index, "name": c.name, "modbus_unit_id": c.modbus_unit_id,
            "canopen_node_id": c.canopen_node_id, "cameras": list(c.cameras), "active_zone_set": c.active_zone_set,
            "zones": [{"name": n, "role": r} for n, r in zip(c.zone_names, c.zone_roles, strict=False)],
            "telegram": telegram_dict(c.telegram) if c.telegram is not None else None}


def _unsupported_profile(new: Profile, origin: str) -> None:
    raise ProfileError("profile changes are not supported here (no running gateway)")


def _no_refusal() -> str:
    return ""


class GatewayCommands:
    """Everything a publisher may ask of the gateway.

    The request methods have the names of `CommandInbox`'s, so a publisher treats this as its inbox; the
    safety logic decides at the next step. `reset_refusal()` / `teach_refusal()` say at once why a reset or
    a teach-in would be refused now ('' = it would be accepted), for protocols that answer a command
    synchronously (an SDO abort, an OPC UA status code). `apply_profile(new, origin)` makes a changed
    profile take effect everywhere (raises ProfileError when it is refused).
    """

    def __init__(self, inbox: CommandInbox | None = None, *,
                 apply_profile: Callable[[Profile, str], None] | None = None,
                 reset_refusal: Callable[[], str] | None = None,
                 teach_refusal: Callable[[], str] | None = None,
                 cells: Sequence[GatewayCommands] = (),
                 cameras: Mapping[str, GatewayCommands] | None = None) -> None:
        self.inbox = inbox if inbox is not None else CommandInbox()
        self._apply_profile = apply_profile or _unsupported_profile
        self._reset_refusal = reset_refusal or _no_refusal
        self._teach_refusal = teach_refusal or _no_refusal
        # Per cell (index = Telegram.cell): reset, zone set, lifesign, external fault, and teach/FFC of every
        # camera of that cell. Empty = one cell, which is this object itself (`cell(0)` is `self`).
        self._cells: tuple[GatewayCommands, ...] = tuple(cells)
        # Per camera name: teach-in and FFC of that camera alone (the web page's per-camera buttons).
        self._cameras: dict[str, GatewayCommands] = dict(cameras or {})

    def cell(self, index: int) -> GatewayCommands:
        """The commands of cell `index` (raises IndexError for a cell that does not exist)."""
        if not self._cells:
            if index != 0:
                raise IndexError(f"no cell {index}: this gateway has one cell")
            return self
        return self._cells[index]

    def camera(self, name: str) -> GatewayCommands:
        """The commands of one camera (teach-in, FFC; raises KeyError for an unknown camera). In a
        one-camera profile every name but the camera's is unknown and the camera is this object."""
        if not self._cameras:
            return self
        return self._cameras[name]

    @property
    def cell_count(self) -> int:
        return len(self._cells) or 1

    # --- requests, acted on at the next safety step ---
    def request_reset(self, source: str) -> None:
        self.inbox.request_reset(source)

    def select_zone_set(self, index: int, source: str) -> None:
        self.inbox.select_zone_set(index, source)

    def request_ffc(self, source: str) -> None:
        self.inbox.request_ffc(source)

    def request_teach(self, action: str, source: str) -> None:
        self.inbox.request_teach(action, source)

    def set_lifesign(self, value: int, now: float) -> None:
        self.inbox.set_lifesign(value, now)

    def set_external_fault(self, source: str, bits: int) -> None:
        self.inbox.set_external_fault(source, bits)

    # --- answered at once ---
    def reset_refusal(self) -> str:
        return self._reset_refusal()

    def teach_refusal(self) -> str:
        return self._teach_refusal()

    def apply_profile(self, new: Profile, origin: str) -> None:
        self._apply_profile(new, origin)
