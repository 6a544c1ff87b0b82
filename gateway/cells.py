"""Cameras and cells (issue #15): the layout of a profile, the one-camera profile of each camera, the safety
config of each cell, and the zone combiner.

The profile keys `cameras:` and `cells:` are declared in gateway.profile (CameraConfig, CellConfig, ...:
re-exported here) and checked there when a profile loads. This module resolves them: `layout_of(profile)`
is THE place to ask which cameras and cells a profile runs (a one-camera profile of today is one camera and
one cell, `cells_from_profile`), `camera_profile(profile, camera)` is the one-camera Profile a camera's
gateway.pipeline.Pipeline runs with, `cell_safety(profile, i)` the SafetyConfig of cell i's state machine.
`combine` turns the occupancy of several cameras into the occupancy of one cell, shaped as
`gateway.zones.Occupancy` so `SafetyLogic` takes it unchanged.

A **camera** owns everything that depends on one image (source, detector, zones drawn on that image, its
frame timeout, its stream health). A **cell** owns a safety state machine (restart mode, clear time, zone
sets) whose zones are each made of one or more camera zones of the same role:
- occupied when ANY covering camera that is healthy sees its zone occupied;
- unknown (the cell must STOP) when ANY covering camera is faulted, unless the cell zone is `redundant`:
  then unknown only when ALL its cameras are faulted (a healthy camera's "occupied" always counts);
- people: the largest count of any covering camera (one person seen by two cameras is one person; two
  people each seen by only one camera are then counted as one: the count is information for the PLC,
  never the protective decision, which is the occupied/unknown state above).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pydantic import Field, PrivateAttr, model_validator

from gateway.config import Section
from gateway.profile import (  # noqa: F401 (the camera and cell keys, re-exported: `from gateway.cells import ...`)
    CANOPEN_NODE_IDS,
    FIRST_CANOPEN_NODE_ID,
    MAX_CAMERAS,
    MAX_CELLS,
    MODBUS_UNIT_IDS,
    CameraConfig,
    CellConfig,
    CellZoneConfig,
    CellZoneSetConfig,
    Profile,
    SafetyConfig,
    ZoneRefConfig,
    camera_zones,
    cell_ids,
    check_cameras_and_cells,
    resolve_cell_zone,
)
from gateway.zones import FenceCount, Occupancy, ZoneOccupancy, ZoneSpec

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
    """`cameras:` and `cells:` together, checked against each other (gateway.profile.check_cameras_and_cells:
    the same checks a profile gets when it loads)."""

    cameras: list[CameraConfig] = Field(min_length=1, max_length=MAX_CAMERAS)
    cells: list[CellConfig] = Field(min_length=1, max_length=MAX_CELLS)
    _plans: tuple[CellPlan, ...] | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _consistent(self) -> CellsLayout:
        check_cameras_and_cells(self.cameras, self.cells)
        return self

    def camera(self, name: str) -> CameraConfig:
        for c in self.cameras:
            if c.name == name:
                return c
        raise KeyError(f"no camera {name!r}; cameras: {', '.join(c.name for c in self.cameras)}")

    def plans(self) -> tuple[CellPlan, ...]:
        """Every cell resolved, in profile order, with its unit id and node id (defaults filled in)."""
        if self._plans is None:
            zones_of = camera_zones(self.cameras)
            out = []
            for ci, (cell, (unit, node)) in enumerate(zip(self.cells, cell_ids(self.cells), strict=True)):
                sets = []
                for si, zs in enumerate(cell.zone_sets):
                    zones = []
                    for zi, z in enumerate(zs.zones):
                        role, sources = resolve_cell_zone(zones_of, z, si,
                                                          f"cells[{ci}].zone_sets[{si}].zones[{zi}]")
                        zones.append(CellZone(z.name, role, tuple(ZoneSource(*s) for s in sources), z.redundant))
                    sets.append(tuple(zones))
                out.append(CellPlan(name=cell.name, set_names=tuple(s.name for s in cell.zone_sets),
                                    sets=tuple(sets), modbus_unit_id=unit, canopen_node_id=node))
            self._plans = tuple(out)
        return self._plans

    def cells_of_camera(self, camera: str) -> tuple[str, ...]:
        """The cells a camera covers: a fault of that camera concerns exactly these."""
        return tuple(p.name for p in self.plans() if camera in p.cameras)


def cells_from_profile(profile: Profile) -> CellsLayout:
    """Today's one-camera profile as one camera and one cell, named after the profile.

    The camera has the profile's source, detector, zone sets (set 0 = the top-level zones, as
    Profile.zone_set_list gives them), fences and frame timeout; the cell has one zone per camera zone, of the
    same name, its restart mode and clear time, `modbus.unit_id` (1 when it is 0: a cell needs its own id,
    and 0 and 255 keep answering in a one-cell profile) and `canopen.node_id`.
    """
    # built from the profile's validated sections as they are (their classes may be a profile_schema()'s)
    camera = CameraConfig.model_construct(name="camera", source=profile.source, detector=profile.detector,
                                          mounting=profile.mounting, zone_sets=profile.zone_set_list(),
                                          fences=list(profile.fences),
                                          frame_timeout_s=profile.safety.frame_timeout_s)
    zone_sets = []
    for si, zone_set in enumerate(camera.zone_sets):
        zones = [CellZoneConfig(name=name, cameras=[ZoneRefConfig(camera=camera.name, zone=name)])
                 for name in camera.zone_names(si)]
        # a zone set of today may have no zone (the pipeline reports that as before); the cell mirrors it
        # as it is (CellZoneSetConfig's "at least one zone" is for the cells a profile declares)
        zone_sets.append(CellZoneSetConfig(name=zone_set.name, zones=zones) if zones
                         else CellZoneSetConfig.model_construct(name=zone_set.name, zones=[]))
    unit = profile.modbus.unit_id
    cell = CellConfig(name="cell", restart=profile.safety.restart, clear_time_s=profile.safety.clear_time_s,
                      zone_sets=zone_sets,
                      modbus_unit_id=unit if MODBUS_UNIT_IDS[0] <= unit <= MODBUS_UNIT_IDS[1] else 1,
                      canopen_node_id=profile.canopen.node_id)
    if not any(zs.zones for zs in zone_sets):  # a profile of today without zones (e.g. the built-in defaults)
        return CellsLayout.model_construct(cameras=[camera], cells=[cell])  # its camera is in no cell zone
    return CellsLayout(cameras=[camera], cells=[cell])


# Caches of what a profile resolves to. Keyed by the profile's identity and a cheap fingerprint of what may be
# reassigned on it (every section object, the safety values, the two addresses a one-camera layout reads); an
# entry holds the profile and its sections, so no id in its key is reused while it is cached. A profile's
# lists are not edited in place once it is loaded (a new profile is loaded and applied instead).
_CACHE_SIZE = 64
_Entry = tuple[tuple[Any, ...], Any]  # (the profile and its section objects, the cached value)
_LAYOUTS: OrderedDict[tuple[Any, ...], _Entry] = OrderedDict()
_CAMERA_PROFILES: OrderedDict[tuple[Any, ...], _Entry] = OrderedDict()


def _fingerprint(profile: Profile) -> tuple[Any, ...]:
    return (id(profile), tuple(map(id, profile.__dict__.values())), tuple(profile.safety.__dict__.values()),
            profile.modbus.unit_id, profile.canopen.node_id)


def _cached(cache: OrderedDict[tuple[Any, ...], _Entry], key: tuple[Any, ...]) -> Any:
    hit = cache.get(key)
    if hit is None:
        return None
    cache.move_to_end(key)
    return hit[1]


def _store(cache: OrderedDict[tuple[Any, ...], _Entry], key: tuple[Any, ...], profile: Profile,
           value: Any) -> None:
    cache[key] = ((profile, *profile.__dict__.values()), value)
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)


def layout_of(profile: Profile) -> CellsLayout:
    """The cameras and cells a profile runs: its `cameras:` / `cells:` sections, or today's one-camera
    profile as one camera and one cell (`cells_from_profile`). The one place publishers and the runtime
    ask "which cells are there, with which unit ids and node ids"; cheap on repeated calls (cached)."""
    key = _fingerprint(profile)
    layout = _cached(_LAYOUTS, key)
    if layout is None:
        if profile.cameras:
            layout = CellsLayout(cameras=profile.cameras, cells=profile.cells)
        else:
            layout = cells_from_profile(profile)
        _store(_LAYOUTS, key, profile, layout)
    return layout


def camera_profile(profile: Profile, camera: str) -> Profile:
    """The one-camera Profile camera `camera`'s gateway.pipeline.Pipeline runs with.

    Its source, detector, mounting, zones / zone_sets / masks and fences; the profile's `safety:` with the
    camera's frame timeout and stream-health overrides; named `<profile>.<camera>` (its taught model is
    stored under that name), the same data_dir and logging, every publisher section (modbus, canopen, web,
    opcua, mqtt) disabled: a camera publishes nothing itself, its cells do. `allow_no_protective` is true:
    a camera may watch only a warning zone of a cell, and the protective-zone rule is checked per cell
    (gateway.layout.check_cells_layout). For a one-camera profile (no `cameras:`): the profile itself.
    KeyError for a camera the profile does not have.
    """
    if not profile.cameras:
        if camera != layout_of(profile).cameras[0].name:
            raise KeyError(f"no camera {camera!r}; cameras: {layout_of(profile).cameras[0].name}")
        return profile
    key = (*_fingerprint(profile), camera)
    cached = _cached(_CAMERA_PROFILES, key)
    if cached is not None:
        return cached
    cam = next((c for c in profile.cameras if c.name == camera), None)
    if cam is None:
        raise KeyError(f"no camera {camera!r}; cameras: {', '.join(c.name for c in profile.cameras)}")
    off = {"enabled": False}
    one = type(profile)(
        name=f"{profile.name}.{cam.name}", description=profile.description, data_dir=profile.data_dir,
        mounting=cam.mounting, source=cam.source, detector=cam.detector, zones=cam.zones,
        zone_sets=cam.zone_sets, masks=cam.masks, allow_no_protective=True, fences=cam.fences,
        safety=cam.safety(profile.safety), modbus=profile.modbus.model_copy(update=off),
        canopen=profile.canopen.model_copy(update=off), web=profile.web.model_copy(update=off),
        opcua=profile.opcua.model_copy(update=off), mqtt=profile.mqtt.model_copy(update=off),
        logging=profile.logging)
    _store(_CAMERA_PROFILES, key, profile, one)
    return one


def cell_safety(profile: Profile, cell: int) -> SafetyConfig:
    """The SafetyConfig of cell `cell`'s state machine: the profile's `safety:` with the cell's restart, clear
    time and the timings it overrides (fault_clear_s, switch_time_s, plc_watchdog_s). For a one-camera
    profile: `profile.safety` itself. IndexError for a cell the profile does not have."""
    if not profile.cells:
        if cell != 0:
            raise IndexError(f"cell {cell}: a one-camera profile has one cell (0)")
        return profile.safety
    return profile.cells[cell].safety(profile.safety)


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
    ready: bool = True  # every camera of the cell has stepped and its healthy ones warmed up: Conditions.ready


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
    # every camera has stepped, and every healthy one has warmed up; a faulted camera's zones are unknown (or
    # decided by a redundant partner) anyway, so its warm-up does not hold the cell (when none is healthy,
    # every camera's counts: a cell that never saw a frame is warming up)
    present = [s for s in used if s is not None]
    healthy_cameras = [s for s in present if s.healthy]
    ready = len(present) == len(used) and all(s.ready for s in (healthy_cameras or present))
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
