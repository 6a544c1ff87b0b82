"""docs/web.md is checked against the server: every route and metric is documented, nothing else is."""

from __future__ import annotations

import re

from tests.web.test_web import ROOT, page_profile
from tests.web.view import web_server

DOC = ROOT / "docs" / "web.md"


def _server():
    return web_server(page_profile())


def test_every_route_of_the_server_is_in_the_endpoint_table():
    doc = DOC.read_text()
    routes = {r.resource.canonical for r in _server().app.router.routes()}
    missing = [path for path in sorted(routes) if f"| `{path}" not in doc]
    assert missing == []


def test_the_metrics_table_matches_what_metrics_serves():
    doc = DOC.read_text()
    text = _server().metrics.render().decode()
    served = set(re.findall(r"^# TYPE (\S+) ", text, flags=re.M))
    publisher_made = {n for n in served if re.match(r"thermal_gateway_(web|modbus|canopen|opcua|mqtt)_", n)}
    own = served - publisher_made
    documented = set(re.findall(r"`(thermal_gateway_[a-z_]+)", doc)) - {"thermal_gateway_"}
    assert sorted(own - documented) == []  # every metric is documented
    assert sorted(documented - own) == []  # and the document names no metric that does not exist


def test_the_limits_and_headers_stated_here_are_the_servers():
    from gateway.web import server as srv
    doc = " ".join(DOC.read_text().split())
    assert f"{srv.MAX_POLYGON_POINTS} points per polygon" in doc
    assert f"at most **{srv.MAX_PROPOSALS} validated proposals**" in doc
    assert f"{srv.MAX_BODY // 1024} KiB" in doc and f"{srv.MAX_FENCES} fences" in doc
    assert f"`{srv.CLIENT_HEADER}`" in doc and f"`${srv.TOKEN_ENV}`" in doc
    assert f"{srv.SLOW_CLIENT_SKIPS} messages in a row" in doc
    assert f"{srv.LIVE_SNDBUF // 1024} KiB kernel send buffer" in doc and f"{srv.MAX_SEND_BUFFER // 1024} KiB waiting" in doc
    from gateway.profile import WebConfig
    assert f"(default {WebConfig().live_max_clients};" in doc
