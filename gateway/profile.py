"""Profile: the YAML file that configures a deployment, as a typed and validated schema.

Every key is declared here with its default; unknown keys are errors. `load_profile` returns a `Profile`
or raises `ProfileError` whose message names the dotted key path and what is allowed, e.g.
`zones[1].polygon: needs at least 3 points`. The CLI turns that into exit status 2 before any port opens.
"""

from __future__ import annotations

import importlib.util
import ipaddress
import json
import re
import zlib
from collections.abc import Mapping, Sequence
from copy import copy
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import yaml
from pydantic import Field, ValidationError, create_model, field_validator, model_validator

from gateway.config import (
    MAX_POLYGON_POINTS,
    MAX_ZONES,
    Coordinate,
    PluginConfig,
    PluginSections,
    Point,
    Port,
    ProfileError,
    Section,
    check_polygons,
    key_path,
    plugin_sections,
)
from gateway.detection import DETECTORS, detector_class
from gateway.plugins import PluginError
from gateway.sources import SOURCES, source_class

# Section, ProfileError, key_path, MAX_ZONES, Port, Point, ... live in gateway.config (the bottom layer, where
# the plugins take them from); they are imported here, so `from gateway.profile import ...` keeps working.


# --- source and detector: assembled from the registries ------------------------------------------------
# Each plugin owns its section (e.g. gateway.detection.presence:PresenceConfig, as the class's
# `config_model`); the profile has `kind` (the registry's names; the first is the default) and one
# sub-section per plugin, named by its kind. Adding a plugin is one module and one registry entry.

SOURCE_DOC = "Which frame source feeds the detector (`kind`) and the settings of each kind."
DETECTOR_DOC = "Which detector runs (`kind`) and the settings of each."


def _same_name(declared: str, kind: str, what: str) -> None:
    if declared != kind:
        raise PluginError(f"{what} {kind!r}: the registered class calls itself {declared!r}")


def source_sections() -> type[PluginSections]:
    """The `source` section for the sources registered now (gateway.sources.SOURCES)."""
    models: dict[str, type[PluginConfig] | None] = {}
    for kind in SOURCES:
        cls = source_class(kind)
        _same_name(cls.kind, kind, "source")
        models[kind] = cls.config_model
    return plugin_sections("SourceConfig", SOURCE_DOC, models, __name__)


def detector_sections() -> type[PluginSections]:
    """The `detector` section for the detectors registered now (gateway.detection.DETECTORS)."""
    codes = [e.code for e in DETECTORS.values()]
    if 0 in codes or len(set(codes)) != len(codes):
        raise PluginError(f"detector codes must be unique and not 0 (0 = unknown); got {codes}")
    models: dict[str, type[PluginConfig] | None] = {}
    for kind in DETECTORS:
        cls = detector_class(kind)
        _same_name(cls.name, kind, "detector")
        models[kind] = cls.config_model
    return plugin_sections("DetectorConfig", DETECTOR_DOC, models, __name__)


if TYPE_CHECKING:  # a type checker cannot see the plugins' sub-sections: typed code uses .section(Model)
    SourceConfig = PluginSections
    DetectorConfig = PluginSections
else:
    SourceConfig = source_sections()
    DetectorConfig = detector_sections()


# --- zones --------------------------------------------------------------------------------------------

class ZoneConfig(Section):
    """One zone of the image: a polygon (or rectangle) with a role."""

    name: str = Field(min_length=1, max_length=32)
    role: Literal["protective", "warning", "monitor"]
    polygon: list[Point] | None = Field(None, max_length=MAX_POLYGON_POINTS)
    rect: tuple[Coordinate, Coordinate, Coordinate, Coordinate] | None = None  # x0, y0, x1, y1
    normalized: bool = False  # coordinates in 0..1 of the frame width/height
    min_blob_px: int | None = Field(None, ge=1)  # pixels of one blob inside the zone to count as occupied

    @field_validator("polygon")
    @classmethod
    def _polygon_points(cls, v: list[Point] | None) -> list[Point] | None:
        if v is not None and len(v) < 3:
            raise ValueError("needs at least 3 points")
        return v

    @model_validator(mode="after")
    def _one_shape(self) -> ZoneConfig:
        if (self.polygon is None) == (self.rect is None):
            raise ValueError("give exactly one of polygon or rect")
        if self.rect is not None:
            x0, y0, x1, y1 = self.rect
            if x1 <= x0 or y1 <= y0:
                raise ValueError("rect: needs x0 < x1 and y0 < y1")
        if self.normalized:
            for x, y in self.points():
                if not (0 <= x <= 1 and 0 <= y <= 1):
                    raise ValueError("normalized coordinates must lie in 0..1")
        return self

    def points(self) -> list[Point]:
        """The zone outline as polygon points, in the coordinates given."""
        if self.polygon is not None:
            return [tuple(p) for p in self.polygon]  # type: ignore[misc]
        x0, y0, x1, y1 = self.rect  # type: ignore[misc]
        return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


QUADRANT_NAMES = ("q0", "q1", "q2", "q3")  # preset quadrants: row-major, all protective (gateway.zones places them)


class ZoneSetConfig(Section):
    """A named layout of zones, selectable at run time (Modbus holding register 1, CANopen RPDO1)."""

    name: str = Field(min_length=1, max_length=32)
    zones: list[ZoneConfig] = Field(default_factory=list, max_length=MAX_ZONES)
    preset: Literal["quadrants"] | None = None  # the paper's four quadrants as protective zones
    # pixel polygons the detector ignores while this set is active (besides detector.presence.mask)
    masks: list[list[Point]] = Field(default_factory=list, max_length=32)

    @field_validator("masks")
    @classmethod
    def _mask_points(cls, v: list[list[Point]]) -> list[list[Point]]:
        return check_polygons(v)

    @model_validator(mode="after")
    def _preset_fits(self) -> ZoneSetConfig:
        if self.preset == "quadrants":  # q0..q3 come first, then `zones`
            if len(self.zones) > MAX_ZONES - len(QUADRANT_NAMES):
                raise ValueError(f"zones: at most {MAX_ZONES - len(QUADRANT_NAMES)} zones besides the "
                                 f"{len(QUADRANT_NAMES)} of preset quadrants")
            for i, z in enumerate(self.zones):
                if z.name in QUADRANT_NAMES:
                    raise ValueError(f"zones[{i}].name: {z.name!r} is taken by preset quadrants")
        return self

    def roles(self) -> dict[str, str]:
        """Zone name -> role in index order: a preset's zones first (all protective), then `zones`."""
        preset = dict.fromkeys(QUADRANT_NAMES, "protective") if self.preset == "quadrants" else {}
        return {**preset, **{z.name: z.role for z in self.zones}}


class FenceConfig(Section):
    """A virtual fence: a line in the image; crossings are counted in each direction."""

    name: str = Field(min_length=1, max_length=32)
    line: tuple[Point, Point]
    normalized: bool = False


# --- safety, fieldbus, web, logging -------------------------------------------------------------------

class SafetyConfig(Section):
    """The state machine: restart interlock, timings, fault handling."""

    # Every timing is bounded (docs/safety.md, "Bounds"): a watchdog that waits a day watches nothing.
    restart: Literal["auto", "manual"] = "manual"
    clear_time_s: float = Field(1.0, ge=0, le=60)
    frame_timeout_s: float = Field(0.5, ge=0.05, le=2.0)
    fault_clear_s: float = Field(1.0, ge=0, le=60)  # a fault condition must be gone this long before it clears
    plc_watchdog_s: float = Field(0.0, ge=0, le=10)  # 0 disables the PLC life-sign watchdog
    switch_time_s: float = Field(1.0, ge=0, le=10)  # zone-set switch: the more restrictive layout applies this long
    ffc_stop: bool = True  # FFC blind time is a STOP (fault FFC_BLIND)
    frozen_frames: int = Field(3, ge=2, le=100)  # this many identical consecutive frames outside FFC = frozen
    min_valid_c: float = Field(-40.0, ge=-273.15, le=1000)
    max_valid_c: float = Field(400.0, ge=-273.15, le=1000)
    tamper_uniform_k: float = Field(0.3, gt=0, le=10)  # scene spread (p99-p1) below this = masked camera
    tamper_shift_k: float = Field(15.0, gt=0, le=200)  # scene median jump beyond this = blinded/covered
    # (height, width); None = the first frame's shape
    expected_shape: tuple[Annotated[int, Field(ge=2, le=4096)], Annotated[int, Field(ge=2, le=4096)]] | None = None
    shutdown_grace_s: float = Field(0.3, ge=0.2, le=5.0)  # the final STOP is served this long before closing

    @model_validator(mode="after")
    def _ordered(self) -> SafetyConfig:
        if self.min_valid_c >= self.max_valid_c:
            raise ValueError(f"min_valid_c: must be below max_valid_c ({self.min_valid_c:g} >= {self.max_valid_c:g})")
        return self


class TlsConfig(Section):
    """Modbus/TCP Security (TLS)."""

    enabled: bool = False
    port: Port = 802
    certfile: str = ""
    keyfile: str = ""
    cafile: str = ""  # when set, clients must present a certificate signed by it

    @model_validator(mode="after")
    def _certificate_when_enabled(self) -> TlsConfig:
        if self.enabled and not self.certfile:
            raise ValueError("certfile: needed when modbus.tls.enabled is true")
        return self


class ModbusConfig(Section):
    """Modbus TCP server: what a PLC polls."""

    enabled: bool = True
    host: str = "127.0.0.1"
    port: Port = 5020
    unit_id: int = Field(1, ge=0, le=247)
    write_allow: list[str] = Field(default_factory=lambda: ["127.0.0.1/32"])
    max_clients: int = Field(16, ge=1, le=1024)
    idle_timeout_s: float = Field(60.0, gt=0)
    tls: TlsConfig = Field(default_factory=TlsConfig)

    @field_validator("write_allow")
    @classmethod
    def _cidrs(cls, v: list[str]) -> list[str]:
        for i, cidr in enumerate(v):
            try:
                ipaddress.ip_network(cidr, strict=False)
            except ValueError:
                raise ValueError(f"[{i}] {cidr!r} is not a CIDR network like 192.168.0.0/24") from None
        return v


class CanopenConfig(Section):
    """CANopen node (CiA 301) on a python-can interface."""

    enabled: bool = False
    interface: str = "virtual"  # socketcan, virtual, remote, ...
    channel: str = "vcan0"
    bitrate: int = Field(250000, ge=10000, le=1000000)
    node_id: int = Field(0x20, ge=1, le=127)
    heartbeat_ms: int = Field(100, ge=0, le=65535)
    consumer_node_id: int | None = Field(None, ge=1, le=127)  # controller whose heartbeat is watched
    consumer_heartbeat_ms: int = Field(0, ge=0, le=65535)  # 0 disables the consumer
    tpdo_event_ms: int = Field(100, ge=0, le=65535)
    tpdo_inhibit_ms: float = Field(10.0, ge=0, le=6553.5)
    rpdo_timeout_ms: int = Field(0, ge=0, le=65535)  # 0x1400 sub 5: no RPDO1 this long = RPDO_TIMEOUT (STOP)
    emcy_inhibit_ms: float = Field(0.0, ge=0, le=6553.5)  # 0x1015, in 100 us on the bus
    serial_number: int | None = Field(None, ge=0, le=0xFFFFFFFF)  # 0x1018 sub 4; None = from /etc/machine-id
    store_parameters: bool = True  # 0x1010/0x1011 and LSS store under data_dir; false = store is refused
    srdo: bool = False  # safety telegram laid out like CiA 304 SRDO (NOT certified); docs/canopen.md

    @model_validator(mode="after")
    def _srdo_node_id(self) -> CanopenConfig:
        if self.srdo and self.node_id > 64:
            raise ValueError("srdo: needs node_id <= 64 (SRDO COB-IDs are 0x100 + ID and 0x140 + ID)")
        return self


class OpcuaUser(Section):
    """One OPC UA user who may call methods: a name and a password hash (never the password itself)."""

    name: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.@-]+$")
    # "scrypt$n$r$p$<salt hex>$<key hex>" or "pbkdf2_sha256$<iterations>$<salt hex>$<key hex>";
    # make one with `python -m gateway.fieldbus.opcua hash-password`
    password_hash: str = Field(min_length=1, max_length=512,
                               pattern=r"^(scrypt\$\d+\$\d+\$\d+|pbkdf2_sha256\$\d+)\$[0-9a-f]{16,128}\$[0-9a-f]{32,256}$")


OpcuaPolicy = Literal["None", "Basic256Sha256", "Aes256Sha256RsaPss"]


class OpcuaConfig(Section):
    """OPC UA server for line controllers, MES and SCADA (information only, never the protective path)."""

    enabled: bool = False
    host: str = "127.0.0.1"
    port: Port = 4840
    # Security policies offered; None (the default) = "None" on a loopback host only, plus Basic256Sha256 and
    # Aes256Sha256RsaPss (SignAndEncrypt). "None" on a host that is not loopback is refused.
    security: list[OpcuaPolicy] | None = Field(None, min_length=1, max_length=3)
    cert_dir: str = ""  # application certificate (made on first start), trusted/ and rejected/; "" = <data_dir>/opcua
    users: list[OpcuaUser] = Field(default_factory=list, max_length=32)  # may call methods
    anonymous: bool = True  # anonymous sessions may browse, read and subscribe (never call methods)
    max_subscriptions: int = Field(32, ge=1, le=1000)  # more: BadTooManySubscriptions

    @model_validator(mode="after")
    def _none_on_loopback(self) -> OpcuaConfig:
        if self.security is not None and "None" in self.security and not _is_loopback(self.host):
            raise ValueError("security: 'None' is allowed only when opcua.host is a loopback address")
        _plant_extra_installed(self.enabled, "asyncua", "the OPC UA server")
        return self


class MqttTlsConfig(Section):
    """TLS to the MQTT broker."""

    enabled: bool = False
    cafile: str = ""  # the broker's CA; "" = the system's CAs
    certfile: str = ""  # client certificate (brokers that require one)
    keyfile: str = ""


class MqttConfig(Section):
    """MQTT fleet reporting: retained state per cell, events (QoS 1, kept on disk), metrics, birth/last will."""

    enabled: bool = False
    host: str = "127.0.0.1"
    port: Port = 1883
    topic_prefix: str = Field("thermal-gateway", min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_./-]+$")
    gateway_id: str = Field("", max_length=64, pattern=r"^[A-Za-z0-9_.-]*$")  # "" = from the device serial
    username: str = Field("", max_length=128)
    password_file: str = ""  # a file holding the password (or $THERMAL_GATEWAY_MQTT_PASSWORD)
    tls: MqttTlsConfig = Field(default_factory=MqttTlsConfig)
    keepalive_s: int = Field(10, ge=2, le=600)
    state_interval_s: float = Field(5.0, ge=0.1, le=3600)  # retained state re-sent at least this often
    metrics_interval_s: float = Field(10.0, ge=1, le=3600)
    outbox_dir: str = ""  # events not yet acknowledged by the broker; "" = <data_dir>/mqtt
    outbox_max_events: int = Field(10000, ge=10, le=1_000_000)  # more: the oldest are dropped (counted)
    reconnect_max_s: float = Field(30.0, ge=0.5, le=600)  # exponential back-off from 0.5 s up to this

    @model_validator(mode="after")
    def _library_installed(self) -> MqttConfig:
        _plant_extra_installed(self.enabled, "paho", "MQTT")
        return self


def _plant_extra_installed(enabled: bool, module: str, what: str) -> None:
    """OPC UA and MQTT are the `plant` extra: enabling one without it is a profile error, not a traceback."""
    if enabled and importlib.util.find_spec(module) is None:
        raise ValueError(f"enabled: {what} needs the plant extra (pip install 'thermal-gateway[plant]'; "
                         "the image: --build-arg EXTRAS=plant)")


class WebConfig(Section):
    """HTTP: health, status, metrics and the commissioning page."""

    enabled: bool = True
    host: str = "127.0.0.1"
    port: Port = 8080
    # The access token (required for writes; for every request when host is not loopback), one of:
    # token_sha256 (hex SHA-256 of the token), token_file (a file holding it), $THERMAL_GATEWAY_TOKEN.
    # `token` in clear still loads (deprecated: it sits in the profile and in `ps` when given by --set).
    token: str = ""
    token_sha256: str = Field("", pattern=r"^([0-9a-fA-F]{64})?$")
    token_file: str = ""
    # Host names (besides the bind address and loopback names) the page may be reached by (DNS rebinding)
    allowed_hosts: list[Annotated[str, Field(min_length=1, max_length=253, pattern=r"^[A-Za-z0-9.:\[\]-]+$")]] = \
        Field(default_factory=list, max_length=32)
    live_max_clients: int = Field(16, ge=1, le=256)  # live-view WebSockets at once; more are refused (503)

    @model_validator(mode="after")
    def _token_off_loopback(self) -> WebConfig:
        import os  # the token may come from the environment (a container secret)

        has_token = self.token or self.token_sha256 or self.token_file or os.environ.get("THERMAL_GATEWAY_TOKEN")
        if self.enabled and not _is_loopback(self.host) and not has_token:
            raise ValueError("token_sha256: needed when web.host is not a loopback address "
                             "(or web.token_file, or $THERMAL_GATEWAY_TOKEN)")
        return self


class LoggingConfig(Section):
    """Console log level and the persisted event log."""

    level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = "INFO"
    event_log: str = "events.jsonl"  # relative to the working directory; "" disables persistence
    max_events: int = Field(10000, ge=100)
    status_interval_s: float = Field(1.0, gt=0, le=3600)


class MountingConfig(Section):
    """Where the camera hangs: gives zones in metres on the floor and the expected size of a person."""

    height_m: float = Field(ge=0.5, le=20)  # lens above the floor
    tilt_deg: float = Field(0.0, ge=0, le=80)  # 0 = looking straight down
    hfov_deg: float = Field(57.0, gt=10, lt=170)  # Lepton 3.5: 57 degrees horizontal
    vfov_deg: float | None = Field(None, gt=5, lt=170)  # None = hfov_deg * H / W

# --- several cameras and cells (docs/cells.md) ---------------------------------------------------------

MAX_CAMERAS = 16
MAX_CELLS = 16
MODBUS_UNIT_IDS = (1, 247)  # Modbus unit ids a cell may answer on (0 and 255 are broadcast / "any")
CANOPEN_NODE_IDS = (1, 127)
FIRST_CANOPEN_NODE_ID = 0x20  # today's canopen.node_id default: cell i defaults to 0x20 + i
NAME_PATTERN = r"^[A-Za-z0-9_.-]+$"  # camera and cell names label /metrics, MQTT topics and recording folders

# The top-level keys a profile with `cameras:` must not give (each camera has its own).
ONE_CAMERA_KEYS = ("source", "detector", "mounting", "zones", "zone_sets", "masks", "fences")
# `safety` keys that a profile with cameras and cells gives per camera or per cell (key -> the list that has it)
MULTI_SAFETY_KEYS = {"frame_timeout_s": "cameras", "restart": "cells", "clear_time_s": "cells"}
# `safety` keys about one image stream: a camera may override each (None = the profile's `safety:`)
STREAM_HEALTH_KEYS = ("ffc_stop", "frozen_frames", "min_valid_c", "max_valid_c", "tamper_uniform_k",
                      "tamper_shift_k", "expected_shape")
# `safety` timings a cell may override (None = the profile's `safety:`)
CELL_TIMING_KEYS = ("fault_clear_s", "switch_time_s", "plc_watchdog_s")


def _like(model: type[Section], name: str) -> Any:
    """The field `name` declared exactly as `model` declares it (its default and bounds stay in one place)."""
    return copy(model.model_fields[name])


def _override(model: type[Section], name: str) -> Any:
    """The field `name` of `model` with its bounds, but optional: None = the value of that section."""
    field = copy(model.model_fields[name])
    field.default = None
    field.default_factory = None
    return field


def _zone_set_list(zones: list[ZoneConfig], zone_sets: list[ZoneSetConfig],
                   masks: list[list[Point]]) -> list[ZoneSetConfig]:
    """Zone sets in index order: set 0 is `zones` (with `masks`), named 'default', then `zone_sets`."""
    sets = []
    if zones or not zone_sets:
        sets.append(ZoneSetConfig(name="default", zones=zones, masks=masks))
    sets.extend(zone_sets)
    return sets


def _check_zone_keys(zones: list[ZoneConfig], zone_sets: list[ZoneSetConfig], masks: list[list[Point]],
                     fences: list[FenceConfig]) -> None:
    """The rules of `zones`, `zone_sets`, `masks` and `fences` together (a profile's or a camera's)."""
    if masks and not zones and zone_sets:
        raise ValueError("masks: the top-level masks belong to the top-level zones (set 0), and there are "
                         "none; give them as zone_sets[0].masks")
    _check_unique([z.name for z in zones], "zones")
    _check_unique([s.name for s in zone_sets], "zone_sets")
    _check_unique([f.name for f in fences], "fences")
    for i, s in enumerate(zone_sets):
        _check_unique([z.name for z in s.zones], f"zone_sets[{i}].zones")


class CameraConfig(Section):
    """One camera: its source, detector, the zones drawn on its image, its frame timeout and stream checks."""

    name: str = Field(min_length=1, max_length=32, pattern=NAME_PATTERN)
    source: SourceConfig = Field(default_factory=SourceConfig)
    detector: DetectorConfig = Field(default_factory=DetectorConfig)
    mounting: MountingConfig | None = None
    # the zones on this camera's image, as a one-camera profile gives them: `zones` (with `masks`) is its set 0,
    # `zone_sets` follow; a cell zone names a camera's zone set by name or by index
    zones: list[ZoneConfig] = Field(default_factory=list, max_length=MAX_ZONES)
    zone_sets: list[ZoneSetConfig] = Field(default_factory=list, max_length=16)
    masks: list[list[Point]] = Field(default_factory=list, max_length=32)  # blanked while its set 0 is active
    fences: list[FenceConfig] = Field(default_factory=list, max_length=16)
    frame_timeout_s: float = _like(SafetyConfig, "frame_timeout_s")
    # stream health of this camera (gateway.stream_health); None = the profile's `safety:` value
    ffc_stop: bool | None = None
    frozen_frames: int | None = _override(SafetyConfig, "frozen_frames")
    min_valid_c: float | None = _override(SafetyConfig, "min_valid_c")
    max_valid_c: float | None = _override(SafetyConfig, "max_valid_c")
    tamper_uniform_k: float | None = _override(SafetyConfig, "tamper_uniform_k")
    tamper_shift_k: float | None = _override(SafetyConfig, "tamper_shift_k")
    expected_shape: tuple[Annotated[int, Field(ge=2, le=4096)], Annotated[int, Field(ge=2, le=4096)]] | None = None

    @field_validator("masks")
    @classmethod
    def _mask_points(cls, v: list[list[Point]]) -> list[list[Point]]:
        return check_polygons(v)

    @model_validator(mode="after")
    def _zones(self) -> CameraConfig:
        if not self.zones and not self.zone_sets:
            raise ValueError("zones: a camera needs zones (or zone_sets): what it watches for its cells")
        _check_zone_keys(self.zones, self.zone_sets, self.masks, self.fences)
        return self

    def zone_set_list(self) -> list[ZoneSetConfig]:
        """Its zone sets in index order: set 0 is `zones` (when given), then `zone_sets` (Profile's rule)."""
        return _zone_set_list(self.zones, self.zone_sets, self.masks)

    def zone_names(self, set_index: int) -> tuple[str, ...]:
        """The zone names of one of its sets in index order (a preset's zones included)."""
        return tuple(self.zone_set_list()[set_index].roles())

    def zone_roles(self, set_index: int) -> dict[str, str]:
        return self.zone_set_list()[set_index].roles()

    def set_index(self, name: str) -> int | None:
        return next((i for i, s in enumerate(self.zone_set_list()) if s.name == name), None)

    def safety(self, base: SafetyConfig) -> SafetyConfig:
        """`base` with this camera's frame timeout and stream-health overrides (ValueError naming the key)."""
        update: dict[str, Any] = {"frame_timeout_s": self.frame_timeout_s}
        update.update({k: getattr(self, k) for k in STREAM_HEALTH_KEYS if getattr(self, k) is not None})
        low, high = update.get("min_valid_c", base.min_valid_c), update.get("max_valid_c", base.max_valid_c)
        if low >= high:
            key = "min_valid_c" if self.min_valid_c is not None else "max_valid_c"
            raise ValueError(f"{key}: min_valid_c must be below max_valid_c ({low:g} >= {high:g}; "
                             "a key left out is the profile's safety value)")
        return base.model_copy(update=update)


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
    """One cell: a safety state machine with its zone sets, its timings and its fieldbus addresses."""

    name: str = Field(min_length=1, max_length=32, pattern=NAME_PATTERN)
    restart: Literal["auto", "manual"] = _like(SafetyConfig, "restart")
    clear_time_s: float = _like(SafetyConfig, "clear_time_s")
    # the cell's other timings; None = the profile's `safety:` value
    fault_clear_s: float | None = _override(SafetyConfig, "fault_clear_s")
    switch_time_s: float | None = _override(SafetyConfig, "switch_time_s")
    plc_watchdog_s: float | None = _override(SafetyConfig, "plc_watchdog_s")
    zone_sets: list[CellZoneSetConfig] = Field(min_length=1, max_length=16)
    # None = 1, 2, ... in profile order; unique (a default counts)
    modbus_unit_id: int | None = Field(None, ge=MODBUS_UNIT_IDS[0], le=MODBUS_UNIT_IDS[1])
    # None = 0x20, 0x21, ... in profile order; unique (a default counts)
    canopen_node_id: int | None = Field(None, ge=CANOPEN_NODE_IDS[0], le=CANOPEN_NODE_IDS[1])

    def safety(self, base: SafetyConfig) -> SafetyConfig:
        """The SafetyConfig of this cell's state machine: `base` with the cell's restart, clear time and the
        timings it overrides."""
        update: dict[str, Any] = {"restart": self.restart, "clear_time_s": self.clear_time_s}
        update.update({k: getattr(self, k) for k in CELL_TIMING_KEYS if getattr(self, k) is not None})
        return base.model_copy(update=update)


ResolvedRef = tuple[str, int, str]  # a camera zone: camera name, index of its zone set, zone name
# camera name -> its zone sets in index order, each (set name, {zone name: role}): what a reference is resolved in
CameraZones = Mapping[str, Sequence[tuple[str, Mapping[str, str]]]]


def camera_zones(cameras: Sequence[CameraConfig]) -> dict[str, list[tuple[str, dict[str, str]]]]:
    """The zone sets and zone roles of each camera, computed once for resolving many references."""
    return {c.name: [(s.name, s.roles()) for s in c.zone_set_list()] for c in cameras}


def resolve_cell_zone(cameras: CameraZones, zone: CellZoneConfig, cell_set: int,
                      where: str) -> tuple[str, tuple[ResolvedRef, ...]]:
    """The role and the camera zones of a cell zone in cell set `cell_set` (`cameras`: `camera_zones(...)`).
    ValueError naming the key under `where` (the cell zone's key path)."""
    sources: list[ResolvedRef] = []
    roles: dict[str, str] = {}
    for ri, ref in enumerate(zone.cameras):
        at = f"{where}.cameras[{ri}]"
        sets = cameras.get(ref.camera)
        if sets is None:
            raise ValueError(f"{at}.camera: no camera {ref.camera!r}; cameras: {', '.join(cameras)}")
        if ref.zone_set is None:
            set_index: int | None = cell_set
            if cell_set >= len(sets):
                raise ValueError(f"{at}.zone_set: camera {ref.camera!r} has no zone set {cell_set} "
                                 f"(it has {len(sets)}); name one")
        else:
            set_index = next((i for i, (name, _) in enumerate(sets) if name == ref.zone_set), None)
            if set_index is None:
                raise ValueError(f"{at}.zone_set: camera {ref.camera!r} has no zone set {ref.zone_set!r}; "
                                 f"its sets: {', '.join(name for name, _ in sets)}")
        assert set_index is not None  # for the type checker: both branches set it or raised
        set_name, cam_roles = sets[set_index]
        if ref.zone not in cam_roles:
            raise ValueError(f"{at}.zone: camera {ref.camera!r}, zone set {set_name!r} has no zone "
                             f"{ref.zone!r}; its zones: {', '.join(cam_roles) or '(none)'}")
        source = (ref.camera, set_index, ref.zone)
        if source in sources:
            raise ValueError(f"{at}: camera {ref.camera!r} zone {ref.zone!r} is listed twice")
        sources.append(source)
        roles[f"{ref.camera}/{ref.zone}"] = cam_roles[ref.zone]
    if len(set(roles.values())) > 1:
        listed = ", ".join(f"{k} is {v}" for k, v in roles.items())
        raise ValueError(f"{where}.cameras: a cell zone is made of zones of one role; here {listed}")
    return next(iter(roles.values())), tuple(sources)


def cell_ids(cells: Sequence[CellConfig]) -> list[tuple[int, int]]:
    """(Modbus unit id, CANopen node id) of each cell, defaults filled in (1, 2, ...; 0x20, 0x21, ...);
    ValueError naming the key when one is outside its range or used twice (a default counts)."""
    units = _unique_ids([c.modbus_unit_id for c in cells], "modbus_unit_id", MODBUS_UNIT_IDS, 1)
    nodes = _unique_ids([c.canopen_node_id for c in cells], "canopen_node_id", CANOPEN_NODE_IDS,
                        FIRST_CANOPEN_NODE_ID)
    return list(zip(units, nodes, strict=True))


def _unique_ids(ids: Sequence[int | None], key: str, bounds: tuple[int, int], first: int) -> list[int]:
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
    return list(used)


def check_cameras_and_cells(cameras: Sequence[CameraConfig], cells: Sequence[CellConfig]) -> None:
    """`cameras:` and `cells:` checked against each other (ValueError naming the key path): unique names,
    unit and node ids, every reference resolved, one role per cell zone, every camera used by a cell."""
    _check_unique([c.name for c in cameras], "cameras")
    _check_unique([c.name for c in cells], "cells")
    cell_ids(cells)
    zones_of = camera_zones(cameras)
    used: set[str] = set()
    for ci, cell in enumerate(cells):
        for si, zone_set in enumerate(cell.zone_sets):
            _check_unique([z.name for z in zone_set.zones], f"cells[{ci}].zone_sets[{si}].zones")
            for zi, zone in enumerate(zone_set.zones):
                _, sources = resolve_cell_zone(zones_of, zone, si, f"cells[{ci}].zone_sets[{si}].zones[{zi}]")
                used.update(s[0] for s in sources)
    _check_distinct_boards(cameras)
    for i, camera in enumerate(cameras):
        if camera.name not in used:
            raise ValueError(f"cameras[{i}].name: camera {camera.name!r} is in no cell's zones: its faults would "
                             "stop nothing; use it in a cell zone (cells[].zone_sets[].zones[].cameras) or remove it")


def _check_distinct_boards(cameras: Sequence[CameraConfig]) -> None:
    """Two cameras on PureThermal boards must name different boards (by `serial`, or a fixed `device`): a
    board re-enumerates at another address after a reset, so only its serial tells it apart, and "the first
    board found" would give two cameras the same image (one camera's view presented as another's)."""
    boards = [(i, c) for i, c in enumerate(cameras) if c.source.kind == "purethermal"]
    if len(boards) < 2:
        return
    seen: dict[tuple[str, str], int] = {}
    for i, camera in boards:
        cfg = camera.source.selected()
        serial, device = getattr(cfg, "serial", None), getattr(cfg, "device", None)
        if not serial and not device:
            raise ValueError(f"cameras[{i}].source.purethermal.serial: with several PureThermal cameras each "
                             "names its board by serial (`thermal-gateway devices` lists them); none is given")
        key = ("serial", str(serial)) if serial else ("device", str(device))
        if key in seen:
            raise ValueError(f"cameras[{i}].source.purethermal.{key[0]}: {key[1]!r} is already "
                             f"cameras[{seen[key]}]'s board; each camera needs its own")
        seen[key] = i


class Profile(Section):
    """A whole deployment: source, detector, zones, safety, Modbus, CANopen, web, logging."""

    name: str = "unnamed"
    description: str = ""
    data_dir: str = "."  # relative to the working directory: taught cell models, stored CANopen parameters
    mounting: MountingConfig | None = None  # None = unknown (zones in pixels only)
    source: SourceConfig = Field(default_factory=SourceConfig)
    detector: DetectorConfig = Field(default_factory=DetectorConfig)
    zones: list[ZoneConfig] = Field(default_factory=list, max_length=MAX_ZONES)
    zone_sets: list[ZoneSetConfig] = Field(default_factory=list, max_length=16)
    masks: list[list[Point]] = Field(default_factory=list, max_length=32)  # blanked while zone set 0 is active
    allow_no_protective: bool = False  # a zone set without a protective zone is refused unless this is true
    fences: list[FenceConfig] = Field(default_factory=list, max_length=16)
    safety: SafetyConfig = Field(default_factory=SafetyConfig)
    modbus: ModbusConfig = Field(default_factory=ModbusConfig)
    canopen: CanopenConfig = Field(default_factory=CanopenConfig)
    web: WebConfig = Field(default_factory=WebConfig)
    opcua: OpcuaConfig = Field(default_factory=OpcuaConfig)
    mqtt: MqttConfig = Field(default_factory=MqttConfig)
    logging: LoggingConfig = Field(default_factory=LoggingConfig)
    # several cameras and cells (docs/cells.md): both or neither; with them, the one-camera keys are refused
    cameras: list[CameraConfig] = Field(default_factory=list, max_length=MAX_CAMERAS)
    cells: list[CellConfig] = Field(default_factory=list, max_length=MAX_CELLS)

    @field_validator("masks")
    @classmethod
    def _mask_points(cls, v: list[list[Point]]) -> list[list[Point]]:
        return check_polygons(v)

    @model_validator(mode="after")
    def _unique_names(self) -> Profile:
        _check_zone_keys(self.zones, self.zone_sets, self.masks, self.fences)
        if self.cameras or self.cells:
            self._check_cameras_and_cells()
        return self

    def _check_cameras_and_cells(self) -> None:
        if not self.cameras:
            raise ValueError("cameras: a profile with cells: needs cameras: too (the cameras its cell zones "
                             "are made of)")
        if not self.cells:
            raise ValueError("cells: a profile with cameras: needs cells: too (which cell each camera's zones "
                             "protect); docs/profile.md")
        for key in ONE_CAMERA_KEYS:
            if key in self.model_fields_set:
                raise ValueError(f"{key}: a profile with cameras: gives each camera its own {key} "
                                 f"(cameras[].{key}); remove the top-level {key}")
        for key, owner in MULTI_SAFETY_KEYS.items():
            if key in self.safety.model_fields_set:
                raise ValueError(f"safety.{key}: in a profile with cameras: and cells: each {owner[:-1]} has "
                                 f"its own ({owner}[].{key}); remove it from safety")
        check_cameras_and_cells(self.cameras, self.cells)
        for i, camera in enumerate(self.cameras):
            try:
                camera.safety(self.safety)
            except ValueError as err:
                raise ValueError(f"cameras[{i}].{err}") from None

    @property
    def multi_camera(self) -> bool:
        """True for a profile with `cameras:` and `cells:` (docs/cells.md); False for today's one camera."""
        return bool(self.cameras)

    def zone_set_list(self) -> list[ZoneSetConfig]:
        """All zone sets in index order: set 0 is the top-level `zones`, then `zone_sets`."""
        return _zone_set_list(self.zones, self.zone_sets, self.masks)

    def resolved(self) -> dict[str, Any]:
        """The whole configuration with defaults filled in, as plain data.

        Only the keys that apply: a one-camera profile leaves out the empty `cameras` and `cells` (so its CRC
        is the one it had before they existed); a profile with cameras leaves out the one-camera keys and the
        `safety` keys each camera or cell has its own of."""
        if not self.multi_camera:
            return self.model_dump(mode="json", exclude={"cameras", "cells"})
        exclude: dict[str, Any] = dict.fromkeys(ONE_CAMERA_KEYS, True)
        exclude["safety"] = set(MULTI_SAFETY_KEYS)
        return self.model_dump(mode="json", exclude=exclude)

    def crc32(self) -> int:
        """CRC-32 of the resolved configuration (canonical JSON), as published in registers 8-9."""
        return zlib.crc32(canonical_json(self.resolved()).encode()) & 0xFFFFFFFF


def _registered() -> tuple[object, ...]:
    """What the schema depends on: every registered plugin class (loaded: a cache hit once imported)."""
    return (tuple((kind, entry.code, detector_class(kind)) for kind, entry in DETECTORS.items()),
            tuple((kind, source_class(kind)) for kind in SOURCES))


_SCHEMAS: dict[tuple[object, ...], type[Profile]] = {_registered(): Profile}


def profile_schema() -> type[Profile]:
    """The Profile model of the plugins registered now.

    `Profile` itself was assembled when this module was imported; when a registry changed since (a test that
    registers a throw-away plugin), a subclass with the detector and source sections assembled again.
    """
    key = _registered()
    schema = _SCHEMAS.get(key)
    if schema is None:
        detector, source = detector_sections(), source_sections()
        plugins: dict[str, Any] = {"detector": (detector, Field(default_factory=detector)),
                                   "source": (source, Field(default_factory=source))}
        camera = create_model("CameraConfig", __base__=CameraConfig, __module__=__name__,
                              __doc__=CameraConfig.__doc__, **plugins)
        schema = create_model("Profile", __base__=Profile, __module__=__name__, __doc__=Profile.__doc__,
                              cameras=(list[camera], _like(Profile, "cameras")),
                              **plugins)
        _SCHEMAS[key] = schema
    return schema


def is_loopback(host: str) -> bool:
    """A loopback name or address ('localhost', 127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


_is_loopback = is_loopback  # the former private name, still used inside this module


def _check_unique(names: list[str], where: str) -> None:
    seen = set()
    for i, n in enumerate(names):
        if n in seen:
            raise ValueError(f"{where}[{i}].name: {n!r} is used twice; names must be unique")
        seen.add(n)


def canonical_json(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


# --- loading and errors -------------------------------------------------------------------------------

def _format_errors(err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        path = key_path(tuple(e["loc"]))
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if e["type"] == "extra_forbidden":
            msg = "unknown key (not part of the profile schema; check the spelling in docs/profile.md)"
        elif e["type"] == "literal_error":
            msg = f"{msg}; got {e.get('input')!r}"
        elif e["type"] == "finite_number":
            msg = f"must be a finite number (not .inf or .nan); got {e.get('input')!r}"
        elif e["type"] in ("less_than_equal", "greater_than_equal", "less_than", "greater_than"):
            msg = f"{msg}; got {e.get('input')!r}"
        if re.match(r"^[a-z_\[\]0-9.]+: ", msg):  # the validator already named a deeper key
            sub, _, rest = msg.partition(": ")
            path = sub if not path or sub.startswith(path.split("[")[0]) else f"{path}.{sub}"
            msg = rest
        lines.append(f"{path}: {msg}" if path else msg)
    return "; ".join(lines)


def profile_from_dict(data: Any, source: str = "") -> Profile:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ProfileError("the profile must be a mapping of keys (source:, detector:, zones:, ...)", source)
    try:
        return profile_schema().model_validate(data)
    except ValidationError as err:
        raise ProfileError(_format_errors(err), source) from None


# Hostile YAML (issue 19): a profile is a few kilobytes written by a person. Aliases are allowed a few times
# (a polygon shared by two zone sets), never enough to expand into a billion nodes; nesting is shallow.
MAX_PROFILE_BYTES = 1024 * 1024
MAX_SET_VALUE_BYTES = 64 * 1024
MAX_YAML_ALIASES = 32
MAX_YAML_NODES = 200_000  # after alias expansion: every value of the loaded data counted where it is used
MAX_YAML_DEPTH = 32


class _LimitedLoader(yaml.SafeLoader):
    """SafeLoader that refuses more than MAX_YAML_ALIASES aliases and nesting beyond MAX_YAML_DEPTH."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._aliases = 0
        self._depth = 0

    def compose_node(self, parent, index):  # noqa: ANN001, ANN201 - PyYAML's signature
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                raise _YamlLimit(f"more than {MAX_YAML_ALIASES} YAML aliases (*name): refused "
                                 "(alias bombs expand a small file into gigabytes)")
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _YamlLimit(f"nested deeper than {MAX_YAML_DEPTH} levels: refused")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _YamlLimit(Exception):
    """A YAML document beyond the limits above (never a yaml.YAMLError, so it is not misreported)."""


def _count_nodes(data: Any) -> None:
    """Refuse data that expands (through shared aliases) beyond MAX_YAML_NODES values; iterative, bounded."""
    stack, seen = [data], 0
    while stack:
        node = stack.pop()
        seen += 1
        if seen > MAX_YAML_NODES:
            raise _YamlLimit(f"more than {MAX_YAML_NODES} values after expanding aliases: refused")
        if isinstance(node, dict):
            stack.extend(node.keys())
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)


def safe_yaml(text: str) -> Any:
    """yaml.safe_load with the limits above. Raises yaml.YAMLError or _YamlLimit."""
    loader = _LimitedLoader(text)
    try:
        data = loader.get_single_data()
    finally:
        loader.dispose()
    _count_nodes(data)
    return data


def _yaml_problem(err: Exception) -> str:
    if isinstance(err, _YamlLimit):
        return str(err)
    if isinstance(err, RecursionError):
        return f"nested deeper than {MAX_YAML_DEPTH} levels: refused"
    mark = getattr(err, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    return f"not valid YAML{where}: {getattr(err, 'problem', None) or err}"


def read_yaml(path: str | Path) -> Any:
    p = Path(path)
    try:
        if p.is_dir():
            raise ProfileError("is a directory, not a profile file", str(p))
        with p.open("rb") as fh:
            raw = fh.read(MAX_PROFILE_BYTES + 1)  # never read more than the cap, whatever the file is
    except OSError as err:
        raise ProfileError(f"cannot read the profile: {err.strerror}", str(p)) from None
    if len(raw) > MAX_PROFILE_BYTES:
        raise ProfileError(f"larger than {MAX_PROFILE_BYTES // 1024} KiB: refused (a profile is a few KiB)", str(p))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ProfileError(f"not UTF-8 text (byte {err.start})", str(p)) from None
    try:
        return safe_yaml(text)
    except (yaml.YAMLError, _YamlLimit, RecursionError) as err:
        raise ProfileError(_yaml_problem(err), str(p)) from None


_SET_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*(?:\[\d+\])*)(?:\.([A-Za-z_][A-Za-z0-9_]*(?:\[\d+\])*))*$")


def apply_override(data: dict, assignment: str) -> None:
    """Apply `KEY=VALUE` (dotted path, list indexes as [i]) to raw profile data; VALUE is parsed as YAML."""
    key, sep, raw = assignment.partition("=")
    key = key.strip()
    if not sep or not key or not _SET_RE.match(key):
        raise ProfileError(f"--set {assignment!r}: expected KEY=VALUE with a dotted key, e.g. modbus.port=15020")
    if len(raw) > MAX_SET_VALUE_BYTES:
        raise ProfileError(f"--set {key}: value longer than {MAX_SET_VALUE_BYTES // 1024} KiB: refused")
    try:
        value = safe_yaml(raw) if raw.strip() else ""
    except (_YamlLimit, RecursionError) as err:
        raise ProfileError(f"--set {key}: {_yaml_problem(err)}") from None
    except yaml.YAMLError:
        value = raw
    parts: list[str | int] = []
    for piece in key.split("."):
        name, *idx = re.split(r"\[(\d+)\]", piece)
        parts.append(name)
        parts.extend(int(i) for i in idx if i != "")
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                raise ProfileError(f"--set {key}: {key_path(tuple(parts[:i + 1]))} does not exist")
            node = node[part]
        else:
            if not isinstance(node, dict):
                raise ProfileError(f"--set {key}: {key_path(tuple(parts[:i]))} is not a section")
            if node.get(part) is None:
                node[part] = [] if isinstance(nxt, int) else {}
            node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last > len(node):
            raise ProfileError(f"--set {key}: index {last} is out of range")
        if last == len(node):
            node.append(value)
        else:
            node[last] = value
    else:
        if not isinstance(node, dict):
            raise ProfileError(f"--set {key}: {key_path(tuple(parts[:-1]))} is not a section")
        node[last] = value


def load_profile(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = (),
                 data: dict | None = None) -> Profile:
    """Read, override and validate a profile. Raises ProfileError (exit status 2 in the CLI)."""
    source = str(path) if path is not None else "<built-in defaults>"
    raw = read_yaml(path) if path is not None else (data or {})
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ProfileError("the profile must be a mapping of keys (source:, detector:, zones:, ...)", source)
    for assignment in overrides:
        apply_override(raw, assignment)
    return profile_from_dict(raw, source)


def dump_yaml(profile: Profile) -> str:
    return yaml.safe_dump(profile.resolved(), sort_keys=False, default_flow_style=None, width=110)
