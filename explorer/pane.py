"""One map of a tab: the model it shows, loaded in the background, its planner under the tab's protocol
(`explorer.map_planner`), what is drawn for it (`explorer.pane_drawing`: cluster maps, transition graph, data
points, latent view, imagined observations, plan, title) and what is said of it in the panel. Every method but the
background callbacks runs under the tab's state lock.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

from cigan.errors import CiganError
from cigan.names import DATA_REFERENCES
from explorer.derived import ModelViews
from explorer.map_planner import MapPlanner
from explorer.pane_drawing import PaneDrawing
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
        self.drawing = PaneDrawing(self)
        """What it draws in the tab's scene."""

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
        reg = tab.registry
        known = reg.requested(domain_name, method)
        if known is None or not known.done():
            # drawn at once from disk while the model loads (explorer.saved_views), and planned with once loaded;
            # drawn before the load is asked for, which holds the interpreter's lock for a second (torch)
            try:
                saved = tab.app.views.saved(reg.domain(domain_name), reg.views_key(domain_name, method),
                                            reg.sample(domain_name))
            except CiganError:
                saved = None
            if saved is not None:
                self.show(saved)
                self.note = f"loading {reg.label(method, domain_name)} to plan …"
                self.drawing.update_title()
        try:
            fut = reg.request(domain_name, method)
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
            views = tab.app.views.get(reg.domain(domain_name), method, model, reg.sample(domain_name),
                                      reg.views_key(domain_name, method))
        except Exception as e:  # noqa: BLE001 -- any failure to load is shown on the map, never a dead tab
            why = str(e) if isinstance(e, CiganError) else f"{type(e).__name__}: {e}"
            with tab.state.lock:
                if gen == tab.generation and self.method == method:
                    if self.views is not None and self.views.model is None:
                        self.unload()  # the saved views stood for a model that did not load
                    self.note = f"could not load: {why}"
                    tab.panel_view.update()
            return
        with tab.state.lock:
            if tab.closed or gen != tab.generation or self.method != method:
                return  # the tab closed or moved on while this model loaded
            self.show(views)

    def show(self, views: ModelViews) -> None:
        """Draw `views` on this map, with its planner for the tab's protocol (and plan, when a goal is set); views
        without a model (saved ones, while it loads) are drawn and not planned with."""
        self.views, self.note = views, ""
        self.planner.request()
        if self.tab.state.goal is not None:
            self.tab.planning.plan()
        self.drawing.draw_model()
        self.tab.panel_view.update()

    def empty(self, note: str) -> None:
        """No model on this map, and `note` says why."""
        self.views, self.note = None, note
        self.planner.forget()
        self.tab.panel_view.update()

    def unload(self) -> None:
        """Forget the model shown and remove what was drawn of it (the plan is redrawn by the caller)."""
        self.views = None
        self.planner.forget()
        self.drawing.remove_model()

    def planning_model(self):
        """The map's planner with the tab's choices; None while there is none."""
        return self.planner.model()

    @property
    def generative(self) -> bool:
        return self.views is not None and self.views.family == "generative"

    @property
    def imagines(self) -> bool:
        """A Causal InfoGAN under the imagined protocol (it plans through hallucinated observations)."""
        return self.tab.state.protocol == "imagined" and self.generative

    # ------------------------------------------------------------------ its words (panel block and title)
    def panel_block(self) -> str:
        """The map's block of the panel's results: method, score, note or plan, how it plans."""
        m, note = self.method, "" if self.note else self.planner.note
        return method_block(self.tab.label(m), self.tab.registry.score(self.tab.state.domain_name, m), self.note,
                            self.plan, self.decoding(), live=m.startswith(LIVE_PREFIX), note=note)

    def title_text(self) -> str:
        """The label above the map: method name and verdict (or why it has none)."""
        plan = self.plan
        state = self.note or ("" if plan is None else plan.headline) or self._title_note()
        return self.tab.label(self.method) + (f": {state}" if state else "")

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
