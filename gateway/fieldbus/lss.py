"""LSS slave (CiA 305 layer setting services): commission node-ID and bit timing over the bus.

Pure code: `LssSlave.on_request(data)` takes one master frame (COB-ID 0x7E5) and returns the response to send
on 0x7E4 (or None). What it configures is *pending* until the node applies it: a new node-ID at the next NMT
reset communication, a bit timing on "activate bit timing"; "store configuration" hands both to a callback
that persists them (stored_params).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field

MASTER_COB_ID = 0x7E5
SLAVE_COB_ID = 0x7E4

SWITCH_GLOBAL = 0x04
CONFIGURE_NODE_ID = 0x11
CONFIGURE_BIT_TIMING = 0x13
ACTIVATE_BIT_TIMING = 0x15
STORE_CONFIGURATION = 0x17
SWITCH_SELECTIVE = (0x40, 0x41, 0x42, 0x43)
SWITCH_SELECTIVE_RESPONSE = 0x44
IDENTIFY_REMOTE = (0x46, 0x47, 0x48, 0x49, 0x4A, 0x4B)
IDENTIFY_NON_CONFIGURED = 0x4C
IDENTIFY_SLAVE = 0x4F
IDENTIFY_NON_CONFIGURED_RESPONSE = 0x50
FAST_SCAN = 0x51
INQUIRE = {0x5A: 0, 0x5B: 1, 0x5C: 2, 0x5D: 3}  # vendor-ID, product code, revision, serial
INQUIRE_NODE_ID = 0x5E

WAITING, CONFIGURATION = 0, 1
UNCONFIGURED = 0xFF

# CiA 305 table 1 (bit timing table 0): index -> kbit/s
BIT_TIMINGS_KBIT = {0: 1000, 1: 800, 2: 500, 3: 250, 4: 125, 6: 50, 7: 20, 8: 10}


def bit_timing_index(bitrate: int) -> int:
    """CiA 305 bit timing table index of `bitrate` in bit/s (250 kbit/s when it is not in the table)."""
    for index, kbit in BIT_TIMINGS_KBIT.items():
        if kbit * 1000 == bitrate:
            return index
    return 3

OK, OUT_OF_RANGE, STORE_NOT_SUPPORTED, STORE_FAILED = 0, 1, 1, 2


@dataclass
class LssSlave:
    """One LSS slave: the LSS address (identity 0x1018 subs 1-4), its state and what was configured."""

    address: tuple[int, int, int, int]  # vendor-ID, product code, revision number, serial number
    node_id: int  # the active node-ID
    bit_timing: int  # the active bit timing index (table 0)
    store: Callable[[int, int], bool] | None = None  # (node_id, bit_timing) -> stored ok
    state: int = WAITING
    pending_node_id: int | None = None
    pending_bit_timing: int | None = None
    activate_requested: int | None = None  # switch delay in ms of an "activate bit timing"
    _selective: list[int] = field(default_factory=list)  # matched parts of a selective switch
    _identify: list[int] = field(default_factory=list)
    _fastscan_pos: int = 0
    requests: int = 0

    def on_request(self, data: bytes | bytearray) -> bytes | None:
        self.requests += 1
        if len(data) != 8:
            return None  # CiA 305 frames are 8 bytes; others are not LSS
        cs = data[0]
        value = struct.unpack_from("<I", data, 1)[0]
        if cs == SWITCH_GLOBAL:
            if data[1] in (WAITING, CONFIGURATION):
                self.state = data[1]
            self._selective.clear()
            return None
        if cs in SWITCH_SELECTIVE:
            part = SWITCH_SELECTIVE.index(cs)
            if part == 0:
                self._selective = []
            if len(self._selective) == part and value == self.address[part]:
                self._selective.append(value)
                if part == 3:
                    self.state = CONFIGURATION
                    self._selective = []
                    return _frame(SWITCH_SELECTIVE_RESPONSE)
            else:
                self._selective = [-1]  # a mismatch spoils the rest of this sequence
            return None
        if cs in IDENTIFY_REMOTE:
            return self._identify_remote(IDENTIFY_REMOTE.index(cs), value)
        if cs == IDENTIFY_NON_CONFIGURED:
            return _frame(IDENTIFY_NON_CONFIGURED_RESPONSE) if self.node_id == UNCONFIGURED else None
        if cs == FAST_SCAN:
            return self._fast_scan(data)
        if self.state != CONFIGURATION:
            return None  # every service below needs the configuration state
        if cs == CONFIGURE_NODE_ID:
            node_id = data[1]
            if not (1 <= node_id <= 127 or node_id == UNCONFIGURED):
                return _frame(cs, OUT_OF_RANGE)
            self.pending_node_id = node_id
            return _frame(cs, OK)
        if cs == CONFIGURE_BIT_TIMING:
            if data[1] != 0 or data[2] not in BIT_TIMINGS_KBIT:
                return _frame(cs, OUT_OF_RANGE)
            self.pending_bit_timing = data[2]
            return _frame(cs, OK)
        if cs == ACTIVATE_BIT_TIMING:
            self.activate_requested = struct.unpack_from("<H", data, 1)[0]
            if self.pending_bit_timing is not None:
                self.bit_timing = self.pending_bit_timing
            return None
        if cs == STORE_CONFIGURATION:
            if self.store is None:
                return _frame(cs, STORE_NOT_SUPPORTED)
            node_id = self.pending_node_id if self.pending_node_id is not None else self.node_id
            timing = self.pending_bit_timing if self.pending_bit_timing is not None else self.bit_timing
            return _frame(cs, OK if self.store(node_id, timing) else STORE_FAILED)
        if cs in INQUIRE:
            return struct.pack("<BI3x", cs, self.address[INQUIRE[cs]])
        if cs == INQUIRE_NODE_ID:
            return _frame(cs, self.node_id)
        return None

    def _identify_remote(self, part: int, value: int) -> bytes | None:
        """Vendor, product, revision low/high, serial low/high: answer when the address lies in the range."""
        if part == 0:
            self._identify = []
        if len(self._identify) != part:
            return None
        self._identify.append(value)
        if part < 5:
            return None
        vendor, product, rev_lo, rev_hi, ser_lo, ser_hi = self._identify
        a = self.address
        if vendor == a[0] and product == a[1] and rev_lo <= a[2] <= rev_hi and ser_lo <= a[3] <= ser_hi:
            return _frame(IDENTIFY_SLAVE)
        return None

    def _fast_scan(self, data: bytes | bytearray) -> bytes | None:
        """CiA 305 fast scan: only slaves without a valid node-ID take part."""
        if self.node_id != UNCONFIGURED or self.state != WAITING:
            return None
        id_number, bit_checked, lss_sub, lss_next = struct.unpack_from("<IBBB", data, 1)
        if bit_checked == 0x80:
            self._fastscan_pos = 0
            return _frame(IDENTIFY_SLAVE)
        if lss_sub != self._fastscan_pos or bit_checked > 31 or lss_sub > 3:
            return None
        mask = (0xFFFFFFFF << bit_checked) & 0xFFFFFFFF
        if (id_number ^ self.address[lss_sub]) & mask:
            return None
        if bit_checked == 0:
            if lss_next < lss_sub:  # wrapped around: all 128 bits matched
                self.state = CONFIGURATION
            self._fastscan_pos = lss_next
        return _frame(IDENTIFY_SLAVE)


def _frame(cs: int, value: int = 0) -> bytes:
    return bytes([cs, value & 0xFF]) + bytes(6)
