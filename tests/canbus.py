"""A CAN frame recorder for the tests that watch what a node sends (the master's side of the bus)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import can


class Recorder(can.Listener):
    """Every frame the master sees, with the bus timestamp; `wait` for one that matches."""

    def __init__(self, timeout: float = 3.0) -> None:
        self.frames: list[can.Message] = []
        self.lock = threading.Lock()
        self.timeout = timeout

    def on_message_received(self, msg: can.Message) -> None:
        with self.lock:
            self.frames.append(msg)

    def of(self, cob_id: int, since: float = 0.0) -> list[can.Message]:
        with self.lock:
            return [m for m in self.frames if m.arbitration_id == cob_id and m.timestamp >= since]

    def wait(self, cob_id: int, predicate: Callable[[can.Message], bool] = lambda m: True,
             since: float = 0.0, timeout: float | None = None) -> can.Message:
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for m in self.of(cob_id, since):
                if predicate(m):
                    return m
            time.sleep(0.005)
        raise AssertionError(f"no frame 0x{cob_id:03X} matching within {timeout} s")
