"""Several cells on one bus: one local CANopen node per cell, against a real `canopen` master.

The publisher runs on its own asyncio loop in a thread (as in the runtime), with a profile of two cameras and
two cells, one `GatewayCommands` per cell (own inbox, own refusals) and a small GatewayView whose only
answer is the cameras' stream health. The master (canopen's Network, one RemoteNode per node-ID, built from
the shipped EDS) is on a second connection to the same bus: a python-can `virtual` bus in this process, and
a python-can-remote server on 127.0.0.1. The telegrams are made by hand, one per cell (`Telegram.cell`).
At the end, the whole gateway (`python -m gateway run --profile profiles/demo-two-cameras.yaml`) on a
python-can-remote bus serves both cells' nodes.
"""

from __future__ import annotations

import asyncio
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import can
import canopen
import numpy as np
import pytest
import yaml
from canopen.lss import LssError
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from gateway.cells import camera_profile
from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.faults import Fault
from gateway.fieldbus import emcy, lss, pdo, stored_params
from gateway.fieldbus.canopen import CanopenPublisher, node_serial
from gateway.fieldbus.canopen_cell import camera_value, gateway_cells
from gateway.fieldbus.canopen_telegram import decode_tpdo
from gateway.fieldbus.eds import eds_path, load_object_dictionary
from gateway.fieldbus.od import PRODUCT_CODE, REVISION, VENDOR_ID
from gateway.fieldbus.sdo_server import SdoAbort
from gateway.frame import Frame
from gateway.profile import Profile, load_profile, profile_from_dict
from gateway.publisher import PublisherContext
from gateway.runtime import Gateway
from gateway.sources import make_source
from gateway.telegram import SafetyState, Telegram
from gateway.view import CameraHealth, GatewayCommands
from tests.canbus import Recorder as CanRecorder
from tests.conftest import ROOT

TIMEOUT = 3.0
SERIAL = 0x00C0FFEE
A, B = 0x20, 0x2A  # the two cells' node-IDs (B not next to A: the node-ID is the profile's, not 0x20 + i)
PROFILE = {
    "name": "two-cells",
    "cameras": [
        {"name": "left", "zones": [{"name": "robot", "role": "protective", "rect": [0, 0, 80, 120]},
                                   {"name": "station", "role": "protective", "rect": [80, 0, 160, 120]}]},
        {"name": "right", "zones": [{"name": "robot", "role": "protective", "rect": [0, 0, 80, 120]},
                                    {"name": "aisle", "role": "warning", "rect": [80, 0, 160, 120]}]},
    ],
    "cells": [
        {"name": "robot-cell", "canopen_node_id": A, "zone_sets": [{"name": "main", "zones": [
            {"name": "robot", "cameras": [{"camera": "left", "zone": "robot"}, {"camera": "right", "zone": "robot"}]},
            {"name": "aisle", "cameras": [{"camera": "right", "zone": "aisle"}]}]}]},
        {"name": "loading", "canopen_node_id": B, "modbus_unit_id": 7, "restart": "auto", "fault_clear_s": 2.0,
         "zone_sets": [{"name": "main", "zones": [{"name": "station", "cameras": [{"camera": "left",
                                                                                  "zone": "station"}]}]}]},
    ],
    "canopen": {"enabled": True, "store_parameters": False, "serial_number": SERIAL},
}
HEALTH = (CameraHealth(index=0, name="left", fps=8.74, frame_age_ms=40.2, frames=1234, dropped=2, ready=True),
          CameraHealth(index=1, name="right", fps=0.0, frame_age_ms=70000.0, frames=99, dropped=0,
                       fault_bits=int(Fault.NO_FRAME)))


class HealthView:
    """A GatewayView with the cameras' stream health (a node never reads the snapshot)."""

    def snapshot(self):  # pragma: no cover - not called by the node
        raise AssertionError("the CANopen node reads camera_health() only")

    def camera_health(self) -> tuple[CameraHealth, ...]:
        return HEALTH


class Cells:
    """The publisher (two nodes) on its loop thread; a master with a RemoteNode per node-ID; a frame recorder."""

    def __init__(self, bus_config: dict, profile: dict | None = None) -> None:
        data = {**(profile or PROFILE)}
        data["canopen"] = {**data["canopen"], "interface": bus_config["interface"], "channel": bus_config["channel"]}
        self.profile: Profile = profile_from_dict(data)
        self.inboxes = [CommandInbox(), CommandInbox()]
        self.refusal = ["", ""]
        cells = [GatewayCommands(inbox, reset_refusal=lambda i=i: self.refusal[i])
                 for i, inbox in enumerate(self.inboxes)]
        self.commands = GatewayCommands(CommandInbox(), cells=cells)
        self.events = EventLog()
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.network = canopen.Network(can.Bus(**bus_config))
        self.network.NOTIFIER_CYCLE = 0.1
        self.recorder = CanRecorder(timeout=TIMEOUT)
        self.network.listeners.append(self.recorder)
        self.network.connect()
        self.nodes = {}
        for node_id in (A, B):
            self.nodes[node_id] = self.network.add_node(node_id, str(eds_path()))
            self.nodes[node_id].sdo.RESPONSE_TIMEOUT = 1.0
        self.publisher = CanopenPublisher.from_context(
            PublisherContext(self.profile, self.commands, self.events, HealthView()))
        self.run(self.publisher.start())
        self.counters = [0, 0]

    def run(self, coro):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(10)

    def publish(self, cell: int, **fields) -> Telegram:
        self.counters[cell] += 1
        telegram = Telegram(**{"counter": self.counters[cell], "cell": cell, **fields})

        async def call() -> None:
            self.publisher.publish(telegram)
        self.run(call())
        return telegram

    def wait_state(self, node_id: int, value: int, since: float = 0.0) -> None:
        self.recorder.wait(0x700 + node_id, lambda m: m.data[0] == value, since=since)

    def nmt(self, command: str, node_id: int) -> float:
        """An NMT command to one node-ID (0: to all)."""
        since = time.time()
        code = {"OPERATIONAL": 0x01, "STOPPED": 0x02, "PRE-OPERATIONAL": 0x80, "RESET": 0x81}[command]
        self.network.send_message(0, bytes([code, node_id]))
        return since

    def close(self) -> None:
        try:
            self.run(self.publisher.stop())
        finally:
            self.network.disconnect()
            self.loop.call_soon_threadsafe(self.loop.stop)
            self.thread.join(5)


@pytest.fixture
def gw(bus_config):
    h = Cells(bus_config)
    yield h
    h.close()


@pytest.fixture
def gw1(virtual_bus):
    h = Cells(virtual_bus)
    yield h
    h.close()


def tpdo1_of(node_id: int) -> pdo.PdoMap:
    return pdo.read_map(load_object_dictionary(node_id), "TPDO1", 0x1800, 0x1A00)


def counter_is(n: int):
    return lambda m: int.from_bytes(m.data[5:7], "little") == n


# --- every node on the bus ---------------------------------------------------------------------------------

def test_every_cell_is_a_node_with_its_boot_up_heartbeat_and_identity(gw):
    for node_id in (A, B):
        boot = gw.recorder.wait(0x700 + node_id)
        assert bytes(boot.data) == b"\x00"  # each node's first frame is its own boot-up message
        gw.wait_state(node_id, 0x7F)
    identities = {}
    for node_id, node in gw.nodes.items():
        identity = node.sdo[0x1018]
        identities[node_id] = tuple(identity[n].raw for n in (1, 2, 3, 4))
        assert node.sdo[0x1014].raw == 0x80 + node_id
        assert node.sdo[0x1008].raw == "thermal-gateway"
    # same vendor, product and revision; the serial number tells the cells apart (device serial + cell index)
    assert identities[A] == (VENDOR_ID, PRODUCT_CODE, REVISION, node_serial(SERIAL, 0)) == (0, 0x3501, REVISION, SERIAL)
    assert identities[B] == (VENDOR_ID, PRODUCT_CODE, REVISION, SERIAL + 1)
    stats = gw.publisher.stats()
    assert [(n.cell, n.cell_name, n.node_id, n.nmt_state) for n in stats.nodes] == [
        (0, "robot-cell", A, "PRE_OPERATIONAL"), (1, "loading", B, "PRE_OPERATIONAL")]
    assert stats.node_id == A and stats.serial_number == SERIAL  # the top level is cell 0's node


def test_each_node_serves_its_cell_and_every_camera(gw):
    a, b = gw.nodes[A], gw.nodes[B]
    gw.wait_state(B, 0x7F)
    assert [a.sdo[0x2050][n].raw for n in (1, 2, 3, 4, 5, 6)] == [0, "robot-cell", 2, 2, 0b11, 1]
    assert [b.sdo[0x2050][n].raw for n in (1, 2, 3, 4, 5, 6)] == [1, "loading", 2, 2, 0b01, 0]
    assert [b.sdo[0x2050][n].raw for n in (7, 8, 9, 10, 11)] == [1000, 2000, 1000, 0, 7]  # the cell's timings
    assert [a.sdo[0x2022][n].raw for n in (1, 2, 3)] == ["robot", "aisle", ""]
    assert [a.sdo[0x2023][n].raw for n in (1, 2, 3)] == [1, 2, 0]  # protective, warning, none
    assert [b.sdo[0x2022][n].raw for n in (1, 2)] == ["station", ""]
    assert b.sdo[0x2040][1].raw == 1000 and b.sdo[0x2040][2].raw == 500  # as the cell applies them
    with pytest.raises(SdoAbortedError) as err:
        b.sdo[0x2040][1].raw = 2000  # the profile sets them per cell and camera
    assert err.value.code == 0x08000020
    for node in (a, b):  # every camera's stream health on every node
        assert [node.sdo[0x2100][n].raw for n in range(1, 8)] == ["left", 874, 40, 0, 1234, 2, 1]
        assert [node.sdo[0x2101][n].raw for n in (1, 2, 3, 4, 7)] == ["right", 0, 65535, int(Fault.NO_FRAME), 0]
        assert node.sdo[0x2102][1].raw == "" and node.sdo[0x2102][5].raw == 0  # no third camera


def test_tpdo1_of_each_node_carries_its_cells_telegram(gw):
    since = gw.nmt("OPERATIONAL", 0)  # node-ID 0: every local node
    gw.wait_state(A, 0x05, since)
    gw.wait_state(B, 0x05, since)
    ta = gw.publish(0, state=SafetyState.RUN, zone_clear_bits=0b11)
    tb = gw.publish(1, state=SafetyState.STOP, zone_clear_bits=0, fault_bits=int(Fault.NO_FRAME))
    fa = gw.recorder.wait(0x180 + A, counter_is(ta.counter), since=since)
    fb = gw.recorder.wait(0x180 + B, counter_is(tb.counter), since=since)
    assert decode_tpdo(tpdo1_of(A), fa.data, A) == {"state": SafetyState.RUN, "zone_clear_bits": 0b11,
                                                    "fault_bits": 0, "counter": ta.counter}
    assert decode_tpdo(tpdo1_of(B), fb.data, B) == {"state": SafetyState.STOP, "zone_clear_bits": 0,
                                                    "fault_bits": int(Fault.NO_FRAME), "counter": tb.counter}
    with pytest.raises(ValueError, match="check value"):
        decode_tpdo(tpdo1_of(A), fb.data, A)  # a frame of the other node does not pass as this node's
    # the fault is the cell's own: EMCY from node B only
    gw.recorder.wait(0x80 + B, lambda m: emcy.decode_payload(m.data).code == 0x8100, since=since)
    assert gw.recorder.of(0x80 + A, since) == []
    assert gw.nodes[A].sdo[0x1001].raw == 0 and gw.nodes[B].sdo[0x1001].raw != 0


def test_nmt_stop_of_one_node_stops_only_its_tpdos(gw):
    since = gw.nmt("OPERATIONAL", 0)
    gw.wait_state(A, 0x05, since)
    gw.wait_state(B, 0x05, since)
    since = gw.nmt("STOPPED", B)
    gw.wait_state(B, 0x04, since)
    stopped = time.time()
    last = [gw.publish(cell, state=SafetyState.RUN) for cell in (0, 1)]
    gw.recorder.wait(0x180 + A, counter_is(last[0].counter), since=stopped)  # A goes on
    gw.wait_state(A, 0x05, stopped)
    gw.wait_state(B, 0x04, stopped)  # B's heartbeat goes on, as STOPPED
    assert gw.recorder.of(0x180 + B, stopped) == []
    gw.nodes[B].sdo.RESPONSE_TIMEOUT = 0.3
    with pytest.raises(SdoCommunicationError):
        gw.nodes[B].sdo.upload(0x1008, 0)  # STOPPED: no SDO answer at all
    assert gw.nodes[A].sdo[0x1008].raw == "thermal-gateway"
    assert [n.nmt_state for n in gw.publisher.stats().nodes] == ["OPERATIONAL", "STOPPED"]


def test_a_reset_by_rpdo_or_sdo_to_one_node_resets_only_its_cell(gw):
    since = gw.nmt("OPERATIONAL", 0)
    gw.wait_state(B, 0x05, since)
    gw.wait_state(A, 0x05, since)
    for inbox in gw.inboxes:
        inbox.take()
    gw.network.send_message(0x200 + B, bytes([1, 0, 0]))  # RPDO1 of node B: reset request
    deadline = time.monotonic() + TIMEOUT
    while not (taken := gw.inboxes[1].take()).reset:
        assert time.monotonic() < deadline, "the reset did not reach cell 1"
        time.sleep(0.02)
    assert taken.reset_source == "canopen rpdo"
    assert not gw.inboxes[0].take().reset  # cell 0 was not asked

    gw.nodes[A].sdo[0x2010].raw = 1  # SDO to node A: only cell 0
    assert gw.inboxes[0].take().reset and not gw.inboxes[1].take().reset
    gw.refusal[1] = "zone 'station' occupied"  # cell 1 would refuse it now: node B's SDO answer says so
    with pytest.raises(SdoAbortedError) as err:
        gw.nodes[B].sdo[0x2010].raw = 1
    assert err.value.code == 0x08000022
    gw.nodes[A].sdo[0x2010].raw = 0
    gw.nodes[A].sdo[0x2010].raw = 1  # cell 0 has no refusal
    assert gw.inboxes[0].take().reset and not gw.inboxes[1].take().reset
    refused = [e for e in gw.events.recent if e["kind"] == "command" and e.get("refused")]
    assert [e["cell"] for e in refused] == ["loading"]


def test_nmt_reset_of_one_node_boots_only_that_node(gw1):
    gw1.wait_state(A, 0x7F)
    gw1.wait_state(B, 0x7F)
    gw1.nodes[A].sdo[0x1017].raw = 250  # a parameter of node A
    since = gw1.nmt("RESET", B)
    boot = gw1.recorder.wait(0x700 + B, lambda m: m.data[0] == 0x00, since=since)
    gw1.wait_state(B, 0x7F, boot.timestamp)
    gw1.wait_state(A, 0x7F, boot.timestamp)
    assert all(m.data[0] == 0x7F for m in gw1.recorder.of(0x700 + A, since))  # no boot-up of node A
    assert gw1.nodes[A].sdo[0x1017].raw == 250  # node A was not reset
    assert [n.boot_ups for n in gw1.publisher.stats().nodes] == [1, 2]
    since = gw1.nmt("RESET", 0)  # to all
    for node_id in (A, B):
        gw1.recorder.wait(0x700 + node_id, lambda m: m.data[0] == 0x00, since=since)
    assert gw1.nodes[A].sdo[0x1017].raw == 100


def test_each_nodes_heartbeat_period_is_its_own_and_survives_the_others_sdo_traffic(gw1):
    gw1.wait_state(B, 0x7F)
    gw1.nodes[A].sdo[0x1017].raw = 50
    assert [n.heartbeat_ms for n in gw1.publisher.stats().nodes] == [50, 100]
    since = time.time()
    for _ in range(30):  # node A busy answering SDO: node B keeps beating
        with gw1.nodes[A].sdo.open(0x1009, 0, "rb", block_transfer=True) as f:
            assert f.read()
    gw1.wait_state(B, 0x7F, since)
    gw1.wait_state(A, 0x7F, since)
    gw1.nodes[B].sdo[0x1017].raw = 0  # node B's producer off; node A's on
    off = time.time()
    gw1.wait_state(A, 0x7F, off + 0.1)
    time.sleep(0.15)
    assert gw1.recorder.of(0x700 + B, off + 0.05) == []


def test_lss_is_not_served_with_several_nodes(gw1):
    gw1.wait_state(A, 0x7F)
    gw1.network.lss.RESPONSE_TIMEOUT = 0.3
    gw1.network.lss.send_switch_state_global(gw1.network.lss.CONFIGURATION_STATE)
    with pytest.raises(LssError):  # no LSS slave answers: the node-IDs are the profile's
        gw1.network.lss.inquire_node_id()
    assert gw1.recorder.of(lss.SLAVE_COB_ID) == []
    assert [n.lss_requests for n in gw1.publisher.stats().nodes] == [0, 0]


def test_stop_sends_each_nodes_final_stop_and_shutdown(gw1):
    since = gw1.nmt("OPERATIONAL", 0)
    gw1.wait_state(A, 0x05, since)
    gw1.wait_state(B, 0x05, since)
    gw1.publish(0, state=SafetyState.RUN)
    gw1.publish(1, state=SafetyState.RUN)
    since = time.time()
    gw1.run(gw1.publisher.stop())
    for node_id in (A, B):
        gw1.recorder.wait(0x80 + node_id, lambda m: emcy.decode_payload(m.data).code == 0xFF0F, since=since)
        last = gw1.recorder.wait(0x180 + node_id, lambda m: m.data[0] == 0, since=since)
        assert int.from_bytes(last.data[3:5], "little") & Fault.SHUTDOWN
        gw1.wait_state(node_id, 0x04, since)
    gw1.run(gw1.publisher.stop())  # (close() stops again: harmless)


def test_stored_parameters_are_kept_per_cell(tmp_path, virtual_bus, caplog):
    data = {**PROFILE, "data_dir": str(tmp_path), "canopen": {**PROFILE["canopen"], "store_parameters": True}}
    # what this gateway stored when it had one cell: an LSS node-ID (not used with several cells)
    assert stored_params.StoredParameters.load(tmp_path).save_lss(0x50, 3)
    gw = Cells(virtual_bus, data)
    try:
        assert "canopen-stored.json is not used with several cells" in caplog.text
        assert [n.node_id for n in gw.publisher.nodes] == [A, B]
        gw.wait_state(B, 0x7F)
        gw.nodes[B].sdo[0x1017].raw = 300
        gw.nodes[B].sdo[0x1010][1].raw = stored_params.SAVE_SIGNATURE
        assert (tmp_path / stored_params.file_name("loading")).exists()
        assert stored_params.StoredParameters.load(tmp_path).objects == {}  # the one-cell file untouched
        since = gw.nmt("RESET", 0)
        for node_id in (A, B):
            gw.recorder.wait(0x700 + node_id, lambda m: m.data[0] == 0x00, since=since)
        assert gw.nodes[B].sdo[0x1017].raw == 300 and gw.nodes[A].sdo[0x1017].raw == 100
    finally:
        gw.close()


def test_a_one_cell_profile_is_one_node_with_the_profiles_node_id():
    profile = profile_from_dict({"canopen": {"enabled": True, "node_id": 0x33, "store_parameters": False}})
    [cell] = gateway_cells(profile)
    assert (cell.node_id, cell.cell_count, cell.zone_set_count) == (0x33, 1, 1)
    pub = CanopenPublisher(profile, GatewayCommands(CommandInbox()))
    assert [n.node_id for n in pub.nodes] == [0x33] and pub.node.lss_served and not pub.node.several
    assert node_serial(0xFFFFFFFF, 1) == 0  # the serial wraps
    pub.publish(Telegram(cell=1, counter=1))  # a cell this gateway does not have: not this bus's
    assert pub.stats().counter == 0


def test_a_cells_list_of_one_cell_is_one_node_with_that_cells_node_id_and_its_thresholds():
    one = {**PROFILE, "cameras": PROFILE["cameras"][:1], "cells": [{**PROFILE["cells"][1], "clear_time_s": 2.5}]}
    pub = CanopenPublisher(profile_from_dict(one), GatewayCommands(CommandInbox()))
    [node] = pub.nodes
    assert (node.node_id, node.lss_served, node.several) == (B, True, False)
    assert node.objects.upload(0x2040, 1) == (2500).to_bytes(2, "little")  # the cell's clear time
    with pytest.raises(SdoAbort) as err:
        node.objects.download(0x2040, 1, (100).to_bytes(2, "little"), size_known=True)
    assert err.value.code == 0x08000020


def test_camera_values_saturate_and_a_missing_camera_reads_empty():
    wild = (CameraHealth(index=0, name="x", fps=1e6, frame_age_ms=-1.0, frames=1 << 40, dropped=3,
                         fault_bits=0x1FFFF),)
    assert [camera_value(wild, 0, sub) for sub in range(1, 8)] == ["x", 0xFFFF, 0, 0xFFFF, 0xFFFFFFFF, 3, 0]
    assert [camera_value(wild, 1, sub) for sub in (1, 2, 4)] == ["", 0, 0]
    assert camera_value(wild, 0, 8) is None  # no such sub-index: the EDS says so (abort 0x06090011)


def test_a_profile_without_zones_is_one_cell_all_the_same():
    [cell] = gateway_cells(profile_from_dict({}))
    assert (cell.name, cell.node_id, cell.zone_name(0, 1), cell.zone_role(0, 1), cell.record(3)) == (
        "cell", 0x20, "", 0, 1)


# --- the whole gateway ---------------------------------------------------------------------------------------

class CorruptLeft:
    """Camera left's synthetic source with frames of NaN from 6 to 7 s after its first (a broken readout)."""

    def __init__(self, inner) -> None:
        self.inner, self.kind, self.fps, self.realtime = inner, inner.kind, inner.fps, inner.realtime
        self.t0: float | None = None

    def open(self) -> None:
        self.inner.open()

    def close(self) -> None:
        self.inner.close()

    def request_ffc(self) -> bool:
        return False

    def read(self, timeout: float):
        frame = self.inner.read(timeout)
        if frame is None:
            return None
        self.t0 = frame.t if self.t0 is None else self.t0
        if 6.0 <= frame.t - self.t0 < 7.0:
            return Frame(pixels=np.full_like(frame.pixels, np.nan), seq=frame.seq, t=frame.t)
        return frame


def test_in_the_gateway_a_camera_fault_reaches_exactly_the_node_of_its_cell(tmp_path):
    """The real Gateway (two synthetic cameras replayed on virtual time, cell a on camera left, cell b on
    camera right) builds the CANopen publisher itself; a listener on the bus sees each node's EMCY."""
    scene = tmp_path / "empty.yaml"
    scene.write_text(yaml.safe_dump({"name": "empty", "duration_s": 10, "ffc_interval_s": 0, "people": [],
                                     "events": []}))
    zone = {"name": "robot", "role": "protective", "rect": [95, 35, 145, 95]}
    cameras = [{"name": name, "zones": [zone], "source": {"kind": "synthetic", "synthetic": {
        "scenario": str(scene), "speed": 0.0, "loop": False, "seed": seed, "ffc_interval_s": 0}}}
        for seed, name in enumerate(("left", "right"), start=1)]
    cells = [{"name": name, "restart": "auto", "clear_time_s": 0.5, "canopen_node_id": node_id,
              "zone_sets": [{"name": "main", "zones": [{"name": "robot", "cameras": [{"camera": cam,
                                                                                     "zone": "robot"}]}]}]}
             for name, cam, node_id in (("a", "left", A), ("b", "right", B))]
    channel = f"gw-{uuid.uuid4().hex}"
    profile = load_profile(None, data={
        "name": "two", "cameras": cameras, "cells": cells, "modbus": {"enabled": False}, "web": {"enabled": False},
        "canopen": {"enabled": True, "interface": "virtual", "channel": channel, "store_parameters": False},
        "logging": {"event_log": ""}})
    bus = can.Bus(interface="virtual", channel=channel)
    recorder = CanRecorder()
    notifier = can.Notifier(bus, [recorder], timeout=0.05)
    try:
        left = CorruptLeft(make_source(camera_profile(profile, "left").source))
        assert asyncio.run(Gateway(profile, sources={"left": left}).run()) == 0
        time.sleep(0.2)  # the listener's thread has the last frames
    finally:
        notifier.stop()
        bus.shutdown()
    sent = {node_id: [emcy.decode_payload(m.data) for m in recorder.of(0x80 + node_id)] for node_id in (A, B)}
    raised = sent[A][0]  # camera left's fault, raised in cell a only
    assert raised.code not in (0x0000, 0xFF0F) and raised.changed_bits
    assert 0x0000 in [m.code for m in sent[A]] and sent[A][-1].code == 0xFF0F  # cleared; the final SHUTDOWN
    assert sent[B][-1].code == 0xFF0F
    # (a replay's end may raise CAMERA_LOST in cell b just before the shutdown: the end of camera right's file)
    assert not any(m.fault_bits & raised.changed_bits for m in sent[B])
    for node_id in (A, B):
        assert bytes(recorder.of(0x700 + node_id)[0].data) == b"\x00"  # each node's boot-up
        assert recorder.of(0x700 + node_id)[-1].data[0] == 0x04  # and its last heartbeat as STOPPED


def test_a_gateway_process_with_two_cells_serves_both_nodes(remote_server):
    """`python -m gateway run --profile profiles/demo-two-cameras.yaml` with canopen on a python-can-remote bus."""
    profile = load_profile(ROOT / "profiles" / "demo-two-cameras.yaml")
    ids = [c.node_id for c in gateway_cells(profile)]
    network = canopen.Network(can.Bus(interface="remote", channel=remote_server))
    network.NOTIFIER_CYCLE = 0.1
    recorder = CanRecorder(timeout=TIMEOUT)
    network.listeners.append(recorder)
    network.connect()
    nodes = [network.add_node(node_id, str(eds_path())) for node_id in ids]
    proc = subprocess.Popen(
        [sys.executable, "-m", "gateway", "run", "--profile", str(Path("profiles") / "demo-two-cameras.yaml"),
         "--seconds", "30", "--set", "canopen.interface=remote", "--set", f"canopen.channel={remote_server}",
         "--set", "canopen.store_parameters=false", "--set", "modbus.enabled=false", "--set", "web.enabled=false",
         "--set", "logging.event_log="],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        for node_id in ids:
            recorder.wait(0x700 + node_id, lambda m: m.data[0] == 0x7F, timeout=30)
        for i, node in enumerate(nodes):
            node.sdo.RESPONSE_TIMEOUT = 1.0
            assert node.sdo[0x2050][1].raw == i and node.sdo[0x2050][2].raw == profile.cells[i].name
            assert node.sdo[0x2100][1].raw == "left" and node.sdo[0x2101][1].raw == "right"
        serials = {node.sdo[0x1018][4].raw for node in nodes}
        assert len(serials) == len(ids)
        since = time.time()
        network.send_message(0, b"\x01\x00")  # start all
        for node_id in ids:
            frame = recorder.wait(0x180 + node_id, lambda m: int.from_bytes(m.data[5:7], "little") > 0,
                                  since=since, timeout=10)
            assert pdo.check_ok(tpdo1_of(node_id), frame.data, node_id)
        since = time.time()
        proc.terminate()
        assert proc.wait(20) == 0, proc.stderr.read()
        for node_id in ids:
            recorder.wait(0x80 + node_id, lambda m: emcy.decode_payload(m.data).code == 0xFF0F, since=since)
            recorder.wait(0x700 + node_id, lambda m: m.data[0] == 0x04, since=since)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        network.disconnect()
