"""Camera mounting geometry: pixels to floor metres and back, and the expected size of a person per pixel.

Pure functions of the profile's `mounting` (height_m, tilt_deg, hfov_deg, vfov_deg) and the frame shape.
A pinhole camera at `height_m` above a flat floor, tilted by `tilt_deg` from looking straight down
(0 = straight down) towards the top of the image: the top rows see farther. Floor coordinates are metres,
x to the right of the image, y forward (away from the camera, towards the image top), origin under the
camera. Pixel coordinates are those of the zones: (0, 0) is the top-left corner of the top-left pixel, so a
pixel's centre is (x + 0.5, y + 0.5).

`mounting` is any `Mounting`: an object with those four attributes (gateway.profile.MountingConfig); `vfov_deg` None means
`hfov_deg × H / W`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

# A standing adult (1.75 m) as the camera sees them: the top view (shoulders, arms, head: about 0.115 m²,
# which gives the synthetic operator's ~1000 px under a 3 m mount) and the side view (1.75 m × 0.4 m),
# at the heights where most of each lies.
PERSON_TOP_M2 = 0.115
PERSON_TOP_Z_M = 1.4
PERSON_SIDE_M2 = 0.70
PERSON_SIDE_Z_M = 0.9


class Mounting(Protocol):
    """Where the camera hangs (gateway.profile.MountingConfig is one)."""

    height_m: float  # lens above the floor
    tilt_deg: float  # 0 = looking straight down
    hfov_deg: float
    vfov_deg: float | None  # None = hfov_deg * H / W


def _params(mounting: Mounting, shape: tuple[int, int]) -> tuple[float, float, float, float, float, float]:
    h_px, w_px = int(shape[0]), int(shape[1])
    height = float(mounting.height_m)
    tilt = math.radians(float(mounting.tilt_deg or 0.0))
    hfov = float(mounting.hfov_deg)
    vfov = hfov * h_px / w_px if mounting.vfov_deg is None else float(mounting.vfov_deg)
    fx = (w_px / 2.0) / math.tan(math.radians(hfov) / 2.0)
    fy = (h_px / 2.0) / math.tan(math.radians(vfov) / 2.0)
    return height, tilt, fx, fy, w_px / 2.0, h_px / 2.0


def _ray(tilt: float, u: Any, v: Any) -> tuple[Any, Any, Any]:  # floats or arrays
    """World direction (x, y, z) of the ray through normalised image coordinates (u right, v down)."""
    st, ct = math.sin(tilt), math.cos(tilt)
    return u, st - v * ct, -(v * st + ct)


def pixel_to_floor(mounting: Mounting, shape: tuple[int, int], x: float, y: float) -> tuple[float, float]:
    """Where on the floor (metres) the image point (x, y) (pixel coordinates) lies.

    ValueError for a point at or above the horizon (its ray never meets the floor).
    """
    height, tilt, fx, fy, cx, cy = _params(mounting, shape)
    u, v = (x - cx) / fx, (y - cy) / fy
    rx, ry, rz = _ray(tilt, u, v)
    if rz >= -1e-9:
        raise ValueError(f"image point ({x}, {y}) is at or above the horizon: it does not see the floor")
    s = height / -rz
    return float(s * rx), float(s * ry)


def floor_to_pixel(mounting: Mounting, shape: tuple[int, int], x_m: float, y_m: float) -> tuple[float, float]:
    """The image point (pixel coordinates) of the floor point (x_m, y_m) metres.

    ValueError for a floor point behind the camera's image plane (it cannot be seen).
    """
    height, tilt, fx, fy, cx, cy = _params(mounting, shape)
    st, ct = math.sin(tilt), math.cos(tilt)
    depth = y_m * st + height * ct
    if depth <= 1e-9:
        raise ValueError(f"floor point ({x_m}, {y_m}) m is behind the camera")
    u = x_m / depth
    v = (height * st - y_m * ct) / depth
    return float(u * fx + cx), float(v * fy + cy)


def person_area_map(mounting: Mounting, shape: tuple[int, int]) -> np.ndarray:
    """H×W float32: the expected pixel area of a standing adult whose image is centred on each pixel.

    0 where the pixel does not see the floor (above the horizon): there nothing is known, and the detector
    falls back to its minimum blob.
    """
    height, tilt, fx, fy, cx, cy = _params(mounting, shape)
    h_px, w_px = int(shape[0]), int(shape[1])
    u = ((np.arange(w_px, dtype=np.float64) + 0.5 - cx) / fx)[None, :]
    v = ((np.arange(h_px, dtype=np.float64) + 0.5 - cy) / fy)[:, None]
    rx, ry, rz = _ray(tilt, u, v)
    rx, ry, rz = np.broadcast_arrays(rx, ry, rz)
    norm = np.sqrt(rx * rx + ry * ry + rz * rz)
    sees = rz < -1e-6
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(sees, height / -rz, 0.0)
        fx_m, fy_m = s * rx, s * ry  # floor point under the pixel
        st, ct = math.sin(tilt), math.cos(tilt)

        def depth(z: float) -> np.ndarray:  # along the optical axis, of the body point above the floor point
            return fy_m * st + (height - z) * ct

        cos_view = np.clip(-rz / norm, 0.0, 1.0)  # 1 = seen from straight above
        sin_view = np.sqrt(1.0 - cos_view ** 2)
        d_top, d_side = depth(PERSON_TOP_Z_M), depth(PERSON_SIDE_Z_M)
        area = (fx * fy) * (PERSON_TOP_M2 * cos_view / np.maximum(d_top, 0.3) ** 2
                            + PERSON_SIDE_M2 * sin_view / np.maximum(d_side, 0.3) ** 2)
    del fx_m
    return np.where(sees, area, 0.0).astype(np.float32)


def person_area_px(mounting: Mounting, shape: tuple[int, int], x: float, y: float) -> float:
    """The expected pixel area of a standing adult seen at image point (x, y); 0 above the horizon."""
    h_px, w_px = int(shape[0]), int(shape[1])
    amap = person_area_map(mounting, shape)
    ix = min(w_px - 1, max(0, int(math.floor(x))))
    iy = min(h_px - 1, max(0, int(math.floor(y))))
    return float(amap[iy, ix])


# --- rasterising ----------------------------------------------------------------------------------

def polygon_mask(polygon: Sequence[tuple[float, float]], shape: tuple[int, int]) -> np.ndarray:
    """H×W bool (read-only, cached): pixels whose centre lies inside `polygon` (even-odd rule)."""
    key = tuple((float(x), float(y)) for x, y in polygon)
    shape = (int(shape[0]), int(shape[1]))
    if shape[0] * shape[1] <= MASK_CACHE_MAX_PIXELS:
        return _cached_polygon_mask(key, shape)
    return _rasterise(key, shape)


MASK_CACHE_MAX_PIXELS = 320 * 256  # cache masks of sensor-sized frames only: at most 128 x 80 KiB


def polygon_mask_cache_size() -> int:
    """How many masks polygon_mask's cache holds now (sensor-sized frames only)."""
    return _cached_polygon_mask.cache_info().currsize


@functools.lru_cache(maxsize=128)  # the layout check, the protection diff and the zone map ask for the same
def _cached_polygon_mask(polygon: tuple[tuple[float, float], ...], shape: tuple[int, int]) -> np.ndarray:
    return _rasterise(polygon, shape)


def _rasterise(polygon: tuple[tuple[float, float], ...], shape: tuple[int, int]) -> np.ndarray:
    """polygon_mask, all edges at once.

    Each edge that crosses a row's centre line at x toggles the pixels of that row whose centre is left of
    x (columns 0 .. ceil(x - 0.5) - 1); a pixel is inside when it is toggled an odd number of times. The
    toggles are counted per (row, first column not toggled) and summed from the right: O(edges x rows +
    pixels), so a 256-point polygon costs about what a rectangle does.
    """
    h, w = int(shape[0]), int(shape[1])
    pts = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 3 or h <= 0 or w <= 0:
        empty = np.zeros((max(h, 0), max(w, 0)), dtype=bool)
        empty.setflags(write=False)
        return empty
    x0, y0 = pts[:, 0], pts[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    ys = np.arange(h, dtype=np.float64) + 0.5
    crosses = (y0[:, None] > ys[None, :]) != (y1[:, None] > ys[None, :])  # E×H; horizontal edges: never
    e, r = np.nonzero(crosses)
    if e.size == 0:
        empty = np.zeros((h, w), dtype=bool)
        empty.setflags(write=False)
        return empty
    x_cross = (x1[e] - x0[e]) * (ys[r] - y0[e]) / (y1[e] - y0[e]) + x0[e]
    k = np.clip(np.ceil(x_cross - 0.5), 0, w).astype(np.int64)
    counts = np.zeros((h, w + 1), dtype=np.int64)
    np.add.at(counts, (r, k), 1)
    # toggles of pixel c = crossings with k > c: a suffix sum over columns
    suffix = np.cumsum(counts[:, ::-1], axis=1)[:, ::-1]
    mask = (suffix[:, 1:] & 1).astype(bool)
    mask.setflags(write=False)
    return mask
