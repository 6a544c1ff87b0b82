"""`thermal-gateway eds [--node-id N | --cell NAME [--profile P]]`: print the CANopen EDS.

With N, the $NODEID expressions resolved. With a cell of the profile (several cells: one local node each,
docs/canopen.md "Several cells"), the DCF-like file of that cell's node: its node-ID, `NodeName`
`<profile>.<cell>`, and as `ParameterValue`s its serial number (0x1018 sub 4, the device serial of this
machine or canopen.serial_number, + the cell index) and its cell record (0x2050 subs 1-2).
"""

from __future__ import annotations

import argparse
import sys

from gateway.cli import EXIT_OK, EXIT_USAGE, resolve_profile
from gateway.fieldbus.canopen import node_serial
from gateway.fieldbus.canopen_cell import gateway_cells
from gateway.fieldbus.eds import dcf_text, eds_text
from gateway.fieldbus.od import CELL, IDENTITY, machine_serial


def cmd_eds(args: argparse.Namespace) -> int:
    node_id = args.node_id
    cell_name = getattr(args, "cell", None)
    if node_id is not None and cell_name is not None:
        print("error: give --node-id or --cell, not both (a cell has the node-ID its profile gives it)",
              file=sys.stderr)
        return EXIT_USAGE
    if node_id is not None and not 1 <= node_id <= 127:
        print(f"error: --node-id {node_id}: a CANopen node ID is 1..127", file=sys.stderr)
        return EXIT_USAGE
    if cell_name is None:
        sys.stdout.write(eds_text(node_id))
        return EXIT_OK
    profile = resolve_profile(args)
    cells = gateway_cells(profile)
    cell = next((c for c in cells if c.name == cell_name), None)
    if cell is None:
        print(f"error: --cell {cell_name!r}: profile {profile.name!r} has the cells "
              f"{', '.join(c.name for c in cells)}", file=sys.stderr)
        return EXIT_USAGE
    base = profile.canopen.serial_number if profile.canopen.serial_number is not None else machine_serial()
    sys.stdout.write(dcf_text(cell.node_id, f"{profile.name}.{cell.name}", {
        (IDENTITY, 4): node_serial(base, cell.index), (CELL, 1): cell.index, (CELL, 2): cell.name}))
    return EXIT_OK
