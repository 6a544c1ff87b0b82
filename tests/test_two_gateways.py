"""Two gateways' worth of unit ids and node ids, polled at once (issue #15, "Measured").

Two gateway processes (`python -m gateway run --profile`), each running profiles/demo-two-cameras.yaml (two
synthetic floor cameras, two cells) with its own Modbus port, unit ids and CANopen node ids, both nodes of
one python-can-remote bus on 127.0.0.1. While `mbpoll` polls every unit id of both gateways (one mbpoll
process per gateway, `-a` with both unit ids, run after run), a `canopen` master on the same bus watches
every node id's heartbeat and TPDO1. Every block has a valid CRC and advancing counters, every node is
operational with CRC-8-checked TPDO1s of its own node id, and no gateway answers the other's unit ids.
"""

from __future__ import annotations

import asyncio
import threading
import time
from pathlib import Path

import can
import canopen

from gateway.fieldbus import pdo
from gateway.fieldbus.eds import eds_path
from gateway.telegram import decode
from tests.canbus import Recorder
from tests.conftest import can_remote_server, free_port, require_tool
from tests.fieldbus.test_modbus import run
from tests.fieldbus.test_modbus_gateway import gateway_process, two_camera_profile
from tests.fieldbus.test_modbus_mbpoll import mbpoll, values_per_unit

GATEWAYS = {"gw-a": ((1, 2), (0x20, 0x21)), "gw-b": ((3, 4), (0x22, 0x23))}
POLLS = 6  # mbpoll runs per gateway (each reads every unit id of that gateway once)
OPERATIONAL, PRE_OPERATIONAL = 0x05, 0x7F


def test_two_gateways_worth_of_unit_ids_and_node_ids_are_polled_at_once(tmp_path: Path) -> None:
    require_tool("mbpoll")
    ports = {name: free_port() for name in GATEWAYS}
    nodes = [node for _units, ids in GATEWAYS.values() for node in ids]
    with can_remote_server("two") as url:
        profiles = {name: two_camera_profile(tmp_path, name, units=units, nodes=ids, modbus_port=ports[name],
                                             can_channel=url)
                    for name, (units, ids) in GATEWAYS.items()}
        bus = can.Bus(interface="remote", channel=url)
        network = canopen.Network(bus)
        network.NOTIFIER_CYCLE = 0.1
        recorder = Recorder(timeout=30)
        network.listeners.append(recorder)
        network.connect()
        try:
            with gateway_process(profiles["gw-a"]) as proc_a, gateway_process(profiles["gw-b"]) as proc_b:
                for node in nodes:  # each node boots (0x00) and is pre-operational (0x7F)
                    boot = recorder.wait(0x700 + node, lambda m: m.data[0] == 0x00)
                    recorder.wait(0x700 + node, lambda m: m.data[0] == PRE_OPERATIONAL, since=boot.timestamp)
                for node in nodes:
                    network.add_node(node, str(eds_path())).nmt.state = "OPERATIONAL"
                since = time.time()
                watched = watch_nodes(recorder, nodes, since)
                polls = run(poll_all(ports), timeout=120)
                watched.join(timeout=30)
                assert not watched.is_alive(), "the CANopen master did not see every node within 30 s"
                assert watched.result == {node: "ok" for node in nodes}
                for name, runs in polls.items():
                    units = GATEWAYS[name][0]
                    for unit in units:
                        counters = [r[unit] for r in runs]
                        assert counters == sorted(counters) and counters[-1] > counters[0], (name, unit, counters)
                assert proc_a.poll() is None and proc_b.poll() is None
                # neither gateway answers the other's unit ids: 0B
                for name, other in (("gw-a", "3"), ("gw-b", "1")):
                    status, _out, err = run(mbpoll(ports[name], "-a", other, "-t", "3", "-r", "0", "-c", "28"))
                    assert status != 0 and "Target device failed to respond" in err
        finally:
            network.disconnect()


async def poll_all(ports: dict[str, int]) -> dict[str, list[dict[int, int]]]:
    """POLLS mbpoll runs per gateway, both gateways at the same time; per run {unit id: counter} (CRC checked)."""
    async def poll(name: str) -> list[dict[int, int]]:
        units = GATEWAYS[name][0]
        runs = []
        for _ in range(POLLS):
            status, out, err = await mbpoll(ports[name], "-a", ",".join(map(str, units)), "-t", "3", "-r", "0",
                                            "-c", "28")
            assert status == 0, (name, err)
            per_unit = values_per_unit(out)
            assert sorted(per_unit) == list(units), out
            runs.append({unit: decode([per_unit[unit][i] & 0xFFFF for i in range(28)]).counter for unit in units})
            await asyncio.sleep(0.25)
        return runs

    results = await asyncio.gather(*(poll(name) for name in ports))
    return dict(zip(ports, results, strict=True))


class NodeWatch(threading.Thread):
    """The canopen master's side: every node's operational heartbeat and two TPDO1s of it with different
    counters and a valid CRC-8 of its own node id, after `since`."""

    def __init__(self, recorder: Recorder, nodes: list[int], since: float) -> None:
        super().__init__(daemon=True)
        self.recorder, self.nodes, self.since = recorder, nodes, since
        self.result: dict[int, str] = {}

    def run(self) -> None:
        for node in self.nodes:
            try:
                self.result[node] = self.check(node)
            except AssertionError as err:
                self.result[node] = str(err)

    def check(self, node: int) -> str:
        layout = pdo.read_map(canopen.import_od(str(eds_path()), node), "TPDO1", 0x1800, 0x1A00)
        self.recorder.wait(0x700 + node, lambda m: m.data[0] == OPERATIONAL, since=self.since)
        first = self.recorder.wait(0x180 + node, lambda m: counter(m) > 0, since=self.since, timeout=20)
        seen = counter(first)
        second = self.recorder.wait(0x180 + node, lambda m: counter(m) not in (0, seen), since=first.timestamp,
                                    timeout=20)
        if not all(pdo.check_ok(layout, m.data, node) for m in (first, second)):
            return f"bad CRC-8 in {first.data.hex()} / {second.data.hex()}"
        return "ok"


def counter(message: can.Message) -> int:
    """The telegram counter of a TPDO1 (bytes 5-6, little-endian)."""
    return int.from_bytes(message.data[5:7], "little")


def watch_nodes(recorder: Recorder, nodes: list[int], since: float) -> NodeWatch:
    watch = NodeWatch(recorder, nodes, since)
    watch.start()
    return watch
