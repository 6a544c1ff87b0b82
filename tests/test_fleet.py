"""`thermal-gateway fleet` against a real Mosquitto: every gateway and cell, offline ones first, then faults."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gateway.events import EventLog
from gateway.fieldbus.mqtt import MqttPublisher
from gateway.fleet import Fleet, render
from gateway.profile import Profile
from gateway.telegram import SafetyState, Telegram
from tests.conftest import ROOT
from tests.mosquitto import PASSWORD, USER, Broker


@pytest.fixture
def broker(tmp_path: Path):
    b = Broker(tmp_path / "broker")
    b.start()
    yield b
    b.stop()


def _publisher(broker: Broker, tmp_path: Path, gw: str) -> MqttPublisher:
    (tmp_path / "pw").write_text(PASSWORD)
    profile = Profile(data_dir=str(tmp_path / gw), mqtt={
        "enabled": True, "port": broker.port, "gateway_id": gw, "username": USER,
        "password_file": str(tmp_path / "pw")})
    pub = MqttPublisher(profile, None, EventLog(None))
    asyncio.run(pub.start())
    return pub


def _wait_sent(pub: MqttPublisher) -> None:
    deadline = time.monotonic() + 10
    while pub.stats().state_messages == 0 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert pub.stats().state_messages > 0


def test_fleet_once_lists_offline_first_then_faults(broker: Broker, tmp_path: Path) -> None:
    pubs = {gw: _publisher(broker, tmp_path, gw) for gw in ("gw-a", "gw-b", "gw-c")}
    try:
        pubs["gw-a"].publish(Telegram(state=SafetyState.RUN, counter=5, profile_crc=1))
        pubs["gw-b"].publish(Telegram(state=SafetyState.SLOW, counter=6, profile_crc=2))
        pubs["gw-c"].publish(Telegram(state=SafetyState.STOP, fault_bits=1 << 9, counter=7, profile_crc=3))
        for pub in pubs.values():
            _wait_sent(pub)
        asyncio.run(pubs["gw-b"].stop())  # gw-b goes away
        done = subprocess.run([sys.executable, "-m", "gateway", "fleet", "--once", "--host", "127.0.0.1",
                               "--port", str(broker.tls_port), "--cafile", str(broker.certs["ca"]),
                               "--username", USER, "--password-file", str(tmp_path / "pw")],
                              capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert done.returncode == 0, done.stderr
        lines = done.stdout.strip().splitlines()
        assert lines[0].split()[:4] == ["GATEWAY", "CELL", "STATUS", "STATE"]
        assert [ln.split()[0] for ln in lines[1:4]] == ["gw-b", "gw-c", "gw-a"]
        assert "offline" in lines[1] and "camera_lost" in lines[2] and "RUN" in lines[3]
        assert lines[-1] == "3 gateways, 1 offline"
    finally:
        for gw, pub in pubs.items():
            if gw != "gw-b":
                asyncio.run(pub.stop())


def test_fleet_refused_password_is_one_line(broker: Broker, tmp_path: Path) -> None:
    (tmp_path / "bad").write_text("nope")
    done = subprocess.run([sys.executable, "-m", "gateway", "fleet", "--once", "--port", str(broker.port),
                           "--username", USER, "--password-file", str(tmp_path / "bad")],
                          capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert done.returncode == 1 and done.stderr.startswith("error: the broker") and "Traceback" not in done.stderr


def test_fleet_view_is_pure() -> None:
    f = Fleet("tg")
    f.update("tg/x/status", b"online", 100.0)
    f.update("tg/x/cells/cell1/state", b'{"state": "RUN", "faults": [], "ts": 95}', 100.0)
    f.update("tg/y/status", b"offline", 100.0)
    f.update("tg/y/cells/cell1/state", b"not json", 100.0)  # ignored, no crash
    f.update("other/z/status", b"online", 100.0)  # another prefix
    text = render(f, 100.0)
    assert text.splitlines()[1].startswith("y") and "5 s ago" in text.splitlines()[2]
    assert text.endswith("2 gateways, 1 offline")


def test_fleet_shows_every_cell_of_a_two_cell_gateway(broker: Broker, tmp_path: Path) -> None:
    """A gateway with two cells (issue 15) is two rows, the cell in fault first."""
    from gateway.faults import Fault
    from tests.fieldbus.plant_view import TwoCellView, two_cells_profile

    (tmp_path / "pw").write_text(PASSWORD)
    profile = two_cells_profile(data_dir=str(tmp_path), mqtt={
        "enabled": True, "port": broker.port, "gateway_id": "gw-line", "username": USER,
        "password_file": str(tmp_path / "pw")})
    pub = MqttPublisher(profile, None, EventLog(None), TwoCellView())
    asyncio.run(pub.start())
    try:
        pub.publish(Telegram(cell=0, state=SafetyState.RUN, counter=5, profile_crc=1))
        pub.publish(Telegram(cell=1, state=SafetyState.STOP, fault_bits=int(Fault.CAMERA_LOST), counter=6,
                             profile_crc=1))
        deadline = time.monotonic() + 10
        while pub.stats().state_messages < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        done = subprocess.run([sys.executable, "-m", "gateway", "fleet", "--once", "--port", str(broker.port),
                               "--username", USER, "--password-file", str(tmp_path / "pw")],
                              capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert done.returncode == 0, done.stderr
        rows = [ln.split() for ln in done.stdout.strip().splitlines()[1:-1]]
        assert [(r[0], r[1], r[3]) for r in rows] == [("gw-line", "weld", "STOP"), ("gw-line", "press", "RUN")]
        assert rows[0][4] == "camera_lost" and done.stdout.strip().endswith("1 gateway, 0 offline")
    finally:
        asyncio.run(pub.stop())
