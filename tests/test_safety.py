"""Safety logic with injected time: every transition, the restart interlock, every fault path, zone sets."""

from __future__ import annotations

import pytest

from gateway.commands import Commands
from gateway.events import EventLog
from gateway.faults import Fault
from gateway.profile import SafetyConfig
from gateway.safety import OCCUPANCY_FAULTS, Conditions, SafetyLogic
from gateway.telegram import Flag, SafetyState
from gateway.zones import Occupancy, ZoneOccupancy, ZoneSpec

SQUARE = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
CELL = (ZoneSpec("robot", "protective", SQUARE, True), ZoneSpec("approach", "warning", SQUARE, True),
        ZoneSpec("bench", "monitor", SQUARE, True))
OTHER = (ZoneSpec("cell", "protective", SQUARE, True),)
LAYOUTS = (CELL, OTHER)

STOP, SLOW, RUN = SafetyState.STOP, SafetyState.SLOW, SafetyState.RUN


def occupancy(*occupied: str, people: int = 1, layouts=LAYOUTS) -> Occupancy:
    """Every zone of every set; the named zones occupied (by `people` each)."""
    sets = []
    for si, specs in enumerate(layouts):
        sets.append(tuple(ZoneOccupancy(si, zi, s.name, s.role, s.name in occupied,
                                        people if s.name in occupied else 0, 50 if s.name in occupied else 0,
                                        (1.0, 1.0) if s.name in occupied else None)
                          for zi, s in enumerate(specs)))
    set_people = tuple(people * sum(1 for s in specs if s.name in occupied) for specs in layouts)
    return Occupancy(sets=tuple(sets), set_people=set_people, people=max(set_people))


class Cell:
    """A SafetyLogic driven frame by frame at 10 Hz with injected time."""

    def __init__(self, layouts=LAYOUTS, counter: int = 0, **config):
        config.setdefault("restart", "auto")
        config.setdefault("clear_time_s", 1.0)
        config.setdefault("fault_clear_s", 0.5)
        self.events = EventLog(None)
        self.logic = SafetyLogic(SafetyConfig(**config), layouts, profile_crc=0xDEADBEEF, events=self.events,
                                 zone_set_names=[f"set{i}" for i in range(len(layouts))], counter=counter)
        self.now = 0.0
        self.layouts = layouts

    def step(self, *occupied: str, dt: float = 0.1, ready: bool = True, unknown: bool = False, **kw):
        self.now = round(self.now + dt, 6)
        occ = None if unknown else occupancy(*occupied, layouts=self.layouts)
        return self.logic.step(self.now, Conditions(occupancy=occ, ready=ready, **kw))

    def run(self, seconds: float, *occupied: str, **kw):
        t = None
        for _ in range(int(round(seconds / 0.1))):
            t = self.step(*occupied, **kw)
        return t

    def kinds(self) -> list[str]:
        return [e["kind"] for e in self.events.recent]

    def last(self, kind: str) -> dict:
        return [e for e in self.events.recent if e["kind"] == kind][-1]


def reset(source: str = "test") -> Commands:
    return Commands(reset=True, reset_source=source)


# --- start-up and the basic transitions ---------------------------------------------------------

def test_start_up_is_stop_with_warming_up_until_the_detector_is_ready():
    cell = Cell()
    t = cell.run(3.0, ready=False)
    assert t.state == STOP
    assert t.flags & Flag.WARMING_UP
    assert t.zone_clear_bits == 0
    assert t.reason == "warming up"


def test_after_warm_up_the_zones_must_be_clear_for_the_clear_time_first():
    cell = Cell()
    cell.run(1.0, ready=False)
    assert cell.run(0.9).state == STOP  # 9 frames = 0.9 s of known-clear
    assert cell.step().state == RUN


def test_entry_into_a_protective_zone_trips_stop_on_that_frame():
    cell = Cell()
    assert cell.run(1.5).state == RUN
    t = cell.step("robot")
    assert t.state == STOP
    assert t.reason == "protective zone 'robot' occupied"
    assert cell.last("state_change")["to"] == "STOP"


def test_release_needs_the_zone_clear_for_the_clear_time():
    cell = Cell(clear_time_s=1.0)
    cell.run(1.5)
    cell.run(0.5, "robot")
    assert cell.run(0.9).state == STOP
    assert cell.step().state == RUN


def test_a_flicker_of_occupancy_restarts_the_clear_time():
    cell = Cell(clear_time_s=1.0)
    cell.run(1.5)
    cell.step("robot")
    cell.run(0.8)
    cell.step("robot")
    assert cell.run(0.9).state == STOP
    assert cell.step().state == RUN


def test_a_warning_zone_gives_slow_and_releases_after_the_clear_time():
    cell = Cell()
    cell.run(1.5)
    assert cell.step("approach").state == SLOW
    assert cell.run(0.9).state == SLOW
    assert cell.step().state == RUN


def test_protective_wins_over_warning():
    cell = Cell()
    cell.run(1.5)
    assert cell.step("robot", "approach").state == STOP


def test_stop_releases_to_slow_while_the_warning_zone_is_still_occupied():
    cell = Cell()
    cell.run(1.5)
    cell.step("robot", "approach")
    assert cell.run(1.0, "approach").state == SLOW


def test_monitor_zones_never_stop_anything():
    cell = Cell()
    cell.run(1.5)
    t = cell.run(3.0, "bench")
    assert t.state == RUN
    assert t.zone_people[2] == 1
    assert t.people == 1


def test_zero_clear_time_releases_on_the_first_clear_frame():
    cell = Cell(clear_time_s=0.0)
    cell.step()
    assert cell.step("robot").state == STOP
    assert cell.step().state == RUN


# --- zone-clear bits and counts -----------------------------------------------------------------

def test_zone_clear_bits_are_set_only_for_known_clear_zones_of_the_active_set():
    cell = Cell()
    t = cell.run(1.5)
    assert t.zone_clear_bits == 0b111  # three zones in set 0; bits beyond them stay 0
    t = cell.step("approach")
    assert t.zone_clear_bits == 0b101
    t = cell.step(unknown=True)
    assert t.zone_clear_bits == 0


def test_a_zone_bit_comes_back_only_after_the_clear_time():
    cell = Cell()
    cell.run(1.5)
    cell.step("bench")
    assert cell.run(0.9).zone_clear_bits == 0b011
    assert cell.step().zone_clear_bits == 0b111


def test_counts_are_zero_while_occupancy_is_unknown():
    cell = Cell()
    cell.run(1.5)
    assert cell.step("bench").zone_people[2] == 1
    t = cell.step("bench", fault_conditions=int(Fault.FROZEN_STREAM))
    assert t.people == 0 and t.zone_people == (0,) * 16


def test_the_counter_counts_every_telegram_and_wraps_to_one():
    cell = Cell()
    assert [cell.step().counter for _ in range(3)] == [1, 2, 3]
    cell = Cell(counter=65534)
    assert [cell.step().counter for _ in range(3)] == [65535, 1, 2]
    assert cell.logic.counter == 2


def test_the_telegram_carries_the_profile_crc():
    assert Cell().step().profile_crc == 0xDEADBEEF


# --- manual restart interlock ---------------------------------------------------------------------

def test_manual_restart_needs_a_reset_after_start_up():
    cell = Cell(restart="manual")
    t = cell.run(3.0)
    assert t.state == STOP
    assert t.flags & Flag.WAITING_FOR_RESET
    assert t.reason == "waiting for reset"
    t = cell.step(commands=reset("hmi"))
    assert t.state == RUN
    assert not t.flags & Flag.WAITING_FOR_RESET
    assert cell.kinds()[-3:] == ["reset_requested", "reset_accepted", "state_change"]


def test_manual_restart_needs_a_reset_after_every_stop():
    cell = Cell(restart="manual")
    cell.run(1.5)
    cell.step(commands=reset())
    cell.step("robot")
    assert cell.run(5.0).state == STOP
    assert cell.step(commands=reset()).state == RUN


def test_a_reset_is_refused_while_a_protective_zone_is_occupied_and_not_remembered():
    cell = Cell(restart="manual")
    cell.run(1.5)
    t = cell.step("robot", commands=reset("plc"))
    assert t.state == STOP
    refused = cell.last("reset_refused")
    assert refused["reason"] == "protective zone 'robot' occupied" and refused["source"] == "plc"
    assert cell.run(3.0).state == STOP  # the refused reset does not act later


def test_a_reset_is_refused_before_the_clear_time_has_passed():
    cell = Cell(restart="manual")
    cell.run(1.5)
    cell.step(commands=reset())
    cell.step("robot")
    cell.run(0.5)
    assert cell.step(commands=reset()).state == STOP
    assert "clear for less than" in cell.last("reset_refused")["reason"]


def test_a_reset_is_refused_while_a_fault_is_active():
    cell = Cell(restart="manual")
    cell.run(1.5)
    cell.step(fault_conditions=int(Fault.FROZEN_STREAM))
    t = cell.step(commands=reset())
    assert t.state == STOP
    assert cell.last("reset_refused")["reason"] == "fault active: frozen_stream"


def test_a_reset_is_refused_during_warm_up():
    cell = Cell(restart="manual")
    cell.step(ready=False, commands=reset())
    assert cell.last("reset_refused")["reason"] == "warming up"


def test_a_reset_in_automatic_mode_is_refused_as_not_needed():
    cell = Cell(restart="auto")
    cell.run(1.5)
    assert cell.step(commands=reset()).state == RUN
    assert "auto" in cell.last("reset_refused")["reason"]


def test_a_reset_is_not_a_start_it_only_releases_the_interlock():
    cell = Cell(restart="manual")
    cell.run(1.5)
    cell.step(commands=reset())
    # the reset does not keep the machine running through a new entry
    assert cell.step("robot").state == STOP
    # a reset while running is refused as not needed
    cell2 = Cell(restart="manual")
    cell2.run(1.5)
    cell2.step(commands=reset())
    cell2.step(commands=reset())
    assert cell2.last("reset_refused")["reason"] == "not waiting for a reset"


def test_manual_slow_needs_no_reset_but_stop_to_slow_does():
    cell = Cell(restart="manual")
    cell.run(1.5)
    cell.step(commands=reset())
    assert cell.step("approach").state == SLOW  # RUN -> SLOW: no interlock
    assert cell.run(1.0).state == RUN  # SLOW -> RUN: no reset
    cell.step("robot", "approach")
    assert cell.run(1.0, "approach").state == STOP
    assert cell.step("approach", commands=reset()).state == SLOW


# --- faults ---------------------------------------------------------------------------------------

FRAME_FAULTS = [Fault.NO_FRAME, Fault.FROZEN_STREAM, Fault.INVALID_FRAME, Fault.FFC_BLIND,
                Fault.DETECTOR_ERROR, Fault.CAMERA_TAMPERED, Fault.CAMERA_LOST, Fault.CAMERA_OVERHEAT,
                Fault.CONFIG_ERROR, Fault.CAN_HEARTBEAT_LOST, Fault.SHUTDOWN]


@pytest.mark.parametrize("fault", FRAME_FAULTS, ids=lambda f: f.name)
def test_every_fault_condition_stops_at_once_with_its_own_bit(fault):
    cell = Cell()
    cell.run(1.5)
    t = cell.step(fault_conditions=int(fault), fault_messages={int(fault): "why"})
    assert t.state == STOP
    assert t.fault_bits == fault
    raised = cell.last("fault_raised")
    assert raised["fault"] == fault.name.lower() and raised["message"] == "why"


@pytest.mark.parametrize("fault", FRAME_FAULTS, ids=lambda f: f.name)
def test_a_fault_clears_only_after_its_condition_is_gone_for_fault_clear_s(fault):
    cell = Cell(fault_clear_s=0.5, clear_time_s=1.0)
    cell.run(1.5)
    cell.run(0.3, fault_conditions=int(fault))
    # counted from the first frame without the condition: that one and the next four are < 0.5 s
    assert cell.run(0.5).fault_bits == fault
    t = cell.step()
    assert t.fault_bits == 0
    assert cell.last("fault_cleared")["fault"] == fault.name.lower()
    # after an image fault the clear time runs; a fieldbus fault leaves the zones known
    assert t.state == (STOP if fault & OCCUPANCY_FAULTS else RUN)


def test_after_an_image_fault_the_clear_time_runs_after_the_fault_cleared():
    cell = Cell(fault_clear_s=0.5, clear_time_s=1.0)
    cell.run(1.5)
    cell.step(fault_conditions=int(Fault.FROZEN_STREAM))
    cell.run(0.5)  # latch clears on the 5th clear frame
    assert cell.run(0.9).state == STOP
    assert cell.step().state == RUN


def test_a_fault_in_manual_mode_needs_a_reset_after_it_cleared():
    cell = Cell(restart="manual", fault_clear_s=0.5)
    cell.run(1.5)
    cell.step(commands=reset())
    cell.step(fault_conditions=int(Fault.DETECTOR_ERROR))
    t = cell.run(3.0)
    assert t.fault_bits == 0 and t.state == STOP and t.flags & Flag.WAITING_FOR_RESET
    assert cell.step(commands=reset()).state == RUN


def test_a_fault_that_is_not_about_the_image_keeps_the_zone_bits():
    cell = Cell()
    cell.run(1.5)
    t = cell.step(commands=Commands(external_faults=int(Fault.CAN_HEARTBEAT_LOST)))
    assert t.state == STOP
    assert t.fault_bits == Fault.CAN_HEARTBEAT_LOST
    assert t.zone_clear_bits == 0b111
    assert cell.last("fault_raised")["message"] == "reported by a publisher"


def test_plc_lifesign_watchdog_counts_from_start_before_the_first_write():
    cell = Cell(plc_watchdog_s=1.0)
    assert cell.run(0.9).fault_bits == 0
    t = cell.run(0.3)
    assert t.fault_bits == Fault.PLC_LIFESIGN_LOST
    assert "never written" in cell.last("fault_raised")["message"]


def test_a_changing_plc_lifesign_keeps_the_watchdog_quiet_and_a_stuck_one_trips_it():
    cell = Cell(plc_watchdog_s=1.0)
    for i in range(30):
        t = cell.step(commands=Commands(plc_lifesign=i, plc_lifesign_changed_t=cell.now + 0.1))
        assert t.fault_bits == 0
    stuck = Commands(plc_lifesign=29, plc_lifesign_changed_t=cell.now)
    assert cell.run(0.9, commands=stuck).fault_bits == 0
    assert cell.run(0.3, commands=stuck).fault_bits == Fault.PLC_LIFESIGN_LOST


def test_a_zero_plc_watchdog_disables_it():
    cell = Cell(plc_watchdog_s=0.0)
    assert cell.run(10.0).fault_bits == 0


# --- zone sets ------------------------------------------------------------------------------------

def test_switching_zone_sets_applies_the_stricter_of_both_for_the_switch_time():
    cell = Cell(switch_time_s=1.0)
    cell.run(1.5)
    t = cell.step("robot", commands=Commands(zone_set=1, zone_set_source="plc"))
    # set 1 is clear, but the old set 0 still counts for 1 s: its protective zone is occupied
    assert t.state == STOP and t.flags & Flag.ZONE_SET_SWITCHING
    assert cell.last("zone_set_switched")["to"] == 1
    t = cell.run(0.9)
    assert t.state == STOP
    t = cell.run(0.2)
    assert t.state == RUN and not t.flags & Flag.ZONE_SET_SWITCHING
    assert t.zone_clear_bits == 0b1  # the bits are those of the new set


def test_after_the_switch_only_the_new_set_counts():
    cell = Cell(switch_time_s=1.0)
    cell.run(1.5)
    cell.step(commands=Commands(zone_set=1))
    cell.run(1.5)
    assert cell.step("robot").state == RUN  # 'robot' belongs to set 0 only
    assert cell.step("cell").state == STOP


def test_the_new_sets_history_counts_from_before_the_switch():
    cell = Cell(switch_time_s=0.0)
    cell.run(1.5)
    cell.step("cell")
    cell.run(0.5)
    t = cell.step(commands=Commands(zone_set=1))  # 'cell' was occupied 0.6 s ago
    assert t.state == STOP
    assert cell.run(0.5).state == RUN


def test_selecting_a_zone_set_that_does_not_exist_is_a_config_error_until_a_valid_one_is_chosen():
    cell = Cell(fault_clear_s=0.5)
    cell.run(1.5)
    t = cell.step(commands=Commands(zone_set=7, zone_set_source="plc"))
    assert t.state == STOP and t.fault_bits == Fault.CONFIG_ERROR
    assert cell.last("zone_set_refused")["requested"] == 7
    assert cell.logic.active_set == 0  # the old layout stays displayed, but nothing runs on it
    assert cell.run(3.0).fault_bits == Fault.CONFIG_ERROR
    cell.step(commands=Commands(zone_set=0))
    assert cell.run(0.5).fault_bits == 0


def test_an_empty_zone_set_is_a_config_error():
    cell = Cell(layouts=((),))
    t = cell.run(2.0)
    assert t.fault_bits == Fault.CONFIG_ERROR and t.state == STOP


def test_a_set_whose_zone_misses_the_frame_is_a_config_error():
    cell = Cell()
    cell.logic.set_problems({0: "zone set 0: zone(s) robot cover no pixel of the frame"})
    assert cell.step().fault_bits == Fault.CONFIG_ERROR


# --- timing helpers -------------------------------------------------------------------------------

def test_the_fault_table_in_the_docs_is_the_one_of_the_code():
    from pathlib import Path

    from gateway.faults import fault_table_markdown
    text = (Path(__file__).resolve().parent.parent / "docs" / "safety.md").read_text()
    assert fault_table_markdown() in text


def test_the_docs_name_exactly_the_faults_that_make_occupancy_unknown():
    from pathlib import Path
    text = (Path(__file__).resolve().parent.parent / "docs" / "safety.md").read_text()
    line = next(x for x in text.splitlines() if x.startswith("Faults after which the zones are unknown"))
    named = {n.strip("`., ") for n in line.split(":", 1)[1].split(",")}
    assert named == {f.name for f in Fault if f and f & OCCUPANCY_FAULTS}


def test_reset_refusal_answers_between_two_steps_what_a_reset_would_get():
    c = Cell(restart="manual")
    c.run(1.5)  # clear for the clear time, interlocked since start-up
    assert c.logic.reset_refusal() == ""
    c.step("robot")
    assert "robot" in c.logic.reset_refusal()
    t = c.run(1.5)
    assert c.logic.reset_refusal() == "" and t.flags & Flag.WAITING_FOR_RESET
    c.step(commands=reset())
    assert c.logic.reset_refusal() == "not waiting for a reset"


def test_a_hold_is_stop_with_the_zones_unknown_and_then_the_clear_time():
    c = Cell()
    assert c.run(1.5).state == RUN
    t = c.step(hold="teach-in running")
    assert t.state == STOP and t.reason == "teach-in running" and t.zone_clear_bits == 0
    assert c.run(0.5).state == STOP  # the zones were unknown during the hold: clear time first
    assert c.run(0.6).state == RUN


def test_the_telegram_names_the_active_zone_set():
    c = Cell()
    assert c.step().active_zone_set == 0
    assert c.step(commands=Commands(zone_set=1)).active_zone_set == 1


def test_the_telegram_is_built_whole_from_the_conditions_and_the_configuration():
    import dataclasses

    cell = Cell()
    cell.logic.configure(SafetyConfig(restart="auto", clear_time_s=1.0, fault_clear_s=0.5), 0x12345678,
                         teach_crc=0xCAFE)
    outside = Flag.FFC_IMMINENT | Flag.TEACHING | Flag.WAITING_FOR_RESET | Flag.ZONE_SET_SWITCHING
    t = cell.step(processing_us=812.6, frame_age_ms=31.9, fence_counts=((2, 1),), flags=int(outside))
    assert (t.processing_us, t.frame_age_ms, t.fence_counts) == (812, 31, ((2, 1),))
    assert (t.profile_crc, t.teach_crc) == (0x12345678, 0xCAFE)
    # only the camera's FFC flags and TEACHING pass; the state machine sets its own flags itself
    assert t.flags & Flag.FFC_IMMINENT and t.flags & Flag.TEACHING
    assert not t.flags & (Flag.WAITING_FOR_RESET | Flag.ZONE_SET_SWITCHING)
    with pytest.raises(dataclasses.FrozenInstanceError):
        Conditions().ready = True


def test_a_new_configuration_takes_effect_at_the_next_step():
    cell = Cell(clear_time_s=1.0)
    cell.run(1.5)
    cell.step("robot")
    cell.logic.configure(SafetyConfig(restart="auto", clear_time_s=0.3, fault_clear_s=0.5), 0xDEADBEEF)
    assert cell.run(0.2).state == STOP
    assert cell.run(0.2).state == RUN
