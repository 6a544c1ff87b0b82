"""The cobot-cell targets through the real synthetic source and evaluate(), with the eval teach-in path."""

from __future__ import annotations

import pytest

from gateway.evaluation import evaluate

TEACH = 261  # 30 s at 8.7 Hz: the default detector.presence.teach_duration_s


@pytest.mark.parametrize("scenario", ["cobot-empty", "cobot-approach", "cobot-hidden", "conveyor-hot-parts"])
def test_after_teach_in_the_cell_targets_hold(scenario):
    notes: list[str] = []
    (score,) = evaluate([f"synthetic:{scenario}"], ["presence"], teach_frames=TEACH, notes=notes)
    rec = score.recordings[0]
    assert not notes, notes  # the teach-in was accepted
    c = rec.confusion
    assert c.recall is None or c.recall >= 0.995
    assert c.fpr is None or c.fpr <= 0.02


def test_without_teach_in_the_arm_is_a_person():
    (score,) = evaluate(["synthetic:cobot-empty"], ["presence"])
    assert score.recordings[0].confusion.fpr > 0.9  # the safe side: STOP until the cell is taught
