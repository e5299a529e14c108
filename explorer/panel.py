"""One tab's control panel (`client.gui`): typed handles, built in one place. `explorer.controls` wires callbacks.

Markdown builders for the status and the verdicts, and the lines saying how a map plans, live here too (plain
strings, testable).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser
from viser._gui_handles import GuiProgressBarHandle  # not re-exported by viser 1.1.1

from cigan.names import CLUSTER_DECODER_BY_PROTOCOL, DATA_REFERENCES, DECODERS, LATENTS, PROTOCOLS, SAMPLING_DECODERS
from explorer import icons
from explorer.colouring import COLOUR_BY
from explorer.layout import CLICK_LAYERS
from explorer.scores import Score
from explorer.session import MethodPlan
from explorer.training import LOSSES

OWN_DECODER = "model's own"
DECODER_OPTIONS = (OWN_DECODER, *DECODERS)
LOSS_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")

SIDES = ("Left map", "Right map")


@dataclass
class Panel:
    status: viser.GuiMarkdownHandle
    notice: viser.GuiMarkdownHandle
    """Domain-level notes (e.g. no pretrained Causal InfoGAN for this domain yet)."""
    results: viser.GuiMarkdownHandle
    domain: viser.GuiDropdownHandle
    methods: list[viser.GuiDropdownHandle]
    protocol: viser.GuiDropdownHandle
    epsilon: viser.GuiSliderHandle
    decoder: viser.GuiDropdownHandle
    best_of_k: viser.GuiSliderHandle
    colour_by: viser.GuiDropdownHandle
    legend: viser.GuiMarkdownHandle
    show_cluster_map: viser.GuiCheckboxHandle
    show_graph: viser.GuiCheckboxHandle
    show_data: viser.GuiCheckboxHandle
    show_key_layer: viser.GuiCheckboxHandle
    click_layer: viser.GuiDropdownHandle
    camera_top: viser.GuiButtonHandle
    camera_oblique: viser.GuiButtonHandle
    camera_latent: viser.GuiButtonHandle
    clear: viser.GuiButtonHandle
    export_json: viser.GuiButtonHandle
    export_png: viser.GuiButtonHandle
    train_latent: viser.GuiDropdownHandle
    train_iterations: viser.GuiNumberHandle
    train_start: viser.GuiButtonHandle
    train_stop: viser.GuiButtonHandle
    train_progress: GuiProgressBarHandle
    train_losses: viser.GuiUplotHandle
    train_status: viser.GuiMarkdownHandle


PROTOCOL_HINT = ("imagined: the trained model alone (Causal InfoGAN through observations its generator "
                 "hallucinates, hops accepted by its critic; the baselines' centroid plans). data: may read the "
                 "training data (Causal InfoGAN's Q-label graph and routes, the baselines' routes, the replay graph).")


PANEL_ICONS = (viser.Icon.MAP, viser.Icon.STACK_2, viser.Icon.CHART_DOTS_3, viser.Icon.ERASER,
               viser.Icon.FILE_DOWNLOAD, viser.Icon.PHOTO, viser.Icon.PLAYER_PLAY, viser.Icon.PLAYER_STOP)
"""The buttons' icons, read in one pass (`explorer.icons`)."""


def build_panel(gui, *, domains: list[str], domain: str, methods: list[str], labels: dict[str, str],
                chosen: list[str], epsilon: float, protocol: str = "data") -> Panel:
    """Create every control. `labels` maps method ids to what the dropdowns show."""
    icons.preload(PANEL_ICONS)
    status = gui.add_markdown("**Click a start on either map**, then a goal: both methods plan at once.")
    notice = gui.add_markdown("", visible=False)
    results = gui.add_markdown("")
    with gui.add_folder("Domain and methods"):
        dom = gui.add_dropdown("Domain", options=domains, initial_value=domain)
        pickers = [gui.add_dropdown(side, options=methods, initial_value=m, hint=", ".join(
            f"{k}: {v}" for k, v in labels.items())) for side, m in zip(SIDES, chosen)]
        proto = gui.add_dropdown("Planning protocol", options=PROTOCOLS, initial_value=protocol, hint=PROTOCOL_HINT)
        eps = gui.add_slider("ε (edge P >)", min=0.0, max=0.5, step=0.005, initial_value=epsilon,
                             hint="Transition-graph edges need T(s'|s) > ε; planning uses the same graph.")
        decoder = gui.add_dropdown("Decoder", options=DECODER_OPTIONS, initial_value=OWN_DECODER,
                                   hint="Causal InfoGAN maps: how a plan's abstract states become waypoints. "
                                        "routes/edges use the real data; generator/sequential decode with G "
                                        "and keep the best of K noise samples by the discriminator's score.")
        best_of_k = gui.add_slider("Best of K", min=1, max=128, step=1, initial_value=32,
                                   hint="generator/sequential decoders: K noise samples z are decoded, the one "
                                        "D scores highest (mean logit over the plan's transitions) is kept.")
    with gui.add_folder("View"):
        colour_by = gui.add_dropdown("Colour by", options=COLOUR_BY, initial_value=COLOUR_BY[0])
        legend = gui.add_markdown("")
        show_clusters = gui.add_checkbox("Cluster map", initial_value=True)
        show_graph = gui.add_checkbox("Transition graph", initial_value=True)
        show_data = gui.add_checkbox("Training data", initial_value=False)
        show_key = gui.add_checkbox("'Has key' layer", initial_value=True,
                                    hint="Door-key domains: hide the upper layer to see the lower one.")
        click_layer = gui.add_dropdown("Clicks land on", options=CLICK_LAYERS, initial_value=CLICK_LAYERS[0],
                                       hint="Door-key domains: the key layer that map clicks select.")
    with gui.add_folder("Camera"):
        cam_top = gui.add_button("Map from above", icon=viser.Icon.MAP)
        cam_obl = gui.add_button("Layers, oblique", icon=viser.Icon.STACK_2)
        cam_lat = gui.add_button("Latent orbit", icon=viser.Icon.CHART_DOTS_3)
    with gui.add_folder("Plan"):
        clear = gui.add_button("Clear start and goal", icon=viser.Icon.ERASER)
        export_json = gui.add_button("Export plan (JSON)", icon=viser.Icon.FILE_DOWNLOAD)
        export_png = gui.add_button("Export view (PNG)", icon=viser.Icon.PHOTO)
    with gui.add_folder("Train Causal InfoGAN", expand_by_default=False):
        train_latent = gui.add_dropdown("Latent", options=LATENTS, initial_value=LATENTS[0])
        train_iterations = gui.add_number("Iterations", initial_value=3000, min=1, max=100000, step=100,
                                          hint="The shipped models use 15000 (paper Appendix B.1 and our tunnels "
                                               "experiment); 3000 takes about a minute on one core.")
        train_start = gui.add_button("Start training", icon=viser.Icon.PLAYER_PLAY)
        train_stop = gui.add_button("Stop", icon=viser.Icon.PLAYER_STOP, disabled=True,
                                    hint="Stop at the next log point; the model so far is saved and shown.")
        train_progress = gui.add_progress_bar(0.0, visible=False)
        train_losses = gui.add_uplot(
            data=(np.zeros(0),) * (len(LOSSES) + 1),
            series=(viser.uplot.Series(label="iteration"),
                    *(viser.uplot.Series(label=k[5:], stroke=c, width=1.5) for k, c in zip(LOSSES, LOSS_COLOURS))),
            scales={"x": {"time": False}}, title="losses", aspect=1.6, visible=False)  # x: iterations, not dates
        train_status = gui.add_markdown("")
    return Panel(status, notice, results, dom, pickers, proto, eps, decoder, best_of_k, colour_by, legend, show_clusters,
                 show_graph, show_data, show_key, click_layer, cam_top, cam_obl, cam_lat, clear, export_json,
                 export_png, train_latent, train_iterations, train_start, train_stop, train_progress, train_losses,
                 train_status)


def method_block(label: str, score: Score | None, state: str, plan: MethodPlan | None, decoding: str = "",
                 live: bool = False, note: str = "") -> str:
    """Markdown for one map: the method, its benchmark score, how it decodes, why it cannot plan under the tab's
    protocol (`note`), and the verdict of the current plan (after where its waypoints come from)."""
    lines = [f"**{label}**"]
    if live:
        lines.append("benchmark: none (a model in training)")
    else:
        lines.append(f"benchmark: {score.text()}" if score else "benchmark: no results file")
    if decoding:
        lines.append(decoding)
    if state:
        lines.append(f"_{state}_")
    if note:
        lines.append(f"⚠ {note}")
    if plan is not None:
        lines.append((f"{plan.source}: " if plan.source else "") + f"**{plan.headline}** — {plan.text()}")
    return "  \n".join(lines)


DATA_REFERENCE_DECODING = (
    "data protocol: the no-learning reference — Dijkstra over every training observation (the walks' one-step moves "
    "and short links), start and goal snapped to the nearest; the bar a data-assisted method must clear. No "
    "abstraction: no cluster map, transition graph or latent nodes")


def decoding_line(protocol: str, model, *, generative: bool, imagines: bool, pending: bool) -> str:
    """How a map plans under `protocol`, in one line. `model`: its planning model (None while there is none);
    `generative`: a Causal InfoGAN; `imagines`: one under the imagined protocol; `pending`: its planner is being
    made."""
    m = model
    if imagines and m is None and not pending:
        return "imagined protocol"  # the note says why it does not plan
    if imagines:
        h = None if m is None else getattr(m, "hallucinated_", None)
        n = "" if h is None else f" ({len(h.nodes)}, drawn faintly)"
        return (f"imagined protocol: planned through observations G hallucinated{n}, hops accepted by the "
                f"reachability critic; every waypoint generated")
    if m is None and generative:
        return f"{protocol} protocol"
    if generative:
        decoder = m.planning_decoder
        k = f", best of {m.n_samples} noise samples by D's score" if decoder in SAMPLING_DECODERS else ""
        return f"data protocol: Q-label data graph, decoder: {decoder}{k}"
    how = {"centroids": "cluster centroids", "routes": "routes through the training observations"}
    decoder = (m.planning_decoder or "") if m is not None else CLUSTER_DECODER_BY_PROTOCOL.get(protocol, "")
    return f"{protocol} protocol, decoder: {decoder} ({how.get(decoder, decoder)})" if decoder else ""


def waypoint_source(method: str, model, *, imagines: bool) -> str:
    """Where a map's waypoints come from (the verdict line's label); `model` as for `decoding_line`."""
    if imagines:
        return "imagined (generated waypoints)"
    decoder = None if model is None else model.planning_decoder
    if method in DATA_REFERENCES:
        return "data (training observations)"
    if decoder in SAMPLING_DECODERS:
        return "data graph, generated waypoints"
    return {"routes": "data (routes through training observations)", "edges": "data (training pair means)",
            "centroids": "imagined (cluster centroids)"}.get(decoder, "")


def results_markdown(blocks: list[str]) -> str:
    return "\n\n".join(f"{side}: {b}" for side, b in zip(("⬅ Left", "➡ Right"), blocks))
