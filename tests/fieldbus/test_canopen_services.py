"""NMT, heartbeat, EMCY and PDO services of the CANopen node, as pure code (time is a parameter)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gateway.faults import FAULT_INFO, Fault, error_register
from gateway.fieldbus import emcy, heartbeat, nmt, pdo, srdo
from gateway.fieldbus.eds import load_object_dictionary
from gateway.fieldbus.nmt import NmtCommand, NmtState

TPDO1 = pdo.read_map(load_object_dictionary(0x20), "TPDO1", 0x1800, 0x1A00)


# --- NMT -----------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("state", "command", "after"), [
    (NmtState.PRE_OPERATIONAL, NmtCommand.START, NmtState.OPERATIONAL),
    (NmtState.OPERATIONAL, NmtCommand.STOP, NmtState.STOPPED),
    (NmtState.STOPPED, NmtCommand.ENTER_PRE_OPERATIONAL, NmtState.PRE_OPERATIONAL),
    (NmtState.STOPPED, NmtCommand.START, NmtState.OPERATIONAL),
    (NmtState.OPERATIONAL, NmtCommand.RESET_COMMUNICATION, NmtState.INITIALISING),
    (NmtState.STOPPED, NmtCommand.RESET_NODE, NmtState.INITIALISING),
])
def test_nmt_commands_move_the_state_as_cia301_says(state, command, after):
    assert nmt.apply(state, command).state == after


def test_a_reset_ends_in_pre_operational_only_after_boot_up():
    t = nmt.apply(NmtState.OPERATIONAL, NmtCommand.RESET_NODE)
    assert t.reset == nmt.Reset.NODE and t.state == NmtState.INITIALISING
    assert nmt.booted(t.state).state == NmtState.PRE_OPERATIONAL
    assert nmt.apply(NmtState.OPERATIONAL, NmtCommand.RESET_COMMUNICATION).reset == nmt.Reset.COMMUNICATION


def test_nmt_frames_for_other_nodes_or_of_the_wrong_length_are_ignored():
    assert nmt.parse_command(b"\x01\x20", 0x20) == NmtCommand.START
    assert nmt.parse_command(b"\x01\x00", 0x20) == NmtCommand.START  # broadcast
    assert nmt.parse_command(b"\x01\x21", 0x20) is None
    assert nmt.parse_command(b"\x01", 0x20) is None
    assert nmt.parse_command(b"\x01\x20\x00", 0x20) is None
    assert nmt.parse_command(b"\x55\x20", 0x20) is None


def test_services_per_state():
    assert not nmt.sdo_allowed(NmtState.STOPPED) and nmt.sdo_allowed(NmtState.PRE_OPERATIONAL)
    assert nmt.pdo_allowed(NmtState.OPERATIONAL)
    assert not any(nmt.pdo_allowed(s) for s in (NmtState.PRE_OPERATIONAL, NmtState.STOPPED, NmtState.INITIALISING))
    assert not nmt.emcy_allowed(NmtState.STOPPED)


# --- heartbeat -----------------------------------------------------------------------------------------

def test_heartbeat_beats_on_a_grid_and_resumes_after_a_stall():
    s = heartbeat.HeartbeatSchedule(0.1)
    s.restart(10.0)
    assert not s.due(10.05) and s.due(10.1)
    s.sent(10.103)
    assert s.next_t == pytest.approx(10.2)  # jitter does not accumulate
    s.sent(10.9)  # the loop stalled: no burst of beats to catch up
    assert s.next_t == pytest.approx(11.0)
    off = heartbeat.HeartbeatSchedule(0.0)
    off.restart(0.0)
    assert off.next_t is None and not off.due(100.0)


def _beats(schedule: heartbeat.HeartbeatSchedule, start: float, end: float, step: float = 0.001) -> list[float]:
    """When a heartbeat loop woken every `step` s of virtual time sends."""
    sent, n = [], 0
    while (now := start + n * step) < end:
        if schedule.due(now):
            sent.append(now)
            schedule.sent(now)
        n += 1
    return sent


def test_a_written_0x1017_period_takes_effect_from_the_write_on_virtual_time():
    """What the node does on a write of 0x1017 (a new schedule started at the write), on virtual time:
    tests/fieldbus/test_canopen.py proves the same once in real time over the bus."""
    s = heartbeat.HeartbeatSchedule(0.1)
    s.restart(0.0)
    before = _beats(s, 0.0, 2.0)
    assert len(before) == 19 and all(b - a == pytest.approx(0.1, abs=0.0011) for a, b in zip(before, before[1:], strict=False))
    s = heartbeat.HeartbeatSchedule(0.05)  # 0x1017 = 50 written at t = 2.0
    s.restart(2.0)
    after = _beats(s, 2.0, 2.6)
    assert after[0] == pytest.approx(2.05, abs=0.0011) and len(after) == 11
    assert all(b - a == pytest.approx(0.05, abs=0.0011) for a, b in zip(after, after[1:], strict=False))
    s = heartbeat.HeartbeatSchedule(0.0)  # 0x1017 = 0: no heartbeat at all
    s.restart(2.6)
    assert _beats(s, 2.6, 3.0) == []


def test_consumer_is_lost_after_its_timeout_and_found_again():
    c = heartbeat.HeartbeatConsumer(1, 0.2)
    c.arm(0.0)
    assert not c.check(0.19)
    assert c.check(0.21) and c.lost
    assert not c.check(0.5)  # reported once per loss
    assert c.heard(0.6) and not c.lost
    assert not c.check(0.79) and c.check(0.81)


def test_consumer_entry_round_trips_and_zero_disables():
    assert heartbeat.encode_consumer_entry(1, 300) == 0x0001012C
    assert heartbeat.decode_consumer_entry(0x0001012C) == (1, 300)
    assert heartbeat.decode_consumer_entry(0) == (0, 0)
    assert not heartbeat.HeartbeatConsumer(0, 0.0).enabled


# --- EMCY ----------------------------------------------------------------------------------------------

def test_a_raised_fault_gives_its_code_and_register():
    [m] = emcy.fault_change_messages(0, Fault.NO_FRAME)
    assert m.code == FAULT_INFO[Fault.NO_FRAME].emcy_code
    assert m.register == error_register(Fault.NO_FRAME)
    assert emcy.decode_payload(m.payload()) == m and len(m.payload()) == 8


def test_clearing_sends_an_error_reset_first_then_the_new_faults():
    old, new = int(Fault.NO_FRAME | Fault.FFC_BLIND), int(Fault.NO_FRAME | Fault.CAMERA_TAMPERED)
    reset, raised = emcy.fault_change_messages(old, new)
    assert reset.code == emcy.ERROR_RESET and reset.register == error_register(Fault.NO_FRAME)
    assert reset.changed_bits == Fault.FFC_BLIND
    assert raised.code == FAULT_INFO[Fault.CAMERA_TAMPERED].emcy_code
    [all_clear] = emcy.fault_change_messages(new, 0)
    assert all_clear.code == 0 and all_clear.register == 0
    assert emcy.fault_change_messages(new, new) == []


def test_error_history_keeps_eight_newest_first_and_skips_resets():
    h = emcy.ErrorHistory()
    for n in range(10):
        h.record(emcy.EmcyMessage(0x1000 + n, 1, n))
    h.record(emcy.EmcyMessage(emcy.ERROR_RESET, 0))
    assert len(h) == 8
    assert h.entry(1) == (9 << 16) | 0x1009
    assert h.entry(8) == (2 << 16) | 0x1002
    assert h.entry(9) is None and h.entry(0) is None
    h.clear()
    assert len(h) == 0


# --- PDO -----------------------------------------------------------------------------------------------

def test_crc8_is_sae_j1850():
    assert pdo.crc8(b"123456789") == 0x4B


def test_an_all_zero_tpdo1_fails_its_check():
    assert not pdo.check_ok(TPDO1, bytes(8), 0x20)


@given(st.integers(0, 2), st.integers(0, 0xFFFF), st.integers(0, 0xFFFF), st.integers(0, 0xFFFF),
       st.integers(0, 63), st.integers(0, 7))
def test_every_single_bit_flip_in_tpdo1_is_detected(state, clear, faults, counter, byte, bit):
    values = {(0x2000, 0): state, (0x2001, 0): clear, (0x2002, 0): faults, (0x2003, 0): counter}
    data = pdo.pack(TPDO1, lambda i, s: values[(i, s)], 0x20)
    assert pdo.check_ok(TPDO1, data, 0x20)
    assert {k: v for k, v in pdo.unpack(TPDO1, data).items() if k in values} == values
    flipped = bytearray(data)
    flipped[byte % 8] ^= 1 << bit
    assert not pdo.check_ok(TPDO1, flipped, 0x20)


def test_unpack_refuses_a_short_frame():
    with pytest.raises(ValueError, match="needs 8"):
        pdo.unpack(TPDO1, bytes(3))


def test_transmit_timer_respects_inhibit_and_event_time():
    t = pdo.TransmitTimer(inhibit_s=0.01, event_s=0.1)
    t.change()
    assert t.due(0.0)
    t.sent(0.0)
    t.change()
    assert not t.due(0.005) and t.next_wake(0.005) == pytest.approx(0.01)
    assert t.due(0.01)
    t.sent(0.01)
    assert not t.due(0.1) and t.due(0.11)  # the event timer, with nothing new
    assert t.next_wake(0.05) == pytest.approx(0.11)
    quiet = pdo.TransmitTimer(inhibit_s=0.0, event_s=0.0)
    quiet.sent(0.0)
    assert not quiet.due(100.0) and quiet.next_wake(100.0) is None


# --- SRDO-like safety telegram ---------------------------------------------------------------------------

SRDO1 = srdo.read_map(load_object_dictionary(0x20))


def test_srdo_frames_are_the_data_and_its_bitwise_inverse():
    values = {(0x2000, 0): 2, (0x2001, 0): 0x0003, (0x2002, 0): 0, (0x2003, 0): 0x1234}
    normal, inverted = srdo.frames(SRDO1, lambda i, s: values[(i, s)], 0x20)
    assert normal == bytes([2, 3, 0, 0, 0, 0x34, 0x12])
    assert inverted == bytes(b ^ 0xFF for b in normal)


def test_srdo_check_accepts_a_pair_within_srvt_and_refuses_the_rest():
    c = srdo.SrdoCheck(sct_s=0.1, srvt_s=0.02)
    assert c.stale(0.0)
    c.on_normal(b"\x02\x03", 1.000)
    assert c.on_inverted(b"\xfd\xfc", 1.005) == b"\x02\x03" and not c.stale(1.05)
    assert c.stale(1.2)  # safeguard cycle time exceeded
    c.on_normal(b"\x02\x03", 2.000)
    assert c.on_inverted(b"\xfd\xfc", 2.030) is None and "SRVT" in c.last_error
    c.on_normal(b"\x02\x03", 3.000)
    assert c.on_inverted(b"\xfd\xfd", 3.001) is None and "inverse" in c.last_error
    assert c.on_inverted(b"\xfd\xfc", 3.002) is None  # no normal frame before it
    assert c.errors == 3
