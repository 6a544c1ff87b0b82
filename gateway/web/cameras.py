"""Cameras and cells as the web side sees them (issue #15): the snapshot's `cameras` / `cells`, looked up by
name, and the one-camera profile of each camera the page edits and measures on.

A snapshot that carries no `cameras` / `cells` (a view of a one-camera gateway built before they existed)
is read as one camera and one cell made of its single fields, named as `gateway.cells.layout_of` names them,
so every endpoint serves the same lists for a one-camera profile as for several.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from gateway import cells
from gateway.cells import CellPlan, CellsLayout, layout_of
from gateway.faults import fault_names
from gateway.profile import Profile
from gateway.telegram import Flag, SafetyState, Telegram
from gateway.view import CameraHealth, CameraView, CellView, GatewaySnapshot


@dataclass(frozen=True, slots=True)
class _Facts:
    """What the web side asks of a profile's cameras and cells on every live message, worked out once."""

    layout: CellsLayout
    plans: tuple[CellPlan, ...]
    names: tuple[str, ...]  # camera names, profile order
    cells_of: dict[str, tuple[str, ...]]  # camera -> the cells it covers
    cameras_of: tuple[tuple[str, ...], ...]  # cell index -> its cameras (CellPlan.cameras)
    # (camera, its zone set, zone name) -> (cell index, cell zone set, cell zone index) of every cell zone made
    # of it
    uses: dict[tuple[str, int, str], tuple[tuple[int, int, int], ...]]


# the last profile asked about and its facts (one entry: the profile in force)
_FACTS: list[tuple[Profile, _Facts]] = []


class NotFound(LookupError):
    """A camera or cell a request names that the gateway does not have (status 404), or a request that does
    not say which one when there are several (status 400); the message names the key."""

    def __init__(self, message: str, status: int = 404) -> None:
        super().__init__(message)
        self.status = status


def _facts(profile: Profile) -> _Facts:
    """The facts of `profile`, kept for the profile in force (the snapshot's profile object changes only when
    a profile is applied)."""
    if _FACTS and _FACTS[0][0] is profile:
        return _FACTS[0][1]
    lay = layout_of(profile)
    cell_plans = lay.plans()
    names = tuple(c.name for c in lay.cameras)
    uses: dict[tuple[str, int, str], list[tuple[int, int, int]]] = {}
    for ci, plan in enumerate(cell_plans):
        for si, zones in enumerate(plan.sets):
            for zi, zone in enumerate(zones):
                for src in zone.sources:
                    uses.setdefault((src.camera, src.set_index, src.zone), []).append((ci, si, zi))
    facts = _Facts(layout=lay, plans=cell_plans, names=names,
                   cells_of={n: tuple(p.name for p in cell_plans if n in p.cameras) for n in names},
                   cameras_of=tuple(p.cameras for p in cell_plans),
                   uses={k: tuple(v) for k, v in uses.items()})
    _FACTS[:] = [(profile, facts)]
    return facts


def layout(profile: Profile) -> CellsLayout:
    """`layout_of(profile)` (cached for the profile in force)."""
    return _facts(profile).layout


def plans(profile: Profile) -> tuple[CellPlan, ...]:
    """`layout_of(profile).plans()` (cached for the profile in force)."""
    return _facts(profile).plans


def camera_names(profile: Profile) -> tuple[str, ...]:
    return _facts(profile).names


def cell_cameras(profile: Profile, cell: int) -> tuple[str, ...]:
    """The cameras of cell `cell` (profile order of `cells:`); () for a cell the profile does not have."""
    cameras = _facts(profile).cameras_of
    return cameras[cell] if 0 <= cell < len(cameras) else ()


def several_cameras(profile: Profile) -> bool:
    return len(camera_names(profile)) > 1


def camera_views(snap: GatewaySnapshot) -> tuple[CameraView, ...]:
    """Every camera of the snapshot in profile order (a snapshot without `cameras`: its single fields)."""
    if snap.cameras:
        return snap.cameras
    facts = _facts(snap.profile)
    t = snap.telegram
    health = CameraHealth(index=0, name=facts.names[0], fps=snap.stats.fps,
                          frame_age_ms=float(t.frame_age_ms) if t is not None else 0.0, frames=snap.stats.frames,
                          dropped=snap.stats.dropped, fault_bits=t.fault_bits if t is not None else 0,
                          ready=t is not None and not t.flags & Flag.WARMING_UP,
                          source_kind=str(snap.profile.source.kind))
    return (CameraView(health=health, shape=snap.shape, frame=snap.frame, active_zone_set=snap.active_zone_set,
                       zones=snap.zones, blobs=snap.blobs, teach=snap.teach,
                       cells=facts.cells_of[facts.names[0]]),)


def cell_views(snap: GatewaySnapshot) -> tuple[CellView, ...]:
    """Every cell of the snapshot in profile order (a snapshot without `cells`: its telegram as cell 0)."""
    if snap.cells:
        return snap.cells
    facts = _facts(snap.profile)
    plan = facts.plans[0]
    return (CellView(index=0, name=plan.name, modbus_unit_id=plan.modbus_unit_id,
                     canopen_node_id=plan.canopen_node_id, cameras=facts.cameras_of[0], telegram=snap.telegram,
                     active_zone_set=snap.active_zone_set, zone_names=tuple(z.name for z in snap.zones),
                     zone_roles=tuple(z.role for z in snap.zones)),)


def find_camera(snap: GatewaySnapshot, name: Any, action: str = "") -> CameraView:
    """The camera called `name`; None or '' = the first one, or with `action` (a command: "teach", "edit")
    an error when there are several (the command must say which camera it is for). NotFound names the
    cameras there are."""
    cameras = camera_views(snap)
    listed = ", ".join(c.health.name for c in cameras)
    if name is None or name == "":
        if action and len(cameras) > 1:
            raise NotFound(f"camera: this gateway has {len(cameras)} cameras ({listed}); name the one to {action}", 400)
        return cameras[0]
    if not isinstance(name, str):
        raise NotFound(f"camera: expected a camera name ({listed}), got {name!r}", 400)
    for c in cameras:
        if c.health.name == name:
            return c
    raise NotFound(f"camera: no camera {name!r}; cameras: {listed}")


def find_cell(snap: GatewaySnapshot, key: Any) -> CellView:
    """The cell named `key` (its name, or its index in profile order); None = the only cell, and an error
    when there are several (a reset must say which cell it is for)."""
    cells = cell_views(snap)
    names = ", ".join(c.name for c in cells)
    if key is None or key == "":
        if len(cells) == 1:
            return cells[0]
        raise NotFound(f"cell: this gateway has {len(cells)} cells ({names}); name the one to reset", 400)
    if isinstance(key, int) and not isinstance(key, bool):
        if 0 <= key < len(cells):
            return cells[key]
    elif isinstance(key, str):
        for c in cells:
            if c.name == key:
                return c
    raise NotFound(f"cell: no cell {key!r}; cells: {names}")


def camera_section(profile: Profile, name: str) -> int | None:
    """Where camera `name` is configured: its index in `cameras:`, or None for a profile of today (the
    top-level source, zones, fences, ... are its one camera)."""
    if not profile.cameras:
        return None
    return camera_index(profile, name)


def camera_profile(profile: Profile, name: str) -> Profile:
    """The one-camera profile camera `name` runs with (its zones, fences, mounting, detector): the profile
    itself for a profile of today."""
    if not profile.cameras:
        return profile
    camera_index(profile, name)  # NotFound rather than the layout's KeyError
    return cells.camera_profile(profile, name)


def camera_index(profile: Profile, name: str) -> int:
    names = camera_names(profile)
    if name not in names:
        raise NotFound(f"camera: no camera {name!r}; cameras: {', '.join(names)}")
    return names.index(name)


_FLAGS = tuple((int(f), str(f.name).lower()) for f in Flag if f)


def telegram_banner(t: Telegram | None) -> dict[str, Any]:
    """What a state banner shows of a telegram (the page's banner, per cell)."""
    return {
        "state": SafetyState(t.state).name if t else "STOP",
        "reason": t.reason if t else "no telegram yet",
        "faults": fault_names(t.fault_bits) if t else [],
        "fault_bits": t.fault_bits if t else 0,
        "flags": [name for bit, name in _FLAGS if t.flags & bit] if t else [],
        "people": t.people if t else 0,
        "counter": t.counter if t else 0,
    }


def cell_banner(cell: CellView) -> dict[str, Any]:
    """A cell's banner: its state, reason, faults, flags, people, cameras and addresses."""
    return {"index": cell.index, "name": cell.name, "cameras": list(cell.cameras),
            "modbus_unit_id": cell.modbus_unit_id, "canopen_node_id": cell.canopen_node_id,
            "zone_set": cell.active_zone_set, **telegram_banner(cell.telegram)}


def camera_zone_states(profile: Profile, camera: CameraView,
                       cells: Sequence[CellView]) -> list[tuple[bool | None, int]]:
    """(clear, people) of each zone of the camera's active set, from the telegrams of the cells whose active
    cell zones are made of it: clear when every such cell zone is clear, people the largest count; (None, 0)
    for a zone no cell uses now. With one camera and one cell: the telegram's bit and count of that zone."""
    uses = _facts(profile).uses
    name, own_set = camera.health.name, camera.active_zone_set
    out: list[tuple[bool | None, int]] = []
    for z in camera.zones:
        clear: bool | None = None
        people = 0
        for ci, si, zi in uses.get((name, own_set, z.name), ()):
            cell = cells[ci] if ci < len(cells) else None
            if cell is None or cell.active_zone_set != si:
                continue
            t = cell.telegram
            bit = t is not None and bool(t.zone_clear_bits >> zi & 1)
            clear = bit if clear is None else clear and bit
            if t is not None and zi < len(t.zone_people):
                people = max(people, int(t.zone_people[zi]))
        out.append((clear, people))
    return out
