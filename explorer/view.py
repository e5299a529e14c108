"""One browser tab: its panel and its own scene (client-scoped nodes), glued to the plain-Python logic.

Everything a tab shows is drawn into `client.scene`, so tabs never see each other's clicks, plans or choices.
Models load in the background; a map shows "loading" until its model is ready, then draws itself (and plans
the current start and goal if there are any).
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

import numpy as np
import viser

from cigan.errors import CiganError
from explorer import export, pointer, scene
from explorer.colouring import colour_points, legend, palette
from explorer.derived import ModelViews
from explorer.graph import extract_edges, transition_graph
from explorer.layout import LATENT_HALF, CameraPreset, MapLayout
from explorer.panel import build_panel, method_block, results_markdown
from explorer.session import TabState, plan_all

if TYPE_CHECKING:
    from explorer.app import Explorer


class ClientView:
    def __init__(self, app: "Explorer", client: viser.ClientHandle, state: TabState) -> None:
        self.app, self.client, self.state = app, client, state
        self.registry = app.registry
        self.layout: MapLayout | None = None
        self.views: list[ModelViews | None] = [None, None]
        self.notes: list[str] = ["", ""]
        """Per map: "loading …" or an error while its model is not drawn."""
        self.node_states: list[np.ndarray] = [np.zeros(0, int), np.zeros(0, int)]
        self.layer_frames: list = []
        self.last_goal_ms: float | None = None
        """Server time of the last goal click: pick, plan with both methods, judge, draw (milliseconds)."""
        self.last_png: np.ndarray | None = None
        self.plans_drawn = threading.Event()
        self._gen = 0
        self._muted = False
        s = state
        self.panel = build_panel(client.gui, domains=self.registry.domain_names, domain=s.domain_name,
                                 methods=self.registry.methods(s.domain_name), labels=self._labels(),
                                 chosen=s.methods, epsilon=0.05 if s.epsilon is None else s.epsilon)
        self._wire()
        self.load_domain()

    # ------------------------------------------------------------------ helpers
    @property
    def domain(self):
        return self.registry.domain(self.state.domain_name)

    def _labels(self) -> dict[str, str]:
        return {m: self.registry.label(m, self.state.domain_name) for m in self.registry.methods(self.state.domain_name)}

    def _model(self, i: int):
        v = self.views[i]
        if v is None:
            return None
        eps = self.state.epsilon
        return v.model if eps is None else self.registry.with_epsilon(v.model, self.state.domain_name,
                                                                     self.state.methods[i], eps)

    def plan_for(self, i: int):
        return next((p for p in self.state.plans if p.method == self.state.methods[i]), None)

    def set_camera(self, preset: CameraPreset) -> None:
        with self.client.atomic():
            self.client.camera.position = preset.position
            self.client.camera.look_at = preset.look_at  # after position: moving position shifts look_at
            self.client.camera.up_direction = preset.up

    # ------------------------------------------------------------------ loading
    def load_domain(self) -> None:
        with self.state.lock:
            self._gen += 1
            d = self.domain
            self.layout = MapLayout(d)
            sc = self.client.scene
            for i in range(2):
                sc.remove_by_name(scene.names.map(i))
                sc.remove_by_name(scene.names.latent(i))
            self.layer_frames = [[sc.add_frame(scene.names.layer(i, li), show_axes=False)
                                  for li in range(len(self.layout.layers))] for i in range(2)]
            for i in range(2):
                scene.draw_domain(sc, self.layout, i)
            self.state.clear()
            self.views = [None, None]
            for i in range(2):
                self._request(i)
            self._update_panel()

    def _request(self, i: int) -> None:
        method, gen = self.state.methods[i], self._gen
        self.notes[i] = f"loading {self.registry.label(method, self.state.domain_name)} …"
        fut = self.registry.request(self.state.domain_name, method)
        if fut.done():
            self._ready(i, method, gen, fut)
        else:
            fut.add_done_callback(lambda f: threading.Thread(target=self._ready, args=(i, method, gen, f),
                                                             daemon=True).start())

    def _ready(self, i: int, method: str, gen: int, fut) -> None:
        try:
            model = fut.result()
            views = self.app.views.get(self.domain, method, model, self.registry.dataset(self.state.domain_name)
                                       .observations)
        except (CiganError, ValueError, OSError) as e:
            with self.state.lock:
                if gen == self._gen and self.state.methods[i] == method:
                    self.notes[i] = f"could not load: {e}"
                    self._update_panel()
            return
        with self.state.lock:
            if gen != self._gen or self.state.methods[i] != method:
                return  # the tab moved on while this model loaded
            self.views[i], self.notes[i] = views, ""
            if self.state.goal is not None:
                self._plan()
            self._draw_model(i)
            self._update_panel()

    # ------------------------------------------------------------------ drawing
    def _draw_model(self, i: int) -> None:
        v, s, sc, lay = self.views[i], self.state, self.client.scene, self.layout
        if v is None:
            return
        with self.client.atomic():
            for li in range(len(lay.layers)):
                scene.draw_cluster_map(sc, lay, i, li, v.cluster_images[li], s.show_cluster_map)
            self._draw_graph(i)
            lv = v.latent
            colours = colour_points(s.colour_by, lv.obs, lv.states, v.n_states, self.domain.key_scale)
            scene.draw_data(sc, lay, i, lv.obs, colours, s.show_data)
            g = transition_graph(self._model(i))
            edges = None if g is None else extract_edges(g.transition, g.epsilon)
            handle, self.node_states[i] = scene.draw_latent(sc, lay, i, lv.points, colours, lv.nodes,
                                                            palette(max(v.n_states, 1)), edges, s.show_graph)
            if handle is not None:
                pointer.on_node_click(handle, lambda click, i=i: self.on_node(i, click))
            self._draw_plan(i)

    def _draw_graph(self, i: int) -> None:
        v, model = self.views[i], self._model(i)
        g = transition_graph(model) if model is not None else None
        if v is None or g is None:
            return
        edges = extract_edges(g.transition, g.epsilon)
        scene.draw_map_graph(self.client.scene, self.layout, i, v.centres, edges, self.state.show_graph)
        if len(v.latent.nodes):
            o = self.layout.latent_origin(i)
            scene.draw_edges(self.client.scene, f"{scene.names.latent(i)}/edges", o + LATENT_HALF * v.latent.nodes,
                             edges, self.state.show_graph)

    def _draw_plan(self, i: int) -> None:
        s, p, v = self.state, self.plan_for(i), self.views[i]
        wps = None if p is None else p.waypoints
        scene.draw_plan(self.client.scene, self.layout, i, s.start, s.goal, wps, p is not None and p.verdict.feasible)
        if v is not None:
            pts = [q for q in (s.start, s.goal) if q is not None]
            ends = v.latent.project(np.stack(pts)) if pts else None
            if ends is not None and len(ends) == 1:
                ends = np.concatenate([ends, np.full((1, 3), np.nan)])
            scene.draw_latent_path(self.client.scene, self.layout, i, v.latent.nodes, None if p is None else p.states,
                                   p is not None and p.verdict.feasible, ends)

    def _update_panel(self) -> None:
        s, reg = self.state, self.registry
        blocks = [method_block(reg.label(m, s.domain_name), reg.score(s.domain_name, m), self.notes[i],
                               self.plan_for(i)) for i, m in enumerate(s.methods)]
        with self.client.atomic():
            self.panel.status.content = s.message
            self.panel.results.content = results_markdown(blocks)
            k = [v.n_states for v in self.views if v is not None]
            self.panel.legend.content = legend(s.colour_by, k[0] if k else 0)

    # ------------------------------------------------------------------ planning
    def _plan(self) -> None:
        s = self.state
        ready = [(m, self.registry.label(m, s.domain_name), self._model(i)) for i, m in enumerate(s.methods)
                 if self.views[i] is not None]
        seen, unique = set(), []
        for r in ready:
            if r[0] not in seen:
                seen.add(r[0])
                unique.append(r)
        s.plans = plan_all(self.domain, unique, s.start, s.goal) if unique else []

    def _after_click(self, outcome) -> None:
        if outcome.kind in ("start", "goal"):
            if outcome.kind == "goal":
                self._plan()
            with self.client.atomic():
                for i in range(2):
                    self._draw_plan(i)
        self._update_panel()

    def on_ray(self, ray: pointer.Ray) -> None:
        t0 = time.perf_counter()
        with self.state.lock:
            if self.layout is None:
                return
            layers = [0] + ([1] if len(self.layout.layers) > 1 and self.state.show_key_layer else [])
            outcome = self.state.click(self.domain, self.layout.pick(ray.origin, ray.direction, layers))
            if outcome.kind == "ignored":
                return
            self._after_click(outcome)
            if outcome.kind == "goal":
                self.client.flush()
                self.last_goal_ms = 1000 * (time.perf_counter() - t0)
                self.plans_drawn.set()

    def on_node(self, i: int, click: pointer.NodeClick) -> None:
        """A latent node was clicked: take the training point of that state nearest its centre as start/goal."""
        with self.state.lock:
            v = self.views[i]
            if v is None or click.instance is None or click.instance >= len(self.node_states[i]):
                return
            state_id = int(self.node_states[i][click.instance])
            members = np.flatnonzero(np.asarray(v.latent.states) == state_id)
            if len(members) == 0:
                return
            pts = v.latent.obs[members]
            centre = v.centres[state_id] if np.isfinite(v.centres[state_id]).all() else pts.mean(axis=0)
            obs = pts[np.argmin(((pts - centre) ** 2).sum(axis=1))]
            self._after_click(self.state.select(self.domain, obs, i))

    # ------------------------------------------------------------------ panel callbacks
    def _wire(self) -> None:
        p, s = self.panel, self.state

        def muted(fn):
            def run(_event) -> None:
                if not self._muted:
                    fn()
            return run

        @muted
        def domain_changed() -> None:
            with s.lock:
                s.domain_name = p.domain.value
                s.methods = list(self.registry.default_pair(s.domain_name))
                self._muted = True
                try:
                    for dd, m in zip(p.methods, s.methods):
                        dd.options = self.registry.methods(s.domain_name)
                        dd.value = m
                finally:
                    self._muted = False
                self.load_domain()
                self.set_camera(self.layout.top_camera())

        def method_changed(i: int):
            @muted
            def run() -> None:
                with s.lock:
                    s.methods[i] = p.methods[i].value
                    self.views[i] = None
                    self.client.scene.remove_by_name(scene.names.latent(i))
                    for name in (scene.names.graph(i), scene.names.data(i)):
                        self.client.scene.remove_by_name(name)
                    for li in range(len(self.layout.layers)):
                        self.client.scene.remove_by_name(f"{scene.names.layer(i, li)}/clusters")
                    s.plans = [q for q in s.plans if q.method in s.methods]
                    self._draw_plan(i)
                    self._request(i)
                    self._update_panel()
            return run

        @muted
        def redraw() -> None:
            with s.lock:
                s.epsilon = float(p.epsilon.value)
                s.colour_by = p.colour_by.value
                s.show_cluster_map, s.show_graph = p.show_cluster_map.value, p.show_graph.value
                s.show_data, s.show_key_layer = p.show_data.value, p.show_key_layer.value
                for frames in self.layer_frames:
                    for li, f in enumerate(frames):
                        f.visible = li == 0 or s.show_key_layer
                if s.goal is not None:
                    self._plan()
                for i in range(2):
                    self._draw_model(i)
                self._update_panel()

        def clear(_event) -> None:
            with s.lock:
                s.clear()
                for i in range(2):
                    self._draw_plan(i)
                self._update_panel()

        p.domain.on_update(domain_changed)
        for i, dd in enumerate(p.methods):
            dd.on_update(method_changed(i))
        for h in (p.epsilon, p.colour_by, p.show_cluster_map, p.show_graph, p.show_data, p.show_key_layer):
            h.on_update(redraw)
        p.camera_top.on_click(lambda _e: self.set_camera(self.layout.top_camera()))
        p.camera_oblique.on_click(lambda _e: self.set_camera(self.layout.oblique_camera()))
        p.camera_latent.on_click(lambda _e: self.set_camera(self.layout.latent_camera()))
        p.clear.on_click(clear)
        p.export_json.on_click(lambda _e: self.client.send_file_download("cigan-plan.json", export.plan_json(s)))
        p.export_png.on_click(lambda _e: self.export_png())

    def export_png(self) -> None:
        """Render this tab's view in its browser and download it (sync callback: get_render must not run async)."""
        cam = self.client.camera
        try:
            img = self.client.get_render(height=int(cam.image_height), width=int(cam.image_width),
                                         transport_format="png", timeout=10.0)
        except (TimeoutError, RuntimeError) as e:
            self.client.add_notification("PNG export failed", str(e), color="red", auto_close_seconds=5.0)
            return
        self.last_png = img
        self.client.send_file_download("cigan-view.png", export.png_bytes(img))
