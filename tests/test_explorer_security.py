"""The explorer against a hostile client: a raw websocket client (explorer.testing.FakeClient speaks viser's
protocol) from a foreign Origin is refused; one from the right Origin that sends values the server never offered
(a Domain that is a file path, an Iterations value past the field's max, a replaced `props`) has them rejected
and nothing is opened; the launch token; the CLI's clean error for a bad port.

Everything talks to 127.0.0.1 only; "evil.example" is only ever a header value, never resolved.
"""

from __future__ import annotations

import builtins
import http.client
import math
import pathlib
import time

import pytest
from websockets.datastructures import Headers
from websockets.exceptions import InvalidStatus

from cigan.errors import CiganError
from explorer import security
from explorer.security import HandshakePolicy, check_ray, valid_instance

# a tab closing while its models finish loading draws into a closed connection (harmless; as in test_explorer)
pytestmark = pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")

EVIL = "http://evil.example"
MAZE = "....\n.##.\n....\n"  # a valid maze file: were it opened, it would load


def _wait_for(predicate, timeout: float = 10.0) -> bool:
    deadline = time.time() + timeout
    while not predicate():
        if time.time() > deadline:
            return False
        time.sleep(0.02)
    return True


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    """The 2D explorer on tunnels with two shipped baseline fits (nothing to train or fit)."""
    from explorer.app import Explorer

    app = Explorer("tunnels", port=0, left="kmeans", right="temporal-kmeans",
                   cache_dir=tmp_path_factory.mktemp("cache"))
    yield app
    app.stop()


def _tab(app, origin: str | None):
    """A raw client with this Origin, connected until its tab (panel and all) exists."""
    from explorer.testing import open_tab

    return open_tab(app, origin, timeout=10.0)


def _send_value(fc, handle, updates: dict) -> None:
    from viser import _messages

    fc.send(_messages.GuiUpdateMessage(handle._impl.uuid, updates))


# ---------------------------------------------------------------------- (a) a foreign Origin
def test_a_websocket_from_a_foreign_origin_is_refused(app):
    from explorer.testing import FakeClient

    n_clients = len(app.server.get_clients())
    for origin in (EVIL, f"{EVIL}:{app.port}", "null", f"http://localhost:{app.port + 1}"):
        with pytest.raises(InvalidStatus) as e:
            FakeClient(app.port, origin=origin)
        assert e.value.response.status_code == 403
    assert any("foreign Origin" in why for why in app.access.policy.refused)
    time.sleep(0.2)
    assert len(app.server.get_clients()) == n_clients  # nothing reached viser


def test_a_share_url_request_opens_no_tunnel(app, monkeypatch):
    from viser import _messages

    from explorer.testing import FakeClient

    asked = []
    monkeypatch.setattr(type(app.server), "request_share_url", lambda self, *a, **k: asked.append(1))
    fc = FakeClient(app.port)
    fc.send(_messages.ShareUrlRequest())
    time.sleep(0.3)
    fc.close()
    assert asked == []


def test_the_servers_own_origin_and_non_browsers_connect(app):
    for origin in (f"http://127.0.0.1:{app.port}", None):
        fc, view = _tab(app, origin)
        assert view.panel.domain.value == "tunnels"
        fc.close()


def test_origin_rules():
    local = HandshakePolicy("127.0.0.1", None)

    def refused(policy, origin, host, path="/"):
        headers = Headers()
        if origin is not None:
            headers["Origin"] = origin
        headers["Host"] = host
        return policy.refusal(path, headers, 8080)

    assert refused(local, None, "127.0.0.1:8080") is None  # not a browser
    assert refused(local, "http://127.0.0.1:8080", "127.0.0.1:8080") is None
    assert refused(local, "http://localhost:8080", "localhost:8080") is None
    assert refused(local, "http://[::1]:8080", "[::1]:8080") is None
    assert refused(local, "http://localhost:9000", "localhost:9000") is None  # an ssh tunnel to the server
    assert "foreign Origin" in refused(local, EVIL, "127.0.0.1:8080")
    assert "foreign Origin" in refused(local, "http://localhost:3000", "localhost:8080")  # another local page
    assert "not a local host name" in refused(local, f"{EVIL}:8080", "evil.example:8080")  # DNS rebinding
    assert "foreign Origin" in refused(local, "null", "127.0.0.1:8080")
    assert "foreign Origin" in refused(local, "file://", "127.0.0.1:8080")
    two = Headers([("Origin", "http://127.0.0.1:8080"), ("Origin", EVIL), ("Host", "127.0.0.1:8080")])
    assert local.refusal("/", two, 8080) == "several Origin headers"

    remote = HandshakePolicy("0.0.0.0", "s3cret")
    assert "token" in refused(remote, None, "10.0.0.2:8080")
    assert "token" in refused(remote, "http://10.0.0.2:8080", "10.0.0.2:8080", "/?token=wrong")
    assert refused(remote, "http://10.0.0.2:8080", "10.0.0.2:8080", "/?token=s3cret") is None
    assert "foreign Origin" in refused(remote, EVIL, "10.0.0.2:8080", "/?token=s3cret")
    cookie = Headers([("Origin", "http://myhost:8080"), ("Host", "myhost:8080"),
                      ("Cookie", f"{security.cookie_name(8080)}=s3cret")])
    assert remote.refusal("/", cookie, 8080) is None  # the cookie the page load set
    assert "token" in remote.refusal("/", cookie, 8081)  # another server's cookie


# ---------------------------------------------------------------------- (b) values that were never offered
@pytest.fixture
def file_spy(monkeypatch, tmp_path):
    """A maze file a hostile client names, and every attempt to open it or make a domain of it."""
    trap = tmp_path / "trap.txt"
    trap.write_text(MAZE)
    touched: list[str] = []

    def spy(fn, what):
        def run(*args, **kwargs):
            if any(str(a) == str(trap) or (isinstance(a, str) and str(trap) in a) for a in args):
                touched.append(what)
            return fn(*args, **kwargs)
        return run

    import cigan.domains
    import explorer.catalogue

    monkeypatch.setattr(explorer.catalogue, "make_domain", spy(explorer.catalogue.make_domain, "make_domain"))
    monkeypatch.setattr(cigan.domains, "load_maze", spy(cigan.domains.load_maze, "load_maze"))
    for name in ("open", "read_text", "read_bytes"):
        monkeypatch.setattr(pathlib.Path, name, spy(getattr(pathlib.Path, name), f"Path.{name}"))
    monkeypatch.setattr(builtins, "open", spy(builtins.open, "open"))
    return trap, touched


def test_a_domain_that_is_a_file_path_is_never_opened(app, file_spy):
    trap, touched = file_spy
    fc, view = _tab(app, f"http://127.0.0.1:{app.port}")
    p, guard = view.panel, view.gui_guard
    options = p.domain.options
    hostile = f"maze:{trap}"
    for updates in ({"value": hostile},
                    {"value": "maze:/dev/zero"},
                    {"options": [*options, hostile], "value": hostile},  # widen the options first
                    {"props": {"options": [hostile]}},
                    {"value": 3}):
        _send_value(fc, p.domain, updates)
    _send_value(fc, p.methods[0], {"value": f"cigan:{trap.parent}"})  # a checkpoint "name" that is a path
    assert _wait_for(lambda: len(guard.rejected) >= 6), guard.rejected
    assert "not one of the offered options" in guard.rejected[0]
    assert "only a value can be set" in guard.rejected[2]
    time.sleep(0.3)  # anything that got through would have run by now
    assert touched == []
    assert p.domain.value == "tunnels" and p.domain.options == options and view.state.domain_name == "tunnels"
    assert view.state.methods == ["kmeans", "temporal-kmeans"] and p.methods[0].value == "kmeans"
    reg = app.registry
    assert not any(str(trap) in str(k) or "/dev/zero" in str(k) for k in reg.opened())
    assert "Rejected" in p.status.content  # the tab is told
    with view.state.lock:  # and a re-layout (the tab's first draw may still be under way) does not erase it
        view._lay_out()
    assert view.state.message.startswith("**Rejected")
    # the registry itself opens only what it offered, whoever asks
    with pytest.raises(CiganError, match="not offered"):
        reg.domain(hostile)
    assert reg.request(hostile, "kmeans").exception() is not None
    assert reg.request("tunnels", f"cigan:{trap}").exception() is not None
    assert touched == [] and ("tunnels", f"cigan:{trap}") not in reg.opened()
    fc.close()


# ---------------------------------------------------------------------- (c) numbers past their range
def test_out_of_range_numbers_and_bad_clicks_are_rejected(app):
    from explorer.testing import click_message

    fc, view = _tab(app, f"http://127.0.0.1:{app.port}")
    p, guard = view.panel, view.gui_guard
    for value in (10**9, 0, -5, math.nan, math.inf, 2.5, "500", True):
        _send_value(fc, p.train_iterations, {"value": value})
    _send_value(fc, p.epsilon, {"value": 0.9})  # slider max 0.5
    _send_value(fc, p.best_of_k, {"value": 10_000})
    _send_value(fc, p.train_stop, {"value": True})  # a disabled button
    _send_value(fc, p.show_graph, {"value": "yes"})
    _send_value(fc, p.train_progress, {"value": 50.0})  # display only
    assert _wait_for(lambda: len(guard.rejected) >= 13), guard.rejected
    assert "outside [1, 100000]" in guard.rejected[0]
    assert p.train_iterations.value == 3000 and view.training.job is None
    assert p.epsilon.value == 0.05 and view.state.epsilon is None and p.best_of_k.value == 32
    # the tab was sent the server's value back
    def sent_back() -> list:
        return [m["updates"] for m in list(fc.received)
                if m.get("type") == "GuiUpdateMessage" and m.get("uuid") == p.train_iterations._impl.uuid]
    assert _wait_for(lambda: {"value": 3000} in sent_back()), sent_back()
    # an offered value still goes through
    _send_value(fc, p.train_iterations, {"value": 30})
    assert _wait_for(lambda: p.train_iterations.value == 30)
    # click rays that are not finite are dropped before any picking
    cx = view.layout.centres_x[0]
    bad = click_message((cx - 0.5, 0.5, 3.0), (cx - 0.5, 0.5, 0.0))
    bad.ray_origin = (math.nan, 0.0, 3.0)
    fc.send(bad)
    fc.send(click_message((cx - 0.5, 0.5, 3.0), (cx - 0.5, 0.5, 0.0)))  # a real start
    assert _wait_for(lambda: view.state.start is not None)
    assert abs(view.state.start[0] + 0.5) < 1e-6
    assert len(guard.rejected) == 13
    fc.close()


def test_click_checks():
    assert check_ray((0, 0, 3), (0, 0, -2))[1].tolist() == [0.0, 0.0, -1.0]
    for o, d in (((math.nan, 0, 3), (0, 0, -1)), ((0, 0, 3), (0, 0, 0)), ((0, 0, 3), (0, math.inf, -1)),
                 ((1e300, 0, 3), (0, 0, -1)), ((0, 0), (0, 0, -1)), (("a", 0, 3), (0, 0, -1)), (None, None)):
        assert check_ray(o, d) is None
    assert valid_instance(None) and valid_instance(0) and valid_instance(7)
    assert not any(valid_instance(v) for v in (-1, 1.5, "2", True))


# ---------------------------------------------------------------------- the launch token
def test_a_token_server_refuses_connections_without_it():
    from explorer.testing import FakeClient

    access = security.open_server("127.0.0.1", 0, "token test", token=True)
    try:
        port, token = access.server.get_port(), access.token
        assert token and access.url() == f"http://127.0.0.1:{port}/?token={token}"
        with pytest.raises(InvalidStatus):
            FakeClient(port, origin=f"http://127.0.0.1:{port}")
        with pytest.raises(InvalidStatus):
            FakeClient(port, query="token=wrong")
        FakeClient(port, origin=f"http://127.0.0.1:{port}", query=f"token={token}").close()

        def get(path: str):
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("GET", path)
            r = conn.getresponse()
            r.read()
            conn.close()
            return r

        assert get("/").status == 403  # the page, without the token
        ok = get(f"/?token={token}")
        assert ok.status == 200 and f"{security.cookie_name(port)}={token}" in ok.getheader("Set-Cookie")
        assert "SameSite=Strict" in ok.getheader("Set-Cookie")
    finally:
        access.server.stop()


def test_binding_beyond_localhost_needs_a_token_and_warns(monkeypatch, capsys):
    import viser
    import websockets.asyncio.server

    serve = websockets.asyncio.server.serve

    class NoServer:  # nothing is bound: what open_server decides is all this test looks at
        def __init__(self, host, port, label, verbose):
            self.host, self.port = host, port
            assert websockets.asyncio.server.serve is not serve  # the guarded one, while constructing

        def get_host(self):
            return self.host

        def get_port(self):
            return 8080

    monkeypatch.setattr(viser, "ViserServer", NoServer)
    access = security.open_server("0.0.0.0", 8080, "x")
    assert access.token and access.url().endswith(f"/?token={access.token}")
    assert "warning: --host 0.0.0.0 exposes the explorer" in capsys.readouterr().err
    assert websockets.asyncio.server.serve is serve  # restored
    assert security.open_server("127.0.0.1", 8080, "x").token is None
    assert security.open_server("localhost", 8080, "x").url() == "http://localhost:8080"
    assert security.open_server("192.168.1.5", 8080, "x").token  # a LAN address: token
    assert "warning" not in capsys.readouterr().err


# ---------------------------------------------------------------------- bad ports
@pytest.mark.parametrize("port", ["-1", "70000"])
def test_a_bad_port_is_a_clean_error(port, capsys):
    from cigan.cli import main

    assert main(["explore", "--port", port]) == 2
    err = capsys.readouterr().err
    assert err == f"error: --port must be from 0 to 65535 (0: any free port), got {port}\n"


def test_the_explorers_refuse_a_bad_port_before_starting():
    from explorer.app import Explorer
    from explorer.rope_view import RopeExplorer

    for port in (-1, 70000, 1.5):
        with pytest.raises(CiganError, match="--port must be"):
            Explorer("tunnels", port=port)
        with pytest.raises(CiganError, match="--port must be"):
            RopeExplorer("unused", port=port)
    with pytest.raises(CiganError, match="--host"):
        Explorer("tunnels", host="", port=0)
