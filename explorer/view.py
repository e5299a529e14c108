"""One browser tab: its panel and its own scene (client-scoped nodes), glued to the plain-Python logic.

Everything a tab shows is drawn into `client.scene`, so tabs never see each other's clicks, plans or choices.
The tab composes two map panes (`explorer.pane.MapPane`: each map's model, planner and drawing), what its panel
shows (`explorer.panel_view.PanelView`), its clicks and plans (`explorer.tab_planning.TabPlanning`) and its live
training (`explorer.live.LiveTraining`); the panel's controls (`explorer.controls`) change the tab's state and call
`refresh`, which redraws what depends on the change. Models load in the background; a map shows "loading" until
its model is ready, then draws itself (and plans the current start and goal if there are any).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import viser

from explorer import controls, pointer, scene
from explorer.layout import CameraPreset, MapLayout
from explorer.live import LiveTraining
from explorer.observer import TabObserver
from explorer.pane import MapPane
from explorer.panel import build_panel
from explorer.panel_view import PanelView
from explorer.security import REJECTED
from explorer.session import TabState
from explorer.tab_planning import TabPlanning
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
        self.planning = TabPlanning(self)
        """Its clicks and plans."""
        self.panel_view = PanelView(self)
        """What its panel shows and offers."""
        self.observer: TabObserver = TabObserver()
        """Told when a goal is answered, a PNG rendered, a snapshot drawn (`explorer.testing.record`)."""
        self.gui_guard = None
        """The `explorer.security.GuiGuard` validating this tab's panel values (set by the app)."""
        self.generation = 0
        """Counts the tab's domain loads: a model or planner that arrives for an older one draws nothing."""
        self.closed = False
        """Set when the tab disconnects: late model-ready callbacks then draw nothing."""
        s = state
        self.panel = build_panel(client.gui, domains=self.registry.domain_names, domain=s.domain_name,
                                 methods=self.registry.methods(s.domain_name), labels=self.panel_view.labels(),
                                 chosen=s.methods, epsilon=0.05 if s.epsilon is None else s.epsilon,
                                 protocol=s.protocol)
        controls.wire(self)

    def open(self) -> None:
        """Lay out and draw the tab (its maps, from saved views where there are some: `explorer.saved_views`).
        Called once the app has registered the tab, so that a click on what is drawn finds it."""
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
                self.panel_view.set_picker_options(values=dict(enumerate(s.methods)))
            if "layout" in steps:
                self._lay_out()
            if "controls" in steps:
                self.panel_view.set_decoding_controls()
            if "unload" in steps:
                for p in panes:
                    p.unload()
                s.plans = [q for q in s.plans if q.method in s.methods]
            if "layers" in steps:
                for p in panes:
                    p.drawing.show_layers(s.show_key_layer)
            if "planners" in steps:
                for p in panes:
                    p.planner.request()
            if "plan" in steps and s.goal is not None:
                self.planning.plan()
            if "models" in steps:  # a whole map: not in one atomic batch (it may be large)
                for p in panes:
                    p.drawing.draw_model()
            if {"graphs", "imagined", "plans"} & set(steps):
                with self.client.atomic():
                    for p in panes:
                        if "graphs" in steps:
                            p.drawing.draw_graph()
                        if "imagined" in steps:
                            p.drawing.draw_imagined()
                        if "plans" in steps:
                            p.drawing.draw_plan()
            if "load" in steps:
                for p in panes:
                    p.request()
            if "panel" in steps:
                self.panel_view.update()
            if "camera" in steps:
                self.set_camera(self.layout.default_camera())

    # ------------------------------------------------------------------ helpers
    @property
    def domain(self):
        return self.registry.domain(self.state.domain_name)

    @property
    def loaded(self) -> bool:
        """Every map shows its model (not only its saved views: `explorer.saved_views`), drawn: read under the
        tab's lock, which a map holds from taking its views until it has drawn them (`MapPane.show`)."""
        with self.state.lock:
            return all(p.views is not None and p.views.model is not None for p in self.panes)

    def label(self, method: str) -> str:
        """What the panel calls a method: the registry's label, or the live model of this tab's training run."""
        if method.startswith(LIVE_PREFIX):
            return self.training.label()
        return self.registry.label(method, self.state.domain_name)

    def show_rejected(self, text: str) -> None:
        """A value this tab sent was not one the server offered: say so (`PanelView.show_rejected`)."""
        self.panel_view.show_rejected(text)

    def on_ray(self, ray: pointer.Ray) -> None:
        """A click on the maps (`TabPlanning.on_ray`)."""
        self.planning.on_ray(ray)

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
        self.panel_view.set_decoding_controls()
        for p in self.panes:
            p.drawing.layers = [sc.add_frame(scene.names.layer(p.i, li), show_axes=False)
                                for li in range(len(self.layout.layers))]
        for p in self.panes:
            scene.draw_domain(sc, self.layout, p.i)
        for p in self.panes:
            p.drawing.title = scene.draw_title(sc, self.layout, p.i, "")
        rejected = self.state.message if self.state.message.lstrip("*").startswith(REJECTED) else None
        self.state.clear()
        if rejected is not None:  # a value refused while the maps were drawn (the tab's first draw) is still news
            self.state.message = rejected
        keyed = len(self.layout.layers) > 1
        self.panel.show_key_layer.visible = keyed
        self.panel.click_layer.visible = keyed
        self.panel_view.update_notice()
