"""Zones: Detection -> Occupancy. Which zone holds a person, how many, and who crossed a fence.

Zone outlines come from the profile in pixel coordinates (or normalised 0..1); a pixel belongs to a zone
when its centre (column + 0.5, row + 0.5) lies inside the polygon, so `rect: [0, 0, 80, 60]` covers
exactly columns 0..79 and rows 0..59. Every zone of every zone set is rasterised once per frame size and
evaluated on every frame, so a zone-set switch starts with a full clear-time history.

A zone is occupied when one blob has at least `min_blob_px` of its pixels inside it (detectors with
labelled blobs), or when at least that many foreground-mask pixels lie inside it (detectors without blobs,
such as the paper's motion and regions methods).

Fences: a tracked blob (Blob.track_id != 0) whose centroid moves from one side of the fence line to the
other, with the move crossing the drawn segment itself, counts one crossing. Side is the sign of the 2-D
cross product (p1 - p0) x (c - p0) in image coordinates (y down): negative is "in", positive is "out".
For a line drawn from top to bottom (as in profiles/demo.yaml) "in" is the right-hand part of the image;
for a line drawn from left to right, "in" is above the line. Draw the line the other way round to swap.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gateway.config import MAX_ZONES  # its home; also importable from here
from gateway.detection import Detection
from gateway.geometry import polygon_mask  # its home; also importable from here
from gateway.profile import FenceConfig, ZoneConfig, ZoneSetConfig

DEFAULT_MIN_BLOB_FRACTION = 0.002  # of the frame's pixels: 38 px at 160x120, 1 px at 16x12
QUADRANT_NAMES = ("q0", "q1", "q2", "q3")
TRACK_MEMORY_UPDATES = 50  # a track unseen for this many frames loses its fence history


def default_min_blob_px(shape: tuple[int, int], fraction: float = DEFAULT_MIN_BLOB_FRACTION) -> int:
    """Smallest number of a blob's pixels inside a zone that make it occupied, relative to the frame."""
    h, w = shape
    return max(1, int(round(fraction * h * w)))


@dataclass(frozen=True, slots=True)
class ZoneSpec:
    """One zone as the profile gives it, before it is placed on a frame of a given size."""

    name: str
    role: str  # protective, warning, monitor
    points: tuple[tuple[float, float], ...]
    normalized: bool = False
    min_blob_px: int | None = None


def zone_specs(config: ZoneSetConfig) -> tuple[ZoneSpec, ...]:
    """The zones of a set in index order: a preset's zones first (quadrants: q0..q3 row-major), then `zones`."""
    specs: list[ZoneSpec] = []
    if config.preset == "quadrants":
        rects = ((0, 0, 0.5, 0.5), (0.5, 0, 1, 0.5), (0, 0.5, 0.5, 1), (0.5, 0.5, 1, 1))
        for name, (x0, y0, x1, y1) in zip(QUADRANT_NAMES, rects, strict=True):
            specs.append(ZoneSpec(name, "protective", ((x0, y0), (x1, y0), (x1, y1), (x0, y1)), normalized=True))
    for z in config.zones:
        specs.append(_spec(z))
    return tuple(specs[:MAX_ZONES])


def _spec(z: ZoneConfig) -> ZoneSpec:
    return ZoneSpec(z.name, z.role, tuple((float(x), float(y)) for x, y in z.points()), z.normalized,
                    z.min_blob_px)


@dataclass(frozen=True, slots=True)
class Zone:
    """A zone placed on a frame: pixel polygon, pixel mask and the occupancy threshold."""

    set_index: int
    index: int
    name: str
    role: str
    polygon: tuple[tuple[float, float], ...]  # pixel coordinates
    min_blob_px: int
    pixels: int  # pixels inside the zone (0 = the zone lies outside the frame: a configuration error)


@dataclass(frozen=True, slots=True)
class ResolvedZoneSet:
    """One zone set placed on a frame of a given size."""

    index: int
    name: str
    zones: tuple[Zone, ...]

    def problem(self) -> str:
        """Why this set cannot protect anything ('' when it is usable)."""
        if not self.zones:
            return f"zone set {self.index} ({self.name!r}) has no zones"
        empty = [z.name for z in self.zones if z.pixels == 0]
        if empty:
            return f"zone set {self.index} ({self.name!r}): zone(s) {', '.join(empty)} cover no pixel of the frame"
        return ""


def _pixel_points(spec: ZoneSpec, shape: tuple[int, int]) -> tuple[tuple[float, float], ...]:
    h, w = shape
    if spec.normalized:
        return tuple((x * w, y * h) for x, y in spec.points)
    return spec.points


@dataclass(frozen=True, slots=True)
class ZoneOccupancy:
    """One zone on one frame: occupied or not, how many people, where."""

    set_index: int
    index: int
    name: str
    role: str
    occupied: bool
    people: int
    pixels: int  # the largest number of one blob's pixels (or of mask pixels) inside the zone
    position: tuple[float, float] | None  # centroid of what occupies it, pixel coordinates


@dataclass(frozen=True, slots=True)
class FenceCount:
    """Crossings of one fence since start, per direction."""

    name: str
    inward: int = 0
    outward: int = 0


@dataclass(frozen=True, slots=True)
class Crossing:
    """One track crossing one fence on this frame."""

    fence: str
    direction: str  # "in" or "out"
    track_id: int
    position: tuple[float, float]


@dataclass(frozen=True, slots=True)
class Occupancy:
    """Every zone of every set on one frame, the people per set, and the fence counts."""

    sets: tuple[tuple[ZoneOccupancy, ...], ...]
    set_people: tuple[int, ...]  # people in any zone of set i
    people: int  # people in the whole frame (the detector's estimate)
    fences: tuple[FenceCount, ...] = ()
    crossings: tuple[Crossing, ...] = ()

    def zones(self, set_index: int) -> tuple[ZoneOccupancy, ...]:
        return self.sets[set_index] if 0 <= set_index < len(self.sets) else ()


@dataclass(frozen=True, slots=True)
class _Fence:
    name: str
    p0: tuple[float, float]
    p1: tuple[float, float]


def _cross(p0: tuple[float, float], p1: tuple[float, float], c: tuple[float, float]) -> float:
    return (p1[0] - p0[0]) * (c[1] - p0[1]) - (p1[1] - p0[1]) * (c[0] - p0[0])


def _segments_cross(a0, a1, b0, b1) -> bool:
    """True when segment a0-a1 properly meets segment b0-b1 (touching the fence's end counts)."""
    d1 = _cross(b0, b1, a0)
    d2 = _cross(b0, b1, a1)
    d3 = _cross(a0, a1, b0)
    d4 = _cross(a0, a1, b1)
    return d1 * d2 < 0 and d3 * d4 <= 0


class ZoneMap:
    """Turns a Detection into an Occupancy for every zone set; keeps the fence history of tracks."""

    def __init__(self, zone_sets: Sequence[ZoneSetConfig], fences: Sequence[FenceConfig] = (),
                 min_blob_fraction: float = DEFAULT_MIN_BLOB_FRACTION,
                 person_px: Callable[[tuple[int, int]], int] | None = None) -> None:
        # person_px(shape): the smallest person the detector reports; a zone's default threshold is never
        # above it, so a person the detector reports inside a zone always occupies it
        self.person_px = person_px
        self.set_configs = tuple(zone_sets)
        self.specs = tuple(zone_specs(s) for s in self.set_configs)
        self.fence_configs = tuple(fences)
        self.min_blob_fraction = min_blob_fraction
        self._shape: tuple[int, int] | None = None
        self._sets: tuple[ResolvedZoneSet, ...] = ()
        self._masks = np.zeros((0, 0), dtype=bool)  # Z×(H·W), every zone of every set stacked
        self._zone_ids: list[tuple[int, int]] = []
        self._fences: tuple[_Fence, ...] = ()
        self._counts = {f.name: [0, 0] for f in self.fence_configs}
        self._tracks: dict[int, tuple[tuple[float, float], int]] = {}  # track -> (centroid, last update)
        self._updates = 0

    def carry_over(self, previous: ZoneMap) -> None:
        """Keep the fence counts (by fence name) and the track history of the map this one replaces."""
        for name, counts in previous._counts.items():
            if name in self._counts:
                self._counts[name] = list(counts)
        self._tracks = dict(previous._tracks)
        self._updates = previous._updates

    def fence_counts(self) -> tuple[tuple[int, int], ...]:
        """(in, out) crossings per fence in profile order since start, each saturating at 65535."""
        return tuple((min(0xFFFF, c[0]), min(0xFFFF, c[1])) for c in self._counts.values())

    def names(self, set_index: int) -> tuple[str, ...]:
        return tuple(s.name for s in self.specs[set_index])

    def resolve(self, shape: tuple[int, int]) -> tuple[ResolvedZoneSet, ...]:
        """Every zone set placed on an H×W frame (cached until the size changes)."""
        shape = (int(shape[0]), int(shape[1]))
        if shape == self._shape:
            return self._sets
        min_default = default_min_blob_px(shape, self.min_blob_fraction)
        if self.person_px is not None:
            min_default = max(1, min(min_default, int(self.person_px(shape))))
        sets, masks, ids = [], [], []
        for si, (cfg, specs) in enumerate(zip(self.set_configs, self.specs, strict=True)):
            zones = []
            for zi, spec in enumerate(specs):
                poly = _pixel_points(spec, shape)
                mask = polygon_mask(poly, shape)
                masks.append(mask.ravel())
                ids.append((si, zi))
                zones.append(Zone(si, zi, spec.name, spec.role, poly, spec.min_blob_px or min_default,
                                  int(mask.sum())))
            sets.append(ResolvedZoneSet(si, cfg.name, tuple(zones)))
        self._sets = tuple(sets)
        self._masks = np.stack(masks) if masks else np.zeros((0, shape[0] * shape[1]), dtype=bool)
        self._zone_ids = ids
        h, w = shape
        fences = []
        for f in self.fence_configs:
            (x0, y0), (x1, y1) = f.line
            if f.normalized:
                x0, y0, x1, y1 = x0 * w, y0 * h, x1 * w, y1 * h
            fences.append(_Fence(f.name, (float(x0), float(y0)), (float(x1), float(y1))))
        self._fences = tuple(fences)
        self._shape = shape
        return self._sets

    def update(self, detection: Detection) -> Occupancy:
        """Occupancy of every zone for one detection (and fence crossings of its tracked blobs)."""
        shape = detection.mask.shape
        sets = self.resolve(shape)
        self._updates += 1
        n_zones = len(self._zone_ids)
        zone_list = [z for s in sets for z in s.zones]
        occupied = np.zeros(n_zones, dtype=bool)
        people = np.zeros(n_zones, dtype=np.int64)
        best = np.zeros(n_zones, dtype=np.int64)
        positions: list[tuple[float, float] | None] = [None] * n_zones
        set_people = [0] * len(sets)
        blobs = detection.blobs
        if detection.labels is not None and n_zones:
            labels = detection.labels.ravel()
            fg = np.flatnonzero(labels > 0)
            n_labels = int(labels[fg].max()) + 1 if fg.size else 1
            # counts[z, label] = pixels of blob `label` inside zone z, in one bincount
            zi, fi = np.nonzero(self._masks[:, fg])
            counts = np.bincount(zi * n_labels + labels[fg][fi], minlength=n_zones * n_labels)
            counts = counts.reshape(n_zones, n_labels)
            thresholds = np.array([z.min_blob_px for z in zone_list], dtype=np.int64)
            in_set: list[set[int]] = [set() for _ in sets]
            for k, z in enumerate(zone_list):
                hits = []
                for b in blobs:
                    if 0 < b.label < n_labels and counts[k, b.label] >= thresholds[k]:
                        hits.append(b)
                best[k] = counts[k, 1:].max() if n_labels > 1 else 0
                if hits:
                    occupied[k] = True
                    people[k] = sum(max(1, b.people) for b in hits)
                    area = sum(b.area for b in hits)
                    positions[k] = (sum(b.centroid[0] * b.area for b in hits) / area,
                                    sum(b.centroid[1] * b.area for b in hits) / area)
                    in_set[z.set_index].update(b.label for b in hits)
            by_label = {b.label: b for b in blobs}
            set_people = [sum(max(1, by_label[lb].people) for lb in labs) for labs in in_set]
        elif n_zones:
            # no blobs (motion/regions): foreground-mask pixels inside the zone
            mask = detection.mask.ravel().astype(bool)
            fg = np.flatnonzero(mask)
            inside = self._masks[:, fg]
            best[:] = inside.sum(axis=1)
            h, w = shape
            fy, fx = np.divmod(fg, w)
            for k, z in enumerate(zone_list):
                if best[k] >= z.min_blob_px:
                    occupied[k] = True
                    people[k] = 1  # a mask tells "someone", not how many
                    sel = inside[k]
                    positions[k] = (float(fx[sel].mean() + 0.5), float(fy[sel].mean() + 0.5))
            for si in range(len(sets)):
                if any(occupied[k] for k, z in enumerate(zone_list) if z.set_index == si):
                    set_people[si] = max(1, int(detection.people))
        out: list[list[ZoneOccupancy]] = [[] for _ in sets]
        for k, z in enumerate(zone_list):
            out[z.set_index].append(ZoneOccupancy(z.set_index, z.index, z.name, z.role, bool(occupied[k]),
                                                  int(people[k]), int(best[k]), positions[k]))
        crossings = self._fence_crossings(detection)
        return Occupancy(
            sets=tuple(tuple(s) for s in out), set_people=tuple(int(n) for n in set_people),
            people=int(detection.people), crossings=crossings,
            fences=tuple(FenceCount(name, c[0], c[1]) for name, c in self._counts.items()))

    def _fence_crossings(self, detection: Detection) -> tuple[Crossing, ...]:
        crossings: list[Crossing] = []
        now = self._updates
        for b in detection.blobs:
            if not b.track_id:
                continue
            c = (float(b.centroid[0]), float(b.centroid[1]))
            prev = self._tracks.get(b.track_id)
            if prev is not None:
                p = prev[0]
                for f in self._fences:
                    if _segments_cross(p, c, f.p0, f.p1):
                        inward = _cross(f.p0, f.p1, c) < 0
                        self._counts[f.name][0 if inward else 1] += 1
                        crossings.append(Crossing(f.name, "in" if inward else "out", b.track_id, c))
            self._tracks[b.track_id] = (c, now)
        stale = [t for t, (_, seen) in self._tracks.items() if now - seen > TRACK_MEMORY_UPDATES]
        for t in stale:
            del self._tracks[t]
        return tuple(crossings)
