"""PureThermal2 / Lepton 3.5 frame source (`source.kind: purethermal`): V4L2 Y16 capture with telemetry.

Composes gateway.lepton: discovery by serial (usb), the capture (v4l2), camera control (uvc), the telemetry
decoder (telemetry) and the recovery ladder (recovery). The stream is opened once and kept open; it is only
closed and reopened by the ladder, with back-off, because firmware ≤ 1.3.0 freezes on repeated open/close.

What the source adds to the safety core's own checks (stream health checks shape, NaN, range and identical
frames on every Frame): the telemetry frame counter (not advancing outside FFC = FROZEN_STREAM), the FFC
state (Frame.ffc_imminent / ffc_in_progress), overheat, radiometry settings, and the Lepton's real shape
(a badly seated Lepton gives 80×60 frames: INVALID_FRAME). These bits are in `faults` and in each frame's
`meta["source_faults"]`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Literal

from pydantic import Field

from gateway.config import PluginConfig
from gateway.events import EventLog
from gateway.faults import Fault, fault_names
from gateway.frame import Frame, to_celsius
from gateway.lepton.recovery import Attempt, RecoveryLadder, Step
from gateway.lepton.telemetry import (
    FFC_IMMINENT,
    FFC_IN_PROGRESS,
    TelemetryError,
    decode_telemetry,
    footer_rows,
    gain_mode,
    split_frame,
)
from gateway.lepton.usb import Board, DiscoveryError, find_board, reset_board
from gateway.lepton.uvc import CameraControl, ControlError, V4L2Transport
from gateway.lepton.v4l2 import (
    V4L2_PIX_FMT_Y16,
    Kernel,
    OsKernel,
    RawFrame,
    V4L2Capture,
    V4L2Error,
    fourcc_name,
)
from gateway.sources import SourceError, ZoneOutline


class PureThermalConfig(PluginConfig):
    """PureThermal2 board with a Lepton 3.5, over V4L2/UVC."""

    serial: str | None = None  # pick the board by serial; None = the first one found
    device: str | None = None  # force a /dev/videoN node (skips discovery)
    telemetry: bool = True  # ask for 160x122 (telemetry rows), fall back to 160x120
    ffc_mode: Literal["auto", "manual"] = "auto"
    reopen_after_s: float = Field(2.0, gt=0, le=60)
    max_backoff_s: float = Field(30.0, gt=0, le=600)


LEPTON35_SHAPE = (120, 160)  # image rows, columns of a Lepton 3.5 (without telemetry rows)
FFC_BLIND_S = 3.0  # without telemetry: how long after our own FFC request the image counts as frozen
NOMINAL_FPS = 8.7


class PureThermalSource:
    """Frames from a PureThermal2 board with a Lepton 3.5, in °C, with telemetry and a recovery ladder."""

    kind = "purethermal"
    config_model = PureThermalConfig
    fps = NOMINAL_FPS
    realtime = True

    def __init__(self, config: PureThermalConfig, *, v4l2: Kernel | None = None, usb_backend=None,
                 sysfs_root: str = "/sys", events: EventLog | None = None,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> None:
        self.config = config
        self.kernel: Kernel = v4l2 if v4l2 is not None else OsKernel()
        self.usb_backend = usb_backend
        self.sysfs_root = sysfs_root
        self.events = events if events is not None else EventLog()
        self.clock = clock
        self.sleep = sleep
        self.ladder = RecoveryLadder(config.reopen_after_s, config.max_backoff_s)
        self.board: Board | None = None
        self.node: str | None = None
        self.capture: V4L2Capture | None = None
        self.control: CameraControl | None = None
        self.lost = False
        self.telemetry_rows = 0
        self.radiometry_checked_by: str | None = None  # "camera control" or "telemetry"
        self._lock = threading.RLock()
        self._seq = 0
        self._last_counter: int | None = None
        self._frame_faults = Fault.NONE
        self._ffc_requested_at: float | None = None
        self._warned: set[str] = set()
        self.stats = {"frames": 0, "timeouts": 0, "frozen": 0, "invalid": 0, "driver_errors": 0,
                      "device_errors": 0, "recoveries": 0, "ffc_requests": 0}

    @classmethod
    def from_config(cls, config: PureThermalConfig, *, zones: Sequence[ZoneOutline] = (),
                    events: EventLog | None = None) -> PureThermalSource:
        return cls(config, events=events)

    @classmethod
    def frame_shape(cls, config: PureThermalConfig) -> tuple[int, int]:
        return LEPTON35_SHAPE  # (telemetry rows are split off)

    # --- opening ----------------------------------------------------------------------------------------
    def open(self) -> None:
        """Find the board, start streaming Y16 and check the camera is set up for temperatures."""
        try:
            self._start(self._locate())
        except (DiscoveryError, V4L2Error, ControlError) as err:
            self._drop_capture()
            raise SourceError(f"purethermal: {err}") from None
        self.ladder.start(self.clock())

    def _locate(self) -> str:
        if self.config.device:
            return self.config.device
        serial = self.config.serial or (self.board.serial if self.board else None)
        board = find_board(serial, self.usb_backend, self.sysfs_root)
        if board.video_node is None:
            raise DiscoveryError(f"board {board.serial} at {board.bus_path} has no V4L2 capture node "
                                 "(is the uvcvideo driver loaded? see docs/hardware.md)")
        if self.board is None or board.bus_path != self.board.bus_path:
            self.events.emit("camera_found", serial=board.serial, firmware=board.firmware, bus_path=board.bus_path,
                             node=board.video_node)
        self.board = board
        if board.freezes_on_reopen and "firmware" not in self._warned:
            self._warned.add("firmware")
            self.events.emit("camera_firmware_warning", serial=board.serial, firmware=board.firmware,
                             note="firmware <= 1.3.0 freezes on repeated stream open/close; reopening backs off")
        return board.video_node

    def _start(self, node: str) -> None:
        cap = V4L2Capture(node, self.kernel)
        self.capture = cap
        cap.open()
        if V4L2_PIX_FMT_Y16 not in cap.enum_formats():
            raise V4L2Error(f"{node} offers no Y16 format (offers {', '.join(cap.formats) or 'none'}); "
                            "is this a PureThermal board with a Lepton?")
        width, height = 160, 122
        if self.config.telemetry:
            width, height = cap.set_format(160, 122)
        if not self.config.telemetry or (width, height) != (160, 122):
            width, height = cap.set_format(160, 120)  # the driver answers its nearest size: 80x60 on a bad seat
            if self.config.telemetry and footer_rows(width, height) == 0:
                self.events.emit("camera_telemetry_unavailable", node=node, format=f"{width}x{height}")
        self.telemetry_rows = footer_rows(width, height)
        cap.start()
        self.node = node
        self.control = CameraControl(V4L2Transport(cap))
        self._configure()
        self._last_counter = None
        self.events.emit("camera_stream", node=node, format=f"{fourcc_name(V4L2_PIX_FMT_Y16)}{width}x{height}",
                         telemetry=self.telemetry_rows > 0, card=cap.info.card if cap.info else "")

    def _configure(self) -> None:
        """Radiometry must be TLinear at 0.01 K with AGC off, else the pixels are not centikelvin."""
        assert self.control is not None
        try:
            tlinear = self.control.tlinear_enabled()
            resolution = self.control.tlinear_resolution()
            agc = self.control.agc_enabled()
        except ControlError as err:
            if self.telemetry_rows == 0:
                raise ControlError(f"cannot verify radiometry: camera control failed ({err}) and there is no "
                                   "telemetry to check instead") from None
            self.radiometry_checked_by = "telemetry"
            self.events.emit("camera_control_unavailable", node=self.node, error=str(err),
                             note="radiometry is checked on every frame's telemetry instead")
        else:
            if not tlinear:
                raise ControlError("radiometry: TLinear is off, Y16 pixels are not temperatures; a radiometric "
                                   "Lepton 3.5 with the stock PureThermal firmware (TLinear on, 0.01 K) is needed")
            if resolution != 0.01:
                raise ControlError(f"radiometry: TLinear resolution is {resolution} K per count; the gateway "
                                   "needs 0.01 (the power-up default); power-cycle the camera")
            if agc:
                raise ControlError("AGC is on: Y16 pixels are not temperatures (the firmware turns AGC off for Y16)")
            self.radiometry_checked_by = "camera control"
        if self.radiometry_checked_by == "camera control" and "info" not in self._warned:
            self._warned.add("info")
            try:
                self.events.emit("camera_info", lepton_serial=self.control.serial_number(),
                                 part_number=self.control.part_number(),
                                 software_version=str(self.control.software_version()))
            except ControlError as err:  # informational only
                self.events.emit("camera_info", error=str(err))
        try:
            self.control.set_ffc_mode(self.config.ffc_mode)
        except ControlError as err:
            if self.radiometry_checked_by == "camera control" or self.config.ffc_mode == "manual":
                raise ControlError(f"ffc_mode {self.config.ffc_mode}: {err}") from None

    # --- reading ----------------------------------------------------------------------------------------
    def read(self, timeout: float) -> Frame | None:
        """The next frame, None when none came within `timeout` s (or while recovering).
        Raises SourceError while the camera is lost (the ladder ended); a rediscovery is still tried every
        max_backoff_s, and frames come again once the board is back."""
        now = self.clock()
        attempt = self.ladder.due(now)
        if attempt is not None:
            self._recover(attempt)
        if self.lost:
            raise SourceError(self._lost_message())
        cap = self.capture
        if cap is None:
            due = self.ladder.next_due()
            self.sleep(max(0.0, min(timeout, (due - now) if due is not None else timeout)))
            self.stats["timeouts"] += 1
            return None
        try:
            raw = cap.read(timeout)
        except V4L2Error as err:
            self.stats["device_errors"] += 1
            self.events.emit("camera_error", node=self.node, error=str(err), gone=err.gone)
            self._drop_capture()
            return None
        self.stats["driver_errors"] = cap.errors
        if raw is None:
            self.stats["timeouts"] += 1
            return None
        now = self.clock()
        # the driver's stamp (first USB packet of the frame) makes the frame age honest; only when it is
        # in our clock (CLOCK_MONOTONIC = time.monotonic) and plausible
        if raw.timestamp is not None and self.clock is time.monotonic and 0.0 <= now - raw.timestamp < 5.0:
            return self._frame(raw, now, captured=raw.timestamp)
        return self._frame(raw, now)

    def _frame(self, raw: RawFrame, now: float, captured: float | None = None) -> Frame:
        faults = Fault.NONE
        meta: dict = {"v4l2_sequence": raw.sequence}
        try:
            image, words = split_frame(raw.data, self.telemetry_rows)
        except TelemetryError as err:
            image, words = raw.data, None
            meta["telemetry_error"] = str(err)
        telemetry = None
        if words is not None:
            telemetry = decode_telemetry(words)
            meta["gain_mode"] = gain_mode(words)
        if image.shape != LEPTON35_SHAPE:
            faults |= Fault.INVALID_FRAME
            meta["invalid"] = (f"{image.shape[1]}x{image.shape[0]} frame, a Lepton 3.5 gives 160x120: "
                               "a badly seated Lepton module")
        if telemetry is not None:
            ffc_in_progress = telemetry.ffc_state == FFC_IN_PROGRESS
            ffc_imminent = telemetry.ffc_state == FFC_IMMINENT
            if telemetry.tlinear_enabled is False or telemetry.tlinear_resolution not in (None, 0.01):
                faults |= Fault.INVALID_FRAME
                meta["invalid"] = (f"telemetry: TLinear enabled={telemetry.tlinear_enabled} resolution="
                                   f"{telemetry.tlinear_resolution}; pixels are not centikelvin")
            if telemetry.overheat:
                faults |= Fault.CAMERA_OVERHEAT
            counter = telemetry.frame_counter
            if (self._last_counter is not None and counter is not None and counter <= self._last_counter
                    and not ffc_in_progress):
                faults |= Fault.FROZEN_STREAM
                meta["frozen"] = f"telemetry frame counter stays at {counter}"
            self._last_counter = counter
        else:
            requested = self._ffc_requested_at
            ffc_in_progress = requested is not None and now - requested < FFC_BLIND_S
            ffc_imminent = False
        if faults & Fault.FROZEN_STREAM:
            self.stats["frozen"] += 1
        else:
            fixed = self.ladder.frame_ok(now)
            if fixed is not None:
                self.stats["recoveries"] += 1
                self.events.emit("camera_recovery", step="recovered", by=fixed.step.value, attempt=fixed.number,
                                 node=self.node)
        if faults & Fault.INVALID_FRAME:
            self.stats["invalid"] += 1
        self._frame_faults = faults
        meta["source_faults"] = int(faults)
        self._seq += 1
        self.stats["frames"] += 1
        return Frame(pixels=to_celsius(image, "centikelvin"), seq=self._seq,
                     t=captured if captured is not None else now, telemetry=telemetry,
                     ffc_imminent=ffc_imminent, ffc_in_progress=ffc_in_progress, meta=meta)

    # --- recovery ---------------------------------------------------------------------------------------
    def _recover(self, attempt: Attempt) -> None:
        step = attempt.step
        self.events.emit("camera_recovery", step=step.value, attempt=attempt.number,
                         waited_s=round(attempt.waited_s, 3), node=self.node,
                         serial=self.board.serial if self.board else None)
        with self._lock:
            self._drop_capture()
            if step is Step.LOST:
                self.lost = True
                raise SourceError(self._lost_message())
            try:
                if step is Step.USB_RESET:
                    if self.board is None:
                        raise DiscoveryError("no board known (source.purethermal.device forces a node): "
                                             "cannot reset its USB port")
                    # only the board with this serial at the address it had: after a re-enumeration that
                    # address may be another board's (the next rung finds this one wherever it is now)
                    if not self._still_at_its_address() or not reset_board(self.board, self.usb_backend):
                        raise DiscoveryError(f"board {self.board.serial} is not on the bus any more")
                # even a reopen asks where the board is now: after a re-enumeration its old /dev/video node
                # may be another board's, and opening it would show that board's image as this camera's
                self._start(self._locate())
            except Exception as err:  # every failure is logged and the ladder goes on; frames stay absent
                self._drop_capture()
                self.events.emit("camera_recovery", step=step.value, result="failed", error=str(err))
            else:
                self.lost = False
                self.events.emit("camera_recovery", step=step.value, result="stream restarted", node=self.node)

    def _still_at_its_address(self) -> bool:
        """True when the board with this one's serial is on the bus at the bus and address it had."""
        assert self.board is not None
        try:
            now = find_board(self.board.serial, self.usb_backend, self.sysfs_root)
        except DiscoveryError:
            return False
        return (now.bus, now.address) == (self.board.bus, self.board.address)

    def _drop_capture(self) -> None:
        if self.capture is not None:
            self.capture.close()
        self.capture = None
        self.control = None

    def _lost_message(self) -> str:
        who = f"board {self.board.serial} (last at {self.board.bus_path})" if self.board else f"node {self.node}"
        return f"camera lost: {who} did not come back after the recovery ladder"

    # --- control and status -----------------------------------------------------------------------------
    def request_ffc(self) -> bool:
        """Run a flat-field correction now (the PLC asks for it at a convenient moment). False if not possible."""
        with self._lock:
            control = self.control
            self.stats["ffc_requests"] += 1
            if control is None:
                self.events.emit("camera_ffc", result="refused", reason="no stream")
                return False
            try:
                control.run_ffc()
            except ControlError as err:
                self.events.emit("camera_ffc", result="failed", error=str(err))
                return False
            self._ffc_requested_at = self.clock()
            self.events.emit("camera_ffc", result="started")
            return True

    @property
    def faults(self) -> Fault:
        """What only the camera knows, as fault bits: NO_FRAME while recovering, CAMERA_LOST, and the last
        frame's FROZEN_STREAM / INVALID_FRAME / CAMERA_OVERHEAT."""
        bits = self._frame_faults
        if self.ladder.active:
            bits |= Fault.NO_FRAME
        if self.lost:
            bits |= Fault.CAMERA_LOST
        return bits

    def status(self) -> dict:
        """For the web page and the event log."""
        state = "lost" if self.lost else "recovering" if self.ladder.active else \
            "streaming" if self.capture is not None else "closed"
        cap = self.capture
        return {"state": state, "node": self.node, "serial": self.board.serial if self.board else None,
                "firmware": self.board.firmware if self.board else None, "bus_path": self.board.bus_path
                if self.board else None, "format": f"{cap.width}x{cap.height}" if cap else None,
                "telemetry": self.telemetry_rows > 0, "radiometry_checked_by": self.radiometry_checked_by,
                "faults": fault_names(int(self.faults)), **self.stats}

    def close(self) -> None:
        with self._lock:
            self._drop_capture()
