"""Zones: rasterised outlines, occupancy by blob pixels or mask pixels, people per zone, fence crossings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.detection import Blob, Detection
from gateway.profile import FenceConfig, ZoneConfig, ZoneSetConfig, load_profile
from gateway.zones import ZoneMap, default_min_blob_px, polygon_mask, zone_specs

SHAPE = (120, 160)


def zset(*zones: ZoneConfig, name: str = "s", preset: str | None = None) -> ZoneSetConfig:
    return ZoneSetConfig(name=name, zones=list(zones), preset=preset)


def detection_with_blobs(shape, blobs: list[tuple[tuple[int, int, int, int], int, int]]) -> Detection:
    """blobs: ((x0, y0, x1, y1), people, track_id) as filled rectangles."""
    labels = np.zeros(shape, dtype=np.int32)
    out = []
    for i, ((x0, y0, x1, y1), people, track) in enumerate(blobs, start=1):
        labels[y0:y1, x0:x1] = i
        area = (x1 - x0) * (y1 - y0)
        out.append(Blob(label=i, area=area, centroid=((x0 + x1) / 2, (y0 + y1) / 2), bbox=(x0, y0, x1, y1),
                        peak_c=34.0, mean_c=32.0, people=people, track_id=track))
    return Detection(present=bool(out), mask=labels > 0, blobs=tuple(out), labels=labels,
                     people=sum(b.people for b in out))


def tracked_blob_at(shape, x: float, y: float, track: int = 7) -> Detection:
    labels = np.zeros(shape, dtype=np.int32)
    xi, yi = int(x), int(y)
    labels[max(0, yi - 2):yi + 2, max(0, xi - 2):xi + 2] = 1
    blob = Blob(label=1, area=int((labels == 1).sum()), centroid=(x, y), bbox=(xi - 2, yi - 2, xi + 2, yi + 2),
                peak_c=34.0, mean_c=33.0, track_id=track)
    return Detection(present=True, mask=labels > 0, blobs=(blob,), labels=labels, people=1)


def test_a_rect_covers_exactly_the_pixels_between_its_edges():
    mask = polygon_mask([(10, 20), (30, 20), (30, 25), (10, 25)], SHAPE)
    expected = np.zeros(SHAPE, dtype=bool)
    expected[20:25, 10:30] = True
    assert np.array_equal(mask, expected)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-5, 25), st.floats(-5, 20)), min_size=3, max_size=7))
def test_polygon_mask_agrees_with_a_per_pixel_even_odd_test(points):
    shape = (15, 20)
    mask = polygon_mask(points, shape)
    for r in range(shape[0]):
        for c in range(shape[1]):
            x, y = c + 0.5, r + 0.5
            inside = False
            for (xi, yi), (xj, yj) in zip(points, points[1:] + points[:1], strict=True):
                if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
                    inside = not inside
            assert mask[r, c] == inside


def test_normalised_coordinates_scale_to_the_frame_size():
    zm = ZoneMap([zset(ZoneConfig(name="left", role="protective", rect=(0, 0, 0.5, 1), normalized=True))])
    for shape in ((120, 160), (12, 16), (24, 32)):
        (s,) = zm.resolve(shape)
        assert s.zones[0].pixels == shape[0] * shape[1] // 2


def test_quadrants_preset_gives_four_protective_zones_row_major():
    specs = zone_specs(zset(preset="quadrants", name="quadrants"))
    assert [s.name for s in specs] == ["q0", "q1", "q2", "q3"]
    assert {s.role for s in specs} == {"protective"}
    zm = ZoneMap([zset(preset="quadrants")])
    (s,) = zm.resolve(SHAPE)
    # a blob in the bottom-right quadrant occupies q3 only
    occ = zm.update(detection_with_blobs(SHAPE, [((120, 90, 130, 100), 1, 0)]))
    assert [z.occupied for z in occ.zones(0)] == [False, False, False, True]
    assert all(z.pixels == 80 * 60 for z in s.zones)


def test_paper_quadrants_profile_resolves_to_the_four_quadrants():
    profile = load_profile("profiles/paper-quadrants.yaml")
    sets = profile.zone_set_list()
    assert [s.name for s in zone_specs(sets[0])] == ["q0", "q1", "q2", "q3"]


def test_default_minimum_blob_is_relative_to_the_frame_and_at_least_one_pixel():
    assert default_min_blob_px((120, 160)) == 38
    assert default_min_blob_px((12, 16)) == 1
    assert default_min_blob_px((60, 80)) == 10


def test_a_blob_occupies_a_zone_only_with_enough_of_its_pixels_inside():
    zm = ZoneMap([zset(ZoneConfig(name="robot", role="protective", rect=(100, 0, 160, 120)))])
    # 6x6 blob straddling the edge at x=100: 3 columns inside = 18 px < 38
    occ = zm.update(detection_with_blobs(SHAPE, [((97, 50, 103, 56), 1, 0)]))
    assert not occ.zones(0)[0].occupied
    assert occ.zones(0)[0].pixels == 18
    # 10x10 blob fully inside: 100 px
    occ = zm.update(detection_with_blobs(SHAPE, [((110, 50, 120, 60), 1, 0)]))
    assert occ.zones(0)[0].occupied
    assert occ.zones(0)[0].position == (115.0, 55.0)


def test_per_zone_minimum_blob_pixels_override_the_default():
    zm = ZoneMap([zset(ZoneConfig(name="robot", role="protective", rect=(100, 0, 160, 120), min_blob_px=10))])
    occ = zm.update(detection_with_blobs(SHAPE, [((97, 50, 103, 56), 1, 0)]))
    assert occ.zones(0)[0].occupied


def test_two_small_blobs_do_not_add_up_to_occupy_a_zone():
    zm = ZoneMap([zset(ZoneConfig(name="z", role="warning", rect=(0, 0, 20, 20)))])
    occ = zm.update(detection_with_blobs(SHAPE, [((0, 0, 5, 5), 1, 0), ((10, 10, 15, 15), 1, 0)]))
    assert not occ.zones(0)[0].occupied


def test_people_are_counted_per_zone_and_per_set():
    zm = ZoneMap([zset(ZoneConfig(name="a", role="protective", rect=(0, 0, 80, 120)),
                       ZoneConfig(name="b", role="warning", rect=(80, 0, 160, 120)),
                       ZoneConfig(name="all", role="monitor", rect=(0, 0, 160, 120)))])
    occ = zm.update(detection_with_blobs(SHAPE, [((10, 10, 20, 20), 2, 0), ((100, 10, 110, 20), 1, 0),
                                                 ((40, 60, 50, 70), 1, 0)]))
    assert [z.people for z in occ.zones(0)] == [3, 1, 4]
    assert occ.set_people == (4,)
    assert occ.people == 4


def test_a_mask_without_blobs_occupies_a_zone_with_enough_mask_pixels():
    zm = ZoneMap([zset(ZoneConfig(name="q", role="protective", rect=(0, 0, 80, 60)),
                       ZoneConfig(name="r", role="protective", rect=(80, 0, 160, 60)))])
    mask = np.zeros(SHAPE, dtype=bool)
    mask[10:20, 10:20] = True  # 100 px in q
    mask[0:3, 100:110] = True  # 30 px in r (< 38)
    occ = zm.update(Detection(present=True, mask=mask, people=1))
    assert [z.occupied for z in occ.zones(0)] == [True, False]
    assert occ.zones(0)[0].people == 1
    assert occ.set_people == (1,)


def test_every_zone_set_is_evaluated_on_every_frame():
    zm = ZoneMap([zset(ZoneConfig(name="left", role="protective", rect=(0, 0, 80, 120)), name="a"),
                  zset(ZoneConfig(name="right", role="protective", rect=(80, 0, 160, 120)), name="b")])
    occ = zm.update(detection_with_blobs(SHAPE, [((100, 10, 110, 20), 1, 0)]))
    assert occ.zones(0)[0].occupied is False
    assert occ.zones(1)[0].occupied is True


def test_a_zone_outside_the_frame_is_reported_as_a_problem():
    zm = ZoneMap([zset(ZoneConfig(name="far", role="protective", rect=(500, 500, 600, 600)))])
    (s,) = zm.resolve(SHAPE)
    assert "cover no pixel" in s.problem()
    assert "no zones" in ZoneMap([zset()]).resolve(SHAPE)[0].problem()


FENCE = FenceConfig(name="door", line=((60, 0), (60, 120)))


def test_a_track_crossing_the_fence_counts_once_per_direction():
    zm = ZoneMap([zset(ZoneConfig(name="z", role="monitor", rect=(0, 0, 10, 10)))], [FENCE])
    xs = [20, 40, 55, 65, 80, 90]  # walks left to right: into the cell ("in" is the right-hand side)
    crossings = []
    for x in xs:
        occ = zm.update(tracked_blob_at(SHAPE, x, 50))
        crossings += occ.crossings
    assert [c.direction for c in crossings] == ["in"]
    assert occ.fences[0].inward == 1 and occ.fences[0].outward == 0
    for x in (70, 50, 30):
        occ = zm.update(tracked_blob_at(SHAPE, x, 50))
    assert (occ.fences[0].inward, occ.fences[0].outward) == (1, 1)


def test_passing_beyond_the_end_of_the_fence_segment_is_no_crossing():
    short = FenceConfig(name="gate", line=((60, 0), (60, 40)))
    zm = ZoneMap([zset(ZoneConfig(name="z", role="monitor", rect=(0, 0, 10, 10)))], [short])
    for x in (40, 55, 65, 80):
        occ = zm.update(tracked_blob_at(SHAPE, x, 80))
    assert (occ.fences[0].inward, occ.fences[0].outward) == (0, 0)


def test_untracked_blobs_never_count_as_crossings():
    zm = ZoneMap([zset(ZoneConfig(name="z", role="monitor", rect=(0, 0, 10, 10)))], [FENCE])
    for x in (40, 80):
        occ = zm.update(tracked_blob_at(SHAPE, x, 50, track=0))
    assert occ.crossings == ()
    assert (occ.fences[0].inward, occ.fences[0].outward) == (0, 0)


@pytest.mark.parametrize("shape", [(12, 16), (24, 32), (60, 80), (120, 160)])
def test_zones_work_at_every_sensor_resolution(shape):
    zm = ZoneMap([zset(preset="quadrants")])
    h, w = shape
    occ = zm.update(detection_with_blobs(shape, [((0, 0, max(1, w // 4), max(1, h // 4)), 1, 0)]))
    assert occ.zones(0)[0].occupied
    assert not any(z.occupied for z in occ.zones(0)[1:])


def test_a_quadrants_preset_refuses_zone_names_it_uses_itself():
    from gateway.profile import ProfileError, profile_from_dict
    with pytest.raises(ProfileError, match=r"zones\[0\]\.name: 'q1' is taken by preset quadrants"):
        profile_from_dict({"zone_sets": [{"name": "a", "preset": "quadrants",
                                          "zones": [{"name": "q1", "role": "warning", "rect": [0, 0, 1, 1]}]}]})


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(1.0, 159.0).filter(lambda x: abs(x - 60.0) > 0.01), min_size=2, max_size=30))
def test_net_crossings_of_a_full_height_fence_equal_the_net_change_of_side(xs):
    zm = ZoneMap([zset(ZoneConfig(name="z", role="monitor", rect=(0, 0, 10, 10)))], [FENCE])
    for x in xs:
        occ = zm.update(tracked_blob_at(SHAPE, x, 50))
    inside = [x > 60.0 for x in xs]  # "in" is right of a line drawn top to bottom
    changes = [b - a for a, b in zip(inside, inside[1:], strict=False)]
    assert occ.fences[0].inward == changes.count(1)
    assert occ.fences[0].outward == changes.count(-1)


def test_the_default_threshold_is_never_above_the_smallest_person_the_detector_reports():
    cfg = [zset(ZoneConfig(name="robot", role="protective", rect=(100, 0, 160, 120)),
                ZoneConfig(name="set", role="protective", rect=(0, 0, 50, 50), min_blob_px=30))]
    assert ZoneMap(cfg).resolve(SHAPE)[0].zones[0].min_blob_px == 38
    small = ZoneMap(cfg, person_px=lambda shape: 20).resolve(SHAPE)[0].zones
    assert small[0].min_blob_px == 20 and small[1].min_blob_px == 30  # an explicit threshold stays
    assert ZoneMap(cfg, person_px=lambda shape: 500).resolve(SHAPE)[0].zones[0].min_blob_px == 38
