"""Modbus TCP server (and Modbus/TCP Security over TLS): what a PLC polls, and where its commands come in.

Built on pymodbus 3.16.1: its ModbusTcpServer / ModbusTlsServer listen, its PDU classes decode requests,
run them against a SimDevice datastore and encode the answers. The addresses come from
`gateway.fieldbus.register_map`. We hook pymodbus at three narrow points (docs/modbus.md says why):

- `_Connection`, a subclass of pymodbus' ServerRequestHandler, frames the MBAP stream itself, checks unit
  id, structure, quantities and write permission (by peer address) before a request reaches the datastore,
  and drops clients that send something that is not Modbus TCP;
- the SimDevice `action` callback checks written values and turns writes into `CommandInbox` commands;
- `publish()` replaces the status block with one slice assignment on the datastore's register list, so a
  read always sees one whole telegram.

FC 43/14 (device identification) is answered here from `identity_objects()` (pymodbus' own handler serves
no object for a stream restart and claims extended conformity).
"""

from __future__ import annotations

import asyncio
import contextvars
import ipaddress
import logging
import ssl
import struct
import time
from collections.abc import Callable

from pymodbus.constants import ExcCodes
from pymodbus.pdu import ExceptionResponse
from pymodbus.pdu.device import ModbusDeviceIdentification
from pymodbus.pdu.mei_message import ReadDeviceInformationResponse
from pymodbus.server import ModbusTcpServer, ModbusTlsServer
from pymodbus.server.requesthandler import ServerRequestHandler
from pymodbus.simulator import DataType, SimData, SimDevice

from gateway import __version__
from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.fieldbus import register_map as rmap
from gateway.fieldbus.register_map import Table
from gateway.profile import Profile, ProfileError, TlsConfig
from gateway.telegram import REGISTER_COUNT, Telegram

log = logging.getLogger(__name__)

VENDOR_NAME = "Thermal Gateway project"
PRODUCT_CODE = "TG-L35"
PRODUCT_NAME = "Thermal presence gateway (supplementary sensor, not certified)"
MODEL_NAME = "thermal-gateway for FLIR Lepton 3.5 / PureThermal2"

ANY_UNIT_IDS = (0, 255)  # answered like modbus.unit_id: the usual "this device" ids of Modbus TCP clients
SUPPORTED_FUNCTIONS = (1, 2, 3, 4, 5, 6, 15, 16, 23, 43)
WRITE_FUNCTIONS = frozenset({5, 6, 15, 16, 23})
READ_TABLES = {1: Table.COILS, 2: Table.DISCRETE_INPUTS, 3: Table.HOLDING_REGISTERS, 4: Table.INPUT_REGISTERS}
MEI_READ_DEVICE_ID = 0x0E

MAX_ADU_LENGTH = 254  # MBAP length field: unit id + PDU (253 bytes), so an ADU is at most 260 bytes
MAX_PENDING_REQUESTS = 16  # requests in one read (sent without waiting for answers); more: dropped
MAX_UNSENT_BYTES = 64 * 1024  # answers a client does not read; more and it is dropped
WARN_INTERVAL_S = 10.0  # refused writes and dropped clients: one log line per host and reason this often
REFUSAL_INTERVAL_S = 10.0  # ... and one event per host, reason and interval (with the count)
MAX_AGGREGATES = 1024  # distinct (kind, host, reason) windows kept; beyond that, the oldest is summarised
POLL_HISTORY = 4  # request intervals kept per connection: its poll period is the longest of them
LINGER_MARGIN_S = 0.05  # on top of two poll periods: the answer's own way through the loop
MAX_LINGER_S = 3.0  # a client polling slower than every 1.5 s is not waited for (docs/modbus.md)
IDLE_EVICT_S = 1.0  # a connection without a request this long may be evicted for a new one (max_clients)

# FC 43/14 objects, by id: 0-2 basic, 3-6 regular (3 VendorUrl is not served); no extended objects.
CONFORMITY_LEVEL = 0x82  # regular identification, stream and individual access
BASIC_IDS = range(0x00, 0x03)
REGULAR_IDS = range(0x00, 0x80)

_peer: contextvars.ContextVar[str] = contextvars.ContextVar("modbus_peer", default="?")


def _extent(table: Table, address: int, count: int) -> int:
    return 0 if address + count <= rmap.table_size(table) else ExcCodes.ILLEGAL_ADDRESS


def check_request(pdu: bytes) -> int:
    """0 when a request PDU is well formed and lies inside the register map, else the exception code.

    Order as in the Modbus application protocol: function (01), then structure and quantity (03), then
    address range (02). Read-only addresses and written values are checked by the datastore afterwards.
    """
    n = len(pdu)
    fc = pdu[0]
    if fc in READ_TABLES:
        if n != 5:
            return ExcCodes.ILLEGAL_VALUE
        address, count = struct.unpack_from(">HH", pdu, 1)
        if not 1 <= count <= (2000 if fc <= 2 else 125):
            return ExcCodes.ILLEGAL_VALUE
        return _extent(READ_TABLES[fc], address, count)
    if fc in (5, 6):
        if n != 5:
            return ExcCodes.ILLEGAL_VALUE
        address, value = struct.unpack_from(">HH", pdu, 1)
        if fc == 5 and value not in (0x0000, 0xFF00):
            return ExcCodes.ILLEGAL_VALUE
        return _extent(Table.COILS if fc == 5 else Table.HOLDING_REGISTERS, address, 1)
    if fc in (15, 16):
        if n < 6:
            return ExcCodes.ILLEGAL_VALUE
        address, count, byte_count = struct.unpack_from(">HHB", pdu, 1)
        limit, expected = (0x7B0, (count + 7) // 8) if fc == 15 else (0x7B, 2 * count)
        if not 1 <= count <= limit or byte_count != expected or n != 6 + byte_count:
            return ExcCodes.ILLEGAL_VALUE
        return _extent(Table.COILS if fc == 15 else Table.HOLDING_REGISTERS, address, count)
    if fc == 23:
        if n < 10:
            return ExcCodes.ILLEGAL_VALUE
        read_address, read_count, write_address, write_count, byte_count = struct.unpack_from(">HHHHB", pdu, 1)
        if (not 1 <= read_count <= 0x7D or not 1 <= write_count <= 0x79 or byte_count != 2 * write_count
                or n != 10 + byte_count):
            return ExcCodes.ILLEGAL_VALUE
        return (_extent(Table.HOLDING_REGISTERS, write_address, write_count)
                or _extent(Table.HOLDING_REGISTERS, read_address, read_count))
    if fc == 43:
        if n < 2:
            return ExcCodes.ILLEGAL_VALUE
        if pdu[1] != MEI_READ_DEVICE_ID:
            return ExcCodes.ILLEGAL_FUNCTION
        if n != 4 or not 1 <= pdu[2] <= 4:
            return ExcCodes.ILLEGAL_VALUE
        return 0
    return ExcCodes.ILLEGAL_FUNCTION


def run_to_completion(coro):
    """The result of a coroutine that finishes without suspending.

    pymodbus' request handlers are coroutines, but on a SimDevice datastore (with our action, which never
    waits) they never suspend. Running them to completion inside `data_received` answers each request in
    the same callback that received it: no task per request, answers in order, and no other code (such as
    `publish`) can run between the checks of a request and its answer.
    """
    try:
        coro.send(None)
    except StopIteration as done:
        return done.value
    coro.close()
    raise RuntimeError("the datastore suspended a request; expected it to complete at once")


def write_target(pdu: bytes) -> tuple[Table, int]:
    """The table and first address a write request PDU aims at."""
    if pdu[0] == 23:
        return Table.HOLDING_REGISTERS, struct.unpack_from(">H", pdu, 5)[0] if len(pdu) >= 7 else -1
    table = Table.COILS if pdu[0] in (5, 15) else Table.HOLDING_REGISTERS
    return table, struct.unpack_from(">H", pdu, 1)[0] if len(pdu) >= 3 else -1


_NOT_ALLOWED = "peer not in modbus.write_allow"
_REFUSAL = {
    ExcCodes.GATEWAY_NO_RESPONSE: "unknown unit id",
    ExcCodes.ILLEGAL_ADDRESS: "read-only or undefined address",
    ExcCodes.ILLEGAL_VALUE: "value out of range or malformed request",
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


def _simdata_tables(profile: Profile) -> tuple[list[SimData], list[SimData], list[SimData], list[SimData]]:
    """The four SimDevice tables, sized and protected as the register map says, all zero (= STOP)."""
    coils = [SimData(0, count=1, values=[False] * 16, datatype=DataType.BITS)]
    inputs = [SimData(0, count=1, values=[False] * rmap.table_size(Table.DISCRETE_INPUTS), datatype=DataType.BITS)]
    holding_values = rmap.holding_values(profile)
    holding = [SimData(p.address, count=1, values=holding_values[p.address:p.address + p.size],
                       datatype=DataType.REGISTERS, readonly=not p.writable) for p in rmap.HOLDING_REGISTERS]
    status = [SimData(0, count=1, values=[0] * rmap.table_size(Table.INPUT_REGISTERS),
                      datatype=DataType.REGISTERS, readonly=True)]
    return coils, inputs, holding, status


def _identity(profile: Profile) -> ModbusDeviceIdentification:
    return ModbusDeviceIdentification(info_name={
        "VendorName": VENDOR_NAME,
        "ProductCode": PRODUCT_CODE,
        "MajorMinorRevision": __version__,
        "ProductName": PRODUCT_NAME,
        "ModelName": MODEL_NAME,
        "UserApplicationName": profile.name,
    })


def identity_objects(profile: Profile) -> dict[int, bytes]:
    """The FC 43/14 objects served, by object id (VendorUrl, id 3, is not served)."""
    texts = {0: VENDOR_NAME, 1: PRODUCT_CODE, 2: __version__, 4: PRODUCT_NAME, 5: MODEL_NAME, 6: profile.name}
    return {oid: text.encode("utf-8")[:120] for oid, text in texts.items()}


class _Connection(ServerRequestHandler):
    """One client connection: frames MBAP, checks each request, runs it on the datastore, answers in order."""

    def __init__(self, owner: ModbusTcpServer, publisher: ModbusPublisher, tls: bool) -> None:
        super().__init__(owner, None, None, None)
        self.publisher = publisher
        self.tls = tls
        self.peer = "?"
        self.write_allowed = False
        self.accepted = False
        self.finished = False
        self._buffer = bytearray()
        self._idle: asyncio.TimerHandle | None = None
        self._last_rx = 0.0
        self.opened = 0.0
        self.last_request: float | None = None  # loop time of the last read that held a request
        self._intervals: list[float] = []  # the last POLL_HISTORY intervals between requests

    # -- pymodbus / asyncio callbacks --
    def callback_connected(self) -> None:
        super().callback_connected()
        peername = self.transport.get_extra_info("peername") or ("?", 0)
        self.peer = f"{peername[0]}:{peername[1]}"
        self.write_allowed = self.publisher.write_allowed(str(peername[0]))
        self._last_rx = self.opened = self.loop.time()
        self.publisher._accept(self)

    def callback_disconnected(self, exc: Exception | None) -> None:
        super().callback_disconnected(exc)
        self.finish("server stopped" if self.publisher._stopping else "peer closed the connection")

    def data_received(self, data: bytes) -> None:
        # Replaces pymodbus' framing (one ADU per read, receive buffer cleared on every send; see
        # docs/modbus.md): every complete ADU is answered at once, in order, with one write per read.
        if self.finished:
            return
        self._last_rx = self.loop.time()
        buf = self._buffer
        buf += data
        answers = []
        while len(buf) >= 7:
            _tid, protocol, length = struct.unpack_from(">HHH", buf)
            if protocol != 0 or not 2 <= length <= MAX_ADU_LENGTH:
                self.drop(f"not Modbus TCP (protocol id {protocol}, length {length})")
                return
            if len(buf) < 6 + length:
                break
            if len(answers) >= MAX_PENDING_REQUESTS:
                self.drop(f"more than {MAX_PENDING_REQUESTS} requests without waiting for the answers")
                return
            answers.append(self._answer(bytes(buf[:6 + length])))
            del buf[:6 + length]
        if answers:
            self._note_request(self._last_rx)
        if answers and self.transport and not self.finished:
            self.transport.write(b"".join(answers))  # type: ignore[attr-defined]
            if self.transport.get_write_buffer_size() > MAX_UNSENT_BYTES:  # type: ignore[attr-defined]
                self.drop("does not read its answers")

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

    # -- request handling --
    def _answer(self, adu: bytes) -> bytes:
        tid, unit, pdu = struct.unpack_from(">H", adu)[0], adu[6], adu[7:]
        publisher = self.publisher
        publisher._stats["requests"] += 1
        fc = pdu[0]
        if unit != publisher.unit_id and unit not in ANY_UNIT_IDS:
            code = ExcCodes.GATEWAY_NO_RESPONSE
        elif fc in WRITE_FUNCTIONS and not self.write_allowed:
            code = ExcCodes.ILLEGAL_FUNCTION
        else:
            code = check_request(pdu)
        if not code and fc == 43:
            response = publisher._device_identification(pdu)
            code = response.exception_code if isinstance(response, ExceptionResponse) else 0
        elif not code:
            response = self._execute(unit, pdu)
            code = response.exception_code if isinstance(response, ExceptionResponse) else 0
        if code:
            response = ExceptionResponse(fc & 0x7F, code)
            publisher._stats["exceptions"] += 1
            if fc in WRITE_FUNCTIONS:
                reason = _REFUSAL.get(code, f"exception {code}") if self.write_allowed else _NOT_ALLOWED
                publisher._refused(self, pdu, reason)
        response.transaction_id = tid
        response.dev_id = unit
        return self.framer.buildFrame(response)

    def _execute(self, unit: int, pdu: bytes):
        request_class = self.server.decoder.lookupPduClass(bytes([unit]) + pdu)
        token = _peer.set(self.peer)
        try:
            request = request_class()  # type: ignore[misc]
            request.decode(pdu[1:])
            request.dev_id = self.publisher.unit_id
            return run_to_completion(request.datastore_update(self.server.context, self.publisher.unit_id))
        except Exception:  # a bug, not a bad request (check_request has vetted it): answer 04, keep serving
            log.exception("modbus: request %s from %s failed", pdu[:16].hex(), self.peer)
            return ExceptionResponse(pdu[0], ExcCodes.DEVICE_FAILURE)
        finally:
            _peer.reset(token)

    # -- timers and closing --
    def arm_idle_timer(self) -> None:
        timeout = self.publisher.config.idle_timeout_s
        remaining = self._last_rx + timeout - self.loop.time()
        if remaining <= 0:
            self.finish(f"idle for {timeout:g} s (modbus.idle_timeout_s)")
            self.publisher._stats["idle_timeouts"] += 1
            return
        self._idle = self.loop.call_later(remaining, self.arm_idle_timer)

    def drop(self, reason: str) -> None:
        """Close at once (unsent data is discarded) because the client misbehaves."""
        if self.finished:
            return
        self.publisher._dropped(self, reason)
        if self.transport:
            self.transport.abort()  # type: ignore[attr-defined]
        self.finish(reason, dropped=True)

    def finish(self, reason: str, dropped: bool = False) -> None:
        if self.finished:
            return
        self.finished = True
        if self._idle:
            self._idle.cancel()
        self.publisher._closed(self, reason, dropped)
        if self.transport:  # after connection_lost pymodbus has already closed and unlisted it
            self.close()


class _GatewayServerMixin:
    """Makes a pymodbus server create `_Connection`s that report to the publisher."""

    publisher: ModbusPublisher
    tls = False

    def callback_new_connection(self) -> _Connection:
        return _Connection(self, self.publisher, self.tls)  # type: ignore[arg-type]


class _TcpServer(_GatewayServerMixin, ModbusTcpServer):
    """pymodbus TCP server with gateway connections."""

    def __init__(self, publisher: ModbusPublisher, device: SimDevice, **kwargs) -> None:
        self.publisher = publisher
        super().__init__(device, **kwargs)


class _TlsServer(_GatewayServerMixin, ModbusTlsServer):
    """pymodbus TLS server (Modbus/TCP Security) with gateway connections."""

    tls = True

    def __init__(self, publisher: ModbusPublisher, device: SimDevice, **kwargs) -> None:
        self.publisher = publisher
        super().__init__(device, **kwargs)


class ModbusPublisher:
    """Serves the status telegram to PLCs over Modbus TCP (and TLS) and turns their writes into commands."""

    name = "modbus"

    def __init__(self, profile: Profile, inbox: CommandInbox, events: EventLog | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.profile = profile
        self.config = profile.modbus
        self.inbox = inbox
        self.events = events
        self.clock = clock
        self.unit_id = self.config.unit_id
        self._allow = [ipaddress.ip_network(cidr, strict=False) for cidr in self.config.write_allow]
        self._device = SimDevice(id=self.unit_id, simdata=_simdata_tables(profile), identity=_identity(profile),
                                 action=self._on_access)
        self._servers: list[ModbusTcpServer] = []
        self._connections: set[_Connection] = set()
        self._status: list[int] | None = None  # the datastore's input registers, once started
        self._inputs: list[int] | None = None  # ... and discrete inputs (two words)
        self._holding: list[int] | None = None  # ... and holding registers (read-back of the configuration)
        self._latest = [0] * REGISTER_COUNT
        self._stopping = False
        self._warned: dict[tuple[str, str], tuple[float, int]] = {}
        # (kind, host, reason) -> [window end, count since the event, fields of the last occurrence]
        self._aggregates: dict[tuple[str, str, str], list] = {}
        self._next_sweep = float("inf")
        self._extra = [0] * (rmap.table_size(Table.INPUT_REGISTERS) - REGISTER_COUNT)  # input registers 28-63
        self._active_set = 0  # the zone set the holding registers read back (Telegram.active_zone_set)
        self._objects = identity_objects(profile)
        self._stats = {key: 0 for key in (
            "requests", "exceptions", "connections", "refused_writes", "disconnects", "dropped",
            "rejected", "idle_timeouts", "telegrams", "resets", "ffc_requests", "zone_set_writes",
            "lifesign_writes", "teach_requests", "evicted")}

    # -- the interface the runtime calls --
    async def start(self) -> None:
        """Listen on modbus.host:port (and modbus.tls.port when TLS is enabled)."""
        if not self.config.enabled:
            log.info("modbus: disabled (modbus.enabled = false)")
            return
        self._stopping = False
        ctx = server_ssl_context(self.config.tls) if self.config.tls.enabled else None  # fail before binding
        tcp = _TcpServer(self, self._device, identity=_identity(self.profile),
                         address=(self.config.host, self.config.port))
        await self._listen(tcp, self.config.port, "modbus.port")
        runtime = tcp.context.devices[self.unit_id]  # type: ignore[union-attr]
        self._status = runtime.block["i"][2]
        self._inputs = runtime.block["d"][2]
        self._holding = runtime.block["h"][2]
        self.publish_registers(self._latest)
        if ctx is not None:
            tls = _TlsServer(self, self._device, identity=_identity(self.profile), sslctx=ctx,
                             address=(self.config.host, self.config.tls.port))
            tls.context = tcp.context  # one datastore for both listeners
            await self._listen(tls, self.config.tls.port, "modbus.tls.port")
        log.info("modbus: listening on %s:%d%s (unit id %d)", self.config.host, self.port,
                 f", TLS on {self.tls_port}" if self.config.tls.enabled else "", self.unit_id)

    async def _listen(self, server: ModbusTcpServer, port: int, key: str) -> None:
        try:
            await server.serve_forever(background=True)
        except RuntimeError:
            await self.stop()
            raise OSError(f"{key}: cannot listen on {self.config.host}:{port} "
                          "(address in use or not available)") from None
        self._servers.append(server)

    def publish(self, telegram: Telegram) -> None:
        """Make `telegram` the status block (input registers 0-63, discrete inputs) in one step."""
        self._extra = rmap.extra_input_registers(telegram)
        self.publish_registers(telegram.registers())
        self._stats["telegrams"] += 1
        if telegram.active_zone_set != self._active_set:
            self._active_set = telegram.active_zone_set
            self._refresh_readback()
        if self.clock() >= self._next_sweep:
            self._sweep_aggregates(self.clock())

    def publish_registers(self, registers: list[int]) -> None:
        """The 28 status registers as they stand (e.g. a block from `Telegram.registers()`); registers 28-63
        keep what the last `publish` put there."""
        self._latest = registers
        if self._status is not None and self._inputs is not None:
            # One slice assignment each: a request's read (one slice) sees all of a telegram or none of it.
            self._status[0:len(registers) + len(self._extra)] = registers + self._extra
            self._inputs[0:2] = rmap.discrete_input_words(registers)

    def _refresh_readback(self) -> None:
        """Holding register 1 and the zone-set read-back (2-6) show the ACTIVE zone set."""
        if self._holding is not None:
            readback = rmap.holding_values(self.profile, self._active_set)
            self._holding[1:len(readback)] = readback[1:]

    def apply_profile(self, profile: Profile) -> None:
        """A changed profile (zone editor, CANopen threshold write): refresh the configuration read-back.

        Holding register 0 (life-sign) keeps what the PLC wrote; the rest follow `profile` and the active set.
        """
        self.profile = profile
        self._objects = identity_objects(profile)
        self._refresh_readback()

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
        self._stopping = True
        servers, self._servers = self._servers, []
        for server in servers:
            await server.shutdown()
        for conn in list(self._connections):
            conn.finish("server stopped")
        self._status = self._inputs = None

    def stats(self) -> dict:
        """Counters for /metrics: requests, exceptions, clients, refused writes, disconnects, ..."""
        return {**self._stats, "clients": len(self._connections)}

    def _device_identification(self, pdu: bytes):
        """FC 43/14 as the Modbus application protocol (6.21) says: a stream (read codes 1-3) starting at
        an object id that is not a known object of that category restarts at object 0; read code 4 asks for
        one object, and one that is not served is exception 02."""
        read_code, object_id = pdu[2], pdu[3]
        objects = self._objects
        if read_code == 4:
            if object_id not in objects:
                return ExceptionResponse(pdu[0], ExcCodes.ILLEGAL_ADDRESS)
            chosen = {object_id: objects[object_id]}
        else:
            category = BASIC_IDS if read_code == 1 else REGULAR_IDS if read_code == 2 else range(0x100)
            ids = [i for i in objects if i in category]
            start = object_id if object_id in ids else 0
            chosen = {i: objects[i] for i in ids if i >= start}
        response = ReadDeviceInformationResponse(read_code=read_code, information=chosen, dev_id=self.unit_id)
        response.conformity = CONFORMITY_LEVEL
        return response

    @property
    def port(self) -> int:
        """The bound TCP port (0 before start or when disabled)."""
        return self._bound_port(0)

    @property
    def tls_port(self) -> int:
        """The bound TLS port (0 when TLS is off)."""
        return self._bound_port(1)

    def _bound_port(self, index: int) -> int:
        if len(self._servers) <= index or not self._servers[index].transport:
            return 0
        return self._servers[index].transport.sockets[0].getsockname()[1]  # type: ignore[attr-defined]

    def write_allowed(self, host: str) -> bool:
        """True when a client at `host` may write (modbus.write_allow)."""
        try:
            ip = ipaddress.ip_address(host.split("%")[0])
        except ValueError:
            return False
        if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped:
            ip = ip.ipv4_mapped
        return any(ip in net for net in self._allow)

    # -- datastore hook: writes become commands --
    async def _on_access(self, function_code: int, start_address: int, address: int, count: int,
                         registers: list[int], values: list[int] | list[bool] | None) -> ExcCodes | None:
        if values is None:
            return None
        if function_code in (5, 15):
            return self._write_coils(address, [bool(v) for v in values], registers[0])
        return self._write_holding(address - start_address, values, registers)  # type: ignore[arg-type]

    def _write_coils(self, address: int, bits: list[bool], current: int) -> ExcCodes | None:
        source = f"modbus {_peer.get()}"
        for i, bit in enumerate(bits):
            coil = address + i
            if bit and not (current >> coil) & 1:  # rising edge
                if coil == 0:
                    self.inbox.request_reset(source)
                    self._stats["resets"] += 1
                    log.info("modbus: reset requested by %s", source)
                elif coil == 1:
                    self.inbox.request_ffc(source)
                    self._stats["ffc_requests"] += 1
                    log.info("modbus: FFC requested by %s", source)
                elif coil in (2, 3):
                    action = "start" if coil == 2 else "cancel"
                    self.inbox.request_teach(action, source)
                    self._stats["teach_requests"] += 1
                    log.info("modbus: teach-in %s requested by %s", action, source)
        return None

    def _write_holding(self, offset: int, values: list[int], registers: list[int]) -> ExcCodes | None:
        """Check and act on a holding-register write; `values` is the datastore's list of what it will store
        (pymodbus' action may change it: the zone-set register stores the active set, not the request)."""
        for i, value in enumerate(values):
            point = rmap.point_at(Table.HOLDING_REGISTERS, offset + i)
            if point is None or not point.writable:
                return ExcCodes.ILLEGAL_ADDRESS
            low, high = rmap.value_range(point, self.profile)
            if not low <= value <= high:
                if point.name == "zone_set":
                    # the answer is exception 03, and the safety logic hears of it too: CONFIG_ERROR (STOP)
                    self.inbox.select_zone_set(value, f"modbus {_peer.get()}")
                    self._stats["zone_set_writes"] += 1
                return ExcCodes.ILLEGAL_VALUE
        source = f"modbus {_peer.get()}"
        for i, value in enumerate(values):
            name = rmap.point_at(Table.HOLDING_REGISTERS, offset + i).name  # type: ignore[union-attr]
            if name == "plc_lifesign":
                self.inbox.set_lifesign(value, self.clock())
                self._stats["lifesign_writes"] += 1
            elif name == "zone_set":
                self.inbox.select_zone_set(value, source)
                self._stats["zone_set_writes"] += 1
                # register 1 reads back the ACTIVE set (also in the read part of this FC 23): the switch
                # shows when the safety logic has made it (input register 30), not when it was asked for
                values[i] = self._active_set
        return None

    # -- connection bookkeeping (called by _Connection) --
    def _accept(self, conn: _Connection) -> None:
        if not self._make_room(conn):
            self._stats["rejected"] += 1
            reason = f"too many clients (modbus.max_clients = {self.config.max_clients})"
            host = conn.peer.rpartition(":")[0]
            self._warn_limited((host, "rejected"), "modbus: refused %s: %s", conn.peer, reason)
            self._aggregate("client_dropped", host, reason, peer=conn.peer)
            conn.finished = True
            conn.close()
            return
        conn.accepted = True
        self._connections.add(conn)
        self._stats["connections"] += 1
        log.info("modbus: client %s connected%s", conn.peer, " (TLS)" if conn.tls else "")
        self._emit("client_connected", peer=conn.peer, tls=conn.tls, write_allowed=conn.write_allowed)
        conn.arm_idle_timer()

    def _make_room(self, conn: _Connection) -> bool:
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
        now = conn.loop.time()
        host = conn.peer.rpartition(":")[0]
        idle = [c for c in self._connections if c.idle_for(now) >= IDLE_EVICT_S]
        candidates = [c for c in idle if c.peer.rpartition(":")[0] == host]
        if not candidates and conn.write_allowed:
            candidates = [c for c in idle if not c.write_allowed]
        if not candidates:
            return False
        victim = max(candidates, key=lambda c: c.idle_for(now))
        self._stats["evicted"] += 1
        log.info("modbus: closing idle client %s (idle %.1f s) to make room for %s", victim.peer,
                 victim.idle_for(now), conn.peer)
        victim.finish(f"idle {victim.idle_for(now):.1f} s, evicted for a new connection from {conn.peer} "
                      f"(modbus.max_clients = {self.config.max_clients})")
        return True

    def _closed(self, conn: _Connection, reason: str, dropped: bool) -> None:
        if not conn.accepted:
            return
        self._connections.discard(conn)
        self._stats["disconnects"] += 1
        if not dropped:
            log.info("modbus: client %s disconnected: %s", conn.peer, reason)
            self._emit("client_disconnected", peer=conn.peer, reason=reason)

    def _dropped(self, conn: _Connection, reason: str) -> None:
        self._stats["dropped"] += 1
        host = conn.peer.rpartition(":")[0]
        self._warn_limited((host, "dropped"), "modbus: dropped client %s: %s", conn.peer, reason)
        self._aggregate("client_dropped", host, reason, peer=conn.peer)

    def _refused(self, conn: _Connection, pdu: bytes, reason: str) -> None:
        self._stats["refused_writes"] += 1
        table, address = write_target(pdu)
        host = conn.peer.rpartition(":")[0]
        self._warn_limited((host, reason), "modbus: refused write to %s %d from %s: %s",
                           table.value, address, conn.peer, reason)
        self._aggregate("write_refused", host, reason, peer=conn.peer, table=table.value, address=address)

    def _aggregate(self, kind: str, host: str, reason: str, **fields) -> None:
        """One event per (kind, host, reason) and REFUSAL_INTERVAL_S: the first occurrence at once (count 1),
        the ones after it in the interval as one event with their `count` when the interval ends (a flood
        from one peer costs one event per interval, not one per request)."""
        now = self.clock()
        key = (kind, host, reason)
        window = self._aggregates.get(key)
        while window is not None and now >= window[0]:  # (a reopened window may have ended too)
            self._close_window(key, window)
            window = self._aggregates.get(key)
        if window is None:
            if len(self._aggregates) >= MAX_AGGREGATES:
                oldest = next(iter(self._aggregates))
                self._close_window(oldest, self._aggregates[oldest], reopen=False)
            self._emit(kind, reason=reason, count=1, **fields)
            self._aggregates[key] = [now + REFUSAL_INTERVAL_S, 0, fields]
        else:
            window[1] += 1
            window[2] = fields
        self._next_sweep = min(self._next_sweep, self._aggregates[key][0])

    def _close_window(self, key: tuple[str, str, str], window: list, reopen: bool = True) -> None:
        kind, _host, reason = key
        end, count, fields = window
        del self._aggregates[key]
        if count:
            self._emit(kind, reason=reason, count=count, interval_s=REFUSAL_INTERVAL_S, summary=True, **fields)
            if reopen:  # still going on: the next ones are counted into the next interval's event
                self._aggregates[key] = [end + REFUSAL_INTERVAL_S, 0, fields]

    def _sweep_aggregates(self, now: float) -> None:
        for key, window in list(self._aggregates.items()):
            if now >= window[0]:
                self._close_window(key, window, reopen=now != float("inf"))
        self._next_sweep = min((w[0] for w in self._aggregates.values()), default=float("inf"))

    def _warn_limited(self, key: tuple[str, str], message: str, *args) -> None:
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

    def _emit(self, kind: str, **fields) -> None:
        if self.events is not None:
            self.events.emit(kind, protocol="modbus", **fields)
