"""Several synthetic cameras over one floor (issue #15): overlapping views, one scene, truth per camera.

`source.kind: floor` (FloorSource) is one camera of a built-in floor scene (FLOOR_SCENES): each camera of
a multi-camera profile names the scene and which of its cameras it is, e.g.
`source: {kind: floor, floor: {scene: two_camera_walk, camera: left}}`, and renders that camera's view
of the one shared scene, paced at its fps (speed 1) or on virtual time (speed 0), with that camera's
seed and its ground truth per frame. `MultiViewScene` renders every camera of a scene in step (tests).

The floor scene is a `gateway.scenario.Scenario` whose coordinates are metres on the floor (x right,
y down as seen from above; `scene_size` is not used). Each `FloorCamera` looks straight down from
`mounting_height_m` above a floor point and maps the floor to its pixels with the same pinhole scale the
renderer uses for body parts (`scene.pixels_per_metre`): a point at height z appears at
centre + (floor - under the lens) × pixels_per_metre(z). For each camera the floor scene is turned into a
scenario in that camera's pixels (`camera_scenario`) and rendered by the ordinary synthetic camera
(`SyntheticSource`: noise, fixed pattern, FFC), so each camera has its own noise and its own ground truth.

- People are placed at their floor position (z = 0), as the renderer places them in one camera.
- A robot arm moves at `robot_heights_m[i]` above the floor (default ROBOT_HEIGHT_M); seen from two
  cameras it lies over different floor points (parallax), which is how it hides a person from one camera
  and not from the other. Its base, links and radii are given in metres and scaled at that height.
- Equipment, windows, moving objects, conveyors and camera events of the floor scene are not mapped yet
  (a ValueError says so): the multi-camera cell needs people and robots first.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field, model_validator

from gateway.config import PluginConfig
from gateway.frame import Frame
from gateway.scenario import LinkSpec, PersonSpec, RobotSpec, Scenario, Waypoint
from gateway.sources import EndOfStream, ZoneOutline
from gateway.sources.scene import PathTrack, pixels_per_metre
from gateway.sources.synthetic import SyntheticConfig, SyntheticSource

if TYPE_CHECKING:
    from gateway.events import EventLog

ROBOT_HEIGHT_M = 1.9  # a robot arm (and what it carries) above the floor, for the parallax between cameras
NOT_MAPPED = ("equipment", "windows", "objects", "conveyors", "events")


@dataclass(frozen=True, slots=True)
class FloorCamera:
    """A downward-looking camera: the floor point under its lens, its height, field of view and image size."""

    name: str
    centre_m: tuple[float, float]  # floor point under the lens (the image centre)
    mounting_height_m: float = 3.0
    hfov_deg: float = 57.0  # Lepton 3.5
    width: int = 160
    height: int = 120
    zones: tuple[ZoneOutline, ...] = field(default=(), compare=False)  # drawn on its image (for the truth)

    def pixels_per_metre(self, z_m: float = 0.0) -> float:
        """Image scale at height z_m above the floor."""
        return pixels_per_metre(self.width, self.mounting_height_m, z_m, self.hfov_deg)

    def to_pixel(self, x_m: float, y_m: float, z_m: float = 0.0) -> tuple[float, float]:
        """Where a point (x_m, y_m) on the floor, raised z_m above it, appears in the image (pixels)."""
        s = self.pixels_per_metre(z_m)
        return (self.width / 2 + (x_m - self.centre_m[0]) * s, self.height / 2 + (y_m - self.centre_m[1]) * s)

    def to_floor(self, x_px: float, y_px: float) -> tuple[float, float]:
        """The floor point (metres) seen at an image position."""
        s = self.pixels_per_metre(0.0)
        return (self.centre_m[0] + (x_px - self.width / 2) / s, self.centre_m[1] + (y_px - self.height / 2) / s)

    def floor_rect(self) -> tuple[float, float, float, float]:
        """x0, y0, x1, y1 of the floor it sees (metres)."""
        x0, y0 = self.to_floor(0.0, 0.0)
        x1, y1 = self.to_floor(float(self.width), float(self.height))
        return x0, y0, x1, y1

    def rect_px(self, x0_m: float, y0_m: float, x1_m: float, y1_m: float) -> tuple[float, float, float, float]:
        """A floor rectangle in this camera's pixels (clipped to the image): for drawing a zone on it."""
        a, b = self.to_pixel(x0_m, y0_m)
        c, d = self.to_pixel(x1_m, y1_m)
        return (max(0.0, a), max(0.0, b), min(float(self.width), c), min(float(self.height), d))


def camera_scenario(floor: Scenario, camera: FloorCamera, robot_heights_m: Sequence[float] = ()) -> Scenario:
    """The floor scene as `camera` sees it: a scenario in its pixels, for SceneRenderer / SyntheticSource."""
    unmapped = [k for k in NOT_MAPPED if getattr(floor, k)]
    if unmapped:
        raise ValueError(f"multiview: {', '.join(unmapped)} of a floor scene are not mapped to cameras yet")
    people = []
    for p in floor.people:
        path = []
        for w in p.path:
            x, y = camera.to_pixel(w.x, w.y)
            path.append(Waypoint(t=w.t, x=x, y=y, pose=w.pose))
        people.append(PersonSpec(name=p.name, path=path, clothing_c=p.clothing_c, skin_c=p.skin_c,
                                 height_m=p.height_m))
    robots = []
    for i, r in enumerate(floor.robots):
        z = robot_heights_m[i] if i < len(robot_heights_m) else ROBOT_HEIGHT_M
        s = camera.pixels_per_metre(z)
        links = [link.model_copy(update={"length": link.length * s, "width": link.width * s})
                 for link in r.links]
        robots.append(r.model_copy(update={
            "base": camera.to_pixel(r.base[0], r.base[1], z), "base_radius": r.base_radius * s,
            "wrist_radius": r.wrist_radius * s, "links": [LinkSpec.model_validate(k.model_dump()) for k in links]}))
    return floor.model_copy(update={"name": f"{floor.name}@{camera.name}", "scene_size": (camera.width,
                                    camera.height), "people": people, "robots": robots,
                                    "mounting_height_m": camera.mounting_height_m})


def camera_seed(seed: int, index: int) -> int:
    """The seed of the scene's camera number `index` (its own noise and fixed pattern)."""
    return seed + 1000 * index


def camera_source(floor: Scenario, camera: FloorCamera, index: int, *, fps: float = 8.7, seed: int = 1,
                  speed: float = 0.0, loop: bool = False,
                  noise_k: float = SyntheticConfig.model_fields["noise_k"].default, ffc_interval_s: float = 0.0,
                  robot_heights_m: Sequence[float] = (), zones: Sequence[ZoneOutline] | None = None,
                  epoch: float | None = None) -> SyntheticSource:
    """The synthetic camera that renders `camera`'s view of `floor` (camera number `index` of the scene:
    seed `camera_seed(seed, index)`); truth per zone of `zones` (default: the camera's own); `epoch`: the
    virtual time of its first frame (SyntheticSource)."""
    config = SyntheticConfig(width=camera.width, height=camera.height, fps=fps, seed=camera_seed(seed, index),
                             mounting_height_m=camera.mounting_height_m, hfov_deg=camera.hfov_deg,
                             speed=speed, loop=loop, noise_k=noise_k, ffc_interval_s=ffc_interval_s)
    return SyntheticSource(config, zones=camera.zones if zones is None else zones,
                           scenario=camera_scenario(floor, camera, robot_heights_m), epoch=epoch)


@dataclass(frozen=True, slots=True)
class MultiFrame:
    """One step of every camera: scene time and one Frame (with its own `truth`) per camera name.

    Each camera's `Frame.t` runs on that camera's own virtual clock (as separate cameras would); `t`, the
    scenario time, is what the frames of one step share.
    """

    t: float  # scenario time, seconds
    frames: dict[str, Frame]
    floor_people: tuple[tuple[float, float], ...] = ()  # where the scene's people stand (metres), seen or not


class MultiViewScene:
    """Synthetic cameras over one floor scene, read in step (virtual time: as fast as rendered)."""

    def __init__(self, floor: Scenario, cameras: Sequence[FloorCamera], *, fps: float = 8.7, seed: int = 1,
                 noise_k: float = SyntheticConfig.model_fields["noise_k"].default,
                 robot_heights_m: Sequence[float] = ()) -> None:
        names = [c.name for c in cameras]
        if not names or len(set(names)) != len(names):
            raise ValueError(f"multiview: give at least one camera, each named once; got {names}")
        self.floor = floor
        self.cameras = tuple(cameras)
        self.fps = fps
        self.robot_heights_m = tuple(robot_heights_m)
        self.sources: dict[str, SyntheticSource] = {}
        for i, cam in enumerate(self.cameras):
            self.sources[cam.name] = camera_source(floor, cam, i, fps=fps, seed=seed, noise_k=noise_k,
                                                   robot_heights_m=robot_heights_m)
        self._floor_tracks = [PathTrack(p.path, 1.0, 1.0, open_ended=True) for p in floor.people]

    def floor_people(self, t: float) -> tuple[tuple[float, float], ...]:
        """Where the floor scene's people stand at time t (metres), whether a camera sees them or not."""
        out = []
        for track in self._floor_tracks:
            p = track.at(t)
            if p is not None:
                out.append((p.x, p.y))
        return tuple(out)

    def frames(self) -> Iterator[MultiFrame]:
        """Every step of the scene, one frame per camera, until the scene ends (one pass per scene object)."""
        for source in self.sources.values():
            source.open()
        try:
            step = 0
            while True:
                frames: dict[str, Frame] = {}
                for name, source in self.sources.items():
                    try:
                        frame = source.read(1.0)
                    except EndOfStream:
                        return
                    if frame is None:  # a stall: not scripted in a floor scene
                        raise RuntimeError(f"multiview: camera {name!r} delivered no frame")
                    frames[name] = frame
                t = round(step / self.fps, 6)
                yield MultiFrame(t=t, frames=frames, floor_people=self.floor_people(t))
                step += 1
        finally:
            for source in self.sources.values():
                source.close()


# --- the built-in two-camera scene ----------------------------------------------------------------

LEFT = FloorCamera("left", (1.5, 1.2))
RIGHT = FloorCamera("right", (3.0, 1.2))
HIDE_AT_M = (2.7, 1.2)  # where the person stands while the robot's panel hides them from the left camera
HIDDEN_S = (10.0, 16.0)  # ... and when


def two_camera_walk(duration_s: float = 22.0) -> Scenario:
    """Two cameras 1.5 m apart, 3 m up (views overlap by about 1.8 m of floor); a person walks in from the
    left, through the left view into the overlap, stands at HIDE_AT_M during HIDDEN_S while a robot holds a
    panel at ROBOT_HEIGHT_M over them as the left camera sees it (the right camera sees that panel outside
    its view, by parallax), then walks on through the right view and out.

    The robot is parked (no swing) and at room temperature (a panel at ambient; motors off), so an untaught
    presence detector learns it as background at start-up: the test is about the views, not the arm.
    """
    x_left = LEFT.floor_rect()[0] - 0.6
    x_right = RIGHT.floor_rect()[2] + 0.6
    y = HIDE_AT_M[1]
    # the panel's centre at ROBOT_HEIGHT_M lies on the left camera's line of sight to the hiding place
    k = (LEFT.mounting_height_m - ROBOT_HEIGHT_M) / LEFT.mounting_height_m
    panel_x = LEFT.centre_m[0] + (HIDE_AT_M[0] - LEFT.centre_m[0]) * k
    panel_y = LEFT.centre_m[1] + (HIDE_AT_M[1] - LEFT.centre_m[1]) * k
    half = 0.22  # the panel: a bar 0.44 m long (plus its 0.3 m rounded ends) and 0.6 m wide, along y
    robot = RobotSpec(name="cobot", base=(panel_x, panel_y - half), base_radius=0.0, wrist_radius=0.0,
                      base_delta_k=0.0, wrist_delta_k=0.0,
                      links=[LinkSpec(length=2 * half, width=0.6, angle_deg=90.0, swing_deg=0.0, delta_k=0.0)])
    walk_in = 5.0 + (HIDE_AT_M[0] - x_left) / 1.0  # 1 m/s from t = 5 s
    walk_out = HIDDEN_S[1] + (x_right - HIDE_AT_M[0]) / 1.0
    if not walk_in < HIDDEN_S[0] or walk_out > duration_s:
        raise ValueError("two_camera_walk: the walk does not fit the times")
    person = PersonSpec(name="operator", path=[
        Waypoint(t=5.0, x=x_left, y=y), Waypoint(t=walk_in, x=HIDE_AT_M[0], y=y),
        Waypoint(t=HIDDEN_S[1], x=HIDE_AT_M[0], y=y), Waypoint(t=walk_out, x=x_right, y=y)])
    return Scenario(name="two-camera-walk", description="a person walks from one camera's view into the other's",
                    duration_s=duration_s, people=[person], robots=[robot])



# --- floor scenes as a source kind -----------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class FloorScene:
    """A floor scene and the cameras over it (profile order of the scene), as `source.kind: floor` names it."""

    floor: Scenario
    cameras: tuple[FloorCamera, ...]
    robot_heights_m: tuple[float, ...] = ()

    def camera(self, name: str) -> tuple[int, FloorCamera]:
        """(index, camera) of the scene's camera `name` (ValueError naming the allowed ones)."""
        for i, cam in enumerate(self.cameras):
            if cam.name == name:
                return i, cam
        raise ValueError(f"{name!r} is not a camera of scene {self.floor.name!r}; allowed: "
                         f"{', '.join(c.name for c in self.cameras)}")


# scene name -> its builder; adding a floor scene is one function and one entry here
FLOOR_SCENES: dict[str, Callable[[], FloorScene]] = {
    "two_camera_walk": lambda: FloorScene(two_camera_walk(), (LEFT, RIGHT)),
}
FloorSceneName = Literal["two_camera_walk"]  # = the keys of FLOOR_SCENES (tests/sources/test_floor_source.py)


def floor_scene(name: str) -> FloorScene:
    """The built-in floor scene `name` (ValueError listing the allowed ones)."""
    try:
        build = FLOOR_SCENES[name]
    except KeyError:
        raise ValueError(f"floor scene {name!r} is unknown; allowed: {', '.join(FLOOR_SCENES)}") from None
    return build()


class FloorConfig(PluginConfig):
    """One camera of a synthetic floor scene watched by several cameras (issue #15)."""

    omit_at_default: ClassVar[bool] = True  # added after the profiles' CRCs were published

    scene: FloorSceneName = "two_camera_walk"  # a built-in floor scene
    camera: str = ""  # which of the scene's cameras this one is (two_camera_walk: left, right)
    fps: float = Field(8.7, gt=0, le=1000)
    seed: int = 1  # the scene's seed; camera number i of the scene renders with seed + 1000 i
    speed: float = Field(1.0, ge=0, le=1000)  # 1 = real time, 0 = as fast as possible (virtual time)
    loop: bool = True
    noise_k: float = Field(SyntheticConfig.model_fields["noise_k"].default, ge=0, le=5)
    ffc_interval_s: float = Field(180.0, ge=0, le=3600)  # automatic FFC period; 0 = none

    @model_validator(mode="after")
    def _camera_of_the_scene(self) -> FloorConfig:
        if self.camera:
            try:
                floor_scene(self.scene).camera(self.camera)
            except ValueError as err:
                raise ValueError(f"camera: {err}") from None
        return self

    def check_selected(self) -> None:
        if not self.camera:
            names = ", ".join(c.name for c in floor_scene(self.scene).cameras)
            raise ValueError(f"camera: needed when source.kind is floor (scene {self.scene}: one of {names})")


VIRTUAL_EPOCH_S = 1000.0  # virtual time (speed 0) of every floor camera's first frame: the cameras are in step


class FloorSource:
    """`source.kind: floor`: one camera's view of a floor scene, rendered by the synthetic camera.

    Frame times, pacing, looping, FFC and end of stream are the synthetic source's (speed 0: virtual time,
    frames as fast as read, the first at VIRTUAL_EPOCH_S for every camera, so the frames of one step of the
    scene have one time; loop false: EndOfStream at the scene's end). Two FloorSources of the same scene
    and seed, one per camera, give exactly MultiViewScene's frames of those cameras (with ffc_interval_s 0).
    """

    kind = "floor"
    config_model: ClassVar[type[PluginConfig] | None] = FloorConfig

    def __init__(self, config: FloorConfig, zones: Sequence[ZoneOutline] | None = None) -> None:
        self.config = config
        scene = floor_scene(config.scene)
        index, camera = scene.camera(config.camera)
        self.camera = camera
        self.camera_index = index
        self.camera_source = camera_source(scene.floor, camera, index, fps=config.fps, seed=config.seed,
                                           speed=config.speed, loop=config.loop, noise_k=config.noise_k,
                                           ffc_interval_s=config.ffc_interval_s,
                                           robot_heights_m=scene.robot_heights_m, zones=zones,
                                           epoch=VIRTUAL_EPOCH_S)
        self.fps = config.fps
        self.realtime = config.speed > 0
        self.scenario = self.camera_source.scenario  # the scene as this camera sees it (in its pixels)

    @classmethod
    def from_config(cls, config: FloorConfig, *, zones: Sequence[ZoneOutline] = (),
                    events: EventLog | None = None) -> FloorSource:
        return cls(config, zones=zones)

    @classmethod
    def frame_shape(cls, config: FloorConfig) -> tuple[int, int] | None:
        if not config.camera:
            return None
        _, camera = floor_scene(config.scene).camera(config.camera)
        return camera.height, camera.width

    def open(self) -> None:
        self.camera_source.open()

    def read(self, timeout: float) -> Frame | None:
        return self.camera_source.read(timeout)

    def close(self) -> None:
        self.camera_source.close()

    def request_ffc(self) -> bool:
        return self.camera_source.request_ffc()
