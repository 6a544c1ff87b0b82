"""The OPC UA information model, defined once: the server builds its address space from it, the NodeSet2
export (gateway/data/thermal-gateway.NodeSet2.xml) is written from that address space, docs/plant.md and the
tests read it. Pure code.

    Objects/ThermalGateway                        (events: ThermalGatewayEventType, severity 1..1000)
      Identification/  Manufacturer Model ProductCode SerialNumber SoftwareRevision HardwareRevision GatewayId
      Cells/<cell>/    State StateName Reason Counter People Flags FlagNames FrameAgeMs ProfileCrc TeachCrc
                       ActiveZoneSet ZoneClearBits FaultBits FaultNames
                       Faults/<FAULT_NAME> (Boolean, one per fault bit)   Zones/Zone00..Zone15/ Name Clear People Role
                       Reset() SelectZoneSet(ZoneSet) RequestFfc() StartTeachIn(ConfirmEmpty) CancelTeachIn()
      Cameras/<camera>/ Health FrameAgeMs FrameRate Frames Dropped Ready Serial Faults Cells
                       RequestFfc() StartTeachIn(ConfirmEmpty) CancelTeachIn()   (that camera alone)

One object per cell and per camera (`gateway.fieldbus.plant.layout`: a one-camera profile of today is
`cell1` and `camera1`). Node ids are strings in our namespace, the browse path joined by dots ("ThermalGateway.Cells.cell1.State"),
so a PLC program can name them without browsing. Browse names of Identification follow OPC UA for Devices
(OPC 10000-100, DeviceType); the DI nodeset itself is not loaded (docs/plant.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gateway.faults import fault_names
from gateway.fieldbus import plant
from gateway.profile import Profile
from gateway.telegram import MAX_ZONES, SafetyState, Telegram

NAMESPACE_URI = "urn:thermal-gateway:plant"
ROOT = "ThermalGateway"
EVENT_TYPE = "ThermalGatewayEventType"
EVENT_FIELDS = (("Kind", "String", "event-log kind (docs/events.md)"),
                ("Cell", "String", "the cell the event belongs to"),
                ("Data", "String", "the whole event-log entry as JSON"))


@dataclass(frozen=True, slots=True)
class VarDef:
    """A variable: browse name, OPC UA built-in type (asyncua VariantType name), meaning."""

    name: str
    vtype: str
    description: str
    array: bool = False


@dataclass(frozen=True, slots=True)
class ArgDef:
    name: str
    vtype: str
    description: str


@dataclass(frozen=True, slots=True)
class MethodDef:
    """A method of a cell; every method answers Status (StatusCode) and Reason (String)."""

    name: str
    description: str
    inputs: tuple[ArgDef, ...] = ()


RESULT_ARGS = (ArgDef("Status", "StatusCode", "Good = accepted; Bad_InvalidState / Bad_OutOfRange = refused"),
               ArgDef("Reason", "String", "why it was refused ('' when accepted); the same words as the web API"))


@dataclass(frozen=True, slots=True)
class ObjDef:
    """An object (or folder) with variables, child objects and methods."""

    name: str
    description: str
    variables: tuple[VarDef, ...] = ()
    children: tuple[ObjDef, ...] = ()
    methods: tuple[MethodDef, ...] = ()
    folder: bool = False
    notifier: bool = False  # emits events


IDENTIFICATION = (
    VarDef("Manufacturer", "String", "OPC 10000-100 Manufacturer"),
    VarDef("Model", "String", "OPC 10000-100 Model"),
    VarDef("ProductCode", "String", "OPC 10000-100 ProductCode"),
    VarDef("SerialNumber", "String", "OPC 10000-100 SerialNumber (canopen.serial_number or the machine id)"),
    VarDef("SoftwareRevision", "String", "OPC 10000-100 SoftwareRevision (the gateway's version)"),
    VarDef("HardwareRevision", "String", "OPC 10000-100 HardwareRevision"),
    VarDef("GatewayId", "String", "the id in MQTT topics (mqtt.gateway_id or from the serial)"),
)

CELL_VARIABLES = (
    VarDef("State", "UInt16", "safety state: 0 = STOP, 1 = SLOW, 2 = RUN (Modbus input register 0)"),
    VarDef("StateName", "String", "STOP, SLOW or RUN"),
    VarDef("Reason", "String", "why the state is what it is"),
    VarDef("Counter", "UInt16", "telegram sequence counter (register 3): changes with every telegram"),
    VarDef("People", "UInt16", "people counted in all zones"),
    VarDef("Flags", "UInt16", "register 5 flags"),
    VarDef("FlagNames", "String", "names of the flags set", array=True),
    VarDef("FrameAgeMs", "UInt16", "age of the frame behind the telegram, ms"),
    VarDef("ProfileCrc", "UInt32", "configuration identity (registers 8-9): profile CRC combined with the teach-in"),
    VarDef("TeachCrc", "UInt32", "CRC-32 of the taught cell model in use, 0 = none (registers 28-29)"),
    VarDef("ActiveZoneSet", "UInt16", "the zone set the safety logic uses now (register 30)"),
    VarDef("ZoneClearBits", "UInt16", "bit i = zone i clear (register 1)"),
    VarDef("FaultBits", "UInt16", "fault bits (register 2), 0 = none"),
    VarDef("FaultNames", "String", "names of the active faults", array=True),
)

ZONE_VARIABLES = (
    VarDef("Name", "String", "zone name in the active set ('' = slot unused)"),
    VarDef("Role", "String", "protective, warning or monitor"),
    VarDef("Clear", "Boolean", "the zone is clear (false = occupied or unknown)"),
    VarDef("People", "UInt16", "people counted in the zone"),
)

CAMERA_VARIABLES = (
    VarDef("Health", "String", "ok, ffc (flat-field correction) or fault"),
    VarDef("FrameAgeMs", "UInt16", "age of the newest frame, ms (sampled once a second)"),
    VarDef("FrameRate", "Double", "frames per second processed from this camera"),
    VarDef("Frames", "UInt32", "frames processed since start"),
    VarDef("Dropped", "UInt32", "frames the frame loop never took (the newest won)"),
    VarDef("Ready", "Boolean", "its detector has warmed up"),
    VarDef("Serial", "String", "the board's serial number ('' = unknown)"),
    VarDef("Faults", "String", "active camera faults (a fault STOPs the cells it covers)", array=True),
    VarDef("Cells", "String", "the cells this camera covers", array=True),
)

CELL_METHODS = (
    MethodDef("Reset", "release the restart interlock (same preconditions as Modbus coil 0)"),
    MethodDef("SelectZoneSet", "select a zone set (Modbus holding register 1); one that does not exist is "
              "Bad_OutOfRange and CONFIG_ERROR (STOP) until a valid one",
              (ArgDef("ZoneSet", "UInt16", "zone set index"),)),
    MethodDef("RequestFfc", "request a flat-field correction (Modbus coil 1)"),
    MethodDef("StartTeachIn", "start a teach-in of the cell (Modbus coil 2); STOP while it runs",
              (ArgDef("ConfirmEmpty", "Boolean", "true: the cell is empty and the machinery runs its normal cycle"),)),
    MethodDef("CancelTeachIn", "cancel a running teach-in (Modbus coil 3)"),
)

CAMERA_METHODS = (
    MethodDef("RequestFfc", "request a flat-field correction of this camera"),
    MethodDef("StartTeachIn", "start a teach-in of this camera; the cells it covers STOP while it runs",
              (ArgDef("ConfirmEmpty", "Boolean", "true: its view is empty and the machinery runs its normal cycle"),)),
    MethodDef("CancelTeachIn", "cancel a running teach-in of this camera"),
)


def fault_variables() -> tuple[VarDef, ...]:
    return tuple(VarDef(name, "Boolean", f"bit {bit}: {title}") for bit, name, title in plant.fault_table())


def zone_slot(i: int) -> str:
    return f"Zone{i:02d}"


def model(source: Profile | plant.PlantLayout) -> ObjDef:
    """The whole tree of one gateway: an object per cell and per camera (gateway.fieldbus.plant.layout)."""
    lay = source if isinstance(source, plant.PlantLayout) else plant.layout(source)
    cells = tuple(ObjDef(
        cell.name, "one supervised cell", CELL_VARIABLES,
        (ObjDef("Faults", "one Boolean per fault bit", fault_variables()),
         ObjDef("Zones", "zone slots of the active set, in the order of the zone-clear bits", (),
                tuple(ObjDef(zone_slot(i), f"zone {i}", ZONE_VARIABLES) for i in range(MAX_ZONES)))),
        CELL_METHODS) for cell in lay.cells)
    cameras = tuple(ObjDef(cam.name, "one camera: its stream health", CAMERA_VARIABLES, (), CAMERA_METHODS)
                    for cam in lay.cameras)
    return ObjDef(ROOT, "thermal presence gateway (supplementary, non-certified sensor)", (), (
        ObjDef("Identification", "device identification (OPC 10000-100 names)", IDENTIFICATION),
        ObjDef("Cells", "the cells this gateway supervises", (), cells, folder=True),
        ObjDef("Cameras", "the cameras this gateway reads", (), cameras, folder=True),
    ), notifier=True)


def method_target(path: str) -> tuple[str, str]:
    """("cell" | "camera", name) of the object a method node id belongs to
    ("ThermalGateway.Cells.cell1.Reset" -> ("cell", "cell1"))."""
    parts = path.split(".")
    if len(parts) == 4 and parts[0] == ROOT and parts[1] in ("Cells", "Cameras"):
        return ("cell" if parts[1] == "Cells" else "camera"), parts[2]
    raise KeyError(f"not a cell or camera method: {path}")


@dataclass
class Walk:
    """Every variable and method of a model, by node id string."""

    variables: dict[str, VarDef] = field(default_factory=dict)
    methods: dict[str, MethodDef] = field(default_factory=dict)
    objects: dict[str, ObjDef] = field(default_factory=dict)


def walk(obj: ObjDef, prefix: str = "") -> Walk:
    out = Walk()
    path = f"{prefix}.{obj.name}" if prefix else obj.name
    out.objects[path] = obj
    for v in obj.variables:
        out.variables[f"{path}.{v.name}"] = v
    for m in obj.methods:
        out.methods[f"{path}.{m.name}"] = m
    for child in obj.children:
        sub = walk(child, path)
        out.variables.update(sub.variables)
        out.methods.update(sub.methods)
        out.objects.update(sub.objects)
    return out


def identification_values(ident: plant.Identity) -> dict[str, object]:
    base = f"{ROOT}.Identification"
    return {f"{base}.Manufacturer": ident.manufacturer, f"{base}.Model": ident.model,
            f"{base}.ProductCode": ident.product_code, f"{base}.SerialNumber": ident.serial,
            f"{base}.SoftwareRevision": ident.software_revision, f"{base}.HardwareRevision": ident.hardware_revision,
            f"{base}.GatewayId": ident.gateway_id}


def telegram_values(t: Telegram, cell: plant.PlantCell) -> dict[str, object]:
    """The value of every variable of a cell for one of its telegrams, by node id string."""
    c = f"{ROOT}.Cells.{cell.name}"
    names, roles = cell.zones(t.active_zone_set)
    values: dict[str, object] = {
        f"{c}.State": int(t.state), f"{c}.StateName": SafetyState(t.state).name, f"{c}.Reason": t.reason,
        f"{c}.Counter": t.counter, f"{c}.People": min(t.people, 0xFFFF), f"{c}.Flags": t.flags,
        f"{c}.FlagNames": plant.flag_names(t.flags), f"{c}.FrameAgeMs": min(t.frame_age_ms, 0xFFFF),
        f"{c}.ProfileCrc": t.profile_crc & 0xFFFFFFFF, f"{c}.TeachCrc": t.teach_crc & 0xFFFFFFFF,
        f"{c}.ActiveZoneSet": t.active_zone_set, f"{c}.ZoneClearBits": t.zone_clear_bits,
        f"{c}.FaultBits": t.fault_bits, f"{c}.FaultNames": fault_names(t.fault_bits),
    }
    for bit, name, _ in plant.fault_table():
        values[f"{c}.Faults.{name}"] = bool(t.fault_bits >> bit & 1)
    for i in range(MAX_ZONES):
        z = f"{c}.Zones.{zone_slot(i)}"
        used = i < len(names)
        values[f"{z}.Name"] = names[i] if used else ""
        values[f"{z}.Role"] = roles[i] if used else ""
        values[f"{z}.Clear"] = bool(used and t.zone_clear_bits >> i & 1)
        values[f"{z}.People"] = min(int(t.zone_people[i]), 0xFFFF) if used and i < len(t.zone_people) else 0
    return values


def moving_values(t: Telegram, cell: plant.PlantCell) -> dict[str, object]:
    """The values of `telegram_values` that change between telegrams of an unchanged state (same
    `plant.state_signature`, reason and profile): the counter and the frame age."""
    return {f"{ROOT}.Cells.{cell.name}.Counter": t.counter,
            f"{ROOT}.Cells.{cell.name}.FrameAgeMs": min(t.frame_age_ms, 0xFFFF)}


def camera_values(c: plant.CameraStatus) -> dict[str, object]:
    """The values of a camera object from its stream health, by node id string."""
    k = f"{ROOT}.Cameras.{c.camera}"
    return {f"{k}.Health": c.health, f"{k}.FrameAgeMs": c.frame_age_ms, f"{k}.FrameRate": c.fps,
            f"{k}.Frames": min(c.frames, 0xFFFFFFFF), f"{k}.Dropped": min(c.dropped, 0xFFFFFFFF),
            f"{k}.Ready": c.ready, f"{k}.Serial": c.serial, f"{k}.Faults": list(c.faults),
            f"{k}.Cells": list(c.cells)}
