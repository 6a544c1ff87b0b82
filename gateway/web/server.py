"""The gateway's HTTP server: /healthz, /status, /metrics, the commissioning page and its JSON API.

One aiohttp application on the gateway's own loop, bound to web.host:web.port (127.0.0.1 by default). It is a
publisher like the fieldbuses: it sees the gateway only through `gateway.view` (a snapshot per request or
live message) and acts only through `GatewayCommands` and the event log. The live view is a WebSocket: one
binary message per throttled telegram (JSON header + the frame as 16-bit samples between the frame's min and
max), newest message wins for a slow client, a client that takes nothing for a while is dropped. The zone
editor goes through two steps (validate -> apply), validates exactly like a profile file plus the start-up
layout check, lists the protection an edit removes (to be confirmed exactly) and logs `profile_changed`
with before/after geometry.

Access: every request's Host header must name this gateway (bind address, loopback names,
web.allowed_hosts: DNS rebinding); every write is a non-simple request (JSON body + the X-Gateway-Client
header: no other site's page can send it without a CORS preflight, which is never granted). With an access
token configured (web.token_sha256, web.token_file, $THERMAL_GATEWAY_TOKEN, or the deprecated web.token)
every write needs it; when web.host is not a loopback address (the profile refuses that without a token)
every request needs it, except /healthz asked from this host's loopback (the Docker HEALTHCHECK). The token
travels as `Authorization: Bearer ...`, `X-Gateway-Token`, a `token` query parameter (the page then keeps
it in a same-site cookie) or that cookie; it is compared as a SHA-256 digest, and never served.
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import dataclasses
import functools
import hashlib
import hmac
import io
import ipaddress
import json
import logging
import math
import os
import re
import secrets
import socket
import stat
import struct
import tempfile
import time
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from aiohttp import WSMsgType, web

from gateway import iso13855
from gateway.events import EventLog, read_events, write_csv
from gateway.faults import FAULTS
from gateway.geometry import pixel_to_floor
from gateway.profile import (
    MAX_POLYGON_POINTS,  # the schema's cap, checked here before anything is parsed
    MAX_ZONES,
    Profile,
    ProfileError,
    WebConfig,
    is_loopback,
    profile_from_dict,
    read_yaml,
)
from gateway.publisher import PublisherContext
from gateway.telegram import REGISTER_COUNT, STATUS_BLOCK, SafetyState, Telegram
from gateway.view import (
    CameraView,
    CellView,
    GatewayCommands,
    GatewaySnapshot,
    GatewayView,
    PublisherStats,
    TeachView,
    camera_health_dict,
    cell_dict,
    status_dict,
)
from gateway.web import cameras as cams
from gateway.web.metrics import CONTENT_TYPE, Metrics
from gateway.zones import zone_specs

if TYPE_CHECKING:
    from gateway.fieldbus.pdo import PdoMap

log = logging.getLogger("gateway.web")

Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]

STATIC_DIR = Path(__file__).parent / "static"
LIVE_MAX_HZ = 10.0  # a browser needs no more; the Lepton gives 8.7 Hz
LEPTON_FPS = 8.7  # the nominal frame rate when a replay states none and nothing is measured yet
COOKIE = "gateway_token"
MAX_BODY = 256 * 1024
PROPOSAL_TTL_S = 600.0
MAX_PROPOSALS = 8  # validated, not yet applied edits kept at once (the oldest goes first)
MAX_FENCES = 16
ROLE_ORDER = ("protective", "warning", "monitor")
TOKEN_ENV = "THERMAL_GATEWAY_TOKEN"
CLIENT_HEADER = "X-Gateway-Client"  # a custom header makes every write a non-simple (preflighted) request
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
SLOW_CLIENT_SKIPS = 20  # live messages a client left untaken in a row (2 s at 10 Hz): it is dropped
MAX_SEND_BUFFER = 256 * 1024  # bytes waiting in one client's transport: beyond this it is dropped
LIVE_SNDBUF = 128 * 1024  # kernel send buffer of a live-view socket (about three messages)
TEACH_CONFIRMATION = "the cell is empty and the machinery runs its normal cycle"

# --- pure helpers -------------------------------------------------------------------------------------

def healthy(last_publish: float | None, frame_timeout_s: float, now: float) -> tuple[bool, float | None]:
    """Healthy while a telegram was published within 2 × frame_timeout_s; returns (healthy, age_s)."""
    if last_publish is None:
        return False, None
    age = now - last_publish
    return age <= 2.0 * frame_timeout_s, age


def zone_outlines(profile: Profile, zone_set: int, width: int, height: int) -> list[dict]:
    """The zones of one set (telegram bit order, presets included) as pixel polygons with their roles."""
    sets = profile.zone_set_list()
    if not sets:
        return []
    zs = sets[zone_set] if 0 <= zone_set < len(sets) else sets[0]
    out = []
    for spec in zone_specs(zs):
        pts = [(x * width, y * height) for x, y in spec.points] if spec.normalized else spec.points
        out.append({"name": spec.name, "role": spec.role, "points": [[float(x), float(y)] for x, y in pts]})
    return out


def set_in_zone_set(data: dict, zone_set: int, key: str, value: list) -> dict:
    """Put `value` as `key` (zones, masks) of zone set `zone_set` of raw profile data; set 0 is the top level
    when the data has top-level zones (or no zone_sets), else zone_sets[0]."""
    offset = 1 if (data.get("zones") or not data.get("zone_sets")) else 0
    if zone_set < offset:
        data[key] = value
    else:
        data["zone_sets"][zone_set - offset][key] = value
    return data


def set_zones(data: dict, zone_set: int, zones: list[dict]) -> dict:
    """Put `zones` into zone set `zone_set` of raw profile data (set 0 = top-level `zones` when it has any)."""
    return set_in_zone_set(data, zone_set, "zones", zones)


def quantize(pixels: np.ndarray) -> tuple[float, float, bytes]:
    """A frame as (min °C, max °C, uint16 little-endian samples scaled between them)."""
    a = np.asarray(pixels, dtype=np.float32)
    finite = np.isfinite(a)
    if not finite.any():
        return 0.0, 0.0, np.zeros(a.shape, dtype="<u2").tobytes()
    lo = float(a[finite].min())
    hi = float(a[finite].max())
    span = hi - lo if hi > lo else 1.0
    q = np.where(finite, (a - lo) * (65535.0 / span), 0.0)
    return lo, hi, np.clip(q, 0, 65535).astype("<u2").tobytes()


def teach_dict(teach: TeachView) -> dict[str, Any]:
    """Pipeline.teach_info() as plain data, with the progress of a running teach-in."""
    out = {str(k): _plain(v) for k, v in teach.info.items()}
    out["teaching"] = teach.running
    if teach.running:
        total = float(teach.duration_s)
        elapsed = max(0.0, teach.elapsed_s)
        out.update(elapsed_s=round(elapsed, 1), total_s=total,
                   progress=round(min(1.0, elapsed / total), 3) if total > 0 else None)
    return out


def pack_live(header: dict, samples: bytes) -> bytes:
    """Live message: uint32 LE header length, JSON header (space-padded to an even offset), uint16 samples."""
    head = json.dumps(header, separators=(",", ":")).encode()
    if (4 + len(head)) % 2:
        head += b" "
    return struct.pack("<I", len(head)) + head + samples


def error_list(err: ProfileError) -> list[dict]:
    """ProfileError text 'a.b: msg; c[1].d: msg' as [{path, message}]."""
    text = str(err)
    if err.source and text.startswith(f"{err.source}: "):
        text = text[len(err.source) + 2:]
    out = []
    for part in text.split("; "):
        path, sep, msg = part.partition(": ")
        if sep and " " not in path:
            out.append({"path": path, "message": msg})
        else:
            out.append({"path": "", "message": part})
    return out


def filter_events(events: list[dict], kind: str = "", text: str = "", limit: int = 1000) -> list[dict]:
    """Events whose kind is `kind` (comma-separated allowed) and whose JSON contains `text`, newest last."""
    kinds = {k.strip() for k in kind.split(",") if k.strip()}
    needle = text.lower()
    out = [e for e in events
           if (not kinds or e.get("kind") in kinds)
           and (not needle or needle in json.dumps(e, default=str).lower())]
    return out[-limit:] if limit > 0 else out


# --- access: token, Host allow-list -----------------------------------------------------------------

def token_secret(cfg: WebConfig, environ: Mapping[str, str] | None = None) -> str:
    """The token in clear where this process can know it ($THERMAL_GATEWAY_TOKEN, web.token_file, the
    deprecated web.token), else '' (web.token_sha256 alone: only the digest is known)."""
    env = os.environ if environ is None else environ
    if env.get(TOKEN_ENV, "").strip():
        return env[TOKEN_ENV].strip()
    if cfg.token_file:
        try:
            text = Path(cfg.token_file).read_text(encoding="utf-8").strip()
        except OSError as err:
            raise ProfileError(f"web.token_file: cannot read {cfg.token_file}: {err.strerror or err}") from None
        except UnicodeDecodeError as err:
            raise ProfileError(f"web.token_file: cannot read {cfg.token_file}: {err}") from None
        if not text:
            raise ProfileError(f"web.token_file: {cfg.token_file} is empty")
        return text
    return cfg.token


def token_digest(cfg: WebConfig, environ: Mapping[str, str] | None = None) -> bytes | None:
    """SHA-256 of the access token (first of: environment, token_file, token_sha256, token), None = no token."""
    env = os.environ if environ is None else environ
    if not env.get(TOKEN_ENV, "").strip() and not cfg.token_file and cfg.token_sha256:
        return bytes.fromhex(cfg.token_sha256)
    secret = token_secret(cfg, env)
    return hashlib.sha256(secret.encode()).digest() if secret else None


def redacted(profile_data: dict) -> dict:
    """The resolved profile without its secrets (the token and its digest are never served)."""
    web_ = dict(profile_data.get("web") or {})
    for key in ("token", "token_sha256"):
        if web_.get(key):
            web_[key] = "<set, not shown>"
    return {**profile_data, "web": web_}


def host_name(host_header: str) -> str:
    """The name part of a Host header or an Origin's authority, lower case ('[::1]:8080' -> '::1')."""
    h = host_header.strip().lower()
    if h.startswith("["):
        return h[1:h.find("]")] if "]" in h else h
    if h.count(":") == 1:
        h = h.split(":", 1)[0]
    return h.rstrip(".")


def allowed_host_names(cfg: WebConfig) -> frozenset[str]:
    return frozenset({*LOOPBACK_NAMES, host_name(cfg.host), *(host_name(h) for h in cfg.allowed_hosts)})


def host_allowed(name: str, allowed: frozenset[str], wildcard_bind: bool) -> bool:
    """A Host that names this gateway: a listed name, or (bound to every address) any IP literal."""
    if name in allowed:
        return True
    if wildcard_bind:
        try:
            ipaddress.ip_address(name)
            return True
        except ValueError:
            return False
    return False


# --- event export ------------------------------------------------------------------------------------

_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


def csv_safe(cell: str) -> str:
    """A cell a spreadsheet will not run: text starting with = + - @ (or tab/CR) gets a leading quote."""
    if cell and cell[0] in "=+-@\t\r" and not _NUMBER.match(cell):
        return "'" + cell
    return cell


def events_csv(events: list[dict]) -> str:
    """Events as CSV, in the format of `thermal-gateway events --csv`, cells escaped against formulas."""
    raw = io.StringIO()
    write_csv(events, raw)
    out = io.StringIO()
    writer = csv.writer(out)
    for row in csv.reader(io.StringIO(raw.getvalue())):
        writer.writerow([csv_safe(c) for c in row])
    return out.getvalue()


# --- editor input caps (before anything is parsed into a profile) -----------------------------------

def editor_input_problems(body: dict) -> list[dict]:
    """Key-path errors for editor input beyond the caps: zone count, points per polygon, fence count."""
    errors: list[dict] = []
    zones = body.get("zones")
    if isinstance(zones, list):
        if len(zones) > MAX_ZONES:
            errors.append({"path": "zones", "message": f"at most {MAX_ZONES} zones per set"})
        for i, z in enumerate(zones[:MAX_ZONES + 1]):
            pts = z.get("polygon", z.get("points")) if isinstance(z, dict) else None
            if isinstance(pts, list) and len(pts) > MAX_POLYGON_POINTS:
                errors.append({"path": f"zones[{i}].polygon",
                               "message": f"{len(pts)} points; at most {MAX_POLYGON_POINTS} per polygon"})
    masks = body.get("masks")
    if isinstance(masks, list):
        if len(masks) > 32:
            errors.append({"path": "masks", "message": "at most 32 masks per set"})
        for i, m in enumerate(masks[:33]):
            if isinstance(m, list) and len(m) > MAX_POLYGON_POINTS:
                errors.append({"path": f"masks[{i}]", "message": f"at most {MAX_POLYGON_POINTS} points"})
    fences = body.get("fences")
    if isinstance(fences, list) and len(fences) > MAX_FENCES:
        errors.append({"path": "fences", "message": f"at most {MAX_FENCES} fences"})
    return errors


def fence_outlines(profile: Profile, width: int, height: int) -> list[dict]:
    """The profile's fences as pixel lines."""
    out = []
    for f in profile.fences:
        line = [(x * width, y * height) if f.normalized else (x, y) for x, y in f.line]
        out.append({"name": f.name, "line": [[float(x), float(y)] for x, y in line]})
    return out


# --- floor geometry for the page --------------------------------------------------------------------

def floor_homography(profile: Profile, shape: tuple[int, int]) -> list[list[float]] | None:
    """3×3 matrix (row-major) taking pixel (x, y, 1) to floor metres, fitted to gateway.geometry.pixel_to_floor
    (exact for its pinhole model), so the page converts without a second copy of the geometry; None without
    `mounting` or when the fit does not reproduce pixel_to_floor within 1 mm."""
    mounting = profile.mounting
    if mounting is None:
        return None
    h, w = shape
    src, dst = [], []
    for fy in (0.55, 0.7, 0.85, 1.0):
        for fx in (0.0, 0.33, 0.67, 1.0):
            x, y = fx * w, fy * h
            try:
                xm, ym = pixel_to_floor(mounting, shape, x, y)
            except (ValueError, ZeroDivisionError, ArithmeticError):
                continue
            if math.isfinite(xm) and math.isfinite(ym):
                src.append((x, y))
                dst.append((xm, ym))
    if len(src) < 4:
        return None
    rows = []
    for (x, y), (u, v) in zip(src, dst, strict=True):
        rows.append([x, y, 1, 0, 0, 0, -u * x, -u * y, -u])
        rows.append([0, 0, 0, x, y, 1, -v * x, -v * y, -v])
    _, _, vt = np.linalg.svd(np.asarray(rows, dtype=float))
    hm = vt[-1].reshape(3, 3)
    if abs(hm[2, 2]) < 1e-12:
        return None
    hm = hm / hm[2, 2]
    for (x, y), (u, v) in zip(src, dst, strict=True):
        p = hm @ np.array([x, y, 1.0])
        if abs(p[0] / p[2] - u) > 1e-3 or abs(p[1] / p[2] - v) > 1e-3:
            return None
    return [[float(c) for c in r] for r in hm]


def apply_homography(hm: list[list[float]], x: float, y: float) -> tuple[float, float]:
    p = np.asarray(hm, dtype=float) @ np.array([x, y, 1.0])
    return float(p[0] / p[2]), float(p[1] / p[2])


# --- the server ---------------------------------------------------------------------------------------

class _LiveClient:
    """One WebSocket of the live view: the newest message waits in a slot of one."""

    def __init__(self, ws: web.WebSocketResponse, can_write: bool, transport: asyncio.Transport | None,
                 camera: str = "") -> None:
        self.ws = ws
        self.can_write = can_write
        self.transport = transport
        self.camera = camera  # the camera it watches ('' = the first one)
        self.pending: bytes | None = None
        self.wake = asyncio.Event()
        self.sent = 0
        self.skipped = 0
        self.skipped_in_row = 0  # messages replaced before the client took them, since it last took one

    def offer(self, message: bytes) -> None:
        if self.pending is not None:
            self.skipped += 1
            self.skipped_in_row += 1
        self.pending = message
        self.wake.set()

    def buffered(self) -> int:
        """Bytes waiting in this client's transport (asyncio's public write-buffer size)."""
        try:
            return int(self.transport.get_write_buffer_size()) if self.transport is not None else 0
        except Exception:
            return 0

    def too_slow(self) -> bool:
        return self.skipped_in_row >= SLOW_CLIENT_SKIPS or self.buffered() > MAX_SEND_BUFFER

    def drop(self) -> None:
        """Cut the connection at once (frees its buffers; a close handshake would wait for the slow peer)."""
        self.pending = None
        if self.transport is not None:
            with contextlib.suppress(Exception):
                self.transport.abort()
        self.wake.set()


@dataclass(frozen=True, slots=True)
class WebStats(PublisherStats):
    """The web page's own counters (/status `publishers.web`, /metrics `thermal_gateway_web_*`)."""

    clients: int = 0
    requests: int = 0
    rejected: int = 0
    live_messages: int = 0
    live_refused: int = 0
    slow_clients_dropped: int = 0
    profile_changes: int = 0
    proposals: int = 0


@dataclass(slots=True)
class _Proposal:
    """A validated zone edit waiting for its apply (the profile it was checked against, what it removes)."""

    new: Profile
    zones: list[Any]
    fences: Any
    masks: Any
    zone_set: int
    base_crc: int
    lost: list[str]
    changes: list[Any]
    protective_changed: bool
    camera: str = ""  # the camera whose zones these are
    section: int | None = None  # its index in the profile's `cameras:` (None: the top-level keys)
    t: float = 0.0


class WebServer:
    """HTTP publisher: health, status, Prometheus metrics and the commissioning page of one gateway."""

    name = "web"

    def __init__(self, profile: Profile, view: GatewayView, commands: GatewayCommands, events: EventLog) -> None:
        self.view = view
        self.commands = commands
        self.events = events
        self.profile = profile  # the one it was built with: host, port and token hold until a restart
        cfg = profile.web
        self.host = cfg.host
        self.port = cfg.port
        self._digest = token_digest(cfg)  # ProfileError (web.token_file unreadable) before any port opens
        self.token_set = self._digest is not None
        self.token_everywhere = self.token_set and not is_loopback(self.host)
        self.allowed_hosts = allowed_host_names(cfg)
        self.wildcard_bind = cfg.host in ("0.0.0.0", "::", "")
        self.max_clients = cfg.live_max_clients
        self.metrics = Metrics(view, events)
        self._clients: set[_LiveClient] = set()
        self._runner: web.AppRunner | None = None
        self.clock: Callable[[], float] = time.monotonic  # the live-view throttle's clock (tests replace it)
        self._last_push: dict[str, float] = {}  # per camera watched: when its last live message was built
        self._last_pushed_state: dict[int, tuple[int, int]] = {}  # per cell: (state, faults) last shown
        self._proposals: dict[str, _Proposal] = {}
        self.requests = 0
        self.rejected = 0
        self.live_messages = 0
        self.live_refused = 0
        self.slow_dropped = 0
        self.profile_changes = 0
        self.app = self._build_app()

    @classmethod
    def from_context(cls, context: PublisherContext) -> WebServer:
        return cls(context.profile, context.view, context.commands, context.events)

    # --- publisher interface ----------------------------------------------------------------------

    async def start(self) -> None:
        if self.profile.web.token:
            log.warning("web.token holds the token in clear (deprecated): use web.token_sha256, web.token_file"
                        " or $%s", TOKEN_ENV)
        self._runner = web.AppRunner(self.app, access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port, reuse_address=True)
        await site.start()
        log.info("web: http://%s:%d/ (token %s)", self.host, self.port,
                 "required" if self.token_everywhere else ("for writes" if self.token_set else "not set"))

    def publish(self, telegram: Telegram) -> None:
        if telegram.processing_us > 0:  # a processed frame's telegram (watchdog and fault STOPs carry 0)
            self.metrics.observe_processing_us(telegram.processing_us)
        if not self._clients:
            return  # nothing is built, and no snapshot taken, without a live-view client
        now = self.clock()
        state = (telegram.state, telegram.fault_bits)
        changed = state != self._last_pushed_state.get(telegram.cell)  # a new STOP shows at once, on every camera
        names = cams.camera_names(self.profile)
        # a telegram of a cell comes from a frame of one of its cameras: their images are the ones that moved
        moved = cams.cell_cameras(self.profile, telegram.cell) or names
        due = []
        for camera in dict.fromkeys((c.camera or names[0]) for c in self._clients):
            if changed or (camera in moved and now - self._last_push.get(camera, -math.inf) >= 1.0 / LIVE_MAX_HZ):
                due.append(camera)
        if not due:
            return
        self._last_pushed_state[telegram.cell] = state
        snap = self.view.snapshot()
        for camera in due:
            self._last_push[camera] = now
            try:
                message = self.live_message(snap, telegram, camera)
            except cams.NotFound:  # the camera went with a new profile: its clients see nothing more
                continue
            self.live_messages += 1
            for client in list(self._clients):
                if (client.camera or names[0]) != camera:
                    continue
                if client.too_slow():  # never let a client that does not read hold memory or loop time
                    self._clients.discard(client)
                    self.slow_dropped += 1
                    client.drop()
                    continue
                client.offer(message)

    async def stop(self) -> None:
        for client in list(self._clients):
            if client.buffered() > 0:
                client.drop()  # a peer that does not read would hold up the close handshake
                continue
            with contextlib.suppress(Exception):
                await asyncio.wait_for(client.ws.close(code=1001, message=b"gateway stopping"), 0.5)
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None

    def stats(self) -> WebStats:
        return WebStats(clients=len(self._clients), requests=self.requests, rejected=self.rejected,
                        live_messages=self.live_messages, live_refused=self.live_refused,
                        slow_clients_dropped=self.slow_dropped, profile_changes=self.profile_changes,
                        proposals=len(self._proposals))

    def linger_s(self) -> float:
        # The final STOP skips the live view's throttle (a state change goes out at once) and the runtime's
        # shutdown grace covers its send; no PLC reads this page, so nothing needs to be served longer.
        return 0.0

    def apply_profile(self, profile: Profile) -> None:
        """Zones, fences and sets come from each snapshot; the HTTP side (host, port, token) holds until a
        restart, which is said rather than done silently."""
        if profile.web != self.profile.web:
            log.warning("web: the changed web section (host, port, token, limits) takes effect at the next start")
        self.profile = profile

    # --- what the page shows of a snapshot ----------------------------------------------------------

    @staticmethod
    def zones(snap: GatewaySnapshot | CameraView) -> list[dict[str, Any]]:
        """Zones of the active set (of the snapshot's camera 0, or of one camera), in index order, as pixel
        polygons with their roles (fresh dicts)."""
        return [{"name": z.name, "role": z.role, "points": [[float(x), float(y)] for x, y in z.points]}
                for z in snap.zones]

    @staticmethod
    def zone_sets(profile: Profile, shape: tuple[int, int]) -> list[dict[str, Any]]:
        """Every zone set of the profile (for the editor), pixel polygons, masks and whether it can be edited."""
        h, w = shape
        return [{"index": i, "name": zs.name, "preset": zs.preset, "editable": not zs.preset,
                 "zones": zone_outlines(profile, i, w, h),
                 "masks": [[[float(x), float(y)] for x, y in m] for m in zs.masks]}
                for i, zs in enumerate(profile.zone_set_list())]

    @staticmethod
    def teach_info(snap: GatewaySnapshot | CameraView) -> dict[str, Any]:
        """Pipeline.teach_info() (of camera 0, or of one camera) as plain data, with the progress of a running
        teach-in."""
        return teach_dict(snap.teach)

    @staticmethod
    def blobs(snap: GatewaySnapshot | CameraView) -> list[dict[str, Any]]:
        return [{"id": b.track_id, "x": round(b.x, 1), "y": round(b.y, 1), "bbox": list(b.bbox),
                 "peak_c": round(b.peak_c, 1), "people": b.people} for b in snap.blobs]

    @staticmethod
    def processing_p99_s(snap: GatewaySnapshot) -> float:
        return snap.stats.processing_p99_us / 1e6

    @staticmethod
    def frame_period_s(snap: GatewaySnapshot, camera: CameraView | None = None) -> float:
        """The measured frame period (of camera 0, or of one camera), else the source's nominal one (nothing
        measured yet)."""
        fps = camera.health.fps if camera is not None else snap.stats.fps
        if fps > 0:
            return 1.0 / fps
        profile = cams.camera_profile(snap.profile, camera.health.name) if camera is not None else snap.profile
        src = profile.source
        nominal = src.synthetic.fps if src.kind == "synthetic" else (src.replay.fps or LEPTON_FPS)
        return 1.0 / nominal

    @staticmethod
    def _fence_counts(snap: GatewaySnapshot, camera: CameraView, cell: CellView | None,
                      fences: int) -> list[list[int] | None]:
        """The in/out counts of the camera's fences from its cell's telegram. A cell of several cameras
        counts the fences of each of them in turn (gateway.cells.combine); when the telegram lacks some (a
        camera of the cell faulted), None: the counts are not shown rather than shown for the wrong fence."""
        t = cell.telegram if cell is not None else None
        if t is None or cell is None:
            return [[0, 0]] * fences
        counts = t.fence_counts
        names = cams.cell_cameras(snap.profile, cell.index)
        offset = 0
        if len(names) > 1 and camera.health.name in names:
            sizes = {c.name: len(c.fences) for c in cams.layout(snap.profile).cameras}
            if len(counts) != sum(sizes.get(n, 0) for n in names):
                return [None] * fences
            offset = sum(sizes.get(n, 0) for n in names[:names.index(camera.health.name)])
        return [list(counts[offset + i]) if offset + i < len(counts) else [0, 0] for i in range(fences)]

    def live_message(self, snap: GatewaySnapshot, telegram: Telegram | None = None,
                     camera: str | None = None) -> bytes:
        """One live-view message of one camera (None = the first): JSON header (the state of the cell it
        covers first, its zones in the state of their cells, fences, blobs, teach-in, its stream health, the
        banner of every cell) + its frame."""
        view = cams.find_camera(snap, camera)
        cells = list(cams.cell_views(snap))
        if telegram is not None and 0 <= telegram.cell < len(cells):  # the telegram being published now
            cells[telegram.cell] = dataclasses.replace(cells[telegram.cell], telegram=telegram)
        own = next((c for c in cells if c.name in view.cells), cells[0] if cells else None)
        t = own.telegram if own is not None else None
        zones = self.zones(view)
        for z, (clear, people) in zip(zones, cams.camera_zone_states(snap.profile, view, cells), strict=True):
            z["clear"] = clear
            z["people"] = people
        h, w = view.shape
        fences = fence_outlines(cams.camera_profile(snap.profile, view.health.name), w, h)
        counts = self._fence_counts(snap, view, own, len(fences))
        health = view.health
        header: dict[str, Any] = {
            **cams.telegram_banner(t),
            "registers": t.registers() if t else [],
            "frame_age_ms": t.frame_age_ms if t else 0,
            "processing_us": t.processing_us if t else 0,
            "latency_ms": round((t.frame_age_ms + t.processing_us / 1000.0), 1) if t else 0,
            "fps": round(health.fps, 2),
            "dropped": health.dropped,
            "frames": health.frames,
            "profile_crc": f"{t.profile_crc:#010x}" if t else None,
            "zone_set": view.active_zone_set,
            "zones": zones,
            "fences": [{**f, "counts": counts[i]} for i, f in enumerate(fences)],
            "blobs": self.blobs(view),
            "teach": self.teach_info(view),
            "clients": len(self._clients),
            "camera": {**camera_health_dict(health), "cells": list(view.cells)},
            "cell": own.name if own is not None else None,
            "cells": [cams.cell_banner(c) for c in cells],
            "w": 0, "h": 0, "tmin": 0.0, "tmax": 0.0, "seq": None,
        }
        samples = b""
        frame = view.frame
        if frame is not None:
            fh, fw = frame.pixels.shape[:2]
            lo, hi, samples = quantize(frame.pixels)
            header.update(w=int(fw), h=int(fh), tmin=round(lo, 3), tmax=round(hi, 3), seq=int(frame.seq))
        return pack_live(header, samples)

    def status_body(self, snap: GatewaySnapshot) -> dict[str, Any]:
        """/status: the current telegram, the loop's figures, the profile, every publisher's stats, and every
        camera (stream health, cells, active zone set, teach-in) and cell (addresses, zones, telegram)."""
        return {
            **status_dict(snap),
            "cameras": [{**camera_health_dict(c.health), "cells": list(c.cells), "zone_set": c.active_zone_set,
                         "shape": list(c.shape), "teach": self.teach_info(c)} for c in cams.camera_views(snap)],
            "cells": [cell_dict(c) for c in cams.cell_views(snap)],
            "clients": len(self._clients),
            "teach": self.teach_info(snap),
            "degraded": self.degraded(),
        }

    # --- access -----------------------------------------------------------------------------------

    def _presented_token(self, request: web.Request) -> str:
        auth = request.headers.get("Authorization", "")
        if auth.lower().startswith("bearer "):
            return auth[7:].strip()
        return (request.headers.get("X-Gateway-Token") or request.query.get("token")
                or request.cookies.get(COOKIE) or "")

    def _token_ok(self, request: web.Request) -> bool:
        if self._digest is None:
            return True
        presented = hashlib.sha256(self._presented_token(request).encode()).digest()
        return hmac.compare_digest(presented, self._digest)

    @staticmethod
    def _local_health_probe(request: web.Request) -> bool:
        """/healthz asked from this host (the Docker HEALTHCHECK, whose profile may not carry the token)."""
        return request.path == "/healthz" and request.method in ("GET", "HEAD") and is_loopback(request.remote or "")

    def can_write(self, request: web.Request) -> bool:
        return self._token_ok(request)

    def _host_ok(self, request: web.Request) -> bool:
        host = request.headers.get("Host")
        return host is None or host_allowed(host_name(host), self.allowed_hosts, self.wildcard_bind)

    def _origin_ok(self, request: web.Request) -> bool:
        """No Origin (not a browser), or an Origin that is this very gateway as the Host header names it."""
        origin = request.headers.get("Origin")
        if origin is None:
            return True
        scheme, sep, authority = origin.partition("://")
        if not sep or scheme not in ("http", "https"):
            return False
        host = request.headers.get("Host", "")
        return authority.lower() == host.lower() and host_allowed(host_name(authority), self.allowed_hosts,
                                                                  self.wildcard_bind)

    def _refuse(self, status: int, error: str, **headers: str) -> web.Response:
        self.rejected += 1
        return web.json_response({"ok": False, "error": error}, status=status, headers=headers or None)

    @web.middleware
    async def _guard(self, request: web.Request, handler: Handler) -> web.StreamResponse:
        self.requests += 1
        if not self._host_ok(request):
            return self._refuse(421, f"Host {request.headers.get('Host')!r} does not name this gateway "
                                     "(web.allowed_hosts); refused against DNS rebinding")
        if self.token_everywhere and not self._token_ok(request) and not self._local_health_probe(request):
            return self._refuse(401, "a token is required (web.token_sha256 / web.token_file)",
                                **{"WWW-Authenticate": 'Bearer realm="thermal-gateway"'})
        if request.method not in ("GET", "HEAD"):
            if not self._origin_ok(request):
                return self._refuse(403, f"cross-origin write from {request.headers.get('Origin')} refused")
            if request.content_type != "application/json" or not request.headers.get(CLIENT_HEADER):
                return self._refuse(415, f"a write must be a JSON request (Content-Type: application/json) with"
                                         f" the {CLIENT_HEADER} header")
            if not self.can_write(request):
                return self._refuse(403, "read-only: writing needs the token")
        response: web.StreamResponse
        try:
            response = await handler(request)
        except RecursionError:
            response = web.json_response({"ok": False, "error": "the request is nested too deeply"}, status=400)
        if self.token_set and request.query.get("token") and self._token_ok(request):
            response.set_cookie(COOKIE, request.query["token"], httponly=True, samesite="Strict")
        return response

    # --- application ------------------------------------------------------------------------------

    def _build_app(self) -> web.Application:
        app = web.Application(middlewares=[self._guard], client_max_size=MAX_BODY)
        r = app.router
        r.add_get("/", self.index)
        r.add_get("/favicon.ico", self.favicon)
        r.add_get("/healthz", self.healthz)
        r.add_get("/status", self.status)
        r.add_get("/metrics", self.metrics_text)
        r.add_get("/events.csv", self.events_csv)
        r.add_get("/api/events", self.events_json)
        r.add_get("/api/config", self.config)
        r.add_get("/api/min_distance", self.min_distance)
        r.add_get("/api/canopen", self.canopen)
        r.add_post("/api/zones/validate", self.zones_validate)
        r.add_post("/api/zones/apply", self.zones_apply)
        r.add_post("/api/reset", self.reset)
        r.add_post("/api/teach", self.teach)
        r.add_get("/ws", self.live)
        r.add_static("/static/", STATIC_DIR, show_index=False, append_version=False)
        return app

    async def index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-store"})

    async def favicon(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC_DIR / "favicon.svg", headers={"Content-Type": "image/svg+xml"})

    def degraded(self) -> list[str]:
        """Why the gateway works but not fully (it still protects): the event log cannot be written."""
        ev = self.events.stats()
        if ev.persist_ok:
            return []
        detail = ev.last_write_error
        return [f"the event log cannot be written ({ev.write_errors} write errors"
                f"{': ' + detail if detail else ''}, {ev.dropped_events} events lost)"]

    async def healthz(self, request: web.Request) -> web.Response:
        snap = self.view.snapshot()
        # the longest frame timeout of its cameras (a profile of today: safety.frame_timeout_s)
        limit = max(c.frame_timeout_s for c in cams.layout(snap.profile).cameras)
        ok, age = healthy(snap.stats.last_publish, limit, time.monotonic())
        t = snap.telegram
        degraded = self.degraded() if ok else []
        body = {"healthy": ok, "status": "unhealthy" if not ok else "degraded" if degraded else "ok",
                "degraded": degraded, "last_publish_age_s": None if age is None else round(age, 3),
                "limit_s": 2.0 * limit, "state": SafetyState(t.state).name if t else "STOP"}
        return web.json_response(body, status=200 if ok else 503)

    async def status(self, request: web.Request) -> web.Response:
        return web.json_response(self.status_body(self.view.snapshot()), dumps=_dumps)

    async def metrics_text(self, request: web.Request) -> web.Response:
        return web.Response(body=self.metrics.render(), headers={"Content-Type": CONTENT_TYPE})

    async def _filtered_events(self, request: web.Request, history: bool = False) -> list[dict[str, Any]]:
        """Recent events (in memory), or with `history` the whole persisted log read off the loop."""
        try:
            limit = int(request.query.get("limit", "1000" if not history else "0"))
        except ValueError:
            raise web.HTTPBadRequest(text="limit: expected an integer") from None
        log_ = self.events
        path = log_.path
        if history and path is not None:
            def read() -> list[dict[str, Any]]:
                log_.flush()
                if path.is_dir():
                    raise IsADirectoryError(f"logging.event_log: {path} is a directory, not a file")
                return list(read_events(path))
            try:
                events = await asyncio.get_running_loop().run_in_executor(None, read)
            except (OSError, ValueError) as err:
                raise web.HTTPBadRequest(text=f"the event log cannot be read: {err}") from None
        else:
            events = list(log_.recent())
        return filter_events(events, request.query.get("kind", ""), request.query.get("q", ""), limit)

    async def events_json(self, request: web.Request) -> web.Response:
        try:
            offset = max(0, int(request.query.get("offset", "0")))
            page_size = int(request.query.get("page_size", "0"))
        except ValueError:
            return web.json_response({"error": "offset, page_size: expected integers"}, status=400)
        events = await self._filtered_events(request)
        total = len(events)
        if page_size > 0:  # newest first in pages: offset 0 is the newest page
            end = max(0, total - offset)
            events = events[max(0, end - page_size):end]
        kinds = sorted({str(e.get("kind")) for e in self.events.recent()})
        return web.json_response({"events": events, "kinds": kinds, "total": total, "offset": offset},
                                 dumps=_dumps)

    async def events_csv(self, request: web.Request) -> web.Response:
        return web.Response(text=events_csv(await self._filtered_events(request, history=True)),
                            content_type="text/csv",
                            headers={"Content-Disposition": 'attachment; filename="events.csv"'})

    async def config(self, request: web.Request) -> web.Response:
        """The page's configuration; `?camera=NAME` makes the camera keys (zone sets, zones, fences, frame
        size, mounting, teach-in, ISO 13855 figures) those of that camera (default: the first)."""
        snap = self.view.snapshot()
        profile = snap.profile
        try:
            view = cams.find_camera(snap, request.query.get("camera"))
        except cams.NotFound as err:
            return web.json_response({"ok": False, "error": str(err)}, status=err.status)
        cam_profile = cams.camera_profile(profile, view.health.name)
        h, w = view.shape
        try:
            zone_sets = self.zone_sets(cam_profile, view.shape)
        except (ProfileError, ValueError) as err:  # a profile that validated but cannot be drawn: said, not hidden
            log.exception("web: the zone sets of profile %s cannot be drawn", profile.name)
            return web.json_response({"ok": False, "error": f"the zone sets cannot be drawn: {err}"}, status=500)
        cells = cams.cell_views(snap)
        own = next((c for c in cells if c.name in view.cells), None)
        t = own.telegram if own is not None else snap.telegram
        regs = t.registers() if t else [0] * REGISTER_COUNT
        block = [{"name": f.name, "address": f.address, "words": f.words, "meaning": f.meaning,
                  "value": regs[f.address:f.address + f.words]} for f in STATUS_BLOCK]
        mounting = cam_profile.mounting
        body = {
            "profile": redacted(profile.resolved()),
            "crc32": f"{snap.identity.crc32:#010x}",
            "profile_path": snap.identity.path,
            "camera": view.health.name,
            "cameras": [{"index": c.health.index, "name": c.health.name, "cells": list(c.cells),
                         "width": c.shape[1], "height": c.shape[0], "zone_set": c.active_zone_set}
                        for c in cams.camera_views(snap)],
            "cells": [{**cams.cell_banner(c), "zones": [{"name": n, "role": r} for n, r in
                                                        zip(c.zone_names, c.zone_roles, strict=False)]}
                      for c in cells],
            "zone_set": view.active_zone_set,
            "zones": self.zones(view),
            "zone_sets": zone_sets,
            "fences": fence_outlines(cam_profile, w, h),
            "width": w, "height": h,
            "can_write": self.can_write(request),
            "token_set": self.token_set,
            "status_block": block,
            "modbus": modbus_map(),
            "canopen": canopen_map(snap, own),
            "faults": [{"bit": int(i.fault).bit_length() - 1, "name": str(i.fault.name).lower(), "title": i.title,
                        "meaning": i.meaning, "emcy": f"{i.emcy_code:#06x}"} for i in FAULTS],
            "iso13855": {"k_mm_s": iso13855.K_MM_S, "c_min_mm": iso13855.C_MIN_MM,
                         "frame_period_s": self.frame_period_s(snap, view),
                         "processing_p99_s": self.processing_p99_s(snap)},
            "mounting": _plain(mounting.model_dump()) if mounting is not None else None,
            "floor_homography": floor_homography(cam_profile, (h, w)),
            "roles": list(ROLE_ORDER),
            "teach": self.teach_info(view),
            "teach_confirmation": TEACH_CONFIRMATION,
            "limits": {"polygon_points": MAX_POLYGON_POINTS, "zones": MAX_ZONES, "fences": MAX_FENCES},
        }
        return web.json_response(body, dumps=_dumps)

    async def canopen(self, request: web.Request) -> web.Response:
        """The TPDO view of one cell's node: `?cell=NAME` (default: the first cell)."""
        snap = self.view.snapshot()
        try:
            cell = cams.find_cell(snap, request.query.get("cell") or cams.cell_views(snap)[0].name)
        except cams.NotFound as err:
            return web.json_response({"ok": False, "error": str(err)}, status=err.status)
        return web.json_response(canopen_map(snap, cell))

    async def min_distance(self, request: web.Request) -> web.Response:
        """ISO 13855 S (parallel approach) from the measured response, and optionally the zone check."""
        q = request.query
        snap = self.view.snapshot()

        def number(name: str, default: float | None = None) -> float | None:
            text = q.get(name, "").strip()
            if not text:
                return default
            try:
                return float(text)
            except ValueError:
                raise iso13855.Iso13855Error(f"{name}: {text!r} is not a number") from None

        try:
            camera = cams.find_camera(snap, q.get("camera"))
        except cams.NotFound as err:
            return web.json_response({"error": str(err)}, status=err.status)
        try:
            stop_ms = number("stopping_time_ms")
            inputs = iso13855.Inputs(
                frame_period_s=self.frame_period_s(snap, camera), processing_p99_s=self.processing_p99_s(snap),
                stopping_time_s=None if stop_ms is None else stop_ms / 1000.0,
                plc_poll_s=(number("plc_poll_ms", 0.0) or 0.0) / 1000.0,
                plc_cycle_s=(number("plc_cycle_ms", 0.0) or 0.0) / 1000.0,
                height_mm=number("height_mm", 0.0) or 0.0,
                k_mm_s=number("k_mm_s", iso13855.K_MM_S) or 0.0)
            result = iso13855.minimum_distance(inputs).to_dict()
            result.update(frame_period_s=inputs.frame_period_s, processing_p99_s=inputs.processing_p99_s)
            hx, hy = number("hazard_x_m"), number("hazard_y_m")
            if hx is not None and hy is not None:
                result["zones"] = self._zone_distances(snap, camera, (hx, hy), result["s_mm"], q.get("zone_set"))
        except iso13855.Iso13855Error as err:
            return web.json_response({"error": str(err)}, status=400)
        result["note"] = "Supplementary, non-certified sensor: for commissioning only, not a safety calculation."
        return web.json_response(result)

    @staticmethod
    def _zone_distances(snap: GatewaySnapshot, camera: CameraView, hazard: tuple[float, float], s_mm: float,
                        zone_set: str | None) -> list[dict[str, Any]]:
        profile = cams.camera_profile(snap.profile, camera.health.name)
        h, w = camera.shape
        hm = floor_homography(profile, (h, w))
        if hm is None:
            raise iso13855.Iso13855Error("mounting: the distance check needs the camera's mounting geometry "
                                         "(profile key `mounting`)")
        index = camera.active_zone_set if not zone_set else int(zone_set) if zone_set.isdigit() else -1
        if not 0 <= index < len(profile.zone_set_list()):
            raise iso13855.Iso13855Error(f"zone_set: {zone_set!r} does not exist")
        out = []
        for z in zone_outlines(profile, index, w, h):
            if z["role"] != "protective":
                continue
            floor = [apply_homography(hm, x, y) for x, y in z["points"]]
            out.append({"zone": z["name"], **iso13855.check_zone(floor, hazard, s_mm)})
        return out

    # --- reset and teach-in -----------------------------------------------------------------------

    async def _json_body(self, request: web.Request) -> dict[str, Any]:
        try:
            text = await request.text()
            body = json.loads(text) if text.strip() else {}
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise web.HTTPBadRequest(text="the request body must be JSON") from None
        except RecursionError:
            raise web.HTTPBadRequest(text="the request body is nested too deeply") from None
        if not isinstance(body, dict):
            raise web.HTTPBadRequest(text="the request body must be a JSON object")
        return body

    async def reset(self, request: web.Request) -> web.Response:
        """The reset button of one cell (`{"cell": name or index}`, optional with one cell): the same
        preconditions and refusal reasons as Modbus coil 0 of that cell's unit id."""
        body = await self._json_body(request)
        try:
            cell = cams.find_cell(self.view.snapshot(), body.get("cell"))
            commands = self.commands.cell(cell.index)
        except (cams.NotFound, IndexError) as err:
            status = err.status if isinstance(err, cams.NotFound) else 404
            return web.json_response({"ok": False, "error": str(err)}, status=status)
        refusal = commands.reset_refusal()
        if refusal:
            return web.json_response({"ok": False, "cell": cell.name, "error": refusal}, status=409)
        commands.request_reset("web")
        return web.json_response({"ok": True, "cell": cell.name, "message": "reset requested"}, status=202)

    async def teach(self, request: web.Request) -> web.Response:
        """Teach-in start/cancel of one camera (`{"camera": name}`, optional with one camera); starting
        requires the requester's confirmation that the cell is empty."""
        body = await self._json_body(request)
        action = body.get("action")
        if action not in ("start", "cancel"):
            return web.json_response({"ok": False, "error": "action: expected 'start' or 'cancel'"}, status=400)
        try:
            camera = cams.find_camera(self.view.snapshot(), body.get("camera"), "teach")
            commands = self.commands.camera(camera.health.name)
        except (cams.NotFound, KeyError) as err:
            status = err.status if isinstance(err, cams.NotFound) else 404
            return web.json_response({"ok": False, "error": str(err)}, status=status)
        name = camera.health.name
        if action == "start":
            if body.get("confirm_empty") is not True:
                return web.json_response({"ok": False, "error": "confirm_empty: a teach-in needs the confirmation "
                                          f"that {TEACH_CONFIRMATION} (\"confirm_empty\": true)"}, status=400)
            refusal = commands.teach_refusal()
            if refusal:
                return web.json_response({"ok": False, "camera": name, "error": refusal}, status=409)
        elif not camera.teach.running:
            return web.json_response({"ok": False, "camera": name, "error": "no teach-in is running"}, status=409)
        commands.request_teach(action, "web")
        return web.json_response({"ok": True, "action": action, "camera": name,
                                  "message": f"teach-in {action} requested"}, status=202)

    # --- zone editor ------------------------------------------------------------------------------

    @staticmethod
    def _editor_zones(raw: Any, old_zones: list[dict[str, Any]]) -> list[Any]:
        if not isinstance(raw, list):
            raise ProfileError("zones: expected a list of zones")
        by_name = {z.get("name"): z for z in old_zones if isinstance(z, dict)}
        out: list[Any] = []
        for z in raw:
            if not isinstance(z, dict):
                out.append(z)  # let the schema name the problem
                continue
            keep = {k: v for k, v in by_name.get(z.get("name"), {}).items()
                    if k not in ("polygon", "rect", "normalized", "name", "role") and v is not None}
            zone = {"name": z.get("name"), "role": z.get("role"), **keep}
            zone["polygon"] = z.get("polygon", z.get("points"))
            out.append(zone)
        return out

    def _propose(self, body: dict[str, Any], profile: Profile, zone_set: int, shape: tuple[int, int],
                 camera: str = "", shapes: Mapping[str, tuple[int, int]] | None = None) -> _Proposal:
        """Build and check the proposed profile (runs in a worker thread, never on the gateway's loop): the
        zones of one zone set of one camera (its section of `cameras:`, or the top-level keys of a
        one-camera profile), checked like a file, then the start-up layout check (every camera on its frame
        size, `shapes`; every cell's zone sets) and what the edit does to that camera's protection."""
        from gateway.layout import check_cells_layout  # late: the layout check needs the detectors
        from gateway.protection import protection_changes

        camera = camera or cams.camera_names(profile)[0]
        section = cams.camera_section(profile, camera)
        old_camera = cams.camera_profile(profile, camera)
        data = profile.resolved()
        target = data if section is None else data["cameras"][section]
        sets = old_camera.zone_set_list()
        old = [z.model_dump(mode="json") for z in sets[zone_set].zones]
        zones = self._editor_zones(body.get("zones"), old)
        set_zones(target, zone_set, zones)
        fences = body.get("fences")
        if fences is not None:
            target["fences"] = fences
        masks = body.get("masks")
        if masks is not None:
            set_masks(target, zone_set, masks)
        new = profile_from_dict(data, "zone editor")
        new_camera = cams.camera_profile(new, camera)
        check_cells_layout(new, {**(shapes or {}), camera: shape})
        diff = protection_changes(old_camera, new_camera, shape)
        return _Proposal(new=new, zones=zones, fences=fences, masks=masks, zone_set=zone_set,
                         base_crc=profile.crc32(), lost=list(diff.lost), changes=list(diff.changes),
                         protective_changed=bool(diff.protective_changed), camera=camera, section=section)

    async def zones_validate(self, request: web.Request) -> web.Response:
        body = await self._json_body(request)
        problems = editor_input_problems(body)  # refused before anything is parsed: bounded time and memory
        if problems:
            return web.json_response({"ok": False, "errors": problems}, status=422)
        snap = self.view.snapshot()
        profile = snap.profile
        try:
            camera = cams.find_camera(snap, body.get("camera"), "edit")
            name = camera.health.name
            cams.camera_index(profile, name)  # the profile has it too
        except cams.NotFound as err:
            return web.json_response({"ok": False, "errors": [{"path": "camera", "message": str(err)}]},
                                     status=err.status)
        sets = cams.camera_profile(profile, name).zone_set_list()
        zone_set = body.get("zone_set", camera.active_zone_set)
        if not isinstance(zone_set, int) or isinstance(zone_set, bool) or not 0 <= zone_set < len(sets):
            return web.json_response({"ok": False, "errors": [
                {"path": "zone_set", "message": f"zone set {zone_set!r} does not exist (0..{len(sets) - 1})"}]},
                status=422)
        if sets[zone_set].preset:
            return web.json_response({"ok": False, "errors": [
                {"path": f"zone_sets[{zone_set}].preset", "message": f"zone set {zone_set} uses the preset "
                 f"{sets[zone_set].preset!r}; edit it in the profile file"}]}, status=422)
        loop = asyncio.get_running_loop()
        try:
            shapes = {c.health.name: c.shape for c in cams.camera_views(snap)}
            entry = await loop.run_in_executor(None, self._propose, body, profile, zone_set, camera.shape, name,
                                               shapes)
        except ProfileError as err:
            return web.json_response({"ok": False, "errors": error_list(err)}, status=422)
        except (IndexError, KeyError, TypeError, ValueError) as err:
            return web.json_response({"ok": False, "errors": [{"path": "zones", "message": str(err)}]}, status=422)
        except RecursionError:
            return web.json_response({"ok": False, "error": "the request is nested too deeply"}, status=400)
        now = time.monotonic()
        self._proposals = {k: v for k, v in self._proposals.items() if now - v.t < PROPOSAL_TTL_S}
        while len(self._proposals) >= MAX_PROPOSALS:  # the oldest validated edit gives way
            self._proposals.pop(next(iter(self._proposals)))
        proposal = secrets.token_hex(8)
        entry.t = now
        self._proposals[proposal] = entry
        return web.json_response({"ok": True, "proposal": proposal, "crc32": f"{entry.new.crc32():#010x}",
                                  "current_crc32": f"{profile.crc32():#010x}", "zone_set": zone_set,
                                  "camera": name,
                                  "zones": [z["name"] for z in entry.zones if isinstance(z, dict)],
                                  "lost": entry.lost, "needs_confirmation": bool(entry.lost),
                                  "protective_changed": entry.protective_changed,
                                  "saves_to": snap.identity.path})

    async def zones_apply(self, request: web.Request) -> web.Response:
        body = await self._json_body(request)
        key = str(body.get("proposal", ""))
        entry = self._proposals.get(key)
        if entry is None:
            return web.json_response({"ok": False, "error": "unknown or expired proposal: validate first"},
                                     status=409)
        new = entry.new
        snap = self.view.snapshot()
        old = snap.profile
        if old.crc32() != entry.base_crc:
            self._proposals.pop(key, None)
            return web.json_response({"ok": False, "error": "the profile changed since validation: validate again"},
                                     status=409)
        if body.get("crc32") not in (None, f"{new.crc32():#010x}"):
            return web.json_response({"ok": False, "error": "CRC does not match the validated proposal"},
                                     status=409)
        if entry.lost and body.get("confirm_lost") != entry.lost:  # the proposal stays: confirm and retry
            return web.json_response({"ok": False, "lost": entry.lost, "error": "this edit removes protection;"
                                      " confirm exactly the listed losses (confirm_lost) to apply it"}, status=409)
        self._proposals.pop(key, None)
        zone_set = entry.zone_set
        try:
            self.commands.apply_profile(new, self.name)  # pipeline, profile CRC, every publisher
        except ProfileError as err:
            return web.json_response({"ok": False, "error": f"the gateway refused the profile: {err}"}, status=422)
        path = snap.identity.path
        saved, save_error = None, None
        if path:
            try:
                await asyncio.get_running_loop().run_in_executor(
                    None, write_zones_to_file, Path(path), zone_set, entry.zones, entry.fences, entry.masks,
                    entry.section)
                saved = str(path)
            except (OSError, ProfileError, ValueError, IndexError, KeyError, TypeError) as err:
                log.error("web: the applied profile was not saved to %s: %s", path, err)
                save_error = f"applied, but not saved to {path}: {err}"
        self.profile_changes += 1
        self.events.emit("profile_changed", source="web", previous_crc32=f"{old.crc32():#010x}",
                         crc32=f"{new.crc32():#010x}", camera=entry.camera, zone_set=zone_set,
                         zones=[z["name"] for z in entry.zones if isinstance(z, dict)], lost=entry.lost,
                         confirmed=bool(entry.lost), protective_changed=entry.protective_changed,
                         changes=entry.changes, saved_to=saved, error=save_error)
        message = (f"Saved to {saved}." if saved else save_error if save_error
                   else "Applied in memory only: the gateway was started without a profile file.")
        return web.json_response({"ok": True, "crc32": f"{new.crc32():#010x}", "saved_to": saved,
                                  "message": message})

    # --- live view --------------------------------------------------------------------------------

    async def live(self, request: web.Request) -> web.StreamResponse:
        """The live view of one camera (`?camera=NAME`, default the first); each socket is one client of
        web.live_max_clients, whichever camera it watches."""
        if not self._origin_ok(request):  # a page of another site must not watch the cell
            return self._refuse(403, f"live view from {request.headers.get('Origin')} refused")
        try:
            camera = cams.find_camera(self.view.snapshot(), request.query.get("camera")).health.name
        except cams.NotFound as err:
            return self._refuse(err.status, str(err))
        if len(self._clients) >= self.max_clients:
            self.live_refused += 1
            return self._refuse(503, f"the live view serves at most {self.max_clients} clients "
                                     "(web.live_max_clients)")
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=4096, compress=False)  # deflate costs loop time
        sock = request.transport.get_extra_info("socket") if request.transport is not None else None
        if sock is not None:  # a small kernel buffer: a peer that does not read shows up (and goes) in seconds
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, LIVE_SNDBUF)
        await ws.prepare(request)
        client = _LiveClient(ws, self.can_write(request), request.transport, camera)
        self._clients.add(client)
        self.events.emit("web_client", action="connected", peer=request.remote, camera=camera)
        sender = asyncio.create_task(self._send_loop(client))
        client.offer(self.live_message(self.view.snapshot(), camera=camera))
        try:
            async for msg in ws:
                if msg.type in (WSMsgType.ERROR, WSMsgType.CLOSE):
                    break  # the page sends nothing we act on
        finally:
            self._clients.discard(client)
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender
            self.events.emit("web_client", action="disconnected", peer=request.remote, camera=camera)
        return ws

    async def _send_loop(self, client: _LiveClient) -> None:
        while not client.ws.closed:
            await client.wake.wait()
            client.wake.clear()
            message, client.pending = client.pending, None
            if message is None:
                continue
            client.skipped_in_row = 0
            try:
                await client.ws.send_bytes(message)
                client.sent += 1
            except (ConnectionError, RuntimeError):
                return


def _dumps(data: Any) -> str:
    return json.dumps(data, default=str)


# --- definitions shared with the docs ----------------------------------------------------------------

def modbus_map() -> dict[str, Any]:
    """The Modbus register map for the integrator view (gateway.fieldbus.register_map)."""
    from gateway.fieldbus import register_map as rm

    tables = {"coils": rm.COILS, "holding_registers": rm.HOLDING_REGISTERS, "input_registers": rm.INPUT_REGISTERS,
              "discrete_inputs": rm.DISCRETE_INPUTS}
    return {name: [_plain(asdict(p)) for p in points] for name, points in tables.items()}


@functools.cache
def eds_tpdos(node_id: int) -> tuple[PdoMap, ...]:
    """Every TPDO of the EDS (CiA 301: communication 0x1800 + n, mapping 0x1A00 + n), as read for `node_id`."""
    from gateway.fieldbus import eds, pdo

    od = eds.load_object_dictionary(node_id)
    return tuple(pdo.read_map(od, f"TPDO{n + 1}", 0x1800 + n, 0x1A00 + n)
                 for n in range(512) if 0x1800 + n in od and 0x1A00 + n in od)


def tpdo_view(node_id: int, maps: Sequence[PdoMap], payloads: Mapping[str, str] | None) -> list[dict[str, Any]]:
    """Each TPDO of `maps` with byte offsets, objects and their EDS names; with `payloads` (TPDO name -> hex
    of the last one sent, '' = none yet) the payload, each object's value and whether its check value holds."""
    from gateway.fieldbus import eds, pdo

    od = eds.load_object_dictionary(node_id)
    out = []
    for m in maps:
        hex_payload = (payloads or {}).get(m.name)
        payload = bytes.fromhex(hex_payload) if hex_payload else None
        values: dict[tuple[int, int], int] = {}
        short = payload is not None and len(payload) < m.length
        if payload is not None and not short:
            values = pdo.unpack(m, payload)
        entries, offset = [], 0
        for e in m.entries:
            size = e.bits // 8
            try:
                name = eds.od_variable(od, e.index, e.subindex).name
            except KeyError:  # said in the table, not hidden: a mapping the EDS does not describe
                name = "(not in the EDS)"
            entries.append({"bytes": f"{offset}" if size == 1 else f"{offset}-{offset + size - 1}",
                            "object": f"0x{e.index:04X}sub{e.subindex}", "name": name, "bits": e.bits,
                            "value": values.get((e.index, e.subindex))})
            offset += size
        row: dict[str, Any] = {"name": m.name, "cob_id": f"0x{m.cob_id:03X}", "length": m.length,
                               "payload": payload.hex(" ") if payload is not None else None, "entries": entries}
        if payload is not None:
            row["check_ok"] = pdo.check_ok(m, payload, node_id)
        if short:
            row["note"] = f"{len(payload or b'')} bytes sent, the mapping needs {m.length}: values not decoded"
        out.append(row)
    return out


def canopen_map(snap: GatewaySnapshot, cell: CellView | None = None) -> dict[str, Any]:
    """The TPDOs of a cell's node (default: the first cell's) with the last payloads and their values when
    the CANopen node runs (its `CanopenStats`, or with several cells the one of `nodes` of that cell: the
    node ID, NMT state, live mapping and payloads), else the EDS's mapping for the cell's node ID."""
    from gateway.fieldbus.canopen import CanopenStats

    cell = cell if cell is not None else cams.cell_views(snap)[0]
    stats = snap.publishers.get("canopen")
    live = stats if isinstance(stats, CanopenStats) else None
    if live is not None and live.nodes:
        live = next((n for n in live.nodes if n.cell == cell.index), None)
    if live is None:
        node_id = cell.canopen_node_id
        return {"available": True, "live": False, "cell": cell.name, "node_id": node_id, "state": "",
                "tpdos": tpdo_view(node_id, eds_tpdos(node_id), None)}
    maps = live.tpdo_maps or eds_tpdos(live.node_id)
    return {"available": True, "live": True, "cell": cell.name, "node_id": live.node_id, "state": live.nmt_state,
            "tpdos": tpdo_view(live.node_id, maps, dict(live.tpdo_payloads))}


def _plain(v: Any) -> Any:
    """JSON-ready data: mappings, sequences and scalars as they are, anything else as its text."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if isinstance(v, int | float | str | bool) or v is None:
        return v
    return str(v)


def write_zones_to_file(path: Path, zone_set: int, zones: list[dict], fences: list | None = None,
                        masks: list | None = None, camera: int | None = None) -> None:
    """Replace the zones of one set (and the fences / that set's masks when edited) in the profile file, of
    the top-level keys or of `cameras[camera]`, atomically, keeping every other key, the comments and the
    file's mode (ruamel.yaml round trip)."""
    from ruamel.yaml import YAML
    from ruamel.yaml.comments import CommentedMap, CommentedSeq

    read_yaml(path)  # the project's hardened loader first: size cap, no alias expansion bombs
    rt = YAML(typ="rt")
    rt.preserve_quotes = True
    rt.width = 110
    with path.open(encoding="utf-8") as fh:
        raw = rt.load(fh)
    if raw is None:
        raw = CommentedMap()
    if not isinstance(raw, dict):
        raise ProfileError("the profile file is not a mapping", str(path))

    def flow(points: list) -> CommentedSeq:
        seq = CommentedSeq()
        for p in points:
            pt = CommentedSeq([_short(v) for v in p])
            pt.fa.set_flow_style()
            seq.append(pt)
        seq.fa.set_flow_style()
        return seq

    def zone_map(z: dict) -> CommentedMap:
        m = CommentedMap()
        for k, v in z.items():
            m[k] = flow(v) if k == "polygon" and isinstance(v, list) else v
        return m

    top = raw
    if camera is not None:
        listed = raw.get("cameras")
        if not isinstance(listed, list) or not 0 <= camera < len(listed) or not isinstance(listed[camera], dict):
            raise ProfileError(f"cameras[{camera}]: not in the profile file", str(path))
        raw = listed[camera]
    set_zones(raw, zone_set, [zone_map(z) for z in zones])
    if fences is not None:
        raw["fences"] = [CommentedMap({**{k: v for k, v in f.items() if k != "line"}, "line": flow(f["line"])})
                         if isinstance(f, dict) and isinstance(f.get("line"), list) else f for f in fences]
    if masks is not None:
        set_masks(raw, zone_set, [flow(m) if isinstance(m, list) else m for m in masks])
    buf = io.StringIO()
    rt.dump(top, buf)
    text = buf.getvalue()
    mode = stat.S_IMODE(path.stat().st_mode)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        profile_from_dict(read_yaml(Path(tmp)) or {}, str(path))  # never put a file in place that would not load
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def set_masks(data: dict, zone_set: int, masks: list) -> dict:
    """Put `masks` into zone set `zone_set` of raw profile data (set 0 = the top-level `masks`)."""
    return set_in_zone_set(data, zone_set, "masks", masks)


def _short(v: Any) -> Any:
    """A coordinate as written by a person: 12 rather than 12.0, one decimal place for the rest."""
    if isinstance(v, float) and math.isfinite(v):
        r = round(v, 1)
        return int(r) if r == int(r) else r
    return v
