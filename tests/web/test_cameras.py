"""The web side of several cameras and cells (issue #15): /status, /metrics, the live view per camera, reset
per cell, teach-in and the zone editor per camera, over a StaticView of tests/web/two-cameras.yaml (two
cameras, two cells; tests/web/view.py) and, for the lists of a profile of today, over demo.yaml."""

from __future__ import annotations

import asyncio
import json
import struct
from pathlib import Path

import pytest
import yaml
from prometheus_client.parser import text_string_to_metric_families

from gateway.faults import Fault
from gateway.profile import load_profile
from gateway.telegram import Flag, SafetyState, Telegram
from gateway.view import TeachView
from tests.conftest import free_port
from tests.web.test_web import ROOT, http, page_profile, published
from tests.web.view import ServerThread, web_server

HERE = Path(__file__).resolve().parent
TWO = HERE / "two-cameras.yaml"


def two_profile(*extra: str, path: Path = TWO):
    return load_profile(path, [f"web.port={free_port()}", "modbus.enabled=false", "logging.event_log=''", *extra])


@pytest.fixture
def two():
    with ServerThread(web_server(two_profile())) as st:
        published(st.view, frames=20, fps=17.4)
        st.view.update_camera("left", fps=8.7, frames=10, frame_age_ms=40.0, ready=True)
        st.view.update_camera("right", fps=8.6, frames=9, dropped=2, fault_bits=int(Fault.FROZEN_STREAM),
                              serial="PT-0002")
        st.view.update_cell("cell-a", telegram=Telegram(state=SafetyState.RUN, zone_clear_bits=0b11, counter=5,
                                                        zone_people=(0, 0), frame_age_ms=40, fence_counts=((2, 1),),
                                                        cell=0))
        st.view.update_cell("cell-b", telegram=Telegram(
            state=SafetyState.STOP, fault_bits=int(Fault.FROZEN_STREAM), counter=7, people=1, zone_people=(1,),
            flags=int(Flag.WAITING_FOR_RESET), reason="camera right: frozen stream", cell=1))
        yield st


def samples(body: bytes) -> dict[tuple[str, tuple], float]:
    families = text_string_to_metric_families(body.decode())
    return {(s.name, tuple(sorted(s.labels.items()))): s.value for f in families for s in f.samples}


# --- a profile of today: one camera, one cell, in the same lists ---------------------------------------

def test_a_one_camera_profile_is_one_camera_and_one_cell_in_status_and_metrics():
    with ServerThread(web_server(page_profile())) as st:
        published(st.view, frames=10, fps=8.7, dropped=1)
        st.view.update(telegram=Telegram(state=SafetyState.SLOW, zone_clear_bits=0b101, counter=3,
                                         zone_people=(0, 1, 0), people=1, frame_age_ms=120))
        status = json.loads(http("GET", st.url("/status"))[1])
        body = http("GET", st.url("/metrics"))[1]
        # the one camera and cell answer to their names too, and to no other
        start = {"action": "start", "confirm_empty": True}
        assert http("POST", st.url("/api/teach"), {**start, "camera": "camera"})[0] == 202
        assert http("POST", st.url("/api/teach"), {**start, "camera": "left"})[0] == 404
        assert http("POST", st.url("/api/reset"), {"cell": "cell"})[0] == 202
        assert http("POST", st.url("/api/reset"), {"cell": 1})[0] == 404
        assert json.loads(http("GET", st.url("/api/config?camera=camera"))[1])["camera"] == "camera"
        assert http("GET", st.url("/ws?camera=left"))[0] == 404
        taken = st.on_loop(st.commands.inbox.take)  # one cell, one camera: the gateway's own commands
        assert taken.teach == "start" and taken.reset
    (camera,) = status["cameras"]
    assert camera["name"] == "camera" and camera["fps"] == 8.7 and camera["frames"] == 10 and camera["dropped"] == 1
    assert camera["cells"] == ["cell"] and camera["zone_set"] == 0 and camera["teach"]["teaching"] is False
    (cell,) = status["cells"]
    assert (cell["name"], cell["modbus_unit_id"], cell["canopen_node_id"]) == ("cell", 1, 0x20)
    assert cell["cameras"] == ["camera"] and cell["telegram"]["state"] == "SLOW"
    assert [z["name"] for z in cell["zones"]] == ["robot", "approach", "workbench"]
    values = samples(body)
    # today's series, unchanged, and the same figures per camera and per cell
    assert values[("thermal_gateway_safety_state", ())] == 1 == values[
        ("thermal_gateway_cell_safety_state", (("cell", "cell"),))]
    assert values[("thermal_gateway_fps", ())] == 8.7 == values[("thermal_gateway_camera_fps", (("camera", "camera"),))]
    assert values[("thermal_gateway_frames_total", ())] == 10 == values[
        ("thermal_gateway_camera_frames_total", (("camera", "camera"),))]
    assert values[("thermal_gateway_zone_clear", (("zone", "approach"),))] == 0 == values[
        ("thermal_gateway_cell_zone_clear", (("cell", "cell"), ("zone", "approach")))]
    assert values[("thermal_gateway_cell_people", (("cell", "cell"),))] == 1
    assert values[("thermal_gateway_cell_frame_age_seconds", (("cell", "cell"),))] == 0.12
    assert values[("thermal_gateway_cell_info", (("cameras", "camera"), ("canopen_node_id", "32"), ("cell", "cell"),
                                                 ("modbus_unit_id", "1")))] == 1


# --- two cameras, two cells ---------------------------------------------------------------------------

def test_status_lists_both_cameras_and_both_cells(two):
    status = json.loads(http("GET", two.url("/status"))[1])
    left, right = status["cameras"]
    assert (left["name"], left["fps"], left["cells"], left["ready"]) == ("left", 8.7, ["cell-a"], True)
    assert (right["name"], right["dropped"], right["faults"], right["serial"]) == ("right", 2, ["frozen_stream"],
                                                                                   "PT-0002")
    assert right["cells"] == ["cell-a", "cell-b"] and right["source_kind"] == "floor"
    a, b = status["cells"]
    assert (a["name"], a["modbus_unit_id"], a["canopen_node_id"], a["cameras"]) == ("cell-a", 1, 0x20,
                                                                                    ["left", "right"])
    assert (b["name"], b["modbus_unit_id"], b["canopen_node_id"], b["cameras"]) == ("cell-b", 2, 0x21, ["right"])
    assert a["telegram"]["state"] == "RUN" and b["telegram"]["state"] == "STOP"
    assert b["telegram"]["faults"] == ["frozen_stream"] and [z["name"] for z in b["zones"]] == ["bench"]
    assert status["telegram"]["state"] == "RUN"  # the single telegram is cell 0's, as in the snapshot


def test_metrics_have_a_series_per_camera_and_per_cell_and_keep_todays(two):
    body = http("GET", two.url("/metrics"))[1]
    values = samples(body)
    cam = lambda name: (("camera", name),)  # noqa: E731
    cell = lambda name: (("cell", name),)  # noqa: E731
    assert values[("thermal_gateway_camera_fps", cam("left"))] == 8.7
    assert values[("thermal_gateway_camera_fps", cam("right"))] == 8.6
    assert values[("thermal_gateway_camera_frame_age_seconds", cam("left"))] == 0.04
    assert values[("thermal_gateway_camera_dropped_frames_total", cam("right"))] == 2
    assert values[("thermal_gateway_camera_frames_total", cam("left"))] == 10
    assert values[("thermal_gateway_camera_fault_bits", cam("right"))] == int(Fault.FROZEN_STREAM)
    assert values[("thermal_gateway_camera_fault_bits", cam("left"))] == 0
    assert values[("thermal_gateway_camera_ready", cam("left"))] == 1
    assert values[("thermal_gateway_camera_info", (("camera", "right"), ("cells", "cell-a,cell-b"),
                                                   ("serial", "PT-0002"), ("source_kind", "floor")))] == 1
    assert values[("thermal_gateway_cell_safety_state", cell("cell-a"))] == 2
    assert values[("thermal_gateway_cell_safety_state", cell("cell-b"))] == 0
    assert values[("thermal_gateway_cell_state", (("cell", "cell-b"), ("state", "STOP")))] == 1
    assert values[("thermal_gateway_cell_state", (("cell", "cell-b"), ("state", "RUN")))] == 0
    assert values[("thermal_gateway_cell_fault_bits", cell("cell-b"))] == int(Fault.FROZEN_STREAM)
    assert values[("thermal_gateway_cell_fault_bits", cell("cell-a"))] == 0
    assert values[("thermal_gateway_cell_people", cell("cell-b"))] == 1
    assert values[("thermal_gateway_cell_zone_clear", (("cell", "cell-a"), ("zone", "robot")))] == 1
    assert values[("thermal_gateway_cell_zone_clear", (("cell", "cell-b"), ("zone", "bench")))] == 0
    assert values[("thermal_gateway_cell_zone_people", (("cell", "cell-b"), ("zone", "bench")))] == 1
    # today's names keep one unlabelled series each (cell 0 / the whole loop)
    assert values[("thermal_gateway_safety_state", ())] == 2 and values[("thermal_gateway_fps", ())] == 17.4
    text = body.decode()
    for name in ("thermal_gateway_safety_state", "thermal_gateway_fault_bits", "thermal_gateway_people",
                 "thermal_gateway_frame_age_seconds", "thermal_gateway_fps"):
        assert len([line for line in text.splitlines() if line.split(" ")[0] == name]) == 1, name


def live_header(message: bytes) -> dict:
    (n,) = struct.unpack_from("<I", message)
    return json.loads(message[4:4 + n])


def test_the_live_view_is_per_camera_with_every_cells_banner(two):
    import aiohttp

    async def first(path: str) -> dict:
        async with aiohttp.ClientSession() as s, s.ws_connect(two.url(path)) as ws:
            return live_header(await ws.receive_bytes(timeout=5))

    left, right, default = (asyncio.run(first(p)) for p in ("/ws?camera=left", "/ws?camera=right", "/ws"))
    assert left["camera"]["name"] == "left" and right["camera"]["name"] == "right"
    assert default["camera"]["name"] == "left"  # no camera named: the first
    assert [z["name"] for z in left["zones"]] == ["robot", "approach"]
    assert [z["name"] for z in right["zones"]] == ["robot", "bench"]
    # a camera zone in the state of the cell zones made of it: right's robot is in cell-a (clear), its bench
    # is cell-b's (occupied)
    assert [(z["clear"], z["people"]) for z in right["zones"]] == [(True, 0), (False, 1)]
    assert left["state"] == "RUN" and left["cell"] == "cell-a"  # the banner of the cell it covers first
    assert [(c["name"], c["state"], c["modbus_unit_id"]) for c in right["cells"]] == [("cell-a", "RUN", 1),
                                                                                     ("cell-b", "STOP", 2)]
    assert right["cells"][1]["flags"] == ["waiting_for_reset"] and right["cells"][1]["reason"].startswith("camera")
    assert right["camera"]["faults"] == ["frozen_stream"] and right["fps"] == 8.6
    assert left["fences"] == [{"name": "entry", "line": [[30.0, 0.0], [30.0, 120.0]], "counts": [2, 1]}]
    assert right["fences"] == []
    assert http("GET", two.url("/ws?camera=nope"))[0] == 404


def test_a_cells_telegram_moves_the_images_of_its_cameras_and_a_new_stop_every_camera():
    from gateway.web.server import _LiveClient
    server = web_server(two_profile())
    now = [100.0]
    server.clock = lambda: now[0]
    left = _LiveClient(ws=None, can_write=False, transport=None, camera="left")
    right = _LiveClient(ws=None, can_write=False, transport=None, camera="right")
    server._clients.update({left, right})
    b = Telegram(state=SafetyState.STOP, counter=1, cell=1)
    server.publish(b)  # cell-b's first telegram: a state not shown yet, on both cameras
    assert (left.pending is not None, right.pending is not None) == (True, True)
    left.pending = right.pending = None
    now[0] += 0.2
    server.publish(Telegram(state=SafetyState.STOP, counter=2, cell=1))  # same state: only right sees cell-b
    assert left.pending is None and right.pending is not None
    right.pending = None
    now[0] += 0.2
    server.publish(Telegram(state=SafetyState.RUN, counter=1, cell=0))  # cell-a: both its cameras
    assert left.pending is not None and right.pending is not None
    assert live_header(right.pending)["cells"][0]["state"] == "RUN"


def test_reset_goes_to_the_cell_it_names(two):
    cmd = two.commands
    cmd.refusals["cell-a"] = "cell-a is not waiting for a reset"
    status, body, _ = http("POST", two.url("/api/reset"), {})
    assert status == 400 and "name the one to reset" in json.loads(body)["error"]
    assert "cell-a, cell-b" in json.loads(body)["error"]
    status, body, _ = http("POST", two.url("/api/reset"), {"cell": "nope"})
    assert status == 404 and json.loads(body)["error"].startswith("cell: no cell 'nope'")
    status, body, _ = http("POST", two.url("/api/reset"), {"cell": "cell-a"})
    assert status == 409 and json.loads(body)["error"] == "cell-a is not waiting for a reset"
    status, body, _ = http("POST", two.url("/api/reset"), {"cell": "cell-b"})
    assert status == 202 and json.loads(body)["cell"] == "cell-b"
    taken = [two.on_loop(c.inbox.take) for c in cmd.cell_commands]
    assert [t.reset for t in taken] == [False, True] and taken[1].reset_source == "web"
    assert http("POST", two.url("/api/reset"), {"cell": 1})[0] == 202  # by index too
    assert two.on_loop(cmd.cell_commands[1].inbox.take).reset
    assert not two.on_loop(cmd.inbox.take).reset  # nothing for "the gateway" as a whole


def test_teach_in_goes_to_the_camera_it_names(two):
    cmd = two.commands
    start = {"action": "start", "confirm_empty": True}
    status, body, _ = http("POST", two.url("/api/teach"), start)
    assert status == 400 and "name the one to teach" in json.loads(body)["error"]
    assert http("POST", two.url("/api/teach"), {**start, "camera": "nope"})[0] == 404
    cmd.refusals["left"] = "camera left: the detector is warming up"
    status, body, _ = http("POST", two.url("/api/teach"), {**start, "camera": "left"})
    assert status == 409 and json.loads(body)["error"] == "camera left: the detector is warming up"
    status, body, _ = http("POST", two.url("/api/teach"), {**start, "camera": "right"})
    assert status == 202 and json.loads(body)["camera"] == "right"
    taken = {name: two.on_loop(c.inbox.take) for name, c in cmd.camera_commands.items()}
    assert (taken["left"].teach, taken["right"].teach, taken["right"].teach_source) == (None, "start", "web")
    status, body, _ = http("POST", two.url("/api/teach"), {"action": "cancel", "camera": "right"})
    assert status == 409 and "no teach-in" in json.loads(body)["error"]  # right's own teach-in is not running
    two.view.update_camera("right", teach=TeachView(True, 1.0, 30.0, 15.0, {"mode": "optional"}))
    assert http("POST", two.url("/api/teach"), {"action": "cancel", "camera": "right"})[0] == 202
    assert two.on_loop(cmd.camera_commands["right"].inbox.take).teach == "cancel"
    status = json.loads(http("GET", two.url("/status"))[1])
    assert [c["teach"]["teaching"] for c in status["cameras"]] == [False, True]
    assert status["cameras"][1]["teach"]["progress"] == 0.5


def test_config_is_per_camera(two):
    left = json.loads(http("GET", two.url("/api/config"))[1])
    right = json.loads(http("GET", two.url("/api/config?camera=right"))[1])
    assert left["camera"] == "left" and right["camera"] == "right"
    assert [c["name"] for c in left["cameras"]] == ["left", "right"] and left["cameras"][1]["cells"] == [
        "cell-a", "cell-b"]
    assert [(c["name"], c["modbus_unit_id"], [z["name"] for z in c["zones"]]) for c in right["cells"]] == [
        ("cell-a", 1, ["robot", "approach"]), ("cell-b", 2, ["bench"])]
    assert [z["name"] for z in left["zone_sets"][0]["zones"]] == ["robot", "approach"]
    assert [z["name"] for z in right["zone_sets"][0]["zones"]] == ["robot", "bench"]
    assert left["fences"] == [{"name": "entry", "line": [[30.0, 0.0], [30.0, 120.0]]}] and right["fences"] == []
    assert right["iso13855"]["frame_period_s"] == pytest.approx(1 / 8.6)
    status, body, _ = http("GET", two.url("/api/config?camera=nope"))
    assert status == 404 and "cameras: left, right" in json.loads(body)["error"]


def test_the_tpdo_view_is_per_cell_node(two):
    from gateway.fieldbus.canopen import CanopenStats
    b = json.loads(http("GET", two.url("/api/canopen?cell=cell-b"))[1])
    assert (b["cell"], b["node_id"], b["live"]) == ("cell-b", 0x21, False)  # CANopen off: the EDS mapping
    a = json.loads(http("GET", two.url("/api/canopen"))[1])
    assert (a["cell"], a["node_id"]) == ("cell-a", 0x20)
    assert http("GET", two.url("/api/canopen?cell=nope"))[0] == 404
    nodes = (CanopenStats(cell=0, node_id=0x20, nmt_state="PRE_OPERATIONAL"),
             CanopenStats(cell=1, node_id=0x21, nmt_state="OPERATIONAL", tpdo_payloads=(("TPDO1", ""),)))
    two.view.stats["canopen"] = CanopenStats(node_id=0x20, nodes=nodes)
    b = json.loads(http("GET", two.url("/api/canopen?cell=cell-b"))[1])
    assert (b["live"], b["node_id"], b["state"]) == (True, 0x21, "OPERATIONAL")
    config = json.loads(http("GET", two.url("/api/config?camera=right"))[1])
    assert config["canopen"]["cell"] == "cell-a" and config["canopen"]["state"] == "PRE_OPERATIONAL"


def test_the_zone_editor_edits_one_cameras_zones_and_saves_them_in_its_section(tmp_path):
    profile_file = tmp_path / "two.yaml"
    profile_file.write_text(TWO.read_text())
    with ServerThread(web_server(two_profile(path=profile_file), path=str(profile_file))) as st:
        bench = {"name": "bench", "role": "protective", "polygon": [[100, 20], [155, 20], [155, 100], [100, 100]]}
        robot = {"name": "robot", "role": "protective", "polygon": [[0, 35], [60, 35], [60, 95], [0, 95]]}
        status, body, _ = http("POST", st.url("/api/zones/validate"), {"zones": [robot, bench]})
        assert status == 400 and "name the one to edit" in json.loads(body)["errors"][0]["message"]
        bad = {"camera": "right", "zones": [robot, {**bench, "polygon": [[1, 1], [2, 2]]}]}
        status, body, _ = http("POST", st.url("/api/zones/validate"), bad)
        assert status == 422 and json.loads(body)["errors"][0]["path"] == "cameras[1].zones[1].polygon"
        renamed = {"camera": "right", "zones": [robot, {**bench, "name": "table"}]}  # cell-b names 'bench'
        status, body, _ = http("POST", st.url("/api/zones/validate"), renamed)
        errors = json.loads(body)["errors"]
        assert status == 422 and errors[0]["path"].startswith("cells[1].zone_sets[0].zones[0].cameras[0].zone"), errors
        off = {"camera": "right", "zones": [robot, {**bench, "polygon": [[300, 20], [400, 20], [400, 100]]}]}
        status, body, _ = http("POST", st.url("/api/zones/validate"), off)  # the layout check on its frames
        errors = json.loads(body)["errors"]
        assert status == 422 and errors[0]["path"].startswith("cameras[1].zones[1]"), errors
        status, body, _ = http("POST", st.url("/api/zones/validate"), {"camera": "right", "zones": [robot, bench]})
        proposal = json.loads(body)
        assert status == 200 and proposal["camera"] == "right" and proposal["lost"] == [], proposal
        status, body, _ = http("POST", st.url("/api/zones/apply"), {"proposal": proposal["proposal"]})
        assert status == 200 and json.loads(body)["saved_to"] == str(profile_file)
        (new, origin), = st.commands.applied  # through GatewayCommands.apply_profile, once
        assert origin == "web" and new.cameras[1].zones[1].polygon[1] == (155.0, 20.0)
        assert new.cameras[0] == st.commands.applied[0][0].cameras[0]
        assert new.cameras[0].zones[0].rect == (95, 35, 160, 95)  # the other camera as it was
        changed = [e for e in st.events.recent() if e["kind"] == "profile_changed"][-1]
        assert changed["camera"] == "right" and changed["zones"] == ["robot", "bench"]
        saved = yaml.safe_load(profile_file.read_text())
        assert saved["cameras"][1]["zones"][1]["polygon"] == [[100, 20], [155, 20], [155, 100], [100, 100]]
        assert saved["cameras"][0]["zones"][0]["rect"] == [95, 35, 160, 95]  # left untouched
        assert "# Two cameras over one floor" in profile_file.read_text()  # comments kept
        right = json.loads(http("GET", st.url("/api/config?camera=right"))[1])
        assert right["zone_sets"][0]["zones"][1]["points"][1] == [155.0, 20.0]  # the page follows the snapshot
        # right's robot removed: cell-a's robot is made of it, so the profile is refused naming that reference
        status, body, _ = http("POST", st.url("/api/zones/validate"), {"camera": "right", "zones": [bench]})
        errors = json.loads(body)["errors"]
        assert status == 422 and errors[0]["path"] == "cells[0].zone_sets[0].zones[0].cameras[1].zone", errors
        # right's bench a warning zone: cell-b, made of it alone, would have no protective zone
        status, body, _ = http("POST", st.url("/api/zones/validate"), {"camera": "right", "zones": [
            robot, {**bench, "role": "warning"}]})
        errors = json.loads(body)["errors"]
        assert status == 422 and errors[0]["path"] == "cells[1].zone_sets[0].zones", errors
        # right's bench made smaller: the protection it loses is listed and must be confirmed exactly
        small = {**bench, "polygon": [[120, 40], [150, 40], [150, 100], [120, 100]]}
        status, body, _ = http("POST", st.url("/api/zones/validate"), {"camera": "right", "zones": [robot, small]})
        proposal = json.loads(body)
        assert status == 200 and proposal["lost"] and any("bench" in line for line in proposal["lost"]), proposal
        assert http("POST", st.url("/api/zones/apply"), {"proposal": proposal["proposal"]})[0] == 409
        assert http("POST", st.url("/api/zones/apply"), {"proposal": proposal["proposal"],
                                                         "confirm_lost": proposal["lost"]})[0] == 200
        assert len(st.commands.applied) == 2


# --- end to end: a real Gateway running profiles/demo-two-cameras.yaml ---------------------------------

def test_a_running_two_camera_gateway_serves_both_cameras_and_cells(tmp_path):
    import aiohttp

    from tests.web.test_web import GatewayThread
    profile = load_profile(ROOT / "profiles/demo-two-cameras.yaml", [
        f"web.port={free_port()}", f"modbus.port={free_port()}", "canopen.enabled=false",
        f"logging.event_log={tmp_path / 'events.jsonl'}", f"data_dir={tmp_path}"])
    with GatewayThread(profile) as gt:
        status = json.loads(http("GET", gt.url("/status"))[1])
        assert [c["name"] for c in status["cameras"]] == ["left", "right"]
        assert [c["cells"] for c in status["cameras"]] == [["robot-cell", "loading"], ["robot-cell"]]
        assert [(c["name"], c["modbus_unit_id"], c["canopen_node_id"]) for c in status["cells"]] == [
            ("robot-cell", 1, 32), ("loading", 2, 33)]
        values = samples(http("GET", gt.url("/metrics"))[1])
        for name in ("left", "right"):
            assert ("thermal_gateway_camera_fps", (("camera", name),)) in values
        assert ("thermal_gateway_cell_zone_clear", (("cell", "loading"), ("zone", "station"))) in values
        assert ("thermal_gateway_safety_state", ()) in values  # today's series are there too

        async def with_image(path: str) -> dict:
            async with aiohttp.ClientSession() as s, s.ws_connect(gt.url(path)) as ws:
                for _ in range(50):  # the camera's first frame may still be on its way
                    header = live_header(await ws.receive_bytes(timeout=5))
                    if header["w"]:
                        return header
            raise AssertionError("no live message with an image of the camera")

        right = asyncio.run(with_image("/ws?camera=right"))
        assert right["camera"]["name"] == "right" and (right["w"], right["h"]) == (160, 120)
        assert [z["name"] for z in right["zones"]] == ["robot", "approach"]
        assert [c["name"] for c in right["cells"]] == ["robot-cell", "loading"]
        status, body, _ = http("POST", gt.url("/api/reset"), {"cell": "loading"})
        assert status in (202, 409) and json.loads(body)["cell"] == "loading", body  # the cell's own answer
        status, body, _ = http("POST", gt.url("/api/teach"), {"action": "cancel", "camera": "right"})
        assert status == 409 and "no teach-in" in json.loads(body)["error"]
        config = json.loads(http("GET", gt.url("/api/config?camera=right"))[1])
        zones = [{"name": z["name"], "role": z["role"], "polygon": z["points"]} for z in config["zone_sets"][0]["zones"]]
        zones[1]["polygon"][0] = [20.0, 5.0]  # right's approach (warning) a little larger: nothing lost
        status, body, _ = http("POST", gt.url("/api/zones/validate"), {"camera": "right", "zones": zones})
        proposal = json.loads(body)
        assert status == 200 and proposal["lost"] == [], proposal
        status, body, _ = http("POST", gt.url("/api/zones/apply"), {"proposal": proposal["proposal"]})
        assert status == 200, body
        status = json.loads(http("GET", gt.url("/status"))[1])
        assert status["profile"]["crc32"] == proposal["crc32"]  # the running gateway took it
        right = json.loads(http("GET", gt.url("/api/config?camera=right"))[1])
        assert right["zones"][1]["points"][0] == [20.0, 5.0]
