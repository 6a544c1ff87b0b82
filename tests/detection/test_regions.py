"""Method B (regions): a region fires when its mean is 20 % above the frame mean, in °C."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.detection import make_detector
from gateway.detection.regions import RegionsDetector, grid_edges
from gateway.frame import Frame
from gateway.profile import DetectorConfig

SIZES = [(12, 16), (24, 32), (60, 80), (120, 160), (121, 161)]


def frame(pixels: np.ndarray) -> Frame:
    return Frame(pixels=np.asarray(pixels, dtype=np.float32), seq=1, t=0.0)


def quadrant_at(temp_c: float, quadrant: int = 3, shape=(120, 160), base: float = 20.0) -> np.ndarray:
    h, w = shape
    px = np.full(shape, base, dtype=np.float32)
    r, c = divmod(quadrant, 2)
    px[r * (h // 2):(r + 1) * (h // 2) if r == 0 else h, c * (w // 2):(c + 1) * (w // 2) if c == 0 else w] = temp_c
    return px


def test_a_quadrant_at_26_c_in_a_20_c_frame_fires():
    # frame mean = (3 × 20 + 26) / 4 = 21.5 °C; 1.2 × 21.5 = 25.8 °C <= 26 °C
    d = RegionsDetector.from_config(DetectorConfig()).detect(frame(quadrant_at(26.0, quadrant=3)))
    assert d.present
    assert d.regions == (False, False, False, True)
    assert d.mask[60:, 80:].all() and not d.mask[:60].any() and not d.mask[:, :80].any()
    assert len(d.blobs) == 1 and d.blobs[0].bbox == (80, 60, 160, 120) and d.blobs[0].area == 80 * 60
    assert d.blobs[0].mean_c == pytest.approx(26.0)
    assert (d.labels == d.blobs[0].label).sum() == 80 * 60


def test_a_quadrant_at_25_c_in_a_20_c_frame_does_not_fire():
    # frame mean = 21.25 °C; 1.2 × 21.25 = 25.5 °C > 25 °C
    d = RegionsDetector.from_config(DetectorConfig()).detect(frame(quadrant_at(25.0, quadrant=0)))
    assert not d.present
    assert d.regions == (False,) * 4
    assert not d.mask.any() and d.blobs == ()


@pytest.mark.parametrize("quadrant", range(4))
def test_each_quadrant_is_numbered_row_major_from_the_top_left(quadrant):
    d = RegionsDetector.from_config(DetectorConfig()).detect(frame(quadrant_at(30.0, quadrant=quadrant)))
    assert d.regions == tuple(i == quadrant for i in range(4))


def test_the_rule_is_exactly_the_ratio_threshold():
    px = np.full((120, 160), 20.0, dtype=np.float32)
    # make the frame mean exactly 25 °C with one quadrant at 30: then the threshold is exactly 30 °C
    px[:] = 70.0 / 3.0
    px[:60, :80] = 30.0
    d = RegionsDetector.from_config(DetectorConfig()).detect(frame(px))
    assert d.extra["frame_mean_c"] == pytest.approx(25.0, abs=1e-4)
    assert d.present == (d.extra["region_means_c"][0] >= 1.2 * d.extra["frame_mean_c"])


def test_in_kelvin_the_same_scene_would_never_fire():
    # documented reason for °C: 26 °C over 20 °C is only 2 % more in kelvin
    kelvin = quadrant_at(26.0) + 273.15
    assert not RegionsDetector.from_config(DetectorConfig()).detect(frame(kelvin)).present


def test_the_grid_size_comes_from_the_profile():
    det = RegionsDetector.from_config(DetectorConfig(regions={"rows": 3, "cols": 4}))
    px = np.full((120, 160), 20.0, dtype=np.float32)
    px[40:80, 80:120] = 40.0  # region row 1, column 2
    d = det.detect(frame(px))
    assert d.regions == tuple(i == 1 * 4 + 2 for i in range(12))


def test_grid_remainders_go_to_the_last_regions():
    assert list(grid_edges(121, 2)) == [0, 60]
    assert list(grid_edges(161, 2)) == [0, 80]
    assert list(grid_edges(10, 3)) == [0, 3, 6]
    with pytest.raises(ValueError):
        grid_edges(3, 4)


@pytest.mark.parametrize("shape", SIZES)
def test_every_frame_size_works(shape):
    det = make_detector(DetectorConfig(), "regions")
    h, w = shape
    assert not det.detect(frame(np.full(shape, 20.0))).present
    px = np.full(shape, 20.0, dtype=np.float32)
    px[h // 2:, w // 2:] = 30.0
    d = det.detect(frame(px))
    assert d.present and d.regions == (False, False, False, True)
    assert d.mask.shape == shape
    assert d.mask.sum() == (h - h // 2) * (w - w // 2)
    assert d.blobs[0].bbox == (w // 2, h // 2, w, h)


def test_non_finite_frame_is_not_ready():
    px = np.full((120, 160), 20.0, dtype=np.float32)
    px[0, 0] = np.inf
    d = RegionsDetector.from_config(DetectorConfig()).detect(frame(px))
    assert not d.present and not d.ready


def test_the_documented_defaults_are_the_schemas():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "detection.md").read_text()
    config = DetectorConfig()
    for section in ("motion", "regions"):
        for key, value in getattr(config, section).model_dump().items():
            assert f"| `detector.{section}.{key}` | {value} |" in doc, f"detector.{section}.{key}"
