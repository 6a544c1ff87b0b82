"""The CAN bus of the CANopen tests: virtual in-process, or python-can-remote across processes (both real
python-can transports; the remote one is a server on 127.0.0.1, one per test module)."""

from __future__ import annotations

import uuid

import pytest

from tests.conftest import can_remote_server


@pytest.fixture(scope="module")
def remote_server(request):
    with can_remote_server(request.module.__name__.rsplit(".", 1)[-1]) as url:
        yield url


@pytest.fixture(params=["virtual", "remote"])
def bus_config(request) -> dict:
    if request.param == "virtual":
        return {"interface": "virtual", "channel": f"test-{uuid.uuid4().hex}"}
    return {"interface": "remote", "channel": request.getfixturevalue("remote_server")}


@pytest.fixture
def virtual_bus() -> dict:
    """For the timing-heavy tests that need not run twice."""
    return {"interface": "virtual", "channel": f"test-{uuid.uuid4().hex}"}
