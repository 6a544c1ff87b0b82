"""Fault codes: the one table of every fault the gateway raises, its bit, its EMCY code and its meaning.

Modbus (input register 2), CANopen (TPDO1, EMCY, 0x1001/0x1003) and the docs all read this table.
Every active fault forces STOP.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntFlag


class Fault(IntFlag):
    """Fault bits of the status telegram (input register 2). 0 = no fault."""

    NONE = 0
    NO_FRAME = 1 << 0
    FROZEN_STREAM = 1 << 1
    INVALID_FRAME = 1 << 2
    FFC_BLIND = 1 << 3
    DETECTOR_ERROR = 1 << 4
    PLC_LIFESIGN_LOST = 1 << 5
    CONFIG_ERROR = 1 << 6
    CAMERA_TAMPERED = 1 << 7
    CAN_HEARTBEAT_LOST = 1 << 8
    CAMERA_LOST = 1 << 9
    CAMERA_OVERHEAT = 1 << 10
    TEACH_REQUIRED = 1 << 11
    SCENE_SHIFT = 1 << 12
    RPDO_TIMEOUT = 1 << 13
    SHUTDOWN = 1 << 15


# CiA 301 error register (0x1001) bits
ERR_GENERIC = 1 << 0
ERR_TEMPERATURE = 1 << 3
ERR_COMMUNICATION = 1 << 4
ERR_DEVICE_PROFILE = 1 << 5
ERR_MANUFACTURER = 1 << 7


@dataclass(frozen=True, slots=True)
class FaultInfo:
    """What one fault bit means, how it is signalled on CANopen and when it clears."""

    fault: Fault
    title: str
    meaning: str
    emcy_code: int  # CiA 301 emergency error code
    error_register: int  # bits set in 0x1001 while active (generic bit 0 is always added)
    remedy: str


FAULTS: tuple[FaultInfo, ...] = (
    FaultInfo(Fault.NO_FRAME, "no frame",
              "No frame arrived within safety.frame_timeout_s.", 0x8100, ERR_COMMUNICATION,
              "Check the camera cable and USB power; see docs/hardware.md."),
    FaultInfo(Fault.FROZEN_STREAM, "frozen stream",
              "Consecutive identical frames (or a telemetry counter that does not advance) outside an FFC.",
              0xFF01, ERR_MANUFACTURER, "The camera stream stalled; the recovery ladder reopens it."),
    FaultInfo(Fault.INVALID_FRAME, "invalid frame",
              "Wrong shape, NaN/inf, or pixels outside the plausible range.", 0xFF02, ERR_MANUFACTURER,
              "A badly seated Lepton gives 80x60 scrambled frames: reseat the module."),
    FaultInfo(Fault.FFC_BLIND, "FFC blind time",
              "The camera is doing a flat-field correction and shows a frozen image.", 0xFF03, ERR_MANUFACTURER,
              "Clears by itself after the FFC; a PLC can request FFC at a convenient moment (coil 1)."),
    FaultInfo(Fault.DETECTOR_ERROR, "detector error",
              "The detector raised an exception on a frame (logged with traceback).", 0x6100, ERR_MANUFACTURER,
              "See the event log; report the traceback."),
    FaultInfo(Fault.PLC_LIFESIGN_LOST, "PLC life-sign lost",
              "Holding register 0 did not change for safety.plc_watchdog_s.", 0x8130, ERR_COMMUNICATION,
              "The PLC must change holding register 0 periodically (0 s disables the watchdog)."),
    FaultInfo(Fault.CONFIG_ERROR, "configuration error",
              "The active configuration is invalid (e.g. a zone set that does not exist was selected).",
              0x6300, ERR_DEVICE_PROFILE, "Select an existing zone set; check the profile."),
    FaultInfo(Fault.CAMERA_TAMPERED, "camera masked or blinded",
              "The scene became uniform, or far colder or hotter than it was.", 0xFF04, ERR_MANUFACTURER,
              "Remove whatever covers or blinds the camera."),
    FaultInfo(Fault.CAN_HEARTBEAT_LOST, "controller heartbeat lost",
              "The CANopen heartbeat of the controller watched in 0x1016 was not received in time.",
              0x8130, ERR_COMMUNICATION, "Check the CAN wiring and the controller."),
    FaultInfo(Fault.CAMERA_LOST, "camera lost",
              "The camera disconnected and the recovery ladder has not found it again.", 0x5000, ERR_GENERIC,
              "Check the USB connection; `thermal-gateway devices` lists the boards."),
    FaultInfo(Fault.CAMERA_OVERHEAT, "camera overheat",
              "The Lepton reports overheat in its telemetry.", 0x4200, ERR_TEMPERATURE,
              "Improve ventilation of the camera housing."),
    FaultInfo(Fault.TEACH_REQUIRED, "teach-in required",
              "detector.presence.teach is `required` and no taught cell model exists.", 0xFF05, ERR_MANUFACTURER,
              "Run a teach-in with the cell empty and the machinery cycling (web page, CLI, coil 2, CANopen)."),
    FaultInfo(Fault.SCENE_SHIFT, "scene shift",
              "The taught cell model no longer matches the scene (camera moved?).", 0xFF06, ERR_MANUFACTURER,
              "Check the camera mounting; teach the cell again if the camera was moved on purpose."),
    FaultInfo(Fault.RPDO_TIMEOUT, "RPDO timeout",
              "A CANopen RPDO with an event timer (0x1400 sub 5) was not received in time.", 0x8250,
              ERR_COMMUNICATION, "Check the controller's PDO transmission and the CAN wiring."),
    FaultInfo(Fault.SHUTDOWN, "shutting down",
              "The gateway is stopping (final STOP telegram).", 0xFF0F, ERR_MANUFACTURER,
              "Restart the gateway; it starts in STOP."),
)

FAULT_INFO: dict[Fault, FaultInfo] = {info.fault: info for info in FAULTS}


def fault_names(bits: int) -> list[str]:
    """Names of the fault bits set in `bits` (unknown bits as 'bit N')."""
    names = []
    for n in range(16):
        if bits & (1 << n):
            try:
                names.append((Fault(1 << n).name or f"bit {n}").lower())
            except ValueError:
                names.append(f"bit {n}")
    return names


def error_register(bits: int) -> int:
    """CiA 301 error register (0x1001) for the active fault bits."""
    reg = 0
    for info in FAULTS:
        if bits & info.fault:
            reg |= ERR_GENERIC | info.error_register
    return reg


def fault_table_markdown() -> str:
    """The fault table for docs/safety.md (tests/test_safety.py checks the doc against it)."""
    rows = ["| bit | fault | meaning | EMCY | remedy |", "|---|---|---|---|---|"]
    for info in FAULTS:
        bit = int(info.fault).bit_length() - 1
        rows.append(f"| {bit} | `{info.fault.name}` ({info.title}) | {info.meaning} | "
                    f"0x{info.emcy_code:04X} | {info.remedy} |")
    return "\n".join(rows) + "\n"
