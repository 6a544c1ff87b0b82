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

from gateway.faults import Fault
from gateway.fieldbus import emcy
from tests.fieldbus.test_canopen_cia301 import CONTROLLER_ID, NODE_ID, Cell, url  # noqa: F401 (url is a fixture)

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
