"""Attacks on the Modbus server, as a careful adversary and an unlucky plant would make them (issues 19, 18).

Every test talks to the real server over 127.0.0.1; a second loopback address (127.0.0.2) plays the
read-only host, 127.0.0.1 the PLC in `write_allow`. The shutdown attack (pollers at 2 ms while the gateway
gets SIGTERM/SIGINT) needs a real process: tests/test_end_to_end.py::
test_every_poller_reads_the_shutdown_stop_before_its_connection_closes.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import struct
from pathlib import Path

import pytest
import yaml
from pymodbus.client import AsyncModbusTcpClient

from gateway.cli import main
from gateway.events import read_events
from gateway.faults import Fault
from gateway.profile import load_profile
from gateway.runtime import Gateway
from gateway.telegram import SafetyState, decode
from tests.conftest import free_port, modbus_client
from tests.fieldbus.test_modbus import mbap, read_answer, run, serving

ATTACKER = "127.0.0.2"


def gateway_profile(tmp_path: Path, *extra: str):
    scenario = tmp_path / "empty.yaml"
    scenario.write_text(yaml.safe_dump({"name": "empty", "duration_s": 600, "ffc_interval_s": 0, "people": []}))
    return load_profile(None, overrides=[
        "source.kind=synthetic", f"source.synthetic.scenario={scenario}", "source.synthetic.speed=1",
        f"modbus.port={free_port()}", "modbus.write_allow=[127.0.0.1/32]", "web.enabled=false",
        f"logging.event_log={tmp_path / 'events.jsonl'}", "logging.max_events=100",
        "safety.restart=auto", "safety.clear_time_s=0.3", "safety.fault_clear_s=0.3", "safety.switch_time_s=0.2",
        "zones=[{name: robot, role: protective, rect: [95, 35, 145, 95]}]",
        "zone_sets=[{name: narrow, zones: [{name: cell, role: protective, rect: [100, 40, 140, 90]}]}]",
        "fences=[]", *extra])


@contextlib.asynccontextmanager
async def running(profile):
    gw = Gateway(profile)
    task = asyncio.create_task(gw.run())
    client = await modbus_client(profile.modbus.port, attempts=400, timeout=3, retries=0)
    try:
        yield gw, client
    finally:
        client.close()
        gw.request_stop()
        await task


async def block(client) -> object:
    return decode((await client.read_input_registers(0, count=28, device_id=1)).registers)


async def wait_for(client, predicate, timeout: float = 20.0):
    deadline = asyncio.get_running_loop().time() + timeout
    while True:
        t = await block(client)
        if predicate(t):
            return t
        assert asyncio.get_running_loop().time() < deadline, f"timed out; last telegram {t}"
        await asyncio.sleep(0.05)


async def flood_refused_writes(port: int, n: int, host: str = ATTACKER) -> int:
    """`n` coil writes from `host` (not in write_allow), pipelined 16 at a time; returns the answers read."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port, local_addr=(host, 0))
    answered = 0
    try:
        for start in range(0, n, 16):
            batch = min(16, n - start)
            writer.write(b"".join(mbap(struct.pack(">BHH", 5, 0, 0xFF00), tid=(start + i) & 0xFFFF)
                                  for i in range(batch)))
            for _ in range(batch):
                answer = await asyncio.wait_for(read_answer(reader), 5)
                assert answer[7:] == bytes([0x85, 0x01])  # illegal function: this peer may not write
                answered += 1
    finally:
        writer.close()
    return answered


def test_20000_refused_writes_leave_every_safety_event_readable(tmp_path: Path, capsys, caplog):
    profile = gateway_profile(tmp_path)

    async def scenario():
        async with running(profile) as (gw, client):
            await wait_for(client, lambda t: t.state == SafetyState.RUN)  # start-up, warm-up, state changes
            await client.write_register(1, 9, device_id=1)  # a fault and its clearing, to be kept as well
            await wait_for(client, lambda t: t.fault_bits & Fault.CONFIG_ERROR)
            await client.write_register(1, 0, device_id=1)
            await wait_for(client, lambda t: t.state == SafetyState.RUN)
            assert await flood_refused_writes(profile.modbus.port, 20_000) == 20_000
            stats = gw.publisher("modbus").stats()
            assert stats.refused_writes == 20_001  # and the zone set 9 above
            t = await block(client)
            assert t.state == SafetyState.RUN  # the flood changed nothing
            recent = [e["kind"] for e in gw.events.recent]
            assert recent.count("write_refused") <= 3  # one per host, reason and 10 s
            assert {"startup", "profile_loaded", "state_change"} <= set(recent)

    with caplog.at_level(logging.WARNING, logger="gateway.fieldbus.modbus"):
        run(scenario(), timeout=240)
    assert len([r for r in caplog.records if "refused write" in r.getMessage()]) <= 2
    path = tmp_path / "events.jsonl"
    kinds = [e["kind"] for e in read_events(path)]
    for kind in ("startup", "profile_loaded", "state_change", "zone_set_refused", "fault_raised", "fault_cleared",
                 "shutdown"):
        assert kind in kinds, kind
    assert main(["events", "--file", str(path)]) == 0
    out = capsys.readouterr().out
    for kind in ("startup", "state_change", "fault_raised", "fault_cleared", "shutdown"):
        assert f" {kind} " in out, kind


def test_idle_connections_of_an_attacker_do_not_lock_the_plc_out():
    async def scenario():
        async with serving(max_clients=4, write_allow=["127.0.0.1/32"]) as (pub, _inbox, _events):
            idle = []
            for _ in range(10):  # far more than max_clients, from a read-only host, never sending anything
                reader, writer = await asyncio.open_connection("127.0.0.1", pub.port, local_addr=(ATTACKER, 0))
                idle.append((reader, writer))
            await asyncio.sleep(0.1)
            assert pub.stats().clients == 3  # the fourth slot is kept for the write_allow hosts
            plc = AsyncModbusTcpClient("127.0.0.1", port=pub.port, timeout=3, retries=0)
            assert await plc.connect()
            assert not (await plc.read_input_registers(0, count=28, device_id=1)).isError()
            assert not (await plc.write_register(0, 7, device_id=1)).isError()
            # the PLC loses its link and reconnects; its old connection lingers idle (half-open)
            await asyncio.sleep(1.1)
            again = AsyncModbusTcpClient("127.0.0.1", port=pub.port, timeout=3, retries=0)
            assert await again.connect()
            assert not (await again.read_input_registers(0, count=28, device_id=1)).isError()
            assert pub.stats().evicted >= 1
            plc.close()
            again.close()
            for _reader, writer in idle:
                writer.close()
    run(scenario())


def test_a_connection_flood_over_max_clients_is_a_few_log_lines_and_events(caplog):
    async def scenario():
        async with serving(max_clients=2) as (pub, _inbox, events):
            keep = [await asyncio.open_connection("127.0.0.1", pub.port) for _ in range(2)]
            for _ in range(200):
                reader, writer = await asyncio.open_connection("127.0.0.1", pub.port)
                assert await asyncio.wait_for(reader.read(10), 3) == b""
                writer.close()
            assert pub.stats().rejected == 200
            dropped = [e for e in events.recent if e["kind"] == "client_dropped"]
            assert len(dropped) <= 2 and dropped[0]["count"] == 1
            for _reader, writer in keep:
                writer.close()
        summary = [e for e in events.recent if e["kind"] == "client_dropped"][-1]
        assert summary["count"] == 199 and summary["summary"] is True

    with caplog.at_level(logging.WARNING, logger="gateway.fieldbus.modbus"):
        run(scenario(), timeout=120)
    assert len([r for r in caplog.records if "too many clients" in r.getMessage()]) <= 2


def test_every_device_identification_request_gets_an_answer_of_the_spec_and_the_server_stays_up():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            reader, writer = await asyncio.open_connection("127.0.0.1", pub.port)
            try:
                for code in range(0, 6):
                    for object_id in range(256):
                        writer.write(mbap(bytes([0x2B, 0x0E, code, object_id]), tid=object_id))
                        answer = (await asyncio.wait_for(read_answer(reader), 5))[7:]
                        if not 1 <= code <= 4:
                            assert answer == bytes([0xAB, 3])
                        elif code == 4 and object_id not in (0, 1, 2, 4, 5, 6):
                            assert answer == bytes([0xAB, 2])
                        else:
                            assert answer[:4] == bytes([0x2B, 0x0E, code, 0x82]) and answer[6] >= 1
                            if code == 1:  # a basic stream: objects 0..2 only, from the asked one or from 0
                                assert answer[6] == (3 - object_id if object_id <= 2 else 3)
            finally:
                writer.close()
            c = AsyncModbusTcpClient("127.0.0.1", port=pub.port, timeout=3, retries=0)
            assert await c.connect()
            assert not (await c.read_input_registers(0, count=28, device_id=1)).isError()
            c.close()
    run(scenario(), timeout=120)


@pytest.mark.parametrize("bad_set", [2, 0xFFFF])
def test_a_zone_set_that_does_not_exist_is_exception_03_and_a_config_error_until_a_valid_one(tmp_path, bad_set):
    profile = gateway_profile(tmp_path)

    async def scenario():
        async with running(profile) as (gw, client):
            await wait_for(client, lambda t: t.state == SafetyState.RUN)
            answer = await client.write_register(1, bad_set, device_id=1)
            assert answer.isError() and answer.exception_code == 3
            t = await wait_for(client, lambda t: t.fault_bits & Fault.CONFIG_ERROR)
            assert t.state == SafetyState.STOP
            assert (await client.read_holding_registers(1, count=1, device_id=1)).registers == [0]  # old set
            assert any(e["kind"] == "zone_set_refused" and e["requested"] == bad_set for e in gw.events.recent)
            assert not (await client.write_register(1, 1, device_id=1)).isError()  # a valid selection
            await wait_for(client, lambda t: not t.fault_bits and t.state == SafetyState.RUN)
            assert (await client.read_holding_registers(1, count=1, device_id=1)).registers == [1]
            assert (await client.read_input_registers(30, count=1, device_id=1)).registers == [1]
    run(scenario(), timeout=120)
