"""OPC UA server (asyncua) for line controllers, MES and SCADA: information and convenience commands only,
never the protective path (docs/plant.md, docs/safety.md).

The server runs in a thread with an event loop of its own, so encryption, session handling and slow clients
never delay the frame loop. `publish()` (frame loop) stores the newest telegram and pokes the server's loop
(O(1)); the server's task writes only the values that changed, so a subscription sees every telegram's
change within its publishing interval. Method calls (Reset, SelectZoneSet, RequestFfc, StartTeachIn,
CancelTeachIn) run their precondition check and the CommandInbox write on the frame loop, in one step, and
answer Status + Reason like the web API (the same words as Pipeline.reset_refusal/teach_refusal).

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
import concurrent.futures
import getpass
import hashlib
import hmac
import json
import logging
import os
import secrets
import socket
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

from asyncua import Server, ua
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from asyncua.crypto.permission_rules import PermissionRuleset, User, UserRole
from asyncua.crypto.truststore import TrustStore
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from asyncua.server.user_managers import UserManager
from cryptography import x509
from cryptography.hazmat.primitives.serialization import Encoding
from cryptography.x509.oid import ExtendedKeyUsageOID

from gateway.commands import CommandInbox
from gateway.events import EventLog
from gateway.fieldbus import opcua_model as model
from gateway.fieldbus import plant
from gateway.profile import OpcuaConfig, Profile, _is_loopback
from gateway.telegram import Telegram

log = logging.getLogger(__name__)

POLICIES = {
    "None": ua.SecurityPolicyType.NoSecurity,
    "Basic256Sha256": ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
    "Aes256Sha256RsaPss": ua.SecurityPolicyType.Aes256Sha256RsaPss_SignAndEncrypt,
}
LINGER_S = 0.25  # the final STOP reaches a subscription with a publishing interval up to this
START_TIMEOUT_S = 60.0  # first start makes an RSA key (a second or two on a small CPU)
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


_CALL_OR_WRITE = {ua.NodeId(ua.ObjectIds.CallRequest_Encoding_DefaultBinary),
                  ua.NodeId(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary)}
_ADMIN = {ua.NodeId(i) for i in (ua.ObjectIds.AddNodesRequest_Encoding_DefaultBinary,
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
    return (["None"] + names) if _is_loopback(config.host) else names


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
        nid = ua.NodeId(path, idx)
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
            var = await node.add_variable(ua.NodeId(vpath, idx), ua.QualifiedName(v.name, idx),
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
        await node.add_method(ua.NodeId(mpath, idx), ua.QualifiedName(m.name, idx), _never,
                              [_argument(a) for a in m.inputs], [_argument(a) for a in model.RESULT_ARGS])
    await server.create_custom_event_type(idx, model.EVENT_TYPE, ua.ObjectIds.BaseEventType,
                                          [(n, ua.VariantType[t]) for n, t, _ in model.EVENT_FIELDS])
    await server.export_xml_by_ns(str(path), [model.NAMESPACE_URI])


async def _never(parent, *args):
    return ua.StatusCode(ua.StatusCodes.BadNotImplemented)


# --- the publisher ----------------------------------------------------------------------------------------

class OpcuaPublisher:
    """Serves the gateway's information model over OPC UA from a thread of its own."""

    name = "opcua"

    def __init__(self, profile: Profile, inbox: CommandInbox, events: EventLog | None = None) -> None:
        self.profile = profile
        self.config = profile.opcua
        self.inbox = inbox
        self.events = events
        self.ident = plant.identity(profile)
        self.cell = plant.cell_names(profile)[0]
        self.camera = plant.camera_names(profile)[0]
        # set by the runtime (Pipeline.reset_refusal / teach_refusal): "" = it would be accepted now
        self.reset_refusal: Callable[[], str] | None = None
        self.teach_refusal: Callable[[], str] | None = None
        self._main: asyncio.AbstractEventLoop | None = None
        self._ua_loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._kick: asyncio.Event | None = None
        self._latest: Telegram | None = None
        self._poked = False
        self._events: deque[dict] = deque(maxlen=10_000)
        self._times: deque[float] = deque(maxlen=32)
        self._stop_ua: asyncio.Event | None = None
        self._stats = {key: 0 for key in ("telegrams", "value_writes", "events", "method_calls",
                                          "methods_refused", "methods_bad_arguments")}
        self._users: _Users | None = None
        self._validator: _Validator | None = None
        self.port = 0

    # -- runtime interface --
    async def start(self) -> None:
        if not self.config.enabled:
            return
        self._main = asyncio.get_running_loop()
        logging.getLogger("asyncua").setLevel(logging.WARNING)  # it logs every node and request at INFO
        ready: concurrent.futures.Future = concurrent.futures.Future()
        self._thread = threading.Thread(target=self._thread_main, args=(ready,), name="opcua", daemon=True)
        self._thread.start()
        try:
            await asyncio.wait_for(asyncio.wrap_future(ready), START_TIMEOUT_S)
        except BaseException:
            await self.stop()
            raise
        if self.events is not None:
            self.events.listeners.append(self._on_event)
        log.info("opcua: listening on opc.tcp://%s:%d/thermal-gateway/ (policies %s)", self.config.host,
                 self.config.port, ", ".join(policies(self.config)))

    def publish(self, telegram: Telegram) -> None:
        """Keep the newest telegram and poke the server's loop once (O(1))."""
        self._latest = telegram
        self._times.append(time.monotonic())
        self._stats["telegrams"] += 1
        self._poke()

    def _poke(self) -> None:
        loop, kick = self._ua_loop, self._kick
        if loop is None or kick is None or self._poked:
            return
        self._poked = True
        try:
            loop.call_soon_threadsafe(kick.set)
        except RuntimeError:  # the server loop is closing
            pass

    def apply_profile(self, profile: Profile) -> None:
        self.profile = profile  # zone names of the active set follow with the next telegram
        self._poke()

    def linger_s(self) -> float:
        return LINGER_S if self._thread is not None else 0.0

    async def stop(self) -> None:
        if self.events is not None and self._on_event in self.events.listeners:
            self.events.listeners.remove(self._on_event)
        thread, loop, stop, kick = self._thread, self._ua_loop, self._stop_ua, self._kick
        if thread is None:
            return
        if loop is not None and stop is not None and kick is not None:
            try:
                loop.call_soon_threadsafe(lambda: (stop.set(), kick.set()))
            except RuntimeError:
                pass
        await asyncio.to_thread(thread.join, 10)
        self._thread = None

    def stats(self) -> dict:
        sessions = 0
        return {**self._stats, "sessions": sessions,
                "user_refusals": self._users.failures if self._users else 0,
                "certificates_refused": self._validator.refused if self._validator else 0}

    def _on_event(self, event: dict) -> None:
        self._events.append(event)
        self._poke()

    # -- the server thread --
    def _thread_main(self, ready: concurrent.futures.Future) -> None:
        loop = asyncio.new_event_loop()
        self._ua_loop = loop
        try:
            loop.run_until_complete(self._serve(ready))
        except BaseException as err:  # noqa: BLE001 - reported to start() or logged
            if not ready.done():
                ready.set_exception(err)
            else:
                log.exception("opcua: the server thread failed")
        finally:
            self._ua_loop = None
            loop.close()

    async def _serve(self, ready: concurrent.futures.Future) -> None:
        cfg = self.config
        self._kick = asyncio.Event()
        self._stop_ua = asyncio.Event()
        server = await make_server(self.profile)
        self._users = server.iserver.user_manager  # type: ignore[assignment]
        server.iserver.max_subscriptions = cfg.max_subscriptions  # public attribute: BadTooManySubscriptions
        offered = policies(cfg)
        if any(p != "None" for p in offered):
            directory = cert_dir(self.profile)
            await asyncio.to_thread(_prepare_dirs, directory)
            key, cert = directory / "server_key.pem", directory / "server_cert.der"
            await setup_self_signed_certificate(key, cert, application_uri(self.ident), socket.gethostname(),
                                                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH],
                                                {"commonName": f"thermal-gateway {self.ident.serial}",
                                                 "organizationName": plant.MANUFACTURER})
            os.chmod(key, 0o600)
            await server.load_certificate(str(cert))
            await server.load_private_key(str(key))
            self._validator = _Validator(directory)
            await self._validator.load()
            server.set_certificate_validator(self._validator)  # type: ignore[arg-type]
        server.set_security_policy([POLICIES[p] for p in offered], permission_ruleset=_Rules())
        tokens: list[type] = [ua.UserNameIdentityToken]
        if cfg.anonymous:
            tokens.insert(0, ua.AnonymousIdentityToken)
        server.set_identity_tokens(tokens)
        idx = await server.register_namespace(model.NAMESPACE_URI)
        nodes, methods, root = await build(server, self.profile, idx)
        for mpath, (node, m) in methods.items():
            await node.add_method(ua.NodeId(mpath, idx), ua.QualifiedName(m.name, idx), self._method_handler(m),
                                  [_argument(a) for a in m.inputs], [_argument(a) for a in model.RESULT_ARGS])
        etype = await server.create_custom_event_type(
            idx, model.EVENT_TYPE, ua.ObjectIds.BaseEventType,
            [(n, ua.VariantType[t]) for n, t, _ in model.EVENT_FIELDS])
        generator = await server.get_event_generator(etype, server.get_node(root))
        vtypes = {path: ua.VariantType[v.vtype] for path, v in model.walk(model.model(self.profile)).variables.items()}
        written: dict[str, object] = {}

        async def write(values: dict[str, object]) -> None:
            for path, value in values.items():
                if written.get(path, _MISSING) == value or path not in nodes:
                    continue
                written[path] = value
                await server.write_attribute_value(nodes[path], ua.DataValue(ua.Variant(value, vtypes[path])))
                self._stats["value_writes"] += 1

        await write(model.identification_values(self.ident))
        try:
            await server.start()
        except OSError as err:
            raise OSError(f"opcua.port: cannot listen on {cfg.host}:{cfg.port} ({err.strerror or err})") from None
        self.port = cfg.port
        ready.set_result(True)
        try:
            while not self._stop_ua.is_set():
                await self._kick.wait()
                self._kick.clear()
                self._poked = False
                t = self._latest
                if t is not None:
                    await write(model.telegram_values(t, self.profile, self.cell, self.camera, self._rate()))
                while self._events:
                    await self._emit(generator, self._events.popleft())
                if self._stop_ua.is_set():
                    break
        finally:
            await server.stop()

    def _rate(self) -> float:
        times = self._times
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    async def _emit(self, generator, event: dict) -> None:
        kind = str(event.get("kind", ""))
        ev = generator.event
        ev.Severity = plant.event_severity(event)
        ev.Kind = kind
        ev.Cell = self.cell
        ev.Data = json.dumps(event, default=str, ensure_ascii=False)
        detail = event.get("reason") or event.get("fault") or event.get("to") or event.get("source") or ""
        try:
            await generator.trigger(message=f"{kind}: {detail}" if detail else kind)
            self._stats["events"] += 1
        except Exception:
            log.exception("opcua: cannot send event %s", kind)

    # -- methods --
    def _method_handler(self, m: model.MethodDef):
        async def handler(parent, *args):
            self._stats["method_calls"] += 1
            if len(args) != len(m.inputs):
                self._stats["methods_bad_arguments"] += 1
                code = ua.StatusCodes.BadArgumentsMissing if len(args) < len(m.inputs) else \
                    ua.StatusCodes.BadTooManyArguments
                return ua.CallMethodResult(StatusCode=ua.StatusCode(code))
            results = [ua.StatusCode() if isinstance(a, ua.Variant) and a.VariantType == ua.VariantType[d.vtype]
                       and not a.is_array else ua.StatusCode(ua.StatusCodes.BadTypeMismatch)
                       for a, d in zip(args, m.inputs, strict=True)]
            if any(not r.is_good() for r in results):
                self._stats["methods_bad_arguments"] += 1
                return ua.CallMethodResult(StatusCode=ua.StatusCode(ua.StatusCodes.BadInvalidArgument),
                                           InputArgumentResults=results)
            values = [a.Value for a in args]
            status, reason = await self._on_main(lambda: self._command(m.name, values))
            if status != ua.StatusCodes.Good:
                self._stats["methods_refused"] += 1
            return [ua.Variant(ua.StatusCode(status), ua.VariantType.StatusCode),
                    ua.Variant(reason, ua.VariantType.String)]
        return handler

    async def _on_main(self, fn: Callable[[], tuple[int, str]]) -> tuple[int, str]:
        """Run `fn` on the frame loop (the pipeline's state and the inbox live there) and wait for it."""
        main = self._main
        if main is None or main.is_closed():
            return ua.StatusCodes.BadServerHalted, "the gateway is stopping"
        done: concurrent.futures.Future = concurrent.futures.Future()

        def run() -> None:
            try:
                done.set_result(fn())
            except BaseException as err:  # noqa: BLE001 - handed back to the caller
                done.set_exception(err)
        try:
            main.call_soon_threadsafe(run)
        except RuntimeError:
            return ua.StatusCodes.BadServerHalted, "the gateway is stopping"
        return await asyncio.wait_for(asyncio.wrap_future(done), 5.0)

    def _command(self, name: str, values: list) -> tuple[int, str]:
        """One method on the frame loop: the same preconditions and refusal reasons as Modbus and the web."""
        source = "opcua"
        if name == "Reset":
            refusal = self.reset_refusal() if callable(self.reset_refusal) else ""
            if refusal:
                return ua.StatusCodes.BadInvalidState, refusal
            self.inbox.request_reset(source)
            return ua.StatusCodes.Good, ""
        if name == "SelectZoneSet":
            index = int(values[0])
            count = len(self.profile.zone_set_list())
            self.inbox.select_zone_set(index, source)  # an unknown set is forwarded too: CONFIG_ERROR (STOP)
            if not 0 <= index < count:
                return ua.StatusCodes.BadOutOfRange, f"zone set {index} does not exist (0..{count - 1})"
            return ua.StatusCodes.Good, ""
        if name == "RequestFfc":
            self.inbox.request_ffc(source)
            return ua.StatusCodes.Good, ""
        if name == "StartTeachIn":
            if values[0] is not True:
                return ua.StatusCodes.BadInvalidArgument, ("ConfirmEmpty: a teach-in needs the confirmation that "
                                                           "the cell is empty and the machinery runs its normal cycle")
            refusal = self.teach_refusal() if callable(self.teach_refusal) else ""
            if refusal:
                return ua.StatusCodes.BadInvalidState, refusal
            self.inbox.request_teach("start", source)
            return ua.StatusCodes.Good, ""
        if name == "CancelTeachIn":
            self.inbox.request_teach("cancel", source)
            return ua.StatusCodes.Good, ""
        return ua.StatusCodes.BadMethodInvalid, f"unknown method {name}"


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
    args = parser.parse_args(argv)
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
