"""Training a Causal InfoGAN from the panel: a background job that reports its progress and losses, hands the
in-progress model to the views every few hundred iterations, and at the end saves a checkpoint into the runs
folder and registers it as a method — while the server keeps serving.

The job runs `CausalInfoGAN.fit(data, callback=...)` in its own thread; the library's trainer calls the callback
every `log_every` iterations with the model in eval mode. On those calls the job records the losses and, every
`snapshot_every` iterations, builds a *snapshot*: a frozen copy of the network wrapped as a planning abstraction
(`CausalInfoGAN.from_model` on a subset of the data) with its cluster maps and latent view (`ModelViews`), so the
tab can draw it and plan with it while training goes on. Returning False from the callback stops training
(the Stop button); the model trained so far is saved and registered like a finished one.
After the GAN, the job trains the reachability critic the imagined protocol plans with (`attach_critic`, for
min(the library's default, iterations) steps: its own loop, with no callback, so the status says so meanwhile);
a stopped run is saved without one (the imagined protocol then says so in the panel).
No viser here: listeners get plain objects, so this is testable without a browser.
"""

from __future__ import annotations

import copy
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from cigan.data import Dataset
from cigan.errors import CiganError
from cigan.model.config import TrainConfig
from cigan.names import LATENTS, LOSS_NAMES
from explorer.registry import ModelRegistry
from explorer.scores import REPO

DEFAULT_RUNS = REPO / "runs" / "explorer"
"""Where panel-trained checkpoints go without --runs (runs/ is git-ignored)."""
LOSSES = tuple(k for k in LOSS_NAMES if k != "loss_cover")
"""The trainer's losses the panel plots, in its order; the coverage term is off by default (`coverage_weight` 0),
so its curve would be a flat zero."""
SNAPSHOT_TRAJECTORIES = 200
"""Walks of the training data a snapshot's planning tables are built from (of 1000): ~0.25 s instead of ~1.1 s."""
LIVE_PREFIX = "live:"
"""Method id of an in-progress model shown on a map (not in the registry)."""


def default_log_every(iterations: int) -> int:
    return max(1, min(100, iterations // 40))


def default_snapshot_every(iterations: int, log_every: int) -> int:
    """A multiple of log_every near iterations / 6, between log_every and 500 iterations."""
    target = min(500, max(log_every, iterations // 6))
    return max(log_every, int(np.ceil(target / log_every)) * log_every)


def data_subset(data: Dataset, n_trajectories: int = SNAPSHOT_TRAJECTORIES) -> Dataset:
    """The first n walks and the training pairs inside them."""
    if len(data.trajectories) <= n_trajectories:
        return data
    keep = data.index[:, 0] < n_trajectories
    return Dataset(data.trajectories[:n_trajectories], data.o[keep], data.o_next[keep], data.index[keep], data.seed,
                   None if data.lengths is None else data.lengths[:n_trajectories])


@dataclass
class Snapshot:
    iteration: int
    model: object
    """A planning abstraction (CausalInfoGAN) around a frozen copy of the network at `iteration`."""
    views: object
    """Its `explorer.derived.ModelViews` (cluster maps, latent view, centres)."""
    seconds: float
    """Time spent building it (the training thread pauses meanwhile)."""


@dataclass
class TrainJob:
    domain_name: str
    latent: str
    iterations: int
    out_dir: Path
    log_every: int = 100
    snapshot_every: int = 500
    status: str = "queued"
    """queued → running → done | stopped | failed (stopped: the Stop button; the model so far is saved)."""
    error: str | None = None
    method: str | None = None
    """The registry's method id of the trained model, once saved."""
    iteration: int = 0
    history: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k in ("iteration", *LOSSES)})
    snapshot: Snapshot | None = None
    """The latest snapshot of the in-progress model."""
    n_snapshots: int = 0
    critic_iterations: int = 0
    """Steps of the reachability critic trained after the GAN (0: none)."""
    phase: str = "gan"
    """"gan", then "critic" while the critic trains."""
    started: float = field(default_factory=time.perf_counter)
    finished: float | None = None
    stop_requested: threading.Event = field(default_factory=threading.Event, repr=False)
    done: threading.Event = field(default_factory=threading.Event, repr=False)
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    @property
    def live_method(self) -> str:
        return LIVE_PREFIX + self.out_dir.name

    @property
    def fraction(self) -> float:
        return min(self.iteration / max(self.iterations, 1), 1.0)

    def stop(self) -> None:
        """Ask the trainer to stop at its next log point (within `log_every` iterations)."""
        self.stop_requested.set()

    def elapsed(self) -> float:
        return (self.finished or time.perf_counter()) - self.started

    def curves(self) -> tuple[np.ndarray, ...]:
        """(iterations, loss_d, loss_gan, ...) as float arrays of equal length, for the loss plot."""
        with self.lock:
            return tuple(np.asarray(self.history[k], dtype=np.float64) for k in ("iteration", *LOSSES))

    def describe(self) -> str:
        what = f"{self.latent} latent on {self.domain_name}"
        if self.status == "done":
            return f"Trained {self.iterations} iterations ({what}) in {self.elapsed():.0f} s: `{self.method}`"
        if self.status == "stopped":
            return f"Stopped at iteration {self.iteration} of {self.iterations} ({what}); saved as `{self.method}`"
        if self.status == "failed":
            return f"Training failed ({what}): {self.error}"
        if self.status == "queued":
            return f"Starting training ({what}) …"
        if self.phase == "critic":
            return (f"Trained {self.iterations} iterations ({what}); now the reachability critic of the imagined "
                    f"protocol ({self.critic_iterations} steps), {self.elapsed():.0f} s …")
        last = {k: v[-1] for k, v in self.history.items() if v}
        losses = ", ".join(f"{k[5:]} {last[k]:.3f}" for k in ("loss_d", "loss_gan", "loss_mi") if k in last)
        snap = f"; map updated at {self.snapshot.iteration}" if self.snapshot else ""
        stopping = " — stopping …" if self.stop_requested.is_set() else ""
        return (f"Training ({what}): iteration {self.iteration} / {self.iterations}, {self.elapsed():.0f} s"
                f"{'; ' + losses if losses else ''}{snap}{stopping}")


Listener = Callable[[TrainJob], None]


def start_training(registry: ModelRegistry, domain_name: str, latent: str, iterations: int,
                   runs: Path | None = None, on_done: Listener | None = None, seed: int = 0, *,
                   on_progress: Listener | None = None, on_snapshot: Listener | None = None,
                   log_every: int | None = None, snapshot_every: int | None = None,
                   views: Callable | None = None, **config) -> TrainJob:
    """Start a background training run.

    Listeners, all called from the training thread (keep them short): `on_progress(job)` every `log_every`
    iterations, after the losses are recorded; `on_snapshot(job)` when `job.snapshot` is new; `on_done(job)`
    when the job ends (done, stopped or failed). `views(domain, model, data_obs)` builds a snapshot's views
    (default: `explorer.derived.model_views`). Extra keywords are TrainConfig fields; `critic_iterations`
    defaults to min(TrainConfig's, iterations).
    """
    if latent not in LATENTS:
        raise CiganError(f"latent must be one of {', '.join(LATENTS)}, got {latent!r}")
    if iterations < 1:
        raise CiganError(f"iterations must be at least 1, got {iterations}")
    log_every = log_every or default_log_every(iterations)
    snapshot_every = snapshot_every or default_snapshot_every(iterations, log_every)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = (runs or registry.runs or DEFAULT_RUNS) / f"{domain_name.replace(':', '-').replace('/', '-')}-{latent}-" \
        f"{iterations}-{stamp}"
    critic_iterations = int(config.pop("critic_iterations", min(TrainConfig().critic_iterations, iterations)))
    job = TrainJob(domain_name, latent, iterations, out, log_every=log_every, snapshot_every=snapshot_every,
                   critic_iterations=critic_iterations)

    def notify(listener: Listener | None) -> None:
        if listener is not None:
            try:
                listener(job)
            except Exception as e:  # noqa: BLE001 -- a drawing error must not kill the training run
                print(f"explorer: training listener failed: {type(e).__name__}: {e}", flush=True)

    def run() -> None:
        job.status = "running"
        try:
            from cigan.causal_infogan import CausalInfoGAN
            from explorer.derived import model_views

            domain, data = registry.domain(domain_name), registry.dataset(domain_name)
            subset = data_subset(data)
            build_views = views or model_views

            def callback(model, iteration: int, losses: dict[str, float]) -> bool:
                with job.lock:
                    job.iteration = iteration
                    job.history["iteration"].append(float(iteration))
                    for k in LOSSES:
                        job.history[k].append(float(losses.get(k, 0.0)))
                notify(on_progress)
                if job.stop_requested.is_set():
                    return False
                if iteration % snapshot_every == 0 and iteration < iterations:
                    t0 = time.perf_counter()
                    frozen = copy.deepcopy(model)  # training goes on with the original
                    snap = CausalInfoGAN.from_model(domain, frozen, subset, progress=False)
                    v = build_views(domain, snap, data.observations)
                    job.snapshot = Snapshot(iteration, snap, v, time.perf_counter() - t0)
                    job.n_snapshots += 1
                    notify(on_snapshot)
                return True

            model = CausalInfoGAN(domain, seed=seed, latent=latent, iterations=iterations, log_every=log_every,
                                  progress=False, critic_iterations=0, **config)
            model.fit(data, callback=callback)
            if critic_iterations and not job.stop_requested.is_set():
                from cigan.model.train import attach_imagination

                job.phase = "critic"
                notify(on_progress)
                attach_imagination(model.model_, data, critic_iterations=critic_iterations)
            model.save(out)
            job.method = registry.add_checkpoint(out, domain_name)
            job.status = "stopped" if job.stop_requested.is_set() and job.iteration < iterations else "done"
        except Exception as e:  # noqa: BLE001 -- reported in the panel; the server keeps running
            job.status, job.error = "failed", str(e) if isinstance(e, CiganError) else f"{type(e).__name__}: {e}"
        finally:
            job.finished = time.perf_counter()
            job.done.set()
            notify(on_done)

    threading.Thread(target=run, name=f"explorer-train-{domain_name}", daemon=True).start()
    return job
