"""CANopen node (CiA 301, LSS CiA 305) that publishes the status telegram and takes commands from the controller.

The node composes one module per CANopen service: the object dictionary (`od`, which also writes the EDS),
the SDO server (`sdo_server`), NMT (`nmt`), heartbeat producer and consumer (`heartbeat`), EMCY with
0x1001/0x1003/0x1015 (`emcy`), PDOs (`pdo`), SYNC (`sync`), the SRDO-like safety telegram (`srdo`), LSS
(`lss`) and store/restore parameters (`stored_params`). canopen (the library) is used through its public API
only: `import_od` to read the shipped EDS and `ODVariable.encode_raw/decode_raw` for the wire encoding.
The bus is any python-can interface.

Object access is one table, index -> handler (`_readers`, `_writers`); everything not in it reads its stored
parameter or its EDS default, and writes a parameter when the EDS says it is writable.

Threading: python-can's reader thread only hands frames to the asyncio loop; every service runs on the loop.
If the loop stalls, heartbeats stop, which is what a controller must see when the gateway hangs.
"""

from __future__ import annotations

import argparse
import asyncio
import hashlib
import logging
import sys
import time
import zlib
from collections.abc import Callable
from contextlib import suppress
from pathlib import Path
from typing import Any

import can
from canopen import objectdictionary
from pydantic import ValidationError

from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.faults import Fault, error_register
from gateway.fieldbus import emcy, heartbeat, lss, nmt, pdo, srdo, stored_params, sync
from gateway.fieldbus import od as od_module
from gateway.fieldbus import sdo_server as abort
from gateway.fieldbus.nmt import NmtState
from gateway.fieldbus.od import (  # noqa: F401 (re-exported)
    PRODUCT_CODE,
    REVISION,
    VENDOR_ID,
    eds_path,
    eds_text,
    load_object_dictionary,
    od_variable,
)
from gateway.fieldbus.sdo_server import SdoAbort, SdoServer
from gateway.profile import Profile, ProfileError, profile_from_dict
from gateway.telegram import Telegram, next_counter, stop_telegram

log = logging.getLogger(__name__)

SOURCE = "canopen"

SDO_RX_BASE = 0x600
SDO_TX_BASE = 0x580

# object dictionary indexes this module serves (their layout and meaning are in gateway/fieldbus/od.py)
ERROR_REGISTER = 0x1001
ERROR_HISTORY = 0x1003
SYNC_COB_ID, CYCLE_PERIOD = 0x1005, 0x1006
STORE, RESTORE = 0x1010, 0x1011
EMCY_INHIBIT = 0x1015
CONSUMER_HEARTBEAT = 0x1016
PRODUCER_HEARTBEAT = 0x1017
IDENTITY = 0x1018
ERROR_BEHAVIOUR = 0x1029
TPDO_COMM = (0x1800, 0x1801)
TPDO_MAP = (0x1A00, 0x1A01)
RPDO1_COMM, RPDO1_MAP = 0x1400, 0x1600
STATE, ZONE_CLEAR, FAULTS, COUNTER, CHECK, PEOPLE, FLAGS = 0x2000, 0x2001, 0x2002, 0x2003, 0x2004, 0x2005, 0x2006
FRAME_AGE, PROCESSING, PROFILE_CRC, TEACH_CRC = 0x2007, 0x2008, 0x2009, 0x200A
RESET_REQUEST, ZONE_SET, FFC_REQUEST, TEACH = 0x2010, 0x2011, 0x2012, 0x2013
COMMANDS = (RESET_REQUEST, ZONE_SET, FFC_REQUEST, TEACH)
ZONE_PEOPLE, ZONE_STATES, ZONE_NAMES, FENCE_COUNTS = 0x2020, 0x2021, 0x2022, 0x2030
THRESHOLDS = 0x2040
COMMUNICATION_AREA = range(0x1000, 0x2000)

PDO_INVALID = 1 << 31
PDO_EXTENDED = 1 << 29
COB_MASK = 0x7FF

TEACH_START, TEACH_CANCEL = 1, 2
COMM_ERROR_PRE_OPERATIONAL, COMM_ERROR_NO_CHANGE, COMM_ERROR_STOPPED = 0, 1, 2
# Our default for 0x1029 sub 1 (CiA 301's is 0): the fault already forces STOP into every TPDO; entering
# PRE-OPERATIONAL would silence exactly the TPDOs that tell the controller why.
DEFAULT_COMM_ERROR = COMM_ERROR_NO_CHANGE
RPDO_TIMEOUT = getattr(Fault, "RPDO_TIMEOUT", 1 << 13)
WARN_INTERVAL_S = 10.0  # refused frames: one log line per kind this often (as the Modbus refusals)
LINGER_MIN_S = 0.2

# 0x2040 sub-index -> (profile attribute path, scale from the profile's unit to the object's unit)
THRESHOLD_KEYS: dict[int, tuple[tuple[str, ...], float]] = {
    1: (("safety", "clear_time_s"), 1000.0),
    2: (("safety", "frame_timeout_s"), 1000.0),
    3: (("detector", "presence", "min_margin_k"), 1000.0),
}

# objects that carry a field of the status telegram (Telegram attribute names); zone people are 0x2020 sub i+1
TELEGRAM_OBJECTS: dict[int, str] = {STATE: "state", ZONE_CLEAR: "zone_clear_bits", FAULTS: "fault_bits",
                                    COUNTER: "counter", PEOPLE: "people", FLAGS: "flags",
                                    FRAME_AGE: "frame_age_ms", PROCESSING: "processing_us",
                                    PROFILE_CRC: "profile_crc", TEACH_CRC: "teach_crc"}


def decode_tpdo(pdo_map: pdo.PdoMap, data: bytes | bytearray, node_id: int) -> dict[str, Any]:
    """What a controller reads from a TPDO: telegram fields by name (zone people as {zone: count}).

    Raises ValueError when the frame is shorter than its mapping or its check value does not match.
    """
    if not pdo.check_ok(pdo_map, data, node_id):
        raise ValueError(f"{pdo_map.name}: check value does not match (corrupt, or from another node)")
    out: dict[str, Any] = {}
    for (index, subindex), value in pdo.unpack(pdo_map, data).items():
        if index in TELEGRAM_OBJECTS:
            out[TELEGRAM_OBJECTS[index]] = value
        elif index == ZONE_PEOPLE:
            out.setdefault("zone_people", {})[subindex - 1] = value
        elif index == FENCE_COUNTS:  # {fence: (in, out)}, with 0 for a direction not mapped
            fence, direction = divmod(subindex - 1, 2)
            counts = list(out.setdefault("fence_counts", {}).get(fence, (0, 0)))
            counts[direction] = value
            out["fence_counts"][fence] = tuple(counts)
        elif index == ERROR_REGISTER:
            out["error_register"] = value
    return out


RESTRICTED_COB_IDS = ((0x000, 0x07F), (0x101, 0x180), (0x581, 0x5FF), (0x601, 0x67F), (0x6E0, 0x6FF),
                      (0x701, 0x77F), (0x780, 0x7FF))


def restricted_cob_id(cob_id: int) -> bool:
    """CiA 301's restricted COB-IDs (NMT, SYNC/EMCY range start, SRDO, SDO, LSS, heartbeat): no PDO may use them."""
    return any(lo <= cob_id <= hi for lo, hi in RESTRICTED_COB_IDS)


def machine_serial(path: str = "/etc/machine-id") -> int:
    """0x1018 sub 4 when the profile sets none: CRC-32 of the machine ID (stable per installation), 0 if absent."""
    try:
        machine_id = Path(path).read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return 0
    return zlib.crc32(hashlib.sha256(machine_id.encode()).digest()) if machine_id else 0


def cmd_eds(args: argparse.Namespace) -> int:
    """`thermal-gateway eds [--node-id N]`: print the EDS."""
    node_id = getattr(args, "node_id", None)
    if node_id is not None and not 1 <= node_id <= 127:
        print(f"error: --node-id {node_id}: a CANopen node ID is 1..127", file=sys.stderr)
        return 2
    sys.stdout.write(eds_text(node_id))
    return 0


class CanopenError(RuntimeError):
    """The CAN interface named in the profile could not be opened."""


class _Forwarder(can.Listener):
    """Runs in python-can's reader thread; hands every frame to the asyncio loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop, handle: Callable[[can.Message], None],
                 stats: dict[str, Any]) -> None:
        self._loop = loop
        self._handle = handle
        self._stats = stats

    def on_message_received(self, msg: can.Message) -> None:
        with suppress(RuntimeError):  # the loop is closing
            self._loop.call_soon_threadsafe(self._handle, msg)

    def on_error(self, exc: Exception) -> None:
        self._stats["receive_errors"] += 1
        self._stats["last_error"] = f"receive: {exc}"
        time.sleep(0.05)  # a dead bus raises on every read; do not spin

    def stop(self) -> None:
        pass


class CanopenPublisher:
    """The gateway as a CANopen node: TPDOs of the telegram, heartbeat, EMCY, SDO, SYNC, LSS; commands in."""

    name = "canopen"

    def __init__(self, profile: Profile, inbox: CommandInbox, events: EventLog | None = None,
                 clock: Callable[[], float] = time.monotonic, bus: can.BusABC | None = None) -> None:
        self.profile = profile
        # set by the runtime: applies a changed profile everywhere (pipeline, CRC, every publisher)
        self.request_profile: Callable[[Profile], None] | None = None
        # set by the runtime (Pipeline.teach_refusal): "" = a teach-in start would be accepted now
        self.teach_refusal: Callable[[], str] | None = None
        # set by the runtime (Pipeline.reset_refusal): an SDO reset request is answered at once
        self.reset_refusal: Callable[[], str] | None = None
        self.cfg = profile.canopen
        self.inbox = inbox
        self.events = events
        self.clock = clock
        self._bus = bus
        self._own_bus = bus is None
        self._stats: dict[str, Any] = {
            "frames_sent": 0, "frames_received": 0, "send_errors": 0, "receive_errors": 0,
            "sdo_requests": 0, "sdo_aborts": 0, "sdo_ignored": 0, "sdo_protocol_errors": 0,
            "nmt_commands": 0, "nmt_ignored": 0, "rpdo_received": 0, "rpdo_errors": 0, "tpdo_sent": 0,
            "srdo_sent": 0, "emcy_sent": 0, "emcy_dropped": 0, "heartbeats_sent": 0, "boot_ups": 0,
            "sync_received": 0, "lss_requests": 0, "frames_refused": 0, "last_error": "",
        }
        data_dir = getattr(profile, "data_dir", ".") if self.cfg.store_parameters else None
        self.stored = stored_params.StoredParameters.load(data_dir)
        stored_id = self.stored.lss.get("node_id")
        self.node_id = stored_id if stored_id is not None and 1 <= stored_id <= 127 else self.cfg.node_id
        self.serial = self.cfg.serial_number if self.cfg.serial_number is not None else machine_serial()
        timing = self.stored.lss.get("bit_timing", _bit_timing_index(self.cfg.bitrate))
        self.lss = lss.LssSlave((VENDOR_ID, PRODUCT_CODE, REVISION, self.serial), self.node_id, timing,
                                store=self._store_lss if self.stored.path else None)
        self._load_od()
        self.sdo = SdoServer(self)
        self.state = NmtState.INITIALISING
        self.history = emcy.ErrorHistory()
        self._emcy_out = emcy.EmcyProducer()
        self._emcy_reported = 0  # the fault bits the bus has been told about by EMCY
        self._rpdo_length_error = False  # latched: one EMCY 0x8210 per OPERATIONAL session, not per frame
        self._telegram = Telegram()
        self._values: dict[tuple[int, int], int] = {}
        self._params: dict[tuple[int, int], int] = {}
        self._commands: dict[tuple[str, int], int] = {}  # (via, index) -> last value: RPDO and SDO edges apart
        self._rpdo_last: dict[int, int] = {}
        self._threshold_power_on = {sub: self._profile_value(THRESHOLD_KEYS[sub][0]) for sub in THRESHOLD_KEYS}
        self._timers = [pdo.TransmitTimer(0.0, 0.0) for _ in self.tpdos]
        self._sync_counters = [sync.SyncCounter() for _ in self.tpdos]
        self._srdo_timer = pdo.TransmitTimer(0.0, 0.0)
        self._srdo_valid = False
        self._rpdo_pending: bytes | None = None  # a synchronous RPDO waits for the next SYNC
        self._rpdo_deadline: float | None = None
        self._hb = heartbeat.HeartbeatSchedule(0.0)
        self._consumer = heartbeat.HeartbeatConsumer(0, 0.0)
        self._external = 0  # fault bits this node reports into the inbox
        self._routes: dict[int, Callable[[bytes], None]] = {}
        self._warned: dict[str, tuple[float, int]] = {}
        self._notifier: can.Notifier | None = None
        self._tasks: list[asyncio.Task] = []
        self._wake_pdo = asyncio.Event()
        self._wake_hb = asyncio.Event()
        self._wake_watch = asyncio.Event()
        self._running = False
        self._readers: dict[int, Callable[[int], Any]] = {
            ERROR_HISTORY: self._read_history,
            STORE: lambda sub: 1, RESTORE: lambda sub: 1,  # "saves on command" (CiA 301 bit 0)
            IDENTITY: lambda sub: self.serial if sub == 4 else None,
            CHECK: lambda sub: self._check_of(self.tpdos[0], pdo.pack(self.tpdos[0], self.value_of, self.node_id)),
            ZONE_SET: lambda sub: self._telegram.active_zone_set & 0xFF,
            RESET_REQUEST: lambda sub: self._commands.get(("sdo", RESET_REQUEST), 0),
            FFC_REQUEST: lambda sub: self._commands.get(("sdo", FFC_REQUEST), 0),
            TEACH: lambda sub: self._commands.get(("sdo", TEACH), 0),
            srdo.COMM_INDEX: lambda sub: (srdo.DIRECTION_TRANSMIT if self.cfg.srdo else 0) if sub == 1 else None,
            ZONE_NAMES: self._zone_name,
            THRESHOLDS: self._threshold_value,
        }
        self._writers: dict[int, Callable[[int, int], None]] = {
            ERROR_HISTORY: self._write_history,
            STORE: self._write_store, RESTORE: self._write_restore,
            srdo.COMM_INDEX: self._write_srdo,
            RPDO1_COMM: self._write_rpdo_comm,
            TPDO_COMM[0]: lambda sub, value: self._write_tpdo_comm(0, sub, value),
            TPDO_COMM[1]: lambda sub, value: self._write_tpdo_comm(1, sub, value),
            TPDO_MAP[0]: lambda sub, value: self._write_tpdo_map(0, sub, value),
            TPDO_MAP[1]: lambda sub, value: self._write_tpdo_map(1, sub, value),
            RESET_REQUEST: lambda sub, value: self._command(RESET_REQUEST, value, "sdo"),
            ZONE_SET: lambda sub, value: self._command(ZONE_SET, value, "sdo"),
            FFC_REQUEST: lambda sub, value: self._command(FFC_REQUEST, value, "sdo"),
            TEACH: lambda sub, value: self._command(TEACH, value, "sdo"),
            THRESHOLDS: self._write_threshold,
        }
        self._set_values(self._telegram)

    def _load_od(self) -> None:
        self.od = load_object_dictionary(self.node_id)
        self.tpdos = tuple(pdo.read_map(self.od, f"TPDO{n + 1}", TPDO_COMM[n], TPDO_MAP[n]) for n in range(2))
        self.rpdo1 = pdo.read_map(self.od, "RPDO1", RPDO1_COMM, RPDO1_MAP)
        self.srdo1 = srdo.read_map(self.od)

    # --- life cycle ---------------------------------------------------------------------------------

    async def start(self) -> None:
        """Open the bus, send the boot-up message, enter PRE-OPERATIONAL and start the timers."""
        loop = asyncio.get_running_loop()
        if self._bus is None:
            try:
                self._bus = can.Bus(interface=self.cfg.interface, channel=self.cfg.channel,
                                    bitrate=self.cfg.bitrate)
            except Exception as err:
                raise CanopenError(f"canopen: cannot open interface {self.cfg.interface!r} channel "
                                   f"{self.cfg.channel!r}: {err}") from err
        self._running = True
        self._notifier = can.Notifier(self._bus, [_Forwarder(loop, self._on_message, self._stats)], timeout=0.1)
        self._apply_stored_application()
        self._boot(nmt.Reset.NODE, reason="power-on")
        self._tasks = [loop.create_task(coro, name=f"canopen-{name}") for name, coro in (
            ("heartbeat", self._heartbeat_loop()), ("tpdo", self._pdo_loop()), ("watch", self._watch_loop()))]

    def linger_s(self) -> float:
        """How long the node must stay on the bus after the final STOP telegram: the final TPDO (after its
        inhibit time) and at least two heartbeats / event-timer periods, so the controller sees STOP + SHUTDOWN."""
        periods = [self._hb.period_s] + [t.event_s for t in self._timers if t.event_s > 0]
        inhibit = max((t.inhibit_s for t in self._timers), default=0.0)
        return min(2.0, max(LINGER_MIN_S, 2 * max(periods) + inhibit))

    async def stop(self) -> None:
        """Send the last STOP telegram (with EMCY SHUTDOWN) unless it went already, a last heartbeat as
        STOPPED, then close."""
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
        if self._notifier is not None:
            await asyncio.to_thread(self._notifier.stop, 1.0)
            self._notifier = None
        if self._own_bus and self._bus is not None:
            with suppress(Exception):
                self._bus.shutdown()
            self._bus = None

    def stats(self) -> dict:
        """Counters and state for /metrics and the status page (with what is stored and merged over the profile)."""
        return {
            **self._stats,
            "sdo_protocol_errors": self.sdo.protocol_errors,
            "emcy_dropped": self._emcy_out.dropped,
            "nmt_state": self.state.name,
            "nmt_state_code": int(self.state),  # as in the heartbeat: 0x7F pre-operational, 5 operational, 4 stopped
            "node_id": self.node_id,
            "profile_node_id": self.cfg.node_id,
            "interface": self.cfg.interface,
            "channel": self.cfg.channel,
            "heartbeat_ms": round(self._hb.period_s * 1000),
            "consumer_lost": self._consumer.lost,
            "consumer_node_id": self._consumer.node_id,
            "rpdo_timeout": bool(self._external & RPDO_TIMEOUT),
            "error_register": error_register(self._telegram.fault_bits),
            "error_history": len(self.history),
            "counter": self._telegram.counter,
            "serial_number": self.serial,
            "lss": {"state": "configuration" if self.lss.state == lss.CONFIGURATION else "waiting",
                    "pending_node_id": self.lss.pending_node_id,
                    "bit_timing_kbit": lss.BIT_TIMINGS_KBIT.get(self.lss.bit_timing)},
            "stored": self.stored.info(),
        }

    # --- telegrams ----------------------------------------------------------------------------------

    def publish(self, telegram: Telegram) -> None:
        """Take a new telegram: EMCY on a fault change, TPDOs on change (NMT, SYNC and inhibit time permitting)."""
        old_faults = self._telegram.fault_bits
        self._telegram = telegram
        self._set_values(telegram)
        if telegram.fault_bits != old_faults:
            for message in emcy.fault_change_messages(old_faults, telegram.fault_bits):
                self.history.record(message)
            self._report_faults()
        for timer in (*self._timers, self._srdo_timer):
            timer.change()
        if self._running:
            self._service(self.clock())
            self._wake_pdo.set()

    def _set_values(self, t: Telegram) -> None:
        v = self._values
        v[(STATE, 0)] = int(t.state)
        v[(ZONE_CLEAR, 0)] = t.zone_clear_bits & 0xFFFF
        v[(FAULTS, 0)] = t.fault_bits & 0xFFFF
        v[(COUNTER, 0)] = t.counter & 0xFFFF
        v[(PEOPLE, 0)] = min(255, max(0, int(t.people)))
        v[(FLAGS, 0)] = t.flags & 0xFF
        v[(FRAME_AGE, 0)] = min(0xFFFF, max(0, int(t.frame_age_ms)))
        v[(PROCESSING, 0)] = min(0xFFFF, max(0, int(t.processing_us)))
        v[(PROFILE_CRC, 0)] = t.profile_crc & 0xFFFFFFFF
        v[(TEACH_CRC, 0)] = getattr(t, "teach_crc", 0) & 0xFFFFFFFF
        v[(ZONE_SET, 0)] = getattr(t, "active_zone_set", 0) & 0xFF
        v[(ERROR_REGISTER, 0)] = error_register(t.fault_bits)
        counts = getattr(t, "fence_counts", ())
        for i in range(od_module.MAX_FENCES):
            fence = counts[i] if i < len(counts) else (0, 0)
            v[(FENCE_COUNTS, 2 * i + 1)] = min(0xFFFF, max(0, int(fence[0])))
            v[(FENCE_COUNTS, 2 * i + 2)] = min(0xFFFF, max(0, int(fence[1])))
        for i in range(16):
            people = t.zone_people[i] if i < len(t.zone_people) else 0
            v[(ZONE_PEOPLE, i + 1)] = min(255, max(0, int(people)))
            v[(ZONE_STATES, i + 1)] = (t.zone_clear_bits >> i) & 1

    @staticmethod
    def _check_of(pdo_map: pdo.PdoMap, payload: bytes) -> int:
        offset = 0
        for e in pdo_map.entries:
            if e.index == pdo.CHECK_INDEX:
                return payload[offset]
            offset += e.bits // 8
        return 0

    def value_of(self, index: int, subindex: int) -> int:
        """The current value of a mappable object (what a TPDO carries), 0 when it has none."""
        value = self._values.get((index, subindex))
        if value is None:
            value = self._commands.get(("sdo", index), 0)
        return value


    def _tpdo_enabled(self, n: int) -> bool:
        return not self._param(TPDO_COMM[n], 1) & PDO_INVALID

    def _tpdo_cob(self, n: int) -> int:
        return self._param(TPDO_COMM[n], 1) & COB_MASK

    def _service(self, now: float) -> None:
        """Send what is due: queued EMCY (inhibit time), event-driven TPDOs, the SRDO."""
        while nmt.emcy_allowed(self.state) and (message := self._emcy_out.due(now)) is not None:
            self._send(emcy.emcy_cob_id(self.node_id), message.payload())
            self._stats["emcy_sent"] += 1
        if not nmt.pdo_allowed(self.state):
            return
        for n, (pdo_map, timer) in enumerate(zip(self.tpdos, self._timers, strict=True)):
            if self._tpdo_enabled(n) and not sync.is_synchronous(self._param(TPDO_COMM[n], 2)) and timer.due(now):
                self._send_tpdo(n, pdo_map, timer, now)
        if self._srdo_valid and self._srdo_timer.due(now):
            normal, inverted = srdo.frames(self.srdo1, self.value_of, self.node_id)
            self._send(self.srdo1.cob_id_normal, normal)
            self._send(self.srdo1.cob_id_inverted, inverted)
            self._stats["srdo_sent"] += 1
            self._srdo_timer.sent(now)

    def _send_tpdo(self, n: int, pdo_map: pdo.PdoMap, timer: pdo.TransmitTimer, now: float) -> None:
        self._send(self._tpdo_cob(n), pdo.pack(pdo_map, self.value_of, self.node_id))
        self._stats["tpdo_sent"] += 1
        timer.sent(now)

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

    def _send(self, cob_id: int, data: bytes) -> None:
        if self._bus is None or not self._running:
            return
        if cob_id == SDO_TX_BASE + self.node_id and data and data[0] == 0x80:
            self._stats["sdo_aborts"] += 1
        try:
            self._bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))
        except (can.CanError, OSError, RuntimeError, ValueError) as err:
            self._stats["send_errors"] += 1
            self._stats["last_error"] = f"send 0x{cob_id:03X}: {err}"
            self._warn("send", "canopen: sending 0x%03X failed: %s", cob_id, err)
            return
        self._stats["frames_sent"] += 1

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
        log.warning(fmt, *args)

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
            timeout_ms = self._param(RPDO1_COMM, 5)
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
        if self.lss.pending_node_id is not None and self.lss.pending_node_id != self.node_id \
                and 1 <= self.lss.pending_node_id <= 127:
            self._change_node_id(self.lss.pending_node_id)
        self.lss.pending_node_id = None
        if reset == nmt.Reset.NODE:
            self._commands.clear()
            self._rpdo_last.clear()
            for sub, value in self._threshold_power_on.items():  # application parameters: power-on values
                path = THRESHOLD_KEYS[sub][0]
                if self._profile_value(path) != value:
                    self._change_profile(self._with_value(path, value))
        self._commission()
        self._emcy_reported = 0  # after a boot-up the master knows nothing: active faults get their EMCY again
        self._send(heartbeat.heartbeat_cob_id(self.node_id), b"\x00")
        self._stats["boot_ups"] += 1
        self._set_state(nmt.booted(self.state).state, "boot-up")

    def _change_node_id(self, node_id: int) -> None:
        log.info("canopen: node-ID %d -> %d (LSS)", self.node_id, node_id)
        if self.events is not None:
            self.events.emit("parameter", source=SOURCE, key="canopen.node_id", value=node_id,
                             previous=self.node_id, object="LSS")
        self.node_id = node_id
        self.lss.node_id = node_id
        self._load_od()

    def _commission(self) -> None:
        """Communication parameters: EDS defaults, then the profile's values, then what 0x1010 stored."""
        cfg = self.cfg
        self._params.clear()
        for obj in self.od.values():
            if obj.index not in COMMUNICATION_AREA or obj.index in (ERROR_HISTORY, STORE, RESTORE):
                continue
            variables = [obj] if isinstance(obj, objectdictionary.ODVariable) else list(obj.subindices.values())
            for v in variables:
                if v.writable and isinstance(v.default, int):
                    self._params[(v.index, v.subindex)] = v.default
        self._params[(PRODUCER_HEARTBEAT, 0)] = cfg.heartbeat_ms
        self._params[(CONSUMER_HEARTBEAT, 1)] = heartbeat.encode_consumer_entry(cfg.consumer_node_id,
                                                                                cfg.consumer_heartbeat_ms)
        for comm in TPDO_COMM:
            self._params[(comm, 3)] = min(0xFFFF, round(cfg.tpdo_inhibit_ms * 10))
            self._params[(comm, 5)] = cfg.tpdo_event_ms
        self._params[(RPDO1_COMM, 5)] = cfg.rpdo_timeout_ms
        self._params[(EMCY_INHIBIT, 0)] = min(0xFFFF, round(cfg.emcy_inhibit_ms * 10))
        self._params[(ERROR_BEHAVIOUR, 1)] = DEFAULT_COMM_ERROR
        for (index, sub), value in self.stored.objects.items():
            if index in COMMUNICATION_AREA and (index, sub) in self._params:
                try:
                    if index not in TPDO_MAP:  # a mapping is checked as a whole, below
                        self._check_param(index, sub, value)
                except SdoAbort as err:
                    self._warn("stored", "canopen: stored 0x%04X sub %d = %d ignored: %s", index, sub, value, err)
                    continue
                self._params[(index, sub)] = value
        for n, map_index in enumerate(TPDO_MAP):
            try:
                self._check_mapping(self._mapped(n))
            except SdoAbort as err:
                self._warn("stored", "canopen: stored mapping of TPDO%d ignored: %s", n + 1, err)
                for sub in range(0, od_module.MAX_MAPPED + 1):
                    self._params[(map_index, sub)] = od_variable(self.od, map_index, sub).default
        self._apply_all()

    def _apply_stored_application(self) -> None:
        """Stored application parameters (0x2040) merged over the profile, at start-up."""
        for (index, sub), value in self.stored.objects.items():
            if index == THRESHOLDS and sub in THRESHOLD_KEYS:
                try:
                    self._write_threshold(sub, value, event=False)
                except SdoAbort:
                    self._warn("stored", "canopen: stored 0x%04X sub %d = %d refused by the profile schema",
                               index, sub, value)
        self._threshold_power_on = {sub: self._profile_value(THRESHOLD_KEYS[sub][0]) for sub in THRESHOLD_KEYS}

    def _param(self, index: int, subindex: int) -> int:
        value = self._params.get((index, subindex))
        if value is None:
            default = od_variable(self.od, index, subindex).default
            return default if isinstance(default, int) else 0
        return value

    def _apply_all(self) -> None:
        for index in (PRODUCER_HEARTBEAT, CONSUMER_HEARTBEAT, *TPDO_COMM, EMCY_INHIBIT, srdo.COMM_INDEX):
            self._apply(index)
        self._route()

    def _apply(self, index: int) -> None:
        """Put a changed communication parameter into effect (only what it touches: a write to one object
        must not re-arm the heartbeat consumer or restart another timer)."""
        if index == PRODUCER_HEARTBEAT:
            self._apply_heartbeat(self._param(PRODUCER_HEARTBEAT, 0))
        elif index == CONSUMER_HEARTBEAT:
            self._apply_consumer(self._param(CONSUMER_HEARTBEAT, 1))
        elif index in TPDO_COMM:
            self._apply_tpdo(TPDO_COMM.index(index))
        elif index in TPDO_MAP:
            self._apply_tpdo(TPDO_MAP.index(index))
        elif index == EMCY_INHIBIT:
            self._emcy_out.inhibit_s = self._param(EMCY_INHIBIT, 0) / 10000.0
        elif index in (srdo.COMM_INDEX, srdo.CONFIG_VALID_INDEX):
            self._apply_srdo()
        self._route()  # COB-IDs: 0x1005, 0x1016, 0x1400

    def _route(self) -> None:
        """COB-ID -> handler for what this node receives now (its node-ID, 0x1005, 0x1016, 0x1400)."""
        routes: dict[int, Callable[[bytes], None]] = {
            nmt.NMT_COB_ID: self._on_nmt,
            SDO_RX_BASE + self.node_id: self._on_sdo_request,
            lss.MASTER_COB_ID: self._on_lss,
            sync.sync_cob_id(self._param(SYNC_COB_ID, 0)): self._on_sync,
        }
        rpdo_cob = self._param(RPDO1_COMM, 1)
        if not rpdo_cob & PDO_INVALID:
            routes[rpdo_cob & COB_MASK] = self._on_rpdo1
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

    def _mapped(self, n: int) -> tuple[pdo.MappedObject, ...]:
        count = min(self._param(TPDO_MAP[n], 0), od_module.MAX_MAPPED)
        return tuple(pdo.MappedObject.from_entry(self._param(TPDO_MAP[n], i)) for i in range(1, count + 1))

    def _check_mapping(self, entries: tuple[pdo.MappedObject, ...]) -> None:
        """CiA 301: every entry a PDO-mappable object of its own size, at most 64 bits in all."""
        for e in entries:
            try:
                var = od_variable(self.od, e.index, e.subindex)
            except KeyError:
                raise SdoAbort(abort.PDO_CANNOT_MAP, f"0x{e.index:04X} sub {e.subindex} does not exist") from None
            if not var.pdo_mappable or e.bits != len(var) or e.bits % 8:
                raise SdoAbort(abort.PDO_CANNOT_MAP, f"0x{e.index:04X} sub {e.subindex} cannot be mapped")
        if sum(e.bits for e in entries) > 64:
            raise SdoAbort(abort.PDO_LENGTH_EXCEEDED)

    def _apply_tpdo(self, n: int) -> None:
        self.tpdos = tuple(pdo.PdoMap(m.name, self._tpdo_cob(i), self._mapped(i)) if i == n else m
                           for i, m in enumerate(self.tpdos))
        timer = self._timers[n]
        timer.inhibit_s, timer.event_s = self._param(TPDO_COMM[n], 3) / 10000.0, self._param(TPDO_COMM[n], 5) / 1000.0
        self._sync_counters[n].transmission_type = self._param(TPDO_COMM[n], 2)
        self._sync_counters[n].reset()
        if n == 0:
            self._srdo_timer.inhibit_s = timer.inhibit_s
        self._wake_pdo.set()

    def _apply_srdo(self) -> None:
        """SRDO1 runs when the profile enables it and 0x13FE says the configuration is valid."""
        self._srdo_valid = (self.cfg.srdo and self.node_id <= srdo.MAX_NODE_ID
                            and self._param(srdo.CONFIG_VALID_INDEX, 0) == srdo.CONFIG_VALID)
        self._srdo_timer.inhibit_s = self._timers[0].inhibit_s
        self._srdo_timer.event_s = self._param(srdo.COMM_INDEX, 2) / 1000.0
        self._wake_pdo.set()

    def _set_external(self, bit: int, active: bool) -> None:
        bits = (self._external | bit) if active else (self._external & ~bit)
        if bits != self._external:
            self._external = bits
            self.inbox.set_external_fault(SOURCE, bits)

    def _communication_error(self, what: str) -> None:
        """0x1029 sub 1: what a lost heartbeat or an RPDO timeout does to the NMT state (OPERATIONAL only)."""
        behaviour = self._param(ERROR_BEHAVIOUR, 1)
        if self.state != NmtState.OPERATIONAL or behaviour == COMM_ERROR_NO_CHANGE:
            return
        target = NmtState.STOPPED if behaviour == COMM_ERROR_STOPPED else NmtState.PRE_OPERATIONAL
        self._set_state(target, f"communication error: {what} (0x1029 sub 1 = {behaviour})")

    # --- received frames ----------------------------------------------------------------------------

    def _on_message(self, msg: can.Message) -> None:
        self._stats["frames_received"] += 1
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or not self._running:
            return
        handler = self._routes.get(msg.arbitration_id)
        if handler is None:
            return
        try:
            handler(bytes(msg.data))
        except Exception as err:  # a bad frame must never stop the node, nor flood the log
            self._stats["receive_errors"] += 1
            self._stats["last_error"] = f"handling 0x{msg.arbitration_id:03X}: {err!r}"
            self._warn(f"handler 0x{msg.arbitration_id:03X}", "canopen: handling 0x%03X failed: %r",
                       msg.arbitration_id, err)
            log.debug("canopen: handling 0x%03X failed", msg.arbitration_id, exc_info=True)

    def _on_nmt(self, data: bytes) -> None:
        command = nmt.parse_command(data, self.node_id)
        if command is None:
            self._stats["nmt_ignored"] += 1
            return
        self._stats["nmt_commands"] += 1
        transition = nmt.apply(self.state, command)
        if transition.reset != nmt.Reset.NONE:
            self._boot(transition.reset, reason=command.name.lower())
        else:
            self._set_state(transition.state, reason=command.name.lower())

    def _on_sdo_request(self, data: bytes) -> None:
        if not nmt.sdo_allowed(self.state):
            self._stats["sdo_ignored"] += 1  # CiA 301: no SDO in STOPPED, not even an abort
            return
        self._stats["sdo_requests"] += 1
        errors = self.sdo.protocol_errors
        for frame in self.sdo.on_request(data, self.clock()):
            self._send(SDO_TX_BASE + self.node_id, frame)
        if self.sdo.protocol_errors != errors:
            self._stats["frames_refused"] += 1
            self._warn("sdo", "canopen: SDO request %s refused (no transfer in progress or unknown command "
                       "specifier): abort 0x%08X", data.hex(" "), abort.INVALID_COMMAND)

    def _on_lss(self, data: bytes) -> None:
        self._stats["lss_requests"] += 1
        before = (self.lss.state, self.lss.pending_node_id, self.lss.bit_timing)
        response = self.lss.on_request(data)
        if response is not None:
            self._send(lss.SLAVE_COB_ID, response)
        after = (self.lss.state, self.lss.pending_node_id, self.lss.bit_timing)
        if after[1:] != before[1:] and self.events is not None:  # what LSS configured (not mere state switches)
            self.events.emit("parameter", source=SOURCE, key="canopen.lss", object="LSS", value=after[1],
                             pending_node_id=after[1], bit_timing_kbit=lss.BIT_TIMINGS_KBIT.get(after[2]))

    def _store_lss(self, node_id: int, bit_timing: int) -> bool:
        return self.stored.save_lss(node_id, bit_timing)

    def _on_sync(self, data: bytes) -> None:
        if len(data) > 1:
            self._stats["frames_refused"] += 1  # CiA 301: a SYNC carries 0 bytes or a 1-byte counter
            return
        self._stats["sync_received"] += 1
        if not nmt.pdo_allowed(self.state):
            return
        now = self.clock()
        if self._rpdo_pending is not None:
            pending, self._rpdo_pending = self._rpdo_pending, None
            self._apply_rpdo(pending)
        for n, (pdo_map, timer, counter) in enumerate(zip(self.tpdos, self._timers, self._sync_counters,
                                                          strict=True)):
            if self._tpdo_enabled(n) and sync.is_synchronous(counter.transmission_type) \
                    and counter.on_sync(timer.pending):
                self._send_tpdo(n, pdo_map, timer, now)

    def _on_rpdo1(self, data: bytes) -> None:
        if not nmt.pdo_allowed(self.state):
            return
        if len(data) < self.rpdo1.length:
            self._stats["rpdo_errors"] += 1
            if not self._rpdo_length_error:  # one EMCY for the error, not one per frame
                self._rpdo_length_error = True
                message = emcy.EmcyMessage(emcy.PDO_LENGTH_ERROR, error_register(self._telegram.fault_bits),
                                           self._telegram.fault_bits)
                self.history.record(message)
                self._emcy(message)
            return
        self._stats["rpdo_received"] += 1
        timeout_ms = self._param(RPDO1_COMM, 5)
        self._rpdo_deadline = self.clock() + timeout_ms / 1000.0 if timeout_ms else None
        if self._external & RPDO_TIMEOUT:
            self._set_external(RPDO_TIMEOUT, False)  # the safety logic logs fault_cleared after its clear time
        self._wake_watch.set()
        if sync.is_synchronous(self._param(RPDO1_COMM, 2)):
            self._rpdo_pending = data  # CiA 301: a synchronous RPDO takes effect at the next SYNC
            return
        self._apply_rpdo(data)

    def _apply_rpdo(self, data: bytes) -> None:
        for (index, _sub), value in pdo.unpack(self.rpdo1, data).items():
            if self._rpdo_last.get(index) == value:
                continue  # a cyclic RPDO repeats itself; only changes are commands
            self._rpdo_last[index] = value
            with suppress(SdoAbort):
                self._command(index, value, via="rpdo")

    def _on_consumer_heartbeat(self, data: bytes) -> None:
        if not heartbeat.is_heartbeat(data):
            self._stats["frames_refused"] += 1  # a zero-length or garbage frame is no sign of life
            return
        if self._consumer.heard(self.clock()):
            self._set_external(Fault.CAN_HEARTBEAT_LOST, False)
            if self.events is not None:
                self.events.emit("canopen_heartbeat", source=SOURCE, node_id=self._consumer.node_id,
                                 status="restored")
        self._wake_watch.set()

    # --- commands -----------------------------------------------------------------------------------

    def _command(self, index: int, value: int, via: str) -> None:
        """A write to 0x2010..0x2013 by SDO or RPDO1. Raises SdoAbort for a refused SDO write (the RPDO
        path ignores it). RPDO and SDO keep their own edges."""
        source = f"{SOURCE} {via}"
        previous = self._commands.get((via, index), 0)
        if index in (RESET_REQUEST, FFC_REQUEST):
            if value > 1 and via == "sdo":
                raise SdoAbort(abort.VALUE_TOO_HIGH)
            value = 1 if value else 0
            self._commands[(via, index)] = value
            if value and not previous:  # rising edge
                refusal = self.reset_refusal() if index == RESET_REQUEST and via == "sdo" and self.reset_refusal \
                    else ""
                if refusal:  # the SDO answer says why; the edge is kept, so the next write of 1 is a new request
                    self._commands[(via, index)] = 0
                    self._command_event("reset", value, via, refused=refusal)
                    raise SdoAbort(abort.DEVICE_STATE, refusal)
                if index == RESET_REQUEST:
                    self.inbox.request_reset(source)
                else:
                    self.inbox.request_ffc(source)
                self._command_event("reset" if index == RESET_REQUEST else "ffc", value, via)
        elif index == ZONE_SET:
            self._commands[(via, index)] = value
            # forwarded even when the set does not exist: the safety logic raises CONFIG_ERROR (STOP)
            self.inbox.select_zone_set(value, source)
            self._command_event("zone_set", value, via)
            if value >= len(self.profile.zone_set_list()):
                raise SdoAbort(abort.VALUE_RANGE, "no such zone set")
        elif index == TEACH:
            if value not in (0, TEACH_START, TEACH_CANCEL):
                raise SdoAbort(abort.VALUE_RANGE)
            self._commands[(via, index)] = value
            if value == 0:
                return
            action = "start" if value == TEACH_START else "cancel"
            refusal = self.teach_refusal() if (action == "start" and self.teach_refusal is not None) else ""
            if refusal:
                self._command_event("teach", value, via, refused=refusal)
                raise SdoAbort(abort.DEVICE_STATE, refusal)
            request_teach = getattr(self.inbox, "request_teach", None)
            if request_teach is None:
                raise SdoAbort(abort.CANNOT_TRANSFER, "this build has no teach-in")
            request_teach(action, source)
            self._command_event("teach", value, via)

    def _command_event(self, what: str, value: int, via: str, **extra: Any) -> None:
        if self.events is not None:
            self.events.emit("command", source=f"{SOURCE} {via}", command=what, value=value, via=via, **extra)

    # --- SDO object access (sdo_server.ObjectAccess) ------------------------------------------------

    def _variable(self, index: int, subindex: int) -> objectdictionary.ODVariable:
        if index not in self.od:
            raise SdoAbort(abort.NOT_IN_OD)
        try:
            return od_variable(self.od, index, subindex)
        except KeyError:
            raise SdoAbort(abort.NO_SUBINDEX) from None

    def upload(self, index: int, subindex: int) -> bytes:
        var = self._variable(index, subindex)
        if var.access_type == "wo":
            raise SdoAbort(abort.READ_WRITE_ONLY)
        value = None
        reader = self._readers.get(index)
        if reader is not None:
            value = reader(subindex)
        if value is None:
            value = self._values.get((index, subindex))
        if value is None:
            value = self._params.get((index, subindex), var.default)
        if value is None:
            value = "" if var.data_type == objectdictionary.VISIBLE_STRING else 0
        try:
            return var.encode_raw(value)
        except (ValueError, TypeError, OverflowError) as err:
            raise SdoAbort(abort.GENERAL_ERROR, str(err)) from None

    def download(self, index: int, subindex: int, data: bytes, size_known: bool) -> None:
        var = self._variable(index, subindex)
        if not var.writable:
            raise SdoAbort(abort.WRITE_READ_ONLY)
        size = len(var) // 8 if var.data_type != objectdictionary.VISIBLE_STRING else None
        if size is not None:
            if not size_known:  # expedited without size indicated: the object's size says how much
                data = data[:size]
            if len(data) > size:
                raise SdoAbort(abort.LENGTH_TOO_HIGH)
            if len(data) < size:
                raise SdoAbort(abort.LENGTH_TOO_LOW)
        value = var.decode_raw(data)
        writer = self._writers.get(index)
        if writer is not None:
            writer(subindex, value)
        else:  # a communication parameter: checked, kept, applied
            self._write_param(index, subindex, value)

    # --- SDO handlers -------------------------------------------------------------------------------

    def _read_history(self, subindex: int) -> int:
        if subindex == 0:
            return len(self.history)
        value = self.history.entry(subindex)
        if value is None:
            raise SdoAbort(abort.NO_DATA)
        return value

    def _write_history(self, subindex: int, value: int) -> None:
        if subindex != 0 or value != 0:
            raise SdoAbort(abort.VALUE_RANGE)  # CiA 301: only 0 (clear) may be written
        self.history.clear()

    def _check_param(self, index: int, subindex: int, value: int) -> None:
        """Raises SdoAbort when `value` is not acceptable for a communication parameter."""
        if index == CONSUMER_HEARTBEAT:
            node_id, timeout_ms = heartbeat.decode_consumer_entry(value)
            if value and not (1 <= node_id <= 127 and timeout_ms):
                raise SdoAbort(abort.VALUE_RANGE)
        elif index == SYNC_COB_ID and value & (sync.GENERATE_BIT | PDO_EXTENDED):
            raise SdoAbort(abort.VALUE_RANGE, "the node is a SYNC consumer only, 11-bit COB-IDs")
        elif index == ERROR_BEHAVIOUR and value not in (0, 1, 2):
            raise SdoAbort(abort.VALUE_RANGE)
        elif index in (*TPDO_COMM, RPDO1_COMM) and subindex == 1:
            if value & PDO_EXTENDED or restricted_cob_id(value & COB_MASK):
                raise SdoAbort(abort.VALUE_RANGE, "a 29-bit or restricted COB-ID (CiA 301 table 69)")
        elif index in (*TPDO_COMM, RPDO1_COMM) and subindex == 2:
            if not sync.transmission_type_ok(value, tx=index != RPDO1_COMM):
                raise SdoAbort(abort.VALUE_RANGE, "transmission types 0-240, 254, 255")

    def _write_param(self, index: int, subindex: int, value: int) -> None:
        self._check_param(index, subindex, value)
        if index == CONSUMER_HEARTBEAT and value == self._param(index, subindex):
            return  # the same entry again: the watch goes on (re-arming it would hide a lost controller)
        self._params[(index, subindex)] = value
        self._apply(index)

    def _write_srdo(self, subindex: int, value: int) -> None:
        if self.state != NmtState.PRE_OPERATIONAL:
            raise SdoAbort(abort.DEVICE_STATE)
        self._params[(srdo.COMM_INDEX, subindex)] = value
        self._params[(srdo.CONFIG_VALID_INDEX, 0)] = 0  # CiA 304: a changed SRDO parameter must be re-validated
        self._apply(srdo.COMM_INDEX)

    def _write_pdo_cob_id(self, index: int, value: int) -> None:
        """CiA 301: bit 31 disables the PDO; the COB-ID itself may change only while it is disabled."""
        self._check_param(index, 1, value)
        current = self._param(index, 1)
        if not value & PDO_INVALID and not current & PDO_INVALID and (value ^ current) & COB_MASK:
            raise SdoAbort(abort.VALUE_RANGE, "disable the PDO (bit 31) before changing its COB-ID")
        if index in TPDO_COMM and not value & PDO_INVALID and not self._param(TPDO_MAP[TPDO_COMM.index(index)], 0):
            raise SdoAbort(abort.PARAMETER_INCOMPATIBLE, "a TPDO without mapped objects cannot be enabled")
        if value != current and self.events is not None:
            self.events.emit("parameter", source=SOURCE, key=f"canopen.0x{index:04X}.cob_id", value=value,
                             object=f"0x{index:04X}sub1", enabled=not value & PDO_INVALID)
        self._params[(index, 1)] = value
        self._apply(index)

    def _write_rpdo_comm(self, subindex: int, value: int) -> None:
        if subindex == 1:
            self._write_pdo_cob_id(RPDO1_COMM, value)
            return
        self._write_param(RPDO1_COMM, subindex, value)
        if subindex == 5:  # a new deadline starts now
            self._rpdo_deadline = self.clock() + value / 1000.0 if value else None
            if not value:
                self._set_external(RPDO_TIMEOUT, False)
            self._wake_watch.set()

    def _write_tpdo_map(self, n: int, subindex: int, value: int) -> None:
        """Dynamic mapping, CiA 301's way: disable the TPDO, sub 0 = 0, the entries, sub 0 = their number."""
        if self._tpdo_enabled(n):
            raise SdoAbort(abort.DEVICE_STATE, f"disable TPDO{n + 1} (0x{TPDO_COMM[n]:04X} sub 1 bit 31) first")
        if subindex == 0:
            if value > od_module.MAX_MAPPED:
                raise SdoAbort(abort.VALUE_RANGE)
            self._check_mapping(tuple(pdo.MappedObject.from_entry(self._param(TPDO_MAP[n], i))
                                      for i in range(1, value + 1)))
        else:
            if self._param(TPDO_MAP[n], 0) != 0:
                raise SdoAbort(abort.DEVICE_STATE, "write 0 to sub 0 before changing the entries")
            self._check_mapping((pdo.MappedObject.from_entry(value),))
        self._params[(TPDO_MAP[n], subindex)] = value
        self._apply(TPDO_MAP[n])
        if subindex == 0 and self.events is not None:  # what the controller receives changed: on record
            self.events.emit("parameter", source=SOURCE, key=f"canopen.tpdo{n + 1}.mapping", value=value,
                             object=f"0x{TPDO_MAP[n]:04X}sub0",
                             mapping=[f"0x{e.index:04X}sub{e.subindex}/{e.bits}" for e in self._mapped(n)])

    def _write_tpdo_comm(self, n: int, subindex: int, value: int) -> None:
        if subindex == 1:
            self._write_pdo_cob_id(TPDO_COMM[n], value)
        else:
            self._write_param(TPDO_COMM[n], subindex, value)

    def _storable(self) -> dict[tuple[int, int], int]:
        values = {k: v for k, v in self._params.items() if od_variable(self.od, *k).writable}
        for sub in THRESHOLD_KEYS:
            values[(THRESHOLDS, sub)] = self._threshold_value(sub)
        return values

    def _write_store(self, subindex: int, value: int) -> None:
        if value != stored_params.SAVE_SIGNATURE:
            raise SdoAbort(abort.CANNOT_TRANSFER, "write 'save' (0x65766173)")
        if self.stored.path is None:
            raise SdoAbort(abort.CANNOT_TRANSFER, "storing is disabled (canopen.store_parameters)")
        if not self.stored.save(self._storable(), subindex):
            raise SdoAbort(abort.HARDWARE_ERROR, self.stored.error)
        if self.events is not None:
            self.events.emit("parameter", source=SOURCE, key="canopen.stored", value=subindex,
                             object=f"0x{STORE:04X}sub{subindex}", file=str(self.stored.path))

    def _write_restore(self, subindex: int, value: int) -> None:
        if value != stored_params.LOAD_SIGNATURE:
            raise SdoAbort(abort.CANNOT_TRANSFER, "write 'load' (0x64616F6C)")
        if self.stored.path is None:
            raise SdoAbort(abort.CANNOT_TRANSFER, "storing is disabled (canopen.store_parameters)")
        if not self.stored.restore(subindex):
            raise SdoAbort(abort.CANNOT_TRANSFER)
        if self.events is not None:
            self.events.emit("parameter", source=SOURCE, key="canopen.restored", value=subindex,
                             object=f"0x{RESTORE:04X}sub{subindex}", file=str(self.stored.path))

    def _zone_name(self, subindex: int) -> str | None:
        if subindex == 0:
            return None
        sets = self.profile.zone_set_list()
        active = getattr(self._telegram, "active_zone_set", 0)
        zones = sets[active].zones if 0 <= active < len(sets) else []
        return zones[subindex - 1].name if subindex <= len(zones) else ""

    # --- guarded writes (thresholds) ----------------------------------------------------------------

    def _profile_section(self, path: tuple[str, ...]) -> Any:
        node: Any = self.profile
        for part in path[:-1]:
            node = getattr(node, part)
        return node

    def _profile_value(self, path: tuple[str, ...]) -> Any:
        return getattr(self._profile_section(path), path[-1])

    def _threshold_value(self, subindex: int) -> int | None:
        if subindex not in THRESHOLD_KEYS:
            return None
        path, scale = THRESHOLD_KEYS[subindex]
        return max(0, min(0xFFFF, round(float(self._profile_value(path)) * scale)))

    def _write_threshold(self, subindex: int, value: int, event: bool = True) -> None:
        """Guarded write: PRE-OPERATIONAL only, and the profile schema validates it."""
        if event and self.state != NmtState.PRE_OPERATIONAL:
            raise SdoAbort(abort.DEVICE_STATE)
        path, scale = THRESHOLD_KEYS[subindex]
        try:
            new = self._with_value(path, value / scale)
        except (ValidationError, ProfileError):
            raise SdoAbort(abort.VALUE_RANGE) from None
        self._change_profile(new)
        if event and self.events is not None:
            self.events.emit("parameter", source=SOURCE, key=".".join(path), value=value,
                             object=f"0x{THRESHOLDS:04X}sub{subindex}")

    def _with_value(self, path: tuple[str, ...], value: Any) -> Profile:
        """A validated copy of the profile with one key changed (the live profile is never mutated)."""
        data = self.profile.resolved()
        node = data
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = value
        return profile_from_dict(data, "canopen")

    def _change_profile(self, new: Profile) -> None:
        # through the runtime, so the pipeline, the published profile CRC and Modbus all take it
        if self.request_profile is not None:
            self.request_profile(new)
        else:
            self.apply_profile(new)

    def apply_profile(self, profile: Profile) -> None:
        """A changed profile (zone editor, SDO threshold write) from now on."""
        self.profile = profile

    # --- timers -------------------------------------------------------------------------------------

    def _send_heartbeat(self) -> None:
        self._send(heartbeat.heartbeat_cob_id(self.node_id), bytes([int(self.state)]))
        self._stats["heartbeats_sent"] += 1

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
                          if self._tpdo_enabled(n) and not sync.is_synchronous(self._sync_counters[n].transmission_type)]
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
                log.warning("canopen: heartbeat of node %d lost", consumer.node_id)
                if self.events is not None:
                    self.events.emit("canopen_heartbeat", source=SOURCE, node_id=consumer.node_id, status="lost")
                self._communication_error(f"heartbeat of node {consumer.node_id} lost")
            deadline = self._rpdo_deadline
            if deadline is not None and now > deadline and self.state == NmtState.OPERATIONAL:
                self._rpdo_deadline = None
                if not self._external & RPDO_TIMEOUT:
                    self._set_external(RPDO_TIMEOUT, True)
                    log.warning("canopen: RPDO1 not received within %d ms", self._param(RPDO1_COMM, 5))
                    self._communication_error("RPDO1 timeout")
            wakes = [w for w in (consumer.deadline() + 0.001 if consumer.enabled and not consumer.lost else None,
                                 self._rpdo_deadline + 0.001 if self._rpdo_deadline is not None else None)
                     if w is not None]
            self._wake_watch.clear()
            await self._wait(self._wake_watch, min(wakes) if wakes else None)


def _bit_timing_index(bitrate: int) -> int:
    """CiA 305 bit timing table index of `bitrate` (250 kbit/s when it is not in the table)."""
    for index, kbit in lss.BIT_TIMINGS_KBIT.items():
        if kbit * 1000 == bitrate:
            return index
    return 3


# the docs generator lives in canopen_doc; `python -m gateway.fieldbus.canopen --write-doc` still works
def render_doc(text: str) -> str:
    from gateway.fieldbus.canopen_doc import render_doc as render
    return render(text)


def main(argv: list[str] | None = None) -> int:
    from gateway.fieldbus.canopen_doc import main as doc_main
    return doc_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
