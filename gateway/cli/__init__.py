"""Command line: `thermal-gateway` (also `python -m gateway`).

Each subcommand is a module of this package (gateway/cli/<command>.py, loaded only when it runs); this
file only declares the arguments and turns a bad profile into exit status 2 before anything opens a port.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from gateway import __version__
from gateway.plugins import lookup
from gateway.profile import Profile, ProfileError, load_profile

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_USAGE = 2

DEFAULT_PROFILE = Path("profiles/demo.yaml")
PROFILE_ENV = "THERMAL_GATEWAY_PROFILE"


def default_profile_path() -> Path | None:
    """$THERMAL_GATEWAY_PROFILE, else profiles/demo.yaml when present, else None (built-in defaults)."""
    env = os.environ.get(PROFILE_ENV)
    if env:
        return Path(env)
    return DEFAULT_PROFILE if DEFAULT_PROFILE.exists() else None


def resolve_profile(args: argparse.Namespace) -> Profile:
    """The profile named by --profile (default: see default_profile_path) with the --set overrides."""
    path = getattr(args, "profile", None) or default_profile_path()
    profile = load_profile(path, overrides=getattr(args, "set", None) or ())
    if getattr(args, "command", None) == "run":  # the layout check of `check`, before any port opens
        checked_layout(profile, str(path) if path else "<built-in defaults>")
    return profile


def checked_layout(profile: Profile, source: str) -> Profile:
    """The profile, after gateway.layout.check_layout on its frame size (ProfileError naming the file)."""
    from gateway.layout import check_layout  # late: the layout check needs the detectors

    try:
        check_layout(profile)
    except ProfileError as err:
        raise ProfileError(str(err), source) from None
    return profile


def _add_profile_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", "-p", type=Path, help="profile YAML (default: $THERMAL_GATEWAY_PROFILE, else profiles/demo.yaml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a profile key by its dotted path, e.g. --set modbus.port=15020")


# subcommand -> "module:function" taking the parsed args and returning an exit status (gateway.plugins)
HANDLERS: dict[str, str] = {
    "run": "gateway.cli.run:cmd_run",
    "check": "gateway.cli.check:cmd_check",
    "eval": "gateway.cli.eval:cmd_eval",
    "record": "gateway.cli.record:cmd_record",
    "eds": "gateway.cli.eds:cmd_eds",
    "events": "gateway.cli.events:cmd_events",
    "devices": "gateway.cli.devices:cmd_devices",
    "health": "gateway.cli.health:cmd_health",
    "teach": "gateway.cli.teach:cmd_teach",
    "bench": "gateway.cli.bench:cmd_bench",
    "fleet": "gateway.cli.fleet:cmd_fleet",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="thermal-gateway",
        description="Thermal human-presence gateway for cobot cells (supplementary sensor, not certified).")
    parser.add_argument("--version", action="version", version=f"thermal-gateway {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run the gateway")
    _add_profile_args(p)
    p.add_argument("--replay", type=Path, help="replay this recording instead of the profile's source")
    p.add_argument("--speed", type=float, help="pace of --replay/synthetic: 1 = real time, 0 = as fast as possible")
    p.add_argument("--frames", type=int, help="stop after this many frames (testing, benchmarks)")
    p.add_argument("--seconds", type=float, help="stop after this many seconds")

    p = sub.add_parser("check", help="validate profiles and print the resolved configuration")
    p.add_argument("profiles", nargs="+", type=Path)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--quiet", "-q", action="store_true", help="one line per profile")

    p = sub.add_parser("eval", help="measure detectors on labelled recordings or synthetic scenarios")
    p.add_argument("inputs", nargs="+", metavar="DIR",
                   help="recording folders, scenario YAML files, or synthetic:NAME for a built-in scenario")
    p.add_argument("--detector", "-d", default="presence,motion,regions,hybrid",
                   help="comma-separated detector kinds")
    p.add_argument("--profile", "-p", type=Path, help="detector settings from this profile")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the results as JSON")
    p.add_argument("--plot", type=Path, metavar="OUT.png", help="plot decisions against ground truth")
    p.add_argument("--kelvin-per-count", type=float, default=None, help="scale for raw14 recordings")
    p.add_argument("--teach-frames", type=int, default=0, metavar="N",
                   help="teach the cell on frames [0, N) of each input (live teach-in path); not scored")
    p.add_argument("--no-scenario-mounting", action="store_true",
                   help="do not give synthetic inputs their scene's mounting geometry when the profile has none")

    p = sub.add_parser("record", help="record frames (and synthetic ground truth) to a recording folder")
    _add_profile_args(p)
    p.add_argument("out", type=Path, metavar="OUT_DIR")
    p.add_argument("--seconds", type=float, required=True)
    p.add_argument("--speed", type=float, default=0.0, help="1 = real time, 0 = as fast as possible (default)")

    p = sub.add_parser("eds", help="print the CANopen EDS file")
    p.add_argument("--node-id", type=int, default=None)
    _add_profile_args(p)
    p.add_argument("--cell", help="the DCF-like file of this cell's node (node-ID, serial number) of the profile")

    p = sub.add_parser("events", help="print the event log")
    _add_profile_args(p)
    p.add_argument("--file", type=Path, help="event log file (default: the profile's logging.event_log)")
    p.add_argument("--since", help="ISO time or a duration like 10m, 2h")
    p.add_argument("--csv", action="store_true")

    sub.add_parser("devices", help="list PureThermal boards")

    p = sub.add_parser("health", help="exit 0 when the running gateway is healthy, 1 otherwise")
    _add_profile_args(p)
    p.add_argument("--url", help="health URL (default: from the profile's web.host/web.port)")
    p.add_argument("--timeout", type=float, default=2.0)

    p = sub.add_parser("teach", help="start, cancel or show the teach-in of the running gateway")
    _add_profile_args(p)
    p.add_argument("action", choices=("start", "cancel", "status"))
    p.add_argument("--url", help="the gateway's base URL (default: from the profile's web.host/web.port)")
    p.add_argument("--token-file", type=Path, help="file holding the access token (else $THERMAL_GATEWAY_TOKEN)")
    p.add_argument("--confirm-empty", action="store_true",
                   help="start: you confirm that the cell is empty and the machinery runs its normal cycle")
    p.add_argument("--camera", metavar="NAME",
                   help="the camera to teach (needed when the profile has several cameras: docs/cells.md)")
    p.add_argument("--timeout", type=float, default=5.0)

    p = sub.add_parser("bench", help="run the benchmarks and print figures")
    p.add_argument("names", nargs="*", help="benchmarks to run (default: all)")

    from gateway.cli.fleet import add_arguments as add_fleet_arguments  # MQTT fleet view (docs/plant.md)
    add_fleet_arguments(sub.add_parser("fleet", help="show every gateway and cell reporting to an MQTT broker"))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        handler = lookup(HANDLERS, args.command, "command")
    try:
        return int(handler(args) or 0)
    except ProfileError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as err:  # e.g. a port already in use: a clear line, not a traceback
        print(f"error: {err}", file=sys.stderr)
        return EXIT_FAIL
    except KeyboardInterrupt:
        return EXIT_OK
