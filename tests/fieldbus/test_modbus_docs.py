"""docs/modbus.md and the register map agree with the code: generated section, examples, CRC sketch."""

from __future__ import annotations

import asyncio
import re
import shlex
import struct
import subprocess
import sys
import typing
import zlib

import yaml

from gateway.faults import FAULTS
from gateway.fieldbus import register_map as rmap
from gateway.fieldbus.modbus import SUPPORTED_FUNCTIONS, ModbusPublisher
from gateway.profile import DetectorConfig, ModbusConfig, SafetyConfig
from gateway.telegram import REGISTER_COUNT, STATUS_BLOCK
from gateway.view import GatewayCommands
from tests.conftest import ROOT, require_tool
from tests.fieldbus.test_modbus import make_profile, run, serving, telegram

DOC = ROOT / "docs" / "modbus.md"


def doc_text() -> str:
    return DOC.read_text(encoding="utf-8")


def test_the_generated_register_map_in_docs_matches_the_code():
    section = rmap.generated_section(doc_text())
    assert section, f"{DOC} has no generated section"
    assert section == rmap.markdown(), (
        "docs/modbus.md is out of date: run `python -m gateway.fieldbus.register_map --update docs/modbus.md`")


def test_the_markdown_generator_runs_from_the_command_line():
    out = subprocess.run([sys.executable, "-m", "gateway.fieldbus.register_map", "--markdown"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60, check=True).stdout
    assert out == rmap.markdown()


def test_input_registers_are_the_status_block_of_the_telegram_codec():
    # registers 0-27 are the telegram as it has always been (PLC programs read exactly that block)
    assert [(p.address, p.size, p.name) for p in rmap.INPUT_REGISTERS[:len(STATUS_BLOCK)]] == \
        [(f.address, f.words, f.name) for f in STATUS_BLOCK]
    assert rmap.EXTRA_START == REGISTER_COUNT
    assert [(p.address, p.size, p.name) for p in rmap.INPUT_REGISTERS[len(STATUS_BLOCK):]] == [
        (28, 2, "teach_crc"), (30, 1, "active_zone_set"), (31, 1, "reserved_31"), (32, 32, "fence_counts"),
        (64, 128, "camera_health")]
    assert rmap.table_size(rmap.Table.INPUT_REGISTERS) == 192
    # the camera block: 8 words, no gap, no overlap
    assert [a for f in rmap.CAMERA_BLOCK for a in range(f.offset, f.offset + f.words)] == list(range(8))


def test_every_fault_has_its_discrete_input_and_its_row_in_the_docs():
    text = doc_text()
    for info in FAULTS:
        bit = int(info.fault).bit_length() - 1
        assert rmap.DISCRETE_INPUTS[16 + bit].name == f"fault_{info.fault.name.lower()}"
        assert info.meaning in text


def test_only_the_command_addresses_are_writable():
    writable = {(p.table, p.address) for points in rmap.TABLES.values() for p in points if p.writable}
    assert writable == {(rmap.Table.COILS, 0), (rmap.Table.COILS, 1), (rmap.Table.COILS, 2), (rmap.Table.COILS, 3),
                        (rmap.Table.HOLDING_REGISTERS, 0), (rmap.Table.HOLDING_REGISTERS, 1)}


def test_points_of_a_table_do_not_overlap_and_leave_no_gap():
    for table, points in rmap.TABLES.items():
        addresses = [a for p in points for a in p.addresses]
        assert addresses == list(range(rmap.table_size(table))), table


def test_configuration_codes_cover_every_choice_of_the_profile_schema():
    assert set(rmap.DETECTOR_CODES) == set(typing.get_args(DetectorConfig.model_fields["kind"].annotation))
    assert set(rmap.RESTART_CODES) == set(typing.get_args(SafetyConfig.model_fields["restart"].annotation))
    assert 0 not in rmap.DETECTOR_CODES.values() and 0 not in rmap.RESTART_CODES.values()


def test_holding_values_fill_the_table_and_saturate_long_times():
    profile = make_profile().model_copy(deep=True)
    profile.safety.__dict__["plc_watchdog_s"] = 100.0  # beyond the schema's bound: the read-back saturates
    values = rmap.holding_values(profile)
    assert len(values) == rmap.table_size(rmap.Table.HOLDING_REGISTERS)
    assert all(0 <= v <= 0xFFFF for v in values)
    assert values[12] == 0xFFFF


def test_the_documented_function_codes_are_the_served_ones():
    paragraph = re.search(r"\*\*Function codes\.\*\*(.*?)\n\n", doc_text(), re.S)
    assert paragraph
    documented = [int(n) for n in re.findall(r"(\d+)(?:/14)? (?:read|write)", paragraph.group(1))]
    assert sorted(documented) == sorted(SUPPORTED_FUNCTIONS)


def test_every_stats_counter_is_documented():
    text = doc_text()
    stats = ModbusPublisher(make_profile(), GatewayCommands()).stats()
    for key in stats.as_dict():
        assert f"`{key}`" in text, key


def test_the_documented_mbpoll_command_lines_work_against_the_server():
    exe = require_tool("mbpoll")
    block = re.search(r"```sh\n(.*?)```", doc_text(), re.S)
    assert block
    commands = [shlex.split(line) for line in block.group(1).splitlines() if line.startswith("mbpoll ")]
    assert len(commands) >= 6

    async def scenario():
        async with serving() as (pub, inbox, _events):
            pub.publish(telegram(3))
            for argv in commands:
                argv = [exe, *argv[1:]]
                argv[argv.index("-p") + 1] = str(pub.port)
                if "-l" in argv:  # the continuous example: poll once here
                    i = argv.index("-l")
                    argv[i:i + 2] = ["-1"]
                proc = await asyncio.create_subprocess_exec(*argv, stdout=asyncio.subprocess.PIPE,
                                                            stderr=asyncio.subprocess.PIPE)
                _out, err = await asyncio.wait_for(proc.communicate(), 20)
                assert proc.returncode == 0, (argv, err.decode())
            cmds = inbox.take()
            assert cmds.reset and cmds.plc_lifesign == 1234 and cmds.zone_set == 0
    run(scenario(), timeout=60)


def bitwise_crc32(words: list[int]) -> int:
    """The CRC function of the Structured Text sketch in docs/modbus.md, step for step."""
    crc = 0xFFFFFFFF
    for word in words:
        for octet in (word >> 8, word & 0xFF):
            crc ^= octet
            for _ in range(8):
                crc = (crc >> 1) ^ 0xEDB88320 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


def test_the_plc_sketch_crc_is_the_telegram_crc():
    assert "16#EDB88320" in doc_text()
    for t in (telegram(1), telegram(65535, people=3, zone_people=(1, 2) + (0,) * 14)):
        regs = t.registers()
        assert bitwise_crc32(regs[:26]) == (regs[26] << 16) | regs[27]
        assert bitwise_crc32(regs[:26]) == zlib.crc32(struct.pack(">26H", *regs[:26]))


def test_the_documented_profile_defaults_are_the_schema_defaults():
    config = ModbusConfig()
    rows = re.findall(r"^\| `modbus\.(\w+)` \| `([^`]*)` \|", doc_text(), re.M)
    assert len(rows) >= 7
    for key, documented in rows:
        assert yaml.safe_load(documented) == getattr(config, key), key
