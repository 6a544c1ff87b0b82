"""Modbus TCP server read and written by `mbpoll`, a real Modbus master process we did not write."""

from __future__ import annotations

import asyncio
import re

from gateway.telegram import SafetyState, decode, next_counter
from tests.conftest import require_tool
from tests.fieldbus.test_modbus import run, serving, telegram

VALUE_LINE = re.compile(r"^\[(\d+)\]:\s+(-?\d+)", re.MULTILINE)


async def mbpoll(port: int, *options: str, values: tuple[str, ...] = ()) -> tuple[int, str, str]:
    """Run mbpoll once (-1) with 0-based addresses (-0) against the server; (exit status, stdout, stderr)."""
    exe = require_tool("mbpoll")
    proc = await asyncio.create_subprocess_exec(
        exe, "-m", "tcp", "-a", "1", "-0", "-1", "-o", "3", "-p", str(port), *options, "127.0.0.1", *values,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
    out, err = await asyncio.wait_for(proc.communicate(), 20)
    return proc.returncode or 0, out.decode(), err.decode()


def values_of(stdout: str) -> dict[int, int]:
    """{address: value} from mbpoll's `[addr]: value (signed)` lines."""
    return {int(a): int(v) for a, v in VALUE_LINE.findall(stdout)}


SLAVE_LINE = re.compile(r"^-- Polling slave (\d+)\.\.\.$", re.MULTILINE)


def values_per_unit(stdout: str) -> dict[int, dict[int, int]]:
    """{unit id: {address: value}} from one mbpoll run over several slaves (`-a 1,2`); a unit that answered
    an exception has no values."""
    parts = SLAVE_LINE.split(stdout)
    return {int(unit): values_of(text) for unit, text in zip(parts[1::2], parts[2::2], strict=True)}


async def read_block(port: int) -> list[int]:
    status, out, err = await mbpoll(port, "-t", "3", "-r", "0", "-c", "28")
    assert status == 0, err
    values = values_of(out)
    return [values[i] for i in range(28)]


def test_mbpoll_reads_the_status_block_stop_run_stop_with_an_advancing_counter():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            states = [SafetyState.STOP] * 8 + [SafetyState.RUN] * 8 + [SafetyState.STOP] * 8

            async def publish_at_fixed_rate():
                counter = 0
                for state in states:
                    counter = next_counter(counter)
                    pub.publish(telegram(counter, state, zone_clear_bits=0b11 if state else 0))
                    await asyncio.sleep(0.1)

            task = asyncio.create_task(publish_at_fixed_rate())
            seen = []
            while not task.done():
                t = decode(await read_block(pub.port))  # the CRC checks, as a PLC would check it
                seen.append((t.counter, t.state))
            await task
            final = decode(await read_block(pub.port))
            counters = [n for n, _ in seen]
            assert counters == sorted(counters) and len(set(counters)) >= 4
            assert final.counter == len(states) and final.state is SafetyState.STOP
            phases = [s for i, (_, s) in enumerate(seen) if i == 0 or s != seen[i - 1][1]]
            assert phases == [SafetyState.STOP, SafetyState.RUN, SafetyState.STOP]
    run(scenario(), timeout=60)


def test_mbpoll_one_based_references_without_dash_zero_are_one_more():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            pub.publish(telegram(1234))
            exe = require_tool("mbpoll")
            proc = await asyncio.create_subprocess_exec(
                exe, "-m", "tcp", "-a", "1", "-1", "-p", str(pub.port), "-t", "3", "-r", "4", "-c", "1",
                "127.0.0.1", stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            out, _ = await proc.communicate()
            assert values_of(out.decode()) == {4: 1234}  # reference 4 = register 3, the counter
    run(scenario())


def test_mbpoll_reads_the_zone_clear_and_fault_discrete_inputs():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            pub.publish(telegram(2, SafetyState.STOP, zone_clear_bits=0b10, fault_bits=0b1))
            status, out, err = await mbpoll(pub.port, "-t", "1", "-r", "0", "-c", "32")
            assert status == 0, err
            assert [a for a, v in values_of(out).items() if v] == [1, 16]
    run(scenario())


def test_a_reset_written_to_coil_0_by_mbpoll_arrives_in_the_inbox():
    async def scenario():
        async with serving() as (pub, inbox, _events):
            status, out, err = await mbpoll(pub.port, "-t", "0", "-r", "0", values=("1",))
            assert status == 0 and "Written 1 references" in out, err
            cmds = inbox.take()
            assert cmds.reset and cmds.reset_source.startswith("modbus 127.0.0.1:")
            await mbpoll(pub.port, "-t", "0", "-r", "0", values=("0",))
            await mbpoll(pub.port, "-t", "0", "-r", "0", values=("1",))
            assert inbox.take().reset  # the next rising edge is the next reset
    run(scenario())


def test_mbpoll_writes_the_lifesign_and_the_zone_set():
    async def scenario():
        async with serving() as (pub, inbox, _events):
            status, _out, err = await mbpoll(pub.port, "-t", "4", "-r", "0", values=("17", "1"))
            assert status == 0, err
            cmds = inbox.take()
            assert cmds.plc_lifesign == 17 and cmds.zone_set == 1
    run(scenario())


def test_mbpoll_writes_to_read_only_registers_and_bad_values_are_refused():
    async def scenario():
        async with serving() as (pub, inbox, _events):
            status, _out, err = await mbpoll(pub.port, "-t", "4", "-r", "9", values=("7",))
            assert status != 0 and "Illegal data address" in err
            status, _out, err = await mbpoll(pub.port, "-t", "4", "-r", "1", values=("5",))
            assert status != 0 and "Illegal data value" in err
            assert inbox.take().zone_set == 5  # forwarded: the safety logic raises CONFIG_ERROR for it
    run(scenario())


def test_mbpoll_writes_from_a_peer_outside_write_allow_are_refused_but_reads_work():
    async def scenario():
        async with serving(write_allow=["127.0.0.2/32"]) as (pub, inbox, events):
            pub.publish(telegram(5))
            status, _out, err = await mbpoll(pub.port, "-t", "0", "-r", "0", values=("1",))
            assert status != 0 and "Illegal function" in err
            assert not inbox.take().reset
            assert decode(await read_block(pub.port)).counter == 5
            assert any(e["kind"] == "write_refused" for e in events.recent)
    run(scenario())
