"""Tracking: stable ids for blobs across frames (Blob.track_id), so fences can count crossings by direction.

Nearest-neighbour assignment (Hungarian, gateway.detection.assignment: no scipy.optimize) of blobs to the tracks'
constant-velocity predictions, gated by a maximum distance. A track that finds no blob coasts for
`max_missed` frames; while its prediction lies inside a blob that another track holds (two people merged
into one blob) it coasts on its own course inside that blob for up to `max_merged` frames, and the track
that holds the merged blob does the same, so both ids come back on the right sides when the people part.
Pure code: frame after frame, no clock.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from gateway.detection import Blob
from gateway.detection.assignment import assign

HISTORY = 32  # centroids kept per track (fences look at the last few)


@dataclass(slots=True)
class Track:
    """One tracked blob: id, last position and velocity (pixels per frame), age and misses."""

    track_id: int
    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    age: int = 1  # frames with a blob
    missed: int = 0  # consecutive frames without a blob
    merged: int = 0  # consecutive frames hidden inside another track's blob
    history: deque = field(default_factory=lambda: deque(maxlen=HISTORY))

    def predicted(self) -> tuple[float, float]:
        return self.x + self.vx, self.y + self.vy


class Tracker:
    """Assigns Blob.track_id across frames; ids start at 1 and are never reused within a run."""

    def __init__(self, max_distance_px: float, max_missed: int = 4, max_merged: int = 200,
                 velocity_gain: float = 0.5) -> None:
        self.max_distance_px = float(max_distance_px)
        self.max_missed = int(max_missed)
        self.max_merged = int(max_merged)
        self.velocity_gain = float(velocity_gain)
        self.tracks: list[Track] = []
        self._next_id = 1

    def reset(self) -> None:
        self.tracks = []
        self._next_id = 1

    def update(self, blobs: list[Blob] | tuple[Blob, ...]) -> list[Blob]:
        """The same blobs with track_id set; tracks are created, moved, coasted or dropped."""
        tracks = self.tracks
        n_t, n_b = len(tracks), len(blobs)
        assigned_track: dict[int, int] = {}  # blob index -> track index
        if n_t and n_b:
            preds = [t.predicted() for t in tracks]
            gate = self.max_distance_px
            dist = [[math.hypot(px - b.centroid[0], py - b.centroid[1]) for b in blobs] for px, py in preds]
            if n_t == 1 or n_b == 1:  # the common case: one person; the nearest within the gate wins
                pairs = [min(((dist[r][c], r, c) for r in range(n_t) for c in range(n_b)),
                             key=lambda e: (e[0] - min(tracks[e[1]].age, 50) * 1e-3))]
            else:
                big = gate * 1e3 + 1e6
                # older tracks win ties: a small bonus per frame of age keeps the established id on a merge
                cost = [[(dd if dd <= gate else big) - min(t.age, 50) * 1e-3 for dd in row]
                        for row, t in zip(dist, tracks, strict=True)]
                pairs = [(dist[r][c], r, c) for r, c in assign(cost)]
            for dd, r, c in pairs:
                if dd <= gate:
                    assigned_track[c] = r
        # tracks whose prediction lies inside each blob: two or more = people merged into one blob
        inside = [[ti for ti, t in enumerate(tracks) if _in_bbox(t.predicted(), b.bbox)] for b in blobs]
        out: list[Blob] = []
        used = set(assigned_track.values())
        for bi, blob in enumerate(blobs):
            cx, cy = blob.centroid
            ti = assigned_track.get(bi)
            if ti is None:
                track = Track(track_id=self._next_id, x=cx, y=cy)
                self._next_id += 1
                track.history.append((cx, cy))
                tracks.append(track)
            else:
                track = tracks[ti]
                if len(inside[bi]) >= 2 and blob.people >= 2:
                    # merged: the blob's centroid is nobody's position; each keeps its own course
                    track.x, track.y = _clamp(track.predicted(), blob.bbox)
                else:
                    g = self.velocity_gain
                    track.vx = (1 - g) * track.vx + g * (cx - track.x) / (track.missed + 1)
                    track.vy = (1 - g) * track.vy + g * (cy - track.y) / (track.missed + 1)
                    track.x, track.y = cx, cy
                track.age += 1
                track.missed = 0
                track.merged = 0
                track.history.append((track.x, track.y))
            # (positional construction: dataclasses.replace costs several times more per blob)
            out.append(Blob(blob.label, blob.area, blob.centroid, blob.bbox, blob.peak_c, blob.mean_c, blob.people,
                            track.track_id))
        keep: list[Track] = []
        for ti, track in enumerate(tracks):
            if ti in used or ti >= n_t:
                keep.append(track)
                continue
            host = next((blobs[bi] for bi in range(n_b) if ti in inside[bi]), None)
            if host is not None:  # hidden in another person's blob: coast inside it, wait for them to part
                track.merged += 1
                track.x, track.y = _clamp(track.predicted(), host.bbox)
                track.history.append((track.x, track.y))
                if track.merged <= self.max_merged:
                    keep.append(track)
                continue
            track.missed += 1
            if track.missed <= self.max_missed:
                keep.append(track)
        self.tracks = keep
        return out


def _in_bbox(p: tuple[float, float], bbox: tuple[int, int, int, int]) -> bool:
    return bbox[0] <= p[0] < bbox[2] and bbox[1] <= p[1] < bbox[3]


def _clamp(p: tuple[float, float], bbox: tuple[int, int, int, int]) -> tuple[float, float]:
    return (min(max(p[0], bbox[0]), bbox[2] - 1.0), min(max(p[1], bbox[1]), bbox[3] - 1.0))
