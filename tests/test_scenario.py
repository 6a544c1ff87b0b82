"""Scenario files: the built-in set loads, bad files get errors that name the key, paths work."""

from __future__ import annotations

import numpy as np
import pytest

from gateway.profile import load_profile
from gateway.scenario import ScenarioError, builtin_scenarios, load_scenario, scenario_from_dict
from gateway.sources.scene import SceneRenderer, zone_masks
from tests.conftest import ROOT

EVALUATION_SET = ["walk-through", "stand-still-10min", "sit", "meet-and-part", "centre", "hot-machine",
                  "window-drift", "ffc", "present-at-start", "small-warm-object", "empty"]


def test_every_scenario_of_the_issue_is_built_in():
    assert set(builtin_scenarios()) >= {"demo", "faults", *EVALUATION_SET}


@pytest.mark.parametrize("name", builtin_scenarios())
def test_builtin_scenario_loads_and_is_short_except_stand_still(name):
    s = load_scenario(name)
    assert s.name == name and s.description
    if name == "stand-still-10min":
        assert s.duration_s == 600
    else:
        assert 30 <= s.duration_s <= 120


def test_faults_scenario_has_one_of_each_fault():
    kinds = sorted(e.kind for e in load_scenario("faults").events)
    assert kinds == sorted(["stall", "frozen", "resolution", "nan", "saturated", "disconnect"])


def test_nobody_in_the_scenarios_without_people():
    for name in ("hot-machine", "small-warm-object", "empty"):
        assert load_scenario(name).people == []


def test_demo_equipment_stands_outside_every_demo_zone():
    profile = load_profile(ROOT / "profiles" / "demo.yaml")
    scenario = load_scenario("demo")
    renderer = SceneRenderer(scenario, 160, 120)
    masks = zone_masks(profile.zones, 160, 120)
    for (item, cov) in renderer.equipment:
        for name, mask in masks:
            assert not np.any((cov > 0) & mask), f"{item.name} overlaps zone {name}"


def test_a_scenario_file_is_loaded_by_path(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text("name: mine\nduration_s: 5\npeople:\n  - path: [{t: 0, x: 10, y: 10}, {t: 5, x: 20, y: 20}]\n")
    s = load_scenario(str(p))
    assert s.name == "mine" and len(s.people) == 1 and s.people[0].path[1].x == 20


def test_unknown_scenario_name_lists_the_built_in_ones():
    with pytest.raises(ScenarioError, match="not a built-in scenario.*demo"):
        load_scenario("no-such-scenario")


def test_missing_scenario_file_is_a_clear_error(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(str(tmp_path / "absent.yaml"))


def test_invalid_yaml_names_the_line(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: x\nduration_s: [1,\n")
    with pytest.raises(ScenarioError, match="not valid YAML at line"):
        load_scenario(str(p))


@pytest.mark.parametrize(("data", "message"), [
    ({"duration_s": 10, "peeple": []}, r"peeple: unknown key"),
    ({}, r"duration_s: Field required"),
    ({"duration_s": 10, "people": [{"path": [{"t": 5, "x": 0, "y": 0}, {"t": 2, "x": 0, "y": 0}]}]},
     r"people\[0\]\.path\[1\]\.t: waypoint times must not decrease"),
    ({"duration_s": 10, "events": [{"t": 1, "kind": "explode"}]}, r"events\[0\]\.kind: Input should be 'stall'"),
    ({"duration_s": 10, "equipment": [{"rect": [5, 5, 1, 9], "temp_c": 40}]},
     r"equipment\[0\]: rect: needs x0 < x1"),
    ({"duration_s": 10, "people": [{"path": []}]}, r"people\[0\]\.path: List should have at least 1 item"),
    ({"duration_s": 10, "people": [{"path": [{"t": 0, "x": 1, "y": 1, "pose": "lie"}]}]},
     r"people\[0\]\.path\[0\]\.pose"),
])
def test_bad_scenarios_get_errors_that_name_the_key(data, message):
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict(data, "test.yaml")


def test_a_scenario_must_be_a_mapping():
    with pytest.raises(ScenarioError, match="must be a mapping"):
        scenario_from_dict([1, 2], "list.yaml")


def test_profile_rejects_nothing_new_and_names_the_scenario_key():
    profile = load_profile(ROOT / "profiles" / "demo.yaml")
    assert profile.source.synthetic.scenario == "demo"
    assert load_scenario(profile.source.synthetic.scenario).duration_s == 120


def _doc() -> str:
    return (ROOT / "docs" / "synthetic.md").read_text(encoding="utf-8")


def test_docs_table_of_built_in_scenarios_equals_the_files():
    rows = {}
    for line in _doc().splitlines():
        parts = [p.strip() for p in line.strip().strip("|").split("|")]
        if len(parts) == 3 and parts[0].startswith("`") and parts[1].endswith(" s"):
            rows[parts[0].strip("`")] = (parts[1], parts[2])
    scenarios = [load_scenario(n) for n in builtin_scenarios()]
    expected = {s.name: (f"{s.duration_s:g} s", s.description) for s in scenarios}
    assert rows == expected


def test_docs_describe_every_scenario_key_and_synthetic_profile_key():
    from gateway.scenario import (
        ConveyorSpec,
        DriftSpec,
        EquipmentSpec,
        EventSpec,
        LinkSpec,
        MovingObjectSpec,
        PersonSpec,
        RobotSpec,
        Scenario,
        Waypoint,
        WindowSpec,
    )
    from gateway.sources.synthetic import SyntheticConfig

    doc = _doc()
    for model in (Scenario, DriftSpec, WindowSpec, EquipmentSpec, PersonSpec, MovingObjectSpec, Waypoint, EventSpec,
                  RobotSpec, LinkSpec, ConveyorSpec):
        for name in model.model_fields:
            assert f"{name}:" in doc or f"`{name}`" in doc, f"{model.__name__}.{name} is not in docs/synthetic.md"
    for name in SyntheticConfig.model_fields:
        assert f"`{name}`" in doc or f"`source.synthetic.{name}" in doc, f"source.synthetic.{name} undocumented"
    for kind in ("stall", "frozen", "resolution", "nan", "saturated", "disconnect", "ffc"):
        assert f"kind: {kind}" in doc


def test_the_loader_never_prints_file_contents(tmp_path):
    """A scenario path pointed at another file names the file and the problem, never its contents."""
    secret = tmp_path / "shadow"
    secret.write_text("root:*:20228:0:99999:7:::\ndaemon:$6$secretsalt$hash:20228::::::\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(secret))
    shown = str(err.value).replace(str(tmp_path), "")
    assert "root" not in shown and "secret" not in shown
    assert str(secret) in str(err.value)
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration_s: 10\npeople:\n  - {name: x, height_m: hunter2, path: [{t: 0, x: 1, y: 1}]}\n"
                   "events: [{t: 1, kind: password123}]\n'weird key with spaces': 1\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(bad))
    text = str(err.value)
    assert "hunter2" not in text and "password123" not in text and "weird" not in text
    assert "people[0].height_m" in text and "events[0].kind" in text


def test_yaml_aliases_and_huge_files_are_refused(tmp_path):
    laughs = tmp_path / "laughs.yaml"
    laughs.write_text('a: &a ["x","x"]\nb: &b [*a,*a]\nc: [*b,*b]\nduration_s: 1\n')
    with pytest.raises(ScenarioError, match="aliases are not allowed"):
        load_scenario(str(laughs))
    huge = tmp_path / "huge.yaml"
    huge.write_text("duration_s: 1\n" + "#" * (2 * 1024 * 1024))
    with pytest.raises(ScenarioError, match="too large"):
        load_scenario(str(huge))
