"""Scenarios: what happens in front of the synthetic camera, as a validated YAML script.

A scenario scripts people (waypoints with times and poses), warm equipment, a warming window, moving
non-human warm objects, and camera events (FFC, stalls, frozen/invalid frames, disconnects). The format
is documented in docs/synthetic.md; built-in scenarios live in gateway/scenarios/NAME.yaml.
Coordinates are pixels of `scene_size` (default 160×120) and are scaled to the configured frame size.
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from gateway.config import ProfileError, key_path

Pose = Literal["stand", "sit"]
EventKind = Literal["stall", "frozen", "resolution", "nan", "saturated", "disconnect", "ffc", "camera_move"]

# 65535 centikelvin, the ceiling of a 16-bit TLinear pixel, in °C
TLINEAR_CEILING_C = 655.35 - 273.15


class ScenarioError(ProfileError):
    """A scenario that cannot be used; the message names the file, the key path and what is allowed.

    A ProfileError (so a ValueError): the CLI turns it into exit status 2, like any bad configuration.
    """


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Waypoint(_Spec):
    """Where something is at time `t` (seconds from the scenario start); positions are interpolated."""

    t: float = Field(ge=0)
    x: float
    y: float
    pose: Pose | None = None  # from this waypoint on; None keeps the previous pose (first: stand)


def _sorted_path(path: list[Waypoint]) -> list[Waypoint]:
    for i in range(1, len(path)):
        if path[i].t < path[i - 1].t:
            raise ValueError(f"[{i}].t: waypoint times must not decrease ({path[i].t} < {path[i - 1].t})")
    return path


class PersonSpec(_Spec):
    """A person: in view from the first waypoint's time to the last one's, walking between waypoints."""

    name: str = ""
    path: list[Waypoint] = Field(min_length=1)
    clothing_c: float = Field(29.0, ge=15, le=40)  # clothing surface (shoulders, arms)
    skin_c: float = Field(33.5, ge=25, le=40)  # head
    height_m: float = Field(1.75, ge=1.0, le=2.2)

    @field_validator("path")
    @classmethod
    def _path_order(cls, v: list[Waypoint]) -> list[Waypoint]:
        return _sorted_path(v)


class MovingObjectSpec(_Spec):
    """A warm thing that is not a person (a cat, a dog, a hot tool on a trolley): never in the truth."""

    name: str = ""
    path: list[Waypoint] = Field(min_length=1)
    size: tuple[float, float] = (14.0, 7.0)  # length, width in scene pixels
    temp_c: float = Field(31.0, ge=-20, le=300)

    @field_validator("path")
    @classmethod
    def _path_order(cls, v: list[Waypoint]) -> list[Waypoint]:
        return _sorted_path(v)


class EquipmentSpec(_Spec):
    """Static warm (or cold) equipment: a machine, a monitor, a mug; switched on and off at times."""

    name: str = ""
    kind: Literal["machine", "monitor", "object"] = "machine"
    rect: tuple[float, float, float, float]  # x0, y0, x1, y1 in scene pixels
    shape: Literal["rect", "ellipse"] = "rect"
    temp_c: float = Field(ge=-20, le=300)
    on_s: float = Field(0.0, ge=0)  # switched on at this time
    off_s: float | None = Field(None, ge=0)  # switched off at this time (None = stays on)
    warmup_s: float = Field(0.0, ge=0)  # time constant of warming and cooling; 0 = at once

    @model_validator(mode="after")
    def _check(self) -> EquipmentSpec:
        x0, y0, x1, y1 = self.rect
        if x1 <= x0 or y1 <= y0:
            raise ValueError("rect: needs x0 < x1 and y0 < y1")
        if self.off_s is not None and self.off_s <= self.on_s:
            raise ValueError("off_s: must be after on_s")
        return self


class WindowSpec(_Spec):
    """Sunlight through a window warming a patch of the scene by `delta_k`, ramped linearly."""

    rect: tuple[float, float, float, float]
    delta_k: float = Field(3.0, ge=-20, le=40)
    start_s: float = Field(0.0, ge=0)
    ramp_s: float = Field(60.0, ge=0)
    softness_px: float = Field(6.0, ge=0)  # width of the soft edge, scene pixels

    @model_validator(mode="after")
    def _check(self) -> WindowSpec:
        x0, y0, x1, y1 = self.rect
        if x1 <= x0 or y1 <= y0:
            raise ValueError("rect: needs x0 < x1 and y0 < y1")
        return self


class LinkSpec(_Spec):
    """One robot link: a warm bar from its joint (the base or the previous link's end), swinging about it."""

    length: float = Field(gt=0)  # scene pixels, joint to the next joint
    width: float = Field(6.0, gt=0)  # scene pixels
    angle_deg: float = 0.0  # centre of the swing, image coordinates (0 = +x, 90 = +y), relative to the parent
    swing_deg: float = Field(0.0, ge=0, le=180)  # amplitude of the swing about angle_deg
    phase_deg: float = 0.0  # of this link's swing in the robot's cycle
    delta_k: float = Field(6.0, ge=-20, le=60)  # surface above ambient (motor and gearbox heat)


class RobotSpec(_Spec):
    """A robot arm seen from above: a warm base, links that swing periodically, a warm wrist motor at the tip.

    The arm is drawn over the people (it is between them and the camera), so it can hide part of a person;
    the ground truth counts only the body pixels it leaves visible.
    """

    name: str = ""
    base: tuple[float, float]  # x, y of the first joint, scene pixels
    base_radius: float = Field(7.0, ge=0)
    base_delta_k: float = Field(3.0, ge=-20, le=60)
    links: list[LinkSpec] = Field(min_length=1, max_length=4)
    wrist_radius: float = Field(4.0, ge=0)
    wrist_delta_k: float = Field(12.0, ge=-20, le=80)
    period_s: float = Field(6.0, gt=0)  # one cycle of the robot program
    motion: Literal["sine", "dwell"] = "sine"  # dwell: moves in 40 % of each half-cycle, holds the rest
    on_s: float = Field(0.0, ge=0)  # starts moving at this time (before: parked at the start of its cycle)
    jitter_s: float = Field(0.0, ge=0, le=2)  # cycle-to-cycle timing jitter (a real program is not exact)


class ConveyorSpec(_Spec):
    """A belt along x or y with parts on it at a fixed spacing (hot workpieces, cold castings)."""

    name: str = ""
    rect: tuple[float, float, float, float]  # the belt, scene pixels
    belt_delta_k: float = Field(0.5, ge=-20, le=40)
    direction: Literal["+x", "-x", "+y", "-y"] = "+x"
    speed_px_s: float = Field(8.0, gt=0)
    spacing: float = Field(30.0, gt=0)  # scene pixels between part centres
    part_size: tuple[float, float] = (8.0, 8.0)  # along, across the belt
    part_delta_k: float = Field(45.0, ge=-40, le=300)

    @model_validator(mode="after")
    def _check(self) -> ConveyorSpec:
        x0, y0, x1, y1 = self.rect
        if x1 <= x0 or y1 <= y0:
            raise ValueError("rect: needs x0 < x1 and y0 < y1")
        return self


class DriftSpec(_Spec):
    """Slow ambient drift: a sine of this amplitude and period (camera time, continues across loops)."""

    amplitude_k: float = Field(0.3, ge=0, le=20)
    period_s: float = Field(900.0, gt=0)


class EventSpec(_Spec):
    """A scripted camera event at time `t`; what each kind does is in docs/synthetic.md."""

    t: float = Field(ge=0)
    kind: EventKind
    duration_s: float | None = Field(None, gt=0)  # stall, frozen, disconnect, ffc (freeze time)
    frames: int = Field(1, ge=1)  # resolution, nan, saturated
    shape: tuple[int, int] | None = None  # resolution: (height, width); default 60×80
    fraction: float = Field(1.0, gt=0, le=1)  # nan, saturated: share of the pixels hit
    value_c: float = TLINEAR_CEILING_C  # saturated pixel value
    dx: float = 0.0  # camera_move: the image moves by this many scene pixels from t on
    dy: float = 0.0

    @model_validator(mode="after")
    def _check(self) -> EventSpec:
        if self.shape is not None and min(self.shape) < 1:
            raise ValueError("shape: (height, width) must be positive")
        return self

    def seconds(self) -> float:
        """How long the event lasts in seconds (the default when not given)."""
        if self.duration_s is not None:
            return self.duration_s
        return {"stall": 2.0, "frozen": 2.0, "disconnect": 1.0}.get(self.kind, 0.0)


class Scenario(_Spec):
    """A whole scripted scene: environment, equipment, people, objects and camera events."""

    name: str = "unnamed"
    description: str = ""
    duration_s: float = Field(gt=0, le=24 * 3600)
    scene_size: tuple[int, int] = (160, 120)  # width, height that the coordinates below refer to
    ambient_c: float = Field(22.0, ge=-20, le=60)
    mounting_height_m: float | None = Field(None, gt=0.5, le=20)  # overrides source.synthetic's (high mounts)
    drift: DriftSpec = Field(default_factory=DriftSpec)
    windows: list[WindowSpec] = Field(default_factory=list)
    equipment: list[EquipmentSpec] = Field(default_factory=list)
    people: list[PersonSpec] = Field(default_factory=list)
    objects: list[MovingObjectSpec] = Field(default_factory=list)
    robots: list[RobotSpec] = Field(default_factory=list)
    conveyors: list[ConveyorSpec] = Field(default_factory=list)
    events: list[EventSpec] = Field(default_factory=list)
    ffc_interval_s: float | None = Field(None, ge=0)  # overrides source.synthetic.ffc_interval_s

    @field_validator("scene_size")
    @classmethod
    def _positive(cls, v: tuple[int, int]) -> tuple[int, int]:
        if min(v) < 1:
            raise ValueError("width and height must be positive")
        return v


MAX_SCENARIO_BYTES = 1024 * 1024  # a scenario is a few kB; anything larger is not one
MAX_ERRORS_SHOWN = 3
_KEY_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,31}")


def _safe_key(part: object) -> str | int:
    """A key path element as shown in errors: list indices and short identifiers; anything else hidden.

    Error messages must never echo a file's contents (a path pointed at /etc/shadow would print it), so
    keys that do not look like scenario keys, and input values, are not shown.
    """
    if isinstance(part, int):
        return part
    text = str(part)
    return text if _KEY_RE.fullmatch(text) else "<key>"


def _format(err: ValidationError) -> str:
    parts = []
    errors = err.errors()
    for e in errors[:MAX_ERRORS_SHOWN]:
        path = key_path(tuple(_safe_key(p) for p in e["loc"]))
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown key (see the scenario format in docs/synthetic.md)"
        elif e["type"].endswith("_parsing") or e["type"].endswith("_type"):
            msg = msg.split(",")[0]  # "Input should be a valid number" without the echoed input
        if msg.startswith("[") and "]" in msg:  # a list validator named the index
            idx, _, msg = msg.partition(": ")
            path += idx
        parts.append(f"{path}: {msg}" if path else msg)
    if len(errors) > MAX_ERRORS_SHOWN:
        parts.append(f"and {len(errors) - MAX_ERRORS_SHOWN} more problems")
    return "; ".join(parts)


def scenario_from_dict(data: object, source: str = "<scenario>") -> Scenario:
    """Validate raw scenario data; raises ScenarioError naming the key."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a mapping (name:, duration_s:, people:, ...)")
    if data and not any(isinstance(k, str) and k in Scenario.model_fields for k in data):
        raise ScenarioError(f"{source}: not a scenario file (none of its keys is a scenario key; "
                            "see the scenario format in docs/synthetic.md)")
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(f"{source}: {_format(err)}") from None


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in gateway/scenarios/."""
    folder = resources.files("gateway") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def scenario_path(name_or_path: str) -> Path:
    """The file behind a built-in scenario name or a path to a scenario YAML file."""
    p = Path(name_or_path)
    if p.suffix.lower() in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ScenarioError(f"{p}: no such scenario file")
        return p
    builtin = Path(str(resources.files("gateway") / "scenarios" / f"{name_or_path}.yaml"))
    if not builtin.is_file():
        raise ScenarioError(f"scenario {name_or_path!r}: not a built-in scenario "
                            f"({', '.join(builtin_scenarios())}) and not a YAML file")
    return builtin


def load_scenario(name_or_path: str) -> Scenario:
    """Load a built-in scenario by name, or a scenario YAML file by path."""
    p = scenario_path(name_or_path)
    try:
        if p.stat().st_size > MAX_SCENARIO_BYTES:
            raise ScenarioError(f"{p}: too large for a scenario file (more than {MAX_SCENARIO_BYTES} bytes)")
        data = yaml.load(p.read_text(encoding="utf-8"), Loader=_NoAliasLoader)  # noqa: S506 - safe loader
    except OSError as err:
        raise ScenarioError(f"{p}: cannot read: {err.strerror}") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{p}: not a text (UTF-8) file") from None
    except _AliasError as err:
        raise ScenarioError(f"{p}: {err} (line {err.line})") from None
    except yaml.YAMLError as err:
        # the position only: YAML's own message may quote the file
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenarioError(f"{p}: not valid YAML{where}") from None
    return scenario_from_dict(data, str(p))


class _AliasError(yaml.YAMLError):
    def __init__(self, line: int) -> None:
        super().__init__("YAML anchors and aliases are not allowed in a scenario")
        self.line = line


class _NoAliasLoader(yaml.SafeLoader):
    """yaml.SafeLoader without anchors and aliases: a scenario never needs them, and they can expand a
    small file into gigabytes ("billion laughs")."""

    def compose_node(self, parent, index):  # noqa: ANN001, ANN201 - PyYAML's signature
        if self.check_event(yaml.AliasEvent):
            raise _AliasError(self.peek_event().start_mark.line + 1)
        return super().compose_node(parent, index)
