"""Invariants of the safety logic over random histories (hypothesis), and of the telegram codec."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from gateway.commands import Commands
from gateway.events import EventLog
from gateway.faults import Fault
from gateway.profile import SafetyConfig
from gateway.safety import OCCUPANCY_FAULTS, Conditions, SafetyLogic
from gateway.telegram import SafetyState, decode
from gateway.zones import Occupancy, ZoneOccupancy, ZoneSpec

SQUARE = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
ZONES = (ZoneSpec("robot", "protective", SQUARE, True), ZoneSpec("fixture", "protective", SQUARE, True),
         ZoneSpec("approach", "warning", SQUARE, True), ZoneSpec("bench", "monitor", SQUARE, True))
PROTECTIVE = {0, 1}
WARNING = {2}
FAULT_CHOICES = [0, int(Fault.NO_FRAME), int(Fault.FROZEN_STREAM), int(Fault.DETECTOR_ERROR),
                 int(Fault.CAN_HEARTBEAT_LOST), int(Fault.PLC_LIFESIGN_LOST), int(Fault.FFC_BLIND)]
EPS = 1e-9


def occupancy(occupied: frozenset[int]) -> Occupancy:
    zones = tuple(ZoneOccupancy(0, i, z.name, z.role, i in occupied, int(i in occupied), 0, None)
                  for i, z in enumerate(ZONES))
    return Occupancy(sets=(zones,), set_people=(len(occupied),), people=len(occupied))


step_strategy = st.fixed_dictionaries({
    "dt": st.sampled_from([0.0, 0.05, 0.1, 0.115, 0.2, 0.5, 1.0]),
    "occupied": st.frozensets(st.integers(0, 3), max_size=4),
    "fault": st.sampled_from(FAULT_CHOICES) | st.just(0),
    "ready": st.sampled_from([True, True, True, False]),
    "unknown": st.sampled_from([False, False, False, True]),
    "reset": st.booleans(),
})

config_strategy = st.fixed_dictionaries({
    "restart": st.sampled_from(["auto", "manual"]),
    "clear_time_s": st.sampled_from([0.0, 0.3, 1.0]),
    "fault_clear_s": st.sampled_from([0.0, 0.5, 1.0]),
})


@settings(max_examples=200, deadline=None)
@given(config_strategy, st.lists(step_strategy, min_size=1, max_size=80))
def test_safety_invariants_hold_over_any_history(config, steps):
    events = EventLog(None)
    logic = SafetyLogic(SafetyConfig(**config), [ZONES], events=events)
    now = 0.0
    last_unsafe = None  # last time a protective zone was occupied or the zones were unknown (start: unknown)
    previous = SafetyState.STOP
    for s in steps:
        now += s["dt"]
        occ = None if s["unknown"] else occupancy(s["occupied"])
        n_events = len(events.recent)
        t = logic.step(now, Conditions(occupancy=occ, ready=s["ready"], fault_conditions=s["fault"],
                                       commands=Commands(reset=s["reset"], reset_source="prop")))
        new_events = [e["kind"] for e in events.recent[n_events:]]
        protective_occupied = occ is not None and bool(s["occupied"] & PROTECTIVE)
        if last_unsafe is None or protective_occupied or occ is None or not s["ready"] or s["fault"] & OCCUPANCY_FAULTS:
            last_unsafe = now

        # never RUN or SLOW while a protective zone is occupied or any fault is active
        if protective_occupied or t.fault_bits or s["fault"] or not s["ready"] or occ is None:
            assert t.state == SafetyState.STOP
        # every present condition is reported
        assert t.fault_bits & s["fault"] == s["fault"]
        # never RUN while a warning zone is occupied
        if occ is not None and s["occupied"] & WARNING:
            assert t.state != SafetyState.RUN
        # never leave STOP before the clear time has passed since the last unsafe moment
        if t.state != SafetyState.STOP:
            assert last_unsafe is not None
            assert now - last_unsafe >= config["clear_time_s"] - EPS
        # in manual mode never leave STOP without an accepted reset on that very step
        if config["restart"] == "manual" and previous == SafetyState.STOP and t.state != SafetyState.STOP:
            assert s["reset"] and "reset_accepted" in new_events
        # zone bits: 0 for occupied zones, all 0 while the zones are unknown
        if occ is None or not s["ready"] or t.fault_bits & OCCUPANCY_FAULTS:
            assert t.zone_clear_bits == 0
        for i in s["occupied"]:
            if occ is not None:
                assert not t.zone_clear_bits >> i & 1
        assert t.zone_clear_bits >> len(ZONES) == 0
        # what goes on the wire decodes to the same decision
        back = decode(t.registers())
        assert (back.state, back.zone_clear_bits, back.fault_bits) == (t.state, t.zone_clear_bits, t.fault_bits)
        previous = t.state


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0.05, 0.1, 0.3]), st.booleans()), min_size=1, max_size=60))
def test_the_counter_never_repeats_consecutively_and_is_never_zero(steps):
    logic = SafetyLogic(SafetyConfig(), [ZONES], counter=65530)
    now, last = 0.0, None
    for dt, occupied in steps:
        now += dt
        t = logic.step(now, Conditions(occupancy=occupancy(frozenset({0} if occupied else ())), ready=True))
        assert t.counter != 0 and t.counter != last
        last = t.counter


SET_B = (ZoneSpec("gate", "protective", SQUARE, True), ZoneSpec("aisle", "warning", SQUARE, True))
LAYOUTS = (ZONES, SET_B)
PROTECTIVE_OF = ({0, 1}, {0})


def two_set_occupancy(occupied_a: frozenset[int], occupied_b: frozenset[int]) -> Occupancy:
    sets = []
    for si, (specs, occ) in enumerate(zip(LAYOUTS, (occupied_a, occupied_b), strict=True)):
        sets.append(tuple(ZoneOccupancy(si, i, z.name, z.role, i in occ, int(i in occ), 0, None)
                          for i, z in enumerate(specs)))
    return Occupancy(sets=tuple(sets), set_people=(len(occupied_a), len(occupied_b)), people=0)


switch_step = st.fixed_dictionaries({
    "dt": st.sampled_from([0.05, 0.1, 0.3, 1.0]),
    "a": st.frozensets(st.integers(0, 3), max_size=2),
    "b": st.frozensets(st.integers(0, 1), max_size=2),
    "select": st.sampled_from([None, None, None, 0, 1, 2]),
})


@settings(max_examples=150, deadline=None)
@given(st.sampled_from([0.0, 0.5, 2.0]), st.lists(switch_step, min_size=1, max_size=60))
def test_while_switching_zone_sets_the_stricter_set_applies(switch_time_s, steps):
    logic = SafetyLogic(SafetyConfig(restart="auto", clear_time_s=0.3, switch_time_s=switch_time_s), LAYOUTS)
    now = 0.0
    switched_at, previous_set = None, None
    for s in steps:
        now += s["dt"]
        before = logic.active_set
        t = logic.step(now, Conditions(occupancy=two_set_occupancy(s["a"], s["b"]), ready=True,
                                       commands=Commands(zone_set=s["select"])))
        if logic.active_set != before:
            switched_at, previous_set = now, before
        active_occupied = (s["a"], s["b"])[logic.active_set] & PROTECTIVE_OF[logic.active_set]
        if active_occupied:
            assert t.state == SafetyState.STOP
        if switched_at is not None and now - switched_at < switch_time_s:
            old_occupied = (s["a"], s["b"])[previous_set] & PROTECTIVE_OF[previous_set]
            if old_occupied:
                assert t.state == SafetyState.STOP
        if s["select"] == 2:  # that set does not exist
            assert t.fault_bits & Fault.CONFIG_ERROR and t.state == SafetyState.STOP
        # bits only for zones of the active set
        assert t.zone_clear_bits >> len(LAYOUTS[logic.active_set]) == 0


MOVED_WARNING = ZoneSpec("approach", "warning", ((0.0, 0.0), (0.9, 0.0), (0.9, 1.0), (0.0, 1.0)), True)


@settings(max_examples=150, deadline=None)
@given(config_strategy, st.lists(step_strategy, min_size=1, max_size=40), st.sampled_from(["warning", "protective"]))
def test_a_warning_edit_never_changes_protective_bits_and_a_protective_change_always_stops(config, steps, edit):
    """Same history, then a layout edit: moving the warning zone keeps the protective zone bits and adds no
    STOP or interlock of its own; a protective change gives STOP at once and arms the interlock."""
    logic = SafetyLogic(SafetyConfig(**config), [ZONES])
    twin = SafetyLogic(SafetyConfig(**config), [ZONES])  # the same history, never edited
    now = 0.0
    for s in steps:
        now += s["dt"]
        occ = None if s["unknown"] else occupancy(s["occupied"])
        conditions = Conditions(occupancy=occ, ready=s["ready"], fault_conditions=s["fault"],
                                commands=Commands(reset=s["reset"], reset_source="p"))
        logic.step(now, conditions)
        twin.step(now, conditions)
    now += 0.1
    if edit == "warning":
        layout = (ZONES[0], ZONES[1], MOVED_WARNING, ZONES[3])
        logic.set_layouts([layout], now=now, keep={(0, "robot"), (0, "fixture"), (0, "bench")})
    else:
        logic.set_layouts([ZONES], now=now)
        logic.protective_change(now, "profile changed")
    occ = occupancy(frozenset())
    t = logic.step(now, Conditions(occupancy=occ, ready=True))
    ref = twin.step(now, Conditions(occupancy=occ, ready=True))
    if edit == "warning":
        protective_bits = (1 << 0) | (1 << 1)
        assert t.zone_clear_bits & protective_bits == ref.zone_clear_bits & protective_bits
        assert logic.interlocked == twin.interlocked
        if ref.state == SafetyState.STOP:
            assert t.state == SafetyState.STOP
        else:
            assert t.state in (SafetyState.SLOW, ref.state)  # at most the moved warning zone's SLOW
    else:
        assert t.state == SafetyState.STOP
        assert t.zone_clear_bits == 0 or config["clear_time_s"] == 0  # unknown until seen clear that long
        assert logic.interlocked or config["restart"] == "auto"
