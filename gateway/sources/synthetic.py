"""Synthetic source (`source.kind: synthetic`): a simulated Lepton 3.5 over a scripted work cell.

The scene (people, equipment, window, objects) comes from gateway/sources/scene.py; this module is the
camera: fixed-pattern noise, spatially correlated temporal noise, frame-level jitter, an offset that drifts
between flat-field corrections (FFC) and steps at each one, 0.01 K TLinear quantisation, telemetry, the
scripted faults and the pacing. Every frame carries the ground truth in `Frame.truth`.
Deterministic for a seed. See docs/synthetic.md for the model and how close it is to a real Lepton.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field, field_validator

from gateway.config import PluginConfig
from gateway.frame import KELVIN_OFFSET, Frame, Telemetry
from gateway.scenario import EventSpec, Scenario, load_scenario
from gateway.sources import EndOfStream, SourceError, ZoneOutline
from gateway.sources.scene import SceneRenderer

if TYPE_CHECKING:
    from gateway.events import EventLog


class SyntheticConfig(PluginConfig):
    """Simulated Lepton 3.5 work cell."""

    width: int = Field(160, ge=8, le=1024)
    height: int = Field(120, ge=6, le=1024)
    fps: float = Field(8.7, gt=0, le=1000)
    seed: int = 1
    scenario: str = "demo"  # a built-in scenario name or a path to a scenario YAML file
    mounting_height_m: float = Field(3.0, gt=0.5, le=20)
    speed: float = Field(1.0, ge=0, le=1000)  # 1 = real time, 0 = as fast as possible
    loop: bool = True
    hfov_deg: float = Field(57.0, gt=5, lt=170)  # Lepton 3.5: 57 degrees horizontal
    noise_k: float = Field(0.018, ge=0, le=5)  # temporal noise per pixel and frame (see docs/synthetic.md)
    ffc_interval_s: float = Field(180.0, ge=0, le=3600)  # automatic FFC period; 0 = only the scenario's FFCs

    @field_validator("scenario")
    @classmethod
    def _scenario_loads(cls, v: str) -> str:
        load_scenario(v)  # a bad scenario is a bad profile (exit 2 before any port opens)
        return v

FFC_IMMINENT_S = 2.0  # the Lepton raises "FFC imminent" this long before the shutter closes
FFC_FREEZE_S = (1.0, 3.0)  # shutter closed: the image repeats
FFC_STEP_K = (0.03, 0.12)  # size of the offset left after an FFC: the step is at least 0.03 K
OFFSET_DRIFT_K_PER_S = 0.10 / 180  # std of the offset drift rate between FFCs
FPN_PIXEL_K = 0.045  # fixed-pattern noise: per pixel, per column, per row
FPN_COLUMN_K = 0.01
FPN_ROW_K = 0.02
FRAME_JITTER_K = 0.0055  # the whole frame moves together by this much (std) from frame to frame
NOISE_NEIGHBOUR = (0.26, 0.34)  # smoothing weights of the temporal noise along x and y (neighbour corr ~0.5)
TLINEAR_STEP_K = 0.01
NOISE_BANK = 128  # precomputed temporal-noise fields (at most NOISE_BANK_BYTES of them)
NOISE_BANK_BYTES = 16 * 2**20
INTERNAL_FRAMES_PER_FRAME = 3  # the Lepton runs at ~26 Hz inside and exports every third frame

_NORMAL, _STALL, _DISCONNECT = 0, 1, 2


@dataclass(slots=True)
class _Ffc:
    start: int  # absolute slot where the shutter closes
    end: int  # first slot after it opened again


class FfcSchedule:
    """When the camera does FFCs: every `interval_s` of camera time, plus scripted and requested ones."""

    def __init__(self, fps: float, interval_s: float, rng: np.random.Generator) -> None:
        self.fps = fps
        self.rng = rng
        self.interval = round(interval_s * fps) if interval_s > 0 else 0
        self.imminent = round(FFC_IMMINENT_S * fps)
        self.pending: list[_Ffc] = []
        self.next_auto = self.interval
        self.completed = 0
        self.last_end: int | None = None

    def _freeze_slots(self, seconds: float | None) -> int:
        s = seconds if seconds is not None else float(self.rng.uniform(*FFC_FREEZE_S))
        return max(1, round(s * self.fps))

    def add(self, start: int, freeze_s: float | None = None) -> None:
        """Schedule an FFC whose freeze starts at absolute slot `start`."""
        self.pending.append(_Ffc(start, start + self._freeze_slots(freeze_s)))
        self.pending.sort(key=lambda f: f.start)

    def advance(self, slot: int) -> tuple[bool, bool, int]:
        """(imminent, in progress, FFCs completed since the last call) at absolute `slot`."""
        while self.interval and self.next_auto <= slot + self.imminent:
            start = self.next_auto
            self.next_auto += self.interval
            clash = any(abs(f.start - start) < self.imminent + 10 * self.fps for f in self.pending)
            if not clash:
                self.add(start)
        done = 0
        while self.pending and self.pending[0].end <= slot:
            self.last_end = self.pending.pop(0).end
            self.completed += 1
            done += 1
        if not self.pending:
            return False, False, done
        head = self.pending[0]
        in_progress = head.start <= slot
        imminent = not in_progress and head.start - self.imminent <= slot
        return imminent, in_progress, done


class SyntheticSource:
    """A simulated Lepton 3.5 (8.7 Hz, 160×120 or any size from 16×12) with scripted scene and faults."""

    kind = "synthetic"
    config_model = SyntheticConfig

    def __init__(self, config: SyntheticConfig, zones: Sequence[ZoneOutline] | None = None,
                 scenario: Scenario | None = None, *, epoch: float | None = None) -> None:
        """`epoch`: on virtual time (speed 0), the time of slot 0 (cameras of one scene share it, so their
        frames come in step); None = time.monotonic() at open()."""
        self.config = config
        self.epoch = epoch
        self.fps = config.fps
        self.realtime = config.speed > 0
        self.scenario = scenario if scenario is not None else load_scenario(config.scenario)
        self.zones = list(zones or [])
        self.width, self.height = config.width, config.height
        self.n_slots = max(1, round(self.scenario.duration_s * self.fps))
        self._opened = False
        self._ffc_requested = False

    @classmethod
    def from_config(cls, config: SyntheticConfig, *, zones: Sequence[ZoneOutline] = (),
                    events: EventLog | None = None) -> SyntheticSource:
        return cls(config, zones=zones)

    @classmethod
    def frame_shape(cls, config: SyntheticConfig) -> tuple[int, int]:
        return int(config.height), int(config.width)

    # --- set-up ------------------------------------------------------------------------------------

    def _build(self) -> None:
        c, sc = self.config, self.scenario
        h, w = self.height, self.width
        mount = sc.mounting_height_m if sc.mounting_height_m is not None else c.mounting_height_m
        self.renderer = SceneRenderer(sc, w, h, mount, c.hfov_deg, c.seed, self.zones)
        sw, sh = sc.scene_size
        # camera moves (someone knocked the camera): from slot first on, the image is offset by (dx, dy) px
        self.moves = sorted((round(ev.t * self.fps), ev.dx * w / sw, ev.dy * h / sh)
                            for ev in sc.events if ev.kind == "camera_move")
        rng = np.random.default_rng([c.seed, 202])
        self.fpn = (FPN_PIXEL_K * rng.standard_normal((h, w))
                    + FPN_COLUMN_K * rng.standard_normal((1, w))
                    + FPN_ROW_K * rng.standard_normal((h, 1))).astype(np.float32)
        self.noise_rng = np.random.default_rng([c.seed, 303])
        self.event_rng = np.random.default_rng([c.seed, 404])
        interval = sc.ffc_interval_s if sc.ffc_interval_s is not None else c.ffc_interval_s
        self.ffc = FfcSchedule(self.fps, interval, np.random.default_rng([c.seed, 505]))
        kx, ky = NOISE_NEIGHBOUR
        self._noise_gain = np.float32(c.noise_k / math.sqrt((1 + 2 * kx * kx) * (1 + 2 * ky * ky)))
        self._noise_bank = self._make_noise_bank()
        self._noise_i = self._noise_j = 0
        # per scenario slot: stalls, disconnects, frozen spans, and frame faults
        self.slot_kind = np.zeros(self.n_slots, dtype=np.int8)
        self.frozen = np.zeros(self.n_slots, dtype=bool)
        self.frame_faults: dict[int, EventSpec] = {}
        self.ffc_events: list[tuple[int, float | None]] = []
        for ev in sc.events:
            first = round(ev.t * self.fps)
            span = slice(first, min(self.n_slots, first + max(1, round(ev.seconds() * self.fps))))
            if ev.kind == "stall":
                self.slot_kind[span] = _STALL
            elif ev.kind == "disconnect":
                self.slot_kind[span] = _DISCONNECT
            elif ev.kind == "frozen":
                self.frozen[span] = True
            elif ev.kind == "ffc":
                self.ffc_events.append((first, ev.duration_s))
            elif ev.kind == "camera_move":
                pass  # applied to the scene in _frame
            else:
                for k in range(first, min(self.n_slots, first + ev.frames)):
                    self.frame_faults[k] = ev

    def open(self) -> None:
        """Start the scenario; a second open() (a reconnect) continues where the camera was."""
        if self._opened:
            self._t_real0 = time.monotonic() - self._slot / (self.fps * max(self.config.speed, 1e-9))
            return
        self._build()
        self._opened = True
        self._slot: int = 0  # absolute frame slot of the camera (time = slot / fps)
        self._loop_start = 0
        self._loops = 0
        self._seq = 0
        self._t0 = time.monotonic()
        self._t_real0 = self._t0
        if self.epoch is not None and not self.realtime:
            self._t0 = self.epoch
        self._last_pixels: np.ndarray | None = None
        self._last_telemetry: Telemetry | None = None
        self._hold: np.ndarray | None = None  # the image the camera repeats during an FFC
        self._offset_k = float(self.event_rng.uniform(*FFC_STEP_K))
        self._offset_rate = float(self.event_rng.normal(0, OFFSET_DRIFT_K_PER_S))
        self._offset_since = 0
        self._schedule_loop_ffcs()

    def _schedule_loop_ffcs(self) -> None:
        for first, freeze_s in self.ffc_events:
            self.ffc.add(self._loop_start + first, freeze_s)

    def request_ffc(self) -> bool:
        """Run an FFC now (as a PLC's FFC request would): the freeze starts with the next frame.

        Safe to call from another thread than the one reading: it only sets a flag that read() takes up.
        """
        self._ffc_requested = True
        return True

    # --- reading -----------------------------------------------------------------------------------

    def read(self, timeout: float) -> Frame | None:
        """The next frame; None when a scripted stall outlasts `timeout`; SourceError while disconnected."""
        if not self._opened:
            raise SourceError("synthetic source: open() first")
        deadline = time.monotonic() + timeout
        stall_budget = max(1, math.ceil(timeout * self.fps))
        stalled = 0
        while True:
            local = self._slot - self._loop_start
            if local >= self.n_slots:
                if not self.config.loop:
                    raise EndOfStream(f"synthetic scenario {self.scenario.name!r} ended")
                self._loop_start = self._slot
                self._loops += 1
                self._schedule_loop_ffcs()
                continue
            if self.realtime:
                due = self._t_real0 + self._slot / (self.fps * self.config.speed)
                now = time.monotonic()
                if due > deadline:
                    time.sleep(max(0.0, deadline - now))
                    return None
                if due > now:
                    time.sleep(due - now)
                elif now - due > 1.0:  # far behind (debugger, suspend): resynchronise
                    self._t_real0 += now - due
            if self._ffc_requested:
                self._ffc_requested = False
                self.ffc.add(self._slot, None)
            kind = self.slot_kind[local]
            slot = self._slot
            self._slot += 1
            if kind == _STALL:
                stalled += 1
                if not self.realtime and stalled >= stall_budget:
                    return None
                continue
            if kind == _DISCONNECT:
                raise SourceError(f"synthetic camera disconnected (scripted, t={local / self.fps:.1f} s)")
            return self._frame(local, slot)

    def close(self) -> None:
        pass

    # --- one frame ---------------------------------------------------------------------------------

    def ambient_c(self, slot: int) -> float:
        """Room temperature at absolute slot (camera time): the scenario's ambient plus its drift."""
        d = self.scenario.drift
        return self.scenario.ambient_c + d.amplitude_k * math.sin(2 * math.pi * slot / self.fps / d.period_s)

    def _camera_noise(self) -> np.ndarray:
        """Spatially correlated temporal noise plus the frame-level jitter.

        Drawing 20 000 normals per frame is the largest cost, so each frame sums two of a bank of
        precomputed noise fields (never the same pair twice in a row) and scales by 1/sqrt(2).
        """
        k = len(self._noise_bank)
        i = (self._noise_i + int(self.noise_rng.integers(1, k))) % k
        j = (self._noise_j + int(self.noise_rng.integers(1, k))) % k
        if i == j:
            j = (j + 1) % k
        self._noise_i, self._noise_j = i, j
        out = self._noise_bank[i] + self._noise_bank[j]
        out += np.float32(self.noise_rng.normal(0, FRAME_JITTER_K))
        return out

    def _make_noise_bank(self) -> np.ndarray:
        h, w = self.height, self.width
        k = int(min(NOISE_BANK, max(8, NOISE_BANK_BYTES // (4 * h * w))))
        n = self.noise_rng.standard_normal((k, h + 2, w + 2), dtype=np.float32)
        kx, ky = NOISE_NEIGHBOUR
        rows = n[:, :, 1:-1] + np.float32(kx) * (n[:, :, :-2] + n[:, :, 2:])
        bank = rows[:, 1:-1] + np.float32(ky) * (rows[:, :-2] + rows[:, 2:])
        bank *= self._noise_gain / np.float32(math.sqrt(2.0))
        return np.ascontiguousarray(bank)

    def _frame(self, local: int, slot: int) -> Frame:
        t_scene = local / self.fps
        imminent, in_progress, done = self.ffc.advance(slot)
        for _ in range(done):  # each FFC leaves a new small offset of the other sign, which then drifts
            offset = self._offset_k + self._offset_rate * (slot - self._offset_since) / self.fps
            self._offset_k = -math.copysign(float(self.event_rng.uniform(*FFC_STEP_K)), offset)
            self._offset_rate = float(self.event_rng.normal(0, OFFSET_DRIFT_K_PER_S))
            self._offset_since = slot
            self._hold = None
        ambient = self.ambient_c(slot)
        scene, truth = self.renderer.render(t_scene, ambient)
        if self.moves:
            scene = self._moved(scene, local)
        fault = None
        telemetry = None
        if in_progress:
            if self._hold is None:
                self._hold = self._last_pixels if self._last_pixels is not None else self._sense(scene, slot)
            pixels = self._hold.copy()
        elif self.frozen[local] and self._last_pixels is not None:
            pixels = self._last_pixels.copy()
            telemetry = self._last_telemetry
            fault = "frozen"
        else:
            pixels = self._sense(scene, slot)
            self._last_pixels = pixels.copy()  # the consumer may write into the frame it gets
        if telemetry is None:
            telemetry = self._telemetry(slot, ambient, imminent, in_progress)
            self._last_telemetry = telemetry
        ev = self.frame_faults.get(local)
        if ev is not None and not in_progress:
            pixels = self._apply_fault(pixels, ev)
            fault = ev.kind
        self._seq += 1
        t = time.monotonic() if self.realtime else self._t0 + slot / self.fps
        meta = {"scenario": self.scenario.name, "scenario_t": round(t_scene, 4), "loop": self._loops,
                "slot": slot}
        if fault:
            meta["fault"] = fault
        return Frame(pixels=pixels, seq=self._seq, t=t, telemetry=telemetry, ffc_imminent=imminent,
                     ffc_in_progress=in_progress, truth=truth, meta=meta)

    def _moved(self, scene: np.ndarray, local: int) -> np.ndarray:
        """The scene as a camera moved by the camera_move events so far sees it (edges repeated)."""
        dx = sum(m[1] for m in self.moves if m[0] <= local)
        dy = sum(m[2] for m in self.moves if m[0] <= local)
        ix, iy = round(dx), round(dy)
        if ix == 0 and iy == 0:
            return scene
        h, w = scene.shape
        cols = np.clip(np.arange(w) - ix, 0, w - 1)
        rows = np.clip(np.arange(h) - iy, 0, h - 1)
        return scene[rows[:, None], cols[None, :]]

    def _sense(self, scene: np.ndarray, slot: int) -> np.ndarray:
        """What the sensor reports for a scene: plus fixed pattern, offset, noise; TLinear-quantised."""
        offset = self._offset_k + self._offset_rate * (slot - self._offset_since) / self.fps
        img = scene + self.fpn
        img += self._camera_noise()
        img += np.float32(offset + KELVIN_OFFSET)
        np.multiply(img, np.float32(1 / TLINEAR_STEP_K), out=img)
        np.rint(img, out=img)
        img *= np.float32(TLINEAR_STEP_K)
        img -= np.float32(KELVIN_OFFSET)
        return img

    def _telemetry(self, slot: int, ambient: float, imminent: bool, in_progress: bool) -> Telemetry:
        t_cam = slot / self.fps
        uptime_ms = int(1000 * t_cam) + 5000  # the camera booted a few seconds before streaming
        last = self.ffc.last_end
        state = 2 if in_progress else 1 if imminent else 3 if self.ffc.completed else 0
        return Telemetry(frame_counter=INTERNAL_FRAMES_PER_FRAME * slot, uptime_ms=uptime_ms,
                         fpa_temp_c=round(ambient + 8.0 + 1.5 * (1 - math.exp(-t_cam / 900)), 2),
                         ffc_state=state, ffc_desired=imminent,
                         last_ffc_ms=None if last is None else int(1000 * last / self.fps) + 5000,
                         tlinear_enabled=True, tlinear_resolution=TLINEAR_STEP_K)

    def _apply_fault(self, pixels: np.ndarray, ev: EventSpec) -> np.ndarray:
        if ev.kind == "resolution":
            h, w = ev.shape or (60, 80)
            if (h, w) == pixels.shape:
                h, w = max(1, pixels.shape[0] // 2), max(1, pixels.shape[1] // 2)
            rows = (np.arange(h) * pixels.shape[0] // h)[:, None]
            cols = (np.arange(w) * pixels.shape[1] // w)[None, :]
            return pixels[rows, cols].copy()
        out = pixels.copy()
        value = np.float32(np.nan) if ev.kind == "nan" else np.float32(ev.value_c)
        if ev.fraction >= 1.0:
            out[...] = value
        else:
            hit = self.event_rng.random(out.shape) < ev.fraction
            out[hit] = value
        return out


def noise_statistics(frames_c: np.ndarray) -> dict[str, float]:
    """Noise and texture figures of an empty scene (N×H×W °C), to compare synthetic and real frames.

    Texture figures are robust (scaled median absolute deviation), so a few warm objects do not dominate.
    Frame pairs that are identical (FFC freezes) are left out of the difference figures.
    """
    from scipy.ndimage import gaussian_filter

    f = np.asarray(frames_c, dtype=np.float64)
    d = np.diff(f, axis=0) if f.ndim == 3 else np.zeros((0, 1, 1))
    d = d[np.any(d != 0, axis=(1, 2))]
    if len(d) < 2:
        raise ValueError("noise_statistics: needs an N×H×W stack with at least three frames that differ")
    means = d.mean(axis=(1, 2), keepdims=True)
    local = d - means
    mean_img = f.mean(axis=0)
    a, b = local[:, :, :-1].ravel(), local[:, :, 1:].ravel()
    return {
        "frames": int(f.shape[0]),
        "temporal_std_k": float(np.median(f.std(axis=0))),
        "detrended_temporal_std_k": float(np.median((f - f.mean(axis=(1, 2), keepdims=True)).std(axis=0))),
        "diff_std_k": float(d.std()),
        "diff_local_std_k": float(local.std()),
        "diff_global_std_k": float(means.std()),
        "diff_abs_p99_k": float(np.percentile(np.abs(d), 99)),
        "diff_zero_fraction": float(np.mean(d == 0)),
        "diff_neighbour_corr": float(np.corrcoef(a, b)[0, 1]),
        "texture_hp_std_k": _robust_std(mean_img - gaussian_filter(mean_img, 3)),
        "neighbour_step_std_k": _robust_std(np.diff(mean_img, axis=1)),
    }


def _robust_std(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=np.float64).ravel()
    return float(1.4826 * np.median(np.abs(x - np.median(x))))
