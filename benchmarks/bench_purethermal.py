"""Per-frame cost of the purethermal source above the kernel: telemetry split and decode, fault checks,
conversion of the Y16 centikelvin pixels to °C float32 (PureThermalSource._frame on a dequeued buffer).

Frames: the real Lepton 3.5 recording ../shared/data/lepton-background (160×120 centikelvin) with generated
160×122 telemetry footers; a flat frame when the recording is absent. USB transfer and the driver are not
included (no board here). Printed, not asserted.

    python benchmarks/bench_purethermal.py [--frames N]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from gateway.lepton.telemetry import encode_telemetry, with_footer
from gateway.lepton.v4l2 import RawFrame
from gateway.sources.purethermal import PureThermalConfig, PureThermalSource

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "lepton-background" / "frames.npy"
WARMUP = 20


def raw_frames() -> tuple[list[np.ndarray], str]:
    if DATA.exists():
        images, what = np.load(DATA), f"{DATA.parent.name} ({DATA.parent})"
    else:
        images, what = np.full((4, 120, 160), 29315, dtype=np.uint16), "flat 20 °C frames (recording absent)"
    frames = [with_footer(img, encode_telemetry(frame_counter=1000 + 3 * i, uptime_ms=115 * i))
              for i, img in enumerate(images)]
    return frames, what


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2000)
    args = parser.parse_args(argv)
    frames, what = raw_frames()
    source = PureThermalSource(PureThermalConfig())
    source.telemetry_rows = 2
    times = []
    for i in range(args.frames + WARMUP):
        raw = RawFrame(frames[i % len(frames)].copy(), i)
        raw.data[-2, 20] = (1000 + 3 * i) & 0xFFFF  # keep the telemetry counter advancing across the loop
        raw.data[-2, 21] = (1000 + 3 * i) >> 16
        t0 = time.perf_counter_ns()
        source._frame(raw, float(i))
        times.append(time.perf_counter_ns() - t0)
    us = np.array(times[WARMUP:]) / 1000.0
    print(f"purethermal per-frame source cost (160x122 Y16 -> Frame), {args.frames} frames of {what}")
    print(f"  machine: {platform.machine()} {platform.python_implementation()} {platform.python_version()}, "
          f"{os.cpu_count()} CPUs")
    print(f"  median {np.median(us):.1f} µs  p99 {np.percentile(us, 99):.1f} µs  max {us.max():.1f} µs  "
          f"(a frame arrives every {1e6 / 8.7:.0f} µs at 8.7 fps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
