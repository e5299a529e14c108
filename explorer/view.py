"""One browser tab: its panel and its own scene (client-scoped nodes), glued to the plain-Python logic.

Everything a tab shows is drawn into `client.scene`, so tabs never see each other's clicks, plans or choices.
The tab composes two map panes (`explorer.pane.MapPane`: each map's model, planner and drawing) and its live
training (`explorer.live.LiveTraining`); the panel's controls (`explorer.controls`) change the tab's state and call
`refresh`, which redraws what depends on the change. Models load in the background; a map shows "loading" until
its model is ready, then draws itself (and plans the current start and goal if there are any).
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from contextlib import contextmanager
from typing import TYPE_CHECKING

import viser

from explorer import controls, pointer, scene
from explorer.colouring import legend
from explorer.layout import CameraPreset, MapLayout, pickable_layers
from explorer.live import LiveTraining
from explorer.observer import TabObserver
from explorer.pane import MapPane
from explorer.panel import build_panel, results_markdown
from explorer.catalogue import CIGAN_PREFIX
from explorer.session import TabState, plan_all
from explorer.training import LIVE_PREFIX

if TYPE_CHECKING:
    from explorer.app import Explorer


class ClientView:
    def __init__(self, app: "Explorer", client: viser.ClientHandle, state: TabState) -> None:
        self.app, self.client, self.state = app, client, state
        self.registry = app.registry
        self.layout: MapLayout | None = None
        self.panes = [MapPane(self, 0), MapPane(self, 1)]
        """The left and right maps."""
        self.training = LiveTraining(self)
        self.observer: TabObserver = TabObserver()
        """Told when a goal is answered, a PNG rendered, a snapshot drawn (`explorer.testing.record`)."""
        self.gui_guard = None
        """The `explorer.security.GuiGuard` validating this tab's panel values (set by the app)."""
        self.generation = 0
        """Counts the tab's domain loads: a model or planner that arrives for an older one draws nothing."""
        self._muted = False
        self.closed = False
        """Set when the tab disconnects: late model-ready callbacks then draw nothing."""
        s = state
        self.panel = build_panel(client.gui, domains=self.registry.domain_names, domain=s.domain_name,
                                 methods=self.registry.methods(s.domain_name), labels=self._labels(),
                                 chosen=s.methods, epsilon=0.05 if s.epsilon is None else s.epsilon,
                                 protocol=s.protocol)
        controls.wire(self)
        self.refresh("opened")

    # ------------------------------------------------------------------ the one redraw entry
    REFRESH: dict[str, tuple[str, ...]] = {
        "opened": ("layout", "load", "panel"),
        "domain": ("pickers", "layout", "load", "panel", "camera"),
        "method": ("unload", "plans", "load", "panel"),  # the map(s) whose method changed
        "protocol": ("controls", "planners", "plan", "graphs", "imagined", "plans", "panel"),
        "epsilon": ("plan", "graphs", "plans", "panel"),  # ε shapes the abstract graphs and so the plans
        "decoding": ("plan", "plans", "panel"),  # the decoder and best-of-K change the waypoints, not the maps
        "display": ("layers", "plan", "models", "panel"),  # colours, layers, toggles: every map redrawn
        "cleared": ("plans", "panel"),  # start and goal gone
    }
    """What each change of the tab's state redraws, in this order: "pickers" sets the method pickers to the state's
    methods, "layout" lays out the domain afresh (both maps emptied, start and goal cleared), "controls" enables
    the decoding controls the protocol uses, "unload" drops what the maps showed, "layers" shows or hides the key
    layers, "planners" asks for the maps' planners under the protocol, "plan" re-plans both maps (when a goal is
    set), "models" / "graphs" / "imagined" / "plans" redraw that part of the maps, "load" loads the maps' models,
    "panel" updates the panel's text and the titles, "camera" moves to the domain's default view."""

    def refresh(self, changed: str, maps: Iterable[int] = (0, 1)) -> None:
        """Redraw what depends on `changed` (a key of REFRESH) on `maps`, under the tab's lock; the controls change
        the state and call this."""
        steps, s, panes = self.REFRESH[changed], self.state, [self.panes[i] for i in maps]
        with s.lock:
            if "pickers" in steps:
                self.set_picker_options(values=dict(enumerate(s.methods)))
            if "layout" in steps:
                self._lay_out()
            if "controls" in steps:
                self._set_decoding_controls()
            if "unload" in steps:
                for p in panes:
                    p.unload()
                s.plans = [q for q in s.plans if q.method in s.methods]
            if "layers" in steps:
                for p in panes:
                    p.show_layers(s.show_key_layer)
            if "planners" in steps:
                for p in panes:
                    p.planner.request()
            if "plan" in steps and s.goal is not None:
                self.plan()
            if "models" in steps:  # a whole map: not in one atomic batch (it may be large)
                for p in panes:
                    p.draw_model()
            if {"graphs", "imagined", "plans"} & set(steps):
                with self.client.atomic():
                    for p in panes:
                        if "graphs" in steps:
                            p.draw_graph()
                        if "imagined" in steps:
                            p.draw_imagined()
                        if "plans" in steps:
                            p.draw_plan()
            if "load" in steps:
                for p in panes:
                    p.request()
            if "panel" in steps:
                self.update_panel()
            if "camera" in steps:
                self.set_camera(self.layout.default_camera())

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

    @property
    def loaded(self) -> bool:
        """Every map shows its model."""
        return all(p.views is not None for p in self.panes)

    def _labels(self) -> dict[str, str]:
        d = self.state.domain_name
        return {m: self.registry.label(m, d) for m in self.registry.methods(d)}

    def label(self, method: str) -> str:
        """What the panel calls a method: the registry's label, or the live model of this tab's training run."""
        if method.startswith(LIVE_PREFIX):
            return self.training.label()
        return self.registry.label(method, self.state.domain_name)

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

    def _lay_out(self) -> None:
        """A new layout for the tab's domain: both maps emptied, their frames, walls and titles drawn afresh."""
        self.generation += 1
        self.layout = MapLayout(self.domain)
        sc = self.client.scene
        for p in self.panes:
            p.views = None
            p.planner.forget()
            sc.remove_by_name(scene.names.map(p.i))
            sc.remove_by_name(scene.names.latent(p.i))
        self._set_decoding_controls()
        for p in self.panes:
            p.layers = [sc.add_frame(scene.names.layer(p.i, li), show_axes=False)
                        for li in range(len(self.layout.layers))]
        for p in self.panes:
            scene.draw_domain(sc, self.layout, p.i)
        for p in self.panes:
            p.title = scene.draw_title(sc, self.layout, p.i, "")
        self.state.clear()
        keyed = len(self.layout.layers) > 1
        self.panel.show_key_layer.visible = keyed
        self.panel.click_layer.visible = keyed
        self.update_notice()

    def update_notice(self) -> None:
        """Say so when the domain has no Causal InfoGAN to show (the maps then fall back to two baselines)."""
        d = self.state.domain_name
        has = any(m.startswith(CIGAN_PREFIX) for m in self.registry.methods(d))
        shown = " beside ".join(self.label(m) for m in self.state.methods)
        text = "" if has else (f"_No pretrained Causal InfoGAN for **{d}** yet (none in `assets/models` or "
                               f"`--runs`): showing {shown}. Train one under **Train Causal InfoGAN**; it joins "
                               "the method pickers when done._")
        self.panel.notice.content = text
        self.panel.notice.visible = bool(text)

    def _set_decoding_controls(self) -> None:
        """Causal InfoGAN's decoder and best-of-K decode the data graph's plans; the imagined protocol's plans
        are the hallucinated graph's own, so the two controls are disabled there (and refuse values)."""
        off = self.state.protocol == "imagined"
        self.panel.decoder.disabled = off
        self.panel.best_of_k.disabled = off

    def set_picker_options(self, extra: list[str] = (), values: dict[int, str] | None = None) -> None:
        """Method dropdowns: the registry's methods (+ extra); map i's set to values[i]; callbacks muted."""
        options = self.registry.methods(self.state.domain_name) + list(extra)
        values = values or {}
        with self.muted():
            for i, dd in enumerate(self.panel.methods):
                value = values.get(i, dd.value)
                dd.options = options
                dd.value = value if value in options else options[0]

    def update_panel(self) -> None:
        """The panel's status, results and legend, and the titles above the maps."""
        s = self.state
        blocks = [p.panel_block() for p in self.panes]
        with self.client.atomic():
            for p in self.panes:
                p.update_title()
            self.panel.status.content = s.message
            self.panel.results.content = results_markdown(blocks)
            k = [p.views.n_states for p in self.panes if p.views is not None]
            self.panel.legend.content = legend(s.colour_by, k[0] if k else 0)

    # ------------------------------------------------------------------ planning and clicks
    def plan(self) -> None:
        """Plan the tab's start and goal with every map's planner (caller holds the state lock)."""
        s = self.state
        for p in self.panes:
            p.planner.start_deferred()
        for p in self.panes:
            p.planner.wait()
        ready = [(p.method, self.label(p.method), p.planning_model(), p.source()) for p in self.panes]
        seen, unique, sources = set(), [], {}
        for m, label, model, source in ready:
            if model is not None and m not in seen:
                seen.add(m)
                unique.append((m, label, model))
                sources[m] = source
        s.plans = plan_all(self.domain, unique, s.start, s.goal) if unique else []
        for p in s.plans:
            p.source = sources[p.method]

    def planner_ready(self, pane: MapPane) -> None:
        """`pane`'s planner was made in the background: plan with it, draw its graph, every map's plan."""
        if self.state.goal is not None:
            self.plan()
        with self.client.atomic():
            pane.draw_graph()
            pane.draw_imagined()
            for p in self.panes:
                p.draw_plan()
        self.update_panel()

    def _after_click(self, outcome) -> None:
        if outcome.kind in ("start", "goal"):
            for p in self.panes:  # made while the user picks a goal
                p.planner.start_deferred()
            if outcome.kind == "goal":
                self.plan()
            with self.client.atomic():
                for p in self.panes:
                    p.draw_plan()
        self.update_panel()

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
                self.observer.goal_answered(1000 * (time.perf_counter() - t0))

    def on_node(self, i: int, click: pointer.NodeClick) -> None:
        """A latent node was clicked: take the training point of that state nearest its centre as start/goal."""
        with self.state.lock:
            obs = self.panes[i].node_observation(click)
            if obs is not None:
                self._after_click(self.state.select(self.domain, obs, i))
