"""Mounting geometry: pixels to floor metres and back, and the expected size of a person per pixel."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gateway.geometry import floor_to_pixel, person_area_map, person_area_px, pixel_to_floor
from gateway.profile import MountingConfig

SHAPE = (120, 160)


@pytest.mark.parametrize("tilt", [0.0, 20.0, 45.0])
def test_pixel_floor_round_trip(tilt):
    m = MountingConfig(height_m=4.0, tilt_deg=tilt)
    for x, y in [(0.5, 0.5), (80, 60), (159.5, 119.5), (33.3, 77.7)]:
        fx, fy = pixel_to_floor(m, SHAPE, x, y)
        assert floor_to_pixel(m, SHAPE, fx, fy) == pytest.approx((x, y), abs=1e-6)


def test_straight_down_centre_is_under_the_camera_and_the_fov_is_right():
    m = MountingConfig(height_m=3.0)
    assert pixel_to_floor(m, SHAPE, 80, 60) == pytest.approx((0.0, 0.0), abs=1e-9)
    left, _ = pixel_to_floor(m, SHAPE, 0, 60)
    assert left == pytest.approx(-3.0 * math.tan(math.radians(28.5)))
    _, far = pixel_to_floor(m, SHAPE, 80, 0)  # the top of the image is forward (+y)
    assert far > 0


def test_above_the_horizon_is_an_error_and_sees_no_person():
    m = MountingConfig(height_m=3.0, tilt_deg=80.0)  # the top rows look above the horizon
    with pytest.raises(ValueError, match="horizon"):
        pixel_to_floor(m, SHAPE, 80, 0)
    assert person_area_px(m, SHAPE, 80, 0) == 0.0
    with pytest.raises(ValueError, match="behind"):
        floor_to_pixel(MountingConfig(height_m=3.0, tilt_deg=60.0), SHAPE, 0.0, -10.0)


def test_person_size_follows_the_mounting_height_like_the_synthetic_camera():
    # the synthetic camera's standing person at the image centre (docs/synthetic.md): 1009 px at 3 m,
    # 191 px at 5 m, 117 px at 6 m
    for height, synthetic in [(3.0, 1009), (5.0, 191), (6.0, 117)]:
        area = person_area_px(MountingConfig(height_m=height), SHAPE, 80, 60)
        assert area == pytest.approx(synthetic, rel=0.1)
    amap = person_area_map(MountingConfig(height_m=4.0, tilt_deg=30.0), SHAPE)
    assert amap.shape == SHAPE and amap.dtype == np.float32 and (amap > 0).all()
    assert amap[0, 80] < amap[100, 80]  # farther away (top rows) looks smaller


def test_with_geometry_a_small_warm_thing_is_not_a_person_but_a_far_person_is():
    from gateway.evaluation import evaluate
    from gateway.profile import load_profile

    far = load_profile(None, overrides=["mounting.height_m=7.0"])
    (score,) = evaluate(["synthetic:far-person"], ["presence"], far)  # the scenario is rendered at 7 m
    assert score.recordings[0].confusion.recall >= 0.995
    low = load_profile(None, overrides=["mounting.height_m=2.5"])
    (cat,) = evaluate(["synthetic:small-warm-object"], ["presence"], low)
    (no_geometry,) = evaluate(["synthetic:small-warm-object"], ["presence"], scenario_mounting=False)
    # under a 2.5 m mount the 218 px cat is far below any person (2176 px): not reported; without the
    # geometry it is (a small, warm, moving thing in a guarded area: the safe side of the error)
    assert cat.recordings[0].confusion.fpr <= 0.05 < no_geometry.recordings[0].confusion.fpr


def test_eval_gives_synthetic_inputs_their_scenes_mounting_when_the_profile_has_none():
    from gateway.evaluation import evaluate, scenario_mounting_config
    from gateway.profile import load_profile

    profile = load_profile(None)
    m = scenario_mounting_config("far-person", profile)
    assert (m.height_m, m.tilt_deg, m.hfov_deg) == (7.0, 0.0, 57.0)
    assert scenario_mounting_config("small-warm-object", profile).height_m == 3.0
    # square pixels like the synthetic camera: the same scale along x and y
    assert person_area_px(m, SHAPE, 80, 60) == pytest.approx(person_area_px(
        MountingConfig(height_m=7.0, vfov_deg=m.vfov_deg), SHAPE, 80, 60))
    notes: list[str] = []
    scores = evaluate(["synthetic:small-warm-object", "synthetic:small-person", "synthetic:far-person"],
                      ["presence"], notes=notes)
    assert any("scene's own mounting geometry" in n for n in notes)
    cat, small, far = scores[0].recordings
    # the 218 px cat under the scene's 3 m mount is below a third of the smallest adult there (1015 px):
    # only frames of its entry and exit through the image edge are reported (an edge sliver; leaving across
    # the top-right corner it shows a person's shoulder width along the two edges)
    assert cat.confusion.fpr <= 0.02
    # the high-mount people are measured with their own geometry (5 m, 7 m) and all of them are seen
    assert small.confusion.recall >= 0.995 and far.confusion.recall >= 0.995


def test_polygon_masks_are_shared_read_only_and_large_frames_are_not_cached():
    from gateway.geometry import polygon_mask, polygon_mask_cache_size

    square = [(10, 10), (20, 10), (20, 20), (10, 20)]
    a, b = polygon_mask(square, (60, 80)), polygon_mask(list(square), (60, 80))
    assert a is b and not a.flags.writeable
    before = polygon_mask_cache_size()
    big = polygon_mask(square, (2000, 2000))
    assert big.sum() == 100 and polygon_mask_cache_size() == before


def test_zones_still_offers_polygon_mask_and_max_zones_from_their_homes():
    import gateway.config
    import gateway.geometry
    import gateway.telegram
    import gateway.zones

    assert gateway.zones.polygon_mask is gateway.geometry.polygon_mask
    assert gateway.zones.MAX_ZONES is gateway.telegram.MAX_ZONES is gateway.config.MAX_ZONES
