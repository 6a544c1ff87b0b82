"""The Modbus register map: the one definition of every address the gateway serves over Modbus TCP.

Four tables, 0-based (PDU) addresses. Input registers 0-27 are `gateway.telegram.STATUS_BLOCK` as it is
(a block read of 0-27 is the telegram with its CRC, unchanged since map version 1); 28-63 carry what is not
part of the telegram's CRC (teach-in CRC, the active zone set, fence counts); discrete inputs mirror the
zone-clear and fault bits; coils and holding registers 0-1 carry commands from the PLC; the rest of the
holding registers read back the configuration of the ACTIVE zone set. The server (gateway.fieldbus.modbus),
the tests and docs/modbus.md (`python -m gateway.fieldbus.register_map --markdown`) all read this module.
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
from gateway.detection import DETECTORS, detector_code
from gateway.faults import FAULT_INFO, FAULTS, Fault, fault_names
from gateway.profile import Profile
from gateway.telegram import MAX_ZONES, REGISTER_COUNT, STATUS_BLOCK, Telegram

MAP_VERSION = 2  # holding register `map_version`; raise it when an address changes meaning or is added
MAX_FENCES = 16  # fence counts mapped at input registers 32-63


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
)
EXTRA_START = REGISTER_COUNT  # input registers after the telegram: written with it in one slice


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
          "write: request a zone set (index into the profile's zone sets); a set that does not exist is "
          "answered exception 03 and is a CONFIG_ERROR fault (STOP) until a valid set is selected. "
          "Read: the ACTIVE zone set (input register 30), so it changes after safety.switch_time_s",
          0, None),
    Point(Table.HOLDING_REGISTERS, 2, 1, "zone_set_count", "R", "number of zone sets in the profile"),
    Point(Table.HOLDING_REGISTERS, 3, 1, "zone_count", "R", "zones in the active zone set (holding register 1)"),
    Point(Table.HOLDING_REGISTERS, 4, 1, "protective_zone_bits", "R",
          "bit i = 1 when zone i of that zone set is protective"),
    Point(Table.HOLDING_REGISTERS, 5, 1, "warning_zone_bits", "R", "bit i = 1 when zone i is a warning zone"),
    Point(Table.HOLDING_REGISTERS, 6, 1, "monitor_zone_bits", "R", "bit i = 1 when zone i is a monitor zone"),
    Point(Table.HOLDING_REGISTERS, 7, 1, "detector_kind", "R",
          "detector.kind: " + ", ".join(f"{c} = {k}" for k, c in DETECTOR_CODES.items())),
    Point(Table.HOLDING_REGISTERS, 8, 1, "restart_mode", "R",
          "safety.restart: " + ", ".join(f"{c} = {k}" for k, c in RESTART_CODES.items())),
    Point(Table.HOLDING_REGISTERS, 9, 1, "clear_time_ms", "R", "safety.clear_time_s in ms (saturating)"),
    Point(Table.HOLDING_REGISTERS, 10, 1, "frame_timeout_ms", "R", "safety.frame_timeout_s in ms (saturating)"),
    Point(Table.HOLDING_REGISTERS, 11, 1, "fault_clear_ms", "R", "safety.fault_clear_s in ms (saturating)"),
    Point(Table.HOLDING_REGISTERS, 12, 1, "plc_watchdog_ms", "R", "safety.plc_watchdog_s in ms (saturating)"),
    Point(Table.HOLDING_REGISTERS, 13, 1, "switch_time_ms", "R", "safety.switch_time_s in ms (saturating)"),
    Point(Table.HOLDING_REGISTERS, 14, 1, "unit_id", "R", "modbus.unit_id"),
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


def value_range(point: Point, profile: Profile) -> tuple[int, int]:
    """The values a PLC may write to `point` under `profile` (inclusive)."""
    if point.name == "zone_set":
        return 0, len(profile.zone_set_list()) - 1
    return point.minimum, 0xFFFF if point.maximum is None else point.maximum


def _ms(seconds: float) -> int:
    return max(0, min(0xFFFF, round(seconds * 1000)))


def _version_words() -> list[int]:
    words = []
    for part in (__version__.split(".") + ["0", "0", "0"])[:3]:
        digits = "".join(ch for ch in part if ch.isdigit())
        words.append(min(0xFFFF, int(digits or 0)))
    return words


def holding_values(profile: Profile, zone_set: int = 0) -> list[int]:
    """The holding registers as read back for `profile` with zone set `zone_set` requested."""
    sets = profile.zone_set_list()
    zones = sets[zone_set].zones if 0 <= zone_set < len(sets) else []
    role_bits = {"protective": 0, "warning": 0, "monitor": 0}
    for i, zone in enumerate(zones[:MAX_ZONES]):
        role_bits[zone.role] |= 1 << i
    values = {
        "plc_lifesign": [0],
        "zone_set": [zone_set],
        "zone_set_count": [len(sets)],
        "zone_count": [len(zones)],
        "protective_zone_bits": [role_bits["protective"]],
        "warning_zone_bits": [role_bits["warning"]],
        "monitor_zone_bits": [role_bits["monitor"]],
        "detector_kind": [detector_code(profile.detector.kind)],
        "restart_mode": [RESTART_CODES.get(profile.safety.restart, 0)],
        "clear_time_ms": [_ms(profile.safety.clear_time_s)],
        "frame_timeout_ms": [_ms(profile.safety.frame_timeout_s)],
        "fault_clear_ms": [_ms(profile.safety.fault_clear_s)],
        "plc_watchdog_ms": [_ms(profile.safety.plc_watchdog_s)],
        "switch_time_ms": [_ms(profile.safety.switch_time_s)],
        "unit_id": [profile.modbus.unit_id],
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
    return out + [0] * (table_size(Table.INPUT_REGISTERS) - EXTRA_START - len(out))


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gateway.fieldbus.register_map",
                                     description="Print or update the Modbus register map documentation.")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--markdown", action="store_true", help="print the generated section")
    group.add_argument("--update", type=Path, metavar="DOC", help="rewrite the generated section of DOC")
    args = parser.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown())
        return 0
    changed = update_document(args.update)
    print(f"{args.update}: {'updated' if changed else 'up to date'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
