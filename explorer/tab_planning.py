"""One tab's planning: the clicks that set its start and goal (on a map, or on a latent node), and the plan of
them with every map's planner, redrawn on both maps. Every method but `on_ray` and `on_node` runs under the tab's
state lock, which those two take.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from explorer import pointer
from explorer.layout import pickable_layers
from explorer.session import plan_all

if TYPE_CHECKING:
    from explorer.pane import MapPane
    from explorer.view import ClientView


class TabPlanning:
    """The start, goal and plans of tab `view` (kept in `view.state`)."""

    def __init__(self, view: "ClientView") -> None:
        self.view = view

    def plan(self) -> None:
        """Plan the tab's start and goal with every map's planner (caller holds the state lock)."""
        view = self.view
        s = view.state
        for p in view.panes:
            p.planner.start_deferred()
        for p in view.panes:
            p.planner.wait()
        ready = [(p.method, view.label(p.method), p.planning_model(), p.source()) for p in view.panes]
        seen, unique, sources = set(), [], {}
        for m, label, model, source in ready:
            if model is not None and m not in seen:
                seen.add(m)
                unique.append((m, label, model))
                sources[m] = source
        s.plans = plan_all(view.domain, unique, s.start, s.goal) if unique else []
        for p in s.plans:
            p.source = sources[p.method]

    def planner_ready(self, pane: "MapPane") -> None:
        """`pane`'s planner was made in the background: plan with it, draw its graph, every map's plan."""
        view = self.view
        if view.state.goal is not None:
            self.plan()
        with view.client.atomic():
            pane.drawing.draw_graph()
            pane.drawing.draw_imagined()
            for p in view.panes:
                p.drawing.draw_plan()
        view.panel_view.update()

    def _after_click(self, outcome) -> None:
        view = self.view
        if outcome.kind in ("start", "goal"):
            for p in view.panes:  # made while the user picks a goal
                p.planner.start_deferred()
            if outcome.kind == "start":  # what a plan from it can reuse, before the goal click
                for p in view.panes:
                    model = p.planning_model()
                    if model is not None:
                        model.prepare_start(view.state.start)
            if outcome.kind == "goal":
                self.plan()
            with view.client.atomic():
                for p in view.panes:
                    p.drawing.draw_plan()
        view.panel_view.update()

    def on_ray(self, ray: pointer.Ray) -> None:
        """A click on the maps: the start, or the goal (planned, drawn, and told to the tab's observer)."""
        view = self.view
        t0 = time.perf_counter()
        with view.state.lock:
            if view.layout is None:
                view.observer.clicked("ignored")
                return
            layers = pickable_layers(len(view.layout.layers), view.state.show_key_layer, view.state.click_layer)
            outcome = view.state.click(view.domain, view.layout.pick(ray.origin, ray.direction, layers))
            if outcome.kind == "ignored":
                view.observer.clicked("ignored")
                return
            self._after_click(outcome)
            if outcome.kind == "goal":
                view.client.flush()
                view.observer.goal_answered(1000 * (time.perf_counter() - t0))
            view.observer.clicked(outcome.kind)

    def on_node(self, i: int, click: pointer.NodeClick) -> None:
        """A latent node was clicked: take the training point of that state nearest its centre as start/goal."""
        view = self.view
        with view.state.lock:
            obs = view.panes[i].drawing.node_observation(click)
            if obs is not None:
                self._after_click(view.state.select(view.domain, obs, i))
