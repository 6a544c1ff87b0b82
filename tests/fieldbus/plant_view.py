"""A two-camera, two-cell gateway for the plant tests (MQTT, OPC UA, fleet), without a runtime behind it.

`two_cells_profile()` is a real profile with `cameras:` and `cells:` (docs/cells.md): cell `press` made of
camera `north`, cell `weld` made of `south` and `north`. `TwoCellView` is a real GatewayView whose
camera_health() the test sets; `two_cell_commands()` real GatewayCommands per cell and camera over real
inboxes, with refusals the test sets.
"""

from __future__ import annotations

from typing import Any

from gateway.commands import CommandInbox
from gateway.profile import Profile
from gateway.view import CameraHealth, GatewayCommands

CELLS = ("press", "weld")
CAMERAS = ("north", "south")


def _zone(name: str, role: str = "protective") -> dict[str, Any]:
    return {"name": name, "role": role, "rect": [10, 10, 60, 60]}


def two_cells_profile(**sections: Any) -> Profile:
    data: dict[str, Any] = {
        "name": "two-cells",
        "cameras": [{"name": "north", "zones": [_zone("robot"), _zone("aisle", "warning"), _zone("edge")]},
                    {"name": "south", "zones": [_zone("robot")]}],
        "cells": [{"name": "press", "zone_sets": [{"name": "default", "zones": [
                      {"name": "robot", "cameras": [{"camera": "north", "zone": "robot"}]},
                      {"name": "aisle", "cameras": [{"camera": "north", "zone": "aisle"}]}]}]},
                  {"name": "weld", "zone_sets": [{"name": "default", "zones": [
                      {"name": "robot", "cameras": [{"camera": "south", "zone": "robot"},
                                                    {"camera": "north", "zone": "edge"}]}]}]}],
        **sections}
    return Profile.model_validate(data)


class TwoCellView:
    """GatewayView: camera_health() is what the test sets; the snapshot is never read by these publishers."""

    def __init__(self) -> None:
        self.health = [CameraHealth(0, "north", fps=8.7, frame_age_ms=12.0, frames=100, ready=True, serial="P1"),
                       CameraHealth(1, "south", fps=8.6, frame_age_ms=20.0, frames=99, ready=True, serial="P2")]
        self.calls = 0

    def snapshot(self):
        raise AssertionError("the plant publishers read telegrams and camera health, never the snapshot")

    def camera_health(self) -> tuple[CameraHealth, ...]:
        self.calls += 1
        return tuple(self.health)


class Commands:
    """GatewayCommands of the two cells and the two cameras, each over its own inbox."""

    def __init__(self) -> None:
        self.refusals: dict[str, str] = {}  # "reset:weld", "teach:south" -> the refusal text ('' = accepted)
        self.cells = [self._make(f"reset:{c}", f"teach:{c}") for c in CELLS]
        self.cameras = {c: self._make("", f"teach:{c}") for c in CAMERAS}
        self.gateway = GatewayCommands(self.cells[0].inbox, cells=self.cells, cameras=self.cameras)

    def _make(self, reset_key: str, teach_key: str) -> GatewayCommands:
        return GatewayCommands(CommandInbox(), reset_refusal=lambda: self.refusals.get(reset_key, ""),
                               teach_refusal=lambda: self.refusals.get(teach_key, ""))
