"""Hybrid: Method B then Method A on every frame; positive when either is (A or B)."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.detection import make_detector
from gateway.detection.hybrid import HybridDetector
from gateway.detection.motion import MotionDetector
from gateway.detection.regions import RegionsDetector
from gateway.frame import Frame
from gateway.profile import DetectorConfig


def frame(pixels: np.ndarray, seq: int = 0) -> Frame:
    return Frame(pixels=np.asarray(pixels, dtype=np.float32), seq=seq, t=seq / 8.7)


def scene(kind: str) -> np.ndarray:
    px = np.full((120, 160), 20.0, dtype=np.float32)
    if kind == "moving_small":  # 6 % of the pixels changed by 2 K: A fires, B does not
        px[:, :12] = 22.0
    elif kind == "warm_quadrant":  # a quadrant 10 K warmer: B fires (and A, being a change)
        px[:60, :80] = 30.0
    return px


def test_hybrid_is_a_or_b_on_every_frame_of_a_sequence():
    rng = np.random.default_rng(7)
    kinds = ["empty", "moving_small", "warm_quadrant"]
    sequence = [kinds[i] for i in rng.integers(0, 3, size=60)]
    hybrid = HybridDetector.from_config(DetectorConfig())
    motion = MotionDetector.from_config(DetectorConfig())
    regions = RegionsDetector.from_config(DetectorConfig())
    for seq, kind in enumerate(sequence):
        px = scene(kind) + rng.normal(0, 0.05, (120, 160)).astype(np.float32)
        h = hybrid.detect(frame(px, seq))
        a = motion.detect(frame(px, seq))
        b = regions.detect(frame(px, seq))
        assert h.present == (a.present or b.present), (seq, kind)
        assert h.regions == b.regions
        assert np.array_equal(h.mask, a.mask | b.mask)


def test_b_alone_makes_the_hybrid_positive():
    det = HybridDetector.from_config(DetectorConfig())
    warm = scene("warm_quadrant")
    det.detect(frame(warm))  # A takes the warm scene as reference: only B can see it now
    d = det.detect(frame(warm))
    assert d.present and not d.extra["motion_present"] and d.extra["regions_present"]
    assert d.regions == (True, False, False, False)
    assert d.mask[:60, :80].all() and not d.mask[60:, :].any() and d.people == 1


def test_a_alone_makes_the_hybrid_positive():
    det = HybridDetector.from_config(DetectorConfig())
    det.detect(frame(scene("empty")))
    d = det.detect(frame(scene("moving_small")))
    assert d.present and d.extra["motion_present"] and not d.extra["regions_present"]
    assert d.people == 1 and d.blobs == ()


def test_motion_reference_keeps_advancing_while_b_is_positive():
    det = HybridDetector.from_config(DetectorConfig())
    warm = scene("warm_quadrant")
    det.detect(frame(warm))
    # B is positive on every frame; A sees 0.3 K steps (below 0.5 K) and stays negative only if its
    # reference follows each frame (a stale reference would see 0.6 K, 0.9 K ... and fire)
    for step in range(1, 5):
        d = det.detect(frame(warm + 0.3 * step))
        assert d.extra["regions_present"] and not d.extra["motion_present"], step


def test_first_frame_is_not_ready():
    d = HybridDetector.from_config(DetectorConfig()).detect(frame(scene("warm_quadrant")))
    assert d.present and not d.ready


@pytest.mark.parametrize("shape", [(12, 16), (24, 32), (60, 80), (120, 160), (121, 161)])
def test_every_frame_size_works(shape):
    det = make_detector(DetectorConfig(), "hybrid")
    h, w = shape
    assert not det.detect(frame(np.full(shape, 20.0))).present
    px = np.full(shape, 20.0, dtype=np.float32)
    px[h // 2:, w // 2:] = 30.0
    d = det.detect(frame(px))
    assert d.present and d.mask.shape == shape and d.regions[3]
    assert d.mask[h // 2:, w // 2:].all()


def test_zones_count_the_reference_detectors_positives_in_the_right_quadrant():
    from gateway.profile import ZoneSetConfig
    from gateway.zones import ZoneMap

    zones = ZoneMap([ZoneSetConfig(name="quadrants", preset="quadrants")])
    px = np.full((120, 160), 20.0, dtype=np.float32)
    for kind in ("regions", "hybrid", "motion"):
        det = make_detector(DetectorConfig(), kind)
        det.detect(frame(px))
        person = px.copy()
        person[65:120, 90:160] = 34.0  # most of the bottom right quadrant: B and A both fire
        d = det.detect(frame(person, 1))
        assert d.present, kind
        occupied = [z.occupied for z in zones.update(d).zones(0)]
        assert occupied == [False, False, False, True], kind
