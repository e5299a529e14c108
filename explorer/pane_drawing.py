"""What one map of a tab draws in the tab's scene: its key layers, the model's cluster maps, transition graph, data
points and latent view, the imagined observations, the plan, and the title above it; and which training point a
click on a latent node picks. What is drawn is read from the map's `explorer.pane.MapPane` and the tab's state;
every method runs under the tab's state lock.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from explorer import pointer, scene
from explorer.colouring import colour_points, palette
from explorer.graph import extract_edges, transition_graph
from explorer.layout import LATENT_HALF

if TYPE_CHECKING:
    from explorer.pane import MapPane


class PaneDrawing:
    """The scene nodes of map `pane` (names from `explorer.scene.names`)."""

    def __init__(self, pane: "MapPane") -> None:
        self.pane = pane
        self.node_states = np.zeros(0, int)
        """The abstract state of each latent node drawn (by instance index)."""
        self.layers: list = []
        """One scene frame per key layer of the domain."""
        self.title = None
        """The label above the map: method name and verdict."""

    def remove_model(self) -> None:
        """Remove what was drawn of the map's model (its latent view, graph, data, imagined observations, cluster
        maps)."""
        tab, i = self.pane.tab, self.pane.i
        sc = tab.client.scene
        sc.remove_by_name(scene.names.latent(i))
        for name in (scene.names.graph(i), scene.names.data(i), scene.names.imagined(i)):
            sc.remove_by_name(name)
        for li in range(len(tab.layout.layers)):
            sc.remove_by_name(f"{scene.names.layer(i, li)}/clusters")

    def draw_model(self) -> None:
        """Everything of the model: cluster maps, graph, data, latent view, imagined observations, plan."""
        pane = self.pane
        tab, v, i = pane.tab, pane.views, pane.i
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
            title = (f"{tab.label(pane.method)}: latent view (PCA)" if v.abstract else
                     f"{tab.label(pane.method)}: no latent space (PCA of the observations)")
            handle, self.node_states = scene.draw_latent(sc, lay, i, lv.points, colours, lv.nodes,
                                                         palette(max(v.n_states, 1)), edges, s.show_graph, title)
            if handle is not None:
                pointer.on_node_click(handle, lambda click: tab.app.queue(tab.client.client_id, tab,
                                                                          tab.planning.on_node, i, click))
            self.draw_imagined()
            self.draw_plan()

    def _shown_graph(self):
        """The transition graph drawn: the planning model's (the tab's ε); none for the imagined protocol's Causal
        InfoGAN (it plans without one) or a method without abstract states."""
        pane = self.pane
        v, s = pane.views, pane.tab.state
        if v is None or not v.abstract or pane.imagines:
            return None
        model = pane.planning_model()
        if model is None and v.model is None:  # saved views, the model still loading: its saved graph
            return v.fitted_graph(s.epsilon)
        if model is None:  # the planner is still being made: the fitted model's graph, at the tab's ε
            model = pane.tab.registry.with_planning(v.model, s.domain_name, pane.method, epsilon=s.epsilon)
        return transition_graph(model)

    def draw_imagined(self) -> None:
        """The hallucinated observations of an imagined Causal InfoGAN, faintly; removed otherwise."""
        pane = self.pane
        h = getattr(pane.planning_model(), "hallucinated_", None) if pane.imagines else None
        scene.draw_imagined(pane.tab.client.scene, pane.tab.layout, pane.i, None if h is None else h.nodes)

    def draw_graph(self) -> None:
        pane = self.pane
        tab, i = pane.tab, pane.i
        v, g, sc = pane.views, self._shown_graph(), tab.client.scene
        if v is None:
            return
        if g is None:
            sc.remove_by_name(scene.names.graph(i))
            sc.remove_by_name(f"{scene.names.latent(i)}/edges")
            return
        edges = extract_edges(g.transition, g.epsilon)
        scene.draw_map_graph(sc, tab.layout, i, v.centres, edges, tab.state.show_graph)
        if len(v.latent.nodes):
            o = tab.layout.latent_origin(i)
            scene.draw_edges(sc, f"{scene.names.latent(i)}/edges", o + LATENT_HALF * v.latent.nodes, edges,
                             tab.state.show_graph)

    def draw_plan(self) -> None:
        """The start, goal and plan on the map, and the plan's path through the latent view."""
        pane = self.pane
        tab, i = pane.tab, pane.i
        s, p, v, sc = tab.state, pane.plan, pane.views, tab.client.scene
        wps = None if p is None else p.waypoints
        scene.draw_plan(sc, tab.layout, i, s.start, s.goal, wps, p is not None and p.verdict.feasible)
        if v is not None and v.latent.model is not None:  # saved views cannot project a click (no encoder yet)
            pts = [q for q in (s.start, s.goal) if q is not None]
            ends = v.latent.project(np.stack(pts)) if pts else None
            if ends is not None and len(ends) == 1:
                ends = np.concatenate([ends, np.full((1, 3), np.nan)])
            scene.draw_latent_path(sc, tab.layout, i, v.latent.nodes, None if p is None else p.states,
                                   p is not None and p.verdict.feasible, ends)

    def show_layers(self, key_layer: bool) -> None:
        """The first layer always; the key layer when asked."""
        for li, f in enumerate(self.layers):
            f.visible = li == 0 or key_layer

    def update_title(self) -> None:
        """The label above the map: `MapPane.title_text` (text updated, never re-created)."""
        text = self.pane.title_text()
        if self.title is not None and self.title.text != text:
            self.title.text = text

    def node_observation(self, click: pointer.NodeClick) -> np.ndarray | None:
        """The training point of the clicked latent node's state nearest its centre (None: not a node drawn)."""
        v = self.pane.views
        if v is None or click.instance is None or click.instance >= len(self.node_states):
            return None
        state_id = int(self.node_states[click.instance])
        members = np.flatnonzero(np.asarray(v.latent.states) == state_id)
        if len(members) == 0:
            return None
        pts = v.latent.obs[members]
        centre = v.centres[state_id] if np.isfinite(v.centres[state_id]).all() else pts.mean(axis=0)
        return pts[np.argmin(((pts - centre) ** 2).sum(axis=1))]
