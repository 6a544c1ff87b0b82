"""The EDS is the one source of truth: it loads in canopen, agrees with the profile defaults and the code,
`thermal-gateway eds` prints it, and docs/canopen.md is generated from it."""

from __future__ import annotations

import io
import subprocess
import sys

import canopen
import pytest
from canopen import objectdictionary

from gateway import __version__
from gateway.cli import main as cli_main
from gateway.detection.presence import PresenceConfig
from gateway.fieldbus import canopen_doc, eds, pdo
from gateway.fieldbus import od as definitions
from gateway.fieldbus.canopen_thresholds import THRESHOLD_KEYS
from gateway.profile import CanopenConfig, SafetyConfig
from tests.conftest import ROOT


def od(node_id: int = 0x20) -> objectdictionary.ObjectDictionary:
    return eds.load_object_dictionary(node_id)


def test_the_eds_loads_in_canopen_with_node_relative_cob_ids():
    d = od(0x20)
    assert d[0x1014].default == 0x80 + 0x20
    assert d[0x1200][1].default == 0x600 + 0x20 and d[0x1200][2].default == 0x580 + 0x20
    assert d[0x1800][1].default == 0x180 + 0x20 and d[0x1801][1].default == 0x280 + 0x20
    assert d[0x1400][1].default == 0x200 + 0x20


def test_eds_defaults_agree_with_the_profile_and_the_software():
    d, cfg, safety = od(), CanopenConfig(), SafetyConfig()
    assert d[0x1017].default == cfg.heartbeat_ms
    for comm in (0x1800, 0x1801):
        assert d[comm][5].default == cfg.tpdo_event_ms
        assert d[comm][3].default == round(cfg.tpdo_inhibit_ms * 10)
    assert d[0x100A].default == __version__
    assert d[0x2040][1].default == round(safety.clear_time_s * 1000)
    assert d[0x2040][2].default == round(safety.frame_timeout_s * 1000)
    assert d[0x2040][3].default == round(PresenceConfig().min_margin_k * 1000)
    assert set(THRESHOLD_KEYS) == {s for s in d[0x2040].subindices if s}
    assert d[0x1400][5].default == cfg.rpdo_timeout_ms and d[0x1015].default == round(cfg.emcy_inhibit_ms * 10)


def test_pdo_mappings_fit_a_frame_and_map_only_mappable_objects():
    d = od()
    maps = [pdo.read_map(d, "TPDO1", 0x1800, 0x1A00), pdo.read_map(d, "TPDO2", 0x1801, 0x1A01),
            pdo.read_map(d, "RPDO1", 0x1400, 0x1600)]
    for m in maps:
        assert m.length <= 8
        for e in m.entries:
            entry = d[e.index]
            var = entry if isinstance(entry, objectdictionary.ODVariable) else entry[e.subindex]
            assert var.pdo_mappable, f"{m.name}: 0x{e.index:04X}sub{e.subindex} is not PDO-mappable"
            assert len(var) == e.bits
    tpdo1 = maps[0]
    assert tpdo1.length == 8 and tpdo1.entries[-1].index == pdo.CHECK_INDEX  # the check covers all before it
    assert [e.index for e in maps[2].entries] == [definitions.RESET_REQUEST, definitions.ZONE_SET,
                                                  definitions.FFC_REQUEST]


def test_eds_command_prints_the_file_and_resolves_a_node_id(capsys):
    assert cli_main(["eds"]) == 0
    plain = capsys.readouterr().out
    assert plain == eds.eds_path().read_text()
    assert cli_main(["eds", "--node-id", "5"]) == 0
    resolved = capsys.readouterr().out
    assert "$NODEID" not in resolved
    f = io.StringIO(resolved)
    f.name = "node5.eds"
    d = canopen.import_od(f)
    assert d.node_id == 5 and d[0x1800][1].default == 0x185 and d[0x1014].default == 0x85


def test_eds_command_refuses_a_node_id_out_of_range(capsys):
    assert cli_main(["eds", "--node-id", "200"]) == 2
    assert "1..127" in capsys.readouterr().err


def test_eds_command_writes_the_dcf_of_a_cells_node(capsys):
    profile = str(ROOT / "profiles" / "demo-two-cameras.yaml")
    serial = 0x7FFFFFFF
    assert cli_main(["eds", "--profile", profile, "--set", f"canopen.serial_number={serial}",
                     "--cell", "loading"]) == 0
    f = io.StringIO(capsys.readouterr().out)
    f.name = "loading.dcf"
    d = canopen.import_od(f)
    assert d.node_id == 33 and d[0x1800][1].default == 0x180 + 33
    assert d[0x1018][4].value == serial + 1  # cell 1: the device serial + 1
    assert (d[0x2050][1].value, d[0x2050][2].value) == (1, "loading")
    assert cli_main(["eds", "--profile", profile, "--cell", "nope"]) == 2
    assert "robot-cell, loading" in capsys.readouterr().err
    assert cli_main(["eds", "--cell", "cell", "--node-id", "3"]) == 2
    assert cli_main(["eds", "--profile", str(ROOT / "profiles" / "demo.yaml"), "--cell", "cell"]) == 0
    one = capsys.readouterr().out
    assert "NodeID=0x20\nNodeName=demo.cell" in one  # a one-camera profile: its one cell, canopen.node_id


def test_eds_is_shipped_as_package_data():
    out = subprocess.run([sys.executable, "-m", "gateway", "eds"], capture_output=True, text=True, cwd="/",
                         check=True).stdout
    assert out.startswith("[FileInfo]") and "NOT certified" in out


def test_docs_canopen_md_is_generated_from_the_eds():
    path = ROOT / "docs" / "canopen.md"
    text = path.read_text(encoding="utf-8")
    assert canopen_doc.render_doc(text) == text, (
        "docs/canopen.md drifted from the EDS: run python -m gateway.fieldbus.canopen_doc --write-doc docs/canopen.md")


def test_render_doc_names_a_missing_block():
    with pytest.raises(ValueError, match="GENERATED"):
        canopen_doc.render_doc("no blocks here")


def test_the_srdo_timing_quoted_in_the_prose_is_the_eds_value():
    d = od()
    text = (ROOT / "docs" / "canopen.md").read_text(encoding="utf-8")
    assert f"(0x1301 sub 2, {d[0x1301][2].default} ms)" in text
    assert f"(0x1301 sub 3, {d[0x1301][3].default} ms)" in text


def test_the_shipped_eds_is_the_one_written_from_the_definitions():
    assert eds.eds_path().read_text(encoding="ascii") == eds.render_eds(), (
        "gateway/data/thermal-gateway.eds drifted from gateway/fieldbus/od.py: "
        "run python -m gateway.fieldbus.eds --write-eds")


def test_the_eds_loads_in_the_canopen_master_without_a_warning(caplog):
    import logging
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with caplog.at_level(logging.DEBUG, logger="canopen"):
            network = canopen.Network()
            network.add_node(0x20, str(eds.eds_path()))
    assert [r for r in caplog.records if r.levelno >= logging.WARNING] == []


def d_access(index: int) -> str:
    return od()[index][0].access_type


def test_the_eds_says_what_the_node_does():
    import configparser
    parsed = configparser.RawConfigParser()
    parsed.optionxform = str  # type: ignore[assignment,method-assign]
    parsed.read_string(eds.eds_text())
    info = parsed["FileInfo"]
    assert info["ModificationTime"] and info["ModificationDate"] and info["ModifiedBy"]
    assert parsed["DeviceInfo"]["Granularity"] == "8"  # the TPDO mappings are dynamic, in bytes
    assert d_access(0x1A00) == "rw" and d_access(0x1600) == "ro"  # RPDO1 (the commands) stays fixed
    assert parsed["DeviceInfo"]["LSS_Supported"] == "1"
    d = od()
    for index in (0x1005, 0x1006, 0x1010, 0x1011, 0x1015, 0x1029, 0x2013, 0x200A, 0x2030):
        assert index in d, f"0x{index:04X} is served but not in the EDS"
    assert d[0x1016][0].default == 1 and max(d[0x1016].subindices) == 1  # exactly what is watched
    assert max(d[0x2030].subindices) == 32  # 16 fences, in and out
