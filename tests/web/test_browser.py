"""The commissioning page in headless Chromium (Debian's /usr/bin/chromium, no browser download).

A real Gateway serves the page on 127.0.0.1; every request the page makes is recorded and anything not on
127.0.0.1 is aborted (and fails the test), so the page is shown to work without internet. Screenshots go to
artifacts/ at the repo root.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from urllib.parse import urlparse

import pytest

from gateway.profile import load_profile
from tests.conftest import free_port, missing, require_tool
from tests.web.test_web import ROOT, GatewayThread, http, replay_profile

ARTIFACTS = ROOT / "artifacts"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def browser():
    chromium = require_tool("chromium")
    try:
        from playwright import sync_api
    except ImportError:
        missing("the Python package playwright")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        yield b
        b.close()


class OfflinePage:
    """A browser page that records every URL it asks for and aborts any that is not on 127.0.0.1."""

    def __init__(self, browser, base: str, viewport: tuple[int, int] = (1024, 768), touch: bool = False) -> None:
        self.context = browser.new_context(viewport={"width": viewport[0], "height": viewport[1]},
                                           has_touch=touch, is_mobile=touch)
        self.page = self.context.new_page()
        self.base = base
        self.urls: list[str] = []
        self.errors: list[str] = []
        self.page.on("pageerror", lambda err: self.errors.append(str(err)))
        self.page.on("websocket", lambda ws: self.urls.append(ws.url))
        self.context.route("**/*", self._route)

    def _route(self, route) -> None:
        url = route.request.url
        self.urls.append(url)
        if urlparse(url).hostname == "127.0.0.1":
            route.continue_()
        else:
            route.abort()

    def offsite(self) -> list[str]:
        return [u for u in self.urls if urlparse(u).hostname != "127.0.0.1"]

    def screenshot(self, name: str) -> Path:
        ARTIFACTS.mkdir(exist_ok=True)
        path = ARTIFACTS / name
        self.page.screenshot(path=str(path), full_page=True)
        return path

    def close(self) -> None:
        self.context.close()


def wait_for(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def test_page_loads_offline_shows_the_live_image_and_is_read_only_without_token(browser, shared_data, tmp_path):
    profile = replay_profile(shared_data, tmp_path, "web.token=s3cret")
    with GatewayThread(profile) as gt:
        op = OfflinePage(browser, gt.url(""))
        try:
            page = op.page
            page.goto(gt.url("/"))
            page.wait_for_function("window.gatewayPage && window.gatewayPage.frames >= 2", timeout=10000)
            first = page.evaluate("window.gatewayPage.live.seq")
            page.wait_for_function(f"window.gatewayPage.live.seq !== {first}", timeout=10000)
            # the canvas shows an image: not all one colour
            colours = page.evaluate("""() => {
                const c = document.getElementById('thermal').getContext('2d');
                const d = c.getImageData(0, 0, 640, 480).data, seen = new Set();
                for (let i = 0; i < d.length; i += 4 * 97) seen.add(d[i] << 16 | d[i + 1] << 8 | d[i + 2]);
                return seen.size; }""")
            assert colours > 20
            assert page.text_content("#state") in ("STOP", "SLOW", "RUN")
            assert "not certified" in page.text_content("#honest")
            assert page.text_content("#access") == "read-only"
            assert page.is_disabled("#edit-start")
            rows = page.eval_on_selector_all("#zone-table tbody tr", "rs => rs.map(r => r.dataset.zone)")
            assert rows == ["robot", "approach", "workbench"]
            page.mouse.move(*centre_of(page, "#thermal"))
            assert "°C at (" in page.text_content("#pointer")
            page.click("button[data-tab=integrator]")
            names = page.eval_on_selector_all("#mb-table tbody tr td:nth-child(2)", "tds => tds.map(t => t.textContent)")
            from gateway.telegram import STATUS_BLOCK
            assert names == [f.name for f in STATUS_BLOCK]
            page.click("button[data-tab=iso]")
            page.wait_for_function("document.getElementById('iso-result').textContent.includes('stopping_time_s: required')")
            page.fill("#iso-stop", "300")
            page.click("#iso-calc")
            page.wait_for_function("document.getElementById('iso-result').textContent.includes('S = K')")
            assert "1200 mm" in page.text_content("#iso-result")  # the parallel approach's C for H = 0
            assert "not certified" in page.text_content("#tab-iso")
            page.click("button[data-tab=events]")
            page.wait_for_function("document.querySelectorAll('#ev-table tbody tr').length > 0", timeout=5000)
            assert page.eval_on_selector_all("#fence-table tbody tr", "rs => rs.map(r => r.dataset.fence)") == [
                "cell-entry"]
            gt.on_loop(lambda: [gt.gateway.events.emit("zone_entry", zone="robot", track=i) for i in range(120)])
            page.click("#ev-refresh")
            page.wait_for_function("document.getElementById('ev-page').textContent.startsWith('1–50 of ')")
            assert page.eval_on_selector_all("#ev-table tbody tr", "rs => rs.length") == 50
            # the zone column (the running demo may log other kinds in between: look at the zone entries)
            cells = page.eval_on_selector_all(
                "#ev-table tbody tr", "rs => rs.map(r => [r.children[1].textContent, r.children[2].textContent])")
            entries = [zone for kind, zone in cells if kind == "zone_entry"]
            assert entries and set(entries) == {"robot"}
            page.click("#ev-older")
            page.wait_for_function("document.getElementById('ev-page').textContent.startsWith('51–100 of ')")
            page.select_option("#ev-kind", "startup")
            page.wait_for_function("document.getElementById('ev-page').textContent === '1–1 of 1 (newest first)'")
            first_time = page.text_content("#ev-table tbody tr td")
            assert "T" not in first_time and len(first_time) == 23  # local time, not ISO UTC
            assert page.is_hidden("#reset")  # restart auto: never waiting for a reset
            assert page.get_attribute("link[rel=icon]", "href") == "/favicon.ico"
            status, _, headers = http("GET", gt.url("/favicon.ico"))  # (Playwright does not route favicon requests)
            assert status == 200 and headers["Content-Type"] == "image/svg+xml"
            op.screenshot("web-live-readonly.png")
            page.fill("#token", "s3cret")
            page.click("#token-apply")
            page.wait_for_function("document.getElementById('access').textContent === 'editing allowed'")
            assert not page.is_disabled("#edit-start")
            assert op.errors == []
            assert op.offsite() == []
            assert any(u.startswith("ws://127.0.0.1") for u in op.urls)
        finally:
            op.close()


def centre_of(page, selector: str) -> tuple[float, float]:
    box = page.locator(selector).bounding_box()
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def image_to_screen(page, w: int = 160, h: int = 120):
    """(image pixel x, y) -> the page's screen position on the live image as it is laid out now."""
    box = page.locator("#thermal").bounding_box()
    return lambda x, y: (box["x"] + x / w * box["width"], box["y"] + y / h * box["height"])


def click_image(page, x: float, y: float, w: int = 160, h: int = 120) -> None:
    """Click the live image at image pixel (x, y)."""
    page.mouse.click(*image_to_screen(page, w, h)(x, y))


def test_editor_shows_validation_errors_with_key_paths(browser, shared_data, tmp_path):
    with GatewayThread(replay_profile(shared_data, tmp_path)) as gt:
        op = OfflinePage(browser, gt.url(""))
        try:
            page = op.page
            page.goto(gt.url("/"))
            page.wait_for_function("window.gatewayPage && window.gatewayPage.frames >= 1", timeout=10000)
            page.click("#edit-start")
            page.click("#zone-new")
            click_image(page, 10, 10)
            click_image(page, 30, 10)
            page.click("#zone-finish")
            page.fill("#zone-name", "robot")  # a name already used, and only two points
            page.click("#validate")
            page.wait_for_function("document.getElementById('editor-result').className.includes('error')")
            text = page.text_content("#editor-result")
            assert "zones[3].polygon" in text and "3 points" in text
            assert page.is_disabled("#apply")
            op.screenshot("web-editor-error.png")
            # drag the first corner of 'robot' (rect 95,35 - 145,95) to (90, 30)
            page.click("#zone-delete")  # the unfinished zone
            to_screen = image_to_screen(page)
            page.mouse.move(*to_screen(95, 35))
            page.mouse.down()
            page.mouse.move(*to_screen(92, 32), steps=3)
            page.mouse.move(*to_screen(90, 30), steps=3)
            page.mouse.up()
            assert page.evaluate("window.gatewayPage.editing[0].points[0]") == [90, 30]
            page.click("#validate")
            page.wait_for_function("!document.getElementById('apply').disabled", timeout=5000)
            assert "Valid." in page.text_content("#editor-result")
            page.click("#edit-cancel")  # discarded: nothing was applied
            assert gt.on_loop(lambda: gt.gateway.pipeline.active_zones[0].polygon[0]) == (95.0, 35.0)
            assert op.errors == [] and op.offsite() == []
        finally:
            op.close()


def walk_scenario(path: Path) -> Path:
    """A person walking back and forth between the left and the right of the image, 4 s each side."""
    left, right = (30, 60), (125, 60)
    waypoints = []
    t = 0.0
    for _ in range(30):
        for x, y in (left, right):
            waypoints += [{"t": t, "x": x, "y": y}, {"t": t + 3.0, "x": x, "y": y}]
            t += 4.0
    path.write_text(json.dumps({"name": "walk", "duration_s": t, "people": [{"name": "walker", "path": waypoints}]}))
    return path


def test_a_zone_drawn_and_saved_in_the_page_drives_the_modbus_zone_clear_bits(browser, tmp_path):
    from pymodbus.client import ModbusTcpClient

    scenario = walk_scenario(tmp_path / "walk.yaml")
    profile_file = tmp_path / "cell.yaml"
    profile_file.write_text((ROOT / "profiles/demo.yaml").read_text())
    profile = load_profile(profile_file, [
        f"web.port={free_port()}", f"modbus.port={free_port()}", f"source.synthetic.scenario={scenario}",
        "source.synthetic.speed=1", f"logging.event_log={tmp_path / 'events.jsonl'}", "safety.clear_time_s=0.5"])
    with GatewayThread(profile, profile_path=str(profile_file)) as gt:
        op = OfflinePage(browser, gt.url(""))
        client = ModbusTcpClient("127.0.0.1", port=gt.modbus_port)
        assert client.connect()
        try:
            page = op.page
            page.goto(gt.url("/"))
            page.wait_for_function("window.gatewayPage && window.gatewayPage.frames >= 1", timeout=10000)
            # replace the layout by one protective zone around the right-hand spot of the walk
            page.click("#edit-start")
            for _ in range(3):
                page.click("#zone-delete")
            page.click("#zone-new")
            for x, y in ((105, 35), (150, 35), (150, 90), (105, 90)):
                click_image(page, x, y)
            page.click("#zone-finish")
            page.fill("#zone-name", "right")
            page.select_option("#zone-role", "protective")
            page.click("#validate")
            page.wait_for_function("!document.getElementById('lost').hidden", timeout=5000)
            lost = page.eval_on_selector_all("#lost-list li", "lis => lis.map(l => l.textContent)")
            assert any("robot" in line for line in lost), lost  # the page lists the protection removed
            assert page.is_disabled("#apply") and "removes protection" in page.text_content("#hint")
            page.check("#lost-confirm")
            page.wait_for_function("!document.getElementById('apply').disabled", timeout=5000)
            crc = page.text_content("#apply").split("CRC ")[1].rstrip(")")
            op.screenshot("web-editor-validated.png")
            page.click("#apply")
            page.wait_for_function("document.getElementById('editor-result').textContent.startsWith('Applied')")
            assert crc in page.text_content("#editor-result")

            def bits():
                r = client.read_input_registers(0, count=28, device_id=1)
                assert not r.isError()
                return r.registers

            wait_for(lambda: f"{bits()[8] << 16 | bits()[9]:#010x}" == crc, 5, "the new profile CRC on Modbus")
            seen: set[int] = set()
            deadline = time.monotonic() + 25
            while time.monotonic() < deadline and seen != {0, 1}:
                regs = bits()
                if regs[2] == 0:  # no fault: the clear bit means what the zone shows
                    seen.add(regs[1] & 1)
                time.sleep(0.1)
            assert seen == {0, 1}, f"zone 0 clear bit took only the values {seen}"
            page.wait_for_function("document.querySelector('#zone-table tbody tr') && "
                                   "document.querySelector('#zone-table tbody tr').dataset.zone === 'right'")
            op.screenshot("web-live-new-zone.png")
            changed = [e for e in gt.gateway.events.recent if e["kind"] == "profile_changed"]
            assert changed and changed[-1]["zones"] == ["right"] and changed[-1]["lost"] == lost
            page.click("button[data-tab=events]")
            page.select_option("#ev-kind", "profile_changed")
            page.wait_for_selector("#ev-table tbody tr[data-kind=profile_changed] details")
            page.click("#ev-table tbody tr[data-kind=profile_changed] details summary")
            geometry = page.text_content("#ev-table tbody tr[data-kind=profile_changed] details pre")
            assert "robot: before" in geometry and "after none" in geometry
            op.screenshot("web-event-profile-changed.png")
            assert "right" in profile_file.read_text()
            assert http("GET", gt.url("/healthz"))[0] == 200
            assert op.errors == [] and op.offsite() == []
        finally:
            client.close()
            op.close()


# --- layout, touch, reset, teach-in, editing comfort, metres ------------------------------------------

def open_page(op, gt, frames: int = 1):
    op.page.goto(gt.url("/"))
    op.page.wait_for_function(f"window.gatewayPage && window.gatewayPage.frames >= {frames}", timeout=15000)
    return op.page


def no_sideways_scroll(page) -> bool:
    return page.evaluate("document.documentElement.scrollWidth <= window.innerWidth")


TOOLBAR = ["#edit-start", "#zone-new", "#fence-new", "#zone-finish", "#mode-add", "#mode-remove", "#undo",
           "#redo", "#validate", "#apply", "#edit-cancel"]


def test_at_1024x768_the_editor_buttons_and_the_image_fit_on_the_screen(browser, shared_data, tmp_path):
    with GatewayThread(replay_profile(shared_data, tmp_path)) as gt:
        op = OfflinePage(browser, gt.url(""), viewport=(1024, 768))
        try:
            page = open_page(op, gt)
            page.click("#edit-start")
            for sel in [*TOOLBAR, "#thermal"]:
                box = page.locator(sel).bounding_box()
                assert box and box["y"] >= 0 and box["y"] + box["height"] <= 768 and box["x"] + box["width"] <= 1024, sel
            assert no_sideways_scroll(page)
            assert "Drag a point" in page.text_content("#hint")  # the hint follows the step
            page.click("#zone-new")
            assert "corners of the new zone" in page.text_content("#hint")
            ARTIFACTS.mkdir(exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "web-1024x768-editing.png"))  # the screen as the user sees it
            assert op.errors == [] and op.offsite() == []
        finally:
            op.close()


def test_on_a_400px_tablet_the_canvas_scales_and_touch_edits_points(browser, shared_data, tmp_path):
    with GatewayThread(replay_profile(shared_data, tmp_path)) as gt:
        op = OfflinePage(browser, gt.url(""), viewport=(400, 800), touch=True)
        try:
            page = open_page(op, gt)
            box = page.locator("#thermal").bounding_box()
            assert 300 <= box["width"] <= 400 and abs(box["height"] - box["width"] * 0.75) < 2
            assert no_sideways_scroll(page)
            for tab in ("events", "integrator", "iso", "editor"):
                page.click(f"button[data-tab={tab}]")
                page.wait_for_timeout(200)
                assert no_sideways_scroll(page), tab
            page.tap("#edit-start")
            assert page.evaluate("window.gatewayPage.editing[0].points.length") == 4  # robot, a rectangle
            to_screen = image_to_screen(page)
            page.tap("#mode-add")
            page.touchscreen.tap(*to_screen(120, 35))  # on robot's top edge
            assert page.evaluate("window.gatewayPage.editing[0].points.length") == 5
            page.tap("#mode-remove")
            page.touchscreen.tap(*to_screen(120, 35))
            assert page.evaluate("window.gatewayPage.editing[0].points.length") == 4
            page.tap("#mode-remove")  # off again
            # a long press on a point removes it (no shift/alt on a tablet)
            page.tap("#mode-add")
            page.touchscreen.tap(*to_screen(120, 95))
            page.tap("#mode-add")
            x, y = to_screen(120, 95)
            page.dispatch_event("#thermal", "pointerdown", {"pointerType": "touch", "clientX": x, "clientY": y,
                                                            "isPrimary": True, "pointerId": 7})
            page.wait_for_timeout(900)
            page.dispatch_event("#thermal", "pointerup", {"pointerType": "touch", "clientX": x, "clientY": y})
            assert page.evaluate("window.gatewayPage.editing[0].points.length") == 4
            page.tap("#undo")
            assert page.evaluate("window.gatewayPage.editing[0].points.length") == 5
            assert no_sideways_scroll(page)
            op.screenshot("web-400px-tablet-editing.png")
            assert op.errors == [] and op.offsite() == []
        finally:
            op.close()


def test_the_reset_button_shows_while_waiting_for_reset_and_resets(browser, shared_data, tmp_path):
    with GatewayThread(replay_profile(shared_data, tmp_path, "safety.restart=manual")) as gt:
        op = OfflinePage(browser, gt.url(""))
        try:
            page = open_page(op, gt)
            page.wait_for_selector("#reset:not([hidden])", timeout=20000)
            assert page.text_content("#state") == "STOP" and "waiting_for_reset" in page.text_content("#flags")
            op.screenshot("web-waiting-for-reset.png")
            page.click("#reset")
            page.wait_for_function("document.getElementById('state').textContent !== 'STOP'", timeout=10000)
            assert page.is_hidden("#reset")
            accepted = [e for e in gt.gateway.events.recent if e["kind"] == "reset_accepted"]
            assert accepted and accepted[-1]["source"] == "web"
            assert op.errors == [] and op.offsite() == []
        finally:
            op.close()


def test_teach_in_from_the_page_needs_the_confirmation_and_shows_its_progress(browser, shared_data, tmp_path):
    profile = replay_profile(shared_data, tmp_path, f"data_dir={tmp_path}", "detector.presence.teach_duration_s=60")
    with GatewayThread(profile) as gt:
        op = OfflinePage(browser, gt.url(""))
        try:
            page = open_page(op, gt)
            assert page.is_disabled("#teach-start")  # not before the confirmation
            wait_for(lambda: gt.on_loop(gt.gateway.pipeline.teach_refusal) == "", 20, "the detector to be ready")
            page.check("#teach-confirm")
            page.click("#teach-start")
            page.wait_for_function("document.getElementById('teach-state').textContent.includes('teaching')",
                                   timeout=10000)
            page.wait_for_function("document.getElementById('flags').textContent.includes('teaching')")
            assert page.text_content("#state") == "STOP" and page.is_visible("#teach-progress")
            op.screenshot("web-teach-in.png")
            page.click("#teach-cancel")
            page.wait_for_function("!document.getElementById('teach-state').textContent.includes('teaching')",
                                   timeout=10000)
            kinds = [e["kind"] for e in gt.gateway.events.recent]
            assert "teach_started" in kinds and op.errors == [] and op.offsite() == []
        finally:
            op.close()


def test_edit_zones_during_an_edit_asks_before_discarding_and_undo_redo_work(browser, shared_data, tmp_path):
    profile_file = tmp_path / "cell.yaml"
    profile_file.write_text((ROOT / "profiles/demo.yaml").read_text() + """
zone_sets:
  - name: loading
    zones:
      - {name: left, role: protective, polygon: [[5, 10], [60, 10], [60, 110], [5, 110]]}
""")
    with GatewayThread(replay_profile(shared_data, tmp_path, path=str(profile_file))) as gt:
        op = OfflinePage(browser, gt.url(""))
        try:
            page = open_page(op, gt)
            page.click("#edit-start")
            to_screen = image_to_screen(page)
            page.mouse.move(*to_screen(95, 35))
            page.mouse.down()
            page.mouse.move(*to_screen(90, 30), steps=3)
            page.mouse.up()
            moved = page.evaluate("window.gatewayPage.editing[0].points[0]")
            assert moved == [90, 30]
            page.click("#undo")
            assert page.evaluate("window.gatewayPage.editing[0].points[0]") == [95, 35]
            page.click("#redo")
            assert page.evaluate("window.gatewayPage.editing[0].points[0]") == [90, 30]
            page.keyboard.press("Control+z")
            assert page.evaluate("window.gatewayPage.editing[0].points[0]") == [95, 35]
            page.keyboard.press("Control+y")
            dialogs = []
            page.once("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
            page.click("#edit-start")
            assert dialogs and "Discard" in dialogs[0]
            assert page.evaluate("window.gatewayPage.editing[0].points[0]") == [90, 30]  # kept
            page.once("dialog", lambda d: d.accept())
            page.select_option("#set-select", "1")  # another zone set: asks, then loads it
            page.wait_for_function("window.gatewayPage.editSet === 1")
            assert page.evaluate("window.gatewayPage.editing.map(z => z.name)") == ["left"]
            assert page.eval_on_selector_all("#zone-select option", "os => os.map(o => o.textContent)") == [
                "left", "fence cell-entry"]
            op.screenshot("web-editor-zone-set-1.png")
            assert op.errors == [] and op.offsite() == []
        finally:
            op.close()


def test_with_mounting_zones_are_in_metres_and_the_iso_tab_checks_the_distance(browser, shared_data, tmp_path):
    profile = replay_profile(shared_data, tmp_path, "mounting.height_m=3.0", "mounting.tilt_deg=0")
    with GatewayThread(profile) as gt:
        op = OfflinePage(browser, gt.url(""))
        try:
            page = open_page(op, gt)
            assert page.evaluate("window.gatewayPage.hm !== null")
            page.mouse.move(*centre_of(page, "#thermal"))
            assert "floor x" in page.text_content("#pointer") and " m" in page.text_content("#pointer")
            page.click("#edit-start")
            assert page.text_content("#vx-head") == "x (m)"
            # numeric entry in metres moves the point in pixels through the inverse mapping
            first = page.locator("#vertex-table input[data-vertex='0'][data-axis='0']")
            value = float(first.input_value())
            first.fill(f"{value - 0.5:.2f}")
            first.dispatch_event("change")
            x_px = page.evaluate("window.gatewayPage.editing[0].points[0][0]")
            assert x_px < 95
            bar = page.evaluate("window.gatewayPage.scaleBar")
            assert bar and bar["metres"] > 0 and 50 <= bar["px"] <= 400  # a scale bar is drawn
            page.check("#snap")  # a dragged point lands on the 0.1 m floor grid
            to_screen = image_to_screen(page)
            page.mouse.move(*to_screen(145, 95))
            page.mouse.down()
            page.mouse.move(*to_screen(141.3, 91.7), steps=4)
            page.mouse.up()
            floor = page.evaluate("(() => { const p = window.gatewayPage.editing[0].points[2]; "
                                  "return applyH(window.gatewayPage.hm, p[0], p[1]); })()")
            assert all(abs(v * 10 - round(v * 10)) < 0.05 for v in floor), floor
            page.click("#undo")
            assert page.evaluate("window.gatewayPage.editing[0].points[2]") == [145, 95]
            page.click("#edit-cancel")
            page.click("button[data-tab=iso]")
            page.fill("#iso-stop", "200")
            page.fill("#iso-hx", "0.9")  # the robot's centre is right of the image centre
            page.fill("#iso-hy", "0.1")
            page.click("#iso-calc")
            page.wait_for_function("document.querySelectorAll('#iso-zones tbody tr').length > 0", timeout=5000)
            row = page.text_content("#iso-zones tbody tr")
            assert "robot" in row and ("too close" in row or "outside" in row or "at least" in row)
            op.screenshot("web-iso13855-metres.png")
            assert op.errors == [] and op.offsite() == []
        finally:
            op.close()


# --- several cameras and cells (issue #15), over a StaticView: no runtime ---------------------------------

def test_two_cameras_and_two_cells_each_shown_reset_teach_and_edit_per_camera(browser):
    import numpy as np

    from gateway.faults import Fault
    from gateway.frame import Frame
    from gateway.telegram import Flag, SafetyState, Telegram
    from tests.web.test_cameras import two_profile
    from tests.web.test_web import published
    from tests.web.view import ServerThread, web_server

    rng = np.random.default_rng(5)
    with ServerThread(web_server(two_profile())) as st:
        published(st.view, frames=20, fps=17.4)
        for name, warm in (("left", 30.0), ("right", 25.0)):
            pixels = (22 + rng.normal(0, 0.5, (120, 160))).astype(np.float32)
            pixels[50:70, 110:120] = warm  # someone in the left camera's robot zone / right's bench zone
            st.view.update_camera(name, frame=Frame(pixels=pixels, seq=1, t=1.0), fps=8.7, frames=10)
        st.view.update_cell("cell-a", telegram=Telegram(state=SafetyState.RUN, zone_clear_bits=0b11, counter=5,
                                                        zone_people=(0, 0), cell=0))
        st.view.update_cell("cell-b", telegram=Telegram(
            state=SafetyState.STOP, fault_bits=int(Fault.FROZEN_STREAM), counter=7, zone_people=(1,), people=1,
            flags=int(Flag.WAITING_FOR_RESET), reason="camera right: frozen stream", cell=1))
        op = OfflinePage(browser, st.url(""))
        try:
            page = op.page
            page.goto(st.url("/"))
            page.wait_for_function("() => { const s = window.gatewayPage && window.gatewayPage.streams;"
                                   " return s && s.left && s.right && s.left.frames >= 1 && s.right.frames >= 1; }",
                                   timeout=10000)
            assert page.is_hidden("#banner")  # one banner per cell instead
            banners = page.eval_on_selector_all("#cells .banner", "bs => bs.map(b => [b.dataset.cell, "
                                                "b.querySelector('.cell-state').textContent, b.className])")
            assert banners == [["cell-a", "RUN", "banner RUN"], ["cell-b", "STOP", "banner STOP"]]
            details = page.text_content("#cells .banner[data-cell=cell-b] .cell-details")
            assert "faults frozen_stream" in details and "Modbus unit 2" in details and "CANopen node 33" in details
            assert page.is_hidden("#cells .banner[data-cell=cell-a] .cell-reset")
            assert page.eval_on_selector_all("#cameras figure", "fs => fs.map(f => f.dataset.camera)") == [
                "left", "right"]
            assert "camera left" in page.text_content("#camera-title")
            op.screenshot("web-two-cameras.png")
            page.click("#cells .banner[data-cell=cell-b] .cell-reset")  # cell-b waits for its reset
            page.wait_for_function("document.querySelector('#cells .banner[data-cell=cell-b] .cell-result')"
                                   ".textContent === 'reset requested'")
            cells = [st.on_loop(c.inbox.take) for c in st.commands.cell_commands]
            assert [c.reset for c in cells] == [False, True]
            page.click("#cameras figure[data-camera=right]")  # the right camera, large, for teach-in and edits
            page.wait_for_function("window.gatewayPage.config.camera === 'right'")
            page.wait_for_function("document.getElementById('teach-title').textContent.includes('right')")
            rows = page.eval_on_selector_all("#zone-table tbody tr", "rs => rs.map(r => [r.dataset.zone, "
                                             "r.children[2].textContent])")
            assert rows == [["robot", "clear"], ["bench", "occupied"]]
            page.check("#teach-confirm")
            page.click("#teach-start")
            page.wait_for_function("document.getElementById('teach-result').textContent.includes('requested')")
            teach = {name: st.on_loop(c.inbox.take).teach for name, c in st.commands.camera_commands.items()}
            assert teach == {"left": None, "right": "start"}
            page.click("#edit-start")
            assert page.evaluate("window.gatewayPage.editing.map(z => z.name)") == ["robot", "bench"]
            to_screen = image_to_screen(page)
            page.mouse.move(*to_screen(150, 20))  # bench's top right corner, outwards: no protection lost
            page.mouse.down()
            page.mouse.move(*to_screen(153, 20), steps=2)
            page.mouse.move(*to_screen(155, 20), steps=2)
            page.mouse.up()
            page.click("#validate")
            page.wait_for_function("!document.getElementById('apply').disabled", timeout=5000)
            page.click("#apply")
            page.wait_for_function("document.getElementById('editor-result').textContent.startsWith('Applied')")
            (new, origin), = st.commands.applied
            assert new.cameras[1].zones[1].polygon[1] == (155.0, 20.0) and new.cameras[0] == two_profile().cameras[0]
            assert op.errors == [] and op.offsite() == []
            assert sum(1 for u in op.urls if u.startswith("ws://127.0.0.1")) == 2  # one live view per camera
        finally:
            op.close()
