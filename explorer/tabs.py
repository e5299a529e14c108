"""What the 2D explorer (`explorer.app.Explorer`) and the rope explorer (`explorer.rope_view.RopeExplorer`) share:
the open tabs by client id, guarded by one lock, and what happens when a tab closes or clicks the scene; the
server itself is opened by `explorer.security.open_server` (Origin check, launch token beyond localhost)."""

from __future__ import annotations

import threading

from explorer import pointer, security
from explorer.session import SessionStore


class TabHost:
    """Mixin: the host calls `_open` (which sets `server`, a viser server, and `access`), sets `sessions` (a
    SessionStore), `tabs` ({client id: view}, each view with a `closed` flag and `on_ray(ray)`) and `_lock`."""

    server: object
    access: security.ServerAccess
    sessions: SessionStore
    tabs: dict
    _lock: threading.Lock

    def _open(self, host: str, port: int, label: str) -> None:
        """Start the viser server (a bad port or host is a CiganError before anything starts)."""
        self.access = security.open_server(host, port, label)
        self.server = self.access.server

    def _listen(self, position, look_at, up) -> None:
        """The initial camera, and the connect / disconnect / scene-click handlers (the host has `_on_connect`)."""
        cam = self.server.initial_camera
        cam.position, cam.look_at, cam.up = position, look_at, up
        pointer.on_scene_click(self.server, self._on_ray)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)

    @property
    def port(self) -> int:
        return self.server.get_port()

    def url(self) -> str:
        """The page to open; with `?token=` when the server is bound beyond localhost."""
        return self.access.url()

    def serve(self, title: str, loading: str, hint: str) -> None:
        """Print where the app is and when it is ready, serve until Ctrl-C, then stop (the host has `wait_ready`
        and `stop`)."""
        print(f"{title} on {self.url()} — loading {loading} …", flush=True)
        print(f"ready in {self.wait_ready():.1f} s: {hint}", flush=True)
        try:
            self.server.sleep_forever()
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()

    def _on_disconnect(self, client) -> None:
        with self._lock:
            view = self.tabs.pop(client.client_id, None)
        if view is not None:
            view.closed = True
        self.sessions.drop(client.client_id)

    def _on_ray(self, ray: pointer.Ray) -> None:
        with self._lock:
            view = self.tabs.get(ray.client_id)
        if view is not None:
            view.on_ray(ray)

    def _close_tabs(self) -> None:
        """Mark every tab closed (late callbacks then draw nothing) and stop the server."""
        with self._lock:
            for view in self.tabs.values():
                view.closed = True
        self.server.stop()
