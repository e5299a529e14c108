"""The exact check of rope plans: it passes real paths and rejects the control plans (a pixel crossfade, "stay at the
start, then jump to the goal"), its thresholds are sensible, and the tasks are many pokes apart.

One small generated data set, calibrated once (the fits are the slow part: ~1 ms per frame and Adam step on a CPU).
"""

from __future__ import annotations

import numpy as np
import pytest

from cigan.errors import CiganError
from cigan.rope import check, dataset
from cigan.rope.simulator import RopeParams, curve_distance

N_TASKS = 4


@pytest.fixture(scope="module")
def setup():
    data = dataset.generate(40, pokes_per_run=30, seed=11)
    held = data.runs()[-20:]
    cal = check.calibrate(data, runs=held, n_pairs=40)
    tasks = check.tasks(data, n=N_TASKS, runs=held)
    reference = data.subset(data.runs()[:-20])
    plans, starts, goals, kinds = [], [], [], []
    for i, j in tasks:
        for kind, plan in (("real", check.real_path(data, i, j)[0]), ("crossfade", check.crossfade(data.frames[i], data.frames[j])),
                           ("stay_then_jump", check.stay_then_jump(data.frames[i], data.frames[j]))):
            plans.append(plan)
            starts.append(data.nodes[i])
            goals.append(data.nodes[j])
            kinds.append(kind)
    verdicts = check.check_plans(plans, np.array(starts), np.array(goals), reference, cal)
    by_kind = {k: [v for v, kk in zip(verdicts, kinds) if kk == k] for k in set(kinds)}
    return data, cal, tasks, by_kind


def test_calibrated_thresholds_are_sensible(setup):
    data, cal, tasks, _ = setup
    p = RopeParams()
    assert cal.link == pytest.approx(p.link)
    # one poke: above the largest true hit step of most pokes, below the task distances (so a jump is detectable)
    assert cal.stats["true_hit_step_all"]["p50"] < cal.one_poke < 0.25
    assert cal.one_poke >= p.poke_min
    # stays: below the smallest recovered hits, above zero (the fit's own noise)
    assert 0 < cal.stay < cal.one_poke / 3
    # gate: above the residual of every calibrated real frame, well below that of a blend of two ropes (~0.25+)
    assert cal.stats["residual"]["p100"] <= cal.gate < 0.3
    assert cal.to_dict()["stats"]["n_hits"] == 40


def test_tasks_are_many_pokes_apart_in_held_out_runs(setup):
    data, cal, tasks, _ = setup
    assert tasks.shape == (N_TASKS, 2)
    assert (data.run[tasks[:, 0]] == data.run[tasks[:, 1]]).all()
    assert np.isin(data.run[tasks[:, 0]], data.runs()[-20:]).all()
    hits = np.nan_to_num(data.actions[:, 3]) == 1
    n_hits = np.array([hits[i + 1:j + 1].sum() for i, j in tasks])
    assert (n_hits >= 5).all() and (n_hits <= 9).all()
    far = curve_distance(data.nodes[tasks[:, 0]], data.nodes[tasks[:, 1]])
    assert (far >= 0.25).all() and (far > 1.2 * cal.one_poke).all()
    with pytest.raises(CiganError, match="generate more runs"):
        check.tasks(data, n=10_000, runs=data.runs()[-2:])


def test_real_paths_pass_and_controls_fail(setup):
    _, _, _, by_kind = setup
    real = [v.feasible for v in by_kind["real"]]
    assert np.mean(real) >= 0.75, [v.reason for v in by_kind["real"]]
    assert not any(v.feasible for v in by_kind["crossfade"]), [v.reason for v in by_kind["crossfade"]]
    assert not any(v.feasible for v in by_kind["stay_then_jump"]), [v.reason for v in by_kind["stay_then_jump"]]
    # stay-then-jump is caught as a jump at its last step, after stays
    for v in by_kind["stay_then_jump"]:
        assert v.n_jumps >= 1 and v.steps[-1] > max(v.steps[:-1])
    summary = check.summary(by_kind["real"])
    assert summary["n"] == N_TASKS and summary["feasible"] == np.mean(real)


def test_bad_plans_are_clear_errors(setup):
    data, cal, _, _ = setup
    start, goal = data.nodes[0], data.nodes[5]
    with pytest.raises(CiganError, match="expected \\(T, 64, 64\\)"):
        check.check_plan(np.zeros((3, 32, 32)), start, goal, data, cal)
    with pytest.raises(CiganError, match="non-finite"):
        check.check_plan(np.full((3, 64, 64), np.nan), start, goal, data, cal)
    with pytest.raises(CiganError, match="not an ordered pair"):
        check.real_path(data, 5, 0)
