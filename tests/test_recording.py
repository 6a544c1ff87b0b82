"""Recording folders and the replay source: units, labels, image sequences, .y16, pacing, looping."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from gateway.frame import PersonTruth, Truth, to_celsius
from gateway.recording import RecordingError, load_recording, write_recording
from gateway.sources import EndOfStream
from gateway.sources.replay import ReplayConfig, ReplaySource


def test_units_convert_to_celsius() -> None:
    assert to_celsius(np.array([29315], dtype=np.uint16), "centikelvin")[0] == pytest.approx(20.0, abs=1e-3)
    assert to_celsius(np.array([293.15]), "kelvin")[0] == pytest.approx(20.0, abs=1e-4)
    assert to_celsius(np.array([21.5]), "celsius").dtype == np.float32
    raw = np.array([1000, 1100], dtype=np.uint16)
    c = to_celsius(raw, "raw14", kelvin_per_count=0.05)
    assert c[1] - c[0] == pytest.approx(5.0)
    with pytest.raises(ValueError, match="allowed"):
        to_celsius(raw, "fahrenheit")


def test_round_trip_keeps_frames_labels_and_people(tmp_path: Path) -> None:
    frames = np.random.default_rng(1).normal(22, 0.1, (5, 12, 16)).astype(np.float32)
    truths = [Truth(False, 0)] * 2 + [Truth(True, 1, (PersonTruth(3.5, 4.25, ("robot",)),))] * 3
    write_recording(tmp_path / "rec", frames, truths, fps=8.7, meta={"sensor": "test"})
    rec = load_recording(tmp_path / "rec")
    assert rec.frames.shape == (5, 12, 16) and rec.fps == 8.7 and rec.units == "celsius"
    np.testing.assert_allclose(rec.frames, frames)
    assert rec.truths[4] == truths[4]
    assert json.loads((tmp_path / "rec" / "meta.json").read_text())["sensor"] == "test"


def test_shared_recordings_load_in_their_units(shared_data: Path) -> None:
    bg = load_recording(shared_data / "lepton-background")
    assert bg.units == "centikelvin" and bg.frames.shape == (171, 120, 160)
    assert 0 < float(np.median(bg.frames)) < 30  # a night scene in °C, not kelvin
    den = load_recording(shared_data / "mlx90641-den")
    assert den.frames.shape[1:] == (12, 16)
    assert den.truths[2039].human_present is False and den.truths[2040].human_present is True
    hedgehog = load_recording(shared_data / "lepton-hedgehog", kelvin_per_count=0.04)
    assert hedgehog.units == "raw14" and not any(t.human_present for t in hedgehog.truths)


def test_missing_folder_and_bad_labels_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="no such recording"):
        load_recording(tmp_path / "nope")
    write_recording(tmp_path / "r", np.zeros((2, 4, 4), np.float32), [None, None], fps=1)
    (tmp_path / "r" / "labels.csv").write_text("frame,human_present\n7,1\n")
    with pytest.raises(RecordingError, match="frame 7 is outside"):
        load_recording(tmp_path / "r")
    (tmp_path / "r" / "meta.json").write_text('{"units": "furlongs"}')
    with pytest.raises(RecordingError, match="units 'furlongs'"):
        load_recording(tmp_path / "r")


def test_y16_file_with_and_without_telemetry_rows(tmp_path: Path) -> None:
    ck = np.full((3, 120, 160), 30315, dtype="<u2")
    (tmp_path / "a.y16").write_bytes(ck.tobytes())
    rec = load_recording(tmp_path / "a.y16")
    assert rec.frames.shape == (3, 120, 160) and rec.frames[0, 0, 0] == pytest.approx(30.0, abs=1e-3)
    with_telemetry = np.full((2, 122, 160), 30315, dtype="<u2")
    with_telemetry[:, 120:, :] = 7  # telemetry rows are dropped, not read as pixels
    (tmp_path / "b.y16").write_bytes(with_telemetry.tobytes())
    rec = load_recording(tmp_path / "b.y16")
    assert rec.frames.shape == (2, 120, 160) and float(rec.frames.min()) == pytest.approx(30.0, abs=1e-3)


def test_16_bit_png_sequence(tmp_path: Path) -> None:
    from PIL import Image
    for i in range(3):
        Image.fromarray(np.full((12, 16), 29315 + 100 * i, dtype=np.uint16)).save(tmp_path / f"f{i:03}.png")
    rec = load_recording(tmp_path)
    assert rec.frames.shape == (3, 12, 16)
    assert rec.frames[2, 0, 0] == pytest.approx(22.0, abs=1e-2)


def _rec(tmp_path: Path, n: int = 4, fps: float = 20.0) -> Path:
    frames = np.arange(n, dtype=np.float32)[:, None, None] + np.zeros((n, 6, 8), np.float32)
    return write_recording(tmp_path / "rec", frames, [Truth(False, 0)] * n, fps=fps)


def test_replay_as_fast_as_possible_uses_virtual_time(tmp_path: Path) -> None:
    src = ReplaySource(ReplayConfig(path=str(_rec(tmp_path, fps=10)), speed=0))
    src.open()
    frames = [src.read(1.0) for _ in range(4)]
    assert [f.seq for f in frames] == [1, 2, 3, 4]
    assert frames[3].t - frames[0].t == pytest.approx(0.3)
    assert frames[2].pixels[0, 0] == 2.0
    with pytest.raises(EndOfStream):
        src.read(1.0)


def test_replay_loops_when_asked(tmp_path: Path) -> None:
    src = ReplaySource(ReplayConfig(path=str(_rec(tmp_path, n=2)), speed=0, loop=True))
    src.open()
    values = [float(src.read(1.0).pixels[0, 0]) for _ in range(5)]
    assert values == [0.0, 1.0, 0.0, 1.0, 0.0]


def test_replay_paces_real_time(tmp_path: Path) -> None:
    src = ReplaySource(ReplayConfig(path=str(_rec(tmp_path, n=4, fps=20)), speed=1))
    src.open()
    start = time.monotonic()
    for _ in range(4):
        assert src.read(1.0) is not None
    # 4 frames at 20 Hz: the first is due at once, the last 3 periods later (a lower bound only)
    assert time.monotonic() - start >= 0.14


def test_replay_returns_none_when_the_next_frame_is_not_due_within_timeout(tmp_path: Path) -> None:
    src = ReplaySource(ReplayConfig(path=str(_rec(tmp_path, n=3, fps=2)), speed=1))
    src.open()
    assert src.read(1.0) is not None
    assert src.read(0.01) is None


def _broken_recordings(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """name -> (recording path, what the one-line error must mention)."""
    good = write_recording(tmp_path / "good", np.full((4, 12, 16), 22.0, np.float32), [None] * 4, 8.7)
    cases: dict[str, tuple[Path, str]] = {"missing": (tmp_path / "nowhere", "no such recording")}
    truncated = write_recording(tmp_path / "truncated", np.full((40, 12, 16), 22.0, np.float32), [None] * 40, 8.7)
    data = (truncated / "frames.npy").read_bytes()
    (truncated / "frames.npy").write_bytes(data[:len(data) // 2])
    cases["truncated npy"] = (truncated, "frames.npy")
    garbage = tmp_path / "garbage-labels"
    garbage.mkdir()
    for name in ("frames.npy", "meta.json"):
        (garbage / name).write_bytes((good / name).read_bytes())
    (garbage / "labels.csv").write_bytes(b"\xff\xfe\x00garbage\x81\x00,\n\x00\x00")
    cases["garbage labels"] = (garbage, "labels.csv")
    text_labels = tmp_path / "text-labels"
    text_labels.mkdir()
    for name in ("frames.npy", "meta.json"):
        (text_labels / name).write_bytes((good / name).read_bytes())
    (text_labels / "labels.csv").write_text("frame,human_present\nzero,yes\n")
    cases["non-numeric labels"] = (text_labels, "labels.csv")
    meta_list = tmp_path / "meta-list"
    meta_list.mkdir()
    (meta_list / "frames.npy").write_bytes((good / "frames.npy").read_bytes())
    (meta_list / "meta.json").write_text("[1, 2]")
    cases["meta is a list"] = (meta_list, "meta.json")
    fps_text = tmp_path / "fps-text"
    fps_text.mkdir()
    (fps_text / "frames.npy").write_bytes((good / "frames.npy").read_bytes())
    (fps_text / "meta.json").write_text('{"units": "celsius", "fps": "fast"}')
    cases["fps is a string"] = (fps_text, "fps")
    strings = tmp_path / "strings"
    strings.mkdir()
    np.save(strings / "frames.npy", np.full((2, 3, 4), "x"))
    (strings / "meta.json").write_text('{"units": "celsius"}')
    cases["string dtype"] = (strings, "dtype")
    return cases


def test_broken_recordings_are_recording_errors_naming_the_file(tmp_path: Path) -> None:
    for name, (path, mention) in _broken_recordings(tmp_path).items():
        with pytest.raises(RecordingError, match=mention):
            load_recording(path)
        assert name


def test_run_replay_of_a_broken_recording_is_one_line_and_exit_2_before_any_port(tmp_path: Path) -> None:
    import socket
    import subprocess
    import sys

    from tests.conftest import ROOT, free_port

    for name, (path, mention) in _broken_recordings(tmp_path).items():
        if name in ("non-numeric labels", "string dtype"):
            continue  # covered above; keep the subprocess count small
        port = free_port()
        done = subprocess.run([sys.executable, "-m", "gateway", "run", "--replay", str(path), "--speed", "0",
                               "--profile", str(ROOT / "profiles" / "demo.yaml"), f"--set=modbus.port={port}",
                               "--set=web.enabled=false", "--set=logging.event_log=",
                               "--set=zones=[{name: cell, role: protective, rect: [0, 0, 16, 12]}]",
                               "--set=zone_sets=[]", "--set=fences=[]"],
                              capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert done.returncode == 2, (name, done.stderr[-1500:])
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and mention in lines[0], (name, lines)
        assert "Traceback" not in done.stderr
        with socket.socket() as s:
            s.bind(("127.0.0.1", port))  # the port was never taken


def test_replay_is_due_at_the_recorded_time_stamps_from_a_shared_epoch(tmp_path: Path) -> None:
    """Two cameras of one recording set: frames at their t_s (one origin), so replays of both come in step."""
    frames = np.zeros((3, 6, 8), np.float32)
    a = write_recording(tmp_path / "a", frames, [None] * 3, fps=10, times=[0.0, 0.1, 0.2])
    b = write_recording(tmp_path / "b", frames, [None] * 3, fps=10, times=[0.05, 0.15, 0.25])
    assert load_recording(b).times.tolist() == [0.05, 0.15, 0.25]
    sources = [ReplaySource(ReplayConfig(path=str(p), speed=0), epoch=500.0) for p in (a, b)]
    for s in sources:
        s.open()
    stamped = sorted((s.read(1.0).t, name) for s, name in zip(sources, "ab", strict=True) for _ in range(3))
    assert [name for _, name in stamped] == ["a", "b", "a", "b", "a", "b"]
    assert [t for t, _ in stamped] == pytest.approx([500.0, 500.05, 500.1, 500.15, 500.2, 500.25])


def test_replay_without_usable_time_stamps_is_due_at_index_over_fps(tmp_path: Path) -> None:
    frames = np.zeros((3, 6, 8), np.float32)
    rec = write_recording(tmp_path / "r", frames, [None] * 3, fps=10, times=[0.0, 0.5, 0.2])  # runs backwards
    src = ReplaySource(ReplayConfig(path=str(rec), speed=0, loop=True), epoch=0.0)
    src.open()
    assert [round(src.read(1.0).t, 6) for _ in range(5)] == [0.0, 0.1, 0.2, 0.3, 0.4]  # a loop follows on
    with pytest.raises(ValueError, match="2 time stamps for 3 frames"):
        write_recording(tmp_path / "x", frames, [None] * 3, fps=10, times=[0.0, 0.1])


def test_a_recording_set_names_the_camera_folders_it_lacks(tmp_path: Path) -> None:
    from gateway.recording import camera_folders

    write_recording(tmp_path / "set" / "left", np.zeros((2, 6, 8), np.float32), [None] * 2, fps=10)
    assert camera_folders(tmp_path / "set", ["left"]) == {"left": tmp_path / "set" / "left"}
    with pytest.raises(RecordingError, match=r"no recording of camera right; .*\(left, right\); found: left"):
        camera_folders(tmp_path / "set", ["left", "right"])
    with pytest.raises(RecordingError, match="no such recording set"):
        camera_folders(tmp_path / "nowhere", ["left"])
    # one camera: its recording folder itself will do
    assert camera_folders(tmp_path / "set" / "left", ["left"]) == {"left": tmp_path / "set" / "left"}
