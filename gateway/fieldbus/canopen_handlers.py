"""The node's SDO handlers as one table, index -> reader / writer (CiA 301 rules for each object).

`object_table(node)` builds the `ObjectTable` the SDO server reads and writes: error history (0x1003), store
and restore (0x1010/0x1011), identity (0x1018), PDO communication and mapping parameters (0x1400, 0x1800,
0x1A00), the SRDO parameters, the command objects (0x2010-0x2013, `canopen_commands`), zone names and the
thresholds (0x2040, `canopen_thresholds`). Every other object reads the telegram's value or its parameter,
and a write to one goes to `write_param` (checked by `CommParams`, then put into effect by the node).
What a handler needs of the node is the `Node` protocol below; `canopen_node.CanopenNode` implements it.
"""

from __future__ import annotations

from functools import partial
from typing import TYPE_CHECKING, Protocol

from gateway.events import EventSink
from gateway.fieldbus import canopen_thresholds as thresholds
from gateway.fieldbus import pdo, srdo, stored_params
from gateway.fieldbus import sdo_server as abort
from gateway.fieldbus.canopen_cell import CellObjects, camera_value
from gateway.fieldbus.canopen_objects import ObjectTable, Reader, Value, Writer
from gateway.fieldbus.nmt import NmtState
from gateway.fieldbus.od import (
    CAMERA_BASE,
    CAMERAS,
    CELL,
    CHECK,
    COMMANDS,
    CONSUMER_HEARTBEAT,
    ERROR_HISTORY,
    FFC_REQUEST,
    IDENTITY,
    MAX_MAPPED,
    RESET_REQUEST,
    RESTORE,
    RPDO1_COMM,
    STORE,
    TEACH,
    THRESHOLDS,
    TPDO_COMM,
    TPDO_MAP,
    ZONE_NAMES,
    ZONE_ROLES,
    ZONE_SET,
)
from gateway.fieldbus.sdo_server import SdoAbort

if TYPE_CHECKING:
    from canopen import objectdictionary

    from gateway.fieldbus.canopen_commands import CommandObjects
    from gateway.fieldbus.canopen_params import CommParams
    from gateway.fieldbus.emcy import ErrorHistory
    from gateway.fieldbus.stored_params import StoredParameters
    from gateway.profile import CanopenConfig, Profile
    from gateway.telegram import Telegram
    from gateway.view import GatewayView

SOURCE = "canopen"


class Node(Protocol):
    """What the handlers read and change of the node."""

    od: objectdictionary.ObjectDictionary
    state: NmtState
    profile: Profile
    cfg: CanopenConfig
    serial: int
    node_id: int
    events: EventSink | None
    history: ErrorHistory
    stored: StoredParameters
    params: CommParams
    command_objects: CommandObjects
    tpdos: tuple[pdo.PdoMap, ...]
    cell: CellObjects  # what it serves about its cell (canopen_cell)
    cell_thresholds: bool  # a profile with cells: 0x2040 is the cell's values, read-only
    view: GatewayView | None  # the cameras' stream health (None: no cameras to show, e.g. a test)

    @property
    def telegram(self) -> Telegram: ...

    def value_of(self, index: int, subindex: int) -> int: ...

    def current_value(self, index: int, subindex: int) -> Value | None: ...

    def apply_parameter(self, index: int) -> None: ...

    def change_profile(self, new: Profile) -> None: ...

    def rpdo_timeout_written(self, timeout_ms: int) -> None: ...


def object_table(node: Node) -> ObjectTable:
    """The node's objects as the SDO server sees them."""
    readers: dict[int, Reader] = {
        ERROR_HISTORY: partial(read_history, node),
        STORE: lambda sub: 1, RESTORE: lambda sub: 1,  # "saves on command" (CiA 301 bit 0)
        IDENTITY: lambda sub: node.serial if sub == 4 else None,
        CHECK: lambda sub: tpdo_check_value(node.tpdos[0], pdo.pack(node.tpdos[0], node.value_of, node.node_id)),
        ZONE_SET: lambda sub: node.telegram.active_zone_set & 0xFF,
        **{index: partial(read_command, node, index) for index in (RESET_REQUEST, FFC_REQUEST, TEACH)},
        srdo.COMM_INDEX: lambda sub: (srdo.DIRECTION_TRANSMIT if node.cfg.srdo else 0) if sub == 1 else None,
        ZONE_NAMES: lambda sub: node.cell.zone_name(node.telegram.active_zone_set, sub) if sub else None,
        ZONE_ROLES: lambda sub: node.cell.zone_role(node.telegram.active_zone_set, sub) if sub else None,
        THRESHOLDS: partial(read_threshold, node),
        CELL: lambda sub: node.cell.record(sub) if sub else None,
        **{index: partial(read_camera, node, index - CAMERA_BASE) for index in CAMERAS},
    }
    writers: dict[int, Writer] = {
        ERROR_HISTORY: partial(write_history, node),
        STORE: partial(write_store, node), RESTORE: partial(write_restore, node),
        srdo.COMM_INDEX: partial(write_srdo, node),
        RPDO1_COMM: partial(write_rpdo_comm, node),
        **{index: partial(write_tpdo_comm, node, n) for n, index in enumerate(TPDO_COMM)},
        **{index: partial(write_tpdo_map, node, n) for n, index in enumerate(TPDO_MAP)},
        **{index: partial(write_command, node, index) for index in COMMANDS},
        THRESHOLDS: partial(write_threshold, node),
    }
    return ObjectTable(node.od, readers, writers, node.current_value, partial(write_param, node))


def tpdo_check_value(pdo_map: pdo.PdoMap, payload: bytes) -> int:
    """The check byte (0x2004) of a packed TPDO, 0 when it maps none."""
    offset = 0
    for e in pdo_map.entries:
        if e.index == pdo.CHECK_INDEX:
            return payload[offset]
        offset += e.bits // 8
    return 0


# --- readers ---------------------------------------------------------------------------------------------

def read_history(node: Node, subindex: int) -> int:
    if subindex == 0:
        return len(node.history)
    value = node.history.entry(subindex)
    if value is None:
        raise SdoAbort(abort.NO_DATA)
    return value


def read_command(node: Node, index: int, subindex: int) -> int:
    return node.command_objects.value(index)


def read_threshold(node: Node, subindex: int) -> int | None:
    """0x2040: the profile's values; in a profile with cells, the values as the node's cell applies them."""
    if node.cell_thresholds:
        return node.cell.threshold(subindex)
    return thresholds.threshold_value(node.profile, subindex)


def read_camera(node: Node, camera: int, subindex: int) -> Value | None:
    """0x2100 + camera: that camera's stream health, asked of the gateway now (cheap: no pixels)."""
    if subindex == 0:
        return None
    return camera_value(node.view.camera_health() if node.view is not None else (), camera, subindex)


# --- writers ---------------------------------------------------------------------------------------------

def write_command(node: Node, index: int, subindex: int, value: int) -> None:
    node.command_objects.write(index, value, "sdo")


def write_history(node: Node, subindex: int, value: int) -> None:
    if subindex != 0 or value != 0:
        raise SdoAbort(abort.VALUE_RANGE)  # CiA 301: only 0 (clear) may be written
    node.history.clear()


def write_param(node: Node, index: int, subindex: int, value: int) -> None:
    """A communication parameter without a handler of its own: checked, kept, put into effect."""
    node.params.check(index, subindex, value)
    if index == CONSUMER_HEARTBEAT and value == node.params.get(index, subindex):
        return  # the same entry again: the watch goes on (re-arming it would hide a lost controller)
    node.params.set(index, subindex, value)
    node.apply_parameter(index)


def write_srdo(node: Node, subindex: int, value: int) -> None:
    if node.state != NmtState.PRE_OPERATIONAL:
        raise SdoAbort(abort.DEVICE_STATE)
    node.params.set(srdo.COMM_INDEX, subindex, value)
    node.params.set(srdo.CONFIG_VALID_INDEX, 0, 0)  # CiA 304: a changed SRDO parameter must be re-validated
    node.apply_parameter(srdo.COMM_INDEX)


def write_pdo_cob_id(node: Node, index: int, value: int) -> None:
    """CiA 301: bit 31 disables the PDO; the COB-ID itself may change only while it is disabled."""
    params = node.params
    params.check(index, 1, value)
    current = params.get(index, 1)
    if not value & pdo.PDO_INVALID and not current & pdo.PDO_INVALID and (value ^ current) & pdo.COB_MASK:
        raise SdoAbort(abort.VALUE_RANGE, "disable the PDO (bit 31) before changing its COB-ID")
    if index in TPDO_COMM and not value & pdo.PDO_INVALID and not params.get(TPDO_MAP[TPDO_COMM.index(index)], 0):
        raise SdoAbort(abort.PARAMETER_INCOMPATIBLE, "a TPDO without mapped objects cannot be enabled")
    if value != current and node.events is not None:
        node.events.emit("parameter", source=SOURCE, key=f"canopen.0x{index:04X}.cob_id", value=value,
                         object=f"0x{index:04X}sub1", enabled=not value & pdo.PDO_INVALID)
    params.set(index, 1, value)
    node.apply_parameter(index)


def write_rpdo_comm(node: Node, subindex: int, value: int) -> None:
    if subindex == 1:
        write_pdo_cob_id(node, RPDO1_COMM, value)
        return
    write_param(node, RPDO1_COMM, subindex, value)
    if subindex == 5:  # a new deadline starts now
        node.rpdo_timeout_written(value)


def write_tpdo_comm(node: Node, n: int, subindex: int, value: int) -> None:
    if subindex == 1:
        write_pdo_cob_id(node, TPDO_COMM[n], value)
    else:
        write_param(node, TPDO_COMM[n], subindex, value)


def write_tpdo_map(node: Node, n: int, subindex: int, value: int) -> None:
    """Dynamic mapping, CiA 301's way: disable the TPDO, sub 0 = 0, the entries, sub 0 = their number."""
    params = node.params
    if params.tpdo_enabled(n):
        raise SdoAbort(abort.DEVICE_STATE, f"disable TPDO{n + 1} (0x{TPDO_COMM[n]:04X} sub 1 bit 31) first")
    map_index = TPDO_MAP[n]
    if subindex == 0:
        if value > MAX_MAPPED:
            raise SdoAbort(abort.VALUE_RANGE)
        params.check_mapping(tuple(pdo.MappedObject.from_entry(params.get(map_index, i))
                                   for i in range(1, value + 1)))
    else:
        if params.get(map_index, 0) != 0:
            raise SdoAbort(abort.DEVICE_STATE, "write 0 to sub 0 before changing the entries")
        params.check_mapping((pdo.MappedObject.from_entry(value),))
    params.set(map_index, subindex, value)
    node.apply_parameter(map_index)
    if subindex == 0 and node.events is not None:  # what the controller receives changed: on record
        node.events.emit("parameter", source=SOURCE, key=f"canopen.tpdo{n + 1}.mapping", value=value,
                         object=f"0x{map_index:04X}sub0",
                         mapping=[f"0x{e.index:04X}sub{e.subindex}/{e.bits}" for e in params.mapped(n)])


def storable(node: Node) -> dict[tuple[int, int], int]:
    """What 0x1010 stores: every writable communication parameter and the thresholds (those only where they
    are writable: not in a profile with cells)."""
    values = node.params.writable()
    for sub in () if node.cell_thresholds else thresholds.THRESHOLD_KEYS:
        value = thresholds.threshold_value(node.profile, sub)
        if value is not None:
            values[(THRESHOLDS, sub)] = value
    return values


def write_store(node: Node, subindex: int, value: int) -> None:
    if value != stored_params.SAVE_SIGNATURE:
        raise SdoAbort(abort.CANNOT_TRANSFER, "write 'save' (0x65766173)")
    if node.stored.path is None:
        raise SdoAbort(abort.CANNOT_TRANSFER, "storing is disabled (canopen.store_parameters)")
    if not node.stored.save(storable(node), subindex):
        raise SdoAbort(abort.HARDWARE_ERROR, node.stored.error)
    if node.events is not None:
        node.events.emit("parameter", source=SOURCE, key="canopen.stored", value=subindex,
                         object=f"0x{STORE:04X}sub{subindex}", file=str(node.stored.path))


def write_restore(node: Node, subindex: int, value: int) -> None:
    if value != stored_params.LOAD_SIGNATURE:
        raise SdoAbort(abort.CANNOT_TRANSFER, "write 'load' (0x64616F6C)")
    if node.stored.path is None:
        raise SdoAbort(abort.CANNOT_TRANSFER, "storing is disabled (canopen.store_parameters)")
    if not node.stored.restore(subindex):
        raise SdoAbort(abort.CANNOT_TRANSFER)
    if node.events is not None:
        node.events.emit("parameter", source=SOURCE, key="canopen.restored", value=subindex,
                         object=f"0x{RESTORE:04X}sub{subindex}", file=str(node.stored.path))


def write_threshold(node: Node, subindex: int, value: int) -> None:
    """Guarded write: PRE-OPERATIONAL only, the profile schema validates it, the gateway applies it."""
    if node.cell_thresholds:  # the top-level keys are not what a cell applies: the profile sets them per cell/camera
        raise SdoAbort(abort.CANNOT_TRANSFER, "in a profile with cells the thresholds are set in the profile")
    if node.state != NmtState.PRE_OPERATIONAL:
        raise SdoAbort(abort.DEVICE_STATE)
    node.change_profile(thresholds.with_threshold(node.profile, subindex, value))
    if node.events is not None:
        node.events.emit("parameter", source=SOURCE, key=".".join(thresholds.THRESHOLD_KEYS[subindex][0]),
                         value=value, object=f"0x{THRESHOLDS:04X}sub{subindex}")
