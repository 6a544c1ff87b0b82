"""Runtime: wires source → pipeline (detector, zones, safety) → publishers, with timing and a watchdog.

One asyncio loop. The blocking capture runs in a thread and hands frames over through a slot of one (the
newest frame wins; dropped frames are counted). Detection and safety run on the loop. A watchdog task
publishes STOP when no frame arrives in time, so a hung source still stops the machine.

The publishers come from the one table, `gateway.publisher.PUBLISHERS`; the runtime knows none of them by
name. It gives each a `PublisherContext`: the `GatewayCommands` it may send and itself as the read-only
`GatewayView` (`snapshot()`).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import threading
import time
from collections import deque
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from gateway.cells import layout_of
from gateway.commands import CommandInbox
from gateway.detection import Detection
from gateway.events import EventLog
from gateway.faults import Fault, fault_names
from gateway.frame import Frame
from gateway.pipeline import Pipeline
from gateway.profile import Profile
from gateway.publisher import Publisher, PublisherContext, build_publishers
from gateway.sources import EndOfStream, FrameSource, SourceError, make_source
from gateway.telegram import SafetyState, Telegram
from gateway.view import (
    BlobView,
    CameraHealth,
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


class FrameSlot:
    """A queue of one between the capture thread and the loop: the newest frame wins."""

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


def p99(values: Any) -> float:
    """The 99th percentile (nearest rank) of `values`, 0.0 when empty."""
    vals = sorted(values)
    if not vals:
        return 0.0
    return float(vals[min(len(vals) - 1, math.ceil(0.99 * len(vals)) - 1)])


@dataclass
class RuntimeStats:
    """The loop's own mutable counters; what leaves the runtime is `loop_stats()` (a frozen LoopStats)."""

    frames: int = 0
    telegrams: int = 0
    watchdog_stops: int = 0
    # Telegrams that came too late for the safety timing (/metrics late_telegrams_total): a frame's
    # telegram published more than safety.frame_timeout_s after the frame's capture (realtime sources
    # only), or a watchdog tick that ran more than one watchdog period after it was due.
    late_telegrams: int = 0
    source_errors: int = 0
    started: float = field(default_factory=time.monotonic)
    processing_us: deque[int] = field(default_factory=lambda: deque(maxlen=1000))
    frame_times: deque[float] = field(default_factory=lambda: deque(maxlen=64))
    last_publish: float | None = None
    _p99: tuple[int, float] = (-1, 0.0)  # (frames, p99) so a snapshot per WebSocket frame sorts once per frame

    def fps(self) -> float:
        if len(self.frame_times) < 2:
            return 0.0
        span = self.frame_times[-1] - self.frame_times[0]
        return (len(self.frame_times) - 1) / span if span > 0 else 0.0

    def processing_p99_us(self) -> float:
        if self._p99[0] != self.frames:
            self._p99 = (self.frames, p99(self.processing_us))
        return self._p99[1]

    def loop_stats(self, slot: FrameSlot, now: float) -> LoopStats:
        return LoopStats(frames=self.frames, telegrams=self.telegrams, captured=slot.captured, dropped=slot.dropped,
                         watchdog_stops=self.watchdog_stops, late_telegrams=self.late_telegrams,
                         source_errors=self.source_errors, fps=self.fps(), uptime_s=now - self.started,
                         processing_p99_us=self.processing_p99_us(), last_publish=self.last_publish)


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


class Gateway:
    """The running gateway: one profile, one source, one pipeline, every enabled publisher (a GatewayView)."""

    def __init__(self, profile: Profile, *, source: FrameSource | None = None, events: EventLog | None = None,
                 max_frames: int | None = None, max_seconds: float | None = None,
                 publishers: list[Publisher] | None = None, enable: dict[str, bool] | None = None,
                 profile_path: str | None = None) -> None:
        """`publishers` replaces the table (tests); `enable` overrides the profile's `<name>.enabled` per name."""
        self.profile = profile
        self._profile_crc = profile.crc32()  # ~0.1 ms: once per profile, not per snapshot
        self.profile_path = profile_path  # where the zone editor saves; None = in memory only
        self.inbox = CommandInbox()
        self.events = events if events is not None else EventLog(
            profile.logging.event_log or None, max_events=profile.logging.max_events)
        # the camera's discovery and recovery steps go to the gateway's event log
        self.source = source if source is not None else make_source(profile.source, zones=profile.zones,
                                                                     events=self.events)
        self.realtime = bool(self.source.realtime)
        self.pipeline = Pipeline(profile, self.events, request_ffc=self.source.request_ffc)
        self.max_frames = max_frames
        self.max_seconds = max_seconds
        self.slot = FrameSlot()
        self.stats = RuntimeStats()
        self.last_telegram: Telegram | None = None
        self._zone_views: tuple[tuple[ResolvedZoneSet, ...], int, tuple[ZoneView, ...]] | None = None
        self._blob_views: tuple[Detection | None, tuple[BlobView, ...]] = (None, ())
        self.commands = GatewayCommands(self.inbox, apply_profile=self.apply_profile,
                                        reset_refusal=self.pipeline.reset_refusal,
                                        teach_refusal=self.pipeline.teach_refusal)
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

    def apply_profile(self, new: Profile, origin: str) -> None:
        """A changed profile (zone editor, CANopen threshold write) takes effect everywhere at once:
        the pipeline (zones, thresholds, the profile CRC in every telegram) and every publisher."""
        self.pipeline.apply_profile(new, self.now())
        self.profile = new
        self._profile_crc = new.crc32()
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
        if not self.realtime and self.pipeline.last_frame is not None:
            return self.pipeline.last_frame.t
        return time.monotonic()

    # --- the view ---------------------------------------------------------------------------------------

    def snapshot(self) -> GatewaySnapshot:
        """What a publisher may read, now. Cheap (called per WebSocket frame): no pixel copies; zone and
        blob views are rebuilt only when the pipeline's zone sets or detection change."""
        p = self.pipeline
        now = self.now()
        teaching = p.teaching
        started = teaching.start_t if teaching is not None else None
        return GatewaySnapshot(
            now=now,
            telegram=self.last_telegram,
            profile=self.profile,
            identity=ProfileIdentity(name=self.profile.name, crc32=self._profile_crc, teach_crc=p.teach_crc,
                                     teach_sha256=p.teach_sha256, path=self.profile_path),
            shape=p.shape,
            frame=p.last_frame,
            active_zone_set=p.active_set,
            zones=self._zones(),
            blobs=self._blobs(),
            teach=TeachView(running=teaching is not None, started_t=started,
                            duration_s=float(self.profile.detector.presence.teach_duration_s),
                            elapsed_s=max(0.0, now - started) if started is not None else 0.0,
                            info=p.teach_info()),
            stats=self.stats.loop_stats(self.slot, time.monotonic()),
            publishers=PublisherStatsMap(self.publishers),
        )

    def camera_health(self) -> tuple[CameraHealth, ...]:
        """Every camera's stream health (one camera until the runtime runs `cameras:`; docs/cells.md)."""
        p = self.pipeline
        t = self.last_telegram
        last = p.last_frame
        age = (self.now() - last.t) * 1000.0 if last is not None else 0.0
        return (CameraHealth(index=0, name=layout_of(self.profile).cameras[0].name, fps=self.stats.fps(),
                             frame_age_ms=max(0.0, age), frames=self.stats.frames, dropped=self.slot.dropped,
                             fault_bits=t.fault_bits if t is not None else 0, ready=p.ready,
                             source_kind=str(self.source.kind)),)

    def _zones(self) -> tuple[ZoneView, ...]:
        sets, active = self.pipeline.zone_sets, self.pipeline.active_set
        cached = self._zone_views
        if cached is None or cached[0] is not sets or cached[1] != active:
            zones = sets[active].zones if active < len(sets) else ()
            views = tuple(ZoneView(index=z.index, name=z.name, role=z.role, points=z.polygon) for z in zones)
            self._zone_views = cached = (sets, active, views)
        return cached[2]

    def _blobs(self) -> tuple[BlobView, ...]:
        detection = self.pipeline.last_detection
        if self._blob_views[0] is not detection:
            views = tuple(BlobView(track_id=b.track_id, x=float(b.centroid[0]), y=float(b.centroid[1]),
                                   bbox=b.bbox, peak_c=float(b.peak_c), people=b.people)
                          for b in (detection.blobs if detection is not None else ()))
            self._blob_views = (detection, views)
        return self._blob_views[1]

    def status_line(self) -> str:
        t = self.last_telegram
        state = SafetyState(t.state).name if t else "STOP"
        faults = ",".join(fault_names(t.fault_bits)) if t and t.fault_bits else "-"
        return (f"state={state} people={t.people if t else 0} faults={faults} fps={self.stats.fps():.1f} "
                f"frames={self.stats.frames} dropped={self.slot.dropped} "
                f"reason={t.reason if t and t.reason else '-'}")

    def status(self) -> dict[str, Any]:
        """The current telegram and loop figures as plain data (/status), from `snapshot()`."""
        return status_dict(self.snapshot())

    # --- publishing -------------------------------------------------------------------------------------

    def _publish(self, telegram: Telegram) -> None:
        self.last_telegram = telegram
        self.stats.telegrams += 1
        self.stats.last_publish = time.monotonic()
        for pub in self.publishers:
            try:
                pub.publish(telegram)
            except Exception:  # a broken publisher must not stop the others
                log.exception("publisher %s failed to publish", pub.name)

    # --- capture thread ---------------------------------------------------------------------------------

    def _capture(self, opened: bool) -> None:
        loop = self._loop
        wake = self._wake
        assert loop is not None and wake is not None
        backoff = 0.5
        while not self._capture_stop.is_set():
            if not opened:  # the camera was absent at start: stay up in STOP and keep looking for it
                if self._capture_stop.wait(backoff):
                    return
                try:
                    self.source.open()
                    opened = True
                    self.events.emit("source_opened", source=self.source.kind)
                except SourceError as err:
                    backoff = min(backoff * 2, 10.0)
                    self.slot.put_error(err)
                    loop.call_soon_threadsafe(wake.set)
                    continue
            try:
                frame = self.source.read(timeout=0.1)
            except EndOfStream as end:
                self.slot.put_error(end)
                loop.call_soon_threadsafe(wake.set)
                return
            except SourceError as err:
                self.slot.put_error(err)
                loop.call_soon_threadsafe(wake.set)
                time.sleep(0.2)
                continue
            except Exception as err:  # an unexpected source bug is a fault, not a crash
                log.exception("frame source failed")
                self.slot.put_error(SourceError(f"source raised {type(err).__name__}: {err}"))
                loop.call_soon_threadsafe(wake.set)
                time.sleep(0.2)
                continue
            if frame is None:
                continue
            self.slot.put(frame)
            loop.call_soon_threadsafe(wake.set)
            if not self.realtime:
                # as fast as possible, but never faster than the loop consumes: no drops in offline replays
                while not self.slot.consumed.wait(0.1) and not self._capture_stop.is_set():
                    pass

    # --- tasks ------------------------------------------------------------------------------------------

    async def _process_frames(self) -> None:
        assert self._wake is not None
        while not self._stop.is_set():
            await self._wake.wait()
            self._wake.clear()
            frame, error = self.slot.take()
            if error is not None:
                self._on_source_error(error)
            if frame is None:
                continue
            now = self.now(frame)
            telegram = self.pipeline.process(frame, self.inbox.take(), now)
            if self.realtime and time.monotonic() - frame.t > self.profile.safety.frame_timeout_s:
                self.stats.late_telegrams += 1
            self.stats.frames += 1
            self.stats.frame_times.append(frame.t)
            self.stats.processing_us.append(telegram.processing_us)
            self._publish(telegram)
            if self.max_frames is not None and self.stats.frames >= self.max_frames:
                self.request_stop()
            if not self.realtime:
                await asyncio.sleep(0)  # let the servers answer between offline frames

    def _on_source_error(self, error: BaseException) -> None:
        if isinstance(error, EndOfStream):
            self.events.emit("end_of_stream", source=str(error))
            log.info("end of recording %s", error)
            self._end_of_stream = True
            self.request_stop()
            return
        self.stats.source_errors += 1
        telegram = self.pipeline.source_fault(int(Fault.CAMERA_LOST), True, self.now(), str(error))
        if telegram is not None:
            self._publish(telegram)

    async def _watchdog(self) -> None:
        # a fine period, so a stalled camera is STOP within frame_timeout_s plus a few ms
        period = min(0.02, self.profile.safety.frame_timeout_s / 4)
        due = time.monotonic() + period
        while not self._stop.is_set():
            await asyncio.sleep(max(0.0, due - time.monotonic()))
            now = time.monotonic()
            if now - due > period:  # the loop was blocked: this tick (and any STOP it brings) is late
                self.stats.late_telegrams += 1
            due = max(due + period, now)  # no catching up after a stall
            if not self.realtime:
                continue  # virtual time: frames are the clock
            telegram = self.pipeline.tick(self.inbox.take(), now)
            if telegram is not None:
                self.stats.watchdog_stops += 1
                self._publish(telegram)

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
        """How long the final STOP telegram is served before the publishers stop:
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
        log.info("profile %s (CRC-32 %#010x), source %s, detector %s", self.profile.name, self._profile_crc,
                 self.profile.source.kind, self.profile.detector.kind)
        for sig in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                self._loop.add_signal_handler(sig, self._on_signal, sig)
        started: list[Publisher] = []
        try:
            for pub in self.publishers:
                await pub.start()
                started.append(pub)
            first = self.pipeline.tick(self.inbox.take(), self.now())
            if first is not None:
                self._publish(first)  # start-up is STOP, published before the first frame
            try:
                self.source.open()
                opened = True
            except SourceError as err:  # absent camera: a fault (STOP), not an exit; the thread retries
                log.error("cannot open the %s source: %s", self.source.kind, err)
                self._on_source_error(err)
                opened = False
            capture = threading.Thread(target=self._capture, args=(opened,), name="capture", daemon=True)
            capture.start()
            tasks = [asyncio.create_task(coro) for coro in
                     (self._process_frames(), self._watchdog(), self._housekeeping())]
            await self._stop.wait()
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            self._capture_stop.set()
            capture.join(timeout=2.0)
        finally:
            final = self.pipeline.shutdown(self.now())
            self._publish(final)
            # The last thing a PLC reads must be this STOP: keep serving it (nothing else is published:
            # the frame and watchdog tasks have ended) for the grace before any connection closes.
            grace = self.shutdown_grace_s(started)
            if grace > 0 and started:
                log.info("shutdown: serving the final STOP telegram for %.3f s before closing", grace)
                try:
                    await asyncio.sleep(grace)
                except asyncio.CancelledError:  # cancelled from outside: close now
                    pass
            for pub in reversed(started):
                try:
                    await pub.stop()
                except Exception:
                    log.exception("publisher %s failed to stop", pub.name)
            with contextlib.suppress(Exception):
                self.source.close()
            self.events.emit("shutdown", frames=self.stats.frames, dropped=self.slot.dropped)
            self.events.close()
            if self._loop is not None:
                for sig in (signal.SIGTERM, signal.SIGINT):
                    with contextlib.suppress(Exception):
                        self._loop.remove_signal_handler(sig)
        log.info("stopped after %d frames (%d dropped)", self.stats.frames, self.slot.dropped)
        return self.exit_status

    def _on_signal(self, sig: int) -> None:
        log.info("received %s: publishing STOP and shutting down", signal.Signals(sig).name)
        self.events.emit("signal", signal=signal.Signals(sig).name)
        self.request_stop()


def _version() -> str:
    from gateway import __version__
    return __version__

