"""CiA 301 / CiA 305 behaviour of the node, with the node in ANOTHER PROCESS and a `canopen` master here.

Both reach one python-can-remote server (`python -m can_remote`, 127.0.0.1) with interface="remote". The child
process runs the real CanopenPublisher on its own asyncio loop with a real CommandInbox and EventLog; this
process drives it over a JSON-lines pipe (publish a telegram, take the inbox, read events/stats/its log) and
talks CANopen to it with canopen's Network, RemoteNode (SDO, PDO, NMT) and network.lss.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import can
import canopen
import pytest
from canopen.lss import LssError
from canopen.sdo import SdoAbortedError

from gateway.faults import Fault
from gateway.fieldbus import emcy, lss, stored_params
from gateway.fieldbus.canopen_telegram import decode_tpdo
from gateway.fieldbus.eds import eds_path
from gateway.fieldbus.od import machine_serial
from tests.canbus import Recorder as CanRecorder
from tests.conftest import ROOT, can_remote_server

NODE_ID = 0x20
CONTROLLER_ID = 0x01
SERIAL = 0x12345678
TIMEOUT = 5.0
RPDO_TIMEOUT = getattr(Fault, "RPDO_TIMEOUT", 1 << 13)

CHILD = r'''
import asyncio, dataclasses, json, logging, sys, threading
from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.fieldbus.canopen import CanopenPublisher
from gateway.profile import profile_from_dict
from gateway.telegram import SafetyState, Telegram
from gateway.view import GatewayCommands

logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")
node = {"pub": None, "inbox": None, "events": None}
refusal = {"teach": "", "reset": ""}

async def begin(profile):
    # a fresh node (publisher, inbox, event log) in this process: what a test starts from
    inbox, events = CommandInbox(), EventLog()
    refusal.update(teach="", reset="")
    # what the runtime hands in: the inbox, the refusals it would answer now, the profile change
    # a profile with cells: one GatewayCommands (own inbox) per cell, as the runtime hands them in
    cells = [GatewayCommands(CommandInbox()) for _ in profile.get("cells", [])]
    commands = GatewayCommands(inbox, teach_refusal=lambda: refusal["teach"], reset_refusal=lambda: refusal["reset"],
                               apply_profile=lambda new, origin: node["pub"].apply_profile(new), cells=cells)
    pub = CanopenPublisher(profile_from_dict(profile), commands, events)
    node["pub"] = pub
    await pub.start()
    node.update(pub=pub, inbox=inbox, events=events)

async def end():
    if node["pub"] is not None:
        await node["pub"].stop()
        node["pub"] = None

async def main():
    await begin(json.loads(sys.argv[1]))
    loop = asyncio.get_running_loop()
    queue = asyncio.Queue()
    def reader():
        for line in sys.stdin:
            loop.call_soon_threadsafe(queue.put_nowait, line)
        loop.call_soon_threadsafe(queue.put_nowait, None)
    threading.Thread(target=reader, daemon=True).start()
    print(json.dumps({"out": "started"}), flush=True)
    while (line := await queue.get()) is not None:
        req = json.loads(line)
        op, out, pub = req["op"], None, node["pub"]
        if op == "publish":
            t = req["telegram"]
            t["state"] = SafetyState(t.get("state", 0))
            for key in ("zone_people", "fence_counts"):
                if key in t:
                    t[key] = tuple(tuple(x) if isinstance(x, list) else x for x in t[key])
            pub.publish(Telegram(**t))
        elif op == "take":
            out = dataclasses.asdict(node["inbox"].take())
        elif op == "events":
            out = node["events"].recent
        elif op == "stats":
            out = pub.stats().as_dict()
        elif op == "refuse_teach":
            refusal["teach"] = req["reason"]
        elif op == "refuse_reset":
            refusal["reset"] = req["reason"]
        elif op == "begin":
            await end()
            await begin(req["profile"])
        elif op == "end":
            await end()
        elif op == "stop":
            await end()
            print(json.dumps({"out": "stopped"}), flush=True)
            return
        print(json.dumps({"out": out}, default=str), flush=True)

asyncio.run(main())
'''


def Recorder() -> CanRecorder:  # noqa: N802  (reads like the class it makes)
    return CanRecorder(timeout=TIMEOUT)


class ChildNode:
    """The node in a child process; `call` drives it, `log` is what it logged."""

    def __init__(self, profile: dict, log_path: Path) -> None:
        self.log_path = log_path
        self._log = open(log_path, "a", encoding="utf-8")  # noqa: SIM115 (closed in close())
        self.proc = subprocess.Popen([sys.executable, "-c", CHILD, json.dumps(profile)], cwd=ROOT,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log, text=True)
        assert self._read() == "started", self.log()

    def _read(self):
        line = self.proc.stdout.readline()
        if not line:
            raise AssertionError(f"the node process ended:\n{self.log()}")
        return json.loads(line)["out"]

    def call(self, op: str, **fields):
        self.proc.stdin.write(json.dumps({"op": op, **fields}) + "\n")
        self.proc.stdin.flush()
        return self._read()

    def publish(self, **telegram) -> None:
        self.call("publish", telegram=telegram)

    def take(self) -> dict:
        return self.call("take")

    def mark(self) -> None:
        """From now on `log()` returns only what was logged after this call (one test's share)."""
        self._log.flush()
        self._mark = self.log_path.stat().st_size

    def log(self) -> str:
        self._log.flush()
        with open(self.log_path, encoding="utf-8") as f:
            f.seek(getattr(self, "_mark", 0))
            return f.read()

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.call("stop")
                self.proc.wait(10)
            except (AssertionError, OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()


class Cell:
    """The master (this process) and the node (child process) on one remote bus.

    With `shared`, the node runs in that (module-wide) child process, started afresh for this test; without,
    in a process of its own (for the tests that restart the process)."""

    def __init__(self, url: str, tmp_path: Path, shared: ChildNode | None = None, **canopen_cfg) -> None:
        self.url, self.tmp_path, self.shared = url, tmp_path, shared
        self.profile = {
            "data_dir": str(tmp_path),
            "canopen": {"enabled": True, "node_id": NODE_ID, "interface": "remote", "channel": url,
                        "serial_number": SERIAL, **canopen_cfg},
            "zones": [{"name": "robot", "role": "protective", "rect": [0, 0, 80, 120]},
                      {"name": "aisle", "role": "warning", "rect": [80, 0, 160, 120]}],
            "zone_sets": [{"name": "loading", "zones": [
                {"name": "table", "role": "protective", "rect": [0, 0, 40, 40]}]}],
            "fences": [{"name": "door", "line": [[0, 60], [160, 60]]}],
        }
        self.network = canopen.Network(can.Bus(interface="remote", channel=url))
        self.network.NOTIFIER_CYCLE = 0.1
        self.recorder = Recorder()
        self.network.listeners.append(self.recorder)
        self.network.connect()
        self.node = self.network.add_node(NODE_ID, str(eds_path()))
        self.node.sdo.RESPONSE_TIMEOUT = 2.0
        self.child: ChildNode | None = None
        self.start()

    def start(self, node_id: int = NODE_ID) -> None:
        since = time.time()
        if self.shared is not None:
            self.child = self.shared
            self.child.mark()
            self.child.call("begin", profile=self.profile)
        else:
            self.child = ChildNode(self.profile, self.tmp_path / "node.log")
        self.wait_state(0x7F, since, node_id)

    def restart(self, node_id: int = NODE_ID) -> None:
        """A new process (what a power cycle is to the node's stored parameters)."""
        assert self.child is not None and self.shared is None
        self.child.close()
        self.start(node_id)

    def send(self, cob_id: int, data: bytes) -> None:
        self.network.send_message(cob_id, data)

    def wait_state(self, value: int, since: float, node_id: int = NODE_ID) -> None:
        self.recorder.wait(0x700 + node_id, lambda m: len(m.data) == 1 and m.data[0] == value, since=since,
                           timeout=20)

    def nmt(self, state: str, expect: int | None = None) -> float:
        since = time.time()
        self.node.nmt.state = state
        if expect is not None:
            self.wait_state(expect, since)
        return since

    def operational(self) -> float:
        return self.nmt("OPERATIONAL", 0x05)

    def abort_code(self, fn: Callable[[], object]) -> int:
        with pytest.raises(SdoAbortedError) as err:
            fn()
        return err.value.code

    def raw_sdo(self, data: bytes) -> can.Message:
        since = time.time()
        self.send(0x600 + NODE_ID, data)
        return self.recorder.wait(0x580 + NODE_ID, since=since)

    def close(self) -> None:
        try:
            if self.child is not None and self.shared is not None:
                self.child.call("end")
            elif self.child is not None:
                self.child.close()
        finally:
            self.network.disconnect()


@pytest.fixture(scope="module")
def url():
    with can_remote_server("cia301") as u:
        yield u


@pytest.fixture(scope="module")
def node_process(url, tmp_path_factory):
    """One child process for the module: each test starts a fresh node in it (imports paid once)."""
    tmp = tmp_path_factory.mktemp("node")
    child = ChildNode({"data_dir": str(tmp), "canopen": {"enabled": True, "node_id": 0x7D, "interface": "remote",
                                                         "channel": url, "store_parameters": False}},
                      tmp / "node.log")
    child.call("end")
    yield child
    child.close()


@pytest.fixture
def cell(url, tmp_path, node_process):
    c = Cell(url, tmp_path, shared=node_process)
    yield c
    c.close()


@pytest.fixture
def own_cell(url, tmp_path):
    """A cell whose node has a process of its own (the test restarts it)."""
    c = Cell(url, tmp_path)
    yield c
    c.close()


def _code(frame: can.Message) -> int:
    assert frame.data[0] == 0x80, f"not an abort: {bytes(frame.data).hex(' ')}"
    return struct.unpack_from("<I", frame.data, 4)[0]


# --- sub-index checks, 0x1016 ------------------------------------------------------------------------------

def test_sub_indices_that_do_not_exist_are_aborted_on_variables_and_arrays(cell):
    sdo = cell.node.sdo
    no_sub = 0x06090011
    assert cell.abort_code(lambda: sdo.download(0x1017, 5, b"\x32\x00")) == no_sub
    assert sdo[0x1017].raw == 100  # the heartbeat period did not change
    assert cell.abort_code(lambda: sdo.upload(0x1000, 1)) == no_sub
    for index, sub in ((0x2020, 17), (0x2020, 255), (0x1003, 9), (0x2030, 33), (0x1018, 5), (0x2040, 4)):
        assert cell.abort_code(lambda index=index, sub=sub: sdo.upload(index, sub)) == no_sub, hex(index)
    assert cell.abort_code(lambda: sdo.upload(0x1003, 1)) == 0x08000024  # declared, but no entry yet
    assert cell.abort_code(lambda: sdo.upload(0x5555, 0)) == 0x06020000


def test_0x1016_declares_one_consumer_and_watches_it_and_zero_length_frames_are_no_sign_of_life(cell):
    sdo = cell.node.sdo
    assert sdo[0x1016][0].raw == 1
    assert cell.abort_code(lambda: sdo.download(0x1016, 2, struct.pack("<I", 0x000101F4))) == 0x06090011
    sdo[0x1016][1].raw = (CONTROLLER_ID << 16) | 300
    cell.child.take()
    for _ in range(12):  # 0.6 s of zero-length frames on the controller's heartbeat COB-ID
        cell.send(0x700 + CONTROLLER_ID, b"")
        time.sleep(0.05)
    assert cell.child.take()["external_faults"] & Fault.CAN_HEARTBEAT_LOST
    for _ in range(4):
        cell.send(0x700 + CONTROLLER_ID, b"\x05")  # a real heartbeat clears it
        time.sleep(0.05)
    assert not cell.child.take()["external_faults"] & Fault.CAN_HEARTBEAT_LOST
    assert cell.child.call("stats")["frames_refused"] >= 12
    for _ in range(8):  # rewriting the same entry (or any other object) does not restart the watch
        sdo[0x1016][1].raw = (CONTROLLER_ID << 16) | 300
        sdo[0x1006].raw = 10000
        time.sleep(0.06)
    assert cell.child.take()["external_faults"] & Fault.CAN_HEARTBEAT_LOST


# --- 0x2011: the active zone set ---------------------------------------------------------------------------

def test_0x2011_reads_the_active_zone_set_whoever_selected_it_also_after_a_reset(cell):
    sdo = cell.node.sdo
    cell.child.publish(counter=1, active_zone_set=1)  # e.g. selected over Modbus: the telegram says so
    assert sdo[0x2011].raw == 1
    assert sdo[0x2022][1].raw == "table"  # zone names of the active set
    since = cell.nmt("RESET")
    cell.wait_state(0x7F, since)
    assert sdo[0x2011].raw == 1  # a CANopen reset does not change what the safety logic uses
    sdo[0x2011].raw = 0
    assert cell.child.take()["zone_set"] == 0
    assert sdo[0x2011].raw == 1  # until the safety logic switched and published it


def test_a_zone_set_that_does_not_exist_is_aborted_and_forwarded_to_the_safety_logic(cell):
    cell.child.take()
    assert cell.abort_code(lambda: setattr(cell.node.sdo[0x2011], "raw", 7)) == 0x06090030
    cmds = cell.child.take()
    assert cmds["zone_set"] == 7 and cmds["zone_set_source"] == "canopen sdo"  # -> CONFIG_ERROR (STOP)
    cell.operational()
    cell.send(0x200 + NODE_ID, bytes([0, 9, 0]))  # over RPDO1 as well
    time.sleep(0.3)
    assert cell.child.take()["zone_set"] == 9


# --- EMCY: inhibit time, one per distinct error, history kept ----------------------------------------------

def test_emcy_inhibit_time_spaces_messages_and_loses_none(cell):
    cell.node.sdo[0x1015].raw = 500  # 50 ms
    since = time.time()
    faults = [Fault.NO_FRAME, Fault.NO_FRAME | Fault.CAMERA_TAMPERED, Fault.CAMERA_TAMPERED, 0]
    for n, bits in enumerate(faults, 1):
        cell.child.publish(counter=n, fault_bits=int(bits))
    cell.recorder.wait(0x80 + NODE_ID, lambda m: emcy.decode_payload(m.data).fault_bits == 0 and
                       emcy.decode_payload(m.data).code == 0, since=since)
    frames = cell.recorder.of(0x80 + NODE_ID, since)
    codes = [emcy.decode_payload(m.data).code for m in frames]
    assert codes == [0x8100, 0xFF04, 0x0000, 0x0000]
    gaps = [b.timestamp - a.timestamp for a, b in zip(frames, frames[1:], strict=False)]
    assert min(gaps) >= 0.050 - 0.005


def test_a_flood_of_short_rpdos_is_one_emcy_and_keeps_the_fault_history(cell):
    for n, bits in enumerate([Fault.NO_FRAME, 0, Fault.CAMERA_TAMPERED, 0], 1):
        cell.child.publish(counter=n, fault_bits=int(bits))
    time.sleep(0.2)
    history = [cell.node.sdo[0x1003][i].raw & 0xFFFF for i in (1, 2)]
    assert history == [0xFF04, 0x8100]
    since = cell.operational()
    for _ in range(200):
        cell.send(0x200 + NODE_ID, b"\x01")  # shorter than the mapping
    time.sleep(0.5)
    length_errors = [m for m in cell.recorder.of(0x80 + NODE_ID, since)
                     if emcy.decode_payload(m.data).code == emcy.PDO_LENGTH_ERROR]
    assert len(length_errors) == 1
    assert cell.node.sdo[0x1003][0].raw == 3
    assert [cell.node.sdo[0x1003][i].raw & 0xFFFF for i in (1, 2, 3)] == [0x8210, 0xFF04, 0x8100]
    assert cell.child.call("stats")["rpdo_errors"] == 200


def test_a_fault_raised_while_stopped_gets_its_emcy_after_the_return_to_operational(cell):
    cell.operational()
    cell.nmt("STOPPED", 0x04)
    stopped = time.time()
    cell.child.publish(counter=1, fault_bits=int(Fault.NO_FRAME))
    time.sleep(0.3)
    assert cell.recorder.of(0x80 + NODE_ID, stopped) == []  # no EMCY in STOPPED
    resumed = cell.operational()
    frame = cell.recorder.wait(0x80 + NODE_ID, since=resumed)
    assert emcy.decode_payload(frame.data).code == 0x8100


# --- SDO: log flood, expedited without size, block transfer -------------------------------------------------

def test_stray_segments_get_0x05040001_and_one_log_line_without_a_traceback(cell):
    for data in (bytes([0x60]) + bytes(7), bytes([0x00]) + bytes(7), bytes([0xE0]) + bytes(7)):
        assert _code(cell.raw_sdo(data)) == 0x05040001
    for _ in range(300):
        cell.send(0x600 + NODE_ID, bytes([0x70]) + bytes(7))
    time.sleep(0.5)
    assert cell.node.sdo[0x1008].raw == "thermal-gateway"  # still answering
    text = cell.child.log()
    assert "Traceback" not in text
    assert text.count("SDO request") == 1, text
    assert cell.child.call("stats")["sdo_protocol_errors"] >= 303


def test_expedited_download_without_size_indicated_is_taken(cell):
    frame = cell.raw_sdo(bytes([0x22, 0x17, 0x10, 0x00, 0xC8, 0x00, 0x00, 0x00]))  # e=1, s=0: 200 ms
    assert frame.data[0] == 0x60
    assert cell.node.sdo[0x1017].raw == 200


def test_block_upload_and_download_through_the_masters_open(cell):
    sdo = cell.node.sdo
    for index in (0x1008, 0x1009, 0x100A):
        with sdo.open(index, 0, "rb", block_transfer=True) as f:
            value = f.read().decode()
        assert value == sdo[index].raw  # after the block transfer's end: one transfer at a time
    with sdo.open(0x2022, 1, "rb", block_transfer=True) as f:
        assert f.read() == b"robot"
    with sdo.open(0x1017, 0, "wb", size=2, block_transfer=True) as f:
        f.write(struct.pack("<H", 250))
    assert sdo[0x1017].raw == 250
    with pytest.raises(SdoAbortedError) as err, sdo.open(0x1008, 0, "wb", size=2, block_transfer=True) as f:
        f.write(b"xx")
    assert err.value.code == 0x06010002


# --- commands: separate edges, FFC source, teach-in ----------------------------------------------------------

def test_rpdo_and_sdo_do_not_share_the_reset_edge(cell):
    cell.operational()
    cell.child.take()
    cell.send(0x200 + NODE_ID, bytes([1, 0, 0]))
    time.sleep(0.3)
    assert cell.child.take()["reset_source"] == "canopen rpdo"
    cell.node.sdo[0x2010].raw = 1  # the RPDO's 1 is no reason to ignore this rising edge
    cmds = cell.child.take()
    assert cmds["reset"] and cmds["reset_source"] == "canopen sdo"


def test_a_reset_the_safety_logic_would_refuse_is_aborted_with_the_reason(cell):
    cell.child.call("refuse_reset", reason="zone 'robot' is occupied")
    assert cell.abort_code(lambda: setattr(cell.node.sdo[0x2010], "raw", 1)) == 0x08000022
    assert not cell.child.take()["reset"]
    refused = [e for e in cell.child.call("events") if e["kind"] == "command" and e.get("refused")]
    assert refused[-1]["refused"] == "zone 'robot' is occupied"
    cell.child.call("refuse_reset", reason="")
    cell.node.sdo[0x2010].raw = 1  # the next write of 1 is a new request
    assert cell.child.take()["reset"]


def test_ffc_request_carries_its_canopen_source(cell):
    cell.node.sdo[0x2012].raw = 1
    cmds = cell.child.take()
    assert cmds["ffc_request"]
    assert cmds["ffc_source"] == "canopen sdo"  # the pipeline logs ffc_requested with it
    command = [e for e in cell.child.call("events") if e["kind"] == "command" and e["command"] == "ffc"]
    assert command and command[-1]["source"] == "canopen sdo"


def test_teach_in_start_and_cancel_from_the_command_object(cell):
    sdo = cell.node.sdo
    cell.child.take()
    sdo[0x2013].raw = 1  # the controller confirms: the cell is empty and the machinery runs its cycle
    cmds = cell.child.take()
    assert cmds.get("teach") == "start" and cmds.get("teach_source") == "canopen sdo"
    sdo[0x2013].raw = 2
    assert cell.child.take().get("teach") == "cancel"
    cell.child.call("refuse_teach", reason="the cell is not clear")
    assert cell.abort_code(lambda: setattr(sdo[0x2013], "raw", 1)) == 0x08000022
    assert cell.child.take().get("teach") is None
    refused = [e for e in cell.child.call("events") if e["kind"] == "command" and e.get("refused")]
    assert refused and refused[-1]["refused"] == "the cell is not clear"
    assert cell.abort_code(lambda: setattr(sdo[0x2013], "raw", 3)) == 0x06090030


def test_fence_counts_and_teach_crc_are_readable(cell):
    cell.child.publish(counter=1, fence_counts=[[3, 1], [0, 65535]], teach_crc=0xDEADBEEF)
    sdo = cell.node.sdo
    assert [sdo[0x2030][s].raw for s in (1, 2, 3, 4, 5)] == [3, 1, 0, 65535, 0]
    assert sdo[0x2030][0].raw == 32
    assert sdo[0x200A].raw == 0xDEADBEEF


# --- store / restore, error behaviour ------------------------------------------------------------------------

def test_stored_parameters_survive_a_restart_and_restore_brings_back_the_profile(own_cell):
    cell = own_cell
    sdo = cell.node.sdo
    sdo[0x1017].raw = 250
    sdo[0x1015].raw = 20
    sdo[0x2040][1].raw = 2500  # clear time, PRE-OPERATIONAL
    assert cell.abort_code(lambda: setattr(sdo[0x1010][1], "raw", 0x12345678)) == 0x08000020
    sdo[0x1010][1].raw = stored_params.SAVE_SIGNATURE
    stored = json.loads((cell.tmp_path / stored_params.FILE_NAME).read_text())
    assert stored["objects"]["0x1017sub0"] == 250 and stored["objects"]["0x2040sub1"] == 2500
    assert sdo[0x1010][1].raw == 1
    cell.restart()
    assert sdo[0x1017].raw == 250 and sdo[0x1015].raw == 20 and sdo[0x2040][1].raw == 2500
    info = cell.child.call("stats")["stored"]
    assert info["objects"]["0x1017sub0"] == 250 and info["file"].endswith(stored_params.FILE_NAME)
    sdo[0x1011][1].raw = stored_params.LOAD_SIGNATURE
    assert sdo[0x1017].raw == 250  # restore takes effect at the next reset
    cell.restart()
    assert sdo[0x1017].raw == 100 and sdo[0x2040][1].raw == 1000


def test_error_behaviour_0x1029_decides_what_a_lost_heartbeat_does_to_the_nmt_state(cell):
    sdo = cell.node.sdo
    assert sdo[0x1029][1].raw == 1  # default: no state change (the TPDOs keep carrying the fault)
    assert cell.abort_code(lambda: setattr(sdo[0x1029][1], "raw", 3)) == 0x06090030
    sdo[0x1029][1].raw = 2  # enter STOPPED
    sdo[0x1016][1].raw = (CONTROLLER_ID << 16) | 200
    cell.send(0x700 + CONTROLLER_ID, b"\x05")
    since = cell.operational()
    cell.wait_state(0x04, since)  # nothing more from the controller: STOPPED
    assert cell.child.take()["external_faults"] & Fault.CAN_HEARTBEAT_LOST


# --- SYNC, transmission types, RPDO timeout, PDO COB-IDs --------------------------------------------------------

def test_tpdo_transmission_types_follow_sync(cell):
    sdo = cell.node.sdo
    sdo[0x1800][2].raw = 2  # TPDO1 on every 2nd SYNC
    sdo[0x1801][2].raw = 0  # TPDO2 on the SYNC after a change
    assert cell.abort_code(lambda: setattr(sdo[0x1800][2], "raw", 245)) == 0x06090030
    cell.operational()
    cell.send(0x80, b"")  # the first SYNC after the start carries the current telegram
    time.sleep(0.3)
    since = time.time()
    for _ in range(6):
        cell.send(0x80, b"")
        time.sleep(0.05)
    time.sleep(0.2)
    assert len(cell.recorder.of(0x180 + NODE_ID, since)) == 3  # no event timer for synchronous types
    assert cell.recorder.of(0x280 + NODE_ID, since) == []  # nothing changed
    cell.child.publish(counter=5)
    time.sleep(0.1)
    changed = time.time()
    assert cell.recorder.of(0x280 + NODE_ID, changed) == []
    cell.send(0x80, b"")
    frame = cell.recorder.wait(0x280 + NODE_ID, since=changed)
    assert int.from_bytes(frame.data[0:2], "little") == 5
    assert cell.child.call("stats")["sync_received"] == 8


def test_rpdo_timeout_is_the_documented_fault_and_the_next_rpdo_clears_it(cell):
    cell.node.sdo[0x1400][5].raw = 200
    cell.operational()
    time.sleep(0.4)
    assert cell.child.take()["external_faults"] & RPDO_TIMEOUT
    cell.send(0x200 + NODE_ID, bytes([0, 0, 0]))
    time.sleep(0.1)
    assert not cell.child.take()["external_faults"] & RPDO_TIMEOUT
    assert cell.child.call("stats")["rpdo_timeout"] is False


def test_pdo_cob_ids_are_writable_through_the_masters_save_and_bit_31_disables(cell):
    node = cell.node
    node.tpdo.read()
    node.tpdo[1].cob_id = 0x190
    node.tpdo[1].save()  # disables (bit 31), writes the parameters, enables with the new COB-ID
    assert node.sdo[0x1800][1].raw & 0x7FF == 0x190
    since = cell.operational()
    cell.recorder.wait(0x190, since=since)
    assert cell.recorder.of(0x180 + NODE_ID, since) == []
    assert cell.abort_code(lambda: setattr(node.sdo[0x1800][1], "raw", 0x1B0)) == 0x06090030  # enabled: no change
    for restricted in (0x701, 0x080 - 1, 0x5A0, 0x7E5):  # heartbeat, NMT range, SDO, LSS
        assert cell.abort_code(lambda c=restricted: setattr(node.sdo[0x1801][1], "raw", 0x80000000 | c)) == 0x06090030
    node.sdo[0x1801][1].raw = 0x80000000 | (0x280 + NODE_ID)  # disable TPDO2
    time.sleep(0.3)
    quiet = time.time()
    time.sleep(0.3)
    assert cell.recorder.of(0x280 + NODE_ID, quiet) == [] and cell.recorder.of(0x190, quiet)


def test_dynamic_mapping_of_the_status_objects_through_the_masters_save(cell):
    node, sdo = cell.node, cell.node.sdo
    node.tpdo.read()
    tpdo2 = node.tpdo[2]
    tpdo2.clear()
    tpdo2.add_variable(0x2003)  # counter
    tpdo2.add_variable(0x200A)  # teach CRC
    tpdo2.add_variable(0x2030, 1)  # fence 0 crossings in
    tpdo2.enabled = True
    tpdo2.save()
    assert sdo[0x1A01][0].raw == 3 and sdo[0x1A01][2].raw == 0x200A0020
    since = cell.operational()
    cell.child.publish(counter=7, teach_crc=0xCAFEBABE, fence_counts=[[5, 0]])
    frame = cell.recorder.wait(0x280 + NODE_ID, lambda m: m.data[:2] == b"\x07\x00", since=since)
    assert bytes(frame.data) == struct.pack("<HIH", 7, 0xCAFEBABE, 5)
    from gateway.fieldbus import pdo
    live = pdo.PdoMap("TPDO2", 0x280 + NODE_ID, tuple(pdo.MappedObject.from_entry(sdo[0x1A01][i].raw) for i in (1, 2, 3)))
    assert decode_tpdo(live, frame.data, NODE_ID) == {"counter": 7, "teach_crc": 0xCAFEBABE, "fence_counts": {0: (5, 0)}}
    changes = [e for e in cell.child.call("events") if e["kind"] == "parameter" and e["key"] == "canopen.tpdo2.mapping"]
    assert changes and changes[-1]["mapping"] == ["0x2003sub0/16", "0x200Asub0/32", "0x2030sub1/16"]
    cell.nmt("PRE-OPERATIONAL", 0x7F)
    assert cell.abort_code(lambda: setattr(sdo[0x1A01][1], "raw", 0x20050008)) == 0x08000022  # enabled
    sdo[0x1801][1].raw = 0x80000000 | (0x280 + NODE_ID)
    assert cell.abort_code(lambda: setattr(sdo[0x1A01][1], "raw", 0x20050008)) == 0x08000022  # sub 0 not 0
    sdo[0x1A01][0].raw = 0
    assert cell.abort_code(lambda: setattr(sdo[0x1A01][1], "raw", 0x10080008)) == 0x06040041  # not mappable
    assert cell.abort_code(lambda: setattr(sdo[0x1A01][1], "raw", 0x20000010)) == 0x06040041  # wrong size
    for sub in range(1, 6):
        sdo[0x1A01][sub].raw = 0x20090020  # 5 x 32 bits
    assert cell.abort_code(lambda: setattr(sdo[0x1A01][0], "raw", 5)) == 0x06040042  # more than 64 bits
    assert cell.abort_code(lambda: setattr(sdo[0x1801][1], "raw", 0x280 + NODE_ID)) == 0x06040043  # nothing mapped
    sdo[0x1A01][0].raw = 2
    sdo[0x1801][1].raw = 0x280 + NODE_ID
    since = cell.nmt("RESET COMMUNICATION", 0x7F)
    assert sdo[0x1A01][0].raw == 7  # not stored: the EDS mapping is back after a reset


# --- identity, LSS ---------------------------------------------------------------------------------------------

def test_identity_serial_comes_from_the_profile_or_the_machine(cell):
    assert cell.node.sdo[0x1018][4].raw == SERIAL
    machine = Path("/etc/machine-id")
    if machine.exists() and machine.read_text().strip():
        assert machine_serial() != 0 and machine_serial() == machine_serial()
    assert machine_serial("/nonexistent/machine-id") == 0


def test_lss_inquire_switch_selective_configure_and_store(own_cell):
    cell = own_cell
    master = cell.network.lss
    master.RESPONSE_TIMEOUT = 1.0
    od = canopen.import_od(str(eds_path()), NODE_ID)
    address = [od[0x1018][1].default, od[0x1018][2].default, od[0x1018][3].default, SERIAL]
    assert master.send_switch_state_selective(*address)
    assert master.inquire_node_id() == NODE_ID
    assert [master.inquire_lss_address(cs) for cs in (0x5A, 0x5B, 0x5C, 0x5D)] == address
    master.configure_bit_timing(2)  # 500 kbit/s, table 0
    with pytest.raises(LssError):
        master.configure_bit_timing(5)  # reserved index
    with pytest.raises(LssError):
        master.configure_node_id(0x80)
    master.configure_node_id(0x21)
    master.store_configuration()
    master.send_switch_state_global(master.WAITING_STATE)
    stored = json.loads((cell.tmp_path / stored_params.FILE_NAME).read_text())
    assert stored["lss"] == {"node_id": 0x21, "bit_timing": 2}
    since = cell.nmt("RESET COMMUNICATION")
    cell.wait_state(0x7F, since, node_id=0x21)  # the new node-ID after reset communication
    moved = cell.network.add_node(0x21, str(eds_path()))
    assert moved.sdo[0x1014].raw == 0x80 + 0x21
    cell.restart(node_id=0x21)  # and after a restart (stored)
    assert cell.child.call("stats")["node_id"] == 0x21


def test_lss_services_need_the_configuration_state_and_a_wrong_address_selects_nothing(cell):
    master = cell.network.lss
    master.RESPONSE_TIMEOUT = 0.5
    with pytest.raises(LssError):
        master.inquire_node_id()  # waiting state: no answer
    with pytest.raises(LssError):
        master.send_switch_state_selective(0, 0x3501, 0x20000, SERIAL + 1)
    master.send_switch_state_global(master.CONFIGURATION_STATE)
    assert master.inquire_node_id() == NODE_ID
    master.send_switch_state_global(master.WAITING_STATE)


def test_lss_slave_pure_fast_scan_finds_an_unconfigured_node():
    slave = lss.LssSlave((0, 0x3501, 0x20000, SERIAL), lss.UNCONFIGURED, 3)
    frame = lambda *f: struct.pack("<BIBBB", lss.FAST_SCAN, *f)  # noqa: E731
    assert slave.on_request(frame(0, 0x80, 0, 0))[0] == lss.IDENTIFY_SLAVE
    ident = [0, 0, 0, 0]
    for sub in range(4):  # the master's algorithm: find each bit, high to low
        for bit in range(31, -1, -1):
            if slave.on_request(frame(ident[sub], bit, sub, sub)) is None:
                ident[sub] |= 1 << bit
        assert slave.on_request(frame(ident[sub], 0, sub, (sub + 1) & 3)) is not None
    assert ident == [0, 0x3501, 0x20000, SERIAL] and slave.state == lss.CONFIGURATION


# --- shutdown: the final STOP reaches the controller (issue 19 point 1) ----------------------------------------

@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_the_final_stop_with_shutdown_is_sent_and_repeated_while_the_heartbeat_goes_on(url, sig):
    """`thermal-gateway run` in a child process; after the signal the controller keeps getting TPDO1 = STOP +
    SHUTDOWN and heartbeats for the shutdown grace, then a last STOPPED heartbeat."""
    import signal

    from gateway.fieldbus import pdo
    network = canopen.Network(can.Bus(interface="remote", channel=url))
    network.NOTIFIER_CYCLE = 0.1
    recorder = Recorder()
    network.listeners.append(recorder)
    network.connect()
    node = network.add_node(NODE_ID, str(eds_path()))
    proc = subprocess.Popen(
        [sys.executable, "-m", "gateway", "run", "--seconds", "60",
         "--set", "canopen.enabled=true", "--set", "canopen.interface=remote", "--set", f"canopen.channel={url}",
         "--set", f"canopen.node_id={NODE_ID}", "--set", "canopen.store_parameters=false",
         "--set", "modbus.enabled=false", "--set", "web.enabled=false", "--set", "logging.event_log="],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x7F, timeout=30)
        since = time.time()
        node.nmt.state = "OPERATIONAL"
        recorder.wait(0x180 + NODE_ID, since=since, timeout=10)
        time.sleep(0.5)
        signalled = time.time()
        proc.send_signal(getattr(signal, sig))
        assert proc.wait(20) == 0, proc.stderr.read()
        layout = pdo.read_map(canopen.import_od(str(eds_path()), NODE_ID), "TPDO1", 0x1800, 0x1A00)
        tpdos = [m for m in recorder.of(0x180 + NODE_ID, signalled) if pdo.check_ok(layout, m.data, NODE_ID)]
        final = [m for m in tpdos if int.from_bytes(m.data[3:5], "little") & Fault.SHUTDOWN]
        assert final, "no TPDO1 with the SHUTDOWN fault bit"
        assert all(m.data[0] == 0 for m in final)  # STOP
        assert tpdos[-1] is final[-1]  # nothing after it but STOP + SHUTDOWN
        last_beat = recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x04, since=signalled)
        grace = last_beat.timestamp - final[0].timestamp
        beats = [m for m in recorder.of(0x700 + NODE_ID, final[0].timestamp) if m.data[0] == 0x05
                 and m.timestamp < last_beat.timestamp]
        assert grace >= 0.2, f"the node left {grace * 1000:.0f} ms after the final STOP"
        assert len(beats) >= 2 and len(final) >= 2  # heartbeat and the STOP TPDO (event timer) went on
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        network.disconnect()


# --- teach-in end to end: the gateway in a child process, the controller starts it over SDO -----------------------

def test_a_teach_in_started_from_the_canopen_command_object_runs_and_changes_the_identity(url, tmp_path):
    import yaml

    from gateway.events import read_events
    from gateway.telegram import Flag
    scenario = tmp_path / "empty.yaml"
    scenario.write_text(yaml.safe_dump({"name": "empty", "duration_s": 600, "ffc_interval_s": 0, "people": []}))
    events = tmp_path / "events.jsonl"
    network = canopen.Network(can.Bus(interface="remote", channel=url))
    network.NOTIFIER_CYCLE = 0.1
    recorder = Recorder()
    network.listeners.append(recorder)
    network.connect()
    node = network.add_node(NODE_ID, str(eds_path()))
    proc = subprocess.Popen(
        [sys.executable, "-m", "gateway", "run", "--seconds", "60", "--set", "source.kind=synthetic",
         "--set", f"source.synthetic.scenario={scenario}", "--set", "detector.kind=presence",
         "--set", "detector.presence.teach_duration_s=5", "--set", f"data_dir={tmp_path}",
         "--set", "canopen.enabled=true", "--set", "canopen.interface=remote", "--set", f"canopen.channel={url}",
         "--set", f"canopen.node_id={NODE_ID}", "--set", "modbus.enabled=false", "--set", "web.enabled=false",
         "--set", f"logging.event_log={events}"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x7F, timeout=30)
        identity = node.sdo[0x2009].raw
        assert node.sdo[0x200A].raw == 0  # no taught model yet
        deadline = time.monotonic() + 20
        while True:  # refused (0x08000022) while the detector warms up
            try:
                node.sdo[0x2013].raw = 1
                break
            except SdoAbortedError as err:
                assert err.code == 0x08000022 and time.monotonic() < deadline
                time.sleep(0.5)
        node.nmt.state = "OPERATIONAL"
        since = time.time()
        teaching = recorder.wait(0x280 + NODE_ID, lambda m: m.data[3] & Flag.TEACHING, since=since, timeout=10)
        assert recorder.wait(0x180 + NODE_ID, since=teaching.timestamp).data[0] == 0  # STOP while teaching
        deadline = time.monotonic() + 20
        while node.sdo[0x200A].raw == 0:
            assert time.monotonic() < deadline, "no taught model after the teach-in"
            time.sleep(0.5)
        assert node.sdo[0x2009].raw != identity  # registers 8-9 / 0x2009: a re-teach is visible to the PLC
        proc.terminate()
        assert proc.wait(20) == 0, proc.stderr.read()
        taught = [e for e in read_events(events) if e["kind"] == "teach_in"]
        assert taught and taught[-1]["source"] == "canopen sdo"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        network.disconnect()


# --- the active zone set, one source for Modbus and CANopen (the whole gateway in a child process) ---------------

def test_the_active_zone_set_reads_the_same_over_modbus_and_canopen_whoever_selected_it(url, tmp_path):
    import yaml
    from pymodbus.client import ModbusTcpClient

    from tests.conftest import free_port
    scenario = tmp_path / "empty.yaml"
    scenario.write_text(yaml.safe_dump({"name": "empty", "duration_s": 600, "ffc_interval_s": 0, "people": []}))
    port = free_port()
    network = canopen.Network(can.Bus(interface="remote", channel=url))
    network.NOTIFIER_CYCLE = 0.1
    recorder = Recorder()
    network.listeners.append(recorder)
    network.connect()
    node = network.add_node(NODE_ID, str(eds_path()))
    proc = subprocess.Popen(
        [sys.executable, "-m", "gateway", "run", "--seconds", "60", "--set", "source.kind=synthetic",
         "--set", f"source.synthetic.scenario={scenario}", "--set", f"data_dir={tmp_path}",
         "--set", "zones=[{name: robot, role: protective, rect: [95, 35, 145, 95]}]",
         "--set", "zone_sets=[{name: loading, zones: [{name: table, role: protective, rect: [0, 0, 60, 60]}]}]",
         "--set", "safety.switch_time_s=0.2", "--set", "safety.fault_clear_s=0.2",
         "--set", "canopen.enabled=true", "--set", "canopen.interface=remote", "--set", f"canopen.channel={url}",
         "--set", f"canopen.node_id={NODE_ID}", "--set", f"modbus.port={port}", "--set", "web.enabled=false",
         "--set", "logging.event_log="],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    client = ModbusTcpClient("127.0.0.1", port=port, timeout=2)

    def settle(expected: int) -> tuple[int, int]:
        deadline = time.monotonic() + 10
        while True:
            modbus, can_set = client.read_holding_registers(1, count=1, device_id=1).registers[0], node.sdo[0x2011].raw
            if modbus == can_set == expected or time.monotonic() > deadline:
                return modbus, can_set
            time.sleep(0.1)

    try:
        recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x7F, timeout=30)
        for _ in range(100):
            if client.connect():
                break
            time.sleep(0.1)
        assert settle(0) == (0, 0)
        node.sdo[0x2011].raw = 1  # selected over CANopen
        assert settle(1) == (1, 1)
        client.write_register(1, 0, device_id=1)  # selected over Modbus
        assert settle(0) == (0, 0)
        client.write_register(1, 1, device_id=1)
        assert settle(1) == (1, 1)
        since = time.time()
        node.nmt.state = "RESET"
        recorder.wait(0x700 + NODE_ID, lambda m: m.data[0] == 0x7F, since=since)
        assert settle(1) == (1, 1)  # a CANopen reset does not change what the safety logic uses
        with pytest.raises(SdoAbortedError) as err:
            node.sdo[0x2011].raw = 5
        assert err.value.code == 0x06090030
        deadline = time.monotonic() + 10
        while not node.sdo[0x2002].raw & Fault.CONFIG_ERROR:  # forwarded: CONFIG_ERROR (STOP), old set kept
            assert time.monotonic() < deadline, "no CONFIG_ERROR after selecting a zone set that does not exist"
            time.sleep(0.1)
        assert node.sdo[0x2000].raw == 0 and settle(1) == (1, 1)
    finally:
        client.close()
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
        network.disconnect()
