"""The Modbus register map: the one definition of every address the gateway serves over Modbus TCP.

Four tables, 0-based (PDU) addresses, the same map on every unit id (one unit id per cell, `unit_ids`).
Input registers 0-27 are `gateway.telegram.STATUS_BLOCK` as it is (a block read of 0-27 is the cell's
telegram with its CRC, unchanged since map version 1); 28-63 carry what is not part of the telegram's CRC
(teach-in CRC, the active zone set, fence counts); 64-191 are the stream-health blocks of the gateway's
cameras (`CAMERA_BLOCK`, the same on every unit id); discrete inputs mirror the zone-clear and fault bits;
coils and holding registers 0-1 carry commands from the PLC to the cell; the rest of the holding registers
read back the cell's configuration of its ACTIVE zone set (`CellReadback`). The server
(gateway.fieldbus.modbus), the tests and docs/modbus.md (`python -m gateway.fieldbus.register_map
--markdown`) all read this module.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from enum import StrEnum
from functools import cache
from pathlib import Path
from typing import Literal

from gateway import __version__
from gateway.cells import MAX_CAMERAS, CellsLayout, cell_safety, layout_of
from gateway.detection import DETECTORS, detector_code
from gateway.faults import FAULT_INFO, FAULTS, Fault, fault_names
from gateway.profile import Profile, ProfileError, SafetyConfig, load_profile
from gateway.telegram import MAX_ZONES, REGISTER_COUNT, STATUS_BLOCK, Telegram
from gateway.view import CameraHealth

MAP_VERSION = 3  # holding register `map_version`; raise it when an address changes meaning or is added
MAX_FENCES = 16  # fence counts mapped at input registers 32-63
CELL_REGISTERS = 64  # input registers 0-63: the unit's cell (telegram and what follows it)
CAMERA_START = CELL_REGISTERS  # input registers 64-191: camera i's stream-health block at 64 + 8i
CAMERA_STRIDE = 8
CAMERA_SLOTS = MAX_CAMERAS  # every camera a profile may list has its slot
ANY_UNIT_IDS = (0, 255)  # the "this device" ids of Modbus TCP clients (see `unit_ids`)


class Table(StrEnum):
    """The four Modbus data tables."""

    COILS = "coils"
    DISCRETE_INPUTS = "discrete inputs"
    HOLDING_REGISTERS = "holding registers"
    INPUT_REGISTERS = "input registers"


@dataclass(frozen=True, slots=True)
class Point:
    """One entry of the map: a table, an address, how many registers (or bits), access and value range."""

    table: Table
    address: int
    size: int  # registers for register tables, bits for coils and discrete inputs
    name: str
    access: Literal["R", "RW"]
    meaning: str
    minimum: int = 0
    maximum: int | None = 0xFFFF  # None: depends on the profile (see `value_range`)

    @property
    def writable(self) -> bool:
        return self.access == "RW"

    @property
    def addresses(self) -> range:
        return range(self.address, self.address + self.size)


# Codes of the configuration read-back (holding registers). 0 is never used: it means "unknown".
DETECTOR_CODES: dict[str, int] = {kind: entry.code for kind, entry in DETECTORS.items()}  # from the registry
RESTART_CODES: dict[str, int] = {"auto": 1, "manual": 2}

INPUT_REGISTERS: tuple[Point, ...] = tuple(
    Point(Table.INPUT_REGISTERS, f.address, f.words, f.name, "R", f.meaning) for f in STATUS_BLOCK
) + (
    Point(Table.INPUT_REGISTERS, 28, 2, "teach_crc", "R",
          "CRC-32 of the taught cell model in use, high word first; 0 = none (not covered by the CRC in 26-27)"),
    Point(Table.INPUT_REGISTERS, 30, 1, "active_zone_set", "R",
          "the zone set the safety logic uses now (after a switch: once safety.switch_time_s has passed)"),
    Point(Table.INPUT_REGISTERS, 31, 1, "reserved_31", "R", "reserved, reads 0"),
    Point(Table.INPUT_REGISTERS, 32, 2 * MAX_FENCES, "fence_counts", "R",
          f"fence i (profile order, i < {MAX_FENCES}): crossings in at 32 + 2i, out at 33 + 2i, since start, "
          "saturating at 65535; 0 for fences that do not exist"),
    Point(Table.INPUT_REGISTERS, CAMERA_START, CAMERA_STRIDE * CAMERA_SLOTS, "camera_health", "R",
          f"stream health of camera i (profile order of `cameras:`, i < {CAMERA_SLOTS}; camera 0 in a "
          f"one-camera profile) at {CAMERA_START} + {CAMERA_STRIDE}i, the fields of the camera block below; "
          "the same on every unit id; a slot without a camera reads 0"),
)
EXTRA_START = REGISTER_COUNT  # input registers after the telegram: written with it in one slice


@dataclass(frozen=True, slots=True)
class CameraField:
    """One field of a camera's stream-health block: its offset in the block, width, name, meaning."""

    offset: int
    words: int
    name: str
    meaning: str


CAMERA_PRESENT, CAMERA_OK, CAMERA_READY = 1 << 0, 1 << 1, 1 << 2  # bits of the block's `camera_status`

# One camera's block (input registers 64 + 8i ...). Zero is the safe reading: a slot without a camera, or a
# camera without a frame, has `camera_status` bit 1 (ok) = 0.
CAMERA_BLOCK: tuple[CameraField, ...] = (
    CameraField(0, 1, "camera_status", "bit 0 present (a camera of the profile is in this slot), bit 1 ok "
                "(frames have arrived and no fault bit is set), bit 2 ready (its detector has warmed up); "
                "0 = no camera"),
    CameraField(1, 1, "fps_x10", "frames per second x 10, saturating at 65535"),
    CameraField(2, 1, "frame_age_ms", "age of its last frame when read, ms, saturating at 65535; 65535 "
                "before its first frame"),
    CameraField(3, 1, "camera_fault_bits", "the camera's own fault bits (bits of input register 2: no "
                "frame, frozen stream, invalid frame, camera lost, ...), 0 = none; they STOP the cells in "
                "`cell_bits` (unless a zone is redundant, docs/cells.md)"),
    CameraField(4, 2, "frames", "frames processed since start, high word first (wraps at 2^32)"),
    CameraField(6, 1, "dropped", "frames the loop never took (a newer one replaced them), saturating at 65535"),
    CameraField(7, 1, "cell_bits", "bit j = 1 when this camera covers cell j (profile order of `cells:`)"),
)


def _fault_point(bit: int) -> Point:
    try:
        info = FAULT_INFO[Fault(1 << bit)]
    except (KeyError, ValueError):
        return Point(Table.DISCRETE_INPUTS, 16 + bit, 1, f"fault_bit_{bit}", "R",
                     f"fault bit {bit} of input register 2 (reserved, reads 0)", 0, 1)
    return Point(Table.DISCRETE_INPUTS, 16 + bit, 1, f"fault_{fault_names(info.fault)[0]}", "R",
                 f"1 = fault active: {info.title} (bit {bit} of input register 2)", 0, 1)


DISCRETE_INPUTS: tuple[Point, ...] = tuple(
    [Point(Table.DISCRETE_INPUTS, i, 1, f"zone_{i}_clear", "R",
           f"1 = zone {i} (profile order) is clear; bit {i} of input register 1", 0, 1)
     for i in range(MAX_ZONES)]
    + [_fault_point(bit) for bit in range(16)]
)

COILS: tuple[Point, ...] = (
    Point(Table.COILS, 0, 1, "reset_request", "RW",
          "reset of the restart interlock: acts on the rising edge (write 0, then 1); reads back the last value written",
          0, 1),
    Point(Table.COILS, 1, 1, "ffc_request", "RW",
          "request a flat-field correction: acts on the rising edge; reads back the last value written", 0, 1),
    Point(Table.COILS, 2, 1, "teach_start", "RW",
          "teach-in start on the rising edge; writing it is the PLC's confirmation that the cell is empty and "
          "the machinery runs its normal cycle. The write is answered OK; a refused start is a `teach_refused` "
          "event and input register 5 bit 5 (teaching) stays 0", 0, 1),
    Point(Table.COILS, 3, 1, "teach_cancel", "RW",
          "cancel a running teach-in on the rising edge (the old cell model, if any, stays in use)", 0, 1),
)

HOLDING_REGISTERS: tuple[Point, ...] = (
    Point(Table.HOLDING_REGISTERS, 0, 1, "plc_lifesign", "RW",
          "PLC life-sign: the PLC changes it; unchanged for safety.plc_watchdog_s = fault (0 s disables)"),
    Point(Table.HOLDING_REGISTERS, 1, 1, "zone_set", "RW",
          "write: request a zone set of the unit's cell (index into its zone sets); a set that does not exist is "
          "answered exception 03 and is a CONFIG_ERROR fault (STOP) until a valid set is selected. "
          "Read: the ACTIVE zone set (input register 30), so it changes after safety.switch_time_s",
          0, None),
    Point(Table.HOLDING_REGISTERS, 2, 1, "zone_set_count", "R", "number of zone sets of the cell (the profile's in a one-cell profile)"),
    Point(Table.HOLDING_REGISTERS, 3, 1, "zone_count", "R", "zones in the active zone set (holding register 1)"),
    Point(Table.HOLDING_REGISTERS, 4, 1, "protective_zone_bits", "R",
          "bit i = 1 when zone i of that zone set is protective"),
    Point(Table.HOLDING_REGISTERS, 5, 1, "warning_zone_bits", "R", "bit i = 1 when zone i is a warning zone"),
    Point(Table.HOLDING_REGISTERS, 6, 1, "monitor_zone_bits", "R", "bit i = 1 when zone i is a monitor zone"),
    Point(Table.HOLDING_REGISTERS, 7, 1, "detector_kind", "R",
          "detector.kind of the cell's cameras: " + ", ".join(f"{c} = {k}" for k, c in DETECTOR_CODES.items())
          + "; 0 = its cameras use different detectors"),
    Point(Table.HOLDING_REGISTERS, 8, 1, "restart_mode", "R",
          "the cell's restart (safety.restart): " + ", ".join(f"{c} = {k}" for k, c in RESTART_CODES.items())),
    Point(Table.HOLDING_REGISTERS, 9, 1, "clear_time_ms", "R", "the cell's clear_time_s in ms (saturating)"),
    Point(Table.HOLDING_REGISTERS, 10, 1, "frame_timeout_ms", "R",
          "the longest frame_timeout_s of the cell's cameras (safety.frame_timeout_s) in ms (saturating)"),
    Point(Table.HOLDING_REGISTERS, 11, 1, "fault_clear_ms", "R", "the cell's fault_clear_s in ms (saturating)"),
    Point(Table.HOLDING_REGISTERS, 12, 1, "plc_watchdog_ms", "R", "the cell's plc_watchdog_s in ms (saturating)"),
    Point(Table.HOLDING_REGISTERS, 13, 1, "switch_time_ms", "R", "the cell's switch_time_s in ms (saturating)"),
    Point(Table.HOLDING_REGISTERS, 14, 1, "unit_id", "R",
          "the cell's own unit id (cells[i].modbus_unit_id; modbus.unit_id in a one-cell profile, 1 when that is 0)"),
    Point(Table.HOLDING_REGISTERS, 15, 3, "gateway_version", "R", "gateway version: major, minor, patch"),
    Point(Table.HOLDING_REGISTERS, 18, 1, "map_version", "R", f"version of this register map ({MAP_VERSION})"),
)

TABLES: dict[Table, tuple[Point, ...]] = {
    Table.COILS: COILS,
    Table.DISCRETE_INPUTS: DISCRETE_INPUTS,
    Table.HOLDING_REGISTERS: HOLDING_REGISTERS,
    Table.INPUT_REGISTERS: INPUT_REGISTERS,
}


@cache
def table_size(table: Table) -> int:
    """Number of addresses (registers or bits) defined in `table`; 0 .. size-1 are valid."""
    return max(p.address + p.size for p in TABLES[table])


def point_at(table: Table, address: int) -> Point | None:
    """The point that covers `address` in `table`, or None."""
    for p in TABLES[table]:
        if p.address <= address < p.address + p.size:
            return p
    return None


def value_range(point: Point, zone_sets: int) -> tuple[int, int]:
    """The values a PLC may write to `point` of a cell with `zone_sets` zone sets (inclusive)."""
    if point.name == "zone_set":
        return 0, zone_sets - 1
    return point.minimum, 0xFFFF if point.maximum is None else point.maximum


# --- unit ids ---------------------------------------------------------------------------------------------

def unit_ids(layout: CellsLayout) -> dict[int, int]:
    """Unit id -> cell index (profile order of `cells:`): cell i answers on its `modbus_unit_id`. In a
    one-cell profile 0 and 255 reach the cell too (as before cells existed); in a profile of several cells
    they are no cell: the server answers them as the gateway itself (docs/modbus.md, Unit ids)."""
    plans = layout.plans()
    ids = {plan.modbus_unit_id: i for i, plan in enumerate(plans)}
    if len(plans) == 1:
        ids.update(dict.fromkeys(ANY_UNIT_IDS, 0))
    return ids


# --- holding registers: the configuration read-back of a cell ------------------------------------------------

@dataclass(frozen=True, slots=True)
class CellReadback:
    """What a cell's holding registers 2-18 read back: its zone sets, timings and unit id."""

    unit_id: int
    set_roles: tuple[tuple[str, ...], ...]  # per zone set, the role of each zone (telegram bit order)
    detector_code: int  # of its cameras; 0 when they use different detectors
    safety: SafetyConfig  # restart, clear_time_s, fault_clear_s, plc_watchdog_s, switch_time_s of the cell
    frame_timeout_s: float  # the longest frame_timeout_s of its cameras


def cell_readbacks(profile: Profile, layout: CellsLayout | None = None) -> tuple[CellReadback, ...]:
    """The read-back of every cell of `profile` (layout: `layout_of(profile)`, when already at hand)."""
    layout = layout if layout is not None else layout_of(profile)
    cameras = {c.name: c for c in layout.cameras}
    out = []
    for i, plan in enumerate(layout.plans()):
        own = [cameras[name] for name in plan.cameras] or list(layout.cameras)
        codes = {detector_code(c.detector.kind) for c in own}
        out.append(CellReadback(
            unit_id=plan.modbus_unit_id,
            set_roles=tuple(tuple(z.role for z in zones) for zones in plan.sets),
            detector_code=codes.pop() if len(codes) == 1 else 0,
            safety=cell_safety(profile, i),
            frame_timeout_s=max(c.frame_timeout_s for c in own)))
    return tuple(out)


def _ms(seconds: float) -> int:
    return max(0, min(0xFFFF, round(seconds * 1000)))


def _version_words() -> list[int]:
    words = []
    for part in (__version__.split(".") + ["0", "0", "0"])[:3]:
        digits = "".join(ch for ch in part if ch.isdigit())
        words.append(min(0xFFFF, int(digits or 0)))
    return words


def holding_values(profile: Profile, zone_set: int = 0, cell: int = 0) -> list[int]:
    """The holding registers as read back for cell `cell` of `profile` with zone set `zone_set` active."""
    return readback_values(cell_readbacks(profile)[cell], zone_set)


def readback_values(cell: CellReadback, zone_set: int = 0) -> list[int]:
    """The holding registers of `cell` with zone set `zone_set` active (0 and 1 as the PLC last wrote them
    are the server's)."""
    sets = cell.set_roles
    roles = sets[zone_set] if 0 <= zone_set < len(sets) else ()
    role_bits = {"protective": 0, "warning": 0, "monitor": 0}
    for i, role in enumerate(roles[:MAX_ZONES]):
        role_bits[role] |= 1 << i
    safety = cell.safety
    values = {
        "plc_lifesign": [0],
        "zone_set": [zone_set],
        "zone_set_count": [len(sets)],
        "zone_count": [len(roles)],
        "protective_zone_bits": [role_bits["protective"]],
        "warning_zone_bits": [role_bits["warning"]],
        "monitor_zone_bits": [role_bits["monitor"]],
        "detector_kind": [cell.detector_code],
        "restart_mode": [RESTART_CODES.get(safety.restart, 0)],
        "clear_time_ms": [_ms(safety.clear_time_s)],
        "frame_timeout_ms": [_ms(cell.frame_timeout_s)],
        "fault_clear_ms": [_ms(safety.fault_clear_s)],
        "plc_watchdog_ms": [_ms(safety.plc_watchdog_s)],
        "switch_time_ms": [_ms(safety.switch_time_s)],
        "unit_id": [cell.unit_id],
        "gateway_version": _version_words(),
        "map_version": [MAP_VERSION],
    }
    out = [0] * table_size(Table.HOLDING_REGISTERS)
    for p in HOLDING_REGISTERS:
        out[p.address:p.address + p.size] = values[p.name]
    return out


def extra_input_registers(telegram: Telegram) -> list[int]:
    """Input registers 28-63 for `telegram`: teach CRC, active zone set, reserved, fence counts."""
    crc = telegram.teach_crc & 0xFFFFFFFF
    out = [crc >> 16, crc & 0xFFFF, telegram.active_zone_set & 0xFFFF, 0]
    for fence_in, fence_out in telegram.fence_counts[:MAX_FENCES]:
        out += [min(0xFFFF, max(0, int(fence_in))), min(0xFFFF, max(0, int(fence_out)))]
    return out + [0] * (CELL_REGISTERS - EXTRA_START - len(out))


def camera_cell_bits(layout: CellsLayout) -> tuple[int, ...]:
    """Per camera (profile order): bit j set when the camera covers cell j."""
    plans = layout.plans()
    return tuple(sum(1 << j for j, plan in enumerate(plans) if camera.name in plan.cameras)
                 for camera in layout.cameras)


def _sat(value: float) -> int:
    return max(0, min(0xFFFF, int(value)))


def camera_registers(health: tuple[CameraHealth, ...], cell_bits: tuple[int, ...]) -> list[int]:
    """Input registers 64-191 for the cameras' stream health (`GatewayView.camera_health()`), each at its
    `index`; slots without a camera are 0."""
    out = [0] * (CAMERA_STRIDE * CAMERA_SLOTS)
    for h in health:
        if not 0 <= h.index < CAMERA_SLOTS:
            continue
        status = CAMERA_PRESENT | (CAMERA_READY if h.ready else 0)
        if h.frames > 0 and h.fault_bits == 0:
            status |= CAMERA_OK
        frames = h.frames & 0xFFFFFFFF
        age = _sat(round(h.frame_age_ms)) if h.frames > 0 else 0xFFFF
        base = CAMERA_STRIDE * h.index
        out[base:base + CAMERA_STRIDE] = [
            status, _sat(round(h.fps * 10)), age, h.fault_bits & 0xFFFF, frames >> 16, frames & 0xFFFF,
            _sat(h.dropped), cell_bits[h.index] if h.index < len(cell_bits) else 0]
    return out


def discrete_input_words(status_registers: list[int]) -> list[int]:
    """The discrete inputs as two 16-bit words (bit 0 first): zone-clear bits, fault bits."""
    return [status_registers[1], status_registers[2]]



# --- documentation ------------------------------------------------------------------------------------

BEGIN_MARK = "<!-- BEGIN GENERATED: python -m gateway.fieldbus.register_map --markdown -->"
END_MARK = "<!-- END GENERATED -->"

_FC = {
    Table.COILS: "1 read, 5 / 15 write",
    Table.DISCRETE_INPUTS: "2 read",
    Table.HOLDING_REGISTERS: "3 read, 6 / 16 write, 23 read/write",
    Table.INPUT_REGISTERS: "4 read",
}


def _range_text(p: Point) -> str:
    if p.name == "zone_set":
        return "0 .. zone sets - 1"
    if p.table in (Table.COILS, Table.DISCRETE_INPUTS):
        return "0 / 1"
    if p.access == "R":
        return ""
    return f"{p.minimum} .. {p.maximum}"


def markdown() -> str:
    """The generated part of docs/modbus.md: every table, then the fault bits."""
    lines = [BEGIN_MARK, "", f"Register map version {MAP_VERSION}. Addresses are 0-based (PDU addresses; "
             "mbpoll needs `-0`, or add 1).", ""]
    for table, points in TABLES.items():
        lines += [f"### {table.value.capitalize()} (function codes {_FC[table]})", "",
                  "| address | name | access | values | meaning |", "|---|---|---|---|---|"]
        for p in points:
            addr = str(p.address) if p.size == 1 else f"{p.address}-{p.address + p.size - 1}"
            lines.append(f"| {addr} | `{p.name}` | {p.access} | {_range_text(p)} | {p.meaning} |")
        lines.append("")
    last = CAMERA_START + CAMERA_STRIDE * CAMERA_SLOTS - 1
    lines += [f"### Camera stream-health block (input registers {CAMERA_START}-{last})", "",
              f"Camera i (profile order of `cameras:`; camera 0 in a one-camera profile) at {CAMERA_START} + "
              f"{CAMERA_STRIDE}i, the same on every unit id. A slot without a camera reads 0 (no camera, not ok).",
              "", f"| offset | camera 0 | camera {CAMERA_SLOTS - 1} | name | meaning |", "|---|---|---|---|---|"]
    for f in CAMERA_BLOCK:
        def span(camera: int, f: CameraField = f) -> str:
            first = CAMERA_START + CAMERA_STRIDE * camera + f.offset
            return str(first) if f.words == 1 else f"{first}-{first + f.words - 1}"
        offset = str(f.offset) if f.words == 1 else f"{f.offset}-{f.offset + f.words - 1}"
        lines.append(f"| {offset} | {span(0)} | {span(CAMERA_SLOTS - 1)} | `{f.name}` | {f.meaning} |")
    lines.append("")
    lines += ["### Fault bits (input register 2, discrete inputs 16-31)", "",
              "| bit | discrete input | name | meaning | remedy |", "|---|---|---|---|---|"]
    for info in FAULTS:
        bit = int(info.fault).bit_length() - 1
        lines.append(f"| {bit} | {16 + bit} | `{fault_names(info.fault)[0]}` ({info.title}) | {info.meaning} | "
                     f"{info.remedy} |")
    lines += ["", "Every active fault forces STOP. Bits not listed are reserved and read 0.", "", END_MARK]
    return "\n".join(lines) + "\n"


def generated_section(text: str) -> str:
    """The generated part of a document (between the markers, markers included), or '' when absent."""
    start = text.find(BEGIN_MARK)
    end = text.find(END_MARK)
    if start < 0 or end < start:
        return ""
    return text[start:end + len(END_MARK)] + "\n"


def update_document(path: Path) -> bool:
    """Rewrite the generated part of `path`; True when it changed."""
    text = path.read_text(encoding="utf-8")
    old = generated_section(text)
    if not old:
        raise ValueError(f"{path}: no generated section (markers {BEGIN_MARK!r} .. {END_MARK!r})")
    new_text = text.replace(old, markdown())
    if new_text != text:
        path.write_text(new_text, encoding="utf-8")
    return new_text != text


def units_text(profile: Profile) -> str:
    """The unit ids `profile` answers, one line each: the cell behind it and its cameras."""
    layout = layout_of(profile)
    plans = layout.plans()
    lines = []
    for uid, cell in sorted(unit_ids(layout).items()):
        plan = plans[cell]
        lines.append(f"unit {uid}: cell {cell} {plan.name!r} (cameras {', '.join(plan.cameras) or '-'})")
    if len(plans) > 1:
        lines.append(f"unit {' and '.join(map(str, ANY_UNIT_IDS))}: the gateway itself (FC 43, camera blocks "
                     f"{CAMERA_START}-{CAMERA_START + CAMERA_STRIDE * CAMERA_SLOTS - 1}); other requests 0B")
    lines.append("any other unit id: exception 0B")
    for i, camera in enumerate(layout.cameras):
        first = CAMERA_START + CAMERA_STRIDE * i
        lines.append(f"camera {i} {camera.name!r}: input registers {first}-{first + CAMERA_STRIDE - 1}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gateway.fieldbus.register_map",
                                     description="Print or update the Modbus register map documentation.")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--markdown", action="store_true", help="print the generated section")
    group.add_argument("--update", type=Path, metavar="DOC", help="rewrite the generated section of DOC")
    group.add_argument("--units", type=Path, metavar="PROFILE", help="print the unit ids PROFILE answers")
    args = parser.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown())
        return 0
    if args.units:
        try:
            sys.stdout.write(units_text(load_profile(args.units)))
        except ProfileError as err:
            print(f"{args.units}: {err}", file=sys.stderr)
            return 2
        return 0
    changed = update_document(args.update)
    print(f"{args.update}: {'updated' if changed else 'up to date'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
