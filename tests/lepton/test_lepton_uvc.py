"""Camera control: the exact control-transfer bytes, the allow-list, and the V4L2 transport."""

from __future__ import annotations

import struct

import pytest
import usb.core
from fakes.camera import FakeLepton
from fakes.usb import FakeUsbBackend, FakeUsbDevice
from fakes.v4l2 import FakeKernel

from gateway.lepton import uvc
from gateway.lepton.uvc import COMMANDS, FORBIDDEN, CameraControl, ControlError, UsbTransport, V4L2Transport
from gateway.lepton.v4l2 import V4L2Capture


def usb_control(camera: FakeLepton | None = None) -> tuple[CameraControl, FakeUsbDevice]:
    fake = FakeUsbDevice(camera or FakeLepton())
    dev = usb.core.find(idVendor=0x1E4E, idProduct=0x0100, backend=FakeUsbBackend([fake]))
    return CameraControl(UsbTransport(dev)), fake


def test_run_ffc_is_a_one_byte_set_cur_to_unit_6_selector_17():
    control, fake = usb_control()
    control.run_ffc()
    assert fake.log == [(0x21, 0x01, 17 << 8, 6 << 8 | 0, b"\x00")]
    assert fake.camera.ffc_runs == 1


def test_serial_read_is_an_8_byte_get_cur_of_unit_6_selector_3():
    control, fake = usb_control(FakeLepton(serial=0x0011_2233_4455_6677))
    assert control.serial_number() == 0x0011_2233_4455_6677
    assert fake.log == [(0xA1, 0x81, 0x0300, 0x0600, 8)]


def test_selectors_follow_the_command_id_and_lengths_the_attribute_words():
    assert COMMANDS["sys_run_ffc"].selector == 17 and COMMANDS["sys_run_ffc"].length == 1
    assert COMMANDS["sys_serial_number"].selector == 3 and COMMANDS["sys_serial_number"].length == 8
    assert COMMANDS["sys_ffc_shutter_mode"].selector == 16 and COMMANDS["sys_ffc_shutter_mode"].length == 32
    assert COMMANDS["rad_tlinear_enable"].selector == 49 and COMMANDS["rad_tlinear_resolution"].selector == 50
    assert COMMANDS["oem_software_version"].selector == 9 and COMMANDS["oem_part_number"].length == 32


def test_reboot_and_standby_cannot_be_sent():
    forbidden = {(unit, ((cid & 0xFF) >> 2) + 1) for unit, cid in FORBIDDEN.values()}
    assert (uvc.UNIT_OEM, 17) in forbidden  # OEM reboot
    assert not forbidden & set(uvc.ALLOWED)
    control, fake = usb_control()
    for unit, selector in forbidden:
        with pytest.raises(ControlError, match="not an allowed camera command"):
            control.request(unit, selector, b"\x00")
    assert fake.log == [] and not fake.camera.hung


def test_read_only_and_run_commands_are_not_misused():
    control, fake = usb_control()
    with pytest.raises(ControlError, match="read-only"):
        control.set("sys_serial_number", bytes(8))
    with pytest.raises(ControlError, match="run command"):
        control.get("sys_run_ffc")
    with pytest.raises(ControlError, match="takes 32 bytes"):
        control.set("sys_ffc_shutter_mode", b"\x00")
    assert fake.log == []


def test_ffc_mode_is_changed_by_read_modify_write():
    camera = FakeLepton()
    control, fake = usb_control(camera)
    before = bytes(camera.xu[(6, 16)])
    assert control.ffc_mode() == "auto"
    control.set_ffc_mode("manual")
    assert control.ffc_mode() == "manual"
    after = bytes(camera.xu[(6, 16)])
    assert struct.unpack_from("<I", after)[0] == 0 and after[4:] == before[4:]
    sets = [entry for entry in fake.log if entry[0] == 0x21]
    assert sets == [(0x21, 0x01, 16 << 8, 0x0600, after)]


def test_version_part_number_and_radiometry_reads():
    control, _ = usb_control()
    assert str(control.software_version()) == "gpp 3.3.26 dsp 3.3.26"
    assert control.part_number() == "500-0771-01"
    assert control.tlinear_enabled() and control.tlinear_resolution() == 0.01 and not control.agc_enabled()


def test_usb_control_fails_clearly_while_uvcvideo_holds_the_interface():
    fake = FakeUsbDevice(FakeLepton(), uvcvideo_bound=True)
    dev = usb.core.find(idVendor=0x1E4E, idProduct=0x0100, backend=FakeUsbBackend([fake]))
    with pytest.raises(ControlError, match="sys_serial_number"):
        CameraControl(UsbTransport(dev)).serial_number()


def test_the_v4l2_transport_sends_the_same_bytes_through_uvcioc_ctrl_query():
    camera = FakeLepton(serial=42)
    kernel = FakeKernel()
    kernel.add("/dev/video0", camera)
    cap = V4L2Capture("/dev/video0", kernel)
    cap.open()
    control = CameraControl(V4L2Transport(cap))
    assert control.serial_number() == 42
    control.run_ffc()
    assert camera.xu_log == [("get", 6, 3, b""), ("set", 6, 17, b"\x00")]
    assert kernel.calls.count("UVCIOC_CTRL_QUERY") == 2


def test_a_stalled_control_request_is_a_control_error():
    camera = FakeLepton()
    del camera.xu[(5, 49)]  # the firmware does not know the control: EINVAL / STALL
    control, _ = usb_control(camera)
    with pytest.raises(ControlError, match="rad_tlinear_enable"):
        control.tlinear_enabled()
