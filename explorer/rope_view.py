"""The explorer on an image (rope) model: `cigan explore --domain rope:CHECKPOINT [--rope-data DIR]`.

Features: the 3D PCA of the encoded data frames as a point cloud coloured by run or by step, with frame thumbnails
among the points; click a frame (a point or a thumbnail) for the start, another for the goal, and the model plans
between them — the latent path drawn through the PCA of the plan's codes, with billboards (scene images) of the
generated frames along it; the panel shows the start and goal frames, the generated strip, the verdict (the exact
check, or the causal classifier's score) and how long the plan took. Each tab has its own selection and scene.

The logic lives in `explorer.rope_state` (no viser); this module serves it and shows it in each tab's panel, and
`explorer.rope_scene` draws it in the tab's scene. The model loads before the server
starts (a bad checkpoint fails at once); the data and the encoded sample are prepared in the background, and a tab
shows "loading" until they are ready.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import viser

from cigan.errors import CiganError
from explorer import icons, pointer, security
from explorer.observer import TabObserver
from explorer.rope_scene import THUMB, RopeScene
from explorer.rope_state import (COLOUR_BY, ENCODE_WITH, RopeTab, RopeWorld, Sources, find_classifier, find_data,
                                 find_step_test, strip)
from explorer.session import SessionStore
from explorer.tabs import TabHost

CAMERA = ((0.3, -2.0, 0.75), (0.3, 0.0, 0.0), (0.0, 0.0, 1.0))
"""Position, look-at, up: from the front (-y), the side the thumbnails face; a little right (the panel's side)."""
_BLANK = np.full((8, 8, 3), 200, np.uint8)


def load_world(checkpoint: Path, data_dir: Path | None = None, **world) -> RopeWorld:
    """The model (with a classifier and the tracked check's step test found beside it), its data, and the encoded
    sample."""
    from cigan.rope.model import RopeAbstraction

    classifier, clf_note = find_classifier(checkpoint)
    model = RopeAbstraction.load(checkpoint, classifier=classifier)
    data, data_note = find_data(checkpoint, data_dir)
    if "step_test" not in world:  # a caller may name its own (None: the chamfer check)
        world["step_test"] = find_step_test(checkpoint)[0]
    return RopeWorld(model, data, sources=Sources(data_note, clf_note), checkpoint=checkpoint, **world)


class RopeExplorer(TabHost):
    """The server and the shared `RopeWorld`; one `RopeTabView` per browser tab."""

    def __init__(self, checkpoint: str | Path | None = None, *, data_dir: Path | None = None,
                 world: RopeWorld | None = None, host: str = "127.0.0.1", port: int = 8080, **world_options) -> None:
        self.t_launch = time.perf_counter()
        security.check_host(host, security.check_port(port))  # before any thread starts
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rope-prepare")
        self._judge_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rope-judge")
        """Every tab's verdicts, one at a time (a check uses the CPU for seconds; a superseded plan is skipped)."""
        if world is not None:
            self.checkpoint = None
            self.ready: Future = Future()
            self.ready.set_result(world)
        else:
            self.checkpoint = Path(checkpoint)
            if not (self.checkpoint / "config.json").is_file():
                raise CiganError(f"rope:{checkpoint} is not a rope checkpoint folder (no config.json): give "
                                 "the folder RopeAbstraction.save wrote, e.g. runs/rope/causal_w16_s0/checkpoint")
            if data_dir is not None and not Path(data_dir).is_dir():
                raise CiganError(f"--rope-data {str(data_dir)!r} is not a folder")
            self.ready = self._pool.submit(load_world, self.checkpoint, data_dir, **world_options)
        self.sessions = SessionStore()
        self.tabs: dict[int, RopeTabView] = {}
        self._lock = threading.Lock()
        self._open(host, port, "cigan explorer — rope")
        self._listen(*CAMERA)
        self.ready.add_done_callback(self._on_ready)

    @property
    def world(self) -> RopeWorld | None:
        return self.ready.result() if self.ready.done() and self.ready.exception() is None else None

    def wait_ready(self, timeout: float | None = None) -> float:
        """Block until the data is encoded (raises what loading raised); returns seconds since launch."""
        self.ready.result(timeout)
        return time.perf_counter() - self.t_launch

    def _on_ready(self, fut: Future) -> None:
        with self._lock:
            views = list(self.tabs.values())
        for v in views:
            v.world_ready()

    def _on_connect(self, client: viser.ClientHandle) -> None:
        guard = security.guard_gui(client)  # before any control exists: no value slips past it
        state = self.sessions.get(client.client_id, RopeTab)
        view = RopeTabView(self, client, state)
        guard.on_reject = view.show_rejected
        with self._lock:
            self.tabs[client.client_id] = view
        if self.ready.done():
            view.world_ready()

    def judge_later(self, view: "RopeTabView", plan) -> None:
        """Queue the verdict of a tab's drawn plan (`RopeTabView.judge`)."""
        try:
            self._judge_pool.submit(view.judge, plan)
        except RuntimeError:  # the explorer is stopping
            pass

    def stop(self) -> None:
        self._close_tabs()
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._judge_pool.shutdown(wait=False, cancel_futures=True)
        w = self.world
        if w is not None:
            w.close()


class RopeTabView:
    """One tab: its panel (client.gui) and its scene (client.scene), glued to its `RopeTab`."""

    def __init__(self, app: RopeExplorer, client: viser.ClientHandle, state: RopeTab) -> None:
        self.app, self.client, self.state = app, client, state
        self.closed = False
        self.plan_drawn = threading.Event()
        """Set when a plan's strip and billboards are drawn (tests wait on it)."""
        self.observer: TabObserver = TabObserver()
        """What the tab reports as it answers (`explorer.testing.record` swaps in a recorder)."""
        self.judged = threading.Event()
        """Set when the verdict of the drawn plan is in the panel."""
        self.last_plan_ms: float | None = None
        """Server time from the goal pick to the drawn strip (encode, interpolate, decode, draw)."""
        self._drawn = False
        self._draw_lock = threading.Lock()
        self._scene_lock = threading.RLock()
        """Clicks run on viser's thread pool: two draws of the same node names at once race inside viser."""
        self.scene = RopeScene(client.scene)
        """What it draws in its scene."""
        gui = client.gui
        self.header = gui.add_markdown("**Rope model**: loading the data and encoding it …")
        self.message = gui.add_markdown(state.message)
        self.pair_title = gui.add_markdown("**Start → goal** (real frames)", visible=False)
        self.pair = gui.add_image(_BLANK, format="png", visible=False)
        self.strip_title = gui.add_markdown("**Generated walkthrough**", visible=False)
        self.strip = gui.add_image(_BLANK, format="png", visible=False)
        self.verdict = gui.add_markdown("")
        self.timing = gui.add_markdown("")
        with gui.add_folder("View"):
            self.colour_by = gui.add_dropdown("Colour by", options=COLOUR_BY, initial_value=state.colour_by)
            self.show_thumbs = gui.add_checkbox("Frame thumbnails", initial_value=state.show_thumbnails)
            self.encode_with = gui.add_dropdown(
                "Encode start/goal", options=ENCODE_WITH, initial_value=state.encode_with,
                hint="model's own: the checkpoint's encoder (hybrid: the amortised encoder refined by latent "
                     "search; the paper: latent search); cloud codes: the codes of the points shown (instant).")
            icons.preload((viser.Icon.ERASER, viser.Icon.CHART_DOTS_3))  # one pass over viser's archive
            self.clear_button = gui.add_button("Clear start and goal", icon=viser.Icon.ERASER)
            self.camera_button = gui.add_button("Reset camera", icon=viser.Icon.CHART_DOTS_3)
        self.colour_by.on_update(lambda _: self._recolour())
        self.show_thumbs.on_update(lambda _: self._toggle_thumbs())
        self.encode_with.on_update(lambda _: setattr(self.state, "encode_with", self.encode_with.value))
        self.clear_button.on_click(lambda _: self._clear())
        self.camera_button.on_click(lambda _: self._reset_camera())

    # ------------------------------------------------------------------ drawing the world
    def world_ready(self) -> None:
        with self._draw_lock:
            if self._drawn or self.closed:
                return
            self._drawn = True
        if self.app.ready.exception() is not None:
            self.header.content = f"**Rope model could not be loaded**: {self.app.ready.exception()}"
            return
        w = self.app.world
        self.header.content = self._header(w)
        with self._scene_lock, self.client.atomic():
            self.scene.draw_world(w, self.state.colour_by, self.state.show_thumbnails)
        self._draw_selection()

    def _header(self, w: RopeWorld) -> str:
        m = w.model
        cfg = m.model_.config
        ev = ", ".join(f"{100 * v:.0f}%" for v in w.explained)
        noise = ("the noise path between the encoded start and goal" if m.noise == "encoded" else
                 f"best of {m.n_samples if m.classifier is not None else 1} noise samples")
        encoder = {"hybrid": f"hybrid ({m.hybrid_restarts} restarts × {m.hybrid_steps} steps from the amortised "
                             "guess)",
                   "search": f"latent search ({m.restarts} restarts × {m.steps} steps)"}.get(m.encoder, m.encoder)
        haze = f", frames cleared below {m.haze_floor:g} of full brightness" if m.haze_floor else ""
        return "  \n".join([
            f"**Rope model**: {cfg.variant}, DCGAN width {cfg.width}, {cfg.code_dim}-d code; plans of {m.n_frames} "
            f"frames, encoder {encoder}, {noise}{haze}",
            f"**Data**: {w.sources.data}; {len(w.index)} frames of {len(np.unique(w.data.run[w.index]))} runs shown",
            f"**Latent view**: PCA of the codes ({w.encoding} encoding, {w.encode_seconds:.1f} s), variance kept {ev}",
            f"**Classifier**: {w.sources.classifier}",
            f"**Verdict**: {w.check_note}"])

    def show_rejected(self, text: str) -> None:
        """A value this tab sent was not one the server offered (explorer.security): say so, change nothing."""
        self.message.content = f"**{text}**"

    def _recolour(self) -> None:
        self.state.colour_by = self.colour_by.value
        w = self.app.world
        if w is not None:
            self.scene.recolour(w.colours(self.state.colour_by))

    def _toggle_thumbs(self) -> None:
        self.state.show_thumbnails = bool(self.show_thumbs.value)
        self.scene.show_thumbnails(self.state.show_thumbnails)

    def _reset_camera(self) -> None:
        pos, look, up = CAMERA
        with self.client.atomic():
            self.client.camera.position = pos
            self.client.camera.look_at = look  # after position: moving position shifts look_at
            self.client.camera.up_direction = up

    # ------------------------------------------------------------------ picking and planning
    def on_ray(self, ray: pointer.Ray) -> None:
        w = self.app.world
        if w is None or self.closed:
            self.observer.clicked("ignored")
            return
        i = w.pick_ray(ray.origin, ray.direction, thumb_half=THUMB / 2 if self.state.show_thumbnails else None)
        self.observer.clicked(self.select(i))

    def select(self, i: int | None) -> str:
        """Pick data frame i (the start, or the goal, which plans); returns what the pick did."""
        w = self.app.world
        t0 = time.perf_counter()
        what = self.state.pick(w, i)
        if what == "ignored":
            return what
        self.plan_drawn.clear()
        self.judged.clear()
        self._draw_selection()
        if what == "goal":
            try:
                plan = self.state.plan_now(w, judge=False)
            except Exception as e:  # never take the tab down: say what went wrong
                self.message.content = f"Planning failed: {type(e).__name__}: {e}"
                return what
            if plan is None or self.closed:
                return what
            self._draw_plan(plan)
            self.message.content = self.state.message
            self.last_plan_ms = 1000 * (time.perf_counter() - t0)
            self.timing.content = f"_Plan: {plan.timing_text()}; pick → strip drawn {self.last_plan_ms:.0f} ms_"
            self.plan_drawn.set()
            self.app.judge_later(self, plan)
        return what

    def judge(self, plan) -> None:
        """Judge a drawn plan and show the verdict, unless a newer pick superseded it (then nothing is judged). Runs
        on the explorer's judge thread, not the tab's worker: the tracked check takes seconds, and the tab's next
        click must not wait for it."""
        if self.closed or self.state.plan is not plan:
            return
        try:
            self.app.world.judge(plan)
        except Exception as e:  # never take the tab down: say what went wrong
            plan.verdict = f"the exact check failed: {type(e).__name__}: {e}"
        if self.state.plan is plan and not self.closed:
            self.verdict.content = f"**Verdict**: {plan.verdict}"
            self.timing.content = f"_Plan: {plan.timing_text()}; pick → strip drawn {self.last_plan_ms:.0f} ms_"
            self.judged.set()

    def _clear(self) -> None:
        self.state.clear()
        self._draw_selection()

    def _draw_selection(self) -> None:
        with self._scene_lock:
            self._draw_selection_locked()

    def _draw_selection_locked(self) -> None:
        """Markers of the start and goal, the real frames in the panel; removes a stale plan."""
        w, s = self.app.world, self.state
        if w is None or self.closed:
            return
        self.message.content = s.message
        with self.client.atomic():
            self.scene.draw_ends(w, s.start, s.goal)
            if s.start is not None:
                frames = [w.data.frames[s.start]] + ([w.data.frames[s.goal]] if s.goal is not None else [])
                self.pair.image = strip(np.stack(frames), per_row=2, scale=2)
                self.pair.visible = self.pair_title.visible = True
            else:
                self.pair.visible = self.pair_title.visible = False
            if s.plan is None:
                self.strip.visible = self.strip_title.visible = False
                self.verdict.content = ""
                if s.goal is None:
                    self.timing.content = ""

    def _draw_plan(self, plan) -> None:
        with self._scene_lock:
            if self.state.plan is plan:  # not superseded by a newer pick meanwhile
                self._draw_plan_locked(plan)

    def _draw_plan_locked(self, plan) -> None:
        with self.client.atomic():
            self.scene.draw_plan(self.app.world, plan)
            self.strip.image = strip(plan.frames, per_row=5, scale=2)
            self.strip_title.content = (f"**Generated walkthrough**: {len(plan.points)} frames (the model's own start "
                                        f"and goal at the ends)")
            self.strip.visible = self.strip_title.visible = True
            self.verdict.content = "**Verdict**: judging …"


def main(checkpoint: Path, data: Path | None = None, host: str = "127.0.0.1", port: int = 8080) -> None:
    """Open the rope explorer on a RopeAbstraction checkpoint folder and serve until Ctrl-C."""
    app = RopeExplorer(checkpoint, data_dir=data, host=host, port=port)
    app.serve("cigan explorer (rope)", f"{checkpoint} and its data", "click a start frame, then a goal frame")
