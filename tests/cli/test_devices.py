"""`thermal-gateway devices` with two boards: both listed by serial, and the hint to name a serial per camera."""

from __future__ import annotations

import io

from fakes.board import FakeBoard
from fakes.camera import FakeLepton
from fakes.usb import FakeUsbDevice

from gateway.cli.devices import cmd_devices


def test_two_boards_are_listed_by_serial_with_the_hint_to_name_one_per_camera(tmp_path):
    board = FakeBoard(tmp_path)
    second = FakeUsbDevice(FakeLepton(), serial="2B0031000351373339323335", product="PureThermal (fw:v1.3.3)",
                           port_numbers=(1, 3), address=9)
    board.backend.devices.append(second)
    out = io.StringIO()
    assert cmd_devices(None, backend=board.backend, sysfs_root=str(board.sysfs), out=out) == 0
    header, first, other, hint = out.getvalue().splitlines()
    assert first.split()[:3] == ["3A0027000551373339323334", "1.3.0", "1-1.2"]
    assert other.split()[:3] == ["2B0031000351373339323335", "1.3.3", "1-1.3"]
    assert "no V4L2 node" in other  # uvcvideo has not bound it (no sysfs entry in this fake)
    assert hint.startswith("2 boards: give each camera its board's serial (cameras[i].source.purethermal.serial)")
