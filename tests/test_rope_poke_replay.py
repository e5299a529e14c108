"""The poke replay: a step made by one poke of the simulator replays to (nearly) nothing; one made by two pokes at
opposite ends of the rope does not."""

from __future__ import annotations

import numpy as np
import pytest

from cigan.rope.poke_replay import poke_residual
from cigan.rope.simulator import RopeParams, apply_poke, curve_distance, random_shapes

P = RopeParams()
SEARCH = dict(n_directions=12, n_magnitudes=4, top=3, rounds=3, perturbations=16)


@pytest.fixture(scope="module")
def ropes():
    rng = np.random.default_rng(3)
    a = random_shapes(rng, 6, P)
    # one poke: a random node, direction and magnitude
    g = rng.integers(0, P.n_nodes, 6)
    th = rng.uniform(0, 2 * np.pi, 6)
    mag = rng.uniform(0.05, P.poke_max, 6)
    one, _ = apply_poke(a, g, mag[:, None] * np.stack([np.cos(th), np.sin(th)], -1), P)
    # two pokes: one at each end, in perpendicular directions
    d1 = 0.08 * np.stack([np.cos(th), np.sin(th)], -1)
    d2 = 0.08 * np.stack([-np.sin(th), np.cos(th)], -1)
    mid, _ = apply_poke(a, np.zeros(6, int), d1, P)
    two, _ = apply_poke(mid, np.full(6, P.n_nodes - 1), d2, P)
    return a, one, two


def test_one_poke_replays_and_two_do_not(ropes):
    a, one, two = ropes
    r1, best = poke_residual(a, one, P, **SEARCH)
    r2, _ = poke_residual(a, two, P, **SEARCH)
    assert best.shape == (6, 3) and np.all((best[:, 0] >= 0) & (best[:, 0] < P.n_nodes))
    # one poke: within a fraction of its own size (the grid and refinement are coarse, never exact)
    assert np.all(r1 < 0.25 * curve_distance(a, one) + 0.01), (r1, curve_distance(a, one))
    assert np.median(r2) > 3 * np.median(r1), (r1, r2)
    # the best poke's replay is what the residual says
    moved, _ = apply_poke(a, best[:, 0].astype(int), best[:, 1:], P)
    assert np.allclose(curve_distance(moved, one), r1)


def test_bad_shapes_are_clear_errors(ropes):
    a, one, _ = ropes
    with pytest.raises(ValueError, match="same shape"):
        poke_residual(a, one[:3], P)


def test_dev_sweep_end_to_end(tmp_path):
    """benchmarks/rope_check_dev.py on a tiny data set: dev tasks from training runs outside the calibration runs,
    every control checked once, the sweeps and the replay written, the figure redrawn from the JSON."""
    import json

    from benchmark_modules import load_benchmark
    from cigan.rope import dataset

    dev = load_benchmark("rope_check_dev")
    dataset.save(dataset.generate(60, pokes_per_run=30, seed=5), tmp_path / "data")
    args = dev.Args(data=tmp_path / "data", n_tasks=2, calibration=tmp_path / "cal.json", calib_pairs=16, threads=1,
                    pokes=(0.12, 0.16), gates=(1.0,), residuals=(0.05,), out=tmp_path / "out")
    r = dev.main(args)
    assert set(r["sweep"]) == {"real path", "shuffled", "crossfade", "stay then jump"}
    # dev runs: training runs just before the calibration runs, never held-out ones
    assert r["dev_runs"] == list(range(28, 38)) and np.isin(np.asarray(r["tasks"]) // 31, r["dev_runs"]).all()
    assert all(0 <= x <= 1 for v in r["sweep"].values() for x in v["1"])
    for name in ("real path", "shuffled"):
        row = r["replay"][name]
        assert len(row["max_residual"]) == len(row["plans"]) == len(row["max_hits_per_step"])
    # the step test with a replay is never passed by more plans than the step test alone
    assert r["replay"]["real path"]["sweep"]["0.16"][0] <= r["sweep"]["real path"]["1"][1]
    saved = json.loads((tmp_path / "out" / "results.json").read_text())
    assert saved["tasks"] == r["tasks"] and (tmp_path / "out" / "sweep.png").is_file()
    (tmp_path / "out" / "sweep.png").unlink()
    dev.main(dev.Args(out=tmp_path / "out", figure_only=True))
    assert (tmp_path / "out" / "sweep.png").is_file()
