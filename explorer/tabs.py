"""What the 2D explorer (`explorer.app.Explorer`) and the rope explorer (`explorer.rope_view.RopeExplorer`) share:
the open tabs by client id, guarded by one lock, and what happens when a tab closes or clicks the scene."""

from __future__ import annotations

import threading

from explorer import pointer
from explorer.session import SessionStore


class TabHost:
    """Mixin: the host sets `server` (a viser server), `sessions` (a SessionStore), `tabs` ({client id: view},
    each view with a `closed` flag and `on_ray(ray)`) and `_lock`."""

    server: object
    sessions: SessionStore
    tabs: dict
    _lock: threading.Lock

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
        return f"http://{self.server.get_host()}:{self.port}"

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
