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
