"""The cobot-cell targets through the real synthetic source and evaluate(), with the eval teach-in path."""

from __future__ import annotations

import pytest

from gateway.evaluation import evaluate

TEACH = 261  # 30 s at 8.7 Hz: the default detector.presence.teach_duration_s


@pytest.mark.parametrize("scenario", ["cobot-empty", "cobot-approach", "cobot-hidden", "cobot-picking",
                                      "conveyor-hot-parts"])
def test_after_teach_in_the_cell_targets_hold(scenario):
    notes: list[str] = []
    (score,) = evaluate([f"synthetic:{scenario}"], ["presence"], teach_frames=TEACH, notes=notes)
    rec = score.recordings[0]
    assert not [n for n in notes if "teach" in n], notes  # the teach-in was accepted
    c = rec.confusion
    assert c.recall is None or c.recall >= 0.995
    assert c.fpr is None or c.fpr <= 0.02


def test_without_teach_in_the_arm_is_a_person():
    (score,) = evaluate(["synthetic:cobot-empty"], ["presence"])
    assert score.recordings[0].confusion.fpr > 0.9  # the safe side: STOP until the cell is taught


@pytest.mark.parametrize("seed", [2, 3])
def test_the_cell_targets_hold_for_other_seeds(seed):
    """Another seed draws other noise, texture, fixed pattern, FFC and robot cycle jitter: the same physics."""
    from gateway.profile import load_profile

    profile = load_profile(None, overrides=[f"source.synthetic.seed={seed}"])
    notes: list[str] = []
    scores = evaluate(["synthetic:cobot-approach", "synthetic:cobot-picking"], ["presence"], profile,
                      teach_frames=TEACH, notes=notes)
    assert not [n for n in notes if "teach" in n], notes
    for rec in scores[0].recordings:
        assert rec.confusion.recall >= 0.995 and rec.confusion.fpr <= 0.02, rec.path


def test_the_cell_targets_hold_at_80x60():
    from gateway.profile import load_profile

    profile = load_profile(None, overrides=["source.synthetic.width=80", "source.synthetic.height=60"])
    (score,) = evaluate(["synthetic:cobot-hidden", "synthetic:cobot-empty"], ["presence"], profile,
                        teach_frames=TEACH)
    for rec in score.recordings:
        c = rec.confusion
        assert (c.recall is None or c.recall >= 0.995) and c.fpr <= 0.02, rec.path
