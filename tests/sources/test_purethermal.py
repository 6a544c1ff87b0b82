"""The purethermal source end to end, through the fake kernel, fake libusb and fake sysfs, with real Lepton
3.5 frames (../shared/data/lepton-background, centikelvin) and generated telemetry rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fakes.board import FakeBoard
from fakes.camera import FakeLepton

from gateway.commands import Commands
from gateway.events import EventLog
from gateway.faults import Fault
from gateway.frame import to_celsius
from gateway.lepton.telemetry import FFC_COMPLETE, FFC_IN_PROGRESS
from gateway.pipeline import Pipeline
from gateway.profile import SourceConfig, load_profile
from gateway.sources import SourceError, make_source
from gateway.sources.purethermal import PureThermalConfig, PureThermalSource
from gateway.telegram import SafetyState


@pytest.fixture
def lepton_frames(shared_data):
    return np.load(shared_data / "lepton-background" / "frames.npy")[:12]


def make(board: FakeBoard, events: EventLog | None = None, **config) -> PureThermalSource:
    cfg = PureThermalConfig(**{"reopen_after_s": 2.0, "max_backoff_s": 8.0, **config})
    return PureThermalSource(cfg, v4l2=board.kernel, usb_backend=board.backend, sysfs_root=str(board.sysfs),
                             events=events or EventLog(), clock=board.clock, sleep=board.clock.sleep)


def recovery_steps(events: EventLog) -> list[tuple[str, str | None]]:
    return [(e["step"], e.get("result")) for e in events.recent if e["kind"] == "camera_recovery"]


def read_frames(source: PureThermalSource, n: int, timeout: float = 0.5) -> list:
    out = []
    for _ in range(n):
        out.append(source.read(timeout))
    return out


def test_real_lepton_frames_arrive_in_celsius_with_telemetry(tmp_path, lepton_frames):
    board = FakeBoard(tmp_path, FakeLepton(lepton_frames))
    source = make(board)
    source.open()
    frames = read_frames(source, 12)
    for i, frame in enumerate(frames):
        assert frame.shape == (120, 160) and frame.pixels.dtype == np.float32
        np.testing.assert_array_equal(frame.pixels, to_celsius(lepton_frames[i], "centikelvin"))
        assert frame.seq == i + 1
        assert frame.telemetry.tlinear_enabled and frame.telemetry.tlinear_resolution == 0.01
        assert frame.meta["source_faults"] == 0
    counters = [f.telemetry.frame_counter for f in frames]
    assert counters == sorted(counters) and len(set(counters)) == 12
    assert frames[1].t > frames[0].t
    assert source.faults == Fault.NONE
    assert source.status()["format"] == "160x122" and source.radiometry_checked_by == "camera control"


def test_the_stream_is_opened_once_and_kept_open(tmp_path):
    board = FakeBoard(tmp_path)
    source = make(board)
    source.open()
    read_frames(source, 50)
    assert board.kernel.streamons == 1 and board.kernel.streamoffs == 0
    assert board.kernel.opens == ["/dev/video0"]


def test_without_telemetry_it_streams_160x120(tmp_path, lepton_frames):
    board = FakeBoard(tmp_path, FakeLepton(lepton_frames))
    source = make(board, telemetry=False)
    source.open()
    frame = source.read(0.5)
    assert frame.shape == (120, 160) and frame.telemetry is None
    np.testing.assert_array_equal(frame.pixels, to_celsius(lepton_frames[0], "centikelvin"))


def test_make_source_builds_it_from_the_profile():
    source = make_source(SourceConfig(kind="purethermal"))
    assert isinstance(source, PureThermalSource) and source.kind == "purethermal"
    assert source.fps == pytest.approx(8.7) and source.realtime


def test_ffc_request_shows_in_progress_then_complete(tmp_path):
    board = FakeBoard(tmp_path, FakeLepton(ffc_frames=3))
    events = EventLog()
    source = make(board, events)
    source.open()
    assert not source.read(0.5).ffc_in_progress
    assert source.request_ffc()
    frames = read_frames(source, 5)
    assert [f.ffc_in_progress for f in frames] == [True, True, True, False, False]
    assert [f.telemetry.ffc_state for f in frames] == [FFC_IN_PROGRESS] * 3 + [FFC_COMPLETE] * 2
    assert board.camera.ffc_runs == 1
    assert any(e["kind"] == "camera_ffc" and e["result"] == "started" for e in events.recent)


def test_ffc_imminent_from_telemetry_sets_the_flag(tmp_path):
    board = FakeBoard(tmp_path)
    source = make(board)
    source.open()
    board.camera.ffc_state = 1  # imminent, as the camera announces it before an automatic FFC
    frame = source.read(0.5)
    assert frame.ffc_imminent and not frame.ffc_in_progress


def test_a_frozen_counter_during_ffc_is_not_a_frozen_stream(tmp_path):
    board = FakeBoard(tmp_path, FakeLepton(ffc_frames=4))
    source = make(board)
    source.open()
    source.read(0.5)
    source.request_ffc()
    board.camera.frozen_counter = True
    frames = read_frames(source, 3)
    assert all(f.ffc_in_progress and not f.meta["source_faults"] for f in frames)


def test_a_counter_that_stops_outside_ffc_is_a_frozen_stream(tmp_path):
    board = FakeBoard(tmp_path)
    source = make(board)
    source.open()
    source.read(0.5)
    board.camera.frozen_counter = True
    frame = source.read(0.5)
    assert frame.meta["source_faults"] & Fault.FROZEN_STREAM and "counter" in frame.meta["frozen"]
    assert source.faults & Fault.FROZEN_STREAM
    board.camera.frozen_counter = False
    assert source.read(0.5).meta["source_faults"] == 0 and source.faults == Fault.NONE


def test_frames_with_a_frozen_counter_lead_to_the_ladder(tmp_path):
    board = FakeBoard(tmp_path)
    events = EventLog()
    source = make(board, events)
    source.open()
    source.read(0.5)
    board.camera.frozen_counter = True
    for _ in range(40):  # 8.7 fps for > 2 s
        source.read(0.5)
        if board.kernel.streamons > 1:
            break
    assert ("reopen", None) in recovery_steps(events)


def test_a_badly_seated_lepton_gives_80x60_frames_flagged_invalid(tmp_path):
    small = np.full((3, 60, 80), 29315, dtype=np.uint16)
    board = FakeBoard(tmp_path, FakeLepton(small))
    events = EventLog()
    source = make(board, events)
    source.open()
    frame = source.read(0.5)
    assert frame.shape == (60, 80)  # passed through as it is, so stream health sees the shape too
    assert frame.meta["source_faults"] & Fault.INVALID_FRAME and "badly seated" in frame.meta["invalid"]
    assert frame.telemetry is not None  # 80x63: three telemetry rows
    assert source.faults & Fault.INVALID_FRAME
    assert any(e["kind"] == "camera_stream" and e["format"].endswith("80x63") for e in events.recent)


def test_a_stall_returns_none_then_the_ladder_reopens_and_frames_come_back(tmp_path):
    board = FakeBoard(tmp_path)
    events = EventLog()
    source = make(board, events)
    source.open()
    assert source.read(0.5) is not None
    board.camera.stalled = True
    results = read_frames(source, 4)  # 4 × 0.5 s: just below reopen_after_s
    assert results == [None] * 4 and source.faults == Fault.NONE
    frame = source.read(0.5)  # the reopen is due now; STREAMON restarts the stalled firmware
    assert frame is not None and source.faults == Fault.NONE
    assert recovery_steps(events) == [("reopen", None), ("reopen", "stream restarted"), ("recovered", None)]
    assert board.kernel.streamons == 2 and board.kernel.streamoffs == 1
    assert source.status()["recoveries"] == 1


def test_while_recovering_the_source_reports_no_frame(tmp_path):
    board = FakeBoard(tmp_path)
    board.camera.stream_restart_clears_stall = False
    source = make(board)
    source.open()
    board.camera.stalled = True
    read_frames(source, 6)
    assert source.faults & Fault.NO_FRAME and source.status()["state"] == "recovering"


def test_a_stall_that_survives_reopen_is_fixed_by_usb_reset_and_re_enumeration(tmp_path):
    board = FakeBoard(tmp_path)
    board.camera.stream_restart_clears_stall = False

    def reenumerate(dev):  # the reset re-enumerates the board onto another port, another /dev/video index
        board.reenumerate(ports=(3,), capture=4)
        board.camera.stalled = False
    board.usb_device.on_reset = reenumerate
    events = EventLog()
    source = make(board, events)
    source.open()
    source.read(0.5)
    board.camera.stalled = True
    frame = None
    for _ in range(40):
        frame = source.read(0.5)
        if frame is not None:
            break
    assert frame is not None
    assert recovery_steps(events) == [("reopen", None), ("reopen", "stream restarted"), ("usb_reset", None),
                                      ("usb_reset", "stream restarted"), ("recovered", None)]
    assert board.usb_device.resets == 1
    assert source.node == "/dev/video4" and source.board.bus_path == "1-3"
    assert source.status()["state"] == "streaming"


def test_an_unplugged_camera_that_comes_back_elsewhere_is_rediscovered(tmp_path):
    board = FakeBoard(tmp_path)
    events = EventLog()
    source = make(board, events)
    source.open()
    source.read(0.5)
    board.unplug()
    assert source.read(0.5) is None  # DQBUF: ENODEV
    assert any(e["kind"] == "camera_error" and e["gone"] for e in events.recent)
    for _ in range(10):
        assert source.read(0.5) is None
    board.reenumerate(ports=(2, 4), capture=8)
    frame = None
    for _ in range(60):
        frame = source.read(0.5)
        if frame is not None:
            break
    assert frame is not None and source.node == "/dev/video8"
    assert ("rediscover", "stream restarted") in recovery_steps(events)


def test_a_camera_that_never_comes_back_is_lost(tmp_path):
    board = FakeBoard(tmp_path)
    events = EventLog()
    source = make(board, events)
    source.open()
    source.read(0.5)
    board.unplug()
    with pytest.raises(SourceError, match="camera lost"):
        for _ in range(400):
            assert source.read(0.5) is None
    assert source.lost and source.faults & Fault.CAMERA_LOST
    steps = [s for s, result in recovery_steps(events) if result is None]
    assert steps == ["reopen", "usb_reset", "rediscover", "rediscover", "rediscover", "lost"]
    waits = [e["waited_s"] for e in events.recent if e["kind"] == "camera_recovery" and "waited_s" in e]
    assert waits == sorted(waits) and max(waits) <= 8.0 + 0.5  # back-off doubles, capped at max_backoff_s
    with pytest.raises(SourceError, match="camera lost"):
        source.read(0.5)


def test_a_lost_camera_plugged_back_minutes_later_is_found_again(tmp_path):
    board = FakeBoard(tmp_path)
    events = EventLog()
    source = make(board, events)
    source.open()
    source.read(0.5)
    board.unplug()
    with pytest.raises(SourceError, match="camera lost"):
        for _ in range(400):
            source.read(0.5)
    board.clock.sleep(300.0)  # five minutes later: still lost, a rediscovery every max_backoff_s fails
    with pytest.raises(SourceError, match="camera lost"):
        source.read(0.5)
    board.reenumerate(ports=(1, 3), capture=2)
    board.clock.sleep(8.0)
    assert source.read(0.5) is not None  # the due rediscovery finds it and the stream runs again
    assert not source.lost and source.faults == Fault.NONE and source.node == "/dev/video2"
    assert recovery_steps(events)[-2:] == [("rediscover", "stream restarted"), ("recovered", None)]


def test_radiometry_off_is_refused_at_open_with_a_clear_error(tmp_path):
    board = FakeBoard(tmp_path, FakeLepton(tlinear=False))
    with pytest.raises(SourceError, match="TLinear is off"):
        make(board).open()
    board = FakeBoard(tmp_path / "b", FakeLepton(resolution_code=0))
    with pytest.raises(SourceError, match="resolution is 0.1"):
        make(board).open()
    board = FakeBoard(tmp_path / "c", FakeLepton(agc=1))
    with pytest.raises(SourceError, match="AGC is on"):
        make(board).open()


def test_without_camera_control_radiometry_is_checked_on_telemetry(tmp_path):
    camera = FakeLepton()
    camera.xu.clear()  # a firmware without the extension units
    board = FakeBoard(tmp_path, camera)
    events = EventLog()
    source = make(board, events)
    source.open()
    assert source.radiometry_checked_by == "telemetry"
    assert source.read(0.5).meta["source_faults"] == 0
    camera.tlinear_telemetry = False
    frame = source.read(0.5)
    assert frame.meta["source_faults"] & Fault.INVALID_FRAME and "TLinear" in frame.meta["invalid"]


def test_without_control_or_telemetry_the_source_refuses_to_start(tmp_path):
    camera = FakeLepton()
    camera.xu.clear()
    with pytest.raises(SourceError, match="cannot verify radiometry"):
        make(FakeBoard(tmp_path, camera), telemetry=False).open()


def test_manual_ffc_mode_is_set_at_open(tmp_path):
    board = FakeBoard(tmp_path)
    make(board, ffc_mode="manual").open()
    assert board.camera.ffc_mode == 0
    make(FakeBoard(tmp_path / "b"), ffc_mode="auto").open()


def test_overheat_in_telemetry_is_a_fault(tmp_path, monkeypatch):
    board = FakeBoard(tmp_path)
    source = make(board)
    source.open()
    import fakes.camera as cam_module

    real = cam_module.encode_telemetry
    monkeypatch.setattr(cam_module, "encode_telemetry", lambda **kw: real(**kw, overheat=True))
    frame = source.read(0.5)
    assert frame.telemetry.overheat and source.faults & Fault.CAMERA_OVERHEAT


def test_a_named_serial_that_is_absent_fails_open_clearly(tmp_path):
    with pytest.raises(SourceError, match="no PureThermal board with serial 'NOPE'"):
        make(FakeBoard(tmp_path), serial="NOPE").open()


def test_a_forced_device_node_skips_discovery(tmp_path):
    board = FakeBoard(tmp_path, capture=3)
    source = make(board, device="/dev/video3")
    source.open()
    assert source.read(0.5) is not None and source.board is None


def test_the_lepton_identity_is_logged_once_at_open(tmp_path):
    events = EventLog()
    make(FakeBoard(tmp_path, FakeLepton(serial=77)), events).open()
    [info] = [e for e in events.recent if e["kind"] == "camera_info"]
    assert (info["lepton_serial"], info["part_number"], info["software_version"]) == \
        (77, "500-0771-01", "gpp 3.3.26 dsp 3.3.26")


def test_firmware_1_3_0_is_warned_about_in_the_event_log(tmp_path):
    events = EventLog()
    make(FakeBoard(tmp_path), events).open()
    assert any(e["kind"] == "camera_firmware_warning" for e in events.recent)
    events = EventLog()
    make(FakeBoard(tmp_path / "b", firmware="1.4.0"), events).open()
    assert not any(e["kind"] == "camera_firmware_warning" for e in events.recent)


def test_without_telemetry_our_own_ffc_request_marks_the_blind_time(tmp_path):
    board = FakeBoard(tmp_path)
    source = make(board, telemetry=False, reopen_after_s=10.0)
    source.open()
    assert source.request_ffc()
    assert source.read(0.5).ffc_in_progress
    board.clock.sleep(3.5)
    assert not source.read(0.5).ffc_in_progress


def test_ffc_request_without_a_stream_is_refused_not_raised(tmp_path):
    events = EventLog()
    source = make(FakeBoard(tmp_path), events)
    assert source.request_ffc() is False
    assert events.recent[-1]["result"] == "refused"


# --- into the safety core: the source's frames through the real pipeline with the purethermal profile ---

def pipeline_for(source: PureThermalSource) -> Pipeline:
    profile = load_profile(Path(__file__).resolve().parents[2] / "profiles" / "purethermal.yaml")
    return Pipeline(profile, EventLog(), request_ffc=source.request_ffc)


def test_80x60_frames_from_the_camera_stop_the_machine(tmp_path):
    board = FakeBoard(tmp_path, FakeLepton(np.full((3, 60, 80), 29315, dtype=np.uint16)))
    source = make(board)
    source.open()
    pipeline = pipeline_for(source)
    for _ in range(3):
        frame = source.read(0.5)
        telegram = pipeline.process(frame, None, board.clock())
        assert telegram.state == SafetyState.STOP and telegram.fault_bits & Fault.INVALID_FRAME


def test_a_plc_ffc_request_reaches_the_camera_and_its_blind_time_is_a_stop(tmp_path, lepton_frames):
    board = FakeBoard(tmp_path, FakeLepton(lepton_frames, ffc_frames=3))
    source = make(board)
    source.open()
    pipeline = pipeline_for(source)
    pipeline.process(source.read(0.5), Commands(ffc_request=True), board.clock())
    assert board.camera.ffc_runs == 1
    telegram = pipeline.process(source.read(0.5), None, board.clock())
    assert telegram.state == SafetyState.STOP and telegram.fault_bits & Fault.FFC_BLIND


def test_frame_time_is_the_drivers_capture_stamp_when_it_is_in_our_clock(tmp_path):
    import time

    class MonotonicClock:  # the kernel's CLOCK_MONOTONIC, without waiting in poll
        def __call__(self) -> float:
            return time.monotonic()

        def sleep(self, seconds: float) -> None:
            pass

    board = FakeBoard(tmp_path)
    board.kernel.clock = MonotonicClock()
    board.kernel.stamp_monotonic, board.kernel.stamp_delay_s = True, 0.3
    source = PureThermalSource(PureThermalConfig(), v4l2=board.kernel, usb_backend=board.backend,
                               sysfs_root=str(board.sysfs))
    source.open()
    frame = source.read(0.5)
    assert time.monotonic() - frame.t >= 0.3  # the age includes the time the frame spent in the driver


def test_a_flapping_stream_is_reopened_ever_less_often(tmp_path):
    board = FakeBoard(tmp_path)
    board.camera.stall_after = 2  # each restart gives two frames, then the stream hangs again
    events = EventLog()
    source = make(board, events, reopen_after_s=2.0, max_backoff_s=30.0)
    source.open()
    start = board.clock()
    while board.clock() - start < 120.0:
        source.read(0.5)
    waits = [e["waited_s"] for e in events.recent if e["kind"] == "camera_recovery" and e["step"] == "reopen"
             and "waited_s" in e]
    assert waits[:5] == pytest.approx([2.0, 4.0, 8.0, 16.0, 30.0], abs=0.15)
    assert board.kernel.streamons <= 8  # a fixed 2 s retry would have restarted the stream about 50 times
