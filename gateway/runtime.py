"""Runtime: wires source → pipeline (detector, zones, safety) → publishers, with timing and a watchdog.

One asyncio loop. The blocking capture runs in a thread and hands frames over through a slot of one (the
newest frame wins; dropped frames are counted). Detection and safety run on the loop. A watchdog task
publishes STOP when no frame arrives in time, so a hung source still stops the machine.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib
import logging
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.faults import Fault, fault_names
from gateway.frame import Frame
from gateway.profile import Profile
from gateway.sources import EndOfStream, FrameSource, SourceError, make_source
from gateway.telegram import SafetyState, Telegram

log = logging.getLogger("gateway")


class Publisher(Protocol):
    """Anything that carries telegrams to the outside: Modbus, CANopen, the web page."""

    name: str

    async def start(self) -> None: ...

    def publish(self, telegram: Telegram) -> None: ...

    async def stop(self) -> None: ...

    def stats(self) -> dict: ...

    # Optional: `linger_s() -> float`, how long the publisher must go on serving the final STOP telegram
    # before `stop()` (Modbus: two poll periods of every connected client). See `Gateway.shutdown_grace_s`.


DEFAULT_SHUTDOWN_GRACE_S = 0.3  # when the profile has no safety.shutdown_grace_s
MAX_SHUTDOWN_GRACE_S = 5.0  # a publisher asking for more is capped here (a stop must not hang)


# profile section -> "module:Class"; each is built only when `<section>.enabled` is true.
PUBLISHERS: dict[str, str] = {
    "modbus": "gateway.fieldbus.modbus:ModbusPublisher",
    "canopen": "gateway.fieldbus.canopen:CanopenPublisher",
    "opcua": "gateway.fieldbus.opcua:OpcuaPublisher",
    "mqtt": "gateway.fieldbus.mqtt:MqttPublisher",
}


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


@dataclass
class RuntimeStats:
    """Counters and rates of the running loop, for the status line, /status and /metrics."""

    frames: int = 0
    telegrams: int = 0
    watchdog_stops: int = 0
    # Telegrams that came too late for the safety timing (/metrics late_telegrams_total): a frame's
    # telegram published more than safety.frame_timeout_s after the frame's capture (realtime sources
    # only), or a watchdog tick that ran more than one watchdog period after it was due.
    late_telegrams: int = 0
    source_errors: int = 0
    started: float = field(default_factory=time.monotonic)
    processing_us: deque = field(default_factory=lambda: deque(maxlen=1000))
    frame_times: deque = field(default_factory=lambda: deque(maxlen=64))
    last_publish: float | None = None

    def fps(self) -> float:
        if len(self.frame_times) < 2:
            return 0.0
        span = self.frame_times[-1] - self.frame_times[0]
        return (len(self.frame_times) - 1) / span if span > 0 else 0.0


class Gateway:
    """The running gateway: one profile, one source, one pipeline, every enabled publisher."""

    def __init__(self, profile: Profile, *, source: FrameSource | None = None, events: EventLog | None = None,
                 max_frames: int | None = None, max_seconds: float | None = None,
                 publishers: list[Publisher] | None = None, with_web: bool | None = None,
                 profile_path: str | None = None) -> None:
        from gateway.pipeline import Pipeline

        self.profile = profile
        self.profile_path = profile_path  # where the zone editor saves; None = in memory only
        self.inbox = CommandInbox()
        self.events = events if events is not None else EventLog(
            profile.logging.event_log or None, max_events=profile.logging.max_events)
        self.source = source if source is not None else make_source(profile.source, zones=profile.zones)
        if source is None and isinstance(getattr(self.source, "events", None), EventLog):  # camera recovery log
            self.source.events = self.events
        self.realtime = bool(getattr(self.source, "realtime", True))
        self.pipeline = Pipeline(profile, self.events, request_ffc=getattr(self.source, "request_ffc", None))
        self.max_frames = max_frames
        self.max_seconds = max_seconds
        self.slot = FrameSlot()
        self.stats = RuntimeStats()
        self.last_telegram: Telegram | None = None
        self.publishers: list[Publisher] = publishers if publishers is not None else self._build_publishers()
        if with_web if with_web is not None else profile.web.enabled:
            from gateway.web.server import WebServer
            self.publishers.append(WebServer(self))
        for pub in self.publishers:  # publishers that change the profile (CANopen SDO) go through us
            if hasattr(pub, "request_profile"):
                pub.request_profile = lambda new, origin=pub.name: self.apply_profile(new, origin)
            if hasattr(pub, "teach_refusal"):  # publishers that answer a teach-in start at once (CANopen SDO)
                pub.teach_refusal = getattr(self.pipeline, "teach_refusal", None)
            if hasattr(pub, "reset_refusal"):  # ... and a reset (OPC UA Reset method)
                pub.reset_refusal = getattr(self.pipeline, "reset_refusal", None)
        self._stop = asyncio.Event()
        self._wake: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._capture_stop = threading.Event()
        self._end_of_stream = False
        self.exit_status = 0

    # --- construction -------------------------------------------------------------------------------

    def _build_publishers(self) -> list[Publisher]:
        pubs: list[Publisher] = []
        for section, target in PUBLISHERS.items():
            if not getattr(self.profile, section).enabled:
                continue
            module_name, cls_name = target.split(":")
            cls = getattr(importlib.import_module(module_name), cls_name)
            pubs.append(cls(self.profile, self.inbox, self.events))
        return pubs

    def apply_profile(self, new: Profile, origin: str) -> None:
        """A changed profile (zone editor, CANopen threshold write) takes effect everywhere at once:
        the pipeline (zones, thresholds, the profile CRC in every telegram) and every publisher."""
        self.pipeline.apply_profile(new, self.now())
        self.profile = new
        for pub in self.publishers:
            update = getattr(pub, "apply_profile", None)
            if callable(update):
                try:
                    update(new)
                except Exception:
                    log.exception("publisher %s failed to take the new profile (from %s)", pub.name, origin)

    def publisher(self, name: str) -> Publisher | None:
        return next((p for p in self.publishers if p.name == name), None)

    # --- clock ------------------------------------------------------------------------------------------

    def now(self, frame: Frame | None = None) -> float:
        """The safety clock: monotonic time, or the frame's virtual time for as-fast-as-possible replays."""
        if not self.realtime and frame is not None:
            return frame.t
        if not self.realtime and self.pipeline.last_frame is not None:
            return self.pipeline.last_frame.t
        return time.monotonic()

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
        assert loop is not None
        wake = self._wake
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

    def status_line(self) -> str:
        t = self.last_telegram
        state = SafetyState(t.state).name if t else "STOP"
        faults = ",".join(fault_names(t.fault_bits)) if t and t.fault_bits else "-"
        return (f"state={state} people={t.people if t else 0} faults={faults} fps={self.stats.fps():.1f} "
                f"frames={self.stats.frames} dropped={self.slot.dropped} "
                f"reason={t.reason if t and t.reason else '-'}")

    def status(self) -> dict:
        """The current telegram and loop figures as plain data (for /status and the web page)."""
        t = self.last_telegram
        return {
            "telegram": telegram_dict(t) if t else None,
            "fps": round(self.stats.fps(), 2),
            "frames": self.stats.frames,
            "dropped": self.slot.dropped,
            "telegrams": self.stats.telegrams,
            "uptime_s": round(time.monotonic() - self.stats.started, 1),
            "profile": {"name": self.profile.name, "crc32": f"{self.profile.crc32():#010x}"},
            "publishers": {p.name: p.stats() for p in self.publishers},
        }

    def shutdown_grace_s(self, publishers: list[Publisher] | None = None) -> float:
        """How long the final STOP telegram is served before the publishers stop:
        max(safety.shutdown_grace_s, every publisher's linger_s()), capped at MAX_SHUTDOWN_GRACE_S."""
        grace = float(getattr(self.profile.safety, "shutdown_grace_s", DEFAULT_SHUTDOWN_GRACE_S))
        for pub in self.publishers if publishers is None else publishers:
            linger = getattr(pub, "linger_s", None)
            if callable(linger):
                try:
                    grace = max(grace, float(linger()))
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
        crc = self.profile.crc32()
        self.events.emit("startup", profile=self.profile.name, version=_version())
        self.events.emit("profile_loaded", profile=self.profile.name, crc32=f"{crc:#010x}")
        log.info("profile %s (CRC-32 %#010x), source %s, detector %s", self.profile.name, crc,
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


def telegram_dict(t: Telegram) -> dict:
    """A telegram as JSON-ready data: the fields, the registers, and decoded names."""
    return {
        "state": SafetyState(t.state).name,
        "zone_clear_bits": t.zone_clear_bits,
        "fault_bits": t.fault_bits,
        "faults": fault_names(t.fault_bits),
        "counter": t.counter,
        "people": t.people,
        "flags": t.flags,
        "frame_age_ms": t.frame_age_ms,
        "processing_us": t.processing_us,
        "profile_crc": f"{t.profile_crc:#010x}",
        "zone_people": list(t.zone_people),
        "crc": f"{t.crc:#010x}",
        "registers": t.registers(),
        "reason": t.reason,
    }


def _version() -> str:
    from gateway import __version__
    return __version__


def configure_logging(level: str) -> None:
    logging.basicConfig(level=getattr(logging, level), format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    # pymodbus logs every bad request with a traceback at ERROR; ordinary bad requests are ours to report
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)


def cmd_run(args: argparse.Namespace) -> int:
    from gateway.cli import default_profile_path, resolve_profile

    overrides = list(args.set or [])
    if args.replay is not None:
        overrides += ["source.kind=replay", f"source.replay.path={args.replay}"]
        if args.speed is not None:
            overrides.append(f"source.replay.speed={args.speed}")
    elif args.speed is not None:
        overrides.append(f"source.synthetic.speed={args.speed}")
        overrides.append(f"source.replay.speed={args.speed}")
    args.set = overrides
    profile = resolve_profile(args)  # ProfileError → exit 2 in cli.main, before any port opens
    configure_logging(profile.logging.level)
    path = args.profile or default_profile_path()
    source = None
    if profile.source.kind == "replay":  # a recording that cannot be read is a usage error, before any port
        from gateway.recording import RecordingError, load_recording
        from gateway.sources.replay import ReplaySource

        c = profile.source.replay
        try:
            recording = load_recording(c.path, units=c.units, kelvin_per_count=c.kelvin_per_count, fps=c.fps,
                                       width=c.width, height=c.height)
        except RecordingError as err:
            print(f"error: source.replay.path: {err}", file=sys.stderr)
            return 2
        source = ReplaySource(c, recording)
    gateway = Gateway(profile, source=source, max_frames=args.frames, max_seconds=args.seconds,
                      profile_path=str(path) if path else None)
    return asyncio.run(gateway.run())
