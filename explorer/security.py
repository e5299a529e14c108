"""Who may talk to the explorer's server, and which values it takes from them.

viser 1.1.1 trusts its clients: it accepts a websocket from any web page (no Origin check), and applies a GUI
update message to any property of any input handle without checking it against what the server offered (a
dropdown's value need not be among its options, a number field may go past its min/max, even the handle's
`props` can be replaced). Any page open in the user's browser could therefore drive the explorer on
`ws://127.0.0.1:8080`. This module is the one place that closes those holes:

* `open_server` starts the viser server with a check on every websocket handshake (`HandshakePolicy`):
  a browser's `Origin` must be the server's own page (same origin as the `Host` it connected to, and a local
  host name — 127.0.0.1, localhost, ::1 or the bound host — so DNS rebinding does not get through either); when
  the server is bound beyond localhost, a per-launch token must be in the URL (`?token=…`, printed at launch, as
  Jupyter does). viser's client opens its websocket on "/" without the page's query, so the page load that has
  the token sets it as an HttpOnly, SameSite=Strict cookie, which the websocket handshake then carries; a page
  load without either is refused too. A refused request gets HTTP 403 and never reaches viser.
  How it hooks in: viser builds its `websockets` server inside `ViserServer.__init__` (in its own thread, which
  `__init__` waits for) and offers no hook for the handshake. While `open_server` constructs the server it
  replaces `websockets.asyncio.server.serve` by a subclass that wraps viser's `process_request` with the policy,
  and restores it as soon as the server is bound. Nothing else in the process is affected.
* `guard_gui(client)` puts a validator in front of viser's GUI update handler for one tab: an update may only
  set `value`, of an input the explorer shows and has not disabled, to something the server offered (dropdown
  options, slider and number ranges, booleans for checkboxes). Anything else is dropped before viser stores it,
  logged, reported to the tab (`GuiGuard.on_reject`) and the tab is sent the server's value back.
* viser's share button (a public tunnel to the server) is hidden and its request refused.
* `check_ray` / `valid_instance`: the click messages' numbers (finite, bounded; a batched mesh's instance index a
  non-negative integer).

The library (cigan/) never imports this; only the explorer does.
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import math
import numbers
import secrets
import socket
import sys
import threading
from dataclasses import dataclass, field
from http import HTTPStatus
from http.cookies import CookieError, SimpleCookie
from typing import Any, Callable
from urllib.parse import parse_qs, urlsplit

import numpy as np
import viser
import websockets.asyncio.server
from viser import _messages

from cigan.errors import CiganError

log = logging.getLogger("explorer.security")

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
"""Binding to one of these keeps the explorer on this machine: no token is needed."""
WILDCARD_HOSTS = ("0.0.0.0", "::", "")
MAX_COORDINATE = 1e6
"""Largest |coordinate| a click ray may have (the scenes span a few units)."""


# ---------------------------------------------------------------------- binding
def check_port(port: object) -> int:
    """A TCP port the server can bind: an integer in 0 … 65535 (0: any free port)."""
    if isinstance(port, bool) or not isinstance(port, numbers.Integral) or not 0 <= int(port) <= 65535:
        raise CiganError(f"--port must be from 0 to 65535 (0: any free port), got {port!r}")
    return int(port)


def check_host(host: str, port: int) -> str:
    """A host the server can bind (an address of this machine or a name that resolves); else a clean error
    instead of viser's endless retry loop."""
    if not isinstance(host, str) or not host.strip():
        raise CiganError(f"--host must be an interface address or name, got {host!r}")
    try:
        socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (OSError, UnicodeError) as e:
        raise CiganError(f"--host {host!r} cannot be bound: {e}") from None
    return host


def is_local(host: str) -> bool:
    """True when binding `host` keeps the server reachable from this machine only."""
    if host in LOCAL_HOSTS:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _normal_host(name: str) -> str:
    name = name.strip().lower()
    return name[1:-1] if name.startswith("[") and name.endswith("]") else name


def _split_host_port(value: str) -> tuple[str, int | None] | None:
    """'host:port' / '[v6]:port' / 'host' → (host, port); None when malformed."""
    try:
        parts = urlsplit("//" + value)
        return _normal_host(parts.hostname or ""), parts.port
    except ValueError:
        return None


@dataclass
class HandshakePolicy:
    """The check on every websocket handshake (and, with a token, every page load) of one server."""

    host: str
    """The bound host."""
    token: str | None
    """The per-launch token; None for a server bound to localhost (no token needed)."""
    refused: list[str] = field(default_factory=list)
    """Why each refused request was refused (newest last; bounded)."""
    _logged: set = field(default_factory=set, repr=False)

    def allowed_hostnames(self) -> set[str]:
        names = {_normal_host(h) for h in LOCAL_HOSTS}
        if self.host not in WILDCARD_HOSTS:
            names.add(_normal_host(self.host))
        return names

    def _query_token(self, path: str) -> bool:
        given = parse_qs(urlsplit(path).query).get("token", [])
        return len(given) == 1 and hmac.compare_digest(given[0].encode(), self.token.encode())

    def _cookie_token(self, headers, port: int | None) -> bool:
        jar = SimpleCookie()
        try:
            jar.load("; ".join(headers.get_all("Cookie")))
        except CookieError:
            return False
        c = jar.get(cookie_name(port))
        return c is not None and hmac.compare_digest(c.value.encode(), self.token.encode())

    def has_token(self, path: str, headers, port: int | None = None) -> bool:
        """The launch token is in the URL (`?token=`) or in the cookie the page load with it set."""
        return self.token is None or self._query_token(path) or self._cookie_token(headers, port)

    def refusal(self, path: str, headers, port: int | None = None) -> str | None:
        """Why this websocket handshake is refused, or None to let it through. `port`: the server's own."""
        if not self.has_token(path, headers, port):
            return "missing or wrong token (open the URL printed at launch, with its ?token=)"
        origins = headers.get_all("Origin")
        if not origins:
            return None  # not a browser (browsers always send Origin on a websocket): nothing to protect against
        if len(origins) > 1:
            return "several Origin headers"
        origin, hosts = origins[0], headers.get_all("Host")
        if len(hosts) != 1:
            return "no single Host header"
        try:
            o = urlsplit(origin)
            o_host, o_port = _normal_host(o.hostname or ""), o.port
        except ValueError:
            return f"malformed Origin {origin[:200]!r}"
        target = _split_host_port(hosts[0])
        if o.scheme not in ("http", "https") or not o_host or target is None:
            return f"foreign Origin {origin[:200]!r}"
        default = 443 if o.scheme == "https" else 80
        if (o_host, o_port or default) != (target[0], target[1] or default):
            return f"foreign Origin {origin[:200]!r} (the page is not this server's)"
        if self.token is None and o_host not in self.allowed_hostnames():
            return f"foreign Origin {origin[:200]!r} (not a local host name)"  # e.g. DNS rebinding
        return None

    def wrap(self, process_request):
        """viser's `process_request` (it serves the client page) with this policy in front of it."""

        def guarded(connection, request):
            port = _local_port(connection)
            if request.headers.get("Upgrade", "").lower() == "websocket":
                why = self.refusal(request.path, request.headers, port)
                if why is not None:
                    self._note(why)
                    return connection.respond(HTTPStatus.FORBIDDEN, f"cigan explorer: connection refused: {why}\n")
                return None if process_request is None else process_request(connection, request)
            # the page itself: with a token, only for a URL (or a cookie) that has it
            if not self.has_token(request.path, request.headers, port):
                self._note("a page load without the token")
                return connection.respond(HTTPStatus.FORBIDDEN, "cigan explorer: open the URL printed at launch "
                                          "(it ends in ?token=...)\n")
            response = None if process_request is None else process_request(connection, request)
            if self.token is not None and response is not None and self._query_token(request.path):
                # viser's client opens its websocket on "/" without the page's query: the token rides in a
                # cookie that only this server's own pages send (SameSite=Strict, HttpOnly)
                response.headers["Set-Cookie"] = (f"{cookie_name(port)}={self.token}; Path=/; HttpOnly; "
                                                  "SameSite=Strict")
            return response
        return guarded

    def _note(self, why: str) -> None:
        self.refused.append(why)
        del self.refused[:-100]
        if why not in self._logged:  # a browser retries every few seconds: log each reason once
            self._logged.add(why)
            log.warning("explorer: refused a connection: %s", why)


def cookie_name(port: int | None) -> str:
    """Cookies are per host, not per port: one name per server port."""
    return f"cigan-explorer-token-{port or 0}"


def _local_port(connection) -> int | None:
    try:
        return int(connection.local_address[1])
    except (AttributeError, TypeError, IndexError, ValueError):
        return None


_serve_lock = threading.Lock()
_pending: HandshakePolicy | None = None


class _GuardedServe(websockets.asyncio.server.serve):
    """`websockets.asyncio.server.serve` with the pending policy wrapped around `process_request`; installed
    only while `open_server` constructs a viser server."""

    def __init__(self, handler, *args, process_request=None, **kwargs) -> None:
        if _pending is not None:
            process_request = _pending.wrap(process_request)
        super().__init__(handler, *args, process_request=process_request, **kwargs)


@dataclass
class ServerAccess:
    server: viser.ViserServer
    policy: HandshakePolicy

    @property
    def token(self) -> str | None:
        return self.policy.token

    def url(self) -> str:
        """The URL to open: the server's page, with the token when one is needed."""
        host = self.server.get_host()
        shown = "localhost" if host in WILDCARD_HOSTS else (f"[{host}]" if ":" in host else host)
        url = f"http://{shown}:{self.server.get_port()}"
        return url if self.token is None else f"{url}/?token={self.token}"


def open_server(host: str, port: int, label: str, *, token: bool | None = None) -> ServerAccess:
    """Start a viser server on host:port whose websocket refuses foreign pages (and, beyond localhost, any
    connection without the launch token). Invalid ports and hosts are a CiganError, before viser starts.

    `token`: require a launch token (True), or not (False); None: only when bound beyond localhost."""
    global _pending
    port = check_port(port)
    host = check_host(host, port)
    if token is None:
        token = not is_local(host)
    policy = HandshakePolicy(host, secrets.token_urlsafe(24) if token else None)
    if host in WILDCARD_HOSTS:
        print(f"warning: --host {host or '0.0.0.0'} exposes the explorer to every network this machine is on; "
              "only a URL with the token printed below can connect", file=sys.stderr, flush=True)
    with _serve_lock:
        original = websockets.asyncio.server.serve
        _pending = policy
        websockets.asyncio.server.serve = _GuardedServe
        try:  # viser binds in its own thread, which ViserServer.__init__ waits for
            server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
        finally:
            websockets.asyncio.server.serve = original
            _pending = None
    _no_share_url(server)
    return ServerAccess(server, policy)


def _no_share_url(server: viser.ViserServer) -> None:
    """viser's share button asks the server to open a public tunnel (share.viser.studio) to itself, which would
    put the explorer on the internet past the Origin check and the token: the explorer does not offer it."""
    ws = getattr(server, "_websock_server", None)
    if ws is None:  # not a real viser server (tests)
        return
    ws.unregister_handler(_messages.ShareUrlRequest)

    def refuse(client_id, _message) -> None:
        log.warning("explorer: client %s: refused a share-URL request (the explorer does not offer sharing)",
                    client_id)
    ws.register_handler(_messages.ShareUrlRequest, refuse)
    server.gui.configure_theme(show_share_button=False)


# ---------------------------------------------------------------------- GUI values
def _short(v: Any) -> str:
    """A client's value for a log line or the panel: repr, at most 60 characters, no markdown code quotes."""
    r = repr(v).replace("`", "'")
    return r if len(r) <= 60 else r[:57] + "…"


def _real(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def value_refusal(handle, value: Any) -> str | None:
    """Why a client may not set this input to `value` (None: it is one the server offered)."""
    if getattr(handle, "disabled", False):
        return "the control is disabled"
    if isinstance(handle, viser.GuiButtonHandle):
        return None if value is True else f"a button press must be true, got {_short(value)}"
    if isinstance(handle, viser.GuiCheckboxHandle):
        return None if isinstance(value, bool) else f"a checkbox takes true or false, got {_short(value)}"
    if isinstance(handle, viser.GuiDropdownHandle):
        if isinstance(value, str) and value in handle.options:
            return None
        return f"{_short(value)} is not one of the offered options"
    if isinstance(handle, (viser.GuiSliderHandle, viser.GuiNumberHandle)):
        if not _real(value):
            return f"{_short(value)} is not a finite number"
        lo = -math.inf if handle.min is None else handle.min
        hi = math.inf if handle.max is None else handle.max
        if not lo <= value <= hi:
            return f"{_short(value)} is outside [{lo:g}, {hi:g}]"
        if isinstance(handle.value, int) and value != int(value):
            return f"{_short(value)} is not a whole number"
        return None
    if isinstance(handle, viser.GuiTextHandle):
        return None if isinstance(value, str) and len(value) <= 10_000 else "not a (short) text"
    return "this element takes no input"


REJECTED = "Rejected a value for"
"""How the sentence of a refused GUI value begins (the tab's status keeps it through a re-layout: View._lay_out)."""


@dataclass
class GuiGuard:
    """The validator of one tab's GUI updates (see `guard_gui`)."""

    client: viser.ClientHandle
    on_reject: Callable[[str], None] | None = None
    """Called (on viser's event loop: keep it short, take no lock that a plan may hold) with a sentence."""
    rejected: list[str] = field(default_factory=list)
    """Every rejection of this tab, newest last (bounded)."""

    def refusal(self, handle, updates: Any) -> str | None:
        if not isinstance(updates, dict) or set(updates) != {"value"}:
            keys = sorted(map(str, updates)) if isinstance(updates, dict) else updates
            return f"only a value can be set, got {_short(keys)}"
        return value_refusal(handle, updates["value"])

    def reject(self, handle, why: str) -> None:
        label = getattr(handle, "label", None) or type(handle).__name__
        text = f"{REJECTED} “{label}”: {why}."
        self.rejected.append(text)
        del self.rejected[:-100]
        log.warning("explorer: client %s: %s", self.client.client_id, text)
        if not handle._impl.is_button:  # the tab may show the refused value: send it the server's own
            handle._impl.gui_api._websock_interface.queue_message(
                _messages.GuiUpdateMessage(handle._impl.uuid, {"value": handle._impl.value}))
        if self.on_reject is not None:
            try:
                self.on_reject(text)
            except Exception as e:  # noqa: BLE001 -- reporting must never break the handler
                log.warning("explorer: reporting a rejection failed: %s: %s", type(e).__name__, e)


def guard_gui(client: viser.ClientHandle, on_reject: Callable[[str], None] | None = None) -> GuiGuard:
    """Validate every GUI update this tab sends before viser applies it (call before adding its controls)."""
    gui = client.gui
    iface = gui._websock_interface  # the tab's connection; viser registered gui._handle_gui_updates on it
    original = gui._handle_gui_updates
    guard = GuiGuard(client, on_reject)

    async def validated(client_id, message: _messages.GuiUpdateMessage) -> None:
        handle = gui._gui_input_handle_from_uuid.get(message.uuid, None)
        if handle is None or handle._impl.removed:
            return
        why = guard.refusal(handle, message.updates)
        if why is not None:
            guard.reject(handle, why)
            return
        await original(client_id, message)

    iface.unregister_handler(_messages.GuiUpdateMessage, original)
    iface.register_handler(_messages.GuiUpdateMessage, validated)
    return guard


# ---------------------------------------------------------------------- clicks
def check_ray(origin: Any, direction: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """(origin, unit direction) of a click ray sent by a client, or None when they are not finite bounded
    3-vectors (a zero direction included)."""
    try:
        o = np.asarray(origin, dtype=np.float64)
        d = np.asarray(direction, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if o.shape != (3,) or d.shape != (3,) or not (np.isfinite(o).all() and np.isfinite(d).all()):
        return None
    n = float(np.linalg.norm(d))
    if np.abs(o).max() > MAX_COORDINATE or not 1e-9 < n < MAX_COORDINATE:
        return None
    return o, d / n


def valid_instance(index: Any) -> bool:
    """Whether a node click's instance index is one viser can send: None (a single mesh) or an int >= 0."""
    return index is None or (isinstance(index, numbers.Integral) and not isinstance(index, bool) and index >= 0)
