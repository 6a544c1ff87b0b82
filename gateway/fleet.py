"""`thermal-gateway fleet`: subscribe to the plant's MQTT broker and show every gateway and cell (state,
faults, last seen), offline gateways first, then cells in fault, then the rest. Live, or `--once`.

Reads the retained topics that gateway.fieldbus.mqtt publishes (status, cells/<cell>/state, metrics), so a
fleet view started at any time sees every gateway at once. Information only: never the protective path.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from dataclasses import dataclass, field

from gateway.profile import ProfileError


@dataclass
class CellView:
    state: str = "?"
    faults: list[str] = field(default_factory=list)
    counter: int = 0
    people: int = 0
    profile_crc: str = ""
    ts: float = 0.0


@dataclass
class GatewayView:
    status: str = "?"  # online / offline / ? (no status message yet)
    last_seen: float = 0.0  # wall-clock time of the newest message from it
    cells: dict[str, CellView] = field(default_factory=dict)
    version: str = ""
    events_dropped: int = 0


class Fleet:
    """What the broker says about every gateway (pure: fed with topic/payload pairs)."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix.rstrip("/")
        self.gateways: dict[str, GatewayView] = {}
        self.lock = threading.Lock()
        self.changed = threading.Event()

    def update(self, topic: str, payload: bytes, now: float) -> None:
        if not topic.startswith(self.prefix + "/"):
            return
        parts = topic[len(self.prefix) + 1:].split("/")
        if not parts or not parts[0]:
            return
        with self.lock:
            gw = self.gateways.setdefault(parts[0], GatewayView())
            rest = parts[1:]
            if rest == ["status"]:
                gw.status = payload.decode("utf-8", "replace").strip() or "?"
            elif len(rest) == 3 and rest[0] == "cells" and rest[2] == "state":
                try:
                    body = json.loads(payload)
                except ValueError:
                    return
                if not isinstance(body, dict):
                    return
                ts = float(body.get("ts", now)) if isinstance(body.get("ts"), int | float) else now
                gw.cells[rest[1]] = CellView(state=str(body.get("state", "?")),
                                             faults=[str(f) for f in body.get("faults", []) or []],
                                             counter=int(body.get("counter", 0) or 0),
                                             people=int(body.get("people", 0) or 0),
                                             profile_crc=str(body.get("profile_crc", "")), ts=ts)
                gw.last_seen = max(gw.last_seen, ts)
            elif rest == ["metrics"]:
                try:
                    body = json.loads(payload)
                except ValueError:
                    return
                if isinstance(body, dict):
                    gw.version = str(body.get("version", ""))
                    gw.events_dropped = int(body.get("events_dropped", 0) or 0)
                    if isinstance(body.get("ts"), int | float):
                        gw.last_seen = max(gw.last_seen, float(body["ts"]))
            else:
                return
        self.changed.set()

    def rows(self, now: float) -> list[list[str]]:
        """One row per cell (a gateway without a cell yet gets one row): offline, then faults, then the rest."""
        out = []
        with self.lock:
            for name, gw in self.gateways.items():
                cells = gw.cells.items() or [("-", None)]
                for cell, view in cells:
                    faults = ",".join(view.faults) if view and view.faults else "-"
                    rank = 0 if gw.status != "online" else 1 if view and (view.faults or view.state == "?") else 2
                    seen = _ago(now - gw.last_seen) if gw.last_seen else "never"
                    out.append((rank, name, cell, [name, cell, gw.status, view.state if view else "?", faults,
                                                   str(view.people) if view else "-", seen,
                                                   view.profile_crc if view else "-"]))
        out.sort(key=lambda r: (r[0], r[1], r[2]))
        return [r[3] for r in out]


HEADER = ["GATEWAY", "CELL", "STATUS", "STATE", "FAULTS", "PEOPLE", "LAST SEEN", "PROFILE CRC"]


def _ago(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s ago"
    if seconds < 3600:
        return f"{seconds / 60:.0f} min ago"
    return f"{seconds / 3600:.1f} h ago"


def render(fleet: Fleet, now: float) -> str:
    rows = [HEADER, *fleet.rows(now)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(HEADER))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    offline = sum(1 for g in fleet.gateways.values() if g.status != "online")
    lines.append(f"{len(fleet.gateways)} gateways, {offline} offline")
    return "\n".join(lines)


def cmd_fleet(args: argparse.Namespace) -> int:
    import paho.mqtt.client as paho

    from gateway.fieldbus.mqtt import read_password, tls_context
    from gateway.profile import Profile, load_profile

    try:
        profile = load_profile(args.profile) if args.profile else Profile()
    except ProfileError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    cfg = profile.mqtt
    host = args.host or cfg.host
    port = args.port or cfg.port
    prefix = args.prefix or cfg.topic_prefix
    username = args.username if args.username is not None else cfg.username
    tls = args.tls or cfg.tls.enabled or bool(args.cafile)
    try:
        if args.password_file:
            profile = profile.model_copy(update={"mqtt": cfg.model_copy(update={"password_file": args.password_file})})
        password = read_password(profile)
        if args.cafile:
            profile.mqtt.tls.cafile = args.cafile
        ctx = tls_context(profile) if tls else None
    except ProfileError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    fleet = Fleet(prefix)
    client = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id="", clean_session=True)
    if username:
        client.username_pw_set(username, password)
    if ctx is not None:
        client.tls_set_context(ctx)
    connected = threading.Event()
    refused: list[str] = []

    def on_connect(c, userdata, flags, reason_code, properties) -> None:
        if reason_code.is_failure:
            refused.append(str(reason_code))
            connected.set()
            return
        for topic in ("+/status", "+/cells/+/state", "+/metrics"):
            c.subscribe(f"{prefix}/{topic}", qos=1)
        connected.set()

    client.on_connect = on_connect
    client.on_message = lambda c, u, msg: fleet.update(msg.topic, msg.payload, time.time())
    try:
        client.connect(host, port, keepalive=30)
    except (OSError, ValueError) as err:
        print(f"error: cannot connect to {host}:{port}: {err}", file=sys.stderr)
        return 1
    client.loop_start()
    try:
        if not connected.wait(10) or refused:
            print(f"error: the broker at {host}:{port} refused: {refused[0] if refused else 'no answer'}",
                  file=sys.stderr)
            return 1
        if args.once:
            time.sleep(args.wait)  # retained messages arrive right after the subscription
            print(render(fleet, time.time()))
            return 0
        while True:
            fleet.changed.wait(1.0)
            fleet.changed.clear()
            text = render(fleet, time.time())
            if sys.stdout.isatty():
                sys.stdout.write("\x1b[H\x1b[2J" + text + "\n")
            else:
                sys.stdout.write(text + "\n\n")
            sys.stdout.flush()
    except KeyboardInterrupt:
        return 0
    finally:
        client.loop_stop()
        client.disconnect()


def add_parser(sub) -> None:
    """The `fleet` subcommand's arguments (gateway/cli.py registers it)."""
    p = sub.add_parser("fleet", help="show every gateway and cell reporting to an MQTT broker")
    p.add_argument("--profile", help="take the broker settings from this profile's mqtt section")
    p.add_argument("--host")
    p.add_argument("--port", type=int)
    p.add_argument("--prefix", help="topic prefix (mqtt.topic_prefix)")
    p.add_argument("--username")
    p.add_argument("--password-file")
    p.add_argument("--tls", action="store_true", help="connect with TLS")
    p.add_argument("--cafile", help="the broker's CA (implies --tls)")
    p.add_argument("--once", action="store_true", help="print the retained view once and exit")
    p.add_argument("--wait", type=float, default=1.5, help="with --once: seconds to collect messages")
