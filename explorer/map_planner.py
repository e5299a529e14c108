"""One map's planner under its tab's protocol: asked for when the map's model is drawn or the protocol changes,
made in the background where that takes time, and taken by the first goal click or when it is ready.

A map plans with its method's planner for the tab's protocol (`ModelRegistry.planner`), with the tab's ε, decoder
and best-of-K on top (`MapPlanner.model`). A planner made in the background (the imagined protocol's hallucinated
graph) leaves the map drawn with a note until it is ready; one that cannot exist (a checkpoint without a critic,
the replay graph imagined) leaves the note, and that map does not plan. Every method runs under the tab's state
lock.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

from cigan.errors import CiganError
from explorer.training import LIVE_PREFIX

if TYPE_CHECKING:
    from explorer.pane import MapPane

PLANNER_WAIT_S = 60.0
"""How long a goal click waits for a map's planner still being made (the baselines' routes decoder: ~2 s; a
temporal K-means refit: ~10 s)."""
IMAGINED_WAIT_S = 15.0
"""... and for an imagined planner: a checkpoint that holds its hallucinated graph (the shipped ones) is ready in
a few seconds, one that does not takes a minute or two — the map then says so and plans when it is ready."""


class MapPlanner:
    def __init__(self, pane: "MapPane") -> None:
        self.pane = pane
        self.base = None
        """The model the map's method plans with under the tab's protocol (before the tab's ε, decoder, K), or
        None while it is made or when there is none (`note` says why)."""
        self.note = ""
        """Why the map does not plan under the tab's protocol (being prepared, no critic, data only)."""
        self.pending = False
        """The planner is being made in the background (`future`)."""
        self.future = None
        self.deferred = False
        """The planner is made at the tab's first click (`start_deferred`)."""

    def forget(self) -> None:
        self.base, self.note, self.pending, self.future, self.deferred = None, "", False, None, False

    def model(self):
        """The planner with the tab's choices (ε; decoder and best-of-K for Causal InfoGAN in the data protocol);
        None while there is none."""
        pane = self.pane
        if self.base is None or pane.views is None:
            return None
        if pane.imagines:  # the hallucinated graph: ε, decoder and K do not enter
            return self.base
        s = pane.tab.state
        return pane.tab.registry.with_planning(self.base, s.domain_name, pane.method, epsilon=s.epsilon,
                                               decoder=s.decoder, n_samples=s.best_of_k)

    def request(self) -> None:
        """Ask for the map's planner under the tab's protocol."""
        pane = self.pane
        s, v = pane.tab.state, pane.views
        self.forget()
        if v is None or v.model is None:  # nothing to plan with yet (saved views drawn while the model loads)
            return
        method = pane.method
        if method.startswith(LIVE_PREFIX):  # a training snapshot: its critic is trained after the GAN
            if s.protocol == "imagined":
                self.note = ("a model in training has no trained critic yet: the imagined protocol plans with it "
                             "once training has ended")
            else:
                self.base = v.model
            return
        # the imagined graph starts at once (tens of seconds); a data-protocol planner made in the background (the
        # baselines' routes decoder) waits for the tab's first click, off the drawing of the maps
        fut = pane.tab.registry.planner(s.domain_name, method, v.model, s.protocol, start=pane.imagines)
        if fut is None:
            self.deferred = True
        else:
            self._take(fut, method, s.protocol)

    def start_deferred(self) -> None:
        """Start the planner if it waits for a click."""
        pane = self.pane
        if self.deferred and pane.views is not None and pane.views.model is not None:
            s = pane.tab.state
            self.deferred = False
            self._take(pane.tab.registry.planner(s.domain_name, pane.method, pane.views.model, s.protocol),
                       pane.method, s.protocol)

    def wait(self) -> None:
        """A goal click waits for a planner being made that is ready in seconds; a graph still being built is not."""
        fut = self.future
        if self.pending and fut is not None:
            try:
                fut.exception(timeout=IMAGINED_WAIT_S if self.pane.imagines else PLANNER_WAIT_S)
            except TimeoutError:
                return
            self._set(fut)

    def _take(self, fut, method: str, protocol: str) -> None:
        """Use `fut`'s planner now if it is ready, else note that it is being made and plan when it is."""
        self.future = fut
        if fut.done():
            self._set(fut)
            return
        self.base, self.pending = None, True
        self.note = ("imagining: generating the hallucinated graph (G's samples, hops scored by the critic) …"
                     if protocol == "imagined" else "preparing the routes decoder …")
        gen = self.pane.tab.generation
        fut.add_done_callback(lambda f: threading.Thread(target=self._done, args=(method, protocol, gen, f),
                                                         daemon=True).start())

    def _set(self, fut) -> None:
        self.pending = False
        try:
            self.base, self.note = fut.result(), ""
        except CiganError as e:
            self.base, self.note = None, str(e)
        except Exception as e:  # noqa: BLE001 -- shown on the map, never a dead tab
            self.base, self.note = None, f"cannot plan: {type(e).__name__}: {e}"

    def _done(self, method: str, protocol: str, gen: int, fut) -> None:
        pane = self.pane
        tab = pane.tab
        with tab.state.lock:
            if (tab.closed or gen != tab.generation or pane.method != method or tab.state.protocol != protocol
                    or pane.views is None or not self.pending or self.future is not fut):
                return  # the tab moved on while the planner was made, or a goal click already took it
            self._set(fut)
            tab.planning.planner_ready(pane)
