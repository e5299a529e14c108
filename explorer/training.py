"""Training a Causal InfoGAN from the panel: a background job that fits, saves a checkpoint into the runs
folder and registers it as a method, while the server keeps serving.

The library's `train()` has no progress callback yet, so the job reports its state and elapsed time, not the
iteration; the map, latent view and graph show the model once it is trained (see the report in issue 4 for
the hook that live updates need).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from cigan.errors import CiganError
from explorer.registry import REPO, ModelRegistry

LATENTS = ("binary", "onehot", "continuous")
DEFAULT_RUNS = REPO / "runs" / "explorer"
"""Where panel-trained checkpoints go without --runs (runs/ is git-ignored)."""


@dataclass
class TrainJob:
    domain_name: str
    latent: str
    iterations: int
    out_dir: Path
    status: str = "queued"
    """queued → running → done | failed"""
    error: str | None = None
    method: str | None = None
    """The registry's method id of the trained model, once done."""
    started: float = field(default_factory=time.perf_counter)
    finished: float | None = None
    done: threading.Event = field(default_factory=threading.Event, repr=False)

    def elapsed(self) -> float:
        return (self.finished or time.perf_counter()) - self.started

    def describe(self) -> str:
        what = f"{self.latent} latent, {self.iterations} iterations on {self.domain_name}"
        if self.status == "done":
            return f"Trained ({what}) in {self.elapsed():.0f} s: {self.method}"
        if self.status == "failed":
            return f"Training failed ({what}): {self.error}"
        return f"Training ({what}) … {self.elapsed():.0f} s"


def start_training(registry: ModelRegistry, domain_name: str, latent: str, iterations: int,
                   runs: Path | None = None, on_done: Callable[[TrainJob], None] | None = None,
                   seed: int = 0) -> TrainJob:
    """Start a background training run; `on_done(job)` is called from the worker when it ends."""
    if latent not in LATENTS:
        raise CiganError(f"latent must be one of {', '.join(LATENTS)}, got {latent!r}")
    if iterations < 1:
        raise CiganError(f"iterations must be at least 1, got {iterations}")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = (runs or registry.runs or DEFAULT_RUNS) / f"{domain_name.replace(':', '-').replace('/', '-')}-{latent}-" \
        f"{iterations}-{stamp}"
    job = TrainJob(domain_name, latent, iterations, out)

    def run() -> None:
        job.status = "running"
        try:
            from cigan.causal_infogan import CausalInfoGAN

            model = CausalInfoGAN(registry.domain(domain_name), seed=seed, latent=latent, iterations=iterations,
                                  progress=False)
            model.fit(registry.dataset(domain_name)).save(out)
            job.method = registry.add_checkpoint(out, domain_name)
            job.status = "done"
        except Exception as e:  # noqa: BLE001 -- reported in the panel; the server keeps running
            job.status, job.error = "failed", str(e) if isinstance(e, CiganError) else f"{type(e).__name__}: {e}"
        finally:
            job.finished = time.perf_counter()
            job.done.set()
            if on_done is not None:
                on_done(job)

    threading.Thread(target=run, name=f"explorer-train-{domain_name}", daemon=True).start()
    return job
