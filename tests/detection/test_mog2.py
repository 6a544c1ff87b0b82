"""The OpenCV MOG2 baseline: the interface, an entering person, no alarm on an empty scene, its known weakness."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.detection import make_detector
from gateway.detection.mog2 import Mog2Detector
from gateway.frame import Frame
from gateway.profile import DetectorConfig
from tests.detection.test_presence import Scene  # noqa: E402


def warmed(shape=(120, 160)):
    det = Mog2Detector.from_config(DetectorConfig())
    scene = Scene(shape)
    out = [det.detect(scene.frame()) for _ in range(30)]
    return det, scene, out


def test_registered_as_kind_mog2_with_the_detector_interface():
    det = make_detector(DetectorConfig(kind="mog2"))
    assert isinstance(det, Mog2Detector) and det.name == "mog2"
    det.reset()


def test_empty_scene_gives_no_detection():
    _, _, out = warmed()
    assert not any(d.present for d in out[2:])
    assert out[-1].ready


@pytest.mark.parametrize("shape", [(12, 16), (60, 80), (120, 160)])
def test_a_person_walking_in_is_detected_with_blobs_and_labels(shape):
    det, scene, _ = warmed(shape)
    h, w = shape
    d = det.detect(scene.frame(people=[(0.5 * w, 0.5 * h)]))
    assert d.present and d.blobs
    b = d.blobs[0]
    assert (d.labels == b.label).sum() == b.area
    assert b.peak_c == pytest.approx(34.0, abs=0.5)


def test_a_person_who_stays_still_is_learned_away_by_mog2():
    # the baseline's weakness that the presence detector fixes (docs/detection.md)
    det, scene, _ = warmed()
    out = [det.detect(scene.frame(people=[(60.0, 60.0)])) for _ in range(800)]
    assert out[0].present
    assert not out[-1].present


def test_corrupt_frame_is_not_ready():
    det, scene, _ = warmed()
    bad = scene.frame().pixels.copy()
    bad[0, 0] = np.inf
    d = det.detect(Frame(pixels=bad, seq=1, t=1.0))
    assert not d.ready and not d.present
