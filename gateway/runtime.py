"""Runtime: wires sources → cell pipeline (cameras, cells, safety) → publishers, with timing and a watchdog.

One asyncio loop. Every camera has its own capture thread and its own slot of one (the newest frame wins;
dropped frames are counted per camera), so a camera that stalls, fails or re-enumerates never delays another
camera's frames: the loop never waits on a source. Detection and safety run on the loop (the pure
`CellPipeline`: one `Pipeline` per camera, one safety state machine per cell, docs/cells.md). A watchdog task
ticks it, so a hung camera still stops exactly the cells it covers, within its own frame timeout.

Offline (non-realtime) sources are replayed as fast as possible and in time order over all cameras: each
camera keeps one frame buffered and the loop always processes the one with the smallest time; the virtual
clock is that frame's time. Nothing is dropped.

The publishers come from the one table, `gateway.publisher.PUBLISHERS`; the runtime knows none of them by
name. It gives each a `PublisherContext`: the `GatewayCommands` it may send and itself as the read-only
`GatewayView` (`snapshot()`). Every cell's telegram goes to every publisher (`Telegram.cell` routes it).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

from gateway.cell_pipeline import CellPipeline
from gateway.cells import CellPlan, CellsLayout, camera_profile, layout_of
from gateway.commands import CommandInbox, Commands
from gateway.detection import Detection
from gateway.events import EventLog, LabelledEvents
from gateway.faults import Fault, fault_names
from gateway.frame import Frame
from gateway.pipeline import Pipeline
from gateway.profile import Profile, ProfileError
from gateway.publisher import Publisher, PublisherContext, build_publishers
from gateway.sources import EndOfStream, FrameSource, SourceError, make_source
from gateway.telegram import SafetyState, Telegram
from gateway.view import (
    BlobView,
    CameraHealth,
    CameraView,
    CellView,
    GatewayCommands,
    GatewaySnapshot,
    LoopStats,
    ProfileIdentity,
    PublisherStats,
    TeachView,
    ZoneView,
    status_dict,
)
from gateway.zones import ResolvedZoneSet

log = logging.getLogger("gateway")

MAX_SHUTDOWN_GRACE_S = 5.0  # a publisher asking for more is capped here (a stop must not hang)
CAPTURE_JOIN_S = 2.0  # how long the shutdown waits for all capture threads together


class FrameSlot:
    """A queue of one between a capture thread and the loop: the newest frame wins."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._frame: Frame | None = None
        self._error: BaseException | None = None
        self.consumed = threading.Event()  # set when the loop took the frame (offline replays wait on it)
        self.consumed.set()
        self.dropped = 0
        self.captured = 0

    def put(self, frame: Frame) -> None:
        with self._lock:
            if self._frame is not None:
                self.dropped += 1
            self._frame = frame
            self.captured += 1
            self.consumed.clear()

    def put_error(self, error: BaseException) -> None:
        with self._lock:
            self._error = error

    def take(self) -> tuple[Frame | None, BaseException | None]:
        with self._lock:
            frame, error = self._frame, self._error
            self._frame = None
            self._error = None
            self.consumed.set()
            return frame, error

    def take_error(self) -> BaseException | None:
        with self._lock:
            error, self._error = self._error, None
            return error

    def take_frame(self) -> Frame | None:
        with self._lock:
            frame, self._frame = self._frame, None
            self.consumed.set()
            return frame

    def peek(self) -> Frame | None:
        """The buffered frame, left in the slot (offline: which camera's frame comes first)."""
        with self._lock:
            return self._frame


def p99(values: Any) -> float:
    """The 99th percentile (nearest rank) of `values`, 0.0 when empty."""
    vals = sorted(values)
    if not vals:
        return 0.0
    return float(vals[min(len(vals) - 1, math.ceil(0.99 * len(vals)) - 1)])


def _fps(times: deque[float]) -> float:
    if len(times) < 2:
        return 0.0
    span = times[-1] - times[0]
    return (len(times) - 1) / span if span > 0 else 0.0


@dataclass
class RuntimeStats:
    """The loop's own mutable counters, over every camera and cell; what leaves the runtime is
    `loop_stats()` (a frozen LoopStats). Per camera: `CameraStats`."""

    frames: int = 0
    telegrams: int = 0
    watchdog_stops: int = 0
    # Telegrams that came too late for the safety timing (/metrics late_telegrams_total): a frame's
    # telegrams published more than the camera's frame timeout after the frame's capture (realtime sources
    # only), or a watchdog tick that ran more than one watchdog period after it was due.
    late_telegrams: int = 0
    source_errors: int = 0
    started: float = field(default_factory=time.monotonic)
    processing_us: deque[int] = field(default_factory=lambda: deque(maxlen=1000))
    frame_times: deque[float] = field(default_factory=lambda: deque(maxlen=64))
    last_publish: float | None = None
    _p99: tuple[int, float] = (-1, 0.0)  # (frames, p99) so a snapshot per WebSocket frame sorts once per frame

    def fps(self) -> float:
        """Frames per second the loop processes (over all cameras)."""
        return _fps(self.frame_times)

    def processing_p99_us(self) -> float:
        if self._p99[0] != self.frames:
            self._p99 = (self.frames, p99(self.processing_us))
        return self._p99[1]

    def loop_stats(self, cameras: Sequence[Camera], now: float) -> LoopStats:
        return LoopStats(frames=self.frames, telegrams=self.telegrams,
                         captured=sum(c.slot.captured for c in cameras),
                         dropped=sum(c.slot.dropped for c in cameras),
                         watchdog_stops=self.watchdog_stops, late_telegrams=self.late_telegrams,
                         source_errors=self.source_errors, fps=self.fps(), uptime_s=now - self.started,
                         processing_p99_us=self.processing_p99_us(), last_publish=self.last_publish)


@dataclass
class CameraStats:
    """One camera's counters (its CameraHealth)."""

    frames: int = 0
    late_telegrams: int = 0
    source_errors: int = 0
    frame_times: deque[float] = field(default_factory=lambda: deque(maxlen=64))

    def fps(self) -> float:
        return _fps(self.frame_times)


class Camera:
    """One camera of the running gateway: its source, capture thread, slot, command inbox and counters."""

    def __init__(self, index: int, name: str, source: FrameSource, inbox: CommandInbox | None,
                 frame_timeout_s: float, cells: tuple[str, ...]) -> None:
        self.index = index
        self.name = name
        self.source = source
        self.inbox = inbox  # teach-in / FFC of this camera alone; None = the one cell's inbox has them
        self.frame_timeout_s = frame_timeout_s
        self.cells = cells  # the cells it covers (a fault of this camera STOPs exactly these)
        self.slot = FrameSlot()
        self.stats = CameraStats()
        self.thread: threading.Thread | None = None
        self.ended = False  # its stream ended (EndOfStream)
        self.failing = False  # offline: its source reported an error; the replay does not wait for it
        # views rebuilt only when the pipeline's zone sets or detection change (a snapshot per WebSocket frame)
        self.zone_views: tuple[tuple[ResolvedZoneSet, ...], int, tuple[ZoneView, ...]] | None = None
        self.blob_views: tuple[Detection | None, tuple[BlobView, ...]] = (None, ())

    def zones(self, pipeline: Pipeline) -> tuple[ZoneView, ...]:
        sets, active = pipeline.zone_sets, pipeline.active_set
        cached = self.zone_views
        if cached is None or cached[0] is not sets or cached[1] != active:
            zones = sets[active].zones if active < len(sets) else ()
            views = tuple(ZoneView(index=z.index, name=z.name, role=z.role, points=z.polygon) for z in zones)
            self.zone_views = cached = (sets, active, views)
        return cached[2]

    def blobs(self, pipeline: Pipeline) -> tuple[BlobView, ...]:
        detection = pipeline.last_detection
        if self.blob_views[0] is not detection:
            views = tuple(BlobView(track_id=b.track_id, x=float(b.centroid[0]), y=float(b.centroid[1]),
                                   bbox=b.bbox, peak_c=float(b.peak_c), people=b.people)
                          for b in (detection.blobs if detection is not None else ()))
            self.blob_views = (detection, views)
        return self.blob_views[1]


class PublisherStatsMap(Mapping[str, PublisherStats]):
    """The publishers' stats of a snapshot, each read on first access (then kept): a WebSocket frame that
    shows no publisher's counters does not pay for them (a CANopen stats() is ~0.1 ms)."""

    def __init__(self, publishers: list[Publisher]) -> None:
        self._publishers = {pub.name: pub for pub in publishers}
        self._read: dict[str, PublisherStats] = {}

    def __getitem__(self, name: str) -> PublisherStats:
        if name not in self._read:
            self._read[name] = self._publishers[name].stats()
        return self._read[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._publishers)

    def __len__(self) -> int:
        return len(self._publishers)


def _first_refusal(checks: Sequence[Callable[[], str]]) -> Callable[[], str]:
    def refusal() -> str:
        return next((why for why in (check() for check in checks) if why), "")
    return refusal


class Gateway:
    """The running gateway: one profile, its cameras (a source and a capture thread each), the cell pipeline,
    every enabled publisher (a GatewayView). `pipeline`, `source` and `slot` are camera 0's."""

    def __init__(self, profile: Profile, *, source: FrameSource | None = None,
                 sources: Mapping[str, FrameSource] | None = None, events: EventLog | None = None,
                 max_frames: int | None = None, max_seconds: float | None = None,
                 publishers: list[Publisher] | None = None, enable: dict[str, bool] | None = None,
                 profile_path: str | None = None) -> None:
        """`source` is camera 0's, `sources` names a source per camera (tests, replays; a camera not named is
        built from its profile section); `publishers` replaces the table (tests); `enable` overrides the
        profile's `<name>.enabled` per name."""
        self.profile = profile
        self._profile_crc = profile.crc32()  # ~0.1 ms: once per profile, not per snapshot
        self.profile_path = profile_path  # where the zone editor saves; None = in memory only
        self.events = events if events is not None else EventLog(
            profile.logging.event_log or None, max_events=profile.logging.max_events)
        self.layout: CellsLayout = layout_of(profile)
        self.plans: tuple[CellPlan, ...] = self.layout.plans()
        names = [c.name for c in self.layout.cameras]
        given = dict(sources or {})
        unknown = sorted(set(given) - set(names))
        if unknown:
            raise ValueError(f"sources: no camera {', '.join(map(repr, unknown))}; cameras: {', '.join(names)}")
        if source is not None:
            given.setdefault(names[0], source)
        # one camera and one cell: the one inbox holds everything, as before cameras and cells existed
        self.single = len(names) == 1 and len(self.plans) == 1
        built: dict[str, FrameSource] = {}
        for name in names:
            if name in given:
                built[name] = given[name]
                continue
            cam_profile = camera_profile(profile, name)
            # the camera's discovery and recovery steps go to the gateway's event log, labelled by camera
            # (cast: make_source declares EventLog; a source only calls emit, which LabelledEvents has)
            cam_events = self.events if self.single else cast(EventLog, LabelledEvents(self.events, camera=name))
            built[name] = make_source(cam_profile.source, zones=cam_profile.zones, events=cam_events)
        kinds = {name: bool(s.realtime) for name, s in built.items()}
        if len(set(kinds.values())) > 1:
            live = ", ".join(n for n, r in kinds.items() if r)
            offline = ", ".join(n for n, r in kinds.items() if not r)
            raise ProfileError(f"cameras: {live} deliver live frames and {offline} replay on virtual time; a "
                               "gateway runs either live cameras or replays, not both")
        self.realtime = kinds[names[0]]
        self.cell_pipeline = CellPipeline(profile, self.events,
                                          request_ffc={n: s.request_ffc for n, s in built.items()})
        # commands: one inbox per cell, one per camera (teach-in and FFC of that camera)
        self.camera_inboxes: dict[str, CommandInbox] = {} if self.single else {n: CommandInbox() for n in names}
        # a cell's teach-in or FFC request goes to every camera of the cell (CellPipeline)
        self.cell_inboxes: list[CommandInbox] = [CommandInbox() for _ in self.plans]
        self.inbox = self.cell_inboxes[0]
        self.cameras: list[Camera] = [
            Camera(i, name, built[name], self.camera_inboxes.get(name), self.layout.camera(name).frame_timeout_s,
                   self.layout.cells_of_camera(name))
            for i, name in enumerate(names)]
        self.max_frames = max_frames
        self.max_seconds = max_seconds
        self.stats = RuntimeStats()
        self.last_telegram: Telegram | None = None  # cell 0's
        self.last_telegrams: list[Telegram | None] = [None] * len(self.plans)
        self._virtual_t: float | None = None
        self._cell_zones: dict[tuple[int, int], tuple[tuple[str, ...], tuple[str, ...]]] = {}
        self.commands = self._make_commands()
        self._stop = asyncio.Event()
        self._wake: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._capture_stop = threading.Event()
        self._end_of_stream = False
        self.exit_status = 0
        # last: a publisher may look at the view while it is built
        context = PublisherContext(profile=profile, commands=self.commands, events=self.events, view=self)
        self.publishers: list[Publisher] = (publishers if publishers is not None
                                            else build_publishers(context, enable))

    def _make_commands(self) -> GatewayCommands:
        cp = self.cell_pipeline
        if self.single:
            return GatewayCommands(self.inbox, apply_profile=self.apply_profile,
                                   reset_refusal=lambda: cp.reset_refusal(0),
                                   teach_refusal=lambda: cp.teach_refusal(self.cameras[0].name))

        def teach_of(name: str) -> Callable[[], str]:
            return lambda: cp.teach_refusal(name)

        def reset_of(index: int) -> Callable[[], str]:
            return lambda: cp.reset_refusal(index)

        def camera_reset(name: str) -> Callable[[], str]:
            return lambda: f"a reset is for a cell, not for camera {name!r}"

        cameras = {c.name: GatewayCommands(self.camera_inboxes[c.name], apply_profile=self.apply_profile,
                                           reset_refusal=camera_reset(c.name), teach_refusal=teach_of(c.name))
                   for c in self.cameras}
        cells = [GatewayCommands(self.cell_inboxes[i], apply_profile=self.apply_profile,
                                 reset_refusal=reset_of(i),
                                 teach_refusal=_first_refusal([teach_of(c) for c in plan.cameras]))
                 for i, plan in enumerate(self.plans)]
        # the gateway's own commands are cell 0's (as the snapshot's single fields are)
        return GatewayCommands(self.inbox, apply_profile=self.apply_profile, reset_refusal=reset_of(0),
                               teach_refusal=_first_refusal([teach_of(c) for c in self.plans[0].cameras]),
                               cells=cells if len(cells) > 1 else (),
                               cameras=cameras if len(cameras) > 1 else None)

    # --- camera 0, as the one-camera gateway had them ---------------------------------------------------

    @property
    def pipeline(self) -> Pipeline:
        """Camera 0's pipeline."""
        return self.cell_pipeline.cameras[self.cameras[0].name]

    @property
    def source(self) -> FrameSource:
        return self.cameras[0].source

    @property
    def slot(self) -> FrameSlot:
        return self.cameras[0].slot

    def apply_profile(self, new: Profile, origin: str) -> None:
        """A changed profile (zone editor, CANopen threshold write) takes effect everywhere at once:
        the pipelines (zones, thresholds, the profile CRC in every telegram) and every publisher."""
        self.cell_pipeline.apply_profile(new, self.now())  # ProfileError (nothing changed) for other cameras
        layout = layout_of(new)
        self.profile = new
        self._profile_crc = new.crc32()
        self.layout = layout
        self.plans = layout.plans()
        self._cell_zones.clear()
        for cam in self.cameras:
            cam.frame_timeout_s = layout.camera(cam.name).frame_timeout_s
        for pub in self.publishers:
            try:
                pub.apply_profile(new)
            except Exception:
                log.exception("publisher %s failed to take the new profile (from %s)", pub.name, origin)

    def publisher(self, name: str) -> Publisher | None:
        """The running publisher called `name` (None when it is not enabled)."""
        return next((p for p in self.publishers if p.name == name), None)

    # --- clock ------------------------------------------------------------------------------------------

    def now(self, frame: Frame | None = None) -> float:
        """The safety clock: monotonic time, or the frame's virtual time for as-fast-as-possible replays."""
        if not self.realtime and frame is not None:
            return frame.t
        if not self.realtime and self._virtual_t is not None:
            return self._virtual_t
        return time.monotonic()

    # --- the view ---------------------------------------------------------------------------------------

    def snapshot(self) -> GatewaySnapshot:
        """What a publisher may read, now. Cheap (called per WebSocket frame): no pixel copies; zone and
        blob views are rebuilt only when a pipeline's zone sets or detection change."""
        now = self.now()
        health = self.camera_health(now)
        views = tuple(self._camera_view(cam, health[cam.index], now) for cam in self.cameras)
        first = views[0]
        return GatewaySnapshot(
            now=now,
            telegram=self.last_telegram,
            profile=self.profile,
            identity=ProfileIdentity(name=self.profile.name, crc32=self._profile_crc,
                                     teach_crc=self.pipeline.teach_crc, teach_sha256=self.pipeline.teach_sha256,
                                     path=self.profile_path),
            shape=first.shape,
            frame=first.frame,
            active_zone_set=first.active_zone_set,
            zones=first.zones,
            blobs=first.blobs,
            teach=first.teach,
            stats=self.stats.loop_stats(self.cameras, time.monotonic()),
            publishers=PublisherStatsMap(self.publishers),
            cameras=views,
            cells=tuple(self._cell_view(i) for i in range(len(self.plans))),
        )

    def _camera_view(self, cam: Camera, health: CameraHealth, now: float) -> CameraView:
        p = self.cell_pipeline.cameras[cam.name]
        teaching = p.teaching
        started = teaching.start_t if teaching is not None else None
        teach = TeachView(running=teaching is not None, started_t=started,
                          duration_s=float(p.profile.detector.presence.teach_duration_s),
                          elapsed_s=max(0.0, now - started) if started is not None else 0.0,
                          info=p.teach_info())
        return CameraView(health=health, shape=p.shape, frame=p.last_frame, active_zone_set=p.active_set,
                          zones=cam.zones(p), blobs=cam.blobs(p), teach=teach, cells=cam.cells)

    def _cell_view(self, index: int) -> CellView:
        plan = self.plans[index]
        t = self.last_telegrams[index]
        active = t.active_zone_set if t is not None else 0
        key = (index, active)
        if key not in self._cell_zones:
            zones = plan.sets[active] if active < len(plan.sets) else ()
            self._cell_zones[key] = (tuple(z.name for z in zones), tuple(z.role for z in zones))
        names, roles = self._cell_zones[key]
        return CellView(index=index, name=plan.name, modbus_unit_id=plan.modbus_unit_id,
                        canopen_node_id=plan.canopen_node_id, cameras=plan.cameras, telegram=t,
                        active_zone_set=active, zone_names=names, zone_roles=roles)

    def camera_health(self, now: float | None = None) -> tuple[CameraHealth, ...]:
        """Every camera's stream health, in profile order (cheap: no pixels)."""
        now = self.now() if now is None else now
        dropped = {cam.name: cam.slot.dropped for cam in self.cameras}
        return tuple(dataclasses.replace(health, source_kind=str(cam.source.kind))
                     for cam, health in zip(self.cameras, self.cell_pipeline.camera_health(now, dropped),
                                            strict=True))

    def status_line(self) -> str:
        cells = []  # (cell name, its state/people/faults, its reason)
        for i, t in enumerate(self.last_telegrams):
            state = SafetyState(t.state).name if t else "STOP"
            faults = ",".join(fault_names(t.fault_bits)) if t and t.fault_bits else "-"
            cells.append((self.plans[i].name, f"state={state} people={t.people if t else 0} faults={faults}",
                          t.reason if t and t.reason else "-"))
        dropped = sum(c.slot.dropped for c in self.cameras)
        loop = f"fps={self.stats.fps():.1f} frames={self.stats.frames} dropped={dropped}"
        if self.single:
            _, cell, reason = cells[0]
            return f"{cell} {loop} reason={reason}"
        return " | ".join([*(f"{name}: {cell} reason={reason}" for name, cell, reason in cells), loop])

    def status(self) -> dict[str, Any]:
        """The current telegram and loop figures as plain data (/status), from `snapshot()`."""
        return status_dict(self.snapshot())

    # --- publishing -------------------------------------------------------------------------------------

    def _publish(self, telegram: Telegram) -> None:
        if 0 <= telegram.cell < len(self.last_telegrams):
            self.last_telegrams[telegram.cell] = telegram
        if telegram.cell == 0:
            self.last_telegram = telegram
        self.stats.telegrams += 1
        self.stats.last_publish = time.monotonic()
        for pub in self.publishers:
            try:
                pub.publish(telegram)
            except Exception:  # a broken publisher must not stop the others
                log.exception("publisher %s failed to publish", pub.name)

    def _publish_all(self, telegrams: Sequence[Telegram]) -> None:
        for telegram in telegrams:
            self._publish(telegram)

    # --- capture threads --------------------------------------------------------------------------------

    def _capture(self, cam: Camera) -> None:
        """One camera's capture thread: opens its source (retrying while it is absent) and reads frames into
        its slot. Nothing here waits on another camera."""
        loop = self._loop
        wake = self._wake
        assert loop is not None and wake is not None
        source, slot = cam.source, cam.slot
        opened = False
        first = True
        backoff = 0.5
        while not self._capture_stop.is_set():
            if not opened:  # the camera is absent (at start, or never opened): STOP, and keep looking for it
                if not first and self._capture_stop.wait(backoff):
                    return
                try:
                    source.open()
                    opened = True
                    if not first:
                        self.events.emit("source_opened", source=source.kind,
                                         **({} if self.single else {"camera": cam.name}))
                except SourceError as err:
                    if first:
                        log.error("cannot open the %s source%s: %s", source.kind,
                                  "" if self.single else f" of camera {cam.name}", err)
                    else:
                        backoff = min(backoff * 2, 10.0)
                    first = False
                    slot.put_error(err)
                    loop.call_soon_threadsafe(wake.set)
                    continue
                first = False
            try:
                frame = source.read(timeout=0.1)
            except EndOfStream as end:
                slot.put_error(end)
                loop.call_soon_threadsafe(wake.set)
                return
            except SourceError as err:
                slot.put_error(err)
                loop.call_soon_threadsafe(wake.set)
                time.sleep(0.2)
                continue
            except Exception as err:  # an unexpected source bug is a fault, not a crash
                log.exception("frame source failed%s", "" if self.single else f" (camera {cam.name})")
                slot.put_error(SourceError(f"source raised {type(err).__name__}: {err}"))
                loop.call_soon_threadsafe(wake.set)
                time.sleep(0.2)
                continue
            if frame is None:
                continue
            slot.put(frame)
            loop.call_soon_threadsafe(wake.set)
            if not self.realtime:
                # as fast as possible, but never faster than the loop consumes: no drops in offline replays
                while not slot.consumed.wait(0.1) and not self._capture_stop.is_set():
                    pass

    # --- tasks ------------------------------------------------------------------------------------------

    def _cell_commands(self, cells: tuple[int, ...] | None = None) -> list[Commands | None]:
        """What the inboxes of `cells` (all when None) hold; None for the others, whose commands wait in
        their inbox for a step of their own (a frame of one of their cameras, or a watchdog tick)."""
        if cells is None:
            return [inbox.take() for inbox in self.cell_inboxes]
        return [inbox.take() if i in cells else None for i, inbox in enumerate(self.cell_inboxes)]

    def _process(self, cam: Camera, frame: Frame) -> None:
        now = self.now(frame)
        if not self.realtime:
            if not self.single and self._virtual_t is not None and now < self._virtual_t:
                now = self._virtual_t  # a late frame (its camera had failed): the virtual clock never goes back
            self._virtual_t = now
        cam.failing = False
        telegrams = self.cell_pipeline.process(cam.name, frame,
                                               self._cell_commands(self.cell_pipeline.cells_of_camera(cam.name)),
                                               cam.inbox.take() if cam.inbox is not None else None, now)
        if self.realtime and time.monotonic() - frame.t > cam.frame_timeout_s:
            self.stats.late_telegrams += 1
            cam.stats.late_telegrams += 1
        self.stats.frames += 1
        self.stats.frame_times.append(frame.t)
        cam.stats.frames += 1
        cam.stats.frame_times.append(frame.t)
        if telegrams:
            self.stats.processing_us.append(max(t.processing_us for t in telegrams))
        self._publish_all(telegrams)
        if not self.realtime and not self.single:
            # virtual time: the frames are the clock, so the watchdog runs on them too (a camera whose
            # recording has a gap longer than its frame timeout STOPs its cells while the others go on)
            watchdog = self.cell_pipeline.tick(self._cell_commands(), now)
            self.stats.watchdog_stops += len(watchdog)
            self._publish_all(watchdog)
        if self.max_frames is not None and self.stats.frames >= self.max_frames:
            self.request_stop()

    def _next_offline(self) -> Camera | None:
        """Offline: the camera whose buffered frame is the earliest, once every camera that still delivers
        has one buffered (None = wait for one)."""
        best: tuple[float, Camera] | None = None
        for cam in self.cameras:
            frame = cam.slot.peek()
            if frame is None:
                if not cam.ended and not cam.failing:
                    return None
                continue
            if best is None or frame.t < best[0]:
                best = (frame.t, cam)
        return best[1] if best is not None else None

    async def _process_frames(self) -> None:
        assert self._wake is not None
        while not self._stop.is_set():
            await self._wake.wait()
            self._wake.clear()
            for cam in self.cameras:
                error = cam.slot.take_error()
                if error is not None:
                    self._on_source_error(cam, error)
            if self.realtime:
                ready = [(f, cam) for cam in self.cameras if (f := cam.slot.take_frame()) is not None]
                ready.sort(key=lambda pair: pair[0].t)
                for n, (frame, cam) in enumerate(ready):
                    if n:  # between the frames of several cameras the servers answer (a PLC reads the cell
                        await asyncio.sleep(0)  # just published) and the watchdog ticks: one frame at a time
                    self._process(cam, frame)
                continue
            while not self._stop.is_set():
                earliest = self._next_offline()
                if earliest is None:
                    break
                taken = earliest.slot.take_frame()
                if taken is not None:
                    self._process(earliest, taken)
                await asyncio.sleep(0)  # let the servers answer between offline frames

    def _on_source_error(self, cam: Camera, error: BaseException) -> None:
        label = {} if self.single else {"camera": cam.name}
        if isinstance(error, EndOfStream):
            self.events.emit("end_of_stream", source=str(error), **label)
            log.info("end of recording %s", error)
            cam.ended = True
            if all(c.ended for c in self.cameras):
                self._end_of_stream = True
                self.request_stop()
            else:  # the others go on; the cells this camera covers are STOP
                self._publish_all(self.cell_pipeline.source_fault(
                    cam.name, int(Fault.CAMERA_LOST), True, self.now(), f"end of stream: {error}"))
            return
        self.stats.source_errors += 1
        cam.stats.source_errors += 1
        cam.failing = True
        self._publish_all(self.cell_pipeline.source_fault(cam.name, int(Fault.CAMERA_LOST), True, self.now(),
                                                          str(error)))

    def watchdog_period_s(self) -> float:
        """A fine period, so a stalled camera is STOP within its frame timeout plus a few ms."""
        return min(0.02, min(c.frame_timeout_s for c in self.cameras) / 4)

    async def _watchdog(self) -> None:
        period = self.watchdog_period_s()
        due = time.monotonic() + period
        while not self._stop.is_set():
            await asyncio.sleep(max(0.0, due - time.monotonic()))
            now = time.monotonic()
            if now - due > period:  # the loop was blocked: this tick (and any STOP it brings) is late
                self.stats.late_telegrams += 1
            due = max(due + period, now)  # no catching up after a stall
            if not self.realtime:
                continue  # virtual time: frames are the clock
            telegrams = self.cell_pipeline.tick(self._cell_commands(), now)
            self.stats.watchdog_stops += len(telegrams)
            self._publish_all(telegrams)

    async def _housekeeping(self) -> None:
        interval = self.profile.logging.status_interval_s
        next_status = time.monotonic() + interval
        while not self._stop.is_set():
            await asyncio.sleep(min(0.25, interval))
            self.events.flush()
            if self.max_seconds is not None and time.monotonic() - self.stats.started >= self.max_seconds:
                self.request_stop()
            if time.monotonic() >= next_status:
                next_status += interval
                log.info(self.status_line())

    def shutdown_grace_s(self, publishers: list[Publisher] | None = None) -> float:
        """How long the final STOP telegrams are served before the publishers stop:
        max(safety.shutdown_grace_s, every publisher's linger_s()), capped at MAX_SHUTDOWN_GRACE_S."""
        grace = float(self.profile.safety.shutdown_grace_s)
        for pub in self.publishers if publishers is None else publishers:
            try:
                grace = max(grace, float(pub.linger_s()))
            except Exception:
                log.exception("publisher %s: linger_s failed", pub.name)
        return min(max(grace, 0.0), MAX_SHUTDOWN_GRACE_S)

    def request_stop(self) -> None:
        self._stop.set()
        if self._wake is not None:
            self._wake.set()

    # --- main -------------------------------------------------------------------------------------------

    async def run(self) -> int:
        self._loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        self.stats = RuntimeStats()
        self.events.emit("startup", profile=self.profile.name, version=_version())
        self.events.emit("profile_loaded", profile=self.profile.name, crc32=f"{self._profile_crc:#010x}")
        log.info("profile %s (CRC-32 %#010x), %s", self.profile.name, self._profile_crc,
                 ", ".join(f"{'' if self.single else c.name + ': '}source {c.source.kind}, detector "
                           f"{self.cell_pipeline.cameras[c.name].profile.detector.kind}" for c in self.cameras))
        for sig in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                self._loop.add_signal_handler(sig, self._on_signal, sig)
        started: list[Publisher] = []
        try:
            for pub in self.publishers:
                await pub.start()
                started.append(pub)
            # start-up is STOP, published for every cell before the first frame
            self._publish_all(self.cell_pipeline.tick(self._cell_commands(), self.now()))
            for cam in self.cameras:  # each opens its source in its own thread: an absent camera delays none
                cam.thread = threading.Thread(target=self._capture, args=(cam,), daemon=True,
                                              name="capture" if self.single else f"capture-{cam.name}")
                cam.thread.start()
            tasks = [asyncio.create_task(coro) for coro in
                     (self._process_frames(), self._watchdog(), self._housekeeping())]
            await self._stop.wait()
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            self._capture_stop.set()
            deadline = time.monotonic() + CAPTURE_JOIN_S
            for cam in self.cameras:
                if cam.thread is not None:
                    cam.thread.join(timeout=max(0.0, deadline - time.monotonic()))
        finally:
            # every cell's final STOP
            self._publish_all(self.cell_pipeline.shutdown(self.now()))
            # The last thing a PLC reads must be this STOP: keep serving it (nothing else is published:
            # the frame and watchdog tasks have ended) for the grace before any connection closes.
            grace = self.shutdown_grace_s(started)
            if grace > 0 and started:
                log.info("shutdown: serving the final STOP telegram%s for %.3f s before closing",
                         "" if self.single else " of every cell", grace)
                try:
                    await asyncio.sleep(grace)
                except asyncio.CancelledError:  # cancelled from outside: close now
                    pass
            for pub in reversed(started):
                try:
                    await pub.stop()
                except Exception:
                    log.exception("publisher %s failed to stop", pub.name)
            for cam in self.cameras:
                with contextlib.suppress(Exception):
                    cam.source.close()
            dropped = sum(c.slot.dropped for c in self.cameras)
            self.events.emit("shutdown", frames=self.stats.frames, dropped=dropped)
            self.events.close()
            if self._loop is not None:
                for sig in (signal.SIGTERM, signal.SIGINT):
                    with contextlib.suppress(Exception):
                        self._loop.remove_signal_handler(sig)
        log.info("stopped after %d frames (%d dropped)", self.stats.frames, sum(c.slot.dropped for c in self.cameras))
        return self.exit_status

    def _on_signal(self, sig: int) -> None:
        log.info("received %s: publishing STOP and shutting down", signal.Signals(sig).name)
        self.events.emit("signal", signal=signal.Signals(sig).name)
        self.request_stop()


def _version() -> str:
    from gateway import __version__
    return __version__
