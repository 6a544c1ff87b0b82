"""docker/prometheus: the alert rules pass `promtool check rules` and their unit tests (`promtool test
rules`), the configuration passes `promtool check config`, and every metric the rules use is one that a
gateway's /metrics really serves."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
import yaml

from gateway.cells import layout_of
from gateway.profile import load_profile
from gateway.runtime import Gateway
from gateway.web.metrics import Metrics
from tests.conftest import ROOT, require_tool

PROM = ROOT / "docker" / "prometheus"
RULES = sorted((PROM / "rules").glob("*.yml"))


def _promtool(*args: str, cwd: Path = PROM) -> subprocess.CompletedProcess:
    return subprocess.run([require_tool("promtool"), *args], capture_output=True, text=True, cwd=cwd, timeout=60)


def test_promtool_check_rules() -> None:
    assert RULES
    done = _promtool("check", "rules", *map(str, RULES))
    assert done.returncode == 0, done.stdout + done.stderr


def test_promtool_rule_unit_tests() -> None:
    done = _promtool("test", "rules", "rules-test.yml")
    assert done.returncode == 0, done.stdout + done.stderr


def test_promtool_check_config(tmp_path: Path) -> None:
    config = yaml.safe_load((PROM / "prometheus.yml").read_text())
    token = tmp_path / "web_token"
    token.write_text("x" * 32)
    for job in config["scrape_configs"]:
        job["authorization"]["credentials_file"] = str(token)  # the container's secret, here a temp file
    config["rule_files"] = [str(PROM / r) for r in config["rule_files"]]
    (tmp_path / "prometheus.yml").write_text(yaml.safe_dump(config))
    done = _promtool("check", "config", str(tmp_path / "prometheus.yml"), cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize("name", ["demo.yaml", "demo-two-cameras.yaml"])
def test_every_metric_in_the_rules_exists_in_metrics(tmp_path: Path, name: str) -> None:
    """In a gateway of today and in one of two cameras and two cells (issue 15: the rules use the series
    labelled by cell and camera, so that every cell and camera is alerted on)."""
    profile = load_profile(ROOT / "profiles" / name, overrides=[
        f"data_dir={tmp_path}", "web.enabled=false", "logging.event_log=", "canopen.enabled=false",
        "mqtt.enabled=true", "mqtt.port=1"])  # the MQTT publisher's figures too (not started)
    gateway = Gateway(profile, enable={"web": False})
    text = Metrics(gateway, gateway.events).render().decode()
    served = {line.split("{")[0].split()[0] for line in text.splitlines() if line and not line.startswith("#")}
    cells = {line.split('cell="')[1].split('"')[0] for line in text.splitlines()
             if line.startswith("thermal_gateway_cell_fault_bits{")}
    assert len(cells) == len(layout_of(profile).cells)  # one series per cell for the CellInFault alert
    used = set()
    for path in RULES:
        for group in yaml.safe_load(path.read_text())["groups"]:
            for rule in group["rules"]:
                used |= set(re.findall(r"\bthermal_gateway_[a-z0-9_]+", rule["expr"]))
    assert used, "the rules use no gateway metric?"
    assert used <= served, f"not in /metrics: {sorted(used - served)}"


def test_plant_compose_gateways_are_valid_and_scraped(tmp_path: Path, monkeypatch) -> None:
    """docker/compose.plant.yaml: each gateway's --set lines make a valid profile (thermal-gateway check),
    each gateway is a Prometheus target, and every port is published on loopback only."""
    import sys

    doc = yaml.safe_load((ROOT / "docker" / "compose.plant.yaml").read_text())
    services = doc["services"]
    gateways = [name for name in services if name.startswith("gateway-")]
    assert len(gateways) >= 2 and {"mosquitto", "prometheus"} <= set(services)
    targets = {t for job in yaml.safe_load((PROM / "prometheus.yml").read_text())["scrape_configs"]
               for sc in job.get("static_configs", []) for t in sc["targets"]}
    for name in gateways:
        assert f"{name}:8080" in targets
        cmd = services[name]["command"]
        assert f"--set=mqtt.gateway_id={name}" in cmd and f"--set=web.allowed_hosts=[{name}]" in cmd
        done = subprocess.run([sys.executable, "-m", "gateway", "check", "-q", str(ROOT / "profiles" / "demo.yaml"),
                               *cmd], capture_output=True, text=True, cwd=ROOT, timeout=60,
                              env={"PATH": "/usr/bin:/bin", "THERMAL_GATEWAY_TOKEN": "t" * 32})
        assert done.returncode == 0, done.stderr
    for service in services.values():
        for port in service.get("ports", []):
            assert str(port).startswith("127.0.0.1:"), port
