"""`thermal-gateway record`: frames from any source (with synthetic ground truth) into a recording folder.

Frames that did not arrive (a stall: read() returned None), reads that raised SourceError (disconnect),
and frames whose shape differs from the first frame's (frames.npy is one N×H×W array) are skipped and
counted in meta.json under `skipped`. NaN, saturated and frozen frames are kept: they are what the camera
sent, and a replay should show them to the gateway again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from gateway.frame import Truth
from gateway.profile import Profile
from gateway.sources import EndOfStream, FrameSource, SourceError, make_source

MAX_IDLE_READS = 1000  # consecutive reads without a frame before giving up


@dataclass(slots=True)
class SkippedFrames:
    """What a recording run left out, by cause (meta.json `skipped`)."""

    stall: int = 0  # reads that returned no frame
    error: int = 0  # reads that raised SourceError
    shape: int = 0  # frames whose size differs from the first frame's

    def as_dict(self) -> dict[str, int]:
        return {"stall": self.stall, "error": self.error, "shape": self.shape}


@dataclass
class RecordResult:
    """What a recording run produced: the frames, their truth, and what was skipped."""

    frames: np.ndarray  # N×H×W float32 °C
    truths: list[Truth | None]
    fps: float
    skipped: SkippedFrames = field(default_factory=SkippedFrames)
    ended: str = "seconds"  # seconds | end_of_stream | idle


def build_source(profile: Profile, speed: float | None = None) -> FrameSource:
    """The profile's source, paced at `speed` when given; the synthetic one also gets the profile's zones."""
    src_cfg = profile.source
    kind_cfg = src_cfg.selected()
    if speed is not None and kind_cfg is not None and "speed" in type(kind_cfg).model_fields:
        kind_cfg = kind_cfg.model_copy(update={"speed": speed})
        src_cfg = src_cfg.model_copy(update={src_cfg.kind: kind_cfg})
    return make_source(src_cfg, zones=profile.zones)


def record_frames(source: FrameSource, seconds: float, timeout: float = 1.0) -> RecordResult:
    """Read `seconds` of frames (by the frames' own time stamps, or the wall clock if frames stop)."""
    fps = float(source.fps)
    capacity = max(1, int(np.ceil(seconds * fps)) + 2)
    buf: np.ndarray | None = None
    truths: list[Truth | None] = []
    result = RecordResult(frames=np.zeros((0, 1, 1), np.float32), truths=truths, fps=fps)
    n = 0
    t_first: float | None = None
    wall_start = time.monotonic()
    realtime = bool(source.realtime)
    idle = 0
    end_t = seconds - 0.5 / fps  # n frames of 1/fps cover n/fps seconds
    while True:
        if realtime and time.monotonic() - wall_start >= seconds + timeout:
            break
        failed = False
        try:
            frame = source.read(timeout)
        except EndOfStream:
            result.ended = "end_of_stream"
            break
        except SourceError:
            frame, failed = None, True
        if frame is None:  # a disconnect or a stall: counted, and given up after MAX_IDLE_READS in a row
            if failed:
                result.skipped.error += 1
            else:
                result.skipped.stall += 1
            idle += 1
            if idle >= MAX_IDLE_READS:
                result.ended = "idle"
                break
            continue
        idle = 0
        if t_first is None:
            t_first = frame.t
        if frame.t - t_first >= end_t:
            break
        if buf is None:
            buf = np.empty((capacity, *frame.pixels.shape), dtype=np.float32)
        elif frame.pixels.shape != buf.shape[1:]:
            result.skipped.shape += 1
            continue
        if n == buf.shape[0]:
            buf = np.concatenate([buf, np.empty_like(buf)])
        buf[n] = frame.pixels
        truths.append(frame.truth)
        n += 1
    result.frames = buf[:n] if buf is not None else np.zeros((0, 1, 1), np.float32)
    return result
