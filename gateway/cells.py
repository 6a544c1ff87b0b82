"""Cameras and cells (issue #15): the profile keys to come, their checks, and the zone combiner.

NOT WIRED INTO THE GATEWAY YET (docs/cells.md): the runtime still runs one camera and one safety logic.
This module is the pure groundwork: typed config models, the layout check, the mapping of a one-camera
profile of today onto one camera and one cell, and `combine`, which turns the occupancy of several
cameras into the occupancy of one cell, shaped as `gateway.zones.Occupancy` so `SafetyLogic` takes it
unchanged.

A **camera** owns everything that depends on one image (source, detector, zones drawn on that image, its
frame timeout). A **cell** owns a safety state machine (restart mode, clear time, zone sets) whose zones
are each made of one or more camera zones of the same role:
- occupied when ANY covering camera that is healthy sees its zone occupied;
- unknown (the cell must STOP) when ANY covering camera is faulted, unless the cell zone is `redundant`:
  then unknown only when ALL its cameras are faulted (a healthy camera's "occupied" always counts);
- people: the largest count of any covering camera (one person seen by two cameras is one person; two
  people each seen by only one camera are then counted as one: the count is information for the PLC,
  never the protective decision, which is the occupied/unknown state above).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from copy import copy
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import Field, model_validator

from gateway.config import MAX_ZONES, Section
from gateway.profile import (
    DetectorConfig,
    FenceConfig,
    MountingConfig,
    Profile,
    SafetyConfig,
    SourceConfig,
    ZoneSetConfig,
)
from gateway.zones import FenceCount, Occupancy, ZoneOccupancy, ZoneSpec, zone_specs

MAX_CAMERAS = 16
MAX_CELLS = 16
MODBUS_UNIT_IDS = (1, 247)  # Modbus unit ids a cell may answer on (0 and 255 are broadcast / "any")
CANOPEN_NODE_IDS = (1, 127)
FIRST_CANOPEN_NODE_ID = 0x20  # today's canopen.node_id default: cell i defaults to 0x20 + i


def _like(model: type[Section], name: str) -> Any:
    """The field `name` declared exactly as `model` declares it (its default and bounds stay in one place)."""
    return copy(model.model_fields[name])


# --- profile keys ---------------------------------------------------------------------------------

class CameraConfig(Section):
    """One camera: its source, detector, the zones drawn on its image and its own frame timeout."""

    name: str = Field(min_length=1, max_length=32, pattern=r"^[A-Za-z0-9_.-]+$")
    source: SourceConfig = Field(default_factory=SourceConfig)
    detector: DetectorConfig = Field(default_factory=DetectorConfig)
    mounting: MountingConfig | None = None
    # zones on this camera's image, per zone set, as today's profile gives them (gateway.profile.ZoneSetConfig)
    zone_sets: list[ZoneSetConfig] = Field(min_length=1, max_length=16)
    fences: list[FenceConfig] = Field(default_factory=list, max_length=16)
    frame_timeout_s: float = _like(SafetyConfig, "frame_timeout_s")

    def zone_names(self, set_index: int) -> tuple[str, ...]:
        """The zone names of one of its sets in index order (a preset's zones included)."""
        return tuple(s.name for s in zone_specs(self.zone_sets[set_index]))

    def zone_roles(self, set_index: int) -> dict[str, str]:
        return {s.name: s.role for s in zone_specs(self.zone_sets[set_index])}

    def set_index(self, name: str) -> int | None:
        return next((i for i, s in enumerate(self.zone_sets) if s.name == name), None)


class ZoneRefConfig(Section):
    """One camera zone a cell zone is made of: which camera, which of its zones (and of which of its sets)."""

    camera: str = Field(min_length=1, max_length=32)
    zone: str = Field(min_length=1, max_length=32)
    zone_set: str | None = None  # the camera's zone set by name; None = the set at the cell set's index


class CellZoneConfig(Section):
    """A zone of a cell: the camera zones it is made of (all of one role, which becomes its role)."""

    name: str = Field(min_length=1, max_length=32)
    cameras: list[ZoneRefConfig] = Field(min_length=1, max_length=MAX_CAMERAS)
    # true: the cameras watch the same floor, so the zone is unknown only when ALL of them are faulted
    redundant: bool = False


class CellZoneSetConfig(Section):
    """A named layout of cell zones, selected at run time like today's zone sets."""

    name: str = Field(min_length=1, max_length=32)
    zones: list[CellZoneConfig] = Field(min_length=1, max_length=MAX_ZONES)


class CellConfig(Section):
    """One cell: a safety state machine with its zone sets and its fieldbus addresses."""

    name: str = Field(min_length=1, max_length=32, pattern=r"^[A-Za-z0-9_.-]+$")
    restart: Literal["auto", "manual"] = _like(SafetyConfig, "restart")
    clear_time_s: float = _like(SafetyConfig, "clear_time_s")
    zone_sets: list[CellZoneSetConfig] = Field(min_length=1, max_length=16)
    modbus_unit_id: int | None = None  # None = 1, 2, ... in profile order; checked by CellsLayout
    canopen_node_id: int | None = None  # None = 0x20, 0x21, ... in profile order; checked by CellsLayout

    def safety(self, base: SafetyConfig) -> SafetyConfig:
        """The SafetyConfig of this cell's state machine: `base` with the cell's restart and clear time."""
        return base.model_copy(update={"restart": self.restart, "clear_time_s": self.clear_time_s})


# --- the checked layout -----------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class ZoneSource:
    """A camera zone resolved: camera name, index of its zone set, zone name."""

    camera: str
    set_index: int
    zone: str


@dataclass(frozen=True, slots=True)
class CellZone:
    """A cell zone resolved: its role (the common role of its camera zones) and where it comes from."""

    name: str
    role: str
    sources: tuple[ZoneSource, ...]
    redundant: bool = False

    @property
    def cameras(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(s.camera for s in self.sources))


@dataclass(frozen=True, slots=True)
class CellPlan:
    """A cell resolved: its zone sets of CellZones, unit id and node id."""

    name: str
    set_names: tuple[str, ...]
    sets: tuple[tuple[CellZone, ...], ...]
    modbus_unit_id: int
    canopen_node_id: int

    @property
    def cameras(self) -> tuple[str, ...]:
        """Every camera one of its zones comes from, in first-use order (a fault of one concerns this cell)."""
        return tuple(dict.fromkeys(c for zones in self.sets for z in zones for c in z.cameras))

    def layouts(self) -> tuple[tuple[ZoneSpec, ...], ...]:
        """The zone layouts for `SafetyLogic(config, layouts, ...)`: it reads names and roles only."""
        return tuple(tuple(ZoneSpec(z.name, z.role, ()) for z in zones) for zones in self.sets)


class CellsLayout(Section):
    """`cameras:` and `cells:` together, checked against each other."""

    cameras: list[CameraConfig] = Field(min_length=1, max_length=MAX_CAMERAS)
    cells: list[CellConfig] = Field(min_length=1, max_length=MAX_CELLS)

    @model_validator(mode="after")
    def _consistent(self) -> CellsLayout:
        _unique([c.name for c in self.cameras], "cameras")
        _unique([c.name for c in self.cells], "cells")
        _unique_ids([c.modbus_unit_id for c in self.cells], "modbus_unit_id", MODBUS_UNIT_IDS, 1)
        _unique_ids([c.canopen_node_id for c in self.cells], "canopen_node_id", CANOPEN_NODE_IDS,
                    FIRST_CANOPEN_NODE_ID)
        for ci, cell in enumerate(self.cells):
            for si, zone_set in enumerate(cell.zone_sets):
                _unique([z.name for z in zone_set.zones], f"cells[{ci}].zone_sets[{si}].zones")
                for zi, zone in enumerate(zone_set.zones):
                    self._resolve_zone(zone, si, f"cells[{ci}].zone_sets[{si}].zones[{zi}]")
        return self

    def camera(self, name: str) -> CameraConfig:
        for c in self.cameras:
            if c.name == name:
                return c
        raise KeyError(f"no camera {name!r}; cameras: {', '.join(c.name for c in self.cameras)}")

    def _resolve_zone(self, zone: CellZoneConfig, cell_set: int, where: str) -> CellZone:
        names = [c.name for c in self.cameras]
        sources: list[ZoneSource] = []
        roles: dict[str, str] = {}
        for ri, ref in enumerate(zone.cameras):
            at = f"{where}.cameras[{ri}]"
            if ref.camera not in names:
                raise ValueError(f"{at}.camera: no camera {ref.camera!r}; cameras: {', '.join(names)}")
            cam = self.camera(ref.camera)
            if ref.zone_set is None:
                set_index: int | None = cell_set
                if cell_set >= len(cam.zone_sets):
                    raise ValueError(f"{at}.zone_set: camera {cam.name!r} has no zone set {cell_set} "
                                     f"(it has {len(cam.zone_sets)}); name one")
            else:
                set_index = cam.set_index(ref.zone_set)
                if set_index is None:
                    raise ValueError(f"{at}.zone_set: camera {cam.name!r} has no zone set {ref.zone_set!r}; "
                                     f"its sets: {', '.join(s.name for s in cam.zone_sets)}")
            assert set_index is not None  # for the type checker: both branches set it or raised
            cam_roles = cam.zone_roles(set_index)
            if ref.zone not in cam_roles:
                raise ValueError(f"{at}.zone: camera {cam.name!r}, zone set "
                                 f"{cam.zone_sets[set_index].name!r} has no zone {ref.zone!r}; "
                                 f"its zones: {', '.join(cam_roles) or '(none)'}")
            source = ZoneSource(cam.name, set_index, ref.zone)
            if source in sources:
                raise ValueError(f"{at}: camera {cam.name!r} zone {ref.zone!r} is listed twice")
            sources.append(source)
            roles[f"{cam.name}/{ref.zone}"] = cam_roles[ref.zone]
        if len(set(roles.values())) > 1:
            listed = ", ".join(f"{k} is {v}" for k, v in roles.items())
            raise ValueError(f"{where}.cameras: a cell zone is made of zones of one role; here {listed}")
        return CellZone(zone.name, next(iter(roles.values())), tuple(sources), zone.redundant)

    def plans(self) -> tuple[CellPlan, ...]:
        """Every cell resolved, in profile order, with its unit id and node id (defaults filled in)."""
        out = []
        for ci, cell in enumerate(self.cells):
            sets = tuple(tuple(self._resolve_zone(z, si, f"cells[{ci}].zone_sets[{si}].zones[{zi}]")
                               for zi, z in enumerate(zs.zones))
                         for si, zs in enumerate(cell.zone_sets))
            out.append(CellPlan(
                name=cell.name, set_names=tuple(s.name for s in cell.zone_sets), sets=sets,
                modbus_unit_id=cell.modbus_unit_id if cell.modbus_unit_id is not None else ci + 1,
                canopen_node_id=(cell.canopen_node_id if cell.canopen_node_id is not None
                                 else FIRST_CANOPEN_NODE_ID + ci)))
        return tuple(out)

    def cells_of_camera(self, camera: str) -> tuple[str, ...]:
        """The cells a camera covers: a fault of that camera concerns exactly these."""
        return tuple(p.name for p in self.plans() if camera in p.cameras)


def _unique(names: Sequence[str], where: str) -> None:
    seen: set[str] = set()
    for i, n in enumerate(names):
        if n in seen:
            raise ValueError(f"{where}[{i}].name: {n!r} is used twice; names must be unique")
        seen.add(n)


def _unique_ids(ids: Sequence[int | None], key: str, bounds: tuple[int, int], first: int) -> None:
    lo, hi = bounds
    used: dict[int, int] = {}
    for i, given in enumerate(ids):
        value = given if given is not None else first + i
        how = "" if given is not None else " (the default for this position)"
        if not lo <= value <= hi:
            raise ValueError(f"cells[{i}].{key}: {value}{how} is outside {lo}..{hi}")
        if value in used:
            raise ValueError(f"cells[{i}].{key}: {value}{how} is already used by cells[{used[value]}]; "
                             "each cell needs its own")
        used[value] = i


def cells_from_profile(profile: Profile) -> CellsLayout:
    """Today's one-camera profile as one camera and one cell, named after the profile.

    The camera has the profile's source, detector, zone sets (set 0 = the top-level zones, as
    Profile.zone_set_list gives them), fences and frame timeout; the cell has one zone per camera zone, of the
    same name, its restart mode and clear time, `modbus.unit_id` (1 when it is 0: a cell needs its own id,
    and 0 and 255 keep answering in a one-cell profile) and `canopen.node_id`.
    """
    camera = CameraConfig(name="camera", source=profile.source, detector=profile.detector,
                          mounting=profile.mounting, zone_sets=profile.zone_set_list(),
                          fences=list(profile.fences), frame_timeout_s=profile.safety.frame_timeout_s)
    zone_sets = []
    for si, zone_set in enumerate(camera.zone_sets):
        zones = [CellZoneConfig(name=name, cameras=[ZoneRefConfig(camera=camera.name, zone=name)])
                 for name in camera.zone_names(si)]
        zone_sets.append(CellZoneSetConfig(name=zone_set.name, zones=zones))
    unit = profile.modbus.unit_id
    cell = CellConfig(name="cell", restart=profile.safety.restart, clear_time_s=profile.safety.clear_time_s,
                      zone_sets=zone_sets,
                      modbus_unit_id=unit if MODBUS_UNIT_IDS[0] <= unit <= MODBUS_UNIT_IDS[1] else 1,
                      canopen_node_id=profile.canopen.node_id)
    return CellsLayout(cameras=[camera], cells=[cell])


def layout_of(profile: Profile) -> CellsLayout:
    """The cameras and cells a profile runs: its `cameras:` / `cells:` sections, or today's one-camera
    profile as one camera and one cell (`cells_from_profile`). The one place publishers and the runtime
    ask "which cells are there, with which unit ids and node ids"."""
    return cells_from_profile(profile)


# --- the combiner -----------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class CameraState:
    """What one camera tells on one step: healthy or not, and its occupancy (None = no usable frame)."""

    healthy: bool
    occupancy: Occupancy | None = None
    ready: bool = True  # its detector has warmed up (Detection.ready)


@dataclass(frozen=True, slots=True)
class CellZoneState:
    """One cell zone on one step: occupied, unknown (must STOP), people, which cameras saw or failed it."""

    set_index: int
    index: int
    name: str
    role: str
    occupied: bool
    unknown: bool
    people: int
    seen_by: tuple[str, ...]  # healthy cameras that see it occupied
    faulted: tuple[str, ...]  # covering cameras without a usable view of it


@dataclass(frozen=True, slots=True)
class CellOccupancy:
    """A cell's zones on one step: `occupancy` as SafetyLogic takes it, plus what is unknown and why."""

    occupancy: Occupancy  # every cell zone; an unknown zone is reported occupied (never clear)
    states: tuple[tuple[CellZoneState, ...], ...]
    ready: bool = True  # every camera of the cell is there and warmed up: Conditions.ready


    @property
    def unknown(self) -> tuple[CellZoneState, ...]:
        """Zones (of any set) whose state is unknown."""
        return tuple(z for zones in self.states for z in zones if z.unknown)

    def for_safety(self) -> Occupancy | None:
        """What `Conditions.occupancy` gets: None (occupancy unknown, STOP) when a protective or warning zone
        of the cell is unknown, else `occupancy`. A warning zone too: unknown is not "slow down", it is STOP.
        Unknown monitor zones stop nothing (they never do)."""
        if any(z.role != "monitor" for z in self.unknown):
            return None
        return self.occupancy

    def reason(self) -> str:
        """Why the cell's occupancy is unknown ('' when it is known)."""
        parts = [f"zone {z.name!r}: camera {', '.join(z.faulted)} faulted" for z in self.unknown
                 if z.role != "monitor"]
        return "; ".join(dict.fromkeys(parts))


def _camera_zone(state: CameraState | None, source: ZoneSource) -> ZoneOccupancy | None:
    """The camera's zone on this step, or None when the camera has no usable view of it."""
    if state is None or not state.healthy or state.occupancy is None:
        return None
    return next((z for z in state.occupancy.zones(source.set_index) if z.name == source.zone), None)


def combine(plan: CellPlan, cameras: Mapping[str, CameraState]) -> CellOccupancy:
    """The occupancy of a cell from the occupancy of its cameras (see the module docstring for the rules).

    A camera missing from `cameras`, unhealthy, without occupancy, or whose occupancy lacks the zone counts
    as faulted for that zone. A one-camera cell whose zones are that camera's gives that camera's occupancy
    exactly (zones, people per set, people, fences, crossings).
    """
    sets: list[tuple[ZoneOccupancy, ...]] = []
    states: list[tuple[CellZoneState, ...]] = []
    set_people: list[int] = []
    for si, zones in enumerate(plan.sets):
        out_zones: list[ZoneOccupancy] = []
        out_states: list[CellZoneState] = []
        for zi, zone in enumerate(zones):
            views = [(src, _camera_zone(cameras.get(src.camera), src)) for src in zone.sources]
            seen = [(src, z) for src, z in views if z is not None and z.occupied]
            faulted = tuple(dict.fromkeys(src.camera for src, z in views if z is None))
            healthy = [z for _, z in views if z is not None]
            unknown = bool(faulted) and (not zone.redundant or not healthy)
            people = max((z.people for z in healthy), default=0)
            occupied = bool(seen) or unknown
            best = max(healthy, key=lambda z: (z.occupied, z.pixels), default=None)
            out_zones.append(ZoneOccupancy(
                set_index=si, index=zi, name=zone.name, role=zone.role, occupied=occupied, people=people,
                pixels=best.pixels if best is not None else 0,
                position=best.position if best is not None and best.occupied else None))
            out_states.append(CellZoneState(si, zi, zone.name, zone.role, occupied, unknown, people,
                                            tuple(dict.fromkeys(src.camera for src, _ in seen)), faulted))
        sets.append(tuple(out_zones))
        states.append(tuple(out_states))
        set_people.append(_set_people(plan, si, cameras, out_zones))
    used = [cameras.get(name) for name in plan.cameras]
    known = [s.occupancy for s in used if s is not None and s.healthy and s.occupancy is not None]
    fences: list[FenceCount] = [f for occ in known for f in occ.fences]
    crossings = tuple(c for occ in known for c in occ.crossings)
    occupancy = Occupancy(sets=tuple(sets), set_people=tuple(set_people),
                          people=max((o.people for o in known), default=0), fences=tuple(fences),
                          crossings=crossings)
    ready = all(s is not None and s.ready for s in used)
    return CellOccupancy(occupancy=occupancy, states=tuple(states), ready=ready)


def _set_people(plan: CellPlan, si: int, cameras: Mapping[str, CameraState],
                zones: Sequence[ZoneOccupancy]) -> int:
    """People in any zone of cell set `si`: the largest count of one camera (see the module docstring).

    A camera whose whole zone set makes up the cell's zones contributes its own count of people in that set
    (a person in two of its zones is one); otherwise the largest count of one of the cell's zones.
    """
    best = max((z.people for z in zones), default=0)
    by_camera: dict[tuple[str, int], set[str]] = {}
    for zone in plan.sets[si]:
        for src in zone.sources:
            by_camera.setdefault((src.camera, src.set_index), set()).add(src.zone)
    counts = []
    for (camera, cam_set), used in by_camera.items():
        state = cameras.get(camera)
        if state is None or not state.healthy or state.occupancy is None:
            continue
        cam_zones = {z.name for z in state.occupancy.zones(cam_set)}
        if cam_zones and cam_zones == used and cam_set < len(state.occupancy.set_people):
            counts.append(state.occupancy.set_people[cam_set])
    if len(by_camera) == 1 and len(counts) == 1:
        return counts[0]  # one camera's whole set: its own count, exactly
    return max([best, *counts])
