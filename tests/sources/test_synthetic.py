"""The synthetic Lepton source: determinism, sizes, FFC sequence, scripted faults, ground truth, noise."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.profile import SourceConfig, ZoneConfig, load_profile
from gateway.recording import load_recording
from gateway.scenario import scenario_from_dict
from gateway.sources import EndOfStream, SourceError, make_source
from gateway.sources.synthetic import SyntheticConfig, SyntheticSource, noise_statistics
from tests.conftest import ROOT

FPS = 8.7


def source(scenario: str | dict = "demo", zones: list[ZoneConfig] | None = None, **cfg) -> SyntheticSource:
    cfg.setdefault("speed", 0)
    cfg.setdefault("loop", False)
    if isinstance(scenario, dict):
        src = SyntheticSource(SyntheticConfig(**cfg), zones=zones, scenario=scenario_from_dict(scenario))
    else:
        src = SyntheticSource(SyntheticConfig(scenario=scenario, **cfg), zones=zones)
    src.open()
    return src


def frames_until(src: SyntheticSource, t_end: float) -> list:
    """Every frame (None for stalls, the exception for failed reads) up to scenario time t_end."""
    out = []
    while True:
        try:
            f = src.read(0.5)
        except EndOfStream:
            break
        except SourceError as err:
            out.append(err)
            continue
        out.append(f)
        if f is not None and f.meta["scenario_t"] >= t_end:
            break
    return out


def demo_zones() -> list[ZoneConfig]:
    return load_profile(ROOT / "profiles" / "demo.yaml").zones


def test_same_seed_gives_identical_frames_and_truth():
    a, b = source(seed=7), source(seed=7)
    for _ in range(40):
        fa, fb = a.read(1), b.read(1)
        assert np.array_equal(fa.pixels, fb.pixels)
        assert fa.truth == fb.truth and fa.seq == fb.seq


def test_another_seed_gives_other_noise():
    a, b = source(seed=1), source(seed=2)
    assert not np.array_equal(a.read(1).pixels, b.read(1).pixels)


@pytest.mark.parametrize("size", [(16, 12), (32, 24), (80, 60), (160, 120)])
def test_every_size_renders_a_warm_person_where_the_truth_says(size):
    w, h = size
    src = source("centre", width=w, height=h)
    f = next(f for f in iter(lambda: src.read(1), None) if f.meta["scenario_t"] >= 20)
    assert f.pixels.shape == (h, w) and f.pixels.dtype == np.float32
    assert f.truth.human_present and f.truth.count == 1
    p = f.truth.people[0]
    assert p.x == pytest.approx(w / 2, abs=0.5) and p.y == pytest.approx(h / 2, abs=0.5)
    at_person = f.pixels[int(p.y), int(p.x)]
    assert at_person - np.median(f.pixels) > 5.0  # skin/clothing ~30-34 °C over a 22 °C room


def test_frame_time_is_virtual_at_speed_zero_and_seq_counts_frames():
    src = source()
    frames = [src.read(1) for _ in range(20)]
    t0 = frames[0].t
    assert [f.seq for f in frames] == list(range(1, 21))
    assert [round(f.t - t0, 6) for f in frames] == [round(i / FPS, 6) for i in range(20)]
    assert not src.realtime and SyntheticSource(SyntheticConfig(speed=1)).realtime


def test_ffc_sequence_is_imminent_then_frozen_then_a_step():
    src = source("ffc")
    frames = [f for f in frames_until(src, 14) if f is not None]
    imminent = [i for i, f in enumerate(frames) if f.ffc_imminent]
    frozen = [i for i, f in enumerate(frames) if f.ffc_in_progress]
    assert len(imminent) == round(2.0 * FPS)  # ~2 s of "imminent" before the shutter closes
    assert len(frozen) == round(1.5 * FPS)  # the scripted 1.5 s freeze
    assert imminent[-1] + 1 == frozen[0] and frozen == list(range(frozen[0], frozen[-1] + 1))
    last_live = frames[frozen[0] - 1].pixels
    for i in frozen:  # the same pixels repeated, as the Lepton does with the shutter closed
        assert np.array_equal(frames[i].pixels, last_live)
    after = frames[frozen[-1] + 1]
    assert not after.ffc_in_progress and not after.ffc_imminent
    assert not np.array_equal(after.pixels, last_live)
    states = [f.telemetry.ffc_state for f in frames]
    assert states[0] == 0 and states[imminent[0]] == 1 and states[frozen[0]] == 2 and states[-1] == 3
    # the offset steps: mean of the empty scene just before vs just after (noise of a mean is ~2 mK)
    before = np.mean([frames[i].pixels.mean() for i in range(imminent[0] - 8, imminent[0])])
    after_mean = np.mean([frames[i].pixels.mean() for i in range(frozen[-1] + 1, frozen[-1] + 9)])
    assert abs(after_mean - before) >= 0.02


def test_frame_counter_advances_during_ffc_but_not_in_frozen_frames():
    ffc = [f for f in frames_until(source("ffc"), 13) if f is not None and f.ffc_in_progress]
    counters = [f.telemetry.frame_counter for f in ffc]
    assert counters == sorted(set(counters))
    faults = [f for f in frames_until(source("faults"), 15) if f is not None]
    frozen = [f for f in faults if f.meta.get("fault") == "frozen"]
    assert len({f.telemetry.frame_counter for f in frozen}) == 1


def test_automatic_ffc_every_interval():
    src = source("empty", width=32, height=24, ffc_interval_s=20)
    frames = [f for f in frames_until(src, 119) if f is not None]
    starts = [f.meta["scenario_t"] for a, f in zip(frames, frames[1:], strict=False)
              if f.ffc_in_progress and not a.ffc_in_progress]
    # auto at 20, 60, 80; the ones at 40 and 100 give way to the scripted FFCs there
    assert starts == pytest.approx([20.0, 40.0, 60.0, 80.0, 100.0], abs=0.2)


def test_scripted_stall_gives_none_and_the_frame_clock_jumps():
    src = source("faults")
    items = frames_until(src, 8)
    stall_at = next(i for i, f in enumerate(items) if f is None)
    before = items[stall_at - 1]
    after = next(f for f in items[stall_at:] if f is not None)
    assert before.meta["scenario_t"] == pytest.approx(5.0 - 1 / FPS, abs=0.12)
    assert after.t - before.t == pytest.approx(2.0 + 1 / FPS, abs=0.12)
    assert after.seq == before.seq + 1


def test_stall_in_real_time_returns_none_after_the_timeout():
    scenario = {"duration_s": 5, "ffc_interval_s": 0, "events": [{"t": 0.2, "kind": "stall", "duration_s": 1.0}]}
    src = source(scenario, width=16, height=12, speed=10)  # 1 s of stall = 0.1 s real
    results = [src.read(0.01) for _ in range(40)]
    assert None in results and results[0] is not None
    assert any(r is not None for r in results[results.index(None):])


def test_frozen_frames_repeat_the_pixels_outside_ffc():
    items = [f for f in frames_until(source("faults"), 15) if f is not None]
    frozen = [i for i, f in enumerate(items) if f.meta.get("fault") == "frozen"]
    assert len(frozen) == round(2.0 * FPS)
    for i in frozen:
        assert np.array_equal(items[i].pixels, items[frozen[0] - 1].pixels)
        assert not items[i].ffc_in_progress and items[i].truth.human_present
    assert not np.array_equal(items[frozen[-1] + 1].pixels, items[frozen[0] - 1].pixels)


def test_invalid_frames_one_80x60_one_nan_one_saturated():
    items = [f for f in frames_until(source("faults"), 33) if f is not None]
    faults = {f.meta["fault"]: f for f in items if f.meta.get("fault") in ("resolution", "nan", "saturated")}
    assert faults["resolution"].pixels.shape == (60, 80)
    assert np.isnan(faults["nan"].pixels).all()
    assert np.all(faults["saturated"].pixels == pytest.approx(382.2, abs=0.01))
    normal = [f for f in items if "fault" not in f.meta]
    assert all(f.pixels.shape == (120, 160) and np.isfinite(f.pixels).all() for f in normal)
    assert sum(1 for f in items if f.meta.get("fault") in ("resolution", "nan", "saturated")) == 3


def test_disconnect_raises_source_error_then_frames_resume():
    items = frames_until(source("faults"), 40)
    errors = [i for i, x in enumerate(items) if isinstance(x, SourceError)]
    assert len(errors) == round(1.0 * FPS)
    assert errors == list(range(errors[0], errors[-1] + 1))
    assert items[errors[-1] + 1] is not None and items[errors[-1] + 1].truth.human_present


def test_without_loop_the_scenario_ends_with_end_of_stream():
    src = source({"duration_s": 1.0, "ffc_interval_s": 0}, width=16, height=12)
    n = 0
    with pytest.raises(EndOfStream):
        while True:
            src.read(1)
            n += 1
    assert n == round(1.0 * FPS)


def test_with_loop_the_scenario_restarts_and_time_goes_on():
    src = source({"duration_s": 1.0, "ffc_interval_s": 0}, width=16, height=12, loop=True)
    frames = [src.read(1) for _ in range(30)]
    assert {f.meta["loop"] for f in frames} == {0, 1, 2, 3}
    assert frames[9].meta["scenario_t"] == pytest.approx(0.0)
    assert all(b.t > a.t for a, b in zip(frames, frames[1:], strict=False))


def test_a_still_person_stays_in_the_truth_for_ten_minutes():
    src = source("stand-still-10min", width=80, height=60)
    counts = []
    while True:
        try:
            f = src.read(1)
        except EndOfStream:
            break
        if 9.0 <= f.meta["scenario_t"] <= 589.0:
            counts.append(f.truth.count)
    assert len(counts) >= 580 * FPS - 1
    assert set(counts) == {1}


def test_zone_truth_counts_any_body_pixel_inside_the_zone():
    zones = [ZoneConfig(name="right", role="protective", rect=(100, 0, 160, 120))]
    # the body centre is at x = 90, outside the zone; the shoulders (about ±21 px wide) reach into it
    scenario = {"duration_s": 2, "people": [{"path": [{"t": 0, "x": 90, "y": 40}, {"t": 1, "x": 90, "y": 80}]}]}
    f = source(scenario, zones=zones).read(1)
    assert f.truth.people[0].x < 100 and f.truth.people[0].zones == ("right",)
    far = {"duration_s": 2, "people": [{"path": [{"t": 0, "x": 20, "y": 60}, {"t": 1, "x": 20, "y": 60}]}]}
    assert source(far, zones=zones).read(1).truth.people[0].zones == ()


def test_normalized_zones_are_scaled_to_the_frame():
    zones = [ZoneConfig(name="left-half", role="warning", rect=(0, 0, 0.5, 1), normalized=True)]
    scenario = {"duration_s": 2, "people": [{"path": [{"t": 0, "x": 30, "y": 60}, {"t": 2, "x": 30, "y": 60}]}]}
    f = source(scenario, zones=zones, width=32, height=24).read(1)
    assert f.truth.people[0].zones == ("left-half",)


def test_demo_walks_through_every_zone_and_a_second_person_comes():
    src = source("demo", zones=demo_zones())
    zones_seen, max_count, robot_frames = set(), 0, 0
    while True:
        try:
            f = src.read(1)
        except EndOfStream:
            break
        for p in f.truth.people:
            zones_seen.update(p.zones)
        robot_frames += any("robot" in p.zones for p in f.truth.people)
        max_count = max(max_count, f.truth.count)
    assert zones_seen == {"robot", "approach", "workbench"}
    assert max_count == 2
    assert robot_frames > 25 * FPS  # stands still in the protective zone for a while


def test_meet_and_part_counts_two_people_while_together():
    src = source("meet-and-part")
    f = next(f for f in iter(lambda: src.read(1), None) if f.meta["scenario_t"] >= 20)
    assert f.truth.count == 2
    xs = sorted(p.x for p in f.truth.people)
    assert xs[1] - xs[0] < 30  # close enough for their blobs to touch


def test_small_warm_object_is_warm_but_not_a_person():
    src = source("small-warm-object")
    f = next(f for f in iter(lambda: src.read(1), None) if f.meta["scenario_t"] >= 40)
    assert not f.truth.human_present and f.truth.count == 0
    assert f.pixels.max() > 30.0  # the cat, the mug and the motor are there


def test_equipment_warms_up_after_it_is_switched_on():
    src = source("hot-machine")
    frames = [f for f in frames_until(src, 80) if f is not None]
    spot = (106, 125)  # inside the machine at [110, 98, 140, 114]
    early = frames[int(5 * FPS)].pixels[spot]
    late = frames[-1].pixels[spot]
    assert early < 25 and late == pytest.approx(45.0, abs=1.0)
    assert not any(f.truth.human_present for f in frames)


def test_make_source_builds_the_synthetic_source_from_the_profile_section():
    src = make_source(SourceConfig(kind="synthetic", synthetic=SyntheticConfig(speed=0, scenario="empty")))
    assert isinstance(src, SyntheticSource) and src.kind == "synthetic" and src.fps == FPS
    src.open()
    assert src.read(1).pixels.shape == (120, 160)
    src.close()


def test_noise_is_close_to_a_real_lepton_35(shared_data):
    real = noise_statistics(load_recording(shared_data / "lepton-background").frames[1:])
    src = source("empty")
    synth = noise_statistics(np.stack([src.read(1).pixels for _ in range(171)])[1:])
    for key in ("diff_local_std_k", "diff_global_std_k", "texture_hp_std_k", "neighbour_step_std_k"):
        assert synth[key] == pytest.approx(real[key], rel=0.3), key
    assert synth["diff_neighbour_corr"] == pytest.approx(real["diff_neighbour_corr"], abs=0.15)


def test_a_requested_ffc_freezes_from_the_next_frame():
    src = source("empty", width=32, height=24)
    before = src.read(1)
    src.request_ffc()
    frames = [src.read(1) for _ in range(40)]
    frozen = [f for f in frames if f.ffc_in_progress]
    assert frames[0].ffc_in_progress and 1 * FPS - 1 <= len(frozen) <= 3 * FPS + 1
    assert all(np.array_equal(f.pixels, before.pixels) for f in frozen)


waypoint = st.tuples(st.floats(0, 3), st.floats(-60, 220), st.floats(-60, 180), st.sampled_from(["stand", "sit"]))


@settings(max_examples=25, deadline=None)
@given(paths=st.lists(st.lists(waypoint, min_size=1, max_size=3), max_size=3),
       size=st.sampled_from([(16, 12), (32, 24), (80, 60), (160, 120)]), seed=st.integers(0, 2**31))
def test_any_script_gives_finite_frames_and_a_consistent_truth(paths, size, seed):
    people = [{"path": [{"t": t, "x": x, "y": y, "pose": pose} for t, x, y, pose in sorted(p)]} for p in paths]
    scenario = {"duration_s": 3, "ffc_interval_s": 0, "people": people}
    w, h = size
    src = source(scenario, width=w, height=h, seed=seed)
    sx, sy = w / 160, h / 120
    while True:
        try:
            f = src.read(1)
        except EndOfStream:
            break
        assert f.pixels.shape == (h, w) and np.isfinite(f.pixels).all()
        assert f.truth.count == len(f.truth.people) <= len(people)
        assert f.truth.human_present == (f.truth.count > 0)
        t = f.meta["scenario_t"]
        for p in sorted(paths):
            pts = sorted(p)
            inside = all(10 <= x <= 150 and 10 <= y <= 110 for _, x, y, _ in pts)
            active = pts[0][0] <= t <= (pts[-1][0] if len(pts) > 1 else 3)
            if inside and active:  # a person whose whole path is well inside the frame is always seen
                assert f.truth.count >= 1
        for person in f.truth.people:
            assert -40 * sx <= person.x <= w + 40 * sx and -40 * sy <= person.y <= h + 40 * sy


def test_reopening_after_a_disconnect_continues_the_scene():
    src = source("faults", width=32, height=24)
    while True:
        try:
            src.read(1)
        except SourceError:
            break
    src.close()
    src.open()  # the runtime's reconnect
    items = frames_until(src, 38)
    resumed = next(f for f in items if not isinstance(f, SourceError) and f is not None)
    assert resumed.meta["scenario_t"] == pytest.approx(37.0, abs=0.2) and resumed.meta["loop"] == 0


def test_truth_counts_a_person_only_where_they_change_a_pixel_visibly():
    """Ground truth: a person is in view from a pixel they cover by half AND change by VISIBLE_K (0.5 K).

    The first frames of an entry in heavy clothing show only partial pixels of the cool rim (0.2-0.4 K):
    within what a real Lepton 3.5's edge pixels step by on their own, so not yet "person".
    """
    import numpy as np

    from gateway.scenario import load_scenario
    from gateway.sources.scene import VISIBLE_K, SceneRenderer

    sc = load_scenario("heavy-clothing")
    with_people = SceneRenderer(sc, 160, 120, 3.0, 57.0, 1)
    empty = SceneRenderer(sc.model_copy(update={"people": []}), 160, 120, 3.0, 57.0, 1)
    entries = 0
    before = False
    for k in range(255, 300):  # the first entry through the top edge (t = 30 s on)
        t = k / 8.7
        img, truth = with_people.render(t, sc.ambient_c)
        bg, _ = empty.render(t, sc.ambient_c)
        shown = float(np.abs(img - bg).max())
        if truth.human_present:
            assert shown >= VISIBLE_K
        elif shown > 0.05:
            assert shown < VISIBLE_K + 0.5  # only a faint rim sliver is in view
            entries += 1
        before = before or truth.human_present
    assert before and entries >= 1  # the entry was seen, after at least one faint-sliver frame
