"""The CANopen node against a real `canopen` master (Network + RemoteNode built from the EDS).

Every test runs twice: on a python-can `virtual` bus in this process, and across processes through a
python-can-remote server (`python -m can_remote`, bound to 127.0.0.1) that both ends reach with
interface="remote". The node runs on its own asyncio loop in a thread, as it does in the runtime; the master
is the blocking canopen API in the test thread.
"""

from __future__ import annotations

import asyncio
import statistics
import subprocess
import sys
import threading
import time
import uuid

import can
import canopen
import pytest
from can.interfaces.virtual import VirtualBus
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from gateway import __version__
from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.faults import FAULT_INFO, Fault, error_register
from gateway.fieldbus import emcy, pdo, srdo
from gateway.fieldbus.canopen import CanopenPublisher
from gateway.fieldbus.canopen_telegram import decode_tpdo
from gateway.fieldbus.eds import eds_path
from gateway.profile import Profile, ProfileError, profile_from_dict
from gateway.publisher import PublisherContext
from gateway.telegram import SafetyState, Telegram
from gateway.view import GatewayCommands
from tests.canbus import Recorder as CanRecorder
from tests.conftest import ROOT

NODE_ID = 0x20
CONTROLLER_ID = 0x01
TIMEOUT = 3.0


# --- the bus: the fixtures bus_config / virtual_bus / remote_server are in tests/fieldbus/conftest.py ---

def Recorder() -> CanRecorder:  # noqa: N802  (reads like the class it makes)
    return CanRecorder(timeout=TIMEOUT)


class Harness:
    """The node on its own loop thread, a canopen master on a second bus connection, a frame recorder."""

    def __init__(self, profile: Profile, bus_config: dict, apply_profile=None) -> None:
        profile.canopen.interface = bus_config["interface"]
        profile.canopen.channel = bus_config["channel"]
        self.profile = profile
        self.inbox = CommandInbox()
        self.events = EventLog()
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.master_bus = can.Bus(**bus_config)
        self.network = canopen.Network(self.master_bus)
        self.network.NOTIFIER_CYCLE = 0.1  # its reader thread's poll period; 1 s makes every teardown slow
        self.recorder = Recorder()
        self.network.listeners.append(self.recorder)
        self.network.connect()
        self.node = self.network.add_node(NODE_ID, str(eds_path()))
        self.node.sdo.RESPONSE_TIMEOUT = 1.0
        # no runtime here: a profile change (SDO threshold write) goes straight back to the node
        self.applied: list[tuple[Profile, str]] = []
        self.commands = GatewayCommands(self.inbox, apply_profile=apply_profile or self._apply_profile)
        # built as the runtime builds every publisher (the node never reads the view)
        self.publisher = CanopenPublisher.from_context(PublisherContext(profile, self.commands, self.events, None))
        self.t0 = time.time()
        self.run(self.publisher.start())
        self._counter = 0

    def _apply_profile(self, new: Profile, origin: str) -> None:
        self.applied.append((new, origin))
        self.publisher.apply_profile(new)

    def run(self, coro):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(10)

    def on_loop(self, fn, *args):
        async def call():
            return fn(*args)
        return self.run(call())

    def publish(self, **fields) -> Telegram:
        self._counter += 1
        telegram = Telegram(**{"counter": self._counter, **fields})
        self.on_loop(self.publisher.publish, telegram)
        return telegram

    def send(self, cob_id: int, data: bytes) -> None:
        self.network.send_message(cob_id, data)

    def nmt(self, state: str) -> float:
        since = time.time()
        self.node.nmt.state = state
        # the node acts when its loop gets the frame; a heartbeat in the new state proves it did
        return since

    def wait_state(self, value: int, since: float) -> None:
        self.recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == value, since=since)

    def operational(self) -> float:
        since = self.nmt("OPERATIONAL")
        self.wait_state(0x05, since)
        return since

    def close(self) -> None:
        try:
            self.run(self.publisher.stop())
        finally:
            self.network.disconnect()
            self.loop.call_soon_threadsafe(self.loop.stop)
            self.thread.join(5)


@pytest.fixture
def profile() -> Profile:
    return profile_from_dict({
        "canopen": {"enabled": True, "node_id": NODE_ID, "store_parameters": False},  # nothing from ./ merged in
        "zones": [
            {"name": "robot", "role": "protective", "rect": [0, 0, 80, 120]},
            {"name": "aisle", "role": "warning", "rect": [80, 0, 160, 120]},
        ],
    })


@pytest.fixture
def gw(profile, bus_config):
    """The node and a master, on each transport."""
    h = Harness(profile, bus_config)
    yield h
    h.close()


@pytest.fixture
def gw1(profile, virtual_bus):
    """The node and a master on the virtual bus only: for behaviour the transport cannot change."""
    h = Harness(profile, virtual_bus)
    yield h
    h.close()


# --- boot-up, heartbeat, NMT -------------------------------------------------------------------------

def test_boot_up_is_sent_then_heartbeats_in_pre_operational(gw):
    beats = gw.recorder.wait(0x700 + NODE_ID)
    assert bytes(beats.data) == b"\x00"  # the first frame of the node is its boot-up message
    gw.wait_state(0x7F, 0)
    assert gw.node.sdo[0x1017].raw == 100
    first = next(e for e in gw.events.recent if e["kind"] == "nmt_state")
    assert (first["previous"], first["state"], first["reason"]) == ("INITIALISING", "PRE_OPERATIONAL", "boot-up")


def _median_interval(frames: list[can.Message]) -> float:
    times = [m.timestamp for m in frames]
    return statistics.median(b - a for a, b in zip(times, times[1:], strict=False))


def test_heartbeat_period_follows_0x1017(gw1):
    """Real time over the bus, once (the grid, a written period and 0 = off are proven on virtual time in
    tests/fieldbus/test_canopen_services.py)."""
    gw1.wait_state(0x7F, 0)
    since = time.time()
    time.sleep(0.75)
    beats = gw1.recorder.of(0x700 + NODE_ID, since)
    assert len(beats) >= 6
    assert _median_interval(beats) == pytest.approx(0.100, rel=0.10)

    gw1.node.sdo[0x1017].raw = 50
    assert gw1.publisher.stats().heartbeat_ms == 50
    gw1.node.sdo[0x1017].raw = 0  # 0 disables the producer
    assert gw1.publisher.stats().heartbeat_ms == 0
    time.sleep(0.1)
    since = time.time()
    time.sleep(0.3)
    assert gw1.recorder.of(0x700 + NODE_ID, since) == []


def test_no_pdo_before_operational(gw1):
    gw1.wait_state(0x7F, 0)
    gw1.publish(state=SafetyState.RUN, zone_clear_bits=3)
    time.sleep(0.3)
    assert gw1.recorder.of(0x180 + NODE_ID) == []
    assert gw1.recorder.of(0x280 + NODE_ID) == []


def test_stopped_sends_no_tpdo_and_answers_no_sdo(gw):
    gw.operational()
    gw.recorder.wait(0x180 + NODE_ID)
    since = gw.nmt("STOPPED")
    gw.wait_state(0x04, since)
    stopped = time.time()
    for _ in range(5):
        gw.publish(state=SafetyState.RUN, zone_clear_bits=1)
        time.sleep(0.05)
    gw.node.sdo.RESPONSE_TIMEOUT = 0.3
    with pytest.raises(SdoCommunicationError):
        gw.node.sdo.upload(0x1008, 0)
    assert gw.recorder.of(0x180 + NODE_ID, stopped) == []
    assert gw.recorder.of(0x580 + NODE_ID, stopped) == []  # not even an abort
    assert gw.publisher.stats().sdo_ignored >= 1

    resumed = gw.operational()
    frame = gw.recorder.wait(0x180 + NODE_ID, since=resumed)
    assert frame.data[0] == SafetyState.RUN


def test_enter_pre_operational_stops_pdos_but_serves_sdo(gw1):
    gw1.operational()
    gw1.recorder.wait(0x180 + NODE_ID)
    since = gw1.nmt("PRE-OPERATIONAL")
    gw1.wait_state(0x7F, since)
    quiet = time.time()
    time.sleep(0.3)
    assert gw1.recorder.of(0x180 + NODE_ID, quiet) == []
    assert gw1.node.sdo[0x1008].raw == "thermal-gateway"


@pytest.mark.parametrize("command", ["RESET COMMUNICATION", "RESET"])
def test_reset_ends_in_boot_up_with_the_configured_values(gw, command):
    gw.wait_state(0x7F, 0)
    gw.node.sdo[0x1017].raw = 250
    gw.operational()
    since = gw.nmt(command)
    boot = gw.recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x00, since=since)
    gw.wait_state(0x7F, boot.timestamp)
    assert gw.node.sdo[0x1017].raw == 100  # communication parameters are back to the profile's
    assert gw.publisher.state.name == "PRE_OPERATIONAL"
    assert gw.publisher.stats().boot_ups == 2


# --- TPDOs ---------------------------------------------------------------------------------------------

def test_tpdo1_decodes_to_the_published_telegram(gw):
    gw.node.tpdo.read()  # the mapping as a master reads it: by SDO from the node
    gw.node.rpdo.read()
    assert gw.node.tpdo[1].event_timer == 100 and gw.node.tpdo[1].inhibit_time == 100
    gw.operational()
    sent = gw.publish(state=SafetyState.SLOW, zone_clear_bits=0b10, fault_bits=0, people=1,
                      zone_people=(1, 0) + (0,) * 14, flags=0b1)
    frame = gw.recorder.wait(0x180 + NODE_ID, lambda m: int.from_bytes(m.data[5:7], "little") == sent.counter)
    tpdo1 = gw.node.tpdo[1]
    assert tpdo1.cob_id == 0x180 + NODE_ID and len(frame.data) == 8
    tpdo1.wait_for_reception(TIMEOUT)
    values = {var.index: var.raw for var in tpdo1.map}
    assert values[0x2000] == sent.state
    assert values[0x2001] == sent.zone_clear_bits
    assert values[0x2002] == sent.fault_bits
    assert values[0x2003] == sent.counter
    layout = pdo.read_map(canopen.import_od(str(eds_path()), NODE_ID), "TPDO1", 0x1800, 0x1A00)
    assert pdo.check_ok(layout, frame.data, NODE_ID)
    corrupted = bytearray(frame.data)
    corrupted[1] ^= 0x01
    assert not pdo.check_ok(layout, corrupted, NODE_ID)
    assert not pdo.check_ok(layout, frame.data, NODE_ID + 1)  # a frame of another node does not pass

    assert decode_tpdo(layout, frame.data, NODE_ID) == {
        "state": sent.state, "zone_clear_bits": sent.zone_clear_bits, "fault_bits": sent.fault_bits,
        "counter": sent.counter}
    with pytest.raises(ValueError, match="check value"):
        decode_tpdo(layout, corrupted, NODE_ID)

    frame2 = gw.recorder.wait(0x280 + NODE_ID, lambda m: int.from_bytes(m.data[0:2], "little") == sent.counter)
    tpdo2 = pdo.read_map(canopen.import_od(str(eds_path()), NODE_ID), "TPDO2", 0x1801, 0x1A01)
    assert decode_tpdo(tpdo2, frame2.data, NODE_ID) == {
        "counter": sent.counter, "people": 1, "flags": 1, "zone_people": {0: 1, 1: 0, 2: 0, 3: 0}}


def test_stats_carry_the_last_tpdo_payloads_decodable_with_the_mapping_in_force(gw1):
    stats = gw1.publisher.stats()
    assert (stats.node_id, stats.nmt_state) == (NODE_ID, "PRE_OPERATIONAL")
    assert stats.tpdo_payloads == (("TPDO1", ""), ("TPDO2", ""))  # nothing sent before OPERATIONAL
    gw1.operational()
    sent = gw1.publish(state=SafetyState.SLOW, zone_clear_bits=0b10, people=1, zone_people=(1,) + (0,) * 15)
    frame = gw1.recorder.wait(0x180 + NODE_ID, lambda m: int.from_bytes(m.data[5:7], "little") == sent.counter)
    gw1.recorder.wait(0x280 + NODE_ID, lambda m: int.from_bytes(m.data[0:2], "little") == sent.counter)
    deadline = time.monotonic() + TIMEOUT
    while True:  # the node records a payload once bus.send returned; the master may have it a moment before
        stats = gw1.publisher.stats()
        payloads = dict(stats.tpdo_payloads)
        if payloads["TPDO2"] and bytes.fromhex(payloads["TPDO2"])[0:2] == sent.counter.to_bytes(2, "little"):
            break
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert bytes.fromhex(payloads["TPDO1"]) == bytes(frame.data)  # what went on the bus
    tpdo1, tpdo2 = stats.tpdo_maps
    assert decode_tpdo(tpdo1, bytes.fromhex(payloads["TPDO1"]), stats.node_id)["state"] == SafetyState.SLOW
    assert decode_tpdo(tpdo2, bytes.fromhex(payloads["TPDO2"]), stats.node_id)["zone_people"][0] == 1
    # the keys /metrics and the status page read (the former stats dict) are fields
    assert {"frames_sent", "tpdo_sent", "sdo_protocol_errors", "emcy_dropped", "nmt_state_code", "heartbeat_ms",
            "consumer_lost", "rpdo_timeout", "error_register", "serial_number", "lss", "stored",
            "last_error"} <= set(stats.as_dict())
    assert stats.tpdo_sent >= 1 and stats.frames_sent > stats.tpdo_sent


def test_tpdo1_repeats_on_the_event_timer_and_respects_the_inhibit_time(profile, virtual_bus):
    gw = Harness(profile, virtual_bus)
    try:
        _event_timer_and_inhibit(gw)
    finally:
        gw.close()


def _event_timer_and_inhibit(gw: Harness) -> None:
    """The real-time proof over the bus (the timer's rules on virtual time: test_canopen_services)."""
    since = gw.operational()
    gw.publish(state=SafetyState.RUN)
    time.sleep(0.75)
    frames = gw.recorder.of(0x180 + NODE_ID, since)
    assert len(frames) >= 6
    assert _median_interval(frames) == pytest.approx(0.100, rel=0.10)  # tpdo_event_ms

    burst = time.time()
    for _ in range(30):  # faster than the 10 ms inhibit time
        last = gw.publish(state=SafetyState.RUN)
    gw.recorder.wait(0x180 + NODE_ID, lambda m: int.from_bytes(m.data[5:7], "little") == last.counter, since=burst)
    times = [m.timestamp for m in gw.recorder.of(0x180 + NODE_ID, burst)]
    gaps = [b - a for a, b in zip(times, times[1:], strict=False)]
    assert gaps and min(gaps) >= 0.010 - 0.002  # sender-side timestamps; 2 ms for clock granularity


# --- EMCY ----------------------------------------------------------------------------------------------

def test_injected_fault_gives_emcy_register_and_history_and_clearing_another(gw):
    gw.wait_state(0x7F, 0)
    gw.publish(fault_bits=0)
    since = time.time()
    gw.publish(fault_bits=int(Fault.NO_FRAME))
    frame = gw.recorder.wait(0x80 + NODE_ID, since=since)
    message = emcy.decode_payload(frame.data)
    assert message.code == FAULT_INFO[Fault.NO_FRAME].emcy_code == 0x8100
    assert message.register == error_register(Fault.NO_FRAME) and message.register & 0x01
    assert gw.node.sdo[0x1001].raw == message.register
    assert gw.node.sdo[0x1003][0].raw == 1
    assert gw.node.sdo[0x1003][1].raw & 0xFFFF == 0x8100

    since = time.time()
    gw.publish(fault_bits=int(Fault.NO_FRAME | Fault.CAMERA_TAMPERED))
    frame = gw.recorder.wait(0x80 + NODE_ID, since=since)
    assert emcy.decode_payload(frame.data).code == 0xFF04
    assert gw.node.sdo[0x1003][0].raw == 2
    assert gw.node.sdo[0x1003][1].raw & 0xFFFF == 0xFF04  # newest first

    since = time.time()
    gw.publish(fault_bits=0)
    frame = gw.recorder.wait(0x80 + NODE_ID, since=since)
    assert emcy.decode_payload(frame.data).code == 0x0000
    assert frame.data[2] == 0  # error register cleared
    assert gw.node.sdo[0x1001].raw == 0
    assert gw.node.emcy.active == []  # the canopen master's view: no active error
    assert [e.code for e in gw.node.emcy.log] == [0x8100, 0xFF04, 0x0000]

    gw.node.sdo[0x1003][0].raw = 0  # CiA 301: writing 0 clears the history
    assert gw.node.sdo[0x1003][0].raw == 0
    with pytest.raises(SdoAbortedError) as err:
        gw.node.sdo[0x1003][0].raw = 3
    assert err.value.code == 0x06090030
    assert [e["code"] for e in gw.events.recent if e["kind"] == "emcy"] == ["0x8100", "0xFF04", "0x0000"]


# --- SDO -----------------------------------------------------------------------------------------------

def test_sdo_reads_identity_names_versions_and_zone_states(gw):
    gw.wait_state(0x7F, 0)
    assert gw.node.sdo[0x1000].raw == 0
    assert gw.node.sdo[0x1008].raw == "thermal-gateway"
    assert gw.node.sdo[0x100A].raw == __version__
    assert gw.node.sdo[0x1009].raw
    identity = gw.node.sdo[0x1018]
    od = canopen.import_od(str(eds_path()), NODE_ID)
    assert [identity[n].raw for n in (1, 2, 3)] == [od[0x1018][n].default for n in (1, 2, 3)]
    assert identity[4].raw == gw.publisher.serial  # from the machine (or canopen.serial_number)
    assert gw.node.sdo[0x1014].raw == 0x80 + NODE_ID

    gw.publish(state=SafetyState.SLOW, zone_clear_bits=0b10, people=2, zone_people=(2, 0) + (0,) * 14)
    assert gw.node.sdo[0x2000].raw == SafetyState.SLOW
    assert gw.node.sdo[0x2001].raw == 0b10
    assert [gw.node.sdo[0x2021][n].raw for n in (1, 2, 3)] == [0, 1, 0]
    assert [gw.node.sdo[0x2020][n].raw for n in (1, 2)] == [2, 0]
    assert gw.node.sdo[0x2005].raw == 2
    assert [gw.node.sdo[0x2022][n].raw for n in (1, 2)] == ["robot", "aisle"]
    assert gw.node.sdo[0x2040][1].raw == 1000  # safety.clear_time_s in ms


def test_garbage_and_unknown_requests_get_aborts_and_the_node_stays_up(gw):
    gw.wait_state(0x7F, 0)
    with pytest.raises(SdoAbortedError) as err:
        gw.node.sdo.upload(0x5555, 0)
    assert err.value.code == 0x06020000  # object does not exist
    with pytest.raises(SdoAbortedError) as err:
        gw.node.sdo.upload(0x1018, 9)
    assert err.value.code == 0x06090011  # sub-index does not exist
    with pytest.raises(SdoAbortedError) as err:
        gw.node.sdo[0x1008].raw = "x"
    assert err.value.code == 0x06010002  # read-only
    with pytest.raises(SdoAbortedError) as err:
        gw.node.sdo.download(0x1017, 0, b"\x01")  # one byte for a UNSIGNED16
    assert err.value.code == 0x06070013  # length too low

    since = time.time()
    gw.send(0x600 + NODE_ID, bytes([0xE0, 0x00, 0x10, 0, 0, 0, 0, 0]))  # command specifier 7
    abort = gw.recorder.wait(0x580 + NODE_ID, since=since)
    assert abort.data[0] == 0x80 and int.from_bytes(abort.data[4:8], "little") == 0x05040001
    since = time.time()
    gw.send(0x600 + NODE_ID, b"\x40")  # a frame shorter than any SDO
    abort = gw.recorder.wait(0x580 + NODE_ID, since=since)
    assert abort.data[0] == 0x80
    since = time.time()
    gw.send(0x600 + NODE_ID, bytes([0x60, 0, 0, 0, 0, 0, 0, 0]))  # a segment with no transfer open
    assert gw.recorder.wait(0x580 + NODE_ID, since=since).data[0] == 0x80

    for cob_id, data in [(0x000, b"\x01"), (0x000, b"\x01\x20\x00"), (0x000, b"\x77\x20"), (0x200 + NODE_ID, b""),
                         (0x700 + 5, b"\xff\xff"), (0x7FF, bytes(8)), (0x080, b"")]:
        gw.send(cob_id, data)
    time.sleep(0.2)
    assert gw.node.sdo[0x1008].raw == "thermal-gateway"
    since = time.time()
    gw.wait_state(0x7F, since)  # still PRE-OPERATIONAL: malformed NMT frames were ignored
    stats = gw.publisher.stats()
    assert stats.nmt_ignored >= 3 and stats.sdo_aborts >= 7


def test_thresholds_are_readable_and_writable_only_in_pre_operational(gw1):
    gw1.wait_state(0x7F, 0)
    gw1.node.sdo[0x2040][1].raw = 2500
    assert gw1.publisher.profile.safety.clear_time_s == 2.5
    with pytest.raises(SdoAbortedError) as err:
        gw1.node.sdo[0x2040][2].raw = 0  # frame_timeout_s must be > 0: the profile schema refuses it
    assert err.value.code == 0x06090030
    assert gw1.publisher.profile.safety.frame_timeout_s == 0.5
    gw1.operational()
    with pytest.raises(SdoAbortedError) as err:
        gw1.node.sdo[0x2040][1].raw = 100
    assert err.value.code == 0x08000022  # not in this device state
    assert gw1.publisher.profile.safety.clear_time_s == 2.5
    since = gw1.nmt("RESET")
    boot = gw1.recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x00, since=since)
    gw1.wait_state(0x7F, boot.timestamp)
    assert gw1.publisher.profile.safety.clear_time_s == 1.0  # reset node restores the power-on application values


def test_a_threshold_write_is_a_profile_change_through_the_gateway_and_its_refusal_an_abort(profile, virtual_bus):
    refused = {"why": ""}

    def apply_profile(new: Profile, origin: str) -> None:
        if refused["why"]:
            raise ProfileError(refused["why"])
        gw.applied.append((new, origin))
        gw.publisher.apply_profile(new)

    gw = Harness(profile, virtual_bus, apply_profile=apply_profile)
    try:
        gw.wait_state(0x7F, 0)
        gw.node.sdo[0x2040][1].raw = 1500
        [(new, origin)] = gw.applied
        assert origin == "canopen" and new.safety.clear_time_s == 1.5 and gw.publisher.profile is new
        refused["why"] = "the zone editor is saving"
        with pytest.raises(SdoAbortedError) as err:
            gw.node.sdo[0x2040][1].raw = 3000
        assert err.value.code == 0x08000020  # data cannot be transferred: the gateway refused the change
        assert gw.publisher.profile.safety.clear_time_s == 1.5 and gw.node.sdo[0x2040][1].raw == 1500
        logged = [e for e in gw.events.recent if e["kind"] == "parameter"]
        assert [(e["key"], e["value"]) for e in logged] == [("safety.clear_time_s", 1500)]  # the refused one is not
    finally:
        gw.close()


# --- commands ------------------------------------------------------------------------------------------

def test_rpdo1_commands_reach_the_inbox_on_their_edges(gw):
    gw.operational()
    gw.inbox.take()
    gw.send(0x200 + NODE_ID, bytes([1, 1, 1]))
    time.sleep(0.2)
    cmds = gw.inbox.take()
    assert cmds.reset and cmds.reset_source == "canopen rpdo"
    assert cmds.zone_set == 1 and cmds.ffc_request
    gw.send(0x200 + NODE_ID, bytes([1, 1, 1]))  # the same RPDO again is no new command
    time.sleep(0.2)
    cmds = gw.inbox.take()
    assert not cmds.reset and cmds.zone_set is None and not cmds.ffc_request
    gw.send(0x200 + NODE_ID, bytes([0, 1, 0]))
    gw.send(0x200 + NODE_ID, bytes([1, 1, 0]))
    time.sleep(0.2)
    assert gw.inbox.take().reset

    since = time.time()
    gw.send(0x200 + NODE_ID, bytes([1]))  # shorter than the mapping
    frame = gw.recorder.wait(0x80 + NODE_ID, since=since)
    assert emcy.decode_payload(frame.data).code == 0x8210
    assert gw.publisher.stats().rpdo_errors == 1


def test_rpdo1_is_ignored_outside_operational(gw1):
    gw1.wait_state(0x7F, 0)
    gw1.send(0x200 + NODE_ID, bytes([1, 1, 1]))
    time.sleep(0.2)
    cmds = gw1.inbox.take()
    assert not cmds.reset and cmds.zone_set is None


def test_sdo_commands_reach_the_inbox_and_bad_values_are_refused(gw1):
    gw1.wait_state(0x7F, 0)
    gw1.node.sdo[0x2010].raw = 1
    gw1.node.sdo[0x2011].raw = 0
    gw1.node.sdo[0x2012].raw = 1
    cmds = gw1.inbox.take()
    assert cmds.reset and cmds.zone_set == 0 and cmds.ffc_request
    with pytest.raises(SdoAbortedError) as err:
        gw1.node.sdo[0x2011].raw = 7  # the profile has one zone set
    assert err.value.code == 0x06090030  # value range; and the safety logic is told (CONFIG_ERROR)
    with pytest.raises(SdoAbortedError):
        gw1.node.sdo[0x2010].raw = 2
    assert gw1.inbox.take().zone_set == 7


# --- heartbeat consumer --------------------------------------------------------------------------------

@pytest.fixture
def profile_with_consumer(profile) -> Profile:
    profile.canopen.consumer_node_id = CONTROLLER_ID
    profile.canopen.consumer_heartbeat_ms = 300
    return profile


def test_lost_controller_heartbeat_is_a_fault_and_its_return_clears_it(profile_with_consumer, virtual_bus):
    gw = Harness(profile_with_consumer, virtual_bus)
    try:
        beating = threading.Event()
        beating.set()
        done = threading.Event()

        def controller():
            while not done.is_set():
                if beating.is_set():
                    gw.send(0x700 + CONTROLLER_ID, b"\x05")
                time.sleep(0.05)

        threading.Thread(target=controller, daemon=True).start()
        time.sleep(0.6)
        assert gw.inbox.take().external_faults == 0
        assert gw.node.sdo[0x1016][1].raw == (CONTROLLER_ID << 16) | 300

        beating.clear()
        deadline = time.monotonic() + TIMEOUT
        while gw.inbox.take().external_faults != Fault.CAN_HEARTBEAT_LOST:
            assert time.monotonic() < deadline, "loss not detected"
            time.sleep(0.02)
        assert gw.publisher.stats().consumer_lost
        since = gw.nmt("RESET COMMUNICATION")  # a reset re-arms the watch but does not forget the loss
        gw.recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x00, since=since)
        assert gw.inbox.take().external_faults == Fault.CAN_HEARTBEAT_LOST
        assert gw.publisher.stats().consumer_lost

        beating.set()
        deadline = time.monotonic() + TIMEOUT
        while gw.inbox.take().external_faults != 0:
            assert time.monotonic() < deadline, "return not detected"
            time.sleep(0.02)

        beating.clear()
        gw.node.sdo[0x1016][1].raw = 0  # 0 disables the consumer
        time.sleep(0.6)
        assert gw.inbox.take().external_faults == 0
        done.set()
        assert [e["status"] for e in gw.events.recent if e["kind"] == "canopen_heartbeat"] == ["lost", "restored"]
    finally:
        gw.close()


def test_a_controller_that_never_appears_is_a_loss(profile_with_consumer, virtual_bus):
    gw = Harness(profile_with_consumer, virtual_bus)
    try:
        deadline = time.monotonic() + TIMEOUT
        while gw.inbox.take().external_faults != Fault.CAN_HEARTBEAT_LOST:
            assert time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        gw.close()


# --- shutdown ------------------------------------------------------------------------------------------

def test_stop_sends_the_shutdown_emcy_and_a_last_stopped_heartbeat(profile, bus_config):
    gw = Harness(profile, bus_config)
    closed = False
    try:
        gw.operational()
        gw.publish(state=SafetyState.RUN, zone_clear_bits=3)
        since = time.time()
        gw.run(gw.publisher.stop())
        closed = True
        frame = gw.recorder.wait(0x80 + NODE_ID, since=since)
        assert emcy.decode_payload(frame.data).code == FAULT_INFO[Fault.SHUTDOWN].emcy_code
        last_tpdo = gw.recorder.wait(0x180 + NODE_ID, lambda m: m.data[0] == 0, since=since)
        assert int.from_bytes(last_tpdo.data[3:5], "little") & Fault.SHUTDOWN
        gw.wait_state(0x04, since)
        time.sleep(0.3)
        assert gw.recorder.of(0x700 + NODE_ID, time.time() - 0.2) == []
    finally:
        if not closed:
            gw.run(gw.publisher.stop())
        gw.network.disconnect()
        gw.loop.call_soon_threadsafe(gw.loop.stop)



# --- SRDO-like safety telegram (NOT certified) -----------------------------------------------------------

def test_srdo_pair_carries_the_telegram_and_its_inverse_in_operational(profile, virtual_bus):
    profile.canopen.srdo = True
    gw = Harness(profile, virtual_bus)
    try:
        layout = srdo.read_map(canopen.import_od(str(eds_path()), NODE_ID))
        assert (layout.cob_id_normal, layout.cob_id_inverted) == (0x100 + NODE_ID, 0x140 + NODE_ID)
        assert gw.node.sdo[0x1301][1].raw == 1  # transmit
        gw.publish(state=SafetyState.RUN, zone_clear_bits=3)
        time.sleep(0.2)
        assert gw.recorder.of(layout.cob_id_normal) == []  # PRE-OPERATIONAL: none
        since = gw.operational()
        sent = gw.publish(state=SafetyState.RUN, zone_clear_bits=3)
        check = srdo.SrdoCheck(sct_s=0.2, srvt_s=0.02)
        normal = gw.recorder.wait(layout.cob_id_normal, lambda m: int.from_bytes(m.data[5:7], "little") == sent.counter,
                                  since=since)
        inverted = gw.recorder.wait(layout.cob_id_inverted, lambda m: m.timestamp >= normal.timestamp, since=since)
        check.on_normal(normal.data, normal.timestamp)
        data = check.on_inverted(inverted.data, inverted.timestamp)
        assert data is not None, check.last_error
        values = pdo.unpack(layout.normal, data)
        assert values[(0x2000, 0)] == SafetyState.RUN and values[(0x2001, 0)] == 3
        assert values[(0x2003, 0)] == sent.counter

        time.sleep(0.5)  # repeated at the refresh time (50 ms) with nothing new
        pairs = gw.recorder.of(layout.cob_id_normal, normal.timestamp)
        assert len(pairs) >= 5

        since = gw.nmt("PRE-OPERATIONAL")
        gw.wait_state(0x7F, since)
        gw.node.sdo[0x1301][2].raw = 100  # a changed SRDO parameter invalidates the configuration
        assert gw.node.sdo[0x13FE].raw == 0
        since = gw.operational()
        time.sleep(0.3)
        assert gw.recorder.of(layout.cob_id_normal, since) == []
        gw.nmt("PRE-OPERATIONAL")
        time.sleep(0.1)
        gw.node.sdo[0x13FE].raw = srdo.CONFIG_VALID
        since = gw.operational()
        gw.recorder.wait(layout.cob_id_normal, since=since)
    finally:
        gw.close()


def test_srdo_is_silent_unless_the_profile_enables_it(gw1):
    gw1.operational()
    gw1.publish(state=SafetyState.RUN)
    time.sleep(0.3)
    assert gw1.recorder.of(0x100 + NODE_ID) == [] and gw1.recorder.of(0x140 + NODE_ID) == []
    assert gw1.node.sdo[0x1301][1].raw == 0


# --- the whole gateway as a node in another process ----------------------------------------------------------

def test_the_gateway_process_is_a_node_on_a_remote_bus(remote_server):
    """`thermal-gateway run` with canopen.interface=remote in a child process; the master here."""
    bus = can.Bus(interface="remote", channel=remote_server)
    network = canopen.Network(bus)
    network.NOTIFIER_CYCLE = 0.1
    recorder = Recorder()
    network.listeners.append(recorder)
    network.connect()
    node = network.add_node(NODE_ID, str(eds_path()))
    node.sdo.RESPONSE_TIMEOUT = 1.0
    proc = subprocess.Popen(
        [sys.executable, "-m", "gateway", "run", "--seconds", "30",
         "--set", "canopen.enabled=true", "--set", "canopen.interface=remote",
         "--set", f"canopen.channel={remote_server}", "--set", f"canopen.node_id={NODE_ID}",
         "--set", "canopen.store_parameters=false", "--set", "modbus.enabled=false", "--set", "web.enabled=false", "--set", "logging.event_log="],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        boot = recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x00, timeout=30)
        recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x7F, since=boot.timestamp)
        assert node.sdo[0x1008].raw == "thermal-gateway"
        since = time.time()
        node.nmt.state = "OPERATIONAL"
        layout = pdo.read_map(canopen.import_od(str(eds_path()), NODE_ID), "TPDO1", 0x1800, 0x1A00)
        frame = recorder.wait(0x180 + NODE_ID, lambda m: int.from_bytes(m.data[5:7], "little") > 0, since=since,
                              timeout=10)
        assert pdo.check_ok(layout, frame.data, NODE_ID)
        assert frame.data[0] == SafetyState.STOP  # start-up is STOP (warming up)
        since = time.time()
        proc.terminate()  # SIGTERM: the gateway publishes its final STOP and leaves the bus
        assert proc.wait(20) == 0, proc.stderr.read()
        shutdown = recorder.wait(0x80 + NODE_ID, lambda m: emcy.decode_payload(m.data).code == 0xFF0F, since=since)
        assert shutdown.data[2] & 0x01
        recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x04, since=since)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        network.disconnect()


# --- the bus failing under the node --------------------------------------------------------------------------

class FlakyBus(VirtualBus):
    """A virtual bus whose transmit queue is full every other frame (what socketcan reports as ENOBUFS)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.sends = 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sends += 1
        if self.sends % 2 == 0:
            raise can.CanOperationError("Transmit buffer full")
        super().send(msg, timeout)


def test_send_errors_are_counted_and_the_node_keeps_going(profile):
    channel = f"test-{uuid.uuid4().hex}"
    bus = FlakyBus(channel=channel)
    master = can.Bus(interface="virtual", channel=channel)
    loop = asyncio.new_event_loop()
    pub = CanopenPublisher(profile, GatewayCommands(CommandInbox()), bus=bus)
    try:
        loop.run_until_complete(pub.start())
        for n in range(1, 11):
            pub.publish(Telegram(counter=n, fault_bits=n % 2))
        loop.run_until_complete(asyncio.sleep(0.35))
        stats = pub.stats()
        assert stats.send_errors >= 5 and stats.frames_sent >= 5
        assert "Transmit buffer full" in stats.last_error
        received = []
        while (msg := master.recv(0.01)) is not None:
            received.append(msg.arbitration_id)
        assert 0x700 + NODE_ID in received  # heartbeats still get through
    finally:
        loop.run_until_complete(pub.stop())
        loop.close()
        bus.shutdown()  # a bus handed in is the caller's to close
        master.shutdown()


def test_an_interface_that_cannot_open_is_a_clear_error(profile):
    profile.canopen.interface = "no-such-interface"
    pub = CanopenPublisher(profile, GatewayCommands(CommandInbox()))
    with pytest.raises(Exception, match="no-such-interface"):
        asyncio.run(pub.start())
