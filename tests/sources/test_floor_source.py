"""`source.kind: floor`: one camera of a shared synthetic floor scene, as a profile's camera names it."""

from __future__ import annotations

import typing

import numpy as np
import pytest

from gateway.profile import ProfileError, load_profile
from gateway.sources import EndOfStream, make_source, source_class
from gateway.sources.multiview import (
    FLOOR_SCENES,
    HIDDEN_S,
    LEFT,
    RIGHT,
    VIRTUAL_EPOCH_S,
    FloorConfig,
    FloorSceneName,
    FloorSource,
    MultiViewScene,
    two_camera_walk,
)


def floor(camera: str, **kw) -> FloorSource:
    return FloorSource(FloorConfig(camera=camera, **{"speed": 0, "loop": False, "ffc_interval_s": 0, **kw}))


def read(source: FloorSource, n: int) -> list:
    source.open()
    try:
        return [source.read(1.0) for _ in range(n)]
    finally:
        source.close()


def test_the_kind_is_registered_and_its_section_is_checked():
    assert source_class("floor") is FloorSource
    assert set(typing.get_args(FloorSceneName)) == set(FLOOR_SCENES)
    p = load_profile(data={"source": {"kind": "floor", "floor": {"scene": "two_camera_walk", "camera": "right"}}})
    assert p.source.kind == "floor" and p.source.floor.camera == "right"
    with pytest.raises(ProfileError, match=r"source\.floor\.camera: needed when source\.kind is floor .*left, right"):
        load_profile(data={"source": {"kind": "floor"}})
    with pytest.raises(ProfileError, match=r"source\.floor.*'middle' is not a camera of scene .*allowed: left, right"):
        load_profile(data={"source": {"kind": "floor", "floor": {"camera": "middle"}}})
    with pytest.raises(ProfileError, match=r"source\.floor\.scene"):
        load_profile(data={"source": {"kind": "floor", "floor": {"scene": "nowhere", "camera": "left"}}})


def test_a_profile_without_the_floor_source_keeps_its_crc():
    """The floor section at its defaults is not part of the resolved profile (so not of the CRC)."""
    p = load_profile("profiles/demo.yaml")
    assert "floor" not in p.resolved()["source"] and p.crc32() == 0x18EAAC18
    q = load_profile("profiles/demo.yaml", overrides=["source.floor.camera=left"])
    assert q.resolved()["source"]["floor"]["camera"] == "left" and q.crc32() != p.crc32()


def test_each_camera_is_exactly_its_view_of_the_scene_in_multiviewscene():
    n = 6
    steps = MultiViewScene(two_camera_walk(), [LEFT, RIGHT]).frames()
    together = [next(steps) for _ in range(n)]
    steps.close()
    for name in ("left", "right"):
        alone = read(floor(name), n)
        for a, s in zip(alone, together, strict=True):
            assert np.array_equal(a.pixels, s.frames[name].pixels)
            assert a.truth == s.frames[name].truth
    left, right = read(floor("left"), 1)[0], read(floor("right"), 1)[0]
    assert not np.array_equal(left.pixels, right.pixels)  # its own seed: own noise and fixed pattern
    assert np.array_equal(read(floor("left", seed=7), 1)[0].pixels, read(floor("left", seed=7), 1)[0].pixels)
    assert not np.array_equal(read(floor("left", seed=7), 1)[0].pixels, left.pixels)


def test_truth_per_frame_while_the_robot_hides_the_person_from_the_left_camera():
    fps = 2.0
    first_hidden = int((HIDDEN_S[0] + 1.0) * fps)
    left, right = (read(floor(name, fps=fps), first_hidden + 1)[-1] for name in ("left", "right"))
    assert left.meta["scenario_t"] == right.meta["scenario_t"] == pytest.approx(first_hidden / fps)
    assert left.t == right.t == VIRTUAL_EPOCH_S + first_hidden / fps  # one virtual clock: in step
    assert left.truth.count == 0 and right.truth.count == 1


def test_offline_it_ends_or_loops_as_the_synthetic_source_does():
    fps = 1.0  # 22 frames for the 22 s scene
    source = floor("left", fps=fps)
    assert not source.realtime and source.fps == fps
    frames = read(source, 22)
    assert [f.meta["scenario_t"] for f in frames[:3]] == [0.0, 1.0, 2.0]
    assert np.allclose(np.diff([f.t for f in frames]), 1.0)  # virtual time: 1 / fps apart
    source.open()
    with pytest.raises(EndOfStream):
        source.read(1.0)
    looping = floor("left", fps=fps, loop=True)
    frames = read(looping, 24)
    assert [f.meta["loop"] for f in frames[21:]] == [0, 1, 1] and frames[22].meta["scenario_t"] == 0.0


def test_the_profile_builds_it_realtime_with_the_profiles_zones_for_the_truth():
    zone = {"name": "robot", "role": "protective", "rect": list(RIGHT.rect_px(2.2, 0.4, 3.4, 2.0))}
    p = load_profile(data={"source": {"kind": "floor", "floor": {"camera": "right", "speed": 1000}},
                           "zones": [zone]})
    source = make_source(p.source, zones=p.zones)
    assert isinstance(source, FloorSource) and source.realtime and source.fps == 8.7
    assert FloorSource.frame_shape(p.source.floor) == (120, 160)
    assert source.request_ffc() is True
    source.open()
    try:
        frame = source.read(1.0)
    finally:
        source.close()
    assert frame is not None and frame.pixels.shape == (120, 160) and frame.truth.count == 0
    assert source.camera_source.zones[0].name == "robot"
