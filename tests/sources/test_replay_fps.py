"""A replay's own `fps` paces it at index / fps; without it the recorded time stamps do (docs/recording.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gateway.recording import write_recording
from gateway.sources.replay import ReplayConfig, ReplaySource


@pytest.mark.parametrize(("fps", "step_s"), [(None, 1 / 8.7), (100.0, 0.01)])
def test_an_explicit_fps_paces_the_replay_and_the_time_stamps_otherwise(tmp_path: Path, fps, step_s) -> None:
    n = 5
    frames = np.full((n, 4, 4), 20.0, dtype=np.float32)
    path = write_recording(tmp_path / "rec", frames, [None] * n, fps=8.7, times=[i / 8.7 for i in range(n)])
    source = ReplaySource(ReplayConfig(path=str(path), speed=0, fps=fps))
    source.open()
    times = [source.read(0.0).t for _ in range(n)]
    assert np.allclose(np.diff(times), step_s)
