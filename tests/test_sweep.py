"""A tiny sweep on a local two-worker Ray instance (127.0.0.1) gives exactly the serial results
(`cigan.evaluation.sweep`): K-means over two candidates, and two Causal InfoGAN seeds, one per worker."""

from __future__ import annotations

import os

import pytest

from cigan.domains import make_domain
from cigan.evaluation import evaluate

ray = pytest.importorskip("ray")

if not os.environ.get("CIGAN_RAY_TESTS"):
    # Run on demand (CIGAN_RAY_TESTS=1) until a hang is understood: on the shared 2-core machine the main
    # process's serial K-means fit blocked inside numpy's BLAS matrix product (`ClusterAbstraction.encode`) for
    # over 13 minutes after the local Ray instance started, and a hung test would take CI's whole time. The serial
    # runs now finish before Ray starts (`serial_results`), which removes that case, and every fit runs on one
    # thread (`fit_task`); since then it passed here (2026-12-20), but not yet often enough to risk CI on it.
    pytest.skip("Ray sweep test off by default (set CIGAN_RAY_TESTS=1); see the comment above", allow_module_level=True)
BOOKKEEPING = ("fit_time_s", "plan_time_s", "fitted_together")
"""What may differ: times, and how many seeds shared an ensemble (serially both seeds, on two workers one each)."""
CASES = [("kmeans", "imagined", [{"n_clusters": 8}, {"n_clusters": 16}]),  # centroid plans: fast to score
         # short training, one restart, and the edges decoder: each fit and its dev score in seconds
         ("cigan", "data", [{"iterations": 30, "critic_iterations": 0, "restarts": 1, "decoder": "edges"}])]


def without_times(result: dict) -> dict:
    return {**result, "seeds": [{k: v for k, v in e.items() if k not in BOOKKEEPING} for e in result["seeds"]]}


@pytest.fixture(scope="module")
def serial_results():
    """The serial runs, made before any Ray instance exists."""
    domain = make_domain("tunnels")
    return {method: evaluate(domain, method, 2, protocol=protocol, grid=grid, progress=False)
            for method, protocol, grid in CASES}


@pytest.fixture(scope="module")
def local_ray(serial_results):
    from cigan.evaluation.sweep import start_local_ray

    start_local_ray(2)
    yield
    ray.shutdown()


def test_a_sweep_on_two_ray_workers_equals_the_serial_run(serial_results, local_ray):
    domain = make_domain("tunnels")
    for method, protocol, grid in CASES:
        serial = serial_results[method]
        on_ray = evaluate(domain, method, 2, protocol=protocol, grid=grid, progress=False, workers=2)
        assert without_times(on_ray) == without_times(serial), method
        assert len(on_ray["dev_sweep"]) == len(grid)
    assert serial_results["cigan"]["seeds"][0]["fitted_together"] == 2 and "fitted_together" not in on_ray["seeds"][0]
