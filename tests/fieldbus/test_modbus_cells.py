"""Modbus with several cells and cameras (issue #15): one unit id per cell, the camera stream-health blocks.

A real server on 127.0.0.1 with a profile of two cameras and two cells, hand-made per-cell telegrams and a
small GatewayView of our own (the cameras' health); pymodbus, raw sockets and mbpoll as the peers.
"""

from __future__ import annotations

import contextlib
import logging
import struct
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.cells import layout_of
from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.faults import Fault
from gateway.fieldbus import register_map as rmap
from gateway.fieldbus.modbus import ModbusPublisher
from gateway.profile import Profile, load_profile
from gateway.telegram import SafetyState, Telegram, decode
from gateway.view import CameraHealth, GatewayCommands, GatewaySnapshot
from tests.conftest import free_port
from tests.fieldbus.test_modbus import client, raw_exchange, run, serving
from tests.fieldbus.test_modbus_mbpoll import mbpoll, values_per_unit

ZONES = [{"name": "robot", "role": "protective", "rect": [0, 0, 80, 120]},
         {"name": "aisle", "role": "warning", "rect": [80, 0, 160, 120]}]
NAME = "line-3"


def cells_profile(**modbus: object) -> Profile:
    """Two cameras (left 0.8 s, right 0.5 s frame timeout), two cells: cell-a (unit 1, both cameras, one
    protective zone, two zone sets) and cell-b (unit 7, the right camera, a warning and a protective zone)."""
    cameras = [{"name": name, "source": {"kind": "synthetic"}, "zones": ZONES, "frame_timeout_s": timeout,
                "zone_sets": [{"name": "narrow", "zones": ZONES[:1]}]}
               for name, timeout in (("left", 0.8), ("right", 0.5))]
    both = [{"camera": "left", "zone": "robot"}, {"camera": "right", "zone": "robot"}]
    cells = [
        {"name": "cell-a", "restart": "manual", "clear_time_s": 1.5,
         "zone_sets": [{"name": "main", "zones": [{"name": "robot", "cameras": both}]},
                       {"name": "narrow", "zones": [{"name": "robot", "cameras": both}]}]},
        {"name": "cell-b", "modbus_unit_id": 7, "restart": "auto", "clear_time_s": 0.5,
         "zone_sets": [{"name": "main", "zones": [
             {"name": "aisle", "cameras": [{"camera": "right", "zone": "aisle"}]},
             {"name": "robot", "cameras": [{"camera": "right", "zone": "robot"}]}]}]},
    ]
    return load_profile(data={"name": NAME, "cameras": cameras, "cells": cells,
                              "modbus": {"port": free_port(), **modbus}})


class HealthView:
    """A GatewayView whose cameras' health the test sets (the Modbus server reads nothing else of it)."""

    def __init__(self, health: tuple[CameraHealth, ...] = ()) -> None:
        self.health = health

    def snapshot(self) -> GatewaySnapshot:
        raise AssertionError("the Modbus server needs only camera_health()")

    def camera_health(self) -> tuple[CameraHealth, ...]:
        return self.health


@dataclass
class Cells:
    """A started server of `cells_profile()` with one inbox per cell."""

    pub: ModbusPublisher
    inboxes: list[CommandInbox]
    root: CommandInbox  # the gateway-wide inbox: no Modbus write may land here
    events: EventLog
    view: HealthView


@contextlib.asynccontextmanager
async def serving_cells(**modbus: object) -> AsyncIterator[Cells]:
    profile = cells_profile(**modbus)
    inboxes = [CommandInbox(), CommandInbox()]
    root = CommandInbox()
    commands = GatewayCommands(root, cells=[GatewayCommands(inbox) for inbox in inboxes])
    events, view = EventLog(), HealthView()
    pub = ModbusPublisher(profile, commands, events, view=view)
    await pub.start()
    try:
        yield Cells(pub, inboxes, root, events, view)
    finally:
        await pub.stop()


def cell_telegram(cell: int, counter: int, state: SafetyState = SafetyState.RUN, **kw: Any) -> Telegram:
    return Telegram(state=state, counter=counter, zone_clear_bits=kw.pop("zone_clear_bits", 0b1),
                    profile_crc=0xC0FFEE00 + cell, cell=cell, **kw)


def publish_both(pub: ModbusPublisher) -> tuple[Telegram, Telegram]:
    a = cell_telegram(0, 5, people=1, zone_people=(1,) + (0,) * 15, active_zone_set=1, fence_counts=((3, 4),))
    b = cell_telegram(1, 900, SafetyState.STOP, zone_clear_bits=0b10, fault_bits=int(Fault.NO_FRAME))
    pub.publish(a)
    pub.publish(b)
    return a, b


def test_the_units_of_a_profile_are_its_cells_and_0_and_255_only_with_one_cell():
    assert rmap.unit_ids(layout_of(cells_profile())) == {1: 0, 7: 1}
    one = load_profile(data={"zones": ZONES, "modbus": {"unit_id": 5}})
    assert rmap.unit_ids(layout_of(one)) == {5: 0, 0: 0, 255: 0}
    text = rmap.units_text(cells_profile())
    assert "unit 1: cell 0 'cell-a' (cameras left, right)" in text and "unit 7: cell 1 'cell-b'" in text
    assert "unit 0 and 255: the gateway itself" in text and "camera 1 'right': input registers 72-79" in text


def test_each_unit_id_serves_the_telegram_of_its_own_cell():
    async def scenario():
        async with serving_cells() as s, client(s.pub.port) as c:
            a, b = publish_both(s.pub)
            for unit, t in ((1, a), (7, b)):
                block = (await c.read_input_registers(0, count=64, device_id=unit)).registers
                assert block[:28] == t.registers() and decode(block[:28]).counter == t.counter  # CRC checked
                assert block[28:] == rmap.extra_input_registers(t)
                bits = (await c.read_discrete_inputs(0, count=32, device_id=unit)).bits[:32]
                assert [i for i, bit in enumerate(bits) if bit] == ([0] if unit == 1 else [1, 16])
            assert s.pub.stats().telegrams == 2
            # a newer telegram of one cell changes that unit only
            s.pub.publish(cell_telegram(1, 901, SafetyState.STOP))
            assert decode((await c.read_input_registers(0, count=28, device_id=1)).registers).counter == 5
            assert decode((await c.read_input_registers(0, count=28, device_id=7)).registers).counter == 901
    run(scenario())


@pytest.mark.parametrize("unit", [2, 17, 247])
def test_a_unit_id_without_a_cell_gets_gateway_target_failed_to_respond(unit):
    async def scenario():
        async with serving_cells() as s, client(s.pub.port) as c:
            publish_both(s.pub)
            rr = await c.read_input_registers(0, count=28, device_id=unit)
            assert rr.isError() and rr.exception_code == 0x0B
            wr = await c.write_coil(0, True, device_id=unit)
            assert wr.isError() and wr.exception_code == 0x0B
            assert not any(inbox.take().reset for inbox in (*s.inboxes, s.root))
    run(scenario())


@pytest.mark.parametrize("unit", [0, 255])
def test_0_and_255_are_no_cell_with_several_cells_and_a_broadcast_reset_resets_nothing(unit):
    async def scenario():
        async with serving_cells() as s:
            publish_both(s.pub)
            for pdu in (struct.pack(">BHH", 4, 0, 28), struct.pack(">BHH", 3, 0, 19), struct.pack(">BHH", 2, 0, 32),
                        struct.pack(">BHH", 1, 0, 4), struct.pack(">BHH", 4, 60, 8)):
                assert await raw_exchange(s.pub.port, pdu, unit=unit) == bytes([pdu[0] | 0x80, 0x0B])
            for pdu in (struct.pack(">BHH", 5, 0, 0xFF00), struct.pack(">BHH", 6, 0, 42),
                        struct.pack(">BHHBH", 16, 1, 1, 2, 0)):
                assert await raw_exchange(s.pub.port, pdu, unit=unit) == bytes([pdu[0] | 0x80, 0x0B])
            for inbox in (*s.inboxes, s.root):
                cmds = inbox.take()
                assert not cmds.reset and cmds.plc_lifesign is None and cmds.zone_set is None
            refused = [e for e in s.events.recent if e["kind"] == "write_refused"]
            assert refused and refused[0]["reason"] == "no cell answers on this unit id"
            # what the gateway itself answers there: its identification and the camera blocks
            answer = await raw_exchange(s.pub.port, struct.pack(">BBBB", 43, 14, 4, 6), unit=unit)
            assert answer[:2] == bytes([43, 14]) and answer[-len(NAME):] == NAME.encode()
            answer = await raw_exchange(s.pub.port, struct.pack(">BHH", 4, 64, 8), unit=unit)
            assert answer[:2] == bytes([4, 16])
    run(scenario())


def test_writes_to_a_unit_reach_its_cell_only():
    async def scenario():
        async with serving_cells() as s, client(s.pub.port) as c:
            a, b = s.inboxes
            assert not (await c.write_coil(0, True, device_id=7)).isError()
            cmds_a, cmds_b = a.take(), b.take()
            assert cmds_b.reset and cmds_b.reset_source.endswith(" unit 7") and not cmds_a.reset
            # coil edges are per unit: coil 0 of unit 7 is 1 now, coil 0 of unit 1 is still 0
            assert (await c.read_coils(0, count=1, device_id=1)).bits[0] is False
            assert not (await c.write_coil(0, True, device_id=1)).isError()
            assert a.take().reset and not b.take().reset
            await c.write_coil(1, True, device_id=1)  # FFC of cell-a's cameras
            await c.write_coil(2, True, device_id=7)  # teach-in of cell-b
            cmds_a, cmds_b = a.take(), b.take()
            assert cmds_a.ffc_request and not cmds_b.ffc_request
            assert cmds_b.teach == "start" and cmds_a.teach is None
            await c.write_register(0, 41, device_id=1)
            await c.write_registers(0, [77, 1], device_id=1)  # life-sign and zone set 1 of cell-a
            cmds_a, cmds_b = a.take(), b.take()
            assert (cmds_a.plc_lifesign, cmds_a.zone_set) == (77, 1) and cmds_b.plc_lifesign is None
            bad = await c.write_register(1, 1, device_id=7)  # cell-b has one zone set: 03, and CONFIG_ERROR
            assert bad.isError() and bad.exception_code == 3
            assert b.take().zone_set == 1 and a.take().zone_set is None
            assert (await c.read_holding_registers(0, count=1, device_id=1)).registers == [77]
            assert (await c.read_holding_registers(0, count=1, device_id=7)).registers == [0]
            assert s.root.take() == CommandInbox().take()  # nothing went to the gateway-wide inbox
            assert s.pub.stats().resets == 2
    run(scenario())


def test_the_holding_registers_read_back_each_cells_configuration():
    async def scenario():
        async with serving_cells() as s, client(s.pub.port) as c:
            size = rmap.table_size(rmap.Table.HOLDING_REGISTERS)
            by_unit = {}
            for unit in (1, 7):
                regs = (await c.read_holding_registers(0, count=size, device_id=unit)).registers
                by_unit[unit] = {p.name: regs[p.address] for p in rmap.HOLDING_REGISTERS}
            a, b = by_unit[1], by_unit[7]
            assert (a["zone_set_count"], a["zone_count"], a["protective_zone_bits"], a["warning_zone_bits"]) == (
                2, 1, 0b1, 0)
            assert (b["zone_set_count"], b["zone_count"], b["protective_zone_bits"], b["warning_zone_bits"]) == (
                1, 2, 0b10, 0b01)
            assert (a["restart_mode"], a["clear_time_ms"]) == (rmap.RESTART_CODES["manual"], 1500)
            assert (b["restart_mode"], b["clear_time_ms"]) == (rmap.RESTART_CODES["auto"], 500)
            assert a["frame_timeout_ms"] == 800 and b["frame_timeout_ms"] == 500  # the longest of its cameras
            assert (a["unit_id"], b["unit_id"]) == (1, 7)
            assert a["detector_kind"] == b["detector_kind"] == rmap.DETECTOR_CODES["presence"]
            assert a["map_version"] == rmap.MAP_VERSION == 3
            # the read-back follows each cell's ACTIVE zone set
            publish_both(s.pub)  # cell-a's telegram says set 1 is active
            regs = (await c.read_holding_registers(1, count=3, device_id=1)).registers
            assert regs == [1, 2, 1]
            regs = (await c.read_holding_registers(1, count=3, device_id=7)).registers
            assert regs == [0, 1, 2]
    run(scenario())


def test_device_identification_names_the_cell_of_each_unit():
    async def scenario():
        async with serving_cells() as s, client(s.pub.port) as c:
            for unit, cell in ((1, "cell-a"), (7, "cell-b")):
                regular = await c.read_device_information(read_code=2, device_id=unit)
                assert regular.information[6] == f"{NAME}.{cell}".encode()
                assert b"Lepton" in regular.information[5]
            one = await c.read_device_information(read_code=4, object_id=6, device_id=255)
            assert one.information[6] == NAME.encode()
        async with serving() as (pub, _inbox, _events), client(pub.port) as c:  # one cell: as before
            regular = await c.read_device_information(read_code=2, device_id=1)
            assert regular.information[6] == pub.profile.name.encode()
    run(scenario())


def health(index: int, name: str, **kw: Any) -> CameraHealth:
    return CameraHealth(index=index, name=name, **kw)


def test_the_camera_blocks_are_the_same_on_every_unit_and_empty_slots_read_0():
    async def scenario():
        async with serving_cells() as s, client(s.pub.port) as c:
            s.view.health = (
                health(0, "left", fps=8.74, frame_age_ms=40.4, frames=70000, dropped=3, ready=True),
                health(1, "right", fps=0.0, frame_age_ms=0.0, frames=0, fault_bits=int(Fault.NO_FRAME)),
            )
            s.pub.publish(cell_telegram(0, 1))  # a telegram: the next read asks the view again
            left = [0b111, 87, 40, 0, 70000 >> 16, 70000 & 0xFFFF, 3, 0b01]
            right = [0b001, 0, 0xFFFF, int(Fault.NO_FRAME), 0, 0, 0, 0b11]  # no frame yet: not ok, age 65535
            blocks = []
            for unit in (1, 7):
                blocks.append((await c.read_input_registers(64, count=16, device_id=unit)).registers)
                rest = (await c.read_input_registers(80, count=112, device_id=unit)).registers
                assert rest == [0] * 112  # slots 2-15: no camera
            for unit in (0, 255):
                answer = await raw_exchange(s.pub.port, struct.pack(">BHH", 4, 64, 16), unit=unit)
                blocks.append(list(struct.unpack(">16H", answer[2:])))
            assert blocks == [left + right] * 4
            # a read across the cell registers and the camera blocks: both, in one answer
            across = (await c.read_input_registers(60, count=8, device_id=1)).registers
            assert across == [0, 0, 0, 0] + left[:4]
            # a camera that faults: its block says so at the next read after a telegram
            s.view.health = (health(0, "left", frames=70001, fault_bits=int(Fault.FROZEN_STREAM), ready=True),)
            s.pub.publish(cell_telegram(0, 2))
            block = (await c.read_input_registers(64, count=16, device_id=7)).registers
            assert block[:4] == [0b101, 0, 0, int(Fault.FROZEN_STREAM)] and block[8:] == [0] * 8
    run(scenario())


def test_a_one_camera_profile_has_its_camera_in_slot_0_on_1_0_and_255_and_no_view_reads_0():
    async def scenario():
        profile = load_profile(data={"zones": ZONES, "modbus": {"port": free_port()}})
        view = HealthView((health(0, "camera", fps=8.7, frame_age_ms=12, frames=10, ready=True),))
        pub = ModbusPublisher(profile, GatewayCommands(CommandInbox()), EventLog(), view=view)
        await pub.start()
        try:
            for unit in (1, 0, 255):
                answer = await raw_exchange(pub.port, struct.pack(">BHH", 4, 64, 8), unit=unit)
                assert list(struct.unpack(">8H", answer[2:])) == [0b111, 87, 12, 0, 0, 10, 0, 0b1]
        finally:
            await pub.stop()
        async with serving() as (bare, _inbox, _events), client(bare.port) as c:  # built without a view
            assert (await c.read_input_registers(64, count=125, device_id=1)).registers == [0] * 125
    run(scenario())


def test_a_telegram_for_a_cell_without_a_unit_is_not_served_and_logged_once(caplog):
    async def scenario():
        async with serving_cells() as s, client(s.pub.port) as c:
            with caplog.at_level(logging.ERROR, logger="gateway.fieldbus.modbus"):
                for counter in (1, 2, 3):
                    s.pub.publish(cell_telegram(2, counter))
            assert sum("telegram for cell 2" in r.getMessage() for r in caplog.records) == 1
            for unit in (1, 7):
                assert (await c.read_input_registers(0, count=28, device_id=unit)).registers == [0] * 28
    run(scenario())


def test_a_changed_profile_keeps_each_units_lifesign_and_state():
    async def scenario():
        async with serving_cells() as s, client(s.pub.port) as c:
            a, _b = publish_both(s.pub)
            await c.write_register(0, 11, device_id=1)
            await c.write_register(0, 22, device_id=7)
            s.pub.apply_profile(cells_profile(port=s.pub.config.port))
            assert (await c.read_holding_registers(0, count=1, device_id=1)).registers == [11]
            assert (await c.read_holding_registers(0, count=1, device_id=7)).registers == [22]
            assert (await c.read_input_registers(0, count=28, device_id=1)).registers == a.registers()
    run(scenario())


def test_mbpoll_polls_every_unit_id_and_writes_one_cell():
    async def scenario():
        async with serving_cells() as s:
            a, b = publish_both(s.pub)
            status, out, err = await mbpoll(s.pub.port, "-a", "1,3,7", "-t", "3", "-r", "0", "-c", "28")
            assert status != 0 and "Target device failed to respond" in err  # unit 3: 0B
            units = values_per_unit(out)
            assert sorted(units) == [1, 3, 7] and units[3] == {}
            for unit, t in ((1, a), (7, b)):
                block = [units[unit][i] & 0xFFFF for i in range(28)]
                assert block == t.registers() and decode(block).counter == t.counter  # the CRC checks
            status, out, err = await mbpoll(s.pub.port, "-a", "7", "-t", "0", "-r", "0", values=("1",))
            assert status == 0, err
            assert s.inboxes[1].take().reset and not s.inboxes[0].take().reset
    run(scenario(), timeout=60)


class _Peer:
    """What ModbusPublisher.answer reads of a connection: its peer and write permission."""

    peer, host, write_allowed = "127.0.0.1:50000", "127.0.0.1", True


@settings(max_examples=1000, deadline=None)
@given(unit=st.integers(0, 255), pdu=st.one_of(
    st.binary(min_size=1, max_size=253),
    st.tuples(st.sampled_from([1, 2, 3, 4, 5, 6]), st.integers(0, 0xFFFF), st.integers(0, 0xFFFF)).map(
        lambda t: struct.pack(">BHH", *t)),
    st.tuples(st.sampled_from([1, 2, 3, 4, 5, 6]), st.integers(0, 200), st.integers(0, 130)).map(
        lambda t: struct.pack(">BHH", *t))))
def test_every_request_to_any_unit_id_gets_one_answer_and_only_a_cell_unit_acts(unit, pdu):
    inboxes = [CommandInbox(), CommandInbox()]
    root = CommandInbox()
    pub = server_of(inboxes, root)
    answer = pub.answer(_Peer(), struct.pack(">HHHB", 0x1234, 0, len(pdu) + 1, unit) + pdu)
    assert answer[:2] == b"\x12\x34" and answer[6] == unit
    assert answer[7] & 0x7F == pdu[0] & 0x7F
    if answer[7] & 0x80:
        assert len(answer) == 9 and answer[8] in (1, 2, 3, 0x0B)  # never 04: no request is a bug
    acted = [i for i, inbox in enumerate(inboxes) if inbox.take() != CommandInbox().take()]
    assert root.take() == CommandInbox().take()
    if unit not in (1, 7):
        assert not acted and (answer[7] & 0x80 or pdu[0] in (4, 43))  # 0, 255 and the rest: no cell acts
    else:
        assert acted in ([], [0 if unit == 1 else 1])


_PROFILE = cells_profile()


def server_of(inboxes: list[CommandInbox], root: CommandInbox) -> ModbusPublisher:
    return ModbusPublisher(_PROFILE, GatewayCommands(root, cells=[GatewayCommands(i) for i in inboxes]),
                           view=HealthView((health(0, "left", frames=1),)))
