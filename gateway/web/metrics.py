"""Prometheus metrics of one gateway, on a registry of its own (several gateways can live in one process)."""

from __future__ import annotations

import bisect
import re
from typing import Any

from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily
from prometheus_client.registry import Collector

from gateway.faults import FAULTS
from gateway.telegram import SafetyState

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"
PREFIX = "thermal_gateway"
# processing of one frame (detector + zones + safety), seconds
PROCESSING_BUCKETS = (0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25)


def _metric_name(text: str) -> str:
    return re.sub(r"[^a-zA-Z0-9_]", "_", text).strip("_").lower()


def numeric_items(stats: dict, prefix: str = "") -> list[tuple[str, float]]:
    """Flatten a publisher's stats() into (name, number) pairs; nested dicts join with '_'."""
    out: list[tuple[str, float]] = []
    for key, value in stats.items():
        name = f"{prefix}_{key}" if prefix else str(key)
        if isinstance(value, bool):
            out.append((_metric_name(name), float(value)))
        elif isinstance(value, int | float):
            out.append((_metric_name(name), float(value)))
        elif isinstance(value, dict):
            out.extend(numeric_items(value, name))
    return out


class GatewayCollector(Collector):
    """Reads the gateway's counters at scrape time (no second bookkeeping of the same numbers)."""

    def __init__(self, gateway: Any, zone_names: Any) -> None:
        self.gateway = gateway
        self.zone_names = zone_names  # callable -> list of zone names of the active set

    def collect(self):
        g = self.gateway
        stats = g.stats
        yield GaugeMetricFamily(f"{PREFIX}_fps", "Processed frames per second (recent window)", value=stats.fps())
        yield CounterMetricFamily(f"{PREFIX}_frames", "Frames processed", value=stats.frames)
        yield CounterMetricFamily(f"{PREFIX}_dropped_frames", "Frames dropped because the loop was busy",
                                  value=g.slot.dropped)
        yield CounterMetricFamily(f"{PREFIX}_telegrams", "Status telegrams published", value=stats.telegrams)
        yield CounterMetricFamily(f"{PREFIX}_watchdog_stops", "STOP telegrams published by the watchdog",
                                  value=stats.watchdog_stops)
        yield CounterMetricFamily(f"{PREFIX}_source_errors", "Errors reported by the frame source",
                                  value=stats.source_errors)
        yield CounterMetricFamily(f"{PREFIX}_late_telegrams",
                                  "Telegrams published later than the safety timing allows",
                                  value=getattr(stats, "late_telegrams", 0))
        events = g.events
        yield CounterMetricFamily(f"{PREFIX}_event_log_write_errors", "Failed writes of the persisted event log",
                                  value=getattr(events, "write_errors", 0))
        yield CounterMetricFamily(f"{PREFIX}_event_log_dropped_events", "Events lost because the disk refused them",
                                  value=getattr(events, "dropped_events", 0))
        persist_ok = getattr(events, "persist_ok", None)
        if persist_ok is None:  # until the event log says so itself: nothing failed, or it was retried
            persist_ok = not (getattr(events, "write_errors", 0) and getattr(events, "_pending", None))
        yield GaugeMetricFamily(f"{PREFIX}_event_log_ok", "1 while the event log is written (0 = write errors)",
                                value=1.0 if persist_ok else 0.0)
        t = g.last_telegram
        state = int(t.state) if t is not None else int(SafetyState.STOP)
        fault_bits = t.fault_bits if t is not None else 0
        yield GaugeMetricFamily(f"{PREFIX}_safety_state", "Safety state: 0 = STOP, 1 = SLOW, 2 = RUN", value=state)
        by_name = GaugeMetricFamily(f"{PREFIX}_state", "1 for the current safety state", labels=["state"])
        for s in SafetyState:
            by_name.add_metric([s.name], 1.0 if s == state else 0.0)
        yield by_name
        yield GaugeMetricFamily(f"{PREFIX}_fault_bits", "Fault bits of the last telegram (input register 2)",
                                value=fault_bits)
        faults = GaugeMetricFamily(f"{PREFIX}_fault_active", "1 while the fault is active", labels=["fault"])
        for info in FAULTS:
            faults.add_metric([info.fault.name.lower()], 1.0 if fault_bits & int(info.fault) else 0.0)
        yield faults
        yield GaugeMetricFamily(f"{PREFIX}_people", "People counted in all zones", value=t.people if t else 0)
        clear = GaugeMetricFamily(f"{PREFIX}_zone_clear", "1 when the zone is clear (0 = occupied or unknown)",
                                  labels=["zone"])
        people = GaugeMetricFamily(f"{PREFIX}_zone_people", "People counted in the zone", labels=["zone"])
        for i, name in enumerate(self.zone_names()):
            clear.add_metric([name], float(bool(t and t.zone_clear_bits >> i & 1)))
            people.add_metric([name], float(t.zone_people[i] if t and i < len(t.zone_people) else 0))
        yield clear
        yield people
        yield GaugeMetricFamily(f"{PREFIX}_frame_age_seconds", "Age of the frame behind the last telegram",
                                value=(t.frame_age_ms / 1000.0) if t else 0.0)
        for pub in list(g.publishers):
            try:
                items = numeric_items(pub.stats())
            except Exception:  # a publisher's stats must not break the scrape
                continue
            for key, value in items:
                yield GaugeMetricFamily(f"{PREFIX}_{_metric_name(pub.name)}_{key}",
                                        f"{pub.name} publisher: {key}", value=value)


class ProcessingHistogram(Collector):
    """Cumulative histogram of per-frame processing time (no `_created` series, no global state)."""

    def __init__(self, buckets: tuple[float, ...] = PROCESSING_BUCKETS) -> None:
        self.buckets = tuple(sorted(buckets))
        self.counts = [0] * (len(self.buckets) + 1)  # the last one is +Inf
        self.total = 0.0

    def observe(self, seconds: float) -> None:
        self.counts[bisect.bisect_left(self.buckets, seconds)] += 1
        self.total += seconds

    def collect(self):
        cumulative, running = [], 0
        for bound, n in zip((*map(str, self.buckets), "+Inf"), self.counts, strict=True):
            running += n
            cumulative.append((bound, running))
        yield HistogramMetricFamily(f"{PREFIX}_processing_seconds", "Processing time of one frame",
                                    buckets=cumulative, sum_value=self.total)


class Metrics:
    """The /metrics registry of one web server: collector over the gateway plus the processing histogram."""

    def __init__(self, gateway: Any, zone_names: Any) -> None:
        self.registry = CollectorRegistry(auto_describe=False)
        self.registry.register(GatewayCollector(gateway, zone_names))
        self.processing = ProcessingHistogram()
        self.registry.register(self.processing)

    def observe_processing_us(self, processing_us: float) -> None:
        self.processing.observe(processing_us / 1e6)

    def render(self) -> bytes:
        return generate_latest(self.registry)
