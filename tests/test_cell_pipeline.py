"""CellPipeline: several cameras and cells on virtual time (docs/cells.md); one camera is today's Pipeline exactly."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from gateway.cell_pipeline import CellPipeline
from gateway.commands import Commands
from gateway.detection.presence import PresenceDetector
from gateway.events import EventLog
from gateway.faults import Fault
from gateway.frame import Frame
from gateway.layout import blanking_mask
from gateway.pipeline import Pipeline
from gateway.profile import Profile, ProfileError, load_profile, profile_from_dict
from gateway.sources import make_source
from gateway.sources.multiview import (
    HIDDEN_S,
    LEFT,
    RIGHT,
    FloorCamera,
    MultiFrame,
    MultiViewScene,
    two_camera_walk,
)
from gateway.telegram import Flag, SafetyState, Telegram, config_identity

PROFILES = Path(__file__).resolve().parents[1] / "profiles"
STOP, SLOW, RUN = SafetyState.STOP, SafetyState.SLOW, SafetyState.RUN


def demo_frames(n: int) -> list[Frame]:
    profile = load_profile(PROFILES / "demo.yaml", overrides=["source.synthetic.speed=0"])
    source = make_source(profile.source, zones=profile.zones)
    source.open()
    frames = []
    try:
        for _ in range(n):
            frame = source.read(1.0)
            assert frame is not None
            frames.append(frame)
    finally:
        source.close()
    return frames


@pytest.fixture(scope="module")
def frames() -> list[Frame]:
    return demo_frames(160)


def timed(t: Telegram) -> Telegram:
    return dataclasses.replace(t, processing_us=0)


def script(frames: list[Frame]):
    """(kind, frame or None, commands, now): frames, a missing zone set selected, a stall of 0.8 s, resets."""
    for i, f in enumerate(frames):
        cmds = Commands()
        if i == 60:  # the demo has one zone set: CONFIG_ERROR until set 0 is selected again
            cmds = Commands(zone_set=1, zone_set_source="test")
        if i == 70:
            cmds = Commands(zone_set=0, zone_set_source="test")
        if i in (100, 120, 140, 155):
            cmds = Commands(reset=True, reset_source="test")
        if 80 <= i < 88:  # a stall: no frames, the watchdog ticks
            yield "tick", None, cmds, f.t
            continue
        yield "frame", f, cmds, f.t
        yield "tick", None, Commands(), f.t + 0.05


def side_by_side(old: Pipeline, new: CellPipeline, frames) -> Iterator[tuple[list[Telegram], list[Telegram]]]:
    """The script run through today's Pipeline and the CellPipeline: per step, the telegrams of each."""
    for kind, frame, cmds, now in script(frames):
        if kind == "frame":
            yield [old.process(frame, cmds, now)], new.process("camera", frame, [cmds], None, now)
        else:
            t = old.tick(cmds, now)
            yield ([t] if t is not None else []), new.tick([cmds], now)


def test_a_one_camera_profile_is_todays_pipeline_telegram_for_telegram(frames):
    profile = load_profile(PROFILES / "demo.yaml", overrides=["source.synthetic.speed=0"])
    old_events, new_events = EventLog(), EventLog()
    old = Pipeline(profile, old_events)
    new = CellPipeline(profile, new_events)
    assert new.single and list(new.cameras) == ["camera"] and len(new.plans) == 1
    states = set()
    for a, b in side_by_side(old, new, frames):
        assert [timed(t) for t in a] == [timed(t) for t in b]
        assert all(t.cell == 0 for t in b)
        states |= {t.state for t in b}
    assert states == {STOP, RUN, SLOW} or states >= {STOP, RUN}
    strip = [{k: v for k, v in e.items() if k not in ("ts", "traceback")} for e in old_events.recent]
    assert strip == [{k: v for k, v in e.items() if k not in ("ts", "traceback")} for e in new_events.recent]
    assert new.shutdown(99.0)[0].fault_bits == old.shutdown(99.0).fault_bits


def wire(t: Telegram) -> tuple:
    """What the PLC decides on: everything of the telegram except the processing time and the reason text."""
    return (t.state, t.zone_clear_bits, t.fault_bits, t.counter, t.people, t.flags, t.frame_age_ms,
            t.profile_crc, t.zone_people, t.teach_crc, t.active_zone_set, t.fence_counts, t.cell)


@pytest.mark.parametrize("restart", ["auto", "manual"])
def test_the_cell_path_with_one_camera_decides_as_todays_pipeline(frames, restart):
    """general=True: a camera Pipeline, combine() and a cell SafetyLogic give the same telegrams."""
    profile = load_profile(PROFILES / "demo.yaml", overrides=["source.synthetic.speed=0",
                                                             f"safety.restart={restart}"])
    old = Pipeline(profile)
    new = CellPipeline(profile, general=True)
    assert not new.single
    n = 0
    states = set()
    for a, b in side_by_side(old, new, frames):
        assert [wire(t) for t in a] == [wire(t) for t in b], (a, b)
        n += len(b)
        states |= {t.state for t in b}
    assert n > 150 and states >= {STOP, RUN}


# --- two cameras, two cells (gateway.sources.multiview.two_camera_walk) -------------------------------

ROBOT_M = (2.2, 0.4, 3.4, 2.0)  # floor rectangle (metres) of the protective zone around the robot
BENCH_M = (3.7, 0.0, 4.6, 0.45)  # a second cell's protective zone, seen by the right camera only
TICK = 0.05


def floor_zone(camera: FloorCamera, name: str, rect_m: tuple[float, float, float, float],
               role: str = "protective") -> dict:
    return {"name": name, "role": role, "rect": [round(v, 2) for v in camera.rect_px(*rect_m)]}


def two_camera_profile(redundant: bool = False, restart: str = "auto", tmp: Path | None = None,
                       **safety: object) -> Profile:
    """Cell `a` (index 0): zone robot from both cameras; cell `b` (index 1): zone bench from the right one."""
    both = [{"camera": "left", "zone": "robot"}, {"camera": "right", "zone": "robot"}]
    return profile_from_dict({
        "name": "two", "data_dir": str(tmp) if tmp else "data",
        "cameras": [
            {"name": "left", "zones": [floor_zone(LEFT, "robot", ROBOT_M)], "frame_timeout_s": 0.5},
            {"name": "right", "zones": [floor_zone(RIGHT, "robot", ROBOT_M), floor_zone(RIGHT, "bench", BENCH_M)],
             "frame_timeout_s": 0.3}],
        "cells": [
            {"name": "a", "restart": restart, "clear_time_s": 0.5, "zone_sets": [{"name": "main", "zones": [
                {"name": "robot", "cameras": both, "redundant": redundant}]}]},
            {"name": "b", "restart": restart, "clear_time_s": 0.5, "zone_sets": [{"name": "main", "zones": [
                {"name": "bench", "cameras": [{"camera": "right", "zone": "bench"}]}]}]}],
        "safety": {"fault_clear_s": 0.3, **safety},
    })


@pytest.fixture(scope="module")
def walk() -> list[MultiFrame]:
    """The walk's steps, every frame on one clock (capture time = scene time, as the runtime's clock is one)."""
    return [MultiFrame(s.t, {n: dataclasses.replace(f, t=s.t) for n, f in s.frames.items()}, s.floor_people)
            for s in MultiViewScene(two_camera_walk(), [LEFT, RIGHT]).frames()]


Log = list[tuple[float, Telegram]]


def run(cp: CellPipeline, steps: list[MultiFrame], log: Log | None = None,
        left: Callable[[MultiFrame], Frame | None] | None = None) -> Log:
    """Each step: the left camera's frame, then the right one's; the watchdog ticks every TICK in between."""
    log = [] if log is None else log
    for k, s in enumerate(steps):
        for name in ("left", "right"):
            frame = s.frames[name] if name == "right" or left is None else left(s)
            if frame is not None:
                log += [(s.t, t) for t in cp.process(name, frame, [None, None], None, s.t)]
        end = steps[k + 1].t if k + 1 < len(steps) else s.t + 0.115
        now = s.t + TICK
        while now < end - 1e-9:
            log += [(now, t) for t in cp.tick([None, None], now)]
            now += TICK
    return log


def of(log: Log, cell: int, since: float = float("-inf")) -> list[tuple[float, Telegram]]:
    return [(t, tel) for t, tel in log if tel.cell == cell and t >= since]


def test_a_person_seen_by_only_one_of_two_cameras_trips_the_cell(walk):
    events = EventLog()
    cp = CellPipeline(two_camera_profile(), events)
    assert not cp.single and list(cp.cameras) == ["left", "right"] and [p.name for p in cp.plans] == ["a", "b"]
    only_right = 0
    for s in walk:
        log = run(cp, [s])
        a = [tel for _, tel in of(log, 0)]
        if HIDDEN_S[0] + 1.0 <= s.t <= HIDDEN_S[1]:
            left_zone = cp.cameras["left"].last_conditions.occupancy.zones(0)[0]
            right_zone = cp.cameras["right"].last_conditions.occupancy.zones(0)[0]
            assert right_zone.occupied and not left_zone.occupied  # hidden from the left camera by the panel
            assert a and all(tel.state == STOP for tel in a)  # the right camera alone trips cell a
            assert cp.last_combined[0].states[0][0].seen_by == ("right",)
            only_right += 1
        if s.t > 3.0:  # cell b's bench is never entered: it runs on the right camera throughout
            assert all(tel.state == RUN for _, tel in of(log, 1)), s.t
    assert only_right > 40
    entries = [e for e in events.recent if e["kind"] == "zone_entry"]
    assert entries and all(e["cell"] == "a" and e["zone"] == "robot" for e in entries)
    changes = [e for e in events.recent if e["kind"] == "state_change"]
    assert {e["cell"] for e in changes} == {"a", "b"} and all("camera" not in e for e in changes)


def warmed(cp: CellPipeline, walk: list[MultiFrame], n: int = 30) -> Log:
    log = run(cp, walk[:n])
    assert [tel.state for tel in (cp.last_telegrams[0], cp.last_telegrams[1])] == [RUN, RUN]
    return log


@pytest.mark.parametrize("camera, timeout, stopped", [("left", 0.5, {0}), ("right", 0.3, {0, 1})])
def test_a_camera_without_frames_stops_exactly_its_cells_within_its_timeout_and_one_tick(walk, camera, timeout,
                                                                                          stopped):
    cp = CellPipeline(two_camera_profile())
    warmed(cp, walk)
    last = walk[29].t
    log: Log = []
    for s in walk[30:43]:  # nobody on the floor before 5 s; the camera sends nothing more
        frames = {n: f for n, f in s.frames.items() if n != camera}
        step = MultiFrame(s.t, frames)
        for name, frame in step.frames.items():
            log += [(s.t, t) for t in cp.process(name, frame, [None, None], None, s.t)]
        now = s.t + TICK
        while now < s.t + 0.115 - 1e-9:
            log += [(now, t) for t in cp.tick([None, None], now)]
            now += TICK
    for cell in (0, 1):
        tels = of(log, cell)
        if cell in stopped:
            first = next(t for t, tel in tels if tel.fault_bits & Fault.NO_FRAME)
            assert last + timeout < first <= last + timeout + TICK + 1e-9
            assert all(tel.state == STOP for t, tel in tels if t >= first)
            assert "camera " + camera in tels[-1][1].reason or tels[-1][1].fault_bits & Fault.NO_FRAME
        else:
            assert tels and all(tel.state == RUN and tel.fault_bits == 0 for _, tel in tels)
    (health,) = [h for h in cp.camera_health(walk[42].t) if h.name == camera]
    assert health.fault_bits & Fault.NO_FRAME and health.frame_age_ms > timeout * 1000


def corrupt(s: MultiFrame) -> Frame:
    f = s.frames["left"]
    return dataclasses.replace(f, pixels=np.full_like(f.pixels, np.nan))


def test_a_corrupt_frame_or_a_lost_camera_stops_only_the_cells_of_that_camera(walk):
    cp = CellPipeline(two_camera_profile())
    warmed(cp, walk)
    log = run(cp, walk[30:33], left=corrupt)
    assert all(tel.state == STOP and tel.fault_bits & Fault.INVALID_FRAME for _, tel in of(log, 0))
    assert all(tel.state == RUN for _, tel in of(log, 1))
    run(cp, walk[33:43])  # good frames again: fault_clear_s + clear_time_s later cell a runs again
    assert cp.last_telegrams[0].state == RUN
    (a,) = cp.source_fault("left", int(Fault.CAMERA_LOST), True, walk[43].t, "unplugged")
    assert a.cell == 0 and a.state == STOP and a.fault_bits & Fault.CAMERA_LOST
    log = run(cp, walk[43:46], left=lambda s: None)
    assert all(tel.fault_bits & Fault.CAMERA_LOST for _, tel in of(log, 0))
    assert of(log, 1) and all(tel.state == RUN for _, tel in of(log, 1))
    (h_left, h_right) = cp.camera_health(walk[45].t)
    assert h_left.fault_bits & Fault.CAMERA_LOST and h_right.fault_bits == 0 and h_right.fps > 5


def test_a_redundant_zone_is_unknown_only_when_all_its_cameras_are_faulted(walk):
    events = EventLog()
    cp = CellPipeline(two_camera_profile(redundant=True), events)
    warmed(cp, walk)
    log = run(cp, walk[30:40], left=lambda s: None)  # 1.1 s without the left camera (timeout 0.5 s)
    assert cp.camera_health(walk[39].t)[0].fault_bits & Fault.NO_FRAME
    # the camera logs its fault though no cell stops for it
    assert [(e.get("camera"), e["fault"]) for e in events.recent if e["kind"] == "fault_raised"] == [("left", "no_frame")]
    assert of(log, 0) and all(tel.state == RUN and tel.fault_bits == 0 for _, tel in of(log, 0))  # the right one decides
    now = walk[39].t
    tels = []
    for k in range(1, 10):  # and then the right camera stops too: the zone is unknown, both faults are raised
        tels += cp.tick([None, None], now + k * TICK)
    a = [t for t in tels if t.cell == 0]
    assert a[-1].state == STOP and a[-1].fault_bits & Fault.NO_FRAME
    raised = [e for e in events.recent if e["kind"] == "fault_raised" and e.get("cell") == "a"]
    assert [e["fault"] for e in raised] == ["no_frame"] and raised[0]["message"].startswith("camera left: ")
    assert "; camera right: " in raised[0]["message"]  # the fault of every camera of the zone
    assert [t for t in tels if t.cell == 1][-1].fault_bits & Fault.NO_FRAME  # cell b's camera is the right one


def step(cp: CellPipeline, s: MultiFrame, cells: tuple[Commands | None, Commands | None] = (None, None),
         cameras: dict[str, Commands] | None = None) -> dict[int, Telegram]:
    """One step of both cameras; the last telegram of each cell."""
    out = {}
    for name in ("left", "right"):
        for t in cp.process(name, s.frames[name], list(cells), (cameras or {}).get(name), s.t):
            out[t.cell] = t
        cells = (None, None)
    return out


def test_reset_is_per_cell(walk):
    events = EventLog()
    cp = CellPipeline(two_camera_profile(restart="manual"), events)
    run(cp, walk[:30])
    assert [t.state for t in cp.last_telegrams] == [STOP, STOP]
    assert all(t.flags & Flag.WAITING_FOR_RESET for t in cp.last_telegrams)
    assert cp.reset_refusal(0) == cp.reset_refusal(1) == ""
    # cell b's reset arrives with a left frame (which does not step b): it waits for b's next step
    tels = step(cp, walk[30], cells=(None, Commands(reset=True, reset_source="test")))
    assert tels[1].state == RUN and tels[0].state == STOP and tels[0].flags & Flag.WAITING_FOR_RESET
    assert cp.reset_refusal(1) == "not waiting for a reset" and cp.reset_refusal(0) == ""
    accepted = [e for e in events.recent if e["kind"] == "reset_accepted"]
    assert [(e["cell"], e["source"]) for e in accepted] == [("b", "test")]
    tels = step(cp, walk[31], cells=(Commands(reset=True, reset_source="plc"), None))
    assert tels[0].state == RUN and tels[1].state == RUN


def test_a_teach_in_of_one_camera_stops_the_cells_of_that_camera_only(walk, tmp_path):
    events = EventLog()
    cp = CellPipeline(two_camera_profile(tmp=tmp_path), events)
    warmed(cp, walk)
    assert cp.teach_refusal("left") == ""
    tels = step(cp, walk[30], cameras={"left": Commands(teach="start", teach_source="test")})
    assert tels[0].state == STOP and tels[0].flags & Flag.TEACHING and "teach-in running (camera left)" in tels[0].reason
    assert tels[1].state == RUN and not tels[1].flags & Flag.TEACHING
    assert cp.teach_refusal("left") == "a teach-in is already running" and cp.teach_refusal("right") == ""
    assert cp.reset_refusal(0) == "a teach-in is running"
    tels = step(cp, walk[31])
    assert tels[0].state == STOP and tels[1].state == RUN
    # a teach-in command to a cell goes to every camera of that cell
    step(cp, walk[32], cells=(Commands(teach="cancel", teach_source="web"), None))
    teach = [(e["kind"], e["camera"]) for e in events.recent if e["kind"].startswith("teach")]
    assert teach == [("teach_started", "left"), ("teach_cancelled", "left"), ("teach_refused", "right")]
    assert cp.cameras["left"].teaching is None
    # the right camera covers both cells: its teach-in stops both
    tels = step(cp, walk[33], cameras={"right": Commands(teach="start", teach_source="test")})
    assert tels[0].state == STOP and tels[1].state == STOP and tels[1].flags & Flag.TEACHING


class Spy(PresenceDetector):
    """The presence detector, recording what it is told to blank and guard."""

    def __init__(self) -> None:
        super().__init__()
        self.zones: list[tuple[np.ndarray | None, np.ndarray | None]] = []

    def configure_zones(self, blanking: np.ndarray | None, guarded: np.ndarray | None) -> None:
        self.zones.append((blanking, guarded))
        super().configure_zones(blanking, guarded)


def square(x: int, y: int, size: int = 20) -> list[list[int]]:
    return [[x, y], [x + size, y], [x + size, y + size], [x, y + size]]


def zone_set_profile() -> Profile:
    """The left camera has two zone sets with different masks; cells a and b both use it (and a the right one)."""
    robot_l = floor_zone(LEFT, "robot", ROBOT_M)
    return profile_from_dict({
        "name": "sets",
        "cameras": [
            {"name": "left", "zones": [robot_l], "masks": [square(0, 0)],
             "zone_sets": [{"name": "night", "zones": [robot_l], "masks": [square(0, 100)]}]},
            {"name": "right", "zones": [floor_zone(RIGHT, "robot", ROBOT_M)]}],
        "cells": [
            {"name": "a", "restart": "auto", "clear_time_s": 0.5, "zone_sets": [
                {"name": "day", "zones": [{"name": "robot", "cameras": [
                    {"camera": "left", "zone": "robot"}, {"camera": "right", "zone": "robot"}]}]},
                {"name": "night", "zones": [{"name": "robot", "cameras": [
                    {"camera": "left", "zone": "robot", "zone_set": "night"},
                    {"camera": "right", "zone": "robot", "zone_set": "default"}]}]}]},
            {"name": "b", "restart": "auto", "clear_time_s": 0.5, "zone_sets": [
                {"name": "day", "zones": [{"name": "left-robot", "cameras": [{"camera": "left", "zone": "robot"}]}]},
                {"name": "night", "zones": [{"name": "left-robot", "cameras": [
                    {"camera": "left", "zone": "robot", "zone_set": "night"}]}]}]}],
        "safety": {"fault_clear_s": 0.3, "switch_time_s": 0.5},
    })


def test_zone_sets_are_per_cell_and_a_shared_camera_blanks_what_every_set_in_use_blanks(walk):
    spy = Spy()
    cp = CellPipeline(zone_set_profile(), detectors={"left": spy})
    left = cp.cameras["left"]
    shape = walk[0].frames["left"].shape
    night_a = Commands(zone_set=1, zone_set_source="test")
    mask_day, mask_night = blanking_mask(left.profile, 0, shape), blanking_mask(left.profile, 1, shape)
    assert mask_day.any() and mask_night.any() and not (mask_day & mask_night).any()
    run(cp, walk[:25])
    assert cp.camera_sets("left") == (0,) and np.array_equal(spy.zones[-1][0], mask_day)
    assert [t.state for t in cp.last_telegrams] == [RUN, RUN]
    tels = step(cp, walk[25], cells=(night_a, None))  # cell a switches to its night set, b stays on day
    assert (tels[0].active_zone_set, tels[1].active_zone_set) == (1, 0)
    assert cp.camera_sets("left") == (0, 1) and cp.camera_sets("right") == (0,)
    blanking, guarded = spy.zones[-1]
    assert not blanking.any()  # only what both sets blank: nothing
    assert guarded is not None and guarded.sum() >= max(z.pixels for z in left.zone_sets[0].zones)
    run(cp, walk[26:32])  # a's switch time is over; b still on day: the camera still serves both sets
    assert cp.camera_sets("left") == (0, 1) and not cp.logics[0].switching
    step(cp, walk[32], cells=(None, Commands(zone_set=1, zone_set_source="test")))
    run(cp, walk[33:40])  # b switched too and its switch time is over: the night set alone
    assert cp.camera_sets("left") == (1,) and np.array_equal(spy.zones[-1][0], mask_night)
    assert [(t.state, t.active_zone_set) for t in cp.last_telegrams] == [(RUN, 1), (RUN, 1)]
    assert cp.cell_zones(1) == (("left-robot", "protective"),)


def edited(profile: Profile, change: Callable[[dict], None]) -> Profile:
    data = profile.model_dump(mode="json", exclude_unset=True)
    change(data)
    return profile_from_dict(data)


def test_apply_profile_protective_edits_stop_the_cells_they_concern_warning_edits_do_not(walk):
    events = EventLog()
    base = two_camera_profile(restart="manual")
    cp = CellPipeline(base, events)
    run(cp, walk[:25])
    step(cp, walk[25], cells=(Commands(reset=True), Commands(reset=True)))
    assert [t.state for t in cp.last_telegrams] == [RUN, RUN]

    def bad(d: dict) -> None:
        d["cameras"][0]["zones"][0]["rect"] = [500, 500, 600, 600]  # outside the left camera's frame

    with pytest.raises(ProfileError, match="zones"):
        cp.apply_profile(edited(base, bad), walk[26].t)
    assert cp.profile is base and cp.cameras["left"].profile.zones[0].rect == base.cameras[0].zones[0].rect

    def other_unit_id(d: dict) -> None:
        d["cells"][1]["modbus_unit_id"] = 9

    with pytest.raises(ProfileError, match="cell 'b': the Modbus unit id or CANopen node id changed"):
        cp.apply_profile(edited(base, other_unit_id), walk[26].t)
    with pytest.raises(ProfileError, match="restart the gateway"):
        cp.apply_profile(load_profile(PROFILES / "demo.yaml"), walk[26].t)
    assert cp.profile is base

    def grow_bench_add_approach(d: dict) -> None:  # warning and monitor edits of the right camera and cell b
        d["cameras"][1]["zones"].append(floor_zone(RIGHT, "approach", (3.6, 0.0, 4.6, 0.6), "warning"))
        d["cells"][1]["zone_sets"][0]["zones"].append(
            {"name": "approach", "cameras": [{"camera": "right", "zone": "approach"}]})

    warning = edited(base, grow_bench_add_approach)
    cp.apply_profile(warning, walk[26].t)
    tels = step(cp, walk[26])
    assert tels[1].state == SLOW and "approach" in tels[1].reason  # the new zone is unknown until seen clear
    assert tels[0].state == RUN  # cell a's zones did not change
    run(cp, walk[27:33])
    assert [t.state for t in cp.last_telegrams] == [RUN, RUN]  # no reset needed: no interlock was armed
    loaded = {e["cell"]: e for e in events.recent if e["kind"] == "profile_loaded" and "cell" in e}
    assert not loaded["a"]["protective_changed"] and not loaded["b"]["protective_changed"]
    assert loaded["b"]["zones_changed"] and not loaded["a"]["zones_changed"]

    def shrink_left_robot(d: dict) -> None:
        x0, y0, x1, y1 = d["cameras"][0]["zones"][0]["rect"]
        d["cameras"][0]["zones"][0]["rect"] = [x0 + 10, y0, x1, y1]

    cp.apply_profile(edited(warning, shrink_left_robot), walk[33].t)
    run(cp, walk[33:43])
    a, b = cp.last_telegrams
    assert a.state == STOP and a.flags & Flag.WAITING_FOR_RESET  # cell a: the interlock is armed
    assert b.state == RUN  # cell b does not use the left camera
    changed = [e for e in events.recent if e["kind"] == "profile_loaded" and e.get("protective_changed")]
    assert {e.get("cell") or e.get("camera") for e in changed} == {"a", "left"}
    assert cp.identity(0) == cp.identity(1) != config_identity(base.crc32(), None)
    step(cp, walk[43], cells=(Commands(reset=True), None))
    assert cp.last_telegrams[0].state == RUN


def test_a_redundant_zone_runs_on_its_healthy_camera_when_the_other_never_delivered_a_frame(walk):
    cp = CellPipeline(two_camera_profile(redundant=True))
    log = run(cp, walk[:30], left=lambda s: None)
    a = of(log, 0)
    assert a[0][1].state == STOP and a[0][1].flags & Flag.WARMING_UP  # start-up: nothing seen yet
    assert a[-1][1].state == RUN and a[-1][1].fault_bits == 0 and not a[-1][1].flags & Flag.WARMING_UP
    assert cp.camera_health(walk[29].t)[0].fault_bits & Fault.NO_FRAME and not cp.camera_health(walk[29].t)[0].ready
    plain = CellPipeline(two_camera_profile(redundant=False))
    log = run(plain, walk[:30], left=lambda s: None)
    assert of(log, 0)[-1][1].state == STOP and of(log, 0)[-1][1].fault_bits & Fault.NO_FRAME
    assert of(log, 1)[-1][1].state == RUN


def test_a_camera_command_between_frames_is_acted_on_at_once():
    events = EventLog()
    cp = CellPipeline(two_camera_profile(), events)
    cp.tick([None, None], 0.0, {"left": Commands(teach="start", teach_source="web"), "right": None})
    (refused,) = [e for e in events.recent if e["kind"] == "teach_refused"]
    assert (refused["camera"], refused["reason"]) == ("left", "no frame yet")


def test_a_finished_teach_in_changes_the_identity_of_the_cells_of_that_camera(walk, tmp_path):
    base = two_camera_profile(tmp=tmp_path)
    data = base.model_dump(mode="json", exclude_unset=True)
    data["cameras"][1]["detector"] = {"kind": "presence", "presence": {"teach_duration_s": 5.0}}
    events = EventLog()
    cp = CellPipeline(profile_from_dict(data), events)
    run(cp, walk[:12])
    before = (cp.identity(0), cp.identity(1))
    assert before == (config_identity(cp.profile.crc32(), None),) * 2
    step(cp, walk[12], cameras={"right": Commands(teach="start", teach_source="test")})
    run(cp, walk[13:58])  # 5 s: nobody in the right camera's view yet
    (done,) = [e for e in events.recent if e["kind"] == "teach_in"]
    assert done["camera"] == "right" and (tmp_path / "teach" / "two.right.npz").exists()
    right = cp.cameras["right"]
    assert right.taught is not None
    # cell b is the right camera alone: its model, as a one-camera profile has it; cell a: both cameras'
    assert cp.identity(1) == config_identity(cp.profile.crc32(), right.taught.sha256)
    assert cp.last_telegrams[1].teach_crc == right.teach_crc
    assert cp.identity(0) not in before and cp.identity(0) != cp.identity(1)
    assert cp.last_telegrams[0].teach_crc not in (0, right.teach_crc)
