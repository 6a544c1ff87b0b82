"""ISO 13855 minimum distance for an area sensor watching the floor (parallel approach), and the zone check.

Pure functions: the web page and the docs call them with measured figures. This gateway is a supplementary,
non-certified sensor: the figures orient commissioning; the protective distance of the cell comes from its
certified safety equipment.

S = K · T + C with (parallel approach, the detection zone is a field on or above the floor):
  K = 1600 mm/s (walking speed),
  C = 1200 mm − 0.4 · H, at least 850 mm, H = height of the detection zone above the floor (0..1000 mm),
  T = t1 + t2, t1 = the sensor chain's response: two frame periods in the worst case (a person arriving just
  after a frame was taken is seen in the next one, which is then delivered a frame later) + the processing
  p99 + the PLC's poll period + the PLC's cycle time; t2 = the machine's stopping time (measured; required).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

K_MM_S = 1600.0
C_BASE_MM = 1200.0
C_PER_H = 0.4
C_MIN_MM = 850.0
H_MAX_MM = 1000.0
WORST_CASE_FRAMES = 2


class Iso13855Error(ValueError):
    """An input the calculation cannot use (named by its field)."""


@dataclass(frozen=True)
class Inputs:
    """What the calculation needs; times in seconds, lengths in millimetres."""

    frame_period_s: float
    processing_p99_s: float
    stopping_time_s: float | None  # t2, the machine's measured stopping time: None is an error, never 0
    plc_poll_s: float = 0.0  # how often the PLC reads the gateway (Modbus poll / PDO period)
    plc_cycle_s: float = 0.0  # the PLC program's cycle time
    height_mm: float = 0.0  # H: height of the detection zone above the floor
    k_mm_s: float = K_MM_S


@dataclass(frozen=True)
class Result:
    """S and its parts, with the formula written out with the numbers."""

    c_mm: float
    t1_s: float
    t2_s: float
    total_s: float
    k_mm_s: float
    s_mm: float
    formula: str

    def to_dict(self) -> dict:
        return asdict(self)


def _finite(name: str, value: object, minimum: float = 0.0) -> float:
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        raise Iso13855Error(f"{name}: a number is required")
    v = float(value)
    if not math.isfinite(v):
        raise Iso13855Error(f"{name}: must be a finite number")
    if v < minimum:
        raise Iso13855Error(f"{name}: must be >= {minimum:g}")
    return v


def intrusion_c_mm(height_mm: float) -> float:
    """C for the parallel approach: 1200 mm − 0.4·H, at least 850 mm (H in 0..1000 mm)."""
    h = _finite("height_mm", height_mm)
    if h > H_MAX_MM:
        raise Iso13855Error(f"height_mm: the parallel approach covers H up to {H_MAX_MM:g} mm")
    return max(C_MIN_MM, C_BASE_MM - C_PER_H * h)


def response_time_s(frame_period_s: float, processing_p99_s: float, plc_poll_s: float = 0.0,
                    plc_cycle_s: float = 0.0) -> float:
    """t1: two frame periods (worst case) + processing p99 + the PLC's poll period + its cycle time."""
    period = _finite("frame_period_s", frame_period_s)
    if period <= 0:
        raise Iso13855Error("frame_period_s: must be > 0")
    return (WORST_CASE_FRAMES * period + _finite("processing_p99_s", processing_p99_s)
            + _finite("plc_poll_s", plc_poll_s) + _finite("plc_cycle_s", plc_cycle_s))


def minimum_distance(inputs: Inputs) -> Result:
    """S = K·(t1 + t2) + C for the parallel approach; an empty stopping time is an error."""
    if inputs.stopping_time_s is None:
        raise Iso13855Error("stopping_time_s: required (the machine's measured stopping time, t2); "
                            "an empty value is not 0")
    t2 = _finite("stopping_time_s", inputs.stopping_time_s)
    k = _finite("k_mm_s", inputs.k_mm_s)
    if k <= 0:
        raise Iso13855Error("k_mm_s: must be > 0")
    t1 = response_time_s(inputs.frame_period_s, inputs.processing_p99_s, inputs.plc_poll_s, inputs.plc_cycle_s)
    c = intrusion_c_mm(inputs.height_mm)
    s = k * (t1 + t2) + c
    formula = (f"S = K·(t1 + t2) + C = {k:g} mm/s × ({t1 * 1000:.1f} ms + {t2 * 1000:.0f} ms) + {c:.0f} mm"
               f" = {s:.0f} mm; t1 = 2 × {inputs.frame_period_s * 1000:.1f} ms (frames)"
               f" + {inputs.processing_p99_s * 1000:.2f} ms (processing p99) + {inputs.plc_poll_s * 1000:.0f} ms"
               f" (PLC poll) + {inputs.plc_cycle_s * 1000:.0f} ms (PLC cycle); C = max(850, 1200 − 0.4 × "
               f"{inputs.height_mm:g}) mm")
    return Result(c_mm=c, t1_s=t1, t2_s=t2, total_s=t1 + t2, k_mm_s=k, s_mm=s, formula=formula)


def point_in_polygon(polygon: list[tuple[float, float]], x: float, y: float) -> bool:
    """Even-odd rule."""
    inside = False
    n = len(polygon)
    for i in range(n):
        (x0, y0), (x1, y1) = polygon[i], polygon[(i + 1) % n]
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def _segment_distance(px: float, py: float, a: tuple[float, float], b: tuple[float, float]) -> float:
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / length2))
    return math.hypot(px - (ax + t * dx), py - (ay + t * dy))


def boundary_distance(polygon: list[tuple[float, float]], x: float, y: float) -> float:
    """Shortest distance from (x, y) to the polygon's outline (same unit as the points)."""
    if len(polygon) < 3:
        raise Iso13855Error("polygon: needs at least 3 points")
    n = len(polygon)
    return min(_segment_distance(x, y, polygon[i], polygon[(i + 1) % n]) for i in range(n))


def check_zone(polygon_m: list[tuple[float, float]], hazard_m: tuple[float, float], s_mm: float) -> dict:
    """Does the protective zone (floor polygon, metres) reach at least S from the hazard in every direction?

    A person approaching the hazard enters the zone at its outline; the hazard must lie inside the zone and
    the outline must be at least S away from it everywhere."""
    hx, hy = (_finite("hazard x", hazard_m[0], -math.inf), _finite("hazard y", hazard_m[1], -math.inf))
    distance_mm = boundary_distance(polygon_m, hx, hy) * 1000.0
    inside = point_in_polygon(polygon_m, hx, hy)
    ok = inside and distance_mm >= s_mm
    if not inside:
        message = "the hazard lies outside the protective zone: the zone does not guard it"
    elif ok:
        message = f"the zone's outline is at least {distance_mm:.0f} mm from the hazard (S = {s_mm:.0f} mm)"
    else:
        message = (f"too close: the zone's outline comes within {distance_mm:.0f} mm of the hazard, "
                   f"S = {s_mm:.0f} mm (short by {s_mm - distance_mm:.0f} mm)")
    return {"ok": ok, "inside": inside, "distance_mm": round(distance_mm, 1), "s_mm": round(s_mm, 1),
            "shortfall_mm": round(max(0.0, s_mm - distance_mm), 1) if inside else None, "message": message}
