"""A real GatewayView for the page tests: a snapshot the test sets, no runtime behind it.

`StaticView` holds one `GatewaySnapshot`; `update(...)` replaces fields (a new profile brings its zones and
identity). The publishers added to `view.publishers` (the web server itself) report their live stats() in
every snapshot, as the runtime's do. `ServerThread` runs one WebServer on its own loop in a thread, for
tests that talk HTTP and WebSocket over 127.0.0.1 as a browser would.
"""

from __future__ import annotations

import asyncio
import dataclasses
import threading
from collections.abc import Callable
from typing import Any

from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.profile import Profile, ProfileError
from gateway.publisher import PublisherContext
from gateway.view import (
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


class StaticView:
    """GatewayView whose snapshot the test controls."""

    def __init__(self, profile: Profile, *, shape: tuple[int, int] = (120, 160), path: str | None = None,
                 stats: LoopStats | None = None) -> None:
        self.publishers: list[Any] = []  # objects with `name` and `stats()`: their stats join each snapshot
        self.stats: dict[str, PublisherStats] = {}  # fixed publisher stats (e.g. a CanopenStats built by hand)
        self.snap = GatewaySnapshot(
            now=0.0, telegram=None, profile=profile, identity=identity(profile, path), shape=shape, frame=None,
            active_zone_set=0, zones=zone_views(profile, 0, shape), blobs=(),
            teach=TeachView(False, None, profile.detector.presence.teach_duration_s, 0.0, dict(TEACH_INFO)),
            stats=stats or LoopStats())

    def snapshot(self) -> GatewaySnapshot:
        return dataclasses.replace(self.snap, publishers={**{p.name: p.stats() for p in self.publishers},
                                                          **self.stats})

    def update(self, **changes: Any) -> None:
        """Replace snapshot fields; a new profile (or zone set) also brings its zones and identity."""
        if "profile" in changes or "active_zone_set" in changes:
            profile = changes.get("profile", self.snap.profile)
            zone_set = changes.get("active_zone_set", self.snap.active_zone_set)
            changes.setdefault("zones", zone_views(profile, zone_set, changes.get("shape", self.snap.shape)))
            changes.setdefault("identity", identity(profile, self.snap.identity.path))
        self.snap = dataclasses.replace(self.snap, **changes)


class Commands(GatewayCommands):
    """GatewayCommands over a real inbox; an applied profile goes into the view (as the runtime's would)."""

    def __init__(self, view: StaticView, *, reset_refusal: Callable[[], str] | None = None,
                 teach_refusal: Callable[[], str] | None = None, refuse_profile: str = "") -> None:
        self.applied: list[tuple[Profile, str]] = []

        def apply(new: Profile, origin: str) -> None:
            if refuse_profile:  # as the runtime refuses one (ProfileError), e.g. during a teach-in
                raise ProfileError(refuse_profile)
            self.applied.append((new, origin))
            view.update(profile=new)

        super().__init__(CommandInbox(), apply_profile=apply, reset_refusal=reset_refusal,
                         teach_refusal=teach_refusal)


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
