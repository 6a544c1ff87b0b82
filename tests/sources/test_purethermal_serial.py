"""Two PureThermal boards on one bus, told apart by serial (issue #15): each camera opens its own board and,
after a re-enumeration that moves both boards (another bus path, another /dev/video node, the other's old
node), finds its own board again, never the other one. Fake kernel, libusb and sysfs shared by both boards."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fakes.board import FakeBoard
from fakes.camera import FakeLepton
from fakes.usb import FakeUsbDevice

from gateway.events import EventLog
from gateway.lepton.usb import find_boards
from gateway.sources import SourceError
from gateway.sources.purethermal import PureThermalConfig, PureThermalSource

SERIAL_A = "3A0027000551373339323334"
SERIAL_B = "2B0031000351373339323335"
CENTIKELVIN_20C, CENTIKELVIN_30C = 29315, 30315


class SecondBoard(FakeBoard):
    """A board plugged into the same host as `first`: same kernel, libusb, sysfs and clock."""

    def __init__(self, first: FakeBoard, camera: FakeLepton, *, capture: int, ports: tuple[int, ...],
                 serial: str, address: int) -> None:
        self.sysfs, self.clock, self.kernel, self.backend = first.sysfs, first.clock, first.kernel, first.backend
        self.camera = camera
        self.usb_device = FakeUsbDevice(camera, serial=serial, product="PureThermal (fw:v1.3.0)",
                                        port_numbers=ports, address=address, uvcvideo_bound=True)
        self.capture_index = capture
        self._plug(ports, capture)


def lepton_at(centikelvin: int) -> FakeLepton:
    return FakeLepton(np.full((4, 120, 160), centikelvin, dtype=np.uint16))


def two_boards(tmp_path: Path) -> tuple[FakeBoard, FakeBoard]:
    a = FakeBoard(tmp_path, lepton_at(CENTIKELVIN_20C), capture=0, ports=(1, 2), serial=SERIAL_A)
    b = SecondBoard(a, lepton_at(CENTIKELVIN_30C), capture=2, ports=(1, 3), serial=SERIAL_B, address=9)
    return a, b


def camera(board: FakeBoard, serial: str | None, events: EventLog | None = None) -> PureThermalSource:
    cfg = PureThermalConfig(serial=serial, reopen_after_s=2.0, max_backoff_s=8.0)
    return PureThermalSource(cfg, v4l2=board.kernel, usb_backend=board.backend, sysfs_root=str(board.sysfs),
                             events=events or EventLog(), clock=board.clock, sleep=board.clock.sleep)


def temperature(frame) -> float:
    return round(float(np.median(frame.pixels)), 1)


def next_frame(source: PureThermalSource, reads: int = 80):
    for _ in range(reads):
        frame = source.read(0.5)
        if frame is not None:
            return frame
    raise AssertionError("no frame came back")


def swap(a: FakeBoard, b: FakeBoard) -> None:
    """A hub power cycle: both boards come back, each at the other's former port and /dev/video node."""
    ports_a, node_a = a.usb_device.port_numbers, a.capture_index
    ports_b, node_b = b.usb_device.port_numbers, b.capture_index
    a.unplug()
    b.unplug()
    for board, ports, node in ((b, ports_a, node_a), (a, ports_b, node_b)):
        board.usb_device.address += 20
        board._plug(ports, node)


def test_each_camera_opens_the_board_with_its_serial(tmp_path):
    a, b = two_boards(tmp_path)
    assert sorted(x.serial for x in find_boards(a.backend, a.sysfs)) == sorted([SERIAL_A, SERIAL_B])
    left, right = camera(a, SERIAL_A), camera(a, SERIAL_B)
    left.open()
    right.open()
    assert (left.node, right.node) == ("/dev/video0", "/dev/video2")
    assert (left.board.bus_path, right.board.bus_path) == ("1-1.2", "1-1.3")
    assert temperature(next_frame(left)) == 20.0 and temperature(next_frame(right)) == 30.0
    assert left.status()["serial"] == SERIAL_A and right.status()["serial"] == SERIAL_B


def test_after_both_boards_re_enumerate_each_camera_finds_its_own_board_again(tmp_path):
    a, b = two_boards(tmp_path)
    events = EventLog()
    right = camera(a, SERIAL_B, events)
    right.open()
    assert temperature(next_frame(right)) == 30.0
    swap(a, b)  # /dev/video2, where this camera's board was, is now board A's capture node
    assert a.node == "/dev/video2" and b.node == "/dev/video0"
    frame = next_frame(right)
    assert temperature(frame) == 30.0  # its own board (B), not A's image from its old node
    assert right.node == "/dev/video0" and right.board.serial == SERIAL_B and right.board.bus_path == "1-1.2"
    assert any(e["kind"] == "camera_found" and e["serial"] == SERIAL_B and e["node"] == "/dev/video0"
               for e in events.recent)
    for _ in range(5):
        assert temperature(next_frame(right)) == 30.0


def test_a_stall_after_the_boards_moved_reopens_its_own_board_not_the_old_node(tmp_path):
    """The first rung (reopen) does not trust the node it had: the board is found by serial first."""
    a, b = two_boards(tmp_path)
    events = EventLog()
    left = camera(a, SERIAL_A, events)
    left.open()
    assert temperature(next_frame(left)) == 20.0
    a.camera.stalled = True
    assert left.read(0.5) is None
    swap(a, b)  # while it stalls, both boards re-enumerate; /dev/video0 is board B's now
    a.camera.stalled = False
    frame = next_frame(left)
    assert temperature(frame) == 20.0 and left.node == "/dev/video2" and left.board.bus_path == "1-1.3"
    steps = [(e["step"], e.get("result")) for e in events.recent if e["kind"] == "camera_recovery"]
    assert steps[0] == ("reopen", None) and ("recovered", None) in steps


def test_the_usb_reset_rung_never_resets_the_other_board_at_its_old_address(tmp_path):
    a, b = two_boards(tmp_path)
    a.camera.stream_restart_clears_stall = False
    left = camera(a, SERIAL_A)
    left.open()
    next_frame(left)
    a.camera.stalled = True
    old_address = a.usb_device.address
    a.usb_device.address, b.usb_device.address = b.usb_device.address, old_address  # re-enumerated, swapped
    with pytest.raises(SourceError, match=f"camera lost: board {SERIAL_A}"):
        for _ in range(400):
            assert left.read(0.5) is None
    assert b.usb_device.resets == 0  # board B, now at A's old address, was never reset for camera A
    right = camera(a, SERIAL_B)
    right.open()
    assert temperature(next_frame(right)) == 30.0  # and B streams as before


def test_a_camera_whose_board_is_gone_never_takes_the_other_board(tmp_path):
    a, b = two_boards(tmp_path)
    right = camera(a, SERIAL_B)
    right.open()
    next_frame(right)
    b.unplug()
    with pytest.raises(SourceError, match=f"camera lost: board {SERIAL_B}"):
        for _ in range(400):
            assert right.read(0.5) is None  # board A streams all along, on its own node
    assert right.node == "/dev/video2" and right.capture is None
    with pytest.raises(SourceError, match=f"no PureThermal board with serial '{SERIAL_B}'"):
        camera(a, SERIAL_B).open()
