"""Plant interfaces: OPC UA read and subscription latency, MQTT publish latency and event throughput, and
the frame -> Modbus latency with OPC UA and MQTT off, on, and on with a hung broker.

    python benchmarks/bench_plant.py [--seconds 15] [--events 5000] [--rounds 2]

Modbus (as in bench_runtime.py): the gateway in this process replays a recording at 100 Hz; a pymodbus
client in a thread polls every millisecond; capture (Frame.t, CLOCK_MONOTONIC) -> first read of that
counter. Runs: (1) OPC UA and MQTT off; (2) both on, a Mosquitto broker on 127.0.0.1 and an OPC UA client
subscribed and reading as fast as it can (in another process); (3) both on, the broker stopped with SIGSTOP
(TCP still accepts, nothing answers: the worst kind of dead broker).
OPC UA: the client process (asyncua) subscribes to Cells/cell1/Counter (publishing interval 0 = as fast as
the server goes) and reads it in a loop; capture -> first notification / first read of each counter value
(CLOCK_MONOTONIC is the same clock in both processes).
MQTT: publish() of a changed telegram -> the retained state at a paho subscriber; N events emitted at once
-> all of them at the subscriber (QoS 1, in order).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_runtime import latency_text  # noqa: E402  (the same figures as the runtime bench)

OPCUA_CLIENT = r'''
import asyncio, json, sys, time
from asyncua import Client, ua
async def main(url, seconds, interval_ms):
    subs, reads = {}, {}
    class H:
        def datachange_notification(self, node, val, data):
            subs.setdefault(int(val), time.monotonic())
    async with Client(url, timeout=10) as c:
        idx = await c.get_namespace_index("urn:thermal-gateway:plant")
        node = await c.nodes.objects.get_child([f"{idx}:ThermalGateway", f"{idx}:Cells", f"{idx}:cell1", f"{idx}:Counter"])
        sub = await c.create_subscription(interval_ms, H())
        await sub.subscribe_data_change(node, queuesize=100)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            v = await node.read_value()
            reads.setdefault(int(v), time.monotonic())
            await asyncio.sleep(max(0.001, interval_ms / 1000))
    print(json.dumps({"subs": subs, "reads": reads}))
asyncio.run(main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3])))
'''


def modbus_run(label: str, source: list[str], seconds: float, extra: list[str], *, opcua_client: float | None = None,
               broker=None, hang_broker: bool = False, quiet: bool = False, client_nice: int = 0) -> dict:
    from bench_runtime import CaptureStamp, poll_counters

    from gateway.profile import load_profile
    from gateway.runtime import Gateway
    from tests.conftest import free_port

    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    port, ua_port = free_port(), free_port()
    tmp = tempfile.mkdtemp()
    overrides = [*source, f"modbus.port={port}", "web.enabled=false",
                 f"logging.event_log={tmp}/events.jsonl", "logging.level=WARNING", f"data_dir={tmp}", *extra]
    if opcua_client is not None or any(o.startswith("opcua.enabled=true") for o in extra):
        overrides.append(f"opcua.port={ua_port}")
    profile = load_profile(ROOT / "profiles" / "demo.yaml", overrides=overrides)
    capture_t: dict[int, float] = {}
    modbus_t: dict[int, float] = {}
    stop = threading.Event()

    client_proc = None
    publish_us: dict[str, list[float]] = {}
    steady = [float("inf")]  # capture times from here on count

    async def main() -> Gateway:
        nonlocal client_proc
        gw = Gateway(profile)
        gw.publishers.insert(0, CaptureStamp(gw, capture_t))
        task = asyncio.create_task(gw.run())
        while gw.publisher("opcua") is not None and gw.publisher("opcua").port == 0 and not task.done():
            await asyncio.sleep(0.05)
        if hang_broker and broker is not None:
            await asyncio.sleep(1.0)
            os.kill(broker.proc.pid, signal.SIGSTOP)
        sampler.mark()
        steady[0] = time.monotonic() + 1.0  # the OPC UA client connects and subscribes in this second
        for pub in gw.publishers:  # the frame loop's share: how long each plant publisher's publish() takes
            if pub.name in ("opcua", "mqtt"):
                pub.publish = _timed(pub.publish, publish_us.setdefault(pub.name, []))
        if opcua_client is not None:
            client_proc = subprocess.Popen([sys.executable, "-c", OPCUA_CLIENT,
                                            f"opc.tcp://127.0.0.1:{ua_port}/thermal-gateway/", str(seconds - 1),
                                            str(opcua_client)],
                                           stdout=subprocess.PIPE, text=True,
                                           preexec_fn=(lambda: lower_priority(0, client_nice)) if client_nice
                                           else None)
        await asyncio.sleep(seconds + 1.0)  # the same steady-state span in every configuration
        gw.request_stop()
        await task
        return gw

    poller = threading.Thread(target=poll_counters, args=(port, modbus_t, stop), name="modbus-poller",
                              daemon=True)
    poller.start()
    sampler = CpuSampler()
    with sampler:
        gw = asyncio.run(main())
    cpu = sampler.by_name()
    wakeups = sampler.wakeups()
    stop.set()
    poller.join(2)
    if hang_broker and broker is not None:
        os.kill(broker.proc.pid, signal.SIGCONT)
    counters = sorted(c for c, t in capture_t.items() if t >= steady[0])
    mod = [modbus_t[c] - capture_t[c] for c in counters if c in modbus_t]
    mq = gw.publisher("mqtt")
    out = {"modbus": mod, "publish_us": publish_us, "cpu": cpu, "wakeups": wakeups}
    if not quiet:
        print(f"{label}: {gw.stats.frames} frames, fps {gw.stats.fps():.1f}, late telegrams {gw.stats.late_telegrams}"
              + (f", mqtt connects {mq.stats().connects}, state messages {mq.stats().state_messages}, "
                 f"events pending at the end {mq.stats().events_pending}" if mq else ""))
        print(f"  capture -> read by a Modbus client: {latency_text(mod)}")
    for name, us in publish_us.items():
        if us and not quiet:
            a = np.array(us)
            print(f"  {name}.publish() on the frame loop: p50 {np.percentile(a, 50):.1f} us  p99 "
                  f"{np.percentile(a, 99):.1f} us  max {a.max():.1f} us")
    if client_proc is not None:
        try:
            stdout, _ = client_proc.communicate(timeout=seconds + 30)
            data = json.loads(stdout.strip().splitlines()[-1])
        except (subprocess.TimeoutExpired, ValueError, IndexError):  # starved at SCHED_IDLE on a busy machine
            client_proc.kill()
            client_proc.communicate()
            data = {"subs": {}, "reads": {}}
            print("  (the OPC UA client did not finish: no CPU time for it at its priority)")
        subs = [float(t) - capture_t[int(c)] for c, t in data["subs"].items() if int(c) in capture_t]
        reads = [float(t) - capture_t[int(c)] for c, t in data["reads"].items() if int(c) in capture_t]
        if not quiet:
            print(f"  capture -> OPC UA data change at the client: {latency_text(subs)}")
            print(f"  capture -> OPC UA read at the client ({opcua_client:g} ms loop): {latency_text(reads)}")
    return out


def lower_priority(pid: int, nice: int) -> None:
    """Run a peer of the benchmark that is not the gateway (the OPC UA client, the MQTT broker: in a plant on
    other machines) at `nice`, and with nice >= 19 under SCHED_IDLE: it gets a core only when nothing else
    wants it, so it takes no CPU time from the gateway's frame loop on these two cores."""
    os.setpriority(os.PRIO_PROCESS, pid, nice)
    if nice >= 19:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(pid, os.SCHED_IDLE, os.sched_param(0))


def bootstrap_p99_diff(on: list[float], off: list[float], draws: int = 2000, seed: int = 1) -> tuple[float, float]:
    """95 % interval of p99(on) - p99(off) (ms) by resampling each pooled set with replacement."""
    rng = np.random.default_rng(seed)
    a, b = np.asarray(on) * 1000, np.asarray(off) * 1000
    diffs = [np.percentile(rng.choice(a, a.size), 99) - np.percentile(rng.choice(b, b.size), 99)
             for _ in range(draws)]
    return float(np.percentile(diffs, 2.5)), float(np.percentile(diffs, 97.5))


class CpuSampler:
    """CPU seconds (user + system) of this process's threads (by thread name) and of its child processes
    (by command), sampled every 0.25 s so that threads and processes that end before the run does count."""

    def __init__(self) -> None:
        self.first: dict[tuple[str, int], float] = {}
        self.last: dict[tuple[str, int], float] = {}
        self.names: dict[tuple[str, int], str] = {}
        self.first_w: dict[tuple[str, int], int] = {}
        self.last_w: dict[tuple[str, int], int] = {}
        self.t_first = self.t_last = time.monotonic()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="cpu-sampler", daemon=True)

    def __enter__(self) -> CpuSampler:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(2)

    def _run(self) -> None:
        while True:
            self.sample()
            if self.stop.wait(0.25):
                self.sample()
                return

    def sample(self) -> None:
        self.t_last = time.monotonic()
        tick = os.sysconf("SC_CLK_TCK")
        threads = {t.native_id: t.name for t in threading.enumerate()}
        me = os.getpid()
        entries: list[tuple[tuple[str, int], str, Path]] = []
        for task in Path(f"/proc/{me}/task").iterdir():
            tid = int(task.name)
            entries.append((("t", tid), threads.get(tid, "other thread"), task / "stat"))
        for proc in Path("/proc").iterdir():
            if not proc.name.isdigit():
                continue
            try:
                stat = (proc / "stat").read_text()
                if int(stat.rsplit(")", 1)[1].split()[1]) != me:
                    continue
                cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except (OSError, IndexError, ValueError):
                continue
            label = ("opcua server process" if "gateway.fieldbus.opcua" in cmd else
                     "mosquitto" if "mosquitto" in cmd else
                     "opcua client process" if "asyncua" in cmd or "Client" in cmd else cmd[:40])
            entries.append((("p", int(proc.name)), label, proc / "stat"))
        for key, name, path in entries:
            try:
                fields = path.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            total = (int(fields[11]) + int(fields[12])) / tick
            self.first.setdefault(key, total)
            self.last[key] = total
            self.names.setdefault(key, name)  # a process that ended (a zombie) has no command line
            if key[0] == "t":  # how often a thread of the gateway process went to sleep and woke up again
                try:
                    status = (path.parent / "status").read_text()
                except OSError:
                    continue
                waits = int(status.split("voluntary_ctxt_switches:")[1].split()[0])
                self.first_w.setdefault(key, waits)
                self.last_w[key] = waits

    def mark(self) -> None:
        """Count from now on (after start-up: the OPC UA server's first start makes an RSA key)."""
        self.first = dict(self.last)
        self.first_w = dict(self.last_w)
        self.t_first = self.t_last

    def wakeups(self) -> dict[str, float]:
        """Wake-ups per second (voluntary context switches) of each thread of this process, from mark()."""
        out: dict[str, float] = {}
        span = max(1e-9, self.t_last - self.t_first)
        for key, total in self.last_w.items():
            out[self.names[key]] = out.get(self.names[key], 0.0) + (total - self.first_w.get(key, total)) / span
        return out

    def by_name(self) -> dict[str, float]:
        """% of one core of each thread and child process, from mark() (or the start) to the end."""
        out: dict[str, float] = {}
        span = max(1e-9, self.t_last - self.t_first)
        for key, total in self.last.items():
            used = total - self.first.get(key, total)
            out[self.names[key]] = out.get(self.names[key], 0.0) + used / span * 100
        return out


def _timed(fn, sink: list[float]):
    def wrapper(telegram) -> None:
        t0 = time.perf_counter()
        fn(telegram)
        sink.append((time.perf_counter() - t0) * 1e6)
    return wrapper


def mqtt_run(n_events: int) -> None:
    import paho.mqtt.client as paho

    from gateway.events import EventLog
    from gateway.fieldbus.mqtt import MqttPublisher, topics
    from gateway.profile import Profile
    from gateway.telegram import SafetyState, Telegram
    from tests.mosquitto import PASSWORD, USER, Broker

    tmp = Path(tempfile.mkdtemp())
    broker = Broker(tmp / "broker")
    broker.start()
    try:
        (tmp / "pw").write_text(PASSWORD)
        events = EventLog(None)
        profile = Profile(data_dir=str(tmp), mqtt={"enabled": True, "port": broker.port, "gateway_id": "bench",
                                                   "username": USER, "password_file": str(tmp / "pw"),
                                                   "outbox_max_events": max(10_000, 2 * n_events)})
        pub = MqttPublisher(profile, None, events)
        top = topics("thermal-gateway", "bench")
        got_state: dict[int, float] = {}
        got_events: list[tuple[int, float]] = []
        ready = threading.Event()
        sub = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id="bench-sub")
        sub.username_pw_set(USER, PASSWORD)

        def on_message(c, u, msg) -> None:
            now = time.monotonic()
            if msg.topic.endswith("/state"):
                got_state.setdefault(json.loads(msg.payload)["counter"], now)
            elif msg.topic == top["events"]:
                got_events.append((json.loads(msg.payload)["i"], now))

        sub.on_connect = lambda c, u, f, rc, p: (c.subscribe([(top["state"].format(cell="cell1"), 1),
                                                               (top["events"], 1)]), ready.set())
        sub.on_message = on_message
        sub.connect("127.0.0.1", broker.port)
        sub.loop_start()
        ready.wait(5)
        asyncio.run(pub.start())
        time.sleep(1.0)
        sent: dict[int, float] = {}
        for i in range(200):  # a state change every 10 ms (RUN/SLOW alternate)
            counter = 1000 + i
            sent[counter] = time.monotonic()
            pub.publish(Telegram(state=SafetyState.RUN if i % 2 else SafetyState.SLOW, counter=counter))
            time.sleep(0.01)
        time.sleep(1.0)
        lat = [got_state[c] - sent[c] for c in sent if c in got_state]
        print(f"MQTT state: publish() of a changed telegram -> subscriber: {latency_text(lat)} "
              f"({len(sent) - len(lat)} of {len(sent)} superseded by a newer state before sending)")
        t0 = time.monotonic()
        for i in range(n_events):
            events.emit("command", via="bench", i=i)
        emit_s = time.monotonic() - t0
        deadline = time.monotonic() + 60
        while len(got_events) < n_events and time.monotonic() < deadline:
            time.sleep(0.01)
        order = [i for i, _ in got_events]
        total = (got_events[-1][1] - t0) if got_events else float("nan")
        print(f"MQTT events: {n_events} emitted in {emit_s * 1000:.1f} ms ({emit_s / n_events * 1e6:.1f} us each on "
              f"the caller), {len(set(order))} received in {total:.2f} s = {len(set(order)) / total:.0f} events/s, "
              f"in order: {order == sorted(order)}")
        asyncio.run(pub.stop())
        sub.loop_stop()
        sub.disconnect()
    finally:
        broker.stop()


LOOP_PERIOD_S = 0.005  # telegrams of the loop-cost driver: every 5 ms (each OPC UA write on its own, no coalescing)
STATE_EVERY = 25  # the driver's telegrams change state every 25 telegrams (the MQTT worker wakes for each change)


class _OneCamera:
    """The GatewayView the plant publishers read in the loop-cost driver: one camera's health (the runtime's
    camera_health() is as cheap); never a snapshot."""

    def snapshot(self):
        raise AssertionError("not read by the plant publishers")

    def camera_health(self):
        from gateway.view import CameraHealth
        return (CameraHealth(0, "camera", fps=8.7, frame_age_ms=10.0, frames=1, ready=True),)


def _thread_cpu() -> dict[str, float]:
    """CPU seconds of each thread of this process, by thread name."""
    names = {t.native_id: t.name for t in threading.enumerate()}
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {}
    for task in Path("/proc/self/task").iterdir():
        try:
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        name = names.get(int(task.name), "other")
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick
    return out


def _with_view(cls, profile, commands, events, view):
    """The publisher built with the view (code before issue 15's camera health took none: so that the same
    driver measures an older checkout too)."""
    try:
        return cls(profile, commands, events, view)
    except TypeError:
        return cls(profile, commands, events)


def loop_driver(n: int, config: str, broker_port: int, tmp: str, control: str) -> dict[str, float]:
    """The gateway process's side of `n` telegrams published to the OPC UA and MQTT publishers ("on") or to
    none ("off"), one every LOOP_PERIOD_S on an asyncio loop, as the frame loop publishes them. `control`:
    "callgrind" switches valgrind's instrumentation on for exactly these telegrams (callgrind_control), "cpu"
    measures the process's CPU time (every thread: the loop and the MQTT worker) over them."""
    from gateway.events import EventLog
    from gateway.fieldbus.mqtt import MqttPublisher
    from gateway.fieldbus.opcua import OpcuaPublisher
    from gateway.profile import Profile
    from gateway.telegram import SafetyState, Telegram
    from gateway.view import GatewayCommands
    from tests.conftest import free_port
    from tests.mosquitto import PASSWORD, USER

    logging.getLogger().setLevel(logging.WARNING)
    (Path(tmp) / "pw").write_text(PASSWORD)
    profile = Profile(data_dir=tmp, opcua={"enabled": True, "port": free_port(), "security": ["None"]},
                      mqtt={"enabled": True, "port": broker_port, "gateway_id": f"cost-{os.getpid()}",
                            "username": USER, "password_file": str(Path(tmp) / "pw")})
    events, view = EventLog(None), _OneCamera()
    pubs: list[Any] = []
    if config in ("on", "opcua"):
        pubs.append(_with_view(OpcuaPublisher, profile, GatewayCommands(), events, view))
    if config in ("on", "mqtt"):
        pubs.append(_with_view(MqttPublisher, profile, None, events, view))
    mqtt = next((p for p in pubs if isinstance(p, MqttPublisher)), None)

    def telegram(i: int) -> Telegram:
        return Telegram(state=SafetyState.RUN if (i // STATE_EVERY) % 2 else SafetyState.SLOW,
                        zone_clear_bits=0b011, counter=i & 0xFFFF, people=1, frame_age_ms=12,
                        processing_us=800, profile_crc=0x1234ABCD, zone_people=(0, 0, 1) + (0,) * 13,
                        reason="warning zone occupied", t=time.monotonic())

    async def main() -> dict[str, float]:
        for pub in pubs:
            await pub.start()
        deadline = time.monotonic() + 60
        while mqtt is not None and not mqtt.stats().connected and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        for i in range(50):  # warm-up: first calls, the first state message
            for pub in pubs:
                pub.publish(telegram(i))
            await asyncio.sleep(LOOP_PERIOD_S)
        if control == "callgrind":
            subprocess.run(["callgrind_control", "-i", "on", str(os.getpid())], check=True, capture_output=True)
        cpu0, wall0, threads0 = time.process_time(), time.monotonic(), _thread_cpu()
        for i in range(50, 50 + n):
            t = telegram(i)
            for pub in pubs:
                pub.publish(t)
            await asyncio.sleep(LOOP_PERIOD_S)
        cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
        threads = {k: round(v - threads0.get(k, 0.0), 4) for k, v in _thread_cpu().items()}
        if control == "callgrind":
            subprocess.run(["callgrind_control", "-i", "off", str(os.getpid())], check=True, capture_output=True)
        stats = {"mqtt_state_messages": mqtt.stats().state_messages} if mqtt is not None else {}
        for pub in pubs:
            await pub.stop()
        return {"cpu_s": cpu, "wall_s": wall, "threads": threads, **stats}

    return asyncio.run(main())


def loop_cost(rounds: int, n: int, instructions: bool, parts: bool = False) -> None:
    """What the OPC UA and MQTT publishers cost the gateway process per telegram: CPU time (interleaved
    off/on rounds, the median of the per-round differences) and, with `instructions`, callgrind's
    instruction count (the same figure whatever else the machine does)."""
    from tests.mosquitto import Broker

    tmp = Path(tempfile.mkdtemp())
    broker = Broker(tmp / "broker")
    broker.start()
    try:
        def run(config: str, count: int, control: str) -> dict[str, Any]:
            work = tempfile.mkdtemp(dir=tmp)
            cmd = [sys.executable, str(Path(__file__).resolve()), "--loop-driver", str(count), config,
                   str(broker.port), work, control]
            if control == "callgrind":
                out = Path(work) / "callgrind.out"
                cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}", *cmd]
            done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False,
                                  env={**os.environ, "PYTHONHASHSEED": "0"})
            if done.returncode != 0:
                raise RuntimeError(done.stderr[-2000:])
            result = json.loads(done.stdout.strip().splitlines()[-1])
            if control == "callgrind":
                totals = [ln for ln in out.read_text().splitlines() if ln.startswith(("summary:", "totals:"))]
                result["instructions"] = int(totals[-1].split()[1])
            return result

        diffs = []
        for _ in range(rounds):
            off, on = run("off", n, "cpu"), run("on", n, "cpu")
            diffs.append((on["cpu_s"] - off["cpu_s"]) / n * 1e6)
        print(f"loop cost: CPU time of the gateway process per telegram, on - off ({rounds} interleaved rounds of "
              f"{n} telegrams every {LOOP_PERIOD_S * 1000:g} ms, state change every {STATE_EVERY}): median "
              f"{float(np.median(diffs)):.1f} us (rounds " + " ".join(f"{d:.1f}" for d in diffs) + ")")
        if instructions:
            small, large = max(50, n // 10), n
            configs = ("off", "on", "opcua", "mqtt") if parts else ("off", "on")
            counts = {c: {k: run(c, k, "callgrind")["instructions"] for k in (small, large)} for c in configs}
            per = {c: (v[large] - v[small]) / (large - small) for c, v in counts.items()}
            print(f"loop cost: instructions of the gateway process per telegram (callgrind, the difference of "
                  f"{small} and {large} telegrams): off {per['off']:,.0f}; "
                  + ", ".join(f"{c} - off {per[c] - per['off']:,.0f}" for c in configs if c != "off"))
    finally:
        broker.stop()


CONFIGS = ("off", "on", "hung", "opcua", "mqtt")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=15.0)
    parser.add_argument("--events", type=int, default=5000)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--sources", default="100,8.7", help="frame sources: 100 (replay at 100 Hz), 8.7r (replay at 8.7 Hz), 8.7 "
                        "(synthetic camera); comma-separated")
    parser.add_argument("--configs", default="off,on,hung", help=f"frame -> Modbus configurations of {CONFIGS} "
                        "(opcua / mqtt = only that one on), run interleaved; comma-separated")
    parser.add_argument("--latency-only", action="store_true", help="only the frame -> Modbus comparison (no "
                        "MQTT throughput run, no fast OPC UA client run)")
    parser.add_argument("--client-nice", type=int, default=19, help="run the benchmark's OPC UA client and MQTT "
                        "broker at this nice level (19: also SCHED_IDLE); they stand for a SCADA and a broker on "
                        "other machines; 0 = they compete for this machine's two cores like the gateway's own "
                        "processes")
    parser.add_argument("--cpu", action="store_true", help="print the CPU seconds of each thread and process "
                        "per configuration")
    parser.add_argument("--loop-cost", action="store_true", help="only what OPC UA and MQTT cost the gateway "
                        "process per telegram (CPU time, interleaved rounds)")
    parser.add_argument("--instructions", action="store_true", help="with --loop-cost: also count instructions "
                        "with valgrind's callgrind (slow: minutes; independent of the machine's load)")
    parser.add_argument("--parts", action="store_true", help="with --loop-cost --instructions: OPC UA alone and "
                        "MQTT alone too")
    parser.add_argument("--telegrams", type=int, default=2000, help="telegrams per --loop-cost round")
    parser.add_argument("--loop-driver", nargs=5, metavar=("N", "CONFIG", "BROKER_PORT", "DIR", "CONTROL"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.loop_driver:
        count, config, port, work, control = args.loop_driver
        print(json.dumps(loop_driver(int(count), config, int(port), work, control)))
        return
    if args.loop_cost:
        loop_cost(args.rounds, args.telegrams, args.instructions, parts=args.parts)
        return
    configs = [c for c in args.configs.split(",") if c]
    if any(c not in CONFIGS for c in configs) or "off" not in configs:
        parser.error(f"--configs: choose from {', '.join(CONFIGS)}, including off")
    from bench_runtime import _make_recording

    from tests.mosquitto import PASSWORD, USER, Broker

    rec = Path(tempfile.mkdtemp()) / "rec100"
    _make_recording(rec)
    if not args.latency_only:
        mqtt_run(args.events)
    tmp = Path(tempfile.mkdtemp())
    broker = Broker(tmp / "broker")
    broker.start()
    if args.client_nice:
        lower_priority(broker.proc.pid, args.client_nice)
    (tmp / "pw").write_text(PASSWORD)
    opcua_on = ["opcua.enabled=true", f"opcua.cert_dir={tmp / 'opcua'}"]  # one certificate for every run
    mqtt_on = ["mqtt.enabled=true", f"mqtt.port={broker.port}", f"mqtt.username={USER}",
               f"mqtt.password_file={tmp / 'pw'}", "mqtt.gateway_id=bench-gw"]
    on = opcua_on + mqtt_on
    runs: dict[str, dict[str, Any]] = {"off": {"extra": []}, "on": {"extra": on, "opcua_client": 100},
            "hung": {"extra": on, "broker": broker, "hang_broker": True},
            "opcua": {"extra": opcua_on, "opcua_client": 100}, "mqtt": {"extra": mqtt_on}}
    # an explicit replay fps paces the replay at index / fps (the recording's 8.7 Hz time stamps unused)
    replay = ["source.kind=replay", f"source.replay.path={rec}", "source.replay.speed=1", "source.replay.loop=true"]
    all_sources = {"100": ("replay at 100 Hz", [*replay, "source.replay.fps=100"]),
                   "8.7": ("synthetic camera at 8.7 Hz", ["source.synthetic.speed=1"]),
                   # a camera stand-in that costs next to nothing, as a V4L2 read: the synthetic frames recorded
                   # once and replayed at 8.7 Hz (the renderer is not in the gateway process)
                   "8.7r": ("replay at 8.7 Hz", [*replay, "source.replay.fps=8.7"])}
    try:
        for key in args.sources.split(","):
            name, source = all_sources[key]
            if not args.latency_only:
                modbus_run(f"{name}, OPC UA and MQTT on, an OPC UA client as fast as it goes (0 ms subscription, "
                           "1 ms reads)", source, args.seconds, on, opcua_client=0)
            pooled: dict[str, list[float]] = {c: [] for c in configs}
            per_round: dict[str, list[float]] = {c: [] for c in configs}
            cpu: dict[str, dict[str, float]] = {c: {} for c in configs}
            wakes: dict[str, dict[str, float]] = {c: {} for c in configs}
            for r in range(args.rounds):  # interleaved (ABBA...), so a drift in the machine's load hits all alike
                for c in (configs if r % 2 == 0 else configs[::-1]):
                    r = modbus_run(c, source, args.seconds, quiet=True, client_nice=args.client_nice, **runs[c])
                    pooled[c] += r["modbus"]
                    per_round[c].append(float(np.percentile(r["modbus"], 99)) * 1000 if r["modbus"] else float("nan"))
                    for k, v in r["cpu"].items():
                        cpu[c][k] = cpu[c].get(k, 0.0) + v
                    for k, v in r["wakeups"].items():
                        wakes[c][k] = wakes[c].get(k, 0.0) + v
            p99 = {k: float(np.percentile(v, 99)) * 1000 for k, v in pooled.items() if v}
            p50 = {k: float(np.percentile(v, 50)) * 1000 for k, v in pooled.items() if v}
            intervals = {k: bootstrap_p99_diff(pooled[k], pooled["off"]) for k in p99 if k != "off"}
            print(f"{name}, frame -> Modbus ({args.rounds} interleaved rounds of {args.seconds:g} s each; on = an OPC "
                  "UA client subscribed at 100 ms and reading every 100 ms + MQTT to a live broker; hung = the "
                  f"broker stopped with SIGSTOP; client and broker at nice {args.client_nice}): "
                  + ", ".join(f"{k} p50 {p50[k]:.2f} / p99 {p99[k]:.2f} ms (n={len(pooled[k])})" for k in p99)
                  + "; pooled p99 " + ", ".join(
                      f"{k} - off = {p99[k] - p99['off']:+.2f} ms (95 % bootstrap {intervals[k][0]:+.2f} .. "
                      f"{intervals[k][1]:+.2f})" for k in p99 if k != "off")
                  + " (target: <= +0.5 ms)")
            print("  p99 per round: " + "; ".join(f"{k} " + " ".join(f"{v:.2f}" for v in vals)
                                                  for k, vals in per_round.items()) + " ms")
            for k in per_round:
                if k != "off":
                    diffs = [a - b for a, b in zip(per_round[k], per_round["off"], strict=True)]
                    print(f"  p99 {k} - off per round: " + " ".join(f"{d:+.2f}" for d in diffs)
                          + f" ms (median {float(np.median(diffs)):+.2f} ms)")
            if args.cpu:
                for c in configs:
                    print(f"  CPU {c} (% of one core, mean of the rounds): " + ", ".join(
                        f"{k} {v / args.rounds:.1f}" for k, v in sorted(cpu[c].items(), key=lambda kv: -kv[1])
                        if v / args.rounds >= 0.5))
                    print(f"  wake-ups/s of the gateway process's threads, {c}: " + ", ".join(
                        f"{k} {v / args.rounds:.0f}" for k, v in sorted(wakes[c].items(), key=lambda kv: -kv[1])
                        if k != "cpu-sampler"))
    finally:
        broker.stop()


if __name__ == "__main__":
    main()
