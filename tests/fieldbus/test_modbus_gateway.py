"""Modbus of a real gateway process running a profile of two cameras and two cells (issue #15).

`python -m gateway run --profile` with profiles/demo-two-cameras.yaml (synthetic floor cameras, real time)
in a child process; pymodbus and mbpoll read each unit id's block (CRC checked), a write to one unit acts
on that cell only, a unit id without a cell gets 0B, FC 43 names the cell of each unit, and the camera
stream-health blocks fill as the cameras run. `gateway_process` and `two_camera_profile` are also used by
tests/test_two_gateways.py.
"""

from __future__ import annotations

import asyncio
import contextlib
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import yaml

from gateway.faults import Fault
from gateway.fieldbus import register_map as rmap
from gateway.telegram import decode
from tests.conftest import ROOT, free_port, modbus_client
from tests.fieldbus.test_modbus import run
from tests.fieldbus.test_modbus_mbpoll import mbpoll, values_per_unit

DEMO = ROOT / "profiles" / "demo-two-cameras.yaml"


def two_camera_profile(tmp_path: Path, name: str, *, units: Sequence[int], nodes: Sequence[int],
                       modbus_port: int, can_channel: str | None = None) -> Path:
    """profiles/demo-two-cameras.yaml as gateway `name`: its two cells on `units` and `nodes`, Modbus on
    `modbus_port`, CANopen on the python-can-remote bus `can_channel` (off when None), files in tmp_path."""
    data = yaml.safe_load(DEMO.read_text(encoding="utf-8"))
    data["name"] = name
    data["data_dir"] = str(tmp_path / name)
    for cell, unit, node in zip(data["cells"], units, nodes, strict=True):
        cell["modbus_unit_id"], cell["canopen_node_id"] = unit, node
    data["modbus"] = {"host": "127.0.0.1", "port": modbus_port}
    data["canopen"] = ({"enabled": True, "interface": "remote", "channel": can_channel, "store_parameters": False}
                       if can_channel else {"enabled": False})
    data["web"] = {"enabled": False}
    data["logging"] = {"event_log": ""}
    (tmp_path / name).mkdir(exist_ok=True)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@contextlib.contextmanager
def gateway_process(profile: Path, seconds: float = 60) -> Iterator[subprocess.Popen[str]]:
    """`python -m gateway run --profile PROFILE` in a child process; SIGTERM (exit 0 expected) afterwards."""
    proc = subprocess.Popen([sys.executable, "-m", "gateway", "run", "--profile", str(profile),
                             "--seconds", str(seconds)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        yield proc
        proc.terminate()
        _out, err = proc.communicate(timeout=20)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)


async def until(predicate, what: str, timeout: float = 20.0, proc: subprocess.Popen[str] | None = None):
    """Poll the coroutine function `predicate` until it returns a true value (which is returned)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the gateway exited ({proc.returncode}): {proc.stderr.read() if proc.stderr else ''}")
        value = await predicate()
        if value:
            return value
        await asyncio.sleep(0.05)
    raise AssertionError(f"not within {timeout} s: {what}")


def test_a_gateway_of_two_cells_answers_each_unit_id_with_its_cell(tmp_path):
    port = free_port()
    profile = two_camera_profile(tmp_path, "gw", units=(1, 2), nodes=(0x20, 0x21), modbus_port=port)

    async def scenario(proc):
        c = await modbus_client(port, timeout=2, retries=0)
        try:
            async def blocks():
                out = {}
                for unit in (1, 2):
                    rr = await c.read_input_registers(0, count=28, device_id=unit)
                    if rr.isError() or rr.registers[3] == 0:
                        return None
                    out[unit] = decode(rr.registers)  # the CRC checks
                return out

            first = await until(blocks, "a telegram on both unit ids", proc=proc)
            later = await until(lambda: _advanced(blocks, first), "both counters advance", proc=proc)
            assert all(later[u].counter != first[u].counter for u in (1, 2))
            # a unit id without a cell, and 0/255 with two cells: 0B
            for unit in (3, 255):
                rr = await c.read_input_registers(0, count=28, device_id=unit)
                assert rr.isError() and rr.exception_code == 0x0B
            # FC 43 per unit: the cell's name
            for unit, cell in ((1, "robot-cell"), (2, "loading")):
                info = await c.read_device_information(read_code=2, device_id=unit)
                assert info.information[6] == f"gw.{cell}".encode()
            # the holding read-back per cell: unit id, zone count and roles
            for unit, zones, protective, warning in ((1, 2, 0b01, 0b10), (2, 1, 0b1, 0)):
                regs = (await c.read_holding_registers(0, count=19, device_id=unit)).registers
                assert (regs[14], regs[3], regs[4], regs[5], regs[18]) == (unit, zones, protective, warning,
                                                                           rmap.MAP_VERSION)
            # a write to unit 2 acts on cell 'loading' only: zone set 1 does not exist there -> 03 and
            # CONFIG_ERROR (STOP) in its telegram, none in the other cell's
            bad = await c.write_register(1, 1, device_id=2)
            assert bad.isError() and bad.exception_code == 3

            async def config_error():
                faults = {}
                for unit in (1, 2):
                    faults[unit] = decode((await c.read_input_registers(0, count=28, device_id=unit)).registers)
                return faults if faults[2].fault_bits & Fault.CONFIG_ERROR else None

            faults = await until(config_error, "CONFIG_ERROR in cell 'loading'", proc=proc)
            assert not faults[1].fault_bits & Fault.CONFIG_ERROR
            assert not (await c.write_register(1, 0, device_id=2)).isError()  # a valid set again
            # the cameras' stream health, the same on both unit ids: left covers both cells, right the robot cell
            async def cameras():
                regs = (await c.read_input_registers(64, count=16, device_id=1)).registers
                return regs if regs[4] or regs[5] else None  # camera 0 has frames
            regs = await until(cameras, "frames of camera 0 in its block", proc=proc)
            assert regs[0] & rmap.CAMERA_PRESENT and regs[8] & rmap.CAMERA_PRESENT
            assert (regs[7], regs[15]) == (0b11, 0b01)
            other = (await c.read_input_registers(64, count=16, device_id=2)).registers
            assert other[0] & rmap.CAMERA_PRESENT and (other[7], other[15]) == (0b11, 0b01)
            assert (await c.read_input_registers(80, count=112, device_id=2)).registers == [0] * 112
        finally:
            c.close()
        # mbpoll, a second master, polls both unit ids in one run (-a 1,2): CRC-valid blocks of both cells
        status, out, err = await mbpoll(port, "-a", "1,2", "-t", "3", "-r", "0", "-c", "28")
        assert status == 0, err
        units = values_per_unit(out)
        assert sorted(units) == [1, 2]
        for values in units.values():
            assert decode([values[i] & 0xFFFF for i in range(28)]).counter > 0

    with gateway_process(profile) as proc:
        run(scenario(proc), timeout=90)


async def _advanced(blocks, first):
    now = await blocks()
    if now and all(now[u].counter != first[u].counter for u in first):
        return now
    return None
