"""An experiment for issue #15, not the product and not part of `make bench`: would a process per camera bring
the 8-camera latency (capture -> Modbus block readable) down on this machine?

    python benchmarks/experiment_camera_processes.py [--cameras 8] [--seconds 10] [--seed 1] [--runs 2]

Each run is done twice, in one minute, over the same frames, drifting phases and pollers as
bench_cameras' latency runs (seed, rates and offsets alike):

- **one process** (the gateway as built): `bench_cameras.latency_run`, every frame on the gateway's loop;
- **a process per camera**: worker i owns camera i's prerendered frames (due at the same instants) and runs
  the same `CellPipeline.process` for it (camera i's pipeline and its cell's safety step; nothing else is
  fed to it), then sends the cell's telegrams over a pipe to the main process, whose real `ModbusPublisher`
  (the only publisher) makes them the unit's block as they come in. Capture -> published is stamped there;
  capture -> read by the same poller process as bench_cameras (a connection per unit id, every --poll-ms).

What the worker leaves out (the gateway's watchdog, commands, web, events) makes the process figures a
lower bound of what the design would give. Figures are printed, never asserted.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import multiprocessing as mp
import sys
import tempfile
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_cameras as bc  # noqa: E402  (the frames, phases, pollers and profile of the latency runs)

WARMUP_S = 3.0


def worker(i: int, cameras: int, port: int, tmp: str, epoch: float, rate: float, end: float,
           conn: Connection) -> None:
    """Camera i in its own process: its frames, its pipeline and its cell's step; telegrams to the pipe."""
    from gateway.cell_pipeline import CellPipeline
    from gateway.profile import load_profile

    profile = load_profile(None, data=bc.profile_data(cameras, port, tmp))
    (camera,) = bc.prerendered(cameras, tmp, 87, only=i)  # rendered now, before the epoch
    camera.fps *= rate
    camera.epoch = epoch
    camera.open()  # frame 0 due at the epoch
    pipeline = CellPipeline(profile, None)
    none: list[Any] = [None] * cameras
    conn.send("ready")
    while time.monotonic() < end:
        frame = camera.read(1.0)
        if frame is not None:
            conn.send((frame.t, pipeline.process(f"cam{i}", frame, none, None, frame.t)))
    conn.send(None)


def processes_run(cameras: int, seconds: float, seed: int, poll_ms: float) -> None:
    from gateway.profile import load_profile
    from gateway.runtime import Gateway

    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    tmp = tempfile.mkdtemp()
    port = bc.free_port()
    profile = load_profile(None, data=bc.profile_data(cameras, port, tmp))
    offsets, rates = bc.phase_plan(cameras, "drift", seed)
    ctx = mp.get_context("spawn")
    epoch = time.monotonic() + 10.0 + 2.0 * cameras  # every worker has rendered its frames by then
    end = epoch + WARMUP_S + seconds
    pipes, workers = [], []
    for i in range(cameras):
        ours, theirs = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=worker, args=(i, cameras, port, tmp, epoch + offsets[i], rates[i], end, theirs))
        proc.start()
        pipes.append(ours)
        workers.append(proc)
    for ours in pipes:
        if ours.recv() != "ready":
            raise SystemExit("a worker did not start")
    if time.monotonic() > epoch:
        raise SystemExit("the workers were not ready by the epoch: give them longer")
    polled = Path(tmp) / "polled.json"
    poller = bc.start_poller(port, cameras, end - time.monotonic() + 1.0, polled, poll_ms)
    capture: dict[tuple[int, int], float] = {}
    published: dict[tuple[int, int], float] = {}

    async def main() -> None:
        gw = Gateway(profile, sources={f"cam{i}": bc.LightCamera(i) for i in range(cameras)})  # never run
        modbus = next(p for p in gw.publishers if p.name == "modbus")
        await modbus.start()
        loop = asyncio.get_running_loop()
        done = asyncio.Event()
        left = [cameras]

        def arrived(ours: Connection) -> None:
            while ours.poll():
                message = ours.recv()
                if message is None:
                    loop.remove_reader(ours.fileno())
                    left[0] -= 1
                    if not left[0]:
                        done.set()
                    return
                t, telegrams = message
                for telegram in telegrams:
                    modbus.publish(telegram)
                    published[(telegram.cell, telegram.counter)] = time.monotonic()
                    capture[(telegram.cell, telegram.counter)] = t

        for ours in pipes:
            loop.add_reader(ours.fileno(), arrived, ours)
        await done.wait()
        await asyncio.sleep(1.0)  # the pollers' last reads
        await modbus.stop()

    asyncio.run(main())
    poller.wait(timeout=60)
    for proc in workers:
        proc.join(10)
    first_seen, rounds, errors = bc.read_polled(polled)
    pub_all: list[float] = []
    read_all: list[float] = []
    worst: list[tuple[float, float, int]] = []
    for cell in range(cameras):
        pub, read, _ = bc.cell_latencies(capture, published, first_seen, cell, epoch + WARMUP_S)
        pub_all += pub
        read_all += read
        worst.append((bc.pct(read, 99), bc.pct(pub, 99), cell))
    print(f"  a process per camera: {len(pub_all)} frames; capture -> published p50 {bc.pct(pub_all, 50):.2f} "
          f"p99 {bc.pct(pub_all, 99):.2f} ms, -> read p50 {bc.pct(read_all, 50):.2f} p99 {bc.pct(read_all, 99):.2f}"
          f" ms ({len(pub_all) - len(read_all)} not seen); the worst cell: cell{max(worst)[2]} read p99 "
          f"{max(worst)[0]:.2f} ms, the worst published p99 {max(w[1] for w in worst):.2f} ms; "
          f"{len(rounds)} reads, {errors} errors")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cameras", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=10.0, help="measured seconds of each run")
    parser.add_argument("--seed", type=int, default=1, help="drifting phases of the first run (as bench_cameras)")
    parser.add_argument("--runs", type=int, default=2, help="runs, seeds seed .. seed + runs - 1")
    parser.add_argument("--poll-ms", type=float, default=bc.POLL_MS)
    args = parser.parse_args()
    print(f"machine: {mp.cpu_count()} cores, load average {bc.load()}")
    for seed in range(args.seed, args.seed + args.runs):
        print(f"drifting seed {seed}, one process (the gateway as built):")
        bc.latency_run(args.cameras, args.seconds, WARMUP_S, "drift", seed, poll_ms=args.poll_ms)
        print(f"drifting seed {seed}, a process per camera:")
        processes_run(args.cameras, args.seconds, seed, args.poll_ms)
    print(f"load average at the end: {bc.load()}")


if __name__ == "__main__":
    main()
