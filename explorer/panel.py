"""One tab's control panel (`client.gui`): typed handles, built in one place. `explorer.view` wires callbacks.

Markdown builders for the status and the verdicts live here too (plain strings, testable).
"""

from __future__ import annotations

from dataclasses import dataclass

import viser
from viser._gui_handles import GuiProgressBarHandle  # not re-exported by viser 1.1.1

from explorer.colouring import COLOUR_BY
from explorer.layout import CLICK_LAYERS
from explorer.scores import Score
from explorer.session import MethodPlan
from explorer.training import LATENTS

SIDES = ("Left map", "Right map")


@dataclass
class Panel:
    status: viser.GuiMarkdownHandle
    results: viser.GuiMarkdownHandle
    domain: viser.GuiDropdownHandle
    methods: list[viser.GuiDropdownHandle]
    epsilon: viser.GuiSliderHandle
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
    train_progress: GuiProgressBarHandle
    train_status: viser.GuiMarkdownHandle


def build_panel(gui, *, domains: list[str], domain: str, methods: list[str], labels: dict[str, str],
                chosen: list[str], epsilon: float) -> Panel:
    """Create every control. `labels` maps method ids to what the dropdowns show."""
    status = gui.add_markdown("**Click a start on either map**, then a goal: both methods plan at once.")
    results = gui.add_markdown("")
    with gui.add_folder("Domain and methods"):
        dom = gui.add_dropdown("Domain", options=domains, initial_value=domain)
        pickers = [gui.add_dropdown(side, options=methods, initial_value=m, hint=", ".join(
            f"{k}: {v}" for k, v in labels.items())) for side, m in zip(SIDES, chosen)]
        eps = gui.add_slider("ε (edge P >)", min=0.0, max=0.5, step=0.005, initial_value=epsilon,
                             hint="Transition-graph edges need T(s'|s) > ε; planning uses the same graph.")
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
        train_progress = gui.add_progress_bar(100.0, animated=True, visible=False)  # running, not a count
        train_status = gui.add_markdown("")
    return Panel(status, results, dom, pickers, eps, colour_by, legend, show_clusters, show_graph, show_data,
                 show_key, click_layer, cam_top, cam_obl, cam_lat, clear, export_json, export_png, train_latent,
                 train_iterations, train_start, train_progress, train_status)


def method_block(label: str, score: Score | None, state: str, plan: MethodPlan | None) -> str:
    """Markdown for one map: the method, its benchmark score, and the verdict of the current plan."""
    lines = [f"**{label}**"]
    lines.append(f"benchmark: {score.text()}" if score else "benchmark: no results file")
    if state:
        lines.append(f"_{state}_")
    if plan is not None:
        lines.append(f"**{plan.headline}** — {plan.text()}")
    return "  \n".join(lines)


def results_markdown(blocks: list[str]) -> str:
    return "\n\n".join(f"{side}: {b}" for side, b in zip(("⬅ Left", "➡ Right"), blocks))
