"""`thermal-gateway fleet`: subscribe to the plant's MQTT broker and print every gateway and cell (state,
faults, last seen), offline gateways first; live (redrawn on change) or `--once`. docs/plant.md.

The view itself is gateway.fleet (pure); this module only connects (paho-mqtt, the broker settings of a
profile's mqtt section or the options) and prints.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

from gateway.fleet import Fleet, render
from gateway.profile import ProfileError


def cmd_fleet(args: argparse.Namespace) -> int:
    import paho.mqtt.client as paho

    from gateway.fieldbus.mqtt import read_password, tls_context
    from gateway.profile import Profile, load_profile

    try:
        profile = load_profile(args.profile) if args.profile else Profile()
    except ProfileError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    cfg = profile.mqtt
    host = args.host or cfg.host
    port = args.port or cfg.port
    prefix = args.prefix or cfg.topic_prefix
    username = args.username if args.username is not None else cfg.username
    tls = args.tls or cfg.tls.enabled or bool(args.cafile)
    try:
        if args.password_file:
            profile = profile.model_copy(update={"mqtt": cfg.model_copy(update={"password_file": args.password_file})})
        password = read_password(profile)
        if args.cafile:
            profile.mqtt.tls.cafile = args.cafile
        ctx = tls_context(profile) if tls else None
    except ProfileError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    fleet = Fleet(prefix)
    client = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id="", clean_session=True)
    if username:
        client.username_pw_set(username, password)
    if ctx is not None:
        client.tls_set_context(ctx)
    connected = threading.Event()
    refused: list[str] = []

    def on_connect(c, userdata, flags, reason_code, properties) -> None:
        if reason_code.is_failure:
            refused.append(str(reason_code))
            connected.set()
            return
        for topic in ("+/status", "+/cells/+/state", "+/metrics"):
            c.subscribe(f"{prefix}/{topic}", qos=1)
        connected.set()

    client.on_connect = on_connect
    client.on_message = lambda c, u, msg: fleet.update(msg.topic, bytes(msg.payload), time.time())
    try:
        client.connect(host, port, keepalive=30)
    except (OSError, ValueError) as err:
        print(f"error: cannot connect to {host}:{port}: {err}", file=sys.stderr)
        return 1
    client.loop_start()
    try:
        if not connected.wait(10) or refused:
            print(f"error: the broker at {host}:{port} refused: {refused[0] if refused else 'no answer'}",
                  file=sys.stderr)
            return 1
        if args.once:
            time.sleep(args.wait)  # retained messages arrive right after the subscription
            print(render(fleet, time.time()))
            return 0
        while True:
            fleet.changed.wait(1.0)
            fleet.changed.clear()
            text = render(fleet, time.time())
            if sys.stdout.isatty():
                sys.stdout.write("\x1b[H\x1b[2J" + text + "\n")
            else:
                sys.stdout.write(text + "\n\n")
            sys.stdout.flush()
    except KeyboardInterrupt:
        return 0
    finally:
        client.loop_stop()
        client.disconnect()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The `fleet` subcommand's arguments (gateway/cli/__init__.py makes the subparser)."""
    p.add_argument("--profile", help="take the broker settings from this profile's mqtt section")
    p.add_argument("--host")
    p.add_argument("--port", type=int)
    p.add_argument("--prefix", help="topic prefix (mqtt.topic_prefix)")
    p.add_argument("--username")
    p.add_argument("--password-file")
    p.add_argument("--tls", action="store_true", help="connect with TLS")
    p.add_argument("--cafile", help="the broker's CA (implies --tls)")
    p.add_argument("--once", action="store_true", help="print the retained view once and exit")
    p.add_argument("--wait", type=float, default=1.5, help="with --once: seconds to collect messages")
