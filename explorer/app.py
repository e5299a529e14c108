"""The explorer: a viser server showing what each abstraction learned, side by side, and planning where you click.

Open it on tunnels with Causal InfoGAN (when a checkpoint is found) beside K-means:

    python -m explorer --domain tunnels            # then open http://127.0.0.1:8080

Features: the domain map with walls, door and key layers; each method's cluster map; the transition graph over
the map and in a 3D PCA latent view with clickable state nodes; click a start and a goal and both methods plan
at once, each walkthrough judged by the exact oracle; per-tab state; ε, Causal InfoGAN's decoder and best-of-K,
colour-by, layers, camera presets, JSON/PNG export; live training from the panel (progress bar, loss curves, the
in-progress model on the left map every few hundred iterations, Stop).

Start-up (`python benchmarks/explorer_launch.py`): the server answers at once; the default models load in two
threads (nothing that needs scikit-learn: fits come from `assets/baselines` or the cache); the oracle's caches
are warmed after both maps are computed, since they only speed up the first goal click.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import wait as futures_wait
from pathlib import Path

import viser

from cigan.errors import CiganError
from explorer import fitcache, security
from explorer.derived import ViewCache
from explorer.layout import MapLayout
from explorer.registry import ModelRegistry
from explorer.session import DEFAULT_PROTOCOL, SessionStore, TabState
from explorer.tabs import TabHost
from explorer.view import ClientView


FIRST_TAB_WAIT_S = 1.5
"""How long the default models' load waits for a first tab to draw the saved views before it starts anyway."""


class Explorer(TabHost):
    """The server and what all tabs share (models, derived views); one `ClientView` per tab."""

    def __init__(self, domain: str = "tunnels", *, host: str = "127.0.0.1", port: int = 8080,
                 runs: Path | None = None, left: str | None = None, right: str | None = None,
                 n_clusters: int | None = None, cache_dir: Path | None = fitcache.DEFAULT_DIR) -> None:
        self.t_launch = time.perf_counter()
        security.check_host(host, security.check_port(port))  # before any thread starts
        if runs is not None and not Path(runs).is_dir():
            raise CiganError(f"--runs {str(runs)!r} is not a folder")
        self.registry = ModelRegistry(runs=None if runs is None else Path(runs), n_clusters=n_clusters,
                                      cache_dir=cache_dir, extra_domains=[domain])
        d = self.registry.domain(domain)  # a bad name or maze file fails here, before the server starts
        methods = self.registry.methods(domain)
        default = self.registry.default_pair(domain)
        self.methods = [left or default[0], right or default[1]]
        for m in self.methods:
            if m not in methods:
                raise CiganError(f"method {m!r} is not available for {domain!r}; expected one of {', '.join(methods)}")
        self.domain_name = domain
        self.views = ViewCache(cache_dir)
        self._prep = ThreadPoolExecutor(max_workers=2, thread_name_prefix="explorer-prepare")
        self._first_drawn = threading.Event()
        """Set when the first tab has drawn its maps: the models load after it (see `_prepare`)."""
        prepared = [self._prep.submit(self._prepare, m) for m in self.methods]

        def warm_after() -> None:  # the oracle's caches only speed up the first goal click: after the maps
            futures_wait(prepared)
            self.registry.warm(domain).result()
            for m in self.methods:  # then the planners of a new tab's protocol (a saved hallucinated graph:
                try:  # a few seconds), off the launch path: a tab asks for them at its first click, waits if need be
                    self.registry.planner(domain, m, self.registry.get(domain, m), DEFAULT_PROTOCOL).result()
                except Exception:  # noqa: BLE001 -- a model that failed to load or plan says so on its map
                    pass
        self._ready_futures = prepared + [self._prep.submit(warm_after)]
        self.sessions = SessionStore()
        self.tabs: dict[int, ClientView] = {}
        self._lock = threading.Lock()
        self._open(host, port, "cigan explorer")
        cam = MapLayout(d).default_camera()
        self._listen(cam.position, cam.look_at, cam.up)

    def wait_ready(self, timeout: float | None = None) -> float:
        """Block until the default models are loaded, the oracle is warm and the default planners are made; returns
        seconds since launch."""
        deadline = None if timeout is None else time.perf_counter() + timeout
        for f in self._ready_futures:
            f.result(None if deadline is None else max(deadline - time.perf_counter(), 0.0))
        return time.perf_counter() - self.t_launch

    def _prepare(self, method: str) -> None:
        """Load or fit a default model and compute its cluster maps and latent view (shared by every tab).

        Where the model's views are saved (`explorer.saved_views`) a tab draws them without it, so the load
        waits for the first tab to be drawn (or FIRST_TAB_WAIT_S): importing torch for a checkpoint holds the
        interpreter's lock for ~1.4 s, and run beside the first tab it delayed that tab's maps by as much
        (drawn 2.5 s from launch with it, 1.7 s without, in-process on the loaded 2-core machine)."""
        saved_as = self.registry.views_key(self.domain_name, method)
        if saved_as is not None:
            self._first_drawn.wait(FIRST_TAB_WAIT_S)
        model = self.registry.get(self.domain_name, method)
        self.views.get(self.registry.domain(self.domain_name), method, model,
                       self.registry.sample(self.domain_name), saved_as)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        guard = security.guard_gui(client)  # before any control exists: no value slips past it
        state = self.sessions.get(client.client_id, lambda: TabState(self.domain_name, list(self.methods)))
        view = ClientView(self, client, state)
        guard.on_reject = view.show_rejected
        view.gui_guard = guard
        with self._lock:
            self.tabs[client.client_id] = view
        view.open()  # after registering: the saved views are drawn at once, and a click on them must find its tab
        self._first_drawn.set()

    def stop(self) -> None:
        self._close_tabs()
        self._prep.shutdown(wait=False, cancel_futures=True)
        self.registry.close()


def main(domain: str = "tunnels", host: str = "127.0.0.1", port: int = 8080, runs: Path | None = None,
         left: str | None = None, right: str | None = None, n_clusters: int | None = None,
         rope_data: Path | None = None) -> None:
    """Open the explorer and serve until Ctrl-C.

    Args:
        domain: tunnels, door-key, rescaled-door-key, or maze:PATH (shipped: maze:serpentine, maze:four-rooms,
            maze:spiral); or rope:CHECKPOINT, a rope image model's folder (explorer.rope_view), or rope for the
            shipped one (assets/models/rope-cigan/checkpoint).
        host: interface to bind; 127.0.0.1 keeps it local, 0.0.0.0 exposes it to the network (then only the
            printed URL, which carries a per-launch token, can connect).
        port: port to serve on, 0 … 65535 (the next free one is taken if busy).
        runs: a folder of your own Causal InfoGAN checkpoints (folders with config.json + model.safetensors).
        left: method on the left map (default: Causal InfoGAN if a checkpoint exists, else kmeans).
        right: method on the right map (default: kmeans, or temporal-kmeans beside kmeans).
        n_clusters: clusters of the baselines (default: the value chosen on dev in benchmarks/results, else 64).
        rope_data: rope:CHECKPOINT only: a rope data folder to show (default: the data the checkpoint's training
            run saved or recorded, else 40 generated runs).
    """
    if domain == "rope" or domain.startswith("rope:"):
        from explorer.registry import ASSETS
        from explorer.rope_view import main as rope_main

        path = ASSETS / "models" / "rope-cigan" / "checkpoint" if domain == "rope" else Path(domain[len("rope:"):])
        return rope_main(path, data=rope_data, host=host, port=port)
    app = Explorer(domain, host=host, port=port, runs=runs, left=left, right=right, n_clusters=n_clusters)
    app.serve("cigan explorer", f"{', '.join(app.methods)} on {domain}", "click a start, then a goal")
