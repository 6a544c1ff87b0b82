"""CellPipeline: several cameras and cells on virtual time (docs/cells.md); one camera is today's Pipeline exactly."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from gateway.cell_pipeline import CellPipeline
from gateway.commands import Commands
from gateway.events import EventLog
from gateway.frame import Frame
from gateway.pipeline import Pipeline
from gateway.profile import load_profile
from gateway.sources import make_source
from gateway.telegram import SafetyState, Telegram

PROFILES = Path(__file__).resolve().parents[1] / "profiles"
STOP, SLOW, RUN = SafetyState.STOP, SafetyState.SLOW, SafetyState.RUN


def demo_frames(n: int) -> list[Frame]:
    profile = load_profile(PROFILES / "demo.yaml", overrides=["source.synthetic.speed=0"])
    source = make_source(profile.source, zones=profile.zones)
    source.open()
    try:
        frames = [source.read(1.0) for _ in range(n)]
    finally:
        source.close()
    assert all(f is not None for f in frames)
    return frames  # type: ignore[return-value]


@pytest.fixture(scope="module")
def frames() -> list[Frame]:
    return demo_frames(160)


def timed(t: Telegram) -> Telegram:
    return dataclasses.replace(t, processing_us=0)


def script(frames: list[Frame]):
    """(kind, frame or None, commands, now): frames, a zone-set switch, a stall of 0.8 s, a reset."""
    for i, f in enumerate(frames):
        cmds = Commands()
        if i == 60:
            cmds = Commands(zone_set=1, zone_set_source="test")
        if i == 100:
            cmds = Commands(reset=True, reset_source="test")
        if 80 <= i < 88:  # a stall: no frames, the watchdog ticks
            yield "tick", None, cmds, f.t
            continue
        yield "frame", f, cmds, f.t
        yield "tick", None, Commands(), f.t + 0.05


def test_a_one_camera_profile_is_todays_pipeline_telegram_for_telegram(frames):
    profile = load_profile(PROFILES / "demo.yaml", overrides=["source.synthetic.speed=0"])
    old_events, new_events = EventLog(), EventLog()
    old = Pipeline(profile, old_events)
    new = CellPipeline(profile, new_events)
    assert new.single and list(new.cameras) == ["camera"] and len(new.plans) == 1
    states = set()
    for kind, frame, cmds, now in script(frames):
        if kind == "frame":
            a = [old.process(frame, cmds, now)]
            b = new.process("camera", frame, [cmds], None, now)
        else:
            t = old.tick(cmds, now)
            a = [t] if t is not None else []
            b = new.tick([cmds], now)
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


def test_the_cell_path_with_one_camera_decides_as_todays_pipeline(frames):
    """general=True: a camera Pipeline, combine() and a cell SafetyLogic give the same telegrams."""
    profile = load_profile(PROFILES / "demo.yaml", overrides=["source.synthetic.speed=0"])
    old = Pipeline(profile)
    new = CellPipeline(profile, general=True)
    assert not new.single
    n = 0
    for kind, frame, cmds, now in script(frames):
        if kind == "frame":
            a = [old.process(frame, cmds, now)]
            b = new.process("camera", frame, [cmds], None, now)
        else:
            t = old.tick(cmds, now)
            a = [t] if t is not None else []
            b = new.tick([cmds], now)
        assert [wire(t) for t in a] == [wire(t) for t in b], (kind, now, a, b)
        n += len(b)
    assert n > 150
