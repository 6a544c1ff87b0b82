"""Several cameras and cells (issue #15): N synthetic cameras (160x120, 8.7 Hz, presence detector, the demo
scenario with its own seed each) and N cells (cell i watches camera i's zones) in one gateway.

    python benchmarks/bench_cameras.py [--cameras 8] [--seconds 5] [--quick]

1. One frame's work alone (the camera pipeline, combine, the cell's safety step) over the same frames: back
   to back, with the loop idle between bursts of all cameras, and idle between frames (as the gateway is
   with the cameras' phases spread): what a frame costs without the gateway around it, warm and cold; and
   where a back-to-back frame's time goes (stream health, detector, zones, safety steps, combine).
2. Latency, the whole gateway in this process with its Modbus server on 127.0.0.1, polled from another
   process as the cells' PLCs poll it: a connection per unit id 1..N, each reading its cell's 28-register
   block every --poll-ms (2 ms; that is the read figure's resolution). Each camera's synthetic frames (its
   scenario, 10 s of it) are rendered before the run and served at 8.7 Hz (`Prerendered`), each stamped with
   the instant it was due, as a camera's driver stamps a buffer when it is filled (not when the capture
   thread next gets the GIL: that wait belongs in the figure): the renderer stands in for a camera and would
   otherwise spend CPU and hold the GIL as no real camera's V4L2 read does. Per cell: capture (Frame.t,
   monotonic) -> its telegram published (the block readable from then on), and capture -> the first read of
   that telegram's counter by the cell's poller; frames and dropped frames per camera. First every camera
   runs, then camera 0 stalls (its source stops delivering, a fake unplug) while the others go on: the other
   cells' figures again, and when camera 0's cell went to STOP (NO_FRAME). The cameras' phases: drifting
   (random phases and rates spread over 8.7 Hz +-3 %: free-running cameras' drift over a shift, in seconds),
   then held still: random (seeded), evenly spread (the best case) and all in phase (the worst case).
3. Cost per camera: one process per camera count (1, 2, 4, 8) runs the gateway (Modbus server up, nobody
   polling): CPU in % of one core (process time / wall time after a warm-up) and RSS, with the increments.

4. With --sizing 1,2,4,8 instead: drifting runs of each camera count and a table of the worst cell's read p99
   against the 5 ms target, i.e. how many cameras this machine carries (run it on the industrial PC).

Figures are printed, never asserted (tests/test_bench.py runs --quick as a smoke test).
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import logging
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gateway.frame import Frame, to_celsius

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.conftest import Observer, free_port  # noqa: E402  (the helpers the tests use)

ZONES = [{"name": "robot", "role": "protective", "rect": [95, 35, 145, 95]},
         {"name": "approach", "role": "warning", "polygon": [[70, 15], [158, 15], [158, 115], [70, 115]]}]


def profile_data(cameras: int, port: int, tmp: str, speed: float = 1.0) -> dict[str, Any]:
    """N cameras (demo scenario, seed i + 1, real time) and N cells, cell i made of camera i's zones."""
    cams = [{"name": f"cam{i}", "zones": ZONES, "frame_timeout_s": 0.5,
             "source": {"kind": "synthetic", "synthetic": {"scenario": "demo", "fps": 8.7, "seed": i + 1,
                                                           "speed": speed}}}
            for i in range(cameras)]
    cells = [{"name": f"cell{i}", "restart": "auto", "clear_time_s": 1.0, "zone_sets": [{"name": "main", "zones": [
        {"name": z["name"], "cameras": [{"camera": f"cam{i}", "zone": z["name"]}]} for z in ZONES]}]}
        for i in range(cameras)]
    return {"name": f"bench-{cameras}-cameras", "cameras": cams, "cells": cells,
            "modbus": {"enabled": True, "host": "127.0.0.1", "port": port}, "web": {"enabled": False},
            "canopen": {"enabled": False}, "logging": {"event_log": f"{tmp}/events.jsonl", "level": "WARNING"}}


DRIFT = 0.03  # drifting phases: the cameras' rates spread over 8.7 Hz +-3 % (a long shift's drift in seconds)
PHASES = ("drift", "random", "spread", "together")
TARGET_MS = 5.0  # issue #15: capture -> Modbus block readable p99 for every cell
POLL_MS = 2.0  # each cell's poller reads its block this often (--poll-ms): the read figure's resolution


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.array(values) * 1000, q)) if values else float("nan")


class Stallable:
    """A camera's source that stops delivering when `stalled` is set (reads wait and return nothing)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.kind, self.fps, self.realtime = inner.kind, inner.fps, inner.realtime
        self.stalled = threading.Event()
        self.closed = threading.Event()

    def request_ffc(self) -> bool:
        return bool(self.inner.request_ffc())

    def open(self) -> None:
        self.inner.open()

    def close(self) -> None:
        self.closed.set()
        self.inner.close()

    def read(self, timeout: float) -> Any:
        if self.stalled.is_set():
            self.closed.wait(timeout)
            return None
        return self.inner.read(timeout)


class PacedCamera:
    """A live fake camera: frame n is due at open() + n / fps; `frame()` makes the n-th (seq already counted)."""

    kind = "paced"
    realtime = True

    def __init__(self, fps: float) -> None:
        self.fps, self.seq, self.start = fps, 0, 0.0
        self.epoch: float | None = None  # frame 0 due then (monotonic), whenever open() runs; None = at open()
        self.closed = threading.Event()

    def request_ffc(self) -> bool:
        return False

    def open(self) -> None:
        self.start = self.epoch if self.epoch is not None else time.monotonic()

    def close(self) -> None:
        self.closed.set()

    def read(self, timeout: float) -> Frame | None:
        due = self.start + self.seq / self.fps
        wait = due - time.monotonic()
        if wait > timeout:
            self.closed.wait(timeout)
            return None
        if wait > 0:
            time.sleep(wait)
        self.seq += 1
        # captured when due, as a camera's frame is (the kernel stamps a V4L2 buffer when it is filled), not
        # when this thread got the GIL back: that wait is part of the latency measured, not hidden before it
        return self.frame(due)

    def frame(self, t: float) -> Frame:
        raise NotImplementedError


class Prerendered(PacedCamera):
    """A synthetic camera rendered ahead: `frames` frames of its scenario (virtual time) rendered at open(),
    then served in a loop at its fps with fresh capture times, as a camera delivers them. The renderer is a
    stand-in for the camera and costs the CPU (and the GIL) that a real camera's V4L2 read does not, so it runs
    before the measurement; the frames, and so the detector's and the cells' work, are the synthetic ones.
    They are kept as a Lepton sends them (TLinear centikelvin, uint16) and each is converted to °C at hand-over,
    the work (and the fresh array) of the PureThermal source's read."""

    def __init__(self, inner: Any, frames: int) -> None:
        super().__init__(inner.fps)
        self.inner, self.count, self.kind = inner, frames, inner.kind
        self.frames: list[Frame] = []
        self.raw: list[np.ndarray] = []

    def open(self) -> None:
        if not self.frames:
            self.inner.open()
            while len(self.frames) < self.count:
                frame = self.inner.read(1.0)
                if frame is not None:
                    self.frames.append(frame)
                    self.raw.append(np.round((frame.pixels + 273.15) * 100).astype(np.uint16))
            self.inner.close()
        super().open()

    def frame(self, t: float) -> Frame:
        i = (self.seq - 1) % len(self.frames)
        return dataclasses.replace(self.frames[i], pixels=to_celsius(self.raw[i], "centikelvin"), seq=self.seq, t=t)


def prerendered(cameras: int, tmp: str, frames: int, only: int | None = None) -> list[Prerendered]:
    """The latency runs' cameras (camera i: the demo scenario, seed i + 1), `frames` frames each rendered now
    in virtual time, before anything is measured; all of them, or camera `only`."""
    from gateway.cells import camera_profile
    from gateway.profile import load_profile
    from gateway.sources import make_source

    virtual = load_profile(None, data=profile_data(cameras, 5020, tmp, speed=0.0))  # (no server is started)
    rendered = [Prerendered(make_source(camera_profile(virtual, f"cam{i}").source), frames=frames)
                for i in (range(cameras) if only is None else [only])]
    for camera in rendered:
        camera.open()
    return rendered


class LightCamera(PacedCamera):
    """A live fake camera that costs next to nothing (for the gateway's own cost per camera): 160x120 at
    8.7 Hz, a fixed warm-cold pattern, 0.02 K of temporal noise and a person-warm blob circling the image."""

    kind = "light"

    def __init__(self, seed: int, fps: float = 8.7) -> None:
        super().__init__(fps)
        rng = np.random.default_rng(seed)
        y, x = np.mgrid[0:120, 0:160]
        self.background = (20.0 + 6.0 * x / 160 + rng.normal(0, 0.3, (120, 160))).astype(np.float32)
        self.noise = rng.normal(0, 0.02, (16, 120, 160)).astype(np.float32)
        self.y, self.x = y, x

    def frame(self, t: float) -> Frame:
        angle = self.seq / self.fps * 0.5
        cx, cy = 80 + 50 * np.cos(angle), 60 + 35 * np.sin(angle)
        pixels = self.background + self.noise[self.seq % len(self.noise)]
        pixels[(self.x - cx) ** 2 + (self.y - cy) ** 2 < 25] = 33.0
        return Frame(pixels=pixels, seq=self.seq, t=t)


class Stamp(Observer):
    """Notes per (cell, counter) the capture time of the frame behind a frame's telegram and when it was
    published (after every publisher before it in the list: the Modbus block is readable then)."""

    name = "stamp"

    def __init__(self, gw: Any) -> None:
        self.gw = gw
        self.capture_t: dict[tuple[int, int], float] = {}
        self.published_t: dict[tuple[int, int], float] = {}
        self.stopped_t: dict[int, float] = {}  # cell -> first NO_FRAME telegram after `armed` (the stall)
        self.armed = False
        self._last_seq: dict[int, int] = {}

    def publish(self, telegram: Any) -> None:
        from gateway.faults import Fault

        now = time.monotonic()
        cell = telegram.cell
        if self.armed and telegram.fault_bits & Fault.NO_FRAME:
            self.stopped_t.setdefault(cell, now)
        camera = self.gw.plans[cell].cameras[0]
        frame = self.gw.cell_pipeline.cameras[camera].last_frame
        if frame is None or self._last_seq.get(cell) == frame.seq:
            return  # a watchdog or start-up telegram: no new frame behind it
        self._last_seq[cell] = frame.seq
        self.capture_t[(cell, telegram.counter)] = frame.t
        self.published_t[(cell, telegram.counter)] = now


def poll_child(port: int, units: int, seconds: float, out: str, cycle_s: float) -> None:
    """Another process (as the cells' PLCs are): one connection per unit id 1..units, each in its own thread
    reading its cell's block every `cycle_s` (a PLC scan) for `seconds`; writes, per (cell, counter), when a
    read first showed it (CLOCK_MONOTONIC is one clock for every process of the machine), and per unit the
    read round trips."""
    from gateway.fieldbus.mbap import Probe

    deadline = time.monotonic() + seconds
    first_seen: dict[str, float] = {}
    trips: list[float] = []
    errors = [0]
    lock = threading.Lock()

    def poll(unit: int) -> None:
        client = None
        while client is None and time.monotonic() < deadline:
            try:
                client = Probe("127.0.0.1", port, unit, timeout=1.0)
            except OSError:
                time.sleep(0.05)
        mine: list[float] = []
        seen: dict[str, float] = {}
        due = time.monotonic()
        while client is not None and time.monotonic() < deadline:
            start = time.monotonic()
            try:
                registers = client.read_registers(0, 28)
            except OSError:
                break  # the gateway has stopped
            except Exception:
                errors[0] += 1
                time.sleep(cycle_s)
                continue
            now = time.monotonic()
            mine.append(now - start)
            seen.setdefault(f"{unit - 1} {registers[3]}", now)
            due = max(due + cycle_s, now)
            time.sleep(max(0.0, due - now))
        with lock:
            first_seen.update(seen)
            trips.extend(mine)

    threads = [threading.Thread(target=poll, args=(u,)) for u in range(1, units + 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    Path(out).write_text(json.dumps({"first_seen": first_seen, "rounds": trips, "errors": errors[0]}))


def start_poller(port: int, units: int, seconds: float, out: Path, poll_ms: float) -> subprocess.Popen[bytes]:
    """`poll_child` in another process, for `seconds`, writing to `out`."""
    return subprocess.Popen([sys.executable, __file__, "--poll-child", str(port), "--cameras", str(units),
                             "--seconds", str(seconds), "--out", str(out), "--poll-ms", str(poll_ms)], cwd=ROOT)


def read_polled(out: Path) -> tuple[dict[tuple[int, int], float], list[float], int]:
    """What a poller wrote: when each (cell, counter) was first read, the read round trips and the errors
    (none of it, and errors -1, when it wrote nothing)."""
    result = json.loads(out.read_text()) if out.exists() else {"first_seen": {}, "rounds": [], "errors": -1}
    first_seen = {(int(k.split()[0]), int(k.split()[1])): t for k, t in result["first_seen"].items()}
    return first_seen, result["rounds"], result["errors"]


def cell_latencies(capture_t: dict[tuple[int, int], float], published_t: dict[tuple[int, int], float],
                   first_seen: dict[tuple[int, int], float], cell: int, start: float,
                   end: float = float("inf")) -> tuple[list[float], list[float], int]:
    """Cell `cell`'s frames captured in [start, end): capture -> published and capture -> first read (s, of the
    frames read), and how many frames."""
    keys = [k for k, t in capture_t.items() if k[0] == cell and start <= t < end]
    return ([published_t[k] - capture_t[k] for k in keys],
            [first_seen[k] - capture_t[k] for k in keys if k in first_seen], len(keys))


def phase_plan(cameras: int, phases: str, seed: int) -> tuple[list[float], list[float]]:
    """Each camera's frame-0 offset (s) and rate factor for `phases`: together, every camera's frames due in
    the same instant (the worst case: each frame waits for the others'); spread, camera i's i/N of a frame
    period later (the best case); random and drift, each camera at a random phase (seeded), drift with its own
    rate besides."""
    period = 1 / 8.7
    rng = np.random.default_rng(seed)
    offsets = {"together": [0.0] * cameras, "spread": [i * period / cameras for i in range(cameras)],
               "random": list(rng.uniform(0, period, cameras)),
               "drift": list(rng.uniform(0, period, cameras))}[phases]
    rates = [1.0] * cameras
    if phases == "drift":
        # drifting phases, time-compressed: each Lepton runs on its own crystal (tens of ppm apart), so every
        # relative phase of the cameras comes by in turn over hours, in phase for a few seconds now and then.
        # Rates spread evenly over 8.7 Hz +-DRIFT (in a seeded order) sweep the same configurations in seconds:
        # the cell's p99 over the run is then its p99 over a long shift, in-phase moments included
        spread = [DRIFT * (2 * i / max(1, cameras - 1) - 1) for i in range(cameras)]
        rates = [1.0 + spread[k] for k in rng.permutation(cameras)]
    return offsets, rates


def latency_run(cameras: int, seconds: float, warmup: float, phases: str, seed: int = 1,
                rendered_frames: int = 87, poll_ms: float = POLL_MS) -> tuple[float, float]:
    """Prints the run's figures; returns the worst cell's read p99 (ms) with every camera running and, of the
    other cells, with camera 0 stalled (NaN when there is no other cell)."""
    from gateway.profile import load_profile
    from gateway.runtime import Gateway

    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    tmp = tempfile.mkdtemp()
    port = free_port()
    profile = load_profile(None, data=profile_data(cameras, port, tmp))
    rendered = prerendered(cameras, tmp, rendered_frames)
    offsets, rates = phase_plan(cameras, phases, seed)
    for camera, rate in zip(rendered, rates, strict=True):
        camera.fps = camera.fps * rate
    # the phases exactly as chosen: every camera's frame 0 is due at one epoch plus its offset, not when its
    # capture thread happened to open it (the threads start one after the other, a few ms apart at random)
    epoch = time.monotonic() + 1.0
    for camera, offset in zip(rendered, offsets, strict=True):
        camera.epoch = epoch + offset
    sources = {f"cam{i}": Stallable(rendered[i]) for i in range(cameras)}
    stalling = sources["cam0"]
    marks: dict[str, float] = {}
    polled = Path(tmp) / "polled.json"
    poller = start_poller(port, cameras, warmup + 2 * seconds + 1.0, polled, poll_ms)

    class Timed(Gateway):
        """The gateway, noting per frame how long after capture its processing started and the CPU it took
        (`time.thread_time` around `_process`: the camera pipeline, the cells' steps, the publishers)."""

        lag: list[float] = []
        cpu: list[float] = []

        def _process(self, cam: Any, frame: Frame) -> None:
            self.lag.append(time.monotonic() - frame.t)
            start = time.thread_time()
            super()._process(cam, frame)
            self.cpu.append(time.thread_time() - start)

    async def main() -> Any:
        gw = Timed(profile, sources=sources, max_seconds=warmup + 2 * seconds)
        stamp = Stamp(gw)
        gw.publishers.append(stamp)
        task = asyncio.create_task(gw.run())
        await asyncio.sleep(warmup)
        marks["measure"] = time.monotonic()
        await asyncio.sleep(seconds)
        marks["stall"] = time.monotonic()
        stamp.armed = True
        stalling.stalled.set()
        await task
        marks["end"] = time.monotonic()
        return gw, stamp

    gw, stamp = asyncio.run(main())
    poller.wait(timeout=30)
    first_seen, rounds, errors = read_polled(polled)
    health = gw.camera_health()
    dropped = sum(h.dropped for h in health)
    skip = len(gw.cpu) // 5
    what = {"together": "together (all in phase: the worst case)", "spread": "at evenly spread phases (the best case)",
            "random": f"at random phases (seed {seed}: " + ", ".join(f"{o * 1000:.0f}" for o in sorted(offsets))
            + " ms)",
            "drift": f"at drifting phases (seed {seed}: random phases, rates 8.7 Hz x "
            + ", ".join(f"{r:.3f}" for r in rates) + ", so every relative phase comes by, in phase included)"}[phases]
    print(f"{cameras} cameras, {cameras} cells, frames {what}: "
          f"{gw.stats.frames} frames, {dropped} dropped, loop fps {gw.stats.fps():.1f}, processing p99 "
          f"{gw.stats.processing_p99_us():.0f} us per frame, late telegrams {gw.stats.late_telegrams}; per frame "
          f"(after the warm-up): capture -> processing starts p50 {pct(gw.lag[skip:], 50):.2f} ms, CPU of "
          f"Gateway._process p50 {pct(gw.cpu[skip:], 50):.2f} ms, p90 {pct(gw.cpu[skip:], 90):.2f} ms; Modbus "
          f"reads (a connection per unit id, each every {poll_ms:g} ms, from another process): "
          f"{len(rounds)} answered, round trip p50 {pct(rounds, 50):.2f} ms, p99 {pct(rounds, 99):.2f} ms, "
          f"{errors} errors")

    def phase(label: str, start: float, end: float, cells: range) -> float:
        print(f"  {label}")
        if not cells:
            print("    (no other cell)")
            return float("nan")
        all_pub: list[float] = []
        all_mod: list[float] = []
        worst: list[tuple[float, float, int]] = []
        for cell in cells:
            pub, mod, frames = cell_latencies(stamp.capture_t, stamp.published_t, first_seen, cell, start, end)
            all_pub += pub
            all_mod += mod
            worst.append((pct(mod, 99), pct(pub, 99), cell))
            print(f"    cell{cell} (unit {cell + 1}): {frames:3d} frames  capture -> published p50 "
                  f"{pct(pub, 50):5.2f} p99 {pct(pub, 99):5.2f} ms  -> read on its unit id p50 {pct(mod, 50):5.2f} "
                  f"p99 {pct(mod, 99):5.2f} max {max(mod) * 1000 if mod else float('nan'):5.2f} ms "
                  f"({frames - len(mod)} not seen)")
        print(f"    all these cells: published p99 {pct(all_pub, 99):.2f} ms, read p99 {pct(all_mod, 99):.2f} ms "
              f"(n={len(all_mod)}); the worst cell: cell{max(worst)[2]} read p99 {max(worst)[0]:.2f} ms, the worst "
              f"published p99 {max(w[1] for w in worst):.2f} ms")
        return max(worst)[0]

    running = phase(f"every camera running ({marks['stall'] - marks['measure']:.1f} s):", marks["measure"],
                    marks["stall"], range(cameras))
    stalled = phase(f"camera 0 stalled ({marks['end'] - marks['stall']:.1f} s), the other cells:",
                    marks["stall"] + 0.1, marks["end"], range(1, cameras))
    stopped = stamp.stopped_t.get(0)
    others = [c for c in stamp.stopped_t if c != 0]
    print(f"  cell0 (camera 0 stalled): NO_FRAME STOP {((stopped - marks['stall']) * 1000) if stopped else float('nan'):.0f}"
          f" ms after the stall (frame timeout 500 ms, from its last frame); other cells with NO_FRAME: "
          f"{others or 'none'}")
    return running, stalled


def frame_cost(cameras: int, rounds: int, rendered_frames: int = 87) -> None:
    """One frame's work alone (CellPipeline.process: the camera pipeline, combine, the cell's safety step) in
    this process, over the latency runs' prerendered frames: CPU time per frame back to back, and with the
    loop idle for a frame period between the bursts of all cameras (as the gateway is between frames)."""
    from gateway.cell_pipeline import CellPipeline
    from gateway.profile import load_profile

    tmp = tempfile.mkdtemp()
    profile = load_profile(None, data=profile_data(cameras, 5020, tmp))  # (no server is started)
    rendered = prerendered(cameras, tmp, rendered_frames)
    pipeline = CellPipeline(profile, None)
    t = 100.0
    modes = (("back to back", 0.0, 0.0), ("the loop idle a frame period between bursts", 1 / 8.7, 0.0),
             (f"the loop idle between frames (evenly spread, {1 / 8.7 / cameras * 1000:.1f} ms apart)", 0.0,
              1 / 8.7 / cameras))
    for label, burst_idle, frame_idle in modes:
        cpu, t = frames_in_turn(pipeline, rendered, range(rounds), t, burst_idle, frame_idle)
        cpu = cpu[len(cpu) // 5:]  # the first fifth warms up
        print(f"one frame's work alone, {cameras} cameras in turn, {label}: CPU p50 "
              f"{pct(cpu, 50):.2f} ms, p90 {pct(cpu, 90):.2f} ms per frame ({len(cpu)} frames)")
    stages = frame_stages(pipeline, rendered, range(rounds, 2 * rounds), t)
    print("  where a frame's time goes (back to back, CPU p50 per frame): "
          + ", ".join(f"{name} {ms:.3f} ms" for name, ms in stages.items()))


def frames_in_turn(pipeline: Any, rendered: list[Prerendered], rounds: range, t: float, burst_idle: float = 0.0,
                   frame_idle: float = 0.0, after: Callable[[], None] | None = None) -> tuple[list[float], float]:
    """Round r of `rounds`: every camera's frame r + 1 through `pipeline.process` in turn, at virtual time t
    (a frame period later each round), sleeping `frame_idle` after each frame and `burst_idle` after each
    round, and calling `after` after each frame. The CPU of each frame (s) and the t after the last round."""
    none = [None] * len(rendered)
    cpu: list[float] = []
    for r in rounds:
        for i, camera in enumerate(rendered):
            camera.seq = r + 1
            frame = camera.frame(t)
            start = time.thread_time()
            pipeline.process(f"cam{i}", frame, none, None, t)
            cpu.append(time.thread_time() - start)
            if after is not None:
                after()
            if frame_idle:
                time.sleep(frame_idle)
        t += 1 / 8.7
        if burst_idle:
            time.sleep(burst_idle)
    return cpu, t


STAGES = (("gateway.stream_health", "StreamHealth", "check", "stream health"),
          ("gateway.detection.presence", "PresenceDetector", "detect", "detector"),
          ("gateway.zones", "ZoneMap", "update", "zones"),
          ("gateway.safety", "SafetyLogic", "step", "safety steps (camera and cell)"),
          ("gateway.cell_pipeline", None, "combine", "combine"))


def frame_stages(pipeline: Any, rendered: list[Prerendered], rounds: range, t: float) -> dict[str, float]:
    """CPU p50 per frame of each stage of `CellPipeline.process` (STAGES, timed by wrapping the functions for
    these rounds only, then put back), and of the whole call, back to back."""
    import importlib

    spent: dict[str, float] = {}
    saved = []
    for module_name, cls, attr, label in STAGES:
        owner = getattr(importlib.import_module(module_name), cls) if cls else importlib.import_module(module_name)
        inner = getattr(owner, attr)

        def timed(*args: Any, _inner: Any = inner, _label: str = label, **kwargs: Any) -> Any:
            start = time.thread_time()
            try:
                return _inner(*args, **kwargs)
            finally:
                spent[_label] = spent.get(_label, 0.0) + time.thread_time() - start

        saved.append((owner, attr, inner))
        setattr(owner, attr, timed)
    per_frame: dict[str, list[float]] = {label: [] for *_, label in STAGES}

    def note() -> None:
        for label, values in per_frame.items():
            values.append(spent.get(label, 0.0))
        spent.clear()

    try:
        whole, _ = frames_in_turn(pipeline, rendered, rounds, t, after=note)
    finally:
        for owner, attr, inner in saved:
            setattr(owner, attr, inner)
    per_frame["the whole frame"] = whole
    return {label: pct(values[len(values) // 5:], 50) for label, values in per_frame.items()}


def cost_child(cameras: int, seconds: float, warmup: float) -> None:
    """One process: N light cameras for warmup + seconds; prints JSON (CPU % of one core, RSS MB, frames,
    dropped). Light cameras (not the synthetic one, whose noise bank alone is ~10 MB): the gateway's cost."""
    from gateway.profile import load_profile
    from gateway.runtime import Gateway

    tmp = tempfile.mkdtemp()
    profile = load_profile(None, data=profile_data(cameras, free_port(), tmp))
    sample: dict[str, float] = {}

    async def main() -> Any:
        gw = Gateway(profile, sources={f"cam{i}": LightCamera(i + 1) for i in range(cameras)},
                     max_seconds=warmup + seconds)
        task = asyncio.create_task(gw.run())
        await asyncio.sleep(warmup)
        sample["cpu0"], sample["wall0"] = time.process_time(), time.monotonic()
        await asyncio.sleep(seconds)
        sample["cpu1"], sample["wall1"] = time.process_time(), time.monotonic()
        sample["rss"] = rss_mb()
        await task
        return gw

    gw = asyncio.run(main())
    cpu = (sample["cpu1"] - sample["cpu0"]) / (sample["wall1"] - sample["wall0"]) * 100
    print(json.dumps({"cameras": cameras, "cpu_pct": cpu, "rss_mb": sample["rss"], "frames": gw.stats.frames,
                      "dropped": sum(h.dropped for h in gw.camera_health()),
                      "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))


def simulator_child(frames: int) -> None:
    """The synthetic camera alone (what the benchmark's fake cameras cost, which a real camera does not):
    RSS of one opened source and its rendering time per frame; prints JSON."""
    from gateway.cells import camera_profile
    from gateway.profile import load_profile
    from gateway.sources import make_source

    profile = load_profile(None, data=profile_data(2, free_port(), tempfile.mkdtemp(), speed=0.0))
    before = rss_mb()
    sources = [make_source(camera_profile(profile, f"cam{i}").source) for i in range(2)]
    for source in sources:
        source.open()
        source.read(1.0)
    opened = rss_mb()
    start = time.process_time()
    for _ in range(frames):
        for source in sources:
            source.read(0.0)
    per_frame = (time.process_time() - start) / (2 * frames)
    print(json.dumps({"rss_mb": (opened - before) / 2, "frame_ms": per_frame * 1000}))


def load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "unknown"


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def simulator_share(frames: int) -> dict[str, float] | None:
    """What one synthetic camera costs by itself (RSS per source, rendering ms per frame), or None."""
    res = subprocess.run([sys.executable, __file__, "--simulator-child", str(frames)], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    if res.returncode != 0:
        print(f"  the synthetic camera alone: failed (exit {res.returncode}): {res.stderr[-1500:]}")
        return None
    sim: dict[str, float] = json.loads(res.stdout.strip().splitlines()[-1])
    return sim


def cost_runs(counts: list[int], seconds: float, warmup: float, sim_frames: int) -> None:
    rows = []
    for n in counts:
        res = subprocess.run([sys.executable, __file__, "--cost-child", str(n), "--seconds", str(seconds),
                              "--warmup", str(warmup)], cwd=ROOT, capture_output=True, text=True, timeout=120)
        if res.returncode != 0:
            print(f"  {n} cameras: failed (exit {res.returncode}): {res.stderr[-1500:]}")
            return
        rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
    print(f"cost per camera: light fake cameras (160x120, 8.7 Hz, a warm blob circling; their own cost is next to "
          f"nothing), presence detector, Modbus server up; {seconds:g} s each after a {warmup:g} s warm-up, one "
          "process per row:")
    previous = None
    for row in rows:
        line = (f"  {row['cameras']} cameras: CPU {row['cpu_pct']:5.1f} % of one core, RSS {row['rss_mb']:6.1f} MB, "
                f"{row['frames']} frames, {row['dropped']} dropped")
        if previous is not None:
            added = row["cameras"] - previous["cameras"]
            line += (f"   per added camera: CPU {(row['cpu_pct'] - previous['cpu_pct']) / added:+5.2f} %, "
                     f"RSS {(row['rss_mb'] - previous['rss_mb']) / added:+5.2f} MB")
        print(line)
        previous = row
    if len(rows) >= 2:
        first, last = rows[0], rows[-1]
        added = last["cameras"] - first["cameras"]
        cpu = (last["cpu_pct"] - first["cpu_pct"]) / added
        rss = (last["rss_mb"] - first["rss_mb"]) / added
        print(f"  from {first['cameras']} to {last['cameras']} cameras: CPU {cpu:+.2f} % of one core and RSS "
              f"{rss:+.2f} MB per added camera")
    sim = simulator_share(sim_frames)
    if sim is not None:
        print(f"  (the synthetic camera of the latency runs costs by itself, besides: rendering {sim['frame_ms']:.2f} "
              f"ms per frame = {sim['frame_ms'] * 8.7 / 10:.2f} % of one core, RSS about {sim['rss_mb']:.0f} MB per "
              "source, its noise bank and what building it left)")


def sizing(counts: list[int], args: argparse.Namespace) -> None:
    """Drifting runs of each camera count, then one table: the worst cell's read p99 of every run (every camera
    running / camera 0 stalled) and whether all of them are within TARGET_MS."""
    seeds = range(args.first_seed, args.first_seed + args.random_runs)
    rows = []
    for n in counts:
        runs = [latency_run(n, args.seconds, args.warmup, "drift", seed, poll_ms=args.poll_ms) for seed in seeds]
        rows.append((n, runs))
    print(f"sizing: the worst cell's capture -> read p99 over drifting phases (seeds {seeds.start}-{seeds.stop - 1}, "
          f"{args.seconds:g} s each, polled every {args.poll_ms:g} ms), every camera running / camera 0 stalled; "
          f"target {TARGET_MS:g} ms")
    carried, so_far = 0, True
    for n, runs in rows:
        figures = [f for run in runs for f in run if f == f]  # NaN: no other cell when camera 0 stalls
        within = bool(figures) and max(figures) <= TARGET_MS
        so_far = so_far and within
        carried = n if so_far else carried
        shown = ", ".join(" / ".join(f"{f:.2f}" if f == f else "-" for f in run) + " ms" for run in runs)
        print(f"  {n} camera{'s' if n > 1 else ''}: {shown}  {'within' if within else 'over'}")
    print(f"  every run within {TARGET_MS:g} ms up to: " + (f"{carried} camera(s)" if carried else "none of the counts"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cameras", type=int, default=8, help="cameras (and cells) of the latency run")
    parser.add_argument("--seconds", type=float, default=4.0, help="length of each measured phase")
    parser.add_argument("--warmup", type=float, default=3.0, help="seconds before measuring")
    parser.add_argument("--random-runs", type=int, default=2, help="runs at drifting and at random phases "
                        "(seeds first-seed .. first-seed + N - 1)")
    parser.add_argument("--quick", action="store_true", help="a smoke test: 2 cameras, short phases")
    parser.add_argument("--cost-child", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--simulator-child", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--phases", help=f"only these latency runs, comma-separated ({','.join(PHASES)}); "
                        "without it every one, the frame cost and the cost per camera")
    parser.add_argument("--first-seed", type=int, default=1, help="seed of the first drift/random run")
    parser.add_argument("--poll-ms", type=float, default=POLL_MS,
                        help="each cell's poller (a connection per unit id) reads its block this often")
    parser.add_argument("--sizing", help="camera counts, comma-separated (e.g. 1,2,4,8): drifting runs of each "
                        "(--random-runs seeds from --first-seed) and a table of the worst cell's read p99 against "
                        f"the {TARGET_MS:g} ms target: how many cameras this machine carries")
    parser.add_argument("--poll-child", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.poll_child:
        poll_child(args.poll_child, args.cameras, args.seconds, args.out, args.poll_ms / 1000)
        return
    if args.cost_child:
        cost_child(args.cost_child, args.seconds, args.warmup)
        return
    if args.simulator_child:
        simulator_child(args.simulator_child)
        return
    if args.quick:
        frame_cost(2, 5, rendered_frames=10)
        latency_run(2, 1.0, 1.0, "together", rendered_frames=20)
        cost_runs([1, 2], 0.5, 0.5, 5)
        return
    print(f"machine: {os.cpu_count()} cores, load average {load()}")
    if args.sizing:
        sizing([int(n) for n in args.sizing.split(",")], args)
        return
    phases = PHASES if args.phases is None else args.phases.split(",")
    if args.phases is None:
        frame_cost(args.cameras, 60)
    for kind in phases:
        seeds = range(args.first_seed, args.first_seed + args.random_runs) if kind in ("drift", "random") else [1]
        for seed in seeds:
            latency_run(args.cameras, args.seconds, args.warmup, kind, seed, poll_ms=args.poll_ms)
    if args.phases is None:
        cost_runs([n for n in (1, 2, 4, 8) if n <= max(args.cameras, 1)] or [1], args.seconds, 2.0, 100)
    print(f"load average at the end: {load()} (other work on the machine shows in every figure above)")


if __name__ == "__main__":
    main()
