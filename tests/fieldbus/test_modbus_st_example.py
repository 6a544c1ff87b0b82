"""The Structured Text example of docs/modbus.md, ported line by line to Python and run against the live server.

No IEC 61131-3 compiler installs here, so the program's logic is checked this way: `GatewayWatch.cycle` is
the ST program statement for statement (the ST line in each comment), `crc32_words` its CRC function, and
`ReadBlock` behaves like a PLCopen-style `MB_ReadInputRegisters` (one read per rising edge of Execute; Done or
Error while Execute stays TRUE; Busy in between) over a real pymodbus client. PLC time is virtual (10 ms per
cycle); each read completes within the cycle it started in, so nothing here depends on the machine's speed.
"""

from __future__ import annotations

import asyncio
import re

from pymodbus.client import AsyncModbusTcpClient

from gateway.telegram import SafetyState, Telegram, next_counter
from tests.conftest import ROOT
from tests.fieldbus.test_modbus import run, serving

DOC = ROOT / "docs" / "modbus.md"
CYCLE_S = 0.010  # the PLC cycle


def st_program() -> str:
    block = re.search(r"```iecst\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert block, "docs/modbus.md has no iecst block"
    return block.group(1)


def test_the_documented_program_is_the_one_ported_here():
    st = st_program()
    assert re.search(r"\bbit\b", st, re.I) is None  # BIT is a type name in CODESYS/TwinCAT
    assert "readBlock(Execute := execute, Data := regs);" in st  # not a constant TRUE
    assert st.count("execute := FALSE;") == 2 and st.count("execute := TRUE;") == 1
    timer = re.search(r"sinceChange\(IN := TRUE, PT := T#(\d+)MS\);\s*\(\*\s*(\d+) ms", st)
    assert timer and timer.group(1) == timer.group(2) == str(int(GatewayWatch.PT_S * 1000))
    for line in ("IF readBlock.Done THEN", "ELSIF readBlock.Error THEN", "ELSIF NOT readBlock.Busy THEN",
                 "lastCounter := regs[3];", "sinceChange(IN := FALSE);",
                 "robotStop  := NOT permitSlow;",
                 "IF (crc AND 16#1) <> 0 THEN crc := SHR(crc, 1) XOR 16#EDB88320; ELSE crc := SHR(crc, 1); END_IF;"):
        assert line in st, line


def crc32_words(words: list[int], n: int) -> int:
    """FUNCTION CRC32_WORDS, statement for statement."""
    crc = 0xFFFFFFFF  # crc : DWORD := 16#FFFFFFFF
    for i in range(n):  # FOR i := 0 TO n - 1 DO
        for half in range(2):  # FOR half := 0 TO 1 DO
            octet = (words[i] >> 8) if half == 0 else (words[i] & 0xFF)  # IF half = 0 THEN octet := SHR(...
            crc ^= octet  # crc := crc XOR WORD_TO_DWORD(octet);
            for _k in range(8):  # FOR k := 0 TO 7 DO
                crc = ((crc >> 1) ^ 0xEDB88320) if crc & 1 else crc >> 1  # IF (crc AND 16#1) <> 0 THEN ...
    return crc ^ 0xFFFFFFFF  # CRC32_WORDS := crc XOR 16#FFFFFFFF;


class Ton:
    """IEC 61131-3 TON: Q rises when IN has been TRUE for PT; IN = FALSE resets it."""

    def __init__(self, clock) -> None:
        self.clock = clock
        self.start: float | None = None
        self.q = False

    def __call__(self, in_: bool, pt: float | None = None) -> None:
        if not in_:
            self.start, self.q = None, False
            return
        if self.start is None:
            self.start = self.clock()
        self.q = pt is not None and self.clock() - self.start >= pt


class ReadBlock:
    """A PLCopen-style MB_ReadInputRegisters (unit 1, address 0, quantity 28) over pymodbus."""

    def __init__(self, client: AsyncModbusTcpClient) -> None:
        self.client = client
        self.done = self.error = self.busy = False
        self._last_execute = False
        self._task: asyncio.Task | None = None
        self.reads = 0  # rising edges that started a read

    async def __call__(self, execute: bool, data: list[int]) -> None:
        if execute and not self._last_execute and not self.busy:  # rising edge: start one read
            self.done = self.error = False
            self.busy = True
            self.reads += 1
            self._task = asyncio.create_task(self.client.read_input_registers(0, count=28, device_id=1))
        self._last_execute = execute
        if self._task is not None:
            await asyncio.wait({self._task})  # completes within this cycle (see the module docstring)
            try:
                rr = self._task.result()
                ok = not rr.isError() and len(rr.registers) == 28
            except Exception:
                ok = False
            if ok:
                data[:] = rr.registers
            self.busy, self.done, self.error = False, ok, not ok
            self._task = None
        elif not execute:  # PLCopen: the outputs reset when Execute is FALSE
            self.done = self.error = False


class GatewayWatch:
    """PROGRAM GatewayWatch, statement for statement; `old=True` is the previous example (Execute := TRUE)."""

    PT_S = 0.5  # T#500MS

    def __init__(self, client: AsyncModbusTcpClient, clock, old: bool = False) -> None:
        self.read_block = ReadBlock(client)
        self.regs = [0] * 28
        self.execute = False
        self.last_counter = 0
        self.since_change = Ton(clock)
        self.telegram_ok = False
        self.permit_run = self.permit_slow = False
        self.robot_stop = True
        self.old = old
        self.counters_seen: list[int] = []  # (test instrumentation, not in the ST program)
        self.last_change_t = 0.0
        self.clock = clock

    async def cycle(self) -> None:
        regs = self.regs
        await self.read_block(True if self.old else self.execute, regs)  # readBlock(Execute := execute, ...);
        if self.read_block.done:  # IF readBlock.Done THEN
            self.telegram_ok = (crc32_words(regs, 26) == ((regs[26] << 16) | regs[27])) and regs[3] != 0
            if self.telegram_ok and regs[3] != self.last_counter:  # IF telegramOk AND (regs[3] <> lastCounter)
                self.last_counter = regs[3]  # lastCounter := regs[3];
                self.counters_seen.append(regs[3])
                self.last_change_t = self.clock()
                self.since_change(False)  # sinceChange(IN := FALSE);
            self.execute = False  # execute := FALSE;
        elif self.read_block.error:  # ELSIF readBlock.Error THEN
            self.telegram_ok = False  # telegramOk := FALSE;
            self.execute = False  # execute := FALSE;
        elif not self.read_block.busy:  # ELSIF NOT readBlock.Busy THEN
            self.execute = True  # execute := TRUE;
        self.since_change(True, self.PT_S)  # sinceChange(IN := TRUE, PT := T#500MS);
        ok = self.telegram_ok and not self.since_change.q and regs[2] == 0
        self.permit_run = ok and regs[0] == 2  # permitRun := ...
        self.permit_slow = ok and regs[0] in (1, 2)  # permitSlow := ...
        self.robot_stop = not self.permit_slow  # robotStop := NOT permitSlow;


def run_telegram(counter: int, state: SafetyState = SafetyState.RUN) -> Telegram:
    return Telegram(state=state, counter=counter, zone_clear_bits=0b11, profile_crc=0xA1B2C3D4)


def test_the_ported_program_runs_the_robot_through_counter_wrap_and_stops_it_on_each_failure():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            client = AsyncModbusTcpClient("127.0.0.1", port=pub.port, timeout=3, retries=0)
            assert await client.connect()
            now = [0.0]
            plc = GatewayWatch(client, lambda: now[0])
            counter = 65530  # close to the wrap

            async def cycles(n: int, publish_every: int | None = 10, state=SafetyState.RUN) -> list[bool]:
                nonlocal counter
                stops = []
                for k in range(n):
                    if publish_every and k % publish_every == 0:  # a telegram every 100 ms of PLC time
                        counter = next_counter(counter)
                        pub.publish(run_telegram(counter, state))
                    await plc.cycle()
                    now[0] += CYCLE_S
                    stops.append(plc.robot_stop)
                return stops

            try:
                await cycles(20)  # the first reads
                assert not plc.robot_stop and plc.permit_run
                stops = await cycles(300)  # 3 s: through 65535 -> 1
                assert not any(stops), "a healthy, advancing telegram stopped the robot"
                assert 65535 in plc.counters_seen and 1 in plc.counters_seen  # the wrap, seen as a change
                reads_before = plc.read_block.reads
                assert reads_before >= 100  # one read per rising edge of Execute, edge after edge
                # a corrupt block (bad CRC in 26-27): STOP at the next read
                regs = run_telegram(next_counter(counter)).registers()
                regs[27] ^= 1
                pub.publish_registers(regs)
                await cycles(5, publish_every=None)
                assert plc.robot_stop and not plc.telegram_ok
                # words swapped (low word first) is a bad CRC too: the word order matters
                regs = run_telegram(next_counter(counter)).registers()
                regs[26], regs[27] = regs[27], regs[26]
                pub.publish_registers(regs)
                await cycles(5, publish_every=None)
                assert plc.robot_stop
                await cycles(10)  # healthy again
                assert not plc.robot_stop
                # a stuck counter (the gateway hangs, the block stays valid): STOP within 500 ms + a read
                start = now[0]
                stops = await cycles(70, publish_every=None)
                assert stops[-1], "the stuck-counter timer did not stop the robot"
                stopped_after = start + stops.index(True) * CYCLE_S - plc.last_change_t
                assert GatewayWatch.PT_S <= stopped_after + 1e-9 <= GatewayWatch.PT_S + 2 * CYCLE_S
                await cycles(10)
                assert not plc.robot_stop and plc.permit_run
                # SLOW allows slow motion only, STOP stops
                await cycles(10, state=SafetyState.SLOW)
                assert plc.permit_slow and not plc.permit_run and not plc.robot_stop
                await cycles(10, state=SafetyState.STOP)
                assert plc.robot_stop
            finally:
                client.close()
    run(scenario(), timeout=120)


def test_the_previous_example_with_execute_held_true_reads_once_and_then_stops_the_robot_forever():
    async def scenario():
        async with serving() as (pub, _inbox, _events):
            client = AsyncModbusTcpClient("127.0.0.1", port=pub.port, timeout=3, retries=0)
            assert await client.connect()
            now = [0.0]
            plc = GatewayWatch(client, lambda: now[0], old=True)
            counter = 1
            try:
                for k in range(200):
                    if k % 10 == 0:
                        counter = next_counter(counter)
                        pub.publish(run_telegram(counter))
                    await plc.cycle()
                    now[0] += CYCLE_S
                assert plc.read_block.reads == 1 and plc.robot_stop  # why Execute must be toggled
            finally:
                client.close()
    run(scenario(), timeout=60)
