"""Teach-in of the cell: the taught model's file, its identity, and what the presence detector does with it."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.detection.presence import PresenceDetector
from gateway.detection.teach import TaughtModel, TeachError
from gateway.profile import DetectorConfig
from gateway.sources import EndOfStream
from gateway.sources.synthetic import SyntheticConfig, SyntheticSource


def frames_of(scenario: str, n: int | None = None):
    src = SyntheticSource(SyntheticConfig(scenario=scenario, speed=0, loop=False))
    src.open()
    k = 0
    while n is None or k < n:
        try:
            f = src.read(0.0)
        except EndOfStream:
            return
        if f is not None:
            k += 1
            yield f


def taught_detector(scenario: str, teach_frames: int = 261):
    """A detector taught on the first frames of `scenario` through the live path; the rest of the frames."""
    det = PresenceDetector.from_config(DetectorConfig())
    frames = frames_of(scenario)
    first = next(frames)
    det.teach_start(first.t)
    det.detect(first)
    last = first
    for _ in range(teach_frames - 1):
        last = next(frames)
        det.detect(last)
    model = det.teach_finish(last.t)
    det.load_taught(model)
    return det, model, frames


@pytest.fixture(scope="module")
def cobot_model():
    _, model, _ = taught_detector("cobot-empty")
    return model


def test_model_round_trip_keeps_content_and_identity(tmp_path, cobot_model):
    path = cobot_model.save(tmp_path / "teach" / "cell.npz")
    again = TaughtModel.load(path)
    assert again.sha256 == cobot_model.sha256 and again.crc32 == cobot_model.crc32 != 0
    assert again.shape == (120, 160) and again.frames == 261 and again.duration_s == pytest.approx(30.0, abs=0.2)
    assert set(again.arrays) == set(cobot_model.arrays)
    for name, a in cobot_model.arrays.items():
        np.testing.assert_array_equal(again.arrays[name], a)
    # saving again gives the same hash (the content, not the zip container's timestamps)
    assert TaughtModel.load(cobot_model.save(tmp_path / "b.npz")).sha256 == cobot_model.sha256


def test_corrupt_or_foreign_files_are_teach_errors(tmp_path, cobot_model):
    path = cobot_model.save(tmp_path / "cell.npz")
    raw = path.read_bytes()
    cases = {
        "truncated": raw[: len(raw) // 2],
        "garbage": b"\x00" * 100,
        "empty": b"",
    }
    for name, data in cases.items():
        p = tmp_path / f"{name}.npz"
        p.write_bytes(data)
        with pytest.raises(TeachError):
            TaughtModel.load(p)
    with pytest.raises(TeachError):
        TaughtModel.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "plain.npz", a=np.zeros(3))  # an npz that is not a taught model
    with pytest.raises(TeachError, match="not a taught cell model"):
        TaughtModel.load(tmp_path / "plain.npz")
    np.save(tmp_path / "obj.npy", np.array([{"x": 1}], dtype=object), allow_pickle=True)
    (tmp_path / "obj.npz").write_bytes((tmp_path / "obj.npy").read_bytes())
    with pytest.raises(TeachError):  # never unpickled
        TaughtModel.load(tmp_path / "obj.npz")
    broken = TaughtModel(detector="presence", shape=(120, 160), frames=3, duration_s=1.0,
                         arrays={"floor": np.zeros((4, 4), np.float32)})
    with pytest.raises(TeachError):
        PresenceDetector.from_config(DetectorConfig()).load_taught(broken)  # arrays that do not make a cell model
    other = TaughtModel(detector="mog2", shape=(120, 160), frames=3, duration_s=1.0)
    with pytest.raises(TeachError, match="mog2"):
        PresenceDetector.from_config(DetectorConfig()).load_taught(other)


def test_a_person_walking_through_the_teach_in_refuses_it():
    det = PresenceDetector.from_config(DetectorConfig())
    frames = list(frames_of("cobot-approach", 522))  # 40 s empty, then the operator walks in
    det.teach_start(frames[261].t)
    for f in frames[261:]:
        det.detect(f)
    with pytest.raises(TeachError, match="did not repeat"):
        det.teach_finish(frames[-1].t)
    with pytest.raises(TeachError, match="no teach-in"):
        det.teach_finish(frames[-1].t)


def test_teach_cancel_keeps_the_model_in_use(cobot_model):
    det = PresenceDetector.from_config(DetectorConfig())
    det.load_taught(cobot_model)
    det.teach_start(0.0)
    assert det.teaching
    det.teach_cancel()
    assert not det.teaching and det.taught is cobot_model


def test_robot_sweeping_with_nobody_in_view_after_teach_in():
    det, _, frames = taught_detector("cobot-empty")
    out = [det.detect(f) for f in frames]
    fp = sum(d.present for d in out)
    assert len(out) == 783 and fp <= 0.02 * len(out)
    assert not any(d.scene_shift for d in out)


def test_person_half_hidden_by_the_link_is_found():
    det, _, frames = taught_detector("cobot-hidden")
    hidden = seen = 0
    for f in frames:
        d = det.detect(f)
        if f.truth.human_present:
            seen += 1
            hidden += d.present
        else:
            assert not d.present or f.meta["scenario_t"] > 84  # the last sliver leaving
    assert seen > 300 and hidden >= 0.995 * seen


def test_camera_moved_after_teach_in_is_a_scene_shift():
    det, _, frames = taught_detector("cobot-camera-move")
    flags = [(f.meta["scenario_t"], det.detect(f).scene_shift) for f in frames]
    assert not any(s for t, s in flags if t < 60)
    assert all(s for t, s in flags if t > 70)  # within 10 s of the knock, and it stays


def test_a_model_for_another_frame_size_is_a_scene_shift(cobot_model):
    from gateway.frame import Frame

    det = PresenceDetector.from_config(DetectorConfig())
    det.load_taught(cobot_model)
    rng = np.random.default_rng(1)
    d = det.detect(Frame(pixels=(22 + rng.normal(0, 0.05, (60, 80))).astype(np.float32), seq=1, t=0.0))
    assert d.scene_shift and "taught on 160x120" in d.extra["teach"]


def test_teach_off_ignores_a_loaded_model(cobot_model):
    det = PresenceDetector.from_config(DetectorConfig(presence={"teach": "off"}))
    det.load_taught(cobot_model)
    out = [det.detect(f) for f in frames_of("cobot-empty", 60)]
    assert sum(d.present for d in out[20:]) > 30  # the arm is a person again: nothing explains it


def test_blanking_is_never_foreground():
    det = PresenceDetector.from_config(DetectorConfig())
    blank = np.zeros((120, 160), dtype=bool)
    blank[:, 60:] = True  # the whole right part, where the operator walks in cobot-approach after 40 s
    det.configure_zones(blank, None)
    out = [det.detect(f) for f in frames_of("cobot-approach")]
    assert not any(d.mask[:, 60:].any() for d in out)


def test_a_frame_size_change_during_the_teach_in_refuses_it():
    from gateway.frame import Frame

    det = PresenceDetector.from_config(DetectorConfig())
    rng = np.random.default_rng(2)
    det.teach_start(0.0)
    for i in range(30):
        shape = (120, 160) if i < 20 else (60, 80)
        det.detect(Frame(pixels=(22 + rng.normal(0, 0.05, shape)).astype(np.float32), seq=i + 1, t=i / 8.7))
    with pytest.raises(TeachError, match="frame size changed"):
        det.teach_finish(30 / 8.7)


def test_taught_model_file_is_small(tmp_path, cobot_model):
    size = cobot_model.save(tmp_path / "m.npz").stat().st_size
    assert size < 8 * 1024 * 1024


def test_people_in_a_taught_cell_are_no_scene_shift():
    det, _, frames = taught_detector("cobot-approach")
    out = [det.detect(f) for f in frames]
    assert not any(d.scene_shift for d in out)
    assert sum(d.present for d in out) > 500  # the people were there, and seen


def test_band_pass_is_the_difference_of_box_means_with_repeated_edges():
    from scipy.ndimage import uniform_filter

    from gateway.detection.teach import band_pass

    rng = np.random.default_rng(5)
    for shape in [(120, 160), (38, 160), (60, 80), (12, 16), (3, 5), (1, 7)]:
        a = (rng.random(shape) * 8 + 21).astype(np.float32)
        ref = uniform_filter(a, 3, mode="nearest") - uniform_filter(a, 9, mode="nearest")
        out = band_pass(a)
        assert out.shape == shape and out.dtype == np.float32
        assert np.abs(out - ref).max() < 3e-6
