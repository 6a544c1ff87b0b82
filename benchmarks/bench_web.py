"""The web side's cost on the gateway loop and what a browser receives.

Run: `python benchmarks/bench_web.py [--seconds 5]` (or `thermal-gateway bench web`).
1. Building one live message (160×120 frame quantised to 16 bit + JSON header) from a snapshot: µs per
   message and bytes (the web server over a fixed snapshot, tests/web/view.py: no runtime).
2. Rendering /metrics from that snapshot: µs per scrape.
3. A real gateway (synthetic camera, real time, Modbus off) runs for --seconds with one WebSocket client
   and one /healthz poller on 127.0.0.1: live messages per second received, /healthz round trip p50/p99.
4. Never-reading live-view clients (--flood N, web.live_max_clients = --flood-limit, default the profile's
   16): a real gateway with Modbus on runs in a thread; a pymodbus client polls every 10 ms for --seconds
   without, then with N raw WebSocket connections that never read: Modbus round trip p50/p99/max, process
   RSS, connections refused (503) and dropped as too slow.
Prints figures; asserts nothing (speed depends on the machine and what else runs on it).
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from gateway.frame import Frame  # noqa: E402
from gateway.profile import load_profile  # noqa: E402
from gateway.runtime import Gateway  # noqa: E402
from gateway.telegram import SafetyState, Telegram  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _profile(*extra: str):
    return load_profile(ROOT / "profiles/demo.yaml", [f"web.port={_free_port()}", "modbus.enabled=false",
                                                      "logging.event_log=''", *extra])


def bench_build(n: int = 300) -> None:
    from tests.web.view import web_server

    server = web_server(_profile())
    rng = np.random.default_rng(1)
    frame = Frame(pixels=(22 + rng.normal(0, 0.05, (120, 160))).astype(np.float32), seq=1, t=0.0)
    telegram = Telegram(state=SafetyState.RUN, zone_clear_bits=7, counter=1, reason="clear")
    server.view.update(frame=frame, telegram=telegram)
    snap = server.view.snapshot()
    server.live_message(snap, telegram)
    t0 = time.perf_counter()
    for _ in range(n):
        message = server.live_message(snap, telegram)
    per = (time.perf_counter() - t0) / n
    print(f"live message build (160x120): {per * 1e6:.0f} us per message, {len(message)} bytes "
          f"({len(message) * 10 / 1024:.0f} KiB/s per client at 10 Hz)")
    server.metrics.render()
    t0 = time.perf_counter()
    for _ in range(n):
        server.metrics.render()
    print(f"/metrics render: {(time.perf_counter() - t0) / n * 1e6:.0f} us per scrape")


async def bench_running(seconds: float) -> None:
    import aiohttp
    profile = _profile("source.synthetic.speed=1")
    gateway = Gateway(profile)
    task = asyncio.create_task(gateway.run())
    base = f"http://127.0.0.1:{profile.web.port}"
    received, rtts = 0, []
    async with aiohttp.ClientSession() as session:
        for _ in range(100):
            try:
                async with session.get(base + "/healthz"):
                    break
            except aiohttp.ClientError:
                await asyncio.sleep(0.05)
        deadline = time.monotonic() + seconds

        async def live() -> None:
            nonlocal received
            async with session.ws_connect(base + "/ws") as ws:
                while time.monotonic() < deadline:
                    try:
                        await ws.receive_bytes(timeout=max(0.01, deadline - time.monotonic()))
                        received += 1
                    except (TimeoutError, TypeError):
                        break

        async def health() -> None:
            while time.monotonic() < deadline:
                t0 = time.perf_counter()
                async with session.get(base + "/healthz") as r:
                    await r.read()
                rtts.append(time.perf_counter() - t0)
                await asyncio.sleep(0.05)

        await asyncio.gather(live(), health())
    fps = gateway.snapshot().stats.fps
    gateway.request_stop()
    await task
    rtts.sort()
    p99 = rtts[min(len(rtts) - 1, int(0.99 * len(rtts)))] if rtts else float("nan")
    print(f"running gateway ({seconds:g} s, synthetic {fps:.1f} fps): {received / seconds:.1f} live messages/s "
          f"received; /healthz round trip p50 {statistics.median(rtts) * 1000:.2f} ms, p99 {p99 * 1000:.2f} ms "
          f"({len(rtts)} requests)")


def _rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _never_reading_client(port: int):
    import base64
    import os
    import socket
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    return s


def bench_flood(n: int, seconds: float, limit: int | None) -> None:
    import threading

    from pymodbus.client import ModbusTcpClient
    modbus_port = _free_port()
    profile = load_profile(ROOT / "profiles/demo.yaml", [
        f"web.port={_free_port()}", f"modbus.port={modbus_port}", "logging.event_log=''",
        "source.synthetic.speed=1", *([f"web.live_max_clients={limit}"] if limit else [])])
    gateway = Gateway(profile)
    loops: list[asyncio.AbstractEventLoop] = []

    async def run() -> None:
        loops.append(asyncio.get_running_loop())
        await gateway.run()

    thread = threading.Thread(target=lambda: asyncio.run(run()), daemon=True)
    thread.start()
    client = ModbusTcpClient("127.0.0.1", port=modbus_port)
    for _ in range(100):
        if client.connect():
            break
        time.sleep(0.1)

    def poll(duration: float) -> list[float]:
        rtts, end = [], time.monotonic() + duration
        while time.monotonic() < end:
            t0 = time.perf_counter()
            client.read_input_registers(0, count=28, device_id=1)
            rtts.append(time.perf_counter() - t0)
            time.sleep(0.01)
        return sorted(rtts)

    def figures(rtts: list[float]) -> str:
        p99 = rtts[min(len(rtts) - 1, int(0.99 * len(rtts)))]
        return (f"p50 {statistics.median(rtts) * 1000:.2f} ms, p99 {p99 * 1000:.2f} ms, max {rtts[-1] * 1000:.2f} ms"
                f" ({len(rtts)} reads)")

    time.sleep(1.0)
    quiet = poll(seconds)
    rss0 = _rss_mib()
    socks = [_never_reading_client(profile.web.port) for _ in range(n)]
    flooded = poll(seconds)
    rss1 = _rss_mib()
    from gateway.web.server import WebStats

    async def web_stats():  # the snapshot is taken on the gateway's loop
        return gateway.snapshot().publishers["web"]

    web = asyncio.run_coroutine_threadsafe(web_stats(), loops[0]).result(timeout=5)
    assert isinstance(web, WebStats)
    print(f"Modbus without live clients: {figures(quiet)}")
    print(f"Modbus with {n} never-reading live clients (limit {profile.web.live_max_clients}): {figures(flooded)}; "
          f"RSS {rss0:.0f} -> {rss1:.0f} MiB; {web.live_refused} refused, {web.slow_clients_dropped} dropped as "
          f"too slow, {web.clients} still connected")
    for s in socks:
        s.close()
    client.close()
    loops[0].call_soon_threadsafe(gateway.request_stop)
    thread.join(timeout=10)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--flood", type=int, default=400, metavar="N", help="never-reading live clients (0 = skip)")
    parser.add_argument("--flood-limit", type=int, default=None, metavar="N", help="web.live_max_clients for it")
    args = parser.parse_args(argv)
    bench_build()
    asyncio.run(bench_running(args.seconds))
    if args.flood:
        bench_flood(args.flood, args.seconds, args.flood_limit)


if __name__ == "__main__":
    main()
