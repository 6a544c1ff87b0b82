"""What a node serves about its cell and about every camera (issue #15): pure code over the profile.

A gateway with several cells is one local CANopen node per cell on one bus (docs/canopen.md, "Several
cells"). Each node answers for its own cell: the zone names and roles of the cell's active zone set
(0x2022, 0x2023), the cell record 0x2050 (index, name, the cameras it is made of, restart mode and
timings, Modbus unit id) and the thresholds 0x2040 as they apply to the cell. Every node serves the
stream health of every camera (0x2100 + camera index), read from `GatewayView.camera_health()` when an
SDO upload asks for it.

`cell_objects(profile, layout, cell)` is computed when the node starts and on every profile change, so an
SDO read is a lookup. In a one-camera profile of today (one camera, one cell: `gateway.cells.layout_of`)
the values are exactly the profile's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from gateway.cells import CellsLayout, cell_safety, layout_of
from gateway.fieldbus.canopen_thresholds import THRESHOLD_KEYS
from gateway.fieldbus.od import CAMERA_SUBS, CELL_SUBS, ZONE_ROLE_CODES
from gateway.profile import Profile, SafetyConfig
from gateway.view import CameraHealth


def _ms(seconds: float) -> int:
    return max(0, min(0xFFFF, round(seconds * 1000)))


def _sat(value: float, bits: int) -> int:
    return max(0, min((1 << bits) - 1, int(value)))


@dataclass(frozen=True, slots=True)
class CellObjects:
    """One cell as its node serves it."""

    index: int
    name: str
    node_id: int  # its CANopen node-ID in the profile (CellPlan.canopen_node_id)
    cell_count: int
    camera_count: int
    camera_mask: int  # bit j: camera j (profile order of `cameras:`) covers this cell
    modbus_unit_id: int
    set_names: tuple[str, ...]
    zone_names: tuple[tuple[str, ...], ...]  # per zone set, telegram bit order
    zone_roles: tuple[tuple[str, ...], ...]
    safety: SafetyConfig  # the cell's state machine settings
    frame_timeout_s: float  # the longest of its cameras': a stalled camera STOPs the cell within this
    min_margin_k: float | None  # the smallest of its cameras' presence detectors' (None: no presence detector)

    @property
    def zone_set_count(self) -> int:
        return len(self.set_names)

    def zone_name(self, active: int, subindex: int) -> str:
        """0x2022 sub `subindex`: the name of zone `subindex - 1` of the active set ('' = no such zone)."""
        names = self.zone_names[active] if 0 <= active < len(self.zone_names) else ()
        return names[subindex - 1] if 1 <= subindex <= len(names) else ""

    def zone_role(self, active: int, subindex: int) -> int:
        """0x2023 sub `subindex`: the role code of that zone (0 = no such zone)."""
        roles = self.zone_roles[active] if 0 <= active < len(self.zone_roles) else ()
        return ZONE_ROLE_CODES[roles[subindex - 1]] if 1 <= subindex <= len(roles) else 0

    def threshold(self, subindex: int) -> int | None:
        """0x2040 sub `subindex` as the cell applies it (None: no such sub-index)."""
        if subindex not in THRESHOLD_KEYS:
            return None
        value = {1: self.safety.clear_time_s, 2: self.frame_timeout_s, 3: self.min_margin_k}.get(subindex)
        return max(0, min(0xFFFF, round(float(value or 0.0) * THRESHOLD_KEYS[subindex][1])))

    def record(self, subindex: int) -> int | str | None:
        """0x2050 sub `subindex` (None: no such sub-index)."""
        s = self.safety
        values: dict[str, int | str] = {
            "index": self.index, "name": self.name, "cells": self.cell_count, "cameras": self.camera_count,
            "camera_mask": self.camera_mask, "restart": 1 if s.restart == "manual" else 0,
            "clear_time": _ms(s.clear_time_s), "fault_clear": _ms(s.fault_clear_s),
            "switch_time": _ms(s.switch_time_s), "plc_watchdog": _ms(s.plc_watchdog_s),
            "modbus_unit_id": self.modbus_unit_id,
        }
        key = CELL_SUBS.get(subindex)
        return values[key] if key is not None else None


def cell_objects(profile: Profile, layout: CellsLayout, cell: int) -> CellObjects:
    """What the node of cell `cell` of `layout` (`gateway.cells.layout_of(profile)`) serves about it."""
    plans = layout.plans()
    plan = plans[cell]
    names = [c.name for c in layout.cameras]
    cameras = [layout.camera(name) for name in plan.cameras]
    margins = [m for m in (_min_margin(c.detector) for c in cameras) if m is not None]
    return CellObjects(
        index=cell, name=plan.name, node_id=plan.canopen_node_id, cell_count=len(plans), camera_count=len(names),
        camera_mask=sum(1 << names.index(name) for name in plan.cameras),
        modbus_unit_id=plan.modbus_unit_id, set_names=plan.set_names,
        zone_names=tuple(tuple(z.name for z in zones) for zones in plan.sets),
        zone_roles=tuple(tuple(z.role for z in zones) for zones in plan.sets),
        safety=cell_safety(profile, cell),
        frame_timeout_s=max((c.frame_timeout_s for c in cameras), default=profile.safety.frame_timeout_s),
        min_margin_k=min(margins) if margins else None,
    )


def gateway_cells(profile: Profile) -> tuple[CellObjects, ...]:
    """Every cell of the gateway (`gateway.cells.layout_of(profile)`), in profile order."""
    layout = layout_of(profile)
    return tuple(cell_objects(profile, layout, i) for i in range(len(layout.cells)))


def _min_margin(detector: object) -> float | None:
    presence = getattr(detector, "presence", None)  # a plugin section: present when the presence detector is
    margin = getattr(presence, "min_margin_k", None)
    return float(margin) if isinstance(margin, int | float) else None


def camera_value(health: Sequence[CameraHealth], camera: int, subindex: int) -> int | str | None:
    """0x2100 + `camera`, sub `subindex`: that camera's stream health now (a camera the profile does not have
    reads '' and 0; None: no such sub-index)."""
    key = CAMERA_SUBS.get(subindex)
    if key is None:
        return None
    h = health[camera] if 0 <= camera < len(health) else None
    if key == "name":
        return h.name if h is not None else ""
    if h is None:
        return 0
    values = {"fps": _sat(round(h.fps * 100), 16), "frame_age": _sat(h.frame_age_ms, 16),
              "fault_bits": h.fault_bits & 0xFFFF, "frames": _sat(h.frames, 32), "dropped": _sat(h.dropped, 32),
              "ready": int(h.ready)}
    return values[key]
