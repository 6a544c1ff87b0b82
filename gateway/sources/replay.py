"""Replay source: plays a recording folder (or image sequence, or .y16 file) as if it were a camera."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from pydantic import Field

from gateway.config import PluginConfig
from gateway.frame import Frame
from gateway.recording import Recording, load_recording
from gateway.sources import EndOfStream, ZoneOutline

if TYPE_CHECKING:
    from gateway.events import EventLog


class ReplayConfig(PluginConfig):
    """A recording folder (frames.npy, labels.csv, meta.json), an image sequence or a .y16 file."""

    path: str = ""
    speed: float = Field(1.0, ge=0, le=1000)
    loop: bool = False
    # overrides meta.json, and then paces the frames at index / fps (the recorded time stamps are not used)
    fps: float | None = Field(None, gt=0, le=1000)
    units: Literal["celsius", "kelvin", "centikelvin", "raw14"] | None = None  # overrides meta.json
    kelvin_per_count: float = Field(0.04, gt=0, le=1)  # for raw14
    width: int | None = Field(None, ge=1)  # for raw .y16 files
    height: int | None = Field(None, ge=1)

    def check_selected(self) -> None:
        if not self.path:
            raise ValueError("path: needed when source.kind is replay")


class ReplaySource:
    """Frames of a recording, paced at `speed` × real time (0 = as fast as possible), optionally looped.

    When a frame is due: at index / fps when the config gives `fps` (the replay's own rate, as asked); else at
    its recorded time stamp (labels.csv `t_s`, seconds since the recording's origin) when every frame has one
    and they do not run backwards, else at index / the recording's fps. Frame times:
    paced replays stamp frames with time.monotonic() at hand-over; at speed 0 the time is virtual
    (start + the frame's due offset), so timings in the safety logic mean the same as in real time.

    `epoch`: the start (time.monotonic() scale) shared by the replays of several cameras recorded together
    (one folder per camera, time stamps from one origin): their frames then come in step, in the order they
    were captured. None = the moment open() is called.
    """

    kind = "replay"
    config_model: ClassVar[type[PluginConfig] | None] = ReplayConfig  # as FrameSource declares it

    def __init__(self, config: ReplayConfig, recording: Recording | None = None, *,
                 epoch: float | None = None) -> None:
        self.config = config
        self.recording = recording
        self.fps = config.fps or 8.7
        self.realtime = config.speed > 0
        self.epoch = epoch
        self._index = 0
        self._seq = 0
        self._t0 = 0.0
        self._offsets = np.zeros(0)
        self._loop_base = 0.0  # seconds of the passes before this one (looped replays)

    @classmethod
    def from_config(cls, config: ReplayConfig, *, zones: Sequence[ZoneOutline] = (),
                    events: EventLog | None = None) -> ReplaySource:
        return cls(config)

    @classmethod
    def frame_shape(cls, config: ReplayConfig) -> tuple[int, int] | None:
        if config.width and config.height:
            return int(config.height), int(config.width)
        return npy_frame_shape(Path(config.path))

    def open(self) -> None:
        if self.recording is None:
            c = self.config
            self.recording = load_recording(c.path, units=c.units, kelvin_per_count=c.kelvin_per_count,
                                            fps=c.fps, width=c.width, height=c.height)
        self.fps = self.recording.fps
        self._offsets = due_offsets(self.recording, stamps=self.config.fps is None)
        self._t0 = self.epoch if self.epoch is not None else time.monotonic()
        self._index = 0
        self._seq = 0
        self._loop_base = 0.0

    def read(self, timeout: float) -> Frame | None:
        rec = self.recording
        assert rec is not None, "open() first"
        if self._index >= len(rec):
            if not self.config.loop or len(rec) == 0:
                raise EndOfStream(rec.path)
            self._loop_base += float(self._offsets[-1]) + 1.0 / self.fps
            self._index = 0
        i = self._index
        offset = self._loop_base + float(self._offsets[i])
        if self.realtime:
            due = self._t0 + offset / self.config.speed
            now = time.monotonic()
            if due - now > timeout:
                time.sleep(max(0.0, timeout))
                return None
            if due > now:
                time.sleep(due - now)
            elif now - due > 1.0:  # fell far behind (debugger, suspend): resync
                self._t0 += now - due
            t = time.monotonic()
        else:
            t = self._t0 + offset
        self._index += 1
        self._seq += 1
        return Frame(pixels=rec.frames[i], seq=self._seq, t=t, truth=rec.truths[i], meta={"index": i})

    def close(self) -> None:
        pass

    def request_ffc(self) -> bool:
        """A recording has no shutter: the request is logged (ffc_requested, forwarded false), nothing else."""
        return False


def due_offsets(rec: Recording, stamps: bool = True) -> np.ndarray:
    """When each frame of `rec` is due, in seconds from the recording's origin: its time stamp when `stamps`
    and every frame has a finite one and they never run backwards, else index / fps."""
    n = len(rec)
    times = rec.times
    if stamps and times is not None and len(times) == n and n and np.isfinite(times).all() and (np.diff(times) >= 0).all():
        return np.asarray(times, dtype=np.float64)
    return np.arange(n, dtype=np.float64) / rec.fps


def npy_frame_shape(path: Path) -> tuple[int, int] | None:
    """H, W from a recording's frames.npy header (N x H x W), without reading the frames; None if unknown."""
    npy = path / "frames.npy" if path.is_dir() else path
    if npy.suffix != ".npy":
        return None
    try:
        with npy.open("rb") as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, _ = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, _, _ = np.lib.format.read_array_header_2_0(fh)
    except (OSError, ValueError):
        return None
    if len(shape) == 3 and shape[1] > 0 and shape[2] > 0:
        return int(shape[1]), int(shape[2])
    if len(shape) == 2 and shape[0] > 0 and shape[1] > 0:
        return int(shape[0]), int(shape[1])
    return None
