"""The exact check of rope plans: it passes real paths and rejects the control plans (a pixel crossfade, "stay at the
start, then jump to the goal", the real path shuffled), its gate rejects frames that are not one rope (blends,
doubled and broken ropes, empty frames, noise) where the RMS residual alone did not, its thresholds are sensible, and
the tasks are many pokes apart.

One small generated data set, calibrated once (the fits are the slow part: ~1 ms per frame and Adam step on a CPU).
"""

from __future__ import annotations

import numpy as np
import pytest

from cigan.errors import CiganError
from cigan.rope import bad_frames, check, dataset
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
                           ("stay_then_jump", check.stay_then_jump(data.frames[i], data.frames[j])),
                           ("shuffled", check.shuffled_path(data, i, j, seed=int(i)))):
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
    # unexplained brightness: real frames fitted from their true state leave little; the gate (from frames fitted
    # without it) is above that, and well below a mid-blend's 40-75 px
    assert cal.stats["unexplained_from_true_state"]["p99"] < cal.unexplained < 30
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
    _, cal, _, by_kind = setup
    real = [v.feasible for v in by_kind["real"]]
    assert np.mean(real) >= 0.75, [v.reason for v in by_kind["real"]]
    assert not any(v.feasible for v in by_kind["crossfade"]), [v.reason for v in by_kind["crossfade"]]
    assert not any(v.feasible for v in by_kind["stay_then_jump"]), [v.reason for v in by_kind["stay_then_jump"]]
    # shuffled: a near-identity shuffle can keep every step within one poke (two hits apart often are), so "at most
    # one of the four", and far more jumps than the real paths
    assert np.mean([v.feasible for v in by_kind["shuffled"]]) <= 0.25, [v.reason for v in by_kind["shuffled"]]
    assert np.mean([v.n_jumps for v in by_kind["shuffled"]]) >= 1 + np.mean([v.n_jumps for v in by_kind["real"]])
    # the crossfade fails at its blended frames (the gate), not only by a jump; and some of those frames pass the RMS
    # residual (the old gate, which let 14% of the 57 tasks' crossfades through): the unexplained brightness catches
    # them
    assert all(v.n_off > 0 for v in by_kind["crossfade"]), [v.reason for v in by_kind["crossfade"]]
    assert any(((v.residual <= cal.gate) & (v.unexplained > cal.unexplained)).any() for v in by_kind["crossfade"])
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


def test_unexplained_brightness_counts_rope_pixels(setup):
    data, _, _, _ = setup
    i = np.arange(0, 40, 4)
    true = data.nodes[i].astype(np.float64)
    e, m = check.unexplained(data.frames[i], true)
    assert e.max() < 1.0 and m.max() < 12  # one rope explains a real frame from its true state
    area = (data.frames[i] > -1).sum(axis=(1, 2))  # about the rope's pixels (~100-200)
    e0, m0 = check.unexplained(np.full((len(i), 64, 64), -1.0, np.float32), true)
    assert (e0 == 0).all() and (m0 > 0.5 * area).all()  # a blank frame: the whole rope is missing
    other = data.nodes[i[::-1] + 1].astype(np.float64)
    e2, _ = check.unexplained(np.maximum(data.frames[i], data.frames[i[::-1] + 1]), true)
    far = curve_distance(true, other) > 0.2
    assert far.any() and (e2[far] > 20).all()  # a second rope is extra brightness


def test_gate_rejects_frames_that_are_not_one_rope(setup):
    data, cal, _, _ = setup
    held = data.subset(data.runs()[-20:])
    report = bad_frames.gate_report(held, cal, data.subset(data.runs()[:-20]), n=12, seed=1, gaps=(10,))
    assert report["real"]["pass"] >= 0.9, report["real"]
    for kind in ("blend 1/2", "doubled", "empty", "noise"):
        assert report[kind]["pass"] == 0.0, (kind, report[kind])
    # a 10-link gap (22 px) is erased only where the rope does not pass near itself: a few keep most of it
    assert report["broken, 10 links"]["pass"] <= 0.2, report["broken, 10 links"]
    with pytest.raises(CiganError, match="unknown bad-frame kind"):
        bad_frames.make("smudge", held, 2, np.random.default_rng(0))
