"""Modbus TCP server (and Modbus/TCP Security over TLS): what a PLC polls, and where its commands come in.

Our own small server on asyncio (docs/modbus.md, "Why our own MBAP layer"): `ModbusConnection` splits each
client's stream into ADUs (gateway.fieldbus.mbap), and `ModbusPublisher` checks every request (unit id,
write permission by peer address, structure, quantities, addresses: `check_request`), answers it from the
four tables of the addressed unit (`ModbusUnit`, one per cell, built from `gateway.fieldbus.register_map`;
the cameras' stream-health blocks are the same on every unit), and turns accepted writes into the
`GatewayCommands` of that unit's cell.
Each request is answered inside the callback that received it, so answers go out in order and `publish()`
(which replaces the status block in one step) can never run between a request's checks and its answer.
pymodbus is not used here: it is the real peer of the tests.
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
import ssl
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gateway import __version__
from gateway.cells import layout_of
from gateway.events import EventLog
from gateway.fieldbus import mbap
from gateway.fieldbus import register_map as rmap
from gateway.fieldbus.mbap import ExceptionCode
from gateway.fieldbus.register_map import Table
from gateway.profile import Profile, ProfileError, TlsConfig
from gateway.publisher import PublisherContext
from gateway.telegram import REGISTER_COUNT, Telegram
from gateway.view import GatewayCommands, GatewayView, PublisherStats

log = logging.getLogger(__name__)

VENDOR_NAME = "Thermal Gateway project"
PRODUCT_CODE = "TG-L35"
PRODUCT_NAME = "Thermal presence gateway (supplementary sensor, not certified)"
MODEL_NAME = "thermal-gateway for FLIR Lepton 3.5 / PureThermal2"

ANY_UNIT_IDS = rmap.ANY_UNIT_IDS  # one cell: answered as its unit id; several cells: the gateway itself
CAMERA_HEALTH_MAX_AGE_S = 0.02  # camera blocks are rebuilt from view.camera_health() at most this often
SUPPORTED_FUNCTIONS = (1, 2, 3, 4, 5, 6, 15, 16, 23, 43)
WRITE_FUNCTIONS = frozenset({5, 6, 15, 16, 23})
READ_TABLES = {1: Table.COILS, 2: Table.DISCRETE_INPUTS, 3: Table.HOLDING_REGISTERS, 4: Table.INPUT_REGISTERS}

MAX_ADU_LENGTH = mbap.MAX_ADU_LENGTH
MAX_PENDING_REQUESTS = 16  # requests in one read (sent without waiting for answers); more: dropped
MAX_UNSENT_BYTES = 64 * 1024  # answers a client does not read; more and it is dropped
WARN_INTERVAL_S = 10.0  # refused writes and dropped clients: one log line per host and reason this often
REFUSAL_INTERVAL_S = 10.0  # ... and one event per host, reason and interval (with the count)
MAX_AGGREGATES = 1024  # distinct (kind, host, reason) windows kept; beyond that, the oldest is summarised
POLL_HISTORY = 4  # request intervals kept per connection: its poll period is the longest of them
LINGER_MARGIN_S = 0.05  # on top of two poll periods: the answer's own way through the loop
MAX_LINGER_S = 3.0  # a client polling slower than every 1.5 s is not waited for (docs/modbus.md)
IDLE_EVICT_S = 1.0  # a connection without a request this long may be evicted for a new one (max_clients)
MAX_TLS_HANDSHAKE_S = 10.0  # a TLS client that has not finished its handshake by then is closed

# FC 43/14 objects, by id: 0-2 basic, 3-6 regular (3 VendorUrl is not served); no extended objects.
CONFORMITY_LEVEL = 0x82  # regular identification, stream and individual access
BASIC_IDS = range(0x00, 0x03)
REGULAR_IDS = range(0x00, 0x80)

COUNTERS = ("requests", "exceptions", "connections", "refused_writes", "disconnects", "dropped", "rejected",
            "idle_timeouts", "telegrams", "resets", "ffc_requests", "zone_set_writes", "lifesign_writes",
            "teach_requests", "evicted")


@dataclass(frozen=True, slots=True)
class ModbusStats(PublisherStats):
    """The Modbus server's counters (on /metrics; docs/modbus.md, Metrics and events)."""

    requests: int = 0
    exceptions: int = 0  # exception answers
    connections: int = 0  # accepted so far
    refused_writes: int = 0
    disconnects: int = 0
    dropped: int = 0  # misbehaving clients closed
    rejected: int = 0  # over modbus.max_clients
    idle_timeouts: int = 0
    telegrams: int = 0  # published
    resets: int = 0
    ffc_requests: int = 0
    zone_set_writes: int = 0
    lifesign_writes: int = 0
    teach_requests: int = 0
    evicted: int = 0  # idle connections closed to make room
    clients: int = 0  # connected now


def _extent(table: Table, address: int, count: int) -> int:
    return 0 if address + count <= rmap.table_size(table) else ExceptionCode.ILLEGAL_ADDRESS


def check_request(pdu: bytes) -> int:
    """0 when a request PDU is well formed and lies inside the register map, else the exception code.

    Order as in the Modbus application protocol: function (01), then structure and quantity (03), then
    address range (02). Read-only addresses and written values are checked when the request is executed.
    """
    n = len(pdu)
    fc = pdu[0]
    if fc in READ_TABLES:
        if n != 5:
            return ExceptionCode.ILLEGAL_VALUE
        address, count = struct.unpack_from(">HH", pdu, 1)
        if not 1 <= count <= (2000 if fc <= 2 else 125):
            return ExceptionCode.ILLEGAL_VALUE
        return _extent(READ_TABLES[fc], address, count)
    if fc in (5, 6):
        if n != 5:
            return ExceptionCode.ILLEGAL_VALUE
        address, value = struct.unpack_from(">HH", pdu, 1)
        if fc == 5 and value not in (0x0000, 0xFF00):
            return ExceptionCode.ILLEGAL_VALUE
        return _extent(Table.COILS if fc == 5 else Table.HOLDING_REGISTERS, address, 1)
    if fc in (15, 16):
        if n < 6:
            return ExceptionCode.ILLEGAL_VALUE
        address, count, byte_count = struct.unpack_from(">HHB", pdu, 1)
        limit, expected = (0x7B0, (count + 7) // 8) if fc == 15 else (0x7B, 2 * count)
        if not 1 <= count <= limit or byte_count != expected or n != 6 + byte_count:
            return ExceptionCode.ILLEGAL_VALUE
        return _extent(Table.COILS if fc == 15 else Table.HOLDING_REGISTERS, address, count)
    if fc == 23:
        if n < 10:
            return ExceptionCode.ILLEGAL_VALUE
        read_address, read_count, write_address, write_count, byte_count = struct.unpack_from(">HHHHB", pdu, 1)
        if (not 1 <= read_count <= 0x7D or not 1 <= write_count <= 0x79 or byte_count != 2 * write_count
                or n != 10 + byte_count):
            return ExceptionCode.ILLEGAL_VALUE
        return (_extent(Table.HOLDING_REGISTERS, write_address, write_count)
                or _extent(Table.HOLDING_REGISTERS, read_address, read_count))
    if fc == 43:
        if n < 2:
            return ExceptionCode.ILLEGAL_VALUE
        if pdu[1] != mbap.MEI_READ_DEVICE_ID:
            return ExceptionCode.ILLEGAL_FUNCTION
        if n != 4 or not 1 <= pdu[2] <= 4:
            return ExceptionCode.ILLEGAL_VALUE
        return 0
    return ExceptionCode.ILLEGAL_FUNCTION


def write_target(pdu: bytes) -> tuple[Table, int]:
    """The table and first address a write request PDU aims at."""
    if pdu[0] == 23:
        return Table.HOLDING_REGISTERS, struct.unpack_from(">H", pdu, 5)[0] if len(pdu) >= 7 else -1
    table = Table.COILS if pdu[0] in (5, 15) else Table.HOLDING_REGISTERS
    return table, struct.unpack_from(">H", pdu, 1)[0] if len(pdu) >= 3 else -1


_NOT_ALLOWED = "peer not in modbus.write_allow"
_REFUSAL: dict[int, str] = {
    ExceptionCode.GATEWAY_NO_RESPONSE: "no cell answers on this unit id",
    ExceptionCode.ILLEGAL_ADDRESS: "read-only or undefined address",
    ExceptionCode.ILLEGAL_VALUE: "value out of range or malformed request",
}


def server_ssl_context(tls: TlsConfig) -> ssl.SSLContext:
    """TLS context for Modbus/TCP Security from the profile (TLS 1.2 or newer; client certs if cafile).

    Files that cannot be loaded are a ProfileError naming the key (the CLI exits 2, no port opened)."""
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_2
    try:
        ctx.load_cert_chain(tls.certfile, tls.keyfile or None)
    except (OSError, ssl.SSLError) as err:
        raise ProfileError(f"modbus.tls.certfile/keyfile: cannot load {tls.certfile!r} / {tls.keyfile!r}: "
                           f"{getattr(err, 'strerror', None) or err}") from None
    if tls.cafile:
        try:
            ctx.load_verify_locations(tls.cafile)
        except (OSError, ssl.SSLError) as err:
            raise ProfileError(f"modbus.tls.cafile: cannot load {tls.cafile!r}: "
                               f"{getattr(err, 'strerror', None) or err}") from None
        ctx.verify_mode = ssl.CERT_REQUIRED
    return ctx


def identity_objects(profile: Profile, cell: str | None = None) -> dict[int, bytes]:
    """The FC 43/14 objects served, by object id (VendorUrl, id 3, is not served). UserApplicationName (6)
    is the profile's name, and `<profile>.<cell>` for a unit of a profile with several cells."""
    application = profile.name if cell is None else f"{profile.name}.{cell}"
    texts = {0: VENDOR_NAME, 1: PRODUCT_CODE, 2: __version__, 4: PRODUCT_NAME, 5: MODEL_NAME, 6: application}
    return {oid: text.encode("utf-8")[:120] for oid, text in texts.items()}


class ModbusUnit:
    """One cell as a Modbus unit: its four tables and the commands of its cell.

    Input registers 0-63 are kept as the bytes they go on the wire as (one object, replaced whole by
    `publish`: a read sees all of a telegram or none of it); discrete inputs and coils as bit fields (bit 0
    = address 0); holding registers as a list (0 as the PLC wrote it, 1-18 the read-back)."""

    __slots__ = ("active_set", "cell", "coils", "commands", "discrete", "extra", "holding", "input_bytes", "name",
                 "objects", "readback", "status", "unit_id")

    def __init__(self, cell: int, name: str, commands: GatewayCommands, readback: rmap.CellReadback,
                 objects: dict[int, bytes]) -> None:
        self.cell = cell
        self.name = name
        self.unit_id = readback.unit_id
        self.commands = commands
        self.readback = readback
        self.objects = objects
        self.status = [0] * REGISTER_COUNT  # input registers 0-27, as last published
        self.extra = [0] * (rmap.CELL_REGISTERS - REGISTER_COUNT)  # input registers 28-63
        self.input_bytes = mbap.registers_bytes(self.status + self.extra)
        self.discrete = 0
        self.coils = 0
        self.active_set = 0  # the zone set the holding registers read back (Telegram.active_zone_set)
        self.holding = rmap.readback_values(readback)

    def refresh_readback(self) -> None:
        """Holding register 1 and the read-back (2-18) show the ACTIVE zone set; 0 keeps the life-sign."""
        readback = rmap.readback_values(self.readback, self.active_set)
        self.holding[1:len(readback)] = readback[1:]


class ModbusConnection(asyncio.Protocol):
    """One client connection: splits the MBAP stream into ADUs and answers each at once, in order."""

    def __init__(self, server: ModbusPublisher, tls: bool = False) -> None:
        self.server = server
        self.tls = tls
        self.peer = "?"  # host:port
        self.host = "?"
        self.write_allowed = False
        self.accepted = False
        self.finished = False
        self.opened = 0.0
        self.last_request: float | None = None  # loop time of the last read that held a request
        self._loop = asyncio.get_running_loop()
        self._transport: asyncio.Transport | None = None
        self._buffer = bytearray()
        self._idle: asyncio.TimerHandle | None = None
        self._last_rx = 0.0
        self._intervals: list[float] = []  # the last POLL_HISTORY intervals between requests

    # -- asyncio callbacks --
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self._transport = transport
        peername = transport.get_extra_info("peername") or ("?", 0)
        self.host = str(peername[0])
        self.peer = f"{peername[0]}:{peername[1]}"
        self.write_allowed = self.server.write_allowed(self.host)
        self._last_rx = self.opened = self._loop.time()
        if self.server.connection_opened(self):
            self.accepted = True
            self.arm_idle_timer()
        else:
            self.finished = True
            transport.close()

    def connection_lost(self, exc: Exception | None) -> None:
        self._transport = None
        self.finish("server stopped" if self.server.stopping else "peer closed the connection")

    def data_received(self, data: bytes) -> None:
        # Every complete ADU of this read is answered now, in order, with one write for all of them.
        if self.finished:
            return
        self._last_rx = self._loop.time()
        buf = self._buffer
        buf += data
        answers: list[bytes] = []
        while len(buf) >= 7:
            _tid, protocol, length = mbap.header(buf)
            if protocol != 0 or not 2 <= length <= MAX_ADU_LENGTH:
                self.drop(f"not Modbus TCP (protocol id {protocol}, length {length})")
                return
            if len(buf) < 6 + length:
                break
            if len(answers) >= MAX_PENDING_REQUESTS:
                self.drop(f"more than {MAX_PENDING_REQUESTS} requests without waiting for the answers")
                return
            answers.append(self.server.answer(self, bytes(buf[:6 + length])))
            del buf[:6 + length]
        if not answers:
            return
        self._note_request(self._last_rx)
        transport = self._transport
        if transport is not None and not self.finished:
            transport.write(b"".join(answers))
            if transport.get_write_buffer_size() > MAX_UNSENT_BYTES:
                self.drop("does not read its answers")

    # -- poll timing --
    def _note_request(self, now: float) -> None:
        if self.last_request is not None:
            self._intervals.append(now - self.last_request)
            del self._intervals[:-POLL_HISTORY]
        self.last_request = now

    def poll_period(self) -> float | None:
        """This client's poll period: the longest of its last request intervals (None before two requests)."""
        return max(self._intervals) if self._intervals else None

    def idle_for(self, now: float) -> float:
        """Seconds since this connection's last request (or since it opened, without any)."""
        return now - (self.last_request if self.last_request is not None else self.opened)

    # -- timers and closing --
    def arm_idle_timer(self) -> None:
        """Close the connection once it has received nothing for modbus.idle_timeout_s."""
        timeout = self.server.config.idle_timeout_s
        remaining = self._last_rx + timeout - self._loop.time()
        if remaining <= 0:
            self.server.count("idle_timeouts")
            self.finish(f"idle for {timeout:g} s (modbus.idle_timeout_s)")
            return
        self._idle = self._loop.call_later(remaining, self.arm_idle_timer)

    def drop(self, reason: str) -> None:
        """Close at once (unsent data is discarded) because the client misbehaves."""
        if self.finished:
            return
        self.server.client_dropped(self, reason)
        if self._transport is not None:
            self._transport.abort()
        self.finish(reason, dropped=True)

    def finish(self, reason: str, dropped: bool = False) -> None:
        """Close gracefully (answers already written are still sent) and tell the server why."""
        if self.finished:
            return
        self.finished = True
        if self._idle:
            self._idle.cancel()
        self.server.connection_closed(self, reason, dropped)
        if self._transport is not None:
            self._transport.close()


@dataclass(slots=True)
class _Window:
    """One aggregation interval of refusals or drops for a (kind, host, reason)."""

    end: float
    count: int  # occurrences since the interval's first event
    fields: dict[str, Any] = field(default_factory=dict)  # of the last occurrence


class ModbusPublisher:
    """Serves the status telegram to PLCs over Modbus TCP (and TLS) and turns their writes into commands."""

    name = "modbus"

    def __init__(self, profile: Profile, commands: GatewayCommands, events: EventLog | None = None,
                 clock: Callable[[], float] = time.monotonic, view: GatewayView | None = None) -> None:
        self.profile = profile
        self.config = profile.modbus
        self.commands = commands
        self.events = events
        self.clock = clock
        self.view = view  # the cameras' stream health (None: every camera slot reads 0)
        self.stopping = False
        self._allow = [ipaddress.ip_network(cidr, strict=False) for cidr in self.config.write_allow]
        self._servers: list[asyncio.Server] = []
        self._connections: set[ModbusConnection] = set()
        self.units: list[ModbusUnit] = []  # by cell index (Telegram.cell)
        self._by_id: dict[int, ModbusUnit] = {}  # every unit id answered as a cell
        self._gateway_objects: dict[int, bytes] = {}
        self._cell_bits: tuple[int, ...] = ()
        self._build_units(profile)
        self._camera_bytes = bytes(2 * rmap.CAMERA_STRIDE * rmap.CAMERA_SLOTS)
        self._camera_t = float("-inf")  # time.monotonic() of _camera_bytes
        self._counts = dict.fromkeys(COUNTERS, 0)
        self._stray: set[int] = set()  # cell indices of telegrams without a unit (logged once each)
        self._warned: dict[tuple[str, str], tuple[float, int]] = {}
        self._aggregates: dict[tuple[str, str, str], _Window] = {}
        self._next_sweep = float("inf")

    @classmethod
    def from_context(cls, context: PublisherContext) -> ModbusPublisher:
        return cls(context.profile, context.commands, context.events, view=context.view)

    def _build_units(self, profile: Profile) -> None:
        """One unit per cell of `profile` (docs/modbus.md, Unit ids); a cell that stays (same index, name and
        unit id) keeps its tables: what was published, the coils, the life-sign."""
        layout = layout_of(profile)
        plans = layout.plans()
        readbacks = rmap.cell_readbacks(profile, layout)
        several = len(plans) > 1
        old = {(u.cell, u.name, u.unit_id): u for u in self.units}
        units = []
        for i, (plan, readback) in enumerate(zip(plans, readbacks, strict=True)):
            objects = identity_objects(profile, plan.name if several else None)
            unit = old.get((i, plan.name, readback.unit_id))
            if unit is None:
                unit = ModbusUnit(i, plan.name, self.commands.cell(i), readback, objects)
            else:
                unit.commands, unit.readback, unit.objects = self.commands.cell(i), readback, objects
                unit.refresh_readback()
            units.append(unit)
        self.units = units
        self._by_id = {uid: units[cell] for uid, cell in rmap.unit_ids(layout).items()}
        self._gateway_objects = identity_objects(profile)
        self._cell_bits = rmap.camera_cell_bits(layout)

    @property
    def unit_id(self) -> int:
        """The unit id of cell 0 (the only cell of a one-cell profile)."""
        return self.units[0].unit_id

    # -- the Publisher interface --
    async def start(self) -> None:
        """Listen on modbus.host:port (and modbus.tls.port when TLS is enabled)."""
        if not self.config.enabled:
            log.info("modbus: disabled (modbus.enabled = false)")
            return
        self.stopping = False
        ctx = server_ssl_context(self.config.tls) if self.config.tls.enabled else None  # fail before binding
        await self._listen(self.config.port, "modbus.port", None)
        if ctx is not None:
            await self._listen(self.config.tls.port, "modbus.tls.port", ctx)
        ids = ", ".join(f"{u.unit_id} ({u.name})" for u in self.units) if len(self.units) > 1 else str(self.unit_id)
        log.info("modbus: listening on %s:%d%s (unit id %s)", self.config.host, self.port,
                 f", TLS on {self.tls_port}" if ctx is not None else "", ids)

    async def _listen(self, port: int, key: str, ctx: ssl.SSLContext | None) -> None:
        loop = asyncio.get_running_loop()
        tls = ctx is not None
        try:
            server = await loop.create_server(
                lambda: ModbusConnection(self, tls), self.config.host, port, ssl=ctx, reuse_address=True,
                ssl_handshake_timeout=min(MAX_TLS_HANDSHAKE_S, self.config.idle_timeout_s) if tls else None)
        except OSError as err:
            await self.stop()
            raise OSError(f"{key}: cannot listen on {self.config.host}:{port} "
                          f"({err.strerror or 'address in use or not available'})") from None
        self._servers.append(server)

    def publish(self, telegram: Telegram) -> None:
        """Make `telegram` the status block (input registers 0-63, discrete inputs) of its cell's unit
        (`telegram.cell`) in one step."""
        if not 0 <= telegram.cell < len(self.units):
            if telegram.cell not in self._stray:  # a bug of the caller: the cell has no unit id to show it
                self._stray.add(telegram.cell)
                log.error("modbus: telegram for cell %d, but the profile has %d cell(s): not served",
                          telegram.cell, len(self.units))
            return
        unit = self.units[telegram.cell]
        unit.extra = rmap.extra_input_registers(telegram)
        self.publish_registers(telegram.registers(), telegram.cell)
        self._counts["telegrams"] += 1
        if telegram.active_zone_set != unit.active_set:
            unit.active_set = telegram.active_zone_set
            unit.refresh_readback()
        self._camera_t = float("-inf")  # the next read of a camera block asks the view again
        if self.clock() >= self._next_sweep:
            self._sweep_aggregates(self.clock())

    def publish_registers(self, registers: list[int], cell: int = 0) -> None:
        """The 28 status registers of cell `cell` as they stand (e.g. a block from `Telegram.registers()`);
        registers 28-63 keep what the last `publish` put there."""
        unit = self.units[cell]
        unit.status = list(registers)
        # One object each, replaced whole: a read sees all of a telegram or none of it.
        unit.input_bytes = mbap.registers_bytes(unit.status + unit.extra)
        words = rmap.discrete_input_words(unit.status)
        unit.discrete = words[0] | words[1] << 16

    def apply_profile(self, profile: Profile) -> None:
        """A changed profile (zone editor, CANopen threshold write): refresh the configuration read-back.

        Holding register 0 (life-sign) keeps what the PLC wrote; the rest follow `profile` and the active set.
        """
        self.profile = profile
        self._build_units(profile)

    def camera_bytes(self) -> bytes:
        """Input registers 64-191 as sent: the cameras' stream health from the view, rebuilt when a telegram
        was published since or CAMERA_HEALTH_MAX_AGE_S have passed (a flood of reads costs the gateway at
        most one `camera_health()` per that interval)."""
        now = time.monotonic()
        if now - self._camera_t >= CAMERA_HEALTH_MAX_AGE_S:
            health = self.view.camera_health() if self.view is not None else ()
            self._camera_bytes = mbap.registers_bytes(rmap.camera_registers(health, self._cell_bits))
            self._camera_t = now
        return self._camera_bytes

    def linger_s(self) -> float:
        """How long to go on serving after the final STOP telegram: two poll periods of the slowest
        connected client (plus LINGER_MARGIN_S), at most MAX_LINGER_S; 0 without clients."""
        periods = [p for conn in self._connections if (p := conn.poll_period()) is not None]
        if not periods:
            return 0.0
        return min(MAX_LINGER_S, 2 * max(periods) + LINGER_MARGIN_S)

    async def stop(self) -> None:
        """Close every connection and stop listening."""
        self._sweep_aggregates(float("inf"))  # the counts of the last interval
        self.stopping = True
        servers, self._servers = self._servers, []
        for server in servers:
            server.close()
        for conn in list(self._connections):
            conn.finish("server stopped")
        for server in servers:
            await server.wait_closed()

    def stats(self) -> ModbusStats:
        """Counters for /metrics: requests, exceptions, clients, refused writes, disconnects, ..."""
        return ModbusStats(**self._counts, clients=len(self._connections))

    @property
    def port(self) -> int:
        """The bound TCP port (0 before start or when disabled)."""
        return self._bound_port(0)

    @property
    def tls_port(self) -> int:
        """The bound TLS port (0 when TLS is off)."""
        return self._bound_port(1)

    def _bound_port(self, index: int) -> int:
        if len(self._servers) <= index or not self._servers[index].sockets:
            return 0
        return int(self._servers[index].sockets[0].getsockname()[1])

    def write_allowed(self, host: str) -> bool:
        """True when a client at `host` may write (modbus.write_allow)."""
        try:
            ip = ipaddress.ip_address(host.split("%")[0])
        except ValueError:
            return False
        if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped:
            ip = ip.ipv4_mapped
        return any(ip in net for net in self._allow)

    # -- requests (called by ModbusConnection) --
    def answer(self, conn: ModbusConnection, adu: bytes) -> bytes:
        """The answer ADU to one request ADU from `conn` (framed: length and protocol id checked)."""
        tid, unit_id, pdu = adu[0] << 8 | adu[1], adu[6], adu[7:]
        self._counts["requests"] += 1
        fc = pdu[0]
        code: int
        unit = self._by_id.get(unit_id)
        if unit is None and not (unit_id in ANY_UNIT_IDS and self._gateway_request(pdu)):
            code = ExceptionCode.GATEWAY_NO_RESPONSE  # no cell answers on this unit id
        elif fc in WRITE_FUNCTIONS and not conn.write_allowed:
            code = ExceptionCode.ILLEGAL_FUNCTION
        else:
            code = check_request(pdu)
        if not code:
            try:
                result = self._execute(unit, pdu, conn.peer)
            except Exception:  # a bug, not a bad request (check_request has vetted it): answer 04, keep serving
                log.exception("modbus: request %s from %s failed", pdu[:16].hex(), conn.peer)
                result = ExceptionCode.DEVICE_FAILURE
            if isinstance(result, bytes):
                return mbap.frame(tid, unit_id, result)
            code = result
        self._counts["exceptions"] += 1
        if fc in WRITE_FUNCTIONS:
            reason = _REFUSAL.get(code, f"exception {code}") if conn.write_allowed else _NOT_ALLOWED
            self._refused(conn, pdu, reason)
        return mbap.frame(tid, unit_id, mbap.exception_pdu(fc, code))

    @staticmethod
    def _gateway_request(pdu: bytes) -> bool:
        """What unit ids 0 and 255 are answered in a profile of several cells, where they are no cell but
        the gateway itself: FC 43 (its identification) and FC 4 reads of the camera blocks (64-191)."""
        if pdu[0] == 43:
            return True
        return pdu[0] == 4 and len(pdu) == 5 and struct.unpack_from(">H", pdu, 1)[0] >= rmap.CAMERA_START

    def _input_registers(self, unit: ModbusUnit | None, address: int, count: int) -> bytes:
        end = address + count
        if end <= rmap.CAMERA_START and unit is not None:  # the cell's block alone: the common case
            return unit.input_bytes[2 * address:2 * end]
        cells = unit.input_bytes if unit is not None else bytes(2 * rmap.CELL_REGISTERS)
        return (cells + self.camera_bytes())[2 * address:2 * end]

    def _execute(self, unit: ModbusUnit | None, pdu: bytes, peer: str) -> bytes | int:
        """The answer PDU to a request `check_request` accepted, or the exception code of a refused write.
        `unit` None: unit id 0/255 of a profile of several cells (only what `_gateway_request` lets through)."""
        fc = pdu[0]
        if fc == 4:
            address, count = struct.unpack_from(">HH", pdu, 1)
            return bytes((4, 2 * count)) + self._input_registers(unit, address, count)
        if unit is None:
            return self._device_identification(pdu, self._gateway_objects)
        if fc == 3:
            address, count = struct.unpack_from(">HH", pdu, 1)
            return mbap.registers_pdu(3, unit.holding[address:address + count])
        if fc in (1, 2):
            address, count = struct.unpack_from(">HH", pdu, 1)
            return mbap.bits_pdu(fc, unit.coils if fc == 1 else unit.discrete, address, count)
        if fc == 5:
            address, value = struct.unpack_from(">HH", pdu, 1)
            return self._write_coils(unit, address, [value == 0xFF00], peer) or pdu
        if fc == 15:
            address, count = struct.unpack_from(">HH", pdu, 1)
            return self._write_coils(unit, address, mbap.unpack_bits(pdu[6:], count), peer) or pdu[:5]
        if fc == 6:
            address, value = struct.unpack_from(">HH", pdu, 1)
            return self._write_holding(unit, address, [value], peer) or pdu
        if fc == 16:
            address, count = struct.unpack_from(">HH", pdu, 1)
            values = list(struct.unpack_from(f">{count}H", pdu, 6))
            return self._write_holding(unit, address, values, peer) or pdu[:5]
        if fc == 23:  # the write is done before the read (application protocol 6.17)
            read_address, read_count, write_address, write_count = struct.unpack_from(">HHHH", pdu, 1)
            values = list(struct.unpack_from(f">{write_count}H", pdu, 10))
            return (self._write_holding(unit, write_address, values, peer)
                    or mbap.registers_pdu(23, unit.holding[read_address:read_address + read_count]))
        return self._device_identification(pdu, unit.objects)  # 43/14: check_request let nothing else through

    def _source(self, unit: ModbusUnit, peer: str) -> str:
        return f"modbus {peer}" if len(self.units) == 1 else f"modbus {peer} unit {unit.unit_id}"

    def _write_coils(self, unit: ModbusUnit, address: int, bits: list[bool], peer: str) -> int:
        """Store coil values of `unit`; a rising edge of coils 0-3 is a command to its cell. 0 = accepted."""
        source = self._source(unit, peer)
        commands = unit.commands
        for i, bit in enumerate(bits):
            coil = address + i
            if bit and not (unit.coils >> coil) & 1:  # rising edge
                if coil == 0:
                    commands.request_reset(source)
                    self._counts["resets"] += 1
                    log.info("modbus: reset of cell %s requested by %s", unit.name, source)
                elif coil == 1:
                    commands.request_ffc(source)
                    self._counts["ffc_requests"] += 1
                    log.info("modbus: FFC of cell %s requested by %s", unit.name, source)
                elif coil in (2, 3):
                    action = "start" if coil == 2 else "cancel"
                    commands.request_teach(action, source)
                    self._counts["teach_requests"] += 1
                    log.info("modbus: teach-in %s of cell %s requested by %s", action, unit.name, source)
            unit.coils = unit.coils | 1 << coil if bit else unit.coils & ~(1 << coil)
        return 0

    def _write_holding(self, unit: ModbusUnit, address: int, values: list[int], peer: str) -> int:
        """Check, store and act on a holding-register write to `unit`: a read-only address anywhere in it is
        02 and a value out of range 03, and then nothing is written. 0 = accepted."""
        points = [rmap.point_at(Table.HOLDING_REGISTERS, address + i) for i in range(len(values))]
        writable = [p for p in points if p is not None and p.writable]
        if len(writable) != len(values):
            return ExceptionCode.ILLEGAL_ADDRESS
        source = self._source(unit, peer)
        commands = unit.commands
        zone_sets = len(unit.readback.set_roles)
        for point, value in zip(writable, values, strict=True):
            low, high = rmap.value_range(point, zone_sets)
            if not low <= value <= high:
                if point.name == "zone_set":
                    # the answer is exception 03, and the safety logic hears of it too: CONFIG_ERROR (STOP)
                    commands.select_zone_set(value, source)
                    self._counts["zone_set_writes"] += 1
                return ExceptionCode.ILLEGAL_VALUE
        for point, value in zip(writable, values, strict=True):
            if point.name == "plc_lifesign":
                commands.set_lifesign(value, self.clock())
                self._counts["lifesign_writes"] += 1
                unit.holding[point.address] = value
            elif point.name == "zone_set":
                commands.select_zone_set(value, source)
                self._counts["zone_set_writes"] += 1
                # register 1 reads back the ACTIVE set (also in the read part of this FC 23): the switch
                # shows when the safety logic has made it (input register 30), not when it was asked for
                unit.holding[point.address] = unit.active_set
        return 0

    def _device_identification(self, pdu: bytes, objects: dict[int, bytes]) -> bytes | int:
        """FC 43/14 as the Modbus application protocol (6.21) says: a stream (read codes 1-3) starting at
        an object id that is not a known object of that category restarts at object 0; read code 4 asks for
        one object, and one that is not served is exception 02."""
        read_code, object_id = pdu[2], pdu[3]
        if read_code == 4:
            if object_id not in objects:
                return ExceptionCode.ILLEGAL_ADDRESS
            chosen = {object_id: objects[object_id]}
        else:
            category = BASIC_IDS if read_code == 1 else REGULAR_IDS if read_code == 2 else range(0x100)
            ids = [i for i in objects if i in category]
            start = object_id if object_id in ids else 0
            chosen = {i: objects[i] for i in ids if i >= start}
        return mbap.device_identification_pdu(read_code, CONFORMITY_LEVEL, chosen)

    # -- connection bookkeeping (called by ModbusConnection) --
    def count(self, counter: str) -> None:
        """Add one to a counter of `stats()`."""
        self._counts[counter] += 1

    def connection_opened(self, conn: ModbusConnection) -> bool:
        """True when `conn` is served; False (counted, logged) when modbus.max_clients leaves no room."""
        if not self._make_room(conn):
            self._counts["rejected"] += 1
            reason = f"too many clients (modbus.max_clients = {self.config.max_clients})"
            self._warn_limited((conn.host, "rejected"), "modbus: refused %s: %s", conn.peer, reason)
            self._aggregate("client_dropped", conn.host, reason, peer=conn.peer)
            return False
        self._connections.add(conn)
        self._counts["connections"] += 1
        log.info("modbus: client %s connected%s", conn.peer, " (TLS)" if conn.tls else "")
        self._emit("client_connected", peer=conn.peer, tls=conn.tls, write_allowed=conn.write_allowed)
        return True

    def _make_room(self, conn: ModbusConnection) -> bool:
        """True when `conn` may be served under modbus.max_clients, evicting an idle connection if needed.

        One slot is kept for the write_allow hosts (when max_clients >= 2): read-only clients never take the
        last one. When the clients' share is full, the connection of the same host idle the longest (no
        request for IDLE_EVICT_S) makes way: a PLC reconnecting after a link loss replaces its half-open
        connection. A write_allow host may also evict the longest-idle read-only connection."""
        limit = self.config.max_clients
        if not conn.write_allowed and limit >= 2 and self._allow:
            limit -= 1
        in_use = len(self._connections) if conn.write_allowed else sum(
            1 for c in self._connections if not c.write_allowed)
        if len(self._connections) < self.config.max_clients and in_use < limit:
            return True
        now = conn.opened
        idle = [c for c in self._connections if c.idle_for(now) >= IDLE_EVICT_S]
        candidates = [c for c in idle if c.host == conn.host]
        if not candidates and conn.write_allowed:
            candidates = [c for c in idle if not c.write_allowed]
        if not candidates:
            return False
        victim = max(candidates, key=lambda c: c.idle_for(now))
        self._counts["evicted"] += 1
        log.info("modbus: closing idle client %s (idle %.1f s) to make room for %s", victim.peer,
                 victim.idle_for(now), conn.peer)
        victim.finish(f"idle {victim.idle_for(now):.1f} s, evicted for a new connection from {conn.peer} "
                      f"(modbus.max_clients = {self.config.max_clients})")
        return True

    def connection_closed(self, conn: ModbusConnection, reason: str, dropped: bool) -> None:
        """`conn` is closing (`dropped`: because it misbehaved, already reported by `client_dropped`)."""
        if not conn.accepted or conn not in self._connections:
            return
        self._connections.discard(conn)
        self._counts["disconnects"] += 1
        if not dropped:
            log.info("modbus: client %s disconnected: %s", conn.peer, reason)
            self._emit("client_disconnected", peer=conn.peer, reason=reason)

    def client_dropped(self, conn: ModbusConnection, reason: str) -> None:
        """`conn` misbehaved and is closed at once: counted, logged (throttled) and an event (aggregated)."""
        self._counts["dropped"] += 1
        self._warn_limited((conn.host, "dropped"), "modbus: dropped client %s: %s", conn.peer, reason)
        self._aggregate("client_dropped", conn.host, reason, peer=conn.peer)

    # -- refusals: counted, logged (throttled), events (aggregated) --
    def _refused(self, conn: ModbusConnection, pdu: bytes, reason: str) -> None:
        self._counts["refused_writes"] += 1
        table, address = write_target(pdu)
        self._warn_limited((conn.host, reason), "modbus: refused write to %s %d from %s: %s",
                           table.value, address, conn.peer, reason)
        self._aggregate("write_refused", conn.host, reason, peer=conn.peer, table=table.value, address=address)

    def _aggregate(self, kind: str, host: str, reason: str, **fields: Any) -> None:
        """One event per (kind, host, reason) and REFUSAL_INTERVAL_S: the first occurrence at once (count 1),
        the ones after it in the interval as one event with their `count` when the interval ends (a flood
        from one peer costs one event per interval, not one per request)."""
        now = self.clock()
        key = (kind, host, reason)
        window = self._aggregates.get(key)
        while window is not None and now >= window.end:  # (a reopened window may have ended too)
            self._close_window(key, window)
            window = self._aggregates.get(key)
        if window is None:
            if len(self._aggregates) >= MAX_AGGREGATES:
                oldest = next(iter(self._aggregates))
                self._close_window(oldest, self._aggregates[oldest], reopen=False)
            self._emit(kind, reason=reason, count=1, **fields)
            window = self._aggregates[key] = _Window(now + REFUSAL_INTERVAL_S, 0, fields)
        else:
            window.count += 1
            window.fields = fields
        self._next_sweep = min(self._next_sweep, window.end)

    def _close_window(self, key: tuple[str, str, str], window: _Window, reopen: bool = True) -> None:
        kind, _host, reason = key
        del self._aggregates[key]
        if window.count:
            self._emit(kind, reason=reason, count=window.count, interval_s=REFUSAL_INTERVAL_S, summary=True,
                       **window.fields)
            if reopen:  # still going on: the next ones are counted into the next interval's event
                self._aggregates[key] = _Window(window.end + REFUSAL_INTERVAL_S, 0, window.fields)

    def _sweep_aggregates(self, now: float) -> None:
        for key, window in list(self._aggregates.items()):
            if now >= window.end:
                self._close_window(key, window, reopen=now != float("inf"))
        self._next_sweep = min((w.end for w in self._aggregates.values()), default=float("inf"))

    def _warn_limited(self, key: tuple[str, str], message: str, *args: object) -> None:
        """A warning, at most once per WARN_INTERVAL_S for the same host and reason (a PLC that keeps
        writing a read-only register must not flood the log); the events keep every occurrence."""
        now = self.clock()
        last, suppressed = self._warned.get(key, (None, 0))
        if last is not None and now - last < WARN_INTERVAL_S:
            self._warned[key] = (last, suppressed + 1)
            return
        if len(self._warned) > 1024:  # bounded: forget old keys
            self._warned.clear()
        self._warned[key] = (now, 0)
        if suppressed:
            message += f" ({suppressed} more like this since the last such line)"
        log.warning(message, *args)

    def _emit(self, kind: str, **fields: Any) -> None:
        if self.events is not None:
            self.events.emit(kind, protocol="modbus", **fields)
