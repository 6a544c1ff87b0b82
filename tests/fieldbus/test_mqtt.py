"""MQTT fleet reporting against a real Eclipse Mosquitto (TLS, password file, persistence): retained state,
birth/last will on SIGKILL, 1,000 events across a broker restart complete and in order, the disk outbox."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import ssl
import subprocess
import sys
import threading
import time
from pathlib import Path

import paho.mqtt.client as paho
import pytest

from gateway.events import EventLog
from gateway.fieldbus.mqtt import MqttPublisher, topics
from gateway.fieldbus.mqtt_outbox import Outbox
from gateway.profile import Profile, ProfileError
from gateway.telegram import SafetyState, Telegram
from tests.conftest import ROOT, free_port
from tests.mosquitto import PASSWORD, USER, Broker


@pytest.fixture
def broker(tmp_path: Path):
    b = Broker(tmp_path / "broker")
    b.start()
    yield b
    b.stop()


class Sub:
    """A paho subscriber that records (topic, payload, retain) messages."""

    def __init__(self, broker: Broker, topic: str, *, client_id: str = "", persistent: bool = False,
                 tls: bool = True) -> None:
        self.messages: list[tuple[str, bytes, bool]] = []
        self.lock = threading.Lock()
        self.client = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id=client_id or f"sub-{os.getpid()}",
                                  clean_session=not persistent)
        self.client.username_pw_set(USER, PASSWORD)
        if tls:
            self.client.tls_set(ca_certs=str(broker.certs["ca"]), tls_version=ssl.PROTOCOL_TLS_CLIENT)
        self.client.reconnect_delay_set(0.1, 0.5)
        self.topic = topic
        self.client.on_connect = lambda c, u, f, rc, p: c.subscribe(self.topic, qos=1)
        self.client.on_message = self._on_message
        self.client.connect("127.0.0.1", broker.tls_port if tls else broker.port, keepalive=5)
        self.client.loop_start()

    def _on_message(self, client, userdata, msg) -> None:
        with self.lock:
            self.messages.append((msg.topic, msg.payload, bool(msg.retain)))

    def wait(self, predicate, timeout: float = 10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                found = [m for m in self.messages if predicate(m)]
            if found:
                return found
            time.sleep(0.02)
        with self.lock:
            raise AssertionError(f"no matching message in {self.messages[-10:]}")

    def close(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()


def _profile(broker: Broker, tmp_path: Path, *, tls: bool = True, **mqtt) -> Profile:
    cfg = {"enabled": True, "host": "127.0.0.1", "port": broker.tls_port if tls else broker.port,
           "gateway_id": "gw-test", "username": USER, "outbox_dir": str(tmp_path / "outbox"),
           "state_interval_s": 0.5, "metrics_interval_s": 1.0, **mqtt}
    if tls:
        cfg["tls"] = {"enabled": True, "cafile": str(broker.certs["ca"])}
    (tmp_path / "mqtt.pw").write_text(PASSWORD + "\n")
    cfg["password_file"] = str(tmp_path / "mqtt.pw")
    return Profile(name="mqtt-test", data_dir=str(tmp_path), mqtt=cfg)


def test_retained_state_over_tls_with_password(broker: Broker, tmp_path: Path) -> None:
    profile = _profile(broker, tmp_path)
    pub = MqttPublisher(profile, None, EventLog(None))
    asyncio.run(pub.start())
    try:
        t = Telegram(state=SafetyState.RUN, zone_clear_bits=1, counter=42, profile_crc=0xDEADBEEF, fault_bits=0)
        pub.publish(t)
        deadline = time.monotonic() + 10
        while pub.stats().state_messages == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        # a subscriber that comes later gets the retained messages
        top = topics("thermal-gateway", "gw-test")
        sub = Sub(broker, "thermal-gateway/#")
        try:
            state = sub.wait(lambda m: m[0] == top["state"].format(cell="cell1") and m[2])
            body = json.loads(state[-1][1])
            assert body["state"] == "RUN" and body["faults"] == [] and body["counter"] == 42
            assert body["profile_crc"] == "0xdeadbeef" and body["gateway"] == "gw-test" and body["cell"] == "cell1"
            assert sub.wait(lambda m: m[0] == top["status"] and m[1] == b"online" and m[2])
            assert sub.wait(lambda m: m[0] == top["health"].format(camera="camera1") and m[2])
            assert json.loads(sub.wait(lambda m: m[0] == top["metrics"])[-1][1])["gateway"] == "gw-test"
            # a fault goes out at once, with its name
            pub.publish(Telegram(state=SafetyState.STOP, fault_bits=1, counter=43, profile_crc=0xDEADBEEF))
            body = json.loads(sub.wait(lambda m: m[0].endswith("/state") and b"no_frame" in m[1])[-1][1])
            assert body["state"] == "STOP" and body["faults"] == ["no_frame"]
        finally:
            sub.close()
    finally:
        asyncio.run(pub.stop())
    # a clean stop says offline itself (the will is only for a death)
    sub = Sub(broker, top["status"])
    try:
        assert sub.wait(lambda m: m[1] == b"offline")
    finally:
        sub.close()


def test_wrong_password_is_refused_and_retried(broker: Broker, tmp_path: Path) -> None:
    profile = _profile(broker, tmp_path, tls=False)
    (tmp_path / "mqtt.pw").write_text("wrong\n")
    pub = MqttPublisher(profile, None, EventLog(None))
    asyncio.run(pub.start())
    try:
        deadline = time.monotonic() + 5
        while pub.stats().connect_failures < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert pub.stats().connect_failures >= 2 and not pub.stats().connected
    finally:
        asyncio.run(pub.stop())


def test_missing_password_file_is_a_profile_error(tmp_path: Path) -> None:
    profile = Profile(mqtt={"enabled": True, "password_file": str(tmp_path / "absent")})
    with pytest.raises(ProfileError, match="mqtt.password_file"):
        MqttPublisher(profile, None, None)


def test_last_will_when_the_gateway_is_killed(broker: Broker, tmp_path: Path) -> None:
    (tmp_path / "mqtt.pw").write_text(PASSWORD)
    cmd = [sys.executable, "-m", "gateway", "run", "--profile", str(ROOT / "profiles" / "demo.yaml"),
           f"--set=modbus.port={free_port()}", "--set=web.enabled=false",
           f"--set=logging.event_log={tmp_path / 'events.jsonl'}", f"--set=data_dir={tmp_path}",
           "--set=mqtt.enabled=true", f"--set=mqtt.port={broker.tls_port}", "--set=mqtt.gateway_id=gw-kill",
           f"--set=mqtt.username={USER}", f"--set=mqtt.password_file={tmp_path / 'mqtt.pw'}",
           "--set=mqtt.tls.enabled=true", f"--set=mqtt.tls.cafile={broker.certs['ca']}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    top = topics("thermal-gateway", "gw-kill")
    sub = Sub(broker, "thermal-gateway/gw-kill/#")
    try:
        sub.wait(lambda m: m[0] == top["status"] and m[1] == b"online", timeout=30)
        sub.wait(lambda m: m[0].endswith("/cells/cell1/state"), timeout=10)
        events = sub.wait(lambda m: m[0] == top["events"] and b'"startup"' in m[1], timeout=10)
        assert json.loads(events[0][1])["seq"] >= 1
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(5)
        t0 = time.monotonic()
        sub.wait(lambda m: m[0] == top["status"] and m[1] == b"offline", timeout=5)
        assert time.monotonic() - t0 < 5
    finally:
        sub.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)


def test_1000_events_across_a_broker_restart_complete_and_in_order(broker: Broker, tmp_path: Path) -> None:
    events = EventLog(None)
    profile = _profile(broker, tmp_path, tls=False, reconnect_max_s=1.0)
    pub = MqttPublisher(profile, None, events)
    sub = Sub(broker, "thermal-gateway/gw-test/events", client_id="fleet-sub", persistent=True, tls=False)
    asyncio.run(pub.start())
    try:
        deadline = time.monotonic() + 10
        while not pub.stats().connected and time.monotonic() < deadline:
            time.sleep(0.02)
        for i in range(500):
            events.emit("command", via="test", i=i)
        deadline = time.monotonic() + 10
        while pub.stats().events_pending and time.monotonic() < deadline:
            time.sleep(0.02)
        broker.stop()
        for i in range(500, 1000):  # the broker is down: these wait in the outbox on disk
            events.emit("command", via="test", i=i)
        time.sleep(0.3)
        assert not pub.stats().connected and pub.stats().events_pending >= 500
        assert (tmp_path / "outbox" / "outbox.jsonl").stat().st_size > 0
        broker.start()
        deadline = time.monotonic() + 30
        seen: list[int] = []
        while time.monotonic() < deadline:
            with sub.lock:
                seen = [json.loads(m[1])["i"] for m in sub.messages]
            if len(set(seen)) >= 1000:
                break
            time.sleep(0.05)
        first: list[int] = []
        for i in seen:  # at least once: a duplicate after a reconnect is dropped by its seq
            if i not in first[-WINDOW_CHECK:] and (not first or i > first[-1]):
                first.append(i)
        assert first == list(range(1000)), f"{len(set(seen))} distinct, first gap near {_gap(first)}"
        assert pub.stats().events_dropped == 0
    finally:
        sub.close()
        asyncio.run(pub.stop())


WINDOW_CHECK = 200


def _gap(values: list[int]) -> int:
    for i, v in enumerate(values):
        if v != i:
            return i
    return len(values)


def test_outbox_bounded_persistent_and_ordered(tmp_path: Path) -> None:
    box = Outbox(tmp_path, max_events=10)
    for i in range(15):
        box.append(lambda seq, i=i: json.dumps({"seq": seq, "i": i}).encode())
    assert box.dropped == 5 and len(box) == 10
    box.ack(box.pending(0, 3)[-1][0])
    box.close()
    again = Outbox(tmp_path, max_events=10)  # a restart keeps what was not delivered, in order
    assert [json.loads(p)["i"] for _, p in again.pending(0, 100)] == list(range(8, 15))
    assert again.dropped == 5 and again.next_seq == 16
    with (tmp_path / "outbox.jsonl").open("ab") as f:  # a line torn by a crash is skipped, counted
        f.write(b'{"seq": 99, "payl')
    third = Outbox(tmp_path, max_events=10)
    assert third.corrupt_lines == 1 and len(third) == 7


class _NoView:
    def snapshot(self):
        raise AssertionError("the MQTT publisher reads nothing of the gateway but telegrams and camera health")

    def camera_health(self):
        return ()


def test_publisher_protocol_and_an_idle_worker_that_does_not_poll(broker: Broker, tmp_path: Path) -> None:
    """from_context and typed stats (field names = the former stats keys); connected over TLS with nothing to
    send, the worker thread sleeps in select(): about one wake-up a second (paho's keep-alive), not a
    network loop every 20 ms; telegrams whose state did not change wake it not at all."""
    from dataclasses import fields

    from gateway.fieldbus.mqtt import MqttStats
    from gateway.publisher import PublisherContext
    from gateway.view import GatewayCommands, PublisherStats

    profile = _profile(broker, tmp_path, state_interval_s=60.0, metrics_interval_s=60.0)
    pub = MqttPublisher.from_context(PublisherContext(profile, GatewayCommands(), EventLog(None), _NoView()))
    assert isinstance(pub, MqttPublisher) and pub.linger_s() == 0.0
    assert {f.name for f in fields(MqttStats)} == {
        "telegrams", "state_messages", "events_sent", "events_acked", "connects", "disconnects",
        "connect_failures", "connected", "events_pending", "events_dropped", "outbox_disk_errors"}
    asyncio.run(pub.start())
    try:
        pub.publish(Telegram(state=SafetyState.RUN, counter=1))
        deadline = time.monotonic() + 10
        while pub.stats().state_messages == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        stats = pub.stats()
        assert isinstance(stats, PublisherStats) and stats.connected and stats.state_messages == 1
        worker = next(t for t in threading.enumerate() if t.name == "mqtt")

        def wakeups() -> int:
            status = Path(f"/proc/self/task/{worker.native_id}/status").read_text()
            return int(status.split("\nvoluntary_ctxt_switches:")[1].split()[0])

        time.sleep(0.5)
        before = wakeups()
        for counter in range(2, 202):  # the counter changes, the state does not: no wake-up, no message
            pub.publish(Telegram(state=SafetyState.RUN, counter=counter))
            time.sleep(0.01)
        assert wakeups() - before <= 8  # polling every 20 ms would be ~100 in these 2 s
        assert pub.stats().state_messages == 1 and pub.stats().telegrams == 201
    finally:
        asyncio.run(pub.stop())


def test_two_cells_and_two_cameras_each_their_own_topic(broker: Broker, tmp_path: Path) -> None:
    """Every cell's telegrams go to its own retained state topic (routed by Telegram.cell), every camera's
    stream health (GatewayView.camera_health(), sampled on the frame loop) to its own health topic and into
    the metrics summary; an event of cell 1 names that cell."""
    from dataclasses import replace

    from gateway.faults import Fault
    from tests.fieldbus.plant_view import TwoCellView, two_cells_profile

    (tmp_path / "mqtt.pw").write_text(PASSWORD)
    profile = two_cells_profile(data_dir=str(tmp_path), mqtt={
        "enabled": True, "port": broker.port, "gateway_id": "gw-two", "username": USER,
        "password_file": str(tmp_path / "mqtt.pw"), "metrics_interval_s": 1.0})
    view, events = TwoCellView(), EventLog(None)
    pub = MqttPublisher(profile, None, events, view)
    sub = Sub(broker, "thermal-gateway/gw-two/#", tls=False)

    def last(topic: str) -> dict:
        return json.loads(sub.wait(lambda m: m[0] == f"thermal-gateway/gw-two/{topic}")[-1][1])

    async def run() -> None:
        await pub.start()
        try:
            pub.publish(Telegram(cell=0, state=SafetyState.RUN, zone_clear_bits=0b11, counter=5, profile_crc=7))
            pub.publish(Telegram(cell=1, state=SafetyState.STOP, fault_bits=int(Fault.CAMERA_LOST), counter=9,
                                 profile_crc=7))
            events.emit("reset_refused", cell=1, reason="fault active: camera_lost")
            for _ in range(200):
                if pub.stats().state_messages >= 2 and pub.stats().events_acked >= 1:
                    break
                await asyncio.sleep(0.05)
            view.health[1] = replace(view.health[1], fault_bits=int(Fault.CAMERA_LOST))  # south unplugged
            for _ in range(100):  # the frame-loop timer samples it within a second
                with sub.lock:
                    if any(m[0].endswith("/cameras/south/health") and b"camera_lost" in m[1] for m in sub.messages):
                        break
                await asyncio.sleep(0.05)
        finally:
            await pub.stop()

    try:
        asyncio.run(run())
        press, weld = last("cells/press/state"), last("cells/weld/state")
        assert (press["cell"], press["state"], press["faults"], press["counter"]) == ("press", "RUN", [], 5)
        assert [z["name"] for z in press["zones"]] == ["robot", "aisle"] and press["profile_crc"] == "0x00000007"
        assert (weld["cell"], weld["state"], weld["faults"], weld["counter"]) == ("weld", "STOP", ["camera_lost"], 9)
        assert [z["name"] for z in weld["zones"]] == ["robot"]
        north, south = last("cameras/north/health"), last("cameras/south/health")
        assert north["health"] == "ok" and north["fps"] == 8.7 and north["serial"] == "P1"
        assert north["cells"] == ["press", "weld"] and south["cells"] == ["weld"]
        assert south["health"] == "fault" and south["faults"] == ["camera_lost"]
        metrics = last("metrics")
        assert metrics["cells"] == ["press", "weld"] and [c["camera"] for c in metrics["cameras"]] == ["north", "south"]
        event = last("events")
        assert event["kind"] == "reset_refused" and event["cell"] == "weld" and event["severity"] == 500
        assert not any("/cells/cell1/" in m[0] for m in sub.messages)  # no topic of a one-cell gateway
        assert view.calls >= 2  # sampled by the timer, not per telegram
    finally:
        sub.close()


def test_a_one_camera_profile_keeps_its_cell1_and_camera1_names(tmp_path: Path) -> None:
    from gateway.fieldbus import plant
    from gateway.profile import load_profile

    for name in ("demo.yaml", "purethermal.yaml"):
        lay = plant.layout(load_profile(ROOT / "profiles" / name))
        assert [c.name for c in lay.cells] == ["cell1"] and [c.name for c in lay.cameras] == ["camera1"]
    lay = plant.layout(load_profile(ROOT / "profiles" / "paper-quadrants.yaml"))
    assert lay.cells[0].zone_names[0][:4] == ("q0", "q1", "q2", "q3")  # a preset's zones, in bit order


def test_a_real_gateway_of_two_cameras_and_two_cells(broker: Broker, tmp_path: Path) -> None:
    """`thermal-gateway run` with profiles/demo-two-cameras.yaml: a retained state per cell, a health topic
    per camera (from the runtime's camera_health()), events naming their cell."""
    (tmp_path / "mqtt.pw").write_text(PASSWORD)
    cmd = [sys.executable, "-m", "gateway", "run", "--profile", str(ROOT / "profiles" / "demo-two-cameras.yaml"),
           f"--set=modbus.port={free_port()}", "--set=web.enabled=false", "--set=canopen.enabled=false",
           f"--set=logging.event_log={tmp_path / 'events.jsonl'}", f"--set=data_dir={tmp_path}",
           "--set=mqtt.enabled=true", f"--set=mqtt.port={broker.port}", "--set=mqtt.gateway_id=gw-two",
           f"--set=mqtt.username={USER}", f"--set=mqtt.password_file={tmp_path / 'mqtt.pw'}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    sub = Sub(broker, "thermal-gateway/gw-two/#", tls=False)
    try:
        for cell in ("robot-cell", "loading"):
            body = json.loads(sub.wait(lambda m, c=cell: m[0].endswith(f"/cells/{c}/state"), timeout=30)[-1][1])
            assert body["cell"] == cell and body["state"] in ("STOP", "SLOW", "RUN")
        left = json.loads(sub.wait(lambda m: m[0].endswith("/cameras/left/health"), timeout=10)[-1][1])
        assert left["cells"] == ["robot-cell", "loading"] and left["health"] in ("ok", "ffc", "fault")
        sub.wait(lambda m: m[0].endswith("/cameras/right/health"), timeout=10)
        events = [json.loads(m[1]) for m in sub.wait(lambda m: m[0].endswith("/events"), timeout=10)]
        assert {e["cell"] for e in events} <= {"robot-cell", "loading"}
        assert not any(m[0].endswith("/cells/cell1/state") for m in sub.messages)
    finally:
        sub.close()
        proc.terminate()
        proc.wait(15)
