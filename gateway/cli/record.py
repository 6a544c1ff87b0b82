"""`thermal-gateway record`: frames from the profile's source (with synthetic ground truth) into a folder.

A profile with several cameras: one folder per camera, `OUT_DIR/<camera>/` (gateway.record).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from gateway.cells import camera_profile, layout_of
from gateway.cli import EXIT_FAIL, EXIT_OK, EXIT_USAGE, resolve_profile
from gateway.profile import Profile
from gateway.record import RecordResult, camera_sources, record_cameras, relative_times
from gateway.recording import RecordingError, write_recording
from gateway.sources import FrameSource, SourceError


def cmd_record(args: argparse.Namespace) -> int:
    """Record `--seconds` of the profile's source(s) into OUT_DIR (frames.npy, labels.csv, meta.json)."""
    profile = resolve_profile(args)
    several = len(layout_of(profile).cameras) > 1
    sources = camera_sources(profile, speed=args.speed)
    started = time.perf_counter()
    opened: list[FrameSource] = []
    try:
        for name, source in sources.items():
            who = f" of camera {name}" if several else ""
            try:
                source.open()
            except SourceError as err:
                print(f"error: cannot open the {source.kind} source{who}: {err}", file=sys.stderr)
                return EXIT_FAIL
            except RecordingError as err:  # a replay of a recording that cannot be read: bad input
                print(f"error: cannot open the {source.kind} source{who}: {err}", file=sys.stderr)
                return EXIT_USAGE
            opened.append(source)
        results = record_cameras(sources, args.seconds)
    finally:
        for source in opened:
            source.close()
    empty = [name for name, r in results.items() if len(r.truths) == 0]
    if empty:
        print(f"error: no frames recorded{' by camera ' + ', '.join(empty) if several else ''}", file=sys.stderr)
        return EXIT_FAIL
    realtime = any(s.realtime for s in sources.values())
    times = relative_times(results, realtime) if several else {n: None for n in results}
    out = Path(args.out)
    elapsed = time.perf_counter() - started
    for name, result in results.items():
        folder = out / name if several else out
        _write(folder, profile, camera_profile(profile, name), name if several else None, result, times[name])
        n, h, w = result.frames.shape
        skipped = ", ".join(f"{k} {v}" for k, v in result.skipped.as_dict().items())
        print(f"{folder}: {n} frames {w}x{h} at {result.fps:g} Hz ({n / result.fps:.1f} s) in {elapsed:.2f} s; "
              f"skipped: {skipped}")
    return EXIT_OK


def _write(folder: Path, profile: Profile, camera: Profile, name: str | None, result: RecordResult,
           times: list[float] | None) -> None:
    labelled = any(t is not None for t in result.truths)
    kind = camera.source.kind
    meta: dict[str, object] = {"sensor": _sensor_name(camera), "source": kind, "profile": profile.name,
                               "profile_crc32": f"{profile.crc32():#010x}", "skipped": result.skipped.as_dict(),
                               "ended": result.ended,
                               "labels": "synthetic ground truth" if labelled else
                               "none (no ground truth from this source)"}
    if name is not None:
        meta["camera"] = name
    if kind == "synthetic":
        syn = camera.source.synthetic
        meta.update(scenario=syn.scenario, seed=syn.seed, mounting_height_m=syn.mounting_height_m)
    elif kind == "floor":
        fl = camera.source.floor
        meta.update(scene=fl.scene, floor_camera=fl.camera, seed=fl.seed)
    write_recording(folder, result.frames, result.truths, result.fps, meta=meta, times=times)
    if not labelled:  # write_recording writes zeros for unknown truth; no labels is the honest answer
        (folder / "labels.csv").unlink(missing_ok=True)


def _sensor_name(profile: Profile) -> str:
    kind = profile.source.kind
    if kind == "synthetic":
        s = profile.source.synthetic
        return f"synthetic Lepton 3.5 model ({s.width}x{s.height})"
    if kind == "floor":
        f = profile.source.floor
        return f"synthetic Lepton 3.5 model, camera {f.camera} of floor scene {f.scene}"
    if kind == "purethermal":
        return "FLIR Lepton 3.5 (PureThermal2)"
    return "replay"
