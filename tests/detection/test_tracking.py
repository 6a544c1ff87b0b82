"""Tracking: stable ids across frames, in both directions across a fence, through merges, never reused."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from gateway.detection import Blob
from gateway.detection.presence import PresenceDetector
from gateway.detection.tracking import Tracker
from gateway.profile import DetectorConfig
from tests.detection.test_presence import Scene  # noqa: E402  (the same little work cell)

FENCE_X = 80.0


def blob(x, y, label=1, people=1, half=10):
    return Blob(label=label, area=400 * people, centroid=(x, y),
                bbox=(int(x - half * people), int(y - half), int(x + half * people), int(y + half)),
                peak_c=34.0, mean_c=30.0, people=people)


def warmed_presence():
    det = PresenceDetector.from_config(DetectorConfig())
    scene = Scene()
    for _ in range(12):
        det.detect(scene.frame())
    return det, scene


def crossings(history, fence_x=FENCE_X):
    """(left->right, right->left) counts of one id's centroid history, like a fence counts them."""
    xs = np.asarray(history)
    side = np.sign(xs - fence_x)
    side = side[side != 0]
    steps = np.diff(side)
    return int((steps > 0).sum()), int((steps < 0).sum())


def test_ids_start_at_one_and_a_still_blob_keeps_its_id():
    tr = Tracker(max_distance_px=30)
    ids = {tr.update([blob(50, 50)])[0].track_id for _ in range(100)}
    assert ids == {1}


@pytest.mark.parametrize(("x0", "x1", "expected"), [(-20, 180, (1, 0)), (180, -20, (0, 1))])
def test_a_person_crossing_the_fence_keeps_one_id_in_either_direction(x0, x1, expected):
    det, scene = warmed_presence()
    ids, xs = set(), []
    for x in np.linspace(x0, x1, 60):  # ~1.3 m/s at 8.7 fps
        d = det.detect(scene.frame(people=[(float(x), 60.0)]))
        if d.blobs:
            ids.add(d.blobs[0].track_id)
            xs.append(d.blobs[0].centroid[0])
    assert len(ids) == 1
    assert crossings(xs) == expected


def test_two_people_crossing_the_fence_in_opposite_directions_keep_their_ids():
    det, scene = warmed_presence()
    tracks: dict[int, list[float]] = {}
    n = 70
    for a, b in zip(np.linspace(-10, 170, n), np.linspace(170, -10, n), strict=True):
        d = det.detect(scene.frame(people=[(float(a), 35.0), (float(b), 85.0)]))  # different lanes
        for bl in d.blobs:
            tracks.setdefault(bl.track_id, []).append(bl.centroid[0])
    assert len(tracks) == 2
    counts = sorted(crossings(h) for h in tracks.values())
    assert counts == [(0, 1), (1, 0)]


def test_two_people_meeting_and_parting_get_their_own_ids_back():
    tr = Tracker(max_distance_px=30)
    a_ids, b_ids = set(), set()
    for step in range(10):  # approach each other
        out = tr.update([blob(20 + 3 * step, 50, 1), blob(100 - 3 * step, 50, 2)])
        a_ids.add(min(out, key=lambda o: o.centroid[0]).track_id)
        b_ids.add(max(out, key=lambda o: o.centroid[0]).track_id)
    for _step in range(10, 17):  # merged into one two-person blob at the middle
        tr.update([blob(60, 50, 1, people=2)])
    for step in range(17, 30):  # and they walk on, each in their own direction
        a, b = 20 + 3 * step, 100 - 3 * step
        out = tr.update([blob(a, 50, 1), blob(b, 50, 2)])
        by_x = {round(o.centroid[0]): o.track_id for o in out}
        a_ids.add(by_x[a])
        b_ids.add(by_x[b])
    assert a_ids == {1} and b_ids == {2}


def test_a_track_coasts_over_a_short_gap_then_ends_and_ids_are_never_reused():
    tr = Tracker(max_distance_px=30, max_missed=3)
    assert tr.update([blob(50, 50)])[0].track_id == 1
    for _ in range(3):
        tr.update([])
    assert tr.update([blob(52, 50)])[0].track_id == 1  # back within the coast: same person
    for _ in range(4):
        tr.update([])
    assert tr.update([blob(52, 50)])[0].track_id == 2  # gone too long: a new id, 1 is not reused


def test_a_blob_too_far_from_every_track_starts_a_new_track():
    tr = Tracker(max_distance_px=20)
    tr.update([blob(10, 10)])
    out = tr.update([blob(100, 100)])
    assert out[0].track_id == 2


def test_reset_starts_ids_at_one_again():
    tr = Tracker(max_distance_px=20)
    tr.update([blob(10, 10), blob(80, 80, 2)])
    tr.reset()
    assert tr.update([blob(10, 10)])[0].track_id == 1


# --- the tracker's own optimal assignment (no scipy.optimize in the runtime) ---------------------------

def test_assignment_matches_scipy_on_random_cost_matrices():
    """Same total cost as scipy's linear_sum_assignment always; the same pairs where the optimum is unique."""
    from scipy.optimize import linear_sum_assignment as scipy_lsa

    from gateway.detection.assignment import linear_sum_assignment

    rng = np.random.default_rng(13)
    for k in range(3000):
        n, m = (int(v) for v in rng.integers(1, 10, 2))
        if k % 3 == 0:  # many ties: only the minimal cost is defined
            cost = rng.integers(0, 4, (n, m)).astype(np.float64)
        else:
            cost = rng.random((n, m)) * float(rng.choice([1.0, 100.0, 1e6]))
            if k % 5 == 0:  # the tracker's gated cost: far pairs are a large constant minus an age bonus
                cost = np.where(cost > 0.5 * cost.max(), 1e6, cost) - rng.random((n, 1)) * 1e-3
        r_ref, c_ref = scipy_lsa(cost)
        rows, cols = linear_sum_assignment(cost)
        assert len(rows) == len(r_ref) == min(n, m)
        assert list(rows) == sorted(set(rows.tolist())) and len(set(cols.tolist())) == len(cols)
        assert cost[rows, cols].sum() == pytest.approx(cost[r_ref, c_ref].sum(), rel=1e-12, abs=1e-9)
        if k % 3:
            assert rows.tolist() == r_ref.tolist() and cols.tolist() == c_ref.tolist()


def test_assignment_edge_cases():
    from gateway.detection.assignment import linear_sum_assignment

    rows, cols = linear_sum_assignment(np.zeros((0, 3)))
    assert rows.size == 0 and cols.size == 0
    rows, cols = linear_sum_assignment([[5.0]])
    assert rows.tolist() == [0] and cols.tolist() == [0]
    rows, cols = linear_sum_assignment([[1.0, 2.0], [3.0, 4.0], [0.0, 9.0]])  # more rows than columns
    assert rows.tolist() == [0, 2] and cols.tolist() == [1, 0]
    with pytest.raises(ValueError):
        linear_sum_assignment([[np.nan, 1.0]])
    with pytest.raises(ValueError):
        linear_sum_assignment(np.zeros((2, 2, 2)))


def test_tracking_does_not_import_scipy_optimize():
    import subprocess

    code = ("import sys, gateway.detection.presence, gateway.detection.tracking; "
            "print(any(m == 'scipy.optimize' or m.startswith('scipy.optimize.') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
