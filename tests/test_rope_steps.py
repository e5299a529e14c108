"""benchmarks/rope_steps.py: the tracked check's step test alone, on saved states."""

from __future__ import annotations

import json

import numpy as np
import pytest
from benchmark_modules import load_benchmark

from cigan.errors import CiganError
from cigan.rope import dataset
from cigan.rope.simulator import curve_distance

rs = load_benchmark("rope_steps")


@pytest.fixture(scope="module")
def run():
    return dataset.generate(1, pokes_per_run=12, seed=3).nodes.astype(np.float64)  # (13, L, 2) true states


def test_real_steps_pass_and_a_one_step_morph_does_not(run):
    """A run's true states (single pokes) replay to well under the residual; the straight morph from its first to
    its last state in one step is within one poke's size but is not one poke."""
    morph = np.stack([run[0], run[12]])[None]
    assert 0.0105 < curve_distance(run[12], run[0]) <= 0.18
    nan_plan = np.full_like(run[None, :6], np.nan)
    r = rs.step_test(np.concatenate([run[None, :6], nan_plan]), 0.18, 0.04, 0.0105)
    assert r["n_plans"] == 2 and r["n_fitted"] == 1 and r["plans_passing_n"] == 1  # the unfitted plan is left out
    assert max(r["residuals"]) < 0.01 and r["within_one_poke"] == 1.0
    m = rs.step_test(morph, 0.18, 0.04, 0.0105)
    assert m["plans_passing_n"] == 0 and m["residuals"][0] > 0.04 and m["replayed_as_one_poke"] == 0.0
    big = rs.step_test(morph, 0.1, 0.04, 0.0105)  # over one poke: failed without a replay
    assert big["within_one_poke"] == 0.0 and big["residuals"] == [] and big["plans_passing_n"] == 0


def test_inputs_are_checked_before_any_replay(tmp_path):
    with pytest.raises(CiganError, match="expected LABEL=PATH:KEY"):
        rs.parse("no label")
    assert rs.parse("a b=x/states.npz:real path/tracked") == ("a b", rs.Path("x/states.npz"), "real path/tracked")
    np.savez(tmp_path / "s.npz", plans=np.zeros((2, 3, 4)))
    with pytest.raises(CiganError, match="no array 'other'"):
        rs.load_states(tmp_path / "s.npz", "other")
    with pytest.raises(CiganError, match=r"expected states \(n, T, L, 2\), got shape \(2, 3, 4\)"):
        rs.load_states(tmp_path / "s.npz", "plans")
    with pytest.raises(CiganError, match="nothing.npz: not found"):
        rs.load_states(tmp_path / "nothing.npz", "plans")
    (tmp_path / "cal.json").write_text(json.dumps({"calibration": {}}))
    with pytest.raises(CiganError, match="no calibration.stay"):
        rs.main(rs.Args(states=(f"x={tmp_path / 's.npz'}:plans",), calibration=tmp_path / "cal.json",
                        out=tmp_path / "out"))


def test_evenness_is_the_largest_step_over_the_median(run):
    """A rope slid by 0.01, 0.01, 0.01 and then 0.03 has a largest step 3× its median; the run's own pokes read
    their own ratio; a plan that stands still and jumps once (median step 0) is left out."""
    shifts = np.array([0.0, 0.01, 0.02, 0.03, 0.06])
    slid = (run[0][None] + shifts[:, None, None] * np.array([1.0, 0.0]))[None]  # (1, 5, L, 2)
    assert rs.step_test(slid, 0.18, 0.04, 0.005)["largest_over_median_step"] == pytest.approx(3.0, rel=1e-6)
    steps = curve_distance(run[1:7], run[:6])
    even = rs.step_test(run[None, :7], 0.18, 0.04, 0.0105)
    assert even["largest_over_median_step"] == pytest.approx(steps.max() / np.median(steps))
    still = np.stack([run[0]] * 3 + [run[6]] * 4)[None]
    assert np.isnan(rs.step_test(still, 0.18, 0.04, 0.0105)["largest_over_median_step"])
