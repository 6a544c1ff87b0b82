"""OPC UA server: an asyncua client in another process browses the model, subscribes, calls every method
(allowed and refused), connects with and without security; bad requests get their status codes and the
server stays up. The gateway runs as `thermal-gateway run` in a child process too."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from cryptography.x509.oid import ExtendedKeyUsageOID

from gateway.events import read_events
from gateway.fieldbus import opcua_model
from gateway.fieldbus.opcua import export_nodeset, hash_password, policies, verify_password
from gateway.profile import OpcuaConfig, ProfileError, load_profile
from tests.conftest import ROOT, free_port

CLIENT = Path(__file__).parents[1] / "opcua_client.py"
USER, PASSWORD = "line", "opcua-pass-1"
NODESET = ROOT / "gateway" / "data" / "thermal-gateway.NodeSet2.xml"


def _client(url: str, scenario: str, *args: str, timeout: float = 90) -> dict:
    done = subprocess.run([sys.executable, str(CLIENT), url, scenario, *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _wait_port(port: int, proc: subprocess.Popen, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stdout.read() if proc.stdout else "gateway exited"
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.1)
    raise AssertionError("the OPC UA port did not open")


@pytest.fixture(scope="module")
def gateway(tmp_path_factory):
    """A gateway (demo cell, motion detector: no teach-in) with OPC UA on, a user and a trusted client cert."""
    tmp = tmp_path_factory.mktemp("opcua")
    port = free_port()
    certs = tmp / "opcua"
    (certs / "trusted").mkdir(parents=True)
    client_key, client_cert = tmp / "client_key.pem", tmp / "client_cert.der"
    other_key, other_cert = tmp / "other_key.pem", tmp / "other_cert.der"
    for key, cert in ((client_key, client_cert), (other_key, other_cert)):
        asyncio.run(setup_self_signed_certificate(key, cert, "urn:thermal-gateway:test-client", "localhost",
                                                  [ExtendedKeyUsageOID.CLIENT_AUTH], {"commonName": "test client"}))
    shutil.copy(client_cert, certs / "trusted" / "client.der")
    profile = yaml.safe_load((ROOT / "profiles" / "demo.yaml").read_text())
    profile["detector"] = {"kind": "motion"}
    profile["modbus"]["port"] = free_port()
    profile["web"] = {"enabled": False}
    profile["data_dir"] = str(tmp)
    profile["logging"] = {"event_log": str(tmp / "events.jsonl")}
    profile["opcua"] = {"enabled": True, "port": port, "max_subscriptions": 5,
                        "users": [{"name": USER, "password_hash": hash_password(PASSWORD)}]}
    path = tmp / "profile.yaml"
    path.write_text(yaml.safe_dump(profile))
    proc = subprocess.Popen([sys.executable, "-m", "gateway", "run", "--profile", str(path)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        _wait_port(port, proc)
        yield {"url": f"opc.tcp://127.0.0.1:{port}/thermal-gateway/", "dir": tmp, "proc": proc,
               "cert": client_cert, "key": client_key, "other_cert": other_cert, "other_key": other_key}
    finally:
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()


def test_browse_subscribe_and_methods_as_user(gateway) -> None:
    r = _client(gateway["url"], "main", USER, PASSWORD)
    walk = opcua_model.walk(opcua_model.model(load_profile(gateway["dir"] / "profile.yaml")))
    browsed = {n.split(";s=", 1)[-1] for n in r["browse"]}
    assert set(walk.variables) - {"ThermalGateway"} <= browsed | {"ThermalGateway"}
    assert set(walk.methods) <= browsed
    assert r["identification"]["Manufacturer"] == "Thermal Gateway project" and r["identification"]["SerialNumber"]
    assert r["state"] in ("STOP", "SLOW", "RUN") and r["zone0"] == "robot" and r["camera_health"] in ("ok", "ffc")
    # a data change per telegram (8.7 fps): the counter changed often, no gap of several frames
    assert r["counter_changes"] >= 6 and r["max_gap_s"] < 0.5
    calls = r["calls"]
    assert calls["RequestFfc"] == {"call": "Good", "status": "Good", "reason": ""}
    assert calls["SelectZoneSet0"]["status"] == "Good"
    assert calls["SelectZoneSet99"]["status"] == "BadOutOfRange" and "does not exist" in calls["SelectZoneSet99"]["reason"]
    assert calls["SelectZoneSetString"]["call"] == "BadInvalidArgument"
    assert calls["SelectZoneSetNone"]["call"] == "BadArgumentsMissing"
    assert calls["Reset"] == {"call": "Good", "status": "BadInvalidState", "reason": "restart is auto: no reset is needed"}
    assert calls["StartTeachInNoConfirm"]["status"] == "BadInvalidArgument"
    assert calls["StartTeachIn"] == {"call": "Good", "status": "BadInvalidState",
                                     "reason": "detector 'motion' has no teach-in"}
    assert calls["CancelTeachIn"]["status"] == "Good"
    assert r["unknown_node"] == "BadNodeIdUnknown"
    assert r["write"] in ("BadUserAccessDenied", "BadNotWritable")
    assert r["too_many"] == "BadTooManySubscriptions" and r["subscriptions_made"] == 5
    assert r["still_up"]
    # the events of the calls came as OPC UA events with a severity (zone_set_refused is severity 700)
    kinds = {e["Kind"]: e["Severity"] for e in r["events"]}
    assert kinds.get("zone_set_refused") == 700 and "ffc_requested" in kinds
    # what reached the safety logic went through the inbox like any other command
    events = list(read_events(gateway["dir"] / "events.jsonl"))
    assert any(e["kind"] == "ffc_requested" and e.get("source") == "opcua" for e in events) or \
        any(e["kind"] == "zone_set_refused" for e in events)
    assert gateway["proc"].poll() is None


def test_anonymous_reads_but_may_not_call(gateway) -> None:
    r = _client(gateway["url"], "main")
    assert r["state"] in ("STOP", "SLOW", "RUN") and r["counter_changes"] >= 6
    assert {c["call"] for c in r["calls"].values()} == {"BadUserAccessDenied"}


def test_wrong_password_is_refused(gateway) -> None:
    assert _client(gateway["url"], "login", USER, "wrong")["login"] == "BadUserAccessDenied"
    assert _client(gateway["url"], "login", USER, PASSWORD)["login"] == "Good"


def test_endpoints_offer_none_only_on_loopback_and_both_encrypted_policies(gateway) -> None:
    eps = {tuple(e) for e in _client(gateway["url"], "endpoints")["endpoints"]}
    assert eps == {("None", "None_"), ("Basic256Sha256", "SignAndEncrypt"), ("Aes256_Sha256_RsaPss", "SignAndEncrypt")}
    assert (gateway["dir"] / "opcua" / "server_cert.der").exists()  # made on first start, kept with the data
    assert (gateway["dir"] / "opcua" / "server_key.pem").stat().st_mode & 0o077 == 0


def test_sign_and_encrypt_with_a_trusted_client_certificate(gateway) -> None:
    r = _client(gateway["url"], "secure", USER, PASSWORD, str(gateway["cert"]), str(gateway["key"]))
    for policy in ("Basic256Sha256", "Aes256Sha256RsaPss"):
        assert r[policy].get("state") in ("STOP", "SLOW", "RUN"), r
        assert r[policy]["ffc"]["status"] == "Good"


def test_an_untrusted_client_certificate_is_refused_and_kept_for_review(gateway) -> None:
    r = _client(gateway["url"], "secure", USER, PASSWORD, str(gateway["other_cert"]), str(gateway["other_key"]))
    assert "error" in r["Basic256Sha256"] and "error" in r["Aes256Sha256RsaPss"]
    assert list((gateway["dir"] / "opcua" / "rejected").glob("*.der"))
    assert gateway["proc"].poll() is None


def test_nodeset2_export_matches_the_model(tmp_path: Path) -> None:
    out = tmp_path / "ns.xml"
    asyncio.run(export_nodeset(out))
    assert out.read_text() == NODESET.read_text(), "regenerate: python -m gateway.fieldbus.opcua nodeset " \
        "gateway/data/thermal-gateway.NodeSet2.xml"
    import xml.etree.ElementTree as ET
    ns = {"n": "http://opcfoundation.org/UA/2011/03/UANodeSet.xsd"}
    tree = ET.parse(NODESET)
    ids = {e.get("NodeId").split(";s=", 1)[-1] for e in tree.getroot() if e.get("NodeId")}
    walk = opcua_model.walk(opcua_model.model(load_profile(ROOT / "profiles" / "demo.yaml")))
    assert set(walk.variables) <= ids and set(walk.methods) <= ids and set(walk.objects) <= ids
    assert tree.getroot().find("n:NamespaceUris/n:Uri", ns).text == opcua_model.NAMESPACE_URI
    # and another OPC UA stack can load it: a fresh asyncua server imports it
    from asyncua import Server

    async def load() -> int:
        server = Server()
        await server.init()
        nodes = await server.import_xml(str(NODESET))
        return len(nodes)
    assert asyncio.run(load()) >= len(walk.variables) + len(walk.methods)


def test_passwords_and_policies() -> None:
    h = hash_password("x" * 12)
    assert verify_password("x" * 12, h) and not verify_password("y", h) and not verify_password("x", "bogus")
    assert policies(OpcuaConfig(host="0.0.0.0")) == ["Basic256Sha256", "Aes256Sha256RsaPss"]
    with pytest.raises(ValueError, match="loopback"):
        OpcuaConfig(host="0.0.0.0", security=["None"])
    with pytest.raises(ValueError):
        OpcuaConfig(users=[{"name": "a", "password_hash": "plain"}])
    assert ProfileError


def test_docs_name_every_node_method_and_topic() -> None:
    """docs/plant.md is checked against the model (one place for each fact)."""
    from gateway.fieldbus.mqtt import topics
    from gateway.profile import Profile

    doc = (ROOT / "docs" / "plant.md").read_text()
    walk = opcua_model.walk(opcua_model.model(Profile()))
    names = {path.rsplit(".", 1)[-1] for path in walk.variables} | {p.rsplit(".", 1)[-1] for p in walk.methods}
    fault_names = {name for _, name, _ in __import__("gateway.fieldbus.plant", fromlist=["x"]).fault_table()}
    missing = sorted(n for n in names - fault_names if f"`{n}`" not in doc and n not in doc)
    assert not missing, f"docs/plant.md does not name {missing}"
    for topic in topics("<p>", "<gw>").values():
        assert f"`{topic.format(cell='<cell>', camera='<camera>')}`" in doc, topic


def _client_of_gateway(tmp_path: Path, profile: dict, port: int, scenario: str) -> dict:
    """`thermal-gateway run` on `profile` (its data and event log under tmp_path), and the asyncua client's
    `scenario` against its OPC UA server on `port`; the client's answers."""
    profile["data_dir"] = str(tmp_path)
    profile["logging"] = {"event_log": str(tmp_path / "events.jsonl")}
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(profile))
    proc = subprocess.Popen([sys.executable, "-m", "gateway", "run", "--profile", str(path)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        _wait_port(port, proc)
        return _client(f"opc.tcp://127.0.0.1:{port}/thermal-gateway/", scenario, USER, PASSWORD)
    finally:
        proc.terminate()
        proc.wait(15)


def test_an_accepted_reset_over_opc_ua_releases_the_manual_interlock(tmp_path: Path) -> None:
    """Across the process boundary: Reset accepted while waiting for reset, then refused as not waiting."""
    port = free_port()
    profile = yaml.safe_load((ROOT / "profiles" / "demo.yaml").read_text())
    profile["source"]["synthetic"]["scenario"] = "empty"
    profile["safety"]["restart"] = "manual"
    profile["modbus"]["port"] = free_port()
    profile["web"] = {"enabled": False}
    profile["opcua"] = {"enabled": True, "port": port,
                        "users": [{"name": USER, "password_hash": hash_password(PASSWORD)}]}
    r = _client_of_gateway(tmp_path, profile, port, "reset")
    assert r["before"] == "STOP"
    assert r["reset"] == {"call": "Good", "status": "Good", "reason": ""}
    assert r["after"] == "RUN"  # the empty cell, released by the reset
    assert r["again"]["status"] == "BadInvalidState" and r["again"]["reason"] == "not waiting for a reset"
    kinds = [e["kind"] for e in read_events(tmp_path / "events.jsonl")]
    assert "reset_accepted" in kinds


def test_method_commands_use_the_pipeline_refusals_and_the_inbox() -> None:
    """The frame-loop side of the methods: an accepted Reset goes into the inbox, a refused one does not and
    answers the pipeline's words; an unknown zone set is refused AND forwarded (CONFIG_ERROR)."""
    from asyncua import ua

    from gateway.commands import CommandInbox
    from gateway.fieldbus.opcua import OpcuaPublisher
    from gateway.profile import Profile
    from gateway.view import GatewayCommands

    inbox = CommandInbox()
    refusal = ["fault active: camera_lost"]
    pub = OpcuaPublisher(Profile(), GatewayCommands(inbox, reset_refusal=lambda: refusal[0]))
    assert pub.answer_method("Reset", []) == (ua.StatusCodes.BadInvalidState, "fault active: camera_lost")
    assert not inbox.take().reset
    refusal[0] = ""
    assert pub.answer_method("Reset", []) == (ua.StatusCodes.Good, "")
    cmds = inbox.take()
    assert cmds.reset and cmds.reset_source == "opcua"
    assert pub.answer_method("SelectZoneSet", [3])[0] == ua.StatusCodes.BadOutOfRange
    assert inbox.take().zone_set == 3
    assert pub.answer_method("StartTeachIn", [True]) == (ua.StatusCodes.Good, "")
    assert inbox.take().teach == "start"


class _NoView:
    def snapshot(self):
        raise AssertionError("the OPC UA publisher reads nothing of the gateway but telegrams and camera health")

    def camera_health(self):
        return ()


def test_publisher_protocol_and_one_write_for_telegrams_in_quick_succession(tmp_path: Path) -> None:
    """from_context, typed stats (field names = the former stats keys), linger only while serving; telegrams
    of one cell published before the server process looked at their slot reach it as one (the newest), the
    rest count as skipped; the server process writes the values and reports its counters."""
    from dataclasses import fields

    from gateway.events import EventLog
    from gateway.fieldbus.opcua import OpcuaPublisher, OpcuaStats
    from gateway.profile import Profile
    from gateway.publisher import PublisherContext
    from gateway.telegram import Telegram
    from gateway.view import GatewayCommands, PublisherStats

    profile = Profile(data_dir=str(tmp_path), opcua={"enabled": True, "port": free_port(), "security": ["None"]})
    pub = OpcuaPublisher.from_context(PublisherContext(profile, GatewayCommands(), EventLog(None), _NoView()))
    assert isinstance(pub, OpcuaPublisher) and pub.linger_s() == 0.0

    async def run() -> OpcuaStats:
        await pub.start()
        try:
            assert pub.linger_s() > 0
            for counter in range(3):
                pub.publish(Telegram(counter=counter))
            await asyncio.sleep(0.05)
            pub.publish(Telegram(counter=3))
            deadline = time.monotonic() + 10
            while pub.stats().telegrams_read < 2 and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            return pub.stats()
        finally:
            await pub.stop()

    stats = asyncio.run(run())
    assert isinstance(stats, PublisherStats)
    assert stats.telegrams == 4 and stats.telegrams_read == 2 and stats.telegrams_skipped == 2
    assert stats.value_writes > 0
    assert {f.name for f in fields(OpcuaStats)} == {
        "telegrams", "telegrams_skipped", "telegrams_read", "events", "method_calls", "methods_refused", "messages_dropped",
        "value_writes", "events_sent", "methods_bad_arguments", "user_refusals", "certificates_refused"}


def test_moving_values_are_all_that_changes_while_the_state_does_not() -> None:
    """The server process writes only `moving_values` while the state signature, reason, profile and frame
    rate stay: every other value of `telegram_values` must then be equal."""
    from dataclasses import replace

    from gateway.fieldbus import plant
    from gateway.profile import Profile
    from gateway.telegram import SafetyState, Telegram

    profile = Profile()
    a = Telegram(state=SafetyState.SLOW, zone_clear_bits=0b101, fault_bits=0, counter=7, people=1,
                 frame_age_ms=3, zone_people=(0, 1, 0), reason="warning zone occupied", t=1.0, processing_us=900)
    b = replace(a, counter=8, frame_age_ms=40, t=1.1, processing_us=1200)
    assert plant.state_signature(a) == plant.state_signature(b)
    cell = plant.layout(profile).cells[0]
    full_a = opcua_model.telegram_values(a, cell)
    full_b = opcua_model.telegram_values(b, cell)
    changed = {k for k in full_a if full_a[k] != full_b[k]}
    moving = opcua_model.moving_values(b, cell)
    assert changed <= set(moving) <= set(full_b)
    assert all(full_b[k] == v for k, v in moving.items())


def test_two_cells_and_two_cameras_each_their_own_object_and_methods(tmp_path: Path) -> None:
    """One object per cell and per camera (routed by Telegram.cell; stream health from
    GatewayView.camera_health()); a cell's methods act on that cell's commands, a camera's on that camera's,
    with their own refusals. An asyncua client in another process, as a line controller would."""
    from gateway.events import EventLog
    from gateway.faults import Fault
    from gateway.fieldbus.opcua import OpcuaPublisher
    from gateway.telegram import SafetyState, Telegram
    from tests.fieldbus.plant_view import Commands, TwoCellView, two_cells_profile

    port = free_port()
    profile = two_cells_profile(data_dir=str(tmp_path), opcua={
        "enabled": True, "port": port, "security": ["None"],
        "users": [{"name": USER, "password_hash": hash_password(PASSWORD)}]})
    walk = opcua_model.walk(opcua_model.model(profile))
    assert {"ThermalGateway.Cells.press.Reset", "ThermalGateway.Cells.weld.SelectZoneSet",
            "ThermalGateway.Cameras.south.StartTeachIn", "ThermalGateway.Cameras.north.Health"} <= \
        set(walk.methods) | set(walk.variables)
    commands, view = Commands(), TwoCellView()
    commands.refusals["reset:press"] = "restart is auto: no reset is needed"
    commands.refusals["teach:south"] = "detector 'motion' has no teach-in"
    pub = OpcuaPublisher(profile, commands.gateway, EventLog(None), view)

    async def run() -> dict:
        await pub.start()
        try:
            pub.publish(Telegram(cell=0, state=SafetyState.RUN, zone_clear_bits=0b11, counter=5))
            pub.publish(Telegram(cell=1, state=SafetyState.STOP, fault_bits=int(Fault.CAMERA_LOST), counter=9))
            proc = await asyncio.create_subprocess_exec(
                sys.executable, str(CLIENT), f"opc.tcp://127.0.0.1:{port}/thermal-gateway/", "cells", USER,
                PASSWORD, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
            out, err = await asyncio.wait_for(proc.communicate(), 90)
            assert proc.returncode == 0, err.decode()[-3000:]
            return json.loads(out.decode().strip().splitlines()[-1])
        finally:
            await pub.stop()

    r = asyncio.run(run())
    assert r["cells"]["press"] == {"StateName": "RUN", "Counter": 5, "FaultNames": [], "zone0": "robot"}
    assert r["cells"]["weld"]["StateName"] == "STOP" and r["cells"]["weld"]["FaultNames"] == ["camera_lost"]
    assert r["cameras"]["north"]["Health"] == "ok" and r["cameras"]["north"]["Cells"] == ["press", "weld"]
    assert r["cameras"]["south"]["Serial"] == "P2" and r["cameras"]["south"]["Frames"] == 99
    calls = r["calls"]
    assert calls["weld.Reset"]["status"] == "Good"
    assert calls["press.Reset"] == {"call": "Good", "status": "BadInvalidState",
                                    "reason": "restart is auto: no reset is needed"}
    assert calls["weld.SelectZoneSet1"]["status"] == "BadOutOfRange"  # weld has one zone set
    assert calls["north.StartTeachIn"]["status"] == "Good"
    assert calls["south.StartTeachIn"]["reason"] == "detector 'motion' has no teach-in"
    assert calls["press.RequestFfc"]["status"] == calls["south.RequestFfc"]["status"] == "Good"
    weld, press = commands.cells[1].inbox.take(), commands.cells[0].inbox.take()
    assert weld.reset and weld.zone_set == 1 and not press.reset and press.ffc_request
    south, north = commands.cameras["south"].inbox.take(), commands.cameras["north"].inbox.take()
    assert south.ffc_request and south.teach is None and north.teach == "start"


def test_telegram_slots_hand_over_the_newest_telegram_of_each_cell_whole() -> None:
    """The shared block between the frame loop and the server process: the newest telegram per cell, each
    read once, a torn or half-written slot never taken, a telegram too long for a slot refused."""
    from gateway.fieldbus.opcua import SLOT_HEADER, TelegramSlots, _telegram_bytes, _telegram_from
    from gateway.telegram import SafetyState, Telegram

    writer = TelegramSlots(2)
    reader = TelegramSlots(2, fd=os.dup(writer.fd))
    try:
        assert reader.read(0) is None and reader.read(1) is None
        first = Telegram(cell=1, state=SafetyState.RUN, counter=1, zone_people=(0, 2), reason="zone 'a' ü\nb")
        assert writer.write(1, _telegram_bytes(first)) and writer.write(1, _telegram_bytes(Telegram(cell=1, counter=2)))
        assert reader.read(0) is None and _telegram_from(reader.read(1)).counter == 2
        assert reader.read(1) is None  # taken once
        assert writer.write(0, _telegram_bytes(first)) and _telegram_from(reader.read(0)) == first
        writer.write(0, _telegram_bytes(Telegram(counter=3)))
        seq, length, crc = SLOT_HEADER.unpack_from(writer.map, 0)
        SLOT_HEADER.pack_into(writer.map, 0, seq + 1, length, crc)  # a writer caught mid-copy: odd sequence
        assert reader.read(0) is None
        SLOT_HEADER.pack_into(writer.map, 0, seq + 2, length, crc ^ 1)  # a torn payload: its CRC fails
        assert reader.read(0) is None
        assert not writer.write(2, b"x") and not writer.write(0, b"x" * 5000)
        assert _telegram_from(_telegram_bytes(Telegram(reason="r" * 1000))).reason == "r" * 200
    finally:
        reader.close()
        writer.close()


def test_a_real_gateway_of_two_cameras_and_two_cells(tmp_path: Path) -> None:
    """`thermal-gateway run` with profiles/demo-two-cameras.yaml: an object per cell and camera of that
    profile, the cells' values from their own telegrams, methods answered by each cell's own refusals."""
    port = free_port()
    profile = yaml.safe_load((ROOT / "profiles" / "demo-two-cameras.yaml").read_text())
    profile["modbus"]["port"] = free_port()
    profile["canopen"] = {"enabled": False}
    profile["web"] = {"enabled": False}
    profile["opcua"] = {"enabled": True, "port": port, "security": ["None"],
                        "users": [{"name": USER, "password_hash": hash_password(PASSWORD)}]}
    r = _client_of_gateway(tmp_path, profile, port, "cells")
    assert set(r["cells"]) == {"robot-cell", "loading"} and set(r["cameras"]) == {"left", "right"}
    assert all(c["StateName"] in ("STOP", "SLOW", "RUN") for c in r["cells"].values())
    assert r["cells"]["loading"]["zone0"] == "station" and r["cells"]["robot-cell"]["zone0"] == "robot"
    assert r["cameras"]["right"]["Cells"] == ["robot-cell"] and set(r["cameras"]["left"]["Cells"]) == {
        "robot-cell", "loading"}
    assert r["cameras"]["left"]["Health"] in ("ok", "ffc", "fault") and r["cameras"]["left"]["Frames"] > 0
    assert r["calls"]["loading.Reset"] == {"call": "Good", "status": "BadInvalidState",
                                           "reason": "restart is auto: no reset is needed"}
    assert r["calls"]["loading.RequestFfc"]["status"] == r["calls"]["right.RequestFfc"]["status"] == "Good"
