"""The `presence` detector: still people, start-up presence, FFC, the centre case, counting, equipment, drift."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.detection import make_detector
from gateway.detection.presence import PresenceConfig, PresenceDetector
from gateway.frame import Frame
from gateway.profile import DetectorConfig
from gateway.recording import load_recording

FPS = 8.7
AMBIENT = 22.0
SIZES = [(12, 16), (24, 32), (60, 80), (120, 160)]


class Scene:
    """A small work cell: ambient floor, sensor noise, optional drift, people as warm ellipses."""

    def __init__(self, shape=(120, 160), noise_k=0.05, seed=1):
        self.shape = shape
        rng = np.random.default_rng(seed)
        self.noise = rng.normal(0, noise_k, size=(97, *shape)).astype(np.float32)  # cycled, cheap
        self.base = np.full(shape, AMBIENT, dtype=np.float32)
        self.yy, self.xx = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float32)
        h, w = shape
        self.radius = (0.12 * w, 0.16 * h)  # a standing person seen from 3 m: ~5 % of the frame
        self.n = 0

    def person(self, px, x, y, body_c=30.0, head_c=34.0, scale=1.0):
        rx, ry = self.radius[0] * scale, self.radius[1] * scale
        d = ((self.xx - x) / rx) ** 2 + ((self.yy - y) / ry) ** 2
        px[d <= 1.0] = body_c
        px[d <= 0.2] = head_c
        return px

    def frame(self, people=(), offset_k=0.0, extra=None, **flags) -> Frame:
        px = self.base + self.noise[self.n % len(self.noise)] + np.float32(offset_k)
        for p in people:
            self.person(px, *p) if isinstance(p, tuple) else self.person(px, **p)
        if extra is not None:
            extra(px)
        f = Frame(pixels=px, seq=self.n, t=self.n / FPS, **flags)
        self.n += 1
        return f


def run(det, scene, n, **kw):
    return [det.detect(scene.frame(**kw)) for _ in range(n)]


def warmed(shape=(120, 160), **cfg) -> tuple[PresenceDetector, Scene]:
    det = PresenceDetector.from_config(DetectorConfig(presence=PresenceConfig(**cfg)))
    scene = Scene(shape)
    out = run(det, scene, 12)
    assert out[-1].ready and not out[-1].present
    return det, scene


def walk(x0, x1, y, frames):
    return [(float(x), float(y)) for x in np.linspace(x0, x1, frames)]


def test_registered_as_kind_presence_with_the_detector_interface():
    det = make_detector(DetectorConfig(kind="presence"))
    assert isinstance(det, PresenceDetector) and det.name == "presence"
    det.reset()


def test_empty_scene_is_clear_and_ready_after_a_short_warm_up():
    det = PresenceDetector.from_config(DetectorConfig())
    scene = Scene()
    out = run(det, scene, 60)
    assert not out[0].ready  # warming up: the safety logic holds STOP
    first_ready = next(i for i, d in enumerate(out) if d.ready)
    assert first_ready <= 10
    assert not any(d.present for d in out)
    assert det.noise_sigma_k == pytest.approx(0.05, rel=0.35)  # measured from the frames


@pytest.mark.parametrize("shape", SIZES)
def test_a_person_walking_in_is_detected_on_the_frame_that_shows_it_at_every_size(shape):
    det, scene = warmed(shape)
    h, w = shape
    d = det.detect(scene.frame(people=[(0.5 * w, 0.5 * h)]))
    assert d.present and d.people == 1 and d.ready
    (blob,) = d.blobs
    assert blob.centroid == pytest.approx((0.5 * w - 0.5, 0.5 * h - 0.5), abs=0.1 * w)
    assert (d.labels == blob.label).sum() == blob.area
    assert blob.peak_c == pytest.approx(34.0, abs=0.3)


def test_person_standing_still_for_ten_minutes_stays_detected():
    det, scene = warmed()
    for x, y in walk(-20, 60, 60, 25):  # enters from the left edge
        det.detect(scene.frame(people=[(x, y)]))
    frames = int(10 * 60 * FPS)
    ids = set()
    for i in range(frames):
        drift = 1.0 * i / frames  # the room warms by 1 K meanwhile
        d = det.detect(scene.frame(people=[(60.0, 60.0)], offset_k=drift))
        assert d.present and d.people == 1, f"lost the still person at {i / FPS:.0f} s"
        ids.add(d.blobs[0].track_id)
    assert len(ids) == 1


def test_person_sitting_still_at_low_contrast_on_a_16x12_sensor_stays_detected():
    det = PresenceDetector.from_config(DetectorConfig())
    scene = Scene((12, 16), noise_k=0.3)  # like the MLX90641 recording: 0.3 K noise, 2.5-3.5 K contrast
    run(det, scene, 20)
    for x in np.linspace(16, 2, 10):
        det.detect(scene.frame(people=[dict(x=x, y=5.0, body_c=24.5, head_c=25.5)]))
    missed = sum(not det.detect(scene.frame(people=[dict(x=2.0, y=5.0, body_c=24.5, head_c=25.5)])).present
                 for _ in range(int(3 * 60 * 15.6)))
    assert missed <= 2


def test_person_present_at_start_up_is_detected_from_the_first_frame():
    det = PresenceDetector.from_config(DetectorConfig())
    scene = Scene()
    out = []
    for i in range(80):  # a real person is never perfectly still: a little sway
        out.append(det.detect(scene.frame(people=[(60 + 1.5 * np.sin(i / 3), 60.0)])))
    assert all(d.present for d in out)
    assert not out[0].ready
    assert out[-1].ready and out[-1].people == 1
    for x, y in walk(60, 130, 60, 20):  # then walks away: followed, and no ghost where it stood
        d = det.detect(scene.frame(people=[(x, y)]))
        assert d.present
    for _ in range(10):
        d = det.detect(scene.frame())
    assert not d.present


def test_person_present_at_start_who_leaves_leaves_no_ghost():
    det = PresenceDetector.from_config(DetectorConfig())
    scene = Scene()
    run(det, scene, 3, people=[(60.0, 60.0)])
    out = run(det, scene, 30)
    assert not any(d.present for d in out[2:])


def test_warm_equipment_present_at_start_up_is_learned_and_ready_follows():
    def monitor(px):
        px[100:114, 40:58] = 35.0

    det = PresenceDetector.from_config(DetectorConfig())
    scene = Scene()
    out = run(det, scene, 60, extra=monitor)
    assert not any(d.present for d in out)  # smaller than half a person: held, not called a person
    assert not out[5].ready  # ... but the detector is not ready until it is resolved
    learned_at = next(i for i, d in enumerate(out) if d.ready)
    assert learned_at / FPS <= PresenceConfig().learn_static_s + 0.5
    d = det.detect(scene.frame(people=[(100.0, 50.0)], extra=monitor))
    assert d.present and d.people == 1


def test_large_warm_static_body_at_start_up_counts_as_present_until_resolved():
    def panel(px):
        px[20:60, 20:70] = 33.0  # person-sized and in the human band: cannot be told from a person yet

    det = PresenceDetector.from_config(DetectorConfig())
    scene = Scene()
    out = run(det, scene, 40, extra=panel)
    assert out[0].present and not out[0].ready
    assert out[-1].ready and not out[-1].present


def test_person_who_walked_in_and_stands_rigidly_still_is_never_learned():
    det, scene = warmed()
    for x, y in walk(170, 100, 60, 15):
        det.detect(scene.frame(people=[(x, y)]))
    scene.noise[:] = 0.0  # no noise at all: the pixels under the person never change
    out = run(det, scene, int(60 * FPS), people=[(100.0, 60.0)])
    assert all(d.present for d in out)


def test_ffc_freeze_and_step_give_no_false_alarm_and_lose_no_person():
    det, scene = warmed()
    for x, y in walk(-20, 50, 60, 20):
        det.detect(scene.frame(people=[(x, y)]))
    frozen = scene.frame(people=[(50.0, 60.0)])
    d = det.detect(Frame(pixels=frozen.pixels, seq=1, t=frozen.t, ffc_imminent=True))
    assert d.present
    for i in range(20):  # ~2 s of identical pixels while the shutter is closed
        d = det.detect(Frame(pixels=frozen.pixels, seq=100 + i, t=frozen.t + i / FPS, ffc_in_progress=True))
        assert d.present and d.people == 1
    for _ in range(30):  # then the small global step the FFC leaves behind
        d = det.detect(scene.frame(people=[(50.0, 60.0)], offset_k=0.6))
        assert d.present and d.people == 1 and len(d.blobs) == 1
    empty, scene2 = warmed()
    for i in range(20):
        f = scene2.frame()
        assert not empty.detect(Frame(pixels=f.pixels, seq=i, t=f.t, ffc_in_progress=True)).present
    assert not any(d.present for d in run(empty, scene2, 30, offset_k=-0.8))


def test_person_at_the_image_centre_split_across_the_four_quadrants_is_one_detected_person():
    det, scene = warmed()
    d = det.detect(scene.frame(people=[(80.0, 60.0)]))
    assert d.present and d.people == 1 and len(d.blobs) == 1
    x0, y0, x1, y1 = d.blobs[0].bbox
    assert x0 < 80 < x1 and y0 < 60 < y1


def test_two_people_apart_and_merged_count_two():
    det, scene = warmed()
    d = det.detect(scene.frame(people=[(40.0, 60.0), (120.0, 60.0)]))
    assert d.people == 2 and len(d.blobs) == 2
    d = det.detect(scene.frame(people=[(70.0, 60.0), (92.0, 60.0)]))  # side by side: one merged blob
    assert len(d.blobs) == 1 and d.people == 2


def test_small_warm_object_is_not_a_person():
    det, scene = warmed()

    def mug(px):
        px[50:54, 70:75] = 60.0  # hot, but 20 pixels: far below the minimum blob

    def cat(px):
        px[80:88, 20:27] = 30.0  # 56 pixels: below min_blob_fraction (0.4 % = 77 px, the smallest person)

    assert not any(d.present for d in run(det, scene, 20, extra=mug))
    assert not any(d.present for d in run(det, scene, 20, extra=cat))


def test_machine_hotter_than_the_human_band_switched_on_is_not_a_person():
    det, scene = warmed()

    def machine(px):
        px[5:30, 120:150] = 45.0  # 23 K above ambient: outside human_band_k

    assert not any(d.present for d in run(det, scene, 40, extra=machine))
    d = det.detect(scene.frame(people=[(60.0, 60.0)], extra=machine))
    assert d.present and d.people == 1


def test_masked_polygon_is_never_foreground():
    det, scene = warmed(mask=[[(100, 0), (160, 0), (160, 120), (100, 120)]])
    assert not any(d.present for d in run(det, scene, 10, people=[(135.0, 60.0)]))
    assert det.detect(scene.frame(people=[(40.0, 60.0)])).present


def test_slow_sunlight_on_a_window_and_ambient_drift_are_no_false_alarm():
    det, scene = warmed()
    out = []
    for i in range(int(120 * FPS)):
        k = i / (120 * FPS)

        def window(px, k=k):
            px[0:15, 90:160] += np.float32(3.0 * k)  # +3 K over two minutes on a patch

        out.append(det.detect(scene.frame(offset_k=2.0 * k, extra=window)))
    assert not any(d.present for d in out)


def test_corrupt_frame_is_not_ready_and_does_not_poison_the_background():
    det, scene = warmed()
    bad = scene.frame().pixels.copy()
    bad[10, 10] = np.nan
    d = det.detect(Frame(pixels=bad, seq=1, t=1.0))
    assert not d.ready and not d.present
    out = run(det, scene, 5)
    assert out[-1].ready and not any(x.present for x in out)
    assert det.detect(scene.frame(people=[(60.0, 60.0)])).present


def test_shape_change_restarts_the_warm_up():
    det, _ = warmed()
    d = det.detect(Scene((60, 80)).frame())
    assert not d.ready and d.mask.shape == (60, 80)


def test_reset_forgets_the_background():
    det, scene = warmed()
    det.reset()
    assert det.background is None
    assert not det.detect(scene.frame()).ready


def test_mlx90641_recording_meets_the_targets(shared_data):
    rec = load_recording(shared_data / "mlx90641-den")
    det = PresenceDetector.from_config(DetectorConfig())
    tp = fp = tn = fn = 0
    for i in range(len(rec)):
        d = det.detect(Frame(pixels=rec.frames[i], seq=i, t=i / rec.fps))
        truth = rec.truths[i].human_present
        tp += truth and d.present
        fn += truth and not d.present
        fp += (not truth) and d.present
        tn += (not truth) and not d.present
    assert tp / (tp + fn) >= 0.995
    assert fp / (fp + tn) <= 0.02


def test_empty_lepton_recording_has_no_false_alarm(shared_data):
    rec = load_recording(shared_data / "lepton-background")
    det = PresenceDetector.from_config(DetectorConfig())
    assert not any(det.detect(Frame(pixels=rec.frames[i], seq=i, t=i / rec.fps)).present
                   for i in range(len(rec)))


def test_machine_warming_up_in_place_is_never_a_person_and_a_person_beside_it_is():
    det, scene = warmed()
    n = int(30 * FPS)
    for i in range(n):
        k = 1.0 - np.exp(-i / (8 * FPS))  # a monitor switched on: 13 K with an 8 s time constant

        def monitor(px, k=k):
            px[20:50, 20:60] = np.float32(AMBIENT + 13.0 * k)

        d = det.detect(scene.frame(extra=monitor))
        assert not d.present, f"warming equipment reported as a person at {i / FPS:.1f} s"
    for x, y in walk(170, 100, 80, 12):
        d = det.detect(scene.frame(people=[(x, y)], extra=lambda px: px.__setitem__(
            (slice(20, 50), slice(20, 60)), np.float32(AMBIENT + 13.0))))
    assert d.present and d.people == 1


def test_cat_is_a_person_inside_guarded_zones_but_not_outside_and_a_person_entering_is_at_once():
    """No fixed person size where it matters: a small, human-warm, moving thing inside a protective or
    warning zone (the whole frame while zones are unknown) is reported, a cat too (the safe side of the
    error); outside them, below a person's size, it is not."""
    def cat_run(det):
        out = []
        for x in np.linspace(-10, 170, 60):
            def cat(px, x=x):
                px[60:69, max(0, int(x) - 12):max(0, int(x) + 12)] = 30.0  # 24 x 9 px, 8 K above ambient

            out.append(det.detect(scene.frame(extra=cat)).present)
        return out

    det, scene = warmed()
    assert sum(cat_run(det)) >= 50  # zones unknown: everything is guarded
    det, scene = warmed()
    guarded = np.zeros((120, 160), dtype=bool)
    guarded[0:40, :] = True  # the zones are above the cat's path
    det.configure_zones(None, guarded)
    assert sum(cat_run(det)) <= 2  # at most its first frames at the edge, before its width along the edge counts
    det, scene = warmed()
    first = [det.detect(scene.frame(people=[(x, 60.0)])).present for x in np.linspace(-17, 40, 8)]
    assert first[1:] == [True] * 7  # from the first frame with more than a sliver in view


def test_uniform_saturated_frame_is_not_ready_and_teaches_nothing():
    det, scene = warmed()
    d = det.detect(Frame(pixels=np.full((120, 160), 382.2, dtype=np.float32), seq=1, t=99.0))
    assert not d.ready and not d.present
    out = run(det, scene, 5)
    assert out[-1].ready and not any(x.present for x in out)


def test_person_left_standing_still_when_a_companion_walks_away_stays_detected():
    det, scene = warmed()
    stayer = dict(x=60.0, y=60.0, scale=0.8)  # sitting, a little smaller than the one who leaves

    def walker(x):
        return dict(x=x, y=60.0, scale=1.2)

    for x, _ in walk(-30, 60, 60, 15):  # they come in together, one blob all the way: one track
        det.detect(scene.frame(people=[dict(stayer, x=x - 24), walker(x)]))
    out = run(det, scene, 40, people=[dict(stayer, x=36.0), walker(60.0)])
    assert out[-1].present and len(out[-1].blobs) == 1
    stayer["x"] = 36.0
    scene.noise[:] = 0.0  # the one who stays is perfectly still: no step and no change in their pixels
    for x, _ in walk(60, 200, 60, 20):  # the other walks off to the right (keeping the blob's id) and out
        assert det.detect(scene.frame(people=[stayer, walker(x)])).present
    out = run(det, scene, 60, people=[stayer])
    assert all(d.present and d.people == 1 for d in out)


@pytest.mark.parametrize("scenario", ["centre", "present-at-start", "ffc", "hot-machine", "meet-and-part",
                                      "small-person", "far-person", "warm-hall", "heavy-clothing"])
def test_synthetic_scenario_meets_the_targets(scenario):
    from gateway.evaluation import evaluate

    (score,) = evaluate([f"synthetic:{scenario}"], ["presence"])
    c = score.recordings[0].confusion
    # heavy clothing too: the entry slivers of partial rim pixels below 0.5 K are not "in view" (the ground
    # truth of the synthetic scene, docs/synthetic.md); the first frame that shows the person is detected
    assert c.recall is None or c.recall >= 0.995
    assert c.fpr is None or c.fp <= max(1, 0.02 * (c.fp + c.tn))  # one frame: a last sliver at the edge
