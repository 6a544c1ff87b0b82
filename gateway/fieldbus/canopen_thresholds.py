"""The application parameters of 0x2040 (clear time, frame timeout, minimum margin): profile keys seen as
CANopen objects.

Pure code. A read scales the profile's value to the object's unit; a write gives a validated copy of the
profile with that one key changed (the live profile is never mutated). The node applies it through
`GatewayCommands.apply_profile`, so the pipeline, the published profile CRC and every publisher take it, and
a change that weakens protection passes through STOP there.
"""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from gateway.fieldbus import sdo_server as abort
from gateway.fieldbus.sdo_server import SdoAbort
from gateway.profile import Profile, ProfileError, profile_from_dict

# 0x2040 sub-index -> (profile attribute path, scale from the profile's unit to the object's unit)
THRESHOLD_KEYS: dict[int, tuple[tuple[str, ...], float]] = {
    1: (("safety", "clear_time_s"), 1000.0),
    2: (("safety", "frame_timeout_s"), 1000.0),
    3: (("detector", "presence", "min_margin_k"), 1000.0),
}


def profile_value(profile: Profile, path: tuple[str, ...]) -> Any:
    node: Any = profile
    for part in path:
        node = getattr(node, part)
    return node


def threshold_value(profile: Profile, subindex: int) -> int | None:
    """0x2040 sub `subindex` as the node serves it (None: no such sub-index)."""
    if subindex not in THRESHOLD_KEYS:
        return None
    path, scale = THRESHOLD_KEYS[subindex]
    return max(0, min(0xFFFF, round(float(profile_value(profile, path)) * scale)))


def power_on_values(profile: Profile) -> dict[int, Any]:
    """The profile's values of every threshold (what a reset node brings back)."""
    return {sub: profile_value(profile, path) for sub, (path, _scale) in THRESHOLD_KEYS.items()}


def with_value(profile: Profile, path: tuple[str, ...], value: Any) -> Profile:
    """A validated copy of `profile` with one key changed. Raises SdoAbort(VALUE_RANGE) when the schema
    refuses it."""
    data = profile.resolved()
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    try:
        return profile_from_dict(data, "canopen")
    except (ValidationError, ProfileError):
        raise SdoAbort(abort.VALUE_RANGE) from None


def with_threshold(profile: Profile, subindex: int, value: int) -> Profile:
    """The profile with 0x2040 sub `subindex` = `value` (in the object's unit)."""
    path, scale = THRESHOLD_KEYS[subindex]
    return with_value(profile, path, value / scale)
