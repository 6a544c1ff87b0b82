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
    fps: float | None = Field(None, gt=0, le=1000)  # overrides meta.json
    units: Literal["celsius", "kelvin", "centikelvin", "raw14"] | None = None  # overrides meta.json
    kelvin_per_count: float = Field(0.04, gt=0, le=1)  # for raw14
    width: int | None = Field(None, ge=1)  # for raw .y16 files
    height: int | None = Field(None, ge=1)

    def check_selected(self) -> None:
        if not self.path:
            raise ValueError("path: needed when source.kind is replay")


class ReplaySource:
    """Frames of a recording, paced at `speed` × real time (0 = as fast as possible), optionally looped.

    Frame times: paced replays stamp frames with time.monotonic() at hand-over; at speed 0 the time is
    virtual (start + index / fps), so timings in the safety logic mean the same as in real time.
    """

    kind = "replay"
    config_model: ClassVar[type[PluginConfig] | None] = ReplayConfig  # as FrameSource declares it

    def __init__(self, config: ReplayConfig, recording: Recording | None = None) -> None:
        self.config = config
        self.recording = recording
        self.fps = config.fps or 8.7
        self.realtime = config.speed > 0
        self._index = 0
        self._seq = 0
        self._t0 = 0.0
        self._next_due = 0.0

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
        self._t0 = time.monotonic()
        self._next_due = self._t0
        self._index = 0
        self._seq = 0

    def read(self, timeout: float) -> Frame | None:
        rec = self.recording
        assert rec is not None, "open() first"
        if self._index >= len(rec):
            if not self.config.loop or len(rec) == 0:
                raise EndOfStream(rec.path)
            self._index = 0
        period = 1.0 / self.fps
        if self.realtime:
            wait = self._next_due - time.monotonic()
            if wait > timeout:
                time.sleep(max(0.0, timeout))
                return None
            if wait > 0:
                time.sleep(wait)
            self._next_due += period / self.config.speed
            if self._next_due < time.monotonic() - 1.0:  # fell far behind (debugger, suspend): resync
                self._next_due = time.monotonic()
            t = time.monotonic()
        else:
            t = self._t0 + self._seq * period
        i = self._index
        self._index += 1
        self._seq += 1
        return Frame(pixels=rec.frames[i], seq=self._seq, t=t, truth=rec.truths[i], meta={"index": i})

    def close(self) -> None:
        pass

    def request_ffc(self) -> bool:
        """A recording has no shutter: the request is logged (ffc_requested, forwarded false), nothing else."""
        return False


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
