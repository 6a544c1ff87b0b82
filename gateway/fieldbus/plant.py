"""The plant view of one gateway: identity, cell and camera names, and what a cell's state looks like.

One place for what OPC UA and MQTT both publish: the OPC UA information model (`opcua_model`), the MQTT
state JSON (`mqtt`) and `thermal-gateway fleet` read these functions. Pure code, no I/O but /etc/machine-id.
Today a gateway has one cell and one camera; names are lists so that several (issue 15) fit later.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass

from gateway import __version__
from gateway.faults import FAULTS, Fault, fault_names
from gateway.profile import Profile
from gateway.telegram import Flag, SafetyState, Telegram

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


def cell_names(profile: Profile) -> list[str]:
    """The cells this gateway watches (one today)."""
    return [DEFAULT_CELL]


def camera_names(profile: Profile) -> list[str]:
    """The cameras this gateway reads (one today)."""
    return [DEFAULT_CAMERA]


def zone_names(profile: Profile, zone_set: int) -> list[str]:
    """Zone names of the set, in the order of the zone-clear bits; [] for a set that does not exist."""
    sets = profile.zone_set_list()
    if not 0 <= zone_set < len(sets):
        return []
    return [z.name for z in sets[zone_set].zones]


def zone_roles(profile: Profile, zone_set: int) -> list[str]:
    sets = profile.zone_set_list()
    if not 0 <= zone_set < len(sets):
        return []
    return [str(getattr(z, "role", "")) for z in sets[zone_set].zones]


def camera_health(t: Telegram) -> str:
    """`ok`, `ffc` (flat-field correction, blind for a moment) or `fault` (a camera fault is active)."""
    bits = t.fault_bits & CAMERA_FAULTS
    if bits & ~int(Fault.FFC_BLIND):
        return "fault"
    if bits or t.flags & int(Flag.FFC_IN_PROGRESS):
        return "ffc"
    return "ok"


def flag_names(flags: int) -> list[str]:
    return [f.name for f in Flag if f.value and flags & f.value]  # type: ignore[misc]


def cell_state(t: Telegram, profile: Profile, *, gateway_id: str, cell: str, ts: float) -> dict:
    """The retained MQTT state of a cell (schema in docs/plant.md); OPC UA shows the same values."""
    names = zone_names(profile, t.active_zone_set)
    zones = [{"name": n, "clear": bool(t.zone_clear_bits >> i & 1),
              "people": int(t.zone_people[i]) if i < len(t.zone_people) else 0} for i, n in enumerate(names)]
    return {
        "schema": STATE_SCHEMA,
        "gateway": gateway_id,
        "cell": cell,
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
