"""Blobs: hysteresis components, statistics, label image, people by area, polygon masks, sizes."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.detection.blobs import (
    dilate8,
    extract_blobs,
    find_blobs,
    hysteresis_labels,
    label8,
    min_blob_px,
    people_in_area,
    polygon_mask,
)


def test_minimum_blob_size_is_relative_to_the_frame_with_a_floor():
    assert min_blob_px((120, 160), 0.005) == 96
    assert min_blob_px((60, 80), 0.005) == 24
    assert min_blob_px((12, 16), 0.005) == 2  # 0.96 px -> the floor
    assert min_blob_px((12, 16), 0.005, floor_px=1) == 1


@pytest.mark.parametrize(("areas", "people"), [(0.3, 1), (1.0, 1), (1.5, 1), (1.6, 2), (2.0, 2), (2.6, 3), (4.0, 4)])
def test_people_split_by_area(areas, people):
    assert people_in_area(int(areas * 1000), 1000.0) == people


def test_hysteresis_keeps_only_components_that_contain_a_seed():
    low = np.zeros((10, 10), dtype=bool)
    low[1:3, 1:3] = True  # seeded
    low[6:9, 6:9] = True  # not seeded
    seeds = np.zeros_like(low)
    seeds[2, 2] = True
    labels, n = hysteresis_labels(low, seeds)
    assert n == 1
    assert labels[1, 1] == 1 and labels[7, 7] == 0


def test_diagonal_neighbours_are_one_blob():
    low = np.eye(6, dtype=bool)
    labels, n = hysteresis_labels(low, low)
    assert n == 1


def test_blob_statistics_and_labels_mark_exactly_its_pixels():
    px = np.full((20, 30), 20.0, dtype=np.float32)
    px[5:9, 10:16] = 30.0
    px[6, 12] = 35.0
    px[15:18, 2:4] = 25.0
    fg = px > 22
    labels, n = hysteresis_labels(fg, fg)
    labels, blobs = extract_blobs(px, labels, n, min_px=3, person_area_px=24.0)
    big, small = blobs  # largest first
    assert big.area == 24 and big.label == 1
    assert big.centroid == pytest.approx((12.5, 6.5))
    assert big.bbox == (10, 5, 16, 9)
    assert big.peak_c == pytest.approx(35.0)
    assert big.mean_c == pytest.approx((23 * 30 + 35) / 24)
    assert small.area == 6 and small.people == 1
    for b in blobs:
        assert (labels == b.label).sum() == b.area
    assert set(np.unique(labels)) == {0, 1, 2}


def test_blobs_below_the_minimum_or_too_cold_are_dropped_and_unlabelled():
    px = np.full((20, 30), 20.0, dtype=np.float32)
    px[2:8, 2:8] = 30.0
    px[12:14, 20:22] = 40.0  # 4 px
    px[12:18, 10:16] = 22.5  # big but lukewarm
    fg = px > 21
    labels, blobs = find_blobs(px, fg, fg, min_px=5, person_area_px=36.0, min_peak_c=25.0)
    assert [b.area for b in blobs] == [36]
    assert labels[13, 21] == 0 and labels[14, 12] == 0
    assert (labels == 1).sum() == 36


def test_find_blobs_in_a_window_reports_frame_coordinates():
    px = np.full((120, 160), 20.0, dtype=np.float32)
    px[100:110, 140:150] = 30.0
    fg = px > 25
    labels, (blob,) = find_blobs(px, fg, fg, min_px=10, person_area_px=100.0)
    assert blob.bbox == (140, 100, 150, 110)
    assert blob.centroid == pytest.approx((144.5, 104.5))
    assert (labels == blob.label).sum() == 100 and labels[105, 145] == blob.label


def test_empty_mask_gives_no_blobs():
    px = np.zeros((12, 16), dtype=np.float32)
    labels, blobs = find_blobs(px, px > 1, px > 1, min_px=2, person_area_px=10.0)
    assert blobs == [] and not labels.any()


def test_dilate8_grows_by_one_pixel_in_every_direction():
    m = np.zeros((5, 5), dtype=bool)
    m[2, 2] = True
    out = dilate8(m)
    assert out.sum() == 9 and out[1:4, 1:4].all()
    edge = np.zeros((3, 3), dtype=bool)
    edge[0, 0] = True
    assert dilate8(edge).sum() == 4


def test_polygon_mask_covers_pixel_centres_inside():
    m = polygon_mask((10, 10), [[(2, 2), (6, 2), (6, 6), (2, 6)]])
    assert m.sum() == 16 and m[2:6, 2:6].all()
    tri = polygon_mask((10, 10), [[(0, 0), (10, 0), (0, 10)]])
    assert tri[0, 0] and not tri[9, 9]
    assert not polygon_mask((4, 4), []).any()
    with pytest.raises(ValueError):
        polygon_mask((4, 4), [[(0, 0), (1, 1)]])


def test_opencv_and_scipy_labelling_give_the_same_partition():
    rng = np.random.default_rng(3)
    for shape in [(12, 16), (60, 80), (120, 160)]:
        mask = rng.random(shape) > 0.6
        a, na = label8(mask, use_opencv=False)
        b, nb = label8(mask, use_opencv=True)
        assert na == nb
        # same components: every scipy label maps to exactly one OpenCV label and back
        pairs = set(zip(a[mask].tolist(), b[mask].tolist(), strict=True))
        assert len(pairs) == na and not (a[~mask].any() or b[~mask].any())
