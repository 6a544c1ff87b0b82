"""A real GatewayView for the page tests: a snapshot the test sets, no runtime behind it.

`StaticView` holds one `GatewaySnapshot`; `update(...)` replaces fields (a new profile brings its zones and
identity). The publishers added to `view.publishers` (the web server itself) report their live stats() in
every snapshot, as the runtime's do. `ServerThread` runs one WebServer on its own loop in a thread, for
tests that talk HTTP and WebSocket over 127.0.0.1 as a browser would.

A profile with `cameras:` and `cells:` (tests/web/two-cameras.yaml) gives a snapshot with one `CameraView`
per camera (its zones of set 0, no frame yet) and one `CellView` per cell (no telegram yet), as the
runtime's would; `update_camera(name, ...)` / `update_cell(name, ...)` replace fields of one of them, and
`Commands` then holds one real `GatewayCommands` (own inbox, own refusal) per cell and per camera.
"""

from __future__ import annotations

import asyncio
import dataclasses
import threading
from collections.abc import Callable
from typing import Any

from gateway.cells import camera_profile, layout_of
from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.profile import Profile, ProfileError
from gateway.publisher import PublisherContext
from gateway.view import (
    CameraHealth,
    CameraView,
    CellView,
    GatewayCommands,
    GatewaySnapshot,
    LoopStats,
    ProfileIdentity,
    PublisherStats,
    TeachView,
    ZoneView,
)
from gateway.web.server import WebServer, zone_outlines

TEACH_INFO = {"mode": "optional", "teaching": False, "sha256": None, "crc32": 0, "frames": 0}


def zone_views(profile: Profile, zone_set: int, shape: tuple[int, int]) -> tuple[ZoneView, ...]:
    h, w = shape
    return tuple(ZoneView(i, z["name"], z["role"], tuple((x, y) for x, y in z["points"]))
                 for i, z in enumerate(zone_outlines(profile, zone_set, w, h)))


def identity(profile: Profile, path: str | None = None) -> ProfileIdentity:
    return ProfileIdentity(profile.name, profile.crc32(), 0, None, path)


def teach_view(profile: Profile) -> TeachView:
    return TeachView(False, None, profile.detector.presence.teach_duration_s, 0.0, dict(TEACH_INFO))


def camera_and_cell_views(profile: Profile, shape: tuple[int, int],
                          previous: tuple[CameraView, ...] = ()) -> tuple[tuple[CameraView, ...], tuple[CellView, ...]]:
    """One CameraView per camera of a profile with `cameras:` (zones of its set 0, or of the set it showed
    before) and one CellView per cell (set 0, no telegram); () and () for a profile of today."""
    if not profile.cameras:
        return (), ()
    layout = layout_of(profile)
    plans = layout.plans()
    before = {c.health.name: c for c in previous}
    cameras = []
    for i, cam in enumerate(layout.cameras):
        old = before.get(cam.name)
        zone_set = old.active_zone_set if old is not None else 0
        own = camera_profile(profile, cam.name)
        cameras.append(CameraView(
            health=old.health if old is not None else CameraHealth(index=i, name=cam.name, source_kind=str(
                cam.source.kind)),
            shape=shape, frame=old.frame if old is not None else None, active_zone_set=zone_set,
            zones=zone_views(own, zone_set, shape), blobs=old.blobs if old is not None else (),
            teach=old.teach if old is not None else teach_view(own),
            cells=tuple(p.name for p in plans if cam.name in p.cameras)))
    cells = tuple(CellView(index=i, name=p.name, modbus_unit_id=p.modbus_unit_id, canopen_node_id=p.canopen_node_id,
                           cameras=p.cameras, telegram=None, active_zone_set=0,
                           zone_names=tuple(z.name for z in p.sets[0]), zone_roles=tuple(z.role for z in p.sets[0]))
                  for i, p in enumerate(plans))
    return tuple(cameras), cells


class StaticView:
    """GatewayView whose snapshot the test controls."""

    def __init__(self, profile: Profile, *, shape: tuple[int, int] = (120, 160), path: str | None = None,
                 stats: LoopStats | None = None) -> None:
        self.publishers: list[Any] = []  # objects with `name` and `stats()`: their stats join each snapshot
        self.stats: dict[str, PublisherStats] = {}  # fixed publisher stats (e.g. a CanopenStats built by hand)
        cameras, cells = camera_and_cell_views(profile, shape)
        zones = cameras[0].zones if cameras else zone_views(profile, 0, shape)
        self.snap = GatewaySnapshot(
            now=0.0, telegram=None, profile=profile, identity=identity(profile, path), shape=shape, frame=None,
            active_zone_set=0, zones=zones, blobs=(), teach=teach_view(profile), stats=stats or LoopStats(),
            cameras=cameras, cells=cells)

    def snapshot(self) -> GatewaySnapshot:
        return dataclasses.replace(self.snap, publishers={**{p.name: p.stats() for p in self.publishers},
                                                          **self.stats})

    def camera_health(self) -> tuple[CameraHealth, ...]:
        return tuple(c.health for c in self.snap.cameras)

    def update(self, **changes: Any) -> None:
        """Replace snapshot fields; a new profile (or zone set) also brings its zones and identity (and, with
        `cameras:`, its cameras' zones and its cells)."""
        if "profile" in changes or "active_zone_set" in changes:
            profile = changes.get("profile", self.snap.profile)
            zone_set = changes.get("active_zone_set", self.snap.active_zone_set)
            shape = changes.get("shape", self.snap.shape)
            if profile.cameras:
                cameras, cells = camera_and_cell_views(profile, shape, self.snap.cameras)
                old_cells = {c.name: c for c in self.snap.cells}
                cells = tuple(dataclasses.replace(c, telegram=old_cells[c.name].telegram) if c.name in old_cells
                              else c for c in cells)
                changes.setdefault("cameras", cameras)
                changes.setdefault("cells", cells)
                changes.setdefault("zones", cameras[0].zones)
            else:
                changes.setdefault("zones", zone_views(profile, zone_set, shape))
            changes.setdefault("identity", identity(profile, self.snap.identity.path))
        self.snap = dataclasses.replace(self.snap, **changes)

    def update_camera(self, name: str, **changes: Any) -> None:
        """Replace fields of one camera's CameraView (`health` fields may be given by name: fps=..., ...)."""
        health_fields = {f.name for f in dataclasses.fields(CameraHealth)} - {"index", "name"}
        cameras = []
        for c in self.snap.cameras:
            if c.health.name == name:
                own = {k: changes.pop(k) for k in list(changes) if k in health_fields}
                c = dataclasses.replace(c, health=dataclasses.replace(c.health, **own), **changes)
                if "active_zone_set" in changes and "zones" not in changes:
                    own_profile = camera_profile(self.snap.profile, name)
                    c = dataclasses.replace(c, zones=zone_views(own_profile, c.active_zone_set, c.shape))
            cameras.append(c)
        self.snap = dataclasses.replace(self.snap, cameras=tuple(cameras))

    def update_cell(self, name: str, **changes: Any) -> None:
        """Replace fields of one cell's CellView (e.g. telegram=...); cell 0's telegram is also the
        snapshot's."""
        cells = tuple(dataclasses.replace(c, **changes) if c.name == name else c for c in self.snap.cells)
        first = cells[0].telegram if cells else self.snap.telegram
        self.snap = dataclasses.replace(self.snap, cells=cells, telegram=first)


class Commands(GatewayCommands):
    """GatewayCommands over a real inbox; an applied profile goes into the view (as the runtime's would).
    With `cameras:` in the profile: one GatewayCommands per cell (`cell_commands`, each its own inbox and
    the refusal `refusals[cell name]`) and per camera (`camera_commands`, refusal `refusals[camera name]`)."""

    def __init__(self, view: StaticView, *, reset_refusal: Callable[[], str] | None = None,
                 teach_refusal: Callable[[], str] | None = None, refuse_profile: str = "") -> None:
        self.applied: list[tuple[Profile, str]] = []
        self.refusals: dict[str, str] = {}

        def apply(new: Profile, origin: str) -> None:
            if refuse_profile:  # as the runtime refuses one (ProfileError), e.g. during a teach-in
                raise ProfileError(refuse_profile)
            self.applied.append((new, origin))
            view.update(profile=new)

        def refusal(name: str) -> Callable[[], str]:
            return lambda: self.refusals.get(name, "")

        self.cell_commands = [GatewayCommands(CommandInbox(), reset_refusal=refusal(c.name))
                              for c in view.snap.cells]
        self.camera_commands = {c.health.name: GatewayCommands(CommandInbox(), teach_refusal=refusal(c.health.name))
                                for c in view.snap.cameras}
        super().__init__(CommandInbox(), apply_profile=apply, reset_refusal=reset_refusal,
                         teach_refusal=teach_refusal, cells=self.cell_commands, cameras=self.camera_commands)


def web_server(profile: Profile, *, events: EventLog | None = None, path: str | None = None,
               shape: tuple[int, int] = (120, 160), **commands_options: Any) -> WebServer:
    """A WebServer built from its context as the runtime builds it, over a StaticView (server.view);
    `commands_options` go to Commands (reset_refusal, teach_refusal, refuse_profile)."""
    view = StaticView(profile, shape=shape, path=path)
    commands = Commands(view, **commands_options)
    log = events if events is not None else EventLog(None)
    server = WebServer.from_context(PublisherContext(profile, commands, log, view))
    view.publishers.append(server)
    return server


class ServerThread:
    """One WebServer serving on 127.0.0.1 from its own asyncio loop in a background thread."""

    def __init__(self, server: WebServer) -> None:
        self.server = server
        self.web_port = server.port
        self.loop = asyncio.new_event_loop()
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @property
    def view(self) -> StaticView:
        assert isinstance(self.server.view, StaticView)
        return self.server.view

    @property
    def commands(self) -> Commands:
        assert isinstance(self.server.commands, Commands)
        return self.server.commands

    @property
    def events(self) -> EventLog:
        return self.server.events

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        self.loop.run_until_complete(self.server.start())
        self._started.set()
        self.loop.run_forever()
        self.loop.run_until_complete(self.server.stop())
        self.loop.close()

    def __enter__(self) -> ServerThread:
        self._thread.start()
        if not self._started.wait(10):
            raise AssertionError("the web server did not start within 10 s")
        return self

    def __exit__(self, *exc: object) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(timeout=10)

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.web_port}{path}"

    def on_loop(self, fn: Callable[[], Any]) -> Any:
        """Run fn() on the server's loop and return its result (the server's state is owned by that loop)."""
        async def call() -> Any:
            return fn()
        return asyncio.run_coroutine_threadsafe(call(), self.loop).result(timeout=5)
