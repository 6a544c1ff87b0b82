"""Evaluation: detectors against ground truth, frame by frame, as the paper measures them.

`thermal-gateway eval DIR... --detector NAMES` (gateway/cli/eval.py) feeds the same frames to every named detector (each input
starts with a fresh detector) and counts, per detector and per input, the paper's confusion matrix
(TP, FP, TN, FN; a "positive" is a frame with a person), accuracy by the paper's Eq. 1
((TP + TN) / (TP + TN + FP + FN)), recall (TP / (TP + FN)), false-positive rate (FP / (FP + TN)), and the
per-frame latency of `detect()` (time.perf_counter_ns around the call) as p50 / p99 / max in µs.
A ratio whose denominator is zero is None (null in JSON, "n/a" in print), never a crash.

Inputs: recording folders (and anything `gateway.recording.load_recording` reads), `synthetic:NAME` for a
built-in scenario (`synthetic:all` for every built-in one), or a scenario .yaml path; synthetic inputs are
rendered by `gateway.sources.synthetic.SyntheticSource` at speed 0 without looping, until EndOfStream.

Which frames are scored: a frame counts only when it has ground truth (`truth` is not None) and is valid:
2-D, the shape of the input's first frame, every pixel finite. Invalid frames are not given to the
detectors at all (in the gateway they are faults handled by the stream-health checks, not detector
input); frames without truth are given to the detectors (so their state stays current) but not scored.
Both are counted in `unscored`. A detector's `present` is the decision scored, also while it reports
`ready=False` (those frames are counted in `not_ready`: the gateway would hold STOP there anyway).

The reusable API: `evaluate(inputs, detector_kinds, profile) -> list[DetectorScore]`, then
`format_report`, `format_summary_table` (Markdown), `scores_to_json`, `plot_decisions`.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gateway.detection import DETECTORS, Detector, make_detector
from gateway.frame import Frame, Truth
from gateway.pipeline import MountingAwareDetector, TeachableDetector
from gateway.profile import MountingConfig, Profile, load_profile
from gateway.recording import Recording, RecordingError, load_recording

SYNTHETIC_PREFIX = "synthetic:"
# A synthetic source that keeps returning nothing (a scripted stall) is given up after this many reads.
MAX_EMPTY_READS = 10_000
MAX_SOURCE_ERRORS = 100


class EvaluationError(ValueError):
    """An input or a detector that cannot be evaluated; the message says which and why."""


# --- results ------------------------------------------------------------------------------------------

def ratio(numerator: int, denominator: int) -> float | None:
    """numerator / denominator, or None when the denominator is zero."""
    return numerator / denominator if denominator else None


@dataclass
class Confusion:
    """The paper's confusion matrix: a positive is a frame with a person in it."""

    tp: int = 0
    fp: int = 0
    tn: int = 0
    fn: int = 0

    def add(self, predicted: bool, actual: bool) -> None:
        if actual:
            if predicted:
                self.tp += 1
            else:
                self.fn += 1
        elif predicted:
            self.fp += 1
        else:
            self.tn += 1

    def merged(self, other: Confusion) -> Confusion:
        return Confusion(self.tp + other.tp, self.fp + other.fp, self.tn + other.tn, self.fn + other.fn)

    @property
    def frames(self) -> int:
        return self.tp + self.fp + self.tn + self.fn

    @property
    def accuracy(self) -> float | None:
        """The paper's Eq. 1: (TP + TN) / (TP + TN + FP + FN)."""
        return ratio(self.tp + self.tn, self.frames)

    @property
    def recall(self) -> float | None:
        return ratio(self.tp, self.tp + self.fn)

    @property
    def fpr(self) -> float | None:
        return ratio(self.fp, self.fp + self.tn)

    def share(self, cell: str) -> float | None:
        """One cell as a fraction of all scored frames (the four add up to 1, TP + TN is the accuracy)."""
        return ratio(getattr(self, cell), self.frames)


@dataclass(frozen=True)
class Latency:
    """Per-frame detect() time in µs: median, 99th percentile and maximum (None without frames)."""

    p50: float | None
    p99: float | None
    max: float | None

    @classmethod
    def from_ns(cls, samples_ns: np.ndarray) -> Latency:
        if samples_ns.size == 0:
            return cls(None, None, None)
        us = samples_ns.astype(np.float64) / 1000.0
        p50, p99 = np.percentile(us, [50, 99])
        return cls(float(p50), float(p99), float(us.max()))

    def to_dict(self) -> dict:
        return {k: None if v is None else round(v, 1) for k, v in (("p50", self.p50), ("p99", self.p99),
                                                                   ("max", self.max))}


@dataclass
class InputScore:
    """One detector on one input: counts, latency, and the per-frame decisions for plotting."""

    path: str
    detector: str
    confusion: Confusion
    latency_ns: np.ndarray  # one sample per frame given to the detector
    decisions: np.ndarray  # int8 per input frame: 1 positive, 0 negative, -1 not given to the detector
    truth: np.ndarray  # int8 per input frame: 1 person, 0 none, -1 not scored
    unscored: dict[str, int] = field(default_factory=dict)
    not_ready: int = 0
    note: str = ""  # e.g. the raw14 scale used

    @property
    def latency(self) -> Latency:
        return Latency.from_ns(self.latency_ns)

    def to_dict(self) -> dict:
        return {"path": self.path, **_counts_dict(self.confusion), "latency_us": self.latency.to_dict(),
                "frames_in_input": int(self.truth.size), "unscored": dict(self.unscored),
                "not_ready": self.not_ready, "note": self.note}


@dataclass
class DetectorScore:
    """One detector over all inputs, with the same per input."""

    detector: str
    settings: dict
    recordings: list[InputScore] = field(default_factory=list)

    @property
    def confusion(self) -> Confusion:
        total = Confusion()
        for r in self.recordings:
            total = total.merged(r.confusion)
        return total

    @property
    def latency(self) -> Latency:
        if not self.recordings:
            return Latency(None, None, None)
        return Latency.from_ns(np.concatenate([r.latency_ns for r in self.recordings]))

    @property
    def not_ready(self) -> int:
        return sum(r.not_ready for r in self.recordings)

    def to_dict(self) -> dict:
        return {"detector": self.detector, **_counts_dict(self.confusion),
                "latency_us": self.latency.to_dict(), "not_ready": self.not_ready,
                "settings": self.settings, "recordings": [r.to_dict() for r in self.recordings]}


def _counts_dict(c: Confusion) -> dict:
    return {"frames": c.frames, "tp": c.tp, "fp": c.fp, "tn": c.tn, "fn": c.fn,
            "accuracy": c.accuracy, "recall": c.recall, "fpr": c.fpr}


def scores_to_json(scores: Sequence[DetectorScore]) -> list[dict]:
    """The `--json` document: one object per detector, with the same per input under `recordings`."""
    return [s.to_dict() for s in scores]


# --- inputs -------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class EvalInput:
    """One thing to evaluate on: a recording on disk or a synthetic scenario."""

    name: str  # as shown and written to JSON
    kind: str  # "recording" or "synthetic"
    target: str  # the path, or the scenario name / YAML path


def _builtin_scenarios() -> list[str]:
    try:
        from gateway.scenario import builtin_scenarios
    except ImportError as err:
        raise EvaluationError(f"synthetic inputs need gateway.scenario, which is not available ({err})") from None
    return builtin_scenarios()


def _check_scenario(name_or_path: str) -> None:
    try:
        from gateway.scenario import load_scenario
    except ImportError as err:
        raise EvaluationError(f"synthetic inputs need gateway.scenario, which is not available ({err})") from None
    try:
        load_scenario(name_or_path)
    except ValueError as err:  # ScenarioError names the file, the key and what is allowed
        raise EvaluationError(str(err)) from None


def resolve_inputs(inputs: Sequence[str | Path]) -> list[EvalInput]:
    """Turn command-line inputs into EvalInputs; every one is checked before anything runs."""
    out: list[EvalInput] = []
    for raw in inputs:
        text = str(raw)
        if text.startswith(SYNTHETIC_PREFIX):
            name = text[len(SYNTHETIC_PREFIX):]
            if not name:
                raise EvaluationError(f"{text!r}: give a scenario name after 'synthetic:', or 'synthetic:all'")
            names = _builtin_scenarios() if name == "all" else [name]
            if not names:
                raise EvaluationError("synthetic:all: there are no built-in scenarios")
            for n in names:
                _check_scenario(n)
                out.append(EvalInput(f"{SYNTHETIC_PREFIX}{n}", "synthetic", n))
            continue
        p = Path(text)
        if p.suffix.lower() in (".yaml", ".yml"):
            if not p.is_file():
                raise EvaluationError(f"{p}: no such scenario file")
            _check_scenario(text)
            out.append(EvalInput(text, "synthetic", text))
        elif p.is_dir() or (p.is_file() and p.suffix.lower() == ".y16"):
            out.append(EvalInput(text, "recording", text))
        else:
            raise EvaluationError(f"{p}: no such recording folder, .y16 file or scenario .yaml "
                                  "(or use synthetic:NAME for a built-in scenario)")
    if not out:
        raise EvaluationError("no inputs given")
    return out


def _recording_frames(rec: Recording) -> Iterator[Frame]:
    period = 1.0 / rec.fps if rec.fps else 0.0
    for i in range(len(rec)):
        t = float(rec.times[i]) if rec.times is not None and np.isfinite(rec.times[i]) else i * period
        yield Frame(pixels=rec.frames[i], seq=i + 1, t=t, truth=rec.truths[i], meta={"index": i})


def _synthetic_frames(target: str, profile: Profile) -> Iterator[Frame]:
    try:
        from gateway.sources import EndOfStream, SourceError
        from gateway.sources.synthetic import SyntheticSource
    except ImportError as err:
        raise EvaluationError(f"synthetic inputs need gateway.sources.synthetic, which is not available ({err})") from None
    config = profile.source.synthetic.model_copy(update={"scenario": target, "speed": 0.0, "loop": False})
    source = SyntheticSource(config)
    try:
        source.open()
    except (ValueError, OSError) as err:  # ScenarioError is a ValueError
        raise EvaluationError(f"{SYNTHETIC_PREFIX}{target}: {err}") from None
    empty = errors = 0
    try:
        while True:
            try:
                frame = source.read(0.0)
            except EndOfStream:
                return
            except SourceError:  # a scripted disconnect: the gateway would fault and reopen; carry on
                errors += 1
                if errors > MAX_SOURCE_ERRORS:
                    raise EvaluationError(f"{SYNTHETIC_PREFIX}{target}: the source kept failing") from None
                continue
            if frame is None:
                empty += 1
                if empty > MAX_EMPTY_READS:
                    raise EvaluationError(f"{SYNTHETIC_PREFIX}{target}: the source stopped delivering frames")
                continue
            empty = 0
            yield frame
    finally:
        source.close()


def _invalid_reason(pixels: np.ndarray, shape: tuple[int, ...] | None) -> str | None:
    if pixels.ndim != 2 or min(pixels.shape) < 2:
        return "invalid shape"
    if shape is not None and pixels.shape != shape:
        return "shape change"
    if not np.isfinite(pixels).all():
        return "non-finite pixels"
    return None


# --- the evaluation -----------------------------------------------------------------------------------

Progress = Callable[[str, int, int | None], None]  # input name, frames done, total (None when unknown)


def _build_detectors(kinds: Sequence[str], profile: Profile) -> list[Detector]:
    detectors = []
    for kind in kinds:
        if kind not in DETECTORS:
            raise EvaluationError(f"detector {kind!r} is unknown; allowed: {', '.join(DETECTORS)}")
        try:
            detectors.append(make_detector(profile.detector, kind))
        except ImportError as err:
            raise EvaluationError(f"detector {kind!r} is not available here ({err})") from None
    return detectors


def evaluate(inputs: Sequence[str | Path | EvalInput], detector_kinds: Sequence[str],
             profile: Profile | None = None, kelvin_per_count: float | None = None,
             progress: Progress | None = None, teach_frames: int = 0,
             notes: list[str] | None = None, scenario_mounting: bool = True) -> list[DetectorScore]:
    """Run every detector on every input (fresh detectors per input, the same frames for all).

    `teach_frames` N > 0: detectors with a teach-in learn the cell on frames [0, N) of each input through
    the live path (teach_start, the frames through detect(), teach_finish, save and load of the model,
    load_taught); those frames are not scored. An input of at most N frames is scored without a teach-in.
    Detectors without a teach-in see the same frames and are not scored on them either. One-time remarks
    (a detector without teach-in, a refused teach-in) are appended to `notes`.

    `profile` gives the detector settings (and the synthetic source's settings); default: built-in
    defaults. `kelvin_per_count` scales raw14 recordings (default: profile.source.replay.kelvin_per_count).

    Mounting geometry: the profile's `mounting` is given to every detector that takes one
    (configure_mounting). When the profile has none and `scenario_mounting` is true, a synthetic input's
    detectors get the mounting the scene was rendered with (scenario_mounting_config: its height, looking
    straight down, the source's field of view), as an integrator would enter it for that camera; a note says
    so. Recordings carry no mounting: without a profile `mounting` they are evaluated without geometry.
    """
    profile = profile or load_profile(None)
    kinds = list(dict.fromkeys(k.strip() for k in detector_kinds if k.strip()))
    if not kinds:
        raise EvaluationError("no detector named; e.g. --detector motion,regions,hybrid")
    resolved: list[EvalInput] = []
    for item in inputs:
        resolved.extend([item] if isinstance(item, EvalInput) else resolve_inputs([item]))
    if not resolved:
        raise EvaluationError("no inputs given")
    if kelvin_per_count is not None and not kelvin_per_count > 0:
        raise EvaluationError(f"kelvin per count must be positive, got {kelvin_per_count}")
    _build_detectors(kinds, profile)  # fail on an unknown or unavailable detector before any work
    kpc = kelvin_per_count if kelvin_per_count is not None else profile.source.replay.kelvin_per_count
    if teach_frames < 0:
        raise EvaluationError(f"--teach-frames must be 0 or more, got {teach_frames}")
    notes = notes if notes is not None else []
    if teach_frames:
        for det in _build_detectors(kinds, profile):
            if not isinstance(det, TeachableDetector):
                notes.append(f"{det.name}: has no teach-in; it ignores --teach-frames (the first "
                             f"{teach_frames} frames of each input are not scored for it either)")
    use_scene = scenario_mounting and profile.mounting is None
    if any(inp.kind == "synthetic" for inp in resolved):
        if profile.mounting is not None:
            notes.append("mounting geometry from the profile for every input")
        elif use_scene:
            notes.append("synthetic inputs: the scene's own mounting geometry (its height, looking straight down, "
                         "the source's field of view) is given to the detectors, as the profile has none "
                         "(--no-scenario-mounting: without geometry)")
        else:
            notes.append("no mounting geometry (--no-scenario-mounting and none in the profile)")
    scores = [DetectorScore(detector=k, settings=_settings(profile, k)) for k in kinds]
    for inp in resolved:
        results = _evaluate_input(inp, kinds, profile, kpc, progress, teach_frames, notes, use_scene)
        for score, result in zip(scores, results, strict=True):
            score.recordings.append(result)
    return scores


def _settings(profile: Profile, kind: str) -> dict:
    det = profile.detector
    parts = {"hybrid": ("motion", "regions")}.get(kind, (kind,))
    return {p: getattr(det, p).model_dump(mode="json") for p in parts if hasattr(det, p)}


def _finish_teach(det: TeachableDetector, kind: str, now: float, name: str, notes: list[str]) -> str:
    """teach_finish, then the model through a file and back (as the gateway stores and loads it)."""
    from gateway.detection.teach import TaughtModel, TeachError

    try:
        model = det.teach_finish(now)
        with tempfile.TemporaryDirectory() as tmp:
            path = model.save(Path(tmp) / f"{kind}.npz")
            det.load_taught(TaughtModel.load(path))
    except TeachError as err:
        notes.append(f"{name}: {kind}: teach-in refused: {err}")
        return f"teach-in refused ({kind})"
    return f"taught on {model.frames} frames ({model.duration_s:.1f} s, {kind})"


def scenario_mounting_config(target: str, profile: Profile) -> MountingConfig:
    """The mounting a synthetic scenario is rendered with, as a profile `mounting` would give it.

    The synthetic camera looks straight down from the scenario's `mounting_height_m` (else the source's) with
    the source's horizontal field of view and square pixels: vfov = 2 atan(tan(hfov / 2) × H / W).
    """
    from gateway.scenario import load_scenario

    syn = profile.source.synthetic
    scenario = load_scenario(target)
    height = scenario.mounting_height_m if scenario.mounting_height_m is not None else syn.mounting_height_m
    vfov = math.degrees(2 * math.atan(math.tan(math.radians(syn.hfov_deg) / 2) * syn.height / syn.width))
    return MountingConfig(height_m=height, tilt_deg=0.0, hfov_deg=syn.hfov_deg, vfov_deg=vfov)


def _evaluate_input(inp: EvalInput, kinds: list[str], profile: Profile, kpc: float,
                    progress: Progress | None, teach_frames: int = 0,
                    notes: list[str] | None = None, scenario_mounting: bool = False) -> list[InputScore]:
    note = ""
    notes = notes if notes is not None else []
    total: int | None = None
    if inp.kind == "recording":
        try:
            rec = load_recording(inp.target, kelvin_per_count=kpc)
        except RecordingError as err:
            raise EvaluationError(str(err)) from None
        if rec.units == "raw14":
            note = f"raw14 scaled at {kpc:g} K/count around 20 °C at the median"
        frames: Iterator[Frame] = _recording_frames(rec)
        total = len(rec)
    else:
        frames = _synthetic_frames(inp.target, profile)
    detectors = _build_detectors(kinds, profile)
    mounting = profile.mounting
    if mounting is None and scenario_mounting and inp.kind == "synthetic":
        mounting = scenario_mounting_config(inp.target, profile)
    for det in detectors:
        if mounting is not None and isinstance(det, MountingAwareDetector):
            det.configure_mounting(mounting)
    teach = teach_frames
    if teach and total is not None and total <= teach:
        teach = 0
        note = "; ".join(x for x in (note, f"{total} frames, not more than --teach-frames: scored without "
                                     "teach-in") if x)
    teachers = [det if teach > 0 and isinstance(det, TeachableDetector) else None for det in detectors]
    teach_notes = [""] * len(kinds)
    confusions = [Confusion() for _ in kinds]
    latencies: list[list[int]] = [[] for _ in kinds]
    not_ready = [0] * len(kinds)
    decisions: list[list[int]] = [[] for _ in kinds]
    truth_row: list[int] = []
    unscored: dict[str, int] = {}
    shape: tuple[int, ...] | None = None
    last_t = 0.0
    for n, frame in enumerate(frames):
        if progress is not None and n % 16 == 0:
            progress(inp.name, n, total)
        if teach and n == 0:
            for teacher in teachers:
                if teacher is not None:
                    teacher.teach_start(frame.t)
        if teach and n == teach:
            for i, (det, teacher) in enumerate(zip(detectors, teachers, strict=True)):
                if teacher is not None:
                    teach_notes[i] = _finish_teach(teacher, det.name, last_t, inp.name, notes)
        last_t = frame.t
        pixels = np.asarray(frame.pixels)
        reason = _invalid_reason(pixels, shape)
        if reason is None and shape is None:
            shape = pixels.shape
        if reason is None and frame.truth is None:
            unscored["no ground truth"] = unscored.get("no ground truth", 0) + 1
        elif reason is not None:
            unscored[reason] = unscored.get(reason, 0) + 1
        scored = reason is None and frame.truth is not None
        if teach and n < teach:
            if scored:
                unscored["teach-in"] = unscored.get("teach-in", 0) + 1
            scored = False
        actual = bool(frame.truth.human_present) if scored and frame.truth is not None else False
        truth_row.append(int(actual) if scored else -1)
        for i, det in enumerate(detectors):
            if reason is not None:
                decisions[i].append(-1)
                continue
            t0 = time.perf_counter_ns()
            try:
                d = det.detect(frame)
            except Exception as err:
                raise EvaluationError(f"{inp.name}: detector {kinds[i]!r} failed on frame {n}: "
                                      f"{type(err).__name__}: {err}") from err
            latencies[i].append(time.perf_counter_ns() - t0)
            decisions[i].append(int(bool(d.present)))
            if scored:
                confusions[i].add(bool(d.present), actual)
                if not d.ready:
                    not_ready[i] += 1
    if progress is not None:
        progress(inp.name, len(truth_row), len(truth_row))
    truth = np.asarray(truth_row, dtype=np.int8)
    return [InputScore(path=inp.name, detector=kinds[i], confusion=confusions[i],
                       latency_ns=np.asarray(latencies[i], dtype=np.int64),
                       decisions=np.asarray(decisions[i], dtype=np.int8), truth=truth,
                       unscored=dict(unscored), not_ready=not_ready[i],
                       note="; ".join(x for x in (note, teach_notes[i]) if x))
            for i in range(len(kinds))]


# --- printing -----------------------------------------------------------------------------------------

def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100.0 * x:.1f}%"


def _us(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.0f}"


def format_confusion(c: Confusion, indent: str = "  ") -> str:
    """The confusion matrix laid out as in the paper's Tables 1-3, shares of all scored frames."""
    def cell(name: str) -> str:
        share = c.share(name)
        return f"{name.upper()} {getattr(c, name):>6} ({'  n/a' if share is None else f'{100 * share:5.1f}'}%)"
    return "\n".join(line.rstrip() for line in (
        f"{indent}{'':18}{'detected: person':<22}{'detected: no person':<22}",
        f"{indent}{'actual: person':<18}{cell('tp'):<22}{cell('fn'):<22}",
        f"{indent}{'actual: no person':<18}{cell('fp'):<22}{cell('tn'):<22}",
    ))


def _figures_line(c: Confusion, lat: Latency) -> str:
    return (f"accuracy {_pct(c.accuracy)}  recall {_pct(c.recall)}  false-positive rate {_pct(c.fpr)}  "
            f"latency µs p50 {_us(lat.p50)} p99 {_us(lat.p99)} max {_us(lat.max)}")


def format_report(scores: Sequence[DetectorScore]) -> str:
    """Per detector: each input, then all inputs together; matrix, ratios and latency."""
    out: list[str] = []
    for s in scores:
        out.append(f"=== {s.detector}  ({json.dumps(s.settings, separators=(',', ':'))})")
        for r in s.recordings:
            extra = []
            if r.unscored:
                extra.append("unscored: " + ", ".join(f"{v} {k}" for k, v in sorted(r.unscored.items())))
            if r.not_ready:
                extra.append(f"{r.not_ready} scored while not ready")
            if r.note:
                extra.append(r.note)
            out.append(f"--- {r.path}: {r.confusion.frames} of {r.truth.size} frames scored"
                       + (f" ({'; '.join(extra)})" if extra else ""))
            out.append(format_confusion(r.confusion))
            out.append("  " + _figures_line(r.confusion, r.latency))
        if len(s.recordings) > 1:
            c = s.confusion
            out.append(f"--- all {len(s.recordings)} inputs: {c.frames} frames scored")
            out.append(format_confusion(c))
            out.append("  " + _figures_line(c, s.latency))
        out.append("")
    out.append(format_summary_table(scores))
    return "\n".join(out)


def format_summary_table(scores: Sequence[DetectorScore], per_input: bool = True) -> str:
    """A Markdown table: one row per detector and input (and all inputs), for docs and comparisons."""
    head = ("| detector | input | frames | TP | FP | TN | FN | accuracy | recall | FPR | p50 µs | p99 µs | max µs |\n"
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    rows = [head]

    def row(det: str, name: str, c: Confusion, lat: Latency) -> str:
        return (f"| {det} | {name} | {c.frames} | {c.tp} | {c.fp} | {c.tn} | {c.fn} | {_pct(c.accuracy)} | "
                f"{_pct(c.recall)} | {_pct(c.fpr)} | {_us(lat.p50)} | {_us(lat.p99)} | {_us(lat.max)} |")

    for s in scores:
        if per_input:
            for r in s.recordings:
                rows.append(row(s.detector, Path(r.path).name if not r.path.startswith(SYNTHETIC_PREFIX)
                                else r.path, r.confusion, r.latency))
        if not per_input or len(s.recordings) > 1:
            rows.append(row(s.detector, "**all**", s.confusion, s.latency))
    return "\n".join(rows)


# --- plotting (Pillow) --------------------------------------------------------------------------------

# outcome colours: truth rows dark = person, light = nobody; decision rows by outcome
_COLOURS = {"tp": (46, 160, 67), "tn": (215, 220, 225), "fp": (240, 150, 30), "fn": (215, 40, 40),
            "none": (255, 255, 255), "person": (60, 60, 60), "nobody": (215, 220, 225)}
_PRIORITY = ("fn", "fp", "tp", "tn", "none")  # what a column shows when it covers several frames


def plot_decisions(scores: Sequence[DetectorScore], path: str | Path, width: int = 1200) -> Path:
    """A PNG: per input, the ground truth and each detector's decision over time, coloured by outcome."""
    try:
        from PIL import Image, ImageDraw
    except ImportError:  # Pillow is the `tools` extra, not in the gateway image
        raise EvaluationError("plotting needs Pillow: pip install 'thermal-gateway[tools]'") from None

    if not scores or not scores[0].recordings:
        raise EvaluationError("nothing to plot")
    label_w, row_h, gap, title_h = 130, 16, 4, 16
    n_inputs = len(scores[0].recordings)
    band_h = title_h + (len(scores) + 1) * (row_h + gap) + 10
    legend_h = 24
    img = Image.new("RGB", (label_w + width + 10, n_inputs * band_h + legend_h), "white")
    draw = ImageDraw.Draw(img)
    y = 4
    for k in range(n_inputs):
        truth = scores[0].recordings[k].truth
        n = int(truth.size)
        draw.text((4, y), f"{scores[0].recordings[k].path}  ({n} frames; time runs left to right)", fill="black")
        y += title_h
        cols = max(1, min(width, n))
        edges = np.linspace(0, n, cols + 1).astype(int)
        scale = width / cols
        rows: list[tuple[str, list[str]]] = [("ground truth", _truth_outcomes(truth))]
        for s in scores:
            rows.append((s.detector, _outcomes(s.recordings[k].decisions, truth)))
        for name, outcomes in rows:
            draw.text((4, y + 2), name, fill="black")
            for c in range(cols):
                chunk = outcomes[edges[c]:max(edges[c + 1], edges[c] + 1)]
                shown = next((o for o in _PRIORITY + ("person", "nobody") if o in chunk), "none")
                x0 = label_w + int(c * scale)
                x1 = label_w + int((c + 1) * scale)
                draw.rectangle((x0, y, max(x0, x1 - 1), y + row_h - 1), fill=_COLOURS[shown])
            y += row_h + gap
        y += 10
    x = 4
    for key, text in (("person", "person (truth)"), ("tp", "TP"), ("tn", "TN"), ("fp", "FP"), ("fn", "FN"),
                      ("none", "not scored")):
        draw.rectangle((x, y + 4, x + 12, y + 16), fill=_COLOURS[key], outline=(120, 120, 120))
        draw.text((x + 16, y + 4), text, fill="black")
        x += 30 + 7 * len(text)
    out = Path(path)
    img.save(out, format="PNG")
    return out


def _truth_outcomes(truth: np.ndarray) -> list[str]:
    return ["person" if t == 1 else "nobody" if t == 0 else "none" for t in truth.tolist()]


def _outcomes(decisions: np.ndarray, truth: np.ndarray) -> list[str]:
    names = {(1, 1): "tp", (0, 1): "fn", (1, 0): "fp", (0, 0): "tn"}
    return [names.get((int(d), int(t)), "none") for d, t in zip(decisions.tolist(), truth.tolist(), strict=True)]


# --- per cell: a multi-camera profile on recording sets ---------------------------------------------------
#
# `thermal-gateway eval SET... --profile P` with a profile that has `cameras:` runs the profile's cells
# offline (gateway.cell_pipeline.CellPipeline: each camera's own detector, zones and stream health, each
# cell's safety logic) on recording sets (one folder per camera, named as the cameras, as `record` writes
# them). The frames of all cameras go in the order of their time stamps (labels.csv t_s, one origin per
# set; gateway.sources.replay.due_offsets), on a virtual clock. Every telegram of a cell is one step
# scored:
# - ground truth: a person in any zone of the cell's active zone set, as the labels of the cameras that
#   zone is made of say (a labelled person's `zones`, the names of the zones of that camera's zone set 0,
#   which the synthetic sources report; the latest labelled frame of each camera). A step whose cameras
#   have no labels yet is not scored ("no ground truth"); a cell zone made of another camera zone set than
#   0 has no truth per zone and is left out of the truth (counted in `unscored` as "zone set without truth").
# - decision: the telegram says a zone of the cell is not clear (occupied, unknown, or within its clear
#   time): what the PLC sees.
# - `missed_stops`: steps where the truth has a person in a protective zone of the cell and the cell's
#   state is not STOP: the number that must be 0.

EVAL_EPOCH_S = 1000.0  # the virtual clock of an evaluated recording set starts here (seconds)


@dataclass
class CellScore:
    """One cell on one recording set (or, merged, on all of them)."""

    cell: str
    path: str
    cameras: tuple[str, ...]
    confusion: Confusion = field(default_factory=Confusion)
    steps: int = 0  # telegrams of this cell
    stops: int = 0  # ... of them STOP
    missed_stops: int = 0  # person in a protective zone (truth) while the cell was not STOP
    not_ready: int = 0  # scored steps with WARMING_UP
    unscored: dict[str, int] = field(default_factory=dict)
    # per step: seconds since the set's origin, truth (1 person, 0 none, -1 not scored), decision (1 / 0), STOP
    times: list[float] = field(default_factory=list)
    truth: list[int] = field(default_factory=list)
    decisions: list[int] = field(default_factory=list)
    stopped: list[bool] = field(default_factory=list)

    def merged(self, other: CellScore, path: str) -> CellScore:
        """Both together (the counts; the per-step lists stay with the inputs)."""
        unscored = dict(self.unscored)
        for k, v in other.unscored.items():
            unscored[k] = unscored.get(k, 0) + v
        return CellScore(self.cell, path, self.cameras, self.confusion.merged(other.confusion),
                         self.steps + other.steps, self.stops + other.stops,
                         self.missed_stops + other.missed_stops, self.not_ready + other.not_ready, unscored)

    def to_dict(self) -> dict:
        return {"cell": self.cell, "path": self.path, "cameras": list(self.cameras), **_counts_dict(self.confusion),
                "steps": self.steps, "stops": self.stops, "missed_stops": self.missed_stops,
                "not_ready": self.not_ready, "unscored": dict(self.unscored)}


def set_frames(recordings: dict[str, Recording], epoch: float = EVAL_EPOCH_S) -> Iterator[tuple[str, Frame]]:
    """(camera, frame) of every camera of a recording set in time-stamp order (ties: profile order)."""
    import heapq

    from gateway.sources.replay import due_offsets

    def stream(k: int, name: str, rec: Recording) -> Iterator[tuple[float, int, int, str]]:
        for i, offset in enumerate(due_offsets(rec).tolist()):
            yield float(offset), k, i, name

    streams = [stream(k, name, rec) for k, (name, rec) in enumerate(recordings.items())]
    for t, _, i, name in heapq.merge(*streams):
        rec = recordings[name]
        yield name, Frame(pixels=np.asarray(rec.frames[i]), seq=i + 1, t=epoch + t, truth=rec.truths[i],
                          meta={"index": i})


def evaluate_cells(inputs: Sequence[str | Path], profile: Profile, kelvin_per_count: float | None = None,
                   progress: Progress | None = None) -> list[CellScore]:
    """Every cell of `profile` (with `cameras:`) on every recording set: one CellScore per cell and set."""
    from gateway.cells import layout_of
    from gateway.recording import camera_folders

    if not profile.cameras:
        raise EvaluationError("scoring per cell needs a profile with cameras: and cells: (--profile)")
    if not inputs:
        raise EvaluationError("no recording set given")
    names = [c.name for c in layout_of(profile).cameras]
    kpc = kelvin_per_count if kelvin_per_count is not None else 0.04
    sets: list[tuple[str, dict[str, Recording]]] = []
    for raw in inputs:  # every input is read before anything runs
        try:
            folders = camera_folders(raw, names)
            sets.append((str(raw), {n: load_recording(f, kelvin_per_count=kpc) for n, f in folders.items()}))
        except RecordingError as err:
            raise EvaluationError(str(err)) from None
    out: list[CellScore] = []
    for path, recordings in sets:
        out.extend(_evaluate_set(path, recordings, profile, progress))
    return out


def _evaluate_set(path: str, recordings: dict[str, Recording], profile: Profile,
                  progress: Progress | None) -> list[CellScore]:
    from gateway.cell_pipeline import CellPipeline
    from gateway.telegram import Flag, SafetyState

    try:
        cells = CellPipeline(profile)
    except ValueError as err:  # ProfileError: e.g. a layout that does not fit the frames
        raise EvaluationError(f"{path}: {err}") from None
    plans = cells.plans
    scores = [CellScore(p.name, path, p.cameras) for p in plans]
    latest: dict[str, Truth] = {}  # each camera's latest labelled frame's truth
    none: list = [None] * len(plans)
    total = sum(len(r) for r in recordings.values())
    for n, (camera, frame) in enumerate(set_frames(recordings)):
        if progress is not None and n % 16 == 0:
            progress(path, n, total)
        if frame.truth is not None:
            latest[camera] = frame.truth
        telegrams = cells.tick(none, frame.t) + cells.process(camera, frame, none, None, frame.t)
        for telegram in telegrams:
            i = telegram.cell
            score, plan = scores[i], plans[i]
            score.steps += 1
            stop = telegram.state == SafetyState.STOP
            score.stops += stop
            zones = plan.sets[telegram.active_zone_set] if telegram.active_zone_set < len(plan.sets) else ()
            predicted = any(not telegram.zone_clear_bits & (1 << zi) for zi in range(len(zones)))
            score.times.append(round(frame.t - EVAL_EPOCH_S, 6))
            score.decisions.append(int(predicted))
            score.stopped.append(stop)
            why = ("zone set without truth" if any(src.set_index != 0 for z in zones for src in z.sources)
                   else "no ground truth" if any(name not in latest for name in plan.cameras) else "")
            if why:
                score.unscored[why] = score.unscored.get(why, 0) + 1
                score.truth.append(-1)
                continue
            occupied = [any(src.zone in p.zones for src in z.sources for p in latest[src.camera].people)
                        for z in zones]
            actual = any(occupied)
            score.truth.append(int(actual))
            score.confusion.add(predicted, actual)
            if telegram.flags & Flag.WARMING_UP:
                score.not_ready += 1
            if not stop and any(o for o, z in zip(occupied, zones, strict=True) if z.role == "protective"):
                score.missed_stops += 1
    cells.shutdown(EVAL_EPOCH_S + max((float(r.times[-1]) if r.times is not None and len(r) else 0.0)
                                      for r in recordings.values()) + 1.0)
    if progress is not None:
        progress(path, total, total)
    return scores


def format_cell_report(scores: Sequence[CellScore]) -> str:
    """Per cell: each recording set, then all sets together; confusion matrix, ratios, stops."""
    out: list[str] = []
    by_cell: dict[str, list[CellScore]] = {}
    for s in scores:
        by_cell.setdefault(s.cell, []).append(s)
    for cell, rows in by_cell.items():
        out.append(f"=== cell {cell}  (cameras {', '.join(rows[0].cameras)})")
        for r in rows:
            out.extend(_cell_lines(r, f"--- {r.path}"))
        if len(rows) > 1:
            total = rows[0]
            for r in rows[1:]:
                total = total.merged(r, "all")
            out.extend(_cell_lines(total, f"--- all {len(rows)} recording sets"))
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _cell_lines(s: CellScore, title: str) -> list[str]:
    extra = []
    if s.unscored:
        extra.append("unscored: " + ", ".join(f"{v} {k}" for k, v in sorted(s.unscored.items())))
    if s.not_ready:
        extra.append(f"{s.not_ready} scored while warming up")
    c = s.confusion
    return [f"{title}: {c.frames} of {s.steps} steps scored" + (f" ({'; '.join(extra)})" if extra else ""),
            format_confusion(c),
            f"  accuracy {_pct(c.accuracy)}  recall {_pct(c.recall)}  false-positive rate {_pct(c.fpr)}  "
            f"STOP {s.stops} of {s.steps} steps  missed stops {s.missed_stops}"]
