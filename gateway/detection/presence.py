"""`presence`: the default detector. Warm foreground against a per-pixel background, blobs, tracks.

Per frame (whole-frame numpy, buffers allocated once per frame size; time comes from Frame.t):
1. Global change first: the median difference between frame and background over pixels that were
   background in the previous frame is added to the whole background. Ambient drift, sunlight on the whole
   scene and the offset step after an FFC are absorbed at once, never seen as foreground.
2. Foreground: pixels warmer than the background by `margin_sigma` × the measured noise (at least
   `min_margin_k`) seed blobs; pixels warmer by `hysteresis_ratio` of that grow them. Pixels that were in a
   blob in the previous frame need only the lower threshold, so a still, low-contrast person does not
   flicker. Pixels hotter than ambient + human_band_k[1] (a 45 °C machine) and masked pixels
   (`mask` polygons) are never foreground.
3. Blobs (gateway.detection.blobs): 8-connected components whose peak is at least ambient +
   human_band_k[0] and whose area is at least `min_blob_fraction` of the frame (`min_blob_floor_px` for a
   blob cut by the frame edge); people per blob by area (`person_area_fraction`).
4. Tracks (gateway.detection.tracking): stable ids across frames (Blob.track_id).
5. People or not: a blob is reported (Detection.blobs, labels, present, people) when its track was once at
   least `person_min_fraction` of a person's area, or it is cut by the frame edge with a person's width
   along it (someone entering), and it is not warming equipment (below). Small warm things are not people.
6. Background update: only where no blob is (dilated by one pixel): a person who stands or sits still is
   never absorbed. Clearly colder pixels are learned fast (a place a warm object or a person left).

Arrivals and equipment: a new blob that appears with a step (a pixel warmer than in the previous frame by
the margin) is an arrival; one that grows out of the background slowly (a machine or monitor switched on,
sunlight) is warming equipment, never reported, and learned fast. An arrival that moves is a person for
the rest of its track; one that stays in place is a person when its pixels keep changing (sway, breathing,
work) and warm equipment, learned into the background, when they stay unchanged for `learn_static_s`.

Start-up: the first frame is the background, except warm blobs in the human band relative to the ambient
(contrast to the scene, not motion): those get the ambient as background and are detected from the first
frame. They are resolved like arrivals; `ready` stays False until `warmup_frames` passed and every start-up
blob is resolved (moved or alive = a person, unchanged for `learn_static_s` = learned as equipment).

FFC: while the camera reports an FFC in progress its pixels are frozen; the last detection is repeated and
nothing is learned. The small step after it is a global change (1.).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from gateway.config import PluginConfig, PluginSections, Point, check_polygons
from gateway.detection import Blob, Detection
from gateway.detection.blobs import (
    dilate8,
    find_blobs,
    min_blob_px,
    people_in_area,
    polygon_mask,
    scipy_ndimage,
)
from gateway.detection.teach import (
    SHIFTS,
    CellMatcher,
    TaughtModel,
    TeachError,
    band_pass,
    build_cell_model,
)
from gateway.detection.tracking import Tracker
from gateway.frame import Frame
from gateway.geometry import Mounting, person_area_map


class PresenceConfig(PluginConfig):
    """Our default detector: per-pixel background model, blobs, tracks."""

    noise_sigma_k: float | None = Field(None, gt=0)  # None = measured at start-up
    margin_sigma: float = Field(6.0, gt=0)  # foreground when warmer than background by this many sigma
    min_margin_k: float = Field(0.8, gt=0)  # ... and by at least this many kelvin
    human_band_k: tuple[float, float] = (1.0, 20.0)  # skin/clothing above ambient, kelvin (1.0: heavy clothing)
    min_blob_fraction: float = Field(0.004, gt=0, lt=1)  # of the frame: smallest blob kept (0.4 %: a far person)
    person_area_fraction: float = Field(0.05, gt=0, lt=1)  # typical area of one person, for splitting
    background_alpha: float = Field(0.02, gt=0, le=1)
    warmup_frames: int = Field(8, ge=1)
    mask: list[list[Point]] = Field(default_factory=list)  # polygons to ignore (warm machines)
    track_max_distance_fraction: float = Field(0.15, gt=0, le=1)
    hysteresis_ratio: float = Field(0.5, gt=0, le=1)  # grow blobs down to this fraction of the margin
    min_blob_floor_px: int = Field(2, ge=1)  # blobs below this many pixels are never reported
    track_max_missed: int = Field(4, ge=0)  # frames a track coasts without a blob
    cold_alpha_factor: float = Field(10.0, ge=1)  # colder-than-background pixels learn this much faster
    learn_static_s: float = Field(2.0, ge=0)  # a blob that never moved, unchanged this long = equipment; 0 = never
    startup_move_fraction: float = Field(0.02, gt=0, le=1)  # of the frame diagonal: moved this far = a person
    person_hold_s: float = Field(10.0, ge=0)  # a new blob where a person was lost this recently is that person
    person_min_fraction: float = Field(0.35, gt=0, le=1)  # of person_area: smaller tracks are not people
    # teach-in of the cell (gateway/detection/teach.py, docs/detection.md): off = never used; optional =
    # used when stored; required = STOP (fault TEACH_REQUIRED) until a taught cell model exists
    teach: Literal["off", "optional", "required"] = "optional"
    teach_duration_s: float = Field(30.0, ge=5.0, le=600.0)  # how long a teach-in learns (>= one cycle)

    @field_validator("human_band_k")
    @classmethod
    def _band_ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        lo, hi = v
        if not 0 < lo < hi <= 100:
            raise ValueError(f"needs 0 < low < high <= 100 kelvin, e.g. [2, 20]; got [{lo:g}, {hi:g}]")
        return v

    @field_validator("mask")
    @classmethod
    def _mask_points(cls, v: list[list[Point]]) -> list[list[Point]]:
        return check_polygons(v)

_MAD_TO_SIGMA = 1.4826
_MIN_SIGMA_K = 0.005
_SLIVER_FRAMES = 2  # frames an edge blob is reported on arrival, before its width along the edge counts
_ALIVE_SHARE = 0.02  # share of a blob's pixels that must change for it to count as alive (moving in place)
_BLIND_SPREAD_K = 0.05  # a frame whose pixels all lie within this is uniform: not an image of a scene
_SPLIT_SHARE = 0.25  # share of a new blob's pixels in a person blob last frame that makes it a split-off
_STARTUP_SEED_K = 2.0  # first frame: a warm body is at least this much above the room (see _first_frame)
_SAMPLE_TARGET = 1024  # pixels used for the robust medians (a strided view of the frame)
# With mounting geometry, a small blob wholly in view (not cut by the frame edge) inside a guarded zone is
# dropped below this share of the smallest person anywhere in view: a standing adult seen from above
# (gateway.geometry.PERSON_TOP_M2, 0.115 m², shoulders and head) is the smallest an adult looks from any
# posture; a slight adult (5th-percentile shoulder breadth) shows about 0.6 of it, and a blob loses up to
# a third of that to the cool rim below the growing threshold (heavy clothing): 0.6 x 2/3 = 0.4 > 0.3.
# A cat (218 px under a 3 m mount, against 1015 px for the standing adult) is below it. Children below
# about 14 (the population of ISO 13855/13857's body data) can be smaller: see docs/detection.md.
_SMALL_SHARE_WITH_GEOMETRY = 0.3


def _median(values: np.ndarray) -> float:
    """Median (upper of the two middles for even sizes): np.partition without np.median's overhead."""
    k = values.size // 2
    return float(np.partition(values, k)[k])


def _drop(blobs: list[Blob], labels: np.ndarray, gone: set[int]) -> tuple[list[Blob], np.ndarray]:
    """The blobs without those labelled `gone`, whose pixels are set to 0 in `labels` (in place).

    Labels are not renumbered: Detection.labels only promises that blob.label marks that blob's pixels.
    """
    if not gone:
        return blobs, labels
    kept = []
    for b in blobs:
        if b.label in gone:
            x0, y0, x1, y1 = b.bbox
            box = labels[y0:y1, x0:x1]
            box[box == b.label] = 0
        else:
            kept.append(b)
    return kept, labels


@dataclass(slots=True)
class _Candidate:
    """A blob not yet known to be a person (it moves) or warm equipment (it stays unchanged)."""

    x: float  # centroid where it was first seen
    y: float
    born_t: float  # when it was first seen
    since_t: float  # time of the last change of its pixels
    index: np.ndarray  # flat pixel indices of its bounding box (grown by a pixel) at the last change
    values: np.ndarray  # its pixels there, then, less the global offset accumulated until then
    startup: bool  # seen in the first frame: `ready` waits for it
    arrived: bool  # appeared with a step (walked or stepped in), not by warming up in place


class PresenceDetector:
    """Default detector: warm foreground over an adaptive per-pixel background, blobs, people, tracks."""

    name = "presence"
    config_model = PresenceConfig

    def __init__(self, config: PresenceConfig | None = None) -> None:
        self.config: PresenceConfig = config if config is not None else PresenceConfig()
        scipy_ndimage()  # the blobs' scipy import now, not on the first frame with a blob
        self._shape: tuple[int, int] | None = None
        # survive reset(): set from outside (pipeline), not learned from frames
        self._taught: TaughtModel | None = None
        self._teach: _Teach | None = None
        self._blanking: np.ndarray | None = None
        self._guarded: np.ndarray | None = None
        self._mounting: Mounting | None = None
        self.reset()

    @classmethod
    def from_config(cls, config: PluginSections) -> PresenceDetector:
        return cls(config.section(PresenceConfig))

    @classmethod
    def smallest_person_px(cls, config: PluginSections, shape: tuple[int, int]) -> int:
        """Its minimum blob (min_blob_fraction of the frame, at least min_blob_floor_px): inside protective and
        warning zones a human-warm blob that moves is a person from that size on."""
        p = config.section(PresenceConfig)
        return max(int(p.min_blob_floor_px), int(round(p.min_blob_fraction * int(shape[0]) * int(shape[1]))))

    # --- state ------------------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget everything: the next frame starts a new warm-up."""
        self._shape = None
        self._frames = 0
        self._bg: np.ndarray | None = None
        self._prev: np.ndarray | None = None
        self._fg: np.ndarray = np.zeros((0, 0), dtype=bool)  # allocated per frame shape (_allocate)
        self._sigma = self.config.noise_sigma_k
        self._sigmas: list[float] = []
        self._last: Detection | None = None
        self._candidates: dict[int, _Candidate] = {}
        self._confirmed: set[int] = set()
        self._last_pos: dict[int, tuple[float, float]] = {}
        self._lost: list[tuple[float, float, float]] = []
        self._max_area: dict[int, int] = {}
        self._person_parts: set[int] = set()  # tracks that split off a person or took up a lost one
        self._low = 0.0
        self._cum_offset = 0.0
        self._matcher: CellMatcher | None = None
        self._model_mismatch = ""  # why the taught model cannot be used on this stream ("" = it can)
        self._seed_floor = False
        self._robot_now: np.ndarray = np.zeros((0, 0), dtype=bool)
        self._shift = _ShiftCheck()
        c = self.config
        self._tracker = Tracker(max_distance_px=1.0, max_missed=c.track_max_missed)

    def _allocate(self, shape: tuple[int, int]) -> None:
        c = self.config
        h, w = shape
        self._shape = shape
        self._mask = polygon_mask(shape, c.mask)
        if self._blanking is not None and self._blanking.shape == shape:
            self._mask |= self._blanking
        self._keep = ~self._mask
        self._guard = self._guarded if self._guarded is not None and self._guarded.shape == shape else None
        self._set_person_map(shape)
        self._min_px = min_blob_px(shape, c.min_blob_fraction, c.min_blob_floor_px)
        self._person_px = c.person_area_fraction * h * w
        self._person_min_px = max(self._min_px, c.person_min_fraction * self._person_px)
        # a person cut by the frame edge shows at least this much of its width along the edge
        self._edge_cut_px = max(1.0, 0.4 * float(np.sqrt(self._person_px)))
        step = max(1, int(np.sqrt(h * w / _SAMPLE_TARGET)))
        self._sample = (slice(None, None, step), slice(None, None, step))
        self._keep_sample = self._keep[self._sample]
        self._diff = np.empty(shape, dtype=np.float32)
        self._work = np.empty(shape, dtype=np.float32)
        self._fg = np.zeros(shape, dtype=bool)
        self._held = np.zeros(shape, dtype=bool)
        self._low_mask = np.zeros(shape, dtype=bool)
        self._seeds = np.zeros(shape, dtype=bool)
        self._tmp = np.zeros(shape, dtype=bool)
        self._tracker = Tracker(max_distance_px=c.track_max_distance_fraction * float(np.hypot(h, w)),
                                max_missed=c.track_max_missed)
        self._robot_now = np.zeros(shape, dtype=bool)
        self._use_taught(shape)

    def _use_taught(self, shape: tuple[int, int]) -> None:
        """Build the run-time matcher of the taught model for frames of `shape` (or say why it cannot be)."""
        self._matcher = None
        self._model_mismatch = ""
        self._seed_floor = False
        self._shift = _ShiftCheck()
        model = self._taught
        if model is None or self.config.teach == "off":
            return
        if tuple(model.shape) != tuple(shape):
            self._model_mismatch = f"taught on {model.shape[1]}x{model.shape[0]}, frames are {shape[1]}x{shape[0]}"
            return
        self._matcher = CellMatcher(model)
        self._seed_floor = True  # the background under the machinery becomes the taught floor (next frame)

    # --- teach-in and zones (called by the pipeline; see gateway/detection/teach.py) -------------------

    def teach_start(self, now: float) -> None:
        """Start learning the empty cell's machinery from the next frame on (the requester confirmed it)."""
        self._teach = _Teach(now)

    def teach_cancel(self) -> None:
        """Drop a teach-in in progress; the model in use (if any) stays."""
        self._teach = None

    @property
    def teaching(self) -> bool:
        """Whether a teach-in is collecting frames."""
        return self._teach is not None

    def teach_finish(self, now: float) -> TaughtModel:
        """The taught model from the frames since teach_start; TeachError when they cannot make one.

        Not yet in use: the caller stores it and applies it with load_taught (the same path as at start-up).
        """
        teach, self._teach = self._teach, None
        if teach is None:
            raise TeachError("no teach-in is running")
        if teach.broken:
            raise TeachError(teach.broken)
        if self._shape is None or not teach.frames:
            raise TeachError("the teach-in saw no usable frames (is the camera delivering?)")
        c = self.config
        frames = np.stack(teach.frames).astype(np.float32) + np.float32(teach.level)
        times = np.asarray(teach.times, dtype=np.float64)
        sigma = self._sigma if self._sigma is not None else 0.05
        high = max(c.min_margin_k, c.margin_sigma * sigma)
        ambient = float(np.median(frames[:, ::4, ::4]))
        return build_cell_model(frames, times, sigma, high, high * c.hysteresis_ratio, self._min_px,
                                c.human_band_k[1], ambient, detector=self.name)

    def load_taught(self, model: TaughtModel | None) -> None:
        """Use a taught cell model from the next frame on (None: none); TeachError if it is not one of ours."""
        if model is not None:
            if model.detector != self.name:
                raise TeachError(f"taught model is for detector {model.detector!r}, not {self.name!r}")
            CellMatcher(model)  # validates the arrays (raises TeachError)
        self._taught = model
        if self._shape is not None:
            self._use_taught(self._shape)

    @property
    def taught(self) -> TaughtModel | None:
        """The taught cell model in use (None: none)."""
        return self._taught

    def configure_zones(self, blanking: np.ndarray | None, guarded: np.ndarray | None) -> None:
        """The active zone set's blanking (never foreground) and guarded (protective | warning) masks.

        Applied from the next frame on; the background and the tracks are kept.
        """
        self._blanking = None if blanking is None else np.asarray(blanking, dtype=bool).copy()
        self._guarded = None if guarded is None else np.asarray(guarded, dtype=bool).copy()
        if self._shape is not None:
            c, shape = self.config, self._shape
            self._mask = polygon_mask(shape, c.mask)
            if self._blanking is not None and self._blanking.shape == shape:
                self._mask |= self._blanking
            self._keep = ~self._mask
            self._keep_sample = self._keep[self._sample]
            self._guard = self._guarded if self._guarded is not None and self._guarded.shape == shape else None

    @property
    def mounting(self) -> Mounting | None:
        """The mounting geometry in use (None = unknown: no person-size rule)."""
        return self._mounting

    def configure_mounting(self, mounting: Mounting | None) -> None:
        """Optional camera mounting (profile `mounting`): the expected size of a person at each pixel."""
        self._mounting = mounting
        if self._shape is not None:
            self._set_person_map(self._shape)

    def _set_person_map(self, shape: tuple[int, int]) -> None:
        self._person_map = None
        self._person_floor = 0.0
        if self._mounting is not None:
            pm = person_area_map(self._mounting, shape)
            seen = pm[pm > 0]
            if seen.size:
                self._person_map = pm
                # the smallest a person can look anywhere in this view (far edge, straight below)
                self._person_floor = float(seen.min())

    @property
    def noise_sigma_k(self) -> float | None:
        """The sensor noise (kelvin, one pixel, one frame) in use: configured or measured."""
        return self._sigma

    @property
    def background(self) -> np.ndarray | None:
        """The current per-pixel background (°C), for commissioning views and tests."""
        return self._bg

    # --- detection --------------------------------------------------------------------------------------

    def detect(self, frame: Frame) -> Detection:
        pixels = np.asarray(frame.pixels)
        if pixels.ndim != 2 or pixels.size == 0:
            return self._not_ready(pixels, "frame is not a 2-D image")
        if pixels.dtype != np.float32:
            pixels = pixels.astype(np.float32)
        # max - min is NaN or infinite when any pixel is: one pass for both checks
        spread = float(pixels.max()) - float(pixels.min())
        if not math.isfinite(spread):
            # a corrupt frame teaches nothing; not ready = STOP until good frames come again
            return self._not_ready(pixels, "non-finite pixels")
        if spread < _BLIND_SPREAD_K:
            # a uniform frame (saturated, covered, blinded): nothing can be seen, so nothing is known
            return self._not_ready(pixels, "uniform frame: the camera sees no contrast")
        if frame.ffc_in_progress and self._last is not None and self._last.mask.shape == pixels.shape:
            held = self._last
            return replace(held, extra={**held.extra, "ffc_hold": True})
        if pixels.shape != self._shape:
            self.reset()
            self._allocate(pixels.shape)
        if self._bg is None:
            det = self._first_frame(pixels, frame.t)
        else:
            det = self._next_frame(pixels, frame.t, learn=not frame.ffc_imminent)
        if self._teach is not None and not frame.ffc_imminent:
            self._teach.add(pixels, frame.t, self._cum_offset)
        if self._matcher is not None:
            det.scene_shift = self._shift.step(pixels, self._matcher, self._fg)
            det.extra["teach"] = "in use"
        elif self._model_mismatch:
            det.scene_shift = True
            det.extra["teach"] = self._model_mismatch
        self._last = det
        return det

    def _not_ready(self, pixels: np.ndarray, why: str) -> Detection:
        shape = pixels.shape if pixels.ndim == 2 else (0, 0)
        return Detection(present=False, mask=np.zeros(shape, dtype=bool), ready=False,
                         extra={"invalid": why})

    def _apply_floor(self) -> None:
        """Under the machinery's path the background becomes the taught floor, at today's offset."""
        m = self._matcher
        assert m is not None and self._bg is not None
        self._seed_floor = False
        s = self._sample
        sel = m.static[s] & self._keep_sample
        delta = _median((self._bg[s] - m.median[s])[sel]) if sel.any() else 0.0
        flat = self._bg.ravel()
        flat[m.dyn_index] = m.floor.ravel()[m.dyn_index] + np.float32(delta)

    def _ambient(self, pixels: np.ndarray) -> float:
        sample = pixels[self._sample][self._keep_sample]
        return _median(sample) if sample.size else _median(pixels.ravel())

    def _first_frame(self, pixels: np.ndarray, t: float) -> Detection:
        c = self.config
        self._bg = pixels.copy()
        self._prev = pixels.copy()
        ambient = self._ambient(pixels)
        lo_k, hi_k = c.human_band_k
        excess = pixels - np.float32(ambient)
        if self._matcher is not None:
            # the machinery in view is what the taught model expects at this phase, not a warm body
            self._apply_floor()
            m = self._matcher
            np.subtract(pixels, self._bg, out=self._diff)
            expect = m.expected(self._diff)
            flat = excess.ravel()
            flat[m.dyn_index] = np.minimum(flat[m.dyn_index], self._diff.ravel()[m.dyn_index] - expect)
        # start-up contrast to the scene: seeded from 2 K (warm floor materials, a belt a kelvin above the
        # room are not bodies), grown to half of that; the lower human band counts from the second frame on
        start_k = max(lo_k, _STARTUP_SEED_K)
        warm = (excess >= np.float32(start_k * 0.5)) & (excess <= np.float32(hi_k)) & self._keep
        seeds = warm & (excess >= np.float32(start_k))
        labels, blobs = find_blobs(pixels, warm, seeds, self._min_px, self._person_px)
        if blobs:
            # contrast to the scene: a warm body present at start-up is foreground from frame one
            # (not dilated: the rim below the band stays background, so the blob keeps its shape in frame 2)
            self._bg[labels > 0] = np.float32(ambient)
        self._frames = 1
        self._diff[...] = pixels - self._bg
        return self._finish(pixels, t, ambient, labels, blobs, learn=False)

    def _next_frame(self, pixels: np.ndarray, t: float, learn: bool) -> Detection:
        c = self.config
        bg, diff, fg_prev = self._bg, self._diff, self._fg
        assert bg is not None and self._prev is not None
        self._frames += 1
        s = self._sample
        calm = self._keep_sample & ~fg_prev[s]
        np.subtract(pixels, bg, out=diff)
        sample = diff[s][calm]
        offset = _median(sample) if sample.size else 0.0
        bg += np.float32(offset)
        diff -= np.float32(offset)
        self._cum_offset += offset
        if self._matcher is not None:
            if self._seed_floor:
                self._apply_floor()
                np.subtract(pixels, bg, out=diff)
            m = self._matcher
            last = self._last
            expect = m.expected(diff, m.busy_blocks([b.bbox for b in last.blobs]) if last is not None else None)
            flat = diff.ravel()
            flat[m.dyn_index] -= expect
            robot = self._robot_now.ravel()
            robot[m.dyn_index] = expect > np.float32(self._low or 0.4)
        if c.noise_sigma_k is None and learn and (self._frames <= c.warmup_frames + 1 or self._frames % 8 == 0):
            self._measure_noise(pixels, calm)
        sigma = self._sigma if self._sigma is not None else 0.1
        high = max(c.min_margin_k, c.margin_sigma * sigma)
        low = high * c.hysteresis_ratio
        self._low = low
        ambient = self._ambient(pixels)
        low_mask, seeds, tmp = self._low_mask, self._seeds, self._tmp
        np.greater_equal(diff, np.float32(low), out=low_mask)
        low_mask &= self._keep
        np.less_equal(pixels, np.float32(ambient + c.human_band_k[1]), out=tmp)
        low_mask &= tmp
        np.greater_equal(diff, np.float32(high), out=seeds)
        seeds |= fg_prev
        # inside the frame a blob needs min_blob_px; cut by the frame edge (someone entering) less
        labels, blobs = find_blobs(pixels, low_mask, seeds, self._min_px, self._person_px,
                                   min_peak_c=ambient + c.human_band_k[0], edge_min_px=c.min_blob_floor_px)
        return self._finish(pixels, t, ambient, labels, blobs, learn=learn)

    def _measure_noise(self, pixels: np.ndarray, calm: np.ndarray) -> None:
        s = self._sample
        step = (pixels[s] - self._prev[s])[calm]  # type: ignore[index]
        if step.size < 8:
            return
        step -= np.float32(_median(step))
        estimate = max(_MIN_SIGMA_K, _MAD_TO_SIGMA * _median(np.abs(step)) / np.sqrt(2.0))
        if self._frames <= self.config.warmup_frames + 1:
            self._sigmas.append(estimate)
            self._sigma = float(np.median(self._sigmas))
        else:
            self._sigma = 0.995 * self._sigma + 0.005 * estimate  # type: ignore[operator]

    def _finish(self, pixels: np.ndarray, t: float, ambient: float, labels: np.ndarray,
                blobs: list[Blob], learn: bool) -> Detection:
        c = self.config
        blobs = self._tracker.update(blobs)
        self._pixels_now = pixels
        self._hot_c = ambient + c.human_band_k[1]
        blobs, labels, gradual = self._resolve(pixels, t, labels, blobs)
        self._labels_now = labels
        self._ages = {tr.track_id: tr.age for tr in self._tracker.tracks}
        self._all_blobs = blobs  # every tracked blob of this frame, people or not (for inspection)
        people_labels = {b.label for b in blobs if self._is_person(b)}
        if learn:
            held = np.isin(labels, [b.label for b in blobs if b.label not in gradual]) \
                if len(gradual) else labels > 0
            fast = np.isin(labels, list(gradual)) if gradual else None
            self._learn(pixels, held, fast, [b.bbox for b in blobs])
        blobs, labels = _drop(blobs, labels, {b.label for b in blobs} - people_labels)
        fg = labels > 0
        self._fg[...] = fg
        np.copyto(self._prev, pixels)  # type: ignore[arg-type]
        ready = self._frames >= c.warmup_frames and not any(k.startup for k in self._candidates.values())
        if self._person_map is not None and blobs:  # people per blob by the expected size where it is
            h, w = pixels.shape
            pm = self._person_map
            blobs = [Blob(b.label, b.area, b.centroid, b.bbox, b.peak_c, b.mean_c,
                          people_in_area(b.area, float(pm[min(h - 1, max(0, int(b.centroid[1]))),
                                                          min(w - 1, max(0, int(b.centroid[0])))])),
                          b.track_id) for b in blobs]
        people = sum(b.people for b in blobs)
        return Detection(present=bool(blobs), mask=fg, blobs=tuple(blobs), labels=labels, people=people,
                         ready=ready,
                         extra={"ambient_c": ambient, "noise_sigma_k": self._sigma,
                                "min_blob_px": self._min_px, "candidates": len(self._candidates)})

    def _edge_cut(self, labels: np.ndarray, b: Blob) -> int:
        """How many of the blob's pixels lie on the frame edges (0 = inside the frame).

        Summed over the edges it touches: someone entering across a corner shows their width on two edges.
        """
        h, w = labels.shape
        x0, y0, x1, y1 = b.bbox
        cut = 0
        if x0 == 0:
            cut += int(np.count_nonzero(labels[y0:y1, 0] == b.label))
        if x1 == w:
            cut += int(np.count_nonzero(labels[y0:y1, w - 1] == b.label))
        if y0 == 0:
            cut += int(np.count_nonzero(labels[0, x0:x1] == b.label))
        if y1 == h:
            cut += int(np.count_nonzero(labels[h - 1, x0:x1] == b.label))
        return cut

    def _is_person(self, b: Blob) -> bool:
        """Report a blob as a person: person-sized once (or cut by the frame edge), and not warming equipment.

        A small warm thing in view (a cat, a hot part) stays below `person_min_fraction` of a person's
        area for its whole track; a person entering through the frame edge is small only while it touches
        it, and shows at least 0.4 × a person's width along that edge (from its third frame on).
        """
        area = max(b.area, self._max_area.get(b.track_id, 0))
        person_min = self._person_min_px
        edge_cut_px = self._edge_cut_px
        if self._person_map is not None:  # mounting geometry: the expected size of a person right here
            h, w = self._person_map.shape  # the frame's shape
            cx = min(w - 1, max(0, int(b.centroid[0])))
            cy = min(h - 1, max(0, int(b.centroid[1])))
            person_min = max(self._min_px, self.config.person_min_fraction * float(self._person_map[cy, cx]))
            # a person crossing the edge shows their shoulders' width along it: that of the top view, whose
            # smallest in this view is the floor (the map's larger values at the image edges are the side
            # view, which lies across the edge, not along it)
            edge_cut_px = max(1.0, 0.4 * math.sqrt(self._person_floor))
        big = area >= person_min or b.track_id in self._person_parts
        cut = self._edge_cut(self._labels_now, b)
        # the first frames of an entry show a sliver that nothing tells from a cat's nose: report it;
        # from the third frame on a person shows a person's width along the edge, a cat does not
        at_edge = cut >= edge_cut_px or (cut > 0 and self._ages.get(b.track_id, 1) <= _SLIVER_FRAMES)
        cand = self._candidates.get(b.track_id)
        if cand is not None and cand.startup:
            return b.area >= 0.5 * self._person_px  # held until resolved; small ones are not people
        if cand is not None and not cand.arrived:
            return False  # warming up in place (a machine switched on, sunlight): not a person
        # no fixed person size where it matters: inside a protective or warning zone (everywhere when the
        # zones are not known) anything human-warm that arrived or moves is a person from the minimum blob
        # on (a far person, a child, a crouching person; a cat too: the safe side of the error)
        if big or at_edge:
            return True
        if self._person_map is not None and area < _SMALL_SHARE_WITH_GEOMETRY * self._person_floor:
            # mounting known: smaller than any person anywhere in this view could be, and not part of one
            # (a person half out of view shows a person's width along the edge: at_edge above)
            return False
        return self._in_guard(b) and not self._hot_rim(b)

    def _hot_rim(self, b: Blob) -> bool:
        """Whether a blob borders pixels hotter than the human band: the rim of a hot part, not a person."""
        h, w = self._labels_now.shape
        x0, y0, x1, y1 = b.bbox
        win = (slice(max(0, y0 - 1), min(h, y1 + 1)), slice(max(0, x0 - 1), min(w, x1 + 1)))
        grown = dilate8(self._labels_now[win] == b.label)
        return bool(np.any(grown & (self._pixels_now[win] > np.float32(self._hot_c))))

    def _in_guard(self, b: Blob) -> bool:
        guard = self._guard
        if guard is None:
            return True
        x0, y0, x1, y1 = b.bbox
        win = (slice(y0, y1), slice(x0, x1))
        return bool(np.any(guard[win] & (self._labels_now[win] == b.label)))

    def _resolve(self, pixels: np.ndarray, t: float, labels: np.ndarray,
                 blobs: list[Blob]) -> tuple[list[Blob], np.ndarray, set[int]]:
        """Sort blobs into people, arrivals still to be resolved, warming equipment and static equipment.

        A new blob that appears with a step (some pixel warmer than in the previous frame by the
        detection margin) is an arrival; one that grows out of the background slowly is warming equipment
        (or sunlight) and is learned fast instead of held, unless a step appears in it later (someone walks
        into it). An arrival that moves more than `startup_move_fraction` of the frame diagonal is a person
        for the rest of its track; so is one whose pixels keep changing (beyond noise) during its first
        `learn_static_s` (alive where it stands), a new blob that was mostly part of a person's blob in the
        previous frame (people who stood together part), and a new blob that appears where a person was
        lost a moment ago (a flicker of a still person). An arrival that never moved and whose pixels stay
        unchanged for `learn_static_s` is warm equipment: it is learned into the background.
        Returns the blobs, the label image and the labels of warming (gradual) blobs.
        """
        c = self.config
        assert self._bg is not None and self._prev is not None
        first = self._frames == 1
        move_px = max(2.0, c.startup_move_fraction * math.hypot(*pixels.shape))
        sigma = self._sigma or 0.1
        step_k = max(c.min_margin_k, c.margin_sigma * sigma)
        change_k = step_k
        contrast = pixels  # offset-compensated in _snapshot / below: bg learning must not look like change
        learned: list[Blob] = []
        gradual: set[int] = set()
        hidden = [(tr.x, tr.y) for tr in self._tracker.tracks if tr.track_id in self._confirmed and tr.merged]
        for b in blobs:
            tid = b.track_id
            self._max_area[tid] = max(b.area, self._max_area.get(tid, 0))
            if tid in self._confirmed:
                self._last_pos[tid] = b.centroid
                continue
            x0, y0, x1, y1 = b.bbox
            if any(x0 <= x < x1 and y0 <= y < y1 for x, y in hidden):
                self._candidates.pop(tid, None)  # a person is inside this blob (merged with it)
                self._confirmed.add(tid)
                self._last_pos[tid] = b.centroid
                continue
            cand = self._candidates.get(tid)
            stepped = first or self._stepped(pixels, labels, b, step_k)
            if cand is None:
                if self._split_off(labels, b) or any(
                        math.hypot(b.centroid[0] - x, b.centroid[1] - y) <= 2 * move_px for x, y, _ in self._lost):
                    self._confirmed.add(tid)
                    self._person_parts.add(tid)  # a part of a person (an arm, the last of them leaving)
                    self._last_pos[tid] = b.centroid
                    continue
                index, values = self._snapshot(labels, b, contrast)
                self._candidates[tid] = _Candidate(b.centroid[0], b.centroid[1], t, t, index, values, first,
                                                   stepped)
                if not stepped:
                    gradual.add(b.label)
                continue
            if cand.startup and self._frames == 2:
                # frame 1 found it by the human band, frame 2 by the background: anchor it on the latter
                cand.x, cand.y = b.centroid
                cand.index, cand.values = self._snapshot(labels, b, contrast)
                continue
            if not cand.arrived:
                if not stepped:
                    gradual.add(b.label)
                    continue
                cand.arrived = True  # something stepped into it: from now on an arrival
                cand.x, cand.y, cand.born_t, cand.since_t = b.centroid[0], b.centroid[1], t, t
                cand.index, cand.values = self._snapshot(labels, b, contrast)
                continue
            if math.hypot(b.centroid[0] - cand.x, b.centroid[1] - cand.y) > move_px:
                del self._candidates[tid]  # it walks: a person, for good
                self._confirmed.add(tid)
                self._last_pos[tid] = b.centroid
                continue
            now = contrast.ravel()[cand.index] - np.float32(self._cum_offset)
            # alive = a share of its pixels changed by the detection margin (a sway moves its outline);
            # a few pixels at the rim of a large static warm region flicker with noise and drift
            need = max(c.min_blob_floor_px, _ALIVE_SHARE * b.area)
            if int(np.count_nonzero(np.abs(now - cand.values) > change_k)) >= need:
                cand.index, cand.values = self._snapshot(labels, b, contrast)
                cand.since_t = t
            if cand.since_t > cand.born_t and t - cand.born_t >= c.learn_static_s:
                del self._candidates[tid]  # alive where it stands (sways, breathes, works): a person
                self._confirmed.add(tid)
                self._last_pos[tid] = b.centroid
            elif c.learn_static_s > 0 and t - cand.since_t >= c.learn_static_s:
                learned.append(b)
                del self._candidates[tid]
        live = {tr.track_id for tr in self._tracker.tracks}
        for tid in [k for k in self._candidates if k not in live]:
            del self._candidates[tid]  # gone before it was resolved
        for tid in [k for k in self._confirmed if k not in live]:
            x, y = self._last_pos.pop(tid, (np.nan, np.nan))
            self._lost.append((x, y, t))
            self._confirmed.discard(tid)
        for tid in [k for k in self._max_area if k not in live]:
            del self._max_area[tid]
        self._person_parts &= live
        self._lost = [e for e in self._lost if t - e[2] <= c.person_hold_s]
        if not learned:
            return blobs, labels, gradual
        for b in learned:
            here = dilate8(labels == b.label)
            self._bg[here] = pixels[here]
        gone = {b.label for b in learned}
        blobs, labels = _drop(blobs, labels, gone)
        return blobs, labels, gradual - gone

    def _split_off(self, labels: np.ndarray, b: Blob) -> bool:
        """Whether a new blob was mostly part of a reported (person) blob in the previous frame.

        When people who stood together part, the one who stays still gets a new track without any step in
        its pixels: it is still a person, not warming equipment.
        """
        x0, y0, x1, y1 = b.bbox
        win = (slice(y0, y1), slice(x0, x1))
        was = self._fg[win][labels[win] == b.label]  # self._fg: the previous frame's reported blobs
        return bool(was.size) and float(was.mean()) >= _SPLIT_SHARE

    def _stepped(self, pixels: np.ndarray, labels: np.ndarray, b: Blob, step_k: float) -> bool:
        """Whether some pixel of the blob got warmer than in the previous frame by `step_k` (an arrival)."""
        x0, y0, x1, y1 = b.bbox
        win = (slice(y0, y1), slice(x0, x1))
        inside = labels[win] == b.label
        jump = pixels[win][inside] - self._prev[win][inside]  # type: ignore[index]
        return bool(jump.size) and float(jump.max()) >= step_k

    def _snapshot(self, labels: np.ndarray, blob: Blob, contrast: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x0, y0, x1, y1 = blob.bbox
        h, w = labels.shape
        ys, xs = np.mgrid[max(0, y0 - 1):min(h, y1 + 1), max(0, x0 - 1):min(w, x1 + 1)]
        index = (ys * w + xs).ravel()
        return index, contrast.ravel()[index] - np.float32(self._cum_offset)

    def _learn(self, pixels: np.ndarray, held: np.ndarray, fast: np.ndarray | None,
               boxes: list[tuple[int, int, int, int]]) -> None:
        """Blend the frame into the background except under held blobs (dilated by one pixel).

        Clearly colder pixels learn `cold_alpha_factor` times faster (a place a warm thing left), and so do
        `fast` pixels (warming equipment, learned instead of held).
        """
        c = self.config
        bg, work = self._bg, self._work
        assert bg is not None
        if boxes:  # dilate only around the blobs (their union box and a pixel more), not the whole frame
            h, w = held.shape
            win = (slice(max(0, min(b[1] for b in boxes) - 1), min(h, max(b[3] for b in boxes) + 1)),
                   slice(max(0, min(b[0] for b in boxes) - 1), min(w, max(b[2] for b in boxes) + 1)))
            grown = self._held
            grown[...] = False
            grown[win] = dilate8(held[win])
            held = grown
        if self._frames <= c.warmup_frames:
            alpha_warm = alpha_cold = 1.0 / self._frames  # running mean over the warm-up frames
        else:
            alpha_warm = c.background_alpha
            alpha_cold = min(1.0, c.background_alpha * c.cold_alpha_factor)
        np.subtract(pixels, bg, out=work)
        # only clearly colder pixels go fast: a plain sign test would bias the background below the mean
        cold = work < np.float32(-self._low)
        if fast is not None:
            cold |= fast
        work *= np.float32(alpha_warm)
        if alpha_cold != alpha_warm:
            np.multiply(work, np.float32(alpha_cold / alpha_warm), out=work, where=cold)
        if boxes:
            np.copyto(work, np.float32(0.0), where=held)
        if self._matcher is not None:  # under the machinery the background is its floor, not the machine
            np.copyto(work, np.float32(0.0), where=self._robot_now)
        bg += work


_TEACH_MAX_FRAMES = 1200  # a longer teach-in keeps every 2nd, 4th, ... frame (memory stays ~ 46 MB at 160×120)


class _Teach:
    """Frames collected during a teach-in (float16 relative to the first frame's level, offset-compensated)."""

    def __init__(self, now: float) -> None:
        self.t0 = now
        self.frames: list[np.ndarray] = []
        self.times: list[float] = []
        self.level = 0.0
        self.stride = 1
        self._seen = 0
        self.broken = ""  # why these frames cannot make a model ("" = they can)

    def add(self, pixels: np.ndarray, t: float, cum_offset: float) -> None:
        if self.frames and pixels.shape != self.frames[0].shape:
            self.broken = (f"the frame size changed during the teach-in ({self.frames[0].shape[1]}x"
                           f"{self.frames[0].shape[0]} to {pixels.shape[1]}x{pixels.shape[0]})")
            self.frames, self.times = [], []
        if self.broken:
            return
        self._seen += 1
        if (self._seen - 1) % self.stride:
            return
        if not self.frames:
            self.level = float(np.median(pixels[::4, ::4])) - cum_offset
        self.frames.append((pixels - np.float32(cum_offset + self.level)).astype(np.float16))
        self.times.append(t)
        if len(self.frames) >= _TEACH_MAX_FRAMES:
            self.frames, self.times = self.frames[::2], self.times[::2]
            self.stride *= 2


class _ShiftCheck:
    """Whether the scene still lines up with the taught one: its structure (band-passed) is compared with the
    taught structure at no shift and at small shifts. The work is spread over a cycle of frames (the live
    structure in STRIPS row strips, then one comparison per frame), so no frame pays for all of it.
    Shifted = a moved copy matches clearly better than the unmoved one, or the unmoved one has lost most of
    the taught agreement; two bad cycles in a row raise it, two good ones clear it."""

    STRIPS = 4
    CYCLE = STRIPS + 1 + len(SHIFTS)

    def __init__(self) -> None:
        self.step_i = 0
        self.live: np.ndarray | None = None
        self.scores: list[float] = []
        self.bad = 0
        self.good = 0
        self.shifted = False

    def step(self, pixels: np.ndarray, m: CellMatcher, fg: np.ndarray) -> bool:
        i = self.step_i
        if i < self.STRIPS:
            h = pixels.shape[0]
            if self.live is None or self.live.shape != pixels.shape:
                self.live = np.zeros(pixels.shape, dtype=np.float32)
            y0, y1 = i * h // self.STRIPS, (i + 1) * h // self.STRIPS
            a, b = max(0, y0 - 4), min(h, y1 + 4)  # the 9 px box needs 4 rows either side
            part = band_pass(pixels[a:b])[y0 - a:y0 - a + (y1 - y0)]
            self.live[y0:y1] = part * (m.static[y0:y1] & ~fg[y0:y1])
        elif i == self.STRIPS:
            self.scores = [_corr(self.live, m.ref_band)]  # type: ignore[arg-type]
        else:
            dx, dy = SHIFTS[i - self.STRIPS - 1]
            self.scores.append(_corr(self.live, _shifted(m.ref_band, dx, dy)))  # type: ignore[arg-type]
        self.step_i += 1
        if self.step_i == self.CYCLE:
            self.step_i = 0
            s0, best = self.scores[0], max(self.scores[1:])
            bad = (best > s0 + 0.15 and best > 0.2) or s0 < 0.35 * max(m.shift_score, 0.1)
            if bad:
                self.bad, self.good = self.bad + 1, 0
            else:
                self.good, self.bad = self.good + 1, 0
            if self.bad >= 2:
                self.shifted = True
            elif self.good >= 2:
                self.shifted = False
        return self.shifted


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    na = float(np.sqrt(np.vdot(a, a)))
    nb = float(np.sqrt(np.vdot(b, b)))
    return 0.0 if na == 0 or nb == 0 else float(np.vdot(a, b)) / (na * nb)


def _shifted(a: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """`a` moved by (dx, dy) pixels, zeros where nothing moved in (a moved camera sees the scene moved)."""
    out = np.zeros_like(a)
    h, w = a.shape
    ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
    xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
    out[yd, xd] = a[ys, xs]
    return out
