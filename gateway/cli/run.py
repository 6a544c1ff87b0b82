"""`thermal-gateway run`: the gateway, with `--replay` / `--speed` / `--frames` / `--seconds` for tests and demos."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys

from gateway.cli import EXIT_USAGE, default_profile_path, resolve_profile
from gateway.runtime import Gateway
from gateway.sources import FrameSource


def configure_logging(level: str) -> None:
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def replay_overrides(args: argparse.Namespace) -> list[str]:
    """--set plus what --replay and --speed mean as profile keys (so `check`'s rules apply to them too)."""
    overrides = list(args.set or [])
    if args.replay is not None:
        overrides += ["source.kind=replay", f"source.replay.path={args.replay}"]
        if args.speed is not None:
            overrides.append(f"source.replay.speed={args.speed}")
    elif args.speed is not None:
        overrides.append(f"source.synthetic.speed={args.speed}")
        overrides.append(f"source.replay.speed={args.speed}")
    return overrides


def cmd_run(args: argparse.Namespace) -> int:
    args.set = replay_overrides(args)
    profile = resolve_profile(args)  # ProfileError → exit 2 in cli.main, before any port opens
    configure_logging(profile.logging.level)
    path = args.profile or default_profile_path()
    source: FrameSource | None = None
    if profile.source.kind == "replay":  # a recording that cannot be read is a usage error, before any port
        from gateway.recording import RecordingError, load_recording
        from gateway.sources.replay import ReplaySource

        c = profile.source.replay
        try:
            recording = load_recording(c.path, units=c.units, kelvin_per_count=c.kelvin_per_count, fps=c.fps,
                                       width=c.width, height=c.height)
        except RecordingError as err:
            print(f"error: source.replay.path: {err}", file=sys.stderr)
            return EXIT_USAGE
        source = ReplaySource(c, recording)
    gateway = Gateway(profile, source=source, max_frames=args.frames, max_seconds=args.seconds,
                      profile_path=str(path) if path else None)
    return asyncio.run(gateway.run())
