"""`thermal-gateway devices`: list the PureThermal boards (serial, firmware, bus path, /dev node)."""

from __future__ import annotations

import argparse
import sys
from typing import TextIO

from gateway.lepton.usb import DiscoveryError, find_boards


def cmd_devices(args: argparse.Namespace | None, *, backend=None, sysfs_root: str = "/sys",
                out: TextIO | None = None) -> int:
    """`thermal-gateway devices`: list the PureThermal boards (serial, firmware, bus path, /dev node)."""
    out = out or sys.stdout
    try:
        boards = find_boards(backend, sysfs_root)
    except DiscoveryError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if not boards:
        print("no PureThermal board found (USB 1e4e:0100); check the cable and `lsusb`", file=out)
        return 1
    rows = [("serial", "firmware", "bus path", "node", "note")]
    for b in boards:
        note = "firmware <= 1.3.0: freezes on repeated stream open/close" if b.freezes_on_reopen else ""
        if b.video_node is None:
            note = (note + "; " if note else "") + "no V4L2 node (uvcvideo not bound)"
        rows.append((b.serial or "?", b.firmware or "?", b.bus_path, b.video_node or "-", note))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r[:4], widths, strict=True)) + ("  " + r[4] if r[4] else ""),
              file=out)
    if len(boards) > 1:
        print(f"{len(boards)} boards: give each camera its board's serial (cameras[i].source.purethermal.serial); "
              "a camera without one opens whichever board is found first", file=out)
    return 0

