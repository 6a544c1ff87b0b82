"""Pipeline: the pure core the runtime calls. Frame -> stream health -> detector -> zones -> safety -> Telegram.

Time is a parameter (`now`, the runtime's clock, the same clock as Frame.t). The only wall-clock read is
`time.perf_counter_ns()` around `process`, and it is only reported (register 7), never decided on.

The pipeline also runs the teach-in of the cell (STOP with Flag.TEACHING while the detector learns, the
model stored under <data_dir>/teach/, part of the configuration identity in registers 8-9), hands the
detector the blanking and guarded area of the active zone set (`configure_zones`), and applies profile
edits (`apply_profile`: only protective changes stop the cell and arm the interlock). docs/safety.md.
"""

from __future__ import annotations

import dataclasses
import datetime
import logging
import re
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from gateway.commands import Commands
from gateway.detection import Detection, Detector, make_detector
from gateway.events import EventKind, EventSink, KindFilter
from gateway.faults import Fault, fault_names
from gateway.frame import Frame
from gateway.layout import DEFAULT_SHAPE, blanking_mask, check_layout, layout_shape, zone_map_for  # noqa: F401 (DEFAULT_SHAPE re-exported)
from gateway.profile import Profile, ProfileError, SafetyConfig
from gateway.protection import ProtectionDiff, protection_changes
from gateway.safety import Conditions, SafetyLogic
from gateway.stream_health import StreamHealth
from gateway.telegram import Flag, Telegram, config_identity
from gateway.zones import Occupancy, ResolvedZoneSet, Zone, ZoneMap, polygon_mask

if TYPE_CHECKING:
    from gateway.detection.teach import TaughtModel
    from gateway.geometry import Mounting

log = logging.getLogger(__name__)

LEPTON_FFC_IMMINENT = 1
LEPTON_FFC_IN_PROGRESS = 2


def merge_commands(older: Commands | None, newer: Commands) -> Commands:
    """Edge commands seen by a tick that produced no telegram are kept for the next step."""
    if older is None or (not newer.ffc_request and not older.reset and older.zone_set is None
                         and older.teach is None):
        return newer  # nothing of the older waits (the sources only mean something with their command)
    return dataclasses.replace(
        newer,
        reset=older.reset or newer.reset,
        reset_source=newer.reset_source if newer.reset else older.reset_source,
        zone_set=newer.zone_set if newer.zone_set is not None else older.zone_set,
        zone_set_source=newer.zone_set_source if newer.zone_set is not None else older.zone_set_source,
        ffc_request=False,  # handled at once by the tick that saw it
        teach=newer.teach if newer.teach is not None else older.teach,
        teach_source=newer.teach_source if newer.teach is not None else older.teach_source,
    )


# Faults that a teach-in is the remedy for: they do not refuse a teach-in start.
TEACH_REMEDIES = Fault.TEACH_REQUIRED | Fault.SCENE_SHIFT
# Conditions of the image path that make a running teach-in learn from a bad stream: it is aborted.
TEACH_ABORTS = (Fault.NO_FRAME | Fault.FROZEN_STREAM | Fault.INVALID_FRAME | Fault.FFC_BLIND | Fault.DETECTOR_ERROR
                | Fault.CAMERA_TAMPERED | Fault.CAMERA_LOST | Fault.CAMERA_OVERHEAT | Fault.SHUTDOWN)


def teach_model_path(profile: Profile) -> Path:
    """Where the taught cell model of this profile is stored: <data_dir>/teach/<profile name>.npz."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", profile.name).strip("._") or "unnamed"
    return Path(profile.data_dir) / "teach" / f"{name}.npz"


@runtime_checkable
class TeachableDetector(Protocol):
    """A detector with a teach-in of the cell (gateway.detection.presence): what the pipeline calls."""

    def teach_start(self, now: float) -> None: ...

    def teach_cancel(self) -> None: ...

    def teach_finish(self, now: float) -> TaughtModel: ...

    def load_taught(self, model: TaughtModel | None) -> None: ...


@runtime_checkable
class ZoneAwareDetector(Protocol):
    """A detector that takes the active zone set's blanking and guarded area (gateway.detection.presence)."""

    def configure_zones(self, blanking: np.ndarray | None, guarded: np.ndarray | None) -> None: ...


@runtime_checkable
class MountingAwareDetector(Protocol):
    """A detector that sizes a person from the camera's mounting (gateway.detection.presence)."""

    def configure_mounting(self, mounting: Mounting | None) -> None: ...


@dataclasses.dataclass(frozen=True, slots=True)
class Identity:
    """The configuration identity the PLC sees: registers 8-9 and the taught model's CRC (registers 28-29)."""

    config: int  # telegram.config_identity(profile CRC, the taught model's SHA-256)
    teach_crc: int  # CRC-32 of the taught model in use, 0 = none
    teach_sha256: str | None  # hex, None = none


@dataclasses.dataclass(slots=True)
class TeachRun:
    """A teach-in in progress (Pipeline.teaching): when it started (safety clock), who asked, frames so far."""

    start_t: float
    source: str
    frames: int = 0


def _camera_faults(events: EventSink | None) -> EventSink | None:
    """What a camera of cells logs of its own state machine: its faults (the cells log state changes)."""
    return KindFilter(events, frozenset({EventKind.FAULT_RAISED, EventKind.FAULT_CLEARED})) if events else None


class ZoneEvents:
    """Zone entry/exit events of the active set, from one occupancy per step (a camera's or a cell's)."""

    def __init__(self) -> None:
        self._occupied: dict[tuple[int, int], list[float]] = {}  # (set, zone) -> last position seen inside

    def clear(self) -> None:
        self._occupied.clear()

    def update(self, occupancy: Occupancy, active: int, now: float,
               emit: Callable[..., None]) -> None:
        for z in occupancy.zones(active):
            key = (active, z.index)
            last = self._occupied.get(key)  # None = free, else the last position seen inside
            pos = [round(v, 1) for v in z.position] if z.position else []
            if z.occupied and last is None:
                emit(EventKind.ZONE_ENTRY, now, zone=z.name, role=z.role, set=active,
                     position=pos or None, people=z.people)
            elif last is not None and not z.occupied:
                emit(EventKind.ZONE_EXIT, now, zone=z.name, role=z.role, set=active, position=last or None)
            if z.occupied:
                self._occupied[key] = pos
            else:
                self._occupied.pop(key, None)


class Pipeline:
    """Stream health + detector + ZoneMap + SafetyLogic: one telegram per frame, and on every fault.

    `camera_only=True` (gateway.cell_pipeline, a profile with several cameras or cells): this pipeline is one
    camera of a cell; its own telegram is internal, the cells decide on `last_conditions`. Its safety logic
    then logs only the camera's faults (fault_raised / fault_cleared) and watches no PLC life-sign (the cells
    do), it emits no zone entry/exit (the cells
    do, from their combined occupancy; fence crossings stay the camera's), and its detector's blanking and
    guarded area follow the zone sets its cells use (`use_zone_sets`).
    """

    def __init__(self, profile: Profile, events: EventSink | None = None, detector: Detector | None = None,
                 request_ffc: Callable[[], bool] | None = None, *, camera_only: bool = False) -> None:
        self.events = events
        self.request_ffc = request_ffc
        self.camera_only = camera_only
        self.profile = profile
        self._detector_problem = ""
        self.detector = detector if detector is not None else self._make_detector(profile)
        self._configure_mounting(profile)
        self.health = StreamHealth(profile.safety)
        self.zone_map = self._make_zone_map(profile)
        set_list = profile.zone_set_list()
        self.safety = SafetyLogic(self._safety_config(profile), self.zone_map.specs, profile_crc=profile.crc32(),
                                  events=_camera_faults(events) if camera_only else events,
                                  zone_set_names=[s.name for s in set_list])
        self.last_conditions: Conditions | None = None  # what the last step decided on (the cells read it)
        self.last_frame: Frame | None = None
        self.last_detection: Detection | None = None
        self.last_occupancy: Occupancy | None = None
        self.last_telegram: Telegram | None = None
        self.ready = False
        self._start: float | None = None
        self._last_frame_now: float | None = None
        self._source_conditions = 0
        self._source_messages: dict[int, str] = {}
        self._pending: Commands | None = None
        self._zone_events = ZoneEvents()
        self._sets_in_use: tuple[int, ...] | None = None  # use_zone_sets; None = the safety logic's sets
        self._resolved: tuple[ResolvedZoneSet, ...] | None = None
        self._zones_key: tuple | None = None  # (shape, active set, previous set, map) given to configure_zones
        self._layout_problem = ""  # check_layout on the real frame size failed (CONFIG_ERROR)
        self.teaching: TeachRun | None = None
        self._identity = Identity(config=0, teach_crc=0, teach_sha256=None)  # set by _configure_safety
        self.taught: TaughtModel | None = None  # the TaughtModel in use (gateway.detection.teach), None = none
        self._taught_at: str | None = None
        self._teach_problem = ""  # a stored model that cannot be used (CONFIG_ERROR)
        self._load_taught(profile)
        self._configure_safety()

    # --- teach-in -----------------------------------------------------------------------------------

    def _teacher(self) -> TeachableDetector | None:
        """The detector, when it has a teach-in."""
        return self.detector if isinstance(self.detector, TeachableDetector) else None

    def _teach_capable(self) -> bool:
        return self._teacher() is not None

    def _teach_mode(self) -> str:
        p = self.profile.detector
        if p.kind != "presence":
            return "off"
        return getattr(p.presence, "teach", "off")

    def _load_taught(self, profile: Profile) -> None:
        """Load the stored cell model at start-up (or after a profile change); a bad file is a fault."""
        self.taught, self._taught_at, self._teach_problem = None, None, ""
        teacher = self._teacher()
        if self._teach_mode() == "off" or teacher is None:
            return
        path = teach_model_path(profile)
        if not path.exists():
            return
        try:
            from gateway.detection.teach import TaughtModel  # late: only detectors with teach-in need it

            model = TaughtModel.load(path)
            teacher.load_taught(model)
        except Exception as err:  # corrupt, incompatible or unreadable: STOP with the reason, never a crash
            self._teach_problem = f"taught cell model {path} cannot be used: {err}"
            log.error("%s", self._teach_problem)
            return
        self.taught = model
        self._taught_at = _mtime_iso(path)

    def teach_refusal(self) -> str:
        """Why a teach-in start would be refused now ('' = it would be accepted)."""
        if not self._teach_capable():
            kind = self.profile.detector.kind
            return f"detector {kind!r} has no teach-in"
        if self._teach_mode() == "off":
            return "teach-in is off (detector.presence.teach: off)"
        if self.teaching is not None:
            return "a teach-in is already running"
        if self.last_frame is None:
            return "no frame yet"
        faults = self.safety.active_faults & ~int(TEACH_REMEDIES)
        if faults:
            return "fault active: " + ", ".join(fault_names(faults))
        if not self.ready:
            return "the detector is warming up"
        return ""

    def reset_refusal(self) -> str:
        """Why a reset would be refused now ('' = it would be accepted)."""
        if self.teaching is not None:
            return "a teach-in is running"
        return self.safety.reset_refusal()

    def teach_info(self) -> dict:
        """The taught cell model in use, for /status: sha256 (hex), frames, duration_s, taught_at, path."""
        m = self.taught
        return {
            "mode": self._teach_mode(),
            "teaching": self.teaching is not None,
            "sha256": self.teach_sha256,
            "crc32": f"{self.teach_crc:#010x}" if m is not None else None,
            "frames": int(m.frames) if m is not None else None,
            "duration_s": float(m.duration_s) if m is not None else None,
            "taught_at": self._taught_at if m is not None else None,
            "path": str(teach_model_path(self.profile)) if m is not None else None,
            "problem": self._teach_problem,
        }

    def _teach_command(self, cmds: Commands, now: float) -> None:
        if cmds.teach == "start":
            refusal = self.teach_refusal()
            if refusal:
                self._emit(EventKind.TEACH_REFUSED, now, source=cmds.teach_source, reason=refusal)
                return
            teacher = self._teacher()
            try:
                if teacher is None:  # teach_refusal() said so already: not reached
                    raise RuntimeError("the detector has no teach-in")
                teacher.teach_start(now)
            except Exception as err:  # the detector refused to start: logged, the cell stays as it was
                log.exception("the detector failed to start a teach-in")
                self._emit(EventKind.TEACH_FAILED, now, source=cmds.teach_source,
                           reason=f"{type(err).__name__}: {err}", frames=0)
                return
            self.teaching = TeachRun(start_t=now, source=cmds.teach_source)
            self._emit(EventKind.TEACH_STARTED, now, source=cmds.teach_source,
                       duration_s=self.profile.detector.presence.teach_duration_s)
        elif cmds.teach == "cancel":
            if self.teaching is None:
                self._emit(EventKind.TEACH_REFUSED, now, source=cmds.teach_source,
                           reason="no teach-in is running")
                return
            self._teach_abort(now, "cancelled", source=cmds.teach_source)

    def _teach_abort(self, now: float, reason: str, source: str = "") -> None:
        teacher = self._teacher()
        try:
            if teacher is not None:
                teacher.teach_cancel()
        except Exception:
            log.exception("the detector failed to cancel its teach-in")
        teaching, self.teaching = self.teaching, None
        kind = EventKind.TEACH_CANCELLED if reason == "cancelled" else EventKind.TEACH_FAILED
        self._emit(kind, now, source=source or (teaching.source if teaching else ""), reason=reason,
                   frames=teaching.frames if teaching else 0)

    def _teach_finish(self, now: float) -> None:
        teaching = self.teaching
        assert teaching is not None
        self.teaching = None
        path = teach_model_path(self.profile)
        teacher = self._teacher()
        try:
            if teacher is None:  # a teach-in runs only on a detector that has one: not reached
                raise RuntimeError("the detector has no teach-in")
            model = teacher.teach_finish(now)
            model.save(path)
            teacher.load_taught(model)
        except Exception as err:  # TeachError (too few frames, ...) or a disk error: the old model stays
            try:
                if teacher is not None:
                    teacher.load_taught(self.taught)
            except Exception:
                log.exception("the detector failed to reload the previous taught model")
            self._emit(EventKind.TEACH_FAILED, now, source=teaching.source,
                       reason=f"{type(err).__name__}: {err}", frames=teaching.frames)
            return
        self.taught = model
        self._taught_at = _mtime_iso(path)
        self._teach_problem = ""
        self._configure_safety()  # the configuration identity (registers 8-9) includes the model
        self._emit(EventKind.TEACH_IN, now, source=teaching.source,
                   duration_s=round(now - teaching.start_t, 3), frames=teaching.frames,
                   sha256=self.teach_sha256, path=str(path), identity=f"{self.identity:#010x}")

    @property
    def identity(self) -> int:
        """The configuration identity in registers 8-9: profile CRC, and the taught model if one is in use."""
        return self._identity.config

    @property
    def teach_crc(self) -> int:
        """CRC-32 of the taught cell model in use, 0 = none (Telegram.teach_crc)."""
        return self._identity.teach_crc

    @property
    def teach_sha256(self) -> str | None:
        """SHA-256 (hex) of the taught cell model in use, None = none."""
        return self._identity.teach_sha256

    def _teach_conditions(self, conditions: int, messages: dict[int, str]) -> int:
        if self._teach_problem:
            conditions |= Fault.CONFIG_ERROR
            messages.setdefault(int(Fault.CONFIG_ERROR), self._teach_problem)
        if self._teach_mode() == "required" and self.taught is None:
            conditions |= Fault.TEACH_REQUIRED
            messages[int(Fault.TEACH_REQUIRED)] = "detector.presence.teach is required and no taught cell model exists"
        return conditions

    def _emit(self, kind: EventKind, now: float, **fields: object) -> None:
        if self.events is not None:
            self.events.emit(kind, t=round(now, 3), **fields)

    # --- detector zones (blanking per zone set) -----------------------------------------------------

    def use_zone_sets(self, sets: Sequence[int] | None) -> None:
        """The zone sets of this camera in use now (its cells' active sets, and their previous ones while they
        switch; gateway.cell_pipeline): the detector blanks only what every one of them blanks and guards the
        union of their protective and warning zones. None: the safety logic's active set (and the previous one
        while switching), as for one camera."""
        self._sets_in_use = tuple(dict.fromkeys(int(i) for i in sets)) if sets is not None else None

    def sets_in_use(self) -> tuple[int, ...]:
        """The zone sets the detector's blanking and guarded area are made of now (see use_zone_sets)."""
        if self._sets_in_use is not None:
            return self._sets_in_use
        s = self.safety
        previous = s.previous_set if s.previous_set is not None and s.switching else None
        return (s.active_set,) + ((previous,) if previous is not None and previous != s.active_set else ())

    def _configure_zones(self, shape: tuple[int, int]) -> None:
        """Tell the detector what is blanked and guarded in the sets in use: the active set (and the previous one
        while switching), or the sets a camera's cells use (`use_zone_sets`)."""
        detector = self.detector
        sets = self.sets_in_use()
        key = (shape, sets, id(self.zone_map), id(detector))
        if key == self._zones_key:
            return  # (before the isinstance of a Protocol, which costs ~50 us: this runs on every frame)
        if not isinstance(detector, ZoneAwareDetector):
            self._zones_key = key
            return
        self._zones_key = key
        blanking, guarded = None, None
        configs = self.zone_map.set_configs
        resolved = self.zone_map.resolve(shape)
        for si in sets:
            if si >= len(configs):
                continue
            b = blanking_mask(self.profile, si, shape)
            # while switching (or shared by cells on different sets), only what every set blanks stays blank
            blanking = b if blanking is None else (blanking & b)
            g = np.zeros(shape, dtype=bool)
            for z in resolved[si].zones:
                if z.role in ("protective", "warning"):
                    g |= polygon_mask(z.polygon, shape)
            guarded = g if guarded is None else (guarded | g)
        try:
            detector.configure_zones(blanking, guarded)
        except Exception:
            log.exception("the detector failed to take the zones")

    # --- construction -------------------------------------------------------------------------------

    def _make_detector(self, profile: Profile) -> Detector | None:
        try:
            self._detector_problem = ""
            return make_detector(profile.detector)
        except Exception as err:  # a detector that cannot be built is a configuration error: STOP, stay up
            self._detector_problem = f"detector {profile.detector.kind!r} cannot be built: {err}"
            log.exception("detector %r cannot be built", profile.detector.kind)
            return None

    def _configure_mounting(self, profile: Profile) -> None:
        """The camera's mounting gives the detector the expected person size per pixel (None = unknown:
        no size rule, every small warm mover in a guarded zone counts)."""
        if isinstance(self.detector, MountingAwareDetector):
            self.detector.configure_mounting(profile.mounting)

    @staticmethod
    def _make_zone_map(profile: Profile) -> ZoneMap:
        return zone_map_for(profile)  # default thresholds never above the detector's smallest person

    # --- read-only views for the web page -----------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """The frame size zones are placed on: the last frame's, else `gateway.layout.layout_shape`."""
        if self.last_frame is not None and self.last_frame.pixels.ndim == 2:
            return self.last_frame.shape
        return layout_shape(self.profile)

    @property
    def zone_sets(self) -> tuple[ResolvedZoneSet, ...]:
        """Every zone set placed on the frame (pixel polygons); `active_set` says which one is active."""
        return self.zone_map.resolve(self.shape)

    @property
    def active_set(self) -> int:
        """The index of the zone set the safety logic uses now (Telegram.active_zone_set); a camera of cells
        (camera_only): the first of the sets its cells use (`use_zone_sets`), what its view shows."""
        if self.camera_only and self._sets_in_use:
            return self._sets_in_use[0]
        return self.safety.active_set

    @property
    def active_zone_set(self) -> int:
        """The same as `active_set` (the older name)."""
        return self.safety.active_set

    @property
    def active_zones(self) -> tuple[Zone, ...]:
        """The zones of the active set with pixel polygons."""
        sets = self.zone_sets
        return sets[self.active_set].zones if self.active_set < len(sets) else ()

    # --- steps --------------------------------------------------------------------------------------

    def _commands(self, commands: Commands | None, now: float) -> Commands:
        cmds = merge_commands(self._pending, commands or Commands())
        self._pending = None
        return cmds

    def camera_command(self, commands: Commands, now: float) -> None:
        """A camera's own commands at once, between its frames (gateway.cell_pipeline): an FFC request goes to
        the source, a teach-in start or cancel is acted on (or refused with the reason, as on a frame)."""
        self._ffc(commands, now)
        if commands.teach is not None:
            self._teach_command(commands, now)

    def _ffc(self, commands: Commands | None, now: float) -> None:
        if commands is None or not commands.ffc_request:
            return
        forwarded = False
        if self.request_ffc is not None:
            try:
                forwarded = bool(self.request_ffc())
            except Exception:
                log.exception("the source failed to start an FFC")
        self._emit(EventKind.FFC_REQUESTED, now, source=commands.ffc_source or "plc", forwarded=forwarded)

    def _static_conditions(self) -> tuple[int, dict[int, str]]:
        conditions = self._source_conditions
        messages = dict(self._source_messages)
        if self._detector_problem:
            conditions |= Fault.CONFIG_ERROR
            messages[int(Fault.CONFIG_ERROR)] = self._detector_problem
        if self._layout_problem:
            conditions |= Fault.CONFIG_ERROR
            messages.setdefault(int(Fault.CONFIG_ERROR), self._layout_problem)
        conditions = self._teach_conditions(int(conditions), messages)
        return int(conditions), messages

    def _check_layout(self, shape: tuple[int, int]) -> str:
        """check_layout on the frames that really arrive (start-up checked the expected size)."""
        try:
            check_layout(self.profile, (int(shape[0]), int(shape[1])))
        except ProfileError as err:
            return f"the layout does not fit the {shape[1]}x{shape[0]} frames: {err}"
        return ""

    def _safety_config(self, profile: Profile) -> SafetyConfig:
        """The settings of this pipeline's own safety logic: the profile's; a camera of a cell watches no PLC."""
        if self.camera_only and profile.safety.plc_watchdog_s:
            return profile.safety.model_copy(update={"plc_watchdog_s": 0.0})
        return profile.safety

    def _configure_safety(self) -> None:
        """The safety settings and the configuration identity (profile CRC and taught model) of every
        telegram; called whenever the profile or the taught model changes (the CRC costs ~0.1 ms)."""
        m = self.taught
        sha = m.sha256 if m is not None else None
        self._identity = Identity(config=config_identity(self.profile.crc32(), sha),
                                  teach_crc=m.crc32 if m is not None else 0,
                                  teach_sha256=sha.hex() if sha else None)
        self.safety.configure(self._safety_config(self.profile), self._identity.config, self._identity.teach_crc)

    def _step(self, now: float, conditions: Conditions) -> Telegram:
        self.last_conditions = conditions
        telegram = self.safety.step(now, conditions)
        self.last_telegram = telegram
        return telegram

    def _flags(self, camera_flags: int = 0) -> int:
        return int(camera_flags | (Flag.TEACHING if self.teaching is not None else 0))

    def process(self, frame: Frame, commands: Commands | None, now: float) -> Telegram:
        """The telegram for one frame."""
        t0 = time.perf_counter_ns()
        if self._start is None:
            self._start = now
        self._ffc(commands, now)
        cmds = self._commands(commands, now)
        if cmds.zone_set is not None:  # before detection: the detector's blanking follows the new set at once
            self.safety.select_zone_set(cmds, now)
            cmds = dataclasses.replace(cmds, zone_set=None)
        if cmds.teach is not None:
            self._teach_command(cmds, now)
        # a frame arrived: whatever the source reported (camera lost) is over; its latch then times out
        self._source_conditions = 0
        self._source_messages = {}
        conditions, messages = self._static_conditions()

        report = self.health.check(frame)
        conditions |= report.conditions
        messages.update(report.messages)
        source_faults = int(frame.meta.get("source_faults", 0)) if frame.meta else 0
        if source_faults:  # what only the camera knows (telemetry counter stuck, TLinear off, overheat)
            conditions |= source_faults
            for bit in range(16):
                if source_faults & (1 << bit):
                    messages.setdefault(1 << bit, "reported by the camera source")
        age_s = now - frame.t
        if age_s > self.profile.safety.frame_timeout_s:
            conditions |= Fault.NO_FRAME
            messages[int(Fault.NO_FRAME)] = f"frame arrived {age_s:.2f} s after capture"

        if self.teaching is not None and conditions & TEACH_ABORTS:
            self._teach_abort(now, "the stream is not healthy: " + ", ".join(fault_names(conditions & TEACH_ABORTS)))

        detection: Detection | None = None
        occupancy: Occupancy | None = None
        if report.valid and self.detector is not None:
            try:
                self._configure_zones(frame.shape)
                detection = self.detector.detect(frame)
                self.ready = bool(detection.ready)
                sets = self.zone_map.resolve(detection.mask.shape)
                if sets is not self._resolved:
                    self._resolved = sets
                    self.safety.set_problems({s.index: s.problem() for s in sets if s.problem()})
                    self._layout_problem = self._check_layout(detection.mask.shape)
                    if self._layout_problem:
                        conditions |= Fault.CONFIG_ERROR
                        messages.setdefault(int(Fault.CONFIG_ERROR), self._layout_problem)
                occupancy = self.zone_map.update(detection)
                if self.teaching is not None:
                    self.teaching.frames += 1
                elif detection.scene_shift:
                    conditions |= Fault.SCENE_SHIFT
                    messages[int(Fault.SCENE_SHIFT)] = "the taught cell model no longer matches the scene"
            except Exception as err:
                detection, occupancy = None, None
                conditions |= Fault.DETECTOR_ERROR
                messages[int(Fault.DETECTOR_ERROR)] = f"{type(err).__name__}: {err}"
                log.exception("detector failed on frame %s", frame.seq)
                self._emit(EventKind.DETECTOR_ERROR, now, seq=frame.seq, error=f"{type(err).__name__}: {err}",
                           traceback=traceback.format_exc())

        flags = 0
        tel = frame.telemetry
        if frame.ffc_in_progress or (tel is not None and tel.ffc_state == LEPTON_FFC_IN_PROGRESS):
            flags |= Flag.FFC_IN_PROGRESS
        if frame.ffc_imminent or (tel is not None and (tel.ffc_state == LEPTON_FFC_IMMINENT or tel.ffc_desired)):
            flags |= Flag.FFC_IMMINENT

        hold = ""
        if self.teaching is not None:
            hold = "teach-in running"
            if now - self.teaching.start_t >= self.profile.detector.presence.teach_duration_s:
                self._teach_finish(now)  # this frame is still STOP; the next ones need the clear time
        flags = self._flags(flags)
        # register 7: frame in -> the safety step, which builds the telegram whole; the step itself is not
        # in it (p99 ~20 µs, benchmarks/bench_safety.py; docs/safety.md "Timing")
        elapsed_us = (time.perf_counter_ns() - t0) // 1000
        telegram = self._step(now, Conditions(
            occupancy=occupancy, ready=self.ready, commands=cmds, fault_conditions=conditions,
            fault_messages=messages, flags=flags, hold=hold, frame_age_ms=age_s * 1000.0,
            processing_us=min(0xFFFF, int(elapsed_us)), fence_counts=self.zone_map.fence_counts()))
        if telegram.fault_bits == 0 and occupancy is not None and self.ready:
            self._emit_zone_events(occupancy, now)
        self.last_frame = frame
        self.last_detection = detection
        self.last_occupancy = occupancy
        self._last_frame_now = now
        return telegram

    def _emit_zone_events(self, occupancy: Occupancy, now: float) -> None:
        if self.events is None:
            return
        if not self.camera_only:  # a camera of a cell: the cell emits entries and exits of its zones
            self._zone_events.update(occupancy, self.safety.active_set, now, self._emit)
        for c in occupancy.crossings:
            self._emit(EventKind.FENCE_CROSSED, now, fence=c.fence, direction=c.direction,
                       track=c.track_id, position=[round(v, 1) for v in c.position])

    def tick(self, commands: Commands | None, now: float) -> Telegram | None:
        """Watchdog: a STOP telegram (NO_FRAME) when the last frame is older than frame_timeout_s, else None.

        Before the first frame every tick gives a STOP telegram (WARMING_UP; NO_FRAME once frame_timeout_s
        has passed since the first call), so a PLC sees the gateway alive and stopped from the start.
        """
        if self._start is None:
            self._start = now
        self._ffc(commands, now)
        timeout = self.profile.safety.frame_timeout_s
        last = self._last_frame_now
        if last is not None and now - last <= timeout:
            self._pending = merge_commands(self._pending, commands or Commands())
            return None
        conditions, messages = self._static_conditions()
        since = last if last is not None else self._start
        if now - since > timeout:
            conditions |= Fault.NO_FRAME
            what = "since the last frame" if last is not None else "since start, no frame yet"
            messages[int(Fault.NO_FRAME)] = f"{now - since:.2f} s {what} (timeout {timeout:g} s)"
        cmds = self._commands(commands, now)
        if cmds.teach is not None:
            if cmds.teach == "start":
                self._emit(EventKind.TEACH_REFUSED, now, source=cmds.teach_source, reason="no frame")
            else:
                self._teach_command(cmds, now)
        if self.teaching is not None and conditions & Fault.NO_FRAME:
            self._teach_abort(now, "no frame")
        age_ms = (now - self.last_frame.t) * 1000.0 if self.last_frame is not None else 0.0
        return self._step(now, Conditions(
            ready=self.ready, commands=cmds, fault_conditions=conditions, fault_messages=messages,
            flags=self._flags(), hold="teach-in running" if self.teaching is not None else "",
            frame_age_ms=min(0xFFFF, age_ms), fence_counts=self.zone_map.fence_counts()))

    def source_fault(self, bits: int, active: bool, now: float, message: str = "") -> Telegram:
        """The source reports a fault (e.g. CAMERA_LOST from its recovery ladder) or its end (active=False)."""
        if self._start is None:
            self._start = now
        if active:
            self._source_conditions |= int(bits)
            for n in range(16):
                if bits & (1 << n):
                    self._source_messages[1 << n] = message
        else:
            self._source_conditions &= ~int(bits)
            for n in range(16):
                if bits & (1 << n):
                    self._source_messages.pop(1 << n, None)
        conditions, messages = self._static_conditions()
        return self._step(now, Conditions(
            ready=self.ready, commands=self._commands(None, now), fault_conditions=conditions,
            fault_messages=messages, flags=self._flags(), fence_counts=self.zone_map.fence_counts()))

    def shutdown(self, now: float) -> Telegram:
        """The final STOP telegram, with the SHUTDOWN bit."""
        if self.teaching is not None:
            self._teach_abort(now, "the gateway is stopping")
        conditions, messages = self._static_conditions()
        messages[int(Fault.SHUTDOWN)] = "the gateway is stopping"
        return self._step(now, Conditions(
            ready=self.ready, commands=self._commands(None, now), fault_conditions=conditions | Fault.SHUTDOWN,
            fault_messages=messages, flags=self._flags(), fence_counts=self.zone_map.fence_counts()))

    def apply_profile(self, profile: Profile, now: float) -> ProtectionDiff:
        """A new profile takes effect (zone editor, a publisher): checked, compared, applied.

        The layout is checked first (`check_layout` on the current frame size: ProfileError, nothing changes).
        A change that touches a protective zone, the safety settings or the detector (`protection_changes`)
        is a STOP for clear_time_s with every zone unknown and, in manual mode, the interlock armed. An edit
        of warning and monitor zones only makes the changed zones unknown (SLOW until they were seen clear)
        and keeps the history of every other zone: it neither blanks the protective zone bits nor arms the
        interlock. Logged as `profile_loaded` with the losses and the before/after geometry.
        """
        shape = self.shape
        check_layout(profile, shape)
        old = self.profile
        diff = protection_changes(old, profile, shape)
        if self.teaching is not None:
            self._teach_abort(now, "the profile changed")
        self.profile = profile
        crc = profile.crc32()
        if profile.detector != old.detector:
            self.detector = self._make_detector(profile)
            self.ready = False
            self._zones_key = None
        if profile.detector != old.detector or profile.mounting != old.mounting:
            self._configure_mounting(profile)
        if profile.safety != old.safety:
            self.health = StreamHealth(profile.safety)
        if (profile.detector != old.detector or profile.data_dir != old.data_dir or profile.name != old.name):
            self._load_taught(profile)
        self._configure_safety()
        zones_changed = (profile.zone_set_list() != old.zone_set_list() or profile.fences != old.fences
                         or profile.detector.presence.mask != old.detector.presence.mask)
        if zones_changed or diff.protective_changed:
            previous_map = self.zone_map
            self.zone_map = self._make_zone_map(profile)
            self.zone_map.carry_over(previous_map)
            keep = None
            if not diff.protective_changed:
                changed = diff.changed_zones()
                keep = {(si, spec.name) for si, specs in enumerate(self.zone_map.specs) for spec in specs
                        if (si, spec.name) not in changed}
            self.safety.set_layouts(self.zone_map.specs, [s.name for s in profile.zone_set_list()], now, keep=keep)
            self.safety.set_problems({s.index: s.problem() for s in self.zone_sets if s.problem()})
            self._zone_events.clear()
            self._resolved = None
        if diff.protective_changed:
            self.safety.protective_change(now, "profile changed: protection "
                                          + ("lost: " + "; ".join(diff.lost) if diff.lost else "changed"))
        self._emit(EventKind.PROFILE_LOADED, now, profile=profile.name, crc32=f"{crc:#010x}",
                   previous_crc32=f"{old.crc32():#010x}", zones_changed=zones_changed,
                   protective_changed=diff.protective_changed, interlock_armed=diff.protective_changed,
                   lost=diff.lost, changes=diff.changes, source="apply_profile")
        return diff


def _mtime_iso(path: Path) -> str | None:
    try:
        ts = path.stat().st_mtime
    except OSError:
        return None
    return datetime.datetime.fromtimestamp(ts, tz=datetime.UTC).isoformat(timespec="seconds")
