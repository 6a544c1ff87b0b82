"""Modbus TCP server under fuzzing: 100,000+ malformed or random ADUs from several raw connections.

The server must never crash, answer every framed request with a Modbus answer (data or exception), drop
clients whose stream is not Modbus TCP, and keep answering a well-behaved pymodbus client polling alongside.
"""

from __future__ import annotations

import asyncio
import logging
import random
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.fieldbus.modbus import check_request
from gateway.telegram import decode, next_counter
from tests.fieldbus.test_modbus import client, mbap, run, serving, telegram

TOTAL_ADUS = 100_000
FUZZERS = 6
BATCH = 16  # requests sent before reading their answers (the server accepts 16 outstanding)

KNOWN_FUNCTIONS = (1, 2, 3, 4, 5, 6, 15, 16, 23, 43)
ODD_COUNTS = (0, 1, 2, 27, 28, 29, 125, 126, 2000, 2001, 0x7FFF, 0xFFFF)


def random_pdu(rng: random.Random) -> bytes:
    """A request PDU: random bytes, known functions with odd fields, or (sometimes) a valid request."""
    kind = rng.random()
    if kind < 0.25:
        return bytes([rng.randrange(256)]) + rng.randbytes(rng.randrange(0, 12))
    fc = rng.choice(KNOWN_FUNCTIONS)
    if kind < 0.55:  # right shape, odd addresses and quantities, sometimes a wrong length
        body = struct.pack(">HH", rng.choice((0, 1, 2, 19, 28, 31, 32, rng.randrange(65536))),
                           rng.choice(ODD_COUNTS))
        return bytes([fc]) + body + rng.randbytes(rng.choice((0, 0, 0, 1, 3)))
    if kind < 0.75:  # multiple writes whose byte count and payload disagree
        fc = rng.choice((15, 16, 23))
        head = struct.pack(">HH", rng.randrange(40), rng.choice(ODD_COUNTS))
        if fc == 23:
            head += struct.pack(">HH", rng.randrange(40), rng.choice(ODD_COUNTS))
        return bytes([fc]) + head + bytes([rng.randrange(256)]) + rng.randbytes(rng.randrange(0, 40))
    if kind < 0.95:  # well-formed requests, some of them writes to read-only addresses
        return rng.choice((
            struct.pack(">BHH", 4, 0, 28), struct.pack(">BHH", 3, 0, 19), struct.pack(">BHH", 2, 0, 32),
            struct.pack(">BHH", 1, 0, 2), struct.pack(">BHH", 6, rng.randrange(19), rng.randrange(65536)),
            struct.pack(">BHH", 5, 1, 0xFF00), bytes([0x2B, 0x0E, rng.randrange(1, 5), 0]),
            struct.pack(">BHHBH", 16, 0, 1, 2, rng.randrange(65536)),
        ))
    return bytes([rng.randrange(256)]) + rng.randbytes(rng.randrange(200, 253))  # huge


def framing_garbage(rng: random.Random) -> bytes:
    """Bytes that are not Modbus TCP: a wrong protocol id, an impossible length, or noise."""
    kind = rng.randrange(3)
    if kind == 0:
        return struct.pack(">HHHB", 1, rng.randrange(1, 65536), 6, 1) + struct.pack(">BHH", 4, 0, 1)
    if kind == 1:
        return struct.pack(">HHHB", 1, 0, rng.choice((0, 1, 255, 4096, 65535)), 1) + rng.randbytes(8)
    return bytes([rng.randrange(1, 256)]) + rng.randbytes(rng.randrange(7, 64))


class Fuzzer:
    """One raw connection that sends random ADUs and checks that each framed one gets its answer."""

    def __init__(self, port: int, seed: int, quota: int) -> None:
        self.port = port
        self.rng = random.Random(seed)
        self.quota = quota
        self.sent = self.answered = self.dropped = 0
        self.tid = 0

    async def connect(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
        return await asyncio.open_connection("127.0.0.1", self.port)

    def next_adu(self) -> tuple[int, bytes]:
        self.tid = (self.tid + 1) & 0xFFFF
        unit = 1 if self.rng.random() < 0.9 else self.rng.randrange(256)
        return self.tid, mbap(random_pdu(self.rng), unit=unit, tid=self.tid)

    async def run(self) -> None:
        reader, writer = await self.connect()
        while self.sent < self.quota:
            roll = self.rng.random()
            if roll < 0.02:  # not Modbus TCP: the server must close this connection
                writer.write(framing_garbage(self.rng))
                self.sent += 1
                await self.expect_closed(reader)
                writer.close()
                reader, writer = await self.connect()
            elif roll < 0.025:  # a slow writer: one ADU in small pieces
                tid, adu = self.next_adu()
                for i in range(0, len(adu), 3):
                    writer.write(adu[i:i + 3])
                    await asyncio.sleep(0.001)
                self.sent += 1
                await self.expect_answers(reader, [tid], [adu])
            elif roll < 0.03:  # a partial frame, then hang up
                _tid, adu = self.next_adu()
                writer.write(adu[:self.rng.randrange(1, len(adu))])
                self.sent += 1
                writer.close()
                reader, writer = await self.connect()
            else:  # a pipelined batch of framed requests
                batch = [self.next_adu() for _ in range(self.rng.randrange(1, BATCH + 1))]
                writer.write(b"".join(adu for _tid, adu in batch))
                self.sent += len(batch)
                await self.expect_answers(reader, [t for t, _ in batch], [a for _, a in batch])
        writer.close()

    async def expect_answers(self, reader: asyncio.StreamReader, tids: list[int], adus: list[bytes]) -> None:
        buffer = b""
        answers = []
        while len(answers) < len(tids):  # parse answers from whatever chunks arrive
            chunk = await asyncio.wait_for(reader.read(65536), 10)
            assert chunk, "the server closed a connection that sent framed requests"
            buffer += chunk
            while len(buffer) >= 6 and len(buffer) >= 6 + struct.unpack_from(">H", buffer, 4)[0]:
                end = 6 + struct.unpack_from(">H", buffer, 4)[0]
                answers.append(buffer[:end])
                buffer = buffer[end:]
        assert not buffer and len(answers) == len(tids), "one answer per request, nothing more"
        for tid, adu, answer in zip(tids, adus, answers, strict=True):
            assert struct.unpack(">H", answer[:2])[0] == tid, "answers come in request order"
            assert answer[6] == adu[6], "the unit id is echoed"
            assert answer[7] & 0x7F == adu[7] & 0x7F, "same function, or its exception"
            self.answered += 1

    async def expect_closed(self, reader: asyncio.StreamReader) -> None:
        try:
            rest = await asyncio.wait_for(reader.read(), 10)
        except ConnectionResetError:
            rest = b""
        assert rest == b"", "the server answered bytes that are not Modbus TCP"
        self.dropped += 1


def test_fuzzing_never_crashes_the_server_and_a_polling_client_never_misses_an_answer(caplog):
    async def scenario():
        async with serving(idle_timeout_s=5.0) as (pub, _inbox, _events):
            done = asyncio.Event()

            async def publish():
                counter = 0
                while not done.is_set():
                    counter = next_counter(counter)
                    pub.publish(telegram(counter))
                    await asyncio.sleep(0.02)

            async def poll() -> tuple[int, int]:
                answers = misses = 0
                last = 0
                async with client(pub.port) as c:
                    while not done.is_set():
                        try:
                            rr = await c.read_input_registers(0, count=28, device_id=1)
                            t = decode(rr.registers)
                            assert t.counter >= last
                            last = t.counter
                            answers += 1
                        except Exception:  # noqa: BLE001 - any failure is a miss
                            misses += 1
                        await asyncio.sleep(0.005)
                return answers, misses

            publisher = asyncio.create_task(publish())
            poller = asyncio.create_task(poll())
            fuzzers = [Fuzzer(pub.port, seed, TOTAL_ADUS // FUZZERS + 1) for seed in range(FUZZERS)]
            await asyncio.gather(*(f.run() for f in fuzzers))
            done.set()
            answers, misses = await poller
            await publisher

            sent = sum(f.sent for f in fuzzers)
            print(f"fuzz: {sent} ADUs sent, {sum(f.answered for f in fuzzers)} answered, "
                  f"{sum(f.dropped for f in fuzzers)} drops, poller {answers} answers {misses} misses, {pub.stats()}")
            assert sent >= TOTAL_ADUS
            assert misses == 0 and answers > 50
            assert sum(f.dropped for f in fuzzers) > 100
            stats = pub.stats()
            assert stats.requests >= sum(f.answered for f in fuzzers) + answers
            # still serving, and every fuzz connection is gone
            async with client(pub.port) as c:
                assert not (await c.read_input_registers(0, count=28, device_id=1)).isError()
            await asyncio.sleep(0.2)
            assert pub.stats().clients == 0

    with caplog.at_level(logging.WARNING):
        run(scenario(), timeout=120)
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR or r.exc_info]


@settings(max_examples=2000, deadline=None)
@given(st.binary(min_size=1, max_size=253))
def test_the_request_check_answers_every_pdu_with_ok_or_an_exception_code(pdu):
    assert check_request(pdu) in (0, 1, 2, 3)
