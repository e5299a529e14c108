"""One browser tab: its panel and its own scene (client-scoped nodes), glued to the plain-Python logic.

Everything a tab shows is drawn into `client.scene`, so tabs never see each other's clicks, plans or choices.
Models load in the background; a map shows "loading" until its model is ready, then draws itself (and plans
the current start and goal if there are any).

Each map plans with its method's planner for the tab's protocol (`ModelRegistry.planner`), with the tab's ε,
decoder and best-of-K on top (`_model`). A planner made in the background (the imagined protocol's hallucinated
graph) leaves the map drawn with a note until it is ready; one that cannot exist (a checkpoint without a critic,
the replay graph imagined) leaves the note, and that map does not plan.
"""

from __future__ import annotations

import threading
import time
from contextlib import contextmanager
from typing import TYPE_CHECKING

import numpy as np
import viser

from cigan.errors import CiganError
from cigan.names import CLUSTER_DECODER_BY_PROTOCOL, DATA_REFERENCES, SAMPLING_DECODERS
from explorer import controls, export, pointer, scene
from explorer.colouring import colour_points, legend, palette
from explorer.derived import ModelViews
from explorer.graph import extract_edges, transition_graph
from explorer.layout import LATENT_HALF, CameraPreset, MapLayout, pickable_layers
from explorer.panel import build_panel, method_block, results_markdown
from explorer.registry import CIGAN_PREFIX
from explorer.session import TabState, plan_all
from explorer.training import LIVE_PREFIX, TrainJob, start_training

if TYPE_CHECKING:
    from explorer.app import Explorer


PLANNER_WAIT_S = 60.0
"""How long a goal click waits for a map's planner still being made (the baselines' routes decoder: ~2 s; a
temporal K-means refit: ~10 s)."""
IMAGINED_WAIT_S = 15.0
"""... and for an imagined planner: a checkpoint that holds its hallucinated graph (the shipped ones) is ready in
a few seconds, one that does not takes a minute or two — the map then says so and plans when it is ready."""


class ClientView:
    def __init__(self, app: "Explorer", client: viser.ClientHandle, state: TabState) -> None:
        self.app, self.client, self.state = app, client, state
        self.registry = app.registry
        self.layout: MapLayout | None = None
        self.views: list[ModelViews | None] = [None, None]
        self.notes: list[str] = ["", ""]
        """Per map: "loading …" or an error while its model is not drawn."""
        self.planners: list = [None, None]
        """Per map: the model its method plans with under the tab's protocol (before the tab's ε, decoder, K), or
        None while it is made or when there is none (`plan_notes` says why)."""
        self.plan_notes: list[str] = ["", ""]
        """Per map: why it does not plan under the tab's protocol (being prepared, no critic, data only)."""
        self.pending: list[bool] = [False, False]
        """Per map: its planner is being made in the background."""
        self._planner_futs: list = [None, None]
        """Per map: the future of the planner it waits for."""
        self.deferred: list[bool] = [False, False]
        """Per map: its planner is made at the tab's first click (`_start_deferred`)."""
        self.node_states: list[np.ndarray] = [np.zeros(0, int), np.zeros(0, int)]
        self.layer_frames: list = []
        self.titles: list = []
        """The label above each map: method name and verdict."""
        self.last_goal_ms: float | None = None
        """Server time of the last goal click: pick, plan with both methods, judge, draw (milliseconds)."""
        self.last_png: np.ndarray | None = None
        self.plans_drawn = threading.Event()
        self.train_job: TrainJob | None = None
        self.train_options: dict = {}
        """Extra keywords for `explorer.training.start_training` (log_every, snapshot_every, TrainConfig fields)."""
        self.live_draws = 0
        """How many training snapshots this tab has drawn."""
        self.gui_guard = None
        """The `explorer.security.GuiGuard` validating this tab's panel values (set by the app)."""
        self._gen = 0
        self._muted = False
        self.closed = False
        """Set when the tab disconnects: late model-ready callbacks then draw nothing."""
        s = state
        self.panel = build_panel(client.gui, domains=self.registry.domain_names, domain=s.domain_name,
                                 methods=self.registry.methods(s.domain_name), labels=self._labels(),
                                 chosen=s.methods, epsilon=0.05 if s.epsilon is None else s.epsilon,
                                 protocol=s.protocol)
        controls.wire(self)
        self.load_domain()

    # ------------------------------------------------------------------ the one redraw entry
    REFRESH: dict[str, tuple[str, ...]] = {
        "epsilon": ("plan", "graphs", "plans"),  # ε shapes the abstract graphs and so the plans
        "decoding": ("plan", "plans"),  # the decoder and best-of-K change the waypoints, not the maps
        "display": ("layers", "plan", "models"),  # colours, layers, toggles: every map redrawn
        "cleared": ("plans",),  # start and goal gone
    }
    """What each change of the tab's state redraws, in this order: "layers" shows or hides the key layers,
    "plan" re-plans both maps (when a goal is set), "graphs" / "plans" / "models" redraw that part of both maps;
    the panel's text follows every change."""

    def refresh(self, changed: str) -> None:
        """Redraw what depends on `changed` (a key of REFRESH), under the tab's lock; the controls change the
        state and call this."""
        steps, s = self.REFRESH[changed], self.state
        with s.lock:
            if "layers" in steps:
                for frames in self.layer_frames:
                    for li, f in enumerate(frames):
                        f.visible = li == 0 or s.show_key_layer
            if "plan" in steps and s.goal is not None:
                self._plan()
            if "models" in steps:  # a whole map: not in one atomic batch (it may be large)
                for i in range(2):
                    self._draw_model(i)
            else:
                with self.client.atomic():
                    for i in range(2):
                        if "graphs" in steps:
                            self._draw_graph(i)
                        if "plans" in steps:
                            self._draw_plan(i)
            self._update_panel()

    @contextmanager
    def muted(self):
        """The controls the server sets inside this block fire no callback (`is_muted`)."""
        self._muted = True
        try:
            yield
        finally:
            self._muted = False

    @property
    def is_muted(self) -> bool:
        return self._muted

    # ------------------------------------------------------------------ helpers
    @property
    def domain(self):
        return self.registry.domain(self.state.domain_name)

    def _labels(self) -> dict[str, str]:
        d = self.state.domain_name
        return {m: self.registry.label(m, d) for m in self.registry.methods(d)}

    def label(self, method: str) -> str:
        """What the panel calls a method: the registry's label, or the live model of this tab's training run."""
        if method.startswith(LIVE_PREFIX):
            job = self.train_job
            snap = None if job is None else job.snapshot
            at = "" if snap is None else f", iteration {snap.iteration} of {job.iterations}"
            return f"Causal InfoGAN (training{at})"
        return self.registry.label(method, self.state.domain_name)

    def _model(self, i: int):
        """Map i's planning model: its planner for the tab's protocol with this tab's choices (ε; decoder and
        best-of-K for Causal InfoGAN in the data protocol); None while there is none."""
        base = self.planners[i]
        if base is None or self.views[i] is None:
            return None
        s = self.state
        if self._imagines(i):  # the hallucinated graph: ε, decoder and K do not enter
            return base
        return self.registry.with_planning(base, s.domain_name, s.methods[i], epsilon=s.epsilon,
                                           decoder=s.decoder, n_samples=s.best_of_k)

    def _is_generative(self, i: int) -> bool:
        v = self.views[i]
        return v is not None and v.model.FAMILY == "generative"

    def _imagines(self, i: int) -> bool:
        """Map i shows a Causal InfoGAN under the imagined protocol (it plans through hallucinated observations)."""
        return self.state.protocol == "imagined" and self._is_generative(i)

    def _decoding(self, i: int) -> str:
        """How map i plans under the tab's protocol, in one line."""
        s, v = self.state, self.views[i]
        if v is None:
            return ""
        if s.methods[i] in DATA_REFERENCES:
            return (f"data protocol: the no-learning reference — Dijkstra over every training observation (the "
                    f"walks' one-step moves and short links), start and goal snapped to the nearest; the bar a "
                    f"data-assisted method must clear. No abstraction: no cluster map, transition graph or latent "
                    f"nodes")
        m = self._model(i)
        if self._imagines(i) and m is None and not self.pending[i]:
            return "imagined protocol"  # the note says why it does not plan
        if self._imagines(i):
            h = None if m is None else getattr(m, "hallucinated_", None)
            n = "" if h is None else f" ({len(h.nodes)}, drawn faintly)"
            return (f"imagined protocol: planned through observations G hallucinated{n}, hops accepted by the "
                    f"reachability critic; every waypoint generated")
        if m is None and self._is_generative(i):
            return f"{s.protocol} protocol"
        if self._is_generative(i):
            decoder = m.planning_decoder
            k = f", best of {m.n_samples} noise samples by D's score" if decoder in SAMPLING_DECODERS else ""
            return f"data protocol: Q-label data graph, decoder: {decoder}{k}"
        how = {"centroids": "cluster centroids", "routes": "routes through the training observations"}
        decoder = (m.planning_decoder or "") if m is not None else CLUSTER_DECODER_BY_PROTOCOL.get(s.protocol, "")
        return f"{s.protocol} protocol, decoder: {decoder} ({how.get(decoder, decoder)})" if decoder else ""

    def _source(self, i: int) -> str:
        """Where map i's waypoints come from (the verdict line's label)."""
        if self._imagines(i):
            return "imagined (generated waypoints)"
        m = self._model(i)
        decoder = None if m is None else m.planning_decoder
        if self.state.methods[i] in DATA_REFERENCES:
            return "data (training observations)"
        if decoder in SAMPLING_DECODERS:
            return "data graph, generated waypoints"
        return {"routes": "data (routes through training observations)", "edges": "data (training pair means)",
                "centroids": "imagined (cluster centroids)"}.get(decoder, "")

    def plan_for(self, i: int):
        return next((p for p in self.state.plans if p.method == self.state.methods[i]), None)

    def show_rejected(self, text: str) -> None:
        """A value this tab sent was not one the server offered (explorer.security): say so, change nothing.
        Runs on viser's event loop, so it takes no lock. The sentence is also the state's message (one attribute
        store, atomic), so a redraw still in flight (the tab's first draw, a plan) shows it instead of the old one."""
        self.state.message = f"**{text}**"
        self.panel.status.content = self.state.message

    def set_camera(self, preset: CameraPreset) -> None:
        with self.client.atomic():
            self.client.camera.position = preset.position
            self.client.camera.look_at = preset.look_at  # after position: moving position shifts look_at
            self.client.camera.up_direction = preset.up

    # ------------------------------------------------------------------ loading
    def load_domain(self) -> None:
        with self.state.lock:
            self._gen += 1
            self.views = [None, None]
            self.planners, self.plan_notes, self.pending = [None, None], ["", ""], [False, False]
            self._planner_futs, self.deferred = [None, None], [False, False]
            d = self.domain
            self.layout = MapLayout(d)
            sc = self.client.scene
            for i in range(2):
                sc.remove_by_name(scene.names.map(i))
                sc.remove_by_name(scene.names.latent(i))
            self._set_decoding_controls()
            self.layer_frames = [[sc.add_frame(scene.names.layer(i, li), show_axes=False)
                                  for li in range(len(self.layout.layers))] for i in range(2)]
            for i in range(2):
                scene.draw_domain(sc, self.layout, i)
            self.titles = [scene.draw_title(sc, self.layout, i, "") for i in range(2)]
            self.state.clear()
            keyed = len(self.layout.layers) > 1
            self.panel.show_key_layer.visible = keyed
            self.panel.click_layer.visible = keyed
            self._update_notice()
            for i in range(2):
                self._request(i)
            self._update_panel()

    def _update_notice(self) -> None:
        """Say so when the domain has no Causal InfoGAN to show (the maps then fall back to two baselines)."""
        d = self.state.domain_name
        has = any(m.startswith(CIGAN_PREFIX) for m in self.registry.methods(d))
        shown = " beside ".join(self.label(m) for m in self.state.methods)
        text = "" if has else (f"_No pretrained Causal InfoGAN for **{d}** yet (none in `assets/models` or "
                               f"`--runs`): showing {shown}. Train one under **Train Causal InfoGAN**; it joins "
                               "the method pickers when done._")
        self.panel.notice.content = text
        self.panel.notice.visible = bool(text)

    def _request(self, i: int) -> None:
        method, domain_name, gen = self.state.methods[i], self.state.domain_name, self._gen
        if method.startswith(LIVE_PREFIX):
            self._show_live(i)
            return
        self.notes[i] = f"loading {self.registry.label(method, domain_name)} …"
        try:
            fut = self.registry.request(domain_name, method)
        except RuntimeError:  # the server is shutting down
            return
        args = (i, method, domain_name, gen, fut)
        if fut.done():
            self._ready(*args)
        else:
            fut.add_done_callback(lambda _f: threading.Thread(target=self._ready, args=args, daemon=True).start())

    def _ready(self, i: int, method: str, domain_name: str, gen: int, fut) -> None:
        try:
            model = fut.result()
            views = self.app.views.get(self.registry.domain(domain_name), method, model,
                                       self.registry.sample(domain_name))
        except Exception as e:  # noqa: BLE001 -- any failure to load is shown on the map, never a dead tab
            why = str(e) if isinstance(e, CiganError) else f"{type(e).__name__}: {e}"
            with self.state.lock:
                if gen == self._gen and self.state.methods[i] == method:
                    self.notes[i] = f"could not load: {why}"
                    self._update_panel()
            return
        with self.state.lock:
            if self.closed or gen != self._gen or self.state.methods[i] != method:
                return  # the tab closed or moved on while this model loaded
            self.views[i], self.notes[i] = views, ""
            self._request_planner(i)
            if self.state.goal is not None:
                self._plan()
            self._draw_model(i)
            self._update_panel()

    # ------------------------------------------------------------------ planners (the tab's protocol)
    def _request_planner(self, i: int) -> None:
        """Ask for map i's planner under the tab's protocol (caller holds the state lock)."""
        s, v = self.state, self.views[i]
        self.planners[i], self.plan_notes[i], self.pending[i], self._planner_futs[i] = None, "", False, None
        self.deferred[i] = False
        if v is None:
            return
        method = s.methods[i]
        if method.startswith(LIVE_PREFIX):  # a training snapshot: its critic is trained after the GAN
            if s.protocol == "imagined":
                self.plan_notes[i] = ("a model in training has no trained critic yet: the imagined protocol plans "
                                      "with it once training has ended")
            else:
                self.planners[i] = v.model
            return
        # the imagined graph starts at once (tens of seconds); a data-protocol planner made in the background (the
        # baselines' routes decoder) waits for the tab's first click, off the drawing of the maps
        fut = self.registry.planner(s.domain_name, method, v.model, s.protocol, start=self._imagines(i))
        if fut is None:
            self.deferred[i] = True
        else:
            self._take_planner(i, fut, method, s.protocol)

    def _start_deferred(self) -> None:
        """Start the planners that wait for a click (caller holds the state lock)."""
        s = self.state
        for i in range(2):
            if self.deferred[i] and self.views[i] is not None:
                self.deferred[i] = False
                self._take_planner(i, self.registry.planner(s.domain_name, s.methods[i], self.views[i].model,
                                                            s.protocol), s.methods[i], s.protocol)

    def _take_planner(self, i: int, fut, method: str, protocol: str) -> None:
        """Use `fut`'s planner for map i now if it is ready, else note that it is being made and plan when it is."""
        self._planner_futs[i] = fut
        if fut.done():
            self._set_planner(i, fut)
            return
        self.planners[i], self.pending[i] = None, True
        self.plan_notes[i] = ("imagining: generating the hallucinated graph (G's samples, hops scored by the "
                              "critic) …" if protocol == "imagined" else "preparing the routes decoder …")
        gen = self._gen
        fut.add_done_callback(lambda f: threading.Thread(target=self._planner_done, args=(i, method, protocol,
                                                                                        gen, f), daemon=True).start())

    def _set_planner(self, i: int, fut) -> None:
        self.pending[i] = False
        try:
            self.planners[i], self.plan_notes[i] = fut.result(), ""
        except CiganError as e:
            self.planners[i], self.plan_notes[i] = None, str(e)
        except Exception as e:  # noqa: BLE001 -- shown on the map, never a dead tab
            self.planners[i], self.plan_notes[i] = None, f"cannot plan: {type(e).__name__}: {e}"

    def _planner_done(self, i: int, method: str, protocol: str, gen: int, fut) -> None:
        with self.state.lock:
            s = self.state
            if (self.closed or gen != self._gen or s.methods[i] != method or s.protocol != protocol
                    or self.views[i] is None or not self.pending[i] or self._planner_futs[i] is not fut):
                return  # the tab moved on while the planner was made, or a goal click already took it
            self._set_planner(i, fut)
            if s.goal is not None:
                self._plan()
            with self.client.atomic():
                self._draw_graph(i)
                self._draw_imagined(i)
                for j in range(2):
                    self._draw_plan(j)
            self._update_panel()

    def set_protocol(self, protocol: str) -> None:
        """The panel's "Planning protocol": every map re-plans with its method's planner for `protocol`."""
        s = self.state
        with s.lock:
            s.protocol = protocol
            self._set_decoding_controls()
            for i in range(2):
                self._request_planner(i)
            if s.goal is not None:
                self._plan()
            with self.client.atomic():
                for i in range(2):
                    self._draw_graph(i)
                    self._draw_imagined(i)
                    self._draw_plan(i)
            self._update_panel()

    def _title_note(self, i: int) -> str:
        """The word above map i when it does not plan under the tab's protocol."""
        if self.views[i] is None or self.planners[i] is not None or not self.plan_notes[i]:
            return ""
        return "preparing …" if self.pending[i] else f"cannot plan ({self.state.protocol} protocol)"

    def _set_decoding_controls(self) -> None:
        """Causal InfoGAN's decoder and best-of-K decode the data graph's plans; the imagined protocol's plans
        are the hallucinated graph's own, so the two controls are disabled there (and refuse values)."""
        off = self.state.protocol == "imagined"
        self.panel.decoder.disabled = off
        self.panel.best_of_k.disabled = off

    # ------------------------------------------------------------------ drawing
    def _draw_model(self, i: int) -> None:
        v, s, sc, lay = self.views[i], self.state, self.client.scene, self.layout
        if v is None or self.closed:
            return
        with self.client.atomic():
            for li, image in enumerate(v.cluster_images):  # none for a method without abstract states
                scene.draw_cluster_map(sc, lay, i, li, image, s.show_cluster_map)
            self._draw_graph(i)
            lv = v.latent
            colours = colour_points(s.colour_by, lv.obs, lv.states, v.n_states, self.domain.key_scale)
            scene.draw_data(sc, lay, i, lv.obs, colours, s.show_data)
            g = self._shown_graph(i)
            edges = None if g is None else extract_edges(g.transition, g.epsilon)
            title = (f"{self.label(s.methods[i])}: latent view (PCA)" if v.abstract else
                     f"{self.label(s.methods[i])}: no latent space (PCA of the observations)")
            handle, self.node_states[i] = scene.draw_latent(sc, lay, i, lv.points, colours, lv.nodes,
                                                            palette(max(v.n_states, 1)), edges, s.show_graph, title)
            if handle is not None:
                pointer.on_node_click(handle, lambda click, i=i: self.app.queue(self.client.client_id, self,
                                                                                self.on_node, i, click))
            self._draw_imagined(i)
            self._draw_plan(i)

    def _shown_graph(self, i: int):
        """The transition graph drawn for map i: its planning model's (the tab's ε); none for the imagined
        protocol's Causal InfoGAN (it plans without one) or a method without abstract states."""
        v, s = self.views[i], self.state
        if v is None or not v.abstract or self._imagines(i):
            return None
        model = self._model(i)
        if model is None:  # the planner is still being made: the fitted model's graph, at the tab's ε
            model = self.registry.with_planning(v.model, s.domain_name, s.methods[i], epsilon=s.epsilon)
        return transition_graph(model)

    def _draw_imagined(self, i: int) -> None:
        """The hallucinated observations of map i's imagined Causal InfoGAN, faintly; removed otherwise."""
        h = getattr(self._model(i), "hallucinated_", None) if self._imagines(i) else None
        scene.draw_imagined(self.client.scene, self.layout, i, None if h is None else h.nodes)

    def _draw_graph(self, i: int) -> None:
        v, g = self.views[i], self._shown_graph(i)
        if v is None:
            return
        if g is None:
            self.client.scene.remove_by_name(scene.names.graph(i))
            self.client.scene.remove_by_name(f"{scene.names.latent(i)}/edges")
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
        blocks = [method_block(self.label(m), reg.score(s.domain_name, m), self.notes[i], self.plan_for(i),
                               self._decoding(i), live=m.startswith(LIVE_PREFIX),
                               note="" if self.notes[i] else self.plan_notes[i]) for i, m in enumerate(s.methods)]
        with self.client.atomic():
            for i, m in enumerate(s.methods):  # titles above the maps: update the text, never re-create
                plan = self.plan_for(i)
                state = self.notes[i] or ("" if plan is None else plan.headline) or self._title_note(i)
                text = self.label(m) + (f": {state}" if state else "")
                if i < len(self.titles) and self.titles[i].text != text:
                    self.titles[i].text = text
            self.panel.status.content = s.message
            self.panel.results.content = results_markdown(blocks)
            k = [v.n_states for v in self.views if v is not None]
            self.panel.legend.content = legend(s.colour_by, k[0] if k else 0)

    # ------------------------------------------------------------------ planning
    def _plan(self) -> None:
        s = self.state
        self._start_deferred()
        for i in range(2):  # a planner made in seconds is waited for; a graph still being built is not
            fut = self._planner_futs[i]
            if self.pending[i] and fut is not None:
                try:
                    fut.exception(timeout=IMAGINED_WAIT_S if self._imagines(i) else PLANNER_WAIT_S)
                except TimeoutError:
                    continue
                self._set_planner(i, fut)
        ready = [(m, self.label(m), self._model(i), self._source(i)) for i, m in enumerate(s.methods)]
        seen, unique, sources = set(), [], {}
        for m, label, model, source in ready:
            if model is not None and m not in seen:
                seen.add(m)
                unique.append((m, label, model))
                sources[m] = source
        s.plans = plan_all(self.domain, unique, s.start, s.goal) if unique else []
        for p in s.plans:
            p.source = sources[p.method]

    def _after_click(self, outcome) -> None:
        if outcome.kind in ("start", "goal"):
            self._start_deferred()  # made while the user picks a goal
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
            layers = pickable_layers(len(self.layout.layers), self.state.show_key_layer, self.state.click_layer)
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

    # ------------------------------------------------------------------ actions of the panel
    def set_method(self, i: int, method: str) -> None:
        """Show `method` on map copy i: drop what the old one drew, then load (or reuse) the new one."""
        s = self.state
        with s.lock:
            s.methods[i] = method
            self.views[i], self.planners[i], self.plan_notes[i], self.pending[i] = None, None, "", False
            self._planner_futs[i], self.deferred[i] = None, False
            self.client.scene.remove_by_name(scene.names.latent(i))
            for name in (scene.names.graph(i), scene.names.data(i), scene.names.imagined(i)):
                self.client.scene.remove_by_name(name)
            for li in range(len(self.layout.layers)):
                self.client.scene.remove_by_name(f"{scene.names.layer(i, li)}/clusters")
            s.plans = [q for q in s.plans if q.method in s.methods]
            self._draw_plan(i)
            self._request(i)
            self._update_panel()

    def start_training(self) -> TrainJob | None:
        """The panel's "Start training": a background Causal InfoGAN run. The progress bar and the loss curves
        follow it; every few hundred iterations the left map, its latent view and graph show the in-progress
        model (and plan with it); when it ends (or is stopped), the saved model joins the method pickers and
        takes the left map (if the tab is still on that domain)."""
        p = self.panel
        if self.train_job is not None and not self.train_job.done.is_set():
            return self.train_job
        try:
            job = start_training(self.registry, self.state.domain_name, p.train_latent.value,
                                 int(p.train_iterations.value), on_done=self._trained,
                                 on_progress=self._train_progress, on_snapshot=self._train_snapshot,
                                 **self.train_options)
        except CiganError as e:
            p.train_status.content = f"Cannot train: {e}"
            return None
        self.train_job = job
        with self.client.atomic():
            p.train_start.disabled = True
            p.train_stop.disabled = False
            p.train_progress.value = 0.0
            p.train_progress.visible = True
            p.train_losses.visible = False  # shown with its first points: a uPlot first drawn empty never recovers
            p.train_status.content = job.describe()
        return job

    def stop_training(self) -> None:
        job = self.train_job
        if job is not None and not job.done.is_set():
            job.stop()
            self.panel.train_stop.disabled = True
            self.panel.train_status.content = job.describe()

    def _train_progress(self, job: TrainJob) -> None:
        """Every log_every iterations (training thread): progress bar, loss curves, status line."""
        if self.closed or job is not self.train_job:
            return
        p = self.panel
        with self.client.atomic():
            p.train_progress.value = round(100.0 * job.fraction, 2)
            curves = job.curves()
            if len(curves[0]) >= 2:
                p.train_losses.data = curves
                p.train_losses.visible = True
            p.train_status.content = job.describe()

    def _train_snapshot(self, job: TrainJob) -> None:
        """A new snapshot of the in-progress model (training thread): show it on the left map, unless the tab
        moved to another domain or put another method there since the first snapshot."""
        if self.closed or job is not self.train_job:
            return
        with self.state.lock:
            s = self.state
            if s.domain_name != job.domain_name:
                return
            if self.live_draws and s.methods[0] != job.live_method:
                return  # the user chose another method for the left map: leave it
            if s.methods[0] != job.live_method:
                s.methods[0] = job.live_method
                self._set_picker_options(extra=[job.live_method], values={0: job.live_method})
            self._show_live(0)

    def _show_live(self, i: int) -> None:
        """Draw the latest training snapshot on map i (caller holds the state lock)."""
        job = self.train_job
        snap = None if job is None else job.snapshot
        if snap is None or job.domain_name != self.state.domain_name:
            self.views[i], self.notes[i] = None, "no training snapshot yet"
            self.planners[i], self.plan_notes[i], self.pending[i] = None, "", False
            self._update_panel()
            return
        self.views[i], self.notes[i] = snap.views, ""
        self._request_planner(i)
        if self.state.goal is not None:
            self._plan()
        self._draw_model(i)
        self._update_panel()
        self.live_draws += 1

    def _set_picker_options(self, extra: list[str] = (), values: dict[int, str] | None = None) -> None:
        """Method dropdowns: the registry's methods (+ extra); map i's set to values[i]; callbacks muted."""
        options = self.registry.methods(self.state.domain_name) + list(extra)
        values = values or {}
        with self.muted():
            for i, dd in enumerate(self.panel.methods):
                value = values.get(i, dd.value)
                dd.options = options
                dd.value = value if value in options else options[0]

    def _trained(self, job: TrainJob) -> None:
        if self.closed or job is not self.train_job:
            return
        p = self.panel
        with self.client.atomic():
            p.train_start.disabled = False
            p.train_stop.disabled = True
            p.train_losses.data = job.curves()
            if job.status in ("done", "stopped"):
                p.train_progress.value = 100.0 if job.status == "done" else round(100.0 * job.fraction, 2)
            p.train_status.content = job.describe()
        with self.state.lock:
            s = self.state
            if job.domain_name != s.domain_name:
                return
            # the maps showing the live model (or the left one, if no snapshot was drawn) take the saved model;
            # a failed run leaves its last snapshot's maps to a baseline
            take = [i for i, m in enumerate(s.methods) if m == job.live_method]
            if job.method is not None and not self.live_draws:
                take = sorted(set(take) | {0})
            final = job.method or self.registry.default_pair(s.domain_name)[1]
            self._set_picker_options(values={i: final for i in take})
            self._update_notice()
            for i in take:
                self.set_method(i, final)

    def export_png(self) -> None:
        """Render this tab's view in its browser and download it (sync callback: get_render must not run async)."""
        cam = self.client.camera
        try:
            h, w = (int(v) for v in (cam.image_height, cam.image_width))  # the client's numbers: check them
            if not (1 <= h <= 8192 and 1 <= w <= 8192):
                raise RuntimeError(f"the tab's canvas size {w}×{h} is not one that can be rendered")
            img = self.client.get_render(height=h, width=w, transport_format="png", timeout=10.0)
        except (TimeoutError, RuntimeError, TypeError, ValueError, OverflowError) as e:
            self.client.add_notification("PNG export failed", str(e), color="red", auto_close_seconds=5.0)
            return
        self.last_png = img
        self.client.send_file_download("cigan-view.png", export.png_bytes(img), save_immediately=True)
