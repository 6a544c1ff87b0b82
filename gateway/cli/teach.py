"""`thermal-gateway teach start|cancel|status`: the teach-in of the running gateway, over its HTTP API.

The token never goes on the command line (`ps` shows it): it comes from --token-file, $THERMAL_GATEWAY_TOKEN,
or the profile's web.token_file (or its deprecated web.token).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import urllib.error
import urllib.request
from collections.abc import Mapping
from typing import Any

from gateway.cli import EXIT_FAIL, EXIT_OK, EXIT_USAGE, resolve_profile
from gateway.cli.health import health_url
from gateway.web.server import CLIENT_HEADER, TEACH_CONFIRMATION, TOKEN_ENV, token_secret


def base_url(args: argparse.Namespace) -> str:
    """--url, else http://<web.host>:<web.port> of the profile (a wildcard bind is reached on loopback)."""
    if args.url:
        return str(args.url).rstrip("/")
    return health_url(resolve_profile(args)).removesuffix("/healthz")


def client_token(args: argparse.Namespace) -> str:
    """--token-file, else $THERMAL_GATEWAY_TOKEN, else what the profile makes known ('' = none)."""
    if args.token_file:
        try:
            text = args.token_file.read_text(encoding="utf-8").strip()
        except OSError as err:
            raise SystemExit(f"error: --token-file {args.token_file}: {err.strerror}") from None
        if not text:
            raise SystemExit(f"error: --token-file {args.token_file} is empty")
        return str(text)
    if args.url and not args.profile:
        return os.environ.get(TOKEN_ENV, "").strip()
    return token_secret(resolve_profile(args).web)


def call(method: str, url: str, token: str, body: Mapping[str, Any] | None = None,
         timeout: float = 5.0) -> tuple[int, Any]:
    """One request to the gateway; (HTTP status, decoded JSON or text). Raises OSError when unreachable."""
    headers = {"Accept": "application/json"}
    data = None
    if body is not None:
        data = json.dumps(body).encode()
        headers.update({"Content-Type": "application/json", CLIENT_HEADER: "cli"})
    if token:
        headers["Authorization"] = f"Bearer {token}"
    request = urllib.request.Request(url, data=data, method=method, headers=headers)
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:  # noqa: S310 (the gateway's URL)
            status, raw = response.status, response.read()
    except urllib.error.HTTPError as err:
        status, raw = err.code, err.read()
    try:
        return status, json.loads(raw)
    except ValueError:
        return status, raw.decode(errors="replace")


def _message(payload: Any) -> str:
    if isinstance(payload, dict):
        return str(payload.get("error") or payload.get("message") or payload)
    return str(payload).strip()


def describe_teach(info: Mapping[str, Any] | None) -> str:
    if not info:
        return "teach-in: no information (this gateway's pipeline reports none)"
    parts = [f"{k}={v}" for k, v in info.items() if v not in (None, "")]
    return "teach-in: " + " ".join(parts)


def cmd_teach(args: argparse.Namespace) -> int:
    """0 accepted / shown, 1 refused or unreachable, 2 usage."""
    url = base_url(args)
    token = client_token(args)
    try:
        if args.action == "status":
            status, payload = call("GET", f"{url}/status", token, timeout=args.timeout)
            if status != 200 or not isinstance(payload, dict):
                print(f"error: {url}/status: HTTP {status}: {_message(payload)}", file=sys.stderr)
                return EXIT_FAIL
            telegram = payload.get("telegram") or {}
            flags = telegram.get("flags") if isinstance(telegram, dict) else None
            cameras = [c for c in payload.get("cameras") or [] if isinstance(c, dict)]
            if len(cameras) > 1 or args.camera:
                for camera in cameras:
                    if not args.camera or camera.get("name") == args.camera:
                        print(f"{camera.get('name')}: {describe_teach(camera.get('teach'))}")
            else:
                print(describe_teach(payload.get("teach")))
            print(f"state={telegram.get('state', '?')} flags={flags}")
            return EXIT_OK
        body: dict[str, Any] = {"action": args.action}
        if args.camera:
            body["camera"] = args.camera
        if args.action == "start":
            if not args.confirm_empty:
                print(f"error: a teach-in needs your confirmation that {TEACH_CONFIRMATION}: "
                      "add --confirm-empty", file=sys.stderr)
                return EXIT_USAGE
            body["confirm_empty"] = True
        status, payload = call("POST", f"{url}/api/teach", token, body, timeout=args.timeout)
    except (urllib.error.URLError, OSError, TimeoutError) as err:
        reason = err.reason if isinstance(err, urllib.error.URLError) else err
        print(f"error: {url} unreachable ({reason})", file=sys.stderr)
        return EXIT_FAIL
    if status == 202:
        print(_message(payload))
        return EXIT_OK
    print(f"refused (HTTP {status}): {_message(payload)}", file=sys.stderr)
    return EXIT_USAGE if status == 400 else EXIT_FAIL
