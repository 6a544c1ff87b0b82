"""Per-frame latency and offline throughput of the `presence` detector (and the `mog2` baseline).

Frames: the synthetic source's `demo` scenario (an operator and a visitor in a cobot cell, a warm machine
and a monitor in view, FFCs) rendered at speed 0 before timing, so only `detect()` is timed. Each frame is
timed twice over: wall time (time.perf_counter_ns) and this thread's CPU time (time.thread_time_ns); on a
machine shared with other work the wall-time tail measures the scheduler, the CPU time the detector.
The first 10 frames (warm-up) are not counted. Offline frames per second = frames / total wall time of
the timed loop. Target for 160×120: p99 <= 1 ms per frame. Printed, never asserted.

    python benchmarks/bench_presence.py [--frames N] [--detectors presence,mog2]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
from bench_detectors import source_frames  # the same frames the detector bench reads

from gateway.detection import make_detector
from gateway.frame import Frame
from gateway.profile import DetectorConfig
from gateway.sources.synthetic import SyntheticConfig

WARMUP = 10
SIZES = [(160, 120), (80, 60), (32, 24), (16, 12)]
TARGET_P99_US = 1000.0


def demo_frames(width: int, height: int, n: int) -> list[Frame]:
    """n valid frames of the demo scenario at this size (looping)."""
    from gateway.sources.synthetic import SyntheticSource

    source = SyntheticSource(SyntheticConfig(scenario="demo", width=width, height=height, speed=0, loop=True))
    source.open()
    frames: list[Frame] = []
    try:
        while len(frames) < n:
            f = source.read(0.0)
            if f is not None and f.pixels.shape == (height, width) and np.isfinite(f.pixels).all():
                frames.append(f)
    finally:
        source.close()
    return frames


def timed_detect(det, frames: list[Frame]) -> tuple[np.ndarray, np.ndarray, float]:
    """Wall and CPU time of det.detect per frame (µs) after WARMUP frames, and the wall time of those frames (s)."""
    wall, cpu = [], []
    start = time.perf_counter_ns()
    for i, f in enumerate(frames):
        w0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        det.detect(f)
        c1, w1 = time.thread_time_ns(), time.perf_counter_ns()
        if i >= WARMUP:
            wall.append(w1 - w0)
            cpu.append(c1 - c0)
        if i == WARMUP - 1:
            start = time.perf_counter_ns()
    return np.asarray(wall) / 1000.0, np.asarray(cpu) / 1000.0, (time.perf_counter_ns() - start) / 1e9


def time_detector(kind: str, frames: list[Frame]) -> dict[str, float]:
    w, c, total_s = timed_detect(make_detector(DetectorConfig(kind=kind)), frames)
    return {"frames": float(len(w)), "wall_p50": float(np.percentile(w, 50)), "wall_p99": float(np.percentile(w, 99)),
            "wall_max": float(w.max()), "cpu_p50": float(np.percentile(c, 50)),
            "cpu_p99": float(np.percentile(c, 99)), "cpu_max": float(c.max()), "fps": len(w) / total_s}


def scenario_frames(name: str, n: int) -> list[Frame]:
    """The first n valid 160×120 frames of a built-in scenario (not looping past its end)."""
    return source_frames(SyntheticConfig(scenario=name, speed=0, loop=False), n)


def taught_run(n_timed: int) -> None:
    """Teach-in (CPU time of teach_finish on 60 s of frames) and detect() with the taught model, 160×120.

    cobot-approach: the arm sweeps (4 s cycle) and the conveyor runs; 60 s of frames (522) are taught
    (on the empty cobot-empty cell of the same layout); detect() is timed on cobot-approach's frames (the
    arm, the conveyor, then people beside it) with a model of the default 30 s teach-in.
    """
    teach = scenario_frames("cobot-empty", 522)
    det = make_detector(DetectorConfig(kind="presence"))
    det.teach_start(teach[0].t)  # type: ignore[attr-defined]
    for f in teach:
        det.detect(f)
    c0 = time.process_time()
    model = det.teach_finish(teach[-1].t)  # type: ignore[attr-defined]
    teach_cpu = time.process_time() - c0
    print(f"teach-in: {model.frames} frames ({model.duration_s:.0f} s of camera time), teach_finish CPU "
          f"{teach_cpu:.2f} s  target <= 2 s: {'met' if teach_cpu <= 2.0 else 'MISSED'}; "
          f"{model.info['dynamic_px']} px of moving machinery")
    # detect() runs with a model of the default teach-in length (detector.presence.teach_duration_s, 30 s)
    det = make_detector(DetectorConfig(kind="presence"))
    n_default = round(DetectorConfig().presence.teach_duration_s * teach[0].meta.get("fps", 8.7)) \
        if isinstance(teach[0].meta, dict) and "fps" in teach[0].meta else 261
    det.teach_start(teach[0].t)  # type: ignore[attr-defined]
    for f in teach[:n_default]:
        det.detect(f)
    det.load_taught(det.teach_finish(teach[n_default - 1].t))  # type: ignore[attr-defined]
    frames = scenario_frames("cobot-approach", 1044)
    frames = (frames * (1 + (n_timed + WARMUP) // len(frames)))[:n_timed + WARMUP]
    w, c, _ = timed_detect(det, frames)
    p99 = float(np.percentile(w, 99))
    print(f"{'taught':9s} {'160x120':>8s} {np.percentile(w, 50):9.0f} {p99:9.0f} {w.max():9.0f} "
          f"{np.percentile(c, 50):8.0f} {np.percentile(c, 99):8.0f} {c.max():8.0f} {len(w) / (w.sum() / 1e6):7.0f}"
          f"  target p99 <= 1000 µs: "
          + ("met" if p99 <= TARGET_P99_US else "met in CPU time" if np.percentile(c, 99) <= TARGET_P99_US
             else "MISSED"))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000, help="timed frames per detector and size")
    ap.add_argument("--detectors", default="presence,mog2")
    ap.add_argument("--taught-only", action="store_true", help="only the teach-in and taught-model figures")
    args = ap.parse_args(argv)
    kinds = [k.strip() for k in args.detectors.split(",") if k.strip()]
    load = os.getloadavg()
    print(f"presence benchmark: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, numpy {np.__version__}, "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"frames: synthetic demo scenario, {args.frames} timed per detector and size after {WARMUP} warm-up")
    print(f"{'detector':9s} {'size':>8s} {'wall p50':>9s} {'wall p99':>9s} {'wall max':>9s} "
          f"{'cpu p50':>8s} {'cpu p99':>8s} {'cpu max':>8s} {'fps':>7s}   (µs per frame)")
    if "presence" in kinds:
        taught_run(args.frames)
    for width, height in ([] if args.taught_only else SIZES):
        frames = demo_frames(width, height, args.frames + WARMUP)
        for kind in kinds:
            try:
                r = time_detector(kind, frames)
            except RuntimeError as err:  # mog2 without OpenCV
                print(f"{kind:9s} {width}x{height:<4d} skipped: {err}")
                continue
            flag = ""
            if (width, height) == (160, 120) and kind == "presence":
                flag = "  target p99 <= 1000 µs: " + ("met" if r["wall_p99"] <= TARGET_P99_US else
                                                     ("met in CPU time" if r["cpu_p99"] <= TARGET_P99_US
                                                      else "MISSED"))
            print(f"{kind:9s} {f'{width}x{height}':>8s} {r['wall_p50']:9.0f} {r['wall_p99']:9.0f} "
                  f"{r['wall_max']:9.0f} {r['cpu_p50']:8.0f} {r['cpu_p99']:8.0f} {r['cpu_max']:8.0f} "
                  f"{r['fps']:7.0f}{flag}")


if __name__ == "__main__":
    main()
