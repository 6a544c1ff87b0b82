"""gateway.cells: the camera/cell profile keys, the layout checks, and the OR-combiner of camera zones."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from gateway.cells import (
    FIRST_CANOPEN_NODE_ID,
    CameraConfig,
    CameraState,
    CellConfig,
    CellPlan,
    CellsLayout,
    CellZone,
    ZoneSource,
    camera_profile,
    cell_safety,
    cells_from_profile,
    combine,
    layout_of,
)
from gateway.detection import make_detector
from gateway.profile import (
    CELL_TIMING_KEYS,
    STREAM_HEALTH_KEYS,
    Profile,
    ProfileError,
    SafetyConfig,
    load_profile,
    profile_from_dict,
)
from gateway.safety import Conditions, SafetyLogic
from gateway.sources import make_source
from gateway.telegram import Flag, SafetyState
from gateway.zones import Occupancy, ZoneMap, ZoneOccupancy
from tests.test_plugins import warmspot  # noqa: F401 (a fixture: a throw-away detector plugin)

PROFILES = Path(__file__).resolve().parents[1] / "profiles"


def camera(name: str, *zones: tuple[str, str]) -> dict:
    return {"name": name, "zone_sets": [{"name": "main", "zones": [
        {"name": z, "role": role, "rect": [0, 0, 10, 10]} for z, role in zones]}]}


def ref(cam: str, zone: str, **extra: object) -> dict:
    return {"camera": cam, "zone": zone, **extra}


def cell(name: str, zones: list[dict], **extra: object) -> dict:
    return {"name": name, "zone_sets": [{"name": "main", "zones": zones}], **extra}


TWO_CAMERAS = [camera("left", ("robot", "protective"), ("approach", "warning")),
               camera("right", ("robot", "protective"), ("approach", "warning"), ("bench", "monitor"))]


def layout(cells: list[dict], cameras: list[dict] | None = None) -> CellsLayout:
    return CellsLayout.model_validate({"cameras": cameras or TWO_CAMERAS, "cells": cells})


def multi(cells: list[dict], cameras: list[dict] | None = None, **top: object) -> Profile:
    """A profile with `cameras:` and `cells:` (ProfileError naming the key when it is malformed)."""
    return profile_from_dict({"cameras": cameras or TWO_CAMERAS, "cells": cells, **top})


def both(zone: str, **extra: object) -> dict:
    return {"name": zone, "cameras": [ref("left", zone), ref("right", zone)], **extra}


# --- profile keys and the layout check ------------------------------------------------------------

def test_the_models_are_the_profiles_and_cells_re_exports_them():
    import gateway.profile as profile_module

    assert CameraConfig is profile_module.CameraConfig and CellConfig is profile_module.CellConfig
    assert Profile.model_fields["cameras"].default_factory() == []
    assert Profile.model_fields["cells"].default_factory() == []


def test_cell_timings_are_declared_where_the_safety_section_declares_them():
    for key in ("restart", "clear_time_s"):
        assert CellConfig.model_fields[key].default == SafetyConfig.model_fields[key].default
    with pytest.raises(ValidationError, match="clear_time_s"):
        CellConfig(name="a", clear_time_s=61, zone_sets=[])
    assert CellConfig.model_fields["clear_time_s"].metadata == SafetyConfig.model_fields["clear_time_s"].metadata
    assert CameraConfig.model_fields["frame_timeout_s"].default == SafetyConfig.model_fields["frame_timeout_s"].default
    with pytest.raises(ValidationError, match="frame_timeout_s"):
        CameraConfig.model_validate({**camera("left", ("robot", "protective")), "frame_timeout_s": 3.0})
    for model, keys in ((CameraConfig, STREAM_HEALTH_KEYS), (CellConfig, CELL_TIMING_KEYS)):
        for key in keys:  # optional (None = the profile's safety:), with the bounds of safety:
            assert model.model_fields[key].default is None
            assert model.model_fields[key].metadata == SafetyConfig.model_fields[key].metadata, key


def test_unit_and_node_ids_default_to_profile_order():
    cells = [cell("a", [both("robot")]), cell("b", [both("approach")]),
             cell("c", [both("robot")], modbus_unit_id=10, canopen_node_id=5)]
    plans = layout(cells).plans()
    assert [p.modbus_unit_id for p in plans] == [1, 2, 10]
    assert [p.canopen_node_id for p in plans] == [FIRST_CANOPEN_NODE_ID, FIRST_CANOPEN_NODE_ID + 1, 5]
    assert plans[0].cameras == ("left", "right")
    assert layout_of(multi(cells)).plans() == plans


BAD_LAYOUTS = [
    ([cell("a", [both("robot")], modbus_unit_id=0)], r"cells\[0\]\.modbus_unit_id: .*greater than or equal to 1"),
    ([cell("a", [both("robot")], modbus_unit_id=248)], r"cells\[0\]\.modbus_unit_id: .*less than or equal to 247"),
    ([cell("a", [both("robot")]), cell("b", [both("robot")], modbus_unit_id=1)],
     r"cells\[1\]\.modbus_unit_id: 1 is already used by cells\[0\]"),
    ([cell("a", [both("robot")], modbus_unit_id=2), cell("b", [both("robot")])],
     r"cells\[1\]\.modbus_unit_id: 2 \(the default for this position\) is already used"),
    ([cell("a", [both("robot")], canopen_node_id=128)], r"cells\[0\]\.canopen_node_id: .*less than or equal to 127"),
    ([cell("a", [both("robot")], canopen_node_id=7), cell("b", [both("robot")], canopen_node_id=7)],
     r"cells\[1\]\.canopen_node_id: 7 is already used by cells\[0\]"),
    ([cell("a", [both("robot")], canopen_node_id=FIRST_CANOPEN_NODE_ID + 1), cell("b", [both("robot")])],
     r"cells\[1\]\.canopen_node_id: 33 \(the default for this position\) is already used by cells\[0\]"),
    ([cell("a", [both("robot")]), cell("a", [both("robot")])], r"cells\[1\]\.name: 'a' is used twice"),
    ([cell("a b", [both("robot")])], r"cells\[0\]\.name: .*pattern"),
    ([cell("a", [{"name": "r", "cameras": [ref("middle", "robot")]}])],
     r"cells\[0\]\.zone_sets\[0\]\.zones\[0\]\.cameras\[0\]\.camera: no camera 'middle'; cameras: left, right"),
    ([cell("a", [{"name": "r", "cameras": [ref("left", "bench")]}])],
     r"cameras\[0\]\.zone: camera 'left', zone set 'main' has no zone 'bench'; its zones: robot, approach"),
    ([cell("a", [{"name": "r", "cameras": [ref("left", "robot", zone_set="night")]}])],
     r"cameras\[0\]\.zone_set: camera 'left' has no zone set 'night'; its sets: main"),
    ([cell("a", [{"name": "r", "cameras": [ref("left", "robot"), ref("right", "approach")]}])],
     r"zones\[0\]\.cameras: a cell zone is made of zones of one role; here left/robot is protective, "
     r"right/approach is warning"),
    ([cell("a", [{"name": "r", "cameras": [ref("left", "robot"), ref("left", "robot")]}])],
     r"cameras\[1\]: camera 'left' zone 'robot' is listed twice"),
    ([cell("a", [both("robot"), both("robot")])], r"cells\[0\]\.zone_sets\[0\]\.zones\[1\]\.name: 'robot' is used twice"),
    ([cell("a", [{"name": "r", "cameras": [ref("right", "robot")]}])],
     r"cameras\[0\]\.name: camera 'left' is in no cell's zones: its faults would stop nothing"),
    ([cell("a", [{"name": "r", "cameras": []}])], r"cells\[0\]\.zone_sets\[0\]\.zones\[0\]\.cameras: .*at least 1"),
    ([cell("a", [both("robot")], fault_clear_s=61)], r"cells\[0\]\.fault_clear_s: .*less than or equal to 60"),
    ([cell("a", [both("robot")], plc_watchdog_s=-1)], r"cells\[0\]\.plc_watchdog_s: .*greater than or equal to 0"),
]


@pytest.mark.parametrize("cells, message", BAD_LAYOUTS)
def test_a_bad_layout_names_the_key_and_what_is_allowed(cells, message):
    with pytest.raises(ProfileError, match=message):
        multi(cells)
    with pytest.raises(ValidationError):  # CellsLayout runs the same checks
        layout(cells)


def test_camera_names_are_unique_and_a_second_cell_set_needs_a_camera_set():
    with pytest.raises(ProfileError, match=r"cameras\[1\]\.name: 'left' is used twice"):
        multi([cell("a", [both("robot")])], [TWO_CAMERAS[0], TWO_CAMERAS[0]])
    two_sets = {"name": "a", "zone_sets": [{"name": "day", "zones": [both("robot")]},
                                           {"name": "night", "zones": [both("robot")]}]}
    with pytest.raises(ProfileError, match=r"cells\[0\]\.zone_sets\[1\]\.zones\[0\]\.cameras\[0\]\.zone_set: "
                                           r"camera 'left' has no zone set 1 \(it has 1\); name one"):
        multi([two_sets])
    for z in two_sets["zone_sets"][1]["zones"]:
        for r in z["cameras"]:
            r["zone_set"] = "main"
    plan = layout([two_sets]).plans()[0]
    assert plan.set_names == ("day", "night") and plan.sets[1][0].sources[0] == ZoneSource("left", 0, "robot")


def test_a_camera_has_the_zone_keys_of_a_one_camera_profile():
    """`zones` (set 0, 'default', with `masks`) then `zone_sets`, exactly as a profile's zone_set_list()."""
    left = {"name": "left", "zones": [{"name": "robot", "role": "protective", "rect": [0, 0, 50, 50]}],
            "masks": [[[0, 0], [5, 0], [5, 5]]],
            "zone_sets": [{"name": "night", "preset": "quadrants"}]}
    right = camera("right", ("robot", "protective"))
    cells = [cell("a", [{"name": "robot", "cameras": [ref("left", "robot"), ref("right", "robot")]}]),
             {"name": "b", "zone_sets": [{"name": "n", "zones": [
                 {"name": "q0", "cameras": [ref("left", "q0", zone_set="night")]}]}]}]
    profile = multi(cells, [left, right])
    cam = profile.cameras[0]
    one = profile_from_dict({k: left[k] for k in ("zones", "masks", "zone_sets")})
    assert cam.zone_set_list() == one.zone_set_list()
    assert cam.zone_names(1) == ("q0", "q1", "q2", "q3") and cam.zone_roles(1)["q3"] == "protective"
    assert cam.set_index("night") == 1 and cam.set_index("default") == 0
    plans = layout_of(profile).plans()
    assert plans[1].sets[0][0].sources == (ZoneSource("left", 1, "q0"),)
    assert layout_of(profile).cells_of_camera("left") == ("a", "b")


@pytest.mark.parametrize("cam, message", [
    ({"name": "left"}, r"cameras\[0\]\.zones: a camera needs zones \(or zone_sets\)"),
    ({"name": "left", "masks": [[[0, 0], [5, 0], [5, 5]]],
      "zone_sets": [{"name": "main", "zones": [{"name": "robot", "role": "protective", "rect": [0, 0, 9, 9]}]}]},
     r"cameras\[0\]\.masks: the top-level masks belong to the top-level zones"),
    ({**camera("left", ("robot", "protective")), "fences": [{"name": "f", "line": [[0, 0], [9, 9]]}] * 2},
     r"cameras\[0\]\.fences\[1\]\.name: 'f' is used twice"),
    ({**camera("left", ("robot", "protective")), "frozen_frames": 1},
     r"cameras\[0\]\.frozen_frames: .*greater than or equal to 2"),
    ({**camera("left", ("robot", "protective")), "min_valid_c": 500},
     r"cameras\[0\]\.min_valid_c: min_valid_c must be below max_valid_c \(500 >= 400"),
    ({**camera("left", ("robot", "protective")), "expected_shape": [1, 160]},
     r"cameras\[0\]\.expected_shape\[0\]: .*greater than or equal to 2"),
    ({**camera("left", ("robot", "protective")), "source": {"kind": "nosuch"}}, r"cameras\[0\]\.source\.kind: "),
    ({**camera("left", ("robot", "protective")), "name": "le ft"}, r"cameras\[0\]\.name: .*pattern"),
    ({**camera("left", ("robot", "protective")), "zone": []}, r"cameras\[0\]\.zone: unknown key"),
])
def test_a_bad_camera_names_its_key(cam, message):
    zone = {"name": "robot", "cameras": [ref("left", "robot")]}
    with pytest.raises(ProfileError, match=message):
        multi([cell("a", [zone])], [cam])


@pytest.mark.parametrize("top, message", [
    ({"source": {"kind": "synthetic"}}, r"^source: a profile with cameras: gives each camera its own source "
                                        r"\(cameras\[\]\.source\); remove the top-level source"),
    ({"detector": {"kind": "presence"}}, r"^detector: .*cameras\[\]\.detector"),
    ({"mounting": {"height_m": 3}}, r"^mounting: .*cameras\[\]\.mounting"),
    ({"zones": [{"name": "z", "role": "protective", "rect": [0, 0, 9, 9]}]}, r"^zones: .*cameras\[\]\.zones"),
    ({"zone_sets": [{"name": "z"}]}, r"^zone_sets: .*cameras\[\]\.zone_sets"),
    ({"masks": []}, r"^masks: .*cameras\[\]\.masks"),
    ({"fences": []}, r"^fences: .*cameras\[\]\.fences"),
    ({"safety": {"frame_timeout_s": 0.5}}, r"^safety\.frame_timeout_s: .*each camera has its own "
                                           r"\(cameras\[\]\.frame_timeout_s\)"),
    ({"safety": {"restart": "auto"}}, r"^safety\.restart: .*each cell has its own \(cells\[\]\.restart\)"),
    ({"safety": {"clear_time_s": 3}}, r"^safety\.clear_time_s: .*cells\[\]\.clear_time_s"),
])
def test_the_one_camera_keys_are_refused_beside_cameras(top, message):
    with pytest.raises(ProfileError, match=message):
        multi([cell("a", [both("robot")])], **top)


def test_cameras_and_cells_come_together():
    with pytest.raises(ProfileError, match=r"^cells: a profile with cameras: needs cells: too"):
        profile_from_dict({"cameras": TWO_CAMERAS})
    with pytest.raises(ProfileError, match=r"^cameras: a profile with cells: needs cameras: too"):
        profile_from_dict({"cells": [cell("a", [both("robot")])]})


def test_the_safety_keys_that_are_not_per_camera_or_cell_stay_in_safety():
    profile = multi([cell("a", [both("robot")])], safety={"fault_clear_s": 2.0, "frozen_frames": 4,
                                                         "shutdown_grace_s": 1.0})
    assert profile.safety.fault_clear_s == 2.0


def test_the_canonical_form_has_only_the_keys_that_apply():
    one = profile_from_dict({})
    assert "cameras" not in one.resolved() and "cells" not in one.resolved()
    profile = multi([cell("a", [both("robot")])])
    resolved = profile.resolved()
    assert [c["name"] for c in resolved["cameras"]] == ["left", "right"] and resolved["cells"][0]["name"] == "a"
    assert not set(resolved) & {"source", "detector", "mounting", "zones", "zone_sets", "masks", "fences"}
    assert not set(resolved["safety"]) & {"frame_timeout_s", "restart", "clear_time_s"}
    again = profile_from_dict(resolved)  # the canonical form loads back to the same profile
    assert again.crc32() == profile.crc32() and again == profile
    changed = multi([cell("a", [both("robot")], clear_time_s=2.0)])
    assert changed.crc32() != profile.crc32()


def test_the_cells_a_camera_covers():
    lay = layout([cell("a", [both("robot")]), cell("b", [{"name": "bench", "cameras": [ref("right", "bench")]}])])
    assert lay.cells_of_camera("left") == ("a",)
    assert lay.cells_of_camera("right") == ("a", "b")


@pytest.mark.parametrize("name", ["demo.yaml", "paper-quadrants.yaml"])
def test_a_one_camera_profile_is_one_camera_and_one_cell(name):
    profile = load_profile(PROFILES / name)
    lay = cells_from_profile(profile)
    assert [c.name for c in lay.cameras] == ["camera"] and [c.name for c in lay.cells] == ["cell"]
    (plan,) = lay.plans()
    cam = lay.cameras[0]
    assert cam.source == profile.source and cam.detector == profile.detector
    assert cam.zone_sets == profile.zone_set_list() and cam.fences == profile.fences
    assert cam.frame_timeout_s == profile.safety.frame_timeout_s
    zone_map = ZoneMap(profile.zone_set_list())
    assert plan.set_names == tuple(s.name for s in profile.zone_set_list())
    for si, zones in enumerate(plan.sets):
        assert [(z.name, z.role) for z in zones] == [(s.name, s.role) for s in zone_map.specs[si]]
        assert all(z.sources == (ZoneSource("camera", si, z.name),) for z in zones)
    assert [[(s.name, s.role) for s in specs] for specs in plan.layouts()] == \
        [[(s.name, s.role) for s in specs] for specs in zone_map.specs]
    assert plan.modbus_unit_id == profile.modbus.unit_id == 1
    assert plan.canopen_node_id == profile.canopen.node_id
    c = lay.cells[0]
    assert (c.restart, c.clear_time_s) == (profile.safety.restart, profile.safety.clear_time_s)
    assert c.safety(profile.safety) == profile.safety  # the cell's state machine is today's


def test_a_profile_with_unit_id_0_gives_its_cell_unit_id_1():
    profile = load_profile(PROFILES / "demo.yaml", overrides=["modbus.unit_id=0", "canopen.node_id=5"])
    (plan,) = cells_from_profile(profile).plans()
    assert (plan.modbus_unit_id, plan.canopen_node_id) == (1, 5)


def test_on_real_frames_the_one_camera_cell_is_that_camera_exactly():
    """demo profile, synthetic camera, presence detector, ZoneMap: combine() changes nothing."""
    profile = load_profile(PROFILES / "demo.yaml", overrides=["source.synthetic.speed=0"])
    (plan,) = cells_from_profile(profile).plans()
    source = make_source(profile.source, zones=profile.zones)
    detector = make_detector(profile.detector)
    zone_map = ZoneMap(profile.zone_set_list())
    source.open()
    occupied = 0
    try:
        for _ in range(200):
            frame = source.read(1.0)
            assert frame is not None
            occ = zone_map.update(detector.detect(frame))
            occupied += any(z.occupied for z in occ.zones(0))
            combined = combine(plan, {"camera": CameraState(True, occ)})
            assert combined.occupancy == occ and combined.for_safety() == occ and not combined.unknown
    finally:
        source.close()
    assert occupied > 10  # the demo's person was in a zone on some of the frames


# --- the combiner ---------------------------------------------------------------------------------

def zone_occ(name: str, role: str, occupied: bool, people: int = 0, index: int = 0) -> ZoneOccupancy:
    return ZoneOccupancy(0, index, name, role, occupied, people, 50 if occupied else 0,
                         (1.0, 2.0) if occupied else None)


def cam_occ(**zones: tuple[str, bool, int]) -> Occupancy:
    zs = tuple(zone_occ(n, role, occ, people, i) for i, (n, (role, occ, people)) in enumerate(zones.items()))
    return Occupancy(sets=(zs,), set_people=(max((z.people for z in zs), default=0),),
                     people=sum(z.people for z in zs))


def plan_of(*zones: CellZone) -> CellPlan:
    return CellPlan("cell", ("main",), (tuple(zones),), 1, 32)


ROBOT = CellZone("robot", "protective", (ZoneSource("left", 0, "robot"), ZoneSource("right", 0, "robot")))
APPROACH = CellZone("approach", "warning",
                    (ZoneSource("left", 0, "approach"), ZoneSource("right", 0, "approach")))


def test_occupied_in_one_camera_is_occupied_and_people_are_the_largest_count():
    left = cam_occ(robot=("protective", True, 1), approach=("warning", False, 0))
    right = cam_occ(robot=("protective", True, 2), approach=("warning", False, 0))
    out = combine(plan_of(ROBOT, APPROACH), {"left": CameraState(True, left), "right": CameraState(True, right)})
    robot, approach = out.occupancy.zones(0)
    assert robot.occupied and robot.people == 2 and not approach.occupied
    assert out.states[0][0].seen_by == ("left", "right") and out.occupancy.set_people == (2,)
    clear = cam_occ(robot=("protective", False, 0), approach=("warning", False, 0))
    out = combine(plan_of(ROBOT, APPROACH), {"left": CameraState(True, left), "right": CameraState(True, clear)})
    assert out.occupancy.zones(0)[0].occupied and out.states[0][0].seen_by == ("left",)


def test_a_faulted_camera_makes_its_zones_unknown_and_the_cell_stops():
    clear = cam_occ(robot=("protective", False, 0), approach=("warning", False, 0))
    cams = {"left": CameraState(True, clear), "right": CameraState(False, clear)}
    out = combine(plan_of(APPROACH), cams)  # only a warning zone: unknown is still STOP, not SLOW
    (state,) = out.states[0]
    assert state.unknown and state.occupied and state.faulted == ("right",)
    assert out.for_safety() is None and out.reason() == "zone 'approach': camera right faulted"
    logic = SafetyLogic(SafetyConfig(restart="auto", clear_time_s=0.0), plan_of(APPROACH).layouts())
    for t in range(5):
        telegram = logic.step(t * 0.1, Conditions(occupancy=out.for_safety(), ready=True))
    assert telegram.state == SafetyState.STOP and telegram.reason == "occupancy unknown"
    # the same zone with both cameras healthy and clear: RUN
    ok = combine(plan_of(APPROACH), {"left": CameraState(True, clear), "right": CameraState(True, clear)})
    assert logic.step(1.0, Conditions(occupancy=ok.for_safety(), ready=True)).state == SafetyState.RUN


def test_a_redundant_zone_is_unknown_only_when_all_its_cameras_are_faulted():
    redundant = CellZone("robot", "protective", ROBOT.sources, redundant=True)
    clear = cam_occ(robot=("protective", False, 0))
    seen = cam_occ(robot=("protective", True, 1))
    out = combine(plan_of(redundant), {"left": CameraState(True, clear), "right": CameraState(False, None)})
    assert not out.unknown and not out.occupancy.zones(0)[0].occupied and out.for_safety() is not None
    out = combine(plan_of(redundant), {"left": CameraState(True, seen)})  # right missing = faulted
    assert out.occupancy.zones(0)[0].occupied and not out.unknown
    out = combine(plan_of(redundant), {"left": CameraState(False, seen), "right": CameraState(False, clear)})
    assert out.states[0][0].unknown and out.for_safety() is None


def test_the_cell_is_ready_when_every_one_of_its_cameras_is():
    clear = cam_occ(robot=("protective", False, 0))
    both_ready = {"left": CameraState(True, clear), "right": CameraState(True, clear)}
    assert combine(plan_of(ROBOT), both_ready).ready
    assert not combine(plan_of(ROBOT), {**both_ready, "right": CameraState(True, clear, ready=False)}).ready
    assert not combine(plan_of(ROBOT), {"left": CameraState(True, clear)}).ready


def test_an_unknown_monitor_zone_stops_nothing():
    bench = CellZone("bench", "monitor", (ZoneSource("right", 0, "bench"),))
    out = combine(plan_of(ROBOT, bench), {"left": CameraState(True, cam_occ(robot=("protective", False, 0))),
                                          "right": CameraState(True, cam_occ(robot=("protective", False, 0)))})
    # right's occupancy has no zone 'bench': that zone is unknown (as if faulted), the cell's monitor only
    assert [z.name for z in out.unknown] == ["bench"] and out.for_safety() is out.occupancy


# --- properties -----------------------------------------------------------------------------------

CAMERAS = ("a", "b", "c")
ROLES = ("protective", "warning", "monitor")


@st.composite
def scenes(draw: st.DrawFn) -> tuple[CellPlan, dict[str, CameraState]]:
    n_zones = draw(st.integers(1, 4))
    zones = []
    for zi in range(n_zones):
        cams = draw(st.lists(st.sampled_from(CAMERAS), min_size=1, max_size=3, unique=True))
        zones.append(CellZone(f"z{zi}", draw(st.sampled_from(ROLES)),
                              tuple(ZoneSource(c, 0, f"z{zi}") for c in cams), draw(st.booleans())))
    states: dict[str, CameraState] = {}
    for c in CAMERAS:
        if draw(st.booleans()) and draw(st.booleans()):
            continue  # camera absent
        occ = Occupancy(sets=(tuple(zone_occ(z.name, z.role, draw(st.booleans()), draw(st.integers(0, 3)), zi)
                                    for zi, z in enumerate(zones)),), set_people=(draw(st.integers(0, 5)),),
                        people=draw(st.integers(0, 5)))
        states[c] = CameraState(draw(st.booleans()), occ if draw(st.integers(0, 5)) else None)
    return CellPlan("cell", ("main",), (tuple(zones),), 1, 32), states


def healthy_view(state: CameraState | None, name: str) -> ZoneOccupancy | None:
    if state is None or not state.healthy or state.occupancy is None:
        return None
    return next(z for z in state.occupancy.zones(0) if z.name == name)


@settings(max_examples=300, deadline=None)
@given(scenes())
def test_never_less_protective_than_any_healthy_covering_camera(scene):
    plan, cams = scene
    out = combine(plan, cams)
    for zone, result, state in zip(plan.sets[0], out.occupancy.zones(0), out.states[0], strict=True):
        views = [healthy_view(cams.get(s.camera), zone.name) for s in zone.sources]
        if any(v is not None and v.occupied for v in views):
            assert result.occupied  # occupied (or unknown, which is reported occupied too)
        assert result.people == max((v.people for v in views if v is not None), default=0)
        if state.unknown:
            assert result.occupied
            if zone.role != "monitor":
                assert out.for_safety() is None
        if not result.occupied:
            assert all(v is not None and not v.occupied for v in views) or zone.redundant


@settings(max_examples=300, deadline=None)
@given(scenes())
def test_a_faulted_camera_always_makes_its_non_redundant_zones_unknown(scene):
    plan, cams = scene
    out = combine(plan, cams)
    for zone, state in zip(plan.sets[0], out.states[0], strict=True):
        views = [healthy_view(cams.get(s.camera), zone.name) for s in zone.sources]
        if not zone.redundant:
            assert state.unknown == any(v is None for v in views)
        else:
            assert state.unknown == all(v is None for v in views)
        assert set(state.faulted) == {s.camera for s, v in zip(zone.sources, views, strict=True) if v is None}


@st.composite
def one_camera(draw: st.DrawFn) -> Occupancy:
    sets = []
    for si in range(draw(st.integers(1, 3))):
        n = draw(st.integers(1, 5))
        sets.append(tuple(ZoneOccupancy(si, zi, f"z{zi}", draw(st.sampled_from(ROLES)), occ := draw(st.booleans()),
                                        draw(st.integers(0, 4)), draw(st.integers(0, 500)),
                                        (draw(st.floats(0, 160)), draw(st.floats(0, 120))) if occ else None)
                          for zi in range(n)))
    return Occupancy(sets=tuple(sets), set_people=tuple(draw(st.integers(0, 9)) for _ in sets),
                     people=draw(st.integers(0, 9)))


@settings(max_examples=300, deadline=None)
@given(one_camera())
def test_a_one_camera_cell_is_that_cameras_occupancy_exactly(occ):
    plan = CellPlan("cell", tuple(f"s{i}" for i in range(len(occ.sets))),
                    tuple(tuple(CellZone(z.name, z.role, (ZoneSource("cam", si, z.name),)) for z in zones)
                          for si, zones in enumerate(occ.sets)), 1, 32)
    out = combine(plan, {"cam": CameraState(True, occ)})
    assert out.occupancy == occ and out.for_safety() == occ and not out.unknown


# --- a two-camera profile: camera_profile, cell_safety, layout_of ----------------------------------

# Two synthetic cameras (the demo scene, own seeds) and two cells; the fixture of test_cells, test_layout and
# test_profile_multi (H6's profiles/demo-two-cameras.yaml uses the floor source; this one needs nothing else).
TWO_CAMERA_YAML = """\
name: two-cameras
description: two synthetic cameras over two cells (test fixture)
safety: {fault_clear_s: 0.5, frozen_frames: 4}
modbus: {port: 15020}
cameras:
  - name: left
    source: {kind: synthetic, synthetic: {scenario: demo, seed: 1, speed: 0}}
    detector: {kind: presence}
    mounting: {height_m: 3.0}
    frame_timeout_s: 0.4
    zones:
      - {name: robot, role: protective, rect: [95, 35, 145, 95]}
      - {name: approach, role: warning, polygon: [[70, 15], [158, 15], [158, 115], [70, 115]]}
    fences:
      - {name: cell-entry, line: [[60, 0], [60, 120]]}
  - name: right
    source: {kind: synthetic, synthetic: {scenario: demo, seed: 2, speed: 0}}
    frozen_frames: 6
    min_valid_c: -20
    zones:
      - {name: robot, role: protective, rect: [95, 35, 145, 95]}
      - {name: bench, role: monitor, rect: [2, 10, 45, 110]}
    zone_sets:
      - name: night
        zones: [{name: bench, role: protective, rect: [2, 10, 45, 110]}]
cells:
  - name: cell-a
    clear_time_s: 2.0
    zone_sets:
      - name: main
        zones:
          - name: robot
            cameras: [{camera: left, zone: robot}, {camera: right, zone: robot}]
            redundant: true
          - name: approach
            cameras: [{camera: left, zone: approach}]
  - name: cell-b
    restart: auto
    plc_watchdog_s: 1.0
    switch_time_s: 0.5
    modbus_unit_id: 7
    canopen_node_id: 40
    zone_sets:
      - name: day
        zones:
          - name: bench
            cameras: [{camera: right, zone: bench, zone_set: default}]
          - name: robot
            cameras: [{camera: right, zone: robot}]
      - name: night
        zones:
          - name: bench
            cameras: [{camera: right, zone: bench}]
"""


def two_cameras(tmp_path: Path | None = None, overrides: tuple[str, ...] = ()) -> Profile:
    """The fixture profile (data_dir in tmp_path when given)."""
    import yaml

    data = yaml.safe_load(TWO_CAMERA_YAML)
    if tmp_path is not None:
        data["data_dir"] = str(tmp_path)
    return load_profile(data=data, overrides=list(overrides))


def test_the_two_camera_fixture_is_two_cameras_and_two_cells():
    profile = two_cameras()
    lay = layout_of(profile)
    assert [c.name for c in lay.cameras] == ["left", "right"] and [c.name for c in lay.cells] == ["cell-a", "cell-b"]
    a, b = lay.plans()
    assert (a.modbus_unit_id, a.canopen_node_id, a.cameras) == (1, FIRST_CANOPEN_NODE_ID, ("left", "right"))
    assert (b.modbus_unit_id, b.canopen_node_id, b.cameras) == (7, 40, ("right",))
    assert b.set_names == ("day", "night")
    assert b.sets[0][0].sources == (ZoneSource("right", 0, "bench"),) and b.sets[0][0].role == "monitor"
    assert b.sets[1][0].sources == (ZoneSource("right", 1, "bench"),) and b.sets[1][0].role == "protective"
    assert a.sets[0][0].redundant and [z.role for z in a.sets[0]] == ["protective", "warning"]
    assert lay.cells_of_camera("left") == ("cell-a",) and lay.cells_of_camera("right") == ("cell-a", "cell-b")


def test_camera_profile_is_the_one_camera_profile_of_that_camera(tmp_path):
    profile = two_cameras(tmp_path)
    left, right = camera_profile(profile, "left"), camera_profile(profile, "right")
    cam = profile.cameras[0]
    assert left.name == "two-cameras.left" and right.name == "two-cameras.right"
    assert (left.source, left.detector, left.mounting) == (cam.source, cam.detector, cam.mounting)
    assert left.zone_set_list() == cam.zone_set_list() and left.fences == cam.fences
    assert right.zone_set_list() == profile.cameras[1].zone_set_list()
    assert [s.name for s in right.zone_set_list()] == ["default", "night"]
    assert not left.cameras and not left.cells and left.allow_no_protective
    assert (left.data_dir, left.logging, left.description) == (str(tmp_path), profile.logging, profile.description)
    for one in (left, right):
        assert not any(getattr(one, s).enabled for s in ("modbus", "canopen", "web", "opcua", "mqtt"))
        assert one.modbus.port == profile.modbus.port  # the rest of each section as the profile's
    # the profile's safety with the camera's frame timeout and stream-health overrides
    assert left.safety == profile.safety.model_copy(update={"frame_timeout_s": 0.4})
    assert right.safety == profile.safety.model_copy(update={"frozen_frames": 6, "min_valid_c": -20.0})
    assert left.safety.fault_clear_s == 0.5 and left.safety.frozen_frames == 4
    assert camera_profile(profile, "left") is left  # cached
    with pytest.raises(KeyError, match="no camera 'middle'; cameras: left, right"):
        camera_profile(profile, "middle")


def test_a_one_camera_profile_is_its_own_camera_profile_and_cell_safety():
    profile = load_profile(PROFILES / "demo.yaml")
    assert camera_profile(profile, "camera") is profile
    assert cell_safety(profile, 0) is profile.safety
    with pytest.raises(KeyError):
        camera_profile(profile, "left")
    with pytest.raises(IndexError):
        cell_safety(profile, 1)


def test_cell_safety_is_the_cells_timings_over_the_profiles_safety():
    profile = two_cameras()
    a, b = cell_safety(profile, 0), cell_safety(profile, 1)
    assert a == profile.safety.model_copy(update={"clear_time_s": 2.0, "restart": "manual"})
    assert b == profile.safety.model_copy(update={"restart": "auto", "clear_time_s": 1.0, "plc_watchdog_s": 1.0,
                                                  "switch_time_s": 0.5})
    assert a.fault_clear_s == b.fault_clear_s == 0.5  # not overridden: the profile's


def test_layout_of_is_cached_and_follows_a_reassigned_section():
    profile = two_cameras()
    lay = layout_of(profile)
    assert layout_of(profile) is lay and lay.plans() is lay.plans()
    assert lay.cameras[0] is profile.cameras[0]
    one = load_profile(PROFILES / "demo.yaml")
    assert layout_of(one).plans()[0].canopen_node_id == 0x20
    one.canopen.node_id = 5  # tests and benchmarks set an address on a loaded profile before they use it
    assert layout_of(one).plans()[0].canopen_node_id == 5
    one.safety = one.safety.model_copy(update={"clear_time_s": 3.0})
    assert layout_of(one).cells[0].clear_time_s == 3.0


def test_camera_profile_builds_a_working_pipeline_for_each_camera(tmp_path):
    """Each camera's Pipeline runs on its own synthetic frames with its own stream health and zones."""
    from gateway.commands import Commands
    from gateway.events import EventLog
    from gateway.layout import check_layout
    from gateway.pipeline import Pipeline

    profile = two_cameras(tmp_path)
    for name in ("left", "right"):
        one = camera_profile(profile, name)
        check_layout(one)
        pipe = Pipeline(one, EventLog(None))
        assert pipe.health.config == one.safety  # its own stream-health checks
        source = make_source(one.source, zones=one.zones)
        source.open()
        try:
            for i in range(40):
                frame = source.read(1.0)
                assert frame is not None
                telegram = pipe.process(frame, Commands(reset=i == 30, reset_source="test"), frame.t)
        finally:
            source.close()
        assert telegram.fault_bits == 0, name  # healthy stream, valid layout on the real frames
        assert not telegram.flags & Flag.WARMING_UP and telegram.active_zone_set == 0
        assert pipe.last_occupancy is not None
        assert [z.name for z in pipe.last_occupancy.zones(0)] == [z.name for z in one.zones]
        robot = pipe.last_occupancy.zones(0)[0]
        assert not robot.occupied and telegram.state in (SafetyState.RUN, SafetyState.SLOW), name


@pytest.mark.usefixtures("warmspot")
def test_a_plugin_registered_later_is_a_cameras_detector_too():
    """profile_schema() assembles the cameras' sections again when a registry changed (a throw-away plugin)."""
    profile = two_cameras(overrides=("cameras[1].detector.kind=warmspot",))
    assert profile.cameras[1].detector.kind == "warmspot"
    one = camera_profile(profile, "right")
    assert one.detector.kind == "warmspot" and type(one) is type(profile)
    assert layout_of(profile).cameras[1].detector.kind == "warmspot"
