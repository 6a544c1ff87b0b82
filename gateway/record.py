"""`thermal-gateway record`: frames from any source (with synthetic ground truth) into a recording folder.

A profile with several cameras records each camera into a folder of its own, named as the camera
(`OUT/<camera>/`, each a normal recording); their time stamps (labels.csv `t_s`) share one origin, so a
replay of the set (`run --replay OUT`) gives the frames of all cameras in the order they were captured.

Frames that did not arrive (a stall: read() returned None), reads that raised SourceError (disconnect),
and frames whose shape differs from the first frame's (frames.npy is one N×H×W array) are skipped and
counted in meta.json under `skipped`. NaN, saturated and frozen frames are kept: they are what the camera
sent, and a replay should show them to the gateway again.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from gateway.cells import camera_profile, layout_of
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
    times: list[float] = field(default_factory=list)  # each kept frame's Frame.t (its source's clock)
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
    times = result.times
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
        times.append(frame.t)
        n += 1
    result.frames = buf[:n] if buf is not None else np.zeros((0, 1, 1), np.float32)
    return result


def camera_sources(profile: Profile, speed: float | None = None) -> dict[str, FrameSource]:
    """Each camera's source (not opened), by camera name in profile order, built from its one-camera profile
    (gateway.cells.camera_profile); a one-camera profile: its one source."""
    return {c.name: build_source(camera_profile(profile, c.name), speed) for c in layout_of(profile).cameras}


def record_cameras(sources: Mapping[str, FrameSource], seconds: float,
                   timeout: float = 1.0) -> dict[str, RecordResult]:
    """`seconds` of every camera's (opened) source. Cameras on a real clock are recorded at once, one thread
    each (so their frames are of the same moments); virtual-time sources one after the other."""
    if not any(src.realtime for src in sources.values()):
        return {name: record_frames(src, seconds, timeout) for name, src in sources.items()}
    results: dict[str, RecordResult] = {}
    errors: list[BaseException] = []

    def run(name: str, src: FrameSource) -> None:
        try:
            results[name] = record_frames(src, seconds, timeout)
        except BaseException as err:  # handed to the caller's thread below
            errors.append(err)

    threads = [threading.Thread(target=run, args=item, name=f"record-{item[0]}", daemon=True)
               for item in sources.items()]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return {name: results[name] for name in sources}


def relative_times(results: Mapping[str, RecordResult], realtime: bool) -> dict[str, list[float]]:
    """Each camera's frame times in seconds from the set's origin, for labels.csv `t_s`.

    Real clock: the origin is the earliest first frame of any camera (they share time.monotonic()). Virtual
    time: each camera's own first frame (virtual clocks start with the recording).
    """
    firsts = [r.times[0] for r in results.values() if r.times]
    common = min(firsts) if firsts else 0.0
    out = {}
    for name, r in results.items():
        origin = common if realtime else (r.times[0] if r.times else 0.0)
        out[name] = [round(t - origin, 6) for t in r.times]
    return out
