"""The panel's "Train Causal InfoGAN" for one tab: starts and stops a background run (`explorer.training`), shows
its progress and loss curves, draws its snapshots on the left map, and hands the saved model to the maps.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cigan.errors import CiganError
from explorer.training import TrainJob, start_training

if TYPE_CHECKING:
    from explorer.pane import MapPane
    from explorer.view import ClientView


class LiveTraining:
    def __init__(self, view: "ClientView") -> None:
        self.view = view
        self.job: TrainJob | None = None
        """The tab's latest training run."""
        self.options: dict = {}
        """Extra keywords for `explorer.training.start_training` (log_every, snapshot_every, TrainConfig fields)."""
        self.draws = 0
        """How many snapshots this tab has drawn (of any run)."""

    def label(self) -> str:
        """What the panel calls the live model of this tab's run."""
        job = self.job
        snap = None if job is None else job.snapshot
        at = "" if snap is None else f", iteration {snap.iteration} of {job.iterations}"
        return f"Causal InfoGAN (training{at})"

    def start(self) -> TrainJob | None:
        """The panel's "Start training": a background Causal InfoGAN run. The progress bar and the loss curves
        follow it; every few hundred iterations the left map, its latent view and graph show the in-progress
        model (and plan with it); when it ends (or is stopped), the saved model joins the method pickers and
        takes the left map (if the tab is still on that domain)."""
        view, p = self.view, self.view.panel
        if self.job is not None and not self.job.done.is_set():
            return self.job
        try:
            job = start_training(view.registry, view.state.domain_name, p.train_latent.value,
                                 int(p.train_iterations.value), on_done=self._done,
                                 on_progress=self._progress, on_snapshot=self._snapshot, **self.options)
        except CiganError as e:
            p.train_status.content = f"Cannot train: {e}"
            return None
        self.job = job
        with view.client.atomic():
            p.train_start.disabled = True
            p.train_stop.disabled = False
            p.train_progress.value = 0.0
            p.train_progress.visible = True
            p.train_losses.visible = False  # shown with its first points: a uPlot first drawn empty never recovers
            p.train_status.content = job.describe()
        return job

    def stop(self) -> None:
        job = self.job
        if job is not None and not job.done.is_set():
            job.stop()
            self.view.panel.train_stop.disabled = True
            self.view.panel.train_status.content = job.describe()

    def show(self, pane: "MapPane") -> None:
        """Draw the run's latest snapshot on `pane` (caller holds the state lock)."""
        job = self.job
        snap = None if job is None else job.snapshot
        if snap is None or job.domain_name != self.view.state.domain_name:
            pane.empty("no training snapshot yet")
            return
        pane.show(snap.views)
        self.draws += 1
        self.view.observer.snapshot_drawn()

    def _progress(self, job: TrainJob) -> None:
        """Every log_every iterations (training thread): progress bar, loss curves, status line."""
        view = self.view
        if view.closed or job is not self.job:
            return
        p = view.panel
        with view.client.atomic():
            p.train_progress.value = round(100.0 * job.fraction, 2)
            curves = job.curves()
            if len(curves[0]) >= 2:
                p.train_losses.data = curves
                p.train_losses.visible = True
            p.train_status.content = job.describe()

    def _snapshot(self, job: TrainJob) -> None:
        """A new snapshot of the in-progress model (training thread): show it on the left map, unless the tab
        moved to another domain or put another method there since the first snapshot."""
        view = self.view
        if view.closed or job is not self.job:
            return
        with view.state.lock:
            s = view.state
            if s.domain_name != job.domain_name:
                return
            if self.draws and s.methods[0] != job.live_method:
                return  # the user chose another method for the left map: leave it
            if s.methods[0] != job.live_method:
                s.methods[0] = job.live_method
                view.panel_view.set_picker_options(extra=[job.live_method], values={0: job.live_method})
            self.show(view.panes[0])

    def _done(self, job: TrainJob) -> None:
        view = self.view
        if view.closed or job is not self.job:
            return
        p = view.panel
        with view.client.atomic():
            p.train_start.disabled = False
            p.train_stop.disabled = True
            p.train_losses.data = job.curves()
            if job.status in ("done", "stopped"):
                p.train_progress.value = 100.0 if job.status == "done" else round(100.0 * job.fraction, 2)
            p.train_status.content = job.describe()
        with view.state.lock:
            s = view.state
            if job.domain_name != s.domain_name:
                return
            # the maps showing the live model (or the left one, if no snapshot was drawn) take the saved model;
            # a failed run leaves its last snapshot's maps to a baseline
            take = [i for i, m in enumerate(s.methods) if m == job.live_method]
            if job.method is not None and not self.draws:
                take = sorted(set(take) | {0})
            final = job.method or view.registry.default_pair(s.domain_name)[1]
            view.panel_view.set_picker_options(values={i: final for i in take})
            view.panel_view.update_notice()
            for i in take:
                s.methods[i] = final
                view.refresh("method", (i,))
