"""Several cameras and cells on one gateway (issue #15): the real Gateway with two cameras and two cells.

Each camera is a synthetic camera (the ordinary renderer, its own scenario and seed) handed to the Gateway as
`sources=`; a recorder publisher keeps every cell's telegrams. Offline runs replay on virtual time (the frames
are the clock, so the timing asserted is the frames' time, never the wall clock); the runs with a camera
that fails or hangs are live and assert only states and counts.
"""

from __future__ import annotations

import asyncio
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gateway.cells import camera_profile
from gateway.faults import Fault
from gateway.frame import Frame
from gateway.profile import Profile, load_profile
from gateway.runtime import Gateway
from gateway.sources import EndOfStream, FrameSource, SourceError, make_source
from gateway.telegram import SafetyState, Telegram
from tests.conftest import Observer

ZONE = {"name": "robot", "role": "protective", "rect": [95, 35, 145, 95]}
TIMEOUT_S = 0.5
FPS = 8.7


def scenario(tmp_path: Path, name: str, people: list | None = None, duration_s: float = 12) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"name": name, "duration_s": duration_s, "ffc_interval_s": 0,
                                    "people": people or [], "events": []}))
    return path


WALK_IN = [{"name": "walker", "path": [{"t": 4, "x": -25, "y": 65}, {"t": 7, "x": 120, "y": 65},
                                       {"t": 30, "x": 120, "y": 65}]}]


def cell(name: str, *cameras: str) -> dict[str, Any]:
    return {"name": name, "restart": "auto", "clear_time_s": 0.5, "zone_sets": [{"name": "main", "zones": [
        {"name": "robot", "cameras": [{"camera": c, "zone": "robot"} for c in cameras]}]}]}


def two_camera_profile(tmp_path: Path, cells: list[dict[str, Any]], *, speed: float = 0.0,
                       scenarios: dict[str, Path] | None = None) -> Profile:
    """Cameras `left` and `right` (synthetic, 160x120, the same zone `robot` on each image) and `cells`."""
    scenarios = scenarios or {}
    cameras = [{"name": name, "frame_timeout_s": TIMEOUT_S, "zones": [ZONE],
                "source": {"kind": "synthetic", "synthetic": {
                    "scenario": str(scenarios.get(name) or scenario(tmp_path, f"empty-{name}")),
                    "speed": speed, "loop": False, "seed": seed, "ffc_interval_s": 0}}}
               for seed, name in enumerate(("left", "right"), start=1)]
    return load_profile(None, data={"name": "two", "cameras": cameras, "cells": cells,
                                    "modbus": {"enabled": False}, "web": {"enabled": False},
                                    "logging": {"event_log": str(tmp_path / "events.jsonl")}})


def built(profile: Profile, name: str) -> FrameSource:
    return make_source(camera_profile(profile, name).source)


@dataclass(frozen=True)
class Seen:
    cell: int
    state: SafetyState
    fault_bits: int
    t: float


class Recorder(Observer):
    name = "recorder"

    def __init__(self) -> None:
        self.seen: list[Seen] = []
        self.telegrams: list[Telegram] = []

    def publish(self, telegram: Telegram) -> None:
        self.telegrams.append(telegram)
        self.seen.append(Seen(telegram.cell, SafetyState(telegram.state), telegram.fault_bits, telegram.t))

    def of(self, cell: int) -> list[Seen]:
        return [s for s in self.seen if s.cell == cell]


def run(gw: Gateway) -> None:
    assert asyncio.run(gw.run()) == 0


class Wrapped:
    """A camera's source with something done to its frames (the wrapped source's kind, fps and clock)."""

    def __init__(self, inner: FrameSource) -> None:
        self.inner = inner
        self.kind = inner.kind
        self.fps = inner.fps
        self.realtime = inner.realtime
        self.t0: float | None = None
        self.delivered: list[float] = []  # frame times handed to the gateway

    def request_ffc(self) -> bool:
        return False

    def open(self) -> None:
        self.inner.open()

    def close(self) -> None:
        self.inner.close()

    def read(self, timeout: float) -> Frame | None:
        frame = self.inner.read(timeout)
        if frame is None:
            return None
        if self.t0 is None:
            self.t0 = frame.t
        out = self.change(frame, frame.t - self.t0)
        if out is not None:
            self.delivered.append(out.t)
        return out

    def change(self, frame: Frame, elapsed: float) -> Frame | None:
        return frame


class Gap(Wrapped):
    """A recording with no frames from `start` to `end` seconds after its first frame."""

    def __init__(self, inner: FrameSource, start: float, end: float) -> None:
        super().__init__(inner)
        self.start, self.end = start, end

    def change(self, frame: Frame, elapsed: float) -> Frame | None:
        return None if self.start <= elapsed < self.end else frame


class Corrupt(Wrapped):
    """Frames of NaN (a broken readout) from `start` to `end` seconds after the first frame."""

    def __init__(self, inner: FrameSource, start: float, end: float) -> None:
        super().__init__(inner)
        self.start, self.end = start, end

    def change(self, frame: Frame, elapsed: float) -> Frame | None:
        if self.start <= elapsed < self.end:
            return Frame(pixels=np.full_like(frame.pixels, np.nan), seq=frame.seq, t=frame.t)
        return frame


class Unplugged(Wrapped):
    """A live camera that fails (`raises`: every read raises, as an unplugged board) or hangs (`stalls`: reads
    return nothing, as a stalled stream) from `after` seconds after its first frame on."""

    def __init__(self, inner: FrameSource, after: float, how: str) -> None:
        super().__init__(inner)
        self.after, self.how = after, how
        self.failed_at: float | None = None
        self.released = threading.Event()

    def read(self, timeout: float) -> Frame | None:
        if self.failed_at is not None:
            if self.how == "raises":
                raise SourceError("device disappeared")
            self.released.wait(timeout)
            return None
        return super().read(timeout)

    def change(self, frame: Frame, elapsed: float) -> Frame | None:
        if elapsed >= self.after:
            self.failed_at = time.monotonic()
            return None
        return frame

    def close(self) -> None:
        self.released.set()
        super().close()


def first_run(seen: list[Seen]) -> float:
    return next(s.t for s in seen if s.state == SafetyState.RUN)


def test_a_gap_in_one_cameras_frames_stops_exactly_its_cell_within_its_frame_timeout_and_one_frame(
        tmp_path: Path) -> None:
    # a: the left camera alone, b: the right one alone, shared: a zone seen by both (not redundant)
    profile = two_camera_profile(tmp_path, [cell("a", "left"), cell("b", "right"), cell("shared", "left", "right")])
    left = Gap(built(profile, "left"), 6.0, 8.0)
    recorder = Recorder()
    gw = Gateway(profile, sources={"left": left, "right": built(profile, "right")}, publishers=[recorder])
    assert not gw.realtime
    run(gw)
    a, b = recorder.of(0), recorder.of(1)
    for covered in (a, recorder.of(2)):  # the cells the left camera covers
        assert first_run(covered) < left.t0 + 6.0 and first_run(b) < left.t0 + 6.0  # running before the gap
        before_gap = max(t for t in left.delivered if t < left.t0 + 6.0)
        stops = [s for s in covered if s.fault_bits & Fault.NO_FRAME]
        assert stops and all(s.state == SafetyState.STOP for s in stops)
        # virtual time: STOP once the frame timeout passed, on the next frame of any camera (the other's)
        assert before_gap + TIMEOUT_S < stops[0].t <= before_gap + TIMEOUT_S + 1 / FPS + 1e-6
        assert any(s.state == SafetyState.RUN and s.t > left.t0 + 8.0 for s in covered)  # back after the gap
    # (until the first camera's recording ends: then the cells of that camera STOP, CAMERA_LOST)
    running_b = [s for s in b if first_run(b) <= s.t < left.t0 + 11.0]
    assert all(s.state == SafetyState.RUN and not s.fault_bits for s in running_b)  # b never noticed
    # b kept its telegram rate: one telegram per frame of its camera (and none in addition)
    assert len([s for s in b if not s.fault_bits & Fault.SHUTDOWN]) >= gw.cameras[1].stats.frames
    assert gw.snapshot().stats.dropped == 0


def test_corrupt_frames_of_one_camera_stop_exactly_its_cell(tmp_path: Path) -> None:
    profile = two_camera_profile(tmp_path, [cell("a", "left"), cell("b", "right")])
    left = Corrupt(built(profile, "left"), 6.0, 7.0)
    recorder = Recorder()
    gw = Gateway(profile, sources={"left": left, "right": built(profile, "right")}, publishers=[recorder])
    run(gw)
    a, b = recorder.of(0), recorder.of(1)
    during = [s for s in a if left.t0 + 6.0 <= s.t < left.t0 + 7.0]
    assert during and all(s.state == SafetyState.STOP and s.fault_bits for s in during)
    running_b = [s for s in b if first_run(b) <= s.t < left.t0 + 11.0]
    assert running_b and all(s.state == SafetyState.RUN for s in running_b)


@pytest.mark.parametrize("how", ["raises", "stalls"])
def test_a_live_camera_that_fails_stops_exactly_its_cell_and_the_other_keeps_its_rate(
        tmp_path: Path, how: str) -> None:
    profile = two_camera_profile(tmp_path, [cell("a", "left"), cell("b", "right")], speed=1.0)
    left = Unplugged(built(profile, "left"), 2.5, how)
    recorder = Recorder()
    gw = Gateway(profile, sources={"left": left, "right": built(profile, "right")}, publishers=[recorder],
                 max_seconds=4.5)
    assert gw.realtime
    run(gw)
    assert left.failed_at is not None
    a, b = recorder.of(0), recorder.of(1)
    assert first_run(a) < left.failed_at and first_run(b) < left.failed_at
    expected = Fault.CAMERA_LOST if how == "raises" else Fault.NO_FRAME
    after_a = [s for s in a if s.t > left.failed_at]
    assert any(s.fault_bits & expected for s in after_a)
    last_a = [s for s in after_a if not s.fault_bits & Fault.SHUTDOWN][-1]
    assert last_a.state == SafetyState.STOP
    after_b = [s for s in b if s.t > left.failed_at and not s.fault_bits & Fault.SHUTDOWN]
    assert after_b and all(s.state == SafetyState.RUN for s in after_b)
    # the right camera's frames kept coming (about 2 s of them at 8.7 Hz after the fault), each with its telegram
    right = gw.camera_health()[1]
    assert right.name == "right" and right.dropped == 0 and len(after_b) >= 5


def test_a_person_seen_by_only_one_of_two_cameras_trips_the_cell(tmp_path: Path) -> None:
    person = scenario(tmp_path, "walk-in", WALK_IN)
    profile = two_camera_profile(tmp_path, [cell("both", "left", "right"), cell("left-only", "left")],
                                 scenarios={"right": person})
    recorder = Recorder()
    gw = Gateway(profile, publishers=[recorder])  # each camera's source built from its profile section
    assert [c.source.kind for c in gw.cameras] == ["synthetic", "synthetic"]
    run(gw)
    right = gw.cameras[1].source
    assert right.realtime is False
    both, left_only = recorder.of(0), recorder.of(1)
    t0 = min(s.t for s in recorder.seen)  # the start-up STOP, just before the first frames
    # (until t0 + 11 s: at the end of its 12 s scenario the first camera to end STOPs its cells, CAMERA_LOST)
    inside = [s for s in both if t0 + 8.0 <= s.t < t0 + 11.0]
    assert inside and all(s.state == SafetyState.STOP for s in inside)  # the right camera sees the person
    assert any(s.state == SafetyState.RUN for s in both if s.t < t0 + 4.0)  # ... and it was RUN before
    unseen = [s for s in left_only if t0 + 3.0 <= s.t < t0 + 11.0]
    assert unseen and all(s.state == SafetyState.RUN for s in unseen)  # the left camera sees nobody


class Ticking:
    """Virtual-time frames at `fps` from `t0` (a flat scene: the pipeline is not the point here)."""

    kind = "test"
    realtime = False

    def __init__(self, n: int, fps: float, t0: float) -> None:
        self.n, self.fps, self.t0, self.seq = n, fps, t0, 0

    def request_ffc(self) -> bool:
        return False

    def open(self) -> None: ...

    def close(self) -> None: ...

    def read(self, timeout: float) -> Frame | None:
        if self.seq >= self.n:
            raise EndOfStream("ticking")
        self.seq += 1
        time.sleep(0.001 if self.seq % 3 else 0.0)  # the two capture threads do not run in step
        pixels = np.random.default_rng(self.seq).normal(22.0, 0.2, (120, 160)).astype(np.float32)
        return Frame(pixels=pixels, seq=self.seq, t=self.t0 + self.seq / self.fps)


class ClockRecorder(Recorder):
    def __init__(self, gw_ref: list[Gateway]) -> None:
        super().__init__()
        self.gw_ref = gw_ref
        self.clock: list[tuple[int, float]] = []

    def publish(self, telegram: Telegram) -> None:
        super().publish(telegram)
        if self.gw_ref[0].stats.frames:  # (before the first frame the start-up STOP is on the monotonic clock)
            self.clock.append((telegram.cell, self.gw_ref[0].now()))


def test_an_offline_replay_of_two_cameras_runs_in_time_order_without_drops_and_every_cell_ends_in_stop(
        tmp_path: Path) -> None:
    profile = two_camera_profile(tmp_path, [cell("a", "left"), cell("b", "right")])
    ref: list[Gateway] = []
    recorder = ClockRecorder(ref)
    left, right = Ticking(40, 10.0, 100.0), Ticking(30, 7.0, 100.05)
    gw = Gateway(profile, sources={"left": left, "right": right}, publishers=[recorder])
    ref.append(gw)
    run(gw)
    times = [t for _, t in recorder.clock]
    assert times == sorted(times)  # the virtual clock never went back: frames of both cameras in time order
    assert gw.stats.frames == 70 and gw.snapshot().stats.dropped == 0
    health = gw.camera_health()
    assert [(h.name, h.frames, h.dropped) for h in health] == [("left", 40, 0), ("right", 30, 0)]
    # every cell's final telegram is the shutdown STOP, and nothing of that cell came after it
    for index in (0, 1):
        mine = recorder.of(index)
        assert mine[-1].state == SafetyState.STOP and mine[-1].fault_bits & Fault.SHUTDOWN
        assert [s.fault_bits & Fault.SHUTDOWN != 0 for s in mine].count(True) == 1
    snap = gw.snapshot()
    assert snap.telegram is gw.last_telegrams[0] and snap.telegram.cell == 0
    assert [c.health.name for c in snap.cameras] == ["left", "right"]
    assert [c.cells for c in snap.cameras] == [("a",), ("b",)]
    assert snap.cameras[0].frame is gw.pipeline.last_frame and snap.frame is snap.cameras[0].frame
    assert snap.cameras[1].frame.t == 100.05 + 30 / 7.0
    assert [(c.name, c.modbus_unit_id, c.canopen_node_id, c.cameras) for c in snap.cells] == [
        ("a", 1, 0x20, ("left",)), ("b", 2, 0x21, ("right",))]
    assert snap.cells[1].telegram is gw.last_telegrams[1] and snap.cells[1].zone_names == ("robot",)
    again = gw.snapshot()
    assert again.cameras[1].zones is snap.cameras[1].zones  # nothing rebuilt without a change
    assert gw.status()["cells"][1]["name"] == "b"


def test_commands_go_to_their_cell_and_teach_in_to_the_cameras_of_the_cell(tmp_path: Path) -> None:
    profile = two_camera_profile(tmp_path, [cell("a", "left", "right"), cell("b", "right")])
    gw = Gateway(profile, sources={"left": Ticking(1, 10, 0), "right": Ticking(1, 10, 0)}, publishers=[])
    commands = gw.commands
    assert commands.cell_count == 2 and commands.cell(0) is not commands.cell(1)
    commands.cell(1).request_reset("test")
    commands.cell(1).set_external_fault("can", int(Fault.CAN_HEARTBEAT_LOST))
    assert not gw.cell_inboxes[0].take().reset
    cmds = gw.cell_inboxes[1].take()
    assert cmds.reset and cmds.external_faults == Fault.CAN_HEARTBEAT_LOST
    commands.cell(0).request_teach("start", "test")  # the cell pipeline hands it to both cameras of cell a
    assert gw.cell_inboxes[0].take().teach == "start" and gw.camera_inboxes["left"].take().teach is None
    commands.camera("right").request_ffc("test")
    assert gw.camera_inboxes["right"].take().ffc_request and not gw.camera_inboxes["left"].take().ffc_request
    with pytest.raises(ValueError, match="allowed: start, cancel"):
        commands.cell(1).request_teach("bogus", "test")
    cp = gw.cell_pipeline
    assert commands.cell(1).reset_refusal() == cp.reset_refusal(1)
    assert commands.camera("left").teach_refusal() == cp.teach_refusal("left")
    assert commands.cell(1).teach_refusal() == cp.teach_refusal("right")
    with pytest.raises(KeyError):
        commands.camera("middle")
    with pytest.raises(ValueError, match="no camera 'middle'"):
        Gateway(profile, sources={"middle": Ticking(1, 10, 0)}, publishers=[])


def test_live_and_replayed_cameras_are_not_mixed(tmp_path: Path) -> None:
    from gateway.profile import ProfileError

    profile = two_camera_profile(tmp_path, [cell("a", "left"), cell("b", "right")])
    live = built(two_camera_profile(tmp_path, [cell("a", "left"), cell("b", "right")], speed=1.0), "right")
    with pytest.raises(ProfileError, match="left replay on virtual time") as err:
        Gateway(profile, sources={"right": live}, publishers=[])
    assert "right deliver live frames" in str(err.value)


def test_the_two_camera_demo_replayed_on_virtual_time_stops_the_robot_cell_while_one_camera_sees_the_person(
        tmp_path: Path) -> None:
    """profiles/demo-two-cameras.yaml (two floor cameras over the two_camera_walk scene) as fast as possible:
    from 10 s to 16 s the robot's panel hides the person from the left camera; the right one sees them in its
    robot zone, so the robot cell (robot zone OR'ed over both cameras) is STOP on every frame, while the
    loading cell (the left camera alone) runs."""
    from tests.conftest import ROOT

    data = yaml.safe_load((ROOT / "profiles" / "demo-two-cameras.yaml").read_text())
    for camera in data["cameras"]:
        camera["source"]["floor"].update(speed=0, loop=False)
    data.update(modbus={"enabled": False}, canopen={"enabled": False}, web={"enabled": False},
                logging={"event_log": str(tmp_path / "events.jsonl")})
    profile = load_profile(None, data=data)
    sources = {name: Wrapped(built(profile, name)) for name in ("left", "right")}  # (notes the first frame time)
    recorder = Recorder()
    gw = Gateway(profile, sources=sources, publishers=[recorder])
    assert [c.source.inner.kind for c in gw.cameras] == ["floor", "floor"] and not gw.realtime
    run(gw)
    first = min(w.t0 for w in sources.values())  # the scene's time 0 (one virtual clock for both cameras)
    hidden = [s for s in recorder.of(0) if first + 11.0 <= s.t < first + 16.0]
    assert hidden and all(s.state == SafetyState.STOP and not s.fault_bits for s in hidden)
    loading = [s for s in recorder.of(1) if first + 12.0 <= s.t < first + 16.0]
    assert loading and all(s.state == SafetyState.RUN for s in loading)
    assert gw.snapshot().stats.dropped == 0 and [h.frames for h in gw.camera_health()] == [191, 191]


class Absent(Wrapped):
    """A live camera that is not there: every open fails (the gateway keeps looking for it)."""

    def __init__(self, inner: FrameSource) -> None:
        super().__init__(inner)
        self.attempts = 0

    def open(self) -> None:
        self.attempts += 1
        raise SourceError("no PureThermal board with serial 'left' found")


def test_a_camera_absent_at_start_stops_its_cell_and_delays_no_other(tmp_path: Path) -> None:
    profile = two_camera_profile(tmp_path, [cell("a", "left"), cell("b", "right")], speed=1.0)
    left = Absent(built(profile, "left"))
    recorder = Recorder()
    gw = Gateway(profile, sources={"left": left, "right": built(profile, "right")}, publishers=[recorder],
                 max_seconds=3.0)
    run(gw)
    assert left.attempts >= 2  # retried in its own thread
    a, b = recorder.of(0), recorder.of(1)
    assert a and all(s.state == SafetyState.STOP for s in a)
    assert any(s.fault_bits & Fault.CAMERA_LOST for s in a)
    assert not any(s.fault_bits & Fault.CAMERA_LOST for s in b)
    assert any(s.state == SafetyState.RUN for s in b)  # the right camera's cell runs on its own
    assert gw.camera_health()[0].frames == 0 and gw.camera_health()[1].frames > 10
    assert gw.stats.source_errors >= 2 and gw.cameras[0].stats.source_errors == gw.stats.source_errors
