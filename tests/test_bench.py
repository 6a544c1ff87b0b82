"""`thermal-gateway bench`: picks benchmark scripts by name and reports unknown ones clearly."""

from __future__ import annotations

import pytest

from gateway import cli
from gateway.cli import bench


def test_every_benchmark_script_has_a_main():
    folder = bench.benchmarks_dir()
    assert folder is not None
    scripts = bench.available(folder)
    assert "detectors" in scripts
    for script in scripts.values():
        assert "def main(" in script.read_text()


@pytest.mark.parametrize("name", ["detectors", "bench_detectors", "bench_detectors.py"])
def test_a_benchmark_is_named_with_or_without_prefix_and_suffix(name):
    scripts = bench.available(bench.benchmarks_dir())
    assert bench.select([name], scripts) == [scripts["detectors"]]


def test_no_names_selects_every_benchmark():
    scripts = bench.available(bench.benchmarks_dir())
    assert bench.select([], scripts) == list(scripts.values())


def test_an_unknown_benchmark_is_a_usage_error(capsys):
    assert cli.main(["bench", "no-such-bench"]) == 2
    err = capsys.readouterr().err
    assert "no benchmark 'no-such-bench'" in err and "detectors" in err


def test_the_cameras_benchmark_runs_quick_and_prints_its_figures():
    """A smoke test of bench_cameras --quick (2 cameras and cells, short phases): it runs and prints every
    figure; the figures themselves are not asserted (they depend on the machine)."""
    import subprocess
    import sys

    script = bench.available(bench.benchmarks_dir())["cameras"]
    res = subprocess.run([sys.executable, str(script), "--quick"], capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr[-3000:]
    out = res.stdout
    assert "2 cameras, 2 cells" in out and "dropped" in out
    assert "where a frame's time goes" in out and "detector" in out
    assert "cell1 (unit 2)" in out and "read on its unit id" in out
    assert "camera 0 stalled" in out and "cell0 (camera 0 stalled): NO_FRAME STOP" in out
    assert "per added camera" in out and "the synthetic camera of the latency runs" in out


def test_the_camera_processes_experiment_is_not_part_of_make_bench_and_starts():
    """benchmarks/experiment_camera_processes.py (docs/cells.md, a process per camera) is an experiment, not a
    benchmark `make bench` runs; it still imports what it uses from bench_cameras and parses its options."""
    import subprocess
    import sys

    folder = bench.benchmarks_dir()
    assert folder is not None
    assert all("experiment" not in p.name for p in bench.available(folder).values())
    script = folder / "experiment_camera_processes.py"
    res = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "a process per camera" in res.stdout and "--cameras" in res.stdout
