"""docs/hardware.md carries the tables the code defines (one place for each fact)."""

from __future__ import annotations

import re
from pathlib import Path

from gateway.lepton import telemetry, uvc
from gateway.sources.purethermal import PureThermalConfig

ROOT = Path(__file__).resolve().parents[2]
DOC = (ROOT / "docs" / "hardware.md").read_text(encoding="utf-8")


def test_the_command_table_is_the_allow_list():
    assert uvc.markdown_table() in DOC


def test_the_telemetry_table_is_the_decoder():
    assert telemetry.markdown_table() in DOC


def test_every_profile_key_of_the_source_is_explained():
    for key in PureThermalConfig.model_fields:
        assert key in DOC, key


def test_the_udev_rule_is_the_same_wherever_it_is_written():
    rule = re.search(r"```\n(SUBSYSTEM==\"usb\".*?)```", DOC, re.S).group(1)
    deployment = ROOT / "docs" / "deployment.md"
    if deployment.exists() and "SUBSYSTEM==" in deployment.read_text(encoding="utf-8"):
        assert rule in deployment.read_text(encoding="utf-8")
