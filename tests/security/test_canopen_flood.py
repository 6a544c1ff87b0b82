"""A flood of random CAN frames at the node (issue 17): it keeps answering, logs no traceback, sends one EMCY
per distinct error and keeps its fault history.

The node runs in a child process, the flood comes from a canopen master here over python-can-remote. Frames
go to random COB-IDs and, half of them, to the node's own (SDO, RPDO1, SYNC, LSS, the heartbeat consumer's,
NMT with wrong lengths), with random lengths 0-8 and random bytes. The duration is CANOPEN_FLOOD_S (default
3 s so `make test` stays fast; the issue's figure is 30 s: `CANOPEN_FLOOD_S=30 pytest -s tests/security/
test_canopen_flood.py` prints the numbers).
"""

from __future__ import annotations

import collections
import os
import random
import time

import can
import canopen

from gateway.faults import Fault
from gateway.fieldbus import emcy
from gateway.fieldbus.eds import eds_path
from tests.canbus import Recorder
from tests.fieldbus.test_canopen_cells import PROFILE as TWO_CELLS
from tests.fieldbus.test_canopen_cia301 import CONTROLLER_ID, NODE_ID, Cell, ChildNode, url  # noqa: F401 (url: fixture)

FLOOD_S = float(os.environ.get("CANOPEN_FLOOD_S", "3"))
OWN_COB_IDS = (0x600 + NODE_ID, 0x200 + NODE_ID, 0x080, 0x7E5, 0x700 + CONTROLLER_ID, 0x000)


def _frame(rng: random.Random) -> tuple[int, bytes]:
    if rng.random() < 0.5:
        cob_id = rng.choice(OWN_COB_IDS)
    else:
        cob_id = rng.randrange(0x001, 0x800)
    length = rng.randrange(0, 9)
    if cob_id == 0x000 and length == 2:
        length = 3  # a valid NMT command would legitimately stop or reset the node
    return cob_id, bytes(rng.randrange(256) for _ in range(length))


def test_a_flood_of_random_frames_leaves_the_node_answering_with_its_history(url, tmp_path):  # noqa: F811
    cell = Cell(url, tmp_path)
    try:
        for n, bits in enumerate([Fault.NO_FRAME, 0, Fault.CAMERA_TAMPERED], 1):
            cell.child.publish(counter=n, fault_bits=int(bits))
        time.sleep(0.2)
        history_before = [cell.node.sdo[0x1003][i].raw for i in (1, 2)]
        assert [h & 0xFFFF for h in history_before] == [0xFF04, 0x8100]
        cell.operational()
        rng = random.Random(17)
        sent = 0
        started = time.time()
        deadline = time.monotonic() + FLOOD_S
        while time.monotonic() < deadline:
            cell.send(*_frame(rng))
            sent += 1
            if sent % 200 == 0:
                time.sleep(0.05)  # about 4,000 frames/s: twice what a saturated 250 kbit/s bus carries
        elapsed = time.time() - started
        received = -1
        while (now := cell.child.call("stats")["frames_received"]) != received:  # the node has caught up
            received = now
            time.sleep(0.3)
        drained = time.time() - started - elapsed

        assert cell.node.sdo[0x1008].raw == "thermal-gateway"  # still answering
        beat = time.time()
        cell.recorder.wait(0x700 + NODE_ID, since=beat, timeout=3)
        stats = cell.child.call("stats")
        log_text = cell.child.log()
        emcys = [emcy.decode_payload(m.data) for m in cell.recorder.of(0x80 + NODE_ID, started)
                 if len(m.data) == 8]
        per_code = collections.Counter(m.code for m in emcys)
        history = [cell.node.sdo[0x1003][i].raw for i in range(1, cell.node.sdo[0x1003][0].raw + 1)]
        print(f"\nflood {elapsed:.1f} s (node caught up {drained:.1f} s later): {sent} frames sent ({sent / elapsed:.0f}/s), node received "
              f"{stats['frames_received']}, SDO requests {stats['sdo_requests']} (protocol errors "
              f"{stats['sdo_protocol_errors']}, aborts {stats['sdo_aborts']}), RPDO ok {stats['rpdo_received']} / "
              f"short {stats['rpdo_errors']}, SYNC {stats['sync_received']}, LSS {stats['lss_requests']}, "
              f"EMCY {dict((f'0x{c:04X}', n) for c, n in per_code.items())}, log lines {len(log_text.splitlines())} "
              f"({len(log_text)} bytes), history {[hex(h & 0xFFFF) for h in history]}")

        assert "Traceback" not in log_text
        assert stats["receive_errors"] == 0, stats["last_error"]
        assert all(n == 1 for n in per_code.values()), per_code  # one EMCY per distinct error
        assert history[-2:] == history_before  # the real faults were not pushed out
        assert len(log_text.splitlines()) <= 20 + 2 * FLOOD_S  # rate-limited: a line per kind per 10 s
    finally:
        cell.close()


def test_a_flood_at_two_local_nodes_leaves_both_answering_and_beating(url, tmp_path):  # noqa: F811
    """Several cells: the same flood at both nodes' own COB-IDs (and NMT to all with wrong lengths)."""
    ids = [c["canopen_node_id"] for c in TWO_CELLS["cells"]]
    profile = {**TWO_CELLS, "data_dir": str(tmp_path),
               "canopen": {**TWO_CELLS["canopen"], "interface": "remote", "channel": url}}
    network = canopen.Network(can.Bus(interface="remote", channel=url))
    network.NOTIFIER_CYCLE = 0.1
    recorder = Recorder(timeout=20)
    network.listeners.append(recorder)
    network.connect()
    nodes = [network.add_node(node_id, str(eds_path())) for node_id in ids]
    own = [cob for n in ids for cob in (0x600 + n, 0x200 + n)] + [0x080, 0x7E5, 0x000]
    since = time.time()
    child = ChildNode(profile, tmp_path / "node.log")
    try:
        for node_id in ids:
            recorder.wait(0x700 + node_id, lambda m: m.data[0] == 0x7F, since=since)
        network.send_message(0, b"\x01\x00")  # every node OPERATIONAL
        rng = random.Random(15)
        started, sent = time.time(), 0
        deadline = time.monotonic() + FLOOD_S
        while time.monotonic() < deadline:
            cob_id = rng.choice(own) if rng.random() < 0.5 else rng.randrange(0x001, 0x800)
            length = rng.randrange(0, 9)
            if cob_id == 0x000 and length == 2:
                length = 3  # a valid NMT command would legitimately stop or reset the nodes
            network.send_message(cob_id, bytes(rng.randrange(256) for _ in range(length)))
            sent += 1
            if sent % 200 == 0:
                time.sleep(0.05)
        received = -1
        while (now := child.call("stats")["frames_received"]) != received:  # the nodes have caught up
            received = now
            time.sleep(0.3)
        for node_id, node in zip(ids, nodes, strict=True):
            node.sdo.RESPONSE_TIMEOUT = 2.0
            assert node.sdo[0x1008].raw == "thermal-gateway"
            beat = time.time()
            recorder.wait(0x700 + node_id, lambda m: m.data[0] == 0x05, since=beat, timeout=3)
        per_node = child.call("stats")["nodes"]
        log_text = child.log()
        print(f"\nflood of two nodes: {sent} frames in {time.time() - started:.1f} s; "
              + "; ".join(f"node {s['node_id']}: SDO {s['sdo_requests']}, RPDO ok {s['rpdo_received']} / short "
                          f"{s['rpdo_errors']}, EMCY {s['emcy_sent']}" for s in per_node))
        assert [s["node_id"] for s in per_node] == ids
        assert all(s["receive_errors"] == 0 for s in per_node), [s["last_error"] for s in per_node]
        assert all(s["lss_requests"] == 0 for s in per_node)  # no LSS with several nodes
        assert "Traceback" not in log_text
        assert len(log_text.splitlines()) <= 2 * (20 + 2 * FLOOD_S)
    finally:
        child.close()
        network.disconnect()
