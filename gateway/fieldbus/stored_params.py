"""Store / restore parameters (CiA 301 0x1010 / 0x1011) and the LSS stored configuration (CiA 305).

What a master stored survives a restart: a small JSON file beside the event log under the profile's
`data_dir` (`canopen-stored.json`), merged over the profile's values at every boot. Written atomically
(temporary file + rename + fsync) so a power cut leaves the old file or the new one, never half of either.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

SAVE_SIGNATURE = 0x65766173  # "save", little-endian ASCII, as CiA 301 prescribes
LOAD_SIGNATURE = 0x64616F6C  # "load"
FILE_NAME = "canopen-stored.json"


def file_name(cell: str | None) -> str:
    """The stored file of a node: canopen-stored.json for the one node of a one-cell gateway, else
    canopen-stored.<cell name>.json (cell names are [A-Za-z0-9_.-]: safe in a file name)."""
    return FILE_NAME if cell is None else f"canopen-stored.{cell}.json"

ALL, COMMUNICATION, APPLICATION = 1, 2, 3


def area_of(index: int) -> int:
    return COMMUNICATION if 0x1000 <= index <= 0x1FFF else APPLICATION


def key(index: int, subindex: int) -> str:
    return f"0x{index:04X}sub{subindex}"


def parse_key(text: str) -> tuple[int, int]:
    index, _, sub = text.partition("sub")
    return int(index, 16), int(sub)


@dataclass
class StoredParameters:
    """The stored values: objects {(index, sub): value} and the LSS node-ID / bit timing."""

    path: Path | None
    objects: dict[tuple[int, int], int] = field(default_factory=dict)
    lss: dict[str, int] = field(default_factory=dict)
    saved_at: float | None = None
    error: str = ""

    @classmethod
    def load(cls, data_dir: str | Path | None, file_name: str = FILE_NAME) -> StoredParameters:
        """The stored file under `data_dir` (None: nothing is stored, store answers 'cannot transfer')."""
        if data_dir is None:
            return cls(None)
        path = Path(data_dir) / file_name
        store = cls(path)
        try:
            raw = json.loads(path.read_text(encoding="utf-8"))
            store.objects = {parse_key(k): int(v) for k, v in raw.get("objects", {}).items()}
            store.lss = {k: int(v) for k, v in raw.get("lss", {}).items() if k in ("node_id", "bit_timing")}
            store.saved_at = raw.get("saved_at")
        except FileNotFoundError:
            pass
        except (OSError, ValueError, TypeError, AttributeError) as err:
            # a corrupt file is not a crash: the profile's values apply, and the page says why
            store.error = f"{path}: {err}"
            log.warning("canopen: ignoring stored parameters %s", store.error)
        return store

    def save(self, values: dict[tuple[int, int], int], area: int) -> bool:
        """Replace the stored values of `area` (ALL, COMMUNICATION, APPLICATION) by `values`."""
        objects = {k: v for k, v in self.objects.items() if area != ALL and area_of(k[0]) != area}
        objects.update({k: v for k, v in values.items() if area == ALL or area_of(k[0]) == area})
        return self._write(objects, self.lss)

    def restore(self, area: int) -> bool:
        """Forget the stored values of `area`; the profile's apply from the next reset."""
        objects = {k: v for k, v in self.objects.items() if area != ALL and area_of(k[0]) != area}
        lss = {} if area in (ALL, COMMUNICATION) else self.lss
        return self._write(objects, lss)

    def save_lss(self, node_id: int, bit_timing: int) -> bool:
        return self._write(self.objects, {"node_id": node_id, "bit_timing": bit_timing})

    def _write(self, objects: dict[tuple[int, int], int], lss: dict[str, int]) -> bool:
        if self.path is None:
            return False
        now = time.time()
        body = {"saved_at": now, "objects": {key(*k): v for k, v in sorted(objects.items())}, "lss": lss}
        tmp = self.path.with_suffix(".tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump(body, f, indent=1)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError as err:
            self.error = f"{self.path}: {err}"
            log.warning("canopen: storing parameters failed: %s", err)
            return False
        self.objects, self.lss, self.saved_at, self.error = dict(objects), dict(lss), now, ""
        return True

    def info(self) -> dict[str, Any]:
        """For /status: where, when, and what is merged over the profile."""
        return {"file": str(self.path) if self.path else None, "saved_at": self.saved_at,
                "objects": {key(*k): v for k, v in sorted(self.objects.items())}, "lss": dict(self.lss),
                "error": self.error}
