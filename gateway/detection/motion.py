"""Paper Method A (movement): difference to a reference frame, positive when enough pixels changed.

Barros et al. subtract a reference frame from the new one; the frame is positive when at least 5 % of the
pixels are active; when there is no movement the new frame becomes the reference. Here:

- a pixel is active when |frame - reference| >= `pixel_delta_k` (kelvin, the same in °C);
- the frame is positive when active pixels >= `active_fraction` × the frame's pixels (default 0.05);
- a negative frame becomes the new reference; a positive frame leaves the reference where it was;
- the first frame (and the first after `reset()` or a change of frame shape) becomes the reference and is
  negative, with `ready=False` (nothing to compare with yet, so the safety logic stays in STOP);
- a frame with non-finite pixels (NaN, inf) is negative with `ready=False` and never becomes the
  reference, so one corrupt frame cannot blind the detector for good.

`mask` is the foreground behind a positive decision: the active pixels when positive, all False when
negative (`extra["active_fraction"]` always has the measured fraction). The method decides about the
frame, not about objects, so it reports no blobs: zones count the mask's pixels inside each zone
(gateway/zones.py, the mask path), and `people` is 1 on a positive frame ("someone"). Splitting the mask
into connected components would cost ~0.3 ms per positive frame and add nothing the paper's rule knows.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from gateway.config import PluginConfig, PluginSections
from gateway.detection import Detection
from gateway.frame import Frame


class MotionConfig(PluginConfig):
    """Paper Method A: difference to a reference frame."""

    pixel_delta_k: float = Field(0.5, gt=0, le=50)  # measured choice: docs/detection.md, Method A
    active_fraction: float = Field(0.05, gt=0, le=1)


def min_count(fraction: float, total: int) -> int:
    """Smallest whole number of pixels that is at least `fraction` of `total` (at least 1)."""
    # the epsilon keeps 0.05 × 19200 = 960 from becoming 961 through binary rounding
    return max(1, math.ceil(fraction * total - 1e-9))


class MotionDetector:
    """The paper's Method A: frame difference to a reference that advances only on negative frames."""

    name = "motion"
    config_model = MotionConfig

    def __init__(self, config: MotionConfig | None = None) -> None:
        self.config = config if config is not None else MotionConfig()
        # (reference, |difference|, active pixels) for the current frame shape; None = no reference yet
        self._buffers: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._threshold = 0

    @classmethod
    def from_config(cls, config: PluginSections) -> MotionDetector:
        return cls(config.section(MotionConfig))

    @classmethod
    def smallest_person_px(cls, config: PluginSections, shape: tuple[int, int]) -> int:
        """Method A decides about the frame: it needs `active_fraction` of the frame's pixels."""
        return min_count(config.section(MotionConfig).active_fraction, int(shape[0]) * int(shape[1]))

    def reset(self) -> None:
        """Forget the reference: the next frame becomes it."""
        self._buffers = None

    def _allocate(self, shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self._buffers = (np.empty(shape, dtype=np.float32), np.empty(shape, dtype=np.float32),
                         np.empty(shape, dtype=bool))
        total = shape[0] * shape[1]
        self._threshold = min_count(self.config.active_fraction, total)
        return self._buffers

    def detect(self, frame: Frame) -> Detection:
        pixels = np.asarray(frame.pixels, dtype=np.float32)
        shape = pixels.shape
        if not np.isfinite(pixels.sum(dtype=np.float64)):
            return Detection(present=False, mask=np.zeros(shape, dtype=bool), ready=False,
                             extra={"invalid": True, "active_fraction": None})
        if self._buffers is None or self._buffers[0].shape != shape:
            np.copyto(self._allocate(shape)[0], pixels)
            return Detection(present=False, mask=np.zeros(shape, dtype=bool), ready=False,
                             extra={"active_fraction": 0.0, "reference_updated": True})
        reference, diff, active = self._buffers
        np.subtract(pixels, reference, out=diff)
        np.abs(diff, out=diff)
        np.greater_equal(diff, np.float32(self.config.pixel_delta_k), out=active)
        count = int(np.count_nonzero(active))
        fraction = count / active.size
        present = count >= self._threshold
        if not present:
            np.copyto(reference, pixels)
            return Detection(present=False, mask=np.zeros(shape, dtype=bool),
                             extra={"active_fraction": fraction, "reference_updated": True})
        mask = active.copy()  # the Detection owns its mask; the buffer is reused next frame
        return Detection(present=True, mask=mask, people=1,
                         extra={"active_fraction": fraction, "reference_updated": False})
