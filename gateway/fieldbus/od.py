"""The object dictionary of the node (CiA 301 / CiA 306), defined once, as data.

`OBJECTS` below is the one source of truth: `gateway.fieldbus.eds` writes the shipped EDS from it
(`python -m gateway.fieldbus.eds --write-eds`), the node loads that EDS through canopen's public
`import_od` (so the node serves exactly what a master configures), docs/canopen.md's object table is
generated from the same EDS, and tests/fieldbus/test_canopen_eds.py fails when the shipped file and `OBJECTS` drift.
The named indexes below are what the node's code refers to (their layout and meaning are in `OBJECTS`).
"""

from __future__ import annotations

import hashlib
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from gateway import __version__
from gateway.cells import MAX_CAMERAS  # the one definition
from gateway.config import MAX_ZONES  # the one definition

BOOLEAN, UNSIGNED8, UNSIGNED16, UNSIGNED32, VISIBLE_STRING = 0x1, 0x5, 0x6, 0x7, 0x9
TYPE_NAMES = {BOOLEAN: "BOOLEAN", UNSIGNED8: "UNSIGNED8", UNSIGNED16: "UNSIGNED16", UNSIGNED32: "UNSIGNED32",
              VISIBLE_STRING: "VISIBLE_STRING"}

VENDOR_ID = 0x00000000  # no CiA vendor ID assigned
PRODUCT_CODE = 0x00003501
REVISION = 0x00020001  # major.minor of the object dictionary (high/low word)
MAX_FENCES = 16
HISTORY_DEPTH = 8
# when the file was last changed by hand: the drift test regenerates, so this moves only with OBJECTS
MODIFIED = ("12-22-2026", "05:00AM")


@dataclass(frozen=True)
class Var:
    """One variable (an object of its own, or a sub-index of an array/record)."""

    name: str
    type: int
    access: str = "ro"  # ro, rw, wo, const
    default: int | str = 0
    pdo: bool = False
    doc: str = ""


@dataclass(frozen=True)
class Obj:
    """An object: a VAR (one Var at sub 0), or an ARRAY/RECORD of Vars keyed by sub-index (sub 0 implied)."""

    index: int
    name: str
    kind: str  # "VAR", "ARRAY", "RECORD"
    subs: dict[int, Var] = field(default_factory=dict)
    doc: str = ""
    area: str = "optional"  # mandatory, optional, manufacturer


def var(index: int, v: Var, area: str = "optional") -> Obj:
    return Obj(index, v.name, "VAR", {0: v}, v.doc, area)


def compound(index: int, name: str, kind: str, subs: dict[int, Var], doc: str = "", area: str = "optional",
             count_name: str = "Highest sub-index supported", count: Var | None = None) -> Obj:
    """An ARRAY or RECORD with sub 0 = its highest sub-index (or `count`)."""
    return Obj(index, name, kind, {0: count or Var(count_name, UNSIGNED8, "ro", max(subs))} | subs, doc, area)


NODEID = "$NODEID+"


def _cob(offset: int) -> str:
    return f"{NODEID}0x{offset:X}"


def _pdo_comm(n: int, tx: bool) -> Obj:
    kind = "TPDO" if tx else "RPDO"
    base = (0x180, 0x280)[n] if tx else (0x200,)[n]
    subs: dict[int, Var] = {
        1: Var(f"COB-ID used by {kind}{n + 1}", UNSIGNED32, "rw", _cob(base),
               doc="bits 0-10 the COB-ID; bit 31 = 1 disables the PDO; the COB-ID may change only while disabled"),
        2: Var("Transmission type", UNSIGNED8, "rw", 0xFF,
               doc=("0 = on the next SYNC after a change, 1-240 = every n-th SYNC, 254/255 = on change and on the "
                    "event timer" if tx else
                    "0-240: applied at the next SYNC; 254/255: applied on reception")),
    }
    if tx:
        subs[3] = Var("Inhibit time", UNSIGNED16, "rw", 100,
                      doc="minimum gap between two TPDOs, in 100 us (profile canopen.tpdo_inhibit_ms)")
        subs[4] = Var("Reserved", UNSIGNED8, "ro", 0)
        subs[5] = Var("Event timer", UNSIGNED16, "rw", 100,
                      doc="types 254/255: the TPDO is sent at least this often, ms (canopen.tpdo_event_ms); 0 = only "
                          "on change")
    else:
        subs[5] = Var("Event timer", UNSIGNED16, "rw", 0,
                      doc="RPDO deadline, ms: in OPERATIONAL, no RPDO1 for this long raises fault RPDO_TIMEOUT (STOP); "
                          "0 disables (profile canopen.rpdo_timeout_ms)")
    return compound((0x1800 if tx else 0x1400) + n, f"{kind}{n + 1} communication parameter", "RECORD", subs)


MAX_MAPPED = 8  # 8 objects of 8 bits fill a CAN frame


def _pdo_map(index: int, name: str, entries: list[int], dynamic: bool = False) -> Obj:
    """A PDO mapping; `dynamic`: 8 writable entries (the defaults first), sub 0 writable."""
    if not dynamic:
        subs = {i + 1: Var(f"Mapped object {i + 1}", UNSIGNED32, "ro", e) for i, e in enumerate(entries)}
        return compound(index, f"{name} mapping parameter", "RECORD", subs, count_name="Number of mapped objects")
    doc = ("(index << 16) | (sub-index << 8) | bits; writable while the TPDO is disabled (COB-ID bit 31) and sub 0 "
           "is 0")
    subs = {i + 1: Var(f"Mapped object {i + 1}", UNSIGNED32, "rw", entries[i] if i < len(entries) else 0, doc=doc)
            for i in range(MAX_MAPPED)}
    count = Var("Number of mapped objects", UNSIGNED8, "rw", len(entries),
                doc="0 to change the entries, then the number of entries: checked then (PDO-mappable objects, "
                    "at most 64 bits)")
    return compound(index, f"{name} mapping parameter", "RECORD", subs, count=count,
                    doc="dynamic mapping of the status objects (the defaults are the table above)")


def _entry(index: int, sub: int, bits: int) -> int:
    return (index << 16) | (sub << 8) | bits


# 0x2023: the role of a zone as a number (0 = no such zone)
ZONE_ROLE_CODES = {"protective": 1, "warning": 2, "monitor": 3}
# 0x2050 (the node's cell) and 0x2100 + j (camera j): sub-index -> what it holds (gateway.fieldbus.canopen_cell)
CELL_SUBS = {1: "index", 2: "name", 3: "cells", 4: "cameras", 5: "camera_mask", 6: "restart", 7: "clear_time",
             8: "fault_clear", 9: "switch_time", 10: "plc_watchdog", 11: "modbus_unit_id"}
CAMERA_SUBS = {1: "name", 2: "fps", 3: "frame_age", 4: "fault_bits", 5: "frames", 6: "dropped", 7: "ready"}
CAMERA_BASE = 0x2100


def _camera_record(j: int) -> Obj:
    return compound(CAMERA_BASE + j, f"Camera {j}", "RECORD", {
        1: Var("Name", VISIBLE_STRING, "ro", "", doc=f"camera {j} of the profile's cameras ('' = none)"),
        2: Var("Frame rate", UNSIGNED16, "ro", 0, doc="frames per second processed, in 0.01 Hz"),
        3: Var("Frame age", UNSIGNED16, "ro", 0, doc="ms since its last frame was captured, saturating at 65535"),
        4: Var("Fault bits", UNSIGNED16, "ro", 0,
               doc="the camera's own faults (NO_FRAME, FROZEN_STREAM, CAMERA_LOST, ...), as in the fault table"),
        5: Var("Frames", UNSIGNED32, "ro", 0, doc="frames processed since start"),
        6: Var("Dropped", UNSIGNED32, "ro", 0, doc="frames the loop never took (the newest won)"),
        7: Var("Ready", UNSIGNED8, "ro", 0, doc="1 = its detector has warmed up"),
    }, doc=f"stream health of camera {j}, the same on every node (read when asked; not PDO-mappable)",
        area="manufacturer", count_name="Highest sub-index supported")


STORE_SUBS = {1: "all parameters", 2: "communication parameters (0x1000-0x1FFF)",
              3: "application parameters (0x2000-0x9FFF)"}

OBJECTS: tuple[Obj, ...] = (
    var(0x1000, Var("Device type", UNSIGNED32, "ro", 0, doc="No CiA device profile (0)"), "mandatory"),
    var(0x1001, Var("Error register", UNSIGNED8, "ro", 0, pdo=True,
                    doc="CiA 301 error register of the active faults (bit 0 generic, 3 temperature, 4 communication, "
                        "5 device profile, 7 manufacturer)"), "mandatory"),
    compound(0x1003, "Pre-defined error field", "ARRAY",
             {i: Var(f"Standard error field {i}", UNSIGNED32, "ro", 0,
                     doc=f"error {i} (1 = newest): bits 0-15 EMCY code, bits 16-31 fault bits at that time; "
                         "0x08000024 while there is no such entry") for i in range(1, HISTORY_DEPTH + 1)},
             doc="error history, newest first; an error repeated while still active is not entered again",
             count=Var("Number of errors", UNSIGNED8, "rw", 0, doc="entries in the history; write 0 to clear it")),
    var(0x1005, Var("COB-ID SYNC", UNSIGNED32, "rw", 0x80,
                    doc="SYNC consumer: bits 0-10 the COB-ID; bit 30 (produce SYNC) is refused: the node is no SYNC "
                        "producer")),
    var(0x1006, Var("Communication cycle period", UNSIGNED32, "rw", 0,
                    doc="us between two SYNCs; kept for the master's tools, not monitored")),
    var(0x1008, Var("Manufacturer device name", VISIBLE_STRING, "const", "thermal-gateway", doc="device name")),
    var(0x1009, Var("Manufacturer hardware version", VISIBLE_STRING, "const", "PureThermal2+Lepton3.5",
                    doc="hardware this software drives")),
    var(0x100A, Var("Manufacturer software version", VISIBLE_STRING, "const", __version__,
                    doc="gateway software version (gateway.__version__)")),
    compound(0x1010, "Store parameters", "ARRAY",
             {s: Var(f"Save {what}", UNSIGNED32, "rw", 1,
                     doc="write 0x65766173 ('save') to store; reads 1 (saves on command)")
              for s, what in STORE_SUBS.items()},
             doc="stored under the profile's data_dir (canopen-stored.json), merged over the profile at every boot"),
    compound(0x1011, "Restore default parameters", "ARRAY",
             {s: Var(f"Restore {what}", UNSIGNED32, "rw", 1,
                     doc="write 0x64616F6C ('load') to drop the stored values; the profile's apply after the next "
                         "reset")
              for s, what in STORE_SUBS.items()},
             doc="forget what 0x1010 stored"),
    var(0x1014, Var("COB-ID EMCY", UNSIGNED32, "ro", _cob(0x80), doc="emergency messages")),
    var(0x1015, Var("Inhibit time EMCY", UNSIGNED16, "rw", 0,
                    doc="minimum gap between two EMCY messages, in 100 us; later ones wait, none is lost")),
    compound(0x1016, "Consumer heartbeat time", "ARRAY",
             {1: Var("Consumer heartbeat time 1", UNSIGNED32, "rw", 0,
                     doc="bits 16-22 node ID of the controller, bits 0-15 timeout in ms; 0 disables; loss raises fault "
                         "CAN_HEARTBEAT_LOST (STOP) and applies 0x1029 sub 1")},
             doc="one controller is watched", count_name="Number of entries"),
    var(0x1017, Var("Producer heartbeat time", UNSIGNED16, "rw", 100,
                    doc="heartbeat period in ms (profile canopen.heartbeat_ms); 0 disables")),
    compound(0x1018, "Identity object", "RECORD", {
        1: Var("Vendor-ID", UNSIGNED32, "ro", VENDOR_ID, doc="0 = no CiA vendor ID assigned"),
        2: Var("Product code", UNSIGNED32, "ro", PRODUCT_CODE, doc="thermal gateway, Lepton 3.5"),
        3: Var("Revision number", UNSIGNED32, "ro", REVISION, doc="major.minor of the object dictionary (high/low word)"),
        4: Var("Serial number", UNSIGNED32, "ro", 0,
               doc="from the machine (CRC-32 of /etc/machine-id) or canopen.serial_number, + the cell index "
                   "(cell 0's node has it unchanged); the LSS address uses it"),
    }, area="mandatory", count_name="Number of entries"),
    compound(0x1029, "Error behaviour", "ARRAY",
             {1: Var("Communication error", UNSIGNED8, "rw", 0,
                     doc="on a lost controller heartbeat or an RPDO timeout while OPERATIONAL: 0 = enter "
                         "PRE-OPERATIONAL, 1 = no state change, 2 = enter STOPPED (the fault is raised in every case)")},
             count_name="Number of error classes"),
    compound(0x1200, "SDO server parameter", "RECORD", {
        1: Var("COB-ID client to server", UNSIGNED32, "ro", _cob(0x600)),
        2: Var("COB-ID server to client", UNSIGNED32, "ro", _cob(0x580)),
    }),
    compound(0x1301, "SRDO1 communication parameter", "RECORD", {
        1: Var("Information direction", UNSIGNED8, "ro", 1,
               doc="1 = transmit; reads 0 (not used) unless the profile sets canopen.srdo"),
        2: Var("Refresh time", UNSIGNED16, "rw", 50,
               doc="the SRDO is sent at least this often, ms; writable in PRE-OPERATIONAL, a write clears 0x13FE"),
        3: Var("SRVT", UNSIGNED8, "ro", 20,
               doc="safety related validation time: the inverted frame follows the normal one within this, ms"),
        4: Var("Transmission type", UNSIGNED8, "ro", 0xFE, doc="event-driven"),
        5: Var("COB-ID 1", UNSIGNED32, "ro", _cob(0x100), doc="normal data (node IDs 1..64 keep SRDOs in 0x101..0x180)"),
        6: Var("COB-ID 2", UNSIGNED32, "ro", _cob(0x140), doc="bitwise inverted data"),
    }),
    compound(0x1381, "SRDO1 mapping parameter", "RECORD", {
        i * 2 + 1 + k: Var(f"Mapped object {i + 1} ({'inverted' if k else 'normal'})", UNSIGNED32, "ro", e)
        for i, e in enumerate([_entry(0x2000, 0, 8), _entry(0x2001, 0, 16), _entry(0x2002, 0, 16),
                               _entry(0x2003, 0, 16)]) for k in (0, 1)
    }, count_name="Number of mapped objects"),
    var(0x13FE, Var("Configuration valid", UNSIGNED8, "rw", 0xA5,
                    doc="0xA5 = the SRDO configuration is valid and SRDOs may be sent; any other value stops them")),
    _pdo_comm(0, tx=False),
    _pdo_map(0x1600, "RPDO1", [_entry(0x2010, 0, 8), _entry(0x2011, 0, 8), _entry(0x2012, 0, 8)]),
    _pdo_comm(0, tx=True),
    _pdo_comm(1, tx=True),
    _pdo_map(0x1A00, "TPDO1", [_entry(0x2000, 0, 8), _entry(0x2001, 0, 16), _entry(0x2002, 0, 16),
                               _entry(0x2003, 0, 16), _entry(0x2004, 0, 8)], dynamic=True),
    _pdo_map(0x1A01, "TPDO2", [_entry(0x2003, 0, 16), _entry(0x2005, 0, 8), _entry(0x2006, 0, 8)]
             + [_entry(0x2020, i, 8) for i in range(1, 5)], dynamic=True),
    # --- manufacturer objects: the status telegram (Modbus input registers), commands, zones, parameters ---
    var(0x2000, Var("Safety state", UNSIGNED8, "ro", 0, True, "0 = STOP, 1 = SLOW, 2 = RUN (Modbus input register 0)"),
        "manufacturer"),
    var(0x2001, Var("Zone clear bits", UNSIGNED16, "ro", 0, True,
                    "bit i = 1 when zone i is clear; 0 = occupied or unknown (register 1)"), "manufacturer"),
    var(0x2002, Var("Fault bits", UNSIGNED16, "ro", 0, True, "0 = no fault; see the fault table (register 2)"),
        "manufacturer"),
    var(0x2003, Var("Sequence counter", UNSIGNED16, "ro", 0, True,
                    "+1 per telegram, wraps 65535 -> 1; 0 only before the first telegram (register 3)"), "manufacturer"),
    var(0x2004, Var("TPDO1 check", UNSIGNED8, "ro", 0, True,
                    "CRC-8 (poly 0x1D, init 0xFF, xorout 0xFF) over the node ID and TPDO1 bytes 0-6"), "manufacturer"),
    var(0x2005, Var("People count", UNSIGNED8, "ro", 0, True, "people, all zones, saturating at 255 (register 4)"),
        "manufacturer"),
    var(0x2006, Var("Flags", UNSIGNED8, "ro", 0, True,
                    "bit 0 waiting for reset, 1 FFC in progress, 2 warming up, 3 FFC imminent, 4 zone set switching, "
                    "5 teach-in running (register 5, low byte)"), "manufacturer"),
    var(0x2007, Var("Frame age", UNSIGNED16, "ro", 0, doc="age of the frame behind the telegram, ms (register 6)"),
        "manufacturer"),
    var(0x2008, Var("Processing time", UNSIGNED16, "ro", 0, doc="processing time of that frame, us (register 7)"),
        "manufacturer"),
    var(0x2009, Var("Configuration identity", UNSIGNED32, "ro", 0, True,
                    "CRC-32 of the active profile, combined with the taught cell model's hash when there is one "
                    "(registers 8-9): a re-teach changes it"), "manufacturer"),
    var(0x200A, Var("Teach CRC", UNSIGNED32, "ro", 0, True,
                    "CRC-32 of the taught cell model in use, 0 = none (Modbus input registers 28-29)"), "manufacturer"),
    var(0x2010, Var("Reset request", UNSIGNED8, "rw", 0, True,
                    "write 1: reset request, acts on the rising edge (a reset is not a start); RPDO and SDO have "
                    "separate edges"), "manufacturer"),
    var(0x2011, Var("Zone set", UNSIGNED8, "rw", 0, True,
                    "reads the ACTIVE zone set (whoever selected it); a write selects one; a set that does not exist "
                    "is aborted 0x06090030 and raises CONFIG_ERROR (STOP), the old set stays"), "manufacturer"),
    var(0x2012, Var("FFC request", UNSIGNED8, "rw", 0, True, "write 1: request a flat-field correction (rising edge)"),
        "manufacturer"),
    var(0x2013, Var("Teach-in command", UNSIGNED8, "rw", 0, False,
                    "write 1: start a teach-in (the controller confirms the cell is empty and the machinery runs "
                    "its normal cycle), 2: cancel; a refused start is aborted 0x08000022; reads the last command"),
        "manufacturer"),
    compound(0x2020, "Zone people", "ARRAY",
             {i + 1: Var(f"Zone {i} people", UNSIGNED8, "ro", 0, True,
                         f"people in zone {i}, saturating at 255 (register {10 + i})") for i in range(MAX_ZONES)},
             area="manufacturer", count_name="Number of zones"),
    compound(0x2021, "Zone states", "ARRAY",
             {i + 1: Var(f"Zone {i} state", UNSIGNED8, "ro", 0,
                         doc=f"zone {i}: 1 = clear, 0 = occupied, unknown or not configured (bit {i} of 0x2001)")
              for i in range(MAX_ZONES)}, area="manufacturer", count_name="Number of zones"),
    compound(0x2022, "Zone names", "ARRAY",
             {i + 1: Var(f"Zone {i} name", VISIBLE_STRING, "ro", "",
                         doc=f"name of zone {i} in the cell's active zone set (empty: no such zone)")
              for i in range(MAX_ZONES)}, area="manufacturer", count_name="Number of zones"),
    compound(0x2023, "Zone roles", "ARRAY",
             {i + 1: Var(f"Zone {i} role", UNSIGNED8, "ro", 0,
                         doc=f"role of zone {i} in the active zone set: 1 protective, 2 warning, 3 monitor, "
                             "0 no such zone") for i in range(MAX_ZONES)},
             area="manufacturer", count_name="Number of zones"),
    compound(0x2030, "Fence counts", "ARRAY",
             {2 * i + 1 + k: Var(f"Fence {i} {'out' if k else 'in'}", UNSIGNED16, "ro", 0, True,
                                 f"crossings of fence {i} {'out' if k else 'in'} since start, saturating at 65535 "
                                 f"(Modbus input register {32 + 2 * i + k})")
              for i in range(MAX_FENCES) for k in (0, 1)},
             doc="per profile fence (profile order): in at sub 2i+1, out at sub 2i+2", area="manufacturer",
             count_name="Number of counts"),
    compound(0x2040, "Thresholds", "RECORD", {
        1: Var("Clear time", UNSIGNED16, "rw", 1000,
               doc="ms a zone must be clear before release (safety.clear_time_s; the cell's); write only in "
                   "PRE-OPERATIONAL, and only with one cell"),
        2: Var("Frame timeout", UNSIGNED16, "rw", 500,
               doc="ms without a frame before fault NO_FRAME (safety.frame_timeout_s; the longest of the cell's "
                   "cameras'); write only in PRE-OPERATIONAL, and only with one cell"),
        3: Var("Minimum margin", UNSIGNED16, "rw", 800,
               doc="mK above background for foreground (detector.presence.min_margin_k; the smallest of the cell's "
                   "cameras'); write only in PRE-OPERATIONAL, and only with one cell"),
    }, area="manufacturer"),
    compound(0x2050, "Cell", "RECORD", {
        1: Var("Cell index", UNSIGNED8, "ro", 0, doc="this node's cell in the profile's cells (0 = the first)"),
        2: Var("Cell name", VISIBLE_STRING, "ro", "", doc="its name (cells[i].name; 'cell' in a one-camera profile)"),
        3: Var("Number of cells", UNSIGNED8, "ro", 1, doc="cells of the gateway: one local node each"),
        4: Var("Number of cameras", UNSIGNED8, "ro", 1, doc="cameras of the gateway (0x2100 + j, j < this)"),
        5: Var("Cameras of the cell", UNSIGNED16, "ro", 0,
               doc="bit j = camera j covers this cell (a fault of camera j STOPs it)"),
        6: Var("Restart mode", UNSIGNED8, "ro", 1, doc="0 = auto, 1 = manual (the cell's restart)"),
        7: Var("Clear time", UNSIGNED16, "ro", 1000, doc="ms a zone must be clear before release (the cell's)"),
        8: Var("Fault clear time", UNSIGNED16, "ro", 1000, doc="ms a fault condition must be gone before it clears"),
        9: Var("Switch time", UNSIGNED16, "ro", 1000,
               doc="ms the more restrictive layout applies after a zone-set switch"),
        10: Var("PLC watchdog", UNSIGNED16, "ro", 0, doc="ms of the PLC life-sign watchdog, 0 = off"),
        11: Var("Modbus unit id", UNSIGNED8, "ro", 1, doc="the Modbus unit id of the same cell"),
    }, doc="the cell this node is the node of (read-only; the profile sets it)", area="manufacturer"),
    *(_camera_record(j) for j in range(MAX_CAMERAS)),
)

OBJECT_BY_INDEX: dict[int, Obj] = {o.index: o for o in OBJECTS}


# --- named indexes (the node's code and docs refer to these; OBJECTS says what they are) -----------------

ERROR_REGISTER = 0x1001
ERROR_HISTORY = 0x1003
SYNC_COB_ID, CYCLE_PERIOD = 0x1005, 0x1006
STORE, RESTORE = 0x1010, 0x1011
EMCY_INHIBIT = 0x1015
CONSUMER_HEARTBEAT = 0x1016
PRODUCER_HEARTBEAT = 0x1017
IDENTITY = 0x1018
ERROR_BEHAVIOUR = 0x1029
RPDO1_COMM, RPDO1_MAP = 0x1400, 0x1600
TPDO_COMM = (0x1800, 0x1801)
TPDO_MAP = (0x1A00, 0x1A01)
STATE, ZONE_CLEAR, FAULTS, COUNTER, CHECK, PEOPLE, FLAGS = 0x2000, 0x2001, 0x2002, 0x2003, 0x2004, 0x2005, 0x2006
FRAME_AGE, PROCESSING, PROFILE_CRC, TEACH_CRC = 0x2007, 0x2008, 0x2009, 0x200A
RESET_REQUEST, ZONE_SET, FFC_REQUEST, TEACH = 0x2010, 0x2011, 0x2012, 0x2013
COMMANDS = (RESET_REQUEST, ZONE_SET, FFC_REQUEST, TEACH)
ZONE_PEOPLE, ZONE_STATES, ZONE_NAMES, ZONE_ROLES, FENCE_COUNTS = 0x2020, 0x2021, 0x2022, 0x2023, 0x2030
THRESHOLDS = 0x2040
CELL = 0x2050
CAMERAS = range(CAMERA_BASE, CAMERA_BASE + MAX_CAMERAS)
COMMUNICATION_AREA = range(0x1000, 0x2000)


def machine_serial(path: str = "/etc/machine-id") -> int:
    """0x1018 sub 4 when the profile sets none: CRC-32 of the machine ID (stable per installation), 0 if absent."""
    try:
        machine_id = Path(path).read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return 0
    return zlib.crc32(hashlib.sha256(machine_id.encode()).digest()) if machine_id else 0
