"""docs/canopen.md's generated blocks: profile keys, PDO mappings, EMCY codes and the object dictionary.

Everything comes from the one source each: CanopenConfig, the EDS written from gateway/fieldbus/od.py, and
the fault table. `python -m gateway.fieldbus.canopen_doc --write-doc docs/canopen.md` rewrites the blocks;
tests/fieldbus/test_canopen_eds.py fails when the file drifts.
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Callable
from pathlib import Path

from canopen import objectdictionary

from gateway import __version__
from gateway.faults import FAULTS, error_register
from gateway.fieldbus import emcy, pdo
from gateway.fieldbus.eds import eds_path, load_object_dictionary, od_variable
from gateway.fieldbus.od import OBJECT_BY_INDEX, RPDO1_COMM, RPDO1_MAP, TPDO_COMM, TPDO_MAP, TYPE_NAMES

DOC_PATH = Path(__file__).resolve().parents[2] / "docs" / "canopen.md"


def _doc_od() -> str:
    od = load_object_dictionary(1)
    raw = load_object_dictionary(None)
    lines = ["| index | sub | name | type | access | default | PDO | meaning |",
             "|---|---|---|---|---|---|---|---|"]

    def row(var: objectdictionary.ODVariable, raw_var: objectdictionary.ODVariable, sub: str) -> None:
        default = getattr(raw_var, "default_raw", None) or ""
        lines.append(f"| 0x{var.index:04X} | {sub} | {var.name} | {TYPE_NAMES.get(var.data_type or 0, hex(var.data_type or 0))}"
                     f" | {var.access_type} | {default} | {'yes' if var.pdo_mappable else ''} | {var.description} |")

    for obj in od.values():
        if isinstance(obj, objectdictionary.ODVariable):
            row(obj, od_variable(raw, obj.index, 0), "")
        else:
            lines.append(f"| 0x{obj.index:04X} | | **{obj.name}** | {type(obj).__name__[2:].upper()} | | | | "
                         f"{OBJECT_BY_INDEX[obj.index].doc} |")
            for sub, var in obj.subindices.items():
                row(var, od_variable(raw, obj.index, sub), str(sub))
    return "\n".join(lines)


def _doc_pdo() -> str:
    od = load_object_dictionary(1)
    maps = [pdo.read_map(od, f"TPDO{n + 1}", TPDO_COMM[n], TPDO_MAP[n]) for n in range(2)]
    maps.append(pdo.read_map(od, "RPDO1", RPDO1_COMM, RPDO1_MAP))
    lines = []
    for m in maps:
        lines += [f"**{m.name}**, COB-ID 0x{m.cob_id - 1:03X} + node ID, {m.length} bytes, little-endian:", "",
                  "| bytes | object | name | bits |", "|---|---|---|---|"]
        offset = 0
        for e in m.entries:
            size = e.bits // 8
            var = od[e.index]
            var = var if isinstance(var, objectdictionary.ODVariable) else var[e.subindex]
            span = f"{offset}" if size == 1 else f"{offset}-{offset + size - 1}"
            lines.append(f"| {span} | 0x{e.index:04X}sub{e.subindex} | {var.name} | {e.bits} |")
            offset += size
        lines.append("")
    return "\n".join(lines).rstrip()


def _doc_emcy() -> str:
    lines = ["| fault bit | fault | EMCY code | error register (0x1001) |", "|---|---|---|---|"]
    for info in FAULTS:
        lines.append(f"| {int(info.fault).bit_length() - 1} | {info.fault.name} ({info.title}) | "
                     f"0x{info.emcy_code:04X} | 0x{error_register(info.fault):02X} |")
    lines.append(f"| - | all faults cleared (error reset) | 0x{emcy.ERROR_RESET:04X} | 0x00 |")
    lines.append(f"| - | RPDO1 shorter than its mapping (not a fault, no STOP; once per OPERATIONAL session) | "
                 f"0x{emcy.PDO_LENGTH_ERROR:04X} | current |")
    return "\n".join(lines)


# what each canopen.* profile key does (defaults come from the schema)
PROFILE_KEY_MEANINGS = {
    "enabled": "run the node",
    "interface": "python-can interface: `socketcan` on a plant PC, `virtual` in one process, `remote` "
                 "(python-can-remote) across processes",
    "channel": "`can0` for socketcan, `ws://127.0.0.1:54701/` for remote",
    "bitrate": "passed to python-can (socketcan takes the bitrate from `ip link`, see wiring)",
    "node_id": "1..127 (1..64 with `srdo`); a node-ID stored by LSS takes precedence",
    "heartbeat_ms": "producer heartbeat 0x1017 after boot-up; 0 disables",
    "consumer_node_id": "the controller whose heartbeat 0x1016 watches; none disables",
    "consumer_heartbeat_ms": "its heartbeat timeout; 0 disables",
    "tpdo_event_ms": "TPDO event timer (0x1800/0x1801 sub 5): a TPDO at least this often; 0 = on change only",
    "tpdo_inhibit_ms": "TPDO inhibit time (sub 3, in 100 us): no two TPDOs (or SRDOs) closer than this",
    "rpdo_timeout_ms": "RPDO1 deadline (0x1400 sub 5): no RPDO1 this long in OPERATIONAL = fault RPDO_TIMEOUT; "
                       "0 disables",
    "emcy_inhibit_ms": "EMCY inhibit time (0x1015, in 100 us): no two EMCY closer than this; none is lost",
    "serial_number": "0x1018 sub 4 and the LSS address; none = CRC-32 of the hashed /etc/machine-id",
    "store_parameters": "0x1010/0x1011 and LSS store keep values in `<data_dir>/canopen-stored.json`; false = "
                        "store is refused",
    "srdo": "also send the SRDO-like safety telegram (NOT certified), see below",
}


def _doc_profile() -> str:
    from gateway.profile import CanopenConfig
    lines = ["| key | default | meaning |", "|---|---|---|"]
    for name, info in CanopenConfig.model_fields.items():
        default = "none" if info.default is None else json.dumps(info.default)
        lines.append(f"| `canopen.{name}` | `{default}` | {PROFILE_KEY_MEANINGS[name]} |")
    return "\n".join(lines)


DOC_SECTIONS: dict[str, Callable[[], str]] = {"profile": _doc_profile, "od": _doc_od, "pdo": _doc_pdo,
                                              "emcy": _doc_emcy}


def render_doc(text: str) -> str:
    """`text` with every `<!-- BEGIN GENERATED name -->...<!-- END GENERATED name -->` block regenerated."""
    for name, make in DOC_SECTIONS.items():
        pattern = re.compile(rf"(<!-- BEGIN GENERATED {name} -->\n).*?(<!-- END GENERATED {name} -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"docs/canopen.md: the block 'GENERATED {name}' is missing")
        body = make()

        def block(m: re.Match[str], body: str = body) -> str:
            return m.group(1) + body + "\n" + m.group(2)
        text = pattern.sub(block, text)
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gateway.fieldbus.canopen_doc",
                                     description="Regenerate docs/canopen.md from the EDS.")
    parser.add_argument("--write-doc", type=Path, default=DOC_PATH, metavar="PATH")
    args = parser.parse_args(argv)
    text = args.write_doc.read_text(encoding="utf-8")
    args.write_doc.write_text(render_doc(text), encoding="utf-8")
    print(f"wrote {args.write_doc} (EDS {eds_path().name}, software {__version__})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
