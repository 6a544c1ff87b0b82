"""Safety step: what one `SafetyLogic.step(now, Conditions)` costs, the part register 7 does not contain.

Register 7 (`processing_us`) runs from a frame's arrival at the pipeline to the safety step; the step then
builds the telegram whole. This times the step alone (time.perf_counter_ns around it) on the demo
profile's zone sets with a clear cell, injected time at 8.7 Hz, the event log in memory, no state change
after the first second (docs/safety.md, "Timing"). Figures are printed, never asserted.

    python benchmarks/bench_safety.py [--steps N]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from gateway.events import EventLog
from gateway.layout import zone_map_for
from gateway.profile import load_profile
from gateway.safety import Conditions, SafetyLogic
from gateway.zones import Occupancy, ZoneOccupancy

ROOT = Path(__file__).resolve().parent.parent
PERIOD_S = 1 / 8.7


def clear_occupancy(specs: list[tuple]) -> Occupancy:
    """Every zone of every set known clear."""
    sets = tuple(tuple(ZoneOccupancy(si, zi, z.name, z.role, False, 0, 0, None) for zi, z in enumerate(zones))
                 for si, zones in enumerate(specs))
    return Occupancy(sets=sets, set_people=tuple(0 for _ in specs), people=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    profile = load_profile(ROOT / "profiles" / "demo.yaml", overrides=["safety.restart=auto"])
    specs = [tuple(s) for s in zone_map_for(profile).specs]
    logic = SafetyLogic(profile.safety, specs, profile_crc=profile.crc32(), events=EventLog(None),
                        zone_set_names=[s.name for s in profile.zone_set_list()])
    conditions = Conditions(occupancy=clear_occupancy(specs), ready=True, processing_us=900.0)
    warm_up = int(max(profile.safety.clear_time_s, 1.0) / PERIOD_S) + 1
    now = 0.0
    for _ in range(warm_up):  # past the clear time: RUN, no more state changes
        now += PERIOD_S
        logic.step(now, conditions)
    samples = []
    for _ in range(args.steps):
        now += PERIOD_S
        t0 = time.perf_counter_ns()
        telegram = logic.step(now, conditions)
        samples.append(time.perf_counter_ns() - t0)
    samples.sort()
    n = len(samples)
    print(f"safety step, {n} steps, {sum(len(s) for s in specs)} zones in {len(specs)} set(s), "
          f"state {telegram.state.name}: p50 {samples[n // 2] / 1e3:.1f} us, "
          f"p99 {samples[int(n * 0.99)] / 1e3:.1f} us, max {samples[-1] / 1e3:.1f} us")


if __name__ == "__main__":
    main()
