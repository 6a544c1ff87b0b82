"""SDO server (CiA 301 service data objects): expedited, segmented and block transfers, both directions.

Pure protocol code: `SdoServer.on_request(data, now)` takes one client->server frame and returns the frames
to send back; object access goes through an `ObjectAccess` (the node's index -> handler table), which raises
`SdoAbort(code)` to refuse. One transfer at a time, as CiA 301 allows per SDO channel.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Protocol

SDO_RX_BASE = 0x600  # client -> server, + node ID
SDO_TX_BASE = 0x580  # server -> client, + node ID

# abort codes (CiA 301 table 22) the server itself uses; handlers use the others through SdoAbort
TOGGLE_NOT_ALTERNATED = 0x05030000
TIMED_OUT = 0x05040000
INVALID_COMMAND = 0x05040001
INVALID_BLOCK_SIZE = 0x05040002
INVALID_SEQUENCE = 0x05040003
CRC_ERROR = 0x05040004
UNSUPPORTED_ACCESS = 0x06010000
READ_WRITE_ONLY = 0x06010001
WRITE_READ_ONLY = 0x06010002
NOT_IN_OD = 0x06020000
HARDWARE_ERROR = 0x06060000
PDO_CANNOT_MAP = 0x06040041
PDO_LENGTH_EXCEEDED = 0x06040042
PARAMETER_INCOMPATIBLE = 0x06040043
LENGTH_MISMATCH = 0x06070010
LENGTH_TOO_HIGH = 0x06070012
LENGTH_TOO_LOW = 0x06070013
NO_SUBINDEX = 0x06090011
VALUE_RANGE = 0x06090030
VALUE_TOO_HIGH = 0x06090031
GENERAL_ERROR = 0x08000000
CANNOT_TRANSFER = 0x08000020
DEVICE_STATE = 0x08000022
NO_DATA = 0x08000024

MAX_BLOCK_SIZE = 127
MAX_DOWNLOAD = 4096  # nothing in the dictionary is longer; a client announcing more is refused at once
TIMEOUT_S = 1.0  # a transfer idle this long is dropped (the next segment gets "SDO protocol timed out")


class SdoAbort(Exception):
    """Refuse an SDO access with a CiA 301 abort code."""

    def __init__(self, code: int, why: str = "") -> None:
        super().__init__(f"0x{code:08X} {why}".strip())
        self.code = code


class ObjectAccess(Protocol):
    """What the server reads and writes: bytes in the object's wire encoding."""

    def upload(self, index: int, subindex: int) -> bytes: ...

    def download(self, index: int, subindex: int, data: bytes, size_known: bool) -> None: ...


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16/XMODEM (poly 0x1021, init 0): the block transfer CRC of CiA 301."""
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def abort_frame(index: int, subindex: int, code: int) -> bytes:
    return struct.pack("<BHBI", 0x80, index & 0xFFFF, subindex & 0xFF, code)


@dataclass
class _Transfer:
    kind: str  # "down", "up", "block_down", "block_down_end", "block_up_start", "block_up", "block_up_end"
    index: int
    subindex: int
    t: float
    size: int | None = None
    data: bytearray = field(default_factory=bytearray)
    toggle: int = 0
    pos: int = 0  # uploads: bytes sent (acknowledged for block uploads)
    crc: bool = False
    blksize: int = MAX_BLOCK_SIZE
    seq: int = 0  # block download: last good sequence number of this sub-block
    last_n: int = 0  # block download: bytes of the last segment that carry no data
    sent_in_block: int = 0  # block upload: bytes sent in the current sub-block


@dataclass
class SdoServer:
    """One SDO server channel. Counters say what a diagnostics page shows."""

    access: ObjectAccess
    block_size: int = MAX_BLOCK_SIZE
    transfer: _Transfer | None = None
    requests: int = 0
    aborts_sent: int = 0
    protocol_errors: int = 0  # frames that made no sense (stray segments, unknown specifiers, bad lengths)

    def on_request(self, data: bytes | bytearray, now: float) -> list[bytes]:
        """The response frames to one request (none for a client abort or a block segment mid-block)."""
        self.requests += 1
        data = bytes(data)
        t = self.transfer
        if t is not None and now - t.t > TIMEOUT_S:
            self.transfer = None
            if t.kind != "block_down":
                return self._abort(t.index, t.subindex, TIMED_OUT, protocol=True)
            t = None
        if len(data) != 8:  # CiA 301: an SDO frame is always 8 bytes
            self.transfer = None
            index, sub = (t.index, t.subindex) if t else (0, 0)
            return self._abort(index, sub, INVALID_COMMAND, protocol=True)
        if t is not None and t.kind == "block_down":
            if data[0] == 0x80 and data[0] & 0x7F == 0:  # the client aborts (seqno 0 is not a segment)
                self.transfer = None
                return []
            return self._block_down_segment(t, data, now)
        ccs = data[0] >> 5
        index, sub = struct.unpack_from("<HB", data, 1)
        try:
            if ccs == 4:  # abort from the client
                self.transfer = None
                return []
            if ccs == 1:
                return self._initiate_download(data, index, sub, now)
            if ccs == 2:
                return self._initiate_upload(index, sub, now)
            if ccs == 0 and t is not None and t.kind == "down":
                return self._download_segment(t, data, now)
            if ccs == 3 and t is not None and t.kind == "up":
                return self._upload_segment(t, data, now)
            if ccs == 6:
                return self._block_download(t, data, index, sub, now)
            if ccs == 5:
                return self._block_upload(t, data, index, sub, now)
        except SdoAbort as err:
            self.transfer = None
            return self._abort(index if t is None else t.index, sub if t is None else t.subindex, err.code)
        # a segment without a transfer in progress, or an unknown command specifier
        self.transfer = None
        if t is not None:
            index, sub = t.index, t.subindex
        return self._abort(index, sub, INVALID_COMMAND, protocol=True)

    def _abort(self, index: int, sub: int, code: int, protocol: bool = False) -> list[bytes]:
        self.aborts_sent += 1
        self.protocol_errors += protocol
        return [abort_frame(index, sub, code)]

    # --- expedited and segmented ---------------------------------------------------------------------

    def _initiate_download(self, data: bytes, index: int, sub: int, now: float) -> list[bytes]:
        self.transfer = None
        cmd = data[0]
        expedited, size_indicated = bool(cmd & 0x02), bool(cmd & 0x01)
        if expedited:
            payload = data[4:8 - ((cmd >> 2) & 0x3)] if size_indicated else data[4:8]
            self.access.download(index, sub, payload, size_indicated)
            return [struct.pack("<BHB4x", 0x60, index, sub)]
        size = struct.unpack_from("<I", data, 4)[0] if size_indicated else None
        if size is not None and size > MAX_DOWNLOAD:
            raise SdoAbort(LENGTH_TOO_HIGH)
        self.transfer = _Transfer("down", index, sub, now, size=size)
        return [struct.pack("<BHB4x", 0x60, index, sub)]

    def _download_segment(self, t: _Transfer, data: bytes, now: float) -> list[bytes]:
        cmd = data[0]
        toggle = (cmd >> 4) & 1
        if toggle != t.toggle:
            raise SdoAbort(TOGGLE_NOT_ALTERNATED)
        t.data += data[1:8 - ((cmd >> 1) & 0x7)]
        t.t = now
        if len(t.data) > MAX_DOWNLOAD:
            raise SdoAbort(LENGTH_TOO_HIGH)
        response = bytes([0x20 | (toggle << 4)]) + bytes(7)
        t.toggle ^= 1
        if cmd & 0x01:  # last segment
            self.transfer = None
            if t.size is not None and t.size != len(t.data):
                raise SdoAbort(LENGTH_MISMATCH)
            self.access.download(t.index, t.subindex, bytes(t.data), True)
        return [response]

    def _initiate_upload(self, index: int, sub: int, now: float) -> list[bytes]:
        self.transfer = None
        value = self.access.upload(index, sub)
        if 0 < len(value) <= 4:
            n = 4 - len(value)
            return [struct.pack("<BHB", 0x43 | (n << 2), index, sub) + value + bytes(n)]
        self.transfer = _Transfer("up", index, sub, now, data=bytearray(value))
        return [struct.pack("<BHBI", 0x41, index, sub, len(value))]

    def _upload_segment(self, t: _Transfer, data: bytes, now: float) -> list[bytes]:
        toggle = (data[0] >> 4) & 1
        if toggle != t.toggle:
            raise SdoAbort(TOGGLE_NOT_ALTERNATED)
        chunk = bytes(t.data[t.pos:t.pos + 7])
        t.pos += len(chunk)
        t.toggle ^= 1
        t.t = now
        last = t.pos >= len(t.data)
        if last:
            self.transfer = None
        n = 7 - len(chunk)
        return [bytes([(toggle << 4) | (n << 1) | int(last)]) + chunk + bytes(n)]

    # --- block download (client -> server) ----------------------------------------------------------

    def _block_download(self, t: _Transfer | None, data: bytes, index: int, sub: int, now: float) -> list[bytes]:
        cmd = data[0]
        if cmd & 0x01 == 0:  # initiate
            self.transfer = None
            size = struct.unpack_from("<I", data, 4)[0] if cmd & 0x02 else None
            if size is not None and size > MAX_DOWNLOAD:
                raise SdoAbort(LENGTH_TOO_HIGH)
            self.transfer = _Transfer("block_down", index, sub, now, size=size, crc=bool(cmd & 0x04),
                                      blksize=self.block_size)
            return [struct.pack("<BHBB3x", 0xA4, index, sub, self.block_size)]  # 0xA4: CRC supported
        if t is None or t.kind != "block_down_end":
            if t is not None:
                self.transfer = t  # keep the state for the abort's index
            raise SdoAbort(INVALID_COMMAND)
        # end: n = bytes of the last segment without data, then the client's CRC
        self.transfer = None
        n = (cmd >> 2) & 0x7
        if n:
            del t.data[len(t.data) - n:]
        if t.size is not None and t.size != len(t.data):
            raise SdoAbort(LENGTH_MISMATCH)
        if t.crc and struct.unpack_from("<H", data, 1)[0] != crc16(t.data):
            raise SdoAbort(CRC_ERROR)
        self.access.download(t.index, t.subindex, bytes(t.data), True)
        return [bytes([0xA1]) + bytes(7)]

    def _block_down_segment(self, t: _Transfer, data: bytes, now: float) -> list[bytes]:
        seqno, last = data[0] & 0x7F, bool(data[0] & 0x80)
        t.t = now
        if seqno == t.seq + 1:
            t.seq = seqno
            t.data += data[1:8]
            if len(t.data) > MAX_DOWNLOAD + 7:
                self.transfer = None
                return self._abort(t.index, t.subindex, LENGTH_TOO_HIGH)
        elif seqno == 0 or seqno > t.blksize:
            self.transfer = None
            return self._abort(t.index, t.subindex, INVALID_SEQUENCE, protocol=True)
        if seqno < t.blksize and not last:
            return []
        # end of the sub-block (or the last segment): acknowledge what arrived in order
        ack = struct.pack("<BBB5x", 0xA2, t.seq, self.block_size)
        if last and seqno == t.seq:
            t.kind = "block_down_end"
        t.seq = 0
        return [ack]

    # --- block upload (server -> client) ------------------------------------------------------------

    def _block_upload(self, t: _Transfer | None, data: bytes, index: int, sub: int, now: float) -> list[bytes]:
        cs = data[0] & 0x03
        if cs == 0:  # initiate
            self.transfer = None
            blksize = data[4]
            if not 1 <= blksize <= MAX_BLOCK_SIZE:
                raise SdoAbort(INVALID_BLOCK_SIZE)
            value = self.access.upload(index, sub)
            self.transfer = _Transfer("block_up_start", index, sub, now, data=bytearray(value),
                                      crc=bool(data[0] & 0x04), blksize=blksize)
            return [struct.pack("<BHBI", 0xC6, index, sub, len(value))]  # CRC supported, size indicated
        if t is None or not t.kind.startswith("block_up"):
            raise SdoAbort(INVALID_COMMAND)
        t.t = now
        if cs == 3 and t.kind == "block_up_start":
            t.kind = "block_up"
            return self._sub_block(t)
        if cs == 2 and t.kind == "block_up":  # the client acknowledges a sub-block
            ackseq, blksize = data[1], data[2]
            if not 1 <= blksize <= MAX_BLOCK_SIZE:
                raise SdoAbort(INVALID_BLOCK_SIZE)
            t.pos += min(ackseq * 7, t.sent_in_block)  # segments after ackseq are sent again
            t.blksize = blksize
            if t.pos >= len(t.data) and (len(t.data) or ackseq):
                t.kind = "block_up_end"
                n = (7 - len(t.data) % 7) % 7 if t.data else 7
                crc = crc16(t.data) if t.crc else 0
                return [struct.pack("<BH5x", 0xC1 | (n << 2), crc)]
            return self._sub_block(t)
        if cs == 1 and t.kind == "block_up_end":  # the client's end response
            self.transfer = None
            return []
        raise SdoAbort(INVALID_COMMAND)

    def _sub_block(self, t: _Transfer) -> list[bytes]:
        frames = []
        pos = t.pos
        for seqno in range(1, t.blksize + 1):
            chunk = bytes(t.data[pos:pos + 7])
            pos += len(chunk)
            last = pos >= len(t.data)
            frames.append(bytes([seqno | (0x80 if last else 0)]) + chunk + bytes(7 - len(chunk)))
            if last:
                break
        t.sent_in_block = pos - t.pos
        return frames
