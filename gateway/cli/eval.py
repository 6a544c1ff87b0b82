"""`thermal-gateway eval`: detectors against ground truth on recordings or synthetic scenarios; with a
profile that has `cameras:`, its cells against ground truth on recording sets (one folder per camera).

The measuring is gateway.evaluation; this module parses nothing but the arguments and prints the report.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TextIO

from gateway.cli import EXIT_OK, EXIT_USAGE
from gateway.evaluation import (
    EvaluationError,
    evaluate,
    evaluate_cells,
    format_cell_report,
    format_report,
    plot_decisions,
    resolve_inputs,
    scores_to_json,
)
from gateway.profile import Profile, ProfileError, load_profile


class _ProgressBar:
    """A one-line progress bar on stderr (only used when stderr is a terminal)."""

    def __init__(self, stream: TextIO = sys.stderr) -> None:
        self.stream = stream

    def __call__(self, name: str, done: int, total: int | None) -> None:
        if total:
            filled = int(30 * done / total)
            bar = "#" * filled + "." * (30 - filled)
            text = f"\r{name[-40:]:<40} [{bar}] {done}/{total}"
        else:
            text = f"\r{name[-40:]:<40} {done} frames"
        self.stream.write(text)
        if total and done >= total:
            self.stream.write("\n")
        self.stream.flush()


def cmd_eval(args: argparse.Namespace) -> int:
    """`thermal-gateway eval`: print the report; --json and --plot write files."""
    try:
        profile = load_profile(args.profile, overrides=args.set or ())
    except ProfileError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    kinds = [k for k in str(args.detector).split(",") if k.strip()]
    for out in (args.json, args.plot):
        if out is not None and not Path(out).parent.is_dir():
            print(f"error: {out}: the folder {Path(out).parent} does not exist", file=sys.stderr)
            return EXIT_USAGE
    progress = _ProgressBar() if sys.stderr.isatty() else None
    if profile.cameras:
        return _eval_cells(args, profile, progress)
    try:
        inputs = resolve_inputs(args.inputs)
        notes: list[str] = []
        scores = evaluate(inputs, kinds, profile, kelvin_per_count=args.kelvin_per_count, progress=progress,
                          teach_frames=getattr(args, "teach_frames", 0) or 0, notes=notes,
                          scenario_mounting=not getattr(args, "no_scenario_mounting", False))
    except EvaluationError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    where = args.profile if args.profile else "built-in defaults"
    print(f"# thermal-gateway eval: detector settings from {where}"
          + (f" with --set {' '.join(args.set)}" if args.set else ""))
    for line in notes:
        print(f"# note: {line}")
    print(format_report(scores))
    if args.json:
        args.json.write_text(json.dumps(scores_to_json(scores), indent=2) + "\n")
        print(f"# wrote {args.json}")
    if args.plot:
        plot_decisions(scores, args.plot)
        print(f"# wrote {args.plot}")
    return EXIT_OK


def _eval_cells(args: argparse.Namespace, profile: Profile, progress: _ProgressBar | None) -> int:
    """A profile with cameras: its cells, scored on recording sets (each camera's detector is its profile's)."""
    if getattr(args, "teach_frames", 0):
        print("error: --teach-frames: not available per cell (a profile with cameras:); teach each camera in "
              "the running gateway", file=sys.stderr)
        return EXIT_USAGE
    if args.plot:
        print("error: --plot: not available per cell (a profile with cameras:); use --json", file=sys.stderr)
        return EXIT_USAGE
    try:
        scores = evaluate_cells(args.inputs, profile, kelvin_per_count=args.kelvin_per_count, progress=progress)
    except EvaluationError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    print(f"# thermal-gateway eval per cell: cameras, detectors and cells from {args.profile}"
          + (f" with --set {' '.join(args.set)}" if args.set else ""))
    print("# note: each camera runs the detector of its profile section (--detector is not used); a step is one "
          "telegram of a cell; truth: a person in a zone of the cell as its cameras' labels say")
    print(format_cell_report(scores), end="")
    if args.json:
        args.json.write_text(json.dumps([s.to_dict() for s in scores], indent=2) + "\n")
        print(f"# wrote {args.json}")
    return EXIT_OK
