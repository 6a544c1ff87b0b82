"""The HTTP side: /healthz, /status, /metrics, `thermal-gateway health`, the zone editor API, events, access.

The page tests run one WebServer over a StaticView (tests/web/view.py: a snapshot the test sets, real
GatewayCommands over a real inbox) on its own loop in a thread, and talk to it over 127.0.0.1 with urllib
and aiohttp's client. A few end-to-end tests run a real Gateway (replay of a real Lepton recording, real
Modbus and CANopen publishers) for the wiring, and `thermal-gateway run` processes for the CLI commands.
"""

from __future__ import annotations

import asyncio
import json
import struct
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
import yaml
from prometheus_client.parser import text_string_to_metric_families

from gateway.cli import main as cli_main
from gateway.profile import load_profile
from gateway.runtime import Gateway
from gateway.telegram import SafetyState, Telegram
from gateway.view import LoopStats
from gateway.web.server import (
    error_list,
    filter_events,
    healthy,
    pack_live,
    quantize,
    zone_outlines,
)
from tests.conftest import free_port
from tests.web.view import ServerThread, web_server

ROOT = Path(__file__).resolve().parents[2]


class GatewayThread:
    """A real Gateway running `run()` on its own asyncio loop in a background thread."""

    def __init__(self, profile, **kwargs) -> None:
        self.gateway = Gateway(profile, **kwargs)
        self.web_port = profile.web.port
        self.modbus_port = profile.modbus.port
        self.loop: asyncio.AbstractEventLoop | None = None
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)

    async def _main(self) -> None:
        self.loop = asyncio.get_running_loop()
        await self.gateway.run()

    def __enter__(self) -> GatewayThread:
        self._thread.start()
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(self.url("/status"), timeout=1) as r:
                    if json.loads(r.read())["frames"] > 0:
                        return self
            except (OSError, urllib.error.URLError):
                pass
            time.sleep(0.1)
        raise AssertionError("the gateway did not serve /status with a processed frame within 20 s")

    def __exit__(self, *exc) -> None:
        loop = self.loop
        if loop is not None and loop.is_running():
            loop.call_soon_threadsafe(self.gateway.request_stop)
        self._thread.join(timeout=10)

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.web_port}{path}"

    def on_loop(self, fn):
        """Run fn() on the gateway's loop and return its result (state is owned by that loop)."""
        async def call():
            return fn()
        assert self.loop is not None
        return asyncio.run_coroutine_threadsafe(call(), self.loop).result(timeout=5)


def replay_profile(shared_data: Path, tmp_path: Path, *extra: str, path: str = "profiles/demo.yaml"):
    overrides = [f"web.port={free_port()}", f"modbus.port={free_port()}", "source.kind=replay",
                 f"source.replay.path={shared_data / 'lepton-background'}", "source.replay.loop=true",
                 f"logging.event_log={tmp_path / 'events.jsonl'}", *extra]
    return load_profile(ROOT / path if not Path(path).is_absolute() else path, overrides)


def http(method: str, url: str, body=None, headers=None, page: bool = True) -> tuple[int, bytes, dict]:
    """One request; a write carries what the page sends (JSON type, the X-Gateway-Client header) unless
    page=False."""
    data = json.dumps(body).encode() if isinstance(body, dict | list) else body
    sent = {**({"Content-Type": "application/json"} if data is not None else {}),
            **({"X-Gateway-Client": "test"} if page and method != "GET" else {}), **(headers or {})}
    req = urllib.request.Request(url, data=data, method=method, headers={k: v for k, v in sent.items() if v is not None})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as err:
        return err.code, err.read(), dict(err.headers)


@pytest.fixture
def running(shared_data, tmp_path):
    with GatewayThread(replay_profile(shared_data, tmp_path)) as gt:
        yield gt


# --- pure helpers -------------------------------------------------------------------------------------

def test_health_needs_a_publish_within_twice_the_frame_timeout():
    assert healthy(None, 0.5, 100.0) == (False, None)
    assert healthy(99.2, 0.5, 100.0)[0] is True
    assert healthy(98.9, 0.5, 100.0)[0] is False


def test_quantized_frame_keeps_min_and_max_and_survives_nan():
    import numpy as np
    px = np.array([[20.0, 30.0], [np.nan, 25.0]], dtype=np.float32)
    lo, hi, samples = quantize(px)
    values = struct.unpack("<4H", samples)
    assert (lo, hi) == (20.0, 30.0)
    assert values[0] == 0 and values[1] == 65535 and values[2] == 0
    assert abs(lo + values[3] / 65535 * (hi - lo) - 25.0) < 0.01


def test_live_message_header_is_padded_so_samples_are_16_bit_aligned():
    for header in ({"a": 1}, {"ab": 1}):
        msg = pack_live(header, b"\x01\x00")
        (n,) = struct.unpack_from("<I", msg)
        assert (4 + n) % 2 == 0
        assert json.loads(msg[4:4 + n]) == header and msg[4 + n:] == b"\x01\x00"


def test_profile_errors_are_split_into_key_paths():
    from gateway.profile import ProfileError
    err = ProfileError("zones[0].polygon: needs at least 3 points; zones[1].role: bad", "zone editor")
    assert error_list(err) == [{"path": "zones[0].polygon", "message": "needs at least 3 points"},
                               {"path": "zones[1].role", "message": "bad"}]


def test_event_filter_matches_kind_and_text():
    events = [{"ts": 1, "kind": "zone_entry", "zone": "robot"}, {"ts": 2, "kind": "state_change", "to": "RUN"},
              {"ts": 3, "kind": "zone_entry", "zone": "approach"}]
    assert [e["ts"] for e in filter_events(events, kind="zone_entry")] == [1, 3]
    assert [e["ts"] for e in filter_events(events, text="APPROACH")] == [3]
    assert [e["ts"] for e in filter_events(events, kind="zone_entry,state_change", limit=2)] == [2, 3]


def test_zone_outlines_scale_normalized_zones_and_presets_to_pixels():
    profile = load_profile(ROOT / "profiles/paper-quadrants.yaml")
    quads = zone_outlines(profile, 0, 80, 60)
    assert len(quads) == 4 and all(z["role"] == "protective" for z in quads)
    assert quads[3]["points"][2] == [80.0, 60.0]
    demo = zone_outlines(load_profile(ROOT / "profiles/demo.yaml"), 0, 160, 120)
    assert [z["name"] for z in demo] == ["robot", "approach", "workbench"]
    assert demo[0]["points"][0] == [95.0, 35.0]


def test_edited_zones_go_into_the_zone_set_that_the_index_names():
    from gateway.web.server import set_zones
    new = [{"name": "n", "role": "protective", "polygon": [[0, 0], [1, 0], [1, 1]]}]
    with_top = {"zones": [{"name": "a"}], "zone_sets": [{"name": "s1", "zones": []}, {"name": "s2", "zones": []}]}
    assert set_zones(json.loads(json.dumps(with_top)), 0, new)["zones"] == new
    assert set_zones(json.loads(json.dumps(with_top)), 2, new)["zone_sets"][1]["zones"] == new
    sets_only = {"zone_sets": [{"name": "s1", "zones": []}, {"name": "s2", "zones": []}]}
    out = set_zones(json.loads(json.dumps(sets_only)), 0, new)
    assert out["zone_sets"][0]["zones"] == new and "zones" not in out
    assert set_zones({}, 0, new) == {"zones": new}


# --- the page over a snapshot the test sets (no runtime) --------------------------------------------

def idle_profile(shared_data: Path, *extra: str):
    """A profile for a gateway that is built but not run (its source is a real recording)."""
    return load_profile(ROOT / "profiles/demo.yaml", [
        f"web.port={free_port()}", "modbus.enabled=false", "logging.event_log=''", "source.kind=replay",
        f"source.replay.path={shared_data / 'lepton-background'}", *extra])


def page_profile(*extra: str, path: Path = ROOT / "profiles/demo.yaml"):
    """demo.yaml on a free web port, nothing else listening: for a WebServer over a StaticView."""
    return load_profile(path, [f"web.port={free_port()}", "modbus.enabled=false", "logging.event_log=''", *extra])


def published(view, **stats) -> None:
    """The view says a telegram was published just now (healthz: healthy)."""
    import time as _time
    view.update(stats=LoopStats(last_publish=_time.monotonic() + 3600, **stats),
                telegram=Telegram(state=SafetyState.STOP, counter=1, reason="warming up"))


@pytest.fixture
def page():
    with ServerThread(web_server(page_profile())) as st:
        published(st.view, frames=10, fps=8.7)
        yield st


def test_healthz_is_503_and_health_command_fails_before_any_telegram(capsys):
    profile = page_profile()
    with ServerThread(web_server(profile)) as st:
        status, body, _ = http("GET", st.url("/healthz"))
        code = cli_main(["health", "--profile", str(ROOT / "profiles/demo.yaml"),
                         "--set", f"web.port={profile.web.port}"])
    assert status == 503 and json.loads(body)["healthy"] is False and json.loads(body)["state"] == "STOP"
    assert code == 1
    assert "unhealthy" in capsys.readouterr().err


def test_health_command_fails_when_nothing_listens(capsys):
    assert cli_main(["health", "--url", f"http://127.0.0.1:{free_port()}/healthz", "--timeout", "1"]) == 1
    assert "unreachable" in capsys.readouterr().err


def test_two_web_servers_keep_separate_metric_registries():
    profile = page_profile()
    assert web_server(profile).metrics.registry is not web_server(profile).metrics.registry


def test_the_publisher_table_builds_the_web_server_from_its_context(caplog):
    from gateway.events import EventLog
    from gateway.publisher import PUBLISHERS, PublisherContext, build_publishers
    from gateway.web.server import WebServer, WebStats
    from tests.web.view import Commands, StaticView
    profile = page_profile()
    view = StaticView(profile)
    context = PublisherContext(profile, Commands(view), EventLog(None), view)
    (server,) = build_publishers(context, {name: name == "web" for name in PUBLISHERS})
    assert isinstance(server, WebServer) and server.view is view and server.name == "web"
    assert server.stats() == WebStats() and server.linger_s() == 0.0
    server.apply_profile(profile.model_copy(update={"name": "renamed"}))  # zones etc. come from snapshots
    assert server.profile.name == "renamed" and not caplog.records
    moved = load_profile(ROOT / "profiles/demo.yaml", [f"web.port={free_port()}"])
    server.apply_profile(moved)  # host, port and token hold until a restart: said, not done silently
    assert "takes effect at the next start" in caplog.text and server.port == profile.web.port


def test_status_is_the_snapshot_and_the_web_servers_own_stats(page):
    status, body, _ = http("GET", page.url("/status"))
    data = json.loads(body)
    assert status == 200 and data["telegram"]["state"] == "STOP" and len(data["telegram"]["registers"]) == 28
    assert data["frames"] == 10 and data["fps"] == 8.7 and data["clients"] == 0 and data["degraded"] == []
    assert data["profile"]["crc32"] == f"{page.view.snap.profile.crc32():#010x}"
    assert data["publishers"]["web"]["requests"] >= 1 and data["teach"]["teaching"] is False


def test_metrics_read_the_snapshot_and_the_publishers_typed_stats(page):
    from gateway.web.server import WebStats
    page.view.stats["other"] = WebStats(requests=7, clients=2)  # any publisher's stats dataclass
    page.view.update(telegram=Telegram(state=SafetyState.RUN, zone_clear_bits=0b101, counter=2,
                                       zone_people=(0, 1, 0), processing_us=900))
    page.on_loop(lambda: page.server.publish(page.view.snap.telegram))
    status, body, headers = http("GET", page.url("/metrics"))
    assert status == 200 and headers["Content-Type"].startswith("text/plain")
    families = {f.name: f for f in text_string_to_metric_families(body.decode())}
    values = {(s.name, tuple(sorted(s.labels.items()))): s.value for f in families.values() for s in f.samples}
    assert values[("thermal_gateway_safety_state", ())] == 2 and values[("thermal_gateway_frames_total", ())] == 10
    assert values[("thermal_gateway_zone_clear", (("zone", "robot"),))] == 1
    assert values[("thermal_gateway_zone_clear", (("zone", "approach"),))] == 0
    assert values[("thermal_gateway_zone_people", (("zone", "approach"),))] == 1
    assert values[("thermal_gateway_other_requests", ())] == 7 and values[("thermal_gateway_other_clients", ())] == 2
    assert values[("thermal_gateway_web_requests", ())] >= 1
    assert values[("thermal_gateway_processing_seconds_count", ())] == 1  # the one processed frame's telegram


def test_live_websocket_sends_the_frame_the_telegram_and_the_zones(page):
    import aiohttp
    import numpy as np

    from gateway.frame import Frame
    rng = np.random.default_rng(3)
    now = [100.0]
    page.server.clock = lambda: now[0]

    def push(seq: int) -> None:
        pixels = (22 + rng.normal(0, 0.5, (120, 160))).astype(np.float32)
        page.view.update(frame=Frame(pixels=pixels, seq=seq, t=float(seq)))
        now[0] += 1.0
        page.server.publish(Telegram(state=SafetyState.RUN, zone_clear_bits=0b011, counter=seq))

    push(1)

    async def receive():
        async with aiohttp.ClientSession() as s, s.ws_connect(page.url("/ws")) as ws:
            messages = [await ws.receive_bytes(timeout=5)]
            for seq in (2, 3):
                page.on_loop(lambda seq=seq: push(seq))
                messages.append(await ws.receive_bytes(timeout=5))
        return messages

    messages = asyncio.run(receive())
    headers = []
    for m in messages:
        (n,) = struct.unpack_from("<I", m)
        headers.append(json.loads(m[4:4 + n]))
        assert len(m) - 4 - n == 2 * 160 * 120
    header = headers[-1]
    assert (header["w"], header["h"]) == (160, 120) and header["tmin"] < header["tmax"]
    assert header["state"] == "RUN" and header["counter"] == 3
    assert [(z["name"], z["clear"]) for z in header["zones"]] == [("robot", True), ("approach", True),
                                                                  ("workbench", False)]
    assert [h["seq"] for h in headers] == [1, 2, 3]  # the image updates
    deadline = time.monotonic() + 5
    while [e["kind"] for e in page.events.recent()].count("web_client") < 2 and time.monotonic() < deadline:
        time.sleep(0.02)  # the server sees the close on its own loop
    assert [e.get("action") for e in page.events.recent() if e["kind"] == "web_client"] == ["connected",
                                                                                          "disconnected"]


def test_events_json_and_csv_filter_by_kind(tmp_path):
    from gateway.events import EventLog
    events = EventLog(tmp_path / "events.jsonl")
    events.emit("startup", profile="demo")
    events.emit("profile_loaded", profile="demo", crc32="0x12345678")
    with ServerThread(web_server(page_profile(), events=events)) as st:
        status, body, _ = http("GET", st.url("/api/events?kind=profile_loaded"))
        data = json.loads(body)
        assert status == 200 and [e["kind"] for e in data["events"]] == ["profile_loaded"]
        assert {"startup", "profile_loaded"} <= set(data["kinds"])
        status, body, headers = http("GET", st.url("/events.csv?kind=startup"))
    lines = body.decode().splitlines()
    assert status == 200 and headers["Content-Type"].startswith("text/csv")
    assert lines[0].startswith("time,kind") and len(lines) == 2 and ",startup," in lines[1]


def test_minimum_distance_uses_the_measured_response_and_the_entered_stopping_time(page):
    page.view.update(stats=LoopStats(fps=8.0, processing_p99_us=2500.0))
    status, body, _ = http("GET", page.url("/api/min_distance?stopping_time_ms=300&plc_poll_ms=10&plc_cycle_ms=4"))
    r = json.loads(body)
    assert status == 200
    assert r["k_mm_s"] == 1600 and r["c_mm"] == 1200 and r["t2_s"] == 0.3  # parallel approach, H = 0
    assert r["frame_period_s"] == 0.125 and r["processing_p99_s"] == 0.0025  # the snapshot's figures
    t1 = 2 * 0.125 + 0.0025 + 0.010 + 0.004
    assert r["t1_s"] == pytest.approx(t1)
    assert r["s_mm"] == pytest.approx(1600 * (t1 + 0.3) + 1200)
    assert "not certified" in r["note"] or "non-certified" in r["note"]
    assert http("GET", page.url("/api/min_distance?stopping_time_ms=-5"))[0] == 400
    status, body, _ = http("GET", page.url("/api/min_distance?stopping_time_ms="))
    assert status == 400 and "stopping_time_s: required" in json.loads(body)["error"]  # empty is not 0
    assert http("GET", page.url("/api/min_distance?stopping_time_ms=300&height_mm=1200"))[0] == 400


def test_zone_editor_validates_with_key_paths_then_applies_logs_and_saves(tmp_path):
    profile_file = tmp_path / "cell.yaml"
    profile_file.write_text((ROOT / "profiles/demo.yaml").read_text())
    profile_file.chmod(0o640)
    with ServerThread(web_server(page_profile(path=profile_file), path=str(profile_file))) as st:
        bad = {"zones": [{"name": "robot", "role": "protective", "polygon": [[1, 1], [5, 5]]}]}
        status, body, _ = http("POST", st.url("/api/zones/validate"), bad)
        errors = json.loads(body)["errors"]
        assert status == 422 and errors[0]["path"] == "zones[0].polygon" and "3 points" in errors[0]["message"]

        zones = [{"name": "cell", "role": "protective", "polygon": [[10, 10], [150, 10], [150, 110], [10, 110]]}]
        status, body, _ = http("POST", st.url("/api/zones/validate"), {"zones": zones})
        proposal = json.loads(body)
        assert status == 200 and proposal["ok"] and proposal["crc32"] != proposal["current_crc32"]
        assert proposal["saves_to"] == str(profile_file)
        assert st.commands.applied == []  # validation alone changes nothing

        lost = proposal["lost"]  # robot, approach and workbench go: robot's protection is lost
        assert proposal["needs_confirmation"] and any("robot" in line for line in lost), lost
        for confirmation in (None, lost[:-1] + ["something else"]):
            status, body, _ = http("POST", st.url("/api/zones/apply"), {
                "proposal": proposal["proposal"], "crc32": proposal["crc32"], "confirm_lost": confirmation})
            assert status == 409 and json.loads(body)["lost"] == lost  # only the exact list applies it
        assert st.commands.applied == []
        status, body, _ = http("POST", st.url("/api/zones/apply"), {"proposal": proposal["proposal"],
                                                                     "crc32": proposal["crc32"],
                                                                     "confirm_lost": lost})
        applied = json.loads(body)
        assert status == 200 and applied["saved_to"] == str(profile_file)
        (new, origin), = st.commands.applied  # through GatewayCommands.apply_profile, once
        assert origin == "web" and [z.name for z in new.zones] == ["cell"]
        assert f"{new.crc32():#010x}" == proposal["crc32"]
        changed = [e for e in st.events.recent() if e["kind"] == "profile_changed"]
        assert changed and changed[-1]["crc32"] == proposal["crc32"] and changed[-1]["lost"] == lost
        robot = next(c for c in changed[-1]["changes"] if c.get("zone") == "robot")
        assert robot["before"]["polygon"][0] == [95.0, 35.0] and robot["after"] is None  # before/after geometry
        text = profile_file.read_text()
        assert "# Demo: a simulated Lepton 3.5 over a cobot cell" in text  # comments are kept
        saved = yaml.safe_load(text)
        assert saved["zones"] == [{"name": "cell", "role": "protective",
                                   "polygon": [[10, 10], [150, 10], [150, 110], [10, 110]]}]
        assert saved["fences"] and saved["modbus"]["port"] == 5020  # the rest of the file is kept as written

        assert profile_file.stat().st_mode & 0o777 == 0o640  # the file's mode is kept
        status, body, _ = http("POST", st.url("/api/zones/apply"), {"proposal": proposal["proposal"]})
        assert status == 409  # a proposal applies once
        _, body, _ = http("GET", st.url("/api/config"))
        assert [z["name"] for z in json.loads(body)["zones"]] == ["cell"]  # the page follows the snapshot


def test_a_refused_profile_is_answered_and_nothing_is_saved_or_logged(tmp_path):
    profile_file = tmp_path / "cell.yaml"
    profile_file.write_text((ROOT / "profiles/demo.yaml").read_text())
    server = web_server(page_profile(path=profile_file), path=str(profile_file), refuse_profile="a teach-in is running")
    with ServerThread(server) as st:
        zones = [{"name": "robot", "role": "protective", "polygon": [[90, 30], [150, 30], [150, 110], [90, 110]]}]
        _, body, _ = http("POST", st.url("/api/zones/validate"), {"zones": zones})
        proposal = json.loads(body)
        status, body, _ = http("POST", st.url("/api/zones/apply"), {"proposal": proposal["proposal"],
                                                                     "confirm_lost": proposal["lost"]})
        assert status == 422 and "a teach-in is running" in json.loads(body)["error"]
        assert not [e for e in st.events.recent() if e["kind"] == "profile_changed"]
    assert profile_file.read_text() == (ROOT / "profiles/demo.yaml").read_text()


def test_zone_editor_without_profile_file_applies_in_memory_and_says_so(page):
    zones = [{"name": "cell", "role": "protective", "polygon": [[10, 10], [150, 10], [80, 110]]}]
    _, body, _ = http("POST", page.url("/api/zones/validate"), {"zones": zones})
    proposal = json.loads(body)
    status, body, _ = http("POST", page.url("/api/zones/apply"), {"proposal": proposal["proposal"],
                                                                  "confirm_lost": proposal["lost"]})
    applied = json.loads(body)
    assert status == 200 and applied["saved_to"] is None and "in memory only" in applied["message"]


def test_malformed_requests_get_clear_errors_and_the_server_stays_up(page):
    status, body, _ = http("POST", page.url("/api/zones/validate"), b"{not json")
    assert status == 400 and b"JSON" in body
    status, body, _ = http("POST", page.url("/api/zones/validate"), {"zones": "nope"})
    assert status == 422 and json.loads(body)["errors"][0]["path"] == "zones"
    status, _, _ = http("POST", page.url("/api/zones/validate"), {"zones": [[1, 2]]})
    assert status == 422
    status, _, _ = http("POST", page.url("/api/zones/apply"), {"proposal": "deadbeef"})
    assert status == 409
    status, _, _ = http("GET", page.url("/api/events?limit=x"))
    assert status == 400
    status, _, _ = http("POST", page.url("/api/zones/validate"), {"zones": []},
                        headers={"Origin": "http://evil.example"})
    assert status == 403
    assert http("GET", page.url("/healthz"))[0] == 200


def test_a_token_makes_writes_need_it_and_reads_stay_open_on_loopback():
    zones = {"zones": [{"name": "a", "role": "protective", "polygon": [[0, 0], [60, 0], [60, 60]]}]}
    with ServerThread(web_server(page_profile("web.token=s3cret"))) as st:
        assert http("GET", st.url("/status"))[0] == 200
        _, body, _ = http("GET", st.url("/api/config"))
        assert json.loads(body)["can_write"] is False
        assert http("POST", st.url("/api/zones/validate"), zones)[0] == 403
        assert http("POST", st.url("/api/zones/validate"), zones, headers={"X-Gateway-Token": "wrong"})[0] == 403
        assert http("POST", st.url("/api/zones/validate"), zones,
                    headers={"Authorization": "Bearer s3cret"})[0] == 200
        _, body, _ = http("GET", st.url("/api/config"), headers={"X-Gateway-Token": "s3cret"})
        assert json.loads(body)["can_write"] is True


def test_off_loopback_every_request_needs_the_token():
    # The app of a server configured for 0.0.0.0 is served here on 127.0.0.1 only (no other address is used).
    from aiohttp.test_utils import TestClient, TestServer
    server = web_server(page_profile("web.host=0.0.0.0", "web.token=s3cret"))
    assert server.token_everywhere

    async def scenario():
        async with TestClient(TestServer(server.app, host="127.0.0.1")) as client:
            codes = [(await client.get(p)).status for p in ("/", "/status", "/metrics", "/events.csv", "/api/config")]
            local_health = (await client.get("/healthz")).status
            ok = (await client.get("/status", headers={"Authorization": "Bearer s3cret"})).status
            page = await client.get("/?token=s3cret")
            cookie_ok = (await client.get("/static/app.js")).status
            return codes, ok, page.status, cookie_ok, local_health

    codes, ok, page, cookie_ok, local_health = asyncio.run(scenario())
    assert codes == [401] * 5
    assert local_health == 503  # /healthz from this host's loopback needs no token (the Docker HEALTHCHECK)
    assert ok == 200 and page == 200 and cookie_ok == 200  # the page keeps the token in a same-site cookie


def test_health_command_sends_the_profile_token(tmp_path):
    from aiohttp.test_utils import TestServer
    server = web_server(page_profile("web.host=0.0.0.0", "web.token=s3cret"))
    published(server.view)
    profile_file = tmp_path / "p.yaml"
    profile_file.write_text(yaml.safe_dump({"web": {"host": "0.0.0.0", "token": "s3cret"}}))

    async def scenario():
        async with TestServer(server.app, host="127.0.0.1") as ts:
            url = f"http://127.0.0.1:{ts.port}/status"  # /status needs the token even from loopback
            loop = asyncio.get_running_loop()
            with_token = await loop.run_in_executor(
                None, cli_main, ["health", "--profile", str(profile_file), "--url", url])
            wrong = await loop.run_in_executor(
                None, cli_main, ["health", "--profile", str(profile_file), "--set", "web.token=wrong", "--url", url])
            return with_token, wrong

    assert asyncio.run(scenario()) == (0, 1)


def _eds_tpdo_objects():
    from gateway.fieldbus import eds, pdo
    od = eds.load_object_dictionary(0x20)
    return [[f"0x{e.index:04X}sub{e.subindex}" for e in pdo.read_map(od, "", 0x1800 + n, 0x1A00 + n).entries]
            for n in range(2)]


def test_integrator_view_shows_the_tpdo_mapping_of_the_eds_without_a_node(page):
    mapping = json.loads(http("GET", page.url("/api/canopen"))[1])  # CANopen disabled: mapping only
    assert mapping["available"] and not mapping["live"] and mapping["node_id"] == 0x20
    assert [[e["object"] for e in t["entries"]] for t in mapping["tpdos"]] == _eds_tpdo_objects()
    assert [t["name"] for t in mapping["tpdos"]] == ["TPDO1", "TPDO2"] and mapping["tpdos"][0]["payload"] is None


def test_integrator_view_decodes_the_payloads_of_the_canopen_stats(page):
    from gateway.fieldbus import pdo
    from gateway.fieldbus.canopen import CanopenStats
    from gateway.web.server import eds_tpdos
    tpdo1 = eds_tpdos(0x21)[0]
    payload = pdo.pack(tpdo1, lambda index, sub: index + sub, 0x21)  # with a valid check value
    page.view.stats["canopen"] = CanopenStats(node_id=0x21, nmt_state="OPERATIONAL",
                                              tpdo_payloads=(("TPDO1", payload.hex()), ("TPDO2", "")))
    mapping = json.loads(http("GET", page.url("/api/canopen"))[1])
    assert mapping["live"] and mapping["node_id"] == 0x21 and mapping["state"] == "OPERATIONAL"
    one, two = mapping["tpdos"]
    assert bytes.fromhex(one["payload"]) == payload and one["check_ok"] is True
    assert [e["value"] for e in one["entries"]] == list(pdo.unpack(tpdo1, payload).values())
    assert two["payload"] is None and all(e["value"] is None for e in two["entries"])  # not sent yet
    corrupt = bytes([payload[0] ^ 0xFF]) + payload[1:]
    short = payload[:-1]
    page.view.stats["canopen"] = CanopenStats(node_id=0x21, nmt_state="OPERATIONAL",
                                              tpdo_payloads=(("TPDO1", corrupt.hex()), ("TPDO2", short.hex())))
    one, two = json.loads(http("GET", page.url("/api/canopen"))[1])["tpdos"]
    if any(e.index == pdo.CHECK_INDEX for e in tpdo1.entries):
        assert one["check_ok"] is False  # what a controller would reject is shown as such
    if two["length"] > len(short):
        assert "values not decoded" in two["note"] and all(e["value"] is None for e in two["entries"])


def test_live_view_is_throttled_to_10_hz_but_a_new_stop_goes_out_at_once():
    from gateway.web.server import _LiveClient
    server = web_server(page_profile())
    now = [100.0]
    server.clock = lambda: now[0]
    client = _LiveClient(ws=None, can_write=False, transport=None)
    server._clients.add(client)
    run = Telegram(state=SafetyState.RUN, counter=1)
    for _ in range(9):  # 9 telegrams within 90 ms
        server.publish(run)
        now[0] += 0.01
    assert server.live_messages == 1
    server.publish(Telegram(state=SafetyState.STOP, fault_bits=1, counter=2))  # 90 ms after the last push
    assert server.live_messages == 2 and client.skipped == 1  # the client had not sent the first one yet
    now[0] += 0.11
    server.publish(Telegram(state=SafetyState.STOP, fault_bits=1, counter=3))
    assert server.live_messages == 3


# --- reset and teach-in from the page ------------------------------------------------------------------

def test_reset_button_answers_the_refusal_then_requests_the_reset_like_coil_0():
    refusal = ["a zone is not clear yet: robot"]
    with ServerThread(web_server(page_profile(), reset_refusal=lambda: refusal[0])) as st:
        status, body, _ = http("POST", st.url("/api/reset"), {})
        assert status == 409 and json.loads(body)["error"] == refusal[0]
        assert st.on_loop(st.commands.inbox.take).reset is False  # a refused reset requests nothing
        refusal[0] = ""
        status, body, _ = http("POST", st.url("/api/reset"), {})
        assert status == 202 and json.loads(body)["ok"]
        taken = st.on_loop(st.commands.inbox.take)
        assert taken.reset and taken.reset_source == "web"
        status, _, _ = http("POST", st.url("/api/reset"), b"", headers={"Content-Type": "text/plain"})
        assert status == 415  # a simple (form-like) request never resets


def test_teach_in_from_the_api_needs_confirmation_shows_progress_and_cancels():
    from gateway.view import TeachView
    refusal = ["the detector is warming up"]
    with ServerThread(web_server(page_profile(), teach_refusal=lambda: refusal[0])) as st:
        status, body, _ = http("POST", st.url("/api/teach"), {"action": "start"})
        assert status == 400 and "cell is empty" in json.loads(body)["error"]
        assert http("POST", st.url("/api/teach"), {"action": "dance"})[0] == 400
        status, body, _ = http("POST", st.url("/api/teach"), {"action": "start", "confirm_empty": True})
        assert status == 409 and json.loads(body)["error"] == refusal[0]
        refusal[0] = ""
        status, body, _ = http("POST", st.url("/api/teach"), {"action": "start", "confirm_empty": True})
        assert status == 202, body
        taken = st.on_loop(st.commands.inbox.take)
        assert (taken.teach, taken.teach_source) == ("start", "web")
        st.view.update(teach=TeachView(True, 10.0, 30.0, 7.5, {"mode": "optional", "teaching": True}))
        s = json.loads(http("GET", st.url("/status"))[1])
        assert s["teach"]["teaching"] and s["teach"]["progress"] == 0.25 and s["teach"]["total_s"] == 30
        assert http("POST", st.url("/api/teach"), {"action": "cancel"})[0] == 202
        assert st.on_loop(st.commands.inbox.take).teach == "cancel"
        st.view.update(teach=TeachView(False, None, 30.0, 0.0, {"mode": "optional", "teaching": False}))
        status, body, _ = http("POST", st.url("/api/teach"), {"action": "cancel"})
        assert status == 409 and "no teach-in" in json.loads(body)["error"]


def test_every_zone_set_and_the_fences_are_editable_and_validation_runs_the_layout_check(tmp_path):
    profile_file = tmp_path / "cell.yaml"
    text = (ROOT / "profiles/demo.yaml").read_text() + """
zone_sets:
  - name: loading  # the robot loads at the left
    zones:
      - {name: left, role: protective, polygon: [[5, 10], [60, 10], [60, 110], [5, 110]]}
      - {name: near, role: warning, polygon: [[0, 0], [80, 0], [80, 120], [0, 120]]}
"""
    profile_file.write_text(text)
    with ServerThread(web_server(page_profile(path=profile_file), path=str(profile_file))) as st:
        config = json.loads(http("GET", st.url("/api/config"))[1])
        assert [s["name"] for s in config["zone_sets"]] == ["default", "loading"] and config["zone_set"] == 0
        assert config["fences"] == [{"name": "cell-entry", "line": [[60.0, 0.0], [60.0, 120.0]]}]
        off_frame = [{"name": "left", "role": "protective", "polygon": [[300, 300], [400, 300], [400, 400]]}]
        status, body, _ = http("POST", st.url("/api/zones/validate"), {"zone_set": 1, "zones": off_frame})
        errors = json.loads(body)["errors"]
        assert status == 422 and "zone_sets[0].zones[0]" in errors[0]["path"], errors  # the key path of set 1
        assert http("POST", st.url("/api/zones/validate"), {"zone_set": 5, "zones": []})[0] == 422
        # only the warning zone of the inactive set moves, and the fence: no protection lost
        zones = [{"name": "left", "role": "protective", "polygon": [[5, 10], [60, 10], [60, 110], [5, 110]]},
                 {"name": "near", "role": "warning", "polygon": [[0, 0], [90, 0], [90, 120], [0, 120]]}]
        fences = [{"name": "cell-entry", "line": [[70, 0], [70, 120]]}]
        status, body, _ = http("POST", st.url("/api/zones/validate"), {"zone_set": 1, "zones": zones,
                                                                        "fences": fences})
        proposal = json.loads(body)
        assert status == 200 and proposal["lost"] == [] and not proposal["needs_confirmation"], proposal
        assert proposal["protective_changed"] is False
        assert http("POST", st.url("/api/zones/apply"), {"proposal": proposal["proposal"]})[0] == 200
        saved = yaml.safe_load(profile_file.read_text())
        assert saved["zone_sets"][0]["zones"][1]["polygon"][1] == [90, 0]
        assert saved["fences"] == [{"name": "cell-entry", "line": [[70, 0], [70, 120]]}]
        assert saved["zones"][0]["name"] == "robot"  # set 0 untouched
        assert "# the robot loads at the left" in profile_file.read_text()
        assert st.commands.applied[-1][0].fences[0].line[0] == (70.0, 0.0)
        st.view.update(active_zone_set=1)  # the safety logic switched sets: the page shows that one
        config = json.loads(http("GET", st.url("/api/config"))[1])
        assert config["zone_set"] == 1 and [z["name"] for z in config["zones"]] == ["left", "near"]


# --- end to end: a real gateway, for the wiring ------------------------------------------------------

def test_healthz_status_and_health_command_on_a_running_gateway(running, capsys):
    status, body, _ = http("GET", running.url("/healthz"))
    assert status == 200 and json.loads(body)["healthy"] is True
    assert cli_main(["health", "--url", running.url("/healthz")]) == 0
    assert "healthy" in capsys.readouterr().out
    status, body, _ = http("GET", running.url("/status"))
    data = json.loads(body)
    assert status == 200
    assert data["telegram"]["state"] in ("STOP", "SLOW", "RUN")
    assert len(data["telegram"]["registers"]) == 28
    assert data["frames"] > 0 and "dropped" in data and "web" in data["publishers"] and data["clients"] == 0
    assert [z["name"] for z in json.loads(http("GET", running.url("/api/config"))[1])["zones"]] == [
        "robot", "approach", "workbench"]


def test_metrics_expose_rates_state_faults_histogram_and_modbus_counters(running):
    from pymodbus.client import ModbusTcpClient
    client = ModbusTcpClient("127.0.0.1", port=running.modbus_port)
    assert client.connect()
    try:
        regs = client.read_input_registers(0, count=28, device_id=1)
        assert not regs.isError()
    finally:
        client.close()
    time.sleep(0.3)
    status, body, headers = http("GET", running.url("/metrics"))
    assert status == 200 and headers["Content-Type"].startswith("text/plain")
    families = {f.name: f for f in text_string_to_metric_families(body.decode())}
    for name in ("thermal_gateway_fps", "thermal_gateway_dropped_frames", "thermal_gateway_safety_state",
                 "thermal_gateway_fault_active", "thermal_gateway_processing_seconds", "thermal_gateway_frames"):
        assert name in families, name
    count = next(s.value for s in families["thermal_gateway_processing_seconds"].samples
                 if s.name.endswith("_count"))
    assert count > 0
    faults = {s.labels["fault"] for s in families["thermal_gateway_fault_active"].samples}
    assert {"no_frame", "camera_lost"} <= faults
    assert families["thermal_gateway_modbus_requests"].samples[0].value >= 1


def test_the_tpdo_view_is_live_when_the_canopen_node_runs(shared_data, tmp_path):
    profile = replay_profile(shared_data, tmp_path, "canopen.enabled=true", "canopen.interface=virtual",
                             f"canopen.channel=web-{free_port()}")
    with GatewayThread(profile) as gt:
        mapping = json.loads(http("GET", gt.url("/api/canopen"))[1])
        assert mapping["live"] and mapping["node_id"] == 0x20 and mapping["state"] == "PRE_OPERATIONAL"
        assert [[e["object"] for e in t["entries"]] for t in mapping["tpdos"]] == _eds_tpdo_objects()
        assert mapping["tpdos"][0]["payload"] is None  # pre-operational: no TPDO sent yet
        import canopen
        network = canopen.Network()  # a real canopen master on the same virtual bus starts the node
        network.connect(interface="virtual", channel=profile.canopen.channel)
        try:
            network.nmt.send_command(0x01)  # NMT start, all nodes
        finally:
            network.disconnect()
        deadline = time.monotonic() + 10
        while mapping["tpdos"][0]["payload"] is None and time.monotonic() < deadline:  # the first TPDO
            time.sleep(0.2)
            mapping = json.loads(http("GET", gt.url("/api/canopen"))[1])
        tpdo1 = mapping["tpdos"][0]
        assert mapping["state"] == "OPERATIONAL" and len(bytes.fromhex(tpdo1["payload"])) == tpdo1["length"]
        assert tpdo1["check_ok"] is True
        counter = next(e for e in tpdo1["entries"] if e["name"] == "Sequence counter")
        assert counter["value"] > 0
        config = json.loads(http("GET", gt.url("/api/config"))[1])
        assert config["canopen"]["live"] and "canopen_frames_sent" in http("GET", gt.url("/metrics"))[1].decode()


def test_health_command_against_a_gateway_process_like_the_docker_healthcheck(tmp_path, capsys):
    import signal
    import subprocess
    import sys
    web, modbus = free_port(), free_port()
    sets = ["--set", f"web.port={web}", "--set", f"modbus.port={modbus}",
            "--set", f"logging.event_log={tmp_path / 'events.jsonl'}"]
    health = ["health", "--profile", str(ROOT / "profiles/demo.yaml"), *sets, "--timeout", "1"]
    proc = subprocess.Popen([sys.executable, "-m", "gateway", "run", "--profile", "profiles/demo.yaml", *sets],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                if http("GET", f"http://127.0.0.1:{web}/healthz")[0] == 200:
                    break
            except OSError:
                pass
            time.sleep(0.2)
        assert cli_main(health) == 0, proc.poll()
        assert "healthy" in capsys.readouterr().out
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err[-2000:]
    assert cli_main(health) == 1 and "unreachable" in capsys.readouterr().err




def test_teach_command_drives_a_running_gateway_process(tmp_path, capsys):
    import hashlib
    import signal
    import subprocess
    import sys
    web, modbus = free_port(), free_port()
    token_file = tmp_path / "token"
    token_file.write_text("s3cret\n")
    sha = hashlib.sha256(b"s3cret").hexdigest()
    sets = ["--set", f"web.port={web}", "--set", f"modbus.port={modbus}", "--set", f"web.token_sha256={sha}",
            "--set", f"logging.event_log={tmp_path / 'events.jsonl'}", "--set", f"data_dir={tmp_path}"]
    proc = subprocess.Popen([sys.executable, "-m", "gateway", "run", "--profile", "profiles/demo.yaml", *sets],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    url = f"http://127.0.0.1:{web}"
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and proc.poll() is None:
            if http("GET", f"{url}/status")[0] == 200 if _listening(web) else False:
                break
            time.sleep(0.2)
        assert cli_main(["teach", "status", "--url", url]) == 0
        assert "teach-in: mode=optional teaching=False" in capsys.readouterr().out
        assert cli_main(["teach", "start", "--url", url, "--token-file", str(token_file)]) == 2
        assert "--confirm-empty" in capsys.readouterr().err
        assert cli_main(["teach", "start", "--url", url, "--confirm-empty"]) == 1  # no token: read-only
        assert "read-only" in capsys.readouterr().err
        deadline = time.monotonic() + 20
        while True:  # the gateway refuses while warming up, with its reason
            code = cli_main(["teach", "start", "--url", url, "--token-file", str(token_file), "--confirm-empty"])
            out, err = capsys.readouterr()
            if code == 0 or time.monotonic() > deadline:
                break
            assert "refused (HTTP 409)" in err
            time.sleep(0.3)
        assert code == 0 and "teach-in start requested" in out
        deadline = time.monotonic() + 10
        while "teaching=True" not in out and time.monotonic() < deadline:
            cli_main(["teach", "status", "--url", url])
            out = capsys.readouterr().out
        assert "teaching=True" in out and "state=STOP" in out
        assert cli_main(["teach", "cancel", "--url", url, "--token-file", str(token_file)]) == 0
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err[-2000:]
    assert cli_main(["teach", "status", "--url", url, "--timeout", "1"]) == 1


def _listening(port: int) -> bool:
    import socket
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0



# --- pure: ISO 13855, floor homography, Host names, token sources ------------------------------------

def test_iso13855_parallel_approach_c_t1_and_an_empty_stopping_time():
    from gateway import iso13855 as iso
    assert iso.intrusion_c_mm(0) == 1200 and iso.intrusion_c_mm(500) == 1000 and iso.intrusion_c_mm(1000) == 850
    assert iso.intrusion_c_mm(900) == 850  # 1200 - 360 = 840: at least 850
    with pytest.raises(iso.Iso13855Error, match="height_mm"):
        iso.intrusion_c_mm(1200)
    assert iso.response_time_s(0.115, 0.002, 0.010, 0.004) == pytest.approx(2 * 0.115 + 0.002 + 0.010 + 0.004)
    r = iso.minimum_distance(iso.Inputs(frame_period_s=0.115, processing_p99_s=0.002, stopping_time_s=0.3,
                                        plc_poll_s=0.01, plc_cycle_s=0.004, height_mm=0))
    assert r.s_mm == pytest.approx(1600 * (0.246 + 0.3) + 1200) and r.c_mm == 1200
    for bad in (None, float("nan"), -0.1, "0.3"):
        with pytest.raises(iso.Iso13855Error, match="stopping_time_s"):
            iso.minimum_distance(iso.Inputs(frame_period_s=0.115, processing_p99_s=0.002, stopping_time_s=bad))
    square = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]
    ok = iso.check_zone(square, (2.0, 2.0), 1900.0)
    assert ok["ok"] and ok["inside"] and ok["distance_mm"] == 2000.0
    short = iso.check_zone(square, (1.0, 2.0), 1900.0)
    assert not short["ok"] and short["shortfall_mm"] == 900.0 and "too close" in short["message"]
    outside = iso.check_zone(square, (5.0, 2.0), 100.0)
    assert not outside["ok"] and not outside["inside"] and "outside" in outside["message"]


def test_floor_homography_reproduces_gateway_geometry():
    from gateway.geometry import pixel_to_floor
    from gateway.profile import profile_from_dict
    from gateway.web.server import apply_homography, floor_homography
    assert floor_homography(profile_from_dict({}), (120, 160)) is None  # no mounting: pixels only
    for tilt in (0.0, 25.0, 50.0):
        profile = profile_from_dict({"mounting": {"height_m": 3.2, "tilt_deg": tilt}})
        hm = floor_homography(profile, (120, 160))
        assert hm is not None
        for x, y in ((0, 119), (80, 100), (159, 90), (40, 70)):
            try:
                expected = pixel_to_floor(profile.mounting, (120, 160), x, y)
            except ValueError:
                continue
            assert apply_homography(hm, x, y) == pytest.approx(expected, abs=1e-6)


def test_host_names_and_the_allow_list():
    from gateway.profile import WebConfig
    from gateway.web.server import allowed_host_names, host_allowed, host_name
    assert host_name("127.0.0.1:8080") == "127.0.0.1" and host_name("[::1]:8080") == "::1"
    assert host_name("Cell7.Plant.Example.") == "cell7.plant.example" and host_name("::1") == "::1"
    allowed = allowed_host_names(WebConfig(allowed_hosts=["cell7.plant.example"]))
    assert {"localhost", "127.0.0.1", "::1", "cell7.plant.example"} <= allowed
    assert not host_allowed("evil.example", allowed, wildcard_bind=False)
    assert not host_allowed("192.168.1.20", allowed, wildcard_bind=False)
    assert host_allowed("192.168.1.20", allowed, wildcard_bind=True)  # bound to every address: an IP literal
    assert not host_allowed("evil.example", allowed, wildcard_bind=True)  # but never a name it was not given


def test_token_sources_in_order_environment_file_digest_clear(tmp_path):
    import hashlib

    from gateway.profile import WebConfig
    from gateway.web.server import token_digest, token_secret
    sha = lambda t: hashlib.sha256(t.encode()).digest()  # noqa: E731
    f = tmp_path / "t"
    f.write_text("from-file\n")
    cfg = WebConfig(token="clear", token_sha256=sha("digest").hex(), token_file=str(f))
    assert token_digest(cfg, {"THERMAL_GATEWAY_TOKEN": "env"}) == sha("env")
    assert token_digest(cfg, {}) == sha("from-file") and token_secret(cfg, {}) == "from-file"
    assert token_digest(WebConfig(token="clear", token_sha256=sha("digest").hex()), {}) == sha("digest")
    assert token_secret(WebConfig(token_sha256=sha("digest").hex()), {}) == ""  # the digest cannot be sent
    assert token_digest(WebConfig(token="clear"), {}) == sha("clear") and token_digest(WebConfig(), {}) is None
