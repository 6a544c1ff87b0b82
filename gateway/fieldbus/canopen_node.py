"""One local CANopen node (CiA 301, LSS CiA 305): the node of one cell, on the bus its publisher opened.

The node composes one module per CANopen concept: the object dictionary as data (`od`) and its EDS (`eds`),
the SDO server (`sdo_server`) over the index -> handler table (`canopen_handlers`, on `canopen_objects`), the
communication parameters (`canopen_params`), the command objects (`canopen_commands`), the 0x2040 thresholds
(`canopen_thresholds`), the telegram's object values (`canopen_telegram`), what it serves about its cell and
the cameras (`canopen_cell`), NMT (`nmt`), heartbeat producer and consumer (`heartbeat`), EMCY with
0x1001/0x1003/0x1015 (`emcy`), PDOs (`pdo`), SYNC (`sync`), the SRDO-like safety telegram (`srdo`), LSS (`lss`)
and store/restore parameters (`stored_params`). This module is the node's behaviour: its NMT state, its
timers and what each frame addressed to it does. `gateway.fieldbus.canopen.CanopenPublisher` opens the bus,
hands every received frame to every node and each cell's telegram to its node. canopen (the library) is used
through its public API only (`import_od`, `ODVariable.encode_raw/decode_raw`).

Every service runs on the asyncio loop; each node has its own heartbeat, PDO and watch tasks, so one node's
SDO traffic or timers never hold another's heartbeat. If the loop stalls, heartbeats stop, which is what a
controller must see when the gateway hangs.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Mapping
from contextlib import suppress
from dataclasses import dataclass, field, fields
from typing import Any

import can

from gateway.events import EventSink, LabelledEvents
from gateway.faults import Fault, error_register
from gateway.fieldbus import canopen_thresholds as thresholds
from gateway.fieldbus import emcy, heartbeat, lss, nmt, pdo, srdo, stored_params, sync
from gateway.fieldbus import sdo_server as abort
from gateway.fieldbus.canopen_cell import CellObjects
from gateway.fieldbus.canopen_commands import CommandObjects
from gateway.fieldbus.canopen_handlers import object_table
from gateway.fieldbus.canopen_objects import Value
from gateway.fieldbus.canopen_params import COMM_ERROR_NO_CHANGE, COMM_ERROR_STOPPED, CommParams
from gateway.fieldbus.canopen_telegram import telegram_values
from gateway.fieldbus.eds import load_object_dictionary
from gateway.fieldbus.nmt import NmtState
from gateway.fieldbus.od import (
    CONSUMER_HEARTBEAT,
    EMCY_INHIBIT,
    ERROR_BEHAVIOUR,
    PRODUCER_HEARTBEAT,
    PRODUCT_CODE,
    REVISION,
    RPDO1_COMM,
    RPDO1_MAP,
    SYNC_COB_ID,
    THRESHOLDS,
    TPDO_COMM,
    TPDO_MAP,
    VENDOR_ID,
    machine_serial,
)
from gateway.fieldbus.sdo_server import SDO_RX_BASE, SDO_TX_BASE, SdoAbort, SdoServer
from gateway.profile import Profile, ProfileError
from gateway.telegram import Telegram, next_counter, stop_telegram
from gateway.view import GatewayCommands, GatewayView, PublisherStats

log = logging.getLogger("gateway.fieldbus.canopen")  # one logger for the node and its publisher

SOURCE = "canopen"
WARN_INTERVAL_S = 10.0  # refused frames: one log line per kind this often (as the Modbus refusals)
LINGER_MIN_S = 0.2


def _counted() -> Any:
    """A field the node counts up itself (the others are read from its services when stats() is taken)."""
    return field(default=0, metadata={"counted": True})


@dataclass(frozen=True, slots=True)
class CanopenStats(PublisherStats):
    """Counters and state of the node, for /metrics and the status page."""

    frames_sent: int = _counted()
    frames_received: int = _counted()
    send_errors: int = _counted()
    receive_errors: int = _counted()
    sdo_requests: int = _counted()
    sdo_aborts: int = _counted()
    sdo_ignored: int = _counted()
    sdo_protocol_errors: int = 0
    nmt_commands: int = _counted()
    nmt_ignored: int = _counted()
    rpdo_received: int = _counted()
    rpdo_errors: int = _counted()
    tpdo_sent: int = _counted()
    srdo_sent: int = _counted()
    emcy_sent: int = _counted()
    emcy_dropped: int = 0
    heartbeats_sent: int = _counted()
    boot_ups: int = _counted()
    sync_received: int = _counted()
    lss_requests: int = _counted()
    frames_refused: int = _counted()
    last_error: str = ""
    nmt_state: str = NmtState.INITIALISING.name
    nmt_state_code: int = 0  # as in the heartbeat: 0x7F pre-operational, 5 operational, 4 stopped
    node_id: int = 0
    profile_node_id: int = 0
    interface: str = ""
    channel: str = ""
    heartbeat_ms: int = 0
    consumer_lost: bool = False
    consumer_node_id: int = 0
    rpdo_timeout: bool = False
    error_register: int = 0
    error_history: int = 0
    counter: int = 0
    serial_number: int = 0
    lss: Mapping[str, Any] = field(default_factory=dict)  # state, pending_node_id, bit_timing_kbit
    stored: Mapping[str, Any] = field(default_factory=dict)  # StoredParameters.info()
    # (TPDO name, hex of the last payload sent; "" = none sent yet), decoded with canopen_telegram.decode_tpdo
    # and the mapping in force, `tpdo_maps`
    tpdo_payloads: tuple[tuple[str, str], ...] = ()
    tpdo_maps: tuple[pdo.PdoMap, ...] = ()
    # several cells (docs/canopen.md, "Several cells"): which cell this node is the node of, and, in the
    # publisher's stats, every node's own stats (cell order; the fields above are then those of cell 0's node)
    cell: int = 0
    cell_name: str = ""
    nodes: tuple[CanopenStats, ...] = ()


COUNTED = tuple(f.name for f in fields(CanopenStats) if f.metadata.get("counted"))


class CanopenNode:
    """One local node (one cell): TPDOs of its cell's telegram, heartbeat, EMCY, SDO, SYNC, LSS; commands in."""

    name = "canopen"

    def __init__(self, profile: Profile, commands: GatewayCommands, events: EventSink | None,
                 clock: Callable[[], float], transmit: Callable[[can.Message], None], *,
                 cell: CellObjects, node_id: int | None = None, serial: int | None = None,
                 stored: stored_params.StoredParameters, lss_served: bool = True, several: bool = False,
                 view: GatewayView | None = None, gateway_commands: GatewayCommands | None = None) -> None:
        self.profile = profile
        self.commands = commands  # the cell's (GatewayCommands.cell(i))
        self.gateway_commands = gateway_commands or commands  # profile changes go to the whole gateway
        self.cfg = profile.canopen
        self.clock = clock
        self._transmit = transmit
        self.cell_index = cell.index
        self.several = several  # one of several local nodes: per-cell labels and stored file, no LSS
        self.cell_thresholds = several or bool(profile.cells)  # 0x2040 is the cell's, read-only
        self.lss_served = lss_served
        self.view = view
        self.cell = cell
        self.tag = f"canopen node {node_id} ({self.cell.name})" if several else "canopen"
        self.events: EventSink | None = (LabelledEvents(events, cell=self.cell.name)
                                         if several and events is not None else events)
        self._counts: dict[str, Any] = dict.fromkeys(COUNTED, 0)  # a name not in CanopenStats is a KeyError
        self._last_error = ""
        self.stored = stored
        self.profile_node_id = node_id if node_id is not None else self.cfg.node_id
        stored_id = self.stored.lss.get("node_id") if lss_served else None
        self.node_id = stored_id if stored_id is not None and 1 <= stored_id <= 127 else self.profile_node_id
        self.serial = serial if serial is not None else (
            self.cfg.serial_number if self.cfg.serial_number is not None else machine_serial())
        timing = self.stored.lss.get("bit_timing", lss.bit_timing_index(self.cfg.bitrate))
        self.lss = lss.LssSlave((VENDOR_ID, PRODUCT_CODE, REVISION, self.serial), self.node_id, timing,
                                store=self.stored.save_lss if self.stored.path else None)
        self.state = NmtState.INITIALISING
        self.history = emcy.ErrorHistory()
        self._emcy_out = emcy.EmcyProducer()
        self._emcy_reported = 0  # the fault bits the bus has been told about by EMCY
        self._rpdo_length_error = False  # latched: one EMCY 0x8210 per OPERATIONAL session, not per frame
        self._telegram = Telegram()
        self._values: dict[tuple[int, int], int] = telegram_values(self._telegram)
        self.command_objects = CommandObjects(self.commands, self.events, lambda: self.cell.zone_set_count)
        self._threshold_power_on = thresholds.power_on_values(profile)
        self._rpdo_pending: bytes | None = None  # a synchronous RPDO waits for the next SYNC
        self._rpdo_deadline: float | None = None
        self._hb = heartbeat.HeartbeatSchedule(0.0)
        self._consumer = heartbeat.HeartbeatConsumer(0, 0.0)
        self._external = 0  # fault bits this node reports to the gateway
        self._routes: dict[int, Callable[[bytes], None]] = {}
        self._warned: dict[str, tuple[float, int]] = {}
        self._tasks: list[asyncio.Task] = []
        self._wake_pdo = asyncio.Event()
        self._wake_hb = asyncio.Event()
        self._wake_watch = asyncio.Event()
        self._running = False
        self.od = load_object_dictionary(self.node_id)
        self.params = CommParams(self.od)
        self._read_maps()
        self._timers = [pdo.TransmitTimer(0.0, 0.0) for _ in self.tpdos]
        self._tpdo_last: list[bytes | None] = [None for _ in self.tpdos]
        self._sync_counters = [sync.SyncCounter() for _ in self.tpdos]
        self._srdo_timer = pdo.TransmitTimer(0.0, 0.0)
        self._srdo_valid = False
        self.objects = object_table(self)  # index -> handler (canopen_handlers)
        self.sdo = SdoServer(self.objects)

    def _read_maps(self) -> None:
        """The PDO and SRDO layouts of the EDS (the TPDO mappings then follow 0x1A00/0x1A01)."""
        self.tpdos = tuple(pdo.read_map(self.od, f"TPDO{n + 1}", TPDO_COMM[n], TPDO_MAP[n]) for n in range(2))
        self.rpdo1 = pdo.read_map(self.od, "RPDO1", RPDO1_COMM, RPDO1_MAP)
        self.srdo1 = srdo.read_map(self.od)

    # --- life cycle ---------------------------------------------------------------------------------

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        """Send the boot-up message, enter PRE-OPERATIONAL and start the timers (the bus is open)."""
        self._running = True
        self._apply_stored_application()
        self._boot(nmt.Reset.NODE, reason="power-on")
        label = f"canopen-{self.node_id}"
        self._tasks = [loop.create_task(coro, name=f"{label}-{name}") for name, coro in (
            ("heartbeat", self._heartbeat_loop()), ("tpdo", self._pdo_loop()), ("watch", self._watch_loop()))]

    def linger_s(self) -> float:
        """How long the node must stay on the bus after the final STOP telegram: the final TPDO (after its
        inhibit time) and at least two heartbeats / event-timer periods, so the controller sees STOP + SHUTDOWN."""
        periods = [self._hb.period_s] + [t.event_s for t in self._timers if t.event_s > 0]
        inhibit = max((t.inhibit_s for t in self._timers), default=0.0)
        return min(2.0, max(LINGER_MIN_S, 2 * max(periods) + inhibit))

    async def stop(self) -> None:
        """Send the last STOP telegram (with EMCY SHUTDOWN) unless it went already, a last heartbeat as
        STOPPED, then end the timers (the publisher closes the bus)."""
        if self._running:
            last = self._telegram
            if not last.fault_bits & Fault.SHUTDOWN:
                self.publish(stop_telegram("canopen stopping", fault_bits=last.fault_bits | Fault.SHUTDOWN,
                                           flags=last.flags, profile_crc=last.profile_crc,
                                           counter=next_counter(last.counter), t=self.clock()))
            now = self.clock()
            waits = [w - now for t, w in ((t, t.next_wake(now)) for t in self._timers) if t.pending and w]
            emcy_wake = self._emcy_out.next_wake()
            if emcy_wake is not None:
                waits.append(emcy_wake - now)
            if waits:  # respect the inhibit times for the final TPDO and EMCY, briefly
                await asyncio.sleep(min(0.2, max(0.0, *waits)))
                self._service(self.clock())
            self._set_state(NmtState.STOPPED, "shutdown")
            self._send_heartbeat()
        self._running = False
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with suppress(asyncio.CancelledError):
                await task
        self._tasks = []

    def stats(self) -> CanopenStats:
        """Counters and state (with what is stored and merged over the profile, and the TPDOs last sent)."""
        return CanopenStats(
            **self._counts,
            last_error=self._last_error,
            sdo_protocol_errors=self.sdo.protocol_errors,
            emcy_dropped=self._emcy_out.dropped,
            nmt_state=self.state.name,
            nmt_state_code=int(self.state),
            node_id=self.node_id,
            profile_node_id=self.profile_node_id,
            cell=self.cell_index,
            cell_name=self.cell.name,
            interface=self.cfg.interface,
            channel=self.cfg.channel,
            heartbeat_ms=round(self._hb.period_s * 1000),
            consumer_lost=self._consumer.lost,
            consumer_node_id=self._consumer.node_id,
            rpdo_timeout=bool(self._external & Fault.RPDO_TIMEOUT),
            error_register=error_register(self._telegram.fault_bits),
            error_history=len(self.history),
            counter=self._telegram.counter,
            serial_number=self.serial,
            lss={"state": "configuration" if self.lss.state == lss.CONFIGURATION else "waiting",
                 "pending_node_id": self.lss.pending_node_id,
                 "bit_timing_kbit": lss.BIT_TIMINGS_KBIT.get(self.lss.bit_timing)},
            stored=self.stored.info(),
            tpdo_payloads=tuple((m.name, last.hex() if last is not None else "")
                                for m, last in zip(self.tpdos, self._tpdo_last, strict=True)),
            tpdo_maps=self.tpdos,
        )

    def apply_profile(self, profile: Profile, cell: CellObjects) -> None:
        """A changed profile (zone editor, SDO threshold write) from now on."""
        self.profile = profile
        self.cell = cell

    # --- telegrams ----------------------------------------------------------------------------------

    def publish(self, telegram: Telegram) -> None:
        """Take a new telegram: EMCY on a fault change, TPDOs on change (NMT, SYNC and inhibit time permitting)."""
        old_faults = self._telegram.fault_bits
        self._telegram = telegram
        self._values = telegram_values(telegram)
        if telegram.fault_bits != old_faults:
            for message in emcy.fault_change_messages(old_faults, telegram.fault_bits):
                self.history.record(message)
            self._report_faults()
        for timer in (*self._timers, self._srdo_timer):
            timer.change()
        if self._running:
            self._service(self.clock())
            self._wake_pdo.set()

    def value_of(self, index: int, subindex: int) -> int:
        """The current value of a mappable object (what a TPDO carries, for pdo.pack), 0 when it has none."""
        value = self._values.get((index, subindex))
        return value if value is not None else self.command_objects.value(index)

    def current_value(self, index: int, subindex: int) -> Value | None:
        """What an SDO upload reads for an object without a reader: the telegram's value, else the parameter."""
        value = self._values.get((index, subindex))
        return value if value is not None else self.params.values.get((index, subindex))

    def _service(self, now: float) -> None:
        """Send what is due: queued EMCY (inhibit time), event-driven TPDOs, the SRDO."""
        while nmt.emcy_allowed(self.state) and (message := self._emcy_out.due(now)) is not None:
            self._send(emcy.emcy_cob_id(self.node_id), message.payload())
            self._counts["emcy_sent"] += 1
        if not nmt.pdo_allowed(self.state):
            return
        for n, timer in enumerate(self._timers):
            if self.params.tpdo_enabled(n) and not sync.is_synchronous(self.params.get(TPDO_COMM[n], 2)) \
                    and timer.due(now):
                self._send_tpdo(n, now)
        if self._srdo_valid and self._srdo_timer.due(now):
            normal, inverted = srdo.frames(self.srdo1, self.value_of, self.node_id)
            self._send(self.srdo1.cob_id_normal, normal)
            self._send(self.srdo1.cob_id_inverted, inverted)
            self._counts["srdo_sent"] += 1
            self._srdo_timer.sent(now)

    def _send_tpdo(self, n: int, now: float) -> None:
        payload = pdo.pack(self.tpdos[n], self.value_of, self.node_id)
        if self._send(self.params.tpdo_cob(n), payload):
            self._tpdo_last[n] = payload
        self._counts["tpdo_sent"] += 1
        self._timers[n].sent(now)

    def _report_faults(self) -> None:
        """EMCY for the change between what the bus was told and the fault bits now (when EMCY may go out)."""
        current = self._telegram.fault_bits
        if not nmt.emcy_allowed(self.state) or current == self._emcy_reported:
            return
        for message in emcy.fault_change_messages(self._emcy_reported, current):
            self._emcy(message)
        self._emcy_reported = current

    def _emcy(self, message: emcy.EmcyMessage) -> None:
        if self.events is not None:
            self.events.emit("emcy", source=SOURCE, code=f"0x{message.code:04X}", register=message.register,
                             fault_bits=message.fault_bits, changed_bits=message.changed_bits,
                             sent=self._running and nmt.emcy_allowed(self.state))
        self._emcy_out.offer(message)
        if self._running:
            self._service(self.clock())
            self._wake_pdo.set()

    def receive_error(self, exc: Exception) -> None:
        """python-can's reader thread could not read (a dead bus raises on every read)."""
        self._counts["receive_errors"] += 1
        self._last_error = f"receive: {exc}"

    def _send(self, cob_id: int, data: bytes) -> bool:
        """Put one frame on the bus; False when it could not be sent (counted and logged, rate-limited)."""
        if not self._running:
            return False
        if cob_id == SDO_TX_BASE + self.node_id and data and data[0] == 0x80:
            self._counts["sdo_aborts"] += 1
        try:
            self._transmit(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))
        except (can.CanError, OSError, RuntimeError, ValueError) as err:
            self._counts["send_errors"] += 1
            self._last_error = f"send 0x{cob_id:03X}: {err}"
            self._warn("send", "sending 0x%03X failed: %s", cob_id, err)
            return False
        self._counts["frames_sent"] += 1
        return True

    def _warn(self, kind: str, fmt: str, *args: Any) -> None:
        """One log line per kind per WARN_INTERVAL_S; how many were suppressed is said with the next one."""
        now = self.clock()
        last, suppressed = self._warned.get(kind, (float("-inf"), 0))
        if now - last < WARN_INTERVAL_S:
            self._warned[kind] = (last, suppressed + 1)
            return
        self._warned[kind] = (now, 0)
        if suppressed:
            fmt += f" ({suppressed} more like it in the last {WARN_INTERVAL_S:.0f} s)"
        log.warning("%s: " + fmt, self.tag, *args)

    # --- NMT ----------------------------------------------------------------------------------------

    def _set_state(self, state: NmtState, reason: str) -> None:
        previous, self.state = self.state, state
        if previous == state:
            return
        log.info("canopen node %d: NMT %s -> %s (%s)", self.node_id, previous.name, state.name, reason)
        if self.events is not None:
            self.events.emit("nmt_state", source=SOURCE, state=state.name, previous=previous.name, reason=reason)
        if state == NmtState.OPERATIONAL:
            self._rpdo_length_error = False
            timeout_ms = self.params.get(RPDO1_COMM, 5)
            self._rpdo_deadline = self.clock() + timeout_ms / 1000.0 if timeout_ms else None  # armed at start
            self._wake_watch.set()
            for timer in (*self._timers, self._srdo_timer):  # the controller gets the current telegram at once
                timer.restart()
                timer.change()
            for counter in self._sync_counters:
                counter.reset()
        self._report_faults()  # a fault raised while STOPPED gets its EMCY now
        self._service(self.clock())
        self._wake_pdo.set()

    def _boot(self, reset: nmt.Reset, reason: str) -> None:
        """Reset (communication area, or everything), boot-up message, PRE-OPERATIONAL."""
        self._set_state(NmtState.INITIALISING, reason)
        pending = self.lss.pending_node_id
        if pending is not None and pending != self.node_id and 1 <= pending <= 127:
            self._change_node_id(pending)
        self.lss.pending_node_id = None
        if reset == nmt.Reset.NODE:
            self.command_objects.clear()
            self._restore_power_on_thresholds()
        self._commission()
        self._emcy_reported = 0  # after a boot-up the master knows nothing: active faults get their EMCY again
        self._send(heartbeat.heartbeat_cob_id(self.node_id), b"\x00")
        self._counts["boot_ups"] += 1
        self._set_state(nmt.booted(self.state).state, "boot-up")

    def _change_node_id(self, node_id: int) -> None:
        log.info("%s: node-ID %d -> %d (LSS)", self.tag, self.node_id, node_id)
        if self.events is not None:
            self.events.emit("parameter", source=SOURCE, key="canopen.node_id", value=node_id,
                             previous=self.node_id, object="LSS")
        self.node_id = node_id
        self.lss.node_id = node_id
        self.od = self.params.od = self.objects.od = load_object_dictionary(node_id)  # $NODEID COB-IDs
        self._read_maps()
        self._tpdo_last = [None for _ in self.tpdos]  # their check values were of the old node-ID

    def _commission(self) -> None:
        """Communication parameters: EDS defaults, then the profile's values, then what 0x1010 stored."""
        self.params.commission(self.cfg, self.stored.objects,
                               lambda why: self._warn("stored", "%s", why))
        for index in (PRODUCER_HEARTBEAT, CONSUMER_HEARTBEAT, *TPDO_COMM, EMCY_INHIBIT, srdo.COMM_INDEX):
            self.apply_parameter(index)

    def _apply_stored_application(self) -> None:
        """Stored application parameters (0x2040) merged over the profile, at start-up (not in a profile with
        cells: there 0x2040 is the cell's, read-only, and a node changes no profile key)."""
        if self.cell_thresholds:
            self._threshold_power_on = {}
            return
        new = self.profile
        for (index, sub), value in self.stored.objects.items():
            if index == THRESHOLDS and sub in thresholds.THRESHOLD_KEYS:
                try:
                    new = thresholds.with_threshold(new, sub, value)
                except SdoAbort:
                    self._warn("stored", "stored 0x%04X sub %d = %d refused by the profile schema",
                               index, sub, value)
        if new is not self.profile:
            self._change_profile_at_boot(new, "stored 0x2040")
        self._threshold_power_on = thresholds.power_on_values(self.profile)

    def _restore_power_on_thresholds(self) -> None:
        """Reset node: the application parameters get their power-on values again."""
        new = self.profile
        for sub, value in self._threshold_power_on.items():
            path = thresholds.THRESHOLD_KEYS[sub][0]
            if thresholds.profile_value(new, path) != value:
                try:
                    new = thresholds.with_value(new, path, value)
                except SdoAbort:
                    self._warn("stored", "power-on value of 0x2040 sub %d refused by the profile", sub)
        if new is not self.profile:
            self._change_profile_at_boot(new, "reset node")

    def _change_profile_at_boot(self, new: Profile, why: str) -> None:
        try:
            self.change_profile(new)
        except SdoAbort as err:
            self._warn("profile", "%s not applied: %s", why, err)

    def apply_parameter(self, index: int) -> None:
        """Put a changed communication parameter into effect (only what it touches: a write to one object
        must not re-arm the heartbeat consumer or restart another timer)."""
        if index == PRODUCER_HEARTBEAT:
            self._apply_heartbeat(self.params.get(PRODUCER_HEARTBEAT, 0))
        elif index == CONSUMER_HEARTBEAT:
            self._apply_consumer(self.params.get(CONSUMER_HEARTBEAT, 1))
        elif index in TPDO_COMM:
            self._apply_tpdo(TPDO_COMM.index(index))
        elif index in TPDO_MAP:
            self._apply_tpdo(TPDO_MAP.index(index))
        elif index == EMCY_INHIBIT:
            self._emcy_out.inhibit_s = self.params.get(EMCY_INHIBIT, 0) / 10000.0
        elif index in (srdo.COMM_INDEX, srdo.CONFIG_VALID_INDEX):
            self._apply_srdo()
        self._route()  # COB-IDs: 0x1005, 0x1016, 0x1400

    def _route(self) -> None:
        """COB-ID -> handler for what this node receives now (its node-ID, 0x1005, 0x1016, 0x1400)."""
        routes: dict[int, Callable[[bytes], None]] = {
            nmt.NMT_COB_ID: self._on_nmt,
            SDO_RX_BASE + self.node_id: self._on_sdo_request,
            sync.sync_cob_id(self.params.get(SYNC_COB_ID, 0)): self._on_sync,
        }
        if self.lss_served:  # CiA 305 with several local nodes: see docs/canopen.md, "Several cells"
            routes[lss.MASTER_COB_ID] = self._on_lss
        rpdo_cob = self.params.get(RPDO1_COMM, 1)
        if not rpdo_cob & pdo.PDO_INVALID:
            routes[rpdo_cob & pdo.COB_MASK] = self._on_rpdo1
        if self._consumer.enabled:
            routes[heartbeat.heartbeat_cob_id(self._consumer.node_id)] = self._on_consumer_heartbeat
        self._routes = routes

    def _apply_heartbeat(self, period_ms: int) -> None:
        self._hb = heartbeat.HeartbeatSchedule(period_ms / 1000.0)
        self._hb.restart(self.clock())
        self._wake_hb.set()

    def _apply_consumer(self, entry: int) -> None:
        node_id, timeout_ms = heartbeat.decode_consumer_entry(entry)
        was_lost = self._consumer.lost
        self._consumer = heartbeat.HeartbeatConsumer(node_id, timeout_ms / 1000.0)
        self._consumer.arm(self.clock())
        if was_lost and self._consumer.enabled:
            self._consumer.lost = True  # a reset or a rewrite does not clear a loss; only a heartbeat does
        elif was_lost:
            self._set_external(Fault.CAN_HEARTBEAT_LOST, False)  # consumer disabled: nothing is watched any more
        self._wake_watch.set()

    def _apply_tpdo(self, n: int) -> None:
        entries = self.params.mapped(n)
        if entries != self.tpdos[n].entries:
            self._tpdo_last[n] = None  # the last payload was packed with another mapping: not decodable with this
        self.tpdos = tuple(pdo.PdoMap(m.name, self.params.tpdo_cob(i), entries) if i == n else m
                           for i, m in enumerate(self.tpdos))
        comm = TPDO_COMM[n]
        timer = self._timers[n]
        timer.inhibit_s, timer.event_s = self.params.get(comm, 3) / 10000.0, self.params.get(comm, 5) / 1000.0
        self._sync_counters[n].transmission_type = self.params.get(comm, 2)
        self._sync_counters[n].reset()
        if n == 0:
            self._srdo_timer.inhibit_s = timer.inhibit_s
        self._wake_pdo.set()

    def _apply_srdo(self) -> None:
        """SRDO1 runs when the profile enables it and 0x13FE says the configuration is valid."""
        self._srdo_valid = self.cfg.srdo and self.node_id <= srdo.MAX_NODE_ID and self.params.srdo_valid()
        self._srdo_timer.inhibit_s = self._timers[0].inhibit_s
        self._srdo_timer.event_s = self.params.get(srdo.COMM_INDEX, 2) / 1000.0
        self._wake_pdo.set()

    def _set_external(self, bit: int, active: bool) -> None:
        bits = (self._external | bit) if active else (self._external & ~bit)
        if bits != self._external:
            self._external = bits
            self.commands.set_external_fault(SOURCE, bits)

    def _communication_error(self, what: str) -> None:
        """0x1029 sub 1: what a lost heartbeat or an RPDO timeout does to the NMT state (OPERATIONAL only)."""
        behaviour = self.params.get(ERROR_BEHAVIOUR, 1)
        if self.state != NmtState.OPERATIONAL or behaviour == COMM_ERROR_NO_CHANGE:
            return
        target = NmtState.STOPPED if behaviour == COMM_ERROR_STOPPED else NmtState.PRE_OPERATIONAL
        self._set_state(target, f"communication error: {what} (0x1029 sub 1 = {behaviour})")

    # --- received frames ----------------------------------------------------------------------------

    def on_frame(self, cob_id: int, data: bytes) -> None:
        """A data frame from the bus (the publisher hands every node every frame)."""
        self._counts["frames_received"] += 1
        if not self._running:
            return
        handler = self._routes.get(cob_id)
        if handler is None:
            return
        try:
            handler(data)
        except Exception as err:  # a bad frame must never stop the node, nor flood the log
            self._counts["receive_errors"] += 1
            self._last_error = f"handling 0x{cob_id:03X}: {err!r}"
            self._warn(f"handler 0x{cob_id:03X}", "handling 0x%03X failed: %r", cob_id, err)
            log.debug("%s: handling 0x%03X failed", self.tag, cob_id, exc_info=True)

    def frame_seen(self) -> None:
        """A frame not for any node (error, remote, extended) was received: counted as before."""
        self._counts["frames_received"] += 1

    def _on_nmt(self, data: bytes) -> None:
        command = nmt.parse_command(data, self.node_id)
        if command is None:
            self._counts["nmt_ignored"] += 1
            return
        self._counts["nmt_commands"] += 1
        transition = nmt.apply(self.state, command)
        if transition.reset != nmt.Reset.NONE:
            self._boot(transition.reset, reason=command.name.lower())
        else:
            self._set_state(transition.state, reason=command.name.lower())

    def _on_sdo_request(self, data: bytes) -> None:
        if not nmt.sdo_allowed(self.state):
            self._counts["sdo_ignored"] += 1  # CiA 301: no SDO in STOPPED, not even an abort
            return
        self._counts["sdo_requests"] += 1
        errors = self.sdo.protocol_errors
        for frame in self.sdo.on_request(data, self.clock()):
            self._send(SDO_TX_BASE + self.node_id, frame)
        if self.sdo.protocol_errors != errors:
            self._counts["frames_refused"] += 1
            self._warn("sdo", "SDO request %s refused (no transfer in progress or unknown command "
                       "specifier): abort 0x%08X", data.hex(" "), abort.INVALID_COMMAND)

    def _on_lss(self, data: bytes) -> None:
        self._counts["lss_requests"] += 1
        before = (self.lss.state, self.lss.pending_node_id, self.lss.bit_timing)
        response = self.lss.on_request(data)
        if response is not None:
            self._send(lss.SLAVE_COB_ID, response)
        after = (self.lss.state, self.lss.pending_node_id, self.lss.bit_timing)
        if after[1:] != before[1:] and self.events is not None:  # what LSS configured (not mere state switches)
            self.events.emit("parameter", source=SOURCE, key="canopen.lss", object="LSS", value=after[1],
                             pending_node_id=after[1], bit_timing_kbit=lss.BIT_TIMINGS_KBIT.get(after[2]))

    def _on_sync(self, data: bytes) -> None:
        if len(data) > 1:
            self._counts["frames_refused"] += 1  # CiA 301: a SYNC carries 0 bytes or a 1-byte counter
            return
        self._counts["sync_received"] += 1
        if not nmt.pdo_allowed(self.state):
            return
        now = self.clock()
        if self._rpdo_pending is not None:
            pending, self._rpdo_pending = self._rpdo_pending, None
            self.command_objects.on_rpdo(pdo.unpack(self.rpdo1, pending))
        for n, (timer, counter) in enumerate(zip(self._timers, self._sync_counters, strict=True)):
            if self.params.tpdo_enabled(n) and sync.is_synchronous(counter.transmission_type) \
                    and counter.on_sync(timer.pending):
                self._send_tpdo(n, now)

    def _on_rpdo1(self, data: bytes) -> None:
        if not nmt.pdo_allowed(self.state):
            return
        if len(data) < self.rpdo1.length:
            self._counts["rpdo_errors"] += 1
            if not self._rpdo_length_error:  # one EMCY for the error, not one per frame
                self._rpdo_length_error = True
                message = emcy.EmcyMessage(emcy.PDO_LENGTH_ERROR, error_register(self._telegram.fault_bits),
                                           self._telegram.fault_bits)
                self.history.record(message)
                self._emcy(message)
            return
        self._counts["rpdo_received"] += 1
        timeout_ms = self.params.get(RPDO1_COMM, 5)
        self._rpdo_deadline = self.clock() + timeout_ms / 1000.0 if timeout_ms else None
        if self._external & Fault.RPDO_TIMEOUT:
            self._set_external(Fault.RPDO_TIMEOUT, False)  # the safety logic logs fault_cleared after its clear time
        self._wake_watch.set()
        if sync.is_synchronous(self.params.get(RPDO1_COMM, 2)):
            self._rpdo_pending = data  # CiA 301: a synchronous RPDO takes effect at the next SYNC
            return
        self.command_objects.on_rpdo(pdo.unpack(self.rpdo1, data))

    def _on_consumer_heartbeat(self, data: bytes) -> None:
        if not heartbeat.is_heartbeat(data):
            self._counts["frames_refused"] += 1  # a zero-length or garbage frame is no sign of life
            return
        if self._consumer.heard(self.clock()):
            self._set_external(Fault.CAN_HEARTBEAT_LOST, False)
            if self.events is not None:
                self.events.emit("canopen_heartbeat", source=SOURCE, node_id=self._consumer.node_id,
                                 status="restored")
        self._wake_watch.set()

    # --- what the SDO handlers use (canopen_handlers.Node) ------------------------------------------

    @property
    def telegram(self) -> Telegram:
        """The last telegram published."""
        return self._telegram

    def rpdo_timeout_written(self, timeout_ms: int) -> None:
        """0x1400 sub 5 was written: a new RPDO1 deadline starts now (0: none, and no RPDO_TIMEOUT)."""
        self._rpdo_deadline = self.clock() + timeout_ms / 1000.0 if timeout_ms else None
        if not timeout_ms:
            self._set_external(Fault.RPDO_TIMEOUT, False)
        self._wake_watch.set()

    def change_profile(self, new: Profile) -> None:
        """Apply a changed profile through the gateway, so the pipeline, the published profile CRC and every
        publisher (this one too) take it. Raises SdoAbort(CANNOT_TRANSFER) with the reason when refused."""
        try:
            self.gateway_commands.apply_profile(new, self.name)
        except ProfileError as err:
            raise SdoAbort(abort.CANNOT_TRANSFER, str(err)) from None

    # --- timers -------------------------------------------------------------------------------------

    def _send_heartbeat(self) -> None:
        self._send(heartbeat.heartbeat_cob_id(self.node_id), bytes([int(self.state)]))
        self._counts["heartbeats_sent"] += 1

    async def _wait(self, event: asyncio.Event, until: float | None) -> None:
        delay = None if until is None else max(0.0, until - self.clock())
        with suppress(TimeoutError):  # not wait_for: on 3.11 it can swallow a cancellation
            async with asyncio.timeout(delay):
                await event.wait()

    async def _heartbeat_loop(self) -> None:
        while True:
            now = self.clock()
            if self._hb.due(now):
                if self.state != NmtState.INITIALISING:
                    self._send_heartbeat()
                self._hb.sent(now)
            self._wake_hb.clear()
            await self._wait(self._wake_hb, self._hb.next_t)

    async def _pdo_loop(self) -> None:
        while True:
            now = self.clock()
            self._service(now)
            wakes: list[float] = []
            if nmt.pdo_allowed(self.state):
                timers = [t for n, t in enumerate(self._timers)
                          if self.params.tpdo_enabled(n)
                          and not sync.is_synchronous(self._sync_counters[n].transmission_type)]
                if self._srdo_valid:
                    timers.append(self._srdo_timer)
                wakes += [w for w in (t.next_wake(now) for t in timers) if w is not None]
            emcy_wake = self._emcy_out.next_wake() if nmt.emcy_allowed(self.state) else None
            if emcy_wake is not None:
                wakes.append(emcy_wake)
            self._wake_pdo.clear()
            await self._wait(self._wake_pdo, min(wakes) if wakes else None)

    async def _watch_loop(self) -> None:
        """The controller's heartbeat (0x1016) and the RPDO deadline (0x1400 sub 5)."""
        while True:
            now = self.clock()
            consumer = self._consumer
            if consumer.check(now):
                self._set_external(Fault.CAN_HEARTBEAT_LOST, True)
                log.warning("%s: heartbeat of node %d lost", self.tag, consumer.node_id)
                if self.events is not None:
                    self.events.emit("canopen_heartbeat", source=SOURCE, node_id=consumer.node_id, status="lost")
                self._communication_error(f"heartbeat of node {consumer.node_id} lost")
            deadline = self._rpdo_deadline
            if deadline is not None and now > deadline and self.state == NmtState.OPERATIONAL:
                self._rpdo_deadline = None
                if not self._external & Fault.RPDO_TIMEOUT:
                    self._set_external(Fault.RPDO_TIMEOUT, True)
                    log.warning("%s: RPDO1 not received within %d ms", self.tag, self.params.get(RPDO1_COMM, 5))
                    self._communication_error("RPDO1 timeout")
            wakes = [w for w in (consumer.deadline() + 0.001 if consumer.enabled and not consumer.lost else None,
                                 self._rpdo_deadline + 0.001 if self._rpdo_deadline is not None else None)
                     if w is not None]
            self._wake_watch.clear()
            await self._wait(self._wake_watch, min(wakes) if wakes else None)

