"""Shared fixtures: paths to the shared recordings, tool lookup, free ports.

Outside CI a missing tool or data set skips the test that needs it; with CI=true it fails instead.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from gateway.view import PublisherStats

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"
IN_CI = os.environ.get("CI") == "true"


def missing(what: str) -> None:
    """Skip (or fail under CI=true) because `what` is not available here."""
    if IN_CI:
        pytest.fail(f"{what} is missing, and CI=true allows no skips")
    pytest.skip(f"{what} is missing")


def require_tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        missing(f"the tool {name!r}")
    return path  # type: ignore[return-value]


@pytest.fixture
def shared_data() -> Path:
    """../shared/data (the real recordings), or skip/fail when absent."""
    if not SHARED_DATA.is_dir():
        missing(f"the shared recordings at {SHARED_DATA}")
    return SHARED_DATA


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def port() -> int:
    return free_port()


async def modbus_client(port: int, *, attempts: int = 200, **options):
    """A pymodbus AsyncModbusTcpClient on 127.0.0.1:port, connected as soon as the server is up: `attempts`
    tries 50 ms apart; after the last one the client is returned unconnected, and the caller's read fails."""
    import asyncio

    from pymodbus.client import AsyncModbusTcpClient

    client = AsyncModbusTcpClient("127.0.0.1", port=port, **options)
    for _ in range(attempts):
        if await client.connect():
            break
        await asyncio.sleep(0.05)
    return client


@contextlib.contextmanager
def can_remote_server(channel: str, timeout: float = 15.0) -> Iterator[str]:
    """A python-can-remote server (`python -m can_remote`) on a virtual bus, bound to 127.0.0.1 only.

    Yields the URL both ends pass as the channel of interface="remote"; stops the server afterwards.
    Raises RuntimeError when it does not listen within `timeout`.
    """
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "can_remote", "--interface", "virtual", "--channel",
                             f"{channel}-{port}", "--host", "127.0.0.1", "--port", str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + timeout
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("python -m can_remote did not start") from None
                time.sleep(0.05)
        yield f"ws://127.0.0.1:{port}/"
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()


class Observer:
    """A publisher that only watches the telegrams (tests, benchmarks): the protocol's other methods do nothing.
    Subclasses set `name` and implement `publish`."""

    name = "observer"

    async def start(self) -> None: ...

    async def stop(self) -> None: ...

    def stats(self) -> PublisherStats:
        return PublisherStats()

    def linger_s(self) -> float:
        return 0.0

    def apply_profile(self, profile) -> None: ...

    def publish(self, telegram) -> None: ...
