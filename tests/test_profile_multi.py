"""`thermal-gateway check` on a profile with cameras: and cells: prints each camera and cell, and a malformed
one exits 2 naming the key before anything opens (issue #15)."""

from __future__ import annotations

from pathlib import Path

import yaml

from tests.test_cells import TWO_CAMERA_YAML
from tests.test_profile import run_cli


def write(tmp_path: Path, data: dict, name: str = "two.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_check_prints_every_camera_and_cell(tmp_path: Path) -> None:
    path = tmp_path / "two.yaml"
    path.write_text(TWO_CAMERA_YAML)
    res = run_cli("check", str(path))
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert "# camera left: source synthetic, detector presence, 160x120, frame timeout 0.4 s, zone sets: " \
           "default (robot, approach); cells: cell-a" in lines
    assert "# camera right: source synthetic, detector presence, 160x120, frame timeout 0.5 s, zone sets: " \
           "default (robot, bench); night (bench); cells: cell-a, cell-b" in lines
    assert "# cell cell-a: Modbus unit id 1, CANopen node id 32 (0x20), cameras: left, right, zone sets: " \
           "main (robot protective, approach warning)" in lines
    assert "# cell cell-b: Modbus unit id 7, CANopen node id 40 (0x28), cameras: right, zone sets: " \
           "day (bench monitor, robot protective); night (bench protective)" in lines
    resolved = yaml.safe_load(res.stdout)
    assert [c["name"] for c in resolved["cameras"]] == ["left", "right"] and "zones" not in resolved
    crc = lines[-1]
    assert crc.startswith("# CRC-32: 0x")
    quiet = run_cli("check", "--quiet", str(path))
    assert quiet.stdout == (f"{path}: ok, CRC-32 {crc.split()[-1]}; cameras: left, right; "
                            "cells: cell-a (unit 1, node 0x20), cell-b (unit 7, node 0x28)\n")


def _bad(edit):
    data = yaml.safe_load(TWO_CAMERA_YAML)
    edit(data)
    return data


MALFORMED = [
    (lambda d: d.pop("cells"), r"cells: a profile with cameras: needs cells: too"),
    (lambda d: d.update(source={"kind": "synthetic"}), r"source: a profile with cameras: gives each camera its own"),
    (lambda d: d["cells"][1].update(modbus_unit_id=1), r"cells\[1\]\.modbus_unit_id: 1 is already used by cells\[0\]"),
    (lambda d: d["cells"][1].update(canopen_node_id=0x20),
     r"cells\[1\]\.canopen_node_id: 32 is already used by cells\[0\]"),
    (lambda d: d["cells"][0]["zone_sets"][0]["zones"][0]["cameras"][1].update(camera="middle"),
     r"cells\[0\]\.zone_sets\[0\]\.zones\[0\]\.cameras\[1\]\.camera: no camera 'middle'"),
    (lambda d: d["cameras"][1].update(name="left"), r"cameras\[1\]\.name: 'left' is used twice"),
    (lambda d: d["cameras"][0].update(frame_timeout_s=5), r"cameras\[0\]\.frame_timeout_s: .*2"),
    (lambda d: d["cameras"][0]["zones"][0].update(rect=[300, 300, 400, 400]),
     r"cameras\[0\]\.zones\[0\]\.rect: zone 'robot' lies outside the 160x120 frame"),
    (lambda d: d["cells"][1]["zone_sets"][1]["zones"][0]["cameras"][0].update(zone="robot"),
     r"cells\[1\]\.zone_sets\[1\]\.zones\[0\]\.cameras\[0\]\.zone: camera 'right', zone set 'night' has no "
     r"zone 'robot'"),
    (lambda d: d["cameras"][1]["zone_sets"][0]["zones"][0].update(role="warning"),
     r"cells\[1\]\.zone_sets\[1\]\.zones: zone set 1 \('night'\) of cell 'cell-b' has no protective zone"),
]


def test_a_malformed_multi_camera_profile_names_the_key_and_exits_2(tmp_path: Path) -> None:
    """Every rule at once (one process): each file gets its own error line naming the key; exit 2."""
    paths = [write(tmp_path, _bad(edit), f"bad{i}.yaml") for i, (edit, _) in enumerate(MALFORMED)]
    good = tmp_path / "good.yaml"
    good.write_text(TWO_CAMERA_YAML)
    res = run_cli("check", "--quiet", *map(str, paths), str(good))
    assert res.returncode == 2
    assert res.stdout.startswith(f"{good}: ok, CRC-32 ") and res.stdout.count("\n") == 1  # only the good one
    errors = res.stderr.splitlines()
    assert len(errors) == len(MALFORMED)
    for line, path, (_, message) in zip(errors, paths, MALFORMED, strict=True):
        assert line.startswith(f"error: {path}: ") and re_search(message, line), line


def test_run_refuses_a_malformed_multi_camera_profile_before_anything_opens(tmp_path: Path) -> None:
    path = write(tmp_path, _bad(lambda d: d["cells"][1].update(modbus_unit_id=1)))
    res = run_cli("run", "--profile", str(path), "--seconds", "5")
    assert res.returncode == 2
    assert re_search(r"cells\[1\]\.modbus_unit_id: 1 is already used by cells\[0\]", res.stderr)


def re_search(pattern: str, text: str) -> bool:
    import re

    return re.search(pattern, text) is not None
