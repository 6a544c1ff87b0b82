"""V4L2 capture by direct ioctls (Linux UAPI videodev2.h / uvcvideo.h), memory-mapped buffers, no OpenCV.

Everything that touches the kernel goes through a `Kernel` object (open, close, ioctl, mmap, poll), so tests
can put a fake kernel in its place and run this module unchanged. The struct layouts are those of 64-bit
Linux; tests check their sizes and ioctl numbers against the kernel's values.

Why not OpenCV: builds differ in how they return Y16 (some convert to 8 bit, some drop the telemetry rows);
direct ioctls give the exact bytes the board sent.
"""

from __future__ import annotations

import ctypes
import errno
import mmap
import os
import select
from dataclasses import dataclass
from typing import Protocol

import numpy as np

# --- ioctl numbers ------------------------------------------------------------------------------------

_IOC_WRITE, _IOC_READ = 1, 2


def _ioc(direction: int, kind: str, nr: int, size: int) -> int:
    return (direction << 30) | (size << 16) | (ord(kind) << 8) | nr


def fourcc(code: str) -> int:
    """The V4L2 pixel format number of a four-character code like 'Y16 '."""
    a, b, c, d = (ord(ch) for ch in code)
    return a | (b << 8) | (c << 16) | (d << 24)


def fourcc_name(value: int) -> str:
    return "".join(chr((value >> s) & 0xFF) for s in (0, 8, 16, 24))


V4L2_BUF_TYPE_VIDEO_CAPTURE = 1
V4L2_MEMORY_MMAP = 1
V4L2_FIELD_NONE = 1
V4L2_PIX_FMT_Y16 = fourcc("Y16 ")
V4L2_CAP_VIDEO_CAPTURE = 0x00000001
V4L2_CAP_META_CAPTURE = 0x00800000
V4L2_CAP_STREAMING = 0x04000000
V4L2_CAP_DEVICE_CAPS = 0x80000000
V4L2_BUF_FLAG_ERROR = 0x00000040
V4L2_BUF_FLAG_TIMESTAMP_MASK = 0x0000E000
V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC = 0x00002000
UVC_SET_CUR, UVC_GET_CUR, UVC_GET_LEN = 0x01, 0x81, 0x85


class Capability(ctypes.Structure):
    """struct v4l2_capability"""

    _fields_ = [("driver", ctypes.c_char * 16), ("card", ctypes.c_char * 32), ("bus_info", ctypes.c_char * 32),
                ("version", ctypes.c_uint32), ("capabilities", ctypes.c_uint32),
                ("device_caps", ctypes.c_uint32), ("reserved", ctypes.c_uint32 * 3)]


class FmtDesc(ctypes.Structure):
    """struct v4l2_fmtdesc"""

    _fields_ = [("index", ctypes.c_uint32), ("type", ctypes.c_uint32), ("flags", ctypes.c_uint32),
                ("description", ctypes.c_char * 32), ("pixelformat", ctypes.c_uint32),
                ("mbus_code", ctypes.c_uint32), ("reserved", ctypes.c_uint32 * 3)]


class PixFormat(ctypes.Structure):
    """struct v4l2_pix_format"""

    _fields_ = [("width", ctypes.c_uint32), ("height", ctypes.c_uint32), ("pixelformat", ctypes.c_uint32),
                ("field", ctypes.c_uint32), ("bytesperline", ctypes.c_uint32), ("sizeimage", ctypes.c_uint32),
                ("colorspace", ctypes.c_uint32), ("priv", ctypes.c_uint32), ("flags", ctypes.c_uint32),
                ("ycbcr_enc", ctypes.c_uint32), ("quantization", ctypes.c_uint32),
                ("xfer_func", ctypes.c_uint32)]


class _FormatUnion(ctypes.Union):
    # raw_data is 200 bytes; the kernel union also holds pointers (v4l2_window), hence 8-byte alignment
    _fields_ = [("pix", PixFormat), ("raw_data", ctypes.c_uint8 * 200), ("_align", ctypes.c_uint64)]


class Format(ctypes.Structure):
    """struct v4l2_format"""

    _fields_ = [("type", ctypes.c_uint32), ("fmt", _FormatUnion)]


class RequestBuffers(ctypes.Structure):
    """struct v4l2_requestbuffers"""

    _fields_ = [("count", ctypes.c_uint32), ("type", ctypes.c_uint32), ("memory", ctypes.c_uint32),
                ("capabilities", ctypes.c_uint32), ("flags", ctypes.c_uint8), ("reserved", ctypes.c_uint8 * 3)]


class Timeval(ctypes.Structure):
    """struct timeval (64-bit)"""

    _fields_ = [("tv_sec", ctypes.c_long), ("tv_usec", ctypes.c_long)]


class Timecode(ctypes.Structure):
    """struct v4l2_timecode"""

    _fields_ = [("type", ctypes.c_uint32), ("flags", ctypes.c_uint32), ("frames", ctypes.c_uint8),
                ("seconds", ctypes.c_uint8), ("minutes", ctypes.c_uint8), ("hours", ctypes.c_uint8),
                ("userbits", ctypes.c_uint8 * 4)]


class _BufferM(ctypes.Union):
    _fields_ = [("offset", ctypes.c_uint32), ("userptr", ctypes.c_ulong), ("planes", ctypes.c_void_p),
                ("fd", ctypes.c_int32)]


class Buffer(ctypes.Structure):
    """struct v4l2_buffer"""

    _fields_ = [("index", ctypes.c_uint32), ("type", ctypes.c_uint32), ("bytesused", ctypes.c_uint32),
                ("flags", ctypes.c_uint32), ("field", ctypes.c_uint32), ("timestamp", Timeval),
                ("timecode", Timecode), ("sequence", ctypes.c_uint32), ("memory", ctypes.c_uint32),
                ("m", _BufferM), ("length", ctypes.c_uint32), ("reserved2", ctypes.c_uint32),
                ("request_fd", ctypes.c_int32)]


class XuControlQuery(ctypes.Structure):
    """struct uvc_xu_control_query (uvcvideo.h)"""

    _fields_ = [("unit", ctypes.c_uint8), ("selector", ctypes.c_uint8), ("query", ctypes.c_uint8),
                ("size", ctypes.c_uint16), ("data", ctypes.c_void_p)]


VIDIOC_QUERYCAP = _ioc(_IOC_READ, "V", 0, ctypes.sizeof(Capability))
VIDIOC_ENUM_FMT = _ioc(_IOC_READ | _IOC_WRITE, "V", 2, ctypes.sizeof(FmtDesc))
VIDIOC_G_FMT = _ioc(_IOC_READ | _IOC_WRITE, "V", 4, ctypes.sizeof(Format))
VIDIOC_S_FMT = _ioc(_IOC_READ | _IOC_WRITE, "V", 5, ctypes.sizeof(Format))
VIDIOC_REQBUFS = _ioc(_IOC_READ | _IOC_WRITE, "V", 8, ctypes.sizeof(RequestBuffers))
VIDIOC_QUERYBUF = _ioc(_IOC_READ | _IOC_WRITE, "V", 9, ctypes.sizeof(Buffer))
VIDIOC_QBUF = _ioc(_IOC_READ | _IOC_WRITE, "V", 15, ctypes.sizeof(Buffer))
VIDIOC_DQBUF = _ioc(_IOC_READ | _IOC_WRITE, "V", 17, ctypes.sizeof(Buffer))
VIDIOC_STREAMON = _ioc(_IOC_WRITE, "V", 18, ctypes.sizeof(ctypes.c_int))
VIDIOC_STREAMOFF = _ioc(_IOC_WRITE, "V", 19, ctypes.sizeof(ctypes.c_int))
UVCIOC_CTRL_QUERY = _ioc(_IOC_READ | _IOC_WRITE, "u", 0x21, ctypes.sizeof(XuControlQuery))

# errno values that mean the device node is gone (unplugged, re-enumerated), not just slow
GONE_ERRNOS = {errno.ENODEV, errno.ENXIO, errno.ENOENT, errno.ESHUTDOWN, errno.EBADF}


# --- the kernel boundary ------------------------------------------------------------------------------

class Kernel(Protocol):
    """The system calls the capture uses; `OsKernel` is the real one, tests pass a fake."""

    def open(self, path: str, flags: int) -> int: ...

    def close(self, fd: int) -> None: ...

    def ioctl(self, fd: int, request: int, arg: ctypes.Structure | ctypes.c_int) -> int: ...

    def mmap(self, fd: int, length: int, offset: int) -> object: ...

    def poll(self, fd: int, timeout_s: float) -> bool: ...


class OsKernel:
    """The real kernel: os.open, fcntl.ioctl, mmap.mmap, select.select."""

    def open(self, path: str, flags: int) -> int:
        return os.open(path, flags)

    def close(self, fd: int) -> None:
        os.close(fd)

    def ioctl(self, fd: int, request: int, arg: ctypes.Structure | ctypes.c_int) -> int:
        import fcntl

        return fcntl.ioctl(fd, request, arg, True)

    def mmap(self, fd: int, length: int, offset: int) -> object:
        return mmap.mmap(fd, length, flags=mmap.MAP_SHARED, prot=mmap.PROT_READ | mmap.PROT_WRITE,
                         offset=offset)

    def poll(self, fd: int, timeout_s: float) -> bool:
        readable, _, _ = select.select([fd], [], [], max(0.0, timeout_s))
        return bool(readable)


# --- the capture device -------------------------------------------------------------------------------

class V4L2Error(OSError):
    """A V4L2 call failed; `gone` tells whether the device node disappeared (unplug, re-enumeration)."""

    def __init__(self, message: str, err: int | None = None) -> None:
        super().__init__(err or 0, message)
        self.gone = err in GONE_ERRNOS


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """What VIDIOC_QUERYCAP says about a node."""

    driver: str
    card: str
    bus_info: str
    capabilities: int

    @property
    def can_capture(self) -> bool:
        return bool(self.capabilities & V4L2_CAP_VIDEO_CAPTURE) and bool(self.capabilities & V4L2_CAP_STREAMING)


@dataclass(frozen=True, slots=True)
class RawFrame:
    """One dequeued Y16 frame: the uint16 pixels (footer rows included), the driver's sequence number and,
    when the driver stamps CLOCK_MONOTONIC (uvcvideo does), the capture time in that clock's seconds."""

    data: np.ndarray
    sequence: int
    timestamp: float | None = None


class V4L2Capture:
    """One /dev/videoN node streaming Y16 through mmap buffers; opened once, kept streaming."""

    def __init__(self, path: str, kernel: Kernel | None = None, buffers: int = 4) -> None:
        self.path = path
        self.kernel: Kernel = kernel if kernel is not None else OsKernel()
        self.buffer_count = buffers
        self.fd: int | None = None
        self.info: DeviceInfo | None = None
        self.width = 0
        self.height = 0
        self.bytesperline = 0
        self.formats: list[str] = []
        self._maps: list[object] = []
        self._streaming = False
        self.errors = 0  # frames the driver flagged as broken or that came short

    # -- helpers
    def _ioctl(self, request: int, arg: ctypes.Structure | ctypes.c_int, what: str) -> None:
        assert self.fd is not None, "open() first"
        try:
            self.kernel.ioctl(self.fd, request, arg)
        except OSError as err:
            raise V4L2Error(f"{self.path}: {what} failed: {os.strerror(err.errno or 0)}", err.errno) from None

    def open(self) -> DeviceInfo:
        """Open the node and check it is a streaming video-capture node (not the metadata node)."""
        try:
            self.fd = self.kernel.open(self.path, os.O_RDWR | os.O_NONBLOCK)
        except OSError as err:
            raise V4L2Error(f"{self.path}: cannot open: {os.strerror(err.errno or 0)}", err.errno) from None
        cap = Capability()
        self._ioctl(VIDIOC_QUERYCAP, cap, "VIDIOC_QUERYCAP")
        caps = cap.device_caps if cap.capabilities & V4L2_CAP_DEVICE_CAPS else cap.capabilities
        self.info = DeviceInfo(cap.driver.decode(errors="replace"), cap.card.decode(errors="replace"),
                               cap.bus_info.decode(errors="replace"), caps)
        if not self.info.can_capture:
            kind = "a metadata node" if caps & V4L2_CAP_META_CAPTURE else "not a streaming capture node"
            self.close()
            raise V4L2Error(f"{self.path} is {kind} (capabilities {caps:#010x}); use the video node beside it")
        return self.info

    def enum_formats(self) -> list[int]:
        """The pixel formats the node offers (VIDIOC_ENUM_FMT until EINVAL)."""
        out = []
        for index in range(64):
            desc = FmtDesc(index=index, type=V4L2_BUF_TYPE_VIDEO_CAPTURE)
            try:
                self.kernel.ioctl(self.fd, VIDIOC_ENUM_FMT, desc)  # type: ignore[arg-type]
            except OSError as err:
                if err.errno == errno.EINVAL:
                    break
                raise V4L2Error(f"{self.path}: VIDIOC_ENUM_FMT failed: {os.strerror(err.errno or 0)}",
                                err.errno) from None
            out.append(desc.pixelformat)
        self.formats = [fourcc_name(f) for f in out]
        return out

    def set_format(self, width: int, height: int, pixelformat: int = V4L2_PIX_FMT_Y16) -> tuple[int, int]:
        """VIDIOC_S_FMT; returns the (width, height) the driver chose (it picks the nearest it has)."""
        fmt = Format(type=V4L2_BUF_TYPE_VIDEO_CAPTURE)
        fmt.fmt.pix.width, fmt.fmt.pix.height = width, height
        fmt.fmt.pix.pixelformat, fmt.fmt.pix.field = pixelformat, V4L2_FIELD_NONE
        self._ioctl(VIDIOC_S_FMT, fmt, "VIDIOC_S_FMT")
        if fmt.fmt.pix.pixelformat != pixelformat:
            raise V4L2Error(f"{self.path}: the driver chose {fourcc_name(fmt.fmt.pix.pixelformat)!r} "
                            f"instead of {fourcc_name(pixelformat)!r}")
        self.width, self.height = fmt.fmt.pix.width, fmt.fmt.pix.height
        self.bytesperline = max(fmt.fmt.pix.bytesperline, self.width * 2)
        return self.width, self.height

    def start(self) -> None:
        """Request and map the buffers, queue them all, and STREAMON."""
        req = RequestBuffers(count=self.buffer_count, type=V4L2_BUF_TYPE_VIDEO_CAPTURE, memory=V4L2_MEMORY_MMAP)
        self._ioctl(VIDIOC_REQBUFS, req, "VIDIOC_REQBUFS")
        if req.count < 1:
            raise V4L2Error(f"{self.path}: the driver gave no buffers")
        self._maps = []
        for index in range(req.count):
            buf = Buffer(index=index, type=V4L2_BUF_TYPE_VIDEO_CAPTURE, memory=V4L2_MEMORY_MMAP)
            self._ioctl(VIDIOC_QUERYBUF, buf, "VIDIOC_QUERYBUF")
            try:
                self._maps.append(self.kernel.mmap(self.fd, buf.length, buf.m.offset))  # type: ignore[arg-type]
            except OSError as err:
                raise V4L2Error(f"{self.path}: mmap failed: {os.strerror(err.errno or 0)}", err.errno) from None
        for index in range(len(self._maps)):
            self._queue(index)
        self._ioctl(VIDIOC_STREAMON, ctypes.c_int(V4L2_BUF_TYPE_VIDEO_CAPTURE), "VIDIOC_STREAMON")
        self._streaming = True

    def _queue(self, index: int) -> None:
        buf = Buffer(index=index, type=V4L2_BUF_TYPE_VIDEO_CAPTURE, memory=V4L2_MEMORY_MMAP)
        self._ioctl(VIDIOC_QBUF, buf, "VIDIOC_QBUF")

    def read(self, timeout_s: float) -> RawFrame | None:
        """The next frame (a copy; the buffer goes straight back to the driver), None on timeout or a broken
        frame. Raises V4L2Error when the device fails (`gone` when unplugged)."""
        assert self._streaming, "start() first"
        if not self.kernel.poll(self.fd, timeout_s):  # type: ignore[arg-type]
            return None
        buf = Buffer(type=V4L2_BUF_TYPE_VIDEO_CAPTURE, memory=V4L2_MEMORY_MMAP)
        try:
            self.kernel.ioctl(self.fd, VIDIOC_DQBUF, buf)  # type: ignore[arg-type]
        except OSError as err:
            if err.errno in (errno.EAGAIN, errno.EINTR):
                return None
            raise V4L2Error(f"{self.path}: VIDIOC_DQBUF failed: {os.strerror(err.errno or 0)}", err.errno) from None
        try:
            need = self.bytesperline * self.height
            if buf.flags & V4L2_BUF_FLAG_ERROR or buf.bytesused < need or buf.index >= len(self._maps) \
                    or len(self._maps[buf.index]) < need:
                self.errors += 1
                return None
            rows = np.frombuffer(self._maps[buf.index], dtype="<u2", count=need // 2)
            data = rows.reshape(self.height, self.bytesperline // 2)[:, :self.width].copy()
            stamp = None
            if buf.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC and \
                    (buf.timestamp.tv_sec or buf.timestamp.tv_usec):
                stamp = buf.timestamp.tv_sec + buf.timestamp.tv_usec / 1e6
            return RawFrame(data=data, sequence=int(buf.sequence), timestamp=stamp)
        finally:
            self._queue(buf.index)

    def xu_query(self, unit: int, selector: int, query: int, data: bytearray) -> bytearray:
        """UVCIOC_CTRL_QUERY on an extension unit: `data` is sent (SET_CUR) or filled (GET_CUR)."""
        size = len(data)
        cbuf = (ctypes.c_uint8 * max(1, size)).from_buffer(data) if size else (ctypes.c_uint8 * 1)()
        q = XuControlQuery(unit=unit, selector=selector, query=query, size=size,
                           data=ctypes.cast(cbuf, ctypes.c_void_p))
        self._ioctl(UVCIOC_CTRL_QUERY, q, f"UVCIOC_CTRL_QUERY unit {unit} selector {selector}")
        return data

    def stop(self) -> None:
        """STREAMOFF and release the buffers (errors ignored: the device may be gone)."""
        if self.fd is not None and self._streaming:
            try:
                self.kernel.ioctl(self.fd, VIDIOC_STREAMOFF, ctypes.c_int(V4L2_BUF_TYPE_VIDEO_CAPTURE))
            except OSError:
                pass
        self._streaming = False
        for m in self._maps:
            close = getattr(m, "close", None)
            if close is not None:
                try:
                    close()
                except (OSError, BufferError):
                    pass
        self._maps = []

    def close(self) -> None:
        self.stop()
        if self.fd is not None:
            try:
                self.kernel.close(self.fd)
            except OSError:
                pass
        self.fd = None
