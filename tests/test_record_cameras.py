"""`thermal-gateway record` and `run --replay` with several cameras (issue #15): one folder per camera, in step
by their time stamps; profiles/demo-two-cameras.yaml (two floor cameras, two cells)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest

from gateway.cells import camera_profile, layout_of
from gateway.cli import main
from gateway.cli.run import replay_overrides, replay_sources
from gateway.profile import load_profile
from gateway.record import RecordResult, relative_times
from gateway.recording import load_recording
from gateway.sources import make_source
from gateway.sources.replay import ReplaySource
from tests.conftest import ROOT

TWO = str(ROOT / "profiles" / "demo-two-cameras.yaml")
FPS = 8.7


@pytest.fixture(scope="module")
def recording_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("set") / "walk"
    assert main(["record", "--profile", TWO, str(out), "--seconds", "2"]) == 0
    return out


def test_the_demo_profile_has_two_cameras_and_two_cells_with_their_addresses():
    profile = load_profile(TWO)
    layout = layout_of(profile)
    assert [c.name for c in layout.cameras] == ["left", "right"]
    assert [(p.name, p.cameras, p.modbus_unit_id, p.canopen_node_id) for p in layout.plans()] == [
        ("robot-cell", ("left", "right"), 1, 32), ("loading", ("left",), 2, 33)]
    assert profile.web.enabled and profile.modbus.enabled and profile.canopen.enabled
    assert profile.canopen.interface == "virtual"
    assert [camera_profile(profile, n).source.floor.camera for n in ("left", "right")] == ["left", "right"]


def test_the_demo_profile_passes_check(capsys):
    assert main(["check", "--quiet", TWO]) == 0
    assert "demo-two-cameras.yaml: ok" in capsys.readouterr().out


def test_record_writes_one_normal_recording_per_camera(recording_set: Path, capsys):
    assert sorted(p.name for p in recording_set.iterdir()) == ["left", "right"]
    profile = load_profile(TWO)
    for name in ("left", "right"):
        rec = load_recording(recording_set / name)
        assert rec.frames.shape == (round(2 * FPS), 120, 160) and rec.fps == FPS
        assert rec.times is not None and rec.times[0] == 0.0
        assert np.diff(rec.times) == pytest.approx(1 / FPS, abs=1e-6)
        meta = json.loads((recording_set / name / "meta.json").read_text())
        assert (meta["camera"], meta["source"], meta["floor_camera"], meta["profile"]) == \
            (name, "floor", name, "demo-two-cameras")
        # the frames and labels are that camera's source's, frame for frame
        cam = camera_profile(profile, name)
        source = make_source(cam.source.model_copy(update={"floor": cam.source.floor.model_copy(
            update={"speed": 0})}), zones=cam.zones)
        source.open()
        for i in range(3):
            frame = source.read(1.0)
            assert np.array_equal(frame.pixels, rec.frames[i]) and rec.truths[i] == frame.truth
    left, right = (load_recording(recording_set / n) for n in ("left", "right"))
    assert not np.array_equal(left.frames[0], right.frames[0])


def test_realtime_cameras_share_one_origin_virtual_ones_start_each_at_zero():
    def result(times: list[float]) -> RecordResult:
        return RecordResult(frames=np.zeros((len(times), 2, 2), np.float32), truths=[None] * len(times),
                            fps=10.0, times=times)
    results = {"left": result([100.02, 100.12]), "right": result([100.0, 100.1])}
    assert relative_times(results, realtime=True) == {"left": [0.02, 0.12], "right": [0.0, 0.1]}
    assert relative_times(results, realtime=False) == {"left": [0.0, 0.1], "right": [0.0, 0.1]}


def test_a_one_camera_profile_records_into_the_folder_itself(tmp_path: Path):
    out = tmp_path / "one"
    assert main(["record", "--profile", str(ROOT / "profiles" / "demo.yaml"), str(out), "--seconds", "0.5"]) == 0
    assert (out / "frames.npy").is_file() and "camera" not in json.loads((out / "meta.json").read_text())


def _args(replay: Path | None, speed: float | None = None, *extra: str):
    import argparse

    return argparse.Namespace(set=list(extra), replay=replay, speed=speed, profile=Path(TWO), command="run")


def test_replay_of_a_set_makes_each_cameras_source_a_replay_of_its_folder(recording_set: Path):
    base = load_profile(TWO)
    overrides = replay_overrides(_args(recording_set, 0.0), base)
    assert overrides == ["cameras[0].source.kind=replay", f"cameras[0].source.replay.path={recording_set / 'left'}",
                         "cameras[0].source.replay.speed=0.0", "cameras[1].source.kind=replay",
                         f"cameras[1].source.replay.path={recording_set / 'right'}",
                         "cameras[1].source.replay.speed=0.0"]
    profile = load_profile(TWO, overrides=overrides)
    sources = replay_sources(profile)
    assert not isinstance(sources, str) and list(sources) == ["left", "right"]
    assert all(isinstance(s, ReplaySource) and not s.realtime for s in sources.values())
    left, right = sources["left"], sources["right"]
    assert isinstance(left, ReplaySource) and isinstance(right, ReplaySource) and left.epoch == right.epoch
    left.open()
    right.open()
    assert left.read(1.0).t == right.read(1.0).t  # in step: one epoch, one origin
    # --speed without --replay paces each camera's own source
    assert replay_overrides(_args(None, 0.0), base) == ["cameras[0].source.floor.speed=0.0",
                                                        "cameras[1].source.floor.speed=0.0"]


def test_replay_of_a_set_without_a_cameras_folder_is_exit_2_before_any_port(recording_set: Path, tmp_path: Path,
                                                                           capsys):
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "left").symlink_to(recording_set / "left")
    assert main(["run", "--profile", TWO, "--replay", str(partial), "--speed", "0"]) == 2
    err = capsys.readouterr().err
    assert "--replay" in err and "no recording of camera right" in err and "found: left" in err
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "left").symlink_to(recording_set / "left")
    (broken / "right").mkdir()
    assert main(["run", "--profile", TWO, "--replay", str(broken), "--speed", "0"]) == 2
    assert "cameras[1].source.replay.path" in capsys.readouterr().err


def test_run_replays_a_set_of_two_cameras_in_step_to_the_end(recording_set: Path, tmp_path: Path):
    from gateway.runtime import Gateway

    profile = load_profile(TWO, overrides=[*replay_overrides(_args(recording_set, 0.0), load_profile(TWO)),
                                           "web.enabled=false", "modbus.enabled=false", "canopen.enabled=false",
                                           f"logging.event_log={tmp_path / 'events.jsonl'}"])
    sources = replay_sources(profile)
    assert not isinstance(sources, str)
    gateway = Gateway(profile, sources=sources)
    assert asyncio.run(gateway.run()) == 0
    assert gateway.stats.frames == 2 * round(2 * FPS)


def test_cameras_on_a_real_clock_are_recorded_at_once_from_one_origin(tmp_path: Path):
    out = tmp_path / "live"
    assert main(["record", "--profile", TWO, str(out), "--seconds", "0.5", "--speed", "1"]) == 0
    left, right = (load_recording(out / n) for n in ("left", "right"))
    assert len(left) >= 3 and len(right) >= 3
    assert min(left.times[0], right.times[0]) == 0.0  # the earliest first frame is the origin
    # both over the same span of the real clock (at once, not one after the other): the spans overlap
    assert max(left.times[0], right.times[0]) < min(left.times[-1], right.times[-1])


def test_a_profile_with_one_camera_replays_a_plain_recording_folder_or_a_set(recording_set: Path):
    from gateway.cli.run import replay_paths

    one = load_profile(TWO, overrides=["cameras=[{name: left, source: {kind: floor, floor: {camera: left}}, "
                                       "zones: [{name: robot, role: protective, rect: [114, 21, 160, 99]}]}]",
                                       "cells=[{name: c, zone_sets: [{name: main, zones: [{name: robot, "
                                       "cameras: [{camera: left, zone: robot}]}]}]}]"])
    assert replay_paths(one, recording_set) == {"left": recording_set / "left"}
    assert replay_paths(one, recording_set / "left") == {"left": recording_set / "left"}


def test_a_camera_whose_source_cannot_open_is_named_and_nothing_is_written(tmp_path: Path, capsys):
    out = tmp_path / "out"
    assert main(["record", "--profile", TWO, str(out), "--seconds", "1", "--set", "cameras[1].source.kind=replay",
                 "--set", f"cameras[1].source.replay.path={tmp_path / 'nowhere'}"]) == 2
    err = capsys.readouterr().err
    assert "cannot open the replay source of camera right" in err and "no such recording" in err
    assert not out.exists()
