"""Stream health: is this frame fit to decide on? Frame -> the fault conditions it shows right now.

Conditions are raw and per frame; the safety logic latches them into faults (raised at once, cleared only
after the condition has been gone for `safety.fault_clear_s`). Checks, in order:
- INVALID_FRAME: shape differs from `expected_shape` (or from the first frame), NaN/inf, or a pixel outside
  `min_valid_c..max_valid_c`. An invalid frame is not checked further and must not reach the detector.
- FFC_BLIND: the camera is in a flat-field correction (Frame.ffc_in_progress or telemetry FFC state 2) and
  `ffc_stop` is set. The image is frozen meanwhile, so the frozen and tamper checks pause.
- FROZEN_STREAM: `frozen_frames` consecutive identical frames outside FFC, or a telemetry frame counter that
  does not advance for as many frames.
- CAMERA_TAMPERED: the scene is uniform (p99 - p1 below `tamper_uniform_k`: masked lens), or its median
  jumped by more than `tamper_shift_k` from the slowly tracked median of healthy frames (covered, blinded).
  The reference median is not updated while tampered, so a covered camera stays faulted until uncovered.
- CAMERA_OVERHEAT: telemetry overheat bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gateway.faults import Fault
from gateway.frame import Frame
from gateway.profile import SafetyConfig

REFERENCE_ALPHA = 0.05  # per frame: the tamper reference follows slow drift (minutes), not a sudden jump
LEPTON_FFC_IN_PROGRESS = 2
_SUBSAMPLE_MIN = 64  # frames at least this tall and wide take their percentiles from every 2nd pixel


@dataclass(slots=True)
class HealthReport:
    """The fault conditions one frame shows, with a message per condition."""

    conditions: int = 0
    messages: dict[int, str] = field(default_factory=dict)
    median_c: float | None = None
    spread_k: float | None = None

    def add(self, fault: Fault, message: str) -> None:
        self.conditions |= int(fault)
        self.messages[int(fault)] = message

    @property
    def valid(self) -> bool:
        return not self.conditions & Fault.INVALID_FRAME


def _percentiles(px: np.ndarray) -> tuple[float, float, float]:
    """Nearest-rank p1, median and p99 of every 2nd pixel of every 2nd row (of all pixels in frames below
    64x64): a partition at the median, then one of each half. np.partition with the three ranks at once is
    ~5x slower on a 160x120 frame (~290 us against ~55 us), np.percentile more; the subsample of a quarter
    of the pixels costs ~15 us. The tamper checks compare these with kelvin thresholds: a lens mask or a
    cover changes the whole image, which a quarter of its pixels show as well as all of them."""
    if px.shape[0] >= _SUBSAMPLE_MIN and px.shape[1] >= _SUBSAMPLE_MIN:
        px = px[::2, ::2]
    n = px.size
    r1, mid, r99 = int(0.01 * (n - 1)), (n - 1) // 2, int(0.99 * (n - 1))
    part = np.partition(px.ravel(), mid)
    low = np.partition(part[:mid], r1)[r1] if r1 < mid else part[mid]
    high = np.partition(part[mid + 1:], r99 - mid - 1)[r99 - mid - 1] if r99 > mid else part[mid]
    return float(low), float(part[mid]), float(high)


class StreamHealth:
    """Per-frame checks of the camera stream: invalid, frozen, FFC blind, tampered, overheated."""

    def __init__(self, config: SafetyConfig) -> None:
        self.config = config
        expected = config.expected_shape
        self.shape: tuple[int, int] | None = (int(expected[0]), int(expected[1])) if expected else None
        self._previous: np.ndarray | None = None
        self._identical = 1  # length of the current run of identical frames
        self._previous_counter: int | None = None
        self._same_counter = 1
        self.reference_median: float | None = None

    def reset(self) -> None:
        """Forget the stream (after the source was reopened): frozen and tamper references start again."""
        self._previous = None
        self._identical = 1
        self._previous_counter = None
        self._same_counter = 1
        self.reference_median = None

    def check(self, frame: Frame) -> HealthReport:
        c = self.config
        report = HealthReport()
        px = frame.pixels
        if px.ndim != 2:
            report.add(Fault.INVALID_FRAME, f"frame has {px.ndim} dimensions, expected 2 (H x W)")
            return report
        shape = (int(px.shape[0]), int(px.shape[1]))
        if self.shape is None:
            self.shape = shape
        if shape != self.shape:
            report.add(Fault.INVALID_FRAME, f"frame is {shape[1]}x{shape[0]}, expected {self.shape[1]}x{self.shape[0]}")
            return report
        lo, hi = float(px.min()), float(px.max())  # NaN when any pixel is, +-inf when one is infinite
        if not (math.isfinite(lo) and math.isfinite(hi)):
            report.add(Fault.INVALID_FRAME, "frame contains NaN or infinite pixels")
            return report
        if lo < c.min_valid_c or hi > c.max_valid_c:
            report.add(Fault.INVALID_FRAME, f"pixels {lo:.1f}..{hi:.1f} °C outside the plausible "
                                            f"{c.min_valid_c:g}..{c.max_valid_c:g} °C")
            return report

        tel = frame.telemetry
        in_ffc = frame.ffc_in_progress or (tel is not None and tel.ffc_state == LEPTON_FFC_IN_PROGRESS)
        if in_ffc and c.ffc_stop:
            report.add(Fault.FFC_BLIND, "flat-field correction in progress: the image is frozen")
        if tel is not None and tel.overheat:
            report.add(Fault.CAMERA_OVERHEAT, "the camera reports overheat in its telemetry")

        if in_ffc:
            # the Lepton freezes its output during FFC: identical frames are expected, start counting afresh
            self._identical = 1
            self._same_counter = 1
        else:
            if self._previous is not None and np.array_equal(px, self._previous):
                self._identical += 1
            else:
                self._identical = 1
            counter = tel.frame_counter if tel is not None else None
            if counter is not None and counter == self._previous_counter:
                self._same_counter += 1
            else:
                self._same_counter = 1
            self._previous_counter = counter
            if self._identical >= c.frozen_frames:
                report.add(Fault.FROZEN_STREAM, f"{self._identical} identical frames in a row")
            elif self._same_counter >= c.frozen_frames:
                report.add(Fault.FROZEN_STREAM, f"telemetry frame counter stuck at {counter} for "
                                                f"{self._same_counter} frames")
        if self._previous is None or self._previous.shape != px.shape:
            self._previous = px.copy()
        else:
            np.copyto(self._previous, px)

        p1, median, p99 = _percentiles(px)
        report.median_c = median
        report.spread_k = p99 - p1
        if not in_ffc:
            tampered = False
            if report.spread_k < c.tamper_uniform_k:
                tampered = True
                report.add(Fault.CAMERA_TAMPERED, f"scene is uniform (p99-p1 = {report.spread_k:.2f} K "
                                                  f"< {c.tamper_uniform_k:g} K): lens masked?")
            if self.reference_median is not None and abs(median - self.reference_median) > c.tamper_shift_k:
                tampered = True
                report.add(Fault.CAMERA_TAMPERED, f"scene median {median:.1f} °C jumped from "
                                                  f"{self.reference_median:.1f} °C: camera covered or blinded?")
            if not tampered:
                ref = self.reference_median
                self.reference_median = median if ref is None else ref + REFERENCE_ALPHA * (median - ref)
        return report
