"""Synthetic source: how fast it renders, and how close its noise is to a real Lepton 3.5.

1. Generation speed: 10 minutes of the `demo` scenario (5220 frames at 8.7 Hz, looped) at 160×120, and
   per-frame cost at 80×60, 32×24 and 16×12 (wall time with time.perf_counter, CPU time with
   time.process_time; the machine may be shared, so CPU time is the steadier figure).
2. `thermal-gateway record --seconds 600` end to end (render + write frames.npy/labels.csv) into a
   temporary folder, timed as a subprocess.
3. The size of one standing person in pixels for a few mounting heights.
4. Noise statistics (gateway.sources.synthetic.noise_statistics) of the `empty` scenario next to the
   real recording ../shared/data/lepton-background (FLIR Lepton 3.5, 171 frames), when it is present.
Figures are printed, never asserted.

    python benchmarks/bench_synthetic.py [--minutes M] [--no-record]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gateway.profile import load_profile
from gateway.recording import load_recording
from gateway.sources.synthetic import SyntheticConfig, SyntheticSource, noise_statistics

ROOT = Path(__file__).resolve().parent.parent
REAL = ROOT.parent / "shared" / "data" / "lepton-background"
SIZES = [(160, 120), (80, 60), (32, 24), (16, 12)]


def time_generation(width: int, height: int, frames: int) -> tuple[float, float]:
    """(wall s, CPU s) to read `frames` frames of the looped demo at this size, speed 0."""
    profile = load_profile(ROOT / "profiles" / "demo.yaml")
    cfg = profile.source.synthetic.model_copy(update={"width": width, "height": height, "speed": 0,
                                                      "loop": True})
    src = SyntheticSource(cfg, zones=profile.zones if width == 160 else None)
    wall, cpu = time.perf_counter(), time.process_time()
    src.open()
    got = 0
    while got < frames:
        if src.read(1.0) is not None:
            got += 1
    return time.perf_counter() - wall, time.process_time() - cpu


def time_record(seconds: float) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "gateway", "record", "--seconds", str(seconds),
                        str(Path(tmp) / "rec"), "--profile", str(ROOT / "profiles" / "demo.yaml")],
                       cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - start


def person_sizes() -> None:
    """Pixels of one standing person (body pixels with coverage >= 0.5) at 160x120 by mounting height."""
    from gateway.scenario import scenario_from_dict
    from gateway.sources.scene import SceneRenderer

    scenario = scenario_from_dict({"duration_s": 1, "people": [{"path": [{"t": 0, "x": 80, "y": 60}]}]})
    print("person size at 160x120 (standing, heading along x): mounting height -> body pixels, bounding box")
    for mount in (2.5, 3.0, 4.0, 5.0, 6.0):
        r = SceneRenderer(scenario, 160, 120, mounting_height_m=mount)
        base, _ = SceneRenderer(scenario_from_dict({"duration_s": 1}), 160, 120).render(0.0, 22.0)
        img, _ = r.render(0.0, 22.0)
        body = np.abs(img - base) > 0.5 * (29.0 - 22.0)
        ys, xs = np.nonzero(body)
        print(f"  {mount:4.1f} m: {int(body.sum()):5d} px ({100 * body.mean():4.1f} % of the frame), "
              f"{xs.max() - xs.min() + 1}x{ys.max() - ys.min() + 1} px")


def noise_table() -> None:
    if not REAL.is_dir():
        print(f"noise: {REAL} is absent; comparison skipped")
        return
    real = noise_statistics(load_recording(REAL).frames[1:])  # frame 0 precedes a 0.27 K jump
    src = SyntheticSource(SyntheticConfig(scenario="empty", speed=0, loop=False))
    src.open()
    synth = noise_statistics(np.stack([src.read(1.0).pixels for _ in range(171)])[1:])
    print(f"noise: synthetic `empty` (seed 1, 170 frames) vs {REAL.name} (real Lepton 3.5, 170 frames)")
    print(f"  {'statistic':28s} {'synthetic':>10s} {'real':>10s} {'ratio':>7s}")
    for key in synth:
        if key == "frames":
            continue
        ratio = synth[key] / real[key] if real[key] else float("nan")
        print(f"  {key:28s} {synth[key]:10.4f} {real[key]:10.4f} {ratio:7.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--no-record", action="store_true", help="skip the end-to-end record timing")
    args = parser.parse_args()
    print(f"synthetic source benchmark (python {sys.version.split()[0]}, {os.cpu_count()} CPUs)")
    n = round(args.minutes * 60 * 8.7)
    wall, cpu = time_generation(160, 120, n)
    print(f"generate {args.minutes:g} min of demo at 160x120: {n} frames in {wall:.2f} s wall, {cpu:.2f} s CPU "
          f"({1e3 * cpu / n:.3f} ms CPU per frame)")
    for w, h in SIZES[1:]:
        k = 1000
        wall, cpu = time_generation(w, h, k)
        print(f"generate at {w}x{h}: {1e3 * wall / k:.3f} ms wall, {1e3 * cpu / k:.3f} ms CPU per frame")
    if not args.no_record:
        seconds = args.minutes * 60
        print(f"thermal-gateway record --seconds {seconds:g} (demo, 160x120): {time_record(seconds):.2f} s "
              "end to end, including start-up and writing frames.npy")
    person_sizes()
    noise_table()


if __name__ == "__main__":
    main()
