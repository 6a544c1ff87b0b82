"""The communication parameters in force (0x1000-0x1FFF): EDS defaults, then the profile's values, then what
0x1010 stored; every write checked against CiA 301 first.

Pure code: `CommParams` holds values by (index, sub-index) and raises `SdoAbort` for a value the node cannot
take. Putting a changed parameter into effect (timers, routes) is the node's business.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from canopen import objectdictionary

from gateway.fieldbus import heartbeat, pdo, srdo, sync
from gateway.fieldbus import sdo_server as abort
from gateway.fieldbus.eds import od_variable
from gateway.fieldbus.od import (
    COMMUNICATION_AREA,
    CONSUMER_HEARTBEAT,
    EMCY_INHIBIT,
    ERROR_BEHAVIOUR,
    ERROR_HISTORY,
    MAX_MAPPED,
    PRODUCER_HEARTBEAT,
    RESTORE,
    RPDO1_COMM,
    STORE,
    SYNC_COB_ID,
    TPDO_COMM,
    TPDO_MAP,
)
from gateway.fieldbus.sdo_server import SdoAbort
from gateway.profile import CanopenConfig

COMM_ERROR_PRE_OPERATIONAL, COMM_ERROR_NO_CHANGE, COMM_ERROR_STOPPED = 0, 1, 2
# Our default for 0x1029 sub 1 (CiA 301's is 0): the fault already forces STOP into every TPDO; entering
# PRE-OPERATIONAL would silence exactly the TPDOs that tell the controller why.
DEFAULT_COMM_ERROR = COMM_ERROR_NO_CHANGE


def _check_consumer(sub: int, value: int) -> None:
    node_id, timeout_ms = heartbeat.decode_consumer_entry(value)
    if value and not (1 <= node_id <= 127 and timeout_ms):
        raise SdoAbort(abort.VALUE_RANGE)


def _check_sync_cob_id(sub: int, value: int) -> None:
    if value & (sync.GENERATE_BIT | pdo.PDO_EXTENDED):
        raise SdoAbort(abort.VALUE_RANGE, "the node is a SYNC consumer only, 11-bit COB-IDs")


def _check_error_behaviour(sub: int, value: int) -> None:
    if value not in (COMM_ERROR_PRE_OPERATIONAL, COMM_ERROR_NO_CHANGE, COMM_ERROR_STOPPED):
        raise SdoAbort(abort.VALUE_RANGE)


def _pdo_comm_check(tx: bool) -> Callable[[int, int], None]:
    def check(sub: int, value: int) -> None:
        if sub == 1 and (value & pdo.PDO_EXTENDED or pdo.restricted_cob_id(value & pdo.COB_MASK)):
            raise SdoAbort(abort.VALUE_RANGE, "a 29-bit or restricted COB-ID (CiA 301 table 69)")
        if sub == 2 and not sync.transmission_type_ok(value, tx=tx):
            raise SdoAbort(abort.VALUE_RANGE, "transmission types 0-240, 254, 255")
    return check


# index -> check(sub-index, value): raises SdoAbort; an index not here takes any value of its type
CHECKS: dict[int, Callable[[int, int], None]] = {
    CONSUMER_HEARTBEAT: _check_consumer,
    SYNC_COB_ID: _check_sync_cob_id,
    ERROR_BEHAVIOUR: _check_error_behaviour,
    RPDO1_COMM: _pdo_comm_check(tx=False),
    **{index: _pdo_comm_check(tx=True) for index in TPDO_COMM},
}


class CommParams:
    """The node's communication parameters by (index, sub-index), over the EDS defaults."""

    def __init__(self, od: objectdictionary.ObjectDictionary) -> None:
        self.od = od
        self.values: dict[tuple[int, int], int] = {}

    def get(self, index: int, subindex: int) -> int:
        value = self.values.get((index, subindex))
        if value is None:
            default = od_variable(self.od, index, subindex).default
            return default if isinstance(default, int) else 0
        return value

    def set(self, index: int, subindex: int, value: int) -> None:
        """Keep `value` (checked by the caller)."""
        self.values[(index, subindex)] = value

    @staticmethod
    def check(index: int, subindex: int, value: int) -> None:
        """Raises SdoAbort when `value` is not acceptable for a communication parameter."""
        checker = CHECKS.get(index)
        if checker is not None:
            checker(subindex, value)

    def commission(self, cfg: CanopenConfig, stored: Mapping[tuple[int, int], int],
                   warn: Callable[[str], None]) -> None:
        """EDS defaults, then the profile's values, then what 0x1010 stored (each stored value checked;
        `warn` says which one is ignored and why)."""
        values = self.values
        values.clear()
        for obj in self.od.values():
            if obj.index not in COMMUNICATION_AREA or obj.index in (ERROR_HISTORY, STORE, RESTORE):
                continue
            variables = [obj] if isinstance(obj, objectdictionary.ODVariable) else list(obj.subindices.values())
            for v in variables:
                if v.writable and isinstance(v.default, int):
                    values[(v.index, v.subindex)] = v.default
        values[(PRODUCER_HEARTBEAT, 0)] = cfg.heartbeat_ms
        values[(CONSUMER_HEARTBEAT, 1)] = heartbeat.encode_consumer_entry(cfg.consumer_node_id,
                                                                          cfg.consumer_heartbeat_ms)
        for comm in TPDO_COMM:
            values[(comm, 3)] = min(0xFFFF, round(cfg.tpdo_inhibit_ms * 10))
            values[(comm, 5)] = cfg.tpdo_event_ms
        values[(RPDO1_COMM, 5)] = cfg.rpdo_timeout_ms
        values[(EMCY_INHIBIT, 0)] = min(0xFFFF, round(cfg.emcy_inhibit_ms * 10))
        values[(ERROR_BEHAVIOUR, 1)] = DEFAULT_COMM_ERROR
        for (index, sub), value in stored.items():
            if index in COMMUNICATION_AREA and (index, sub) in values:
                try:
                    if index not in TPDO_MAP:  # a mapping is checked as a whole, below
                        self.check(index, sub, value)
                except SdoAbort as err:
                    warn(f"stored 0x{index:04X} sub {sub} = {value} ignored: {err}")
                    continue
                values[(index, sub)] = value
        for n, map_index in enumerate(TPDO_MAP):
            try:
                self.check_mapping(self.mapped(n))
            except SdoAbort as err:
                warn(f"stored mapping of TPDO{n + 1} ignored: {err}")
                for sub in range(0, MAX_MAPPED + 1):
                    default = od_variable(self.od, map_index, sub).default
                    values[(map_index, sub)] = default if isinstance(default, int) else 0

    def writable(self) -> dict[tuple[int, int], int]:
        """The values a master may write (what 0x1010 stores)."""
        return {k: v for k, v in self.values.items() if od_variable(self.od, *k).writable}

    # --- PDOs -------------------------------------------------------------------------------------------

    def tpdo_enabled(self, n: int) -> bool:
        return not self.get(TPDO_COMM[n], 1) & pdo.PDO_INVALID

    def tpdo_cob(self, n: int) -> int:
        return self.get(TPDO_COMM[n], 1) & pdo.COB_MASK

    def mapped(self, n: int) -> tuple[pdo.MappedObject, ...]:
        """The entries TPDO n+1 maps now (0x1A00 + n)."""
        count = min(self.get(TPDO_MAP[n], 0), MAX_MAPPED)
        return tuple(pdo.MappedObject.from_entry(self.get(TPDO_MAP[n], i)) for i in range(1, count + 1))

    def check_mapping(self, entries: tuple[pdo.MappedObject, ...]) -> None:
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

    def srdo_valid(self) -> bool:
        return self.get(srdo.CONFIG_VALID_INDEX, 0) == srdo.CONFIG_VALID
