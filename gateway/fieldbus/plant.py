"""The plant view of one gateway: identity, cell and camera names, and what a cell's state looks like.

One place for what OPC UA and MQTT both publish: the OPC UA information model (`opcua_model`), the MQTT
state JSON (`mqtt`) and `thermal-gateway fleet` read these functions. Pure code, no I/O but /etc/machine-id.

Cells and cameras (issue 15) come from `gateway.cells.layout_of(profile)`, the one place that says which a
profile runs; `layout(profile)` turns that into the names the plant sees. Today's one-camera profile
(no `cameras:` / `cells:` keys) keeps the names its topics and OPC UA nodes always had: `cell1`, `camera1`.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass
from typing import Any

from gateway import __version__
from gateway.cells import layout_of
from gateway.faults import FAULTS, Fault, fault_names
from gateway.profile import Profile
from gateway.telegram import Flag, SafetyState, Telegram
from gateway.view import CameraHealth

MANUFACTURER = "Thermal Gateway project"
MODEL = "thermal-gateway for FLIR Lepton 3.5 / PureThermal2"
PRODUCT_CODE = "TG-L35"
HARDWARE_REVISION = "FLIR Lepton 3.5 on PureThermal2"
DEFAULT_CELL = "cell1"
DEFAULT_CAMERA = "camera1"
STATE_SCHEMA = 1  # version of the MQTT state JSON (docs/plant.md)

# The faults that say something about the camera stream (per camera: stream health)
CAMERA_FAULTS = int(Fault.NO_FRAME | Fault.FROZEN_STREAM | Fault.INVALID_FRAME | Fault.FFC_BLIND
                    | Fault.CAMERA_TAMPERED | Fault.CAMERA_LOST | Fault.CAMERA_OVERHEAT)


@dataclass(frozen=True, slots=True)
class Identity:
    """Who this gateway is (OPC UA for Devices names; the MQTT client id and gateway id derive from it)."""

    manufacturer: str
    model: str
    product_code: str
    serial: str
    software_revision: str
    hardware_revision: str
    gateway_id: str


def device_serial(profile: Profile) -> str:
    """The device serial: canopen.serial_number when set, else from /etc/machine-id, else the host name."""
    from gateway.fieldbus.canopen import machine_serial  # the one definition the CANopen 0x1018 uses

    number = profile.canopen.serial_number
    if number is None:
        number = machine_serial()
    if number:
        return f"{number:08X}"
    return "".join(c for c in socket.gethostname() if c.isalnum() or c in "-_.")[:32] or "unknown"


def identity(profile: Profile) -> Identity:
    serial = device_serial(profile)
    gateway_id = profile.mqtt.gateway_id or f"tg-{serial.lower()}"
    return Identity(MANUFACTURER, MODEL, PRODUCT_CODE, serial, __version__, HARDWARE_REVISION, gateway_id)


@dataclass(frozen=True, slots=True)
class PlantCell:
    """One cell as OPC UA and MQTT show it: its index (Telegram.cell), its plant name, the zone names and
    roles of each of its zone sets (telegram bit order) and the plant names of its cameras."""

    index: int
    name: str
    zone_names: tuple[tuple[str, ...], ...]
    zone_roles: tuple[tuple[str, ...], ...]
    cameras: tuple[str, ...]

    def zones(self, zone_set: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """(names, roles) of one zone set; empty for a set that does not exist."""
        if not 0 <= zone_set < len(self.zone_names):
            return (), ()
        return self.zone_names[zone_set], self.zone_roles[zone_set]


@dataclass(frozen=True, slots=True)
class PlantCamera:
    """One camera: its plant name and its name in the gateway (CameraHealth.name, GatewayCommands.camera)."""

    index: int
    name: str
    key: str
    cells: tuple[str, ...]  # plant names of the cells it covers


@dataclass(frozen=True, slots=True)
class PlantLayout:
    """The cells and cameras of one gateway, in profile order."""

    cells: tuple[PlantCell, ...]
    cameras: tuple[PlantCamera, ...]

    def cell(self, index: int) -> PlantCell | None:
        return self.cells[index] if 0 <= index < len(self.cells) else None

    def camera_by_key(self, key: str) -> PlantCamera | None:
        return next((c for c in self.cameras if c.key == key), None)

    def cell_name(self, value: object) -> str:
        """The plant name of the cell an event names (its index or its name); cell 0 when it names none."""
        if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(self.cells):
            return self.cells[value].name
        if isinstance(value, str) and value:
            return next((c.name for c in self.cells if c.name == value), value)
        return self.cells[0].name


def _declares_cells(profile: Profile) -> bool:
    """Whether the profile lists `cameras:`/`cells:` (issue 15) rather than today's one-camera keys."""
    return bool(profile.cameras or profile.cells)


def layout(profile: Profile) -> PlantLayout:
    """The plant names of the profile's cells and cameras (from `gateway.cells.layout_of`)."""
    implicit = not _declares_cells(profile)
    try:
        lay = layout_of(profile)
    except ValueError:  # a profile without zones (a bare Profile(), e.g. the NodeSet2 export) has no cell
        if not implicit:  # plan yet; a profile with `cells:` was checked when it loaded
            raise
        return PlantLayout((PlantCell(0, DEFAULT_CELL, ((),), ((),), (DEFAULT_CAMERA,)),),
                           (PlantCamera(0, DEFAULT_CAMERA, "camera", (DEFAULT_CELL,)),))
    plans = lay.plans()
    cam_names = {c.name: (DEFAULT_CAMERA if implicit else c.name) for c in lay.cameras}
    cells = tuple(PlantCell(
        index=i, name=DEFAULT_CELL if implicit else plan.name,
        zone_names=tuple(tuple(z.name for z in zones) for zones in plan.sets),
        zone_roles=tuple(tuple(z.role for z in zones) for zones in plan.sets),
        # (today's one camera covers its one cell, even when the cell has no zone)
        cameras=tuple(cam_names.values()) if implicit else tuple(cam_names[c] for c in plan.cameras))
        for i, plan in enumerate(plans))
    cameras = tuple(PlantCamera(index=i, name=cam_names[c.name], key=c.name,
                                cells=tuple(cell.name for cell in cells if cam_names[c.name] in cell.cameras))
                    for i, c in enumerate(lay.cameras))
    return PlantLayout(cells, cameras)


def cell_names(profile: Profile) -> list[str]:
    """The cells this gateway watches, by plant name, in profile order."""
    return [c.name for c in layout(profile).cells]


def camera_names(profile: Profile) -> list[str]:
    """The cameras this gateway reads, by plant name, in profile order."""
    return [c.name for c in layout(profile).cameras]


def health_word(fault_bits: int, flags: int = 0) -> str:
    """`ok`, `ffc` (flat-field correction, blind for a moment) or `fault` (a camera fault is active)."""
    bits = fault_bits & CAMERA_FAULTS
    if bits & ~int(Fault.FFC_BLIND):
        return "fault"
    if bits or flags & int(Flag.FFC_IN_PROGRESS):
        return "ffc"
    return "ok"


def camera_health(t: Telegram) -> str:
    """The stream health word of the camera behind a one-camera cell's telegram."""
    return health_word(t.fault_bits, t.flags)


@dataclass(frozen=True, slots=True)
class CameraStatus:
    """One camera's stream health as MQTT (JSON: `as_dict`) and OPC UA (its camera object) show it."""

    camera: str
    health: str  # ok / ffc / fault
    fps: float
    frame_age_ms: int
    frames: int
    dropped: int
    faults: tuple[str, ...]
    ready: bool
    serial: str
    cells: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        return {"camera": self.camera, "health": self.health, "fps": self.fps, "frame_age_ms": self.frame_age_ms,
                "frames": self.frames, "dropped": self.dropped, "faults": list(self.faults), "ready": self.ready,
                "serial": self.serial, "cells": list(self.cells)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CameraStatus:
        return cls(str(d["camera"]), str(d["health"]), float(d["fps"]), int(d["frame_age_ms"]), int(d["frames"]),
                   int(d["dropped"]), tuple(str(f) for f in d["faults"]), bool(d["ready"]), str(d["serial"]),
                   tuple(str(c) for c in d["cells"]))

    def signature(self) -> tuple:
        """What makes a new health worth sending at once (its frame age and counts alone do not)."""
        return (self.health, self.faults, self.ready, self.serial)


def camera_status(camera: PlantCamera, h: CameraHealth) -> CameraStatus:
    """One camera's stream health (from GatewayView.camera_health())."""
    return CameraStatus(camera.name, health_word(h.fault_bits), round(float(h.fps), 1),
                        int(min(max(h.frame_age_ms, 0.0), 0xFFFF)), int(h.frames), int(h.dropped),
                        tuple(fault_names(h.fault_bits & CAMERA_FAULTS)), bool(h.ready), str(h.serial),
                        camera.cells)


def camera_statuses(lay: PlantLayout, health: tuple[CameraHealth, ...]) -> tuple[CameraStatus, ...]:
    """Every camera of the layout whose health the gateway reports (matched by name, else by position)."""
    out = []
    for i, h in enumerate(health):
        cam = lay.camera_by_key(h.name) or (lay.cameras[i] if i < len(lay.cameras) else None)
        if cam is not None:
            out.append(camera_status(cam, h))
    return tuple(out)


def flag_names(flags: int) -> list[str]:
    return [f.name for f in Flag if f.value and flags & f.value]  # type: ignore[misc]


def cell_state(t: Telegram, cell: PlantCell, *, gateway_id: str, ts: float) -> dict:
    """The retained MQTT state of a cell (schema in docs/plant.md); OPC UA shows the same values."""
    names = cell.zones(t.active_zone_set)[0]
    zones = [{"name": n, "clear": bool(t.zone_clear_bits >> i & 1),
              "people": int(t.zone_people[i]) if i < len(t.zone_people) else 0} for i, n in enumerate(names)]
    return {
        "schema": STATE_SCHEMA,
        "gateway": gateway_id,
        "cell": cell.name,
        "state": SafetyState(t.state).name,
        "faults": fault_names(t.fault_bits),
        "fault_bits": t.fault_bits,
        "flags": flag_names(t.flags),
        "counter": t.counter,
        "people": t.people,
        "zones": zones,
        "zone_set": t.active_zone_set,
        "frame_age_ms": t.frame_age_ms,
        "profile_crc": f"{t.profile_crc:#010x}",
        "teach_crc": f"{t.teach_crc:#010x}",
        "reason": t.reason,
        "ts": round(ts, 3),
    }


def state_signature(t: Telegram) -> tuple:
    """What makes a new retained state worth sending at once (the counter and frame age alone do not)."""
    return (t.state, t.fault_bits, t.flags, t.zone_clear_bits, t.people, tuple(t.zone_people), t.profile_crc,
            t.teach_crc, t.active_zone_set)


# Event severity (OPC UA 1..1000; MQTT carries it too): what an operator should look at first
_SEVERITY = {
    "fault_raised": 800, "state_change": 600, "zone_set_refused": 700, "reset_refused": 500,
    "reset_accepted": 500, "reset_requested": 300, "profile_changed": 600, "profile_loaded": 500,
    "teach_in": 600, "teach_started": 500, "teach_failed": 600, "teach_refused": 400, "teach_cancelled": 400,
    "fault_cleared": 400, "camera_error": 700, "shutdown": 700, "startup": 400, "detector_error": 800,
    "event_log_write_failed": 700, "write_refused": 300, "zone_entry": 200, "zone_exit": 200,
}


def event_severity(event: dict) -> int:
    """OPC UA severity (1..1000) of an event-log entry; a change to STOP rates higher than one to RUN."""
    kind = str(event.get("kind", ""))
    if kind == "state_change" and str(event.get("to", "")).upper() == "STOP":
        return 700
    return _SEVERITY.get(kind, 100)


def fault_table() -> list[tuple[int, str, str]]:
    """(bit, NAME, title) for every fault, in bit order: OPC UA fault variables and docs use it."""
    return [(int(i.fault).bit_length() - 1, str(i.fault.name), i.title) for i in FAULTS]
