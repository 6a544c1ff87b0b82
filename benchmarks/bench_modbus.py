"""Modbus TCP server throughput and latency: 16 clients poll the 28-register block while telegrams are published.

Run: `python benchmarks/bench_modbus.py [--clients 16] [--seconds 10] [--rate 8.7]` (or `thermal-gateway bench`).
The server and its publisher run in this process on one asyncio loop, as in the gateway; the clients run in
a second process (raw asyncio sockets, one outstanding FC4 request each, every answer's CRC checked), so
their CPU time is not counted against the server's loop. Prints figures; asserts nothing.
Targets: >= 2,000 requests/s, p99 <= 10 ms, no late publish tick (late: more than 10 ms after it was due).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import struct
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gateway.fieldbus.modbus import ModbusConnection, ModbusPublisher  # noqa: E402
from gateway.profile import load_profile  # noqa: E402
from gateway.telegram import SafetyState, Telegram, TelegramError, decode, next_counter  # noqa: E402
from gateway.view import GatewayCommands  # noqa: E402

LATE_S = 0.010
READ_BLOCK = struct.pack(">HHHBBHH", 0, 0, 6, 1, 4, 0, 28)  # MBAP (tid patched per request) + FC4 0..27


async def _client(port: int, deadline: float, interval: float, latencies: list[float], errors: list[str]) -> None:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    tid = 0
    request = bytearray(READ_BLOCK)
    due = time.perf_counter()
    while time.perf_counter() < deadline:
        if interval:  # paced like a PLC's poll cycle; a late poll goes out at once (no catching up)
            due += interval
            await asyncio.sleep(max(0.0, due - time.perf_counter()))
            due = max(due, time.perf_counter() - interval)
        tid = (tid + 1) & 0xFFFF
        struct.pack_into(">H", request, 0, tid)
        start = time.perf_counter()
        writer.write(request)
        header = await reader.readexactly(9)
        body = await reader.readexactly(struct.unpack_from(">H", header, 4)[0] - 3)
        latencies.append(time.perf_counter() - start)
        if struct.unpack_from(">H", header, 0)[0] != tid or header[7] != 4 or len(body) != 56:
            errors.append(f"bad answer {header.hex()}")
            continue
        try:
            decode(struct.unpack(">28H", body))
        except TelegramError as err:
            errors.append(str(err))
    writer.close()


async def _client_worker(port: int, clients: int, seconds: float, interval: float) -> dict:
    deadline = time.perf_counter() + seconds
    latencies: list[float] = []
    errors: list[str] = []
    started = time.perf_counter()
    await asyncio.gather(asyncio.sleep(seconds),  # clients=0: the baseline, the publisher alone
                         *(_client(port, deadline, interval, latencies, errors) for _ in range(clients)))
    return {"requests": len(latencies), "elapsed": time.perf_counter() - started, "latencies": latencies,
            "errors": errors[:5], "error_count": len(errors)}


async def _serve(clients: int, seconds: float, rate: float, interval: float) -> tuple[dict, dict, dict]:
    sock_port = _free_port()
    profile = load_profile(data={"modbus": {"port": sock_port, "max_clients": max(16, clients + 1)}})
    pub = ModbusPublisher(profile, GatewayCommands())
    await pub.start()
    loop = asyncio.get_running_loop()
    ticks = {"due": 0, "run": 0, "late": 0, "dropped": 0, "lateness": []}
    stop = asyncio.Event()

    async def publish() -> None:
        period = 1.0 / rate
        t0 = loop.time()
        k, counter = 0, 0
        while not stop.is_set():
            due = t0 + k * period
            await asyncio.sleep(max(0.0, due - loop.time()))
            now = loop.time()
            behind = int((now - due) / period)  # whole periods missed: those ticks are dropped
            if behind:
                ticks["dropped"] += behind
                k += behind
                due = t0 + k * period
            counter = next_counter(counter)
            pub.publish(Telegram(state=SafetyState(counter % 3), counter=counter, zone_clear_bits=counter & 3))
            lateness = now - due
            ticks["lateness"].append(lateness)
            ticks["run"] += 1
            ticks["late"] += lateness > LATE_S
            k += 1

    publisher = asyncio.create_task(publish())
    proc = await asyncio.create_subprocess_exec(
        sys.executable, __file__, "--client-worker", str(pub.port), "--clients", str(clients),
        "--seconds", str(seconds), "--interval-ms", str(interval * 1000), stdout=subprocess.PIPE)
    out, _ = await proc.communicate()
    stop.set()
    await publisher
    stats = pub.stats()
    await pub.stop()
    ticks["due"] = ticks["run"] + ticks["dropped"]
    return json.loads(out), ticks, stats


class _NullTransport(asyncio.Transport):
    """Stands in for the socket so that only the server's own work per request is timed."""

    def write(self, data: bytes) -> None:
        pass

    def get_write_buffer_size(self) -> int:
        return 0

    def get_extra_info(self, name: str):
        return ("127.0.0.1", 1) if name == "peername" else None

    def close(self) -> None:
        pass

    def abort(self) -> None:
        pass


async def _cpu_per_request(n: int = 20000) -> tuple[float, float]:
    """µs of the server's Python per FC4 0-27 request and per refused request, without any socket."""
    profile = load_profile(data={"modbus": {"port": _free_port()}})
    pub = ModbusPublisher(profile, GatewayCommands())
    await pub.start()
    conn = ModbusConnection(pub)  # framing, checks and answer, as for a socket's connection
    conn.connection_made(_NullTransport())
    figures = []
    for fc, count in ((4, 28), (4, 200)):
        adu = struct.pack(">HHHBBHH", 1, 0, 6, 1, fc, 0, count)
        start = time.perf_counter()
        for _ in range(n):
            conn.data_received(adu)
        figures.append((time.perf_counter() - start) / n * 1e6)
    await pub.stop()
    return figures[0], figures[1]


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=8.7, help="telegrams per second (the Lepton's 8.7 Hz)")
    parser.add_argument("--interval-ms", type=float, default=None,
                        help="each client's poll cycle; 0 = back to back (default: both phases, 0 and 7.5 ms)")
    parser.add_argument("--client-worker", type=int, metavar="PORT", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.client_worker:
        result = asyncio.run(_client_worker(args.client_worker, args.clients, args.seconds,
                                            (args.interval_ms or 0) / 1000))
        print(json.dumps(result))
        return 0
    if args.interval_ms is not None:
        _phase(args, args.clients, args.interval_ms)
        return 0
    read_us, refused_us = asyncio.run(_cpu_per_request())
    print(f"modbus: server work per request without sockets: FC4 0-27 {read_us:.0f} us, "
          f"refused (FC4 quantity 200 > 125: exception 03) {refused_us:.0f} us")
    _phase(args, 0, 0.0)  # baseline: how late the ticks are on this machine with no Modbus load at all
    for interval_ms in (0.0, 7.5):
        _phase(args, args.clients, interval_ms)
    return 0


def _phase(args: argparse.Namespace, clients: int, interval_ms: float) -> None:
    result, ticks, stats = asyncio.run(_serve(clients, args.seconds, args.rate, interval_ms / 1000))
    lat_ms = [x * 1000 for x in result["latencies"]]
    rps = result["requests"] / result["elapsed"]
    p50, p99 = _percentile(lat_ms, 0.50), _percentile(lat_ms, 0.99)
    late_ms = [x * 1000 for x in ticks["lateness"]]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    if not clients:
        print(f"modbus: baseline, no clients, telegrams at {args.rate:g} Hz for {args.seconds:g} s "
              f"(load average {load:.2f} on {os.cpu_count()} CPUs): ticks {ticks['run']}, late {ticks['late']}, "
              f"dropped {ticks['dropped']}; lateness p99 {_percentile(late_ms, 0.99):.2f} ms, "
              f"max {max(late_ms, default=0):.2f} ms")
        return
    cycle = f"each every {interval_ms:g} ms" if interval_ms else "back to back"
    print(f"modbus: {clients} clients x {args.seconds:g} s polling FC4 0-27 {cycle}, "
          f"telegrams at {args.rate:g} Hz (load average {load:.2f} on {os.cpu_count()} CPUs)")
    print(f"modbus: requests {result['requests']} in {result['elapsed']:.2f} s = {rps:.0f} requests/s; "
          f"bad answers/CRC {result['error_count']}; server exceptions {stats.exceptions}")
    print(f"modbus: latency p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {max(lat_ms, default=0):.2f} ms, "
          f"mean {statistics.fmean(lat_ms) if lat_ms else 0:.2f} ms")
    print(f"modbus: publish ticks {ticks['run']} run of {ticks['due']} due; late (> {LATE_S * 1000:g} ms) "
          f"{ticks['late']}, dropped {ticks['dropped']}; lateness p99 {_percentile(late_ms, 0.99):.2f} ms, "
          f"max {max(late_ms, default=0):.2f} ms")
    ok = {"requests/s >= 2000": rps >= 2000, "p99 <= 10 ms": p99 <= 10,
          "no late or dropped tick": ticks["late"] == 0 and ticks["dropped"] == 0}
    print("modbus: targets: " + ", ".join(f"{k}: {'met' if v else 'NOT met'}" for k, v in ok.items()))


if __name__ == "__main__":
    raise SystemExit(main())
