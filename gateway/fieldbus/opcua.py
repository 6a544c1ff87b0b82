"""OPC UA server (asyncua) for line controllers, MES and SCADA: information and convenience commands only,
never the protective path (docs/plant.md, docs/safety.md).

The server runs in a child process (`python -m gateway.fieldbus.opcua serve FD`, its own interpreter and
GIL, at a lower CPU priority: nice +10), so encryption, session handling and slow clients never take CPU
time from the frame loop (a thread did: its GIL hand-overs cost the frame loop milliseconds,
benchmarks/bench_plant.py). `publish()` only writes the telegram into its cell's slot of a shared memory
block (`TelegramSlots`: a memcpy, no system call, nobody woken); the server process looks at the slots
every POLL_S and takes the newest telegram of each cell (a newer one overwrites an older one it never
saw). No thread of ours wakes up in the gateway process for a telegram, and no extra turn of the frame
loop either: every wake-up there costs the frame loop CPU time and every thread that wants the GIL can
make it wait for the OS to schedule that thread. The child writes only the values that changed, so a
subscription sees every telegram's change within its publishing interval (+ POLL_S). Method calls (Reset, SelectZoneSet, RequestFfc, StartTeachIn, CancelTeachIn) come back over the
socket: the precondition check and the command run on the frame loop, in one step, through
`GatewayCommands` (`reset_refusal()` / `teach_refusal()`: the same words as Modbus and the web API) and
answer Status + Reason. The child ends when the gateway sends `stop` or goes away (EOF).

Security: policy None only on a loopback host (profile check); Basic256Sha256 and Aes256Sha256RsaPss with
SignAndEncrypt using a self-signed application certificate made on first start under opcua.cert_dir
(default <data_dir>/opcua); client certificates must be in <cert_dir>/trusted (an unknown one is copied to
<cert_dir>/rejected for the integrator to move); anonymous sessions may read and subscribe but never call
methods; users from opcua.users (scrypt/PBKDF2 hashes) may call them.

`python -m gateway.fieldbus.opcua hash-password` makes a hash; `... nodeset FILE` writes the NodeSet2 XML.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import getpass
import hashlib
import hmac
import json
import logging
import mmap
import os
import secrets
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import zlib
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from asyncua import Server, ua
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from asyncua.crypto.permission_rules import PermissionRuleset, User, UserRole
from asyncua.crypto.truststore import TrustStore
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from asyncua.server.user_managers import UserManager
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding
from cryptography.x509.oid import ExtendedKeyUsageOID

from gateway.events import EventLog
from gateway.fieldbus import opcua_model as model
from gateway.fieldbus import plant
from gateway.profile import OpcuaConfig, Profile, is_loopback
from gateway.publisher import PublisherContext
from gateway.telegram import MAX_ZONES, SafetyState, Telegram
from gateway.view import GatewayCommands, GatewayView, PublisherStats

log = logging.getLogger(__name__)

POLICIES = {
    "None": ua.SecurityPolicyType.NoSecurity,
    "Basic256Sha256": ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
    "Aes256Sha256RsaPss": ua.SecurityPolicyType.Aes256Sha256RsaPss_SignAndEncrypt,
}
LINGER_S = 0.25  # the final STOP reaches a subscription with a publishing interval up to this
START_TIMEOUT_S = 60.0  # first start makes an RSA key (a second or two on a small CPU)
MAX_BUFFERED = 4 * 1024 * 1024  # bytes the server process has not read yet; beyond, messages are dropped
SERVER_NICE = 10  # the server process yields the CPU to the frame loop (and to the Modbus/CANopen servers)
# The server process looks at the telegram slots this often (in its own process, at nice +10: about 250
# wake-ups a second there, none in the gateway process), and takes a telegram only HOLD_S after it was
# published: the moments right after a telegram belong to the PLC reading it over Modbus/CANopen, and the
# server's work for it (about 1 ms of CPU) would compete with that on a small CPU. Well within a frame
# (115 ms at 8.7 Hz, 10 ms at 100 Hz), so a subscription still gets every change within one frame.
POLL_S = 0.004
HOLD_S = 0.003
SLOT_SIZE = 4096  # bytes per cell in the shared block (a telegram is 254 bytes + its reason)
SLOT_HEADER = struct.Struct("<III")  # sequence (odd while written), payload length, CRC-32 of the payload
MAX_REASON = 200  # characters of a telegram's reason that reach OPC UA (the slot is bounded)
HEALTH_INTERVAL_S = 1.0  # the cameras' stream health reaches the server process this often (frame loop timer)
LINE_LIMIT = 4 * 1024 * 1024  # one message on the pipe (a profile is the largest)
SCRYPT_N, SCRYPT_R, SCRYPT_P = 2**14, 8, 1


# --- passwords ------------------------------------------------------------------------------------------

def hash_password(password: str) -> str:
    """A scrypt hash for opcua.users[].password_hash."""
    salt = secrets.token_bytes(16)
    key = hashlib.scrypt(password.encode(), salt=salt, n=SCRYPT_N, r=SCRYPT_R, p=SCRYPT_P, dklen=32)
    return f"scrypt${SCRYPT_N}${SCRYPT_R}${SCRYPT_P}${salt.hex()}${key.hex()}"


def verify_password(password: str, stored: str) -> bool:
    try:
        parts = stored.split("$")
        if parts[0] == "scrypt":
            n, r, p, salt, key = int(parts[1]), int(parts[2]), int(parts[3]), parts[4], parts[5]
            got = hashlib.scrypt(password.encode(), salt=bytes.fromhex(salt), n=n, r=r, p=p,
                                 dklen=len(key) // 2, maxmem=256 * 1024 * 1024)
        elif parts[0] == "pbkdf2_sha256":
            iterations, salt, key = int(parts[1]), parts[2], parts[3]
            got = hashlib.pbkdf2_hmac("sha256", password.encode(), bytes.fromhex(salt), iterations, len(key) // 2)
        else:
            return False
        return hmac.compare_digest(got.hex(), key)
    except (ValueError, IndexError, MemoryError):
        return False


class _Users(UserManager):
    """Anonymous (read-only) when opcua.anonymous; users from opcua.users by hashed password."""

    def __init__(self, config: OpcuaConfig) -> None:
        self.config = config
        self.failures = 0

    def get_user(self, iserver, username=None, password=None, certificate=None) -> User | None:
        if username is None:
            return User(role=UserRole.Anonymous) if self.config.anonymous else None
        if isinstance(password, bytes):
            password = password.decode("utf-8", "replace")
        for u in self.config.users:
            if hmac.compare_digest(u.name, str(username)) and verify_password(str(password or ""), u.password_hash):
                return User(role=UserRole.User, name=u.name)
        self.failures += 1
        log.warning("opcua: user %r refused (wrong name or password)", username)
        return None


def node_id(identifier: int | str, namespace: int = 0) -> ua.NodeId:
    """A numeric or string node id (asyncua types the fields with its own int/str subclasses)."""
    ident = ua.String(identifier) if isinstance(identifier, str) else ua.Int32(identifier)
    return ua.NodeId(ident, ua.Int16(namespace))


_CALL_OR_WRITE = {node_id(ua.ObjectIds.CallRequest_Encoding_DefaultBinary),
                  node_id(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary)}
_ADMIN = {node_id(i) for i in (ua.ObjectIds.AddNodesRequest_Encoding_DefaultBinary,
                                 ua.ObjectIds.DeleteNodesRequest_Encoding_DefaultBinary,
                                 ua.ObjectIds.AddReferencesRequest_Encoding_DefaultBinary,
                                 ua.ObjectIds.DeleteReferencesRequest_Encoding_DefaultBinary,
                                 ua.ObjectIds.RegisterServerRequest_Encoding_DefaultBinary,
                                 ua.ObjectIds.RegisterServer2Request_Encoding_DefaultBinary)}


class _Rules(PermissionRuleset):
    """Anonymous: browse, read, subscribe. Users: also call methods. Nobody changes the address space."""

    def check_validity(self, user, action_type, body) -> bool:
        if action_type in _ADMIN:
            return False
        if action_type in _CALL_OR_WRITE:
            return user is not None and user.role in (UserRole.User, UserRole.Admin)
        return True


# --- certificates -----------------------------------------------------------------------------------------

def cert_dir(profile: Profile) -> Path:
    return Path(profile.opcua.cert_dir) if profile.opcua.cert_dir else Path(profile.data_dir) / "opcua"


def policies(config: OpcuaConfig) -> list[str]:
    """The policies offered: opcua.security, or None on loopback only plus both SignAndEncrypt policies."""
    if config.security is not None:
        return list(dict.fromkeys(config.security))
    names = ["Basic256Sha256", "Aes256Sha256RsaPss"]
    return (["None"] + names) if is_loopback(config.host) else names


def application_uri(ident: plant.Identity) -> str:
    return f"urn:thermal-gateway:{ident.serial}"


class _Validator:
    """Client certificates: time range and URI checked, and the certificate in <cert_dir>/trusted (reloaded
    on every unknown certificate, so moving one from rejected/ to trusted/ needs no restart)."""

    def __init__(self, directory: Path) -> None:
        self.trusted = directory / "trusted"
        self.rejected = directory / "rejected"
        self.store = TrustStore([self.trusted], [])
        self.validator = CertificateValidator(CertificateValidatorOptions.TIME_RANGE
                                              | CertificateValidatorOptions.TRUSTED
                                              | CertificateValidatorOptions.PEER_CLIENT, self.store)
        self.refused = 0

    async def load(self) -> bool:
        """(Re)load <cert_dir>/trusted; False when it holds no certificate (then every client is refused)."""
        try:
            await self.store.load()
            return True
        except (ValueError, OSError):  # asyncua's store refuses an empty list
            return False

    async def __call__(self, cert: x509.Certificate, app_description: ua.ApplicationDescription) -> None:
        for attempt in range(2):
            if attempt == 1 and not await self.load():  # an integrator may have trusted it since
                break
            try:
                await self.validator.validate(cert, app_description)
                return
            except Exception:  # noqa: BLE001 - untrusted, expired, or no store yet
                continue
        self.refused += 1
        der = cert.public_bytes(Encoding.DER)
        name = f"{hashlib.sha1(der).hexdigest()}.der"  # noqa: S324 - a file name, like the OPC UA thumbprint
        try:
            self.rejected.mkdir(parents=True, exist_ok=True)
            (self.rejected / name).write_bytes(der)
        except OSError:
            pass
        log.warning("opcua: client certificate %s refused (not in %s; copied to %s)", name, self.trusted,
                    self.rejected)
        raise ua.uaerrors.BadCertificateUntrusted


# --- building the address space ---------------------------------------------------------------------------

async def build(server: Server, profile: Profile, idx: int) -> tuple[dict[str, ua.NodeId], dict, ua.NodeId]:
    """Create the model's nodes; returns node ids of variables, method nodes, and the root object."""
    nodes: dict[str, ua.NodeId] = {}
    methods: dict[str, object] = {}

    async def add(parent, obj: model.ObjDef, prefix: str):
        path = f"{prefix}.{obj.name}" if prefix else obj.name
        nid = node_id(path, idx)
        if obj.folder:
            node = await parent.add_folder(nid, ua.QualifiedName(obj.name, idx))
        else:
            node = await parent.add_object(nid, ua.QualifiedName(obj.name, idx))
        await node.write_attribute(ua.AttributeIds.Description,
                                   ua.DataValue(ua.Variant(ua.LocalizedText(obj.description))))
        for v in obj.variables:
            vpath = f"{path}.{v.name}"
            vt = ua.VariantType[v.vtype]
            initial = [] if v.array else _initial(vt)
            var = await node.add_variable(node_id(vpath, idx), ua.QualifiedName(v.name, idx),
                                          ua.Variant(initial, vt), varianttype=vt)
            if v.array:
                await var.write_value_rank(1)
                await var.write_array_dimensions([0])
            await var.write_attribute(ua.AttributeIds.Description,
                                      ua.DataValue(ua.Variant(ua.LocalizedText(v.description))))
            nodes[vpath] = var.nodeid
        for m in obj.methods:
            mpath = f"{path}.{m.name}"
            methods[mpath] = (node, m)
        for child in obj.children:
            await add(node, child, path)
        return node

    root = await add(server.nodes.objects, model.model(profile), "")
    return nodes, methods, root.nodeid


def _initial(vt: ua.VariantType):
    return {ua.VariantType.String: "", ua.VariantType.Boolean: False, ua.VariantType.Double: 0.0}.get(vt, 0)


def _argument(a: model.ArgDef) -> ua.Argument:
    arg = ua.Argument()
    arg.Name = a.name
    arg.DataType = ua.NodeId(getattr(ua.ObjectIds, a.vtype))
    arg.ValueRank = -1
    arg.ArrayDimensions = []
    arg.Description = ua.LocalizedText(a.description)
    return arg


async def make_server(profile: Profile, *, endpoint_host: str | None = None) -> Server:
    """An initialised asyncua server (not started) with our namespace registered."""
    cfg = profile.opcua
    server = Server(user_manager=_Users(cfg))
    await server.init()
    host = endpoint_host or cfg.host
    server.set_endpoint(f"opc.tcp://{host}:{cfg.port}/thermal-gateway/")
    ident = plant.identity(profile)
    server.set_server_name(f"{plant.MANUFACTURER} {ident.gateway_id}")
    await server.set_application_uri(application_uri(ident))
    server.product_uri = "urn:thermal-gateway"
    await server.set_build_info(product_uri="urn:thermal-gateway", manufacturer_name=plant.MANUFACTURER,
                                product_name=plant.MODEL, software_version=ident.software_revision,
                                build_number=ident.software_revision, build_date=_epoch())
    return server


def _epoch():
    from datetime import UTC, datetime
    return datetime(2026, 1, 1, tzinfo=UTC)  # fixed: the NodeSet2 export is reproducible


async def export_nodeset(path: str | Path, profile: Profile | None = None) -> None:
    """Write the NodeSet2 XML of our namespace, from the address space the server builds."""
    profile = profile or Profile()
    server = await make_server(profile)
    idx = await server.register_namespace(model.NAMESPACE_URI)
    _, methods, _ = await build(server, profile, idx)
    for mpath, (node, m) in methods.items():
        await node.add_method(node_id(mpath, idx), ua.QualifiedName(m.name, idx), _never,
                              [_argument(a) for a in m.inputs], [_argument(a) for a in model.RESULT_ARGS])
    await server.create_custom_event_type(idx, model.EVENT_TYPE, ua.ObjectIds.BaseEventType,
                                          [(n, ua.VariantType[t]) for n, t, _ in model.EVENT_FIELDS])
    await server.export_xml_by_ns(str(path), [model.NAMESPACE_URI])


async def _never(parent, *args):
    return ua.StatusCode(ua.StatusCodes.BadNotImplemented)


# --- the telegram slots -----------------------------------------------------------------------------------

class TelegramSlots:
    """One slot per cell in a shared memory block (a memfd the server process maps too): the gateway writes
    the newest telegram of a cell into its slot, the server process reads the slots when it looks.

    A slot is a seqlock: the sequence is odd while the writer copies, and the payload carries its CRC-32, so
    a reader that raced the writer (on any CPU, whatever its memory order) sees a torn payload as such and
    takes it at its next look. One writer (the frame loop), one reader (the server process)."""

    def __init__(self, cells: int, fd: int | None = None) -> None:
        self.cells = max(1, cells)
        self.size = self.cells * SLOT_SIZE
        self.fd = fd if fd is not None else os.memfd_create("thermal-gateway-opcua-slots", os.MFD_CLOEXEC)
        if fd is None:
            os.ftruncate(self.fd, self.size)
        self.map = mmap.mmap(self.fd, self.size)
        self._seq = [0] * self.cells
        self._seen = [0] * self.cells

    def write(self, cell: int, payload: bytes) -> bool:
        """Put `payload` into the slot of `cell` (False: no such slot or too long; nothing written)."""
        if not 0 <= cell < self.cells or len(payload) > SLOT_SIZE - SLOT_HEADER.size:
            return False
        off, m = cell * SLOT_SIZE, self.map
        seq = self._seq[cell] + 1
        header = (len(payload), zlib.crc32(payload))
        SLOT_HEADER.pack_into(m, off, seq, 0, 0)  # odd: being written
        m[off + SLOT_HEADER.size:off + SLOT_HEADER.size + len(payload)] = payload
        SLOT_HEADER.pack_into(m, off, seq, *header)  # length and CRC in place before the sequence turns even
        SLOT_HEADER.pack_into(m, off, seq + 1, *header)
        self._seq[cell] = seq + 1
        return True

    def read(self, cell: int) -> bytes | None:
        """The payload of `cell`'s slot when it is new since the last read and whole, else None."""
        off, m = cell * SLOT_SIZE, self.map
        seq, length, crc = SLOT_HEADER.unpack_from(m, off)
        if seq == self._seen[cell] or seq & 1 or length > SLOT_SIZE - SLOT_HEADER.size:
            return None
        payload = m[off + SLOT_HEADER.size:off + SLOT_HEADER.size + length]
        if SLOT_HEADER.unpack_from(m, off)[0] != seq or zlib.crc32(payload) != crc:
            return None  # the writer was at it: the next look takes it
        self._seen[cell] = seq
        return payload

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.map.close()
        with contextlib.suppress(OSError):
            os.close(self.fd)


# --- the publisher ----------------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class OpcuaStats(PublisherStats):
    """Counters of the OPC UA publisher (this process) and of its server process (reported once a second)."""

    telegrams: int = 0  # telegrams published to us
    telegrams_skipped: int = 0  # never seen by the server process: a newer one of its cell came first
    telegrams_read: int = 0  # server process: telegrams it took from the slots
    events: int = 0  # event-log entries forwarded
    method_calls: int = 0
    methods_refused: int = 0
    messages_dropped: int = 0  # the server process did not read for MAX_BUFFERED bytes
    value_writes: int = 0  # server process: variable values written (only what changed)
    events_sent: int = 0  # server process: OPC UA events triggered
    methods_bad_arguments: int = 0
    user_refusals: int = 0
    certificates_refused: int = 0


class OpcuaPublisher:
    """Serves the gateway's information model over OPC UA from a child process (its own interpreter and
    GIL: encryption, sessions and slow clients cannot take CPU time from the frame loop's thread)."""

    name = "opcua"

    def __init__(self, profile: Profile, commands: GatewayCommands | None = None,
                 events: EventLog | None = None, view: GatewayView | None = None) -> None:
        self.profile = profile
        self.config = profile.opcua
        self.commands = commands if commands is not None else GatewayCommands()
        self.events = events
        self.view = view  # camera_health() only, once a second (never the snapshot)
        self.layout = plant.layout(profile)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._loop_thread = 0
        self._proc: subprocess.Popen[bytes] | None = None
        self._writer: asyncio.StreamWriter | None = None  # to the server process, written on the loop only
        self._reader_writer: asyncio.StreamWriter | None = None
        self._reader_task: asyncio.Task[None] | None = None
        self._slots: TelegramSlots | None = None
        self._health_timer: asyncio.TimerHandle | None = None
        self._running = False
        self._child_stats: dict[str, int] = {}
        self._counts = dict.fromkeys(("telegrams", "events", "method_calls", "methods_refused",
                                      "messages_dropped"), 0)
        self.port = 0  # the port listened on, once started

    @classmethod
    def from_context(cls, context: PublisherContext) -> OpcuaPublisher:
        return cls(context.profile, context.commands, context.events, context.view)

    # -- the publisher interface --
    async def start(self) -> None:
        if not self.config.enabled:
            return
        self._loop = asyncio.get_running_loop()
        self._loop_thread = threading.get_ident()
        to_child, child_in = socket.socketpair()  # gateway -> server: written on the frame loop, non-blocking
        from_child, child_out = socket.socketpair()  # server -> gateway: read on the frame loop
        self._slots = TelegramSlots(len(self.layout.cells))
        fds = (child_in.fileno(), child_out.fileno(), self._slots.fd)
        try:
            self._proc = subprocess.Popen([sys.executable, "-m", "gateway.fieldbus.opcua", "serve", *map(str, fds)],
                                          pass_fds=fds, stdin=subprocess.DEVNULL, start_new_session=True)
            # (pass_fds makes the memfd inheritable in the child only; ours stays close-on-exec)
        finally:
            child_in.close()
            child_out.close()
        _, self._writer = await asyncio.open_unix_connection(sock=to_child)
        reader, self._reader_writer = await asyncio.open_unix_connection(sock=from_child, limit=LINE_LIMIT)
        self._send({"profile": _profile_data(self.profile)})
        try:
            line = await asyncio.wait_for(reader.readline(), START_TIMEOUT_S)
            first = json.loads(line) if line else {"error": "the OPC UA server process exited"}
        except (TimeoutError, ValueError):
            first = {"error": "the OPC UA server process did not start"}
        if "ready" not in first:
            await self.stop()
            raise OSError(str(first.get("error", "the OPC UA server did not start")))
        self.port = int(first["ready"])
        self._running = True
        self._reader_task = asyncio.create_task(self._read(reader))
        if self.events is not None:
            self.events.add_listener(self._on_event)
        if self.view is not None:
            self._send_health()
        log.info("opcua: listening on opc.tcp://%s:%d/thermal-gateway/ (policies %s; server process %d)",
                 self.config.host, self.port, ", ".join(policies(self.config)), self._proc.pid)

    def publish(self, telegram: Telegram) -> None:
        """Write the telegram into its cell's slot (the server process takes it within POLL_S): a short
        struct.pack and a memcpy, no system call, nothing woken."""
        slots = self._slots
        if not self._running or slots is None:
            return
        self._counts["telegrams"] += 1
        slots.write(telegram.cell, _telegram_bytes(telegram))

    def apply_profile(self, profile: Profile) -> None:
        self.profile = profile  # zone names of the active set follow with the next telegram
        self.layout = plant.layout(profile)
        self._send({"profile": _profile_data(profile)})

    def linger_s(self) -> float:
        return LINGER_S if self._running else 0.0

    async def stop(self) -> None:
        if self.events is not None:
            self.events.remove_listener(self._on_event)
        self._running = False
        if self._health_timer is not None:
            self._health_timer.cancel()
            self._health_timer = None
        self._send({"stop": True})  # the server process takes the final STOP from its slot, then stops
        writer = self._writer
        if writer is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(writer.drain(), 3.0)
        proc = self._proc
        if proc is not None:
            try:
                await asyncio.wait_for(asyncio.to_thread(proc.wait, 10), 11)
            except (TimeoutError, subprocess.TimeoutExpired):
                proc.kill()
                await asyncio.to_thread(proc.wait, 5)
            self._proc = None
        if self._reader_task is not None:
            self._reader_task.cancel()
            with contextlib.suppress(BaseException):
                await self._reader_task
            self._reader_task = None
        for closable in (self._reader_writer, self._writer):
            if closable is not None:
                with contextlib.suppress(Exception):
                    closable.close()
        self._reader_writer = self._writer = None
        if self._slots is not None:
            self._slots.close()
            self._slots = None

    def stats(self) -> OpcuaStats:
        read = self._child_stats.get("telegrams_read", 0)
        return OpcuaStats(**self._counts, **self._child_stats,
                          telegrams_skipped=max(0, self._counts["telegrams"] - read) if read else 0)

    # -- the socket to the server process (frame loop only) --
    def _send_health(self) -> None:
        """Every camera's stream health to the server process (a frame-loop timer, once a second: the
        cameras' objects; nothing per telegram)."""
        view = self.view
        if view is None or not self._running or self._loop is None:
            return
        statuses = plant.camera_statuses(self.layout, view.camera_health())
        self._send({"h": [c.as_dict() for c in statuses]})
        self._health_timer = self._loop.call_later(HEALTH_INTERVAL_S, self._send_health)

    def _send(self, message: dict[str, Any]) -> None:
        """Queue a message for the server process (frame loop only)."""
        writer = self._writer
        if writer is None or writer.transport.is_closing():
            return
        if writer.transport.get_write_buffer_size() > MAX_BUFFERED:
            self._counts["messages_dropped"] += 1
            return
        writer.write(_line(message))

    def _on_event(self, event: dict[str, Any]) -> None:
        self._counts["events"] += 1
        if threading.get_ident() == self._loop_thread:
            self._send({"e": event})
        elif self._loop is not None:  # an event emitted by another thread (the capture thread)
            with contextlib.suppress(RuntimeError):  # the loop has closed
                self._loop.call_soon_threadsafe(self._send, {"e": event})

    async def _read(self, reader: asyncio.StreamReader) -> None:
        while True:
            try:
                line = await reader.readline()
            except (ValueError, ConnectionError):  # a line over the limit, or the process died
                break
            if not line:
                break
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            if not isinstance(msg, dict):
                continue
            if "m" in msg:
                self._counts["method_calls"] += 1
                try:
                    status, reason = self.answer_method(str(msg.get("name")), list(msg.get("values") or []),
                                                        str(msg.get("path") or ""))
                except Exception as err:  # a bug in a command must answer, not hang the client
                    log.exception("opcua: method %s failed", msg.get("name"))
                    status, reason = ua.StatusCodes.BadInternalError, f"{type(err).__name__}"
                if status != ua.StatusCodes.Good:
                    self._counts["methods_refused"] += 1
                self._send({"r": msg["m"], "status": int(status), "reason": reason})
            elif "stats" in msg and isinstance(msg["stats"], dict):
                self._child_stats = {k: int(v) for k, v in msg["stats"].items()
                                     if k in _CHILD_STATS and isinstance(v, int)}
        if self._running:
            log.error("opcua: the server process ended (exit %s); OPC UA is unavailable",
                      self._proc.poll() if self._proc else "?")

    def answer_method(self, name: str, values: list[Any], path: str = "") -> tuple[int, str]:
        """One method call, on the frame loop: the same preconditions and refusal reasons as Modbus and the
        web page (GatewayCommands.reset_refusal / teach_refusal of that cell or camera); returns (status
        code, reason). `path` is the method's node id ("ThermalGateway.Cells.<cell>.Reset"); '' = cell 0."""
        source = "opcua"
        kind, obj = model.method_target(path) if path else ("cell", self.layout.cells[0].name)
        sets = 0
        try:
            if kind == "cell":
                cell = next(c for c in self.layout.cells if c.name == obj)
                commands = self.commands.cell(cell.index)
                sets = len(cell.zone_names)
            else:
                camera = next(c for c in self.layout.cameras if c.name == obj)
                commands = self.commands.camera(camera.key)
        except (StopIteration, IndexError, KeyError):
            return ua.StatusCodes.BadNodeIdUnknown, f"no {kind} {obj!r} in this gateway"
        if kind == "cell" and name == "Reset":
            refusal = commands.reset_refusal()
            if refusal:
                return ua.StatusCodes.BadInvalidState, refusal
            commands.request_reset(source)
            return ua.StatusCodes.Good, ""
        if kind == "cell" and name == "SelectZoneSet":
            index = int(values[0])
            commands.select_zone_set(index, source)  # an unknown set is forwarded too: CONFIG_ERROR (STOP)
            if not 0 <= index < sets:
                return ua.StatusCodes.BadOutOfRange, f"zone set {index} does not exist (0..{sets - 1})"
            return ua.StatusCodes.Good, ""
        if name == "RequestFfc":
            commands.request_ffc(source)
            return ua.StatusCodes.Good, ""
        if name == "StartTeachIn":
            if values[0] is not True:
                return ua.StatusCodes.BadInvalidArgument, ("ConfirmEmpty: a teach-in needs the confirmation that "
                                                           "the cell is empty and the machinery runs its normal cycle")
            refusal = commands.teach_refusal()
            if refusal:
                return ua.StatusCodes.BadInvalidState, refusal
            commands.request_teach("start", source)
            return ua.StatusCodes.Good, ""
        if name == "CancelTeachIn":
            commands.request_teach("cancel", source)
            return ua.StatusCodes.Good, ""
        return ua.StatusCodes.BadMethodInvalid, f"unknown method {name}"


_CHILD_STATS = ("telegrams_read", "value_writes", "events_sent", "methods_bad_arguments", "user_refusals", "certificates_refused")


def _profile_data(profile: Profile) -> dict[str, Any]:
    """The profile for the server process: what was given (defaults fill in again there), so that a
    profile with `cameras:` does not come back with the top-level camera keys it must not have."""
    return profile.model_dump(mode="json", exclude_unset=True)


def _line(message: dict[str, Any]) -> bytes:
    return json.dumps(message, default=str, separators=(",", ":")).encode("utf-8") + b"\n"


# A telegram in its slot: fixed binary fields (struct, no JSON, no text formatting: it is encoded on the
# frame loop, once per telegram), then the reason in UTF-8 (the slot's length says where it ends)
_TELEGRAM = struct.Struct(f"<d12qdB{MAX_ZONES}q")  # the time it was published (monotonic), the fields


def _telegram_bytes(t: Telegram) -> bytes:
    people = t.zone_people[:MAX_ZONES]
    return _TELEGRAM.pack(time.monotonic(), t.cell, t.state, t.zone_clear_bits, t.fault_bits, t.counter, t.people, t.flags,
                          t.frame_age_ms, t.processing_us, t.profile_crc, t.teach_crc, t.active_zone_set, t.t,
                          len(people), *people, *_NO_PEOPLE[len(people):]) + t.reason[:MAX_REASON].encode()


def _telegram_from(data: bytes) -> Telegram:
    f = _TELEGRAM.unpack_from(data)[1:]
    return Telegram(cell=f[0], state=SafetyState(f[1]), zone_clear_bits=f[2], fault_bits=f[3], counter=f[4],
                    people=f[5], flags=f[6], frame_age_ms=f[7], processing_us=f[8], profile_crc=f[9],
                    teach_crc=f[10], active_zone_set=f[11], t=f[12], zone_people=tuple(f[14:14 + f[13]]),
                    reason=data[_TELEGRAM.size:].decode("utf-8", "replace"))


_NO_PEOPLE = (0,) * MAX_ZONES


def _published_at(data: bytes) -> float:
    """When the gateway published the telegram in `data` (time.monotonic(): one clock for both processes)."""
    return float(_TELEGRAM.unpack_from(data)[0])


class ServerProcess:
    """The child side: the asyncua server, fed with telegrams, events and profiles over the socket; method
    calls go back to the gateway process and wait for its answer."""

    def __init__(self, profile: Profile, slots: TelegramSlots | None = None) -> None:
        self.profile = profile
        self.config = profile.opcua
        self.ident = plant.identity(profile)
        self.layout = plant.layout(profile)  # the address space has an object per cell and camera of this
        self.latest: dict[int, Telegram] = {}  # per cell, not yet written
        self.held: dict[int, bytes] = {}  # per cell: read from its slot, taken HOLD_S after it was published
        self.cameras: tuple[plant.CameraStatus, ...] | None = None  # stream health, not yet written
        self.events: deque[dict] = deque(maxlen=10_000)
        self.stopping = False
        self.pending: dict[int, asyncio.Future] = {}
        self.next_id = 1
        self.writer: asyncio.StreamWriter | None = None
        self.stats = {key: 0 for key in ("telegrams_read", "value_writes", "events_sent", "methods_bad_arguments")}
        self.slots = slots
        self.users: _Users | None = None
        self.validator: _Validator | None = None

    def send(self, message: dict) -> None:
        if self.writer is not None and not self.writer.transport.is_closing():
            self.writer.write(json.dumps(message, default=str, separators=(",", ":")).encode("utf-8") + b"\n")

    async def run(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.writer = writer
        try:
            server, nodes, generator = await self._build()
        except OSError as err:
            self.send({"error": str(err)})
            await writer.drain()
            return
        except Exception as err:  # noqa: BLE001 - reported to the gateway, which exits with it
            log.exception("opcua: the server could not be built")
            self.send({"error": f"opcua: {type(err).__name__}: {err}"})
            await writer.drain()
            return
        self.send({"ready": self.config.port})
        feeder = asyncio.create_task(self._feed(reader))
        vtypes = {path: ua.VariantType[v.vtype] for path, v in model.walk(model.model(self.profile)).variables.items()}
        written: dict[str, object] = {}

        async def write(values: dict[str, object]) -> None:
            for path, value in values.items():
                if written.get(path, _MISSING) == value or path not in nodes:
                    continue
                written[path] = value
                await server.write_attribute_value(nodes[path], ua.DataValue(ua.Variant(value, vtypes[path])))
                self.stats["value_writes"] += 1

        await write(model.identification_values(self.ident))
        next_stats = 0.0
        shown: dict[int, tuple[object, ...]] = {}  # per cell: what the last full write showed, but counter/age
        try:
            while True:
                stopping = self.stopping  # (read first: the final STOP is in its slot before `stop` came)
                now = time.monotonic()
                wait = POLL_S
                if self.slots is not None:
                    for index in range(min(self.slots.cells, len(self.layout.cells))):
                        held = self.held.get(index)
                        payload = self.slots.read(index) or held
                        if payload is None:
                            continue
                        due = _published_at(payload) + HOLD_S
                        if due > now and not stopping:  # the PLC's moment: take it a little later
                            self.held[index] = payload
                            wait = min(wait, due - now)
                            continue
                        self.held.pop(index, None)
                        self.latest[index] = _telegram_from(payload)
                        self.stats["telegrams_read"] += 1
                latest, self.latest = self.latest, {}
                for index, t in latest.items():
                    cell = self.layout.cell(index)
                    if cell is None:  # a cell this address space does not have
                        continue
                    key = (plant.state_signature(t), t.reason, id(self.layout))
                    if shown.get(index) == key:  # most telegrams: only the counter and the frame age move
                        await write(model.moving_values(t, cell))  # (CPU: the PLC's cores are ours)
                    else:
                        shown[index] = key
                        await write(model.telegram_values(t, cell))
                cameras, self.cameras = self.cameras, None
                for status in cameras or ():
                    await write(model.camera_values(status))
                while self.events:
                    await self._emit(generator, self.events.popleft())
                if time.monotonic() >= next_stats or stopping:
                    next_stats = time.monotonic() + 1.0
                    self.send({"stats": {**self.stats, "user_refusals": self.users.failures if self.users else 0,
                                         "certificates_refused": self.validator.refused if self.validator else 0}})
                if stopping:
                    break
                await asyncio.sleep(max(0.0005, wait))  # (not woken by the gateway: it writes the slots, goes on)
        finally:
            feeder.cancel()
            await server.stop()

    async def _feed(self, reader: asyncio.StreamReader) -> None:
        while True:
            try:
                line = await reader.readline()
            except (ValueError, ConnectionError):
                line = b""
            if not line:  # the gateway went away: stop serving
                self.stopping = True
                return
            msg = json.loads(line)
            if "h" in msg:
                names = {c.name for c in self.layout.cameras}
                self.cameras = tuple(c for c in (plant.CameraStatus.from_dict(d) for d in msg["h"])
                                     if c.camera in names)
            elif "e" in msg:
                self.events.append(msg["e"])
            elif "r" in msg:
                fut = self.pending.pop(int(msg["r"]), None)
                if fut is not None and not fut.done():
                    fut.set_result((int(msg["status"]), str(msg["reason"])))
            elif "profile" in msg:
                self.profile = Profile.model_validate(msg["profile"])
                fresh = plant.layout(self.profile)
                if [c.name for c in fresh.cells] == [c.name for c in self.layout.cells] and \
                        [c.name for c in fresh.cameras] == [c.name for c in self.layout.cameras]:
                    self.layout = fresh  # zone names and roles follow; new cells/cameras need a restart
            elif "stop" in msg:
                self.stopping = True

    async def _build(self):
        cfg = self.config
        server = await make_server(self.profile)
        self.users = server.iserver.user_manager
        server.iserver.max_subscriptions = cfg.max_subscriptions  # public attribute: BadTooManySubscriptions
        offered = policies(cfg)
        if any(p != "None" for p in offered):
            directory = cert_dir(self.profile)
            _prepare_dirs(directory)
            key, cert = directory / "server_key.pem", directory / "server_cert.der"
            await setup_self_signed_certificate(key, cert, application_uri(self.ident), socket.gethostname(),
                                                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH],
                                                {"commonName": f"thermal-gateway {self.ident.serial}",
                                                 "organizationName": plant.MANUFACTURER})
            os.chmod(key, 0o600)
            await server.load_certificate(str(cert))
            await server.load_private_key(str(key))
            self.validator = _Validator(directory)
            await self.validator.load()
            server.set_certificate_validator(self.validator)
        server.set_security_policy([POLICIES[p] for p in offered], permission_ruleset=_Rules())
        tokens: list[type] = [ua.UserNameIdentityToken]
        if cfg.anonymous:
            tokens.insert(0, ua.AnonymousIdentityToken)
        server.set_identity_tokens(tokens)
        idx = await server.register_namespace(model.NAMESPACE_URI)
        nodes, methods, root = await build(server, self.profile, idx)
        for mpath, (node, m) in methods.items():
            await node.add_method(node_id(mpath, idx), ua.QualifiedName(m.name, idx), self._method_handler(mpath, m),
                                  [_argument(a) for a in m.inputs], [_argument(a) for a in model.RESULT_ARGS])
        etype = await server.create_custom_event_type(
            idx, model.EVENT_TYPE, ua.ObjectIds.BaseEventType,
            [(n, ua.VariantType[t]) for n, t, _ in model.EVENT_FIELDS])
        generator = await server.get_event_generator(etype, server.get_node(root))
        try:
            await server.start()
        except OSError as err:
            raise OSError(f"opcua.port: cannot listen on {cfg.host}:{cfg.port} ({err.strerror or err})") from None
        return server, nodes, generator

    async def _emit(self, generator, event: dict) -> None:
        kind = str(event.get("kind", ""))
        ev = generator.event
        ev.Severity = plant.event_severity(event)
        ev.Kind = kind
        ev.Cell = self.layout.cell_name(event.get("cell"))
        ev.Data = json.dumps(event, default=str, ensure_ascii=False)
        detail = event.get("reason") or event.get("fault") or event.get("to") or event.get("source") or ""
        try:
            await generator.trigger(message=f"{kind}: {detail}" if detail else kind)
            self.stats["events_sent"] += 1
        except Exception:
            log.exception("opcua: cannot send event %s", kind)

    def _method_handler(self, path: str, m: model.MethodDef):
        async def handler(parent, *args):
            if len(args) != len(m.inputs):
                self.stats["methods_bad_arguments"] += 1
                code = ua.StatusCodes.BadArgumentsMissing if len(args) < len(m.inputs) else \
                    ua.StatusCodes.BadTooManyArguments
                return ua.CallMethodResult(StatusCode=ua.StatusCode(code))
            results = [ua.StatusCode() if isinstance(a, ua.Variant) and a.VariantType == ua.VariantType[d.vtype]
                       and not a.is_array else ua.StatusCode(ua.StatusCodes.BadTypeMismatch)
                       for a, d in zip(args, m.inputs, strict=True)]
            if any(not r.is_good() for r in results):
                self.stats["methods_bad_arguments"] += 1
                return ua.CallMethodResult(StatusCode=ua.StatusCode(ua.StatusCodes.BadInvalidArgument),
                                           InputArgumentResults=results)
            status, reason = await self._ask(m.name, [a.Value for a in args], path)
            return [ua.Variant(ua.StatusCode(status), ua.VariantType.StatusCode),
                    ua.Variant(reason, ua.VariantType.String)]
        return handler

    async def _ask(self, name: str, values: list, path: str) -> tuple[int, str]:
        """The gateway process checks and queues the command on its frame loop; wait for its answer."""
        if self.stopping:
            return ua.StatusCodes.BadServerHalted, "the gateway is stopping"
        call_id = self.next_id
        self.next_id += 1
        fut = asyncio.get_running_loop().create_future()
        self.pending[call_id] = fut
        self.send({"m": call_id, "name": name, "path": path, "values": values})
        try:
            return await asyncio.wait_for(fut, 5.0)
        except TimeoutError:
            self.pending.pop(call_id, None)
            return ua.StatusCodes.BadTimeout, "the gateway did not answer"


async def serve_child(fd_in: int, fd_out: int, fd_slots: int) -> None:
    """`python -m gateway.fieldbus.opcua serve FD_IN FD_OUT FD_SLOTS`: the server process (started by
    OpcuaPublisher; FD_SLOTS is the shared block of TelegramSlots)."""
    # keep all four: a StreamWriter that is garbage-collected closes its socket
    reader, in_writer = await asyncio.open_unix_connection(sock=socket.socket(fileno=fd_in), limit=LINE_LIMIT)
    out_reader, writer = await asyncio.open_unix_connection(sock=socket.socket(fileno=fd_out), limit=LINE_LIMIT)
    line = await reader.readline()
    if not line:
        return
    profile = Profile.model_validate(json.loads(line)["profile"])
    logging.basicConfig(level=getattr(logging, profile.logging.level),
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    logging.getLogger("asyncua").setLevel(logging.WARNING)  # it logs every node and request at INFO
    slots = TelegramSlots(os.fstat(fd_slots).st_size // SLOT_SIZE, fd=fd_slots)
    try:
        await ServerProcess(profile, slots).run(reader, writer)
    finally:
        slots.close()
    with contextlib.suppress(Exception):
        await writer.drain()
        writer.close()
        in_writer.close()
    del out_reader


_MISSING = object()


def _prepare_dirs(directory: Path) -> None:
    for sub in (directory, directory / "trusted", directory / "rejected"):
        sub.mkdir(parents=True, exist_ok=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gateway.fieldbus.opcua")
    sub = parser.add_subparsers(dest="cmd", required=True)
    sub.add_parser("hash-password", help="read a password (twice) and print its opcua.users[].password_hash")
    p = sub.add_parser("nodeset", help="write the NodeSet2 XML of the information model")
    p.add_argument("path")
    p = sub.add_parser("serve", help="(internal) the server process OpcuaPublisher starts")
    p.add_argument("fd_in", type=int)
    p.add_argument("fd_out", type=int)
    p.add_argument("fd_slots", type=int)
    args = parser.parse_args(argv)
    if args.cmd == "serve":
        with contextlib.suppress(OSError):  # information only: the frame loop's process comes first
            os.nice(SERVER_NICE)
        # the gateway ends us (a "stop" message, or EOF when it dies): signals to the whole group (Ctrl-C,
        # systemd's SIGTERM) must not cut the final STOP short
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        with contextlib.suppress(KeyboardInterrupt):
            asyncio.run(serve_child(args.fd_in, args.fd_out, args.fd_slots))
        return 0
    if args.cmd == "hash-password":
        if sys.stdin.isatty():
            first, second = getpass.getpass("password: "), getpass.getpass("again: ")
            if first != second:
                print("error: the passwords differ", file=sys.stderr)
                return 2
        else:
            first = sys.stdin.readline().rstrip("\n")
        if not first:
            print("error: empty password", file=sys.stderr)
            return 2
        print(hash_password(first))
        return 0
    asyncio.run(export_nodeset(args.path))
    return 0


if __name__ == "__main__":
    sys.exit(main())
