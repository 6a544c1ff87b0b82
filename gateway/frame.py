"""The Frame: one thermal image in degrees Celsius, as every stage after the source sees it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

KELVIN_OFFSET = 273.15


@dataclass(frozen=True, slots=True)
class Telemetry:
    """Camera telemetry that came with a frame (Lepton telemetry rows, or simulated)."""

    frame_counter: int | None = None
    uptime_ms: int | None = None
    fpa_temp_c: float | None = None
    ffc_state: int | None = None  # Lepton: 0 never, 1 imminent, 2 in progress, 3 complete
    ffc_desired: bool = False
    last_ffc_ms: int | None = None
    shutter_lockout: bool = False
    overheat: bool = False
    tlinear_enabled: bool | None = None
    tlinear_resolution: float | None = None  # kelvin per count: 0.01 or 0.1


@dataclass(frozen=True, slots=True)
class PersonTruth:
    """Ground truth for one simulated person in one frame."""

    x: float  # centre, pixel coordinates
    y: float
    zones: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Truth:
    """Ground truth for one frame: from labels.csv of a recording, or from the synthetic scenario."""

    human_present: bool
    count: int
    people: tuple[PersonTruth, ...] = ()


@dataclass(slots=True)
class Frame:
    """One thermal image: H×W float32 °C pixels, source counter, monotonic capture time, flags."""

    pixels: np.ndarray
    seq: int
    t: float
    telemetry: Telemetry | None = None
    ffc_imminent: bool = False
    ffc_in_progress: bool = False
    truth: Truth | None = None
    meta: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return self.pixels.shape


UNITS = ("celsius", "kelvin", "centikelvin", "raw14")


def to_celsius(raw: np.ndarray, units: str, kelvin_per_count: float = 0.04,
               raw14_offset_c: float | None = None) -> np.ndarray:
    """Convert a frame (or a stack) in `units` to float32 °C.

    raw14 counts from a non-radiometric Lepton are not calibrated: they are scaled by `kelvin_per_count`
    around an offset so that the median of the data sits at `raw14_offset_c` (default 20 °C). This gives
    temperature *differences* that are roughly right, which is what the detectors use.
    """
    a = np.asarray(raw)
    if units == "celsius":
        return a.astype(np.float32, copy=False)
    if units == "kelvin":
        return (a.astype(np.float32) - np.float32(KELVIN_OFFSET)).astype(np.float32)
    if units == "centikelvin":
        return (a.astype(np.float32) / np.float32(100.0) - np.float32(KELVIN_OFFSET)).astype(np.float32)
    if units == "raw14":
        base = 20.0 if raw14_offset_c is None else raw14_offset_c
        median = float(np.median(a))
        return ((a.astype(np.float32) - np.float32(median)) * np.float32(kelvin_per_count)
                + np.float32(base)).astype(np.float32)
    raise ValueError(f"units: unknown {units!r}; allowed: {', '.join(UNITS)}")
