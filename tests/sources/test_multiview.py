"""The two-camera synthetic floor: views, truth per camera, parallax hiding, and a cell tripped by one camera."""

from __future__ import annotations

import pytest

from gateway.cells import CameraState, CellsLayout, combine
from gateway.detection.presence import PresenceDetector
from gateway.profile import SafetyConfig, ZoneConfig, ZoneSetConfig
from gateway.safety import Conditions, SafetyLogic
from gateway.scenario import Scenario, WindowSpec
from gateway.sources.multiview import (
    HIDDEN_S,
    LEFT,
    RIGHT,
    FloorCamera,
    MultiViewScene,
    camera_scenario,
    two_camera_walk,
)
from gateway.telegram import SafetyState
from gateway.zones import ZoneMap

ROBOT_ZONE_M = (2.2, 0.4, 3.4, 2.0)  # floor rectangle of the protective zone around the robot, metres


def zone_set(camera: FloorCamera) -> ZoneSetConfig:
    return ZoneSetConfig(name="main", zones=[ZoneConfig(name="robot", role="protective",
                                                        rect=camera.rect_px(*ROBOT_ZONE_M))])


def cameras() -> list[FloorCamera]:
    return [FloorCamera(c.name, c.centre_m, zones=tuple(zone_set(c).zones)) for c in (LEFT, RIGHT)]


@pytest.fixture(scope="module")
def steps():
    return list(MultiViewScene(two_camera_walk(), cameras()).frames())


def test_the_floor_maps_to_each_cameras_pixels():
    assert LEFT.to_pixel(*LEFT.centre_m) == (80.0, 60.0)
    x0, _, x1, _ = LEFT.floor_rect()
    assert x1 - x0 == pytest.approx(2 * 3.0 * 0.5429, abs=0.01)  # 3 m up, 57 degrees: 3.26 m of floor
    assert LEFT.to_floor(*LEFT.to_pixel(2.0, 0.5)) == pytest.approx((2.0, 0.5))
    # the same floor point lies 1.5 m apart in the two images, by the floor scale
    assert LEFT.to_pixel(2.5, 1.0)[0] - RIGHT.to_pixel(2.5, 1.0)[0] == pytest.approx(1.5 * LEFT.pixels_per_metre())
    # raised, a point is farther from the image centre (parallax): what lets the robot hide from one camera
    assert LEFT.to_pixel(2.5, 1.2, 1.9)[0] > LEFT.to_pixel(2.5, 1.2)[0]
    assert RIGHT.to_pixel(2.5, 1.2, 1.9)[0] < RIGHT.to_pixel(2.5, 1.2)[0]


def test_a_floor_scene_with_what_is_not_mapped_yet_is_refused():
    floor = Scenario(duration_s=5, windows=[WindowSpec(rect=(0, 0, 1, 1))])
    with pytest.raises(ValueError, match="windows of a floor scene are not mapped"):
        camera_scenario(floor, LEFT)
    with pytest.raises(ValueError, match="each named once"):
        MultiViewScene(floor.model_copy(update={"windows": []}), [LEFT, LEFT])


def test_each_camera_renders_its_own_frames_and_truth(steps):
    assert len(steps) == round(22.0 * 8.7)
    first = steps[0].frames
    assert set(first) == {"left", "right"}
    assert first["left"].pixels.shape == (120, 160)
    assert not (first["left"].pixels == first["right"].pixels).all()  # own scene part and own noise
    assert [s.t for s in steps[:3]] == [0.0, round(1 / 8.7, 6), round(2 / 8.7, 6)]


def test_the_person_is_seen_by_camera_1_then_by_both_then_by_camera_2(steps):
    seen = [(s.t, s.frames["left"].truth.count > 0, s.frames["right"].truth.count > 0) for s in steps]
    first_left = next(t for t, left, _ in seen if left)
    first_right = next(t for t, _, right in seen if right)
    last_left = max(t for t, left, _ in seen if left)
    last_right = max(t for t, _, right in seen if right)
    assert first_left < first_right < last_left < last_right
    both = [t for t, left, right in seen if left and right]
    assert both and all(first_right <= t <= last_left for t in both)
    # the truth says where the person is in each image: the same floor point in both, by each camera's map
    step = next(s for s in steps if s.t >= (first_right + last_left) / 2)
    (lp,) = step.frames["left"].truth.people
    (rp,) = step.frames["right"].truth.people
    assert LEFT.to_floor(lp.x, lp.y) == pytest.approx(RIGHT.to_floor(rp.x, rp.y), abs=0.02)


def test_while_the_robot_hides_the_person_from_camera_1_camera_2_shows_them(steps):
    hidden = [s for s in steps if HIDDEN_S[0] <= s.t <= HIDDEN_S[1]]
    assert len(hidden) > 40
    for s in hidden:
        (floor_xy,) = s.floor_people
        x0, y0, x1, y1 = LEFT.floor_rect()
        assert x0 < floor_xy[0] < x1 and y0 < floor_xy[1] < y1  # in camera 1's field of view ...
        assert s.frames["left"].truth.count == 0  # ... but hidden there by the robot
        assert s.frames["right"].truth.count == 1
        assert s.frames["right"].truth.people[0].zones == ("robot",)



def test_the_cell_trips_when_only_one_of_two_cameras_sees_the_person(steps):
    """Presence detector and ZoneMap per camera, the cell zone made of both cameras' zones, SafetyLogic."""
    layout = CellsLayout.model_validate({
        "cameras": [{"name": c.name, "zone_sets": [zone_set(c).model_dump()]} for c in (LEFT, RIGHT)],
        "cells": [{"name": "cell", "zone_sets": [{"name": "main", "zones": [
            {"name": "robot", "cameras": [{"camera": "left", "zone": "robot"},
                                          {"camera": "right", "zone": "robot"}]}]}]}]})
    (plan,) = layout.plans()
    detectors = {c.name: PresenceDetector() for c in (LEFT, RIGHT)}
    maps = {c.name: ZoneMap([zone_set(c)]) for c in (LEFT, RIGHT)}
    config = SafetyConfig(restart="auto", clear_time_s=1.0)
    cell = SafetyLogic(config, plan.layouts())
    left_alone = SafetyLogic(config, plan.layouts())  # what a cell watched by the left camera only would do
    only_right = tripped = left_alone_run = 0
    for s in steps:
        states = {}
        for name, frame in s.frames.items():
            detection = detectors[name].detect(frame)
            states[name] = CameraState(True, maps[name].update(detection), ready=detection.ready)
        combined = combine(plan, states)
        telegram = cell.step(s.t, Conditions(occupancy=combined.for_safety(), ready=combined.ready))
        alone = left_alone.step(s.t, Conditions(occupancy=states["left"].occupancy, ready=states["left"].ready))
        if HIDDEN_S[0] + 1.0 <= s.t <= HIDDEN_S[1]:
            left_zone = states["left"].occupancy.zones(0)[0]
            right_zone = states["right"].occupancy.zones(0)[0]
            if right_zone.occupied and not left_zone.occupied:
                only_right += 1
                assert combined.states[0][0].seen_by == ("right",)
            tripped += telegram.state == SafetyState.STOP
            left_alone_run += alone.state == SafetyState.RUN
    hidden_steps = sum(HIDDEN_S[0] + 1.0 <= s.t <= HIDDEN_S[1] for s in steps)
    assert hidden_steps > 40
    assert only_right == hidden_steps  # the left camera's detector does not see the hidden person at all
    assert tripped == hidden_steps  # STOP on every one of those frames, from the right camera alone
    assert left_alone_run == hidden_steps  # the left camera alone would have let the robot run


def test_a_faulted_camera_stops_the_cell_even_while_the_other_sees_the_floor_clear(steps):
    layout = CellsLayout.model_validate({
        "cameras": [{"name": c.name, "zone_sets": [zone_set(c).model_dump()]} for c in (LEFT, RIGHT)],
        "cells": [{"name": "cell", "zone_sets": [{"name": "main", "zones": [
            {"name": "robot", "cameras": [{"camera": "left", "zone": "robot"},
                                          {"camera": "right", "zone": "robot"}]}]}]}]})
    (plan,) = layout.plans()
    right = PresenceDetector()
    zone_map = ZoneMap([zone_set(RIGHT)])
    logic = SafetyLogic(SafetyConfig(restart="auto", clear_time_s=0.5), plan.layouts())
    states = []
    for s in steps[:40]:  # nobody on the floor yet
        occ = zone_map.update(right.detect(s.frames["right"]))
        combined = combine(plan, {"left": CameraState(False), "right": CameraState(True, occ)})
        states.append(logic.step(s.t, Conditions(occupancy=combined.for_safety(), ready=True)).state)
        assert combined.reason() == "zone 'robot': camera left faulted"
    assert set(states) == {SafetyState.STOP}
