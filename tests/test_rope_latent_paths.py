"""benchmarks/rope_latent_paths.py: the geometry of a path of codes against the straight line between its ends."""

from __future__ import annotations

import numpy as np
import pytest
from benchmark_modules import load_benchmark

from cigan.errors import CiganError

lp = load_benchmark("rope_latent_paths")


def test_a_straight_path_and_a_detour():
    straight = np.linspace([0.0, 0.0], [1.0, 0.0], 5)[None]  # (1, 5, 2)
    detour = np.array([[[0, 0], [0, 1], [0.5, 1], [1, 1], [1, 0]]], float)  # up, across, down: length 3
    g = lp.path_geometry(np.concatenate([straight, detour]))
    assert g["tortuosity"] == pytest.approx([1.0, 3.0])
    assert g["off_line"][0] == pytest.approx(0.0) and g["off_line"][1] == pytest.approx(np.hypot(0.25, 1.0))
    assert g["line_step"] == pytest.approx([0.25, 0.25]) and g["step"].shape == (2, 4)
    with pytest.raises(CiganError, match=r"codes shaped \(n, T >= 2, d\), got \(5, 2\)"):
        lp.path_geometry(straight[0])


def test_dev_tasks_come_from_the_dev_runs_and_are_chosen_as_the_benchmarks():
    """Tasks in the training runs just before the calibration runs, never in the held-out (test) runs."""
    from cigan.rope import check, dataset

    data = dataset.generate(60, pokes_per_run=30, seed=3)
    t = lp.dev_tasks(data, n=6)
    held = check.held_out_runs(data)
    train = np.setdiff1d(data.runs(), held)
    dev = lp.dev_runs(train, 0.2)
    assert t.shape == (6, 2) and np.isin(data.run[t], dev).all() and not np.isin(data.run[t], held).any()
    assert (data.run[t[:, 0]] == data.run[t[:, 1]]).all() and (t[:, 0] < t[:, 1]).all()
    hits = np.nan_to_num(data.actions[:, 3]) == 1
    between = np.array([hits[a + 1:b + 1].sum() for a, b in t])
    assert ((between >= 5) & (between <= 9)).all()
    assert (check.curve_distance(data.nodes[t[:, 0]], data.nodes[t[:, 1]]) >= 0.25).all()
