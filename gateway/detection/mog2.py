"""`mog2`: the OpenCV baseline a user would reach for: MOG2 background subtraction + contour-area threshold.

Frames go to OpenCV as 8-bit grey at a fixed 0.1 K per level centred on the first frame's median (what a
user feeding a thermal camera to OpenCV does; a fixed scale, not a per-frame min-max stretch, so a person
entering does not change every pixel's grey), so `var_threshold` is a squared Mahalanobis distance in those
grey levels. Foreground pixels are cleaned
with a 3×3 opening (frames of 60 rows or more), outer contours of at least `min_area_fraction` of the frame are blobs. MOG2 knows
nothing of temperature: it also fires on cold changes and learns a person who stays still into its model
(that is what the comparison in docs/detection.md shows). Needs opencv-python-headless (the `opencv`
extra); imported when the detector is built, with a clear error when it is missing.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from gateway.config import PluginConfig, PluginSections
from gateway.detection import Blob, Detection
from gateway.detection.blobs import people_in_area
from gateway.detection.presence import PresenceConfig
from gateway.frame import Frame


class Mog2Config(PluginConfig):
    """OpenCV MOG2 + contour-area threshold baseline (needs the `opencv` extra)."""

    history: int = Field(500, ge=1, le=100_000)
    var_threshold: float = Field(16.0, gt=0, le=10_000)
    min_area_fraction: float = Field(0.002, gt=0, lt=1)


def _cv2():
    try:
        import cv2
    except ImportError as err:  # pragma: no cover - depends on the installation
        raise RuntimeError("detector 'mog2' needs OpenCV: pip install 'thermal-gateway[opencv]' "
                           f"(opencv-python-headless); import failed: {err}") from None
    return cv2


KELVIN_PER_LEVEL = 0.1  # °C -> 8-bit grey: 0.1 K per level, 25.6 K around the first frame's median


class Mog2Detector:
    """OpenCV MOG2 background subtraction with a contour-area threshold (baseline for comparisons)."""

    name = "mog2"
    config_model = Mog2Config

    def __init__(self, config: Mog2Config | None = None, person_area_fraction: float | None = None) -> None:
        self.config: Mog2Config = config if config is not None else Mog2Config()
        # detector.presence's typical area of one person, for splitting merged blobs
        self._person_fraction = (person_area_fraction if person_area_fraction is not None
                                 else PresenceConfig().person_area_fraction)
        self._cv2 = _cv2()
        self._kernel = np.ones((3, 3), dtype=np.uint8)
        self._k_per_level = KELVIN_PER_LEVEL
        self.reset()

    @classmethod
    def from_config(cls, config: PluginSections) -> Mog2Detector:
        return cls(config.section(Mog2Config), config.section(PresenceConfig).person_area_fraction)

    @classmethod
    def smallest_person_px(cls, config: PluginSections, shape: tuple[int, int]) -> int:
        """Its contour minimum (min_area_fraction of the frame)."""
        return max(1, int(round(config.section(Mog2Config).min_area_fraction * int(shape[0]) * int(shape[1]))))

    def reset(self) -> None:
        c = self.config
        self._model = self._cv2.createBackgroundSubtractorMOG2(
            history=c.history, varThreshold=c.var_threshold, detectShadows=False)
        self._frames = 0
        self._shape: tuple[int, int] | None = None
        self._offset_c: float | None = None

    def detect(self, frame: Frame) -> Detection:
        cv2 = self._cv2
        pixels = np.asarray(frame.pixels)
        if pixels.ndim != 2 or pixels.size == 0 or not np.isfinite(pixels).all():
            shape = pixels.shape if pixels.ndim == 2 else (0, 0)
            return Detection(present=False, mask=np.zeros(shape, dtype=bool), ready=False,
                             extra={"invalid": "not a finite 2-D image"})
        if pixels.shape != self._shape:
            self.reset()
            self._shape = (int(pixels.shape[0]), int(pixels.shape[1]))
        if self._offset_c is None:  # grey 128 = the first frame's median
            self._offset_c = float(np.median(pixels)) - 128 * self._k_per_level
        grey = (pixels - np.float32(self._offset_c)) * np.float32(1.0 / self._k_per_level)
        img = np.clip(grey, 0, 255).astype(np.uint8)
        raw = self._model.apply(img)
        self._frames += 1
        h, w = raw.shape
        # speckle removal where a person is many pixels wide; on tiny sensors it would erase the person
        fg = cv2.morphologyEx(raw, cv2.MORPH_OPEN, self._kernel) if min(h, w) >= 60 else raw
        min_area = max(1.0, self.config.min_area_fraction * h * w)
        contours, _ = cv2.findContours(fg, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        labels = np.zeros((h, w), dtype=np.int32)
        blobs: list[Blob] = []
        person_px = self._person_fraction * h * w
        for contour in sorted(contours, key=cv2.contourArea, reverse=True):
            if cv2.contourArea(contour) < min_area:
                continue
            label = len(blobs) + 1
            cv2.drawContours(labels, [contour], -1, label, thickness=cv2.FILLED)
            inside = labels == label
            area = int(inside.sum())
            if area == 0:
                continue
            ys, xs = np.nonzero(inside)
            values = pixels[inside]
            x, y, bw, bh = cv2.boundingRect(contour)
            blobs.append(Blob(label=label, area=area, centroid=(float(xs.mean()), float(ys.mean())),
                              bbox=(x, y, x + bw, y + bh), peak_c=float(values.max()),
                              mean_c=float(values.mean()), people=people_in_area(area, person_px)))
        return Detection(present=bool(blobs), mask=labels > 0, blobs=tuple(blobs), labels=labels,
                         people=sum(b.people for b in blobs), ready=self._frames > 1)
