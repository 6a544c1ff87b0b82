"""`thermal-gateway health`: exit 0 when the running gateway is healthy, 1 otherwise (the Docker HEALTHCHECK).

It asks /healthz (with the profile's token when one is known); with the web server disabled it reads the
Modbus status block instead and wants its counter to move.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

from gateway.cli import EXIT_FAIL, EXIT_OK, build_parser, resolve_profile
from gateway.profile import Profile
from gateway.telegram import SafetyState
from gateway.web.server import token_secret

RUN_ARGS_ENV = "THERMAL_GATEWAY_RUN_ARGS"  # written by the container entry point


def health_url(profile: Profile) -> str:
    """http://<web.host>:<web.port>/healthz of the profile (a wildcard bind is reached on loopback)."""
    host = profile.web.host
    if host in ("0.0.0.0", "", "::"):
        host = "127.0.0.1"
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{profile.web.port}/healthz"


def add_recorded_run_args(args: argparse.Namespace) -> None:
    """Adds the --profile/--set the container entry point started `run` with ($THERMAL_GATEWAY_RUN_ARGS,
    NUL-separated) to `args`, so the HEALTHCHECK probes the ports the gateway really uses; health's own
    --profile wins and its own --set come last."""
    path = os.environ.get(RUN_ARGS_ENV)
    if not path:
        return
    try:
        recorded = [a for a in Path(path).read_text().split("\0") if a]
    except OSError:
        return  # not started by the entry point: the profile alone
    try:
        run_args, _ = build_parser().parse_known_args(["run", *recorded])
    except SystemExit:
        return
    if not args.profile:
        args.profile = run_args.profile
    args.set = [*run_args.set, *(args.set or [])]


def modbus_health(profile: Profile, timeout: float) -> int:
    """Health when the web server is disabled: every cell's Modbus status block answers with a valid
    telegram and its counter moves within min(timeout, 2 x the longest frame timeout). One cell of today:
    `modbus.unit_id`; several cells (`cells:`): each cell's unit id."""
    from gateway.cells import layout_of

    m = profile.modbus
    if not m.enabled:
        print("unhealthy: web and modbus are both disabled, nothing to probe", file=sys.stderr)
        return EXIT_FAIL
    host = "127.0.0.1" if m.host in ("0.0.0.0", "", "::") else m.host
    layout = layout_of(profile)
    units = [p.modbus_unit_id for p in layout.plans()] if profile.cells else [m.unit_id]
    frame_timeout = max([profile.safety.frame_timeout_s, *(c.frame_timeout_s for c in layout.cameras)])
    window = min(timeout, 2.0 * frame_timeout)
    for unit in units:
        status = _probe_unit(host, m.port, unit, timeout, window)
        if status != EXIT_OK:
            return status
    return EXIT_OK


def _probe_unit(host: str, port: int, unit: int, timeout: float, window: float) -> int:
    from gateway.fieldbus.mbap import ModbusError, Probe
    from gateway.telegram import REGISTER_COUNT, TelegramError, decode

    where = f"modbus://{host}:{port} unit {unit}"
    deadline = time.monotonic() + window
    try:
        client = Probe(host, port, unit, timeout=timeout)
    except OSError as err:
        print(f"unhealthy: {where} unreachable ({err})", file=sys.stderr)
        return EXIT_FAIL
    first = None
    try:
        while True:
            try:
                registers = client.read_registers(0, REGISTER_COUNT)
            except ModbusError as err:
                print(f"unhealthy: {where} answered {err}", file=sys.stderr)
                return EXIT_FAIL
            t = decode(registers)
            if first is None:
                first = t.counter
            elif t.counter != first:
                print(f"healthy: {where} counter {first} -> {t.counter}, state {SafetyState(t.state).name}")
                return EXIT_OK
            if time.monotonic() >= deadline:
                print(f"unhealthy: {where} counter stuck at {t.counter}", file=sys.stderr)
                return EXIT_FAIL
            time.sleep(0.05)
    except (TelegramError, OSError) as err:
        print(f"unhealthy: {where} {err}", file=sys.stderr)
        return EXIT_FAIL
    finally:
        client.close()


def cmd_health(args: argparse.Namespace) -> int:
    """Exit 0 when /healthz answers 200, 1 otherwise (the Docker HEALTHCHECK)."""
    add_recorded_run_args(args)
    profile = resolve_profile(args)
    if not args.url and not profile.web.enabled:
        return modbus_health(profile, args.timeout)
    url = args.url or health_url(profile)
    request = urllib.request.Request(url)
    token = token_secret(profile.web)
    if token:
        request.add_header("Authorization", f"Bearer {token}")
    try:
        with urllib.request.urlopen(request, timeout=args.timeout) as response:  # noqa: S310 (local URL)
            body = response.read().decode(errors="replace")
            print(f"healthy: {url} {response.status} {body}")
            return EXIT_OK
    except urllib.error.HTTPError as err:
        print(f"unhealthy: {url} {err.code} {err.read().decode(errors='replace')}", file=sys.stderr)
    except (urllib.error.URLError, OSError, TimeoutError) as err:
        reason = err.reason if isinstance(err, urllib.error.URLError) else err
        print(f"unhealthy: {url} unreachable ({reason})", file=sys.stderr)
    return EXIT_FAIL
