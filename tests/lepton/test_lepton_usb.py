"""Discovery: boards by pyusb, nodes by sysfs (metadata node skipped), by serial across re-enumeration."""

from __future__ import annotations

import io

import pytest
import usb.core
from fakes.board import FakeBoard
from fakes.camera import FakeLepton
from fakes.sysfs import add_usb_camera
from fakes.usb import FakeUsbBackend, FakeUsbDevice

from gateway.cli.devices import cmd_devices
from gateway.lepton.usb import Board, DiscoveryError, find_board, find_boards, reset_board, video_node


def test_a_board_is_listed_with_serial_firmware_bus_path_and_capture_node(tmp_path):
    board = FakeBoard(tmp_path, capture=2, ports=(3, 1))
    [found] = find_boards(board.backend, board.sysfs)
    assert found.serial == "3A0027000551373339323334"
    assert found.firmware == "1.3.0" and found.freezes_on_reopen
    assert found.bus_path == "1-3.1"
    assert found.video_node == "/dev/video2"  # not video3, the metadata node


def test_the_metadata_node_is_skipped_even_when_it_sorts_first(tmp_path):
    root = tmp_path / "sys"
    add_usb_camera(root, "2-1", capture=5, meta=4)
    assert video_node("2-1", root) == "/dev/video5"


def test_no_node_when_uvcvideo_has_not_bound_the_board(tmp_path):
    assert video_node("1-4", tmp_path) is None


def test_the_board_is_picked_by_serial_among_several(tmp_path):
    root = tmp_path / "sys"
    add_usb_camera(root, "1-1", 0, 1)
    add_usb_camera(root, "1-2", 2, 3)
    backend = FakeUsbBackend([FakeUsbDevice(FakeLepton(), serial="AAA", port_numbers=(1,), address=3),
                              FakeUsbDevice(FakeLepton(), serial="BBB", port_numbers=(2,), address=4)])
    assert find_board("BBB", backend, root).video_node == "/dev/video2"
    assert find_board(None, backend, root).serial == "AAA"
    with pytest.raises(DiscoveryError, match="no PureThermal board with serial 'CCC' \\(found: AAA, BBB\\)"):
        find_board("CCC", backend, root)


def test_no_board_at_all_is_a_clear_error(tmp_path):
    with pytest.raises(DiscoveryError, match="1e4e:0100"):
        find_board(None, FakeUsbBackend([]), tmp_path)


def test_a_board_that_re_enumerates_onto_another_port_is_found_again_by_serial(tmp_path):
    board = FakeBoard(tmp_path)
    before = find_board(board.usb_device.serial, board.backend, board.sysfs)
    board.reenumerate(ports=(4,), capture=6)
    after = find_board(board.usb_device.serial, board.backend, board.sysfs)
    assert (before.bus_path, before.video_node) == ("1-1.2", "/dev/video0")
    assert (after.bus_path, after.video_node) == ("1-4", "/dev/video6")


def test_usb_reset_reaches_the_device_through_pyusb(tmp_path):
    board = FakeBoard(tmp_path)
    found = find_board(None, board.backend, board.sysfs)
    assert reset_board(found, board.backend)
    assert board.usb_device.resets == 1
    board.unplug()
    assert not reset_board(found, board.backend)


def test_firmware_versions_after_1_3_0_are_not_flagged():
    b = Board("x", "PureThermal (fw:v1.3.1)", 1, 2, "1-1", None)
    assert b.firmware == "1.3.1" and not b.freezes_on_reopen
    assert Board("x", "PureThermal", 1, 2, "1-1", None).freezes_on_reopen  # unknown: assume the worst


def test_devices_command_prints_one_line_per_board(tmp_path):
    board = FakeBoard(tmp_path)
    out = io.StringIO()
    assert cmd_devices(None, backend=board.backend, sysfs_root=str(board.sysfs), out=out) == 0
    header, line = out.getvalue().splitlines()
    assert header.split()[:2] == ["serial", "firmware"]
    assert line.split()[:4] == ["3A0027000551373339323334", "1.3.0", "1-1.2", "/dev/video0"]
    assert "freezes" in line


def test_devices_command_without_boards_exits_1(tmp_path):
    out = io.StringIO()
    assert cmd_devices(None, backend=FakeUsbBackend([]), sysfs_root=str(tmp_path), out=out) == 1
    assert "no PureThermal board" in out.getvalue()


def test_without_libusb_the_boards_come_from_sysfs(tmp_path, monkeypatch):
    board = FakeBoard(tmp_path, capture=2, ports=(3, 1))

    def no_backend(*args, **kwargs):
        raise usb.core.NoBackendError("No backend available")
    monkeypatch.setattr(usb.core, "find", no_backend)
    [found] = find_boards(None, board.sysfs)
    assert (found.serial, found.firmware, found.bus_path, found.video_node, found.address) == \
        ("3A0027000551373339323334", "1.3.0", "1-3.1", "/dev/video2", 5)
    with pytest.raises(DiscoveryError, match="no libusb backend"):
        find_boards(None, tmp_path / "empty")


def test_unreadable_usb_strings_are_taken_from_sysfs(tmp_path):
    board = FakeBoard(tmp_path)

    class NoPermission(FakeUsbBackend):
        def open_device(self, dev):
            raise usb.core.USBError("Access denied (insufficient permissions)", 13, -3)
    [found] = find_boards(NoPermission(board.backend.devices), board.sysfs)
    assert found.serial == "3A0027000551373339323334" and found.firmware == "1.3.0"
