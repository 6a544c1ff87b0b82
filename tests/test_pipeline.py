"""The pipeline frame by frame with injected time: frames in, telegrams out, every fault path through it.

`HotSpots` is a tiny detector written here (pixels above 30 °C are a person); it stands in for the real
detectors so the zones and the safety logic, which are under test, see exactly what the frame shows. One
test also runs real recordings through the real `presence` detector.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from gateway.commands import Commands
from gateway.detection import DETECTORS, Blob, Detection, DetectorEntry
from gateway.events import EventLog
from gateway.faults import Fault
from gateway.frame import Frame
from gateway.pipeline import Pipeline
from gateway.profile import load_profile, profile_from_dict
from gateway.recording import load_recording
from gateway.telegram import Flag, SafetyState

STOP, SLOW, RUN = SafetyState.STOP, SafetyState.SLOW, SafetyState.RUN
H, W = 60, 80
PERIOD = 0.1


class HotSpots:
    """Test detector: pixels above 30 °C, connected components as blobs, every blob tracked as id 1."""

    name = "hotspots"

    def __init__(self, warmup: int = 0, fail_on: set[int] | None = None) -> None:
        self.warmup = warmup
        self.fail_on = fail_on or set()
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def detect(self, frame: Frame) -> Detection:
        self.calls += 1
        if frame.seq in self.fail_on:
            raise RuntimeError(f"boom on frame {frame.seq}")
        mask = frame.pixels > 30.0
        labels, n = ndimage.label(mask)
        blobs = []
        for i in range(1, n + 1):
            ys, xs = np.nonzero(labels == i)
            px = frame.pixels[ys, xs]
            blobs.append(Blob(label=i, area=int(xs.size), centroid=(float(xs.mean() + 0.5), float(ys.mean() + 0.5)),
                              bbox=(int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1),
                              peak_c=float(px.max()), mean_c=float(px.mean()), track_id=i))
        return Detection(present=bool(blobs), mask=mask, blobs=tuple(blobs), labels=labels.astype(np.int32),
                         people=len(blobs), ready=self.calls > self.warmup)


def cell_profile(**safety):
    safety = {"restart": "auto", "clear_time_s": 0.5, "fault_clear_s": 0.3, "frame_timeout_s": 0.5, **safety}
    return profile_from_dict({
        "name": "test-cell",
        "zones": [
            {"name": "robot", "role": "protective", "rect": [50, 10, 80, 50]},
            {"name": "approach", "role": "warning", "rect": [35, 0, 80, 60]},
            {"name": "bench", "role": "monitor", "rect": [0, 0, 20, 60]},
        ],
        "zone_sets": [{"name": "quadrants", "preset": "quadrants"}],
        "fences": [{"name": "door", "line": [[30, 0], [30, 60]]}],
        "safety": safety,
    })


def scene(seq: int, person: tuple[int, int] | None = None) -> np.ndarray:
    rng = np.random.default_rng(seq)
    px = (21.0 + rng.normal(0, 0.3, (H, W))).astype(np.float32)
    if person is not None:
        x, y = person
        px[max(0, y - 4):y + 4, max(0, x - 3):x + 3] = 34.0
    return px


class Rig:
    """A pipeline fed at 10 Hz; `now` equals the capture time unless a test delays it."""

    def __init__(self, profile=None, detector=None, **kw):
        self.events = EventLog(None)
        self.detector = detector or HotSpots()
        self.ffc_requests = 0
        self.pipe = Pipeline(profile or cell_profile(), self.events, detector=self.detector,
                             request_ffc=self._ffc, **kw)
        self.seq = 0
        self.now = 0.0

    def _ffc(self) -> None:
        self.ffc_requests += 1

    def frame(self, person=None, pixels=None, commands=None, delay=0.0, **frame_kw):
        self.seq += 1
        self.now = round(self.now + PERIOD, 6)
        px = scene(self.seq, person) if pixels is None else pixels
        f = Frame(pixels=px, seq=self.seq, t=self.now - delay, **frame_kw)
        return self.pipe.process(f, commands or Commands(), self.now)

    def frames(self, n, person=None, **kw):
        t = None
        for _ in range(n):
            t = self.frame(person, **kw)
        return t

    def kinds(self):
        return [e["kind"] for e in self.events.recent]

    def last(self, kind):
        return [e for e in self.events.recent if e["kind"] == kind][-1]


def test_a_clear_cell_runs_after_the_clear_time_and_a_person_in_the_protective_zone_stops_it():
    rig = Rig()
    assert rig.frames(4).state == STOP
    assert rig.frames(3).state == RUN
    t = rig.frame(person=(65, 30))
    assert t.state == STOP
    assert t.zone_clear_bits == 0b100  # robot and approach occupied, bench clear
    assert t.zone_people[:3] == (1, 1, 0) and t.people == 1
    entries = [e for e in rig.events.recent if e["kind"] == "zone_entry"]
    assert [e["zone"] for e in entries] == ["robot", "approach"]
    assert entries[0]["position"] == [65.0, 30.0] and entries[0]["role"] == "protective"


def test_a_person_in_the_warning_zone_slows_and_one_on_the_bench_changes_nothing():
    rig = Rig()
    rig.frames(7)
    assert rig.frame(person=(40, 30)).state == SLOW
    rig.frames(6)
    assert rig.frame(person=(10, 30)).state == RUN
    assert rig.last("zone_exit")["zone"] == "approach"
    assert rig.last("zone_exit")["position"] == [40.0, 30.0]


def test_the_telegram_carries_frame_age_processing_time_and_the_profile_crc():
    rig = Rig()
    t = rig.frame(delay=0.123)
    assert t.frame_age_ms == 123
    assert 0 < t.processing_us <= 0xFFFF
    assert t.profile_crc == cell_profile().crc32()
    assert rig.pipe.last_telegram is t


def test_a_frame_that_arrives_later_than_the_timeout_is_no_fresh_frame():
    rig = Rig()
    t = rig.frame(delay=0.8)
    assert t.fault_bits & Fault.NO_FRAME


def test_warming_up_detector_keeps_stop_with_the_flag():
    rig = Rig(detector=HotSpots(warmup=5))
    t = rig.frames(5)
    assert t.state == STOP and t.flags & Flag.WARMING_UP
    assert not rig.frame().flags & Flag.WARMING_UP


def test_tick_is_quiet_while_frames_are_fresh_and_stops_when_they_stop():
    rig = Rig()
    rig.frames(8)
    assert rig.pipe.tick(Commands(), rig.now + 0.4) is None
    t = rig.pipe.tick(Commands(), rig.now + 0.6)
    assert t.state == STOP and t.fault_bits == Fault.NO_FRAME and t.zone_clear_bits == 0
    assert "since the last frame" in rig.last("fault_raised")["message"]


def test_before_the_first_frame_every_tick_is_a_stop_and_no_frame_after_the_timeout():
    rig = Rig()
    first = rig.pipe.tick(Commands(), 10.0)
    assert first.state == STOP and first.fault_bits == 0 and first.counter == 1
    later = rig.pipe.tick(Commands(), 10.6)
    assert later.fault_bits == Fault.NO_FRAME and later.counter == 2


def test_commands_seen_by_a_quiet_tick_are_kept_for_the_next_frame():
    rig = Rig(cell_profile(restart="manual"))
    t = rig.frames(8)
    assert t.flags & Flag.WAITING_FOR_RESET
    assert rig.pipe.tick(Commands(reset=True, reset_source="plc"), rig.now + 0.05) is None
    assert rig.frame().state == RUN
    assert rig.last("reset_accepted")["source"] == "plc"


def test_an_invalid_frame_is_a_fault_and_never_reaches_the_detector():
    rig = Rig()
    rig.frames(8)
    calls = rig.detector.calls
    bad = scene(99)
    bad[5, 5] = np.nan
    t = rig.frame(pixels=bad)
    assert t.state == STOP and t.fault_bits == Fault.INVALID_FRAME
    t = rig.frame(pixels=scene(100)[:30])
    assert t.fault_bits == Fault.INVALID_FRAME
    assert rig.detector.calls == calls
    assert rig.pipe.last_detection is None


def test_a_frozen_stream_is_a_fault():
    rig = Rig()
    rig.frames(8)
    px = scene(50)
    ts = [rig.frame(pixels=px.copy()) for _ in range(3)]
    assert [bool(t.fault_bits & Fault.FROZEN_STREAM) for t in ts] == [False, False, True]


def test_a_detector_exception_is_logged_with_its_traceback_and_the_loop_goes_on():
    rig = Rig(detector=HotSpots(fail_on={9}))
    rig.frames(8)
    t = rig.frame()
    assert t.state == STOP and t.fault_bits == Fault.DETECTOR_ERROR
    err = rig.last("detector_error")
    assert "boom on frame 9" in err["error"] and "Traceback" in err["traceback"]
    rig.frames(3)
    assert rig.frames(6).state == RUN  # fault cleared after 0.3 s, then 0.5 s clear


def test_a_detector_that_cannot_be_built_is_a_configuration_error(monkeypatch):
    profile = cell_profile()  # (a registry that cannot be loaded also fails the profile's schema)
    monkeypatch.setitem(DETECTORS, "presence", DetectorEntry("gateway.no_such_detector:Nothing", 1))
    events = EventLog(None)
    pipe = Pipeline(profile, events)
    t = pipe.process(Frame(pixels=scene(1), seq=1, t=0.1), Commands(), 0.1)
    assert t.state == STOP and t.fault_bits == Fault.CONFIG_ERROR
    assert "cannot be built" in [e for e in events.recent if e["kind"] == "fault_raised"][-1]["message"]


def test_ffc_blind_time_stops_and_an_imminent_ffc_only_flags():
    rig = Rig()
    rig.frames(8)
    t = rig.frame(ffc_imminent=True)
    assert t.state == RUN and t.flags & Flag.FFC_IMMINENT
    t = rig.frame(ffc_in_progress=True)
    assert t.state == STOP and t.fault_bits == Fault.FFC_BLIND and t.flags & Flag.FFC_IN_PROGRESS


def test_an_ffc_request_from_the_plc_is_passed_to_the_source():
    rig = Rig()
    rig.frame(commands=Commands(ffc_request=True))
    assert rig.ffc_requests == 1
    rig.pipe.tick(Commands(ffc_request=True, ffc_source="canopen sdo"), rig.now + 0.01)
    assert rig.ffc_requests == 2
    assert rig.kinds().count("ffc_requested") == 2
    sources = [e["source"] for e in rig.events.recent if e["kind"] == "ffc_requested"]
    assert sources == ["plc", "canopen sdo"]  # the requester, as the publisher named it


def test_camera_lost_from_the_source_stops_until_frames_come_back_for_fault_clear_s():
    rig = Rig()
    rig.frames(8)
    t = rig.pipe.source_fault(int(Fault.CAMERA_LOST), True, rig.now + 0.05, "USB gone")
    assert t.state == STOP and t.fault_bits == Fault.CAMERA_LOST
    assert rig.last("fault_raised")["message"] == "USB gone"
    rig.frames(3)
    assert rig.frame().fault_bits == Fault.CAMERA_LOST  # condition gone 0.3 s after the first new frame
    t = rig.frame()
    assert t.fault_bits == 0


def test_a_source_fault_can_be_ended_by_the_source():
    rig = Rig()
    rig.pipe.source_fault(int(Fault.CAMERA_LOST), True, 1.0, "gone")
    assert rig.pipe.source_fault(int(Fault.CAMERA_LOST), False, 1.1).fault_bits == Fault.CAMERA_LOST
    assert rig.pipe.source_fault(int(Fault.CAMERA_LOST), False, 1.5).fault_bits == 0


def test_external_faults_from_publishers_stop_the_cell():
    rig = Rig()
    rig.frames(8)
    t = rig.frame(commands=Commands(external_faults=int(Fault.CAN_HEARTBEAT_LOST)))
    assert t.state == STOP and t.fault_bits == Fault.CAN_HEARTBEAT_LOST


def test_shutdown_is_a_final_stop_with_the_shutdown_bit():
    rig = Rig()
    rig.frames(8)
    t = rig.pipe.shutdown(rig.now + 0.01)
    assert t.state == STOP and t.fault_bits & Fault.SHUTDOWN and t.zone_clear_bits == 0


def test_zone_sets_switch_by_command_and_the_quadrant_bits_follow():
    rig = Rig(cell_profile(switch_time_s=0.2))
    rig.frames(8)
    t = rig.frame(commands=Commands(zone_set=1, zone_set_source="plc"))
    assert t.flags & Flag.ZONE_SET_SWITCHING
    assert rig.pipe.active_set == rig.pipe.active_zone_set == 1
    assert [z.name for z in rig.pipe.active_zones] == ["q0", "q1", "q2", "q3"]
    rig.frames(3)
    t = rig.frame(person=(10, 50))  # bottom-left quadrant
    assert t.state == STOP and t.zone_clear_bits == 0b1011 and t.zone_people[2] == 1


def test_selecting_a_missing_zone_set_is_a_config_error():
    rig = Rig()
    rig.frames(8)
    t = rig.frame(commands=Commands(zone_set=5))
    assert t.fault_bits == Fault.CONFIG_ERROR and t.state == STOP


def test_a_zone_outside_the_frame_is_a_configuration_error():
    profile = profile_from_dict({"zones": [{"name": "far", "role": "protective", "rect": [200, 200, 300, 300]}]})
    rig = Rig(profile)
    t = rig.frame()
    assert t.fault_bits == Fault.CONFIG_ERROR
    assert "cover no pixel" in rig.last("fault_raised")["message"]


def test_fence_crossings_are_logged_with_direction():
    rig = Rig()
    for x in (20, 25, 35, 40):
        rig.frame(person=(x, 30))
    crossing = rig.last("fence_crossed")
    assert crossing["fence"] == "door" and crossing["direction"] == "in"
    assert rig.pipe.last_occupancy.fences[0].inward == 1


def test_applying_a_profile_replaces_the_zones_changes_the_crc_and_is_logged():
    rig = Rig()
    rig.frames(8)
    old_crc = rig.pipe.last_telegram.profile_crc
    data = cell_profile().model_dump()
    data["zones"] = [{"name": "left", "role": "protective", "rect": [0, 0, 40, 60]}]
    data["zone_sets"] = []
    new = profile_from_dict(data)
    rig.pipe.apply_profile(new, rig.now)
    loaded = rig.last("profile_loaded")
    assert loaded["zones_changed"] is True and loaded["crc32"] == f"{new.crc32():#010x}"
    t = rig.frame()
    assert t.profile_crc == new.crc32() != old_crc
    assert t.state == STOP  # the new zone has not been seen clear yet
    assert rig.frames(5).state == RUN
    assert rig.frame(person=(65, 30)).state == RUN  # the old robot zone is gone
    assert rig.frame(person=(10, 30)).state == STOP


def test_the_web_views_show_zones_before_the_first_frame():
    profile = load_profile("profiles/demo.yaml")
    pipe = Pipeline(profile, EventLog(None), detector=HotSpots())
    assert pipe.shape == (120, 160)
    assert [z.name for z in pipe.active_zones] == ["robot", "approach", "workbench"]
    assert pipe.zone_sets[0].zones[0].polygon[0] == (95.0, 35.0)
    assert pipe.last_frame is None and pipe.last_detection is None and pipe.last_occupancy is None


@pytest.mark.parametrize("name", ["lepton-background", "lepton-hedgehog"])
def test_real_lepton_recordings_through_the_presence_detector_raise_no_fault(shared_data, name):
    pytest.importorskip("gateway.detection.presence")
    rec = load_recording(shared_data / name)
    profile = load_profile("profiles/demo.yaml")
    pipe = Pipeline(profile, EventLog(None))
    faults = 0
    for i, px in enumerate(rec.frames[:60]):
        t = pipe.process(Frame(pixels=px, seq=i, t=i / 8.7), Commands(), i / 8.7)
        faults |= t.fault_bits
    assert faults == 0
    assert pipe.last_detection is not None and pipe.last_detection.ready


def test_a_watchdog_telegram_reports_how_old_the_last_frame_is():
    rig = Rig()
    rig.frames(8)
    t = rig.pipe.tick(Commands(), rig.now + 0.75)
    assert t.frame_age_ms == 750


def test_a_real_person_entering_stops_the_cell_through_the_presence_detector(shared_data):
    """mlx90641-den: empty room, then a person from frame 2040 (16x12, 2-4 K contrast), quadrant zones."""
    pytest.importorskip("gateway.detection.presence")
    rec = load_recording(shared_data / "mlx90641-den")
    profile = profile_from_dict({"zone_sets": [{"name": "quadrants", "preset": "quadrants"}],
                                 "safety": {"restart": "auto", "clear_time_s": 1.0}})
    pipe = Pipeline(profile, EventLog(None))
    states = {}
    for i in range(1800, 2100):
        t = i / rec.fps
        states[i] = pipe.process(Frame(pixels=rec.frames[i], seq=i, t=t), Commands(), t).state
    assert states[2039] == RUN  # the empty room runs before the person comes
    first_stop = min(i for i in range(2040, 2100) if states[i] == STOP)
    assert first_stop - 2040 <= 16  # within about a second of the labelled entry
    assert sum(states[i] == STOP for i in range(first_stop, 2100)) >= 0.9 * (2100 - first_stop)


def test_faults_only_the_camera_knows_arrive_through_frame_meta():
    rig = Rig()
    rig.frames(20)
    assert rig.frame().state == RUN
    t = rig.frame(meta={"source_faults": int(Fault.FROZEN_STREAM)})
    assert t.state == STOP and t.fault_bits & Fault.FROZEN_STREAM


# --- teach-in, with a throw-away detector that has the duck-typed teach-in methods -------------------

class TeachableHotSpots(HotSpots):
    """HotSpots with teach-in: the model is the mean of the frames seen while teaching."""

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self.learning: list[np.ndarray] | None = None
        self.model = None
        self.shift = False
        self.zones: list[tuple] = []

    def teach_start(self, now: float) -> None:
        self.learning = []

    def detect(self, frame: Frame) -> Detection:
        d = super().detect(frame)
        if self.learning is not None:
            self.learning.append(frame.pixels.copy())
        d.scene_shift = self.shift
        return d

    def teach_finish(self, now: float):
        from gateway.detection.teach import TaughtModel, TeachError

        frames, self.learning = self.learning, None
        if not frames:
            raise TeachError("no frame learned")
        return TaughtModel(detector="presence", shape=frames[0].shape, frames=len(frames), duration_s=1.0,
                           arrays={"mean": np.mean(frames, axis=0).astype(np.float32)})

    def teach_cancel(self) -> None:
        self.learning = None

    def load_taught(self, model) -> None:
        self.model = model

    def configure_zones(self, blanking, guarded) -> None:
        self.zones.append((None if blanking is None else blanking.copy(), None if guarded is None else guarded.copy()))


def teach_profile(tmp_path, teach="optional", **safety):
    p = cell_profile(**safety).model_dump()
    p["data_dir"] = str(tmp_path)
    p["detector"]["presence"]["teach"] = teach
    p["detector"]["presence"]["teach_duration_s"] = 5.0
    return profile_from_dict(p)


def teach(action="start", source="test"):
    return Commands(teach=action, teach_source=source)


def test_a_teach_in_is_stop_with_the_teaching_flag_then_stored_logged_and_part_of_the_identity(tmp_path):
    r = Rig(teach_profile(tmp_path, restart="manual"), detector=TeachableHotSpots())
    r.frames(10)
    crc_before = r.pipe.last_telegram.profile_crc
    assert r.pipe.teach_refusal() == ""
    t = r.frame(commands=teach(source="web"))
    assert t.state == STOP and t.flags & Flag.TEACHING and t.reason == "teach-in running"
    assert r.pipe.reset_refusal() == "a teach-in is running"
    assert "already running" in r.pipe.teach_refusal()
    for _ in range(49):
        t = r.frame()
        assert t.state == STOP
    t = r.frames(2)
    assert not t.flags & Flag.TEACHING
    ev = r.last("teach_in")
    assert ev["source"] == "web" and ev["frames"] == 51 and ev["duration_s"] == 5.0
    path = tmp_path / "teach" / "test-cell.npz"
    assert path.exists() and ev["path"] == str(path)
    from gateway.telegram import config_identity

    model = r.detector.model
    assert ev["sha256"] == model.sha256.hex()
    assert t.profile_crc == config_identity(r.pipe.profile.crc32(), model.sha256) != crc_before
    assert t.teach_crc == model.crc32
    info = r.pipe.teach_info()
    assert info["sha256"] == model.sha256.hex() and info["frames"] == 51 and info["path"] == str(path)
    # passes through STOP: the clear time and, in manual mode, a reset
    t = r.frames(10)
    assert t.state == STOP and t.flags & Flag.WAITING_FOR_RESET
    assert r.frame(commands=Commands(reset=True, reset_source="t")).state == RUN


def test_the_stored_model_is_loaded_at_start_up_and_a_corrupt_one_is_a_fault_not_a_crash(tmp_path):
    r = Rig(teach_profile(tmp_path), detector=TeachableHotSpots())
    r.frames(10)
    r.frame(commands=teach())
    r.frames(52)
    sha = r.detector.model.sha256
    r2 = Rig(teach_profile(tmp_path), detector=TeachableHotSpots())
    assert r2.detector.model is not None and r2.detector.model.sha256 == sha
    assert r2.pipe.teach_info()["sha256"] == sha.hex()
    (tmp_path / "teach" / "test-cell.npz").write_bytes(b"not a zip file")
    r3 = Rig(teach_profile(tmp_path), detector=TeachableHotSpots())
    t = r3.frames(10)
    assert t.state == STOP and t.fault_bits & Fault.CONFIG_ERROR
    assert "cannot be used" in r3.pipe.teach_info()["problem"]


def test_teach_required_without_a_model_is_the_teach_required_fault_until_taught(tmp_path):
    r = Rig(teach_profile(tmp_path, teach="required"), detector=TeachableHotSpots())
    t = r.frames(10)
    assert t.state == STOP and t.fault_bits == Fault.TEACH_REQUIRED
    assert r.pipe.teach_refusal() == ""  # the teach-in is the remedy: not refused for that fault
    r.frame(commands=teach())
    r.frames(52)
    t = r.frames(10)
    assert t.fault_bits == 0 and t.state == RUN


def test_a_scene_shift_is_a_fault(tmp_path):
    det = TeachableHotSpots()
    r = Rig(teach_profile(tmp_path), detector=det)
    assert r.frames(10).state == RUN
    det.shift = True
    t = r.frame()
    assert t.state == STOP and t.fault_bits & Fault.SCENE_SHIFT


def test_teach_in_refusals_name_the_reason(tmp_path):
    r = Rig(teach_profile(tmp_path))  # HotSpots: no teach-in
    r.frames(3)
    assert "has no teach-in" in r.pipe.teach_refusal()
    r.frame(commands=teach(source="plc"))
    assert r.last("teach_refused")["source"] == "plc" and "no teach-in" in r.last("teach_refused")["reason"]
    r = Rig(teach_profile(tmp_path), detector=TeachableHotSpots())
    assert r.pipe.teach_refusal() == "no frame yet"
    r.frames(5)
    r.frame(pixels=np.full((H, W), np.nan, dtype=np.float32))
    assert r.pipe.teach_refusal().startswith("fault active: invalid_frame")


def test_a_teach_in_can_be_cancelled_and_is_aborted_by_an_image_fault(tmp_path):
    r = Rig(teach_profile(tmp_path), detector=TeachableHotSpots())
    r.frames(5)
    r.frame(commands=teach())
    r.frames(3)
    t = r.frame(commands=teach("cancel"))
    assert not t.flags & Flag.TEACHING and "teach_cancelled" in r.kinds()
    assert not (tmp_path / "teach").exists()
    r.frame(commands=teach())
    t = r.frame(pixels=np.full((H, W), np.nan, dtype=np.float32))
    assert not t.flags & Flag.TEACHING and "teach_failed" in r.kinds()


def test_the_telegram_carries_the_active_zone_set_and_the_fence_counts():
    r = Rig()
    r.frames(3, person=(20, 30))
    t = r.frames(3, person=(40, 30))
    assert t.fence_counts == ((0, 1),) or t.fence_counts == ((1, 0),)
    t = r.frame(commands=Commands(zone_set=1))
    assert t.active_zone_set == 1


# --- profile edits: what arms the interlock (issue 18, issue 19 point 3) ------------------------------

def edited(profile, **zone_changes):
    """A copy of `profile` with zones[i] fields changed: edited(p, approach={"rect": [...]})."""
    data = profile.model_dump()
    for z in data["zones"]:
        z.update(zone_changes.get(z["name"], {}))
    if "_drop" in zone_changes:
        data["zones"] = [z for z in data["zones"] if z["name"] not in zone_changes["_drop"]]
    return profile_from_dict(data)


def test_moving_a_warning_zone_neither_stops_nor_arms_the_interlock_and_keeps_the_protective_bits():
    rig = Rig(cell_profile(restart="manual"))
    rig.frames(8)
    rig.frame(commands=Commands(reset=True, reset_source="t"))
    t = rig.frames(2)
    assert t.state == RUN and t.zone_clear_bits & 0b111 == 0b111
    moved = edited(rig.pipe.profile, approach={"polygon": None, "rect": [30, 0, 80, 60]})
    diff = rig.pipe.apply_profile(moved, rig.now)
    assert not diff.protective_changed and diff.lost == []
    loaded = rig.last("profile_loaded")
    assert loaded["interlock_armed"] is False
    assert loaded["changes"][0]["zone"] == "approach" and loaded["changes"][0]["after"]["polygon"][0] == [30.0, 0.0]
    t = rig.frame()
    assert t.state == SLOW  # the moved warning zone is unknown for the clear time: SLOW, never STOP
    assert t.zone_clear_bits & 0b001 and t.zone_clear_bits & 0b100 and not t.zone_clear_bits & 0b010
    assert not t.flags & Flag.WAITING_FOR_RESET
    assert rig.frames(5).state == RUN  # no reset needed


def test_demoting_the_protective_zone_is_stop_clear_time_and_a_reset_in_manual_mode():
    rig = Rig(profile_from_dict({**cell_profile(restart="manual").model_dump(), "allow_no_protective": False}))
    rig.frames(8)
    rig.frame(commands=Commands(reset=True, reset_source="t"))
    assert rig.frames(2).state == RUN
    # demote robot, keep a protective zone in the set: a new small protective 'door' zone
    data = rig.pipe.profile.model_dump()
    data["zones"][0]["role"] = "monitor"
    data["zones"].append({"name": "door", "role": "protective", "rect": [0, 0, 30, 30]})
    diff = rig.pipe.apply_profile(profile_from_dict(data), rig.now)
    assert diff.protective_changed and any("demoted protective -> monitor" in x for x in diff.lost)
    t = rig.frame()
    assert t.state == STOP and t.zone_clear_bits == 0 and "profile changed" in t.reason
    t = rig.frames(6)
    assert t.state == STOP and t.flags & Flag.WAITING_FOR_RESET  # clear time passed: the reset is missing
    assert rig.frame(commands=Commands(reset=True, reset_source="t")).state == RUN
    assert rig.last("profile_loaded")["interlock_armed"] is True


def test_making_every_zone_monitor_is_refused_without_allow_no_protective():
    from gateway.profile import ProfileError

    rig = Rig(cell_profile())
    rig.frames(8)
    data = rig.pipe.profile.model_dump()
    data["zones"][0]["role"] = "monitor"
    data["zones"][1]["role"] = "monitor"
    before = rig.pipe.profile
    with pytest.raises(ProfileError, match="no protective zone"):
        rig.pipe.apply_profile(profile_from_dict(data), rig.now)
    assert rig.pipe.profile is before  # nothing changed


def test_with_allow_no_protective_removing_protection_still_passes_through_stop():
    rig = Rig(cell_profile())
    assert rig.frames(8).state == RUN
    data = rig.pipe.profile.model_dump()
    data["zones"] = [{"name": "bench", "role": "monitor", "rect": [0, 0, 20, 60]}]
    data["zone_sets"] = []
    data["allow_no_protective"] = True
    diff = rig.pipe.apply_profile(profile_from_dict(data), rig.now)
    assert "zone set 0 ('default') is left without a protective zone" in diff.lost
    assert rig.frame().state == STOP  # at least clear_time_s of STOP, even with nothing left to protect
    assert rig.frames(5).state == RUN


def test_a_profile_with_a_tiny_protective_zone_is_refused_when_applied():
    from gateway.profile import ProfileError

    rig = Rig(cell_profile())
    rig.frames(3)
    tiny = edited(rig.pipe.profile, robot={"rect": [60, 20, 63, 23]})  # 9 px: below min_blob_px (10 at 80x60)
    with pytest.raises(ProfileError, match=r"zones\[0\].rect: protective zone 'robot' covers 9 px"):
        rig.pipe.apply_profile(tiny, rig.now)


def test_fence_counts_survive_a_profile_edit():
    rig = Rig()
    for x in (20, 25, 35, 40):
        rig.frame(person=(x, 30))
    assert rig.pipe.last_telegram.fence_counts == ((1, 0),)
    rig.pipe.apply_profile(edited(rig.pipe.profile, bench={"rect": [0, 0, 25, 60]}), rig.now)
    assert rig.frame().fence_counts == ((1, 0),)


def test_a_layout_that_does_not_fit_the_real_frames_is_a_configuration_error():
    # checked against 120x160 at start-up, but the camera delivers 60x80: the zone lies outside
    profile = profile_from_dict({"zones": [{"name": "far", "role": "protective", "rect": [100, 70, 150, 110]}]})
    rig = Rig(profile)
    t = rig.frame()
    assert t.fault_bits == Fault.CONFIG_ERROR and t.state == STOP


# --- zone-set refusal (issue 18): CONFIG_ERROR, the old set stays, a valid one clears it ---------------

def test_a_missing_zone_set_is_config_error_with_zone_set_refused_keeps_the_old_set_until_a_valid_one():
    rig = Rig(cell_profile(fault_clear_s=0.3))
    assert rig.frames(8).state == RUN
    t = rig.frame(commands=Commands(zone_set=7, zone_set_source="modbus"))
    assert t.state == STOP and t.fault_bits & Fault.CONFIG_ERROR and t.active_zone_set == 0
    refused = rig.last("zone_set_refused")
    assert refused["requested"] == 7 and refused["source"] == "modbus" and refused["active"] == 0
    assert rig.frames(10).fault_bits & Fault.CONFIG_ERROR  # stays until a valid selection
    t = rig.frame(commands=Commands(zone_set=1, zone_set_source="modbus"))
    assert t.active_zone_set == 1
    t = rig.frames(4)
    assert not t.fault_bits & Fault.CONFIG_ERROR  # fault_clear_s after the valid selection
    assert rig.frames(6).state == RUN


# --- configure_zones: the detector's blanking follows the active zone set -----------------------------

def test_configure_zones_gets_the_masks_of_the_active_set_and_its_guarded_zones(tmp_path):
    data = cell_profile().model_dump()
    data["masks"] = [[[0, 0], [10, 0], [10, 10], [0, 10]]]
    data["zone_sets"][0]["masks"] = [[[40, 40], [50, 40], [50, 50], [40, 50]]]
    det = TeachableHotSpots()
    rig = Rig(profile_from_dict(data), detector=det)
    rig.frame()
    blank, guarded = det.zones[-1]
    assert blank[5, 5] and not blank[45, 45]
    assert guarded[30, 60] and guarded[5, 40] and not guarded[30, 10]  # robot + approach, not the bench
    rig.frame(commands=Commands(zone_set=1))
    blank, guarded = det.zones[-1]
    # switching: both sets apply, so only what both blank stays blank (nothing here), guarded is the union
    assert not blank.any() and guarded.all()
    rig.frames(12)
    blank, guarded = det.zones[-1]
    assert blank[45, 45] and not blank[5, 5]


def test_a_teach_in_through_the_real_presence_detector_is_stored_and_loaded_again(shared_data, tmp_path):
    """The pipeline's teach-in with the `presence` detector's own teach methods, on a real Lepton scene."""
    pytest.importorskip("gateway.detection.presence")
    rec = load_recording(shared_data / "lepton-background")
    data = load_profile("profiles/demo.yaml").model_dump()
    data["data_dir"] = str(tmp_path)
    data["detector"]["presence"]["teach_duration_s"] = 5.0
    data["safety"]["restart"] = "auto"
    profile = profile_from_dict(data)
    events = EventLog(None)
    pipe = Pipeline(profile, events)
    frames = rec.frames
    i = 0

    def step(commands=None):
        nonlocal i
        t = i / 8.7
        tel = pipe.process(Frame(pixels=frames[i % len(frames)], seq=i, t=t), commands or Commands(), t)
        i += 1
        return tel

    while not pipe.ready and i < 200:
        step()
    step()
    assert pipe.teach_refusal() == ""
    assert step(Commands(teach="start", teach_source="test")).flags & Flag.TEACHING
    for _ in range(60):
        tel = step()
    taught = [e for e in events.recent if e["kind"] == "teach_in"]
    assert taught, [e for e in events.recent if e["kind"].startswith("teach")]
    assert not tel.flags & Flag.TEACHING and tel.teach_crc != 0
    path = tmp_path / "teach" / f"{profile.name}.npz"
    assert path.exists() and taught[0]["sha256"] == pipe.teach_info()["sha256"]
    again = Pipeline(profile, EventLog(None))
    assert again.teach_info()["sha256"] == taught[0]["sha256"] and again.identity == pipe.identity


def test_a_detector_that_fails_to_start_a_teach_in_is_logged_not_a_crash(tmp_path):
    class Refuses(TeachableHotSpots):
        def teach_start(self, now: float) -> None:
            raise RuntimeError("no memory for a model")

    r = Rig(teach_profile(tmp_path), detector=Refuses())
    r.frames(5)
    t = r.frame(commands=teach())
    assert not t.flags & Flag.TEACHING and "no memory" in r.last("teach_failed")["reason"]


def test_the_pipeline_and_safety_logic_emit_declared_kinds_only():
    import re
    from pathlib import Path

    from gateway.events import EventKind

    root = Path(__file__).resolve().parent.parent / "gateway"
    members, strings = set(), set()
    for name in ("pipeline.py", "safety.py"):
        text = (root / name).read_text()
        members |= set(re.findall(r"\bEventKind\.([A-Z_]+)\b", text))
        strings |= set(re.findall(r'_?emit\(\s*"([a-z_]+)"', text))
    assert not strings, f"emit an EventKind member, not a string: {strings}"
    assert {"STATE_CHANGE", "FAULT_RAISED", "TEACH_CANCELLED", "TEACH_FAILED", "ZONE_ENTRY"} <= members
    assert members <= {k.name for k in EventKind}, members - {k.name for k in EventKind}


def test_the_profiles_mounting_reaches_the_detector_and_a_change_of_it_is_a_protective_change() -> None:
    from gateway.profile import profile_from_dict
    from gateway.protection import protection_changes

    base = {"source": {"kind": "synthetic"}, "safety": {"restart": "auto"},
            "zones": [{"name": "robot", "role": "protective", "rect": [40, 30, 120, 90]}]}
    p = Pipeline(profile_from_dict({**base, "mounting": {"height_m": 3.0}}))
    assert p.detector.mounting is not None and p.detector.mounting.height_m == 3.0
    moved = profile_from_dict({**base, "mounting": {"height_m": 6.0}})
    diff = protection_changes(p.profile, moved, (120, 160))
    assert diff.protective_changed and any("mounting" in line for line in diff.lost)
    p.apply_profile(moved, 10.0)
    assert p.detector.mounting.height_m == 6.0
    p.apply_profile(profile_from_dict(base), 20.0)
    assert p.detector.mounting is None


def test_a_camera_of_cells_keeps_its_telegram_internal_and_tells_its_conditions():
    """camera_only (gateway.cell_pipeline): of its safety logic's events only its faults, no PLC watchdog, no
    zone entries; the conditions of its last step readable; the blanking of the zone sets its cells use."""
    rig = Rig(cell_profile(plc_watchdog_s=0.5), camera_only=True)
    rig.frames(20, person=(60, 30))
    assert rig.pipe.last_conditions is not None and rig.pipe.last_conditions.fault_conditions == 0
    assert rig.pipe.last_conditions.occupancy.zones(0)[0].occupied
    assert not rig.pipe.safety.active_faults  # the PLC life-sign is the cells' watch
    kinds = rig.kinds()
    assert "state_change" not in kinds and "zone_entry" not in kinds and "fault_raised" not in kinds
    rig.frame(pixels=np.full((H, W), np.nan, dtype=np.float32))
    assert rig.pipe.last_conditions.fault_conditions & Fault.INVALID_FRAME
    assert rig.last("fault_raised")["fault"] == "invalid_frame"  # its own faults it logs
    assert "state_change" not in rig.kinds()
    assert rig.pipe.last_conditions.occupancy is None
    assert rig.pipe.sets_in_use() == (0,)
    rig.pipe.use_zone_sets([1, 0, 1])
    assert rig.pipe.sets_in_use() == (1, 0) and rig.pipe.active_set == 1
    rig.pipe.use_zone_sets(None)
    assert rig.pipe.sets_in_use() == (0,) and rig.pipe.active_set == 0


@pytest.mark.parametrize("older", [
    None, Commands(), Commands(plc_lifesign=3, external_faults=4, reset_source="web"),
    Commands(reset=True, reset_source="modbus"), Commands(zone_set=1, zone_set_source="modbus"),
    Commands(teach="start", teach_source="web")])
@pytest.mark.parametrize("newer", [
    Commands(), Commands(plc_lifesign=5), Commands(reset=True, reset_source="web"), Commands(zone_set=2),
    Commands(teach="cancel", teach_source="canopen"), Commands(ffc_request=True, ffc_source="modbus")])
def test_merging_commands_keeps_every_waiting_edge_and_otherwise_is_the_newer(older, newer):
    from gateway.pipeline import merge_commands

    merged = merge_commands(older, newer)
    waiting = older or Commands()
    assert merged.reset == (waiting.reset or newer.reset)
    if merged.reset:
        assert merged.reset_source == (newer.reset_source if newer.reset else waiting.reset_source)
    assert merged.zone_set == (newer.zone_set if newer.zone_set is not None else waiting.zone_set)
    assert merged.teach == (newer.teach if newer.teach is not None else waiting.teach)
    assert (merged.plc_lifesign, merged.external_faults) == (newer.plc_lifesign, newer.external_faults)
    if older is not None:
        assert not merged.ffc_request  # an FFC is acted on by the tick that saw it
    if not (waiting.reset or waiting.zone_set is not None or waiting.teach is not None or newer.ffc_request):
        assert merged is newer  # nothing waited: no copy
