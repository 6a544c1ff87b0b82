"""`thermal-gateway eval`: the paper's confusion matrix, Eq. 1 accuracy, latency, JSON and plot."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gateway import cli
from gateway.evaluation import (
    Confusion,
    EvaluationError,
    evaluate,
    format_report,
    resolve_inputs,
    scores_to_json,
)
from gateway.frame import Frame, Truth
from gateway.profile import load_profile
from gateway.recording import write_recording


def warm_quadrant_recording(path: Path, n_empty: int = 6, n_person: int = 6) -> Path:
    """Empty 20 °C frames, then frames with the top-left quadrant at 30 °C (Method B fires)."""
    frames = np.full((n_empty + n_person, 24, 32), 20.0, dtype=np.float32)
    frames[n_empty:, :12, :16] = 30.0
    truths = [Truth(human_present=i >= n_empty, count=int(i >= n_empty)) for i in range(len(frames))]
    return write_recording(path, frames, truths, fps=8.7)


def test_ratios_with_a_zero_denominator_are_none_not_a_crash():
    c = Confusion()
    assert (c.accuracy, c.recall, c.fpr, c.share("tp")) == (None, None, None, None)
    c = Confusion(tn=4)
    assert c.accuracy == 1.0 and c.recall is None and c.fpr == 0.0


def test_accuracy_is_the_papers_equation_1():
    c = Confusion(tp=1040, fp=15, tn=42, fn=17)
    assert c.accuracy == pytest.approx((1040 + 42) / 1114)
    assert c.recall == pytest.approx(1040 / 1057)
    assert c.fpr == pytest.approx(15 / 57)
    assert sum(c.share(k) for k in ("tp", "fp", "tn", "fn")) == pytest.approx(1.0)


def test_a_labelled_recording_is_scored_per_detector(tmp_path):
    rec = warm_quadrant_recording(tmp_path / "rec")
    scores = evaluate([rec], ["regions", "motion", "hybrid"])
    by = {s.detector: s for s in scores}
    regions = by["regions"].confusion
    assert (regions.tp, regions.fp, regions.tn, regions.fn) == (6, 0, 6, 0)
    # Method A: the entry is a change (positive) and the reference stays, so it stays positive
    motion = by["motion"].confusion
    assert (motion.tp, motion.fp, motion.tn, motion.fn) == (6, 0, 6, 0)
    assert by["motion"].not_ready == 1  # its first frame
    hybrid = by["hybrid"].confusion
    assert hybrid.accuracy == 1.0
    lat = by["regions"].latency
    assert lat.p50 is not None and lat.p50 <= lat.p99 <= lat.max


def test_each_recording_starts_with_a_fresh_detector(tmp_path):
    # the second recording starts warm: a carried-over motion reference (from the first one's empty
    # scene) would call its first frame positive; a fresh detector calls it negative
    a = warm_quadrant_recording(tmp_path / "a", n_empty=3, n_person=0)
    b = warm_quadrant_recording(tmp_path / "b", n_empty=0, n_person=3)
    (score,) = evaluate([a, b], ["motion"])
    first_b = score.recordings[1].decisions[0]
    assert first_b == 0


def test_frames_without_truth_or_invalid_are_not_scored(tmp_path):
    frames = np.full((6, 12, 16), 20.0, dtype=np.float32)
    frames[2, 0, 0] = np.nan
    rec = tmp_path / "rec"
    write_recording(rec, frames, [Truth(False, 0)] * 6, fps=8.7)
    (rec / "labels.csv").write_text("frame,human_present,count\n0,0,0\n1,0,0\n2,0,0\n3,0,0\n")
    (score,) = evaluate([rec], ["regions"])
    r = score.recordings[0]
    assert r.confusion.frames == 3
    assert r.unscored == {"non-finite pixels": 1, "no ground truth": 2}
    assert list(r.decisions) == [0, 0, -1, 0, 0, 0]  # the invalid frame is not given to the detector
    assert list(r.truth) == [0, 0, -1, 0, -1, -1]
    assert r.latency_ns.size == 5


def test_json_has_one_object_per_detector_with_the_same_per_recording(tmp_path):
    rec = warm_quadrant_recording(tmp_path / "rec")
    out = tmp_path / "out.json"
    plot = tmp_path / "out.png"
    status = cli.main(["eval", str(rec), str(rec), "--detector", "motion,regions", "--json", str(out),
                       "--plot", str(plot)])
    assert status == 0
    data = json.loads(out.read_text())
    assert [d["detector"] for d in data] == ["motion", "regions"]
    keys = {"detector", "frames", "tp", "fp", "tn", "fn", "accuracy", "recall", "fpr", "latency_us", "recordings"}
    assert keys <= set(data[1])
    assert set(data[1]["latency_us"]) == {"p50", "p99", "max"}
    assert data[1]["frames"] == 24 and data[1]["tp"] == 12
    assert [r["path"] for r in data[1]["recordings"]] == [str(rec), str(rec)]
    assert data[1]["recordings"][0]["frames"] == 12
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_zero_denominators_are_null_in_json(tmp_path):
    frames = np.full((4, 12, 16), 20.0, dtype=np.float32)
    rec = write_recording(tmp_path / "empty", frames, [Truth(False, 0)] * 4, fps=8.7)
    (score,) = evaluate([rec], ["regions"])
    doc = scores_to_json([score])[0]
    assert doc["recall"] is None and doc["fpr"] == 0.0
    json.dumps(doc)  # serialisable
    assert "recall n/a" in format_report([score])


def test_the_report_prints_the_matrix_accuracy_and_latency(tmp_path, capsys):
    rec = warm_quadrant_recording(tmp_path / "rec")
    assert cli.main(["eval", str(rec), "-d", "regions"]) == 0
    out = capsys.readouterr().out
    assert "actual: person" in out and "detected: no person" in out
    assert "TP      6 ( 50.0%)" in out
    assert "accuracy 100.0%" in out and "latency µs p50" in out
    assert "| regions | rec | 12 | 6 | 0 | 6 | 0 | 100.0% |" in out


def test_settings_come_from_the_profile_and_set(tmp_path):
    rec = warm_quadrant_recording(tmp_path / "rec")
    profile = load_profile(None, overrides=["detector.regions.ratio=0.9"])
    (score,) = evaluate([rec], ["regions"], profile)
    assert score.confusion.tp == 0 and score.settings["regions"]["ratio"] == 0.9


@pytest.mark.parametrize("argv, message", [
    (["eval", "/nonexistent/recording", "-d", "motion"], "no such recording"),
    (["eval", "RECORDING", "-d", "motion,bogus"], "detector 'bogus' is unknown"),
    (["eval", "RECORDING", "-d", "motion", "--json", "/nonexistent/dir/out.json"], "does not exist"),
    (["eval", "RECORDING", "-d", "motion", "--set", "detector.motion.pixel_delta_k=-1"], "pixel_delta_k"),
    (["eval", "synthetic:", "-d", "motion"], "scenario name"),
])
def test_bad_input_is_a_clear_error_with_exit_status_2(tmp_path, capsys, argv, message):
    rec = warm_quadrant_recording(tmp_path / "rec")
    argv = [str(rec) if a == "RECORDING" else a for a in argv]
    assert cli.main(argv) == 2
    assert message in capsys.readouterr().err


def test_a_missing_input_fails_before_any_work(tmp_path):
    rec = warm_quadrant_recording(tmp_path / "rec")
    with pytest.raises(EvaluationError, match="nope"):
        resolve_inputs([str(rec), str(tmp_path / "nope")])


def test_an_unknown_or_broken_scenario_fails_before_any_work(tmp_path):
    pytest.importorskip("gateway.scenario")
    with pytest.raises(EvaluationError, match="no-such-scenario"):
        resolve_inputs(["synthetic:no-such-scenario"])
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: broken\nduration_s: -1\n")
    with pytest.raises(EvaluationError, match="duration_s"):
        resolve_inputs([str(broken)])


class _ScriptedSource:
    """Stands in for the synthetic source (not under test here): a stall, a disconnect, a NaN frame."""

    def __init__(self, config):
        self.config = config
        self.script: list = []

    def open(self):
        from gateway.sources import SourceError
        cold = np.full((12, 16), 20.0, dtype=np.float32)
        warm = cold.copy()
        warm[:6, :8] = 30.0
        nan = cold.copy()
        nan[0, 0] = np.nan
        truth_no, truth_yes = Truth(False, 0), Truth(True, 1)
        self.script = [Frame(cold, 1, 0.0, truth=truth_no), None, SourceError("unplugged"),
                       Frame(warm, 2, 0.1, truth=truth_yes), Frame(nan, 3, 0.2, truth=truth_yes),
                       Frame(np.full((6, 8), 20.0, dtype=np.float32), 4, 0.3, truth=truth_no),
                       Frame(cold, 5, 0.4, truth=truth_no)]

    def read(self, timeout):
        from gateway.sources import EndOfStream
        if not self.script:
            raise EndOfStream("done")
        item = self.script.pop(0)
        if isinstance(item, Exception):
            raise item
        return item

    def close(self):
        pass


def test_synthetic_inputs_are_read_until_end_of_stream(monkeypatch):
    import gateway.sources.synthetic

    profile = load_profile(None)  # the schema from the real plugin classes, before the stand-in
    monkeypatch.setattr(gateway.sources.synthetic, "SyntheticSource", _ScriptedSource)
    (score,) = evaluate(["synthetic:empty"], ["regions"], profile)
    r = score.recordings[0]
    assert r.path == "synthetic:empty"
    assert (r.confusion.tp, r.confusion.tn, r.confusion.frames) == (1, 2, 3)
    assert r.unscored == {"non-finite pixels": 1, "shape change": 1}


def test_a_synthetic_scenario_runs_through_the_real_source():
    pytest.importorskip("gateway.sources.synthetic")
    from gateway.scenario import builtin_scenarios
    names = builtin_scenarios()
    assert names, "no built-in scenarios"
    profile = load_profile(None, overrides=["source.synthetic.width=32", "source.synthetic.height=24"])
    (score,) = evaluate([f"synthetic:{names[0]}"], ["regions"], profile)
    assert score.confusion.frames > 0


def test_every_shared_recording_evaluates(shared_data):
    folders = sorted(p for p in shared_data.iterdir() if (p / "frames.npy").exists())
    assert folders
    scores = evaluate(folders, ["motion", "regions", "hybrid"])
    for s in scores:
        assert [Path(r.path).name for r in s.recordings] == [p.name for p in folders]
        for r in s.recordings:
            assert r.confusion.frames == r.truth.size  # every frame of these recordings is labelled
    raw14 = [r for r in scores[0].recordings if "raw14" in r.note]
    assert raw14 and all("0.04 K/count" in r.note for r in raw14)
    # the recordings table in docs/detection.md is this run: its counts must not drift from the code
    doc = (Path(__file__).resolve().parent.parent / "docs" / "detection.md").read_text()
    block = doc.split("<!-- eval:recordings -->")[1].split("<!-- /eval:recordings -->")[0]
    documented = {tuple(cells[:2]): cells[2:7] for cells in
                  ([c.strip() for c in line.strip("|").split("|")] for line in block.splitlines()
                   if line.startswith("| ") and not line.startswith("| detector"))}
    for s in scores:
        for r in s.recordings:
            c = r.confusion
            assert documented[(s.detector, Path(r.path).name)] == [str(v) for v in (c.frames, c.tp, c.fp, c.tn, c.fn)], \
                f"docs/detection.md is stale for {s.detector} on {Path(r.path).name}: re-run the command it shows"


@pytest.mark.parametrize("meta, frames, message", [
    ("[1, 2]", None, "expected a JSON object"),
    ('{"units": "celsius", "fps": "fast"}', None, "fps 'fast'"),
    ('{"units": "celsius", "fps": 9}', "strings", "expected numbers"),
])
def test_eval_on_a_malformed_recording_is_one_line_and_exit_2(tmp_path, meta, frames, message):
    import subprocess
    import sys

    rec = tmp_path / "rec"
    rec.mkdir()
    (rec / "meta.json").write_text(meta)
    data = np.full((4, 12, 16), "a") if frames == "strings" else np.zeros((4, 12, 16), np.float32)
    np.save(rec / "frames.npy", data)
    (rec / "labels.csv").write_text("frame,human_present,count\n" + "".join(f"{i},0,0\n" for i in range(4)))
    r = subprocess.run([sys.executable, "-m", "gateway", "eval", str(rec), "-d", "presence"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert message in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_eval_teach_frames_uses_the_live_teach_in_path_and_skips_those_frames():
    from gateway.evaluation import evaluate

    notes: list[str] = []
    scores = evaluate(["synthetic:cobot-empty"], ["presence", "hybrid"], teach_frames=261, notes=notes)
    presence, hybrid = (s.recordings[0] for s in scores)
    assert presence.confusion.frames == hybrid.confusion.frames == 1044 - 261
    assert presence.unscored.get("teach-in") == 261
    assert "taught on 261 frames" in presence.note
    assert any("hybrid: has no teach-in" in n for n in notes)
    assert len([n for n in notes if "teach" in n]) == 1  # said once; the other note is the mounting
    assert presence.confusion.fpr <= 0.02  # the arm is explained
    (untaught,) = evaluate(["synthetic:cobot-empty"], ["presence"])
    assert untaught.recordings[0].confusion.fpr > 0.5  # without the teach-in the arm is a person


def test_the_presence_comparison_table_is_a_fresh_run():
    """Rows of docs/detection.md's comparison (presence:compare) against a fresh run of the same command."""
    pytest.importorskip("cv2")  # mog2
    doc = (Path(__file__).resolve().parent.parent / "docs" / "detection.md").read_text()
    block = doc.split("<!-- presence:compare -->")[1].split("<!-- /presence:compare -->")[0]
    rows = {cells[0]: cells[1:] for cells in
            ([c.strip() for c in line.strip("|").split("|")] for line in block.splitlines()
             if line.startswith("| synthetic:"))}
    names = ["synthetic:heavy-clothing", "synthetic:small-warm-object", "synthetic:far-person"]

    def pct(r):
        c = r.confusion
        f = lambda x: "n/a" if x is None else f"{100 * x:.1f}%"  # noqa: E731
        return f"{f(c.recall)} / {f(c.fpr)}"

    taught = evaluate(names, ["presence", "hybrid", "mog2"], teach_frames=261)
    (no_geometry,) = evaluate(names, ["presence"], teach_frames=261, scenario_mounting=False)
    for i, name in enumerate(names):
        frames, with_geo, without_geo, hybrid, mog2 = rows[name][:5]
        assert int(frames) == taught[0].recordings[i].confusion.frames, name
        assert [with_geo, without_geo, hybrid, mog2] == [
            pct(taught[0].recordings[i]), pct(no_geometry.recordings[i]),
            pct(taught[1].recordings[i]), pct(taught[2].recordings[i])], \
            f"docs/detection.md's comparison is stale for {name}: re-run the command it shows"


# --- per cell: a profile with cameras: on recording sets -------------------------------------------------

TWO_CAMERAS = Path(__file__).resolve().parents[1] / "profiles" / "demo-two-cameras.yaml"


@pytest.fixture(scope="module")
def walk_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """13 s of the two-camera walk, one folder per camera: in, into the robot zone, hidden from camera left."""
    out = tmp_path_factory.mktemp("walk") / "set"
    assert cli.main(["record", "--profile", str(TWO_CAMERAS), str(out), "--seconds", "13"]) == 0
    return out


def test_set_frames_come_in_time_stamp_order_across_cameras(tmp_path):
    from gateway.evaluation import EVAL_EPOCH_S, set_frames
    from gateway.recording import load_recording

    frames = np.zeros((3, 4, 4), np.float32)
    recs = {"a": load_recording(write_recording(tmp_path / "a", frames, [None] * 3, 10, times=[0.0, 0.1, 0.2])),
            "b": load_recording(write_recording(tmp_path / "b", frames, [None] * 3, 10, times=[0.0, 0.05, 0.3]))}
    order = [(name, round(f.t - EVAL_EPOCH_S, 3), f.meta["index"]) for name, f in set_frames(recs)]
    assert order == [("a", 0.0, 0), ("b", 0.0, 0), ("b", 0.05, 1), ("a", 0.1, 1), ("a", 0.2, 2), ("b", 0.3, 2)]


def test_each_cell_is_scored_on_its_cameras_labels(walk_set):
    from gateway.evaluation import evaluate_cells
    from gateway.sources.multiview import HIDDEN_S

    profile = load_profile(TWO_CAMERAS)
    robot, loading = evaluate_cells([walk_set], profile)
    assert (robot.cell, robot.cameras, loading.cell, loading.cameras) == \
        ("robot-cell", ("left", "right"), "loading", ("left",))
    n = round(13 * 8.7)
    assert robot.steps >= 2 * n and loading.steps >= n  # a step per frame of each of its cameras (+ ticks)
    for s in (robot, loading):
        assert s.confusion.tp > 0 and s.confusion.tn > 0 and s.confusion.recall >= 0.9
        assert len(s.times) == len(s.truth) == len(s.decisions) == s.steps
    # while the robot's panel hides the person from camera left, camera right's labels say "in the robot
    # zone" and the cell says so too: STOP on every step (the left camera alone sees nobody there)
    hidden = [i for i, t in enumerate(robot.times) if HIDDEN_S[0] + 1.0 <= t <= 13.0]
    assert len(hidden) > 30
    assert all(robot.truth[i] == 1 and robot.decisions[i] == 1 and robot.stopped[i] for i in hidden)
    # the loading station is left behind by then: its cell is clear again
    assert all(loading.truth[i] == 0 for i, t in enumerate(loading.times) if t >= HIDDEN_S[0])


def test_eval_per_cell_from_the_command_line_prints_and_writes_json(walk_set, tmp_path, capsys):
    out = tmp_path / "cells.json"
    assert cli.main(["eval", "--profile", str(TWO_CAMERAS), str(walk_set), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "=== cell robot-cell  (cameras left, right)" in text and "=== cell loading  (cameras left)" in text
    assert "missed stops" in text and "--detector is not used" in text
    doc = json.loads(out.read_text())
    assert [d["cell"] for d in doc] == ["robot-cell", "loading"]
    assert {"tp", "fp", "tn", "fn", "accuracy", "recall", "fpr", "steps", "stops", "missed_stops"} <= set(doc[0])


def test_eval_per_cell_refuses_what_it_cannot_do_with_exit_2(walk_set, tmp_path, capsys):
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "left").symlink_to(walk_set / "left")
    assert cli.main(["eval", "--profile", str(TWO_CAMERAS), str(partial)]) == 2
    assert "no recording of camera right" in capsys.readouterr().err
    assert cli.main(["eval", "--profile", str(TWO_CAMERAS), str(walk_set), "--plot", str(tmp_path / "p.png")]) == 2
    assert "--plot" in capsys.readouterr().err
    assert cli.main(["eval", "--profile", str(TWO_CAMERAS), str(walk_set), "--teach-frames", "5"]) == 2
    assert "--teach-frames" in capsys.readouterr().err
