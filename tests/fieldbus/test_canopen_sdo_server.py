"""The SDO server, EMCY producer and stored parameters as pure code (time is a parameter): the protocol corners
the canopen master never produces (lost segments, toggle errors, wrong CRCs, timeouts, corrupt files)."""

from __future__ import annotations

import json
import struct

import pytest

from gateway.fieldbus import emcy, stored_params
from gateway.fieldbus import sdo_server as sdo
from gateway.fieldbus.sdo_server import SdoAbort, SdoServer, crc16


class Store:
    """An object dictionary of two entries: 0x2000 (bytes, rw) and 0x2001 (read-only)."""

    def __init__(self) -> None:
        self.values = {0x2000: b"", 0x2001: b"read only value"}
        self.writes: list[bytes] = []

    def upload(self, index: int, subindex: int) -> bytes:
        if index not in self.values:
            raise SdoAbort(sdo.NOT_IN_OD)
        return self.values[index]

    def download(self, index: int, subindex: int, data: bytes, size_known: bool) -> None:
        if index == 0x2001:
            raise SdoAbort(sdo.WRITE_READ_ONLY)
        self.values[index] = data
        self.writes.append(data)


def code(frames: list[bytes]) -> int:
    assert len(frames) == 1 and frames[0][0] == 0x80
    return struct.unpack_from("<I", frames[0], 4)[0]


def test_crc16_is_xmodem():
    assert crc16(b"123456789") == 0x31C3


def test_segmented_download_and_upload_with_toggle_bits():
    store = Store()
    server = SdoServer(store)
    data = b"0123456789abc"
    assert server.on_request(struct.pack("<BHBI", 0x21, 0x2000, 0, len(data)), 0)[0][0] == 0x60
    assert server.on_request(bytes([0x00]) + data[:7], 0)[0][0] == 0x20
    n = 7 - len(data[7:])
    assert server.on_request(bytes([0x10 | (n << 1) | 1]) + data[7:] + bytes(n), 0)[0][0] == 0x30
    assert store.values[0x2000] == data
    assert server.on_request(struct.pack("<BHB4x", 0x40, 0x2000, 0), 0)[0][:1] == b"\x41"
    first = server.on_request(bytes([0x60]) + bytes(7), 0)[0]
    assert first[1:8] == data[:7] and not first[0] & 1
    assert code(server.on_request(bytes([0x60]) + bytes(7), 0)) == sdo.TOGGLE_NOT_ALTERNATED


def test_segmented_download_of_the_wrong_size_is_refused():
    server = SdoServer(Store())
    server.on_request(struct.pack("<BHBI", 0x21, 0x2000, 0, 10), 0)
    assert code(server.on_request(bytes([0x01 | (4 << 1)]) + b"abc" + bytes(4), 0)) == sdo.LENGTH_MISMATCH


def test_block_download_recovers_a_lost_segment_and_checks_the_crc():
    store = Store()
    server = SdoServer(store, block_size=4)
    data = bytes(range(30))  # 5 segments
    init = server.on_request(struct.pack("<BHBI", 0xC6, 0x2000, 0, len(data)), 0)[0]
    assert init[0] == 0xA4 and init[4] == 4
    segs = [data[i:i + 7] for i in range(0, len(data), 7)]
    assert server.on_request(bytes([1]) + segs[0], 0) == []
    # segment 2 is lost; 3 and 4 arrive: the ack says 1, the client sends 2, 3, 4 again
    server.on_request(bytes([3]) + segs[2], 0)
    ack = server.on_request(bytes([4]) + segs[3], 0)[0]
    assert ack[:2] == bytes([0xA2, 1])
    for seq, seg in enumerate(segs[1:4], 1):  # the next sub-block starts again at sequence number 1
        assert server.on_request(bytes([seq]) + seg, 0) == []
    last = segs[4] + bytes(7 - len(segs[4]))
    assert server.on_request(bytes([0x84]) + last, 0)[0][:2] == bytes([0xA2, 4])
    n = 7 - len(segs[4])
    bad = server.on_request(struct.pack("<BH5x", 0xC1 | (n << 2), crc16(data) ^ 1), 0)
    assert code(bad) == sdo.CRC_ERROR and store.writes == []
    # again, with the right CRC
    server.on_request(struct.pack("<BHBI", 0xC6, 0x2000, 0, len(data)), 0)
    for seq, seg in enumerate(segs[:4], 1):
        server.on_request(bytes([seq]) + seg, 0)
    server.on_request(bytes([0x81]) + last, 0)
    assert server.on_request(struct.pack("<BH5x", 0xC1 | (n << 2), crc16(data)), 0)[0][0] == 0xA1
    assert store.values[0x2000] == data


def test_block_upload_resends_what_the_client_did_not_acknowledge():
    store = Store()
    server = SdoServer(store)
    init = server.on_request(struct.pack("<BHBBB2x", 0xA4, 0x2001, 0, 2, 0), 0)[0]
    assert init[0] == 0xC6 and struct.unpack_from("<I", init, 4)[0] == 15
    block = server.on_request(bytes([0xA3]) + bytes(7), 0)
    assert [f[0] for f in block] == [1, 2]
    again = server.on_request(bytes([0xA2, 1, 2]) + bytes(5), 0)  # only segment 1 arrived
    assert again[0] == bytes([1]) + b"read only value"[7:14]
    assert again[1][0] == 0x82 and again[1][1:2] == b"e"  # the last segment
    end = server.on_request(bytes([0xA2, 2, 2]) + bytes(5), 0)[0]
    assert end[0] == 0xC1 | (6 << 2) and struct.unpack_from("<H", end, 1)[0] == crc16(b"read only value")
    assert server.on_request(bytes([0xA1]) + bytes(7), 0) == [] and server.transfer is None


def test_bad_block_sizes_unknown_specifiers_and_stray_segments_are_aborted():
    server = SdoServer(Store())
    assert code(server.on_request(struct.pack("<BHBBB2x", 0xA0, 0x2001, 0, 0, 0), 0)) == sdo.INVALID_BLOCK_SIZE
    assert code(server.on_request(bytes([0xE0]) + bytes(7), 0)) == sdo.INVALID_COMMAND
    assert code(server.on_request(bytes([0x60]) + bytes(7), 0)) == sdo.INVALID_COMMAND
    assert code(server.on_request(bytes([0x00]) + bytes(7), 0)) == sdo.INVALID_COMMAND
    assert code(server.on_request(b"\x40", 0)) == sdo.INVALID_COMMAND
    assert server.protocol_errors == 4 and server.aborts_sent == 5


def test_a_stalled_transfer_times_out():
    server = SdoServer(Store())
    server.on_request(struct.pack("<BHBI", 0x21, 0x2000, 0, 10), 0.0)
    assert code(server.on_request(bytes([0x00]) + bytes(7), 5.0)) == sdo.TIMED_OUT
    assert server.transfer is None


def test_a_write_refused_by_the_dictionary_aborts_with_its_code():
    server = SdoServer(Store())
    assert code(server.on_request(struct.pack("<BHB4s", 0x23, 0x2001, 0, b"abcd"), 0)) == sdo.WRITE_READ_ONLY
    assert code(server.on_request(struct.pack("<BHB4x", 0x40, 0x3000, 0), 0)) == sdo.NOT_IN_OD


def test_emcy_producer_holds_messages_for_the_inhibit_time_and_loses_none():
    producer = emcy.EmcyProducer(inhibit_s=0.05)
    messages = [emcy.EmcyMessage(code, 1) for code in (0x8100, 0xFF04, 0x0000)]
    for m in messages:
        producer.offer(m)
    assert producer.due(0.0) is messages[0]
    assert producer.due(0.01) is None and producer.next_wake() == pytest.approx(0.05)
    assert producer.due(0.05) is messages[1] and producer.due(0.10) is messages[2] and producer.due(1.0) is None


def test_a_repeated_identical_error_is_not_entered_again():
    history = emcy.ErrorHistory()
    history.record(emcy.EmcyMessage(0x8100, 1, 1))
    for _ in range(20):
        history.record(emcy.EmcyMessage(0x8210, 1, 1))
    assert [e & 0xFFFF for e in history.entries] == [0x8210, 0x8100]


def test_stored_parameters_round_trip_and_a_corrupt_file_is_not_a_crash(tmp_path):
    store = stored_params.StoredParameters.load(tmp_path)
    assert store.save({(0x1017, 0): 250, (0x2040, 1): 2500}, stored_params.ALL)
    assert store.save({(0x1017, 0): 300}, stored_params.COMMUNICATION)  # keeps the application area
    again = stored_params.StoredParameters.load(tmp_path)
    assert again.objects == {(0x1017, 0): 300, (0x2040, 1): 2500}
    assert again.restore(stored_params.APPLICATION)
    assert stored_params.StoredParameters.load(tmp_path).objects == {(0x1017, 0): 300}
    (tmp_path / stored_params.FILE_NAME).write_text("{not json")
    broken = stored_params.StoredParameters.load(tmp_path)
    assert broken.objects == {} and stored_params.FILE_NAME in broken.error
    (tmp_path / stored_params.FILE_NAME).write_text(json.dumps({"objects": {"0x1017sub0": 1}}))
    assert stored_params.StoredParameters.load(tmp_path).objects == {(0x1017, 0): 1}
    assert not stored_params.StoredParameters.load(None).save({}, stored_params.ALL)
