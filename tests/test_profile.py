"""Profile schema: shipped profiles load, bad profiles name the key path and exit 2 before any port opens."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from gateway.profile import ProfileError, apply_override, load_profile, profile_from_dict
from tests.conftest import ROOT

PROFILES = sorted((ROOT / "profiles").glob("*.yaml"))


def run_cli(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gateway", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize("path", PROFILES, ids=lambda p: p.name)
def test_every_shipped_profile_is_valid(path: Path) -> None:
    profile = load_profile(path)
    assert profile.crc32() == load_profile(path).crc32()


def test_shipped_profiles_are_the_three_of_the_architecture() -> None:
    names = {p.name for p in PROFILES}
    assert {"demo.yaml", "purethermal.yaml", "paper-quadrants.yaml"} <= names


def test_paper_profile_is_the_papers_set_up() -> None:
    p = load_profile(ROOT / "profiles" / "paper-quadrants.yaml")
    assert p.detector.kind == "hybrid"
    assert p.safety.restart == "auto" and p.safety.clear_time_s == 1.0
    assert p.zone_set_list()[0].preset == "quadrants"


def test_defaults_are_filled_in() -> None:
    p = profile_from_dict({})
    assert p.source.kind == "synthetic"
    assert p.modbus.host == "127.0.0.1" and p.web.host == "127.0.0.1"
    assert p.detector.motion.active_fraction == 0.05
    assert p.detector.regions.ratio == 0.20


def test_unknown_key_names_its_path() -> None:
    with pytest.raises(ProfileError, match=r"modbus\.prot: unknown key"):
        profile_from_dict({"modbus": {"prot": 502}})


def test_two_point_polygon_names_the_zone_index() -> None:
    data = {"zones": [{"name": "a", "role": "warning", "rect": [0, 0, 10, 10]},
                      {"name": "b", "role": "protective", "polygon": [[0, 0], [5, 5]]}]}
    with pytest.raises(ProfileError, match=r"zones\[1\]\.polygon: needs at least 3 points"):
        profile_from_dict(data)


def test_bad_role_lists_what_is_allowed() -> None:
    with pytest.raises(ProfileError, match=r"zones\[0\]\.role: .*protective.*warning.*monitor"):
        profile_from_dict({"zones": [{"name": "a", "role": "danger", "rect": [0, 0, 1, 1]}]})


def test_port_out_of_range_via_set() -> None:
    with pytest.raises(ProfileError, match=r"modbus\.port: .*65535.*70000"):
        load_profile(ROOT / "profiles" / "demo.yaml", overrides=["modbus.port=70000"])


def test_set_overrides_are_typed_and_validated() -> None:
    p = load_profile(ROOT / "profiles" / "demo.yaml", overrides=["modbus.port=15020", "zones[0].name=cell"])
    assert p.modbus.port == 15020 and p.zones[0].name == "cell"
    with pytest.raises(ProfileError, match=r"safety\.restart"):
        load_profile(ROOT / "profiles" / "demo.yaml", overrides=["safety.restart=sometimes"])


def test_set_with_a_bad_shape_is_an_error() -> None:
    with pytest.raises(ProfileError, match="KEY=VALUE"):
        apply_override({}, "modbus.port")
    with pytest.raises(ProfileError, match="does not exist"):
        apply_override({"zones": []}, "zones[3].name=x")


def test_write_allow_must_be_cidr() -> None:
    with pytest.raises(ProfileError, match=r"modbus\.write_allow: .*not a CIDR"):
        profile_from_dict({"modbus": {"write_allow": ["plc-1"]}})


def test_web_off_loopback_needs_a_token() -> None:
    with pytest.raises(ProfileError, match=r"web.*token"):
        profile_from_dict({"web": {"host": "0.0.0.0"}})
    assert profile_from_dict({"web": {"host": "0.0.0.0", "token": "s3cret"}}).web.token == "s3cret"


def test_duplicate_zone_names_are_refused() -> None:
    z = {"name": "a", "role": "warning", "rect": [0, 0, 1, 1]}
    with pytest.raises(ProfileError, match=r"zones\[1\]\.name: 'a' is used twice"):
        profile_from_dict({"zones": [z, z]})


def test_replay_source_needs_a_path() -> None:
    with pytest.raises(ProfileError, match=r"source\.replay\.path"):
        profile_from_dict({"source": {"kind": "replay"}})


def test_yaml_syntax_error_gives_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("zones: [\n  name: a\n")
    with pytest.raises(ProfileError, match="not valid YAML at line"):
        load_profile(bad)


def test_crc_changes_with_any_setting() -> None:
    a = profile_from_dict({})
    b = profile_from_dict({"safety": {"clear_time_s": 1.5}})
    assert a.crc32() != b.crc32()


def test_check_prints_resolved_profile_and_crc() -> None:
    res = run_cli("check", "profiles/demo.yaml")
    assert res.returncode == 0, res.stderr
    assert "frame_timeout_s: 0.5" in res.stdout  # a default filled in
    assert "CRC-32: 0x" in res.stdout


def test_check_all_shipped_profiles_exits_0() -> None:
    res = run_cli("check", "-q", *[str(p.relative_to(ROOT)) for p in PROFILES])
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize(("yaml_text", "overrides", "expected"), [
    ("modbus:\n  prot: 502\n", [], "modbus.prot: unknown key"),
    ("zones:\n  - {name: a, role: protective, polygon: [[0, 0], [1, 1]]}\n", [],
     "zones[0].polygon: needs at least 3 points"),
    ("name: x\n", ["modbus.port=70000"], "modbus.port"),
])
def test_bad_profile_exits_2_and_opens_no_port(tmp_path: Path, yaml_text: str, overrides: list[str],
                                                expected: str) -> None:
    from tests.conftest import free_port
    web_port = free_port()
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml_text + f"web:\n  port: {web_port}\n")
    res = run_cli("run", "--profile", str(bad), *[f"--set={o}" for o in overrides], "--seconds", "5")
    assert res.returncode == 2
    assert expected in res.stderr
    with socket.socket() as s:  # nothing is listening: the web port was never opened
        assert s.connect_ex(("127.0.0.1", web_port)) != 0


def test_the_new_keys_have_their_defaults_and_bounds() -> None:
    p = profile_from_dict({})
    assert p.data_dir == "." and p.mounting is None and p.masks == [] and p.allow_no_protective is False
    assert p.safety.shutdown_grace_s == 0.3
    m = profile_from_dict({"mounting": {"height_m": 3.0}}).mounting
    assert m.tilt_deg == 0 and m.hfov_deg == 57.0 and m.vfov_deg is None
    for bad, path in (({"mounting": {"height_m": 0.1}}, "mounting.height_m"),
                      ({"mounting": {"height_m": 3, "tilt_deg": 85}}, "mounting.tilt_deg"),
                      ({"mounting": {"height_m": 3, "hfov_deg": 180}}, "mounting.hfov_deg"),
                      ({"mounting": {}}, "mounting.height_m"),
                      ({"safety": {"shutdown_grace_s": 0.1}}, "safety.shutdown_grace_s"),
                      ({"masks": [[[0, 0], [1, 1]]]}, "masks"),
                      ({"zone_sets": [{"name": "a", "masks": [[[0, 0], [1, 1]]]}]}, "zone_sets[0].masks")):
        with pytest.raises(ProfileError, match=rf"^{re.escape(path)}"):
            profile_from_dict(bad)


def test_top_level_masks_belong_to_set_0_and_need_top_level_zones() -> None:
    poly = [[0, 0], [10, 0], [10, 10]]
    p = profile_from_dict({"zones": [{"name": "r", "role": "protective", "rect": [0, 0, 50, 50]}], "masks": [poly]})
    assert p.zone_set_list()[0].masks == [[(0, 0), (10, 0), (10, 10)]]
    with pytest.raises(ProfileError, match="^masks: the top-level masks belong to the top-level zones"):
        profile_from_dict({"zone_sets": [{"name": "a"}], "masks": [poly]})


def test_fence_names_are_unique() -> None:
    f = {"name": "door", "line": [[0, 0], [0, 10]]}
    with pytest.raises(ProfileError, match=r"fences\[1\].name: 'door' is used twice"):
        profile_from_dict({"fences": [f, f]})


@pytest.mark.parametrize(("serials", "message"), [
    (("ABC", None), "cameras[1].source.purethermal.serial: with several PureThermal cameras each names its board"),
    (("ABC", "ABC"), "cameras[1].source.purethermal.serial: 'ABC' is already cameras[0]'s board"),
])
def test_two_purethermal_cameras_must_name_different_boards(tmp_path: Path, serials: tuple, message: str) -> None:
    import yaml

    data = yaml.safe_load((ROOT / "profiles" / "demo-two-cameras.yaml").read_text())
    for camera, serial in zip(data["cameras"], serials, strict=True):
        camera["source"] = {"kind": "purethermal", "purethermal": {"serial": serial} if serial else {}}
    with pytest.raises(ProfileError, match=re.escape(message)):
        profile_from_dict(data)
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(data))
    assert run_cli("check", str(path)).returncode == 2
    data["cameras"][1]["source"]["purethermal"] = {"serial": "DEF"}
    assert profile_from_dict(data).cameras[1].source.selected().serial == "DEF"
