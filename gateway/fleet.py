"""The fleet view: what a plant's MQTT broker says about every gateway and cell (state, faults, last seen),
offline gateways first, then cells in fault, then the rest. Pure: fed with topic/payload pairs
(`thermal-gateway fleet`, gateway/cli/fleet.py, subscribes and feeds it).

Reads the retained topics that gateway.fieldbus.mqtt publishes (status, cells/<cell>/state, metrics), so a
fleet view started at any time sees every gateway at once. Information only: never the protective path.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field


@dataclass
class RemoteCell:
    """The last retained state of one cell of a gateway."""

    state: str = "?"
    faults: list[str] = field(default_factory=list)
    counter: int = 0
    people: int = 0
    profile_crc: str = ""
    ts: float = 0.0


@dataclass
class RemoteGateway:
    """What the broker last said about one gateway."""

    status: str = "?"  # online / offline / ? (no status message yet)
    last_seen: float = 0.0  # wall-clock time of the newest message from it
    cells: dict[str, RemoteCell] = field(default_factory=dict)
    version: str = ""
    events_dropped: int = 0


class Fleet:
    """What the broker says about every gateway (pure: fed with topic/payload pairs)."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix.rstrip("/")
        self.gateways: dict[str, RemoteGateway] = {}
        self.lock = threading.Lock()
        self.changed = threading.Event()

    def update(self, topic: str, payload: bytes, now: float) -> None:
        if not topic.startswith(self.prefix + "/"):
            return
        parts = topic[len(self.prefix) + 1:].split("/")
        if not parts or not parts[0]:
            return
        with self.lock:
            gw = self.gateways.setdefault(parts[0], RemoteGateway())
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
                gw.cells[rest[1]] = RemoteCell(state=str(body.get("state", "?")),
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
    count = len(fleet.gateways)
    lines.append(f"{count} gateway{'' if count == 1 else 's'}, {offline} offline")
    return "\n".join(lines)
