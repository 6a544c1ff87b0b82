"""Runtime: the slot of one, the watchdog, source failures, publishers, and `run --replay` as a process."""

from __future__ import annotations

import asyncio
import dataclasses
import json
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from gateway.events import read_events
from gateway.faults import Fault
from gateway.frame import Frame
from gateway.profile import Profile, load_profile
from gateway.publisher import PublisherContext
from gateway.runtime import FrameSlot, Gateway
from gateway.sources import EndOfStream, SourceError
from gateway.telegram import SafetyState
from gateway.view import BlobView, PublisherStats
from tests.conftest import ROOT, free_port


def _frame(seq: int) -> Frame:
    return Frame(pixels=np.full((12, 16), 22.0, np.float32), seq=seq, t=time.monotonic())


def test_slot_keeps_the_newest_frame_and_counts_drops() -> None:
    slot = FrameSlot()
    for i in range(3):
        slot.put(_frame(i))
    frame, error = slot.take()
    assert frame.seq == 2 and error is None and slot.dropped == 2
    assert slot.take() == (None, None)


class HangingSource:
    """A camera that delivers a few frames and then hangs in read(), as a stalled UVC stream does."""

    kind = "test"
    fps = 20.0
    realtime = True

    def request_ffc(self) -> bool:
        return False

    def __init__(self, frames: int, fail: bool = False) -> None:
        self.frames, self.fail, self.seq = frames, fail, 0
        self.released = threading.Event()

    def open(self) -> None: ...

    def read(self, timeout: float) -> Frame | None:
        if self.seq >= self.frames:
            if self.fail:
                raise SourceError("device disappeared")
            self.released.wait(timeout)
            return None
        self.seq += 1
        time.sleep(1 / self.fps)
        pixels = np.full((12, 16), 22.0, np.float32) + np.random.default_rng(self.seq).normal(0, 0.05, (12, 16))
        return Frame(pixels=pixels.astype(np.float32), seq=self.seq, t=time.monotonic())

    def close(self) -> None:
        self.released.set()


@dataclass(frozen=True, slots=True)
class CollectStats(PublisherStats):
    """How many telegrams the collector kept."""

    n: int = 0


class Collect:
    """A publisher that keeps every telegram."""

    name = "collect"

    def __init__(self, fail: bool = False) -> None:
        self.telegrams = []
        self.fail = fail
        self.profiles: list[Profile] = []

    @classmethod
    def from_context(cls, context: PublisherContext) -> Collect:
        return cls()

    async def start(self) -> None: ...

    async def stop(self) -> None: ...

    def stats(self) -> CollectStats:
        return CollectStats(n=len(self.telegrams))

    def linger_s(self) -> float:
        return 0.0

    def apply_profile(self, profile: Profile) -> None:
        self.profiles.append(profile)

    def publish(self, telegram) -> None:
        if self.fail:
            raise RuntimeError("broken publisher")
        self.telegrams.append(telegram)


def _profile(tmp_path: Path, *extra: str):
    return load_profile(None, overrides=[f"logging.event_log={tmp_path / 'events.jsonl'}", "web.enabled=false",
                                         "modbus.enabled=false", "safety.frame_timeout_s=0.3", *extra])


def test_watchdog_publishes_stop_when_the_source_hangs(tmp_path: Path) -> None:
    collect = Collect()
    gw = Gateway(_profile(tmp_path), source=HangingSource(frames=10), publishers=[Collect(fail=True), collect],
                 max_seconds=2.0)
    assert asyncio.run(gw.run()) == 0
    faults = [t for t in collect.telegrams if t.fault_bits & Fault.NO_FRAME]
    assert faults and all(t.state == SafetyState.STOP for t in faults)
    assert collect.telegrams[0].state == SafetyState.STOP  # start-up is STOP, before the first frame
    counters = [t.counter for t in collect.telegrams]
    assert counters == sorted(counters) and counters[0] >= 1  # the broken publisher did not stop the others
    assert collect.telegrams[-1].fault_bits & Fault.SHUTDOWN


def test_a_failing_source_is_a_fault_not_a_crash(tmp_path: Path) -> None:
    collect = Collect()
    gw = Gateway(_profile(tmp_path), source=HangingSource(frames=5, fail=True), publishers=[collect],
                 max_seconds=1.5)
    assert asyncio.run(gw.run()) == 0
    assert any(t.fault_bits & Fault.CAMERA_LOST and t.state == SafetyState.STOP for t in collect.telegrams)
    assert gw.stats.source_errors >= 1


def test_event_log_records_start_and_shutdown(tmp_path: Path) -> None:
    gw = Gateway(_profile(tmp_path), source=VirtualSource(3), publishers=[Collect()])
    asyncio.run(gw.run())
    kinds = [e["kind"] for e in read_events(tmp_path / "events.jsonl")]
    for kind in ("startup", "profile_loaded", "end_of_stream", "shutdown"):
        assert kind in kinds


def test_run_replays_a_whole_recording_as_fast_as_possible(shared_data: Path, tmp_path: Path) -> None:
    res = subprocess.run(
        [sys.executable, "-m", "gateway", "run", "--replay", str(shared_data / "mlx90641-den"), "--speed", "0",
         "--profile", str(ROOT / "profiles" / "demo.yaml"), f"--set=modbus.port={free_port()}",
         "--set=web.enabled=false", f"--set=logging.event_log={tmp_path / 'e.jsonl'}",
         # the demo's zones are drawn for 160x120; this recording is 16x12
         "--set=zones=[{name: cell, role: protective, rect: [0, 0, 16, 12]}]", "--set=zone_sets=[]",
         "--set=fences=[]", "--set=masks=[]"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "end of recording" in res.stderr
    assert "stopped after 4404 frames (0 dropped)" in res.stderr


class LateCamera(HangingSource):
    """A camera that is not there at start-up and plugs in after a few attempts."""

    def __init__(self) -> None:
        super().__init__(frames=1000)
        self.attempts = 0

    def open(self) -> None:
        self.attempts += 1
        if self.attempts < 3:
            raise SourceError("no PureThermal board found")


def test_absent_camera_at_start_is_stop_and_the_gateway_waits_for_it(tmp_path: Path) -> None:
    collect = Collect()
    camera = LateCamera()
    gw = Gateway(_profile(tmp_path), source=camera, publishers=[collect], max_seconds=3.0)
    assert asyncio.run(gw.run()) == 0
    assert camera.attempts == 3 and gw.stats.frames > 0
    lost = [t for t in collect.telegrams if t.fault_bits & Fault.CAMERA_LOST]
    assert lost and all(t.state == SafetyState.STOP for t in lost)
    assert '"source_opened"' in (tmp_path / "events.jsonl").read_text()


def test_a_port_in_use_is_a_clear_error(tmp_path: Path) -> None:
    import socket
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = subprocess.run([sys.executable, "-m", "gateway", "run", "--profile", str(ROOT / "profiles" / "demo.yaml"),
                              f"--set=modbus.port={port}", "--set=web.enabled=false",
                              f"--set=logging.event_log={tmp_path / 'e.jsonl'}", "--seconds", "5"],
                             cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert res.returncode == 1
    assert f"modbus.port: cannot listen on 127.0.0.1:{port}" in res.stderr
    assert "Traceback" not in res.stderr


class Lingering(Collect):
    """A publisher that asks for a linger and notes what it was given between the final STOP and stop()."""

    def __init__(self, linger: float) -> None:
        super().__init__()
        self.linger = linger
        self.stop_t: float | None = None
        self.final_t: float | None = None

    def linger_s(self) -> float:
        return self.linger

    def publish(self, telegram) -> None:
        super().publish(telegram)
        if telegram.fault_bits & Fault.SHUTDOWN:
            self.final_t = time.monotonic()

    async def stop(self) -> None:
        self.stop_t = time.monotonic()


def test_the_final_stop_is_served_for_the_grace_and_nothing_is_published_after_it(tmp_path: Path) -> None:
    slow = Lingering(0.6)
    gw = Gateway(_profile(tmp_path, "safety.shutdown_grace_s=0.2"), source=HangingSource(frames=1000),
                 publishers=[Collect(), slow], max_seconds=1.0)
    assert gw.shutdown_grace_s() == 0.6  # the longest linger wins over safety.shutdown_grace_s
    assert asyncio.run(gw.run()) == 0
    assert slow.final_t is not None and slow.stop_t is not None
    assert slow.stop_t - slow.final_t >= 0.6  # served that long before any publisher stopped
    final = [i for i, t in enumerate(slow.telegrams) if t.fault_bits & Fault.SHUTDOWN]
    assert final == [len(slow.telegrams) - 1]  # the shutdown STOP is the last telegram, nothing after it
    assert slow.telegrams[-1].state == SafetyState.STOP


def test_the_grace_is_the_profiles_without_lingering_publishers_and_is_capped(tmp_path: Path) -> None:
    from gateway.runtime import MAX_SHUTDOWN_GRACE_S

    gw = Gateway(_profile(tmp_path, "safety.shutdown_grace_s=0.4"), source=HangingSource(frames=1),
                 publishers=[Collect()])
    assert gw.shutdown_grace_s() == 0.4
    gw = Gateway(_profile(tmp_path), source=HangingSource(frames=1), publishers=[Lingering(60.0)])
    assert gw.shutdown_grace_s() == MAX_SHUTDOWN_GRACE_S


class StaleCamera(HangingSource):
    """Delivers frames captured long ago (a capture path that lags behind)."""

    def read(self, timeout: float):
        frame = super().read(timeout)
        if frame is not None:
            frame.t = time.monotonic() - 5.0
        return frame


def test_a_telegram_published_after_frame_timeout_from_its_capture_is_late(tmp_path: Path) -> None:
    gw = Gateway(_profile(tmp_path), source=StaleCamera(frames=5), publishers=[Collect()], max_seconds=1.0)
    asyncio.run(gw.run())
    assert gw.stats.frames >= 1 and gw.stats.late_telegrams >= gw.stats.frames


class VirtualSource:
    """A recording replayed as fast as possible: `n` frames on virtual time, then the end of the stream."""

    kind = "test"
    fps = 10.0
    realtime = False

    def request_ffc(self) -> bool:
        return False

    def __init__(self, n: int, shape: tuple[int, int] = (120, 160)) -> None:
        self.n, self.shape, self.seq = n, shape, 0

    def open(self) -> None: ...

    def read(self, timeout: float) -> Frame | None:
        if self.seq >= self.n:
            raise EndOfStream("virtual")
        self.seq += 1
        pixels = np.full(self.shape, 22.0, np.float32) + np.random.default_rng(self.seq).normal(0, 0.05, self.shape)
        return Frame(pixels=pixels.astype(np.float32), seq=self.seq, t=100.0 + self.seq / self.fps)

    def close(self) -> None: ...


class Probe(Collect):
    """A publisher registered in the table for one test: keeps the contexts it was built with."""

    name = "probe"
    contexts: list[PublisherContext] = []

    @classmethod
    def from_context(cls, context: PublisherContext) -> Probe:
        cls.contexts.append(context)
        return cls()


def test_publishers_are_built_from_the_table_with_a_context_and_enable_overrides_the_profile(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import gateway.publisher

    monkeypatch.setattr(gateway.publisher, "PUBLISHERS", {
        "probe": gateway.publisher.PublisherEntry(f"{__name__}:Probe", lambda p: False)})
    monkeypatch.setattr(Probe, "contexts", [])
    profile = _profile(tmp_path)
    assert Gateway(profile, source=VirtualSource(1)).publishers == []  # the profile does not enable it
    gw = Gateway(profile, source=VirtualSource(1), enable={"probe": True})
    assert [p.name for p in gw.publishers] == ["probe"] and len(Probe.contexts) == 1
    context = Probe.contexts[0]
    assert context.view is gw and context.commands is gw.commands and context.events is gw.events
    assert context.profile is profile


CELL = ("zones=[{name: robot, role: protective, rect: [95, 35, 145, 95]}]", "zone_sets=[]", "fences=[]")


def test_the_snapshot_shows_the_last_frame_without_copying_it_and_the_loop_figures(tmp_path: Path) -> None:
    collect = Collect()
    gw = Gateway(_profile(tmp_path, *CELL),
                 source=VirtualSource(12), publishers=[collect], profile_path="/nowhere/profile.yaml")
    before = gw.snapshot()
    assert before.telegram is None and before.frame is None and before.stats.frames == 0
    assert asyncio.run(gw.run()) == 0
    snap = gw.snapshot()
    assert snap.frame is gw.pipeline.last_frame and snap.frame.seq == 12  # the frame itself, not a copy
    assert snap.telegram is collect.telegrams[-1] and snap.telegram.fault_bits & Fault.SHUTDOWN
    assert snap.now == snap.frame.t  # virtual time: the frames are the clock
    assert snap.stats.frames == 12 and snap.stats.captured == 12 and snap.stats.dropped == 0
    assert snap.stats.telegrams == len(collect.telegrams) and snap.stats.processing_p99_us > 0
    assert snap.identity.crc32 == gw.profile.crc32() and snap.identity.path == "/nowhere/profile.yaml"
    assert snap.identity.teach_crc == 0 and snap.identity.teach_sha256 is None
    assert snap.shape == (120, 160) and snap.active_zone_set == 0
    assert [(z.index, z.name, z.role) for z in snap.zones] == [(0, "robot", "protective")]
    assert snap.zones[0].points == ((95.0, 35.0), (145.0, 35.0), (145.0, 95.0), (95.0, 95.0))
    assert snap.blobs == () and not snap.teach.running and snap.teach.info["mode"]
    assert snap.publishers == {"collect": CollectStats(n=len(collect.telegrams))}
    again = gw.snapshot()
    assert again.zones is snap.zones and again.blobs is snap.blobs  # nothing rebuilt without a change
    with pytest.raises(dataclasses.FrozenInstanceError):
        snap.stats.frames = 0  # type: ignore[misc]


def test_status_is_the_snapshot_as_plain_data(tmp_path: Path) -> None:
    gw = Gateway(_profile(tmp_path, *CELL), source=VirtualSource(3), publishers=[Collect()])
    asyncio.run(gw.run())
    status = gw.status()
    assert status["frames"] == 3 and status["dropped"] == 0 and status["telegram"]["state"] == "STOP"
    assert "shutdown" in status["telegram"]["faults"]  # (and camera_tampered: the frames are a flat 22 °C)
    assert status["telegram"]["counter"] == gw.last_telegram.counter
    assert status["profile"] == {"name": gw.profile.name, "crc32": f"{gw.profile.crc32():#010x}"}
    assert status["publishers"] == {"collect": {"n": status["telegrams"]}}
    json.dumps(status)  # /status serves it as it is


def test_the_blobs_of_the_last_detection_are_in_the_snapshot(tmp_path: Path) -> None:
    from gateway.detection import Blob, Detection

    gw = Gateway(_profile(tmp_path), source=VirtualSource(1), publishers=[])
    blob = Blob(label=1, area=40, centroid=(30.25, 40.5), bbox=(25, 35, 36, 47), peak_c=33.4, mean_c=31.0,
                people=2, track_id=7)
    gw.pipeline.last_detection = Detection(present=True, mask=np.zeros((120, 160), bool), blobs=(blob,))
    assert gw.snapshot().blobs == (BlobView(track_id=7, x=30.25, y=40.5, bbox=(25, 35, 36, 47), peak_c=33.4,
                                            people=2),)


def test_commands_apply_a_profile_everywhere_and_answer_refusals_from_the_pipeline(tmp_path: Path) -> None:
    collect = Collect()
    profile = _profile(tmp_path, *CELL)
    gw = Gateway(profile, source=VirtualSource(1), publishers=[collect])
    new = _profile(tmp_path, *CELL, "safety.frame_timeout_s=0.4")
    gw.commands.apply_profile(new, "test")
    assert gw.profile is new and collect.profiles == [new] and gw.pipeline.profile is new
    assert gw.snapshot().identity.crc32 == new.crc32() != profile.crc32()
    assert gw.commands.reset_refusal() == gw.pipeline.reset_refusal()
    assert gw.commands.teach_refusal() == gw.pipeline.teach_refusal()
    gw.commands.request_reset("test")
    assert gw.inbox.take().reset


def test_the_runtime_knows_no_publisher_by_name() -> None:
    import ast

    import gateway.runtime
    from gateway.publisher import PUBLISHERS

    tree = ast.parse(Path(gateway.runtime.__file__).read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not [m for m in imported if m.startswith(("gateway.fieldbus", "gateway.web", "gateway.cli"))]
    names = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    assert not names & set(PUBLISHERS)
