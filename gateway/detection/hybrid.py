"""Paper hybrid: Method B (regions) first, then Method A (motion); positive when either is.

Both methods run on every frame, so Method A's reference keeps advancing even on frames that Method B
already called positive (the paper's "B first, then A" is an order, not a short cut). The result:

- `present` = regions.present or motion.present;
- `mask` = the union of both masks (each is all False when its method was negative);
- `regions` = which grid regions fired (Method B);
- no blobs, as for Method A: zones count the union's pixels inside each zone, `people` is 1 when positive;
- `ready` only when both are ready (Method A is not on its first frame), so the first frame keeps the
  safety logic in STOP;
- `extra` has both methods' figures under "motion" and "regions".
"""

from __future__ import annotations

import numpy as np

from gateway.config import PluginSections
from gateway.detection import Detection
from gateway.detection.motion import MotionConfig, MotionDetector
from gateway.detection.regions import RegionsConfig, RegionsDetector
from gateway.frame import Frame


class HybridDetector:
    """The paper's hybrid: Method B then Method A on every frame, positive if either says so."""

    name = "hybrid"
    config_model = None  # no section of its own: it runs detector.motion and detector.regions

    def __init__(self, motion: MotionConfig | None = None, regions: RegionsConfig | None = None) -> None:
        self.regions = RegionsDetector(regions)
        self.motion = MotionDetector(motion)

    @classmethod
    def from_config(cls, config: PluginSections) -> HybridDetector:
        return cls(config.section(MotionConfig), config.section(RegionsConfig))

    @classmethod
    def smallest_person_px(cls, config: PluginSections, shape: tuple[int, int]) -> int:
        """Either method may report: the smaller of the two."""
        return min(MotionDetector.smallest_person_px(config, shape), RegionsDetector.smallest_person_px(config, shape))

    def reset(self) -> None:
        """Reset both methods (Method A forgets its reference)."""
        self.regions.reset()
        self.motion.reset()

    def detect(self, frame: Frame) -> Detection:
        b = self.regions.detect(frame)
        a = self.motion.detect(frame)
        extra = {"regions": b.extra, "motion": a.extra, "regions_present": b.present, "motion_present": a.present}
        ready = a.ready and b.ready
        if not (a.present or b.present):
            return Detection(present=False, mask=b.mask, regions=b.regions, ready=ready, extra=extra)
        if a.present and b.present:
            mask = np.logical_or(a.mask, b.mask)
        else:
            mask = a.mask if a.present else b.mask
        return Detection(present=True, mask=mask, regions=b.regions, people=1, ready=ready, extra=extra)
