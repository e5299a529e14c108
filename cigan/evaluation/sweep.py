"""The fits of a sweep, run here one after another or spread over Ray workers (`pip install -e ".[ray]"`).

A fit is `fit_task(FitTask)`: generate the seed's data, fit the method with one candidate's hyper-parameters, score
it on the dev pairs, and return the fitted model. It is a pure function of the task (every fit is seeded and
trains on one thread), so where it runs does not change its result: `run_tasks` with Ray returns exactly what the
serial loop returns (`tests/test_sweep.py`). Several seeds of Causal InfoGAN in one task train as one batched
ensemble (`CausalInfoGAN.fit_together`), bit for bit as one by one.

`workers` starts a local Ray instance with that many CPUs, bound to 127.0.0.1; `address` joins a running cluster
(`ray start --head` on one machine, `ray start --address HEAD:6379` on the others, then `--ray HEAD:6379`), whose
workers need this package installed (the same version) and read maze files from the same paths.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable

from cigan.errors import CiganError

__all__ = ["FitTask", "FitResult", "fit_task", "run_tasks", "start_local_ray"]


@dataclass(frozen=True)
class FitTask:
    domain: str
    """Domain name (as `make_domain` takes it)."""
    method: str
    seeds: tuple[int, ...]
    """One seed, or several that a batched method fits at once."""
    candidate: int
    """Index of the candidate in the grid (for the caller's bookkeeping)."""
    params: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    """The protocol's constructor options (`cigan.evaluation.methods.method_options`)."""


@dataclass
class FitResult:
    seed: int
    candidate: int
    model: object
    fit_time_s: float
    """Fit time of this seed; for seeds fitted together, the batch's time split evenly."""
    dev_feasibility: float
    batch_size: int = 1
    """How many seeds were fitted together (1: alone)."""


@lru_cache(maxsize=4)
def _data(domain: str, seed: int):
    """A seed's training data, kept for the next candidate of the same seed (the serial loop, a Ray worker)."""
    from cigan.data import Dataset
    from cigan.domains import make_domain

    return Dataset.generate(make_domain(domain), seed)


def fit_task(task: FitTask) -> list[FitResult]:
    """The task's fits and dev scores on one thread — torch's and the BLAS / OpenMP pools numpy and scikit-learn
    use — wherever it runs: a Ray worker has one CPU, and a matrix product split over two threads rounds
    differently (K-means' scores differed in the 15th digit between the serial run and Ray before)."""
    import torch
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            return _fit_task(task)
    finally:
        torch.set_num_threads(threads)


def _fit_task(task: FitTask) -> list[FitResult]:
    from cigan.domains import make_domain
    from cigan.evaluation.methods import method_spec
    from cigan.evaluation.selection import dev_feasibility

    domain = make_domain(task.domain)
    spec = method_spec(task.method)
    datas = [_data(task.domain, s) for s in task.seeds]
    models = [spec.make(domain, seed=s, **task.params, **task.options) for s in task.seeds]
    t0 = time.perf_counter()
    if len(models) > 1:
        models = type(models[0]).fit_together(models, datas)
        times = [(time.perf_counter() - t0) / len(models)] * len(models)
    else:
        models[0].fit(datas[0])
        times = [time.perf_counter() - t0]
    return [FitResult(s, task.candidate, m, t, dev_feasibility(domain, m), len(models))
            for s, m, t in zip(task.seeds, models, times)]


def _ray():
    try:
        import ray
    except ImportError:
        raise CiganError('--workers / --ray need Ray: pip install -e ".[ray]"') from None
    return ray


def start_local_ray(workers: int) -> None:
    """A Ray instance on this machine with `workers` CPUs, bound to 127.0.0.1, whose workers import this very
    package (a checkout need not be the installed one)."""
    import cigan

    env = {"env_vars": {"PYTHONPATH": str(Path(cigan.__file__).resolve().parents[1])}}
    _ray().init(num_cpus=workers, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False,
                runtime_env=env)


def run_tasks(tasks: list[FitTask], *, workers: int | None = None, address: str | None = None,
              progress: Callable[[int], None] | None = None) -> list[FitResult]:
    """Every task's results, in task order: serially here, or on Ray when `workers` (> 1) or `address` is given.
    `progress(n)` is called as tasks finish."""
    if address is None and (workers is None or workers <= 1):
        out = []
        for t in tasks:
            out += fit_task(t)
            if progress:
                progress(1)
        return out
    ray = _ray()
    started = not ray.is_initialized()
    if started:
        if address is not None:
            ray.init(address=address, log_to_driver=False)
        else:
            start_local_ray(workers)
    try:
        remote = ray.remote(num_cpus=1)(fit_task)
        pending = {remote.remote(t): i for i, t in enumerate(tasks)}
        done: dict[int, list[FitResult]] = {}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                done[pending.pop(ref)] = ray.get(ref)
                if progress:
                    progress(1)
        return [r for i in range(len(tasks)) for r in done[i]]
    finally:
        if started:
            ray.shutdown()
