"""Attacks on the event log (issue 19 points 8, 9, 11): floods, a bad disk, hostile lines.

The disk is real: /dev/full, and a 64 KiB tmpfs mounted for the test (skipped when mounting is not allowed).
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

from gateway.events import EventLog, read_events, safety_path
from tests.conftest import ROOT, free_port, missing


@contextlib.contextmanager
def small_tmpfs(where: Path, size: str = "64k"):
    where.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                          capture_output=True, text=True)
    if done.returncode:
        missing(f"a tmpfs mount ({done.stderr.strip()})")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def fill(directory: Path) -> Path:
    """Fill the file system of `directory` to the last byte; returns the filler file."""
    filler = directory / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        for size in (65536, 4096, 512, 64, 1):
            with contextlib.suppress(OSError):
                while True:
                    os.write(fd, b"x" * size)
    finally:
        os.close(fd)
    return filler


def test_dev_full_neither_hangs_nor_raises_and_counts_the_errors():
    log = EventLog("/dev/full")

    def write() -> None:
        log.emit("startup", profile="x", version="1")  # flushed at once: this hung at 93 % CPU before
        log.emit("client_connected", protocol="modbus", peer="a")
        log.flush()

    worker = threading.Thread(target=write, daemon=True)  # a hang fails the test instead of stalling it
    worker.start()
    worker.join(30)
    assert not worker.is_alive(), "writing to /dev/full hangs"
    assert log.write_errors >= 2 and not log.persist_ok
    assert "space" in log.last_write_error.lower()
    assert [e["kind"] for e in log.recent][:2] == ["startup", "event_log_write_failed"]


def test_the_gateway_with_its_log_on_dev_full_opens_its_port(tmp_path: Path):
    port = free_port()
    cmd = [sys.executable, "-m", "gateway", "run", "--profile", str(ROOT / "profiles" / "demo.yaml"),
           f"--set=modbus.port={port}", "--set=web.enabled=false", "--set=logging.event_log=/dev/full",
           "--seconds=1.5"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "listening on" in done.stderr and "cannot be written" in done.stderr


def test_a_full_file_system_tears_no_line_duplicates_none_and_reports_the_recovery(tmp_path: Path):
    with small_tmpfs(tmp_path / "disk") as disk:
        path = disk / "events.jsonl"
        log = EventLog(path, max_events=100_000)
        log.emit("startup", profile="x", version="1")
        filler = fill(disk)
        for i in range(300):  # a mix of buffered and at-once events while the disk is full
            log.emit("zone_entry", n=i, pad="p" * 100)
            if i % 10 == 0:
                log.emit("state_change", n=i, **{"from": "RUN", "to": "STOP", "reason": "r"})
        log.flush()
        assert log.write_errors > 0 and not log.persist_ok
        filler.unlink()  # space returns
        log.flush()
        assert log.persist_ok
        log.close()
        for p in (path, safety_path(path)):
            for line in p.read_text().splitlines():
                json.loads(line)  # every line whole: no torn line glued to a retried one
        events = list(read_events(path))
        ns = [(e["kind"], e.get("n")) for e in events if "n" in e]
        assert len(ns) == len(set(ns)) == 300 + 30  # nothing lost, nothing twice
        kinds = [e["kind"] for e in events]
        assert kinds.index("event_log_write_failed") < kinds.index("event_log_recovered")
        (recovered,) = [e for e in events if e["kind"] == "event_log_recovered"]
        assert recovered["failed_writes"] >= 1 and recovered["dropped_events"] == 0


def test_an_outage_longer_than_the_buffer_drops_the_oldest_and_says_how_many(tmp_path: Path):
    with small_tmpfs(tmp_path / "disk") as disk:
        path = disk / "events.jsonl"
        log = EventLog(path, max_events=100)
        log.emit("startup", profile="x", version="1")
        filler = fill(disk)
        for i in range(250):
            log.emit("zone_entry", n=i)
        log.flush()
        assert log.dropped_events == 150
        filler.unlink()
        log.close()
        events = list(read_events(path))
        assert [e["n"] for e in events if e["kind"] == "zone_entry"] == list(range(150, 250))
        assert [e for e in events if e["kind"] == "event_log_recovered"][0]["dropped_events"] == 150


def test_an_unwritable_log_path_is_counted_not_raised(tmp_path: Path):
    (tmp_path / "events.jsonl").mkdir()
    log = EventLog(tmp_path / "events.jsonl")
    log.emit("startup", profile="x", version="1")
    assert log.write_errors == 1 and not log.persist_ok


def test_20000_refused_writes_leave_every_safety_event_readable(tmp_path: Path, capsys):
    from gateway.cli import main

    path = tmp_path / "events.jsonl"
    log = EventLog(path, max_events=1000)
    log.emit("startup", profile="x", version="1")
    log.emit("state_change", **{"from": "STOP", "to": "RUN", "reason": "clear"})
    for i in range(20_000):
        log.emit("write_refused", peer="10.1.1.1:5000", table="coils", address=0, reason="r", count=1, n=i)
    log.close()
    assert main(["events", "--file", str(path)]) == 0
    out = capsys.readouterr().out
    assert " startup " in out and " state_change " in out
    assert os.path.getsize(path) < 1_000_000  # the traffic ring is bounded as before


def test_hostile_lines_in_the_log_are_skipped_or_one_line_errors_never_a_traceback(tmp_path: Path):
    path = tmp_path / "events.jsonl"
    hostile = [
        b'{"ts": 1, "kind": "startup"}',
        b"[" * 100_000 + b"]" * 100_000,  # nested beyond the JSON parser's recursion limit
        b"\xff\xfe\x00\x01 not text",
        b'["a", "list"]',
        b'{"ts": 1e999, "kind": "state_change"}',  # inf
        b'{"kind": "no_ts"}',
        b'{"ts": 2, "kind": "shutdown"}',
    ]
    path.write_bytes(b"\n".join(hostile) + b"\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def events_command(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "gateway", "events", "--file", str(path), *args],
                              capture_output=True, text=True, timeout=60, env=env, cwd=tmp_path)

    done = events_command()
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and '"ts"' in done.stderr  # the line with no number
    assert [e["kind"] for e in read_events(path)] == ["startup", "shutdown"]  # what the web page shows
    path.write_bytes(b"\n".join(hostile[:4] + hostile[6:]) + b"\n")
    done = events_command("--csv")
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("\n") == 3  # header, startup, shutdown
    path.unlink()
    path.mkdir()
    done = events_command()
    assert done.returncode == 2 and "directory" in done.stderr and "Traceback" not in done.stderr
