"""Detectors: Frame -> Detection. One module per method, chosen by `detector.kind` in the profile.

`motion`, `regions`, `hybrid` are the paper's Methods A, B and A or B, kept as reference detectors;
`presence` is the default; `mog2` is the OpenCV baseline (optional extra).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Protocol

import numpy as np

from gateway.config import PluginConfig, PluginSections
from gateway.frame import Frame
from gateway.plugins import lookup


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
    """Anything with `detect(frame) -> Detection` and `reset()`, built from the profile's detector section."""

    name: str
    config_model: ClassVar[type[PluginConfig] | None]  # its own section, detector.<name>; None = no settings

    @classmethod
    def from_config(cls, config: PluginSections) -> Detector:
        """Build it from the profile's `detector` section (its own sub-section, and others it borrows)."""

    @classmethod
    def smallest_person_px(cls, config: PluginSections, shape: tuple[int, int]) -> int:
        """The smallest blob, in pixels, it can report as a person in a frame of `shape` (the layout check)."""

    def detect(self, frame: Frame) -> Detection: ...

    def reset(self) -> None: ...


@dataclass(frozen=True, slots=True)
class DetectorEntry:
    """One row of the detector table."""

    target: str  # "package.module:Class"; the class's `name` is the row's key (checked when assembled)
    code: int  # Modbus holding register 7 (configuration read-back); unique, 0 means unknown


# kind -> entry. Adding a detector is one new module and one entry here: the profile schema
# (detector.kind, detector.<kind>), the layout check and the register map follow. The first is the default.
DETECTORS: dict[str, DetectorEntry] = {
    "presence": DetectorEntry("gateway.detection.presence:PresenceDetector", 1),
    "motion": DetectorEntry("gateway.detection.motion:MotionDetector", 2),
    "regions": DetectorEntry("gateway.detection.regions:RegionsDetector", 3),
    "hybrid": DetectorEntry("gateway.detection.hybrid:HybridDetector", 4),
    "mog2": DetectorEntry("gateway.detection.mog2:Mog2Detector", 5),
}


def detector_class(kind: str) -> type[Detector]:
    """The class registered as `kind` (ValueError listing the allowed kinds when there is none)."""
    cls: type[Detector] = lookup({k: e.target for k, e in DETECTORS.items()}, kind, "detector")
    return cls


def detector_code(kind: str) -> int:
    """The code of `kind` in the configuration read-back (Modbus holding register 7); 0 = unknown."""
    entry = DETECTORS.get(kind)
    return entry.code if entry is not None else 0


def smallest_person_px(config: PluginSections, shape: tuple[int, int]) -> int:
    """The smallest blob, in pixels, the configured detector can report as a person in a frame of `shape`."""
    return int(detector_class(config.kind).smallest_person_px(config, (int(shape[0]), int(shape[1]))))


def make_detector(config: PluginSections, kind: str | None = None) -> Detector:
    """Build the detector named by `kind` (default: config.kind) with its settings from `config`."""
    return detector_class(kind or config.kind).from_config(config)
