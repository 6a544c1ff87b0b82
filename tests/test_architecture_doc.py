"""docs/architecture.md's module table is the package: every module, its layer and its docstring's first line."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import ROOT


def test_the_module_map_of_the_architecture_doc_is_the_package():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "module-map")], capture_output=True, text=True,
                         check=True, timeout=60)
    doc = (ROOT / "docs" / "architecture.md").read_text()
    assert out.stdout.strip() in doc, "docs/architecture.md is stale: run `python scripts/module-map --write`"
