"""Object access for the SDO server: one table, index -> handler, with the EDS deciding access and encoding.

`ObjectTable` implements `sdo_server.ObjectAccess`. It refuses what the EDS refuses (no such object or
sub-index, read-only, write-only, wrong length) with CiA 301's abort codes, encodes and decodes through
canopen's public `ODVariable.encode_raw/decode_raw`, and hands the value to the handler of its index. An index
without a reader reads `values(index, sub)` and then its EDS default; an index without a writer goes to
`write_other` (the node's communication parameters).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from canopen import objectdictionary

from gateway.fieldbus import sdo_server as abort
from gateway.fieldbus.eds import od_variable
from gateway.fieldbus.sdo_server import SdoAbort

Value = int | str

Reader = Callable[[int], Value | None]  # sub-index -> value (None: not this handler's, use the stored value)
Writer = Callable[[int, int], None]  # (sub-index, value); raises SdoAbort to refuse


@dataclass
class ObjectTable:
    """The node's objects as the SDO server sees them."""

    od: objectdictionary.ObjectDictionary
    readers: Mapping[int, Reader]
    writers: Mapping[int, Writer]
    values: Callable[[int, int], Value | None]  # the current value of any other object (None: its default)
    write_other: Callable[[int, int, int], None]  # (index, sub-index, value) of any other writable object

    def variable(self, index: int, subindex: int) -> objectdictionary.ODVariable:
        if index not in self.od:
            raise SdoAbort(abort.NOT_IN_OD)
        try:
            return od_variable(self.od, index, subindex)
        except KeyError:
            raise SdoAbort(abort.NO_SUBINDEX) from None

    def upload(self, index: int, subindex: int) -> bytes:
        var = self.variable(index, subindex)
        if var.access_type == "wo":
            raise SdoAbort(abort.READ_WRITE_ONLY)
        value: Value | None = None
        reader = self.readers.get(index)
        if reader is not None:
            value = reader(subindex)
        if value is None:
            value = self.values(index, subindex)
        if value is None:
            default = var.default
            value = default if isinstance(default, int | str) else None
        if value is None:
            value = "" if var.data_type == objectdictionary.VISIBLE_STRING else 0
        try:
            return var.encode_raw(value)
        except (ValueError, TypeError, OverflowError) as err:
            raise SdoAbort(abort.GENERAL_ERROR, str(err)) from None

    def download(self, index: int, subindex: int, data: bytes, size_known: bool) -> None:
        var = self.variable(index, subindex)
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
        if not isinstance(value, int):  # every writable object of the EDS is an integer
            raise SdoAbort(abort.UNSUPPORTED_ACCESS)
        writer = self.writers.get(index)
        if writer is not None:
            writer(subindex, value)
        else:
            self.write_other(index, subindex, value)
