"""A tiny sweep on a local two-worker Ray instance (127.0.0.1) gives exactly the serial results
(`cigan.evaluation.sweep`): K-means over two candidates, and two Causal InfoGAN seeds, one per worker.

The sweep runs in a child process (this file run as a script) under a hard time limit, in its own process group:
on the shared 2-core machine the main process once blocked inside numpy's BLAS matrix product for over 13 minutes
after a local Ray instance started. The serial runs now finish before Ray starts and every fit runs on one thread
(`fit_task`), which removed that case; the limit makes any hang that remains one failed test with its output, not a
CI run that never ends.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray")

LIMIT_S = 600
"""The child's time limit: it took 29-66 s on the 2-core development machine (a numpy job beside it: 66 s; at the
lowest priority beside two training runs that held both cores: 310 s)."""
BOOKKEEPING = ("fit_time_s", "plan_time_s", "fitted_together")
"""What may differ: times, and how many seeds shared an ensemble (serially both seeds, on two workers one each)."""
CASES = [("kmeans", "imagined", [{"n_clusters": 8}, {"n_clusters": 16}]),  # centroid plans: fast to score
         # short training, one restart, and the edges decoder: each fit and its dev score in seconds
         ("cigan", "data", [{"iterations": 30, "critic_iterations": 0, "restarts": 1, "decoder": "edges"}])]


def without_times(result: dict) -> dict:
    return {**result, "seeds": [{k: v for k, v in e.items() if k not in BOOKKEEPING} for e in result["seeds"]]}


def sweep_both_ways() -> dict:
    """{method: (serial result, Ray result)}: the serial runs first, before any Ray instance exists."""
    import ray

    from cigan.domains import make_domain
    from cigan.evaluation import evaluate
    from cigan.evaluation.sweep import start_local_ray

    domain = make_domain("tunnels")
    serial = {m: evaluate(domain, m, 2, protocol=p, grid=g, progress=False) for m, p, g in CASES}
    start_local_ray(2)
    try:
        on_ray = {m: evaluate(domain, m, 2, protocol=p, grid=g, progress=False, workers=2) for m, p, g in CASES}
    finally:
        ray.shutdown()
    return {m: [serial[m], on_ray[m]] for m, _, _ in CASES}


def test_a_sweep_on_two_ray_workers_equals_the_serial_run(tmp_path: Path):
    out = tmp_path / "results.json"
    child = subprocess.Popen([sys.executable, __file__, str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True, start_new_session=True, env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"})
    try:
        log, _ = child.communicate(timeout=LIMIT_S)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)  # the child and the Ray processes it started
        log, _ = child.communicate()
        pytest.fail(f"the Ray sweep did not finish in {LIMIT_S} s; its output:\n{log[-4000:]}")
    assert child.returncode == 0, f"the Ray sweep failed (exit {child.returncode}):\n{log[-4000:]}"
    results = json.loads(out.read_text())
    grids = {m: g for m, _, g in CASES}
    for method, (serial, on_ray) in results.items():
        assert without_times(on_ray) == without_times(serial), method
        assert len(on_ray["dev_sweep"]) == len(grids[method])
    cigan_serial, cigan_ray = results["cigan"]
    assert cigan_serial["seeds"][0]["fitted_together"] == 2 and "fitted_together" not in cigan_ray["seeds"][0]


if __name__ == "__main__":
    from cigan.io import jsonable

    Path(sys.argv[1]).write_text(json.dumps(jsonable(sweep_both_ways())))
