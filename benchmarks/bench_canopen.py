"""CANopen node: cost of publish() on the loop, telegram-to-TPDO1 latency, SDO round trip, heartbeat jitter.

Run: `python benchmarks/bench_canopen.py [--telegrams 500] [--remote]` (or `thermal-gateway bench canopen`).
The node runs on its own asyncio loop thread, as in the gateway; a canopen master on a second connection of
the same python-can `virtual` bus (or, with --remote, a `python -m can_remote` server on 127.0.0.1) receives.
Telegrams are published 20 ms apart (above the 10 ms inhibit time, so each one leaves at once).
Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import threading
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import can  # noqa: E402
import canopen  # noqa: E402

from gateway.commands import CommandInbox  # noqa: E402
from gateway.fieldbus.canopen import CanopenPublisher  # noqa: E402
from gateway.fieldbus.eds import eds_path  # noqa: E402
from gateway.profile import Profile  # noqa: E402
from gateway.telegram import SafetyState, Telegram  # noqa: E402
from gateway.view import GatewayCommands  # noqa: E402
from tests.conftest import can_remote_server  # noqa: E402

NODE_ID = 0x20


def _pct(values: list[float], q: float) -> float:
    values = sorted(values)
    return values[min(len(values) - 1, int(q * len(values)))]


def _ms(values: list[float]) -> str:
    return (f"median {statistics.median(values) * 1e3:.3f} ms, p99 {_pct(values, 0.99) * 1e3:.3f} ms, "
            f"max {max(values) * 1e3:.3f} ms (n={len(values)})")


def run(interface: str, channel: str, telegrams: int) -> None:
    profile = Profile()
    profile.canopen.interface, profile.canopen.channel, profile.canopen.node_id = interface, channel, NODE_ID
    profile.canopen.store_parameters = False  # nothing stored in the working directory is merged in
    loop = asyncio.new_event_loop()
    threading.Thread(target=loop.run_forever, daemon=True).start()

    arrivals: dict[int, float] = {}
    beats: list[float] = []
    network = canopen.Network(can.Bus(interface=interface, channel=channel))
    network.NOTIFIER_CYCLE = 0.1
    network.subscribe(0x180 + NODE_ID, lambda _id, data, _t: arrivals.setdefault(
        int.from_bytes(data[5:7], "little"), time.perf_counter()))
    network.subscribe(0x700 + NODE_ID, lambda _id, _data, _t: beats.append(time.perf_counter()))
    network.connect()
    node = network.add_node(NODE_ID, str(eds_path()))
    pub = CanopenPublisher(profile, GatewayCommands(CommandInbox()))
    asyncio.run_coroutine_threadsafe(pub.start(), loop).result(10)
    node.nmt.state = "OPERATIONAL"
    time.sleep(0.3)

    publish_cost: list[float] = []
    sent_at: dict[int, float] = {}

    async def publish(counter: int) -> None:
        t = Telegram(state=SafetyState.RUN, zone_clear_bits=3, counter=counter, people=1)
        start = time.perf_counter()
        pub.publish(t)
        publish_cost.append(time.perf_counter() - start)
        sent_at[counter] = start

    beats.clear()
    for counter in range(1, telegrams + 1):
        asyncio.run_coroutine_threadsafe(publish(counter), loop).result(5)
        time.sleep(0.020)
    time.sleep(0.2)
    latency = [arrivals[c] - sent_at[c] for c in sent_at if c in arrivals]
    heartbeat = [b - a for a, b in zip(beats, beats[1:], strict=False)]

    sdo = []
    for _ in range(200):
        start = time.perf_counter()
        node.sdo.upload(0x2003, 0)
        sdo.append(time.perf_counter() - start)
    block = []
    for _ in range(50):  # 0x1009, 22 bytes: initiate, start, 4 segments, ack, end, end response
        start = time.perf_counter()
        with node.sdo.open(0x1009, 0, "rb", block_transfer=True) as f:
            f.read()
        block.append(time.perf_counter() - start)

    asyncio.run_coroutine_threadsafe(pub.stop(), loop).result(10)
    network.disconnect()
    loop.call_soon_threadsafe(loop.stop)

    print(f"[{interface}] publish() on the loop: {_ms(publish_cost)}")
    print(f"[{interface}] telegram -> TPDO1 at the master: {_ms(latency)}; "
          f"lost {telegrams - len(latency)} of {telegrams}")
    print(f"[{interface}] SDO expedited upload round trip: {_ms(sdo)}")
    print(f"[{interface}] SDO block upload of 22 bytes (0x1009): {_ms(block)}")
    if heartbeat:
        print(f"[{interface}] heartbeat interval (100 ms configured), at the master: {_ms(heartbeat)}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--telegrams", type=int, default=500)
    parser.add_argument("--remote", action="store_true", help="also over python-can-remote on 127.0.0.1")
    args = parser.parse_args(argv)
    run("virtual", f"bench-{uuid.uuid4().hex}", args.telegrams)
    if args.remote:
        with can_remote_server("bench") as url:
            run("remote", url, args.telegrams)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
