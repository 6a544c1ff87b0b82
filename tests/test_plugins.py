"""Adding a detector (or a source) is one new module and one registry entry.

A throw-away detector module is written into tmp_path (on sys.path) and registered by one entry in
gateway.detection.DETECTORS; nothing else changes, and then: the profile accepts and validates its
section (a bad value names the key path, `thermal-gateway check` exits 2), the pipeline runs frames with
it (STOP with a person in the protective zone, RUN when the cell is clear), the layout check uses its
smallest person, and Modbus holding register 7 reads back its code. The same for a throw-away source.
"""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest
import yaml

from gateway.cli import main
from gateway.commands import Commands
from gateway.detection import DETECTORS, DetectorEntry, make_detector, smallest_person_px
from gateway.events import EventLog
from gateway.fieldbus.register_map import holding_values
from gateway.frame import Frame
from gateway.layout import check_layout, layout_shape
from gateway.pipeline import Pipeline
from gateway.profile import (
    DetectorConfig,
    Profile,
    ProfileError,
    SourceConfig,
    load_profile,
    profile_from_dict,
)
from gateway.sources import SOURCES, EndOfStream, make_source
from gateway.telegram import SafetyState

H, W = 60, 80

DETECTOR_MODULE = '''
    """Throw-away detector: pixels at least `threshold_c` warm, one blob each connected group (4-neighbours)."""

    import numpy as np
    from pydantic import Field
    from scipy import ndimage

    from gateway.config import PluginConfig, PluginSections
    from gateway.detection import Blob, Detection


    class WarmspotConfig(PluginConfig):
        """Warm spots: pixels at least threshold_c warm."""

        threshold_c: float = Field(30.0, ge=-40, le=400)
        min_px: int = Field(6, ge=1, le=10_000)


    class WarmspotDetector:
        """Warm spots of at least min_px pixels are people."""

        name = "warmspot"
        config_model = WarmspotConfig

        def __init__(self, config: WarmspotConfig) -> None:
            self.config = config

        @classmethod
        def from_config(cls, config: PluginSections) -> "WarmspotDetector":
            return cls(config.section(WarmspotConfig))

        @classmethod
        def smallest_person_px(cls, config: PluginSections, shape: tuple[int, int]) -> int:
            return config.section(WarmspotConfig).min_px

        def reset(self) -> None:
            pass

        def detect(self, frame):
            mask = np.asarray(frame.pixels) >= self.config.threshold_c
            labels, n = ndimage.label(mask)
            blobs = []
            for i in range(1, n + 1):
                ys, xs = np.nonzero(labels == i)
                if xs.size < self.config.min_px:
                    labels[labels == i] = 0
                    continue
                px = frame.pixels[ys, xs]
                blobs.append(Blob(label=i, area=int(xs.size), centroid=(float(xs.mean() + 0.5), float(ys.mean() + 0.5)),
                                  bbox=(int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1),
                                  peak_c=float(px.max()), mean_c=float(px.mean()), track_id=i))
            return Detection(present=bool(blobs), mask=mask, blobs=tuple(blobs), labels=labels.astype(np.int32),
                             people=len(blobs))
'''

SOURCE_MODULE = '''
    """Throw-away source: a flat frame at `level_c`, `count` frames, then the end of the stream."""

    import numpy as np
    from pydantic import Field

    from gateway.config import PluginConfig
    from gateway.frame import Frame
    from gateway.sources import EndOfStream


    class FlatConfig(PluginConfig):
        """A flat scene."""

        level_c: float = Field(21.0, ge=-40, le=400)
        count: int = Field(3, ge=1)
        width: int = Field(80, ge=2)
        height: int = Field(60, ge=2)


    class FlatSource:
        """Flat frames."""

        kind = "flat"
        config_model = FlatConfig
        fps = 10.0
        realtime = False

        def request_ffc(self) -> bool:
            return False

        def __init__(self, config: FlatConfig, zones=(), events=None) -> None:
            self.config, self.zones, self.events, self.seq = config, tuple(zones), events, 0

        @classmethod
        def from_config(cls, config, *, zones=(), events=None):
            return cls(config, zones, events)

        @classmethod
        def frame_shape(cls, config):
            return config.height, config.width

        def open(self) -> None:
            self.seq = 0

        def read(self, timeout: float):
            if self.seq >= self.config.count:
                raise EndOfStream()
            self.seq += 1
            c = self.config
            return Frame(pixels=np.full((c.height, c.width), c.level_c, np.float32), seq=self.seq, t=self.seq / self.fps)

        def close(self) -> None:
            pass
'''


@pytest.fixture
def warmspot(tmp_path, monkeypatch):
    """The throw-away detector, registered by one entry (code 9)."""
    (tmp_path / "warmspot_detector.py").write_text(textwrap.dedent(DETECTOR_MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "warmspot_detector", raising=False)
    monkeypatch.setitem(DETECTORS, "warmspot", DetectorEntry("warmspot_detector:WarmspotDetector", 9))
    yield
    sys.modules.pop("warmspot_detector", None)


@pytest.fixture
def flat_source(tmp_path, monkeypatch):
    (tmp_path / "flat_source.py").write_text(textwrap.dedent(SOURCE_MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "flat_source", raising=False)
    monkeypatch.setitem(SOURCES, "flat", "flat_source:FlatSource")
    yield
    sys.modules.pop("flat_source", None)


def cell(**detector) -> dict:
    return {
        "name": "plugin-cell",
        "detector": {"kind": "warmspot", "warmspot": detector},
        "zones": [{"name": "robot", "role": "protective", "rect": [50, 10, 80, 50]},
                  {"name": "approach", "role": "warning", "rect": [35, 0, 80, 60]}],
        "safety": {"restart": "auto", "clear_time_s": 0.5, "fault_clear_s": 0.3},
    }


def frame(seq: int, person: tuple[int, int] | None = None) -> Frame:
    rng = np.random.default_rng(seq)
    px = (21.0 + rng.normal(0, 0.3, (H, W))).astype(np.float32)
    if person is not None:
        x, y = person
        px[y - 4:y + 4, x - 3:x + 3] = 34.0
    return Frame(pixels=px, seq=seq, t=seq * 0.1)


def test_the_built_in_schema_does_not_know_the_detector_before_it_is_registered():
    with pytest.raises(ProfileError, match=r"detector\.kind: Input should be 'presence', .*; got 'warmspot'"):
        profile_from_dict(cell())


def test_its_section_is_part_of_the_profile_with_its_defaults(warmspot):
    profile = profile_from_dict(cell(threshold_c=32))
    assert isinstance(profile, Profile)
    assert profile.detector.kind == "warmspot"
    assert profile.detector.warmspot.threshold_c == 32 and profile.detector.warmspot.min_px == 6
    assert profile.resolved()["detector"]["warmspot"] == {"threshold_c": 32.0, "min_px": 6}
    # the other detectors keep their sections, and the error for an unknown kind lists the new one
    assert profile.detector.presence.teach == "optional"
    with pytest.raises(ProfileError, match=r"detector\.kind: .*'mog2' or 'warmspot'; got 'nope'"):
        load_profile(data=cell(), overrides=["detector.kind=nope"])


def test_a_bad_value_in_its_section_names_the_key_path_and_check_exits_2(warmspot, tmp_path, capsys):
    with pytest.raises(ProfileError, match=r"detector\.warmspot\.threshold_c: Input should be less than or "
                                           r"equal to 400; got 1000"):
        profile_from_dict(cell(threshold_c=1000))
    with pytest.raises(ProfileError, match=r"detector\.warmspot\.colour: unknown key"):
        profile_from_dict(cell(colour="red"))
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(cell(min_px=0)))
    assert main(["check", str(path), "--quiet"]) == 2
    assert "detector.warmspot.min_px: Input should be greater than or equal to 1; got 0" in capsys.readouterr().err
    path.write_text(yaml.safe_dump(cell(min_px=8)))
    assert main(["check", str(path), "--quiet"]) == 0
    assert "ok, CRC-32" in capsys.readouterr().out


def test_the_pipeline_runs_frames_with_it(warmspot):
    profile = profile_from_dict(cell())
    assert type(make_detector(profile.detector)).__name__ == "WarmspotDetector"
    pipe = Pipeline(profile, EventLog(None))
    states = [pipe.process(frame(i), Commands(), i * 0.1).state for i in range(1, 21)]
    assert states[-1] == SafetyState.RUN  # clear cell: RUN after the clear time
    inside = pipe.process(frame(21, person=(65, 30)), Commands(), 2.1)
    assert inside.state == SafetyState.STOP and inside.zone_people[0] == 1  # in the protective zone "robot"
    warning = [pipe.process(frame(i, person=(40, 30)), Commands(), i * 0.1) for i in range(22, 32)]
    assert warning[-1].state == SafetyState.SLOW  # only in the warning zone "approach"


def test_its_smallest_person_is_what_the_layout_check_uses(warmspot):
    profile = profile_from_dict(cell(min_px=40))
    assert smallest_person_px(profile.detector, (H, W)) == 40
    check_layout(profile, (H, W))  # 30 x 40 px protective zone: larger than 40 px
    small = cell(min_px=40)
    small["zones"][0]["rect"] = [70, 10, 75, 15]  # 25 px: smaller than the smallest person it reports
    with pytest.raises(ProfileError, match=r"zones\[0\]"):
        check_layout(profile_from_dict(small), (H, W))


def test_modbus_holding_register_7_reads_back_its_code(warmspot):
    assert holding_values(profile_from_dict(cell()))[7] == 9
    assert holding_values(profile_from_dict({}))[7] == 1  # presence, the default


def test_a_source_is_one_module_and_one_entry_too(flat_source):
    profile = profile_from_dict({"source": {"kind": "flat", "flat": {"level_c": 25, "count": 2, "width": 40,
                                                                     "height": 30}}})
    assert profile.source.flat.level_c == 25
    assert layout_shape(profile) == (30, 40)  # the zones are placed on the frames it will deliver
    with pytest.raises(ProfileError, match=r"source\.flat\.count: Input should be greater than or equal to 1"):
        profile_from_dict({"source": {"kind": "flat", "flat": {"count": 0}}})
    events = EventLog(None)
    source = make_source(profile.source, zones=profile.zones, events=events)
    assert source.events is events and source.zones == ()
    source.open()
    first = source.read(1.0)
    assert first.pixels.shape == (30, 40) and float(first.pixels.mean()) == 25.0
    source.read(1.0)
    with pytest.raises(EndOfStream):
        source.read(1.0)


def test_the_registries_are_the_one_list_of_plugins():
    # each entry's class calls itself by its key, has a section model (or None) and the codes are unique
    assert DetectorConfig.plugin_models.keys() == DETECTORS.keys()
    assert SourceConfig.plugin_models.keys() == SOURCES.keys()
    codes = [e.code for e in DETECTORS.values()]
    assert 0 not in codes and len(set(codes)) == len(codes)
    assert DetectorConfig().kind == next(iter(DETECTORS)) and SourceConfig().kind == next(iter(SOURCES))


def test_a_registry_entry_whose_class_has_another_name_is_refused(monkeypatch):
    from gateway.plugins import PluginError
    from gateway.profile import detector_sections

    monkeypatch.setitem(DETECTORS, "other", DetectorEntry("gateway.detection.motion:MotionDetector", 8))
    with pytest.raises(PluginError, match="'other'.*'motion'"):
        detector_sections()
    monkeypatch.setitem(DETECTORS, "other", DetectorEntry("gateway.detection.motion:MotionDetector", 2))
    with pytest.raises(PluginError, match="unique"):
        detector_sections()
