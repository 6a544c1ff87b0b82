"""The radiometric scene of the synthetic camera: what a perfect sensor would see, and the ground truth.

Pure code: `SceneRenderer.render(t_s, ambient_c)` returns the scene in °C and the Truth for that time.
The camera model (noise, fixed pattern, FFC, faults, pacing) lives in gateway/sources/synthetic.py.

Geometry: a ceiling camera looking straight down from `mounting_height_m` with `hfov_deg` horizontal
field of view. A body part at height z above the floor appears at W / (2 (mount - z) tan(hfov / 2))
pixels per metre, so people are larger under a low ceiling and heads larger than feet would be.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gateway.frame import PersonTruth, Truth
from gateway.geometry import polygon_mask
from gateway.scenario import (
    ConveyorSpec,
    EquipmentSpec,
    MovingObjectSpec,
    PersonSpec,
    RobotSpec,
    Scenario,
    Waypoint,
    WindowSpec,
)
from gateway.sources import ZoneOutline

# Body parts seen from above: (forward m, lateral m, half-length m, half-width m, height as a share of the
# person's height, surface ("clothing" or "skin"), kelvin offset, arm swing sign). Drawn in this order.
_STAND = (
    (0.00, 0.25, 0.075, 0.055, 0.75, "clothing", -0.8, 1.0),
    (0.00, -0.25, 0.075, 0.055, 0.75, "clothing", -0.8, -1.0),
    (0.00, 0.00, 0.140, 0.230, 0.82, "clothing", 0.0, 0.0),
    (0.02, 0.00, 0.100, 0.090, 0.97, "skin", 0.0, 0.0),
)
_SIT = (
    (0.28, 0.10, 0.200, 0.075, 0.30, "clothing", -1.5, 0.0),
    (0.28, -0.10, 0.200, 0.075, 0.30, "clothing", -1.5, 0.0),
    (0.25, 0.22, 0.140, 0.050, 0.42, "clothing", -0.5, 0.0),
    (0.25, -0.22, 0.140, 0.050, 0.42, "clothing", -0.5, 0.0),
    (0.00, 0.00, 0.130, 0.220, 0.55, "clothing", 0.0, 0.0),
    (0.02, 0.00, 0.100, 0.090, 0.72, "skin", 0.0, 0.0),
)
POSES = {"stand": _STAND, "sit": _SIT}
# A pixel shows a person when they cover at least half of it AND change its reading by at least this much.
# The partial pixels at the rim of a person entering the view show coverage x rim contrast: in heavy
# clothing 0.2-0.6 K. The real Lepton 3.5 (../shared/data/lepton-background, nobody in view) steps from one
# frame to the next by up to 0.46 K (p99.9; max 0.75 K) in its outermost column, 0.32 K (max 0.51 K) in its
# top row and 0.20 K inside: a change below 0.5 K (10x the Lepton's 50 mK NETD) in one pixel is not a person
# that sensor can show. See docs/synthetic.md (ground truth).
VISIBLE_K = 0.5
EDGE_COOLING_K = 1.5  # a body part's rim reads cooler than its centre (view angle, folds)
STRIDE_M = 1.4
HEADING_STEP = math.radians(5)  # bodies are drawn once per 5° of heading, 1/4 pixel and arm-swing step
SWING_STEP = 0.025
SUBPIXEL = 4
SPRITE_CACHE = 1024
WALKING_PX_S = 2.0  # slower than this between waypoints counts as standing still


def pixels_per_metre(width_px: int, mounting_height_m: float, z_m: float, hfov_deg: float) -> float:
    """Image scale at height z_m above the floor for a downward-looking camera."""
    distance = max(0.3, mounting_height_m - z_m)
    return width_px / (2.0 * distance * math.tan(math.radians(hfov_deg) / 2.0))


def smooth_wrapped(a: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur with wrap-around edges (in the frequency domain; no SciPy import at start-up)."""
    h, w = a.shape
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    transfer = np.exp(-2 * (np.pi * sigma) ** 2 * (fx ** 2 + fy ** 2))
    return np.fft.irfft2(np.fft.rfft2(a) * transfer, s=(h, w))


def zone_masks(zones: Sequence[ZoneOutline], width: int, height: int) -> list[tuple[str, np.ndarray]]:
    """(name, H×W mask) for each zone, with `normalized` coordinates scaled to the frame.

    Rasterised by gateway.geometry.polygon_mask, the same pixel-centre rule as the gateway's ZoneMap.
    """
    out = []
    for z in zones:
        pts = z.points()
        if z.normalized:
            pts = [(x * width, y * height) for x, y in pts]
        out.append((z.name, polygon_mask(pts, (height, width))))
    return out


def _ellipse(shape: tuple[int, int], cx: float, cy: float, a: float, b: float, cos_h: float, sin_h: float,
             ) -> tuple[tuple[slice, slice], np.ndarray, np.ndarray] | None:
    """Soft coverage (0..1) and normalised radius² of a rotated ellipse, on its bounding box."""
    h, w = shape
    a = max(a, 0.35)
    b = max(b, 0.35)
    reach = max(a, b) + 1.0
    x0, x1 = max(0, int(cx - reach)), min(w, int(cx + reach) + 1)
    y0, y1 = max(0, int(cy - reach)), min(h, int(cy + reach) + 1)
    if x0 >= x1 or y0 >= y1:
        return None
    dx = np.arange(x0, x1, dtype=np.float32) + np.float32(0.5 - cx)
    dy = (np.arange(y0, y1, dtype=np.float32) + np.float32(0.5 - cy))[:, None]
    u = dx * np.float32(cos_h) + dy * np.float32(sin_h)
    v = dy * np.float32(cos_h) - dx * np.float32(sin_h)
    r2 = (u / np.float32(a)) ** 2 + (v / np.float32(b)) ** 2
    cov = np.clip((1.0 - np.sqrt(r2)) * np.float32(min(a, b)) + 0.5, 0.0, 1.0)
    return (slice(y0, y1), slice(x0, x1)), cov, r2


def _rect_coverage(shape: tuple[int, int], x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """H×W soft coverage of an axis-aligned rectangle (fractional edge pixels)."""
    h, w = shape
    xs = np.arange(w, dtype=np.float32)
    ys = np.arange(h, dtype=np.float32)
    cx = np.clip(np.minimum(xs + 1, x1) - np.maximum(xs, x0), 0, 1)
    cy = np.clip(np.minimum(ys + 1, y1) - np.maximum(ys, y0), 0, 1)
    return (cy[:, None] * cx[None, :]).astype(np.float32)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


@dataclass(frozen=True, slots=True)
class PathPoint:
    """Where a person or object is at one moment, in frame pixels."""

    x: float
    y: float
    pose: str
    heading: float  # radians, image coordinates (x right, y down)
    walking: bool
    distance_px: float  # along the path so far (for the gait)


class PathTrack:
    """A waypoint path with linear interpolation; active from the first waypoint time to the last."""

    def __init__(self, path: list[Waypoint], sx: float, sy: float, open_ended: bool) -> None:
        self.t = np.array([p.t for p in path], dtype=np.float64)
        self.x = np.array([p.x * sx for p in path], dtype=np.float64)
        self.y = np.array([p.y * sy for p in path], dtype=np.float64)
        poses = []
        pose = "stand"
        for p in path:
            pose = p.pose or pose
            poses.append(pose)
        self.poses = poses
        seg = np.hypot(np.diff(self.x), np.diff(self.y))
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])
        headings = np.arctan2(np.diff(self.y), np.diff(self.x)) if len(path) > 1 else np.zeros(0)
        moving = seg > 1e-6
        # standing segments keep the heading of the last movement (or the next one, at the start)
        filled = np.zeros(len(seg))
        last = None
        for i in range(len(seg)):
            if moving[i]:
                last = headings[i]
            filled[i] = last if last is not None else np.nan
        nxt = next((headings[i] for i in range(len(seg)) if moving[i]), 0.0)
        self.headings = np.where(np.isnan(filled), nxt, filled) if len(seg) else np.zeros(0)
        dt = np.diff(self.t)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.speed = np.where(dt > 0, seg / np.where(dt > 0, dt, 1), 0.0)
        self.start = float(self.t[0])
        self.end = math.inf if (open_ended and len(path) == 1) else float(self.t[-1])

    def at(self, t: float) -> PathPoint | None:
        """The interpolated state at time t, or None outside the active span."""
        if t < self.start or t > self.end:
            return None
        n = len(self.t)
        if n == 1 or t >= self.t[-1]:
            i = n - 1
            heading = float(self.headings[-1]) if n > 1 else 0.0
            return PathPoint(float(self.x[i]), float(self.y[i]), self.poses[i], heading, False,
                             float(self.cum[i]))
        i = int(np.searchsorted(self.t, t, side="right") - 1)
        i = min(max(i, 0), n - 2)
        span = self.t[i + 1] - self.t[i]
        f = 0.0 if span <= 0 else (t - self.t[i]) / span
        x = self.x[i] + f * (self.x[i + 1] - self.x[i])
        y = self.y[i] + f * (self.y[i + 1] - self.y[i])
        d = self.cum[i] + f * (self.cum[i + 1] - self.cum[i])
        return PathPoint(float(x), float(y), self.poses[i], float(self.headings[i]),
                         bool(self.speed[i] > WALKING_PX_S), float(d))


class SceneRenderer:
    """Renders a scenario at a time: background, window, equipment, objects, people; and the truth."""

    def __init__(self, scenario: Scenario, width: int, height: int, mounting_height_m: float = 3.0,
                 hfov_deg: float = 57.0, seed: int = 1, zones: Sequence[ZoneOutline] | None = None) -> None:
        self.scenario = scenario
        self.width, self.height = width, height
        self.mounting_height_m = mounting_height_m
        self.hfov_deg = hfov_deg
        sw, sh = scenario.scene_size
        self.sx, self.sy = width / sw, height / sh
        rng = np.random.default_rng([seed, 101])
        shape = (height, width)
        scale = width / 160.0
        # floor and wall texture: a smooth field plus a finer one (materials, objects at ambient)
        coarse = smooth_wrapped(rng.standard_normal(shape), sigma=max(0.5, 6 * scale))
        fine = smooth_wrapped(rng.standard_normal(shape), sigma=max(0.3, 1.0 * scale))
        self.texture = (0.25 * coarse / (coarse.std() or 1) + 0.05 * fine / (fine.std() or 1)).astype(np.float32)
        self.windows = [(w, self._window_mask(w)) for w in scenario.windows]
        self.equipment = [(e, self._equipment_coverage(e)) for e in scenario.equipment]
        self.people = [(p, PathTrack(p.path, self.sx, self.sy, open_ended=True)) for p in scenario.people]
        self.objects = [(o, PathTrack(o.path, self.sx, self.sy, open_ended=True)) for o in scenario.objects]
        self.sway_phase = rng.uniform(0, 2 * np.pi, size=(max(1, len(self.people)), 2))
        self.robots = [(r, np.random.default_rng([seed, 111, i])) for i, r in enumerate(scenario.robots)]
        self._robot_cycle_starts: dict[int, np.ndarray] = {}
        self.conveyors = list(scenario.conveyors)
        self.zone_masks = zone_masks(zones or [], width, height)
        self._img = np.empty(shape, dtype=np.float32)
        self._cover = np.zeros(shape, dtype=np.float32)  # robot coverage of this frame (drawn over people)
        self._robot_add = np.zeros(shape, dtype=np.float32)
        self._yy, self._xx = np.mgrid[0:height, 0:width].astype(np.float32) + np.float32(0.5)
        self._sprites: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray, int]] = {}

    # --- precomputed parts -------------------------------------------------------------------------

    def _window_mask(self, w: WindowSpec) -> np.ndarray:
        x0, y0, x1, y1 = w.rect
        soft = max(w.softness_px * self.sx, 0.5)
        xs = np.arange(self.width) + 0.5
        ys = np.arange(self.height) + 0.5
        fx = _smoothstep((xs - x0 * self.sx) / soft + 0.5) * _smoothstep((x1 * self.sx - xs) / soft + 0.5)
        fy = _smoothstep((ys - y0 * self.sy) / soft + 0.5) * _smoothstep((y1 * self.sy - ys) / soft + 0.5)
        # sunlight is brighter towards the window side of the patch (x0)
        gradient = 1.0 - 0.3 * np.clip((xs - x0 * self.sx) / max(1e-6, (x1 - x0) * self.sx), 0, 1)
        return (fy[:, None] * (fx * gradient)[None, :]).astype(np.float32)

    def _equipment_coverage(self, e: EquipmentSpec) -> np.ndarray:
        x0, y0, x1, y1 = e.rect
        x0, x1, y0, y1 = x0 * self.sx, x1 * self.sx, y0 * self.sy, y1 * self.sy
        if e.shape == "rect":
            return _rect_coverage((self.height, self.width), x0, y0, x1, y1)
        cov = np.zeros((self.height, self.width), dtype=np.float32)
        part = _ellipse(cov.shape, (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2, 1.0, 0.0)
        if part is not None:
            cov[part[0]] = part[1]
        return cov

    # --- time-dependent parts ----------------------------------------------------------------------

    @staticmethod
    def equipment_level(e: EquipmentSpec, t: float) -> float:
        """0 (at ambient) .. 1 (at temp_c): warming after on_s, cooling after off_s."""
        def warm(dt: float) -> float:
            return 1.0 if e.warmup_s <= 0 else 1.0 - math.exp(-dt / e.warmup_s)
        if t < e.on_s:
            return 0.0
        if e.off_s is None or t < e.off_s:
            return warm(t - e.on_s)
        at_off = warm(e.off_s - e.on_s)
        return 0.0 if e.warmup_s <= 0 else at_off * math.exp(-(t - e.off_s) / e.warmup_s)

    def render(self, t: float, ambient_c: float) -> tuple[np.ndarray, Truth]:
        """The scene at scenario time t (s) in °C (a new array) and its ground truth."""
        img = self._img
        np.add(self.texture, np.float32(ambient_c), out=img)
        for w, mask in self.windows:
            ramp = 1.0 if w.ramp_s <= 0 else min(1.0, max(0.0, (t - w.start_s) / w.ramp_s))
            if t >= w.start_s and ramp > 0:
                img += np.float32(w.delta_k * ramp) * mask
        for e, cov in self.equipment:
            level = self.equipment_level(e, t)
            if level > 0:
                target = np.float32(ambient_c + level * (e.temp_c - ambient_c))
                img += cov * (target - img)
        for conveyor in self.conveyors:
            self._draw_conveyor(img, conveyor, t, ambient_c)
        for o, track in self.objects:
            p = track.at(t)
            if p is not None:
                self._draw_object(img, o, p)
        robots = self._robot_layer(t, ambient_c) if self.robots else None
        people = []
        for k, (person, track) in enumerate(self.people):
            p = track.at(t)
            if p is None:
                continue
            truth = self._draw_person(img, k, person, p, t, robots)
            if truth is not None:
                people.append(truth)
        if robots is not None:  # the arm is between the people and the camera: composited last
            cover, add = robots
            img *= 1.0 - cover
            img += add
        return img.copy(), Truth(human_present=bool(people), count=len(people), people=tuple(people))

    # --- machinery ---------------------------------------------------------------------------------

    def robot_phase(self, i: int, robot: RobotSpec, rng: np.random.Generator, t: float) -> float:
        """Where robot i is in its cycle at time t, 0..1 (cycle lengths jitter by `jitter_s` per cycle)."""
        if t < robot.on_s:
            return 0.0
        dt = t - robot.on_s
        if robot.jitter_s <= 0:
            return (dt / robot.period_s) % 1.0
        starts = self._robot_cycle_starts.get(i)
        if starts is None or starts[-1] <= dt:
            n = int(dt / robot.period_s) + 64
            lengths = robot.period_s + rng.uniform(-robot.jitter_s, robot.jitter_s, size=n)
            starts = np.concatenate([[0.0], np.cumsum(np.maximum(0.2 * robot.period_s, lengths))])
            self._robot_cycle_starts[i] = starts
        k = int(np.searchsorted(starts, dt, side="right") - 1)
        return float((dt - starts[k]) / (starts[k + 1] - starts[k]))

    @staticmethod
    def _swing(robot: RobotSpec, phase: float) -> float:
        """-1..1: the swing of a link through the cycle (a sine, or move-and-hold for `dwell`)."""
        if robot.motion == "sine":
            return math.sin(2 * math.pi * phase)
        # dwell: a smooth move over 40 % of each half cycle, then hold at the end point
        half = (phase * 2.0) % 1.0
        move = min(1.0, half / 0.4)
        level = move * move * (3 - 2 * move)
        return (-1.0 + 2.0 * level) if phase < 0.5 else (1.0 - 2.0 * level)

    def _robot_layer(self, t: float, ambient_c: float) -> tuple[np.ndarray, np.ndarray]:
        """Coverage (0..1) and composited temperature × coverage of every robot arm at time t."""
        cover, add = self._cover, self._robot_add
        cover[...] = 0.0
        add[...] = 0.0
        sx, sy = self.sx, self.sy
        scale = 0.5 * (sx + sy)
        for i, (robot, rng) in enumerate(self.robots):
            phase = self.robot_phase(i, robot, rng, t)
            x, y = robot.base[0] * sx, robot.base[1] * sy
            if robot.base_radius > 0:
                self._paint_disc(x, y, robot.base_radius * scale, ambient_c + robot.base_delta_k)
            angle = 0.0
            for link in robot.links:
                swing = self._swing(robot, (phase + link.phase_deg / 360.0) % 1.0)
                angle += math.radians(link.angle_deg + link.swing_deg * swing)
                x1 = x + link.length * sx * math.cos(angle)
                y1 = y + link.length * sy * math.sin(angle)
                self._paint_bar(x, y, x1, y1, 0.5 * link.width * scale, ambient_c + link.delta_k)
                x, y = x1, y1
            if robot.wrist_radius > 0:
                self._paint_disc(x, y, robot.wrist_radius * scale, ambient_c + robot.wrist_delta_k)
        return cover, add

    def _window_box(self, x0: float, y0: float, x1: float, y1: float, r: float) -> tuple[slice, slice] | None:
        h, w = self.height, self.width
        a0, a1 = max(0, int(min(x0, x1) - r - 1)), min(w, int(max(x0, x1) + r + 2))
        b0, b1 = max(0, int(min(y0, y1) - r - 1)), min(h, int(max(y0, y1) + r + 2))
        if a0 >= a1 or b0 >= b1:
            return None
        return slice(b0, b1), slice(a0, a1)

    def _paint(self, win: tuple[slice, slice], dist: np.ndarray, r: float, temp_c: float) -> None:
        """Composite a shape given the distance of each pixel centre to its outline (soft edge, cool rim)."""
        cov = np.clip(np.float32(r + 0.5) - dist, 0.0, 1.0)
        rim = np.clip(dist / np.float32(max(r, 0.5)), 0.0, 1.0)
        target = np.float32(temp_c) - np.float32(0.3 * EDGE_COOLING_K) * rim * rim
        cover, add = self._cover[win], self._robot_add[win]
        add *= 1.0 - cov
        add += cov * target
        cover += cov * (1.0 - cover)

    def _paint_disc(self, x: float, y: float, r: float, temp_c: float) -> None:
        win = self._window_box(x, y, x, y, r)
        if win is not None:
            dist = np.hypot(self._xx[win] - np.float32(x), self._yy[win] - np.float32(y))
            self._paint(win, dist, r, temp_c)

    def _paint_bar(self, x0: float, y0: float, x1: float, y1: float, r: float, temp_c: float) -> None:
        win = self._window_box(x0, y0, x1, y1, r)
        if win is None:
            return
        px, py = self._xx[win] - np.float32(x0), self._yy[win] - np.float32(y0)
        dx, dy = np.float32(x1 - x0), np.float32(y1 - y0)
        length2 = float(dx * dx + dy * dy) or 1e-9
        u = np.clip((px * dx + py * dy) / np.float32(length2), 0.0, 1.0)
        dist = np.hypot(px - u * dx, py - u * dy)
        self._paint(win, dist, r, temp_c)

    def _draw_conveyor(self, img: np.ndarray, c: ConveyorSpec, t: float, ambient_c: float) -> None:
        x0, y0, x1, y1 = c.rect
        x0, x1, y0, y1 = x0 * self.sx, x1 * self.sx, y0 * self.sy, y1 * self.sy
        belt = _rect_coverage(img.shape, x0, y0, x1, y1)
        img += np.float32(c.belt_delta_k) * belt
        along_x = c.direction in ("+x", "-x")
        sign = 1.0 if c.direction.startswith("+") else -1.0
        scale = self.sx if along_x else self.sy
        spacing, length = c.spacing * scale, c.part_size[0] * scale
        across = c.part_size[1] * (self.sy if along_x else self.sx)
        start, stop = (x0, x1) if along_x else (y0, y1)
        mid = 0.5 * (y0 + y1) if along_x else 0.5 * (x0 + x1)
        offset = (sign * c.speed_px_s * scale * t) % spacing
        pos = start - spacing + offset
        temp = np.float32(ambient_c + c.part_delta_k)
        while pos < stop + spacing:
            a, b = max(start, pos - length / 2), min(stop, pos + length / 2)
            if b > a:
                if along_x:
                    cov = _rect_coverage(img.shape, a, mid - across / 2, b, mid + across / 2)
                else:
                    cov = _rect_coverage(img.shape, mid - across / 2, a, mid + across / 2, b)
                img += cov * (temp - img)
            pos += spacing

    def _draw_object(self, img: np.ndarray, o: MovingObjectSpec, p: PathPoint) -> None:
        c, s = math.cos(p.heading), math.sin(p.heading)
        length, width = o.size[0] * self.sx / 2, o.size[1] * self.sx / 2
        parts = ((0.0, length, width, o.temp_c), (length * 0.95, width * 0.7, width * 0.6, o.temp_c + 1.0))
        for fwd, a, b, temp in parts:
            e = _ellipse(img.shape, p.x + fwd * c, p.y + fwd * s, a, b, c, s)
            if e is None:
                continue
            sl, cov, r2 = e
            target = np.float32(temp) - np.float32(EDGE_COOLING_K) * np.minimum(r2, 1.0)
            img[sl] += cov * (target - img[sl])

    def _draw_person(self, img: np.ndarray, k: int, person: PersonSpec, p: PathPoint,
                     t: float, robots: tuple[np.ndarray, np.ndarray] | None = None) -> PersonTruth | None:
        phase = self.sway_phase[k]
        # a person standing still still sways and breathes: a few centimetres
        x = p.x + 0.35 * self.sx * math.sin(2 * math.pi * t / 3.7 + phase[0])
        y = p.y + 0.25 * self.sy * math.sin(2 * math.pi * t / 5.3 + phase[1])
        swing = 0.0
        if p.walking:
            ppm_body = pixels_per_metre(self.width, self.mounting_height_m, 0.8 * person.height_m,
                                        self.hfov_deg)
            swing = 0.15 * math.sin(2 * math.pi * p.distance_px / (STRIDE_M * ppm_body))
        ix, iy = math.floor(x), math.floor(y)
        key = (k, p.pose, round(p.heading / HEADING_STEP) % round(2 * math.pi / HEADING_STEP),
               round(swing / SWING_STEP), round((x - ix) * SUBPIXEL), round((y - iy) * SUBPIXEL))
        sprite = self._sprites.get(key)
        if sprite is None:
            sprite = self._person_sprite(person, key)
            if len(self._sprites) >= SPRITE_CACHE:
                self._sprites.pop(next(iter(self._sprites)))
            self._sprites[key] = sprite
        keep, add, mask, r = sprite
        h, w = img.shape
        y0, x0 = iy - r, ix - r
        sy0, sx0 = max(0, -y0), max(0, -x0)
        y1, x1 = min(h, y0 + keep.shape[0]), min(w, x0 + keep.shape[1])
        if y1 <= max(0, y0) or x1 <= max(0, x0):
            return None  # out of view
        region = (slice(max(0, y0), y1), slice(max(0, x0), x1))
        local = (slice(sy0, sy0 + region[0].stop - region[0].start),
                 slice(sx0, sx0 + region[1].stop - region[1].start))
        view = img[region]
        k_loc, a_loc = keep[local], add[local]
        # what the person changes each pixel by: a pixel half covered by their cool rim shows little of them
        shown = a_loc - (1.0 - k_loc) * view
        view *= k_loc
        view += a_loc
        body = mask[local] & (np.abs(shown) >= np.float32(VISIBLE_K))
        if robots is not None:  # the arm hides what it covers (by at least half)
            body = body & (robots[0][region] < 0.5)
        if not body.any():
            return None  # only a sliver at the edge, or hidden by the arm: not in view
        zones = tuple(name for name, zmask in self.zone_masks if np.any(zmask[region] & body))
        return PersonTruth(x=round(x, 3), y=round(y, 3), zones=zones)

    def _person_sprite(self, person: PersonSpec, key: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """A body drawn once for a pose, heading, arm swing and sub-pixel offset: out = img * keep + add."""
        _, pose, heading_q, swing_q, fx, fy = key
        heading = heading_q * HEADING_STEP
        swing = swing_q * SWING_STEP
        c, s = math.cos(heading), math.sin(heading)
        parts = []
        reach = 0.0
        for fwd, lat, a, b, zf, surface, dk, swing_sign in POSES[pose]:
            ppm = pixels_per_metre(self.width, self.mounting_height_m, zf * person.height_m, self.hfov_deg)
            fwd_px = (fwd + swing * swing_sign) * ppm
            lat_px = lat * ppm
            base = (person.skin_c if surface == "skin" else person.clothing_c) + dk
            parts.append((fwd_px * c - lat_px * s, fwd_px * s + lat_px * c, a * ppm, b * ppm, base))
            reach = max(reach, math.hypot(fwd_px, lat_px) + max(a, b) * ppm)
        r = int(math.ceil(reach)) + 2
        size = 2 * r + 1
        keep = np.ones((size, size), dtype=np.float32)
        add = np.zeros((size, size), dtype=np.float32)
        mask = np.zeros((size, size), dtype=bool)
        cx0, cy0 = r + fx / SUBPIXEL, r + fy / SUBPIXEL
        for dx, dy, a, b, base in parts:
            e = _ellipse((size, size), cx0 + dx, cy0 + dy, a, b, c, s)
            if e is None:
                continue
            sl, cov, r2 = e
            target = np.float32(base) - np.float32(EDGE_COOLING_K) * np.minimum(r2, 1.0)
            # compositing is linear in the background: out = bg * keep + add
            keep[sl] *= 1.0 - cov
            add[sl] = add[sl] * (1.0 - cov) + cov * target
            mask[sl] |= cov >= 0.5
        return keep, add, mask, r
