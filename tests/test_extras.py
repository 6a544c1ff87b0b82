"""The plant and tools extras: a profile that needs one that is not installed is a profile error (exit 2)."""

from __future__ import annotations

import importlib.util

import pytest

from gateway.profile import ProfileError, profile_from_dict


@pytest.mark.parametrize(("section", "module"), [("opcua", "asyncua"), ("mqtt", "paho")])
def test_enabling_a_plant_interface_without_its_library_names_the_key_and_the_extra(
        monkeypatch: pytest.MonkeyPatch, section: str, module: str) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == module else real(name, *a))
    profile_from_dict({section: {"enabled": False}})  # installed or not, a disabled interface needs nothing
    with pytest.raises(ProfileError) as err:
        profile_from_dict({section: {"enabled": True}})
    assert f"{section}" in str(err.value) and "enabled" in str(err.value)
    assert "thermal-gateway[plant]" in str(err.value) and "EXTRAS=plant" in str(err.value)
