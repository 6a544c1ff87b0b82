"""The CANopen publisher: one bus, one local node per cell (CiA 301, LSS CiA 305).

`CanopenPublisher` opens the python-can bus named by the profile's `canopen:` section and runs one
`gateway.fieldbus.canopen_node.CanopenNode` per cell of `gateway.cells.layout_of(profile)`, each with the
cell's node-ID (`CellPlan.canopen_node_id`; `canopen.node_id` in a one-cell profile), its own object
dictionary, identity, NMT state machine, heartbeat, EMCY, SDO server and PDOs, fed with the telegrams of its
cell (`Telegram.cell`) and sending its commands to `GatewayCommands.cell(i)`. A one-cell profile is one node,
exactly as before. What several nodes on one bus mean (identity, NMT, LSS) is in docs/canopen.md,
"Several cells".

Threading: python-can's reader thread only hands frames to the asyncio loop; every service runs on the loop.
If the loop stalls, heartbeats stop, which is what a controller must see when the gateway hangs.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from contextlib import suppress
from dataclasses import replace
from typing import TYPE_CHECKING

import can

from gateway.fieldbus import srdo, stored_params
from gateway.fieldbus.canopen_cell import gateway_cells
from gateway.fieldbus.canopen_node import CanopenNode, CanopenStats, log
from gateway.fieldbus.canopen_telegram import decode_tpdo
from gateway.fieldbus.eds import eds_path, load_object_dictionary
from gateway.fieldbus.nmt import NmtState
from gateway.fieldbus.od import TPDO_COMM, TPDO_MAP, machine_serial
from gateway.profile import Profile
from gateway.telegram import Telegram
from gateway.view import GatewayCommands, GatewayView

if TYPE_CHECKING:
    from gateway.events import EventLog
    from gateway.publisher import PublisherContext

# Kept importable from here for the callers of the previous single module (tests, benchmarks, the plant and
# web modules); their one definition is in canopen_node / eds / od / canopen_telegram.
__all__ = ["CanopenError", "CanopenPublisher", "CanopenStats", "TPDO_COMM", "TPDO_MAP", "decode_tpdo", "eds_path",
           "load_object_dictionary", "machine_serial", "node_serial"]


class CanopenError(RuntimeError):
    """The CAN interface named in the profile could not be opened."""


def node_serial(base: int, cell: int) -> int:
    """0x1018 sub 4 of cell `cell`'s node: the device serial + the cell index (mod 2^32). Cell 0's node keeps
    the device serial, so a one-cell gateway's identity and LSS address are those of before."""
    return (base + cell) & 0xFFFFFFFF


class _Forwarder(can.Listener):
    """Runs in python-can's reader thread; hands every frame to the asyncio loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop, handle: Callable[[can.Message], None],
                 error: Callable[[Exception], None]) -> None:
        self._loop = loop
        self._handle = handle
        self._error = error

    def on_message_received(self, msg: can.Message) -> None:
        with suppress(RuntimeError):  # the loop is closing
            self._loop.call_soon_threadsafe(self._handle, msg)

    def on_error(self, exc: Exception) -> None:
        self._error(exc)
        time.sleep(0.05)  # a dead bus raises on every read; do not spin

    def stop(self) -> None:
        pass


class CanopenPublisher:
    """The gateway on a CAN bus: one local CANopen node per cell."""

    name = "canopen"

    @classmethod
    def from_context(cls, context: PublisherContext) -> CanopenPublisher:
        return cls(context.profile, context.commands, context.events, view=context.view)

    def __init__(self, profile: Profile, commands: GatewayCommands, events: EventLog | None = None,
                 clock: Callable[[], float] = time.monotonic, bus: can.BusABC | None = None, *,
                 view: GatewayView | None = None) -> None:
        self.profile = profile
        self.commands = commands
        self.cfg = profile.canopen
        self.events = events
        self.clock = clock
        self.view = view
        self._bus = bus
        self._own_bus = bus is None
        self._notifier: can.Notifier | None = None
        cells = gateway_cells(profile)
        several = len(cells) > 1
        if commands.cell_count < len(cells):
            raise CanopenError(f"canopen: {len(cells)} cells but commands for {commands.cell_count}")
        base = self.cfg.serial_number if self.cfg.serial_number is not None else machine_serial()
        data_dir = profile.data_dir if self.cfg.store_parameters else None
        self.nodes: tuple[CanopenNode, ...] = tuple(
            CanopenNode(profile, commands.cell(i), events, clock, self._transmit, cell=cell,
                        node_id=cell.node_id, serial=node_serial(base, i),
                        stored=stored_params.StoredParameters.load(
                            data_dir, stored_params.file_name(cell.name if several else None)),
                        lss_served=not several, several=several, view=view, gateway_commands=commands)
            for i, cell in enumerate(cells))
        if several:
            if self.cfg.srdo and (high := [n.node_id for n in self.nodes if n.node_id > srdo.MAX_NODE_ID]):
                log.warning("canopen: no SRDO from nodes %s: SRDO COB-IDs need a node-ID <= %d",
                            ", ".join(map(str, high)), srdo.MAX_NODE_ID)
            single = stored_params.StoredParameters.load(data_dir)  # what a one-cell gateway stored here
            if single.objects or single.lss:
                log.warning("canopen: %s is not used with several cells (each node has its own file; the "
                            "node-IDs are the profile's, LSS is not served)", single.path)

    # --- what the first node is (a one-cell gateway: the node) --------------------------------------

    @property
    def node(self) -> CanopenNode:
        """Cell 0's node (the one node of a one-cell gateway)."""
        return self.nodes[0]

    @property
    def state(self) -> NmtState:
        return self.node.state

    @property
    def node_id(self) -> int:
        return self.node.node_id

    @property
    def serial(self) -> int:
        return self.node.serial

    # --- life cycle ---------------------------------------------------------------------------------

    async def start(self) -> None:
        """Open the bus; every node sends its boot-up message, enters PRE-OPERATIONAL and starts its timers."""
        loop = asyncio.get_running_loop()
        if self._bus is None:
            try:
                self._bus = can.Bus(interface=self.cfg.interface, channel=self.cfg.channel,
                                    bitrate=self.cfg.bitrate)
            except Exception as err:
                raise CanopenError(f"canopen: cannot open interface {self.cfg.interface!r} channel "
                                   f"{self.cfg.channel!r}: {err}") from err
        self._notifier = can.Notifier(self._bus, [_Forwarder(loop, self._on_message, self._receive_error)],
                                      timeout=0.1)
        for node in self.nodes:
            node.start(loop)

    def linger_s(self) -> float:
        """How long the nodes must stay on the bus after the final STOP telegrams (the longest of theirs)."""
        return max(node.linger_s() for node in self.nodes)

    async def stop(self) -> None:
        """Every node sends its last STOP telegram (with EMCY SHUTDOWN) and a last heartbeat as STOPPED, at
        once; then the bus is closed."""
        await asyncio.gather(*(node.stop() for node in self.nodes))
        if self._notifier is not None:
            await asyncio.to_thread(self._notifier.stop, 1.0)
            self._notifier = None
        if self._own_bus and self._bus is not None:
            with suppress(Exception):
                self._bus.shutdown()
            self._bus = None

    def stats(self) -> CanopenStats:
        """Cell 0's node (the node of a one-cell gateway), with every node's own stats in `nodes`."""
        every = tuple(node.stats() for node in self.nodes)
        return replace(every[0], nodes=every)

    def apply_profile(self, profile: Profile) -> None:
        """A changed profile (zone editor, SDO threshold write) from now on, in every node. The cells and
        their node-IDs are those the publisher started with (a changed layout takes a restart)."""
        self.profile = profile
        cells = gateway_cells(profile)
        if [c.node_id for c in cells] != [n.cell.node_id for n in self.nodes]:
            log.warning("canopen: the changed profile has other cells or node-IDs; they apply after a restart")
            cells = tuple(n.cell for n in self.nodes)
        for node, cell in zip(self.nodes, cells, strict=True):
            node.apply_profile(profile, cell)

    # --- telegrams ----------------------------------------------------------------------------------

    def publish(self, telegram: Telegram) -> None:
        """A cell's new telegram goes to that cell's node (a cell without a node is not this bus's)."""
        if 0 <= telegram.cell < len(self.nodes):
            self.nodes[telegram.cell].publish(telegram)

    # --- the bus ------------------------------------------------------------------------------------

    def _transmit(self, msg: can.Message) -> None:
        """Put one frame on the bus (raises as python-can's send does; the node counts and logs it)."""
        if self._bus is None:
            raise can.CanOperationError("the bus is closed")
        self._bus.send(msg)

    def _on_message(self, msg: can.Message) -> None:
        """Every node sees every frame (NMT to node 0 and SYNC reach all of them; the rest is by COB-ID)."""
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            for node in self.nodes:
                node.frame_seen()
            return
        data = bytes(msg.data)
        for node in self.nodes:
            node.on_frame(msg.arbitration_id, data)

    def _receive_error(self, exc: Exception) -> None:
        for node in self.nodes:
            node.receive_error(exc)

