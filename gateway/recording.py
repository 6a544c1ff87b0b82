"""Recording folders: `frames.npy` (N×H×W), `labels.csv` (frame,human_present,count,...), `meta.json`.

A recording set (several cameras recorded together) is a folder with one recording folder per camera,
named as the cameras (`camera_folders`); their labels' `t_s` share one origin.

What `eval`, `run --replay` and `record` read and write. Also reads 16-bit PNG/TIFF sequences and raw
`.y16` files (little-endian uint16 frames, TLinear centikelvin unless told otherwise).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gateway.frame import UNITS, PersonTruth, Truth, to_celsius


class RecordingError(ValueError):
    """A recording that cannot be read; the message says which file and why."""


@dataclass
class Recording:
    """Frames in °C with their ground truth (if labelled) and metadata."""

    path: str
    frames: np.ndarray  # N×H×W float32 °C
    truths: list[Truth | None]
    fps: float
    units: str
    meta: dict = field(default_factory=dict)
    times: np.ndarray | None = None  # per-frame capture times (s) when the labels carry t_s

    def __len__(self) -> int:
        return int(self.frames.shape[0])


def _read_labels(path: Path, n: int) -> tuple[list[Truth | None], np.ndarray | None]:
    truths: list[Truth | None] = [None] * n
    if not path.exists():
        return truths, None
    times = np.full(n, np.nan)
    try:
        return _parse_labels(path, n, truths, times)
    except UnicodeDecodeError:
        raise RecordingError(f"{path}: not a text CSV file (bytes that are not UTF-8)") from None
    except csv.Error as err:
        raise RecordingError(f"{path}: not a valid CSV file: {err}") from None
    except OSError as err:
        raise RecordingError(f"{path}: cannot read: {err.strerror or err}") from None


def _parse_labels(path: Path, n: int, truths: list[Truth | None],
                  times: np.ndarray) -> tuple[list[Truth | None], np.ndarray | None]:
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        missing = {"frame", "human_present"} - set(reader.fieldnames or [])
        if missing:
            raise RecordingError(f"{path}: missing column(s) {', '.join(sorted(missing))}; "
                                 "need frame,human_present[,count]")
        for row_no, row in enumerate(reader, start=2):
            try:
                i = int(row["frame"])
                present = int(row["human_present"]) != 0
                count = int(row.get("count") or int(present))
            except (TypeError, ValueError):
                raise RecordingError(f"{path}: line {row_no}: frame, human_present and count must be integers") from None
            if not 0 <= i < n:
                raise RecordingError(f"{path}: line {row_no}: frame {i} is outside 0..{n - 1}")
            people: tuple[PersonTruth, ...] = ()
            if row.get("people"):
                try:
                    people = tuple(PersonTruth(x=p["x"], y=p["y"], zones=tuple(p.get("zones", ())))
                                   for p in json.loads(row["people"]))
                except (ValueError, KeyError, TypeError, AttributeError, RecursionError):
                    raise RecordingError(f"{path}: line {row_no}: people must be a JSON list of {{x, y, zones}}") from None
            truths[i] = Truth(human_present=present, count=count, people=people)
            t_s = row.get("t_s")
            if t_s not in (None, ""):
                try:
                    times[i] = float(t_s)
                except (TypeError, ValueError):
                    pass
    if np.isnan(times).all():
        return truths, None
    return truths, times


def load_recording(path: str | Path, units: str | None = None, kelvin_per_count: float = 0.04,
                   fps: float | None = None, width: int | None = None, height: int | None = None) -> Recording:
    """Read a recording folder, an image-sequence folder or a .y16 file into °C frames."""
    p = Path(path)
    if p.is_file() and p.suffix.lower() == ".y16":
        return _load_y16(p, units or "centikelvin", kelvin_per_count, fps, width or 160, height or 120)
    if not p.is_dir():
        raise RecordingError(f"{p}: no such recording (a folder with frames.npy, an image sequence, or a .y16 file)")
    meta_path = p / "meta.json"
    meta: dict = {}
    if meta_path.exists():
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as err:
            raise RecordingError(f"{meta_path}: not valid JSON: {err}") from None
        except OSError as err:
            raise RecordingError(f"{meta_path}: cannot read: {err.strerror or err}") from None
        if not isinstance(meta, dict):
            raise RecordingError(f"{meta_path}: expected a JSON object like {{\"units\": \"celsius\", "
                                 f"\"fps\": 8.7}}, got a {type(meta).__name__}")
    frames_path = p / "frames.npy"
    if frames_path.exists():
        try:
            raw = np.load(frames_path, mmap_mode="r", allow_pickle=False)
        except (ValueError, OSError) as err:
            raise RecordingError(f"{frames_path}: cannot read: {err}") from None
        if raw.ndim != 3:
            raise RecordingError(f"{frames_path}: expected an N×H×W array, got shape {raw.shape}")
        if raw.dtype.kind not in "uif":
            raise RecordingError(f"{frames_path}: expected numbers (integer or float), got dtype {raw.dtype}")
    else:
        images = sorted([*p.glob("*.png"), *p.glob("*.tif"), *p.glob("*.tiff")])
        if not images:
            raise RecordingError(f"{p}: no frames.npy and no 16-bit PNG/TIFF images")
        raw = _read_images(images)
        meta.setdefault("units", "centikelvin")
    unit = units or meta.get("units")
    if not isinstance(unit, str) or unit not in UNITS:
        raise RecordingError(f"{meta_path}: units {unit!r} is not one of {', '.join(UNITS)}")
    try:
        frames = to_celsius(np.asarray(raw), unit, kelvin_per_count)
    except (ValueError, OSError) as err:  # e.g. a frames.npy cut short after its header was read
        raise RecordingError(f"{frames_path}: cannot read the frames: {err}") from None
    rate = fps or meta.get("fps") or 8.7
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not 0 < rate < 1000:
        raise RecordingError(f"{meta_path}: fps {rate!r} is not a number of frames per second in (0, 1000)")
    rate = float(rate)
    truths, times = _read_labels(p / "labels.csv", frames.shape[0])
    return Recording(path=str(p), frames=frames, truths=truths, fps=rate, units=unit, meta=meta, times=times)


def _read_images(images: list[Path]) -> np.ndarray:
    try:
        from PIL import Image
    except ImportError:  # Pillow is the `tools` extra, not in the gateway image
        raise RecordingError("reading PNG/TIFF sequences needs Pillow: pip install 'thermal-gateway[tools]'") from None
    out = []
    for img_path in images:
        with Image.open(img_path) as im:
            a = np.array(im)
        if a.dtype != np.uint16 and a.dtype != np.int32:
            raise RecordingError(f"{img_path}: not a 16-bit greyscale image (got {a.dtype}, mode {im.mode})")
        out.append(a.astype(np.uint16))
    shapes = {a.shape for a in out}
    if len(shapes) != 1:
        raise RecordingError(f"images of different sizes: {sorted(shapes)}")
    return np.stack(out)


def _load_y16(p: Path, units: str, kpc: float, fps: float | None, width: int, height: int) -> Recording:
    data = np.fromfile(p, dtype="<u2")
    per = width * height
    if data.size == 0 or data.size % per:
        # a .y16 with telemetry rows: 2 extra rows per frame
        per_t = width * (height + 2)
        if data.size and data.size % per_t == 0:
            frames = data.reshape(-1, height + 2, width)[:, :height, :]
        else:
            raise RecordingError(f"{p}: {data.size} words is not a whole number of {width}×{height} frames")
    else:
        frames = data.reshape(-1, height, width)
    n = frames.shape[0]
    return Recording(path=str(p), frames=to_celsius(frames, units, kpc), truths=[None] * n,
                     fps=fps or 8.7, units=units, meta={"units": units})


def camera_folders(path: str | Path, cameras: Sequence[str]) -> dict[str, Path]:
    """The recordings of a recording set (several cameras recorded together): `path/<camera>/` per camera
    name, in the order given; with one camera, `path` may also be that camera's recording folder itself.
    RecordingError names what is missing and what is there."""
    p = Path(path)
    if len(cameras) == 1 and p.is_dir() and not (p / cameras[0]).is_dir():
        return {cameras[0]: p}
    if not p.is_dir():
        raise RecordingError(f"{p}: no such recording set (a folder with one recording folder per camera, "
                             f"named as the cameras: {', '.join(cameras)})")
    missing = [c for c in cameras if not (p / c).is_dir()]
    if missing:
        there = sorted(d.name for d in p.iterdir() if d.is_dir())
        raise RecordingError(f"{p}: no recording of camera {', '.join(missing)}; a recording set has one folder "
                             f"per camera, named as the cameras ({', '.join(cameras)}); found: "
                             f"{', '.join(there) or 'no folder'}")
    return {c: p / c for c in cameras}


def write_recording(path: str | Path, frames_c: np.ndarray, truths: list[Truth | None], fps: float,
                    meta: dict | None = None, times: Sequence[float] | None = None) -> Path:
    """Write a recording folder in °C (units `celsius`), with labels and people positions when known.

    `times`: each frame's time stamp in seconds from the recording's origin (labels.csv `t_s`; the cameras of
    one recording set share the origin); default index / fps."""
    out = Path(path)
    if times is not None and len(times) != len(truths):
        raise ValueError(f"write_recording: {len(times)} time stamps for {len(truths)} frames")
    out.mkdir(parents=True, exist_ok=True)
    frames_c = np.asarray(frames_c, dtype=np.float32)
    np.save(out / "frames.npy", frames_c)
    with (out / "labels.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "human_present", "count", "t_s", "people"])
        for i, truth in enumerate(truths):
            t_s = f"{times[i]:.6f}" if times is not None else f"{i / fps:.4f}"
            if truth is None:
                w.writerow([i, 0, 0, t_s, "[]"])
                continue
            people = json.dumps([{"x": round(p.x, 2), "y": round(p.y, 2), "zones": list(p.zones)}
                                 for p in truth.people])
            w.writerow([i, int(truth.human_present), truth.count, t_s, people])
    info = {"units": "celsius", "fps": fps, "height": int(frames_c.shape[1]), "width": int(frames_c.shape[2]),
            "n_frames": int(frames_c.shape[0])}
    info.update(meta or {})
    (out / "meta.json").write_text(json.dumps(info, indent=2) + "\n")
    return out
