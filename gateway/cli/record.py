"""`thermal-gateway record`: frames from the profile's source (with synthetic ground truth) into a folder."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from gateway.cli import EXIT_FAIL, EXIT_OK, resolve_profile
from gateway.profile import Profile
from gateway.record import build_source, record_frames
from gateway.recording import write_recording
from gateway.sources import SourceError


def cmd_record(args: argparse.Namespace) -> int:
    """Record `--seconds` of the profile's source into OUT_DIR (frames.npy, labels.csv, meta.json)."""
    profile = resolve_profile(args)
    source = build_source(profile, speed=args.speed)
    started = time.perf_counter()
    try:
        source.open()
    except SourceError as err:
        print(f"error: cannot open the {profile.source.kind} source: {err}", file=sys.stderr)
        return EXIT_FAIL
    try:
        result = record_frames(source, args.seconds)
    finally:
        source.close()
    if len(result.truths) == 0:
        print("error: no frames recorded", file=sys.stderr)
        return EXIT_FAIL
    labelled = any(t is not None for t in result.truths)
    meta: dict[str, object] = {"sensor": _sensor_name(profile), "source": profile.source.kind, "profile": profile.name,
            "profile_crc32": f"{profile.crc32():#010x}", "skipped": result.skipped.as_dict(), "ended": result.ended,
            "labels": "synthetic ground truth" if labelled else "none (no ground truth from this source)"}
    if profile.source.kind == "synthetic":
        syn = profile.source.synthetic
        meta.update(scenario=syn.scenario, seed=syn.seed, mounting_height_m=syn.mounting_height_m)
    out = Path(args.out)
    write_recording(out, result.frames, result.truths, result.fps, meta=meta)
    if not labelled:  # write_recording writes zeros for unknown truth; no labels is the honest answer
        (out / "labels.csv").unlink(missing_ok=True)
    elapsed = time.perf_counter() - started
    n, h, w = result.frames.shape
    skipped = ", ".join(f"{k} {v}" for k, v in result.skipped.as_dict().items())
    print(f"{out}: {n} frames {w}x{h} at {result.fps:g} Hz ({n / result.fps:.1f} s) in {elapsed:.2f} s; "
          f"skipped: {skipped}")
    return EXIT_OK


def _sensor_name(profile: Profile) -> str:
    kind = profile.source.kind
    if kind == "synthetic":
        s = profile.source.synthetic
        return f"synthetic Lepton 3.5 model ({s.width}x{s.height})"
    if kind == "purethermal":
        return "FLIR Lepton 3.5 (PureThermal2)"
    return "replay"
