"""The import contracts of pyproject.toml ([tool.importlinter]) hold: the real `lint-imports`, run here."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "gateway"
NOT_CODE = {"__init__", "__main__", "__pycache__", "data", "scenarios"}


def lint_imports() -> str:
    """The lint-imports script of the interpreter running the tests (the venv's), else the one on PATH."""
    beside = Path(sys.executable).with_name("lint-imports")
    found = str(beside) if beside.exists() else shutil.which("lint-imports")
    assert found, "lint-imports is not installed (the test extra: import-linter)"
    return found


def test_every_import_contract_is_kept():
    out = subprocess.run([lint_imports(), "--no-cache"], cwd=ROOT, capture_output=True, text=True,
                         timeout=300, check=False)
    report = out.stdout + out.stderr
    assert out.returncode == 0, report
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    assert f"Contracts: {len(contracts)} kept, 0 broken." in report, report


def test_every_module_of_the_package_is_in_a_layer():
    """A module outside every layer could import anything; the contract names each one, and none twice."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = next(c for c in config["contracts"] if c["type"] == "layers")["layers"]
    named = [part.strip() for layer in layers for part in re.split(r"[|:]", layer)]
    assert len(named) == len(set(named)), sorted(n for n in named if named.count(n) > 1)
    modules = {f"gateway.{p.stem}" for p in PACKAGE.iterdir()
               if p.stem not in NOT_CODE and (p.suffix == ".py" or (p / "__init__.py").exists())}
    assert modules - set(named) == set()
    assert set(named) - modules == set()


def test_no_contract_hides_an_import_behind_ignore_imports():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    assert all(not c.get("ignore_imports") for c in config["contracts"])
    assert config.get("exclude_type_checking_imports") is False
