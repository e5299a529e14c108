"""What one tab's panel shows and offers, set from the tab's state: the method pickers (set with their callbacks
muted), the decoding controls the protocol uses, the notice, status, results and legend, and the titles above the
maps. The panel's controls themselves are built by `explorer.panel.build_panel` and wired by `explorer.controls`.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import TYPE_CHECKING

from explorer.catalogue import CIGAN_PREFIX
from explorer.colouring import legend
from explorer.panel import results_markdown

if TYPE_CHECKING:
    from explorer.view import ClientView


class PanelView:
    """The panel of tab `view` (`view.panel`: its controls)."""

    def __init__(self, view: "ClientView") -> None:
        self.view = view
        self._muted = False

    def labels(self) -> dict[str, str]:
        """The registry's label of each method of the tab's domain."""
        registry, d = self.view.registry, self.view.state.domain_name
        return {m: registry.label(m, d) for m in registry.methods(d)}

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

    def show_rejected(self, text: str) -> None:
        """A value this tab sent was not one the server offered (explorer.security): say so, change nothing.
        Runs on viser's event loop, so it takes no lock. The sentence is also the state's message (one attribute
        store, atomic), so a redraw still in flight (the tab's first draw, a plan) shows it instead of the old one."""
        view = self.view
        view.state.message = f"**{text}**"  # a re-layout keeps it (View._lay_out)
        view.panel.status.content = view.state.message

    def update_notice(self) -> None:
        """Say so when the domain has no Causal InfoGAN to show (the maps then fall back to two baselines)."""
        view = self.view
        d = view.state.domain_name
        has = any(m.startswith(CIGAN_PREFIX) for m in view.registry.methods(d))
        shown = " beside ".join(view.label(m) for m in view.state.methods)
        text = "" if has else (f"_No pretrained Causal InfoGAN for **{d}** yet (none in `assets/models` or "
                               f"`--runs`): showing {shown}. Train one under **Train Causal InfoGAN**; it joins "
                               "the method pickers when done._")
        view.panel.notice.content = text
        view.panel.notice.visible = bool(text)

    def set_decoding_controls(self) -> None:
        """Causal InfoGAN's decoder and best-of-K decode the data graph's plans; the imagined protocol's plans
        are the hallucinated graph's own, so the two controls are disabled there (and refuse values)."""
        off = self.view.state.protocol == "imagined"
        self.view.panel.decoder.disabled = off
        self.view.panel.best_of_k.disabled = off

    def set_picker_options(self, extra: list[str] = (), values: dict[int, str] | None = None) -> None:
        """Method dropdowns: the registry's methods (+ extra); map i's set to values[i]; callbacks muted."""
        view = self.view
        options = view.registry.methods(view.state.domain_name) + list(extra)
        values = values or {}
        with self.muted():
            for i, dd in enumerate(view.panel.methods):
                value = values.get(i, dd.value)
                dd.options = options
                dd.value = value if value in options else options[0]

    def update(self) -> None:
        """The panel's status, results and legend, and the titles above the maps."""
        view = self.view
        s, panel = view.state, view.panel
        blocks = [p.panel_block() for p in view.panes]
        with view.client.atomic():
            for p in view.panes:
                p.drawing.update_title()
            panel.status.content = s.message
            panel.results.content = results_markdown(blocks)
            k = [p.views.n_states for p in view.panes if p.views is not None]
            panel.legend.content = legend(s.colour_by, k[0] if k else 0)
