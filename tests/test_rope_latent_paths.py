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
