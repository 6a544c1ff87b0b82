"""check_layout: what `check`, `run` start-up and the zone editor refuse, each with its key path (issue 18, 19)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.layout import check_layout, layout_shape, self_intersection
from gateway.profile import ProfileError, load_profile, profile_from_dict
from tests.conftest import ROOT

ROBOT = {"name": "robot", "role": "protective", "rect": [60, 30, 120, 90]}


def refused(data: dict, match: str, shape=None) -> str:
    with pytest.raises(ProfileError, match=match) as err:
        check_layout(profile_from_dict(data), shape)
    return str(err.value)


@pytest.mark.parametrize("path", sorted((ROOT / "profiles").glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_profile_passes_the_layout_check(path: Path) -> None:
    check_layout(load_profile(path))


def test_the_shape_comes_from_expected_shape_the_synthetic_source_a_recording_or_the_lepton(tmp_path: Path) -> None:
    assert layout_shape(profile_from_dict({"safety": {"expected_shape": [24, 32]}})) == (24, 32)
    assert layout_shape(profile_from_dict({"source": {"synthetic": {"width": 80, "height": 60}}})) == (60, 80)
    np.save(tmp_path / "frames.npy", np.zeros((3, 12, 16), dtype=np.float32))
    rec = profile_from_dict({"source": {"kind": "replay", "replay": {"path": str(tmp_path)}}})
    assert layout_shape(rec) == (12, 16)
    assert layout_shape(profile_from_dict({"source": {"kind": "purethermal"}})) == (120, 160)


def test_a_zone_wholly_outside_the_frame_is_refused_with_its_key_path() -> None:
    refused({"zones": [ROBOT, {"name": "far", "role": "warning", "rect": [200, 200, 300, 300]}]},
            r"^zones\[1\]\.rect: zone 'far' lies outside the 160x120 frame")


def test_an_empty_zone_list_and_a_set_without_a_protective_zone_are_refused() -> None:
    refused({}, r"^zones: zone set 0 \('default'\) has no zones")
    refused({"zones": [ROBOT], "zone_sets": [{"name": "night", "zones": [
        {"name": "w", "role": "warning", "rect": [0, 0, 80, 60]}]}]},
            r"^zone_sets\[0\]\.zones: zone set 1 \('night'\) has no protective zone")
    check_layout(profile_from_dict({"allow_no_protective": True,
                                    "zones": [{"name": "w", "role": "warning", "rect": [0, 0, 80, 60]}]}))


def test_a_bow_tie_polygon_is_refused() -> None:
    refused({"zones": [{"name": "bow", "role": "protective", "polygon": [[10, 10], [90, 90], [90, 10], [10, 90]]}]},
            r"^zones\[0\]\.polygon: zone 'bow' crosses itself")
    assert self_intersection([(0, 0), (10, 0), (10, 10), (0, 10)]) is None
    assert self_intersection([(0, 0), (10, 0), (5, 5), (10, 10), (0, 10), (5, 5)]) is not None  # touches itself


def test_a_protective_zone_smaller_than_the_smallest_person_is_refused() -> None:
    # issue 19: a 5x5 px robot zone (25 px) never tripped; at 160x120 presence reports people from 96 px
    msg = refused({"zones": [{"name": "robot", "role": "protective", "rect": [10, 10, 15, 15]}]},
                  r"^zones\[0\]\.rect: protective zone 'robot' covers 25 px")
    assert "could not trip" in msg
    refused({"zones": [ROBOT, {"name": "w", "role": "warning", "rect": [0, 0, 5, 5]}]}, r"^zones\[1\]\.rect")
    check_layout(profile_from_dict({"zones": [ROBOT, {"name": "m", "role": "monitor", "rect": [0, 0, 5, 5]}]}))


def test_a_zone_smaller_than_its_own_min_blob_px_or_too_insensitive_is_refused() -> None:
    refused({"zones": [{**ROBOT, "min_blob_px": 5000}]}, r"its own min_blob_px \(5000 px\)")
    refused({"zones": [{**ROBOT, "min_blob_px": 200}]},
            r"^zones\[0\]\.min_blob_px: 200 px is more than the smallest person")


def test_masks_that_blank_a_whole_protective_zone_are_refused() -> None:
    cover = [[50, 20], [130, 20], [130, 100], [50, 100]]
    refused({"zones": [ROBOT], "masks": [cover]}, r"^masks: blanking covers all of protective zone 'robot'")
    refused({"zones": [ROBOT], "zone_sets": [{"name": "b", "zones": [ROBOT], "masks": [cover]}]},
            r"^zone_sets\[0\]\.masks: blanking covers all")
    refused({"zones": [ROBOT], "detector": {"presence": {"mask": [cover]}}}, r"blanking covers all")
    check_layout(profile_from_dict({"zones": [ROBOT], "masks": [[[60, 30], [90, 30], [90, 90], [60, 90]]]}))


def test_the_cli_check_refuses_a_bad_layout_with_exit_2(tmp_path: Path) -> None:
    import subprocess
    import sys

    bad = tmp_path / "bad.yaml"
    bad.write_text("zones:\n  - {name: robot, role: protective, rect: [10, 10, 15, 15]}\n")
    res = subprocess.run([sys.executable, "-m", "gateway", "check", str(bad)], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2 and "zones[0].rect: protective zone 'robot' covers 25 px" in res.stderr


def test_a_fence_of_zero_length_or_outside_the_frame_is_refused() -> None:
    refused({"zones": [ROBOT], "fences": [{"name": "door", "line": [[10, 10], [10, 10]]}]},
            r"^fences\[0\]\.line: fence 'door' has zero length")
    refused({"zones": [ROBOT], "fences": [{"name": "door", "line": [[200, 0], [300, 120]]}]},
            r"^fences\[0\]\.line: fence 'door' lies outside the 160x120 frame")
    check_layout(profile_from_dict({"zones": [ROBOT], "fences": [{"name": "door", "line": [[-10, 60], [170, 60]]}]}))


def _crosses_brute(points) -> bool:
    def orient(a, b, c):
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return (v > 0) - (v < 0)

    def on(a, b, c):
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    n = len(points)
    edges = [(points[i], points[(i + 1) % n]) for i in range(n)]
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            (a, b), (c, d) = edges[i], edges[j]
            o1, o2, o3, o4 = orient(c, d, a), orient(c, d, b), orient(a, b, c), orient(a, b, d)
            if o1 * o2 < 0 and o3 * o4 < 0:
                return True
            if (o1 == 0 and on(c, d, a)) or (o2 == 0 and on(c, d, b)) or (o3 == 0 and on(a, b, c)) \
                    or (o4 == 0 and on(a, b, d)):
                return True
    return False


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 12), st.integers(0, 12)), min_size=3, max_size=9))
def test_self_intersection_agrees_with_a_pairwise_check(points):
    assert (self_intersection(points) is not None) == _crosses_brute(points)


# --- several cameras and cells: every camera on its own image, every cell -------------------------

def two(**edits: object) -> dict:
    """The two-camera fixture of tests/test_cells.py as data, with top-level keys replaced."""
    import yaml

    from tests.test_cells import TWO_CAMERA_YAML

    return {**yaml.safe_load(TWO_CAMERA_YAML), **edits}


def test_a_camera_of_a_multi_camera_profile_is_checked_on_its_image_with_its_key_paths() -> None:
    check_layout(profile_from_dict(two()))
    data = two()
    data["cameras"][1]["zones"][0]["rect"] = [200, 200, 300, 300]
    refused(data, r"^cameras\[1\]\.zones\[0\]\.rect: zone 'robot' lies outside the 160x120 frame")
    data = two()
    data["cameras"][0]["source"]["synthetic"].update(width=80, height=60)  # its own frame size
    refused(data, r"^cameras\[0\]\.zones\[0\]\.rect: zone 'robot' lies outside the 80x60 frame")
    data = two()
    data["cameras"][1]["zone_sets"][0]["masks"] = [[[0, 0], [60, 0], [60, 120], [0, 120]]]
    refused(data, r"^cameras\[1\]\.zone_sets\[0\]\.masks: blanking covers all of protective zone 'bench'")
    data = two()
    data["cameras"][0]["fences"][0]["line"] = [[5, 5], [5, 5]]
    refused(data, r"^cameras\[0\]\.fences\[0\]\.line: fence 'cell-entry' has zero length")


def test_the_shape_given_applies_to_every_camera() -> None:
    refused(two(), r"^cameras\[0\]\.zones\[0\]\.rect: zone 'robot' lies outside the 80x60 frame", shape=(60, 80))
    from gateway.layout import check_cells_layout

    with pytest.raises(ProfileError, match=r"^cameras\[1\]\.zones\[0\]\.rect: .* 80x60 frame"):
        check_cells_layout(profile_from_dict(two()), {"right": (60, 80)})
    check_cells_layout(load_profile(ROOT / "profiles" / "demo.yaml"), {"camera": (120, 160)})


def test_a_camera_needs_no_protective_zone_but_every_cell_zone_set_does() -> None:
    data = two()
    # camera right's night set: a warning zone only; cell-b's night set made of it has no protective zone
    data["cameras"][1]["zone_sets"][0]["zones"][0]["role"] = "warning"
    refused(data, r"^cells\[1\]\.zone_sets\[1\]\.zones: zone set 1 \('night'\) of cell 'cell-b' has no "
                  r"protective zone, so it can never give STOP; add one, or set allow_no_protective: true")
    check_layout(profile_from_dict({**data, "allow_no_protective": True}))
    data = two()
    data["cells"][0]["zone_sets"][0]["zones"] = data["cells"][0]["zone_sets"][0]["zones"][1:]  # approach only
    refused(data, r"^cells\[0\]\.zone_sets\[0\]\.zones: zone set 0 \('main'\) of cell 'cell-a' has no protective")
    data = two()  # a camera whose only zone is a warning zone: fine, a cell gives STOP
    data["cameras"][0]["zones"] = [z for z in data["cameras"][0]["zones"] if z["role"] == "warning"]
    data["cells"][0]["zone_sets"][0]["zones"][0]["cameras"] = [{"camera": "right", "zone": "robot"}]
    check_layout(profile_from_dict(data))
