"""Per-frame latency of the reference detectors (paper Methods A, B, hybrid) on 160×120 frames.

Frames: the synthetic source's `demo` scenario (a person walking through a cobot cell) rendered at speed 0
before timing, so only `detect()` is timed (time.perf_counter_ns around each call). The first 10 frames
of each detector are warm-up and not counted. Also run on 80×60, 32×24 and 16×12 for comparison.
Target for 160×120: p99 <= 200 µs (the paper reports 6-10 ms maximum on its hardware). Printed, not asserted.

    python benchmarks/bench_detectors.py [--frames N] [--detectors motion,regions,hybrid]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from gateway.detection import make_detector
from gateway.evaluation import Latency
from gateway.frame import Frame
from gateway.profile import DetectorConfig
from gateway.sources.synthetic import SyntheticConfig

WARMUP = 10
SIZES = [(160, 120), (80, 60), (32, 24), (16, 12)]
TARGET_P99_US = 200.0


def source_frames(config: SyntheticConfig, n: int) -> list[Frame]:
    """Up to n valid frames of the synthetic source with this configuration (fewer if it ends first)."""
    from gateway.sources import EndOfStream
    from gateway.sources.synthetic import SyntheticSource

    source = SyntheticSource(config)
    source.open()
    frames: list[Frame] = []
    try:
        while len(frames) < n:
            try:
                f = source.read(0.0)
            except EndOfStream:
                break
            if f is not None and f.pixels.shape == (config.height, config.width) and np.isfinite(f.pixels).all():
                frames.append(f)
    finally:
        source.close()
    return frames


def synthetic_frames(width: int, height: int, n: int) -> tuple[list[Frame], str]:
    """n frames of the demo scenario at this size, or a constructed walking-person scene without it."""
    try:
        import gateway.sources.synthetic  # noqa: F401
    except ImportError:
        return constructed_frames(width, height, n), "constructed scene (synthetic source unavailable)"
    config = SyntheticConfig(scenario="demo", width=width, height=height, speed=0, loop=True)
    return source_frames(config, n), "synthetic demo scenario"


def constructed_frames(width: int, height: int, n: int) -> list[Frame]:
    rng = np.random.default_rng(1)
    base = (22.0 + rng.normal(0, 0.05, (height, width))).astype(np.float32)
    frames = []
    pw, ph = max(1, width // 8), max(1, height // 2)
    for i in range(n):
        px = base + rng.normal(0, 0.02, (height, width)).astype(np.float32)
        x = (i * max(1, width // 80)) % (width - pw)
        px[height // 4: height // 4 + ph, x:x + pw] += 10.0
        frames.append(Frame(pixels=px, seq=i + 1, t=i / 8.7))
    return frames


def time_detector(kind: str, frames: list[Frame]) -> tuple[Latency, float]:
    det = make_detector(DetectorConfig(), kind)
    samples = np.empty(len(frames), dtype=np.int64)
    positives = 0
    for i, frame in enumerate(frames):
        t0 = time.perf_counter_ns()
        d = det.detect(frame)
        samples[i] = time.perf_counter_ns() - t0
        positives += d.present
    return Latency.from_ns(samples[WARMUP:]), positives / len(frames)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=600)
    parser.add_argument("--detectors", default="motion,regions,hybrid")
    args = parser.parse_args(argv)
    kinds = [k for k in args.detectors.split(",") if k]
    print(f"detector latency per frame, µs (time.perf_counter_ns around detect(); {WARMUP} warm-up frames "
          f"not counted); python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} (other work on the machine inflates p99 and max)")
    print(f"{'size':>8} {'detector':<11} {'frames':>6} {'positive':>8} {'p50':>8} {'p99':>8} {'max':>8}  note")
    for width, height in SIZES:
        frames, source = synthetic_frames(width, height, args.frames + WARMUP)
        for kind in kinds:
            lat, positive = time_detector(kind, frames)
            note = ""
            if (width, height) == (160, 120):
                ok = lat.p99 is not None and lat.p99 <= TARGET_P99_US
                note = f"target p99 <= {TARGET_P99_US:.0f}: {'met' if ok else 'NOT met'}"
            print(f"{width:>4}x{height:<3} {kind:<11} {len(frames) - WARMUP:>6} {positive:>8.1%} "
                  f"{lat.p50:>8.0f} {lat.p99:>8.0f} {lat.max:>8.0f}  {note}")
        print(f"{'':>8} frames: {source}")


if __name__ == "__main__":
    main()
