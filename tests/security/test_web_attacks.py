"""Attacks on the web side (issue 19 points 4, 5, 7, 11, 12): token disclosure, DNS rebinding and CSRF,
live-view floods, unbounded editor input, hostile JSON, a broken event log path, CSV formula injection.

Every test talks over 127.0.0.1 to a web server over a snapshot the test sets (tests/web/view.py); the
flood test runs a real gateway (replay of a real Lepton recording, real Modbus server) on the same loop.
"""

from __future__ import annotations

import asyncio
import base64
import hashlib
import json
import os
import socket
import threading
import time

import pytest

from gateway.events import EventLog
from gateway.profile import ProfileError
from gateway.web.server import MAX_POLYGON_POINTS, MAX_PROPOSALS, MAX_SEND_BUFFER, csv_safe
from tests.web.test_web import GatewayThread, http, page_profile, published, replay_profile
from tests.web.view import ServerThread, web_server

SECRET = "s3cret-token-value"
SHA = hashlib.sha256(SECRET.encode()).hexdigest()
ZONE = {"name": "a", "role": "protective", "polygon": [[0, 0], [60, 0], [60, 60], [0, 60]]}


# --- point 4: the token is never served, never needed in clear ---------------------------------------

def test_no_endpoint_serves_the_token_or_its_digest():
    with ServerThread(web_server(page_profile(f"web.token={SECRET}"))) as gt:
        for path in ("/api/config", "/status", "/api/events", "/events.csv", "/metrics", "/"):
            for headers in ({}, {"X-Gateway-Token": SECRET}):
                status, body, _ = http("GET", gt.url(path), headers=headers)
                assert status == 200, path
                assert SECRET.encode() not in body and SHA.encode() not in body, path
        config = json.loads(http("GET", gt.url("/api/config"))[1])
        assert config["profile"]["web"]["token"] == "<set, not shown>" and config["token_set"] is True


def test_token_sha256_token_file_and_environment_each_unlock_writes(tmp_path, monkeypatch):
    token_file = tmp_path / "token"
    token_file.write_text(SECRET + "\n")
    variants = [(f"web.token_sha256={SHA}",), (f"web.token_file={token_file}",), ()]
    for extra in variants:
        if not extra:
            monkeypatch.setenv("THERMAL_GATEWAY_TOKEN", SECRET)
        with ServerThread(web_server(page_profile(*extra))) as gt:
            url = gt.url("/api/zones/validate")
            assert http("POST", url, {"zones": [ZONE]})[0] == 403
            assert http("POST", url, {"zones": [ZONE]}, headers={"X-Gateway-Token": "wrong"})[0] == 403
            assert http("POST", url, {"zones": [ZONE]}, headers={"Authorization": f"Bearer {SECRET}"})[0] == 200
            config = http("GET", gt.url("/api/config"))[1]
            assert SECRET.encode() not in config and SHA.encode() not in config
    monkeypatch.delenv("THERMAL_GATEWAY_TOKEN")


def test_an_unreadable_token_file_is_a_profile_error_before_any_port_opens(tmp_path):
    from gateway.cli import main as cli_main
    with pytest.raises(ProfileError, match="web.token_file"):
        web_server(page_profile(f"web.token_file={tmp_path / 'absent'}"))
    (tmp_path / "empty").write_text("\n")
    with pytest.raises(ProfileError, match="is empty"):
        web_server(page_profile(f"web.token_file={tmp_path / 'empty'}"))
    assert cli_main(["run", "--profile", "profiles/demo.yaml", "--set", f"web.token_file={tmp_path / 'absent'}",
                     "--set", "modbus.enabled=false", "--frames", "1"]) == 2


def test_off_loopback_the_profile_needs_some_token_source(monkeypatch):
    from gateway.profile import profile_from_dict
    monkeypatch.delenv("THERMAL_GATEWAY_TOKEN", raising=False)
    with pytest.raises(ProfileError, match="web.token_sha256: needed"):
        profile_from_dict({"web": {"host": "0.0.0.0"}})
    assert profile_from_dict({"web": {"host": "0.0.0.0", "token_sha256": SHA}}).web.token_sha256 == SHA
    with pytest.raises(ProfileError, match="web.token_sha256"):
        profile_from_dict({"web": {"token_sha256": "not-hex"}})


# --- point 5: DNS rebinding, CSRF, the live view ------------------------------------------------------

def test_a_forged_host_is_refused_for_reads_and_writes_even_with_a_matching_origin(web_page):
    gt = web_page
    evil = {"Host": "evil.example", "Origin": "http://evil.example"}
    for method, path, body in (("GET", "/api/config", None), ("GET", "/status", None),
                               ("POST", "/api/zones/validate", {"zones": [ZONE]}), ("POST", "/api/reset", {})):
        status, body_, _ = http(method, gt.url(path), body, headers=evil)
        assert status == 421 and b"DNS rebinding" in body_, path
    changes = [e for e in gt.events.recent() if e["kind"] == "profile_changed"]
    assert changes == [] and gt.commands.applied == []
    port = gt.web_port
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"):
        assert http("GET", gt.url("/status"), headers={"Host": host})[0] == 200


def test_allowed_hosts_admit_a_configured_name():
    with ServerThread(web_server(page_profile("web.allowed_hosts=[cell7.plant.example]"))) as gt:
        assert http("GET", gt.url("/status"), headers={"Host": "cell7.plant.example:8080"})[0] == 200
        assert http("GET", gt.url("/status"), headers={"Host": "cell8.plant.example"})[0] == 421


def test_writes_must_be_non_simple_requests(web_page):
    url = web_page.url("/api/zones/validate")
    body = json.dumps({"zones": [ZONE]}).encode()
    # what a form or a no-cors fetch from another page can send without a preflight
    for headers in ({"Content-Type": "text/plain"}, {"Content-Type": "application/x-www-form-urlencoded"},
                    {"Content-Type": "multipart/form-data; boundary=x"}):
        assert http("POST", url, body, headers=headers, page=False)[0] == 415
    assert http("POST", url, body, headers={"Content-Type": "application/json"}, page=False)[0] == 415
    assert http("POST", url, body, headers={"Content-Type": "application/json", "X-Gateway-Client": "x"},
                page=False)[0] == 200
    status, _, _ = http("POST", url, {"zones": [ZONE]},
                        headers={"Origin": f"http://127.0.0.1:{web_page.web_port + 1}"})
    assert status == 403  # another origin on this very host


def _ws_handshake(port: int, origin: str | None = None, rcvbuf: int | None = None,
                  path: str = "/ws") -> tuple[socket.socket, bytes]:
    s = socket.socket()
    if rcvbuf:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    lines = [f"GET {path} HTTP/1.1", f"Host: 127.0.0.1:{port}", "Upgrade: websocket", "Connection: Upgrade",
             f"Sec-WebSocket-Key: {key}", "Sec-WebSocket-Version: 13"]
    if origin:
        lines.append(f"Origin: {origin}")
    s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
    s.settimeout(5)
    head = b""
    while b"\r\n" not in head:
        head += s.recv(1)
    return s, head


def test_live_view_checks_origin_and_limits_clients():
    with ServerThread(web_server(page_profile("web.live_max_clients=2"))) as gt:
        s, head = _ws_handshake(gt.web_port, origin="http://evil.example")
        s.close()
        assert b" 403 " in head
        socks = []
        for _ in range(2):
            s, head = _ws_handshake(gt.web_port, origin=f"http://127.0.0.1:{gt.web_port}")
            assert b" 101 " in head
            socks.append(s)
        s, head = _ws_handshake(gt.web_port)
        s.close()
        assert b" 503 " in head
        for s in socks:
            s.close()


def test_with_several_cameras_every_live_socket_counts_and_names_are_only_looked_up():
    from urllib.parse import quote

    from tests.web.test_cameras import two_profile
    with ServerThread(web_server(two_profile("web.live_max_clients=2"))) as gt:
        s, head = _ws_handshake(gt.web_port, origin="http://evil.example", path="/ws?camera=right")
        s.close()
        assert b" 403 " in head  # another site's page watches no camera
        s, head = _ws_handshake(gt.web_port, path=f"/ws?camera={quote('../../etc/passwd')}")
        s.close()
        assert b" 404 " in head
        socks = []
        for camera in ("left", "right"):
            s, head = _ws_handshake(gt.web_port, path=f"/ws?camera={camera}")
            assert b" 101 " in head
            socks.append(s)
        s, head = _ws_handshake(gt.web_port, path="/ws?camera=right")
        s.close()
        assert b" 503 " in head  # the limit is per gateway, not per camera
        for s in socks:
            s.close()
        for body in ({"action": "cancel", "camera": {"$ne": 1}}, {"action": "cancel", "camera": ["left"]}):
            status, reply, _ = http("POST", gt.url("/api/teach"), body)
            assert status == 400 and json.loads(reply)["error"].startswith("camera: expected a camera name")
        assert http("POST", gt.url("/api/reset"), {"cell": True})[0] == 404  # not cell 1
        assert http("POST", gt.url("/api/reset"), {"cell": -1})[0] == 404
        status, reply, _ = http("POST", gt.url("/api/zones/validate"), {"camera": "x" * 5000, "zones": [ZONE]})
        assert status == 404 and json.loads(reply)["errors"][0]["path"] == "camera"
        assert http("GET", gt.url("/healthz"))[0] in (200, 503)  # still up


def test_never_reading_live_clients_are_dropped_with_bounded_buffers_while_modbus_keeps_answering(
        shared_data, tmp_path):
    from pymodbus.client import ModbusTcpClient
    n = 24
    with GatewayThread(replay_profile(shared_data, tmp_path, f"web.live_max_clients={n}")) as gt:
        server = gt.gateway.publisher("web")
        socks = [_ws_handshake(gt.web_port, rcvbuf=4096)[0] for _ in range(n)]  # and never read again
        peak = [0]
        stop = threading.Event()

        def watch():
            while not stop.is_set():
                total = gt.on_loop(lambda: sum(c.buffered() for c in server._clients))
                peak[0] = max(peak[0], total)
                time.sleep(0.05)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        client = ModbusTcpClient("127.0.0.1", port=gt.modbus_port)
        assert client.connect()
        reads, worst = 0, 0.0
        deadline = time.monotonic() + 40
        try:
            while time.monotonic() < deadline and gt.on_loop(lambda: server.stats().slow_clients_dropped) < n:
                t0 = time.perf_counter()
                regs = client.read_input_registers(0, count=28, device_id=1)
                worst = max(worst, time.perf_counter() - t0)
                assert not regs.isError()
                reads += 1
                time.sleep(0.02)
        finally:
            client.close()
            stop.set()
            watcher.join()
            for s in socks:
                s.close()
        dropped = gt.on_loop(lambda: server.stats().slow_clients_dropped)
        print(f"\n{n} never-reading clients: all dropped after {40 - (deadline - time.monotonic()):.1f} s, "
              f"peak buffered {peak[0] / 1024:.0f} KiB, {reads} Modbus reads meanwhile, worst {worst * 1000:.1f} ms")
        assert dropped == n and gt.on_loop(lambda: server.stats().clients) == 0
        assert peak[0] <= n * (MAX_SEND_BUFFER + 64 * 1024)  # bounded per client, whatever they do
        assert reads > 0


# --- point 7: editor input is bounded and never resolved on the loop --------------------------------

def test_a_15000_point_polygon_is_refused_before_it_is_parsed(web_page):
    big = {"zones": [{"name": "a", "role": "protective",
                      "polygon": [[80 + 50 * (i % 2), 60 + (i % 97) * 0.5] for i in range(15000)]}]}
    status, body, _ = http("POST", web_page.url("/api/zones/validate"), big)
    errors = json.loads(body)["errors"]
    assert status == 422 and errors[0]["path"] == "zones[0].polygon"
    assert f"at most {MAX_POLYGON_POINTS}" in errors[0]["message"]
    too_many = {"zones": [dict(ZONE, name=f"z{i}") for i in range(40)]}
    status, body, _ = http("POST", web_page.url("/api/zones/validate"), too_many)
    assert status == 422 and json.loads(body)["errors"][0]["path"] == "zones"


def test_proposals_are_capped_and_resolved_off_the_event_loop(web_page):
    gt = web_page
    server = gt.server
    threads = []
    original = server._propose

    def spy(*args):
        threads.append(threading.get_ident())
        return original(*args)

    server._propose = spy
    loop_thread = gt.on_loop(threading.get_ident)
    ids = []
    for i in range(3 * MAX_PROPOSALS):
        zone = dict(ZONE, polygon=[[0, 0], [60 + i, 0], [60, 60], [0, 60]])
        status, body, _ = http("POST", gt.url("/api/zones/validate"), {"zones": [zone]})
        assert status == 200
        ids.append(json.loads(body))
    assert gt.on_loop(lambda: len(server._proposals)) == MAX_PROPOSALS
    assert threads and loop_thread not in threads  # profile building and layout checks ran in a worker
    first, last = ids[0], ids[-1]
    status, body, _ = http("POST", gt.url("/api/zones/apply"), {"proposal": first["proposal"],
                                                                "confirm_lost": first["lost"]})
    assert status == 409 and b"unknown or expired" in body  # the oldest went first
    assert http("POST", gt.url("/api/zones/apply"), {"proposal": last["proposal"],
                                                     "confirm_lost": last["lost"]})[0] == 200


# --- point 11: hostile JSON and a broken event log path ---------------------------------------------

def test_deeply_nested_json_is_a_400_not_a_500(web_page):
    url = web_page.url("/api/zones/validate")
    for raw in ("[" * 50000 + "]" * 50000, '{"zones": ' + "[" * 50000 + "]" * 50000 + "}"):
        status, body, _ = http("POST", url, raw.encode(), headers={"Content-Type": "application/json"})
        assert status == 400 and b"nested too deeply" in body
    assert http("GET", web_page.url("/healthz"))[0] == 200


def test_events_csv_with_a_directory_as_log_path_is_a_clear_error(tmp_path):
    from aiohttp.test_utils import TestClient, TestServer
    log_dir = tmp_path / "logdir"
    log_dir.mkdir()
    server = web_server(page_profile(), events=EventLog(log_dir))

    async def scenario():
        async with TestClient(TestServer(server.app, host="127.0.0.1")) as client:
            r = await client.get("/events.csv")
            return r.status, await r.text()

    status, text = asyncio.run(scenario())
    assert status == 400 and "is a directory" in text and str(log_dir) in text


def test_healthz_is_degraded_and_metrics_say_so_when_the_event_log_cannot_write(tmp_path):
    from aiohttp.test_utils import TestClient, TestServer
    from prometheus_client.parser import text_string_to_metric_families
    log_dir = tmp_path / "logdir"
    log_dir.mkdir()
    events = EventLog(log_dir)
    events.emit("state_change", to="STOP")  # written at once: fails on a directory
    events.flush()
    server = web_server(page_profile(), events=events)
    published(server.view)

    async def scenario():
        async with TestClient(TestServer(server.app, host="127.0.0.1")) as client:
            r = await client.get("/healthz")
            m = await client.get("/metrics")
            return r.status, await r.json(), await m.text()

    status, body, metrics = asyncio.run(scenario())
    assert status == 200 and body["status"] == "degraded" and "event log" in body["degraded"][0]
    values = {s.name: s.value for f in text_string_to_metric_families(metrics) for s in f.samples}
    assert values["thermal_gateway_event_log_ok"] == 0
    assert values["thermal_gateway_event_log_write_errors_total"] >= 1
    assert "thermal_gateway_late_telegrams_total" in values


# --- point 12: CSV formula injection ------------------------------------------------------------------

def test_csv_cells_that_a_spreadsheet_would_run_are_escaped(web_page):
    assert csv_safe("=1+1") == "'=1+1" and csv_safe("@SUM(A1)") == "'@SUM(A1)" and csv_safe("+x") == "'+x"
    assert csv_safe("-cmd") == "'-cmd" and csv_safe("-12.5") == "-12.5" and csv_safe("robot") == "robot"
    gt = web_page
    gt.on_loop(lambda: gt.events.emit("web_client", action="connected",
                                              peer='=HYPERLINK("http://evil.example","x")'))
    status, body, _ = http("GET", gt.url("/events.csv?kind=web_client"))
    text = body.decode()
    assert status == 200 and "'=HYPERLINK" in text
    import csv
    import io
    for row in csv.reader(io.StringIO(text)):
        assert all(not c or c[0] not in "=+@" for c in row)


@pytest.fixture
def web_page():
    """The web server over a snapshot: a published telegram, demo.yaml's zones."""
    with ServerThread(web_server(page_profile())) as st:
        published(st.view)
        yield st


def test_the_editor_refuses_layouts_that_cannot_protect_with_the_key_path(web_page):
    """Issue 19 point 2 and issue 18: validation runs the start-up layout check (gateway.layout)."""
    url = web_page.url("/api/zones/validate")
    cases = {
        "a 5x5 px protective zone (below the smallest person)": [
            {"name": "robot", "role": "protective", "polygon": [[100, 50], [105, 50], [105, 55], [100, 55]]}],
        "a zone wholly outside the frame": [
            {"name": "robot", "role": "protective", "polygon": [[300, 300], [400, 300], [400, 400]]}],
        "a self-intersecting (bow-tie) polygon": [
            {"name": "robot", "role": "protective", "polygon": [[10, 10], [100, 100], [100, 10], [10, 100]]}],
        "no protective zone at all": [
            {"name": "approach", "role": "warning", "polygon": [[10, 10], [150, 10], [150, 110], [10, 110]]}],
        "an empty zone list": [],
    }
    for what, zones in cases.items():
        status, body, _ = http("POST", url, {"zones": zones})
        errors = json.loads(body).get("errors")
        assert status == 422 and errors and errors[0]["path"].startswith("zones"), (what, body)
    assert web_page.commands.applied == []  # nothing reached the gateway
