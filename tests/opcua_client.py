"""An asyncua client run as a separate process by tests/fieldbus/test_opcua.py: it browses, reads, subscribes, calls
methods and sends bad requests against a running gateway, and prints one JSON object with what it saw.

    python tests/opcua_client.py URL SCENARIO [USER PASSWORD] [CERT KEY]
"""

from __future__ import annotations

import asyncio
import json
import sys
import time

from asyncua import Client, ua
from asyncua.crypto.security_policies import SecurityPolicyAes256Sha256RsaPss, SecurityPolicyBasic256Sha256

NS = "urn:thermal-gateway:plant"


def code_name(err: BaseException) -> str:
    code = getattr(err, "code", None)
    if code is not None:
        return ua.StatusCode(code).name
    return type(err).__name__


async def browse_all(node, depth=0, out=None):
    out = out if out is not None else []
    for child in await node.get_children():
        out.append(child.nodeid.to_string())
        if depth < 8 and (await child.read_node_class()) == ua.NodeClass.Object:
            await browse_all(child, depth + 1, out)
    return out


class Handler:
    def __init__(self) -> None:
        self.changes: list[tuple[str, object, float]] = []
        self.events: list[dict] = []

    def datachange_notification(self, node, val, data) -> None:
        self.changes.append((node.nodeid.to_string(), val, time.monotonic()))

    def event_notification(self, event) -> None:
        fields = event.get_event_props_as_fields_dict()
        self.events.append({k: (v.Value.Text if isinstance(v.Value, ua.LocalizedText) else v.Value)
                            for k, v in fields.items() if k in ("Severity", "Kind", "Message", "Cell")})


async def call(cell, idx, name, *args):
    try:
        status, reason = await cell.call_method(f"{idx}:{name}", *args)
        status = status if isinstance(status, ua.StatusCode) else ua.StatusCode(status)
        return {"call": "Good", "status": status.name, "reason": reason}
    except ua.UaStatusCodeError as err:
        return {"call": code_name(err)}


async def scenario_main(url: str, user: str | None, password: str | None) -> dict:
    result: dict = {}
    client = Client(url, timeout=10)
    if user:
        client.set_user(user)
        client.set_password(password or "")
    async with client:
        idx = await client.get_namespace_index(NS)
        root = await client.nodes.objects.get_child(f"{idx}:ThermalGateway")
        result["browse"] = await browse_all(root)
        ident = await root.get_child(f"{idx}:Identification")
        result["identification"] = {n: await (await ident.get_child(f"{idx}:{n}")).read_value()
                                    for n in ("Manufacturer", "Model", "SerialNumber", "SoftwareRevision")}
        cell = await root.get_child([f"{idx}:Cells", f"{idx}:cell1"])
        counter = await cell.get_child(f"{idx}:Counter")
        state = await cell.get_child(f"{idx}:StateName")
        result["state"] = await state.read_value()
        result["faults_node"] = await (await cell.get_child([f"{idx}:Faults", f"{idx}:NO_FRAME"])).read_value()
        result["zone0"] = await (await cell.get_child([f"{idx}:Zones", f"{idx}:Zone00", f"{idx}:Name"])).read_value()
        cam = await root.get_child([f"{idx}:Cameras", f"{idx}:camera1", f"{idx}:Health"])
        result["camera_health"] = await cam.read_value()
        handler = Handler()
        sub = await client.create_subscription(50, handler)
        await sub.subscribe_data_change([counter, state])
        etype = await client.nodes.root.get_child(["0:Types", "0:EventTypes", "0:BaseEventType",
                                                   f"{idx}:ThermalGatewayEventType"])
        await sub.subscribe_events(root, etype)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3 and len({c[1] for c in handler.changes if c[0].endswith("Counter")}) < 6:
            await asyncio.sleep(0.05)
        counters = [c for c in handler.changes if c[0].endswith("Counter")]
        result["counter_changes"] = len(counters)
        gaps = [b[2] - a[2] for a, b in zip(counters, counters[1:], strict=False)]
        result["max_gap_s"] = max(gaps) if gaps else None
        # methods: allowed and refused (anonymous: all refused by the server)
        result["calls"] = {
            "RequestFfc": await call(cell, idx, "RequestFfc"),
            "SelectZoneSet0": await call(cell, idx, "SelectZoneSet", ua.Variant(0, ua.VariantType.UInt16)),
            "SelectZoneSet99": await call(cell, idx, "SelectZoneSet", ua.Variant(99, ua.VariantType.UInt16)),
            "SelectZoneSetString": await call(cell, idx, "SelectZoneSet", ua.Variant("x", ua.VariantType.String)),
            "SelectZoneSetNone": await call(cell, idx, "SelectZoneSet"),
            "Reset": await call(cell, idx, "Reset"),
            "StartTeachInNoConfirm": await call(cell, idx, "StartTeachIn", ua.Variant(False, ua.VariantType.Boolean)),
            "StartTeachIn": await call(cell, idx, "StartTeachIn", ua.Variant(True, ua.VariantType.Boolean)),
            "CancelTeachIn": await call(cell, idx, "CancelTeachIn"),
        }
        # bad requests: unknown node, write to a read-only value, too many subscriptions
        try:
            await client.get_node(ua.NodeId("ThermalGateway.NoSuchNode", idx)).read_value()
            result["unknown_node"] = "Good"
        except ua.UaStatusCodeError as err:
            result["unknown_node"] = code_name(err)
        try:
            await counter.write_value(ua.DataValue(ua.Variant(7, ua.VariantType.UInt16)))
            result["write"] = "Good"
        except ua.UaStatusCodeError as err:
            result["write"] = code_name(err)
        subs, result["too_many"] = [], None
        for _ in range(40):
            try:
                subs.append(await client.create_subscription(500, Handler()))
            except ua.UaStatusCodeError as err:
                result["too_many"] = code_name(err)
                break
        result["subscriptions_made"] = len(subs) + 1
        for s in subs:
            await s.delete()
        await asyncio.sleep(0.6)
        result["events"] = handler.events
        result["still_up"] = await state.read_value() in ("STOP", "SLOW", "RUN")
    return result


async def scenario_secure(url: str, user: str | None, password: str | None, cert: str, key: str) -> dict:
    result: dict = {}
    for name, policy in (("Basic256Sha256", SecurityPolicyBasic256Sha256),
                         ("Aes256Sha256RsaPss", SecurityPolicyAes256Sha256RsaPss)):
        client = Client(url, timeout=10)
        client.application_uri = "urn:thermal-gateway:test-client"
        if user:
            client.set_user(user)
            client.set_password(password or "")
        try:
            await client.set_security(policy, cert, key, mode=ua.MessageSecurityMode.SignAndEncrypt)
            async with client:
                idx = await client.get_namespace_index(NS)
                node = await client.nodes.objects.get_child([f"{idx}:ThermalGateway", f"{idx}:Cells", f"{idx}:cell1",
                                                             f"{idx}:StateName"])
                cell = await node.get_parent()
                result[name] = {"state": await node.read_value(),
                                "ffc": await call(cell, idx, "RequestFfc")}
        except Exception as err:  # noqa: BLE001 - reported to the test
            result[name] = {"error": code_name(err), "text": str(err)[:200]}
    return result


async def scenario_login(url: str, user: str | None, password: str | None) -> dict:
    client = Client(url, timeout=10)
    if user:
        client.set_user(user)
        client.set_password(password or "")
    try:
        async with client:
            return {"login": "Good"}
    except Exception as err:  # noqa: BLE001
        return {"login": code_name(err), "text": str(err)[:200]}


async def scenario_reset(url: str, user: str | None, password: str | None) -> dict:
    """Manual restart on an empty cell: wait for 'waiting for reset' (flag bit 0), call Reset, see the release."""
    client = Client(url, timeout=10)
    client.set_user(user or "")
    client.set_password(password or "")
    async with client:
        idx = await client.get_namespace_index(NS)
        cell = await client.nodes.objects.get_child([f"{idx}:ThermalGateway", f"{idx}:Cells", f"{idx}:cell1"])
        flags = await cell.get_child(f"{idx}:Flags")
        state = await cell.get_child(f"{idx}:StateName")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not int(await flags.read_value()) & 1:
            await asyncio.sleep(0.1)
        before = await state.read_value()
        reset = await call(cell, idx, "Reset")
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and await state.read_value() == "STOP":
            await asyncio.sleep(0.1)
        after = await state.read_value()
        again = await call(cell, idx, "Reset")  # released, no longer waiting: refused with the reason
        return {"before": before, "reset": reset, "after": after, "again": again}


async def scenario_cells(url: str, user: str | None, password: str | None) -> dict:
    """A two-cell, two-camera gateway: every cell and camera object, their values, and methods per cell and
    per camera."""
    client = Client(url, timeout=10)
    client.set_user(user or "")
    client.set_password(password or "")
    result: dict = {"cells": {}, "cameras": {}, "calls": {}}
    async with client:
        idx = await client.get_namespace_index(NS)
        root = await client.nodes.objects.get_child(f"{idx}:ThermalGateway")
        cells = await root.get_child(f"{idx}:Cells")
        cameras = await root.get_child(f"{idx}:Cameras")
        deadline = time.monotonic() + 10  # the camera values come with the first health sample
        while time.monotonic() < deadline:
            last = (await cameras.get_children())[-1]
            if await (await last.get_child(f"{idx}:Health")).read_value():
                break
            await asyncio.sleep(0.1)
        for node in await cells.get_children():
            name = (await node.read_browse_name()).Name
            result["cells"][name] = {v: await (await node.get_child(f"{idx}:{v}")).read_value()
                                     for v in ("StateName", "Counter", "FaultNames")}
            result["cells"][name]["zone0"] = await (await node.get_child(
                [f"{idx}:Zones", f"{idx}:Zone00", f"{idx}:Name"])).read_value()
        for node in await cameras.get_children():
            name = (await node.read_browse_name()).Name
            result["cameras"][name] = {v: await (await node.get_child(f"{idx}:{v}")).read_value()
                                       for v in ("Health", "FrameRate", "Frames", "Serial", "Faults", "Cells")}
        for node in await cells.get_children():  # every cell's methods, then every camera's
            name = (await node.read_browse_name()).Name
            result["calls"][f"{name}.Reset"] = await call(node, idx, "Reset")
            result["calls"][f"{name}.SelectZoneSet1"] = await call(node, idx, "SelectZoneSet",
                                                                   ua.Variant(1, ua.VariantType.UInt16))
            result["calls"][f"{name}.RequestFfc"] = await call(node, idx, "RequestFfc")
        for node in await cameras.get_children():
            name = (await node.read_browse_name()).Name
            result["calls"][f"{name}.StartTeachIn"] = await call(node, idx, "StartTeachIn",
                                                                 ua.Variant(True, ua.VariantType.Boolean))
            result["calls"][f"{name}.RequestFfc"] = await call(node, idx, "RequestFfc")
    return result


async def scenario_endpoints(url: str) -> dict:
    client = Client(url, timeout=10)
    eps = await client.connect_and_get_server_endpoints()
    return {"endpoints": sorted({(e.SecurityPolicyUri.rsplit("#", 1)[-1], e.SecurityMode.name) for e in eps})}


def main() -> None:
    url, scenario = sys.argv[1], sys.argv[2]
    user = sys.argv[3] if len(sys.argv) > 3 and sys.argv[3] != "-" else None
    password = sys.argv[4] if len(sys.argv) > 4 else None
    if scenario == "main":
        out = asyncio.run(scenario_main(url, user, password))
    elif scenario == "secure":
        out = asyncio.run(scenario_secure(url, user, password, sys.argv[5], sys.argv[6]))
    elif scenario == "reset":
        out = asyncio.run(scenario_reset(url, user, password))
    elif scenario == "cells":
        out = asyncio.run(scenario_cells(url, user, password))
    elif scenario == "login":
        out = asyncio.run(scenario_login(url, user, password))
    else:
        out = asyncio.run(scenario_endpoints(url))
    print(json.dumps(out, default=str))


if __name__ == "__main__":
    main()
