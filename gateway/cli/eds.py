"""`thermal-gateway eds [--node-id N]`: print the CANopen EDS (with N, the $NODEID expressions resolved)."""

from __future__ import annotations

import argparse
import sys

from gateway.cli import EXIT_OK, EXIT_USAGE
from gateway.fieldbus.eds import eds_text


def cmd_eds(args: argparse.Namespace) -> int:
    node_id = args.node_id
    if node_id is not None and not 1 <= node_id <= 127:
        print(f"error: --node-id {node_id}: a CANopen node ID is 1..127", file=sys.stderr)
        return EXIT_USAGE
    sys.stdout.write(eds_text(node_id))
    return EXIT_OK
