"""Teach-in of the cell: a stored model of what the empty cell's machinery looks like over its cycle.

`TaughtModel` is the data (numpy arrays and a little JSON metadata) a detector learned during a teach-in;
it is saved as an `.npz` file and loaded without pickle (`np.load(..., allow_pickle=False)`), and its
SHA-256 (over the content, not the zip container, so a re-save gives the same hash) is part of the
configuration identity the PLC sees. How the `presence` detector builds and uses it is described in
docs/detection.md ("Teach-in of the cell").
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "thermal-gateway/taught-cell"
FORMAT_VERSION = 1
_META = "__meta__"
_ALLOWED_DTYPES = {"float32", "float64", "int32", "int64", "uint8", "uint16", "bool", "int8", "int16"}
MAX_FILE_BYTES = 256 * 1024 * 1024  # a taught model of 160x120 is a few MB; refuse anything absurd


class TeachError(ValueError):
    """A teach-in that cannot be finished, or a stored taught model that cannot be used (names why)."""


@dataclass(slots=True)
class TaughtModel:
    """A taught cell model: named arrays plus metadata (detector, shape, frames, duration, settings)."""

    detector: str  # the detector kind that made it and can use it
    shape: tuple[int, int]  # (height, width) of the frames it was taught on
    frames: int  # frames learned
    duration_s: float  # camera time covered by those frames
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    info: dict = field(default_factory=dict)  # JSON-serialisable extras (settings, statistics)

    def __post_init__(self) -> None:
        self.shape = (int(self.shape[0]), int(self.shape[1]))
        for name, a in self.arrays.items():
            if not isinstance(a, np.ndarray) or a.dtype.name not in _ALLOWED_DTYPES:
                raise TeachError(f"taught model: array {name!r} must be a numeric numpy array")

    # --- identity ---------------------------------------------------------------------------------------

    def _meta(self) -> dict:
        return {"format": FORMAT, "version": FORMAT_VERSION, "detector": self.detector,
                "shape": list(self.shape), "frames": int(self.frames), "duration_s": float(self.duration_s),
                "info": self.info}

    @property
    def sha256(self) -> bytes:
        """SHA-256 over the metadata and every array (name, dtype, shape, bytes), in name order."""
        h = hashlib.sha256()
        h.update(json.dumps(self._meta(), sort_keys=True, separators=(",", ":")).encode())
        for name in sorted(self.arrays):
            a = np.ascontiguousarray(self.arrays[name])
            h.update(f"\0{name}\0{a.dtype.str}\0{a.shape}\0".encode())
            h.update(a.tobytes())
        return h.digest()

    @property
    def crc32(self) -> int:
        """CRC-32 of the SHA-256 (what Telegram.teach_crc carries; 0 is never a taught model's)."""
        return zlib.crc32(self.sha256) or 1

    # --- storage ----------------------------------------------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Write the model as an .npz (written beside and renamed: a crash never leaves half a file)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = json.dumps(self._meta(), sort_keys=True).encode()
        payload = {name: np.ascontiguousarray(a) for name, a in self.arrays.items()}
        payload[_META] = np.frombuffer(meta, dtype=np.uint8)
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **payload)  # type: ignore[arg-type]
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> TaughtModel:
        """Read a model saved by `save`; TeachError (naming the file and the problem) if it cannot be used."""
        path = Path(path)
        try:
            size = path.stat().st_size
        except OSError as err:
            raise TeachError(f"{path}: cannot read the taught model: {err.strerror}") from None
        if size > MAX_FILE_BYTES:
            raise TeachError(f"{path}: taught model file too large ({size} bytes)")
        try:
            with np.load(path, allow_pickle=False) as data:
                names = list(data.files)
                if _META not in names:
                    raise TeachError(f"{path}: not a taught cell model (no metadata)")
                meta_raw = data[_META]
                arrays = {n: np.array(data[n]) for n in names if n != _META}
        except TeachError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, zlib.error) as err:
            raise TeachError(f"{path}: corrupt taught model ({type(err).__name__})") from None
        if meta_raw.dtype != np.uint8 or meta_raw.ndim != 1:
            raise TeachError(f"{path}: corrupt taught model (metadata)")
        try:
            meta = json.loads(meta_raw.tobytes().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise TeachError(f"{path}: corrupt taught model (metadata is not JSON)") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise TeachError(f"{path}: not a taught cell model")
        if meta.get("version") != FORMAT_VERSION:
            raise TeachError(f"{path}: taught model version {meta.get('version')!r} is not supported "
                             f"(this gateway reads version {FORMAT_VERSION}): teach the cell again")
        try:
            shape = meta["shape"]
            if (not isinstance(shape, list) or len(shape) != 2
                    or not all(isinstance(v, int) and v > 0 for v in shape)):
                raise ValueError
            duration = float(meta["duration_s"])
            frames = meta["frames"]
            if not isinstance(frames, int) or frames < 1 or not math.isfinite(duration) or duration < 0:
                raise ValueError
            detector = str(meta["detector"])
            info = meta.get("info", {})
            if not isinstance(info, dict):
                raise ValueError
            model = cls(detector=detector, shape=(shape[0], shape[1]), frames=frames, duration_s=duration,
                        arrays=arrays, info=info)
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, TeachError):
                raise TeachError(f"{path}: {err}") from None
            raise TeachError(f"{path}: corrupt taught model (metadata fields)") from None
        return model
