"""Modbus TCP framing and PDU encoding (the MBAP layer of our own server), and a minimal probe client.

Pure functions over bytes, from the Modbus Application Protocol Specification V1.1b3 and Modbus Messaging
on TCP/IP Implementation Guide V1.0b, and only what the gateway serves: the MBAP header (transaction id,
protocol id 0, length, unit id), exception answers, bit and register answers, FC 43/14 answers. Which
requests are valid and what they do is the server's (gateway.fieldbus.modbus); docs/modbus.md says why the
server frames Modbus itself and uses pymodbus only as the peer in the tests.

`Probe` is a small blocking FC 3/4 client for the health check (`thermal-gateway health` without the web
server), so the gateway needs no Modbus library at run time.
"""

from __future__ import annotations

import socket
import struct
from enum import IntEnum
from types import TracebackType

HEADER_SIZE = 7  # transaction id, protocol id, length, unit id
MAX_ADU_LENGTH = 254  # the MBAP length field: unit id + PDU (253 bytes), so an ADU is at most 260 bytes
MAX_PDU_SIZE = 253
MEI_READ_DEVICE_ID = 0x0E
DEVICE_ID_HEADER = 7  # FC, MEI type, read code, conformity, more follows, next object id, number of objects


class ExceptionCode(IntEnum):
    """The Modbus exception codes the server answers with."""

    ILLEGAL_FUNCTION = 0x01
    ILLEGAL_ADDRESS = 0x02
    ILLEGAL_VALUE = 0x03
    DEVICE_FAILURE = 0x04
    GATEWAY_NO_RESPONSE = 0x0B


_HEADER = struct.Struct(">HHHB")


def header(adu: bytes | bytearray) -> tuple[int, int, int]:
    """(transaction id, protocol id, length) of the MBAP header at the start of `adu` (at least 6 bytes)."""
    tid, protocol, length = struct.unpack_from(">HHH", adu)
    return tid, protocol, length


def frame(tid: int, unit: int, pdu: bytes) -> bytes:
    """The ADU that carries `pdu` with transaction id `tid` and unit id `unit`."""
    return _HEADER.pack(tid, 0, len(pdu) + 1, unit) + pdu


def exception_pdu(function: int, code: int) -> bytes:
    """The exception answer to `function` (its code with bit 7 set)."""
    return bytes(((function & 0x7F) | 0x80, code))


def bits_pdu(function: int, bits: int, address: int, count: int) -> bytes:
    """The answer to FC 1/2: `count` bits of the bit field `bits` (bit 0 = address 0) from `address`."""
    size = (count + 7) // 8
    return bytes((function, size)) + ((bits >> address) & ((1 << count) - 1)).to_bytes(size, "little")


def registers_pdu(function: int, values: list[int]) -> bytes:
    """The answer to FC 3/4/23: a byte count and the registers, big-endian."""
    return bytes((function, 2 * len(values))) + struct.pack(f">{len(values)}H", *values)


def registers_bytes(values: list[int]) -> bytes:
    """Registers as they go on the wire (big-endian words), to be sliced into FC 4 answers."""
    return struct.pack(f">{len(values)}H", *values)


def unpack_bits(data: bytes, count: int) -> list[bool]:
    """The `count` bits of an FC 15 request's data (bit 0 of the first byte first)."""
    value = int.from_bytes(data, "little")
    return [bool((value >> i) & 1) for i in range(count)]


def device_identification_pdu(read_code: int, conformity: int, objects: dict[int, bytes]) -> bytes:
    """The FC 43/14 answer with `objects` (id -> value) in order, as many as fit into one PDU; when they do
    not all fit, 'more follows' is FF and 'next object id' names the first one left out (6.21)."""
    body = b""
    more, next_id, count = 0, 0, 0
    space = MAX_PDU_SIZE - DEVICE_ID_HEADER
    for object_id, value in objects.items():
        if len(body) + 2 + len(value) > space:
            more, next_id = 0xFF, object_id
            break
        body += bytes((object_id, len(value))) + value
        count += 1
    return bytes((43, MEI_READ_DEVICE_ID, read_code, conformity, more, next_id, count)) + body


def _code_name(code: int) -> str:
    try:
        return ExceptionCode(code).name
    except ValueError:
        return "unknown"


class ModbusError(Exception):
    """A Modbus exception answer, or an answer that is not one to the request sent."""

    def __init__(self, message: str, code: int = 0) -> None:
        super().__init__(message)
        self.code = code


class Probe:
    """A minimal blocking Modbus TCP client: one connection, FC 3 / FC 4 reads, one request at a time."""

    def __init__(self, host: str, port: int, unit: int, timeout: float = 3.0) -> None:
        self.unit = unit
        self._tid = 0
        self._sock = socket.create_connection((host, port), timeout=timeout)

    def read_registers(self, address: int, count: int, function: int = 4) -> list[int]:
        """Read `count` input (FC 4) or holding (FC 3) registers from `address`. Raises ModbusError for an
        exception answer or a malformed one, OSError when the connection fails or times out."""
        if function not in (3, 4) or not 1 <= count <= 125:
            raise ValueError("function 3 or 4, count 1..125")
        self._tid = (self._tid + 1) & 0xFFFF
        self._sock.sendall(frame(self._tid, self.unit, struct.pack(">BHH", function, address, count)))
        head = self._receive(HEADER_SIZE - 1)
        tid, protocol, length = header(head)
        if protocol != 0 or not 2 <= length <= MAX_ADU_LENGTH:
            raise ModbusError(f"not a Modbus TCP answer (protocol id {protocol}, length {length})")
        rest = self._receive(length)
        pdu = rest[1:]
        if tid != self._tid:
            raise ModbusError(f"answer to transaction {tid}, expected {self._tid}")
        if pdu[0] == function | 0x80 and len(pdu) == 2:
            raise ModbusError(f"exception {pdu[1]:02X} ({_code_name(pdu[1])})", pdu[1])
        if pdu[0] != function or len(pdu) != 2 + 2 * count or pdu[1] != 2 * count:
            raise ModbusError(f"malformed answer {pdu[:8].hex()}")
        return list(struct.unpack_from(f">{count}H", pdu, 2))

    def _receive(self, size: int) -> bytes:
        data = b""
        while len(data) < size:
            chunk = self._sock.recv(size - len(data))
            if not chunk:
                raise ConnectionError("the server closed the connection")
            data += chunk
        return data

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> Probe:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()
