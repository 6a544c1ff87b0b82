"""CellPipeline: the pure core for several cameras and several cells (issue #15, docs/cells.md).

Each camera runs a `gateway.pipeline.Pipeline` of its own (`camera_profile`: its source's frames, stream
health, detector, teach-in, masks and zones); each cell runs a `gateway.safety.SafetyLogic` of its own
(`cell_safety`, its zone sets of cell zones) stepped with one `Conditions` built from `combine` of its
cameras' occupancy and from the fault conditions of the cameras whose fault makes one of its protective or
warning zones unknown. A camera's frame steps exactly the cells it covers; `tick` steps the cells of a
camera whose last frame is older than its own frame timeout (NO_FRAME: those cells STOP, the others keep
stepping on their own cameras' frames).

A profile of today (one camera, one cell, `camera_profile(profile, camera) is profile`) runs exactly as
before: its cell's telegram IS its camera Pipeline's telegram (no second safety logic, no event labels),
so one-camera behaviour is bit-identical. `general=True` runs such a profile through the cell path
(tests compare the two).

Time is a parameter (`now`); no threads, no I/O: the runtime wraps it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
import zlib
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

from gateway.cells import (
    CameraState,
    CellOccupancy,
    CellPlan,
    CellsLayout,
    camera_profile,
    cell_safety,
    combine,
    layout_of,
)
from gateway.commands import Commands
from gateway.events import EventKind, EventSink, LabelledEvents
from gateway.faults import Fault
from gateway.layout import check_layout
from gateway.pipeline import Pipeline, ZoneEvents, merge_commands
from gateway.profile import Profile, ProfileError, SafetyConfig
from gateway.protection import ProtectionDiff
from gateway.safety import OCCUPANCY_FAULTS, Conditions, SafetyLogic
from gateway.telegram import Flag, Telegram, config_identity
from gateway.view import CameraHealth

if TYPE_CHECKING:
    from gateway.detection import Detector
    from gateway.frame import Frame

# The faults of a camera's image path (what CameraHealth.fault_bits shows; a camera with one is faulted).
CAMERA_FAULTS = int(OCCUPANCY_FAULTS)
# Flags a camera passes to its cells.
CAMERA_FLAGS = int(Flag.FFC_IN_PROGRESS | Flag.FFC_IMMINENT)
FPS_WINDOW_S = 2.0  # CameraHealth.fps: frames captured within this many seconds before now
_RECENT_FRAMES = 64
_NO_COMMANDS = Commands()


def _join(cell: Commands | None, camera: Commands | None) -> Commands | None:
    """A cell's commands with a camera's own (teach-in, FFC) added: the one-cell path hands both to one pipeline."""
    if camera is None:
        return cell
    base = cell or Commands()
    return dataclasses.replace(
        base,
        ffc_request=base.ffc_request or camera.ffc_request,
        ffc_source=camera.ffc_source if camera.ffc_request else base.ffc_source,
        teach=camera.teach if camera.teach is not None else base.teach,
        teach_source=camera.teach_source if camera.teach is not None else base.teach_source)


def _at(commands: Sequence[Commands | None], i: int) -> Commands | None:
    return commands[i] if i < len(commands) else None


class CellPipeline:
    """Several camera Pipelines and several cell SafetyLogics; telegrams carry `cell=` their index."""

    def __init__(self, profile: Profile, events: EventSink | None = None, *,
                 request_ffc: Mapping[str, Callable[[], bool]] | None = None,
                 detectors: Mapping[str, Detector] | None = None, general: bool = False) -> None:
        self.events = events
        self.profile = profile
        self.layout: CellsLayout = layout_of(profile)
        self.plans: tuple[CellPlan, ...] = self.layout.plans()
        names = [c.name for c in self.layout.cameras]
        self.single = (not general and len(names) == 1 and len(self.plans) == 1
                       and camera_profile(profile, names[0]) is profile)
        request_ffc = request_ffc or {}
        detectors = detectors or {}
        self.cameras: dict[str, Pipeline] = {}
        for name in names:
            if self.single:
                self.cameras[name] = Pipeline(profile, events, detectors.get(name), request_ffc.get(name))
            else:
                cam_events = LabelledEvents(events, camera=name) if events is not None else None
                self.cameras[name] = Pipeline(camera_profile(profile, name), cam_events, detectors.get(name),
                                              request_ffc.get(name), camera_only=True)
        self.last_telegrams: list[Telegram | None] = [None] * len(self.plans)
        self._frames = {name: 0 for name in names}
        self._recent: dict[str, deque[float]] = {name: deque(maxlen=_RECENT_FRAMES) for name in names}
        self._pending: list[Commands | None] = [None] * len(self.plans)
        self._zone_events = [ZoneEvents() for _ in self.plans]
        self._cell_safety: list[SafetyConfig] = []
        self._identity_key: list[tuple | None] = [None] * len(self.plans)
        self._problems_key: list[tuple | None] = [None] * len(self.plans)
        self.last_combined: list[CellOccupancy | None] = [None] * len(self.plans)
        self.logics: list[SafetyLogic] = []
        self._index_cells()
        self._crc = profile.crc32()
        if self.single:
            self.logics = [self.cameras[names[0]].safety]
            return
        for i, plan in enumerate(self.plans):
            config = cell_safety(profile, i)
            self._cell_safety.append(config)
            self.logics.append(SafetyLogic(
                config, plan.layouts(), profile_crc=self._crc, zone_set_names=plan.set_names, cell=i,
                events=LabelledEvents(events, cell=plan.name) if events is not None else None))
            self._configure_cell(i)

    def _index_cells(self) -> None:
        self._cameras_of: list[tuple[str, ...]] = [p.cameras for p in self.plans]  # per cell
        self._cells_of: dict[str, tuple[int, ...]] = {
            name: tuple(i for i, cams in enumerate(self._cameras_of) if name in cams) for name in self.cameras}

    # --- read-only views ----------------------------------------------------------------------------

    def cells_of_camera(self, camera: str) -> tuple[int, ...]:
        """The indices of the cells a camera covers (a fault of the camera concerns exactly these)."""
        return self._cells_of[camera]

    def camera_sets(self, camera: str) -> tuple[int, ...]:
        """The camera's zone sets in use now: what its detector's blanking and guarded area are made of
        (the first is the one the camera's view shows)."""
        if self.single:
            return self.cameras[camera].sets_in_use()
        return self._sets_in_use(camera)

    def cell_zones(self, cell: int) -> tuple[tuple[str, str], ...]:
        """(name, role) of the cell zones of the cell's active set, telegram bit order."""
        plan = self.plans[cell]
        active = self.logics[cell].active_set
        return tuple((z.name, z.role) for z in plan.sets[active]) if active < len(plan.sets) else ()

    def identity(self, cell: int) -> int:
        """The cell's configuration identity (registers 8-9): the profile CRC with its cameras' taught models."""
        return self.logics[cell].identity

    def reset_refusal(self, cell: int) -> str:
        """Why a reset of the cell would be refused now ('' = it would be accepted)."""
        if self.single:
            return next(iter(self.cameras.values())).reset_refusal()
        if any(self.cameras[n].teaching is not None for n in self._cameras_of[cell]):
            return "a teach-in is running"
        return self.logics[cell].reset_refusal()

    def teach_refusal(self, camera: str) -> str:
        """Why a teach-in start of the camera would be refused now ('' = it would be accepted)."""
        return self.cameras[camera].teach_refusal()

    def camera_health(self, now: float, dropped: Mapping[str, int] | None = None) -> tuple[CameraHealth, ...]:
        """Every camera's stream health now, in profile order (cheap: no pixels). `dropped` is the runtime's."""
        out = []
        for index, (name, cam) in enumerate(self.cameras.items()):
            recent = [t for t in self._recent[name] if t >= now - FPS_WINDOW_S]
            span = recent[-1] - recent[0] if len(recent) >= 2 else 0.0
            fps = (len(recent) - 1) / span if span > 0 else 0.0
            age = (now - cam.last_frame.t) * 1000.0 if cam.last_frame is not None else 0.0
            out.append(CameraHealth(
                index=index, name=name, fps=round(fps, 2), frame_age_ms=max(0.0, age), frames=self._frames[name],
                dropped=int((dropped or {}).get(name, 0)), fault_bits=cam.safety.active_faults & CAMERA_FAULTS,
                ready=bool(cam.ready), source_kind=cam.profile.source.kind))
        return tuple(out)

    # --- steps --------------------------------------------------------------------------------------

    def process(self, camera: str, frame: Frame, cell_commands: Sequence[Commands | None],
                camera_commands: Commands | None, now: float) -> list[Telegram]:
        """One camera's frame: its Pipeline, then one step of every cell it covers; those cells' telegrams.

        `cell_commands[i]` is what cell i's inbox held: acted on by the cells this frame steps, kept for
        the next step of the others (zone sets, teach-in and FFC are acted on at once)."""
        cam = self.cameras[camera]
        self._note_frame(camera, frame)
        if self.single:
            telegram = cam.process(frame, _join(_at(cell_commands, 0), camera_commands), now)
            self.last_telegrams[0] = telegram
            return [telegram]
        t0 = time.perf_counter_ns()
        taken = [self._take(i, _at(cell_commands, i), now) for i in range(len(self.plans))]
        if camera_commands is not None:
            cam.camera_command(camera_commands, now)
        cam.use_zone_sets(self._sets_in_use(camera))
        cam.process(frame, None, now)
        self._watch_partners(camera, now)
        out = []
        for i in range(len(self.plans)):
            if i in self._cells_of[camera]:
                out.append(self._step_cell(i, taken[i], now, t0))
            else:
                self._keep(i, taken[i])
        return out

    def tick(self, cell_commands: Sequence[Commands | None], now: float,
             camera_commands: Mapping[str, Commands | None] | None = None) -> list[Telegram]:
        """Watchdog: a camera without a frame for its frame_timeout_s is faulted (NO_FRAME) and the cells it
        covers step (STOP); other cells give no telegram (their commands wait for their next step). Before
        the first frame every cell steps on every tick (STOP, WARMING_UP; NO_FRAME after the timeout).
        `camera_commands` (teach-in, FFC of one camera) are acted on at once (a teach-in start of a camera
        without frames is refused, with the reason)."""
        if camera_commands:
            for name, cmds in camera_commands.items():
                if cmds is not None:
                    self.cameras[name].camera_command(cmds, now)
        if self.single:
            telegram = next(iter(self.cameras.values())).tick(_at(cell_commands, 0), now)
            if telegram is None:
                return []
            self.last_telegrams[0] = telegram
            return [telegram]
        stale = {name for name, cam in self.cameras.items() if cam.tick(None, now) is not None}
        out = []
        for i, cams in enumerate(self._cameras_of):
            cmds = self._take(i, _at(cell_commands, i), now)
            if stale.intersection(cams):
                out.append(self._step_cell(i, cmds, now, None))
            else:
                self._keep(i, cmds)
        return out

    def source_fault(self, camera: str, bits: int, active: bool, now: float, message: str = "") -> list[Telegram]:
        """A camera's source reports a fault (CAMERA_LOST from its recovery ladder) or its end: the camera's
        condition changes and its cells step."""
        cam = self.cameras[camera]
        if self.single:
            telegram = cam.source_fault(bits, active, now, message)
            self.last_telegrams[0] = telegram
            return [telegram]
        cam.source_fault(bits, active, now, message)
        self._watch_partners(camera, now)
        return [self._step_cell(i, self._take(i, None, now), now, None) for i in self._cells_of[camera]]

    def shutdown(self, now: float) -> list[Telegram]:
        """Every cell's final STOP telegram, with the SHUTDOWN bit."""
        if self.single:
            telegram = next(iter(self.cameras.values())).shutdown(now)
            self.last_telegrams[0] = telegram
            return [telegram]
        for cam in self.cameras.values():
            cam.shutdown(now)
        return [self._step_cell(i, self._take(i, None, now), now, None, shutdown=True)
                for i in range(len(self.plans))]

    # --- parts of a step ----------------------------------------------------------------------------

    def _note_frame(self, camera: str, frame: Frame) -> None:
        self._frames[camera] += 1
        self._recent[camera].append(float(frame.t))

    def _watch_partners(self, camera: str, now: float) -> None:
        """The other cameras of the cells about to step: one whose last frame is older than its timeout is
        faulted (NO_FRAME) now, not at the next tick (a cell never decides on a stale camera's occupancy)."""
        for name in dict.fromkeys(n for i in self._cells_of[camera] for n in self._cameras_of[i]):
            if name != camera:
                self.cameras[name].tick(None, now)

    def _keep(self, i: int, cmds: Commands) -> None:
        """Cell i did not step: what it was asked waits for its next step (nothing asked: nothing waits, so
        the next step merges nothing; a frame of 8 cameras x 8 cells is not 8 merges)."""
        self._pending[i] = None if cmds is _NO_COMMANDS else cmds

    def _take(self, i: int, commands: Commands | None, now: float) -> Commands:
        """Cell i's commands: merged with what waited; a zone set is selected at once (the cameras' blanking
        follows on their next frame), teach-in and FFC go to every camera of the cell at once."""
        if commands is None and self._pending[i] is None:
            return _NO_COMMANDS
        cams = self._cameras_of[i]
        if commands is not None and commands.ffc_request:
            for name in cams:
                self.cameras[name].camera_command(
                    Commands(ffc_request=True, ffc_source=commands.ffc_source), now)
        cmds = merge_commands(self._pending[i], commands or Commands())
        self._pending[i] = None
        if cmds.zone_set is not None:
            self.logics[i].select_zone_set(cmds, now)
        if cmds.teach is not None:
            for name in cams:
                self.cameras[name].camera_command(Commands(teach=cmds.teach, teach_source=cmds.teach_source), now)
        if cmds.zone_set is None and cmds.teach is None and not cmds.ffc_request:
            return cmds
        return dataclasses.replace(cmds, zone_set=None, teach=None, ffc_request=False)

    def _sets_in_use(self, camera: str) -> tuple[int, ...]:
        """The camera's zone sets that its cells use now (their active sets, and the previous ones while they
        switch); all its sets when none is (the strictest blanking). docs/cells.md, "Zone sets"."""
        used: list[int] = []
        for i in self._cells_of[camera]:
            logic, plan = self.logics[i], self.plans[i]
            sets = [logic.active_set]
            if logic.switching and logic.previous_set is not None:
                sets.append(logic.previous_set)
            for si in sets:
                if si < len(plan.sets):
                    used += [src.set_index for z in plan.sets[si] for src in z.sources if src.camera == camera]
        if not used:
            used = list(range(len(self.cameras[camera].zone_map.set_configs)))
        return tuple(sorted(set(used)))

    def _configure_cell(self, i: int) -> None:
        """The cell's configuration identity (profile CRC and its cameras' taught models) and which of its
        zone sets cannot protect (a camera zone covering no pixel of that camera's frames)."""
        plan = self.plans[i]
        cams = [(name, self.cameras[name]) for name in self._cameras_of[i]]
        key = (self._crc, tuple(cam.teach_sha256 for _, cam in cams))  # (apply_profile resets it)
        if key != self._identity_key[i]:
            self._identity_key[i] = key
            taught = [(name, cam.taught.sha256) for name, cam in cams if cam.taught is not None]
            if len(cams) == 1:  # one camera: its model, as a one-camera profile has it
                sha = taught[0][1] if taught else None
                teach_crc = cams[0][1].teach_crc
            else:
                sha = (hashlib.sha256(b"".join(n.encode() + b"\0" + s for n, s in taught)).digest()
                       if taught else None)
                teach_crc = (zlib.crc32(sha) or 1) if sha else 0
            self.logics[i].configure(self._cell_safety[i], config_identity(self._crc, sha), teach_crc)
        resolved = {name: cam.zone_sets for name, cam in cams}
        pkey = tuple(id(r) for r in resolved.values())
        if pkey == self._problems_key[i]:
            return
        self._problems_key[i] = pkey
        problems: dict[int, str] = {}
        for si, zones in enumerate(plan.sets):
            empty = []
            for z in zones:
                for src in z.sources:
                    sets = resolved[src.camera]
                    cam_zone = next((cz for cz in sets[src.set_index].zones if cz.name == src.zone), None) \
                        if src.set_index < len(sets) else None
                    if cam_zone is None or cam_zone.pixels == 0:
                        empty.append(f"{z.name} (camera {src.camera} zone {src.zone})")
            if empty:
                problems[si] = (f"zone set {si} ({plan.set_names[si]!r}): zone(s) {', '.join(empty)} "
                                "cover no pixel of the frame")
        self.logics[i].set_problems(problems)

    def _camera_state(self, name: str) -> CameraState | None:
        cam = self.cameras[name]
        c = cam.last_conditions
        if c is None:
            return None  # no step yet: faulted for combine, and the cell is not ready
        # latched faults of the image path too: a camera is trusted again only fault_clear_s after its fault
        # (its own zone-set problems aside: the cells judge the zones they use, _configure_cell)
        bad = (int(c.fault_conditions) | (cam.safety.active_faults & ~int(Fault.CONFIG_ERROR))) & CAMERA_FAULTS
        healthy = not bad and c.occupancy is not None and cam.teaching is None
        return CameraState(healthy, c.occupancy if healthy else None, ready=bool(cam.ready))

    def _step_cell(self, i: int, cmds: Commands, now: float, t0: int | None, shutdown: bool = False) -> Telegram:
        plan = self.plans[i]
        self._configure_cell(i)
        cams = self._cameras_of[i]
        states = {name: s for name in cams if (s := self._camera_state(name)) is not None}
        combined = combine(plan, states)
        self.last_combined[i] = combined
        faulted = {name for z in combined.unknown if z.role != "monitor" for name in z.faulted}
        conditions = 0
        texts: dict[int, list[str]] = {}  # bit -> what each faulted camera says about it
        flags = 0
        hold = []
        age_ms = 0.0
        fences: list[tuple[int, int]] = []
        for name in cams:
            cam = self.cameras[name]
            c = cam.last_conditions
            if c is not None:
                flags |= int(c.flags) & CAMERA_FLAGS
                if name in faulted and c.fault_conditions:
                    conditions |= int(c.fault_conditions)
                    for n in range(16):
                        if c.fault_conditions & (1 << n):
                            text = c.fault_messages.get(1 << n, "")
                            texts.setdefault(1 << n, []).append(f"camera {name}: {text}" if text else f"camera {name}")
            if cam.teaching is not None:
                flags |= int(Flag.TEACHING)
                hold.append(name)
            if cam.last_frame is not None:
                age_ms = max(age_ms, (now - cam.last_frame.t) * 1000.0)
            fences += cam.zone_map.fence_counts()
        messages = {bit: "; ".join(parts) for bit, parts in texts.items()}
        if shutdown:
            conditions |= int(Fault.SHUTDOWN)
            messages[int(Fault.SHUTDOWN)] = "the gateway is stopping"
        occupancy = combined.for_safety()
        elapsed_us = (time.perf_counter_ns() - t0) // 1000 if t0 is not None else 0
        telegram = self.logics[i].step(now, Conditions(
            occupancy=occupancy, ready=combined.ready, commands=cmds, fault_conditions=conditions,
            fault_messages=messages, flags=flags,
            hold=f"teach-in running (camera {', '.join(hold)})" if hold else "",
            frame_age_ms=min(0xFFFF, age_ms), processing_us=min(0xFFFF, int(elapsed_us)),
            fence_counts=tuple(fences)))
        self.last_telegrams[i] = telegram
        if self.events is not None and telegram.fault_bits == 0 and occupancy is not None and combined.ready:
            self._zone_events[i].update(occupancy, self.logics[i].active_set, now, self._cell_emitter(i))
        return telegram

    def _cell_emitter(self, i: int) -> Callable[..., None]:
        logic_events = self.logics[i].events

        def emit(kind: EventKind, now: float, **fields: object) -> None:
            if logic_events is not None:
                logic_events.emit(kind, t=round(now, 3), **fields)
        return emit

    # --- profile changes ----------------------------------------------------------------------------

    def apply_profile(self, profile: Profile, now: float) -> None:
        """A new profile takes effect: per camera through Pipeline.apply_profile (its camera_profile), per cell
        as a protective change (STOP, interlock armed) when a protective zone or the safety settings of the
        cell, or anything protective of one of its cameras changed; warning/monitor edits make only the changed
        cell zones unknown. ProfileError (also: other cameras or cells than the running ones): nothing changed.
        """
        layout = layout_of(profile)
        plans = layout.plans()
        names = [c.name for c in layout.cameras]
        single = len(names) == 1 and len(plans) == 1 and camera_profile(profile, names[0]) is profile
        if (names != list(self.cameras) or [p.name for p in plans] != [p.name for p in self.plans]
                or single != self.single):
            raise ProfileError(f"the running gateway has cameras {', '.join(self.cameras)} and cells "
                               f"{', '.join(p.name for p in self.plans)}; this profile has cameras "
                               f"{', '.join(names)} and cells {', '.join(p.name for p in plans)}: "
                               "restart the gateway to change which cameras and cells run")
        if not self.single:
            moved = [f"cell {p.name!r}" for p, q in zip(plans, self.plans, strict=True)
                     if (p.modbus_unit_id, p.canopen_node_id) != (q.modbus_unit_id, q.canopen_node_id)]
            if moved:
                raise ProfileError(f"{', '.join(moved)}: the Modbus unit id or CANopen node id changed; the "
                                   "fieldbuses answer on the ids they started with: restart the gateway")
        if self.single:
            next(iter(self.cameras.values())).apply_profile(profile, now)
            self.profile, self.layout, self.plans, self._crc = profile, layout, plans, profile.crc32()
            return
        new = {name: camera_profile(profile, name) for name in names}
        safety = [cell_safety(profile, i) for i in range(len(plans))]
        for name, cp in new.items():  # every camera checked before any changes
            if cp != self.cameras[name].profile:
                check_layout(cp, self.cameras[name].shape)
        diffs: dict[str, ProtectionDiff] = {}
        for name, cp in new.items():
            if cp != self.cameras[name].profile:
                diffs[name] = self.cameras[name].apply_profile(cp, now)
        old_plans, old_safety = self.plans, self._cell_safety
        self.profile, self.layout, self.plans, self._cell_safety = profile, layout, plans, safety
        self._crc = profile.crc32()
        self._index_cells()
        for i, (old, plan) in enumerate(zip(old_plans, plans, strict=True)):
            self._apply_cell(i, old, plan, old_safety[i] != safety[i], diffs, now)

    def _apply_cell(self, i: int, old: CellPlan, plan: CellPlan, safety_changed: bool,
                    diffs: Mapping[str, ProtectionDiff], now: float) -> None:
        logic = self.logics[i]
        reasons: list[str] = ["the cell's safety settings changed"] if safety_changed else []
        lost: list[str] = []
        for name in dict.fromkeys(old.cameras + plan.cameras):
            d = diffs.get(name)
            if d is not None and d.protective_changed:
                reasons.append(f"camera {name}: protection changed")
                lost += [f"camera {name}: {text}" for text in d.lost]
        changed: set[tuple[int, str]] = set()
        for si in range(max(len(old.sets), len(plan.sets))):
            before = {z.name: z for z in old.sets[si]} if si < len(old.sets) else {}
            after = {z.name: z for z in plan.sets[si]} if si < len(plan.sets) else {}
            renamed = (si >= len(old.sets) or si >= len(plan.sets) or old.set_names[si] != plan.set_names[si])
            for name in dict.fromkeys([*before, *after]):
                b, a = before.get(name), after.get(name)
                if b == a and not renamed:
                    continue
                changed.add((si, name))
                if "protective" in (b.role if b else "", a.role if a else ""):
                    reasons.append(f"cell zone {name!r} (set {si}) changed")
                    if b is not None and b.role == "protective" and (a is None or a.role != "protective"):
                        lost.append(f"cell zone {name!r} (set {si}) " + ("removed" if a is None else "demoted"))
            for z in plan.sets[si] if si < len(plan.sets) else ():
                for src in z.sources:
                    d = diffs.get(src.camera)
                    if d is not None and (src.set_index, src.zone) in d.changed_zones():
                        changed.add((si, z.name))
        protective = bool(reasons)
        if protective:
            logic.set_layouts(plan.layouts(), plan.set_names, now)
        elif changed:
            keep = {(si, z.name) for si, zones in enumerate(plan.sets) for z in zones if (si, z.name) not in changed}
            logic.set_layouts(plan.layouts(), plan.set_names, now, keep=keep)
        if protective or changed:
            self._zone_events[i].clear()
        self._identity_key[i] = None
        self._problems_key[i] = None
        self._configure_cell(i)
        if protective:
            logic.protective_change(now, "profile changed: protection "
                                    + ("lost: " + "; ".join(lost) if lost else "changed"))
        if logic.events is not None:
            logic.events.emit(EventKind.PROFILE_LOADED, t=round(now, 3), profile=self.profile.name,
                              crc32=f"{self._crc:#010x}", zones_changed=bool(changed),
                              protective_changed=protective, interlock_armed=protective, lost=lost,
                              reasons=reasons, source="apply_profile")
