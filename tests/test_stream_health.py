"""Stream health: invalid, frozen, FFC-blind, tampered and overheated frames are fault conditions."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.faults import Fault
from gateway.frame import Frame, Telemetry
from gateway.profile import SafetyConfig
from gateway.recording import load_recording
from gateway.stream_health import StreamHealth

SHAPE = (12, 16)


def scene(seed: int, shape=SHAPE, base: float = 22.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (base + rng.normal(0, 0.5, shape)).astype(np.float32)


def frame(pixels: np.ndarray, seq: int = 0, **kw) -> Frame:
    return Frame(pixels=pixels, seq=seq, t=seq * 0.1, **kw)


def check(health: StreamHealth, pixels: np.ndarray, **kw) -> int:
    return health.check(frame(pixels, **kw)).conditions


def test_a_healthy_stream_has_no_condition():
    h = StreamHealth(SafetyConfig())
    assert all(check(h, scene(i)) == 0 for i in range(20))


def test_a_frame_of_another_shape_than_the_first_is_invalid():
    h = StreamHealth(SafetyConfig())
    assert check(h, scene(0)) == 0
    report = h.check(frame(scene(1, shape=(60, 80))))
    assert report.conditions == Fault.INVALID_FRAME
    assert "80x60" in report.messages[int(Fault.INVALID_FRAME)]


def test_the_expected_shape_of_the_profile_wins_over_the_first_frame():
    h = StreamHealth(SafetyConfig(expected_shape=(120, 160)))
    assert check(h, scene(0)) == Fault.INVALID_FRAME


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -60.0, 500.0])
def test_nan_inf_and_implausible_pixels_are_invalid(bad):
    h = StreamHealth(SafetyConfig())
    px = scene(0)
    px[3, 4] = bad
    assert check(h, px) == Fault.INVALID_FRAME


def test_a_three_dimensional_frame_is_invalid_not_a_crash():
    h = StreamHealth(SafetyConfig())
    assert check(h, np.zeros((2, 12, 16), dtype=np.float32)) == Fault.INVALID_FRAME


def test_frozen_frames_count_from_the_configured_number():
    h = StreamHealth(SafetyConfig(frozen_frames=3))
    px = scene(0)
    assert check(h, px) == 0
    assert check(h, px.copy()) == 0
    assert check(h, px.copy()) == Fault.FROZEN_STREAM
    assert check(h, scene(1)) == 0


def test_a_telemetry_counter_that_does_not_advance_is_frozen():
    h = StreamHealth(SafetyConfig(frozen_frames=3))
    tel = Telemetry(frame_counter=41)
    results = [check(h, scene(i), telemetry=tel) for i in range(3)]
    assert results == [0, 0, Fault.FROZEN_STREAM]


def test_identical_frames_during_ffc_are_blind_time_not_frozen():
    h = StreamHealth(SafetyConfig(frozen_frames=2))
    px = scene(0)
    check(h, px)
    for _ in range(5):
        assert check(h, px.copy(), ffc_in_progress=True) == Fault.FFC_BLIND
    assert check(h, scene(1)) == 0


def test_ffc_from_telemetry_state_is_blind_time_too():
    h = StreamHealth(SafetyConfig())
    assert check(h, scene(0), telemetry=Telemetry(ffc_state=2)) == Fault.FFC_BLIND


def test_ffc_is_no_fault_when_the_profile_accepts_blind_time():
    h = StreamHealth(SafetyConfig(ffc_stop=False))
    assert check(h, scene(0), ffc_in_progress=True) == 0


def test_a_uniform_scene_is_a_masked_camera():
    h = StreamHealth(SafetyConfig())
    check(h, scene(0))
    report = h.check(frame(np.full(SHAPE, 21.0, dtype=np.float32) + scene(2) * 0.001))
    assert report.conditions == Fault.CAMERA_TAMPERED
    assert "uniform" in report.messages[int(Fault.CAMERA_TAMPERED)]


def test_a_sudden_jump_of_the_scene_is_a_covered_camera_until_it_returns():
    h = StreamHealth(SafetyConfig(tamper_shift_k=15.0))
    for i in range(10):
        assert check(h, scene(i)) == 0
    for i in range(30):  # a warm hand over the lens stays a fault: the reference does not follow it
        assert check(h, scene(100 + i, base=36.0) + 3.0) == Fault.CAMERA_TAMPERED
    assert check(h, scene(200)) == 0


def test_slow_drift_of_the_scene_is_no_tamper():
    h = StreamHealth(SafetyConfig(tamper_shift_k=15.0))
    for i in range(400):
        assert check(h, scene(i, base=20.0 + i * 0.05)) == 0  # +20 K over 400 frames


def test_overheat_telemetry_is_a_fault_condition():
    h = StreamHealth(SafetyConfig())
    assert check(h, scene(0), telemetry=Telemetry(overheat=True)) == Fault.CAMERA_OVERHEAT


@pytest.mark.parametrize("name", ["lepton-background", "lepton-hedgehog", "lepton-possum", "mlx90641-den"])
def test_real_recordings_raise_no_condition_with_default_settings(shared_data, name):
    rec = load_recording(shared_data / name)
    h = StreamHealth(SafetyConfig())
    frames = rec.frames[:600]
    bad = [i for i, px in enumerate(frames) if h.check(frame(px, seq=i)).conditions]
    assert bad == []


LEPTON = (120, 160)


@pytest.mark.parametrize("shape", [SHAPE, (63, 200), LEPTON, (121, 161)])
def test_the_percentiles_are_the_nearest_ranks_of_every_2nd_pixel_of_lepton_sized_frames(shape):
    from gateway.stream_health import _percentiles

    px = scene(7, shape)
    sample = px[::2, ::2] if min(shape) >= 64 else px
    n = sample.size
    ranks = (int(0.01 * (n - 1)), (n - 1) // 2, int(0.99 * (n - 1)))
    expected = np.partition(sample.ravel(), ranks)
    assert _percentiles(px) == tuple(float(expected[r]) for r in ranks)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -60.0, 500.0])
def test_one_bad_pixel_off_the_percentile_sample_still_makes_a_lepton_frame_invalid(bad):
    h = StreamHealth(SafetyConfig())
    px = scene(0, LEPTON)
    px[3, 5] = bad  # an odd row and column: not in the every-2nd-pixel sample
    assert check(h, px) == Fault.INVALID_FRAME


def test_a_masked_lepton_is_tampered_from_the_sampled_percentiles():
    h = StreamHealth(SafetyConfig())
    check(h, scene(0, LEPTON))
    report = h.check(frame(np.full(LEPTON, 21.0, dtype=np.float32) + scene(2, LEPTON) * 0.001))
    assert report.conditions == Fault.CAMERA_TAMPERED
