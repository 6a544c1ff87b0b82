"""`thermal-gateway record`: a synthetic recording round-trips through load_recording and replays."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from gateway.cli import main
from gateway.profile import load_profile
from gateway.recording import load_recording
from gateway.sources import EndOfStream
from gateway.sources.replay import ReplayConfig, ReplaySource
from gateway.sources.synthetic import SyntheticConfig, SyntheticSource
from tests.conftest import ROOT

FPS = 8.7
DEMO = str(ROOT / "profiles" / "demo.yaml")


def test_recording_round_trip_labels_match_the_scenario(tmp_path, capsys):
    out = tmp_path / "rec"
    assert main(["record", "--seconds", "40", str(out), "--profile", DEMO]) == 0
    assert "348 frames 160x120" in capsys.readouterr().out
    rec = load_recording(out)
    assert rec.frames.shape == (348, 120, 160) and rec.units == "celsius" and rec.fps == FPS
    meta = json.loads((out / "meta.json").read_text())
    assert meta["scenario"] == "demo" and meta["seed"] == 1 and meta["skipped"] == {"stall": 0, "error": 0, "shape": 0}
    # the same profile and seed, read directly: the labels are the scenario's truth, frame by frame
    profile = load_profile(DEMO)
    src = SyntheticSource(profile.source.synthetic.model_copy(update={"speed": 0}), zones=profile.zones)
    src.open()
    for i in range(len(rec)):
        f = src.read(1)
        truth = rec.truths[i]
        assert truth.human_present == f.truth.human_present and truth.count == f.truth.count
        assert [p.zones for p in truth.people] == [p.zones for p in f.truth.people]
        for a, b in zip(truth.people, f.truth.people, strict=True):
            assert (a.x, a.y) == pytest.approx((b.x, b.y), abs=0.01)
        assert np.array_equal(rec.frames[i], f.pixels)
    assert any("robot" in p.zones for t in rec.truths for p in t.people)  # 40 s of demo reach the robot


def test_a_recording_replays_frame_for_frame(tmp_path):
    out = tmp_path / "rec"
    assert main(["record", "--seconds", "5", str(out), "--profile", DEMO,
                 "--set", "source.synthetic.scenario=present-at-start"]) == 0
    rec = load_recording(out)
    replay = ReplaySource(ReplayConfig(path=str(out), speed=0))
    replay.open()
    for i in range(len(rec)):
        f = replay.read(1)
        assert np.array_equal(f.pixels, rec.frames[i]) and f.truth.human_present
    with pytest.raises(EndOfStream):
        replay.read(1)


def test_stalls_disconnects_and_wrong_shapes_are_skipped_and_counted(tmp_path):
    out = tmp_path / "faults"
    assert main(["record", "--seconds", "50", str(out), "--profile", DEMO,
                 "--set", "source.synthetic.scenario=faults", "--set", "source.synthetic.loop=false"]) == 0
    meta = json.loads((out / "meta.json").read_text())
    skipped = meta["skipped"]
    assert skipped["shape"] == 1 and skipped["error"] == round(1.0 * FPS) and skipped["stall"] >= 1
    rec = load_recording(out)
    slots = round(50 * FPS)
    assert len(rec) == slots - round(2.0 * FPS) - round(1.0 * FPS) - 1
    assert rec.frames.shape[1:] == (120, 160)
    assert np.isnan(rec.frames).all(axis=(1, 2)).sum() == 1  # the NaN frame is kept: it is what came
    assert meta["ended"] == "end_of_stream"


def test_a_source_without_truth_writes_no_labels(tmp_path):
    src_dir = tmp_path / "plain"
    src_dir.mkdir()
    np.save(src_dir / "frames.npy", np.full((12, 12, 16), 21.5, dtype=np.float32))
    (src_dir / "meta.json").write_text(json.dumps({"units": "celsius", "fps": 8.7}))
    out = tmp_path / "copy"
    assert main(["record", "--seconds", "5", str(out), "--profile", DEMO, "--set", "source.kind=replay",
                 "--set", f"source.replay.path={src_dir}"]) == 0
    assert not (out / "labels.csv").exists()
    rec = load_recording(out)
    assert len(rec) == 12 and rec.truths == [None] * 12
    assert "none" in json.loads((out / "meta.json").read_text())["labels"]


def test_a_bad_override_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["record", "--seconds", "5", str(out), "--profile", DEMO,
                 "--set", "source.synthetic.fps=-1"]) == 2
    assert "source.synthetic.fps" in capsys.readouterr().err
    assert not out.exists()


def test_record_from_the_command_line(tmp_path):
    out = tmp_path / "cli"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run([sys.executable, "-m", "gateway", "record", "--seconds", "2", str(out),
                          "--set", "source.synthetic.width=32", "--set", "source.synthetic.height=24"],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert load_recording(out).frames.shape == (17, 24, 32)


def test_other_sizes_record_too(tmp_path):
    cfg = SyntheticConfig(width=16, height=12, speed=0, scenario="centre")
    from gateway.record import record_frames
    src = SyntheticSource(cfg)
    src.open()
    result = record_frames(src, 10)
    assert result.frames.shape == (87, 12, 16)
    assert sum(t.human_present for t in result.truths) > 0
