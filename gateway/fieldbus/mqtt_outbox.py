"""The MQTT event outbox: events not yet acknowledged by the broker, in order, bounded, kept on disk.

Every event goes through it (connected or not), so the order on the wire is the order of the event log and
a broker outage or a gateway restart loses nothing but what the bound drops (the oldest, counted in
`dropped`). Files under the outbox directory:

- `outbox.jsonl`: one `{"seq": n, "payload": "..."}` line per event, appended;
- `outbox.state`: `{"acked": n, "dropped": n}`, replaced atomically: events up to `acked` were delivered.

The file is rewritten with the pending events only when it has grown to twice the bound. Used from one
thread (the MQTT worker); a lock keeps `stats()` from other threads consistent.
"""

from __future__ import annotations

import json
import logging
import os
import threading
from collections import deque
from pathlib import Path
from typing import BinaryIO

log = logging.getLogger(__name__)

OUTBOX_FILE = "outbox.jsonl"
STATE_FILE = "outbox.state"


class Outbox:
    """Bounded FIFO of (seq, payload) with on-disk persistence; `ack(seq)` removes delivered events."""

    def __init__(self, directory: str | Path | None, max_events: int) -> None:
        self.directory = Path(directory) if directory else None
        self.max_events = max(1, int(max_events))
        self._lock = threading.Lock()
        self._pending: deque[tuple[int, bytes]] = deque()
        self.next_seq = 1
        self.acked = 0
        self.dropped = 0  # events dropped because the bound was reached (oldest first)
        self.disk_errors = 0  # failed writes (the events stay in memory)
        self.corrupt_lines = 0  # lines of the file that could not be read at start-up
        self._lines_in_file = 0
        self._file: BinaryIO | None = None
        self._synced: tuple[int, int, int] | None = None
        if self.directory is not None:
            self._load()

    # --- persistence --------------------------------------------------------------------------------------
    def _load(self) -> None:
        assert self.directory is not None
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            state_path = self.directory / STATE_FILE
            if state_path.exists():
                state = json.loads(state_path.read_text(encoding="utf-8"))
                self.acked = int(state.get("acked", 0))
                self.dropped = int(state.get("dropped", 0))
            path = self.directory / OUTBOX_FILE
            if path.exists():
                with path.open("rb") as f:
                    for raw in f:
                        self._lines_in_file += 1
                        try:
                            item = json.loads(raw)
                            seq, payload = int(item["seq"]), str(item["payload"]).encode("utf-8")
                        except (ValueError, KeyError, TypeError):
                            self.corrupt_lines += 1  # a line torn by a crash: skipped, counted
                            continue
                        if seq > self.acked and (not self._pending or seq > self._pending[-1][0]):
                            self._pending.append((seq, payload))
            self.next_seq = max(self.acked, self._pending[-1][0] if self._pending else 0) + 1
            while len(self._pending) > self.max_events:
                self._pending.popleft()
                self.dropped += 1
            self._file = (self.directory / OUTBOX_FILE).open("ab")
        except (OSError, ValueError) as err:
            self.disk_errors += 1
            log.error("mqtt outbox: cannot use %s (%s); events are kept in memory only", self.directory, err)
            self._file = None

    def _write(self, seq: int, payload: bytes) -> None:
        if self._file is None:
            return
        try:
            line = json.dumps({"seq": seq, "payload": payload.decode("utf-8")}, ensure_ascii=False)
            self._file.write(line.encode("utf-8") + b"\n")
            self._lines_in_file += 1
        except OSError:
            self.disk_errors += 1

    def unsynced(self) -> bool:
        """Whether `sync()` has something to write (appended events, a new acknowledged position)."""
        return self._file is not None and (self.next_seq, self.acked, self.dropped) != self._synced

    def sync(self) -> None:
        """Flush appended lines and the acknowledged position to disk (the worker calls it every batch;
        nothing is written when nothing changed)."""
        if self.directory is None or self._file is None:
            return
        mark = (self.next_seq, self.acked, self.dropped)
        if mark == self._synced:
            return
        self._synced = mark
        try:
            self._file.flush()
            if self._lines_in_file > 2 * self.max_events:
                self._compact()
            tmp = self.directory / (STATE_FILE + ".tmp")
            tmp.write_text(json.dumps({"acked": self.acked, "dropped": self.dropped}), encoding="utf-8")
            os.replace(tmp, self.directory / STATE_FILE)
        except OSError:
            self.disk_errors += 1

    def _compact(self) -> None:
        assert self.directory is not None and self._file is not None
        tmp = self.directory / (OUTBOX_FILE + ".tmp")
        with tmp.open("wb") as f:
            for seq, payload in self._pending:
                f.write(json.dumps({"seq": seq, "payload": payload.decode("utf-8")}).encode("utf-8") + b"\n")
        self._file.close()
        os.replace(tmp, self.directory / OUTBOX_FILE)
        self._file = (self.directory / OUTBOX_FILE).open("ab")
        self._lines_in_file = len(self._pending)

    def close(self) -> None:
        self.sync()
        if self._file is not None:
            try:
                self._file.close()
            except OSError:
                pass
            self._file = None

    # --- queue ----------------------------------------------------------------------------------------------
    def append(self, make_payload) -> int:
        """Queue one event; `make_payload(seq) -> bytes` builds it with its sequence number. Returns seq."""
        with self._lock:
            seq = self.next_seq
            self.next_seq += 1
            payload = make_payload(seq)
            if len(self._pending) >= self.max_events:
                self._pending.popleft()
                self.dropped += 1
            self._pending.append((seq, payload))
        self._write(seq, payload)
        return seq

    def pending(self, start: int = 0, count: int = 1) -> list[tuple[int, bytes]]:
        """Up to `count` pending events from position `start` (0 = the oldest not yet acknowledged)."""
        with self._lock:
            return [self._pending[i] for i in range(start, min(len(self._pending), start + count))]

    def ack(self, seq: int) -> None:
        """The broker acknowledged `seq` (QoS 1 PUBACKs come in order): it and everything before is done."""
        with self._lock:
            while self._pending and self._pending[0][0] <= seq:
                self._pending.popleft()
            self.acked = max(self.acked, seq)

    def __len__(self) -> int:
        return len(self._pending)
