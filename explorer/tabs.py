"""What the 2D explorer (`explorer.app.Explorer`) and the rope explorer (`explorer.rope_view.RopeExplorer`) share:
the open tabs by client id, guarded by one lock, and what happens when a tab closes or clicks the scene; the
server itself is opened by `explorer.security.open_server` (Origin check, launch token beyond localhost).

Scene clicks, latent-node clicks and the 2D panel's callbacks run on a worker of their tab (`TabWorker`), one at a
time in the order they arrived, not on viser's shared pool of 32 callback threads: a tab whose goal click waits
for a slow planner used to hold one pool thread per further click (each waiting for the tab's lock), and 32
impatient clicks blocked every other tab until the planner was ready (benchmarks/explorer_load.py measured 22 s),
besides applying the waiting clicks in any order.
"""

from __future__ import annotations

import logging
import threading
from concurrent.futures import ThreadPoolExecutor

from explorer import pointer, security
from explorer.session import SessionStore

log = logging.getLogger("explorer")


class TabWorker:
    """One tab's callbacks, run one after another in arrival order on a thread of the tab's own. At most
    `max_pending` wait (a tab flooding clicks cannot grow the server's memory); a callback submitted with a `key`
    that is already waiting is not queued twice (a panel callback reads its control's latest value when it runs,
    so a slider dragged while the tab is busy costs one run, not one per value)."""

    def __init__(self, name: str, max_pending: int = 64) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
        self._lock = threading.Lock()
        self._waiting: set = set()
        self.pending = 0
        self.max_pending = max_pending

    def submit(self, fn, *args, key=None) -> bool:
        """Queue `fn(*args)`; False when it was dropped (too many waiting, or the tab has gone)."""
        with self._lock:
            if key is not None and key in self._waiting:
                return True
            if self.pending >= self.max_pending:
                return False
            self.pending += 1
            if key is not None:
                self._waiting.add(key)
        try:
            self._pool.submit(self._run, fn, args, key)
        except RuntimeError:  # closed: the tab has gone
            with self._lock:
                self.pending -= 1
                self._waiting.discard(key)
            return False
        return True

    def _run(self, fn, args, key) -> None:
        with self._lock:
            self._waiting.discard(key)
        try:
            fn(*args)
        except Exception:  # noqa: BLE001 -- as viser does for its callbacks: logged, the tab goes on
            log.exception("explorer: a tab's callback failed")
        finally:
            with self._lock:
                self.pending -= 1

    def close(self) -> None:
        """Drop the callbacks still waiting; the one running finishes (and draws into a closed tab, harmlessly)."""
        self._pool.shutdown(wait=False, cancel_futures=True)


class TabHost:
    """Mixin: the host calls `_open` (which sets `server`, a viser server, and `access`), sets `sessions` (a
    SessionStore), `tabs` ({client id: view}, each view with a `closed` flag and `on_ray(ray)`) and `_lock`."""

    server: object
    access: security.ServerAccess
    sessions: SessionStore
    tabs: dict
    _lock: threading.Lock
    _workers: dict

    def _open(self, host: str, port: int, label: str) -> None:
        """Start the viser server (a bad port or host is a CiganError before anything starts)."""
        self._workers = {}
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
            worker = self._workers.pop(client.client_id, None)
            if view is not None:
                view.closed = True
        if worker is not None:
            worker.close()
        self.sessions.drop(client.client_id)

    def queue(self, client_id: int, view, fn, *args, key=None) -> bool:
        """Run `fn(*args)` on the tab's worker, after what it queued before (never blocks: call it from viser's
        event loop, in arrival order). False when dropped; a tab that is too busy is told."""
        with self._lock:
            if view.closed:
                return False
            worker = self._workers.get(client_id)
            if worker is None:
                worker = self._workers[client_id] = TabWorker(f"explorer-tab-{client_id}")
        if worker.submit(fn, *args, key=key):
            return True
        if not view.closed:
            log.warning("explorer: client %s: dropped a callback, %d are still waiting", client_id, worker.pending)
            view.show_rejected(f"Busy: {worker.pending} clicks are still waiting; that one was dropped.")
        return False

    def _on_ray(self, ray: pointer.Ray) -> None:
        """Queue the click on its tab's worker (called on viser's event loop, in arrival order)."""
        with self._lock:
            view = self.tabs.get(ray.client_id)
        if view is not None:
            self.queue(ray.client_id, view, view.on_ray, ray)

    def _close_tabs(self) -> None:
        """Mark every tab closed (late callbacks then draw nothing) and stop the server."""
        with self._lock:
            for view in self.tabs.values():
                view.closed = True
            workers, self._workers = list(self._workers.values()), {}
        for worker in workers:
            worker.close()
        self.server.stop()
