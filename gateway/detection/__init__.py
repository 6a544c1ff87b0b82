"""Detectors: Frame -> Detection. One module per method, chosen by `detector.kind` in the profile.

`motion`, `regions`, `hybrid` are the paper's Methods A, B and A or B, kept as reference detectors;
`presence` is the default; `mog2` is the OpenCV baseline (optional extra).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from gateway.frame import Frame
from gateway.profile import DetectorConfig


@dataclass(frozen=True, slots=True)
class Blob:
    """One warm connected component: a person or a group of people (or a candidate)."""

    label: int  # value of this blob in Detection.labels
    area: int  # pixels
    centroid: tuple[float, float]  # (x, y) pixel coordinates
    bbox: tuple[int, int, int, int]  # x0, y0, x1, y1 (inclusive-exclusive)
    peak_c: float
    mean_c: float
    people: int = 1  # estimated people in this blob (merged blobs split by area)
    track_id: int = 0  # stable id across frames, 0 = not tracked


@dataclass(slots=True)
class Detection:
    """What a detector found in one frame; every detector returns this so zones treat all alike."""

    present: bool
    mask: np.ndarray  # H×W bool foreground (active pixels for A, regions of interest for B)
    blobs: tuple[Blob, ...] = ()
    labels: np.ndarray | None = None  # H×W int32, blob.label where a blob is, 0 elsewhere
    regions: tuple[bool, ...] = ()  # which grid regions fired (regions/hybrid)
    people: int = 0  # estimated people in the frame
    ready: bool = True  # False while the detector warms up (safety stays in STOP)
    extra: dict = field(default_factory=dict)
    scene_shift: bool = False  # the taught cell model no longer matches the scene (camera moved?): a fault


class Detector(Protocol):
    """Anything with `detect(frame) -> Detection` and `reset()`."""

    name: str

    def detect(self, frame: Frame) -> Detection: ...

    def reset(self) -> None: ...


# kind -> "module:Class"; adding a detector touches one new module and one entry here.
DETECTORS: dict[str, str] = {
    "motion": "gateway.detection.motion:MotionDetector",
    "regions": "gateway.detection.regions:RegionsDetector",
    "hybrid": "gateway.detection.hybrid:HybridDetector",
    "presence": "gateway.detection.presence:PresenceDetector",
    "mog2": "gateway.detection.mog2:Mog2Detector",
}


def smallest_person_px(config: DetectorConfig, shape: tuple[int, int]) -> int:
    """The smallest blob, in pixels, the configured detector can report as a person in a frame of `shape`.

    `presence`: its minimum blob (detector.presence.min_blob_fraction, at least min_blob_floor_px): inside
    protective and warning zones a human-warm blob that moves is a person from that size on. The paper's
    detectors decide about the frame: `motion` needs `active_fraction` of the frame, `regions` a whole grid
    region, `hybrid` the smaller of the two; `mog2` its contour minimum.
    """
    h, w = int(shape[0]), int(shape[1])
    n = h * w
    kind = config.kind
    if kind == "presence":
        p = config.presence
        return max(int(p.min_blob_floor_px), int(round(p.min_blob_fraction * n)))
    motion_px = max(1, math.ceil(config.motion.active_fraction * n - 1e-9))
    regions_px = max(1, (h // max(1, config.regions.rows)) * (w // max(1, config.regions.cols)))
    if kind == "motion":
        return motion_px
    if kind == "regions":
        return regions_px
    if kind == "hybrid":
        return min(motion_px, regions_px)
    if kind == "mog2":
        return max(1, int(round(config.mog2.min_area_fraction * n)))
    raise ValueError(f"detector {kind!r} is unknown; allowed: {', '.join(DETECTORS)}")


def make_detector(config: DetectorConfig, kind: str | None = None) -> Detector:
    """Build the detector named by `kind` (default: config.kind) with its settings from `config`."""
    kind = kind or config.kind
    try:
        target = DETECTORS[kind]
    except KeyError:
        raise ValueError(f"detector {kind!r} is unknown; allowed: {', '.join(DETECTORS)}") from None
    module_name, cls_name = target.split(":")
    cls = getattr(importlib.import_module(module_name), cls_name)
    return cls(config)
