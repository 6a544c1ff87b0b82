"""`thermal-gateway events`: print the event log (text or --csv), optionally only --since T."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gateway.cli import EXIT_FAIL, EXIT_OK, EXIT_USAGE, resolve_profile
from gateway.events import (
    EventLogError,
    format_event,
    parse_since,
    read_events,
    rotated,
    safety_path,
    write_csv,
)


def cmd_events(args: argparse.Namespace) -> int:
    """`thermal-gateway events`: print the event log (text or --csv), optionally only --since T."""
    path = getattr(args, "file", None)
    if path is None:
        profile = resolve_profile(args)
        if not profile.logging.event_log:
            print("error: the profile disables the event log (logging.event_log is empty); use --file",
                  file=sys.stderr)
            return EXIT_USAGE
        path = Path(profile.logging.event_log)
    path = Path(path)
    since = None
    if getattr(args, "since", None):
        try:
            since = parse_since(args.since)
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return EXIT_USAGE
    if not any(p.exists() for p in (path, rotated(path), safety_path(path), rotated(safety_path(path)))):
        print(f"error: no event log at {path}", file=sys.stderr)
        return EXIT_FAIL
    try:
        events = list(read_events(path, since, strict=True))
    except EventLogError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    if getattr(args, "csv", False):
        write_csv(events, sys.stdout)
    else:
        for e in events:
            print(format_event(e))
    return EXIT_OK
