"""Several synthetic cameras over one floor (issue #15): overlapping views, one scene, truth per camera.

NOT WIRED INTO THE GATEWAY YET (docs/cells.md): no `source.kind` selects it; tests and the coming
multi-camera runtime build it directly.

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

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

from gateway.frame import Frame
from gateway.scenario import LinkSpec, PersonSpec, RobotSpec, Scenario, Waypoint
from gateway.sources import EndOfStream, ZoneOutline
from gateway.sources.scene import PathTrack, pixels_per_metre
from gateway.sources.synthetic import SyntheticConfig, SyntheticSource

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
            config = SyntheticConfig(width=cam.width, height=cam.height, fps=fps, seed=seed + 1000 * i,
                                     mounting_height_m=cam.mounting_height_m, hfov_deg=cam.hfov_deg,
                                     speed=0, loop=False, noise_k=noise_k, ffc_interval_s=0)
            self.sources[cam.name] = SyntheticSource(config, zones=cam.zones,
                                                     scenario=camera_scenario(floor, cam, robot_heights_m))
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

