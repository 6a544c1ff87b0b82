"""Event log: a persisted ring of what happened (state changes, faults, resets, clients), as JSON lines.

Every module calls `EventLog.emit(kind, **fields)`. Events are buffered and written by `flush()` (the runtime
calls it every second); safety-relevant kinds (`FLUSH_NOW`) flush at once. Two rings, each rotated at
`max_events` lines to `<file>.1` (replacing the older one): safety events (`SAFETY_KINDS`: start-up,
shutdown, state, faults, resets, zone sets, profiles, teach-in) go to `<stem>.safety<suffix>`, everything
else (clients, refused writes, zone entries, camera steps) to the file itself, so no amount of client
traffic can rotate a safety event away. Reading merges both in time order. A line is written whole or
not at all (a failed write is cut back to where it started), so a full disk tears no line and a retry
duplicates none; write errors are counted (`write_errors`, `persist_ok`) and reported by an event once
the disk takes writes again. A truncated last line (power cut, kill -9) is skipped when reading and does
not disturb the lines written after it.

`thermal-gateway events [--file F | --profile P] [--since T] [--csv]` prints the log (gateway/cli/events.py).
"""

from __future__ import annotations

import csv
import heapq
import json
import logging
import math
import os
import re
import stat
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from enum import StrEnum
from pathlib import Path
from types import MappingProxyType
from typing import Any, Protocol, TextIO

log = logging.getLogger(__name__)


class EventKind(StrEnum):
    """Every kind of event the gateway emits, with what it records (docs/events.md's table is generated
    from here). `EventLog.emit` refuses any other kind, so a typo fails the first test that reaches it.
    Emitters pass the member or its string value; a new kind is one new member here (and in SAFETY_KINDS
    or FLUSH_NOW when an investigation needs it)."""

    doc: str

    def __new__(cls, value: str, doc: str = "") -> EventKind:
        member = str.__new__(cls, value)
        member._value_ = value
        member.doc = doc
        return member

    STARTUP = "startup", "the gateway started (profile, version)"
    PROFILE_LOADED = ("profile_loaded",
        "a profile took effect (profile, crc32); also after the zone editor applied one")
    STATE_CHANGE = "state_change", "safety state changed (from, to, reason)"
    ZONE_ENTRY = ("zone_entry",
        "something entered a zone of the active set (zone, role, set, position, people)")
    ZONE_EXIT = ("zone_exit",
        "a zone of the active set became free (zone, role, set, position last seen inside)")
    FENCE_CROSSED = ("fence_crossed",
        "a tracked person crossed a fence (fence, direction in/out, track, position)")
    FAULT_RAISED = "fault_raised", "a fault bit was raised (fault, bit, message)"
    FAULT_CLEARED = ("fault_cleared",
        "a fault bit cleared after its condition was gone for safety.fault_clear_s (fault, bit)")
    DETECTOR_ERROR = "detector_error", "the detector raised an exception on a frame (error, traceback)"
    RESET_REQUESTED = "reset_requested", "a reset request arrived (source)"
    RESET_ACCEPTED = "reset_accepted", "the reset released the restart interlock (source)"
    RESET_REFUSED = "reset_refused", "a reset was refused (source, reason)"
    ZONE_SET_SWITCHED = "zone_set_switched", "the active zone set changed (from, to, name, source)"
    ZONE_SET_REFUSED = ("zone_set_refused",
        "a zone set that does not exist was selected: CONFIG_ERROR (requested, source, reason)")
    FFC_REQUESTED = "ffc_requested", "a flat-field correction was requested (source)"
    TEACH_STARTED = ("teach_started",
        "a teach-in of the cell started: STOP with the teaching flag (source, duration_s)")
    TEACH_IN = ("teach_in",
        "a teach-in finished: the cell model is stored and in use (source, duration_s, frames, sha256, "
        "path, identity)")
    TEACH_REFUSED = "teach_refused", "a teach-in request was refused (source, reason)"
    TEACH_CANCELLED = ("teach_cancelled",
        "a running teach-in was cancelled; the previous model stays (source, reason, frames)")
    TEACH_FAILED = ("teach_failed",
        "a teach-in could not finish; the previous model stays (source, reason, frames)")
    CLIENT_CONNECTED = "client_connected", "a fieldbus or web client connected (protocol, peer)"
    CLIENT_DISCONNECTED = "client_disconnected", "a fieldbus or web client went away (protocol, peer)"
    CLIENT_DROPPED = ("client_dropped",
        "the Modbus server closed or refused a connection (peer, reason, count; one per host, reason and "
        "10 s)")
    WRITE_REFUSED = ("write_refused",
        "a Modbus write was refused (peer, table, address, reason, count; one per host, reason and 10 s)")
    WEB_CLIENT = "web_client", "a live-view client connected or disconnected (action, peer)"
    PROFILE_CHANGED = "profile_changed", "the zone editor saved a new profile (source, previous_crc32, ...)"
    COMMAND = "command", "a command arrived over CANopen (command, value, via)"
    PARAMETER = "parameter", "a parameter was written over CANopen SDO (key, value, object)"
    NMT_STATE = "nmt_state", "the CANopen NMT state changed (state, previous, reason)"
    EMCY = "emcy", "a CANopen EMCY message was sent (code, register, ...)"
    CANOPEN_HEARTBEAT = "canopen_heartbeat", "the watched controller heartbeat changed (node_id, status)"
    SOURCE_OPENED = "source_opened", "the frame source opened after being absent at start-up (source)"
    CAMERA_FOUND = "camera_found", "a PureThermal board was found (serial, firmware, bus_path)"
    CAMERA_INFO = ("camera_info",
        "the Lepton's serial number, part number and software version (or the error reading them)")
    CAMERA_FIRMWARE_WARNING = ("camera_firmware_warning",
        "the board's firmware is not the tested one (serial, firmware)")
    CAMERA_STREAM = "camera_stream", "the camera stream started (node, format)"
    CAMERA_TELEMETRY_UNAVAILABLE = ("camera_telemetry_unavailable",
        "the camera gives no telemetry rows (node, format)")
    CAMERA_CONTROL_UNAVAILABLE = ("camera_control_unavailable",
        "the camera's control interface is not reachable (node, error)")
    CAMERA_ERROR = "camera_error", "the camera failed (node, error, gone)"
    CAMERA_RECOVERY = "camera_recovery", "a step of the camera recovery ladder (step, attempt, result)"
    CAMERA_FFC = "camera_ffc", "a requested FFC started, failed or was refused (result, reason)"
    END_OF_STREAM = "end_of_stream", "a finite recording ended"
    SIGNAL = "signal", "the process received a signal"
    SHUTDOWN = "shutdown", "the gateway stopped (final STOP telegram sent)"
    EVENT_LOG_WRITE_FAILED = ("event_log_write_failed",
        "the event log could not be written (path, error); events are kept in memory")
    EVENT_LOG_RECOVERED = ("event_log_recovered",
        "the event log is written again (failed_writes, dropped_events, outage_s)")


# kind -> what it records (read-only view of EventKind, for code that wants a mapping)
EVENT_KINDS: Mapping[str, str] = MappingProxyType({kind.value: kind.doc for kind in EventKind})


# Kinds kept in the safety ring: what an investigation of an accident needs, and nothing a client can
# produce at will (client traffic is in the other ring). Kinds starting with "teach" belong here too.
K = EventKind
SAFETY_KINDS: frozenset[EventKind] = frozenset({
    K.STARTUP, K.SHUTDOWN, K.SIGNAL, K.PROFILE_LOADED, K.PROFILE_CHANGED, K.STATE_CHANGE, K.FAULT_RAISED,
    K.FAULT_CLEARED, K.DETECTOR_ERROR, K.RESET_REQUESTED, K.RESET_ACCEPTED, K.RESET_REFUSED,
    K.ZONE_SET_SWITCHED, K.ZONE_SET_REFUSED, K.END_OF_STREAM, K.EVENT_LOG_WRITE_FAILED, K.EVENT_LOG_RECOVERED,
})

# kinds written to disk at once, not at the next flush: what an investigation after a crash needs
FLUSH_NOW: frozenset[EventKind] = frozenset({
    K.STARTUP, K.PROFILE_LOADED, K.STATE_CHANGE, K.FAULT_RAISED, K.FAULT_CLEARED, K.RESET_ACCEPTED,
    K.RESET_REFUSED, K.ZONE_SET_SWITCHED, K.ZONE_SET_REFUSED, K.DETECTOR_ERROR, K.SHUTDOWN,
    K.EVENT_LOG_RECOVERED, K.TEACH_STARTED, K.TEACH_IN, K.TEACH_REFUSED, K.TEACH_CANCELLED, K.TEACH_FAILED,
})
del K
MAX_PENDING = 200  # a burst of events is written without waiting for the next flush
RECENT = 1000  # events kept in memory for the web page (per ring)
FSYNC_INTERVAL_S = 1.0  # written lines reach the disk (fsync, in a background thread) at most this late


def is_safety_kind(kind: str) -> bool:
    """True for the kinds kept in the safety ring (see SAFETY_KINDS)."""
    return kind in SAFETY_KINDS or kind.startswith("teach")


def event_kind(kind: EventKind | str) -> EventKind:
    """The declared kind named `kind`; ValueError naming the declared ones otherwise."""
    try:
        return EventKind(kind)
    except ValueError:
        raise ValueError(f"event kind {kind!r} is not declared in gateway.events.EventKind; declared: "
                         f"{', '.join(k.value for k in EventKind)}") from None


def safety_path(path: Path) -> Path:
    """The safety ring's file next to `path`: events.jsonl -> events.safety.jsonl."""
    return path.with_name(f"{path.stem}.safety{path.suffix}")


def rotated(path: Path) -> Path:
    return path.with_name(path.name + ".1")


class _Ring:
    """One rotated JSON-lines file and the lines waiting to be written to it."""

    def __init__(self, path: Path, max_events: int, rotate: bool) -> None:
        self.path = path
        self.max_events = max_events
        self.rotate = rotate  # False for a device or pipe (e.g. /dev/full): never renamed, never counted
        self.pending: deque[str] = deque()
        self.lines: int | None = None  # lines in the current file, counted on the first write
        self.dropped = 0  # lines lost because the disk refused them for longer than the buffer lasts

    def queue(self, line: str) -> None:
        self.pending.append(line)
        while len(self.pending) > self.max_events:  # bounded while the disk refuses writes
            self.pending.popleft()
            self.dropped += 1

    def write(self) -> bool:
        """Write the pending lines; True when something was written. Raises OSError (nothing torn)."""
        if not self.pending:
            return False
        if self.lines is None:
            self.lines = _count_lines(self.path) if self.rotate else 0
        while self.pending:
            if self.rotate and self.lines >= self.max_events:
                self.path.replace(rotated(self.path))
                self.lines = 0
            room = self.max_events - self.lines if self.rotate else len(self.pending)
            chunk = [self.pending[i] for i in range(min(room, len(self.pending)))]
            _append_whole(self.path, ("\n".join(chunk) + "\n").encode("utf-8"), self.rotate)
            for _ in chunk:
                self.pending.popleft()
            self.lines += len(chunk)
        return True


def _append_whole(path: Path, data: bytes, regular: bool) -> None:
    """Append `data` to `path` entirely or not at all: on an error the file is cut back to its old end.

    One writer per file (this process, under the log's lock), so the size before the write is where our
    data starts. A line torn by an earlier unclean stop is ended first, so the new lines stay whole.
    """
    if regular:
        path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        start = None
        if regular and stat.S_ISREG(os.fstat(fd).st_mode):
            start = os.fstat(fd).st_size
            if start and not _ends_with_newline(path, start):
                data = b"\n" + data
        view = memoryview(data)
        try:
            while view:
                view = view[os.write(fd, view):]
        except OSError:
            if start is not None:
                try:
                    os.ftruncate(fd, start)  # no torn line, so the retry duplicates nothing
                except OSError:
                    log.error("event log %s: cannot cut back a failed write", path)
            raise
    finally:
        os.close(fd)


@dataclass(frozen=True, slots=True)
class EventLogStats:
    """The condition of the event log's persistence, as /metrics and /healthz show it."""

    path: str | None  # the traffic ring's file, None = in memory only
    persist_ok: bool  # False from a failed write until a write succeeds again
    write_errors: int  # failed write attempts since start
    dropped_events: int  # events lost because the disk refused writes for longer than the buffer lasts
    last_write_error: str
    emitted: int  # events recorded since start


class RecentEvents(tuple[dict[str, Any], ...]):
    """The last events in the order they were emitted; `log.recent` and `log.recent()` both give it."""

    __slots__ = ()

    def __call__(self) -> RecentEvents:
        return self


EventListener = Callable[[dict[str, Any]], None]


class EventSink(Protocol):
    """What emitters need of an event log: `emit` (an EventLog, or a LabelledEvents view of one)."""

    def emit(self, kind: EventKind | str, **fields: Any) -> dict[str, Any]: ...


class LabelledEvents:
    """A view of an event log whose every event carries `labels` (e.g. `cell="cell-a"`, `camera="left"`):
    several cameras and cells write into one log and each event says whose it is. The labels come first
    after the kind and win over a field of the same name; the kind is checked by the log as ever."""

    def __init__(self, log: EventSink, **labels: str) -> None:
        self.log = log
        self.labels = dict(labels)

    def emit(self, kind: EventKind | str, **fields: Any) -> dict[str, Any]:
        merged = {**self.labels, **fields}
        merged.update(self.labels)
        return self.log.emit(kind, **merged)


class KindFilter:
    """A view of an event log that records only `kinds` (the others are checked as declared, then dropped):
    a camera of several cells logs its own faults but not the state changes of its internal telegram."""

    def __init__(self, log: EventSink, kinds: frozenset[EventKind]) -> None:
        self.log = log
        self.kinds = kinds

    def emit(self, kind: EventKind | str, **fields: Any) -> dict[str, Any]:
        declared = event_kind(kind)
        if declared not in self.kinds:
            return {}
        return self.log.emit(declared, **fields)


class EventLog:
    """Append-only JSON-lines event log: a safety ring and a traffic ring, each rotated at `max_events`."""

    def __init__(self, path: str | Path | None = None, max_events: int = 10000) -> None:
        self._path = Path(path) if path else None
        self.max_events = max(1, int(max_events))
        self._lock = threading.Lock()
        self._seq = 0
        # (seq, event) of the traffic and the safety ring
        self._recent: tuple[deque[tuple[int, dict[str, Any]]], deque[tuple[int, dict[str, Any]]]] = (
            deque(maxlen=RECENT), deque(maxlen=RECENT))
        self._rings: tuple[_Ring, _Ring] | None = None
        if self._path is not None:
            regular = _is_regular_or_absent(self._path)
            traffic = _Ring(self._path, self.max_events, regular)
            # a device or pipe (e.g. /dev/full, /dev/stdout) carries both rings
            safety = _Ring(safety_path(self._path), self.max_events, True) if regular else traffic
            self._rings = (traffic, safety)
        # Visible condition of the persistence (the web page shows it in /metrics and /healthz):
        self._write_errors = 0
        self._persist_ok = True
        self._last_write_error = ""
        self._outage_since: float | None = None
        self._outage_errors = 0
        self._closed = False
        self._dirty = threading.Event()
        self._syncer: threading.Thread | None = None
        # Called with every event after it is recorded (MQTT, OPC UA); must be O(1) and never raise.
        self.listeners: list[EventListener] = []

    # --- read-only accessors (the web page, /metrics) -----------------------------------------------

    @property
    def path(self) -> Path | None:
        """The traffic ring's file (the safety ring is `safety_path(path)`), None = in memory only."""
        return self._path

    @property
    def persist_ok(self) -> bool:
        """False from a failed write until a write succeeds again."""
        return self._persist_ok

    @property
    def write_errors(self) -> int:
        """Failed write attempts since start."""
        return self._write_errors

    @property
    def last_write_error(self) -> str:
        """Why the last write failed ('' = none failed)."""
        return self._last_write_error

    @property
    def dropped_events(self) -> int:
        """Events lost because the disk refused writes for longer than the buffer (max_events) lasts."""
        if self._rings is None:
            return 0
        traffic, safety = self._rings
        return traffic.dropped + (safety.dropped if safety is not traffic else 0)

    @property
    def recent(self) -> RecentEvents:
        """The last events of both rings (up to RECENT each), in the order they were emitted."""
        with self._lock:
            traffic, safety = list(self._recent[0]), list(self._recent[1])
        return RecentEvents(event for _, event in heapq.merge(traffic, safety, key=lambda item: item[0]))

    def stats(self) -> EventLogStats:
        """The persistence's condition at this instant."""
        return EventLogStats(path=str(self._path) if self._path is not None else None,
                             persist_ok=self._persist_ok, write_errors=self._write_errors,
                             dropped_events=self.dropped_events, last_write_error=self._last_write_error,
                             emitted=self._seq)

    def add_listener(self, listener: EventListener) -> None:
        """Call `listener(event)` with every event after it is recorded (O(1), must not block)."""
        self.listeners.append(listener)

    def remove_listener(self, listener: EventListener) -> None:
        if listener in self.listeners:
            self.listeners.remove(listener)

    # --- recording ----------------------------------------------------------------------------------

    def emit(self, kind: EventKind | str, **fields: Any) -> dict[str, Any]:
        """Record one event; returns it as written (with `ts`, wall-clock seconds since the epoch).

        `kind` must be declared in EventKind (ValueError otherwise, before anything is recorded)."""
        declared = event_kind(kind)
        event = {"ts": round(time.time(), 6), "kind": declared.value, **fields}
        line = json.dumps(event, default=_jsonable, ensure_ascii=False)
        ring = 1 if is_safety_kind(declared) else 0
        with self._lock:
            self._seq += 1
            self._recent[ring].append((self._seq, event))
            urgent = False
            if self._rings is not None:
                self._rings[ring].queue(line)
                urgent = declared in FLUSH_NOW or len(self._rings[ring].pending) >= MAX_PENDING
        for listener in self.listeners:
            try:
                listener(event)
            except Exception:  # a broken listener must not lose the event nor stop the caller
                pass
        if urgent:
            self.flush()
        return event

    def flush(self) -> None:
        """Write the buffered events (rotating when a file is full); a refused write is retried later."""
        if self._rings is None:
            return
        with self._lock:
            rings = self._rings if self._rings[0] is not self._rings[1] else self._rings[:1]
            wrote = False
            try:
                for ring in reversed(rings):  # the safety ring first
                    wrote |= ring.write()
            except OSError as err:
                self._write_failed(err)
                return
            if wrote:
                self._dirty.set()
                self._start_syncer()
            if self._outage_since is not None:
                self._recovered()

    def _write_failed(self, err: OSError) -> None:
        self._write_errors += 1
        self._outage_errors += 1
        self._last_write_error = f"{err.strerror or err}"
        if self._persist_ok:
            self._persist_ok = False
            self._outage_since = time.time()
            log.error("event log %s cannot be written (%s): events are kept in memory (up to %d) and retried",
                      self._path, self._last_write_error, self.max_events)
            self._queue_locked(EventKind.EVENT_LOG_WRITE_FAILED, path=str(self._path),
                               error=self._last_write_error)

    def _recovered(self) -> None:
        since, self._outage_since = self._outage_since, None
        errors, self._outage_errors = self._outage_errors, 0
        self._persist_ok = True
        outage = round(time.time() - since, 3) if since else 0.0
        log.warning("event log %s is written again after %.1f s (%d failed writes, %d events lost)",
                    self._path, outage, errors, self.dropped_events)
        self._queue_locked(EventKind.EVENT_LOG_RECOVERED, failed_writes=errors,
                           dropped_events=self.dropped_events, outage_s=outage)
        if self._rings is None:
            return
        try:
            self._rings[1].write()
        except OSError as err:  # refused again at once: the next flush retries it
            self._write_errors += 1
            self._persist_ok = False
            self._outage_since = time.time()
            self._last_write_error = f"{err.strerror or err}"

    def _queue_locked(self, kind: EventKind, **fields: Any) -> None:
        """Record an event of the log itself (under the lock, from flush): into the safety ring."""
        event = {"ts": round(time.time(), 6), "kind": kind.value, **fields}
        self._seq += 1
        self._recent[1].append((self._seq, event))
        if self._rings is not None:
            self._rings[1].queue(json.dumps(event, default=_jsonable, ensure_ascii=False))

    # -- fsync policy: lines are write()n at once; they reach the disk at most FSYNC_INTERVAL_S later --
    def _start_syncer(self) -> None:
        if self._syncer is None and not self._closed:
            self._syncer = threading.Thread(target=self._sync_loop, name="event-log-fsync", daemon=True)
            self._syncer.start()

    def _sync_loop(self) -> None:
        while not self._closed:
            self._dirty.wait()
            if self._closed:
                return
            time.sleep(FSYNC_INTERVAL_S)  # one fsync for everything written in the interval
            self._dirty.clear()
            self._fsync()

    def _fsync(self) -> None:
        for ring in set(self._rings or ()):
            if not ring.rotate:
                continue
            try:
                fd = os.open(ring.path, os.O_RDONLY | os.O_CLOEXEC)
            except OSError:
                continue
            try:
                os.fsync(fd)
            except OSError:
                pass
            finally:
                os.close(fd)

    def close(self) -> None:
        """Write what is buffered and fsync it (the runtime calls this last, after `shutdown`)."""
        self.flush()
        self._closed = True
        self._dirty.set()
        self._fsync()


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return value.tolist()
    return str(value)


def _is_regular_or_absent(path: Path) -> bool:
    try:
        return stat.S_ISREG(path.stat().st_mode)
    except FileNotFoundError:
        return True
    except OSError:
        return True  # e.g. a permission problem: found out (and counted) at the first write


def _count_lines(path: Path) -> int:
    try:
        with path.open("rb") as fh:
            return sum(chunk.count(b"\n") for chunk in iter(lambda: fh.read(1 << 16), b""))
    except (FileNotFoundError, IsADirectoryError):
        return 0


def _ends_with_newline(path: Path, size: int) -> bool:
    with path.open("rb") as fh:
        fh.seek(size - 1)
        return fh.read(1) == b"\n"


class EventLogError(ValueError):
    """A line of the event log that is whole JSON but not a valid event (e.g. a `ts` that is not a number)."""


def _valid_ts(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _read_file(path: Path, since: float | None, strict: bool) -> Iterator[dict[str, Any]]:
    try:
        fh = path.open(encoding="utf-8", errors="replace")
    except (FileNotFoundError, NotADirectoryError):
        return
    except IsADirectoryError:
        raise EventLogError(f"{path} is a directory, not an event log") from None
    except OSError as err:
        raise EventLogError(f"{path}: cannot read: {err.strerror or err}") from None
    with fh:
        for number, line in enumerate(fh, 1):
            line = line.strip()
            if not line:
                continue
            try:
                event = json.loads(line)
            except (json.JSONDecodeError, RecursionError):
                continue  # a line cut off by an unclean stop
            if not isinstance(event, dict) or "kind" not in event:
                continue
            if not _valid_ts(event.get("ts")):
                if strict:
                    raise EventLogError(f"{path}:{number}: \"ts\" is {str(event.get('ts'))[:40]!r}, "
                                        "not a number of seconds since the epoch")
                continue
            if since is not None and event["ts"] < since:
                continue
            yield event


def read_events(path: str | Path, since: float | None = None, *,
                strict: bool = False) -> Iterator[dict[str, Any]]:
    """Events of both rings (older rotated files first), merged in time order.

    Lines that are not whole JSON objects are skipped (an unclean stop); a whole line whose `ts` is not a
    number is skipped too, or with `strict` raises EventLogError naming the file and line. A file that
    cannot be read (a directory, no permission) raises EventLogError (a ValueError) naming it.
    """
    path = Path(path)

    def ring(p: Path) -> Iterator[dict]:
        for f in (rotated(p), p):
            yield from _read_file(f, since, strict)

    yield from heapq.merge(ring(safety_path(path)), ring(path), key=lambda e: e["ts"])


_DURATION = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*([smhd])\s*$")
_UNIT_S = {"s": 1, "m": 60, "h": 3600, "d": 86400}


def parse_since(text: str, now: float | None = None) -> float:
    """`--since`: a duration back from now (`90s`, `10m`, `2h`, `1d`) or an ISO time (no offset = UTC)."""
    now = time.time() if now is None else now
    m = _DURATION.match(text)
    if m:
        return now - float(m.group(1)) * _UNIT_S[m.group(2)]
    try:
        dt = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        raise ValueError(f"--since {text!r}: expected a duration like 10m, 2h, 1d or an ISO time like "
                         "2026-01-31T08:00:00") from None
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    return dt.timestamp()


def iso(ts: float) -> str:
    return (datetime.fromtimestamp(ts, UTC).isoformat(timespec="milliseconds")).replace("+00:00", "Z")


def format_event(event: Mapping[str, Any]) -> str:
    """One readable line: time, kind, then key=value."""
    rest = " ".join(f"{k}={_text(v)}" for k, v in event.items() if k not in ("ts", "kind"))
    return f"{iso(float(event.get('ts', 0)))} {event.get('kind', '?'):<18} {rest}".rstrip()


def _text(value: object) -> str:
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False) if (" " in value or not value) else value
    return json.dumps(value, ensure_ascii=False)


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def csv_cell(value: str) -> str:
    """A text cell a spreadsheet will not run as a formula (a leading = + - @ tab CR gets a quote mark)."""
    return "'" + value if value.startswith(_FORMULA_START) else value


def write_csv(events: Sequence[Mapping[str, Any]], out: TextIO) -> None:
    """CSV with columns time, kind, then every other field that occurs (sorted by name)."""
    keys = sorted({k for e in events for k in e} - {"ts", "kind"})
    writer = csv.writer(out)
    writer.writerow(["time", "kind", *(csv_cell(k) for k in keys)])
    for e in events:
        row = [iso(float(e.get("ts", 0))), csv_cell(str(e.get("kind", "")))]
        for k in keys:
            v = e.get(k, "")
            row.append(csv_cell(v) if isinstance(v, str) else json.dumps(v, ensure_ascii=False))
        writer.writerow(row)


def kinds_table_markdown() -> str:
    """The table of event kinds for docs/events.md, from EventKind (tests/test_events.py checks the doc)."""
    rows = ["| kind | what it records (fields) |", "|---|---|"]
    rows += [f"| `{kind.value}` | {kind.doc} |" for kind in EventKind]
    return "\n".join(rows) + "\n"
