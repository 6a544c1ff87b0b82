"""`thermal-gateway check`: validate profiles and print the resolved configuration (exit 2 on a bad one)."""

from __future__ import annotations

import argparse
import sys

from gateway.cli import EXIT_OK, EXIT_USAGE, checked_layout
from gateway.profile import Profile, ProfileError, dump_yaml, load_profile


def cmd_check(args: argparse.Namespace) -> int:
    """Validate each profile and its layout; print it resolved (one line with --quiet); 2 if any is bad.

    A profile with `cameras:` and `cells:` also gets a line per camera and per cell (names, frame size,
    zone sets, unit id, node id, which cameras a cell uses and which cells a camera covers)."""
    status = EXIT_OK
    for path in args.profiles:
        try:
            profile = checked_layout(load_profile(path, overrides=args.set), str(path))
        except ProfileError as err:
            print(f"error: {err}", file=sys.stderr)
            status = EXIT_USAGE
            continue
        if args.quiet:
            summary = f"; {cells_summary(profile)}" if profile.cameras else ""
            print(f"{path}: ok, CRC-32 {profile.crc32():#010x}{summary}")
        else:
            print(f"# {path}: valid; resolved configuration (defaults filled in)")
            print(dump_yaml(profile), end="")
            if profile.cameras:
                for line in cells_lines(profile):
                    print(f"# {line}")
            print(f"# CRC-32: {profile.crc32():#010x}")
    return status


def cells_summary(profile: Profile) -> str:
    """One line: the cameras and the cells with their unit ids and node ids."""
    from gateway.cells import layout_of

    plans = layout_of(profile).plans()
    cells = ", ".join(f"{p.name} (unit {p.modbus_unit_id}, node {p.canopen_node_id:#04x})" for p in plans)
    return f"cameras: {', '.join(c.name for c in profile.cameras)}; cells: {cells}"


def cells_lines(profile: Profile) -> list[str]:
    """A line per camera and per cell of a profile with `cameras:`."""
    from gateway.cells import camera_profile, layout_of
    from gateway.layout import layout_shape

    layout = layout_of(profile)
    out = []
    for camera in layout.cameras:
        h, w = layout_shape(camera_profile(profile, camera.name))
        sets = "; ".join(f"{s.name} ({', '.join(s.roles())})" for s in camera.zone_set_list())
        out.append(f"camera {camera.name}: source {camera.source.kind}, detector {camera.detector.kind}, "
                   f"{w}x{h}, frame timeout {camera.frame_timeout_s:g} s, zone sets: {sets}; "
                   f"cells: {', '.join(layout.cells_of_camera(camera.name))}")
    for plan in layout.plans():
        sets = "; ".join(f"{name} ({', '.join(f'{z.name} {z.role}' for z in zones)})"
                         for name, zones in zip(plan.set_names, plan.sets, strict=True))
        out.append(f"cell {plan.name}: Modbus unit id {plan.modbus_unit_id}, CANopen node id "
                   f"{plan.canopen_node_id} ({plan.canopen_node_id:#04x}), cameras: {', '.join(plan.cameras)}, "
                   f"zone sets: {sets}")
    return out
