"""`thermal-gateway bench`: run the benchmark scripts in benchmarks/ and print their figures.

Each benchmarks/bench_NAME.py is a script with a `main()` that prints its figures. `bench` runs every
one (or those named: `bench detectors` runs bench_detectors.py) as a subprocess with this interpreter
(the venv's python), one after the other, with their output passed through. Figures are printed, never
asserted: speed depends on the machine (and on whatever else runs on it).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from gateway.cli import EXIT_FAIL, EXIT_OK, EXIT_USAGE


def benchmarks_dir() -> Path | None:
    """The benchmarks/ folder: next to the package (a source checkout), else in the working directory."""
    for candidate in (Path(__file__).resolve().parents[2] / "benchmarks", Path.cwd() / "benchmarks"):
        if candidate.is_dir():
            return candidate
    return None


def available(folder: Path) -> dict[str, Path]:
    """name -> script, for every bench_NAME.py in `folder`."""
    return {p.stem[len("bench_"):]: p for p in sorted(folder.glob("bench_*.py"))}


def select(names: list[str], scripts: dict[str, Path]) -> list[Path]:
    """The scripts for `names` (bench_x, bench_x.py and x all mean x); all of them when none is named."""
    if not names:
        return list(scripts.values())
    chosen = []
    for name in names:
        key = Path(name).name.removesuffix(".py").removeprefix("bench_")
        if key not in scripts:
            raise KeyError(name)
        chosen.append(scripts[key])
    return chosen


def cmd_bench(args: argparse.Namespace) -> int:
    """`thermal-gateway bench [NAME...]`: run the named benchmark scripts (all when none is named)."""
    folder = benchmarks_dir()
    if folder is None:
        print("error: no benchmarks/ folder here (benchmarks ship with a source checkout, not the package)",
              file=sys.stderr)
        return EXIT_USAGE
    scripts = available(folder)
    try:
        chosen = select(list(getattr(args, "names", None) or []), scripts)
    except KeyError as err:
        print(f"error: no benchmark {err.args[0]!r}; available: {', '.join(scripts) or 'none'}", file=sys.stderr)
        return EXIT_USAGE
    if not chosen:
        print(f"error: no bench_*.py scripts in {folder}", file=sys.stderr)
        return EXIT_USAGE
    failed = []
    for script in chosen:
        print(f"## {script.relative_to(folder.parent)}", flush=True)
        status = subprocess.run([sys.executable, str(script)], cwd=folder.parent, check=False).returncode
        if status != 0:
            failed.append(f"{script.name} (exit {status})")
        print(flush=True)
    if failed:
        print(f"error: failed: {', '.join(failed)}", file=sys.stderr)
        return EXIT_FAIL
    return EXIT_OK
