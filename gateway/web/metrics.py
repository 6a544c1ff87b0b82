"""Prometheus metrics of one gateway, on a registry of its own (several gateways can live in one process).

Everything is read from a `GatewaySnapshot` at scrape time (no second bookkeeping of the same numbers),
except the processing histogram, which the web server feeds with every processed frame's telegram. Today's
series keep their names and labels (they are camera 0 / cell 0 of the snapshot, i.e. the gateway of a
one-camera profile); every camera adds `thermal_gateway_camera_*{camera=...}` and every cell
`thermal_gateway_cell_*{cell=...}` (issue #15).
"""

from __future__ import annotations

import bisect
import dataclasses
import re
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING

from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily, Metric
from prometheus_client.registry import Collector

from gateway.faults import FAULTS
from gateway.telegram import SafetyState
from gateway.view import GatewaySnapshot, GatewayView, PublisherStats
from gateway.web.cameras import camera_views, cell_views

if TYPE_CHECKING:
    from gateway.events import EventLog

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"
PREFIX = "thermal_gateway"
# processing of one frame (detector + zones + safety), seconds
PROCESSING_BUCKETS = (0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25)


def _metric_name(text: str) -> str:
    return re.sub(r"[^a-zA-Z0-9_]", "_", text).strip("_").lower()


def numeric_items(stats: PublisherStats | Mapping[str, object], prefix: str = "") -> list[tuple[str, float]]:
    """A publisher's stats as (name, number) pairs: its dataclass fields (nested dataclasses and mappings
    join with '_'); text and sequences are not numbers and are left out."""
    if isinstance(stats, Mapping):
        items = [(str(k), v) for k, v in stats.items()]
    else:
        items = [(f.name, getattr(stats, f.name)) for f in dataclasses.fields(stats)]
    out: list[tuple[str, float]] = []
    for key, value in items:
        name = f"{prefix}_{key}" if prefix else key
        if isinstance(value, bool | int | float):
            out.append((_metric_name(name), float(value)))
        elif isinstance(value, PublisherStats | Mapping):
            out.extend(numeric_items(value, name))
    return out


class GatewayCollector(Collector):
    """Reads one snapshot of the gateway and the event log's counters at scrape time."""

    def __init__(self, view: GatewayView, events: EventLog) -> None:
        self.view = view
        self.events = events

    def collect(self) -> Iterator[Metric]:
        snap = self.view.snapshot()
        stats = snap.stats
        yield GaugeMetricFamily(f"{PREFIX}_fps", "Processed frames per second (recent window)", value=stats.fps)
        yield CounterMetricFamily(f"{PREFIX}_frames", "Frames processed", value=stats.frames)
        yield CounterMetricFamily(f"{PREFIX}_dropped_frames", "Frames dropped because the loop was busy",
                                  value=stats.dropped)
        yield CounterMetricFamily(f"{PREFIX}_telegrams", "Status telegrams published", value=stats.telegrams)
        yield CounterMetricFamily(f"{PREFIX}_watchdog_stops", "STOP telegrams published by the watchdog",
                                  value=stats.watchdog_stops)
        yield CounterMetricFamily(f"{PREFIX}_source_errors", "Errors reported by the frame source",
                                  value=stats.source_errors)
        yield CounterMetricFamily(f"{PREFIX}_late_telegrams",
                                  "Telegrams published later than the safety timing allows",
                                  value=stats.late_telegrams)
        events = self.events.stats()  # one consistent reading of the log's condition
        yield CounterMetricFamily(f"{PREFIX}_event_log_write_errors", "Failed writes of the persisted event log",
                                  value=events.write_errors)
        yield CounterMetricFamily(f"{PREFIX}_event_log_dropped_events", "Events lost because the disk refused them",
                                  value=events.dropped_events)
        yield GaugeMetricFamily(f"{PREFIX}_event_log_ok", "1 while the event log is written (0 = write errors)",
                                value=1.0 if events.persist_ok else 0.0)
        t = snap.telegram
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
            faults.add_metric([str(info.fault.name).lower()], 1.0 if fault_bits & int(info.fault) else 0.0)
        yield faults
        yield GaugeMetricFamily(f"{PREFIX}_people", "People counted in all zones", value=t.people if t else 0)
        clear = GaugeMetricFamily(f"{PREFIX}_zone_clear", "1 when the zone is clear (0 = occupied or unknown)",
                                  labels=["zone"])
        people = GaugeMetricFamily(f"{PREFIX}_zone_people", "People counted in the zone", labels=["zone"])
        for z in snap.zones:
            i = z.index
            clear.add_metric([z.name], float(bool(t and t.zone_clear_bits >> i & 1)))
            people.add_metric([z.name], float(t.zone_people[i] if t and i < len(t.zone_people) else 0))
        yield clear
        yield people
        yield GaugeMetricFamily(f"{PREFIX}_frame_age_seconds", "Age of the frame behind the last telegram",
                                value=(t.frame_age_ms / 1000.0) if t else 0.0)
        for name, pub_stats in snap.publishers.items():
            for key, value in numeric_items(pub_stats):
                yield GaugeMetricFamily(f"{PREFIX}_{_metric_name(name)}_{key}", f"{name} publisher: {key}",
                                        value=value)
        yield from camera_metrics(snap)
        yield from cell_metrics(snap)


def camera_metrics(snap: GatewaySnapshot) -> Iterator[Metric]:
    """One series per camera (label `camera`): its stream health (gateway.view.CameraHealth)."""
    views = camera_views(snap)
    info = GaugeMetricFamily(f"{PREFIX}_camera_info", "1 per camera: its source kind, serial and the cells it covers",
                             labels=["camera", "source_kind", "serial", "cells"])
    fps = GaugeMetricFamily(f"{PREFIX}_camera_fps", "Frames per second of the camera (recent window)",
                            labels=["camera"])
    age = GaugeMetricFamily(f"{PREFIX}_camera_frame_age_seconds", "Age of the camera's last frame",
                            labels=["camera"])
    frames = CounterMetricFamily(f"{PREFIX}_camera_frames", "Frames of the camera processed", labels=["camera"])
    dropped = CounterMetricFamily(f"{PREFIX}_camera_dropped_frames", "Frames of the camera the loop never took",
                                  labels=["camera"])
    bits = GaugeMetricFamily(f"{PREFIX}_camera_fault_bits", "The camera's own fault bits (its image path)",
                             labels=["camera"])
    ready = GaugeMetricFamily(f"{PREFIX}_camera_ready", "1 once the camera's detector has warmed up",
                              labels=["camera"])
    for view in views:
        h = view.health
        info.add_metric([h.name, h.source_kind, h.serial, ",".join(view.cells)], 1.0)
        fps.add_metric([h.name], h.fps)
        age.add_metric([h.name], h.frame_age_ms / 1000.0)
        frames.add_metric([h.name], h.frames)
        dropped.add_metric([h.name], h.dropped)
        bits.add_metric([h.name], h.fault_bits)
        ready.add_metric([h.name], 1.0 if h.ready else 0.0)
    yield from (info, fps, age, frames, dropped, bits, ready)


def cell_metrics(snap: GatewaySnapshot) -> Iterator[Metric]:
    """One series per cell (label `cell`): the state, faults, people and zones of its last telegram."""
    info = GaugeMetricFamily(f"{PREFIX}_cell_info", "1 per cell: its Modbus unit id, CANopen node id and cameras",
                             labels=["cell", "modbus_unit_id", "canopen_node_id", "cameras"])
    state = GaugeMetricFamily(f"{PREFIX}_cell_safety_state", "Safety state of the cell: 0 = STOP, 1 = SLOW, 2 = RUN",
                              labels=["cell"])
    by_name = GaugeMetricFamily(f"{PREFIX}_cell_state", "1 for the cell's current safety state",
                                labels=["cell", "state"])
    bits = GaugeMetricFamily(f"{PREFIX}_cell_fault_bits", "Fault bits of the cell's last telegram",
                             labels=["cell"])
    people = GaugeMetricFamily(f"{PREFIX}_cell_people", "People counted in the cell's zones", labels=["cell"])
    age = GaugeMetricFamily(f"{PREFIX}_cell_frame_age_seconds", "Age of the frame behind the cell's last telegram",
                            labels=["cell"])
    clear = GaugeMetricFamily(f"{PREFIX}_cell_zone_clear", "1 when the cell zone is clear (0 = occupied or unknown)",
                              labels=["cell", "zone"])
    zone_people = GaugeMetricFamily(f"{PREFIX}_cell_zone_people", "People counted in the cell zone",
                                    labels=["cell", "zone"])
    for c in cell_views(snap):
        t = c.telegram
        s = int(t.state) if t is not None else int(SafetyState.STOP)
        fault_bits = t.fault_bits if t is not None else 0
        info.add_metric([c.name, str(c.modbus_unit_id), str(c.canopen_node_id), ",".join(c.cameras)], 1.0)
        state.add_metric([c.name], s)
        for st in SafetyState:
            by_name.add_metric([c.name, st.name], 1.0 if st == s else 0.0)
        bits.add_metric([c.name], fault_bits)
        people.add_metric([c.name], t.people if t is not None else 0)
        age.add_metric([c.name], (t.frame_age_ms / 1000.0) if t is not None else 0.0)
        for i, name in enumerate(c.zone_names):
            clear.add_metric([c.name, name], float(bool(t and t.zone_clear_bits >> i & 1)))
            zone_people.add_metric([c.name, name], float(t.zone_people[i] if t and i < len(t.zone_people) else 0))
    yield from (info, state, by_name, bits, people, age, clear, zone_people)


class ProcessingHistogram(Collector):
    """Cumulative histogram of per-frame processing time (no `_created` series, no global state)."""

    def __init__(self, buckets: tuple[float, ...] = PROCESSING_BUCKETS) -> None:
        self.buckets = tuple(sorted(buckets))
        self.counts = [0] * (len(self.buckets) + 1)  # the last one is +Inf
        self.total = 0.0

    def observe(self, seconds: float) -> None:
        self.counts[bisect.bisect_left(self.buckets, seconds)] += 1
        self.total += seconds

    def collect(self) -> Iterator[Metric]:
        cumulative, running = [], 0
        for bound, n in zip((*map(str, self.buckets), "+Inf"), self.counts, strict=True):
            running += n
            cumulative.append((bound, float(running)))
        yield HistogramMetricFamily(f"{PREFIX}_processing_seconds", "Processing time of one frame",
                                    buckets=cumulative, sum_value=self.total)


class Metrics:
    """The /metrics registry of one web server: the snapshot collector plus the processing histogram."""

    def __init__(self, view: GatewayView, events: EventLog) -> None:
        self.registry = CollectorRegistry(auto_describe=False)
        self.registry.register(GatewayCollector(view, events))
        self.processing = ProcessingHistogram()
        self.registry.register(self.processing)

    def observe_processing_us(self, processing_us: float) -> None:
        self.processing.observe(processing_us / 1e6)

    def render(self) -> bytes:
        return generate_latest(self.registry)
