"""V4L2 capture: the kernel ABI (struct sizes, ioctl numbers), format negotiation, mmap buffers, errors."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from fakes import v4l2 as kernel_abi
from fakes.camera import FakeLepton
from fakes.v4l2 import FakeKernel

from gateway.lepton import v4l2
from gateway.lepton.v4l2 import V4L2Capture, V4L2Error


def test_struct_sizes_and_ioctl_numbers_match_the_64_bit_kernel():
    assert ctypes.sizeof(v4l2.Capability) == 104
    assert ctypes.sizeof(v4l2.FmtDesc) == 64
    assert ctypes.sizeof(v4l2.Format) == 208
    assert ctypes.sizeof(v4l2.RequestBuffers) == 20
    assert ctypes.sizeof(v4l2.Buffer) == 88
    assert ctypes.sizeof(v4l2.XuControlQuery) == 16
    for name in ("VIDIOC_QUERYCAP", "VIDIOC_ENUM_FMT", "VIDIOC_S_FMT", "VIDIOC_REQBUFS", "VIDIOC_QUERYBUF",
                 "VIDIOC_QBUF", "VIDIOC_DQBUF", "VIDIOC_STREAMON", "VIDIOC_STREAMOFF", "UVCIOC_CTRL_QUERY"):
        assert getattr(v4l2, name) == getattr(kernel_abi, name), name
    assert v4l2.V4L2_PIX_FMT_Y16 == kernel_abi.Y16
    # the fields the capture relies on sit at the kernel's offsets
    assert (v4l2.Buffer.bytesused.offset, v4l2.Buffer.sequence.offset, v4l2.Buffer.m.offset,
            v4l2.Buffer.length.offset) == (8, 56, 64, 72)
    assert (v4l2.Format.fmt.offset, v4l2.XuControlQuery.size.offset, v4l2.XuControlQuery.data.offset) == (8, 4, 8)


def open_capture(camera: FakeLepton, size=(160, 122)) -> tuple[V4L2Capture, FakeKernel]:
    kernel = FakeKernel()
    kernel.add("/dev/video0", camera)
    kernel.add("/dev/video1", camera, meta=True)
    cap = V4L2Capture("/dev/video0", kernel)
    cap.open()
    cap.enum_formats()
    cap.set_format(*size)
    cap.start()
    return cap, kernel


def test_y16_frames_come_through_mmap_buffers_byte_exact():
    images = np.random.default_rng(3).integers(27000, 32000, size=(5, 120, 160), dtype=np.uint16)
    cap, _ = open_capture(FakeLepton(images))
    assert cap.formats == ["UYVY", "Y16 "]
    for i in range(7):  # more frames than buffers: buffers go back to the driver
        frame = cap.read(0.5)
        assert frame.data.shape == (122, 160) and frame.data.dtype == np.uint16
        assert np.array_equal(frame.data[:120], images[i % 5])
        assert frame.sequence == i + 1


def test_the_driver_chooses_the_nearest_size_it_has():
    cap, _ = open_capture(FakeLepton(), size=(160, 120))
    assert (cap.width, cap.height) == (160, 120)
    cap, _ = open_capture(FakeLepton(np.zeros((2, 60, 80), dtype=np.uint16)), size=(160, 122))
    assert (cap.width, cap.height) == (80, 63)


def test_the_metadata_node_is_refused_with_a_clear_error():
    kernel = FakeKernel()
    kernel.add("/dev/video1", FakeLepton(), meta=True)
    with pytest.raises(V4L2Error, match="metadata node"):
        V4L2Capture("/dev/video1", kernel).open()


def test_a_missing_node_says_so():
    with pytest.raises(V4L2Error, match="cannot open") as err:
        V4L2Capture("/dev/video7", FakeKernel()).open()
    assert err.value.gone


def test_a_stalled_stream_times_out_with_none():
    camera = FakeLepton()
    cap, kernel = open_capture(camera)
    camera.stalled = True
    t0 = kernel.clock()
    assert cap.read(0.5) is None
    assert kernel.clock() - t0 == pytest.approx(0.5)


def test_a_frame_flagged_broken_or_incomplete_is_dropped_and_counted():
    camera = FakeLepton()
    cap, _ = open_capture(camera)
    camera.broken_frames = 1
    assert cap.read(0.5) is None
    assert cap.errors == 1
    camera.short_frames = 1
    assert cap.read(0.5) is None
    assert cap.errors == 2
    assert cap.read(0.5) is not None


def test_an_unplugged_device_raises_gone():
    cap, kernel = open_capture(FakeLepton())
    kernel.unplug("/dev/video0")
    with pytest.raises(V4L2Error) as err:
        cap.read(0.5)
    assert err.value.gone
    cap.close()  # closing a dead device does not raise


def test_stop_turns_the_stream_off():
    cap, kernel = open_capture(FakeLepton())
    cap.close()
    assert kernel.streamons == 1 and kernel.streamoffs == 1
    assert kernel.calls[-1] == "close"


def test_the_real_kernel_refuses_v4l2_ioctls_on_a_non_video_file():
    # the real OsKernel path (os.open, fcntl.ioctl) against a real file that is not a video device
    with pytest.raises(V4L2Error, match="VIDIOC_QUERYCAP failed"):
        V4L2Capture("/dev/null").open()
    with pytest.raises(V4L2Error, match="cannot open") as err:
        V4L2Capture("/dev/video-that-does-not-exist").open()
    assert err.value.gone


def test_the_driver_timestamp_is_read_from_the_buffer():
    camera = FakeLepton()
    cap, kernel = open_capture(camera)
    assert cap.read(0.5).timestamp is None  # no monotonic stamp flag: no timestamp
    kernel.stamp_monotonic, kernel.stamp_delay_s = True, 0.25
    frame = cap.read(0.5)
    assert frame.timestamp == pytest.approx(kernel.clock() - 0.25, abs=1e-6)
