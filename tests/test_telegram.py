"""The status telegram codec: zero is safe, the CRC catches corruption, the counter wraps to 1."""

from __future__ import annotations

import struct
import zlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.telegram import (
    CRC_WORDS,
    REGISTER_COUNT,
    STATUS_BLOCK,
    Flag,
    SafetyState,
    Telegram,
    TelegramError,
    decode,
    next_counter,
    stop_telegram,
)

telegrams = st.builds(
    Telegram,
    state=st.sampled_from(list(SafetyState)),
    zone_clear_bits=st.integers(0, 0xFFFF),
    fault_bits=st.integers(0, 0xFFFF),
    counter=st.integers(1, 0xFFFF),
    people=st.integers(0, 0xFFFF),
    flags=st.integers(0, 0x1F),
    frame_age_ms=st.integers(0, 0xFFFF),
    processing_us=st.integers(0, 0xFFFF),
    profile_crc=st.integers(0, 0xFFFFFFFF),
    zone_people=st.lists(st.integers(0, 0xFFFF), min_size=16, max_size=16).map(tuple),
)


def test_an_all_zero_block_decodes_as_stop_with_nothing_clear():
    t = decode([0] * REGISTER_COUNT, check_crc=False)
    assert t.state == SafetyState.STOP
    assert t.zone_clear_bits == 0
    assert t.counter == 0  # "before the first telegram"


def test_an_all_zero_block_fails_its_crc():
    with pytest.raises(TelegramError, match="CRC"):
        decode([0] * REGISTER_COUNT)


def test_an_unknown_state_value_decodes_as_stop():
    words = Telegram(state=SafetyState.RUN).registers()
    words[0] = 7
    assert decode(words, check_crc=False).state == SafetyState.STOP


@settings(max_examples=200, deadline=None)
@given(telegrams)
def test_registers_round_trip(t):
    back = decode(t.registers())
    for f in STATUS_BLOCK:
        if f.name != "crc":
            assert getattr(back, f.name) == getattr(t, f.name), f.name


@settings(max_examples=300, deadline=None)
@given(telegrams, st.integers(0, REGISTER_COUNT - 1), st.integers(1, 0xFFFF))
def test_the_crc_catches_any_single_register_change(t, index, xor):
    words = t.registers()
    words[index] ^= xor
    with pytest.raises(TelegramError):
        decode(words)


def test_the_crc_is_zlib_crc32_of_the_big_endian_data_words_high_word_first():
    t = Telegram(state=SafetyState.SLOW, counter=5, zone_people=(1,) + (0,) * 15)
    words = t.registers()
    crc = zlib.crc32(struct.pack(">26H", *words[:CRC_WORDS]))
    assert words[26:] == [crc >> 16, crc & 0xFFFF]


def test_the_counter_wraps_from_65535_to_1_never_0():
    assert next_counter(0) == 1
    assert next_counter(1) == 2
    assert next_counter(65534) == 65535
    assert next_counter(65535) == 1


def test_values_saturate_instead_of_wrapping():
    t = Telegram(frame_age_ms=10**6, processing_us=10**7, people=70000)
    words = t.registers()
    assert words[6] == words[7] == words[4] == 0xFFFF


def test_a_short_block_is_an_error_not_a_crash():
    with pytest.raises(TelegramError, match="28"):
        decode([0] * 10)


def test_the_status_block_covers_every_register_once():
    covered = [a for f in STATUS_BLOCK for a in range(f.address, f.address + f.words)]
    assert covered == list(range(REGISTER_COUNT))


def test_a_stop_telegram_has_nothing_clear():
    t = stop_telegram("start-up", flags=int(Flag.WARMING_UP))
    assert t.state == SafetyState.STOP and t.zone_clear_bits == 0


def test_teaching_is_register_5_bit_5():
    assert int(Flag.TEACHING) == 1 << 5


def test_the_non_wire_fields_are_outside_the_registers_and_their_crc():
    base = Telegram(counter=7)
    other = Telegram(counter=7, teach_crc=0x12345678, active_zone_set=3, fence_counts=((1, 2),))
    assert base.registers() == other.registers()


def test_config_identity_is_the_profile_crc_without_a_taught_model_and_changes_with_one():
    from gateway.telegram import config_identity

    assert config_identity(0xCAFEBABE, None) == 0xCAFEBABE
    a = config_identity(0xCAFEBABE, b"\x01" * 32)
    b = config_identity(0xCAFEBABE, b"\x02" * 32)
    assert a == zlib.crc32(bytes.fromhex("cafebabe") + b"\x01" * 32)
    assert a != b and a != 0xCAFEBABE
