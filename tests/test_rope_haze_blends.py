"""benchmarks/rope_haze_blends.py end to end on a small simulated dataset: the crossfade control's half-and-half
blends stay off the gate whatever the haze floor, and every number it reports is a share."""

from __future__ import annotations

import json

import numpy as np
import pytest
from benchmark_modules import load_benchmark

from cigan.rope import dataset

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_the_haze_floor_does_not_make_a_half_blend_one_rope(tmp_path):
    dataset.save(dataset.generate(12, pokes_per_run=12, seed=4), tmp_path / "data")
    hb = load_benchmark("rope_haze_blends")
    out = hb.main(hb.Args(data=tmp_path / "data", calibration=tmp_path / "cal.json", floors=(0.0, 0.3), n_tasks=3,
                          min_distance=0.0, calib_pairs=20, out=tmp_path / "blends.json"))
    assert set(out["floors"]) == {"0", "0.3"} and len(out["weights"]) == 8
    for row in out["floors"].values():
        w = np.asarray(row["crossfade_by_weight"])
        assert np.all((0 <= w) & (w <= 1)) and 0 <= row["real_frames"] <= 1
        assert w[3] == 0.0 and w[4] == 0.0  # weights 4/9 and 5/9: both ropes brighter than any floor here
        assert row["crossfade_plans_all_one_rope"] == 0.0
    assert json.loads((tmp_path / "blends.json").read_text())["floors"] == json.loads(json.dumps(out["floors"]))
