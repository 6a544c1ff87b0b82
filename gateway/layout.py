"""Layout check: the zones, masks and fences of a profile placed on a frame, refused where they cannot protect.

One function, `check_layout(profile, shape)`, runs the same checks for `thermal-gateway check`, for `run`
before any port opens, and for the web zone editor before it applies a proposal. It raises ProfileError
naming the key path (`zone_sets[1].zones[0].polygon: ...`). What it refuses (docs/safety.md, "Layout check"):
- a zone set without zones, or without a protective zone (unless `allow_no_protective: true`);
- a self-intersecting (bow-tie) polygon or one without area;
- a zone that covers no pixel of the frame (wholly outside it);
- a protective or warning zone smaller than the smallest person the detector reports, or smaller than its
  own `min_blob_px` (it could never trip), or whose `min_blob_px` is larger than that smallest person;
- blanking masks (detector.presence.mask + the set's masks) that leave less of a protective zone unblanked
  than it needs to trip;
- a fence of zero length or wholly outside the frame (it could never count).
`layout_shape(profile)` is the frame size a profile is checked against before any frame exists.

A profile with `cameras:` and `cells:` (docs/cells.md) is checked per camera and per cell
(`check_cells_layout`): each camera's one-camera profile (gateway.cells.camera_profile) as above, on its
own frame size, with the key paths of that camera (`cameras[1].zones[0].rect: ...`), except that a camera's
zone set needs no protective zone of its own; and every zone set of every cell needs a protective cell zone
(unless `allow_no_protective: true`), since a cell is what gives STOP.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gateway.cells import camera_profile, layout_of
from gateway.detection import smallest_person_px
from gateway.geometry import polygon_mask
from gateway.profile import Profile, ProfileError
from gateway.sources import source_class
from gateway.zones import QUADRANT_NAMES, ZoneMap

DEFAULT_SHAPE = (120, 160)  # Lepton 3.5


def layout_shape(profile: Profile) -> tuple[int, int]:
    """(height, width) the profile's zones are placed on before the first frame: expected_shape, else what the
    source's section tells (the synthetic size, a replay's frames.npy header, the Lepton's), else 120x160."""
    if profile.safety.expected_shape:
        h, w = profile.safety.expected_shape
        return int(h), int(w)
    src = profile.source
    shape = source_class(src.kind).frame_shape(src.selected())
    return shape if shape is not None else DEFAULT_SHAPE


def set_paths(profile: Profile) -> list[str]:
    """The key path of each zone set in `zone_set_list()` order: 'zones' for set 0 from the top level."""
    paths = []
    if profile.zones or not profile.zone_sets:
        paths.append("")
    paths.extend(f"zone_sets[{i}]." for i in range(len(profile.zone_sets)))
    return paths


def zone_path(profile: Profile, set_index: int, zone_index: int) -> str:
    """The key path of zone `zone_index` of set `set_index` (a preset's zones name the preset)."""
    prefix = set_paths(profile)[set_index]
    cfg = profile.zone_set_list()[set_index]
    if cfg.preset == "quadrants":
        if zone_index < len(QUADRANT_NAMES):
            return f"{prefix}preset"
        zone_index -= len(QUADRANT_NAMES)
    return f"{prefix}zones[{zone_index}]"


def _shape_key(profile: Profile, set_index: int, zone_index: int, path: str) -> str:
    if path.endswith("preset"):
        return path
    cfg = profile.zone_set_list()[set_index]
    offset = len(QUADRANT_NAMES) if cfg.preset == "quadrants" else 0
    return f"{path}.rect" if cfg.zones[zone_index - offset].rect is not None else f"{path}.polygon"


def _masks_path(profile: Profile, set_index: int) -> str:
    prefix = set_paths(profile)[set_index]
    return f"{prefix}masks" if prefix else "masks"


def smallest_person(profile: Profile, shape: tuple[int, int]) -> int:
    """The smallest blob, in pixels, the configured detector reports as a person in this frame size."""
    return smallest_person_px(profile.detector, shape)


def self_intersection(points: list[tuple[float, float]]) -> tuple[int, int] | None:
    """Indexes (i, j) of two non-adjacent edges that cross or touch, None for a simple polygon.

    Edge i runs from point i to point i+1 (the last one closes the ring). Vectorised over all edge pairs.
    """
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    if n < 4:
        return None
    a, b = p, np.roll(p, -1, axis=0)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # the first and the last edge share point 0
    i, j = i[keep], j[keep]

    def orient(p0, p1, q):
        return np.sign((p1[:, 0] - p0[:, 0]) * (q[:, 1] - p0[:, 1]) - (p1[:, 1] - p0[:, 1]) * (q[:, 0] - p0[:, 0]))

    a1, b1, a2, b2 = a[i], b[i], a[j], b[j]
    d1, d2 = orient(a2, b2, a1), orient(a2, b2, b1)
    d3, d4 = orient(a1, b1, a2), orient(a1, b1, b2)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)

    def on_segment(p0, p1, q, d):
        return (d == 0) & (np.minimum(p0[:, 0], p1[:, 0]) <= q[:, 0]) & (q[:, 0] <= np.maximum(p0[:, 0], p1[:, 0])) \
            & (np.minimum(p0[:, 1], p1[:, 1]) <= q[:, 1]) & (q[:, 1] <= np.maximum(p0[:, 1], p1[:, 1]))

    touch = on_segment(a2, b2, a1, d1) | on_segment(a2, b2, b1, d2) | on_segment(a1, b1, a2, d3) \
        | on_segment(a1, b1, b2, d4)
    hit = np.flatnonzero(proper | touch)
    if hit.size == 0:
        return None
    return int(i[hit[0]]), int(j[hit[0]])


def _area(points: list[tuple[float, float]]) -> float:
    p = np.asarray(points, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2)


def zone_map_for(profile: Profile) -> ZoneMap:
    """The ZoneMap of a profile, its default zone thresholds capped at the detector's smallest person."""
    return ZoneMap(profile.zone_set_list(), profile.fences, person_px=lambda shape: smallest_person(profile, shape))


def blanking_mask(profile: Profile, set_index: int, shape: tuple[int, int]) -> np.ndarray:
    """H×W bool: what the detector ignores while set `set_index` is active (presence.mask + the set's masks)."""
    cfg = profile.zone_set_list()[set_index]
    out = np.zeros(shape, dtype=bool)
    for poly in list(profile.detector.presence.mask) + list(cfg.masks):
        out |= polygon_mask([tuple(pt) for pt in poly], shape)
    return out


def check_cells_layout(profile: Profile, shapes: Mapping[str, tuple[int, int]] | None = None) -> None:
    """The layout check of a profile with `cameras:` and `cells:`: every camera on its frame size (`shapes`
    by camera name; a camera left out: its `layout_shape`), then every cell's zone sets. ProfileError naming
    the key path. A one-camera profile: `check_layout` on the shape of its camera (`shapes['camera']`)."""
    shapes = shapes or {}
    if not profile.cameras:
        check_layout(profile, shapes.get(layout_of(profile).cameras[0].name))
        return
    for i, camera in enumerate(profile.cameras):
        try:
            check_layout(camera_profile(profile, camera.name), shapes.get(camera.name))
        except ProfileError as err:
            raise ProfileError(f"cameras[{i}].{err}") from None
    for ci, plan in enumerate(layout_of(profile).plans()):
        for si, zones in enumerate(plan.sets):
            if not profile.allow_no_protective and not any(z.role == "protective" for z in zones):
                raise ProfileError(f"cells[{ci}].zone_sets[{si}].zones: zone set {si} ({plan.set_names[si]!r}) "
                                   f"of cell {plan.name!r} has no protective zone, so it can never give STOP; "
                                   "add one, or set allow_no_protective: true if that is intended")


def check_layout(profile: Profile, shape: tuple[int, int] | None = None) -> None:
    """Refuse (ProfileError with the key path) a layout that cannot protect on frames of `shape`.

    A profile with `cameras:`: `check_cells_layout` (every camera on `shape` when given, else on its own)."""
    if profile.cameras:
        check_cells_layout(profile, None if shape is None else {c.name: shape for c in profile.cameras})
        return
    shape = layout_shape(profile) if shape is None else (int(shape[0]), int(shape[1]))
    h, w = shape
    smallest = smallest_person(profile, shape)
    zone_map = zone_map_for(profile)
    resolved = zone_map.resolve(shape)
    set_configs = profile.zone_set_list()
    crossings: dict[tuple, tuple[int, int] | None] = {}  # the same outline in several sets is checked once
    for si, rset in enumerate(resolved):
        cfg = set_configs[si]
        where = set_paths(profile)[si] or ""
        zones_key = f"{where}zones"
        if not rset.zones:
            raise ProfileError(f"{zones_key}: zone set {si} ({cfg.name!r}) has no zones: nothing would be "
                               "watched (add a protective zone)")
        if not profile.allow_no_protective and not any(z.role == "protective" for z in rset.zones):
            raise ProfileError(f"{zones_key}: zone set {si} ({cfg.name!r}) has no protective zone, so it can "
                               "never give STOP; add one, or set allow_no_protective: true if that is intended")
        blank = blanking_mask(profile, si, shape)
        for zone in rset.zones:
            path = zone_path(profile, si, zone.index)
            pts = [(float(x), float(y)) for x, y in zone.polygon]
            shape_key = _shape_key(profile, si, zone.index, path)
            key = tuple(pts)
            if key not in crossings:
                crossings[key] = self_intersection(pts)
            crossing = crossings[key]
            if crossing is not None:
                e0, e1 = crossing
                raise ProfileError(f"{shape_key}: zone {zone.name!r} crosses itself (edge {e0} meets edge {e1}): "
                                   "draw its outline without a bow-tie")
            if _area(pts) <= 0:
                raise ProfileError(f"{shape_key}: zone {zone.name!r} has no area (its points are on one line)")
            if zone.pixels == 0:
                raise ProfileError(f"{shape_key}: zone {zone.name!r} lies outside the {w}x{h} frame "
                                   "(covers no pixel)")
            if zone.role == "monitor":
                continue
            need = max(zone.min_blob_px, smallest)
            if zone.pixels < need:
                why = (f"its own min_blob_px ({zone.min_blob_px} px)" if zone.min_blob_px >= smallest else
                       f"the smallest person the detector reports ({smallest} px)")
                raise ProfileError(f"{shape_key}: {zone.role} zone {zone.name!r} covers {zone.pixels} px of the "
                                   f"{w}x{h} frame, fewer than {why}: it could not trip; make it larger")
            if zone.role == "protective" and zone.min_blob_px > smallest:
                raise ProfileError(f"{path}.min_blob_px: {zone.min_blob_px} px is more than the smallest person "
                                   f"the detector reports ({smallest} px): a small person inside protective "
                                   f"zone {zone.name!r} would not trip it")
            if zone.role == "protective" and blank.any():
                zmask = polygon_mask(pts, shape)
                left = int((zmask & ~blank).sum())
                if left < zone.min_blob_px:
                    what = "all" if left == 0 else f"all but {left} px"
                    raise ProfileError(f"{_masks_path(profile, si)}: blanking covers {what} of protective zone "
                                       f"{zone.name!r} ({zone.pixels} px; it needs {zone.min_blob_px} px to "
                                       "trip); a mask never silently disables a protective zone")
    for fi, fence in enumerate(profile.fences):
        (x0, y0), (x1, y1) = fence.line
        if fence.normalized:
            x0, y0, x1, y1 = x0 * w, y0 * h, x1 * w, y1 * h
        if (x0, y0) == (x1, y1):
            raise ProfileError(f"fences[{fi}].line: fence {fence.name!r} has zero length")
        if not _segment_meets_frame((x0, y0), (x1, y1), w, h):
            raise ProfileError(f"fences[{fi}].line: fence {fence.name!r} lies outside the {w}x{h} frame")


def _segment_meets_frame(a: tuple[float, float], b: tuple[float, float], w: int, h: int) -> bool:
    """Does segment a-b touch the frame rectangle [0, w] x [0, h]? (Liang-Barsky clipping.)"""
    t0, t1 = 0.0, 1.0
    dx, dy = b[0] - a[0], b[1] - a[1]
    for p, q in ((-dx, a[0]), (dx, w - a[0]), (-dy, a[1]), (dy, h - a[1])):
        if p == 0:
            if q < 0:
                return False
            continue
        r = q / p
        if p < 0:
            t0 = max(t0, r)
        else:
            t1 = min(t1, r)
        if t0 > t1:
            return False
    return True
