"""Paper Method B (regions of interest): grid regions whose mean is well above the whole frame's mean.

Barros et al. split the 160×120 frame into four 80×60 quadrants; a quadrant is of interest when its mean
is at least 20 % above the mean of the whole frame. Here the grid is `rows` × `cols` (default 2 × 2) and a
region is of interest when

    mean(region) >= (1 + ratio) × mean(frame)        (ratio default 0.20)

computed on °C values. The paper does not say which units; in kelvin the rule could never fire in a work
cell (a 20 °C scene is 293 K, so a region would need a mean of 352 K = 79 °C), so °C it is. The rule is
relative to 0 °C and so depends on the ambient temperature: at 20 °C ambient a quadrant must average 4 K
above the frame, at 30 °C 6 K; at or below 0 °C the rule is meaningless (it fires on cold regions).
It is kept exactly as the paper has it: this is a reference detector, not our default.

Grid boundaries: row edges at floor(i × H / rows), column edges at floor(j × W / cols), so every pixel is
in exactly one region and sizes differ by at most one pixel (161 × 121 in 2 × 2 gives 80/81 columns and
60/61 rows; the extra column and row go to the right and bottom regions). Regions are numbered row-major
from the top left: with 2 × 2, 0 = top left, 1 = top right, 2 = bottom left, 3 = bottom right.

`mask` is the union of the regions of interest; `regions` says which fired; one Blob per region of
interest (label = region index + 1, one person), so zones can count occupancy.
A frame with non-finite pixels is negative with `ready=False`.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from gateway.config import PluginConfig, PluginSections
from gateway.detection import Blob, Detection
from gateway.frame import Frame


class RegionsConfig(PluginConfig):
    """Paper Method B: regions whose mean is `ratio` above the frame mean (°C)."""

    rows: int = Field(2, ge=1, le=64)
    cols: int = Field(2, ge=1, le=64)
    ratio: float = Field(0.20, gt=0, le=10)


def grid_edges(size: int, parts: int) -> np.ndarray:
    """Start index of each of `parts` nearly equal slices of `size` (floor(i × size / parts))."""
    if parts > size:
        raise ValueError(f"cannot split {size} pixels into {parts} regions")
    return (np.arange(parts) * size) // parts


class RegionsDetector:
    """The paper's Method B: a grid region is of interest when its mean is `ratio` above the frame mean."""

    name = "regions"
    config_model = RegionsConfig

    def __init__(self, config: RegionsConfig | None = None) -> None:
        self.config = config if config is not None else RegionsConfig()
        self._shape: tuple[int, int] | None = None

    @classmethod
    def from_config(cls, config: PluginSections) -> RegionsDetector:
        return cls(config.section(RegionsConfig))

    @classmethod
    def smallest_person_px(cls, config: PluginSections, shape: tuple[int, int]) -> int:
        """Method B decides about the frame: a person must warm a whole grid region."""
        c = config.section(RegionsConfig)
        return max(1, (int(shape[0]) // max(1, c.rows)) * (int(shape[1]) // max(1, c.cols)))

    def reset(self) -> None:
        """Nothing to forget: Method B looks at one frame at a time."""

    def _prepare(self, shape: tuple[int, int]) -> None:
        rows, cols = self.config.rows, self.config.cols
        h, w = shape
        self._row_edges = grid_edges(h, rows)
        self._col_edges = grid_edges(w, cols)
        row_sizes = np.diff(np.append(self._row_edges, h))
        col_sizes = np.diff(np.append(self._col_edges, w))
        self._counts = np.outer(row_sizes, col_sizes).astype(np.float64)
        # region index of every row / column, for painting the mask without loops
        self._row_region = np.repeat(np.arange(rows), row_sizes)
        self._col_region = np.repeat(np.arange(cols), col_sizes)
        self._boxes = [(int(self._col_edges[c]), int(self._row_edges[r]),
                        int(self._col_edges[c] + col_sizes[c]), int(self._row_edges[r] + row_sizes[r]))
                       for r in range(rows) for c in range(cols)]
        self._region_ids = np.arange(1, rows * cols + 1, dtype=np.int32).reshape(rows, cols)
        self._shape = shape

    def region_means(self, pixels: np.ndarray) -> np.ndarray:
        """rows × cols array of region means (°C) of `pixels`, for the current grid."""
        if self._shape != pixels.shape:
            self._prepare(pixels.shape)
        return self._sums(pixels) / self._counts

    def _sums(self, pixels: np.ndarray) -> np.ndarray:
        return np.add.reduceat(np.add.reduceat(pixels, self._row_edges, axis=0, dtype=np.float64),
                               self._col_edges, axis=1)

    def detect(self, frame: Frame) -> Detection:
        pixels = np.asarray(frame.pixels, dtype=np.float32)
        if self._shape != pixels.shape:
            self._prepare(pixels.shape)
        sums = self._sums(pixels)
        total = float(sums.sum())
        if not np.isfinite(total):
            return Detection(present=False, mask=np.zeros(pixels.shape, dtype=bool), ready=False,
                             regions=(False,) * sums.size, extra={"invalid": True})
        means = sums / self._counts
        frame_mean = total / pixels.size
        fired = means >= (1.0 + self.config.ratio) * frame_mean
        regions = tuple(bool(v) for v in fired.ravel())
        extra = {"frame_mean_c": frame_mean, "region_means_c": means.ravel().tolist()}
        if not fired.any():
            return Detection(present=False, mask=np.zeros(pixels.shape, dtype=bool), regions=regions,
                             extra=extra)
        label_grid = np.where(fired, self._region_ids, 0)
        labels = label_grid[self._row_region[:, None], self._col_region[None, :]]
        mask = labels > 0
        peaks = np.maximum.reduceat(np.maximum.reduceat(pixels, self._row_edges, axis=0),
                                    self._col_edges, axis=1).ravel()
        flat_means = means.ravel()
        blobs = []
        for i in np.flatnonzero(fired.ravel()):
            x0, y0, x1, y1 = self._boxes[i]
            blobs.append(Blob(label=int(i) + 1, area=(x1 - x0) * (y1 - y0),
                              centroid=((x0 + x1 - 1) / 2.0, (y0 + y1 - 1) / 2.0), bbox=(x0, y0, x1, y1),
                              peak_c=float(peaks[i]), mean_c=float(flat_means[i]), people=1))
        return Detection(present=True, mask=mask, blobs=tuple(blobs), labels=labels, regions=regions,
                         people=len(blobs), extra=extra)
