"""`thermal-gateway run`: the gateway, with `--replay` / `--speed` / `--frames` / `--seconds` for tests and demos.

`--replay DIR`: a one-camera profile replays the recording DIR; a profile with `cameras:` replays a
recording set, DIR/<camera>/ for each camera (as `thermal-gateway record` writes it), in step by the
recordings' time stamps (with one camera, DIR may also be that camera's recording folder).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import time
from pathlib import Path

from gateway.cli import EXIT_USAGE, default_profile_path, resolve_profile
from gateway.profile import Profile
from gateway.runtime import Gateway
from gateway.sources import FrameSource


def configure_logging(level: str) -> None:
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def camera_prefixes(profile: Profile) -> dict[str, str]:
    """camera name -> the key path of its source section (`source` in a one-camera profile of today)."""
    if not profile.cameras:
        return {"camera": "source"}
    return {c.name: f"cameras[{i}].source" for i, c in enumerate(profile.cameras)}


def replay_overrides(args: argparse.Namespace, profile: Profile | None = None) -> list[str]:
    """--set plus what --replay and --speed mean as profile keys (so `check`'s rules apply to them too).

    `profile` (the profile with --set applied) tells a profile with `cameras:`: each camera's source then
    replays DIR/<camera>, and --speed paces each camera's source."""
    overrides = list(args.set or [])
    if profile is not None and profile.cameras:
        paths = replay_paths(profile, args.replay) if args.replay is not None else {}
        for name, prefix in camera_prefixes(profile).items():
            if args.replay is not None:
                overrides += [f"{prefix}.kind=replay", f"{prefix}.replay.path={paths[name]}"]
                if args.speed is not None:
                    overrides.append(f"{prefix}.replay.speed={args.speed}")
            elif args.speed is not None:
                kind = next(c.source.kind for c in profile.cameras if c.name == name)
                if kind in ("synthetic", "replay", "floor"):
                    overrides.append(f"{prefix}.{kind}.speed={args.speed}")
        return overrides
    if args.replay is not None:
        overrides += ["source.kind=replay", f"source.replay.path={args.replay}"]
        if args.speed is not None:
            overrides.append(f"source.replay.speed={args.speed}")
    elif args.speed is not None:
        overrides.append(f"source.synthetic.speed={args.speed}")
        overrides.append(f"source.replay.speed={args.speed}")
        if profile is not None and profile.source.kind == "floor":
            overrides.append(f"source.floor.speed={args.speed}")
    return overrides


def replay_paths(profile: Profile, folder: Path) -> dict[str, Path]:
    """The recording each camera of a profile with `cameras:` replays (gateway.recording.camera_folders:
    `folder/<camera>/`; with one camera also `folder` itself). RecordingError names what is missing."""
    from gateway.recording import camera_folders

    return camera_folders(folder, [c.name for c in profile.cameras])


def replay_sources(profile: Profile) -> dict[str, FrameSource] | str:
    """Each replaying camera's ReplaySource with its recording loaded (so a recording that cannot be read is a
    usage error before any port opens), all of one epoch so the cameras' frames come in step; or the
    error line."""
    from gateway.cells import camera_profile, layout_of
    from gateway.recording import RecordingError, load_recording
    from gateway.sources.replay import ReplaySource

    prefixes = camera_prefixes(profile)
    sources: dict[str, FrameSource] = {}
    epoch = time.monotonic() if profile.cameras else None
    for cam in layout_of(profile).cameras:
        source = camera_profile(profile, cam.name).source
        if source.kind != "replay":
            continue
        c = source.replay
        try:
            recording = load_recording(c.path, units=c.units, kelvin_per_count=c.kelvin_per_count, fps=c.fps,
                                       width=c.width, height=c.height)
        except RecordingError as err:
            return f"{prefixes.get(cam.name, 'source')}.replay.path: {err}"
        sources[cam.name] = ReplaySource(c, recording, epoch=epoch)
    return sources


def cmd_run(args: argparse.Namespace) -> int:
    user_set = list(args.set or [])
    if args.replay is not None or args.speed is not None:
        args.set = user_set
        base = resolve_profile(args)  # which cameras (ProfileError -> exit 2, before any port)
        if base.cameras and args.replay is not None:
            from gateway.recording import RecordingError

            try:
                replay_paths(base, args.replay)
            except RecordingError as err:
                print(f"error: --replay: {err}", file=sys.stderr)
                return EXIT_USAGE
        args.set = replay_overrides(args, base)
    profile = resolve_profile(args)  # ProfileError → exit 2 in cli.main, before any port opens
    configure_logging(profile.logging.level)
    path = args.profile or default_profile_path()
    sources = replay_sources(profile)
    if isinstance(sources, str):
        print(f"error: {sources}", file=sys.stderr)
        return EXIT_USAGE
    if profile.cameras:
        gateway = Gateway(profile, sources=sources, max_frames=args.frames, max_seconds=args.seconds,
                          profile_path=str(path) if path else None)
    else:
        gateway = Gateway(profile, source=next(iter(sources.values()), None), max_frames=args.frames,
                          max_seconds=args.seconds, profile_path=str(path) if path else None)
    return asyncio.run(gateway.run())
