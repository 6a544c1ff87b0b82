"""MQTT fleet reporting (paho-mqtt): retained cell state, events (QoS 1, kept on disk), metrics, birth/will.

Information for the plant, never the protective path: `publish()` runs on the frame loop and only stores
the telegram in its cell's slot (O(1)); only a changed state (not the counter) wakes the worker thread,
after the loop iteration's publishing. Every cell (Telegram.cell) has its own state topic; every camera its
health topic, from `GatewayView.camera_health()` sampled on the frame loop once a second. Everything that touches a socket or a file runs in that thread, which sleeps in
select() on the broker's socket (paho's external-loop API) instead of polling, so it wants the GIL only
when there is something to do. A dead or slow broker therefore changes no frame timing
(benchmarks/bench_plant.py measures it).

Topics (docs/plant.md), `<p>` = mqtt.topic_prefix, `<gw>` = the gateway id:
    <p>/<gw>/status                      "online" (birth) / "offline" (last will, or a clean stop), retained
    <p>/<gw>/cells/<cell>/state          state JSON (gateway.fieldbus.plant.cell_state), retained, QoS 1
    <p>/<gw>/cameras/<camera>/health     stream health JSON, retained, QoS 1
    <p>/<gw>/events                      every event-log entry with seq and severity, QoS 1, in order
    <p>/<gw>/metrics                     metrics summary JSON (with every camera's health), retained

Each connection attempt uses a new paho client: nothing of a broken session is carried over, the outbox
alone decides what is (re)sent. Events are at least once: after a reconnect the first unacknowledged
event is sent again, so a subscriber may see a `seq` twice (and drops it).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import random
import select
import socket
import ssl
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import paho.mqtt.client as paho

from gateway.events import EventLog
from gateway.faults import fault_names
from gateway.fieldbus import plant
from gateway.fieldbus.mqtt_outbox import Outbox
from gateway.profile import Profile, ProfileError
from gateway.publisher import PublisherContext
from gateway.telegram import Telegram
from gateway.view import GatewayCommands, GatewayView, PublisherStats

log = logging.getLogger(__name__)

PASSWORD_ENV = "THERMAL_GATEWAY_MQTT_PASSWORD"
WINDOW = 64  # events in flight (sent, not yet acknowledged)
BACKOFF_MIN_S = 0.5
CONNECT_TIMEOUT_S = 5.0
SYNC_INTERVAL_S = 0.2  # the outbox's file and acknowledged position reach the disk this often
IDLE_WAKE_S = 1.0  # with nothing to do the worker still wakes this often (paho's keep-alive, loop_misc)
HEALTH_INTERVAL_S = 1.0  # the cameras' stream health is sampled this often (on the frame loop)
STOP_FLUSH_S = 1.5  # at stop: wait this long at most for the final state, events and `offline` to be acked


def topics(prefix: str, gateway_id: str) -> dict[str, str]:
    """The topic of each message kind of one gateway (cells and cameras: format with the name)."""
    base = f"{prefix}/{gateway_id}"
    return {"status": f"{base}/status", "state": f"{base}/cells/{{cell}}/state",
            "health": f"{base}/cameras/{{camera}}/health", "events": f"{base}/events",
            "metrics": f"{base}/metrics"}


def read_password(profile: Profile) -> str | None:
    """mqtt.password_file, else $THERMAL_GATEWAY_MQTT_PASSWORD, else None (no password)."""
    cfg = profile.mqtt
    if cfg.password_file:
        try:
            return Path(cfg.password_file).read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError) as err:
            raise ProfileError(f"mqtt.password_file: cannot read {cfg.password_file!r}: "
                               f"{getattr(err, 'strerror', None) or err}") from None
    return os.environ.get(PASSWORD_ENV)


def tls_context(profile: Profile) -> ssl.SSLContext:
    tls = profile.mqtt.tls
    ctx = ssl.create_default_context(ssl.Purpose.SERVER_AUTH)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_2
    try:
        if tls.cafile:
            ctx.load_verify_locations(tls.cafile)
        if tls.certfile:
            ctx.load_cert_chain(tls.certfile, tls.keyfile or None)
    except (OSError, ssl.SSLError) as err:
        raise ProfileError(f"mqtt.tls: cannot load the CA or client certificate: "
                           f"{getattr(err, 'strerror', None) or err}") from None
    return ctx


def outbox_dir(profile: Profile) -> Path:
    return Path(profile.mqtt.outbox_dir) if profile.mqtt.outbox_dir else Path(profile.data_dir) / "mqtt"


@dataclass(frozen=True, slots=True)
class MqttStats(PublisherStats):
    """Counters of the MQTT publisher and its outbox."""

    telegrams: int = 0
    state_messages: int = 0
    events_sent: int = 0
    events_acked: int = 0
    connects: int = 0
    disconnects: int = 0
    connect_failures: int = 0
    connected: bool = False
    events_pending: int = 0
    events_dropped: int = 0  # the outbox's bound dropped the oldest (mqtt.outbox_max_events)
    outbox_disk_errors: int = 0


class MqttPublisher:
    """Reports one gateway to an MQTT broker; the worker thread owns the connection and the outbox."""

    name = "mqtt"

    def __init__(self, profile: Profile, commands: GatewayCommands | None = None,
                 events: EventLog | None = None, view: GatewayView | None = None) -> None:
        self.profile = profile
        self.config = profile.mqtt
        self.commands = commands  # MQTT carries no commands into the gateway
        self.events = events
        self.view = view  # camera_health() only, once a second on the frame loop (never the snapshot)
        self.ident = plant.identity(profile)
        self.layout = plant.layout(profile)
        self.topics = topics(self.config.topic_prefix, self.ident.gateway_id)
        self.client_id = f"thermal-gateway-{self.ident.gateway_id}"[:64]
        self.password = read_password(profile)  # ProfileError before any port opens
        self.ssl = tls_context(profile) if self.config.tls.enabled else None
        self.outbox: Outbox | None = None
        self._incoming: deque[dict[str, Any]] = deque()  # events from any thread (deque.append is atomic)
        # per cell (Telegram.cell): the newest telegram, the state signature it had, whether it must go out
        self._latest: dict[int, Telegram] = {}
        self._signature: dict[int, tuple[object, ...]] = {}
        self._dirty: set[int] = set()  # cells whose state changed (set.add and set.pop are atomic)
        self._cameras: tuple[plant.CameraStatus, ...] = ()  # the newest stream health (frame loop timer)
        self._health_timer: asyncio.TimerHandle | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        # the worker sleeps in select() on the broker's socket and this pair: it wakes for traffic, a changed
        # state, an event or a due timer only (no polling: every wake-up wants the GIL of the frame loop)
        self._wake_r: socket.socket | None = None  # made by start(), closed by stop()
        self._wake_w: socket.socket | None = None
        self._poked = False
        self._poke_scheduled = False
        self._sent_health: dict[str, tuple[object, ...]] = {}  # (worker) camera -> signature last sent
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._client: paho.Client | None = None
        self._connected = False
        self._inflight: dict[int, int] = {}  # paho mid -> event seq
        self._sent_upto = 0  # events of the outbox already sent on this connection (position)
        self._acks: deque[int] = deque()  # PUBACKs from paho's callbacks (same thread)
        self._backoff = BACKOFF_MIN_S
        self._counts = dict.fromkeys(("telegrams", "state_messages", "events_sent", "events_acked", "connects",
                                      "disconnects", "connect_failures"), 0)
        self._telegram_times: deque[float] = deque(maxlen=32)

    @classmethod
    def from_context(cls, context: PublisherContext) -> MqttPublisher:
        return cls(context.profile, context.commands, context.events, context.view)

    # --- the publisher interface --------------------------------------------------------------------------
    async def start(self) -> None:
        if not self.config.enabled:
            return
        self._loop = asyncio.get_running_loop()
        self.outbox = await asyncio.to_thread(Outbox, outbox_dir(self.profile), self.config.outbox_max_events)
        if self.events is not None:
            # what this process logged before we started (startup, profile_loaded) goes out first
            self._incoming.extend(self.events.recent)
            self.events.add_listener(self._on_event)
        self._stopping.clear()
        self._wake_r, self._wake_w = socket.socketpair()
        for end in (self._wake_r, self._wake_w):
            end.setblocking(False)
        self._thread = threading.Thread(target=self._run, name="mqtt", daemon=True)
        self._thread.start()
        if self.view is not None:
            self._sample_health()
        log.info("mqtt: reporting to %s:%d as %s (topics %s/%s/...)", self.config.host, self.config.port,
                 self.client_id, self.config.topic_prefix, self.ident.gateway_id)

    def publish(self, telegram: Telegram) -> None:
        """Keep the newest telegram of its cell for the worker: O(1), never waits for the broker. Only a
        changed state wakes the worker, after this loop iteration's publishing (the counter alone is no
        change)."""
        cell = telegram.cell
        self._latest[cell] = telegram
        self._counts["telegrams"] += 1
        if cell == 0:
            self._telegram_times.append(time.monotonic())
        sig = plant.state_signature(telegram)
        if sig != self._signature.get(cell):
            self._signature[cell] = sig
            self._dirty.add(cell)
            loop = self._loop
            if loop is None or loop.is_closed():  # driven without a loop (tests, tools)
                self._poke()
            elif not self._poke_scheduled:
                self._poke_scheduled = True
                loop.call_soon(self._poke_from_loop)

    def apply_profile(self, profile: Profile) -> None:
        self.profile = profile
        self.layout = plant.layout(profile)
        self._dirty.update(self._latest)  # zone names may have changed
        self._poke()

    def linger_s(self) -> float:
        return 0.2 if self._connected else 0.0  # the final STOP is flushed by stop() anyway

    async def stop(self) -> None:
        if self.events is not None:
            self.events.remove_listener(self._on_event)
        if self._health_timer is not None:
            self._health_timer.cancel()
            self._health_timer = None
        if self._thread is None:
            return
        self._stopping.set()
        self._poke()
        await asyncio.to_thread(self._thread.join, STOP_FLUSH_S + CONNECT_TIMEOUT_S)
        if not self._thread.is_alive():  # (a worker still flushing keeps its wake pair)
            for end in (self._wake_r, self._wake_w):
                if end is not None:
                    end.close()
            self._wake_r = self._wake_w = None
        self._thread = None

    def stats(self) -> MqttStats:
        box = self.outbox
        return MqttStats(**self._counts, connected=self._connected,
                         events_pending=len(box) if box is not None else 0,
                         events_dropped=box.dropped if box is not None else 0,
                         outbox_disk_errors=box.disk_errors if box is not None else 0)

    # --- waking the worker (any thread) -----------------------------------------------------------------
    def _poke(self) -> None:
        """Wake the worker: one byte, and none while one is unread (a burst of events is one system call)."""
        wake = self._wake_w
        if self._poked or wake is None:
            return
        self._poked = True
        try:
            wake.send(b"\0")
        except OSError:  # full (it is awake anyway) or closed
            pass

    def _poke_from_loop(self) -> None:
        self._poke_scheduled = False
        self._poke()

    def _sample_health(self) -> None:
        """Every camera's stream health (frame-loop timer, once a second); a changed one wakes the worker."""
        self._take_health()
        loop = self._loop
        if loop is not None and not loop.is_closed() and self._thread is not None:
            self._health_timer = loop.call_later(HEALTH_INTERVAL_S, self._sample_health)

    def _take_health(self) -> None:
        view = self.view
        if view is None:
            return
        old = self._cameras
        self._cameras = plant.camera_statuses(self.layout, view.camera_health())
        if [c.signature() for c in old] != [c.signature() for c in self._cameras]:
            self._poke()

    def _on_event(self, event: dict[str, Any]) -> None:
        self._incoming.append(event)
        self._poke()

    # --- worker thread ----------------------------------------------------------------------------------
    def _wait(self, client: paho.Client | None, timeout: float) -> None:
        """Sleep until broker traffic, a poke or the timeout; then let paho read, write and keep alive
        (its external-loop API: loop_read / loop_write / loop_misc)."""
        sock = client.socket() if client is not None else None
        wake = self._wake_r
        rlist: list[Any] = [wake] if wake is not None else []
        wlist: list[Any] = []
        pending = 0
        if client is not None and sock is not None:
            rlist.append(sock)
            if client.want_write():
                wlist.append(sock)
            if isinstance(sock, ssl.SSLSocket):
                pending = sock.pending()  # TLS bytes already read from the socket, not yet by paho
        try:
            readable = select.select(rlist, wlist, [], 0.0 if pending else max(0.0, timeout))[0]
        except (OSError, ValueError):  # the socket was closed under us: paho reports the loss below
            readable = []
        if wake is not None and wake in readable:
            self._poked = False  # first: a poke after this line writes a new byte
            with contextlib.suppress(OSError):
                wake.recv(4096)
        if client is None or sock is None:
            return
        if sock in readable or pending:
            if client.loop_read() != paho.MQTT_ERR_SUCCESS or client.socket() is None:
                self._lost(client)
                return
        if client.want_write() and client.loop_write() != paho.MQTT_ERR_SUCCESS:
            self._lost(client)
            return
        if client.loop_misc() != paho.MQTT_ERR_SUCCESS:
            self._lost(client)

    def _lost(self, client: paho.Client) -> None:
        if self._client is client:  # on_disconnect did not run (a socket error paho only returned)
            self._on_disconnect(client, None, None, "connection lost", None)

    def _run(self) -> None:
        next_attempt = 0.0
        next_state = next_metrics = next_sync = 0.0
        while True:
            stopping = self._stopping.is_set()
            self._take_events()
            now = time.monotonic()
            if self._client is None and not stopping and now >= next_attempt:
                if not self._connect():
                    next_attempt = time.monotonic() + self._backoff * random.uniform(0.8, 1.2)
                    self._backoff = min(self._backoff * 2, self.config.reconnect_max_s)
            client = self._client
            if client is not None:
                self._handle_acks()
                if self._connected:
                    every = now >= next_state  # all cells and cameras again, changed or not
                    if every:
                        next_state = now + self.config.state_interval_s
                    self._send_states(every)
                    self._send_health(every)
                    if now >= next_metrics:
                        next_metrics = now + self.config.metrics_interval_s
                        self._send(self.topics["metrics"], self._metrics(), retain=True)
                    self._send_events()
            if stopping:
                self._finish()
                return
            box = self.outbox
            if box is not None and now >= next_sync and box.unsynced():
                next_sync = now + SYNC_INTERVAL_S
                box.sync()
            # sleep until the next thing that is due (the keep-alive is paho's: loop_misc at least every second)
            due = [now + IDLE_WAKE_S]
            if client is None:
                due.append(next_attempt)
            elif self._connected:
                due += [next_state, next_metrics]
                if self._dirty or self._health_due():
                    due.append(now)
            if box is not None and box.unsynced():
                due.append(next_sync)
            if self._incoming:
                due.append(now)
            self._wait(self._client, min(due) - time.monotonic())
            if client is not None and self._client is None:  # disconnected while waiting
                next_attempt = time.monotonic() + self._backoff * random.uniform(0.8, 1.2)
                self._backoff = min(self._backoff * 2, self.config.reconnect_max_s)

    def _take_events(self) -> None:
        box = self.outbox
        if box is None:
            return
        while self._incoming:
            event = self._incoming.popleft()
            box.append(lambda seq, e=event: self._event_payload(seq, e))

    def _event_payload(self, seq: int, event: dict) -> bytes:
        body = {"seq": seq, "gateway": self.ident.gateway_id, "severity": plant.event_severity(event), **event,
                "cell": self.layout.cell_name(event.get("cell"))}
        return json.dumps(body, default=str, ensure_ascii=False).encode("utf-8")

    def _new_client(self) -> paho.Client:
        client = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id=self.client_id, clean_session=True,
                             protocol=paho.MQTTv311)
        if self.config.username:
            client.username_pw_set(self.config.username, self.password)
        if self.ssl is not None:
            client.tls_set_context(self.ssl)
        client.will_set(self.topics["status"], b"offline", qos=1, retain=True)
        client.max_inflight_messages_set(WINDOW + 8)
        client.max_queued_messages_set(0)
        client.connect_timeout = CONNECT_TIMEOUT_S
        client.on_connect = self._on_connect
        client.on_disconnect = self._on_disconnect
        client.on_publish = self._on_publish
        return client

    def _connect(self) -> bool:
        client = self._new_client()
        try:
            client.connect(self.config.host, self.config.port, keepalive=self.config.keepalive_s)
        except (OSError, ssl.SSLError, ValueError) as err:
            self._counts["connect_failures"] += 1
            if self._counts["connect_failures"] in (1, 10) or self._counts["connect_failures"] % 100 == 0:
                log.warning("mqtt: cannot connect to %s:%d: %s (retrying with back-off)", self.config.host,
                            self.config.port, err)
            return False
        self._client = client
        return True

    def _on_connect(self, client, userdata, flags, reason_code, properties) -> None:
        if reason_code.is_failure:
            self._counts["connect_failures"] += 1
            log.warning("mqtt: broker refused the connection: %s", reason_code)
            client.disconnect()
            return
        self._connected = True
        self._counts["connects"] += 1
        self._backoff = BACKOFF_MIN_S
        self._inflight.clear()
        self._sent_upto = 0  # everything not acknowledged is sent again, in order
        self._dirty.update(self._latest)
        self._sent_health.clear()
        client.publish(self.topics["status"], b"online", qos=1, retain=True)
        log.info("mqtt: connected to %s:%d", self.config.host, self.config.port)

    def _on_disconnect(self, client, userdata, flags, reason_code, properties) -> None:
        if self._connected:
            self._counts["disconnects"] += 1
            log.warning("mqtt: disconnected from the broker (%s)", reason_code)
        self._connected = False
        self._inflight.clear()
        self._acks.clear()
        self._client = None

    def _on_publish(self, client, userdata, mid, reason_code, properties) -> None:
        seq = self._inflight.pop(mid, None)
        if seq is not None:
            self._acks.append(seq)

    def _handle_acks(self) -> None:
        box = self.outbox
        while self._acks and box is not None:
            seq = self._acks.popleft()
            before = len(box)
            box.ack(seq)
            done = before - len(box)
            self._sent_upto = max(0, self._sent_upto - done)
            self._counts["events_acked"] += done

    def _send(self, topic: str, body: dict, retain: bool = False, qos: int = 1) -> int | None:
        client = self._client
        if client is None:
            return None
        info = client.publish(topic, json.dumps(body, default=str).encode("utf-8"), qos=qos, retain=retain)
        return info.mid if info.rc == paho.MQTT_ERR_SUCCESS else None

    def _send_state(self, t: Telegram) -> None:
        cell = self.layout.cell(t.cell)
        if cell is None:  # a cell the profile does not have (a telegram of a replaced profile)
            return
        body = plant.cell_state(t, cell, gateway_id=self.ident.gateway_id, ts=time.time())
        if self._send(self.topics["state"].format(cell=cell.name), body, retain=True) is not None:
            self._counts["state_messages"] += 1

    def _send_states(self, every: bool) -> None:
        """The state of every cell whose state changed (every cell when `every`)."""
        cells = set(self._latest) if every else set()
        while self._dirty:
            cells.add(self._dirty.pop())
        for index in sorted(cells):
            t = self._latest.get(index)
            if t is not None:
                self._send_state(t)

    def _camera_states(self) -> tuple[plant.CameraStatus, ...]:
        """Every camera's stream health: from the view (sampled on the frame loop; here when there is no
        running loop), or without a view from the telegram of each camera's first cell."""
        if self.view is not None:
            loop = self._loop
            if loop is None or loop.is_closed():
                self._take_health()
            return self._cameras
        out = []
        for cam in self.layout.cameras:
            cell = next((c for c in self.layout.cells if cam.name in c.cameras), None)
            t = self._latest.get(cell.index) if cell is not None else None
            if t is not None:
                out.append(plant.CameraStatus(cam.name, plant.camera_health(t), round(self._rate(), 1),
                                              t.frame_age_ms, self._counts["telegrams"], 0,
                                              tuple(fault_names(t.fault_bits & plant.CAMERA_FAULTS)), True, "",
                                              cam.cells))
        return tuple(out)

    def _health_due(self) -> bool:
        return any(self._sent_health.get(c.camera) != c.signature() for c in self._cameras)

    def _send_health(self, every: bool) -> None:
        for status in self._camera_states():
            sig = status.signature()
            if every or self._sent_health.get(status.camera) != sig:
                if self._send(self.topics["health"].format(camera=status.camera),
                              {**status.as_dict(), "ts": round(time.time(), 3)}, retain=True) is not None:
                    self._sent_health[status.camera] = sig

    def _send_events(self) -> None:
        box = self.outbox
        client = self._client
        if box is None or client is None:
            return
        room = WINDOW - len(self._inflight)
        if room <= 0:
            return
        for seq, payload in box.pending(self._sent_upto, room):
            info = client.publish(self.topics["events"], payload, qos=1)
            if info.rc != paho.MQTT_ERR_SUCCESS:
                return
            self._inflight[info.mid] = seq
            self._sent_upto += 1
            self._counts["events_sent"] += 1

    def _rate(self) -> float:
        times = self._telegram_times
        return (len(times) - 1) / (times[-1] - times[0]) if len(times) >= 2 and times[-1] > times[0] else 0.0

    def _metrics(self) -> dict:
        rate = self._rate()
        box = self.outbox
        return {"gateway": self.ident.gateway_id, "serial": self.ident.serial, "version": self.ident.software_revision,
                "telegram_rate": round(rate, 2), "telegrams": self._counts["telegrams"],
                "events_sent": self._counts["events_sent"], "events_pending": len(box) if box else 0,
                "events_dropped": box.dropped if box else 0, "reconnects": max(0, self._counts["connects"] - 1),
                "cells": [c.name for c in self.layout.cells],
                "cameras": [c.as_dict() for c in self._camera_states()], "ts": round(time.time(), 3)}

    def _finish(self) -> None:
        """At stop: the final state, pending events and `offline`, each acknowledged, then disconnect."""
        client = self._client
        box = self.outbox
        if client is not None and self._connected:
            for t in list(self._latest.values()):
                self._send_state(t)
            deadline = time.monotonic() + STOP_FLUSH_S
            self._take_events()
            while time.monotonic() < deadline and self._client is not None:
                self._send_events()
                client.loop(timeout=0.02)
                self._handle_acks()
                if box is None or len(box) == 0:
                    break
            info = client.publish(self.topics["status"], b"offline", qos=1, retain=True)
            while time.monotonic() < deadline and self._client is not None and not info.is_published():
                client.loop(timeout=0.02)
            self._connected = False  # our own disconnect: no warning
            client.disconnect()
            client.loop(timeout=0.05)
        self._client = None
        self._connected = False
        if box is not None:
            box.close()
