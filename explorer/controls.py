"""The panel's callbacks for one tab: domain and method pickers, planning protocol, ε, view toggles, cameras,
clear, export, train.

Each callback changes the tab's state and calls `ClientView.refresh` (or starts an action: camera, export,
training); kept apart from `explorer.view` so each file has one job. Every callback that takes
the tab's lock runs on the tab's own worker (`explorer.tabs.TabWorker`), not on viser's shared thread pool, so a
tab busy with a slow plan queues its own panel changes instead of holding threads every tab needs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cigan.errors import CiganError
from cigan.protocols import check_protocol
from explorer import export
from explorer.panel import OWN_DECODER

if TYPE_CHECKING:
    from explorer.view import ClientView


def wire(view: "ClientView") -> None:
    """Attach the panel's callbacks to one tab's view."""
    p, s = view.panel, view.state

    def muted(fn):
        def run(_event) -> None:
            if not view.panel_view.is_muted:
                fn()
        return run

    @muted
    def domain_changed() -> None:  # the domain's default pair of methods, its layout and default camera
        with s.lock:
            s.domain_name = p.domain.value
            s.methods = list(view.registry.default_pair(s.domain_name))
            view.refresh("domain")

    def method_changed(i: int):
        @muted
        def run() -> None:
            with s.lock:
                s.methods[i] = p.methods[i].value
                view.refresh("method", (i,))
        return run

    @muted
    def protocol_changed() -> None:  # every map re-plans with its method's planner for the protocol
        try:  # explorer.security let only an offered value through; checked again before it is used
            protocol = check_protocol(p.protocol.value)
        except CiganError as e:
            view.show_rejected(str(e))
            return
        with s.lock:
            s.protocol = protocol
            view.refresh("protocol")

    @muted
    def epsilon_changed() -> None:
        with s.lock:
            s.epsilon = float(p.epsilon.value)
            view.refresh("epsilon")

    @muted
    def decoding_changed() -> None:
        with s.lock:
            s.decoder = None if p.decoder.value == OWN_DECODER else p.decoder.value
            s.best_of_k = int(p.best_of_k.value)
            view.refresh("decoding")

    @muted
    def redraw() -> None:
        with s.lock:
            s.colour_by = p.colour_by.value
            s.show_cluster_map, s.show_graph = p.show_cluster_map.value, p.show_graph.value
            s.show_data, s.show_key_layer = p.show_data.value, p.show_key_layer.value
            s.click_layer = p.click_layer.value
            view.refresh("display")

    def queued(fn):
        """`fn` on the tab's worker after the tab's earlier clicks and changes, at most once waiting (it reads its
        control's latest value); a value the server itself sets (event.client None: muted pickers) runs at once,
        as viser calls it, inside the setter."""
        def run(event) -> None:
            if event.client_id is None:
                fn(event)
            else:
                view.app.queue(view.client.client_id, view, fn, event, key=fn)
        return run

    @queued
    def clear(_event) -> None:
        with s.lock:
            s.clear()
            view.refresh("cleared")

    p.domain.on_update(queued(domain_changed))
    for i, dd in enumerate(p.methods):
        dd.on_update(queued(method_changed(i)))
    p.protocol.on_update(queued(protocol_changed))
    p.epsilon.on_update(queued(epsilon_changed))
    p.decoder.on_update(queued(decoding_changed))
    p.best_of_k.on_update(queued(decoding_changed))
    for h in (p.colour_by, p.show_cluster_map, p.show_graph, p.show_data, p.show_key_layer, p.click_layer):
        h.on_update(queued(redraw))
    p.camera_top.on_click(lambda _e: view.set_camera(view.layout.top_camera()))
    p.camera_oblique.on_click(lambda _e: view.set_camera(view.layout.oblique_camera()))
    p.camera_latent.on_click(lambda _e: view.set_camera(view.layout.latent_camera()))
    p.clear.on_click(clear)
    p.export_json.on_click(lambda _e: view.client.send_file_download("cigan-plan.json", export.plan_json(s),
                                                                     save_immediately=True))
    p.export_png.on_click(lambda _e: export.send_png(view.client, view.observer))
    p.train_start.on_click(lambda _e: view.training.start())
    p.train_stop.on_click(lambda _e: view.training.stop())
