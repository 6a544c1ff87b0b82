"""Method A (motion): the paper's 5 % rule, the reference that advances only on negative frames."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.detection import make_detector
from gateway.detection.motion import MotionDetector
from gateway.frame import Frame
from gateway.profile import DetectorConfig

SIZES = [(12, 16), (24, 32), (60, 80), (120, 160), (121, 161)]


def frame(pixels: np.ndarray, seq: int = 0) -> Frame:
    return Frame(pixels=np.asarray(pixels, dtype=np.float32), seq=seq, t=seq / 8.7)


def with_active(n_active: int, shape=(120, 160), delta: float = 2.0, base: float = 20.0) -> np.ndarray:
    px = np.full(shape, base, dtype=np.float32)
    px.reshape(-1)[:n_active] += delta
    return px


def primed(shape=(120, 160), **motion) -> MotionDetector:
    det = MotionDetector.from_config(DetectorConfig(motion=motion))
    det.detect(frame(np.full(shape, 20.0)))
    return det


def test_first_frame_becomes_the_reference_and_is_negative_and_not_ready():
    det = MotionDetector.from_config(DetectorConfig())
    d = det.detect(frame(with_active(5000)))
    assert d.present is False and d.ready is False
    assert not d.mask.any()


def test_4_9_percent_active_pixels_is_negative_and_5_0_percent_is_positive():
    total = 120 * 160
    just_below = int(0.049 * total)  # 940 pixels = 4.9 %
    exactly = int(0.05 * total)  # 960 pixels = 5.0 %
    assert not primed().detect(frame(with_active(just_below))).present
    assert not primed().detect(frame(with_active(exactly - 1))).present
    d = primed().detect(frame(with_active(exactly)))
    assert d.present and d.ready
    assert int(d.mask.sum()) == exactly


def test_a_pixel_is_active_from_pixel_delta_k_upwards():
    n = int(0.05 * 120 * 160)
    assert primed(pixel_delta_k=1.0).detect(frame(with_active(n, delta=1.0))).present
    assert not primed(pixel_delta_k=1.0).detect(frame(with_active(n, delta=0.99))).present


def test_cooler_pixels_count_as_active_too():
    n = int(0.05 * 120 * 160)
    assert primed().detect(frame(with_active(n, delta=-3.0))).present


def test_reference_advances_only_on_negative_frames():
    det = primed()
    n = int(0.06 * 120 * 160)
    person = with_active(n)
    assert det.detect(frame(person)).present
    # a positive frame does not become the reference: the same frame again is still positive
    assert det.detect(frame(person)).present
    assert det.detect(frame(person)).present
    # back to the old scene: negative, and that frame becomes the reference
    assert not det.detect(frame(np.full((120, 160), 20.0))).present
    # a slow drift below the threshold (0.3 K per frame < 0.5 K) advances the reference frame by frame ...
    for step in range(1, 6):
        d = det.detect(frame(np.full((120, 160), 20.0 + 0.3 * step)))
        assert not d.present
        assert d.extra["reference_updated"] is True
    # ... so 21.5 °C is now the reference and 20 °C differs by 1.5 K everywhere
    assert det.detect(frame(np.full((120, 160), 20.0))).present


def test_reset_makes_the_next_frame_the_reference():
    det = primed()
    det.reset()
    d = det.detect(frame(with_active(5000)))
    assert not d.present and not d.ready
    assert not det.detect(frame(with_active(5000))).present


def test_non_finite_frame_is_not_ready_and_does_not_become_the_reference():
    det = primed()
    bad = np.full((120, 160), 20.0, dtype=np.float32)
    bad[3, 4] = np.nan
    d = det.detect(frame(bad))
    assert not d.present and not d.ready and d.extra["invalid"]
    assert det.detect(frame(with_active(2000))).present  # still compares with the 20 °C reference


@pytest.mark.parametrize("shape", SIZES)
def test_every_frame_size_works(shape):
    det = make_detector(DetectorConfig(), "motion")
    h, w = shape
    assert not det.detect(frame(np.full(shape, 20.0))).present
    person = np.full(shape, 20.0, dtype=np.float32)
    person[h // 4: h // 2, w // 4: w // 2] = 32.0
    d = det.detect(frame(person))
    assert d.present and d.mask.shape == shape and d.people == 1
    assert int(d.mask.sum()) == (h // 2 - h // 4) * (w // 2 - w // 4)


def test_a_frame_size_change_starts_over():
    det = primed((120, 160))
    d = det.detect(frame(np.full((60, 80), 30.0)))
    assert not d.present and not d.ready


def test_a_positive_frame_reports_its_mask_and_no_blobs_the_zones_count_mask_pixels():
    det = primed()
    d = det.detect(frame(with_active(960)))
    assert d.present and d.people == 1
    assert d.blobs == () and d.labels is None
    assert int(d.mask.sum()) == 960


def test_returned_mask_is_not_overwritten_by_the_next_frame():
    det = primed()
    d1 = det.detect(frame(with_active(2000)))
    snapshot = d1.mask.copy()
    det.detect(frame(with_active(4000, delta=-5)))
    assert np.array_equal(d1.mask, snapshot)
