"""Protection changes: what a profile edit does to the protective zones, before it is applied.

`protection_changes(old, new, shape)` compares two profiles placed on one frame size, zone set by zone set
(sets by index: the PLC selects them by index) and zone by name. It says
- `.lost`: one human line per loss of protection (a protective zone removed, demoted, shrunk, blanked or
  made less sensitive, a zone set left without a protective zone, a weaker safety setting). The zone editor
  lists them and applies the edit only when they are confirmed exactly;
- `.protective_changed`: anything about a protective zone changed (also growth, a new protective zone, a
  changed safety section). Only then does the pipeline arm the restart interlock and treat every zone as
  unknown (STOP + clear time + reset in manual mode); an edit of warning and monitor zones does not;
- `.changes`: before/after pixel geometry of every changed zone, for the `profile_loaded` /
  `profile_changed` events.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gateway.geometry import polygon_mask
from gateway.layout import blanking_mask, zone_map_for
from gateway.profile import MountingConfig, Profile
from gateway.zones import Zone


@dataclass(slots=True)
class ProtectionDiff:
    """What an edit does to protection (see the module docstring)."""

    lost: list[str] = field(default_factory=list)
    protective_changed: bool = False
    changes: list[dict] = field(default_factory=list)

    def changed_zones(self) -> set[tuple[int, str]]:
        """(set index, zone name) of every zone whose geometry, role, threshold or blanking changed."""
        return {(c["set"], c["zone"]) for c in self.changes}


def _geometry(z: Zone | None) -> dict | None:
    if z is None:
        return None
    return {"role": z.role, "polygon": [[round(x, 2), round(y, 2)] for x, y in z.polygon],
            "pixels": z.pixels, "min_blob_px": z.min_blob_px}


def _pct(part: int, whole: int) -> int:
    return int(round(100.0 * part / whole)) if whole else 100


def _safety_losses(old: Profile, new: Profile) -> list[str]:
    o, n = old.safety, new.safety
    lost = []
    if o.restart == "manual" and n.restart == "auto":
        lost.append("safety.restart manual -> auto: no reset needed after a STOP")
    for key, worse in (("clear_time_s", n.clear_time_s < o.clear_time_s),
                       ("frame_timeout_s", n.frame_timeout_s > o.frame_timeout_s),
                       ("fault_clear_s", n.fault_clear_s < o.fault_clear_s)):
        if worse:
            lost.append(f"safety.{key} {getattr(o, key):g} -> {getattr(n, key):g} s")
    if o.plc_watchdog_s > 0 and (n.plc_watchdog_s == 0 or n.plc_watchdog_s > o.plc_watchdog_s):
        lost.append(f"safety.plc_watchdog_s {o.plc_watchdog_s:g} -> {n.plc_watchdog_s:g} s"
                    + (" (watchdog off)" if n.plc_watchdog_s == 0 else ""))
    if o.ffc_stop and not n.ffc_stop:
        lost.append("safety.ffc_stop true -> false: the FFC blind time no longer stops")
    if new.allow_no_protective and not old.allow_no_protective:
        lost.append("allow_no_protective false -> true")
    return lost


def protection_changes(old: Profile, new: Profile, shape: tuple[int, int]) -> ProtectionDiff:
    """What changing from `old` to `new` does to protection on frames of `shape` (height, width)."""
    shape = (int(shape[0]), int(shape[1]))
    diff = ProtectionDiff()
    old_sets = zone_map_for(old).resolve(shape)
    new_sets = zone_map_for(new).resolve(shape)
    old_cfgs, new_cfgs = old.zone_set_list(), new.zone_set_list()
    for si in range(max(len(old_sets), len(new_sets))):
        o_set = old_sets[si] if si < len(old_sets) else None
        n_set = new_sets[si] if si < len(new_sets) else None
        o_zones = {z.name: z for z in (o_set.zones if o_set else ())}
        n_zones = {z.name: z for z in (n_set.zones if n_set else ())}
        set_name = (n_set or o_set).name  # type: ignore[union-attr]
        o_blank = blanking_mask(old, si, shape) if si < len(old_cfgs) else np.zeros(shape, bool)
        n_blank = blanking_mask(new, si, shape) if si < len(new_cfgs) else np.zeros(shape, bool)
        blank_changed = not np.array_equal(o_blank, n_blank)
        label = f"(set {si})"
        for name in list(o_zones) + [n for n in n_zones if n not in o_zones]:
            oz, nz = o_zones.get(name), n_zones.get(name)
            o_mask = polygon_mask(oz.polygon, shape) if oz else None
            n_mask = polygon_mask(nz.polygon, shape) if nz else None
            geometry_same = (oz is not None and nz is not None and o_mask is not None and n_mask is not None
                             and np.array_equal(o_mask, n_mask) and oz.min_blob_px == nz.min_blob_px)
            role_same = oz is not None and nz is not None and oz.role == nz.role
            protective = (oz is not None and oz.role == "protective") or (nz is not None and nz.role == "protective")
            blank_touches = blank_changed and protective and bool(
                ((o_blank ^ n_blank) & ((o_mask if o_mask is not None else False)
                                        | (n_mask if n_mask is not None else False))).any())
            if geometry_same and role_same and not blank_touches:
                continue
            what = []
            if oz is not None and oz.role == "protective":
                if nz is None:
                    what.append("removed")
                    diff.lost.append(f"zone {name!r} {label} removed (was protective)")
                elif nz.role != "protective":
                    what.append("demoted")
                    diff.lost.append(f"zone {name!r} {label} demoted protective -> {nz.role}")
                elif o_mask is not None and n_mask is not None:  # (both zones exist: both masks do)
                    o_guard = o_mask & ~o_blank
                    shrunk = int((o_guard & ~n_mask).sum())
                    blanked = int((o_guard & n_mask & n_blank).sum())
                    whole = int(o_guard.sum())
                    if shrunk:
                        what.append("shrunk")
                        diff.lost.append(f"zone {name!r} {label} shrunk by {_pct(shrunk, whole)} % "
                                         f"({shrunk} of {whole} px no longer guarded)")
                    if blanked:
                        what.append("blanked")
                        diff.lost.append(f"zone {name!r} {label}: {_pct(blanked, whole)} % newly blanked by masks "
                                         f"({blanked} px)")
                    if nz.min_blob_px > oz.min_blob_px:
                        what.append("less sensitive")
                        diff.lost.append(f"zone {name!r} {label} min_blob_px {oz.min_blob_px} -> "
                                         f"{nz.min_blob_px} px (needs more of a person to trip)")
                    if not what:
                        what.append("grown or moved within")
            elif nz is not None and nz.role == "protective":
                what.append("added" if oz is None else f"promoted {oz.role} -> protective")
            elif nz is None:
                what.append("removed")
            elif oz is not None and oz.role != nz.role:
                what.append(f"role {oz.role} -> {nz.role}")
            else:
                what.append("moved")
            if protective:
                diff.protective_changed = True
            diff.changes.append({"set": si, "set_name": set_name, "zone": name, "change": ", ".join(what),
                                 "protective": protective, "before": _geometry(oz), "after": _geometry(nz)})
        had = any(z.role == "protective" for z in o_zones.values())
        has = any(z.role == "protective" for z in n_zones.values())
        if n_set is None and o_set is not None:
            if had:
                diff.lost.append(f"zone set {si} ({o_set.name!r}) removed")
            diff.protective_changed = diff.protective_changed or had
        elif had and not has:
            diff.lost.append(f"zone set {si} ({set_name!r}) is left without a protective zone")
    safety_lost = _safety_losses(old, new)
    diff.lost.extend(safety_lost)
    if old.safety != new.safety or old.allow_no_protective != new.allow_no_protective:
        diff.protective_changed = True
    if old.detector != new.detector:
        diff.protective_changed = True  # a new detector (or mask) re-learns: it is not what was validated
    if old.mounting != new.mounting:
        # the mounting sets the smallest person the detector reports (a smaller warm blob is dropped):
        # a new one changes what is detected, like a new detector
        diff.protective_changed = True
        diff.lost.append(f"mounting geometry changed ({_mounting_text(old.mounting)} -> "
                         f"{_mounting_text(new.mounting)}): the smallest person reported changes")
    return diff


def _mounting_text(m: MountingConfig | None) -> str:
    return "none" if m is None else f"{m.height_m:g} m, tilt {m.tilt_deg:g} deg"
