"""Event log: JSON lines, immediate flush of safety events, rotation, unclean stops, the events command."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gateway.cli import main
from gateway.events import (
    EventKind,
    EventLog,
    EventLogStats,
    LabelledEvents,
    kinds_table_markdown,
    parse_since,
    read_events,
)

ROOT = Path(__file__).resolve().parent.parent


def lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def test_events_are_buffered_until_flush(tmp_path):
    log = EventLog(tmp_path / "events.jsonl")
    log.emit("client_connected", protocol="modbus", peer="127.0.0.1:40000")
    assert lines(tmp_path / "events.jsonl") == []
    log.flush()
    (event,) = [json.loads(x) for x in lines(tmp_path / "events.jsonl")]
    assert event["kind"] == "client_connected" and event["peer"] == "127.0.0.1:40000"
    assert abs(event["ts"] - time.time()) < 60


def test_safety_events_are_written_at_once(tmp_path):
    log = EventLog(tmp_path / "events.jsonl")
    log.emit("zone_entry", zone="robot")
    log.emit("state_change", **{"from": "RUN", "to": "STOP", "reason": "protective zone 'robot' occupied"})
    # the safety event in its own ring, the traffic event (written with it) in the other one
    assert [json.loads(x)["kind"] for x in lines(tmp_path / "events.safety.jsonl")] == ["state_change"]
    assert [json.loads(x)["kind"] for x in lines(tmp_path / "events.jsonl")] == ["zone_entry"]
    assert [e["kind"] for e in read_events(tmp_path / "events.jsonl")] == ["zone_entry", "state_change"]


def test_recent_events_are_kept_in_memory_without_a_file():
    log = EventLog(None)
    for i in range(1200):
        log.emit("zone_entry", n=i)
    log.flush()
    assert len(log.recent) == 1000 and log.recent[-1]["n"] == 1199


def test_the_log_rotates_at_max_events_and_keeps_one_old_file(tmp_path):
    path = tmp_path / "events.jsonl"
    log = EventLog(path, max_events=100)
    for i in range(350):
        log.emit("zone_entry", n=i)
        if i % 7 == 0:
            log.flush()
    log.close()
    assert len(lines(path)) == 50
    assert len(lines(path.with_name("events.jsonl.1"))) == 100
    assert not path.with_name("events.jsonl.2").exists()
    ns = [e["n"] for e in read_events(path)]
    assert ns == list(range(200, 350))  # always at least the last max_events


def test_a_restart_continues_the_same_file_and_its_line_count(tmp_path):
    path = tmp_path / "events.jsonl"
    first = EventLog(path, max_events=100)
    for i in range(80):
        first.emit("zone_entry", n=i)
    first.close()
    second = EventLog(path, max_events=100)
    for i in range(80, 130):
        second.emit("zone_entry", n=i)
    second.close()
    assert len(lines(path.with_name("events.jsonl.1"))) == 100
    assert [e["n"] for e in read_events(path)] == list(range(130))


def test_a_truncated_last_line_from_an_unclean_stop_is_skipped_and_later_lines_stay_whole(tmp_path):
    path = tmp_path / "events.jsonl"
    path.write_text('{"ts": 1, "kind": "startup"}\n{"ts": 2, "kind": "state_ch')
    log = EventLog(path)
    log.emit("state_change", **{"from": "STOP", "to": "RUN", "reason": "clear"})
    events = list(read_events(path))
    assert [e["kind"] for e in events] == ["startup", "state_change"]


def test_numpy_values_are_written_as_numbers(tmp_path):
    np = pytest.importorskip("numpy")
    log = EventLog(tmp_path / "e.jsonl")
    log.emit("zone_entry", people=np.int64(2), position=np.array([1.5, 2.0]))
    log.flush()
    event = json.loads(lines(tmp_path / "e.jsonl")[0])
    assert event["people"] == 2 and event["position"] == [1.5, 2.0]


def test_since_takes_durations_and_iso_times():
    now = 1_800_000_000.0
    assert parse_since("10m", now) == now - 600
    assert parse_since("2h", now) == now - 7200
    assert parse_since("1d", now) == now - 86400
    assert parse_since("2027-01-15T08:00:00", now) == parse_since("2027-01-15T08:00:00Z", now)
    assert parse_since("2027-01-15T09:00:00+01:00", now) == parse_since("2027-01-15T08:00:00Z", now)
    with pytest.raises(ValueError, match="duration like 10m"):
        parse_since("yesterday", now)


def write_log(path: Path) -> None:
    now = time.time()
    rows = [
        {"ts": now - 7200, "kind": "startup", "profile": "demo"},
        {"ts": now - 30, "kind": "state_change", "from": "STOP", "to": "RUN", "reason": "clear"},
        {"ts": now - 10, "kind": "reset_refused", "source": "modbus", "reason": "protective zone 'robot' occupied"},
    ]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_events_command_prints_the_log_since_a_time(tmp_path, capsys):
    path = tmp_path / "events.jsonl"
    write_log(path)
    assert main(["events", "--file", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 3 and "startup" in out[0]
    assert main(["events", "--file", str(path), "--since", "1h"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[1] for line in out] == ["state_change", "reset_refused"]
    assert "reason=\"protective zone 'robot' occupied\"" in out[1]


def test_events_command_writes_csv(tmp_path, capsys):
    path = tmp_path / "events.jsonl"
    write_log(path)
    assert main(["events", "--file", str(path), "--csv"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert [r["kind"] for r in rows] == ["startup", "state_change", "reset_refused"]
    assert rows[1]["to"] == "RUN" and rows[2]["source"] == "modbus"
    assert rows[0]["time"].endswith("Z")


def test_events_command_reads_the_profiles_log(tmp_path, capsys):
    path = tmp_path / "cell.jsonl"
    write_log(path)
    profile = tmp_path / "p.yaml"
    profile.write_text(f"logging:\n  event_log: {path}\n")
    assert main(["events", "--profile", str(profile)]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 3


def test_events_command_errors_are_clear(tmp_path, capsys):
    assert main(["events", "--file", str(tmp_path / "none.jsonl")]) == 1
    assert "no event log" in capsys.readouterr().err
    path = tmp_path / "events.jsonl"
    write_log(path)
    assert main(["events", "--file", str(path), "--since", "soon"]) == 2
    assert "--since" in capsys.readouterr().err


def test_the_installed_command_prints_events(tmp_path):
    path = tmp_path / "events.jsonl"
    write_log(path)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-m", "gateway", "events", "--file", str(path), "--since", "1m"],
                         capture_output=True, text=True, timeout=60, env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert [line.split()[1] for line in out.stdout.splitlines()] == ["state_change", "reset_refused"]


def test_the_docs_table_of_event_kinds_is_generated_from_event_kind():
    text = (ROOT / "docs" / "events.md").read_text()
    assert kinds_table_markdown() in text
    for kind in EventKind:
        assert kind.doc and f"| `{kind.value}` | {kind.doc} |" in text, kind


def test_an_undeclared_kind_is_refused_before_anything_is_recorded(tmp_path):
    log = EventLog(tmp_path / "events.jsonl")
    with pytest.raises(ValueError, match="'state_chnage' is not declared.*state_change"):
        log.emit("state_chnage", reason="typo")
    log.close()
    assert log.recent() == () and lines(tmp_path / "events.jsonl") == []


def test_a_kind_is_given_as_the_member_or_its_value_and_written_as_the_value(tmp_path):
    log = EventLog(tmp_path / "events.jsonl")
    first = log.emit(EventKind.ZONE_ENTRY, zone="robot")
    second = log.emit("zone_entry", zone="bench")
    log.close()
    assert type(first["kind"]) is str and first["kind"] == second["kind"] == "zone_entry"
    assert [json.loads(x)["kind"] for x in lines(tmp_path / "events.jsonl")] == ["zone_entry", "zone_entry"]


def test_the_persistence_is_read_through_read_only_accessors(tmp_path):
    log = EventLog(tmp_path / "events.jsonl")
    log.emit("startup", profile="demo", version="1")
    assert log.stats() == EventLogStats(path=str(tmp_path / "events.jsonl"), persist_ok=True, write_errors=0,
                                        dropped_events=0, last_write_error="", emitted=1)
    assert log.path == tmp_path / "events.jsonl"
    assert [e["kind"] for e in log.recent()] == [e["kind"] for e in log.recent] == ["startup"]
    for name in ("path", "persist_ok", "write_errors", "dropped_events", "last_write_error", "recent"):
        with pytest.raises(AttributeError):
            setattr(log, name, None)
    log.close()


def test_client_traffic_cannot_rotate_safety_events_away(tmp_path):
    path = tmp_path / "events.jsonl"
    log = EventLog(path, max_events=100)
    log.emit("startup", profile="demo", version="1")
    log.emit("state_change", **{"from": "STOP", "to": "RUN", "reason": "clear"})
    log.emit("fault_raised", fault="no_frame", bit=1, message="no frame")
    for i in range(20_000):
        log.emit("write_refused", peer="10.0.0.9:1", table="coils", address=0, reason="r", n=i)
    log.close()
    kinds = [e["kind"] for e in read_events(path)]
    assert kinds[:3] == ["startup", "state_change", "fault_raised"]
    assert kinds.count("write_refused") <= 200
    assert [e["kind"] for e in log.recent][:3] == ["startup", "state_change", "fault_raised"]


def test_a_teach_in_event_is_a_safety_event():
    from gateway.events import is_safety_kind
    assert is_safety_kind("teach_in") and is_safety_kind("profile_changed") and is_safety_kind("shutdown")
    assert not is_safety_kind("write_refused") and not is_safety_kind("client_connected")


def test_events_command_with_a_ts_that_is_not_a_number_is_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / "events.jsonl"
    path.write_text('{"ts": 1, "kind": "startup"}\n{"ts": "abc", "kind": "state_change"}\n')
    assert main(["events", "--file", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "events.jsonl:2" in err and "ts" in err and "Traceback" not in err
    assert [e["kind"] for e in read_events(path)] == ["startup"]  # the web page skips the bad line


def test_events_command_on_a_directory_is_a_clear_error(tmp_path, capsys):
    (tmp_path / "events.jsonl").mkdir()
    assert main(["events", "--file", str(tmp_path / "events.jsonl")]) == 2
    assert "directory" in capsys.readouterr().err


def test_csv_cells_that_a_spreadsheet_would_run_are_quoted(tmp_path, capsys):
    path = tmp_path / "events.jsonl"
    path.write_text(json.dumps({"ts": 1, "kind": "write_refused", "peer": "=HYPERLINK(1)", "n": -3}) + "\n")
    assert main(["events", "--file", str(path), "--csv"]) == 0
    (row,) = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert row["peer"] == "'=HYPERLINK(1)" and row["n"] == "-3"


def test_every_kind_the_code_emits_is_declared():
    """A static look at every call of an emit method (also through a helper such as Modbus's _aggregate):
    a string kind must be an EventKind value and EventKind.X a member; EventLog.emit refuses the rest at
    run time."""
    import ast

    strings, members = set(), set()
    for path in (ROOT / "gateway").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id == "EventKind"):
                members.add(node.attr)
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.args
                    and node.func.attr in ("emit", "_emit", "_aggregate", "_queue_locked")
                    and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
                strings.add(node.args[0].value)
    assert strings and members
    assert strings - {k.value for k in EventKind} == set()
    assert members - {k.name for k in EventKind} == set()


def test_reading_a_directory_as_the_log_is_an_event_log_error(tmp_path):
    from gateway.events import EventLogError

    (tmp_path / "events.jsonl").mkdir()
    with pytest.raises(EventLogError, match="is a directory"):
        list(read_events(tmp_path / "events.jsonl"))


def test_a_labelled_view_adds_its_labels_to_every_event_and_still_refuses_undeclared_kinds(tmp_path):
    log = EventLog(tmp_path / "events.jsonl")
    cell = LabelledEvents(log, cell="cell-a")
    camera = LabelledEvents(log, camera="left")
    cell.emit(EventKind.STATE_CHANGE, reason="clear", cell="forged")
    camera.emit("ffc_requested", source="plc")
    with pytest.raises(ValueError, match="'state_chnage' is not declared"):
        cell.emit("state_chnage")
    log.close()
    got = [{k: v for k, v in e.items() if k != "ts"} for e in read_events(tmp_path / "events.jsonl")]
    assert got == [{"kind": "state_change", "cell": "cell-a", "reason": "clear"},
                   {"kind": "ffc_requested", "camera": "left", "source": "plc"}]
