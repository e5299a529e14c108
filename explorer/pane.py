"""One map of a tab: the model it shows, loaded in the background, its planner under the tab's protocol
(`explorer.map_planner`), and everything drawn for it (cluster maps, transition graph, data points, latent view,
imagined observations, plan, title) and said of it in the panel. Every method but the background callbacks runs
under the tab's state lock.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

import numpy as np

from cigan.errors import CiganError
from cigan.names import DATA_REFERENCES
from explorer import pointer, scene
from explorer.colouring import colour_points, palette
from explorer.derived import ModelViews
from explorer.graph import extract_edges, transition_graph
from explorer.layout import LATENT_HALF
from explorer.map_planner import MapPlanner
from explorer.panel import DATA_REFERENCE_DECODING, decoding_line, method_block, waypoint_source
from explorer.training import LIVE_PREFIX

if TYPE_CHECKING:
    from explorer.view import ClientView


class MapPane:
    """Map `i` of one tab (0: left, 1: right); its method is `tab.state.methods[i]`."""

    def __init__(self, tab: "ClientView", i: int) -> None:
        self.tab, self.i = tab, i
        self.views: ModelViews | None = None
        """The drawn model's cluster maps and latent view; None while it loads."""
        self.note = ""
        """"loading …" or an error while its model is not drawn."""
        self.planner = MapPlanner(self)
        """Its planner under the tab's protocol."""
        self.node_states = np.zeros(0, int)
        """The abstract state of each latent node drawn (by instance index)."""
        self.layers: list = []
        """One scene frame per key layer of the domain."""
        self.title = None
        """The label above the map: method name and verdict."""

    @property
    def method(self) -> str:
        return self.tab.state.methods[self.i]

    @property
    def plan(self):
        """This map's plan of the tab's start and goal, if any."""
        return next((p for p in self.tab.state.plans if p.method == self.method), None)

    # ------------------------------------------------------------------ the model shown
    def request(self) -> None:
        """Load the map's model in the background and draw it when ready (a training run's from its snapshot)."""
        tab, method, domain_name = self.tab, self.method, self.tab.state.domain_name
        if method.startswith(LIVE_PREFIX):
            tab.training.show(self)
            return
        self.note = f"loading {tab.registry.label(method, domain_name)} …"
        try:
            fut = tab.registry.request(domain_name, method)
        except RuntimeError:  # the server is shutting down
            return
        args = (method, domain_name, tab.generation, fut)
        if fut.done():
            self._ready(*args)
        else:
            fut.add_done_callback(lambda _f: threading.Thread(target=self._ready, args=args, daemon=True).start())

    def _ready(self, method: str, domain_name: str, gen: int, fut) -> None:
        tab, reg = self.tab, self.tab.registry
        try:
            model = fut.result()
            views = tab.app.views.get(reg.domain(domain_name), method, model, reg.sample(domain_name))
        except Exception as e:  # noqa: BLE001 -- any failure to load is shown on the map, never a dead tab
            why = str(e) if isinstance(e, CiganError) else f"{type(e).__name__}: {e}"
            with tab.state.lock:
                if gen == tab.generation and self.method == method:
                    self.note = f"could not load: {why}"
                    tab.update_panel()
            return
        with tab.state.lock:
            if tab.closed or gen != tab.generation or self.method != method:
                return  # the tab closed or moved on while this model loaded
            self.show(views)

    def show(self, views: ModelViews) -> None:
        """Draw `views` on this map, with its planner for the tab's protocol (and plan, when a goal is set)."""
        self.views, self.note = views, ""
        self.planner.request()
        if self.tab.state.goal is not None:
            self.tab.plan()
        self.draw_model()
        self.tab.update_panel()

    def empty(self, note: str) -> None:
        """No model on this map, and `note` says why."""
        self.views, self.note = None, note
        self.planner.forget()
        self.tab.update_panel()

    def unload(self) -> None:
        """Forget the model shown and remove what was drawn of it (the plan is redrawn by the caller)."""
        self.views = None
        self.planner.forget()
        sc, i = self.tab.client.scene, self.i
        sc.remove_by_name(scene.names.latent(i))
        for name in (scene.names.graph(i), scene.names.data(i), scene.names.imagined(i)):
            sc.remove_by_name(name)
        for li in range(len(self.tab.layout.layers)):
            sc.remove_by_name(f"{scene.names.layer(i, li)}/clusters")

    def planning_model(self):
        """The map's planner with the tab's choices; None while there is none."""
        return self.planner.model()

    @property
    def generative(self) -> bool:
        return self.views is not None and self.views.model.FAMILY == "generative"

    @property
    def imagines(self) -> bool:
        """A Causal InfoGAN under the imagined protocol (it plans through hallucinated observations)."""
        return self.tab.state.protocol == "imagined" and self.generative

    # ------------------------------------------------------------------ drawing
    def draw_model(self) -> None:
        """Everything of the model: cluster maps, graph, data, latent view, imagined observations, plan."""
        tab, v, i = self.tab, self.views, self.i
        if v is None or tab.closed:
            return
        s, sc, lay = tab.state, tab.client.scene, tab.layout
        with tab.client.atomic():
            for li, image in enumerate(v.cluster_images):  # none for a method without abstract states
                scene.draw_cluster_map(sc, lay, i, li, image, s.show_cluster_map)
            self.draw_graph()
            lv = v.latent
            colours = colour_points(s.colour_by, lv.obs, lv.states, v.n_states, tab.domain.key_scale)
            scene.draw_data(sc, lay, i, lv.obs, colours, s.show_data)
            g = self._shown_graph()
            edges = None if g is None else extract_edges(g.transition, g.epsilon)
            title = (f"{tab.label(self.method)}: latent view (PCA)" if v.abstract else
                     f"{tab.label(self.method)}: no latent space (PCA of the observations)")
            handle, self.node_states = scene.draw_latent(sc, lay, i, lv.points, colours, lv.nodes,
                                                         palette(max(v.n_states, 1)), edges, s.show_graph, title)
            if handle is not None:
                pointer.on_node_click(handle, lambda click: tab.app.queue(tab.client.client_id, tab, tab.on_node,
                                                                          i, click))
            self.draw_imagined()
            self.draw_plan()

    def _shown_graph(self):
        """The transition graph drawn: the planning model's (the tab's ε); none for the imagined protocol's Causal
        InfoGAN (it plans without one) or a method without abstract states."""
        v, s = self.views, self.tab.state
        if v is None or not v.abstract or self.imagines:
            return None
        model = self.planning_model()
        if model is None:  # the planner is still being made: the fitted model's graph, at the tab's ε
            model = self.tab.registry.with_planning(v.model, s.domain_name, self.method, epsilon=s.epsilon)
        return transition_graph(model)

    def draw_imagined(self) -> None:
        """The hallucinated observations of an imagined Causal InfoGAN, faintly; removed otherwise."""
        h = getattr(self.planning_model(), "hallucinated_", None) if self.imagines else None
        scene.draw_imagined(self.tab.client.scene, self.tab.layout, self.i, None if h is None else h.nodes)

    def draw_graph(self) -> None:
        v, g, sc = self.views, self._shown_graph(), self.tab.client.scene
        if v is None:
            return
        if g is None:
            sc.remove_by_name(scene.names.graph(self.i))
            sc.remove_by_name(f"{scene.names.latent(self.i)}/edges")
            return
        edges = extract_edges(g.transition, g.epsilon)
        scene.draw_map_graph(sc, self.tab.layout, self.i, v.centres, edges, self.tab.state.show_graph)
        if len(v.latent.nodes):
            o = self.tab.layout.latent_origin(self.i)
            scene.draw_edges(sc, f"{scene.names.latent(self.i)}/edges", o + LATENT_HALF * v.latent.nodes, edges,
                             self.tab.state.show_graph)

    def draw_plan(self) -> None:
        """The start, goal and plan on the map, and the plan's path through the latent view."""
        s, p, v, sc = self.tab.state, self.plan, self.views, self.tab.client.scene
        wps = None if p is None else p.waypoints
        scene.draw_plan(sc, self.tab.layout, self.i, s.start, s.goal, wps, p is not None and p.verdict.feasible)
        if v is not None:
            pts = [q for q in (s.start, s.goal) if q is not None]
            ends = v.latent.project(np.stack(pts)) if pts else None
            if ends is not None and len(ends) == 1:
                ends = np.concatenate([ends, np.full((1, 3), np.nan)])
            scene.draw_latent_path(sc, self.tab.layout, self.i, v.latent.nodes, None if p is None else p.states,
                                   p is not None and p.verdict.feasible, ends)

    def show_layers(self, key_layer: bool) -> None:
        """The first layer always; the key layer when asked."""
        for li, f in enumerate(self.layers):
            f.visible = li == 0 or key_layer

    def node_observation(self, click: pointer.NodeClick) -> np.ndarray | None:
        """The training point of the clicked latent node's state nearest its centre (None: not a node drawn)."""
        v = self.views
        if v is None or click.instance is None or click.instance >= len(self.node_states):
            return None
        state_id = int(self.node_states[click.instance])
        members = np.flatnonzero(np.asarray(v.latent.states) == state_id)
        if len(members) == 0:
            return None
        pts = v.latent.obs[members]
        centre = v.centres[state_id] if np.isfinite(v.centres[state_id]).all() else pts.mean(axis=0)
        return pts[np.argmin(((pts - centre) ** 2).sum(axis=1))]

    # ------------------------------------------------------------------ its words (panel block and title)
    def panel_block(self) -> str:
        """The map's block of the panel's results: method, score, note or plan, how it plans."""
        m, note = self.method, "" if self.note else self.planner.note
        return method_block(self.tab.label(m), self.tab.registry.score(self.tab.state.domain_name, m), self.note,
                            self.plan, self.decoding(), live=m.startswith(LIVE_PREFIX), note=note)

    def update_title(self) -> None:
        """The label above the map: method name and verdict (text updated, never re-created)."""
        plan = self.plan
        state = self.note or ("" if plan is None else plan.headline) or self._title_note()
        text = self.tab.label(self.method) + (f": {state}" if state else "")
        if self.title is not None and self.title.text != text:
            self.title.text = text

    def _title_note(self) -> str:
        """The word above the map when it does not plan under the tab's protocol."""
        p = self.planner
        if self.views is None or p.base is not None or not p.note:
            return ""
        return "preparing …" if p.pending else f"cannot plan ({self.tab.state.protocol} protocol)"

    def decoding(self) -> str:
        """How the map plans under the tab's protocol, in one line."""
        if self.views is None:
            return ""
        if self.method in DATA_REFERENCES:
            return DATA_REFERENCE_DECODING
        return decoding_line(self.tab.state.protocol, self.planning_model(), generative=self.generative,
                             imagines=self.imagines, pending=self.planner.pending)

    def source(self) -> str:
        """Where the map's waypoints come from (the verdict line's label)."""
        imagines = self.imagines
        return waypoint_source(self.method, None if imagines else self.planning_model(), imagines=imagines)
