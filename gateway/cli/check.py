"""`thermal-gateway check`: validate profiles and print the resolved configuration (exit 2 on a bad one)."""

from __future__ import annotations

import argparse
import sys

from gateway.cli import EXIT_OK, EXIT_USAGE, checked_layout
from gateway.profile import ProfileError, dump_yaml, load_profile


def cmd_check(args: argparse.Namespace) -> int:
    """Validate each profile and its layout; print it resolved (one line with --quiet); 2 if any is bad."""
    status = EXIT_OK
    for path in args.profiles:
        try:
            profile = checked_layout(load_profile(path, overrides=args.set), str(path))
        except ProfileError as err:
            print(f"error: {err}", file=sys.stderr)
            status = EXIT_USAGE
            continue
        if args.quiet:
            print(f"{path}: ok, CRC-32 {profile.crc32():#010x}")
        else:
            print(f"# {path}: valid; resolved configuration (defaults filled in)")
            print(dump_yaml(profile), end="")
            print(f"# CRC-32: {profile.crc32():#010x}")
    return status
