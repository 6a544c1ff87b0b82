"""Blobs: connected warm components of a foreground mask, with their statistics and a people estimate.

Pure numpy/scipy on whole frames (scipy.ndimage.label, bincount); no per-pixel Python loops. Used by the
`presence` detector and available to any other detector that has a foreground mask.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from gateway.detection import Blob

# 8-connectivity: a person seen diagonally across pixels stays one blob
CONNECTIVITY = np.ones((3, 3), dtype=bool)

_cv2: Any
try:  # the optional `opencv` extra: the same 8-connected labelling at a quarter of scipy's fixed cost
    import cv2 as _cv2
except ImportError:  # pragma: no cover - depends on the installation
    _cv2 = None


_ndimage: Any = None


def scipy_ndimage() -> Any:
    """scipy.ndimage, imported on first use rather than with this module: importing the profile schema (which
    imports every detector's settings) then costs no scipy, so the commands that build no detector
    (`thermal-gateway check`, `health`, a profile error) start ~0.3 s sooner. The detector that uses it calls
    this when it is built, so the import never falls on a frame."""
    global _ndimage
    if _ndimage is None:
        from scipy import ndimage

        _ndimage = ndimage
    return _ndimage


def label8(mask: np.ndarray, use_opencv: bool = True) -> tuple[np.ndarray, int]:
    """8-connected components of a bool mask: (int32 labels 1..n, 0 = background; n).

    scipy.ndimage.label; when OpenCV is installed, cv2.connectedComponents gives the same partition
    (numbering may differ) with less overhead per call, which dominates on small frames.
    """
    if use_opencv and _cv2 is not None:
        n, labels = _cv2.connectedComponents(mask.view(np.uint8), connectivity=8, ltype=_cv2.CV_32S)
        return labels, int(n) - 1
    labels, n = scipy_ndimage().label(mask, structure=CONNECTIVITY)
    return labels.astype(np.int32, copy=False), int(n)


def min_blob_px(shape: tuple[int, int], fraction: float, floor_px: int = 2) -> int:
    """Minimum blob area in pixels for a frame of `shape`: `fraction` of its pixels, at least `floor_px`."""
    return max(int(floor_px), int(round(fraction * shape[0] * shape[1])))


def people_in_area(area: int, person_area_px: float) -> int:
    """How many people a blob of `area` pixels holds, splitting merged blobs by area (at least 1).

    Steps at 1.6, 2.6, 3.6 ... person areas: people who meet overlap a little, so two merged people cover
    less than two areas, while one person alone rarely covers more than 1.5.
    """
    if person_area_px <= 0:
        return 1
    return max(1, math.floor(area / person_area_px + 0.4))


def hysteresis_labels(low: np.ndarray, seeds: np.ndarray) -> tuple[np.ndarray, int]:
    """Label the components of `low` that contain at least one `seeds` pixel; others become 0.

    Returns (labels int32 numbered 1..n consecutively, n).
    """
    labels, n = label8(np.ascontiguousarray(low))
    return _seeded(labels, n, seeds)


def _seeded(labels: np.ndarray, n: int, seeds: np.ndarray) -> tuple[np.ndarray, int]:
    """Keep the labels (1..n) that hold a seed pixel, renumbered 1..k."""
    if n == 0:
        return labels, 0
    seeded = np.zeros(n + 1, dtype=bool)
    seeded[labels[seeds]] = True
    seeded[0] = False
    if seeded[1:].all():
        return labels, n
    remap = np.zeros(n + 1, dtype=np.int32)
    keep = np.flatnonzero(seeded)
    remap[keep] = np.arange(1, keep.size + 1, dtype=np.int32)
    return remap[labels], int(keep.size)


def find_blobs(pixels: np.ndarray, low: np.ndarray, seeds: np.ndarray, min_px: int, person_area_px: float,
               min_peak_c: float | None = None, edge_min_px: int | None = None) -> tuple[np.ndarray, list[Blob]]:
    """Blobs of the `low` mask seeded by `seeds` (hysteresis), as a full-frame label image and Blob list.

    A blob needs `min_px` pixels, or `edge_min_px` when it touches the frame edge (default: the same).
    Labelling runs only inside the bounding window of the `low` pixels: an empty or nearly empty frame
    costs almost nothing, whatever its size.
    """
    edge_px = min_px if edge_min_px is None else min(edge_min_px, min_px)
    rows = np.flatnonzero(low.any(axis=1))
    labels = np.zeros(low.shape, dtype=np.int32)
    if rows.size == 0:
        return labels, []
    cols = np.flatnonzero(low[rows[0]:rows[-1] + 1].any(axis=0))
    win = (slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1))
    low_w = low[win]
    if not np.logical_and(seeds[win], low_w).any():
        return labels, []  # specks below the seed threshold only (noise, the rim of taught machinery)
    sub, n = label8(np.ascontiguousarray(low_w))
    if n == 1:  # the common case, one blob whose box is the window: no per-label bookkeeping
        values = pixels[win][low_w]
        a = int(values.size)
        peak = float(values.max())
        x0, y0 = win[1].start, win[0].start
        at_edge = x0 == 0 or y0 == 0 or win[1].stop == low.shape[1] or win[0].stop == low.shape[0]
        if a < (edge_px if at_edge else min_px) or (min_peak_c is not None and peak < min_peak_c):
            return labels, []
        cx = float(low_w.sum(axis=0) @ np.arange(low_w.shape[1])) / a + x0
        cy = float(low_w.sum(axis=1) @ np.arange(low_w.shape[0])) / a + y0
        labels[win] = sub
        return labels, [Blob(label=1, area=a, centroid=(cx, cy), bbox=(x0, y0, win[1].stop, win[0].stop),
                             peak_c=peak, mean_c=float(values.sum(dtype=np.float64)) / a,
                             people=people_in_area(a, person_area_px))]
    seeded = np.zeros(n + 1, dtype=bool)
    seeded[sub[seeds[win]]] = True
    sub, blobs = extract_blobs(pixels[win], sub, n, min_px, person_area_px, min_peak_c,
                               origin=(win[1].start, win[0].start), frame_shape=low.shape, edge_min_px=edge_px,
                               seeded=seeded)
    labels[win] = sub
    return labels, blobs


def extract_blobs(pixels: np.ndarray, labels: np.ndarray, n: int, min_px: int,
                  person_area_px: float, min_peak_c: float | None = None,
                  origin: tuple[int, int] = (0, 0), frame_shape: tuple[int, int] | None = None,
                  edge_min_px: int | None = None, seeded: np.ndarray | None = None) -> tuple[np.ndarray, list[Blob]]:
    """Blobs of `labels` (1..n) with area ≥ `min_px` (and peak ≥ `min_peak_c` when given).

    Returns the label image, in which blob.label marks exactly each kept blob's pixels (other components are
    cleared to 0 in place; labels are not renumbered), and the blobs, largest first. Statistics are taken inside each kept blob's bounding box only, so the
    cost grows with the blobs, not with the noise specks that fall below `min_px`. `origin` (x, y) is added
    to centroids and boxes when `labels` is a window of a larger frame. `seeded` (bool per label) keeps
    only the components marked True.
    """
    ox, oy = origin
    if n == 0:
        return labels, []
    area = np.bincount(labels.ravel(), minlength=n + 1)
    area[0] = 0
    floor = min_px if edge_min_px is None else min(min_px, edge_min_px)
    big_enough = area >= floor
    if seeded is not None:  # hysteresis: only components that hold a seed pixel
        big_enough &= seeded
    kept = np.flatnonzero(big_enough)
    if kept.size == 0:
        return np.zeros_like(labels), []
    slices = scipy_ndimage().find_objects(labels, max_label=n)
    fh, fw = frame_shape if frame_shape is not None else (oy + labels.shape[0], ox + labels.shape[1])
    found = []
    for old in kept:
        sl = slices[old - 1]
        if area[old] < min_px and not (sl[1].start + ox == 0 or sl[0].start + oy == 0
                                       or sl[1].stop + ox == fw or sl[0].stop + oy == fh):
            continue  # a speck inside the frame; only a blob cut by the frame edge may be this small
        inside = labels[sl] == old
        values = pixels[sl][inside]
        peak = float(values.max())
        if min_peak_c is not None and peak < min_peak_c:
            continue
        a = int(area[old])
        # centroid from the row and column counts: two small sums instead of np.nonzero
        cx = float(inside.sum(axis=0) @ np.arange(inside.shape[1])) / a
        cy = float(inside.sum(axis=1) @ np.arange(inside.shape[0])) / a
        found.append((a, int(old), sl, peak, float(values.sum(dtype=np.float64)) / a,
                      cx + sl[1].start + ox, cy + sl[0].start + oy))
    if not found:
        return np.zeros_like(labels), []
    found.sort(key=lambda f: -f[0])
    blobs = [Blob(label=old, area=a, centroid=(cx, cy),
                  bbox=(sl[1].start + ox, sl[0].start + oy, sl[1].stop + ox, sl[0].stop + oy),
                  peak_c=peak, mean_c=mean, people=people_in_area(a, person_area_px))
             for a, old, sl, peak, mean, cx, cy in found]
    if len(found) < n:  # clear the components that are not blobs, inside their own boxes only
        keep = {f[1] for f in found}
        for lab in range(1, n + 1):
            sl = slices[lab - 1]
            if lab not in keep and sl is not None:
                box = labels[sl]
                box[box == lab] = 0
    return labels, blobs


def dilate8(mask: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """`mask` grown by one pixel in all 8 directions (a 3×3 binary dilation, by array shifts)."""
    if out is None:
        out = np.empty_like(mask)
    rows = np.copy(mask)
    rows[1:, :] |= mask[:-1, :]
    rows[:-1, :] |= mask[1:, :]
    out[...] = rows
    out[:, 1:] |= rows[:, :-1]
    out[:, :-1] |= rows[:, 1:]
    return out


def polygon_mask(shape: tuple[int, int], polygons: Sequence[Sequence[tuple[float, float]]]) -> np.ndarray:
    """H×W bool: True where a pixel centre (x + 0.5, y + 0.5) lies inside any polygon (pixel coordinates)."""
    h, w = shape
    out = np.zeros((h, w), dtype=bool)
    if not polygons:
        return out
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64) + 0.5
    for poly in polygons:
        pts = np.asarray(poly, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[0] < 3:
            raise ValueError("a mask polygon needs at least 3 (x, y) points")
        inside = np.zeros((h, w), dtype=bool)
        x0, y0 = pts[-1]
        for x1, y1 in pts:  # even-odd rule, one vectorised pass per edge
            crosses = (y1 > ys) != (y0 > ys)
            with np.errstate(divide="ignore", invalid="ignore"):
                x_at = x1 + (ys - y1) * (x0 - x1) / (y0 - y1)
            inside ^= crosses & (xs < x_at)
            x0, y0 = x1, y1
        out |= inside
    return out
