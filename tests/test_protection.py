"""protection_changes: which edits lose protection (listed for confirmation) and which touch protective zones."""

from __future__ import annotations

import copy

from gateway.profile import profile_from_dict
from gateway.protection import protection_changes

SHAPE = (120, 160)
BASE = {
    "zones": [
        {"name": "robot", "role": "protective", "rect": [60, 30, 120, 90]},
        {"name": "approach", "role": "warning", "rect": [40, 10, 140, 110]},
        {"name": "bench", "role": "monitor", "rect": [0, 0, 30, 120]},
    ],
    "zone_sets": [{"name": "night", "zones": [{"name": "cell", "role": "protective", "rect": [0, 0, 160, 120]}]}],
    "safety": {"restart": "manual"},
}


def diff(change) -> object:
    new = copy.deepcopy(BASE)
    change(new)
    return protection_changes(profile_from_dict(BASE), profile_from_dict(new), SHAPE)


def test_no_change_is_no_change() -> None:
    d = diff(lambda p: None)
    assert d.lost == [] and not d.protective_changed and d.changes == []


def test_moving_a_warning_or_monitor_zone_loses_nothing_and_touches_no_protective_zone() -> None:
    d = diff(lambda p: p["zones"][1].update(rect=[30, 10, 140, 110]))
    assert d.lost == [] and not d.protective_changed
    assert d.changes[0]["zone"] == "approach" and d.changes[0]["before"]["polygon"][0] == [40.0, 10.0]
    d = diff(lambda p: p["zones"].pop(2))
    assert d.lost == [] and not d.protective_changed and d.changes[0]["change"] == "removed"


def test_removing_demoting_shrinking_and_blanking_a_protective_zone_are_losses() -> None:
    d = diff(lambda p: p["zones"][0].update(role="monitor"))
    assert d.protective_changed and "zone 'robot' (set 0) demoted protective -> monitor" in d.lost
    assert "zone set 0 ('default') is left without a protective zone" in d.lost
    d = diff(lambda p: p["zones"][0].update(rect=[60, 30, 96, 90]))  # 60 -> 36 px wide: 40 % less
    assert d.lost == ["zone 'robot' (set 0) shrunk by 40 % (1440 of 3600 px no longer guarded)"]
    d = diff(lambda p: p.update(masks=[[[60, 30], [90, 30], [90, 90], [60, 90]]]))
    assert d.lost == ["zone 'robot' (set 0): 50 % newly blanked by masks (1800 px)"]
    d = diff(lambda p: p["zone_sets"].clear())
    assert "zone 'cell' (set 1) removed (was protective)" in d.lost and "zone set 1 ('night') removed" in d.lost
    d = diff(lambda p: p["zones"][0].update(min_blob_px=60))
    assert d.lost == ["zone 'robot' (set 0) min_blob_px 38 -> 60 px (needs more of a person to trip)"]


def test_growing_or_adding_a_protective_zone_changes_protection_without_a_loss() -> None:
    d = diff(lambda p: p["zones"][0].update(rect=[50, 20, 130, 100]))
    assert d.lost == [] and d.protective_changed
    d = diff(lambda p: p["zones"].append({"name": "door", "role": "protective", "rect": [0, 0, 20, 20]}))
    assert d.lost == [] and d.protective_changed and d.changes[0]["change"] == "added"


def test_weaker_safety_settings_are_losses() -> None:
    d = diff(lambda p: p["safety"].update(restart="auto", clear_time_s=0.2))
    assert "safety.restart manual -> auto: no reset needed after a STOP" in d.lost
    assert "safety.clear_time_s 1 -> 0.2 s" in d.lost and d.protective_changed
