"""Modbus TCP server: the real server on 127.0.0.1, read and written by the pymodbus client and raw sockets."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import ssl
import struct
import subprocess
from pathlib import Path

import pytest
from pymodbus.client import AsyncModbusTcpClient, AsyncModbusTlsClient

from gateway import __version__
from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.faults import Fault
from gateway.fieldbus import register_map as rmap
from gateway.fieldbus.mbap import MAX_PDU_SIZE, ModbusError, Probe, device_identification_pdu
from gateway.fieldbus.modbus import (
    PRODUCT_CODE,
    VENDOR_NAME,
    ModbusPublisher,
    ModbusStats,
    check_request,
)
from gateway.profile import ProfileError, load_profile
from gateway.telegram import SafetyState, Telegram, TelegramError, decode, next_counter
from gateway.view import GatewayCommands
from tests.conftest import free_port, require_tool

ZONES = [
    {"name": "robot", "role": "protective", "rect": [0, 0, 80, 120]},
    {"name": "aisle", "role": "warning", "rect": [80, 0, 160, 120]},
]
ZONE_SETS = [{"name": "narrow", "zones": [{"name": "cell", "role": "protective", "rect": [10, 10, 50, 50]}]}]


def make_profile(**modbus):
    data = {"zones": ZONES, "zone_sets": ZONE_SETS, "safety": {"clear_time_s": 1.5, "restart": "manual"},
            "modbus": {"port": free_port(), **modbus}}
    return load_profile(data=data)


def run(coro, timeout: float = 30.0):
    """Run one test scenario on a fresh event loop (pytest-asyncio is not part of the venv)."""
    return asyncio.run(asyncio.wait_for(coro, timeout))


@contextlib.asynccontextmanager
async def serving(clock=None, **modbus):
    """A started ModbusPublisher with its inbox and event log; stopped afterwards."""
    profile = make_profile(**modbus)
    inbox, events = CommandInbox(), EventLog()
    publisher = ModbusPublisher(profile, GatewayCommands(inbox), events, **({"clock": clock} if clock else {}))
    await publisher.start()
    try:
        yield publisher, inbox, events
    finally:
        await publisher.stop()


@contextlib.asynccontextmanager
async def client(port: int):
    c = AsyncModbusTcpClient("127.0.0.1", port=port, timeout=3, retries=0, reconnect_delay=0)
    assert await c.connect()
    try:
        yield c
    finally:
        c.close()


def telegram(counter: int, state: SafetyState = SafetyState.RUN, **kw) -> Telegram:
    return Telegram(state=state, counter=counter, zone_clear_bits=kw.pop("zone_clear_bits", 0b11),
                    people=kw.pop("people", 0), profile_crc=0x12345678, **kw)


def mbap(pdu: bytes, unit: int = 1, tid: int = 1) -> bytes:
    return struct.pack(">HHHB", tid, 0, len(pdu) + 1, unit) + pdu


async def read_answer(reader: asyncio.StreamReader) -> bytes:
    header = await reader.readexactly(6)
    length = struct.unpack(">H", header[4:6])[0]
    return header + await reader.readexactly(length)


async def raw_exchange(port: int, pdu: bytes, unit: int = 1) -> bytes:
    """Send one request PDU over a fresh connection and return the answer PDU."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    try:
        writer.write(mbap(pdu, unit, tid=0x4242))
        answer = await asyncio.wait_for(read_answer(reader), 3)
        assert answer[:2] == b"\x42\x42" and answer[6] == unit
        return answer[7:]
    finally:
        writer.close()


# --- status block ---------------------------------------------------------------------------------------

def test_block_is_all_zero_before_the_first_telegram():
    async def scenario():
        async with serving() as (pub, _inbox, _events), client(pub.port) as c:
            rr = await c.read_input_registers(0, count=28, device_id=1)
            assert rr.registers == [0] * 28
            with pytest.raises(TelegramError):
                decode(rr.registers)  # an all-zero block fails its CRC ...
            assert decode(rr.registers, check_crc=False).state is SafetyState.STOP  # ... and reads STOP
            di = await c.read_discrete_inputs(0, count=32, device_id=1)
            assert not any(di.bits)
    run(scenario())


def test_input_registers_are_exactly_the_telegram_registers():
    async def scenario():
        async with serving() as (pub, _inbox, _events), client(pub.port) as c:
            t = telegram(7, people=2, zone_people=(1, 1) + (0,) * 14, frame_age_ms=120, processing_us=900)
            pub.publish(t)
            rr = await c.read_input_registers(0, count=28, device_id=1)
            assert rr.registers == t.registers()
            assert decode(rr.registers).counter == 7
            part = await c.read_input_registers(3, count=1, device_id=1)
            assert part.registers == [7]
    run(scenario())


def test_block_goes_stop_run_stop_and_the_counter_advances_as_telegrams_are_published():
    async def scenario():
        async with serving() as (pub, _inbox, _events), client(pub.port) as c:
            states = [SafetyState.STOP] * 6 + [SafetyState.RUN] * 6 + [SafetyState.STOP] * 6

            async def publish_at_fixed_rate():
                counter = 0
                for state in states:
                    counter = next_counter(counter)
                    pub.publish(telegram(counter, state, zone_clear_bits=0b11 if state else 0))
                    await asyncio.sleep(0.05)

            task = asyncio.create_task(publish_at_fixed_rate())
            seen: list[tuple[int, SafetyState]] = []
            while not task.done():
                t = decode((await c.read_input_registers(0, count=28, device_id=1)).registers)
                if not seen or seen[-1][0] != t.counter:
                    seen.append((t.counter, t.state))
                await asyncio.sleep(0.01)
            await task
            counters = [n for n, _ in seen]
            assert counters == sorted(counters) and counters[-1] == len(states)
            phases = [s for i, (_, s) in enumerate(seen) if i == 0 or s != seen[i - 1][1]]
            assert phases == [SafetyState.STOP, SafetyState.RUN, SafetyState.STOP]
    run(scenario())


def test_a_read_never_mixes_two_telegrams_while_publishing_fast():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            stop = asyncio.Event()

            async def publish_fast():
                counter = 0
                while not stop.is_set():
                    counter = next_counter(counter)
                    pub.publish(telegram(counter, SafetyState(counter % 3), people=counter % 7,
                                         zone_people=tuple((counter + i) % 5 for i in range(16))))
                    await asyncio.sleep(0)

            async def poll(n: int) -> list[int]:
                counters = []
                async with client(pub.port) as c:
                    for _ in range(n):
                        rr = await c.read_input_registers(0, count=28, device_id=1)
                        counters.append(decode(rr.registers).counter)  # raises on a mixed block
                return counters

            publisher = asyncio.create_task(publish_fast())
            results = await asyncio.gather(*(poll(150) for _ in range(4)))
            stop.set()
            await publisher
            for counters in results:
                assert counters == sorted(counters)
            assert pub.stats().telegrams > 100
    run(scenario())


def test_discrete_inputs_mirror_zone_clear_and_fault_bits():
    async def scenario():
        async with serving() as (pub, _inbox, _events), client(pub.port) as c:
            faults = Fault.NO_FRAME | Fault.SHUTDOWN
            pub.publish(telegram(1, SafetyState.STOP, zone_clear_bits=0b101, fault_bits=int(faults)))
            bits = (await c.read_discrete_inputs(0, count=32, device_id=1)).bits[:32]
            assert [i for i, b in enumerate(bits) if b] == [0, 2, 16 + 0, 16 + 15]
            one = await c.read_discrete_inputs(16, count=1, device_id=1)
            assert one.bits[0] is True
    run(scenario())


# --- holding registers and coils: commands ---------------------------------------------------------------

def test_holding_registers_read_back_the_configuration():
    async def scenario():
        async with serving() as (pub, _inbox, _events), client(pub.port) as c:
            size = rmap.table_size(rmap.Table.HOLDING_REGISTERS)
            regs = (await c.read_holding_registers(0, count=size, device_id=1)).registers
            assert regs == rmap.holding_values(pub.profile)
            by_name = {p.name: regs[p.address] for p in rmap.HOLDING_REGISTERS}
            assert by_name["zone_set_count"] == 2 and by_name["zone_count"] == 2
            assert by_name["protective_zone_bits"] == 0b01 and by_name["warning_zone_bits"] == 0b10
            assert by_name["clear_time_ms"] == 1500
            assert by_name["restart_mode"] == rmap.RESTART_CODES["manual"]
            assert by_name["detector_kind"] == rmap.DETECTOR_CODES["presence"]
            major = int(__version__.split(".")[0])
            assert regs[15] == major and by_name["map_version"] == rmap.MAP_VERSION
    run(scenario())


def test_coil_0_requests_a_reset_on_each_rising_edge_only():
    async def scenario():
        async with serving() as (pub, inbox, _events), client(pub.port) as c:
            assert not (await c.write_coil(0, True, device_id=1)).isError()
            cmds = inbox.take()
            assert cmds.reset and cmds.reset_source.startswith("modbus 127.0.0.1:")
            await c.write_coil(0, True, device_id=1)  # still 1: no new edge
            assert not inbox.take().reset
            await c.write_coil(0, False, device_id=1)
            assert not inbox.take().reset
            await c.write_coils(0, [True, False], device_id=1)
            assert inbox.take().reset
            assert (await c.read_coils(0, count=2, device_id=1)).bits[:2] == [True, False]
    run(scenario())


def test_coil_1_requests_a_flat_field_correction():
    async def scenario():
        async with serving() as (pub, inbox, _events), client(pub.port) as c:
            await c.write_coil(1, True, device_id=1)
            cmds = inbox.take()
            assert cmds.ffc_request and not cmds.reset
    run(scenario())


def test_lifesign_writes_reach_the_inbox_with_the_clock_time():
    now = [100.0]

    async def scenario():
        async with serving(clock=lambda: now[0]) as (pub, inbox, _events), client(pub.port) as c:
            await c.write_register(0, 41, device_id=1)
            now[0] = 101.0
            await c.write_registers(0, [42], device_id=1)
            cmds = inbox.take()
            assert (cmds.plc_lifesign, cmds.plc_lifesign_changed_t) == (42, 101.0)
            rr = await c.read_holding_registers(0, count=1, device_id=1)
            assert rr.registers == [42]
    run(scenario())


def test_zone_set_write_selects_it_and_a_set_that_does_not_exist_gets_illegal_data_value():
    async def scenario():
        async with serving() as (pub, inbox, events), client(pub.port) as c:
            bad = await c.write_register(1, 2, device_id=1)  # only sets 0 and 1 exist
            assert bad.isError() and bad.exception_code == 3
            # ... and the request reaches the safety logic, which raises CONFIG_ERROR (STOP) for it
            cmds = inbox.take()
            assert cmds.zone_set == 2 and cmds.zone_set_source.startswith("modbus ")
            assert events.recent[-1]["kind"] == "write_refused"
            ok = await c.write_register(1, 1, device_id=1)
            assert not ok.isError()
            cmds = inbox.take()
            assert cmds.zone_set == 1 and cmds.zone_set_source.startswith("modbus ")
            # holding register 1 reads back the ACTIVE set: still 0 until the safety logic switched
            regs = (await c.read_holding_registers(1, count=4, device_id=1)).registers
            assert regs == [0, 2, 2, 0b01]  # zone set 0: robot (protective), aisle (warning)
            rr = await c.readwrite_registers(read_address=1, read_count=1, write_address=1, values=[1], device_id=1)
            assert rr.registers == [0]  # FC 23: the read part too shows the active set, not the request
            assert inbox.take().zone_set == 1
            pub.publish(telegram(1, active_zone_set=1))
            regs = (await c.read_holding_registers(1, count=4, device_id=1)).registers
            assert regs == [1, 2, 1, 0b1]  # zone set 1 has one protective zone
            assert (await c.read_input_registers(30, count=1, device_id=1)).registers == [1]
    run(scenario())


def test_writes_to_read_only_registers_get_illegal_data_address_and_change_nothing():
    async def scenario():
        async with serving() as (pub, inbox, events), client(pub.port) as c:
            before = (await c.read_holding_registers(0, count=19, device_id=1)).registers
            single = await c.write_register(9, 1, device_id=1)
            assert single.isError() and single.exception_code == 2
            multi = await c.write_registers(0, [5, 0, 9], device_id=1)  # 0 and 1 writable, 2 is not
            assert multi.isError() and multi.exception_code == 2
            outside = await c.write_register(200, 1, device_id=1)
            assert outside.isError() and outside.exception_code == 2
            coil = await c.write_coil(7, True, device_id=1)
            assert coil.isError() and coil.exception_code == 2
            assert (await c.read_holding_registers(0, count=19, device_id=1)).registers == before
            assert inbox.take().plc_lifesign is None
            refused = [e for e in events.recent if e["kind"] == "write_refused"]
            assert len(refused) == 1 and refused[0]["address"] == 9 and refused[0]["count"] == 1
            assert pub.stats().refused_writes == 4
        # the three after the first, in one event when the interval ends (here: at stop)
        summary = [e for e in events.recent if e["kind"] == "write_refused"][-1]
        assert summary["count"] == 3 and summary["summary"] is True and summary["address"] == 7
    run(scenario())


def test_read_write_multiple_registers_writes_the_lifesign_and_reads_back():
    async def scenario():
        async with serving() as (pub, inbox, _events), client(pub.port) as c:
            rr = await c.readwrite_registers(read_address=0, read_count=3, write_address=0, values=[9],
                                             device_id=1)
            assert rr.registers == [9, 0, 2]
            assert inbox.take().plc_lifesign == 9
    run(scenario())


def test_writes_from_a_peer_outside_write_allow_are_refused_and_logged(caplog):
    async def scenario():
        async with serving(write_allow=["127.0.0.2/32"]) as (pub, inbox, events), client(pub.port) as c:
            pub.publish(telegram(3))
            for response in (await c.write_coil(0, True, device_id=1),
                             await c.write_register(0, 1, device_id=1),
                             await c.write_registers(1, [1], device_id=1)):
                assert response.isError() and response.exception_code == 1
            assert inbox.take() == type(inbox.take())()  # nothing arrived
            assert (await c.read_input_registers(0, count=28, device_id=1)).registers == telegram(3).registers()
            refused = [e for e in events.recent if e["kind"] == "write_refused"]
            assert len(refused) == 1 and refused[0]["reason"] == "peer not in modbus.write_allow"
            assert pub.stats().refused_writes == 3
            connected = [e for e in events.recent if e["kind"] == "client_connected"]
            assert connected[0]["write_allowed"] is False

    with caplog.at_level(logging.WARNING, logger="gateway.fieldbus.modbus"):
        run(scenario())
    assert any("refused write" in r.getMessage() for r in caplog.records)
    assert not any(r.exc_info for r in caplog.records)


# --- protocol details -------------------------------------------------------------------------------------

def test_device_identification_names_vendor_product_and_revision():
    async def scenario():
        async with serving() as (pub, _inbox, _events), client(pub.port) as c:
            basic = await c.read_device_information(device_id=1)
            assert basic.information[0] == VENDOR_NAME.encode()
            assert basic.information[1] == PRODUCT_CODE.encode()
            assert basic.information[2] == __version__.encode()
            regular = await c.read_device_information(read_code=2, device_id=1)
            assert b"Lepton" in regular.information[5]
    run(scenario())


@pytest.mark.parametrize("unit", [1, 0, 255])
def test_the_configured_unit_id_and_0_and_255_are_answered(unit):
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            pub.publish(telegram(5))
            answer = await raw_exchange(pub.port, struct.pack(">BHH", 4, 3, 1), unit=unit)
            assert answer == bytes([4, 2, 0, 5])
    run(scenario())


def test_another_unit_id_gets_gateway_target_failed_to_respond():
    async def scenario():
        async with serving() as (pub, _inbox, _events), client(pub.port) as c:
            rr = await c.read_input_registers(0, count=28, device_id=17)
            assert rr.isError() and rr.exception_code == 0x0B
    run(scenario())


@pytest.mark.parametrize("pdu, code", [
    (bytes([8, 0, 0, 0x12, 0x34]), 1),  # diagnostics: not supported
    (bytes([22, 0, 0, 0xFF, 0xFF, 0, 0]), 1),  # mask write register: not supported
    (bytes([0x41, 1, 2, 3]), 1),  # unknown function code
    (bytes([0x2B, 0x0D, 0, 0]), 1),  # MEI other than read device identification
    (struct.pack(">BHH", 4, 0, 0), 3),  # quantity 0
    (struct.pack(">BHH", 3, 0, 126), 3),  # quantity above 125
    (struct.pack(">BHH", 1, 0, 2001), 3),
    (struct.pack(">BHHB", 4, 0, 1, 0), 3),  # wrong length
    (struct.pack(">BHH", 5, 0, 0x1234), 3),  # coil value neither 0x0000 nor 0xFF00
    (struct.pack(">BHHBH", 16, 0, 2, 2, 1), 3),  # byte count does not match quantity
    (struct.pack(">BHH", 4, 190, 10), 2),  # beyond the input registers (0-191)
    (struct.pack(">BHH", 2, 30, 3), 2),
    (struct.pack(">BHH", 1, 4, 1), 2),  # coils 0-3
])
def test_malformed_requests_get_the_modbus_exception_answer(pdu, code):
    assert check_request(pdu) == code

    async def scenario():
        async with serving() as (pub, _inbox, _events):
            answer = await raw_exchange(pub.port, pdu)
            assert answer == bytes([pdu[0] | 0x80, code])
    run(scenario())


def test_well_formed_requests_pass_the_request_check():
    for pdu in (struct.pack(">BHH", 4, 0, 28), struct.pack(">BHH", 2, 0, 32), struct.pack(">BHH", 5, 0, 0xFF00),
                struct.pack(">BHHBB", 15, 0, 2, 1, 1), struct.pack(">BHHHHBH", 23, 0, 19, 0, 1, 2, 7),
                bytes([0x2B, 0x0E, 1, 0])):
        assert check_request(pdu) == 0


def test_a_client_sending_garbage_is_dropped_and_the_others_keep_being_served(caplog):
    async def scenario():
        async with serving() as (pub, _inbox, events), client(pub.port) as c:
            pub.publish(telegram(9))
            reader, writer = await asyncio.open_connection("127.0.0.1", pub.port)
            writer.write(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
            assert await asyncio.wait_for(reader.read(100), 3) == b""  # closed by the server
            writer.close()
            assert decode((await c.read_input_registers(0, count=28, device_id=1)).registers).counter == 9
            dropped = [e for e in events.recent if e["kind"] == "client_dropped"]
            assert len(dropped) == 1 and "not Modbus TCP" in dropped[0]["reason"]
            assert pub.stats().dropped == 1

    with caplog.at_level(logging.INFO, logger="gateway.fieldbus.modbus"):
        run(scenario())
    assert not any(r.exc_info for r in caplog.records)


def test_pipelined_requests_are_all_answered_in_order():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            pub.publish(telegram(11))
            reader, writer = await asyncio.open_connection("127.0.0.1", pub.port)
            writer.write(b"".join(mbap(struct.pack(">BHH", 4, 3, 1), tid=i) for i in range(1, 11)))
            answers = [await asyncio.wait_for(read_answer(reader), 3) for _ in range(10)]
            writer.close()
            assert [struct.unpack(">H", a[:2])[0] for a in answers] == list(range(1, 11))
            assert all(a[7:] == bytes([4, 2, 0, 11]) for a in answers)
    run(scenario())


def test_more_than_max_clients_are_refused_and_the_others_keep_working():
    async def scenario():
        async with serving(max_clients=2) as (pub, _inbox, events):
            async with client(pub.port) as a, client(pub.port) as b:
                reader, writer = await asyncio.open_connection("127.0.0.1", pub.port)
                assert await asyncio.wait_for(reader.read(100), 3) == b""
                writer.close()
                for c in (a, b):
                    assert not (await c.read_input_registers(0, count=28, device_id=1)).isError()
                assert pub.stats().clients == 2 and pub.stats().rejected == 1
                assert any(e["kind"] == "client_dropped" and "max_clients" in e["reason"] for e in events.recent)
            await asyncio.sleep(0.1)
            assert pub.stats().clients == 0
    run(scenario())


def test_a_silent_client_is_closed_after_the_idle_timeout():
    async def scenario():
        async with serving(idle_timeout_s=0.3) as (pub, _inbox, events):
            reader, writer = await asyncio.open_connection("127.0.0.1", pub.port)
            writer.write(mbap(struct.pack(">BHH", 4, 0, 1))[:5])  # a partial frame, then silence
            assert await asyncio.wait_for(reader.read(100), 5) == b""
            writer.close()
            assert pub.stats().idle_timeouts == 1
            assert any(e["kind"] == "client_disconnected" and "idle" in e["reason"] for e in events.recent)
    run(scenario())


def test_stop_closes_clients_and_releases_the_port():
    async def scenario():
        async with serving() as (pub, _inbox, events):
            port = pub.port
            reader, writer = await asyncio.open_connection("127.0.0.1", port)
            await pub.stop()
            assert await asyncio.wait_for(reader.read(100), 3) == b""
            writer.close()
            assert pub.port == 0
            assert any(e["kind"] == "client_disconnected" and e["reason"] == "server stopped"
                       for e in events.recent)
            again = ModbusPublisher(pub.profile, GatewayCommands())
            await again.start()
            assert again.port == port
            await again.stop()
    run(scenario())


def test_a_port_in_use_is_a_clear_error():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            other = ModbusPublisher(pub.profile, GatewayCommands())
            with pytest.raises(OSError, match=r"modbus\.port: cannot listen on 127\.0\.0\.1:\d+"):
                await other.start()
    run(scenario())


def test_a_disabled_server_opens_no_port():
    async def scenario():
        profile = make_profile(enabled=False)
        pub = ModbusPublisher(profile, GatewayCommands())
        await pub.start()
        assert pub.port == 0
        with pytest.raises(OSError):
            await asyncio.open_connection("127.0.0.1", profile.modbus.port)
        await pub.stop()
    run(scenario())


# --- Modbus/TCP Security (TLS) ----------------------------------------------------------------------------

def make_certificates(tmp: Path) -> dict[str, Path]:
    """A CA, a server certificate for 127.0.0.1 and a client certificate, made with the openssl CLI."""
    openssl = require_tool("openssl")

    def sh(*args: str) -> None:
        subprocess.run([openssl, *args], cwd=tmp, check=True, capture_output=True, timeout=60)

    ec = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes")  # EC: fast to make
    sh("req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "2", "-subj", "/CN=test modbus CA")
    (tmp / "server.ext").write_text("subjectAltName=IP:127.0.0.1\n")
    for name in ("server", "client"):
        sh("req", *ec, "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}")
        sh("x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
           "-out", f"{name}.pem", "-days", "2", *(["-extfile", "server.ext"] if name == "server" else []))
    return {n: tmp / n for n in ("ca.pem", "server.pem", "server.key", "client.pem", "client.key")}


def test_tls_clients_with_a_certificate_read_the_block_and_others_are_rejected(tmp_path):
    certs = make_certificates(tmp_path)

    async def scenario():
        tls = {"enabled": True, "port": free_port(), "certfile": str(certs["server.pem"]),
               "keyfile": str(certs["server.key"]), "cafile": str(certs["ca.pem"])}
        async with serving(tls=tls) as (pub, _inbox, events):
            assert pub.tls_port == tls["port"]
            pub.publish(telegram(21))
            ctx = ssl.create_default_context(cafile=str(certs["ca.pem"]))
            ctx.load_cert_chain(str(certs["client.pem"]), str(certs["client.key"]))
            c = AsyncModbusTlsClient("127.0.0.1", port=pub.tls_port, sslctx=ctx, timeout=3, retries=0,
                                     reconnect_delay=0)
            assert await c.connect()
            rr = await c.read_input_registers(0, count=28, device_id=1)
            assert rr.registers == telegram(21).registers()
            c.close()
            assert any(e["kind"] == "client_connected" and e["tls"] for e in events.recent)

            no_cert = ssl.create_default_context(cafile=str(certs["ca.pem"]))
            with pytest.raises((ssl.SSLError, ConnectionError, asyncio.IncompleteReadError)):
                reader, writer = await asyncio.open_connection("127.0.0.1", pub.tls_port, ssl=no_cert)
                writer.write(mbap(struct.pack(">BHH", 4, 0, 1)))
                await writer.drain()
                await read_answer(reader)  # TLS 1.3 reports the missing certificate on the first read
            # plain Modbus TCP keeps working alongside
            answer = await raw_exchange(pub.port, struct.pack(">BHH", 4, 3, 1))
            assert answer == bytes([4, 2, 0, 21])
    run(scenario())


def test_tls_with_a_missing_certificate_is_a_clear_error(tmp_path):
    async def scenario():
        profile = make_profile(tls={"enabled": True, "port": free_port(), "certfile": str(tmp_path / "nope.pem"),
                                    "keyfile": str(tmp_path / "nope.key")})
        pub = ModbusPublisher(profile, GatewayCommands())
        with pytest.raises(ProfileError, match="modbus.tls.certfile"):
            await pub.start()
        await pub.stop()
    run(scenario())


def test_tls_enabled_without_a_certificate_is_a_profile_error():
    with pytest.raises(ProfileError, match=r"modbus\.tls\.certfile: needed when modbus\.tls\.enabled"):
        make_profile(tls={"enabled": True})


def test_repeated_refused_writes_are_one_event_per_interval_with_the_count_and_few_log_lines(caplog):
    now = [0.0]

    async def scenario():
        async with serving(clock=lambda: now[0]) as (pub, _inbox, events), client(pub.port) as c:
            for _ in range(5):
                await c.write_register(9, 1, device_id=1)
            refused = [e for e in events.recent if e["kind"] == "write_refused"]
            assert [e["count"] for e in refused] == [1]  # the first at once
            now[0] = 10.5
            pub.publish(telegram(1))  # the interval ended: its count in one event
            refused = [e for e in events.recent if e["kind"] == "write_refused"]
            assert [e["count"] for e in refused] == [1, 4]
            await c.write_register(9, 1, device_id=1)
            now[0] = 40.0
            pub.publish(telegram(2))
            await c.write_register(9, 1, device_id=1)  # after a quiet interval: at once again
            refused = [e for e in events.recent if e["kind"] == "write_refused"]
            assert [e["count"] for e in refused] == [1, 4, 1, 1]
            assert pub.stats().refused_writes == 7

    with caplog.at_level(logging.WARNING, logger="gateway.fieldbus.modbus"):
        run(scenario())
    lines = [r.getMessage() for r in caplog.records if "refused write" in r.getMessage()]
    assert len(lines) == 3 and "4 more like this" in lines[1]


def test_a_telegram_published_before_start_is_served_from_the_start():
    async def scenario():
        profile = make_profile()
        pub = ModbusPublisher(profile, GatewayCommands())
        pub.publish(telegram(77))
        await pub.start()
        try:
            answer = await raw_exchange(pub.port, struct.pack(">BHH", 4, 3, 1))
            assert answer == bytes([4, 2, 0, 77])
        finally:
            await pub.stop()
    run(scenario())


def test_write_allow_matches_networks_and_ipv4_mapped_addresses():
    pub = ModbusPublisher(make_profile(write_allow=["10.1.0.0/16", "::1/128"]), GatewayCommands())
    assert pub.write_allowed("10.1.2.3") and pub.write_allowed("::ffff:10.1.2.3") and pub.write_allowed("::1")
    assert not pub.write_allowed("10.2.0.1") and not pub.write_allowed("127.0.0.1")
    assert not pub.write_allowed("not an address")


def test_a_client_with_more_than_16_requests_in_flight_is_dropped():
    async def scenario():
        async with serving() as (pub, _inbox, events):
            reader, writer = await asyncio.open_connection("127.0.0.1", pub.port)
            writer.write(b"".join(mbap(struct.pack(">BHH", 4, 0, 1), tid=i) for i in range(40)))
            with contextlib.suppress(ConnectionResetError):
                assert await asyncio.wait_for(reader.read(), 3) == b""
            writer.close()
            assert any(e["kind"] == "client_dropped" and "16 requests" in e["reason"] for e in events.recent)
    run(scenario())


def test_device_identification_objects_that_do_not_fit_one_pdu_are_announced_as_more_follows():
    objects = {0: b"v" * 100, 1: b"p" * 100, 2: b"r" * 60}
    pdu = device_identification_pdu(1, 0x82, objects)
    assert len(pdu) <= MAX_PDU_SIZE
    assert pdu[:7] == bytes([0x2B, 0x0E, 1, 0x82, 0xFF, 2, 2])  # more follows, from object 2; two objects
    assert device_identification_pdu(1, 0x82, {0: b"v"})[4:7] == bytes([0, 0, 1])


def test_the_probe_reads_the_block_and_reports_exception_answers():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            pub.publish(telegram(31))

            def probe() -> tuple[list[int], int]:
                with Probe("127.0.0.1", pub.port, unit=1, timeout=3) as p:
                    block = p.read_registers(0, 28)
                    try:
                        p.read_registers(190, 10)
                    except ModbusError as err:
                        return block, err.code
                return block, 0
            block, code = await asyncio.to_thread(probe)
            assert block == telegram(31).registers() and code == 2
    run(scenario())


NO_PYMODBUS = """
import asyncio, sys
sys.modules["pymodbus"] = None  # any import of pymodbus now fails
from gateway.fieldbus.mbap import Probe
from gateway.fieldbus.modbus import ModbusPublisher
from gateway.profile import load_profile
from gateway.telegram import SafetyState, Telegram
from gateway.view import GatewayCommands

async def main():
    pub = ModbusPublisher(load_profile(data={"modbus": {"port": int(sys.argv[1])}}), GatewayCommands())
    await pub.start()
    pub.publish(Telegram(state=SafetyState.RUN, counter=5))
    block = await asyncio.to_thread(lambda: Probe("127.0.0.1", pub.port, 1).read_registers(0, 28))
    await pub.stop()
    print(block[3], [m for m in sys.modules if m.startswith("pymodbus")])
asyncio.run(main())
"""


def test_the_server_and_the_health_probe_run_without_pymodbus():
    import sys

    done = subprocess.run([sys.executable, "-c", NO_PYMODBUS, str(free_port())], capture_output=True, text=True,
                          timeout=60, cwd=Path(__file__).resolve().parents[2])
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[0] == "5 ['pymodbus']"  # only the blocked entry: nothing imported it


def test_the_publisher_is_built_from_a_context_and_its_stats_are_a_dataclass():
    from gateway.plugins import load
    from gateway.publisher import PUBLISHERS, PublisherContext

    profile = make_profile()
    commands = GatewayCommands(CommandInbox())
    context = PublisherContext(profile, commands, EventLog(), view=None)  # type: ignore[arg-type]
    pub = load(PUBLISHERS["modbus"].target).from_context(context)
    assert isinstance(pub, ModbusPublisher) and pub.commands is commands
    stats = pub.stats()
    assert isinstance(stats, ModbusStats) and stats.as_dict()["clients"] == 0
    assert pub.linger_s() == 0.0


# --- teach-in, registers 28-63, device identification streams, max_clients, linger -------------------------

def test_coils_2_and_3_request_a_teach_in_start_and_cancel_on_rising_edges():
    async def scenario():
        async with serving() as (pub, inbox, _events), client(pub.port) as c:
            assert not (await c.write_coil(2, True, device_id=1)).isError()
            cmds = inbox.take()
            assert cmds.teach == "start" and cmds.teach_source.startswith("modbus 127.0.0.1:")
            await c.write_coil(2, True, device_id=1)  # still 1: no new edge
            assert inbox.take().teach is None
            assert not (await c.write_coil(3, True, device_id=1)).isError()
            assert inbox.take().teach == "cancel"
            await c.write_coils(2, [False, False], device_id=1)
            await c.write_coils(2, [True, False], device_id=1)
            assert inbox.take().teach == "start"
            assert pub.stats().teach_requests == 3
    run(scenario())


def test_registers_28_to_63_carry_teach_crc_active_set_and_fence_counts_and_0_to_27_stay_the_telegram():
    async def scenario():
        async with serving() as (pub, _inbox, _events), client(pub.port) as c:
            t = telegram(7, teach_crc=0xDEADBEEF, active_zone_set=1, fence_counts=((3, 2), (70000, 0)))
            pub.publish(t)
            block = (await c.read_input_registers(0, count=28, device_id=1)).registers
            assert block == t.registers() and decode(block).counter == 7  # exactly as in map version 1
            extra = (await c.read_input_registers(28, count=36, device_id=1)).registers
            assert extra[:4] == [0xDEAD, 0xBEEF, 1, 0]
            assert extra[4:8] == [3, 2, 0xFFFF, 0] and extra[8:] == [0] * 28
            whole = (await c.read_input_registers(0, count=64, device_id=1)).registers
            assert whole == block + extra
    run(scenario())


async def device_id_raw(port: int, read_code: int, object_id: int) -> bytes:
    return await raw_exchange(port, bytes([0x2B, 0x0E, read_code, object_id]))


def parse_device_id(answer: bytes) -> tuple[int, int, int, dict[int, bytes]]:
    """(read code, conformity, more follows, objects) of an FC 43/14 answer PDU."""
    assert answer[:2] == b"\x2b\x0e", answer
    read_code, conformity, more, _next, count = answer[2:7]
    objects, i = {}, 7
    for _ in range(count):
        oid, size = answer[i], answer[i + 1]
        objects[oid] = answer[i + 2:i + 2 + size]
        i += 2 + size
    assert i == len(answer)
    return read_code, conformity, more, objects


@pytest.mark.parametrize("object_id", [3, 0x80, 0xFF])
def test_a_basic_stream_from_an_object_outside_it_restarts_at_object_0(object_id):
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            code, conformity, more, objects = parse_device_id(await device_id_raw(pub.port, 1, object_id))
            assert code == 1 and more == 0 and sorted(objects) == [0, 1, 2]
            assert conformity == 0x82  # regular identification: what is served, no extended objects
            async with client(pub.port) as c:
                rr = await c.read_device_information(read_code=1, object_id=object_id, device_id=1)
                assert sorted(rr.information) == [0, 1, 2] and rr.conformity == 0x82
    run(scenario())


def test_device_identification_streams_and_single_objects_follow_the_spec():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            _code, _conf, _more, regular = parse_device_id(await device_id_raw(pub.port, 2, 0))
            assert sorted(regular) == [0, 1, 2, 4, 5, 6] and regular[6] == b"unnamed"
            _code, _conf, _more, tail = parse_device_id(await device_id_raw(pub.port, 2, 5))
            assert sorted(tail) == [5, 6]  # a stream starting at a served object starts there
            _code, _conf, _more, restart = parse_device_id(await device_id_raw(pub.port, 2, 3))
            assert sorted(restart) == [0, 1, 2, 4, 5, 6]  # 3 (VendorUrl) is not served: restart
            _code, _conf, _more, one = parse_device_id(await device_id_raw(pub.port, 4, 4))
            assert list(one) == [4]
            assert await device_id_raw(pub.port, 4, 3) == bytes([0xAB, 2])
            assert await device_id_raw(pub.port, 4, 0x80) == bytes([0xAB, 2])
    run(scenario())


def test_an_idle_connection_of_the_same_host_makes_room_for_a_new_one():
    async def scenario():
        async with serving(max_clients=2) as (pub, _inbox, events):
            async with client(pub.port) as a, client(pub.port):
                await a.read_input_registers(0, count=1, device_id=1)
                await asyncio.sleep(1.1)  # a and b idle longer than IDLE_EVICT_S; b is idle longest
                await a.read_input_registers(0, count=1, device_id=1)
                await asyncio.sleep(0.05)
                async with client(pub.port) as fresh:
                    assert not (await fresh.read_input_registers(0, count=28, device_id=1)).isError()
                    assert pub.stats().evicted == 1 and pub.stats().clients == 2
                    assert not (await a.read_input_registers(0, count=1, device_id=1)).isError()
                assert any(e["kind"] == "client_disconnected" and "evicted" in e["reason"] for e in events.recent)
    run(scenario())


def test_read_only_clients_cannot_take_the_slot_kept_for_write_allow_hosts():
    async def scenario():
        # 127.0.0.1 may write; clients from 127.0.0.2 are read-only
        async with serving(max_clients=2, write_allow=["127.0.0.1/32"]) as (pub, _inbox, _events):
            async def reader_from(host: str):
                reader, writer = await asyncio.open_connection("127.0.0.1", pub.port, local_addr=(host, 0))
                writer.write(mbap(struct.pack(">BHH", 4, 0, 1)))
                answer = await asyncio.wait_for(reader.read(100), 3)
                return answer, writer
            first, w1 = await reader_from("127.0.0.2")
            assert first[7:9] == b"\x04\x02"
            second, w2 = await reader_from("127.0.0.2")
            assert second == b""  # the last slot is the write_allow hosts'
            async with client(pub.port) as plc:
                assert not (await plc.write_register(0, 5, device_id=1)).isError()
            for w in (w1, w2):
                w.close()
            assert pub.stats().rejected == 1
    run(scenario())


def test_linger_is_two_poll_periods_of_the_slowest_client_capped():
    from gateway.fieldbus.modbus import LINGER_MARGIN_S, MAX_LINGER_S

    async def scenario():
        async with serving() as (pub, _inbox, _events):
            assert pub.linger_s() == 0.0  # nobody connected
            async with client(pub.port) as fast, client(pub.port) as slow:
                for _ in range(5):
                    await fast.read_input_registers(0, count=28, device_id=1)
                    await asyncio.sleep(0.01)
                for _ in range(3):
                    await slow.read_input_registers(0, count=28, device_id=1)
                    await asyncio.sleep(0.2)
                linger = pub.linger_s()
                assert 2 * 0.2 + LINGER_MARGIN_S <= linger <= MAX_LINGER_S
                assert linger < 2 * 0.2 * 3  # the slow client's period, not a multiple of it
    run(scenario())
