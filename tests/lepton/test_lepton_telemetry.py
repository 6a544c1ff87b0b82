"""Telemetry rows: located in the frame as the PureThermal firmware puts them, decoded field by field."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.lepton.telemetry import (
    FFC_COMPLETE,
    FFC_IMMINENT,
    FFC_IN_PROGRESS,
    TelemetryError,
    decode_telemetry,
    encode_telemetry,
    footer_rows,
    gain_mode,
    split_frame,
    with_footer,
)


def hand_made_words() -> np.ndarray:
    """240 words written at the datasheet's offsets directly (not through encode_telemetry)."""
    w = np.zeros(240, dtype=np.uint16)
    w[1], w[2] = 0x5678, 0x0012  # uptime 0x00125678 ms, LSW first
    status = (1 << 3) | (FFC_IN_PROGRESS << 4) | (1 << 15) | (1 << 20)
    w[3], w[4] = status & 0xFFFF, status >> 16
    w[20], w[21] = 0x0001, 0x0002  # frame counter 0x00020001
    w[24] = 30815  # FPA 308.15 K = 35.00 °C
    w[30], w[31] = 0x4240, 0x000F  # last FFC at 1,000,000 ms
    w[160 + 5] = 1  # row C gain mode: low
    w[160 + 48] = 1  # TLinear on
    w[160 + 49] = 1  # resolution 0.01
    return w


def test_every_field_is_decoded_from_its_datasheet_word():
    t = decode_telemetry(hand_made_words())
    assert t.uptime_ms == 0x00125678
    assert t.frame_counter == 0x00020001
    assert t.fpa_temp_c == pytest.approx(35.0)
    assert t.ffc_state == FFC_IN_PROGRESS
    assert t.ffc_desired is True
    assert t.shutter_lockout is True
    assert t.overheat is True
    assert t.last_ffc_ms == 1_000_000
    assert t.tlinear_enabled is True
    assert t.tlinear_resolution == 0.01
    assert gain_mode(hand_made_words()) == "low"


def test_status_bits_are_independent():
    w = hand_made_words()
    w[3], w[4] = FFC_IMMINENT << 4, 0
    t = decode_telemetry(w)
    assert (t.ffc_state, t.ffc_desired, t.shutter_lockout, t.overheat) == (FFC_IMMINENT, False, False, False)


def test_tlinear_off_and_coarse_resolution_are_reported():
    w = hand_made_words()
    w[160 + 48], w[160 + 49] = 0, 0
    t = decode_telemetry(w)
    assert t.tlinear_enabled is False and t.tlinear_resolution == 0.1


def test_encoder_and_decoder_agree():
    words = encode_telemetry(frame_counter=123456789, uptime_ms=987654321, fpa_temp_c=31.5, ffc_state=FFC_COMPLETE,
                             ffc_desired=True, last_ffc_ms=42, overheat=True)
    t = decode_telemetry(words)
    assert (t.frame_counter, t.uptime_ms, t.ffc_state, t.ffc_desired, t.last_ffc_ms, t.overheat) == \
        (123456789, 987654321, FFC_COMPLETE, True, 42, True)
    assert t.fpa_temp_c == pytest.approx(31.5)


def test_rows_a_b_c_sit_where_the_firmware_puts_them_in_160x122():
    image = np.full((120, 160), 29315, dtype=np.uint16)
    raw = with_footer(image, hand_made_words())
    assert raw.shape == (122, 160)
    assert raw[-2, 20] == 0x0001 and raw[-2, 24] == 30815  # row A = raw[-2, :80]
    assert raw[-1, 48] == 1  # row C = raw[-1, :80]
    img, words = split_frame(raw, footer_rows(160, 122))
    assert img.shape == (120, 160) and np.array_equal(img, image)
    assert np.array_equal(words, hand_made_words())
    assert np.array_equal(words[80:160], raw[-2, 80:])  # row B = raw[-2, 80:]


def test_80_wide_frames_carry_three_telemetry_rows():
    assert footer_rows(80, 63) == 3
    raw = with_footer(np.zeros((60, 80), dtype=np.uint16), hand_made_words())
    img, words = split_frame(raw, 3)
    assert img.shape == (60, 80) and decode_telemetry(words).frame_counter == 0x00020001


def test_formats_without_telemetry_have_no_footer():
    assert footer_rows(160, 120) == 0 and footer_rows(80, 60) == 0
    raw = np.zeros((120, 160), dtype=np.uint16)
    img, words = split_frame(raw, 0)
    assert img is raw and words is None


def test_too_few_words_is_a_clear_error():
    with pytest.raises(TelemetryError, match="240"):
        decode_telemetry(np.zeros(100, dtype=np.uint16))
