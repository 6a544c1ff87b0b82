"""Attacks on the profile (issue 19 points 2, 3, 6, 10): hostile YAML, non-finite numbers, unbounded
timings, a protective zone too small to trip, protection removed by an edit.

Each is refused with the key path and exit status 2 before any port opens (the CLI runs for real), or,
for an edit of a running gateway, passes through STOP as docs/safety.md says.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gateway.profile import MAX_PROFILE_BYTES, ProfileError, load_profile, profile_from_dict
from tests.conftest import ROOT, free_port

BILLION_LAUGHS = "".join(
    f"{chr(97 + i)}: &{chr(97 + i)} [{', '.join([f'*{chr(96 + i)}'] * 9) if i else ', '.join(['lol'] * 9)}]\n"
    for i in range(9))


def run_cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gateway", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def refused_before_any_port(tmp_path: Path, text: str, *overrides: str) -> str:
    """Run `run` on a profile; assert exit 2, a one-line error, no web port opened. Returns stderr."""
    web_port = free_port()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    res = run_cli("run", "--profile", str(bad), f"--set=web.port={web_port}", *[f"--set={o}" for o in overrides],
                  "--seconds", "5")
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", web_port)) != 0
    return res.stderr


# --- hostile YAML (point 10) -------------------------------------------------------------------------

def test_a_billion_laughs_profile_fails_fast_with_one_line_and_exit_2(tmp_path: Path) -> None:
    assert len(BILLION_LAUGHS) < 600
    t0 = time.monotonic()
    err = refused_before_any_port(tmp_path, BILLION_LAUGHS)
    assert "aliases" in err
    print(f"billion laughs refused in {time.monotonic() - t0:.2f} s (process start included)")


def test_a_billion_laughs_in_a_set_value_is_refused() -> None:
    value = "[" + ", ".join(["*a"] * 40) + "]"
    with pytest.raises(ProfileError, match="aliases"):
        load_profile(None, overrides=[f"description={{a: &a [x, y], b: {value}}}"])
    with pytest.raises(ProfileError, match="aliases"):
        load_profile(None, overrides=["description={" + BILLION_LAUGHS.strip().replace("\n", ", ") + "}"])


def test_a_few_aliases_are_still_fine(tmp_path: Path) -> None:
    p = tmp_path / "shared.yaml"
    p.write_text("zones:\n  - {name: robot, role: protective, polygon: &cell [[10, 10], [60, 10], [60, 50]]}\n"
                 "zone_sets:\n  - name: b\n    zones: [{name: robot, role: protective, polygon: *cell}]\n")
    assert load_profile(p).zone_sets[0].zones[0].polygon == load_profile(p).zones[0].polygon


def test_deep_nesting_and_a_huge_file_are_refused(tmp_path: Path) -> None:
    deep = tmp_path / "deep.yaml"
    deep.write_text("description: " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ProfileError, match="nested deeper"):
        load_profile(deep)
    big = tmp_path / "big.yaml"
    big.write_text("description: '" + "x" * (MAX_PROFILE_BYTES + 10) + "'\n")
    with pytest.raises(ProfileError, match="larger than"):
        load_profile(big)


def test_a_profile_that_is_a_directory_or_binary_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ProfileError, match="directory"):
        load_profile(tmp_path)
    b = tmp_path / "b.yaml"
    b.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ProfileError, match="UTF-8"):
        load_profile(b)


# --- non-finite numbers, unbounded timings, ordered pairs (point 6) ----------------------------------

@pytest.mark.parametrize(("override", "path"), [
    ("safety.frame_timeout_s=.inf", "safety.frame_timeout_s"),
    ("safety.clear_time_s=.nan", "safety.clear_time_s"),
    ("safety.fault_clear_s=-.inf", "safety.fault_clear_s"),
    ("source.synthetic.fps=.inf", "source.synthetic.fps"),
    ("detector.presence.margin_sigma=.nan", "detector.presence.margin_sigma"),
    ("zones[0].polygon=[[0, 0], [.inf, 0], [5, 5]]", "zones[0].polygon[1][0]"),
    ("canopen.tpdo_inhibit_ms=.inf", "canopen.tpdo_inhibit_ms"),
])
def test_non_finite_numbers_are_refused_everywhere_with_the_key_path(override: str, path: str) -> None:
    with pytest.raises(ProfileError, match=r"finite") as err:
        load_profile(ROOT / "profiles" / "demo.yaml", overrides=[override])
    assert f"{path}:" in str(err.value)


def test_non_finite_numbers_in_the_yaml_file_are_refused(tmp_path: Path) -> None:
    err = refused_before_any_port(tmp_path, "safety:\n  frame_timeout_s: .inf\n")
    assert "safety.frame_timeout_s: must be a finite number" in err


@pytest.mark.parametrize(("override", "path"), [
    ("safety.frame_timeout_s=1000000", "safety.frame_timeout_s"),
    ("safety.frame_timeout_s=2.5", "safety.frame_timeout_s"),
    ("safety.clear_time_s=3600", "safety.clear_time_s"),
    ("safety.fault_clear_s=100", "safety.fault_clear_s"),
    ("safety.plc_watchdog_s=60", "safety.plc_watchdog_s"),
    ("safety.switch_time_s=60", "safety.switch_time_s"),
    ("safety.shutdown_grace_s=0.05", "safety.shutdown_grace_s"),
    ("safety.shutdown_grace_s=60", "safety.shutdown_grace_s"),
    ("safety.frozen_frames=100000", "safety.frozen_frames"),
    ("safety.expected_shape=[0, 0]", "safety.expected_shape[0]"),
    ("detector.presence.human_band_k=[20, 2]", "detector.presence.human_band_k"),
    ("safety.min_valid_c=500", "safety.min_valid_c"),
])
def test_timings_are_bounded_and_pairs_ordered_with_the_key_path(override: str, path: str) -> None:
    with pytest.raises(ProfileError) as err:
        load_profile(ROOT / "profiles" / "demo.yaml", overrides=[override])
    assert f"{path}:" in str(err.value)


def test_an_unbounded_frame_timeout_is_refused_by_run_before_any_port(tmp_path: Path) -> None:
    err = refused_before_any_port(tmp_path, "name: x\n", "safety.frame_timeout_s=1000000")
    assert "safety.frame_timeout_s: Input should be less than or equal to 2" in err


def test_a_polygon_with_thousands_of_points_is_refused() -> None:
    poly = [[i % 100, i // 100] for i in range(1000)]
    with pytest.raises(ProfileError, match=r"zones\[0\].polygon"):
        profile_from_dict({"zones": [{"name": "a", "role": "protective", "polygon": poly}]})


# --- a protective zone too small to trip (point 2) ---------------------------------------------------

def test_a_5x5_protective_zone_is_refused_by_run_before_any_port(tmp_path: Path) -> None:
    err = refused_before_any_port(tmp_path, "zones:\n  - {name: robot, role: protective, rect: [95, 35, 100, 40]}\n")
    assert "zones[0].rect: protective zone 'robot' covers 25 px" in err


def test_a_bow_tie_or_off_frame_zone_is_refused_by_run_before_any_port(tmp_path: Path) -> None:
    err = refused_before_any_port(
        tmp_path, "zones:\n  - {name: robot, role: protective, polygon: [[10, 10], [90, 90], [90, 10], [10, 90]]}\n")
    assert "crosses itself" in err
    err = refused_before_any_port(tmp_path, "zones:\n  - {name: robot, role: protective, rect: [500, 500, 600, 600]}\n")
    assert "lies outside the 160x120 frame" in err


# --- protection removed by an edit (point 3) -----------------------------------------------------------

def _cell(restart: str = "manual") -> dict:
    return {"name": "attack", "safety": {"restart": restart, "clear_time_s": 0.5, "fault_clear_s": 0.3},
            "zones": [{"name": "robot", "role": "protective", "rect": [50, 10, 80, 50]},
                      {"name": "approach", "role": "warning", "rect": [35, 0, 80, 60]}]}


def _running_cell(restart: str = "manual"):
    from tests.test_pipeline import HotSpots, Rig

    rig = Rig(profile_from_dict(_cell(restart)), detector=HotSpots())
    rig.frames(8)
    from gateway.commands import Commands

    rig.frame(commands=Commands(reset=True, reset_source="t"))
    assert rig.frames(2).state.name == "RUN"
    return rig


def test_demoting_robot_to_monitor_in_manual_mode_is_stop_and_needs_a_reset() -> None:
    from gateway.commands import Commands
    from gateway.telegram import Flag

    rig = _running_cell()
    data = _cell()
    data["zones"][0]["role"] = "monitor"
    data["zones"][1]["role"] = "protective"  # keep a protective zone, or the edit is refused outright
    diff = rig.pipe.apply_profile(profile_from_dict(data), rig.now)
    assert "zone 'robot' (set 0) demoted protective -> monitor" in diff.lost
    states = [rig.frame().state.name for _ in range(20)]
    assert set(states) == {"STOP"}  # the old code gave SLOW for 1 s, then RUN, without a reset
    assert rig.pipe.last_telegram.flags & Flag.WAITING_FOR_RESET
    assert rig.frame(commands=Commands(reset=True, reset_source="t")).state.name == "RUN"


def test_making_every_zone_monitor_is_refused() -> None:
    rig = _running_cell()
    data = _cell()
    for z in data["zones"]:
        z["role"] = "monitor"
    with pytest.raises(ProfileError, match="no protective zone"):
        rig.pipe.apply_profile(profile_from_dict(data), rig.now)
    assert rig.frame().state.name == "RUN"  # the running profile is untouched


def test_an_endless_device_as_profile_is_refused_after_the_size_cap() -> None:
    with pytest.raises(ProfileError, match="larger than"):
        load_profile("/dev/zero")


# --- several cameras and cells (issue #15): the same bounds per camera and per cell ------------------

def _two_cameras() -> dict:
    import yaml

    from tests.test_cells import TWO_CAMERA_YAML

    return yaml.safe_load(TWO_CAMERA_YAML)


@pytest.mark.parametrize(("override", "path"), [
    ("cameras[0].frame_timeout_s=.inf", "cameras[0].frame_timeout_s"),
    ("cameras[0].frame_timeout_s=1000000", "cameras[0].frame_timeout_s"),
    ("cameras[1].frozen_frames=100000", "cameras[1].frozen_frames"),
    ("cameras[1].tamper_shift_k=.nan", "cameras[1].tamper_shift_k"),
    ("cameras[1].min_valid_c=500", "cameras[1].min_valid_c"),
    ("cameras[0].max_valid_c=-100", "cameras[0].max_valid_c"),
    ("cameras[0].expected_shape=[0, 0]", "cameras[0].expected_shape[0]"),
    ("cameras[0].zones[0].polygon=[[0, 0], [.inf, 0], [5, 5]]", "cameras[0].zones[0].polygon[1][0]"),
    ("cells[0].clear_time_s=3600", "cells[0].clear_time_s"),
    ("cells[0].fault_clear_s=.nan", "cells[0].fault_clear_s"),
    ("cells[1].plc_watchdog_s=60", "cells[1].plc_watchdog_s"),
    ("cells[1].switch_time_s=-1", "cells[1].switch_time_s"),
    ("cells[0].modbus_unit_id=255", "cells[0].modbus_unit_id"),
    ("cells[0].canopen_node_id=0", "cells[0].canopen_node_id"),
])
def test_per_camera_and_per_cell_timings_are_bounded_with_the_key_path(override: str, path: str) -> None:
    with pytest.raises(ProfileError) as err:
        load_profile(data=_two_cameras(), overrides=[override])
    assert str(err.value).startswith(f"<built-in defaults>: {path}:"), str(err.value)


def test_more_cameras_or_cells_than_allowed_are_refused() -> None:
    data = _two_cameras()
    cams = [{**data["cameras"][1], "name": f"c{i}"} for i in range(17)]
    with pytest.raises(ProfileError, match=r"^cameras: List should have at most 16 items"):
        profile_from_dict({**data, "cameras": cams})
    cells = [{**data["cells"][0], "name": f"cell{i}", "modbus_unit_id": i + 1, "canopen_node_id": i + 1}
             for i in range(17)]
    with pytest.raises(ProfileError, match=r"^cells: List should have at most 16 items"):
        profile_from_dict({**data, "cells": cells})


def test_the_largest_layout_allowed_resolves_in_one_pass() -> None:
    """16 cameras x 17 zone sets x 16 zones, 16 cells x 16 sets x 16 zones x 16 references (65,536): each
    camera's zones are listed once for all references, so this loads (and resolves) without blocking for
    minutes; the figure is printed, not asserted."""
    from gateway.cells import layout_of

    zones = [{"name": f"z{i}", "role": "protective", "rect": [0, 0, 9, 9]} for i in range(16)]
    cams = [{"name": f"c{i}", "zones": zones, "zone_sets": [{"name": f"s{j}", "zones": zones} for j in range(16)]}
            for i in range(16)]
    cells = [{"name": f"cell{k}", "zone_sets": [
        {"name": f"s{j}", "zones": [{"name": f"z{i}", "cameras": [{"camera": f"c{c}", "zone": f"z{i}"}
                                                                  for c in range(16)]} for i in range(16)]}
        for j in range(16)]} for k in range(16)]
    start = time.perf_counter()
    profile = profile_from_dict({"cameras": cams, "cells": cells})
    plans = layout_of(profile).plans()
    print(f"largest layout: loaded and resolved in {time.perf_counter() - start:.2f} s")
    assert len(plans) == 16 and sum(len(z.sources) for p in plans for zs in p.sets for z in zs) == 65536
