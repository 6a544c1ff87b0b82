"""End to end: synthetic camera → presence detector → zones → safety → Modbus TCP and CANopen, over real sockets.

In-process tests run the whole `Gateway` on one asyncio loop with the pymodbus client polling it over TCP on
127.0.0.1 and a python-can `virtual` bus carrying CANopen; a recorder added as one more publisher notes
which frame stood behind each telegram. The process test starts `thermal-gateway run` as a real process on a
python-can-remote bus, kills it, and watches the counter and the heartbeat stop.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import can
import canopen
import pytest
import yaml
from pymodbus.client import ModbusTcpClient
from pymodbus.exceptions import ModbusException

from gateway.events import read_events
from gateway.faults import Fault
from gateway.fieldbus import pdo
from gateway.fieldbus.canopen import eds_path
from gateway.profile import load_profile
from gateway.runtime import Gateway
from gateway.telegram import SafetyState, decode
from tests.conftest import ROOT, Observer, can_remote_server, free_port, modbus_client, require_tool

NODE_ID = 0x20


def write_scenario(tmp_path: Path, people: list, events: list | None = None, duration_s: float = 30) -> Path:
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump({"name": "e2e", "duration_s": duration_s, "ffc_interval_s": 0,
                                    "people": people, "events": events or []}))
    return path


def gateway_profile(tmp_path: Path, scenario: Path, *, speed: float = 2.0, canopen_channel: str | None = None,
                    extra: list[str] = ()):
    sets = [
        "source.kind=synthetic", f"source.synthetic.scenario={scenario}", f"source.synthetic.speed={speed}",
        "source.synthetic.loop=false",
        f"modbus.port={free_port()}", "web.enabled=false",
        f"logging.event_log={tmp_path / 'events.jsonl'}",
        "safety.restart=auto", "safety.clear_time_s=0.5", "safety.frame_timeout_s=0.5",
        "zones=[{name: robot, role: protective, rect: [95, 35, 145, 95]}]", "zone_sets=[]", "fences=[]",
    ]
    if canopen_channel:
        sets += ["canopen.enabled=true", "canopen.interface=virtual", f"canopen.channel={canopen_channel}",
                 f"canopen.node_id={NODE_ID}"]
    return load_profile(None, overrides=[*sets, *extra])


@dataclass
class Seen:
    counter: int
    state: int
    fault_bits: int
    occupied: bool
    truth_in_zone: bool
    published_at: float
    frame_t: float | None


class Recorder(Observer):
    """One more publisher: notes, per telegram, what the pipeline saw in the frame behind it."""

    name = "recorder"

    def __init__(self, gw: Gateway) -> None:
        self.gw = gw
        self.seen: list[Seen] = []

    def publish(self, telegram) -> None:
        p = self.gw.pipeline
        frame, occ = p.last_frame, p.last_occupancy
        occupied = bool(occ and any(z.occupied for z in occ.zones(p.active_set)))
        truth = frame.truth if frame is not None else None
        in_zone = bool(truth and any("robot" in person.zones for person in truth.people))
        self.seen.append(Seen(telegram.counter, int(telegram.state), telegram.fault_bits, occupied, in_zone,
                              time.monotonic(), frame.t if frame is not None else None))


async def poll_modbus(port: int, blocks: dict[int, tuple[list[int], float]], stop: asyncio.Event) -> None:
    client = await modbus_client(port, attempts=100, timeout=2)
    try:
        while not stop.is_set():
            try:
                rr = await client.read_input_registers(0, count=28, device_id=1)
            except ModbusException:  # the gateway has stopped: polling is over
                break
            if not rr.isError():
                blocks.setdefault(rr.registers[3], (list(rr.registers), time.monotonic()))
            await asyncio.sleep(0.003)
    finally:
        client.close()


async def run_recorded(profile, blocks: dict[int, tuple[list[int], float]], on_started=None) -> Recorder:
    """Run the whole gateway to the end of its scenario, recording every telegram and polling Modbus."""
    gw = Gateway(profile)
    recorder = Recorder(gw)
    gw.publishers.append(recorder)
    stop = asyncio.Event()
    run = asyncio.create_task(gw.run())
    if on_started is not None:
        await asyncio.sleep(0.3)
        on_started()
    poller = asyncio.create_task(poll_modbus(profile.modbus.port, blocks, stop))
    await run
    stop.set()
    # a request in flight when the server closed would wait for the client's reconnect and timeout: the
    # telegrams the tests look at were read long before
    poller.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await poller
    return recorder


def test_person_entering_the_protective_zone_is_stop_on_that_frame_over_modbus_and_canopen(tmp_path: Path) -> None:
    scenario = write_scenario(tmp_path, duration_s=16, people=[{"name": "walker", "path": [
        {"t": 5, "x": -25, "y": 65}, {"t": 9, "x": 120, "y": 65}, {"t": 11, "x": 120, "y": 65},
        {"t": 14, "x": -30, "y": 65}]}])
    channel = f"e2e-{uuid.uuid4().hex[:8]}"
    profile = gateway_profile(tmp_path, scenario, canopen_channel=channel)
    blocks: dict[int, tuple[list[int], float]] = {}
    tpdo1: dict[int, bytes] = {}
    layout = pdo.read_map(canopen.import_od(str(eds_path()), NODE_ID), "TPDO1", 0x1800, 0x1A00)
    master = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)

    def on_can(msg: can.Message) -> None:
        if msg.arbitration_id == 0x180 + NODE_ID:
            fields = pdo.unpack(layout, msg.data)
            tpdo1.setdefault(fields[(0x2003, 0)], bytes(msg.data))

    notifier = can.Notifier(master, [on_can])

    def nmt_start() -> None:
        master.send(can.Message(arbitration_id=0, data=[0x01, NODE_ID], is_extended_id=False))

    try:
        recorder = asyncio.run(run_recorded(profile, blocks, on_started=nmt_start))
    finally:
        notifier.stop()
        master.shutdown()

    seen = recorder.seen
    states = [s.state for s in seen]
    assert SafetyState.RUN in states, "the cell never became clear enough to run"
    first = next(i for i, s in enumerate(seen) if s.occupied and i > states.index(SafetyState.RUN))
    trip = seen[first]
    assert seen[first - 1].state == SafetyState.RUN and not seen[first - 1].occupied
    assert trip.state == SafetyState.STOP  # entry trips on the frame that shows it
    # the detector saw the person enter when the ground truth says so: the truth counts the first body pixel
    # inside the zone, occupancy needs min_blob_px (0.2 % of the frame, 38 px); walking at ~36 px/s that is
    # up to two frames (this is where the zone margin of docs/safety.md comes from)
    truth_first = next(i for i, s in enumerate(seen) if s.truth_in_zone)
    assert 0 <= first - truth_first <= 2
    # that very telegram, as a PLC read it over Modbus and a controller received it as TPDO1
    regs, _ = blocks[trip.counter]
    t = decode(regs)
    assert t.state == SafetyState.STOP and t.zone_clear_bits & 1 == 0 and t.counter == trip.counter
    fields = pdo.unpack(layout, tpdo1[trip.counter])
    assert fields[(0x2000, 0)] == SafetyState.STOP and fields[(0x2001, 0)] & 1 == 0
    assert pdo.check_ok(layout, tpdo1[trip.counter], NODE_ID)
    # and the run before it was RUN with the zone clear, on both
    before = decode(blocks[seen[first - 1].counter][0])
    assert before.state == SafetyState.RUN and before.zone_clear_bits & 1 == 1
    # after the person left and clear_time_s passed, RUN again
    assert seen[-2].state == SafetyState.RUN or any(s.state == SafetyState.RUN for s in seen[first:])
    assert seen[-1].state == SafetyState.STOP and seen[-1].fault_bits & Fault.SHUTDOWN  # final STOP


def test_camera_stall_is_stop_with_the_fault_bit_within_the_timeout_plus_one_frame(tmp_path: Path) -> None:
    # The one real-time proof of the stall path (capture thread, watchdog task, Modbus): the rule itself (STOP
    # exactly when frame_timeout_s has passed) is proven on the injected clock in tests/test_pipeline.py
    # (test_tick_is_quiet_while_frames_are_fresh_and_stops_when_they_stop). Short warm-up so the empty cell
    # runs by ~0.8 s of scenario time; the stall at 2 s lasts twice the timeout; 2 s left to run again.
    scenario = write_scenario(tmp_path, duration_s=5, people=[], events=[{"t": 2, "kind": "stall",
                                                                            "duration_s": 1.0}])
    profile = gateway_profile(tmp_path, scenario, speed=1.0, extra=["detector.presence.warmup_frames=4"])
    blocks: dict[int, tuple[list[int], float]] = {}

    recorder = asyncio.run(run_recorded(profile, blocks))
    seen = recorder.seen
    was_running = [i for i, s in enumerate(seen) if s.state == SafetyState.RUN]
    assert was_running, "the empty cell never ran"
    stall = next(i for i in range(was_running[0], len(seen)) if seen[i].fault_bits & Fault.NO_FRAME)
    last_frame_before = max(s.published_at for s in seen[:stall] if s.frame_t is not None)
    latency = seen[stall].published_at - last_frame_before
    period = 1 / profile.source.synthetic.fps
    assert seen[stall].state == SafetyState.STOP
    assert latency <= profile.safety.frame_timeout_s + period, f"stall noticed after {latency:.3f} s"
    regs, _ = blocks[seen[stall].counter]
    assert decode(regs).fault_bits & Fault.NO_FRAME and decode(regs).state == SafetyState.STOP
    # the stream came back: the fault cleared and the cell ran again
    assert any(s.state == SafetyState.RUN for s in seen[stall:])


def _wait_port(port: int, proc: subprocess.Popen, timeout: float = 30) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"process exited with {proc.returncode}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return
        except OSError:
            time.sleep(0.05)
    raise AssertionError(f"nothing listened on {port}")


@pytest.fixture
def remote_bus_url():
    with can_remote_server("e2e") as url:
        yield url


def test_killed_process_stops_the_counter_and_the_heartbeat(tmp_path: Path, remote_bus_url: str) -> None:
    modbus_port = free_port()
    cmd = [sys.executable, "-m", "gateway", "run", "--profile", str(Path(__file__).parent.parent / "profiles" / "demo.yaml"),
           f"--set=modbus.port={modbus_port}", "--set=web.enabled=false",
           f"--set=logging.event_log={tmp_path / 'events.jsonl'}",
           "--set=canopen.enabled=true", "--set=canopen.interface=remote",
           f"--set=canopen.channel={remote_bus_url}", f"--set=canopen.node_id={NODE_ID}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    bus = can.Bus(interface="remote", channel=remote_bus_url, receive_own_messages=False)
    try:
        _wait_port(modbus_port, proc)
        client = ModbusTcpClient("127.0.0.1", port=modbus_port, timeout=1)
        assert client.connect()

        def counter() -> int:
            return client.read_input_registers(3, count=1, device_id=1).registers[0]

        def heartbeats(seconds: float) -> int:
            n, end = 0, time.monotonic() + seconds
            while time.monotonic() < end:
                msg = bus.recv(timeout=0.05)
                if msg is not None and msg.arbitration_id == 0x700 + NODE_ID:
                    n += 1
            return n

        c0 = counter()
        assert heartbeats(1.0) >= 5  # 100 ms heartbeat while alive
        assert counter() > c0  # the counter advances with the frames
        os.killpg(proc.pid, signal.SIGKILL)  # no clean shutdown: what a PLC sees after a crash
        proc.wait(timeout=10)
        time.sleep(0.3)
        while bus.recv(timeout=0.01) is not None:  # drain what was in flight
            pass
        assert heartbeats(1.0) == 0
        client.close()
        dead = ModbusTcpClient("127.0.0.1", port=modbus_port, timeout=0.5)
        assert not dead.connect() or dead.read_input_registers(3, count=1, device_id=1).isError()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        bus.shutdown()


def test_sigterm_publishes_a_final_stop_and_exits_0(tmp_path: Path) -> None:
    modbus_port = free_port()
    events = tmp_path / "events.jsonl"
    cmd = [sys.executable, "-m", "gateway", "run", "--profile", str(Path(__file__).parent.parent / "profiles" / "demo.yaml"),
           f"--set=modbus.port={modbus_port}", "--set=web.enabled=false", f"--set=logging.event_log={events}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    _wait_port(modbus_port, proc)
    client = ModbusTcpClient("127.0.0.1", port=modbus_port, timeout=1)
    assert client.connect()
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=20)
    client.close()
    assert proc.returncode == 0, out
    assert "publishing STOP" in out
    kinds = [e["kind"] for e in read_events(events)]
    assert "shutdown" in kinds, "the event log was not flushed on SIGTERM"


def test_a_canopen_threshold_write_changes_the_profile_crc_and_the_modbus_read_back(tmp_path: Path) -> None:
    """One profile change, seen everywhere: SDO 0x2040 sub 1 (clear_time_s) → pipeline, CRC, Modbus."""

    scenario = write_scenario(tmp_path, duration_s=20, people=[])
    channel = f"e2e-{uuid.uuid4().hex[:8]}"
    profile = gateway_profile(tmp_path, scenario, speed=1.0, canopen_channel=channel)
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel)
    node = network.add_node(NODE_ID, str(eds_path()))

    async def main() -> tuple[list[int], list[int], list[int], list[int], Gateway]:
        gw = Gateway(profile, max_seconds=8)
        run = asyncio.create_task(gw.run())
        client = await modbus_client(profile.modbus.port, attempts=100, timeout=2)
        await asyncio.sleep(1.0)
        before = (await client.read_input_registers(0, count=28, device_id=1)).registers
        hold_before = (await client.read_holding_registers(0, count=19, device_id=1)).registers
        await asyncio.to_thread(setattr, node.sdo[0x2040][1], "raw", 2500)  # clear_time_s = 2.5 s, in PRE-OP
        await asyncio.sleep(0.5)
        after = (await client.read_input_registers(0, count=28, device_id=1)).registers
        hold_after = (await client.read_holding_registers(0, count=19, device_id=1)).registers
        client.close()
        gw.request_stop()
        await run
        return before, after, hold_before, hold_after, gw

    try:
        before, after, hold_before, hold_after, gw = asyncio.run(main())
    finally:
        network.disconnect()
    assert gw.profile.safety.clear_time_s == 2.5 and gw.pipeline.profile.safety.clear_time_s == 2.5
    crc = lambda regs: (regs[8] << 16) | regs[9]  # noqa: E731
    assert crc(before) == profile.crc32()
    assert crc(after) == gw.profile.crc32() != profile.crc32()
    assert hold_before[9] == 500 and hold_after[9] == 2500  # clear_time_ms read-back


class BlockPoller(threading.Thread):
    """A PLC stand-in: pymodbus' sync client polling input registers 0-27 every `period_s` on one connection."""

    def __init__(self, port: int, period_s: float = 0.002) -> None:
        super().__init__(daemon=True)
        self.port, self.period_s = port, period_s
        self.blocks: list[list[int]] = []
        self.closed = threading.Event()
        self.connected = threading.Event()

    def run(self) -> None:
        client = ModbusTcpClient("127.0.0.1", port=self.port, timeout=1, retries=0)
        try:
            if not client.connect():
                return
            self.connected.set()
            while True:
                try:
                    rr = client.read_input_registers(0, count=28, device_id=1)
                except (ModbusException, OSError):
                    return  # the connection closed: polling is over
                if rr.isError():
                    return
                self.blocks.append(list(rr.registers))
                time.sleep(self.period_s)
        finally:
            client.close()
            self.closed.set()


def mbpoll_blocks(text: str) -> list[list[int]]:
    """The 28-register blocks in mbpoll's output (`[i]: value` lines, one group per poll)."""
    blocks, current = [], {}
    for m in re.finditer(r"\[(\d+)\]:\s+(\d+)", text):
        index, value = int(m.group(1)), int(m.group(2))
        if index == 0:
            current = {}
        current[index] = value
        if index == 27 and sorted(current) == list(range(28)):
            blocks.append([current[i] for i in range(28)])
    return blocks


def is_shutdown_stop(block: list[int]) -> bool:
    t = decode(block)  # raises on a bad CRC
    return t.state == SafetyState.STOP and bool(t.fault_bits & Fault.SHUTDOWN)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_every_poller_reads_the_shutdown_stop_before_its_connection_closes(tmp_path: Path, sig) -> None:
    """Issue 19.1 / 18: four pymodbus pollers at 2 ms and mbpoll at 20 ms; the gateway gets the signal; each of
    them must have read the STOP telegram with the SHUTDOWN bit (valid CRC) as the last thing before the close,
    in every one of three runs."""
    mbpoll = require_tool("mbpoll")
    for attempt in range(3):
        port = free_port()
        cmd = [sys.executable, "-m", "gateway", "run", "--profile", str(ROOT / "profiles" / "demo.yaml"),
               f"--set=modbus.port={port}", "--set=web.enabled=false",
               f"--set=logging.event_log={tmp_path / f'events{attempt}.jsonl'}"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        mb = None
        try:
            _wait_port(port, proc)
            pollers = [BlockPoller(port) for _ in range(4)]
            for p in pollers:
                p.start()
            line_buffered = ["stdbuf", "-oL"] if shutil.which("stdbuf") else []  # whole lines, even when killed
            mb = subprocess.Popen([*line_buffered, mbpoll, "-m", "tcp", "-a", "1", "-0", "-t", "3", "-r", "0",
                                   "-c", "28", "-l", "20", "-p", str(port), "127.0.0.1"],
                                  stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
            assert all(p.connected.wait(10) for p in pollers)
            time.sleep(1.0)  # running and polled
            proc.send_signal(sig)
            out, _ = proc.communicate(timeout=30)
            assert proc.returncode == 0, out
            for p in pollers:
                assert p.closed.wait(10)
            try:
                mb_out, _ = mb.communicate(timeout=3)  # mbpoll ends on the closed connection
            except subprocess.TimeoutExpired:
                mb.send_signal(signal.SIGINT)
                mb_out, _ = mb.communicate(timeout=5)
        finally:
            if proc.poll() is None:
                proc.kill()
            if mb is not None and mb.poll() is None:
                mb.kill()
        for i, p in enumerate(pollers):
            assert p.blocks, f"run {attempt}: poller {i} read nothing"
            assert is_shutdown_stop(p.blocks[-1]), (attempt, i, decode(p.blocks[-1], check_crc=False))
            first = next(k for k, b in enumerate(p.blocks) if is_shutdown_stop(b))
            assert all(is_shutdown_stop(b) for b in p.blocks[first:])  # nothing after the final STOP
            assert any(not is_shutdown_stop(b) for b in p.blocks[:first])  # it was polling while running
        blocks = mbpoll_blocks(mb_out)
        assert blocks and is_shutdown_stop(blocks[-1]), (attempt, mb_out[-1500:])
        assert "serving the final STOP telegram" in out


def test_demo_manual_profile_validates_and_shows_the_interlock_and_the_lifesign_watchdog(tmp_path: Path) -> None:
    """profiles/demo-manual.yaml: STOP with plc_lifesign_lost until the life-sign changes, then waiting for a
    reset, and a rising edge on coil 0 releases it (retried while the simulated person is in the zone)."""
    from gateway.faults import Fault as F

    done = subprocess.run([sys.executable, "-m", "gateway", "check", "-q", str(ROOT / "profiles" / "demo-manual.yaml")],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    profile = load_profile(ROOT / "profiles" / "demo-manual.yaml", overrides=[
        f"modbus.port={free_port()}", "web.enabled=false", f"logging.event_log={tmp_path / 'e.jsonl'}",
        "source.synthetic.speed=4"])
    assert profile.safety.restart == "manual" and profile.safety.plc_watchdog_s > 0

    async def scenario() -> None:
        gw = Gateway(profile, max_seconds=60)
        run = asyncio.create_task(gw.run())
        client = await modbus_client(profile.modbus.port, timeout=2)
        try:
            async def block():
                return decode((await client.read_input_registers(0, count=28, device_id=1)).registers)

            deadline = time.monotonic() + profile.safety.plc_watchdog_s + 5
            while not (await block()).fault_bits & F.PLC_LIFESIGN_LOST:
                assert time.monotonic() < deadline, "no plc_lifesign_lost without a life-sign"
                await asyncio.sleep(0.1)
            assert (await block()).state == SafetyState.STOP
            lifesign, released = 0, False
            deadline = time.monotonic() + 40
            while time.monotonic() < deadline and not released:
                lifesign += 1
                await client.write_register(0, lifesign, device_id=1)
                t = await block()
                if t.state != SafetyState.STOP:
                    released = True
                elif t.flags & 1 and not t.fault_bits:  # waiting for reset: the rising edge on coil 0
                    await client.write_coil(0, False, device_id=1)
                    await client.write_coil(0, True, device_id=1)
                await asyncio.sleep(0.3)
            assert released, "the reset never released the interlock"
            kinds = [e["kind"] for e in gw.events.recent]
            assert "reset_accepted" in kinds
        finally:
            client.close()
            gw.request_stop()
            await run

    asyncio.run(scenario())


def test_a_teach_in_started_by_coil_2_is_stop_with_the_teaching_flag_then_changes_the_crcs(tmp_path: Path) -> None:
    """Issue 13 over Modbus: coil 2's rising edge (the PLC confirms the cell is empty) starts the teach-in;
    STOP with flag bit 5 while it learns; afterwards input registers 28-29 carry the model's CRC-32 and
    registers 8-9 (the configuration identity) change, so a PLC comparing them sees the re-teach."""
    from gateway.telegram import Flag

    scenario = write_scenario(tmp_path, people=[], duration_s=600)
    profile = gateway_profile(tmp_path, scenario, speed=1.0, extra=[
        f"data_dir={tmp_path}", "detector.kind=presence", "detector.presence.teach=optional",
        "detector.presence.teach_duration_s=5"])

    async def scenario_run() -> None:
        gw = Gateway(profile, max_seconds=90)
        run = asyncio.create_task(gw.run())
        client = await modbus_client(profile.modbus.port, timeout=2)
        try:
            async def regs(address: int, count: int) -> list[int]:
                return (await client.read_input_registers(address, count=count, device_id=1)).registers

            async def until(predicate, timeout: float) -> list[int]:
                deadline = time.monotonic() + timeout
                while True:
                    block = await regs(0, 30)
                    if predicate(block):
                        return block
                    assert time.monotonic() < deadline, f"timed out: {block}"
                    await asyncio.sleep(0.05)

            before = await until(lambda b: b[0] == SafetyState.RUN, 30)
            assert before[28:30] == [0, 0]  # no taught model yet
            await client.write_coil(2, False, device_id=1)
            assert not (await client.write_coil(2, True, device_id=1)).isError()
            teaching = await until(lambda b: b[5] & Flag.TEACHING, 10)
            assert teaching[0] == SafetyState.STOP
            after = await until(lambda b: not b[5] & Flag.TEACHING, 30)
            crc = (after[28] << 16) | after[29]
            assert crc != 0 and crc == gw.pipeline.taught.crc32
            assert after[8:10] != before[8:10]  # registers 8-9: the configuration identity changed
            done = [e for e in gw.events.recent if e["kind"] == "teach_in"]
            assert done and done[-1]["source"].startswith("modbus 127.0.0.1:")
        finally:
            client.close()
            gw.request_stop()
            await run

    asyncio.run(scenario_run())
