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


# --- the presence detector's cell model -------------------------------------------------------------------
#
# Taught: a per-pixel floor (a low percentile over the teach-in: the cell without its moving machinery), the
# pixels where the machinery moves ("dynamic": somewhere above the floor by more than noise), and for every
# taught frame its excess over the floor at those pixels (grown by one pixel, so a part one pixel off its
# taught place is still explained) with a coarse signature (block means). Live, the frame's signature is
# matched against the taught ones; the expected excess is the pixel-wise maximum of the K best matches
# (an envelope over neighbouring phases of the cycle). What the detector then sees is the frame less the
# background less that expectation: a person is what the taught cycle does not explain.

MATCH_K = 3  # taught frames whose envelope is the expectation (neighbouring phases)
SIGNATURE_CELLS = 300  # about this many blocks over the frame (8×8 px at 160×120)
SIGNATURE_CLIP_K = 2.0  # a block's mismatch counts at most this much (a person in a block is not the robot)
FLOOR_PERCENTILE = 0.10
SHIFTS = ((1, 0), (-1, 0), (0, 1), (0, -1), (2, 0), (-2, 0), (0, 2), (0, -2), (3, 0), (-3, 0), (0, 3), (0, -3),
          (2, 2), (-2, -2), (2, -2), (-2, 2))


def signature_block(shape: tuple[int, int]) -> int:
    """Side of the square blocks whose means make a frame's signature."""
    return max(1, int(round(math.sqrt(shape[0] * shape[1] / SIGNATURE_CELLS))))


def band_pass(img: np.ndarray) -> np.ndarray:
    """Structure of a scene at 2-8 px (edges, texture) without the sensor's pixel pattern or slow gradients.

    The 3×3 box mean less the 9×9 box mean, edges repeated (scipy.ndimage.uniform_filter's mode "nearest",
    to within 3e-6 K: tested), as slice sums: a 9-sum is three 3-sums 3 apart. Half the time of two
    uniform_filter calls (47 against 70 µs on the scene-shift check's 38-row strip).
    """
    a = np.asarray(img, dtype=np.float32)
    h, w = a.shape
    p = np.pad(a - a.flat[0], 4, mode="edge")  # offset-free: the small sums stay exact in float32
    v3 = p[:-2] + p[1:-1]
    v3 += p[2:]  # (h+6, w+8): sums of 3 rows
    v9 = v3[:-6] + v3[3:-3]
    v9 += v3[6:]  # (h, w+8): sums of 9 rows
    r3 = v3[3:3 + h]
    t3 = r3[:, :-2] + r3[:, 1:-1]
    t3 += r3[:, 2:]  # (h, w+6): 3×3 sums
    s3 = v9[:, :-2] + v9[:, 1:-1]
    s3 += v9[:, 2:]
    s9 = s3[:, :-6] + s3[:, 3:-3]
    s9 += s3[:, 6:]  # (h, w): 9×9 sums
    out = t3[:, 3:3 + w] * np.float32(1 / 9)
    out -= s9 * np.float32(1 / 81)
    return out


def _grow1(stack: np.ndarray) -> np.ndarray:
    """Per frame, the 3×3 maximum (the excess grown by one pixel in every direction)."""
    out = stack.copy()
    out[:, 1:, :] = np.maximum(out[:, 1:, :], stack[:, :-1, :])
    out[:, :-1, :] = np.maximum(out[:, :-1, :], stack[:, 1:, :])
    rows = out.copy()
    out[:, :, 1:] = np.maximum(out[:, :, 1:], rows[:, :, :-1])
    out[:, :, :-1] = np.maximum(out[:, :, :-1], rows[:, :, 1:])
    return out


def _grown_at(flat: np.ndarray, shape: tuple[int, int], index: np.ndarray) -> np.ndarray:
    """(N, len(index)): per frame of `flat` (N, H*W), the 3×3 maximum at the pixels `index` only."""
    h, w = shape
    ys, xs = np.divmod(index.astype(np.intp), w)
    out = flat[:, index].copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy or dx:
                nb = np.clip(ys + dy, 0, h - 1) * w + np.clip(xs + dx, 0, w - 1)
                np.maximum(out, flat[:, nb], out=out)
    return out


def cell_index(shape: tuple[int, int], block: int) -> np.ndarray:
    """(cells, block²) flat pixel indices of every whole block of the frame, row-major."""
    h, w = shape
    hb, wb = h // block, w // block
    ys = np.arange(hb * block).reshape(hb, block)
    xs = np.arange(wb * block).reshape(wb, block)
    idx = ys[:, None, :, None] * w + xs[None, :, None, :]  # (hb, wb, block, block)
    return idx.reshape(hb * wb, block * block).astype(np.int32)


def build_cell_model(frames: np.ndarray, times: np.ndarray, sigma_k: float, high_k: float, low_k: float,
                     min_person_px: int, band_hi_k: float, ambient_c: float, detector: str = "presence",
                     ) -> TaughtModel:
    """Learn the cell from an empty cell's frames (N×H×W °C, offset-compensated); TeachError when unusable.

    Refused: too few frames, and warm content (person-sized, in the human band) that the rest of the
    teach-in does not explain: something that moved through the cell once (a person) rather than
    machinery that repeats its cycle; or machinery that did not complete two cycles.
    """
    n, h, w = frames.shape
    if n < 16:
        raise TeachError(f"the teach-in saw {n} usable frames; at least 16 are needed")
    stack = np.asarray(frames, dtype=np.float32)
    k = max(0, min(n - 1, int(FLOOR_PERCENTILE * n)))
    q = min(n - 1, int(0.97 * n))
    ranks = sorted({k, n // 2, q, n - 1})
    part = np.partition(stack, ranks, axis=0)  # one pass for the percentiles and the maximum
    floor, median = part[k].copy(), part[n // 2].copy()
    # moving machinery: clearly above its floor in more than a few frames (noise alone rarely is, even on a
    # noisy sensor: the 97th percentile of the excess, against 5 sigma), or far above it at least once (a
    # fast part that crosses a pixel in a frame or two per cycle; noise stays below 8 sigma)
    peak = part[q] - floor
    top = part[n - 1] - floor
    del part
    dev = stack - floor  # (n, h, w) excess over the floor
    dyn_k = max(0.5 * low_k, 5.0 * sigma_k)
    dynamic = (peak > dyn_k) | (top > max(high_k, 8.0 * sigma_k))
    # grown by a pixel: the edges of the machinery's path are where a slightly different pose shows first
    grown = _grow1(dynamic[None])[0]
    dyn_index = np.flatnonzero(grown.ravel()).astype(np.int32)
    block = signature_block((h, w))
    cells_all = cell_index((h, w), block)
    pix_cell = _pixel_cells((h, w), block)[dyn_index]
    cells = np.unique(pix_cell).astype(np.int32)
    flat = dev.reshape(n, h * w)
    library = _grown_at(flat, (h, w), dyn_index)
    signature = (flat[:, cells_all[cells]].mean(axis=2) if cells.size
                 else np.zeros((n, 0), np.float32)).astype(np.float32)
    cell_hot = (peak.ravel()[cells_all[cells]] > band_hi_k).any(axis=1) if cells.size else np.zeros(0, bool)
    ref = band_pass(median)
    static = ~_grow1(grown[None])[0]
    ref[~static] = 0.0
    scores = [float(_corr(band_pass(stack[i]) * static, ref)) for i in np.linspace(0, n - 1, 8).astype(int)]
    info = {"sigma_k": float(sigma_k), "block": block, "match_k": MATCH_K, "dynamic_px": int(dyn_index.size),
            "shift_score": float(np.median(scores)), "ambient_c": float(ambient_c)}
    model = TaughtModel(detector=detector, shape=(h, w), frames=n, duration_s=float(times[-1] - times[0]),
                       arrays={"floor": floor.astype(np.float32), "median": median.astype(np.float32),
                               "dyn_index": dyn_index, "cells": cells, "library": library.astype(np.float32),
                               "cell_hot": cell_hot,
                               "signature": signature, "ref_band": ref.astype(np.float32),
                               "static": static},
                       info=info)
    _check_repeats(CellMatcher(model), flat, times, high_k, band_hi_k, min_person_px, (h, w))
    return model


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    na = float(np.sqrt(np.vdot(a, a)))
    nb = float(np.sqrt(np.vdot(b, b)))
    return 0.0 if na == 0 or nb == 0 else float(np.vdot(a, b)) / (na * nb)


def _pixel_cells(shape: tuple[int, int], block: int) -> np.ndarray:
    """H*W: the signature block of every pixel (the remainder rows/columns join the last block)."""
    h, w = shape
    hb, wb = max(1, h // block), max(1, w // block)
    cy = np.minimum(np.arange(h) // block, hb - 1)
    cx = np.minimum(np.arange(w) // block, wb - 1)
    return (cy[:, None] * wb + cx[None, :]).ravel().astype(np.int32)


class _Tiles:
    """Dynamic signature blocks grouped into tiles of TILE×TILE blocks, each matched on its own.

    Machines in different places have their own cycles (a robot and a conveyor): matching every tile
    separately lets each follow its own phase, so their phases need not repeat together in the teach-in.
    """

    def __init__(self, shape: tuple[int, int], block: int, cells: np.ndarray, dyn_index: np.ndarray,
                 hot: np.ndarray | None = None) -> None:
        h, w = shape
        wb = max(1, w // block)
        hot = np.zeros(cells.size, dtype=bool) if hot is None else np.asarray(hot, dtype=bool)
        # blocks where parts hotter than any person pass (a conveyor of hot workpieces) form a group of their
        # own in each tile: their cycle must not decide the match of a robot beside them, nor the reverse
        tile_of_cell = ((cells // wb) // TILE * 1000 + (cells % wb) // TILE) * 2 + hot
        order = np.argsort(tile_of_cell, kind="stable")
        self.order = order  # signature columns in tile order
        sorted_tiles = tile_of_cell[order]
        uniq, starts = np.unique(sorted_tiles, return_index=True)
        self.starts = starts.astype(np.intp)
        pix_cell = _pixel_cells(shape, block)[dyn_index]
        pix_hot = hot[np.searchsorted(cells, pix_cell)] if cells.size else np.zeros(pix_cell.size, dtype=bool)
        pix_tile_code = ((pix_cell // wb) // TILE * 1000 + (pix_cell % wb) // TILE) * 2 + pix_hot
        self.pix_tile = np.searchsorted(uniq, pix_tile_code).astype(np.intp)  # tile number of every pixel
        self.n_tiles = uniq.size
        # the other group of the same tile (hot <-> not hot), itself when there is none: the pixels of a
        # tile with both take the envelope over both groups' best frames (a robot arm reaching over a
        # conveyor of hot parts is explained by the arm's phase, the parts by theirs)
        # candidates of a group: its own best frames, those of the other group of its tile, and for a hot
        # group also those of the non-hot groups of the neighbouring tiles (an arm that reaches over the
        # belt has its phase where the rest of it is)
        where = {int(c): i for i, c in enumerate(uniq)}
        cand = []
        for i, c in enumerate(uniq):
            c = int(c)
            tile, is_hot = c >> 1, c & 1
            ty, tx = divmod(tile, 1000)
            group = [i]
            if (c ^ 1) in where:
                group.append(where[c ^ 1])
            if is_hot:
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        j = where.get(((ty + dy) * 1000 + (tx + dx)) * 2, -1) if ty + dy >= 0 and tx + dx >= 0 else -1
                        if j >= 0 and j not in group:
                            group.append(j)
            cand.append(np.asarray(group, dtype=np.intp))
        self.cand = cand


TILE = 3  # blocks per tile side (24 px at 160×120)



def _check_repeats(matcher: CellMatcher, dev: np.ndarray, times: np.ndarray, high_k: float, band_hi_k: float,
                   min_person_px: int, shape: tuple[int, int]) -> None:
    """Every taught frame's warm content must be explained by the frames of other moments of the teach-in
    (at least 0.6 s away), matched exactly as live frames are; else TeachError naming where and when."""
    n = dev.shape[0]
    if matcher.dyn_index.size == 0:
        return
    from scipy import ndimage

    sep_s = max(0.6, 4 * float(np.median(np.diff(times))) if n > 1 else 0.6)
    if int(np.count_nonzero(np.abs(times - times[0]) >= sep_s)) < MATCH_K:
        raise TeachError("the teach-in is too short: it must cover at least two cycles of the machinery")
    sig_t = matcher.signature_t
    raw_all = dev[:, matcher.dyn_index]
    for i in range(n):
        d = np.minimum(np.abs(sig_t - sig_t[:, i:i + 1]), np.float32(SIGNATURE_CLIP_K))
        d[:, np.abs(times - times[i]) < sep_s] = np.float32(1e9)  # its own moment does not explain it
        expect = matcher.envelope(d)
        raw = raw_all[i]
        hot = ((raw - expect) > high_k) & (raw < band_hi_k)
        if int(np.count_nonzero(hot)) < min_person_px:
            continue
        img = np.zeros(shape[0] * shape[1], dtype=bool)
        img[matcher.dyn_index[hot]] = True
        lab, m = ndimage.label(img.reshape(shape), structure=np.ones((3, 3), dtype=bool))
        sizes = np.bincount(lab.ravel())[1:] if m else np.zeros(0, int)
        if sizes.size and int(sizes.max()) >= min_person_px:
            big = int(np.argmax(sizes)) + 1
            ys, xs = np.nonzero(lab == big)
            raise TeachError(
                f"something warm ({int(sizes.max())} px near x={xs.mean():.0f}, y={ys.mean():.0f}, "
                f"{times[i] - times[0]:.1f} s into the teach-in) did not repeat: the cell must be "
                "empty and the machinery must run at least two of its normal cycles; teach again")


class CellMatcher:
    """The run-time side of a taught cell model: the expected excess of the machinery in a frame."""

    def __init__(self, model: TaughtModel) -> None:
        a = model.arrays
        try:
            self.floor = a["floor"].astype(np.float32)
            self.median = a["median"].astype(np.float32)
            self.dyn_index = a["dyn_index"].astype(np.intp)
            library = np.asarray(a["library"], dtype=np.float32)
            self.signature = np.ascontiguousarray(a["signature"], dtype=np.float32)
            cells = a["cells"].astype(np.intp)
            self.ref_band = a["ref_band"].astype(np.float32)
            self.static = a["static"].astype(bool)
        except KeyError as err:
            raise TeachError(f"taught model lacks {err.args[0]!r}: not a presence cell model") from None
        h, w = model.shape
        if library.ndim != 2 or self.signature.ndim != 2:
            raise TeachError("taught model arrays do not fit together: not a usable cell model")
        n, m = library.shape
        block = int(model.info.get("block", signature_block((h, w))))
        n_cells = max(1, h // block) * max(1, w // block) if block >= 1 else 0
        if (block < 1 or self.floor.shape != (h, w) or self.median.shape != (h, w)
                or self.ref_band.shape != (h, w) or self.static.shape != (h, w) or self.dyn_index.ndim != 1
                or self.dyn_index.size != m or self.signature.shape != (n, cells.size) or n < 1
                or (m and (self.dyn_index.min() < 0 or self.dyn_index.max() >= h * w))
                or (cells.size and (cells.min() < 0 or cells.max() >= n_cells))):
            raise TeachError("taught model arrays do not fit together: not a usable cell model")
        all_cells = cell_index((h, w), block)
        cell_hot = np.asarray(a.get("cell_hot", np.zeros(cells.size, dtype=bool)), dtype=bool)
        if cell_hot.shape != cells.shape:
            raise TeachError("taught model arrays do not fit together: not a usable cell model")
        tiles = _Tiles((h, w), block, cells, self.dyn_index, cell_hot)
        # laid out tile by tile (signature columns and pixels), so that a tile's best frames are a contiguous
        # block of the library: a row gather per tile instead of a gather per pixel
        col_order = tiles.order
        pix_order = np.argsort(tiles.pix_tile, kind="stable")
        self.dyn_index = self.dyn_index[pix_order]
        self.signature = np.ascontiguousarray(self.signature[:, col_order])
        self.cell_pix = all_cells[cells[col_order]]  # (D, block²)
        pix_tile = tiles.pix_tile[pix_order]
        col_tile = np.repeat(np.arange(tiles.n_tiles), np.diff(np.append(tiles.starts, cells.size)))
        self.col_starts = tiles.starts
        self.col_tile = col_tile
        self.cand = [c if c.size > 1 else None for c in tiles.cand]
        pix_bounds = np.searchsorted(pix_tile, np.arange(tiles.n_tiles + 1))
        # each taught frame with the frames just before and after it, taken once here instead of per match
        spread = library.copy()
        if n > 1:
            np.maximum(spread[1:], library[:-1], out=spread[1:])
            np.maximum(spread[:-1], library[1:], out=spread[:-1])
        library = spread
        self.blocks = [(int(pix_bounds[t]), int(pix_bounds[t + 1]),
                        np.ascontiguousarray(library[:, pix_order[pix_bounds[t]:pix_bounds[t + 1]]]))
                       for t in range(tiles.n_tiles)]
        self.library = library[:, pix_order]
        self.shape = (h, w)
        self.k = min(MATCH_K, n)
        self.shift_score = float(model.info.get("shift_score", 0.0))
        self.signature_t = np.ascontiguousarray(self.signature.T)  # (D, N): one block's taught values in a row
        # the same, padded per tile to (tiles, P, N) with zero blocks (live 0, taught 0: no mismatch), so a
        # frame's per-tile sums are one sum over a middle axis (np.add.reduceat along rows costs twice that)
        counts = np.diff(np.append(tiles.starts, cells.size)).astype(np.intp)
        per = int(counts.max()) if counts.size else 1
        self._pad_pos = (np.repeat(np.arange(tiles.n_tiles) * per, counts)
                         + np.arange(cells.size) - np.repeat(tiles.starts, counts)).astype(np.intp)
        sig_pad = np.zeros((tiles.n_tiles * per, n), dtype=np.float32)
        sig_pad[self._pad_pos] = self.signature_t
        self._sig_pad = sig_pad.reshape(tiles.n_tiles, per, n)
        self._d_pad = np.empty_like(self._sig_pad)
        self._live_pad = np.zeros((tiles.n_tiles * per, 1), dtype=np.float32)
        self._out = np.zeros(m, dtype=np.float32)
        # the signature blocks as (row, column) of the block grid, for the blob boxes of the last frame
        wb = max(1, w // block)
        self._block = block
        self._grid = (max(1, h // block), wb)
        ordered = cells[col_order]
        self._cell_rc = (ordered // wb, ordered % wb)
        self._busy_grid = np.zeros(self._grid, dtype=bool)

    def busy_blocks(self, boxes: list[tuple[int, int, int, int]]) -> np.ndarray | None:
        """Which signature blocks the boxes (x0, y0, x1, y1) of last frame's reported blobs touch (None: none)."""
        if not boxes:
            return None
        g = self._busy_grid
        g[...] = False
        b = self._block
        hb, wb = self._grid
        for x0, y0, x1, y1 in boxes:
            g[min(hb - 1, y0 // b):min(hb, (y1 - 1) // b + 1), min(wb - 1, x0 // b):min(wb, (x1 - 1) // b + 1)] = True
        return g[self._cell_rc]

    def expected(self, diff: np.ndarray, busy: np.ndarray | None = None) -> np.ndarray:
        """Expected excess (M,) of the machinery at the dynamic pixels (in `dyn_index` order) for a frame
        whose difference to the background is `diff` (H×W). `busy` blocks (where a person was reported in
        the previous frame, from busy_blocks) do not steer the match, unless every block of a tile is busy:
        then all do, so the machinery itself is never left unexplained for good."""
        out = self._out
        if out.size == 0:
            return out
        live_pad = self._live_pad
        live_pad[self._pad_pos, 0] = diff.ravel()[self.cell_pix].mean(axis=1)
        d = self._d_pad
        t, per, n = d.shape
        flat = d.reshape(t * per, n)
        np.subtract(self._sig_pad.reshape(t * per, n), live_pad, out=flat)
        np.abs(flat, out=flat)
        np.minimum(flat, np.float32(SIGNATURE_CLIP_K), out=flat)
        if busy is not None and busy.any():
            free = ~busy
            none_free = np.add.reduceat(free.astype(np.int32), self.col_starts) == 0
            free |= none_free[self.col_tile]
            flat[self._pad_pos[~free]] = 0.0
        return self._from_scores(d.sum(axis=1))

    def envelope(self, d: np.ndarray) -> np.ndarray:
        """The expectation (M,) from the clipped block mismatches `d` (D, N) of a frame to every taught one."""
        return self._from_scores(np.add.reduceat(d, self.col_starts, axis=0))  # (tiles, N), tile order

    def _from_scores(self, score: np.ndarray) -> np.ndarray:
        """The expectation (M,) from each tile's summed mismatch `score` (tiles, N) to every taught frame."""
        out = self._out
        k = self.k
        if k < score.shape[1]:
            best = np.argpartition(score, k - 1, axis=1)[:, :k]
        else:
            best = np.broadcast_to(np.arange(score.shape[1])[None, :], score.shape)
        reduce = np.maximum.reduce
        cand = self.cand
        for t, (a, b, lib) in enumerate(self.blocks):
            c = cand[t]
            reduce(lib[best[t] if c is None else best[c].ravel()], axis=0, out=out[a:b])
        return out
