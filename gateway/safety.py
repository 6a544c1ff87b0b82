"""Safety logic: Occupancy + fault conditions + commands + now -> Telegram. The STOP/SLOW/RUN state machine.

Rules (docs/safety.md explains them):
- Start-up is STOP (flag WARMING_UP) until the detector is ready.
- A protective zone that is occupied, or not yet clear for `clear_time_s`, is STOP on that very frame;
  a warning zone likewise gives SLOW; monitor zones never stop anything. Unknown occupancy (warm-up, or a
  fault of the image path) counts as occupied, so every release waits `clear_time_s` of known-clear frames.
- Every fault condition raises its fault bit at once; the bit clears only after the condition has been
  gone for `fault_clear_s`. Any active fault is STOP.
- Restart `manual`: every entry into STOP arms the restart interlock (also at start-up); leaving STOP then
  also needs a reset, accepted only while healthy and clear. A reset releases the interlock; it does not
  command motion by itself. WAITING_FOR_RESET is flagged while the reset is the only thing missing.
- Zone sets: selecting another set applies the more restrictive of the old and new set for
  `switch_time_s` (flag ZONE_SET_SWITCHING). Selecting a set that does not exist is a CONFIG_ERROR fault
  (STOP) until an existing set is selected: the PLC believes a layout protects that we do not have.
- A hold (a teach-in runs) is STOP with the zones unknown; a protective change of the profile
  (`protective_change`) is STOP for clear_time_s with the interlock armed.
- The sequence counter is owned here: +1 per telegram, 65535 wraps to 1.

The caller configures the logic through methods (`configure`, `set_layouts`, `set_problems`,
`protective_change`) and hands each step one frozen `Conditions`; `step(now, conditions)` builds the
telegram whole, so nothing is patched into it afterwards.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from gateway.commands import Commands
from gateway.events import EventKind, EventSink
from gateway.faults import Fault, fault_names
from gateway.profile import SafetyConfig
from gateway.telegram import MAX_ZONES, Flag, SafetyState, Telegram, next_counter
from gateway.zones import Occupancy, ZoneSpec

# Faults after which the image says nothing reliable about the zones: occupancy is unknown meanwhile.
OCCUPANCY_FAULTS = (Fault.NO_FRAME | Fault.FROZEN_STREAM | Fault.INVALID_FRAME | Fault.FFC_BLIND
                    | Fault.DETECTOR_ERROR | Fault.CAMERA_TAMPERED | Fault.CAMERA_LOST | Fault.CAMERA_OVERHEAT
                    | Fault.CONFIG_ERROR | Fault.SHUTDOWN | Fault.TEACH_REQUIRED | Fault.SCENE_SHIFT)


# Flags that reach the telegram from outside the safety logic (the camera's FFC state, a teach-in running).
PASSED_FLAGS = Flag.FFC_IN_PROGRESS | Flag.FFC_IMMINENT | Flag.TEACHING


@dataclass(frozen=True, slots=True)
class Conditions:
    """Everything one safety step decides on besides the time: what the pipeline saw, measured, was told."""

    occupancy: Occupancy | None = None  # None: no frame at this moment, or its image says nothing reliable
    ready: bool = False  # the detector has warmed up
    commands: Commands = field(default_factory=Commands)  # what was asked since the last step
    fault_conditions: int = 0  # Fault bits whose condition is present now (the step latches them)
    fault_messages: Mapping[int, str] = field(default_factory=dict)  # bit -> why, for `fault_raised`
    flags: int = 0  # PASSED_FLAGS from outside (camera FFC state, Flag.TEACHING); others are ignored
    hold: str = ""  # non-empty (a teach-in runs): STOP for this reason with the zones unknown
    frame_age_ms: float = 0.0  # now - capture time of the frame decided on (register 6)
    processing_us: float = 0.0  # frame in -> this step, measured by the caller (register 7, reported only)
    fence_counts: tuple[tuple[int, int], ...] = ()  # per profile fence: (in, out) since start


class _FaultLatch:
    """One fault bit: raised at once with its condition, cleared after `fault_clear_s` without it."""

    __slots__ = ("active", "gone_since", "message")

    def __init__(self) -> None:
        self.active = False
        self.gone_since: float | None = None
        self.message = ""


class SafetyLogic:
    """The state machine that decides STOP, SLOW or RUN and builds the telegram."""

    def __init__(self, config: SafetyConfig, layouts: Sequence[Sequence[ZoneSpec]], *, profile_crc: int = 0,
                 events: EventSink | None = None, zone_set_names: Sequence[str] = (),
                 counter: int = 0, cell: int = 0) -> None:
        """`counter`: the sequence counter before the first telegram (0 = none; tests start near the wrap);
        `cell`: the index of the cell whose telegrams it builds (Telegram.cell, gateway.cell_pipeline)."""
        self.events = events
        self.cell = int(cell)
        self._config = config
        self._profile_crc = profile_crc
        self._teach_crc = 0
        self._state = SafetyState.STOP
        self._counter = int(counter)
        self._active_set = 0
        self._previous_set: int | None = None
        self._switch_until = float("-inf")
        self._requested_set: int | None = None  # a request for a set that does not exist (CONFIG_ERROR)
        self._interlocked = True  # manual restart: armed at start-up
        self._start_t: float | None = None
        self._reason = "start-up"
        self._latches: dict[int, _FaultLatch] = {1 << n: _FaultLatch() for n in range(16)}
        self._problems: dict[int, str] = {}  # set index -> why it cannot protect (empty zone, ...)
        # the last step's decision before the interlock, for reset_refusal() between two steps
        self._last_demand: tuple[SafetyState, str] = (SafetyState.STOP, "no telegram yet")
        self._now = float("-inf")
        self._stop_until = float("-inf")  # a protective change: STOP until then (then the release rules)
        self._stop_reason = ""
        self._stop_pending = False
        self._layouts: list[tuple[ZoneSpec, ...]] = []
        self._set_names: list[str] = []
        self._last_occupied: list[list[float]] = []  # per set and zone: the last time it was not known clear
        self.set_layouts(layouts, zone_set_names)

    # --- configuration ------------------------------------------------------------------------------

    def configure(self, config: SafetyConfig, profile_crc: int, teach_crc: int = 0) -> None:
        """The safety settings and the configuration identity every telegram carries (registers 8-9 and the
        taught model's CRC). A change of protection also needs `protective_change`; the caller decides."""
        self._config = config
        self._profile_crc = int(profile_crc)
        self._teach_crc = int(teach_crc)

    def set_problems(self, problems: Mapping[int, str]) -> None:
        """Why zone sets cannot protect (set index -> reason, e.g. a zone covering no pixel): CONFIG_ERROR
        while such a set is active."""
        self._problems = {int(k): str(v) for k, v in problems.items() if v}

    def set_layouts(self, layouts: Sequence[Sequence[ZoneSpec]], names: Sequence[str] = (),
                    now: float | None = None, keep: set[tuple[int, str]] | None = None) -> None:
        """New zone layouts (profile applied): their history is unknown, i.e. occupied as of `now`, except
        for the zones named in `keep` ((set index, zone name)) whose spec did not change."""
        old: dict[tuple[int, str], tuple[ZoneSpec, float]] = {}
        if keep:
            for si, specs in enumerate(self._layouts):
                for zi, spec in enumerate(specs):
                    old[(si, spec.name)] = (spec, self._last_occupied[si][zi])
        self._layouts = [tuple(s) for s in layouts]
        self._set_names = list(names) or [f"set {i}" for i in range(len(self._layouts))]
        t = now if now is not None else (self._start_t if self._start_t is not None else 0.0)
        self._last_occupied = [[t] * len(s) for s in self._layouts]
        for si, specs in enumerate(self._layouts):
            for zi, spec in enumerate(specs):
                prev = old.get((si, spec.name))
                if keep and (si, spec.name) in keep and prev is not None and prev[0] == spec:
                    self._last_occupied[si][zi] = prev[1]
        if self._active_set >= len(self._layouts):
            self._active_set = 0
        self._previous_set = None
        self._switch_until = float("-inf")

    # --- read-only state ---------------------------------------------------------------------------

    @property
    def counter(self) -> int:
        """The sequence counter of the last telegram (0 = none yet)."""
        return self._counter

    @property
    def identity(self) -> int:
        """The configuration identity every telegram carries (Telegram.profile_crc, registers 8-9)."""
        return self._profile_crc

    @property
    def active_set(self) -> int:
        return self._active_set

    @property
    def previous_set(self) -> int | None:
        """The set switched away from (it still applies while `switching`), None = no switch yet."""
        return self._previous_set

    @property
    def interlocked(self) -> bool:
        """Manual restart: the interlock is armed (leaving STOP needs a reset)."""
        return self._interlocked

    @property
    def active_faults(self) -> int:
        return sum(bit for bit, latch in self._latches.items() if latch.active)

    def protective_change(self, now: float, reason: str) -> None:
        """Protection changed (profile applied): STOP for clear_time_s, the interlock armed in manual mode.

        The caller also makes the zones unknown (set_layouts without `keep`), so the release then waits for
        clear_time_s of frames that show every zone clear, and in manual mode for a reset."""
        self._stop_until = now + max(self._config.clear_time_s, 0.0)
        self._stop_reason = reason
        self._stop_pending = True
        self._interlocked = True

    @property
    def switching(self) -> bool:
        """True while both the previous and the active zone set apply (switch_time_s after a switch)."""
        return self._previous_set is not None and self._now < self._switch_until

    @property
    def restart_manual(self) -> bool:
        return self._config.restart == "manual"

    # --- the step -----------------------------------------------------------------------------------

    def step(self, now: float, conditions: Conditions) -> Telegram:
        """One decision: the telegram for this frame (conditions.occupancy) or for a frame-less moment (None).

        `conditions.hold` non-empty (a teach-in runs) is STOP for that reason with the zones unknown, like a
        fault.
        """
        c = conditions
        cmds = c.commands
        occupancy = c.occupancy
        faults_now = int(c.fault_conditions)
        msgs = dict(c.fault_messages)
        self._now = now
        if self._start_t is None:
            self._start_t = now
            for row in self._last_occupied:
                row[:] = [now] * len(row)

        self.select_zone_set(cmds, now)
        faults_now |= cmds.external_faults
        if cmds.external_faults:
            for n in range(16):
                if cmds.external_faults & (1 << n) and (1 << n) not in msgs:
                    msgs[1 << n] = "reported by a publisher"
        lifesign = self._lifesign_condition(cmds, now)
        if lifesign:
            faults_now |= Fault.PLC_LIFESIGN_LOST
            msgs[int(Fault.PLC_LIFESIGN_LOST)] = lifesign
        config_problem = self._config_problem()
        if config_problem:
            faults_now |= Fault.CONFIG_ERROR
            msgs[int(Fault.CONFIG_ERROR)] = config_problem
        self._update_faults(faults_now, msgs, now)
        faults = self.active_faults

        known = occupancy is not None and c.ready and not (faults & OCCUPANCY_FAULTS) and not c.hold
        self._update_history(occupancy if known else None, now)
        sets = [self._active_set]
        switching = self.switching
        if switching and self._previous_set is not None:
            sets.append(self._previous_set)
        demand, demand_reason = self._demand(sets, occupancy if known else None, now)

        if faults:
            demand, demand_reason = SafetyState.STOP, "fault: " + ", ".join(fault_names(faults))
        elif c.hold:
            demand, demand_reason = SafetyState.STOP, c.hold
        elif self._stop_reason and (now < self._stop_until or self._stop_pending):
            demand, demand_reason = SafetyState.STOP, self._stop_reason
        elif not c.ready:
            demand, demand_reason = SafetyState.STOP, "warming up"
        self._stop_pending = False  # at least one STOP telegram follows a protective change

        self._last_demand = (demand, demand_reason)
        if cmds.reset:
            self._reset_command(cmds, demand, demand_reason, faults, now)

        if demand == SafetyState.STOP:
            self._interlocked = True
        state, reason = demand, demand_reason
        waiting = False
        if self.restart_manual and self._interlocked and demand != SafetyState.STOP:
            state, reason, waiting = SafetyState.STOP, "waiting for reset", True
        if not self.restart_manual:
            self._interlocked = False

        if state != self._state:
            self._emit(EventKind.STATE_CHANGE, now,
                       **{"from": self._state.name, "to": state.name, "reason": reason})
            self._state = state
        self._reason = reason

        out_flags = c.flags & PASSED_FLAGS
        if not c.ready:
            out_flags |= Flag.WARMING_UP
        if waiting:
            out_flags |= Flag.WAITING_FOR_RESET
        if switching:
            out_flags |= Flag.ZONE_SET_SWITCHING

        clear_bits = 0
        zone_people = [0] * MAX_ZONES
        people = 0
        if known and occupancy is not None:
            for zi, z in enumerate(occupancy.zones(self._active_set)[:MAX_ZONES]):
                if self._zone_clear(self._active_set, zi, z.occupied, now):
                    clear_bits |= 1 << zi
                zone_people[zi] = z.people
            if self._active_set < len(occupancy.set_people):
                people = occupancy.set_people[self._active_set]

        self._counter = next_counter(self._counter)
        return Telegram(state=state, zone_clear_bits=clear_bits, fault_bits=faults, counter=self._counter,
                        people=people, flags=int(out_flags), frame_age_ms=int(max(0.0, c.frame_age_ms)),
                        processing_us=int(max(0.0, c.processing_us)), profile_crc=self._profile_crc,
                        zone_people=tuple(zone_people), reason=reason, t=now, teach_crc=self._teach_crc,
                        active_zone_set=self._active_set, fence_counts=c.fence_counts, cell=self.cell)

    # --- parts of the step --------------------------------------------------------------------------

    def _emit(self, kind: EventKind, now: float, **fields: object) -> None:
        if self.events is not None:
            self.events.emit(kind, t=round(now, 3), **fields)

    def select_zone_set(self, cmds: Commands, now: float) -> None:
        """Act on a zone-set request (also called by the pipeline before detection, so the detector's
        blanking follows the new set on the very frame of the switch); `step` does it otherwise."""
        if cmds.zone_set is None:
            return
        index = int(cmds.zone_set)
        source = cmds.zone_set_source
        if not 0 <= index < len(self._layouts):
            if self._requested_set != index:
                self._emit(EventKind.ZONE_SET_REFUSED, now, requested=index, source=source,
                           active=self._active_set,
                           reason=f"zone set {index} does not exist (0..{len(self._layouts) - 1})")
            self._requested_set = index
            return
        self._requested_set = None
        if index == self._active_set:
            return
        self._emit(EventKind.ZONE_SET_SWITCHED, now,
                   **{"from": self._active_set, "to": index, "source": source,
                      "name": self._set_names[index]})
        self._previous_set = self._active_set
        self._active_set = index
        self._switch_until = now + self._config.switch_time_s

    def _lifesign_condition(self, cmds: Commands, now: float) -> str:
        limit = self._config.plc_watchdog_s
        if limit <= 0:
            return ""
        since = cmds.plc_lifesign_changed_t if cmds.plc_lifesign_changed_t is not None else self._start_t
        if since is None:  # step() sets the start time first: not reached
            return ""
        if now - since > limit:
            what = "did not change" if cmds.plc_lifesign is not None else "was never written"
            return f"PLC life-sign {what} for {now - since:.1f} s (limit {limit:g} s)"
        return ""

    def _config_problem(self) -> str:
        if self._requested_set is not None:
            last = len(self._layouts) - 1
            return f"zone set {self._requested_set} was selected but does not exist (0..{last})"
        if not self._layouts:
            return "no zone set is configured"
        if not self._layouts[self._active_set]:
            return f"zone set {self._active_set} ({self._set_names[self._active_set]!r}) has no zones"
        return self._problems.get(self._active_set, "")

    def _update_faults(self, conditions: int, messages: Mapping[int, str], now: float) -> None:
        for bit, latch in self._latches.items():
            if conditions & bit:
                latch.gone_since = None
                if not latch.active:
                    latch.active = True
                    latch.message = messages.get(bit, "")
                    self._emit(EventKind.FAULT_RAISED, now, fault=fault_names(bit)[0],
                               bit=bit.bit_length() - 1, message=latch.message)
            elif latch.active:
                if latch.gone_since is None:
                    latch.gone_since = now
                if now - latch.gone_since >= self._config.fault_clear_s:
                    latch.active = False
                    latch.gone_since = None
                    self._emit(EventKind.FAULT_CLEARED, now, fault=fault_names(bit)[0],
                               bit=bit.bit_length() - 1)

    def _update_history(self, occupancy: Occupancy | None, now: float) -> None:
        for si, row in enumerate(self._last_occupied):
            zones = occupancy.zones(si) if occupancy is not None else ()
            for zi in range(len(row)):
                if occupancy is None or zi >= len(zones) or zones[zi].occupied:
                    row[zi] = now

    def _zone_clear(self, set_index: int, zone_index: int, occupied_now: bool, now: float) -> bool:
        if occupied_now:
            return False
        return now - self._last_occupied[set_index][zone_index] >= self._config.clear_time_s

    def _demand(self, sets: list[int], occupancy: Occupancy | None, now: float) -> tuple[SafetyState, str]:
        if occupancy is None:
            return SafetyState.STOP, "occupancy unknown"
        state, reason = SafetyState.RUN, "clear"
        for si in sets:
            zones = occupancy.zones(si)
            for zi, spec in enumerate(self._layouts[si]):
                occupied = zi < len(zones) and zones[zi].occupied
                if spec.role == "monitor" or self._zone_clear(si, zi, occupied, now):
                    continue
                what = "occupied" if occupied else f"clear for less than {self._config.clear_time_s:g} s"
                if spec.role == "protective":
                    return SafetyState.STOP, f"protective zone {spec.name!r} {what}"
                if spec.role == "warning" and state == SafetyState.RUN:
                    state, reason = SafetyState.SLOW, f"warning zone {spec.name!r} {what}"
        return state, reason

    def _refusal(self, demand: SafetyState, demand_reason: str, faults: int) -> str:
        if not self.restart_manual:
            return "restart is auto: no reset is needed"
        if not self._interlocked:
            return "not waiting for a reset"
        if faults:
            return "fault active: " + ", ".join(fault_names(faults))
        if demand == SafetyState.STOP:
            return demand_reason
        return ""

    def reset_refusal(self) -> str:
        """Why a reset would be refused now ('' = it would be accepted), judged on the last step."""
        demand, reason = self._last_demand
        return self._refusal(demand, reason, self.active_faults)

    def _reset_command(self, cmds: Commands, demand: SafetyState, demand_reason: str, faults: int,
                       t: float) -> None:
        self._emit(EventKind.RESET_REQUESTED, t, source=cmds.reset_source)
        refusal = self._refusal(demand, demand_reason, faults)
        if refusal:
            self._emit(EventKind.RESET_REFUSED, t, source=cmds.reset_source, reason=refusal)
            return
        self._interlocked = False
        self._emit(EventKind.RESET_ACCEPTED, t, source=cmds.reset_source)
