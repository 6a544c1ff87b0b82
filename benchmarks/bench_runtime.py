"""Runtime: latency from a frame's capture to its telegram being readable over Modbus and sent on CAN,
and memory over a long fast replay.

    python benchmarks/bench_runtime.py [--seconds 20] [--rss-frames 1000000]

Latency: the whole gateway in this process (synthetic camera at 8.7 Hz, then a replay at 100 Hz), the
Modbus server on 127.0.0.1 polled by a pymodbus client in another thread every millisecond, CANopen on a
python-can virtual bus received by a listener. For each telegram: capture time (Frame.t, monotonic) →
(a) the moment publish() returned (the block is readable from then on), (b) the moment the polling client
first read that counter, (c) the moment TPDO1 with that counter arrived on the bus.
Memory: `thermal-gateway run --replay ../shared/data/mlx90641-den --speed 0` looped for N frames as a
separate process, RSS sampled every second from /proc.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.conftest import Observer  # noqa: E402  (a watching publisher, as the tests use)

NODE_ID = 0x20


def latency_text(values: list[float]) -> str:
    if not values:
        return "n/a"
    a = np.array(values) * 1000
    return f"p50 {np.percentile(a, 50):6.2f} ms  p99 {np.percentile(a, 99):6.2f} ms  max {a.max():6.2f} ms  (n={len(a)})"


def poll_counters(port: int, first_seen: dict[int, float], stop: threading.Event) -> None:
    """Polls the status block every millisecond; the first time each counter value was read."""
    from pymodbus.client import ModbusTcpClient

    client = ModbusTcpClient("127.0.0.1", port=port, timeout=1)
    while not client.connect() and not stop.is_set():
        time.sleep(0.05)
    while not stop.is_set():
        try:
            rr = client.read_input_registers(0, count=28, device_id=1)
        except Exception:
            break
        if not rr.isError():
            first_seen.setdefault(rr.registers[3], time.monotonic())
        time.sleep(0.001)
    client.close()


class CaptureStamp(Observer):
    """A publisher that notes, per telegram counter, its frame's capture time (and when it was published)."""

    name = "stamp"

    def __init__(self, gw, capture_t: dict[int, float], published_t: dict[int, float] | None = None) -> None:
        self.gw, self.capture_t, self.published_t = gw, capture_t, published_t

    def publish(self, telegram) -> None:
        frame = self.gw.pipeline.last_frame
        if frame is not None and telegram.counter not in self.capture_t and not telegram.fault_bits:
            self.capture_t[telegram.counter] = frame.t
            if self.published_t is not None:
                self.published_t[telegram.counter] = time.monotonic()


def latency_run(label: str, overrides: list[str], seconds: float) -> None:
    import can
    import canopen

    from gateway.fieldbus import pdo
    from gateway.fieldbus.canopen import eds_path
    from gateway.profile import load_profile
    from gateway.runtime import Gateway
    from tests.conftest import free_port  # noqa: E402  (the same helper the tests use)

    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)  # the poller's retries before the server is up
    port = free_port()
    channel = f"bench-{uuid.uuid4().hex[:8]}"
    tmp = tempfile.mkdtemp()
    profile = load_profile(ROOT / "profiles" / "demo.yaml", overrides=[
        *overrides, f"modbus.port={port}", "web.enabled=false", f"logging.event_log={tmp}/events.jsonl",
        "canopen.enabled=true", "canopen.interface=virtual", f"canopen.channel={channel}",
        f"canopen.node_id={NODE_ID}", "canopen.tpdo_inhibit_ms=0", "logging.level=WARNING"])
    capture_t: dict[int, float] = {}
    published_t: dict[int, float] = {}
    modbus_t: dict[int, float] = {}
    can_t: dict[int, float] = {}
    layout = pdo.read_map(canopen.import_od(str(eds_path()), NODE_ID), "TPDO1", 0x1800, 0x1A00)
    master = can.Bus(interface="virtual", channel=channel)

    def on_can(msg: can.Message) -> None:
        if msg.arbitration_id == 0x180 + NODE_ID:
            counter = pdo.unpack(layout, msg.data)[(0x2003, 0)]
            can_t.setdefault(counter, time.monotonic())

    notifier = can.Notifier(master, [on_can])
    stop = threading.Event()

    async def main() -> Gateway:
        gw = Gateway(profile, max_seconds=seconds)
        gw.publishers.append(CaptureStamp(gw, capture_t, published_t))
        task = asyncio.create_task(gw.run())
        await asyncio.sleep(0.3)
        master.send(can.Message(arbitration_id=0, data=[0x01, NODE_ID], is_extended_id=False))
        await task
        return gw

    poller = threading.Thread(target=poll_counters, args=(port, modbus_t, stop), daemon=True)
    poller.start()
    gw = asyncio.run(main())
    stop.set()
    poller.join(2)
    notifier.stop()
    master.shutdown()
    counters = sorted(capture_t)[5:]  # skip the start-up frames
    pub = [published_t[c] - capture_t[c] for c in counters]
    mod = [modbus_t[c] - capture_t[c] for c in counters if c in modbus_t]
    cn = [can_t[c] - capture_t[c] for c in counters if c in can_t]
    print(f"{label}: {gw.stats.frames} frames, {gw.slot.dropped} dropped, fps {gw.stats.fps():.1f}, "
          f"late telegrams {gw.stats.late_telegrams} (LoopStats.late_telegrams, /metrics late_telegrams_total)")
    print(f"  capture -> published (block readable): {latency_text(pub)}")
    print(f"  capture -> read by a Modbus client:    {latency_text(mod)}   ({len(counters) - len(mod)} telegrams not seen "
          "by the 1 ms poller)")
    print(f"  capture -> TPDO1 on the CAN bus:       {latency_text(cn)}   ({len(counters) - len(cn)} without a TPDO1 "
          "of their own: on-change PDOs coalesce identical telegrams)")


def _rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def rss_run(frames: int) -> None:
    data = ROOT.parent / "shared" / "data" / "mlx90641-den"
    if not data.is_dir():
        print(f"memory: skipped, {data} is missing")
        return
    tmp = tempfile.mkdtemp()
    from tests.conftest import free_port
    cmd = [sys.executable, "-m", "gateway", "run", "--profile", str(ROOT / "profiles" / "demo.yaml"),
           "--replay", str(data), "--speed", "0", "--frames", str(frames),
           "--set", "source.replay.loop=true", "--set", "web.enabled=false",
           "--set", f"modbus.port={free_port()}", "--set", f"logging.event_log={tmp}/events.jsonl",
           "--set", "logging.level=WARNING", "--set", "zones=[{name: cell, role: protective, rect: [0, 0, 16, 12]}]",
           "--set", "zone_sets=[]", "--set", "fences=[]"]  # the recording is 16x12; run refuses an empty layout
    start = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    samples: list[tuple[float, int]] = []
    while proc.poll() is None:
        kb = _rss_kb(proc.pid)
        if kb:
            samples.append((time.monotonic() - start, kb))
        time.sleep(1.0)
    elapsed = time.monotonic() - start
    if proc.returncode != 0 or not samples:
        print(f"memory: the replay failed (exit {proc.returncode}): {proc.stderr.read()[-2000:]}")
        return
    samples = [s for s in samples if s[0] >= 5.0] or samples  # after imports and start-up
    t = np.array([s[0] for s in samples])
    mb = np.array([s[1] for s in samples]) / 1024
    settled = mb[len(mb) // 10:] if len(mb) >= 10 else mb
    ts = t[len(t) // 10:] if len(t) >= 10 else t
    slope = float(np.polyfit(ts, settled, 1)[0]) * 60 if len(ts) > 2 else 0.0
    print(f"memory: {frames} frames (mlx90641-den looped, speed 0) in {elapsed:.0f} s = {frames / elapsed:.0f} fps; "
          f"RSS at 5 s {mb[0]:.0f} MB, max {mb.max():.0f} MB, last {mb[-1]:.0f} MB; "
          f"slope after the first tenth {slope:+.2f} MB/min")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="length of each latency run")
    parser.add_argument("--rss-frames", type=int, default=int(os.environ.get("BENCH_RSS_FRAMES", 1_000_000)))
    args = parser.parse_args()
    rec_dir = Path(tempfile.mkdtemp()) / "rec100"
    _make_recording(rec_dir)
    latency_run("synthetic camera, 8.7 Hz", ["source.synthetic.speed=1"], args.seconds)
    latency_run("replay, 100 Hz", ["source.kind=replay", f"source.replay.path={rec_dir}", "source.replay.speed=1",
                                   "source.replay.fps=100", "source.replay.loop=true"], args.seconds)
    if args.rss_frames > 0:
        rss_run(args.rss_frames)


def _make_recording(path: Path) -> None:
    """A few seconds of the synthetic demo cell, recorded once and replayed at 100 Hz."""
    subprocess.run([sys.executable, "-m", "gateway", "record", "--seconds", "20", str(path),
                    "--profile", str(ROOT / "profiles" / "demo.yaml")], cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL)


if __name__ == "__main__":
    main()
