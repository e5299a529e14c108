"""The tracked check (`cigan.rope.tracked_check`): real paths pass with states close to the truth, a crossfade does
not, a replay threshold no step can meet fails every moving real path on its replay, the chamfer-only gate passes
no more than the either-fit gate, and the step test's file round-trips and names what is wrong with a bad one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cigan.errors import CiganError
from cigan.rope import check, dataset, subpixel
from cigan.rope.simulator import RopeParams, curve_distance
from cigan.rope.tracked_check import StepTest, check_plans_tracked

T = 6


@pytest.fixture(scope="module")
def setting():
    data = dataset.generate(40, pokes_per_run=30, seed=5)
    held = check.held_out_runs(data)
    train = np.setdiff1d(data.runs(), held)
    reference = data.subset(train)
    # the thresholds `check.calibrate` measures on the 300-run data set (benchmarks/rope_plans.py), which this
    # simulator and renderer also made: calibrating here would cost most of the test
    cal = check.Calibration(gate=0.209, unexplained=14.3, min_area=141.0, one_poke=0.16, stay=0.0105,
                            link=RopeParams().link)
    tk = check.tasks(data, n=2, min_pokes=3, max_pokes=T - 1, min_distance=0.1, runs=held)
    real = np.stack([check.real_path(data, a, b, T)[0] for a, b in tk])
    idx = np.stack([check.real_path(data, a, b, T)[1] for a, b in tk])
    cross = np.stack([check.crossfade(data.frames[a], data.frames[b], T) for a, b in tk])
    nodes = data.nodes.astype(np.float64)
    profile = subpixel.estimate_profile(reference.frames[:300], reference.nodes[:300])
    step = StepTest(profile, one_poke=cal.one_poke, replay_residual=0.04, source="test")
    return dict(data=data, reference=reference, cal=cal, tk=tk, real=real, cross=cross, truth=nodes[idx],
                starts=nodes[tk[:, 0]], goals=nodes[tk[:, 1]], step=step)


def test_real_paths_pass_and_a_crossfade_does_not(setting):
    s = setting
    plans = np.concatenate([s["real"], s["cross"][:1]])
    v = check_plans_tracked(plans, np.concatenate([s["starts"], s["starts"][:1]]),
                            np.concatenate([s["goals"], s["goals"][:1]]), s["reference"], s["cal"], s["step"],
                            RopeParams())
    real, cross = v[:2], v[2:]
    assert all(x.feasible for x in real), [x.reason for x in real]
    for x, true in zip(real, s["truth"]):  # the tracked states: within a pixel of the truth on every frame
        assert curve_distance(x.states, true).max() < 1.0 / 64
    assert not any(x.feasible for x in cross) and all("not a rope" in x.reason for x in cross)


@pytest.fixture
def untracked(monkeypatch):
    """The wiring tests below do not need the tracking's precision (about 1 s a frame): states = the chamfer fits."""
    monkeypatch.setattr(subpixel, "track", lambda plans, fits, *a, **k: (np.asarray(fits, np.float64),
                                                                         np.zeros(fits.shape[:2])))


def test_the_replay_and_the_chamfer_gate_are_wired(setting, untracked):
    s = setting
    one = (s["real"][:1], s["starts"][:1], s["goals"][:1], s["reference"], s["cal"])
    strict = check_plans_tracked(*one, StepTest(s["step"].profile, s["step"].one_poke, replay_residual=0.0))[0]
    assert not strict.feasible and "is not one poke" in strict.reason, strict.reason
    # one poke 0: every plan fails at its ends, before any replay (the costly part), and the gate is still counted
    w = check_plans_tracked(*one, StepTest(s["step"].profile, 0.0, 0.04, gate="chamfer"))
    base = check.check_plans(*one)
    assert [x.n_off for x in w] == [x.n_off for x in base]  # the chamfer gate is the plain check's gate


def test_rope_plans_checks_with_the_step_test_file(setting, untracked, tmp_path):
    """benchmarks/rope_plans.py --step-test: its checker is the tracked check; a frame no rope could render is failed
    by the lower bound without a fit, the rest by the tracked check."""
    from benchmark_modules import load_benchmark

    rp = load_benchmark("rope_plans")
    s = setting
    assert rp.make_checker(None, s["data"]) is check.check_plans
    s["step"].save(tmp_path / "st.json")
    checker = rp.make_checker(tmp_path / "st.json", s["data"])
    plans = s["real"].copy()
    plans[1, 2] = 0.0  # a grey frame
    v, n_pregated = rp.check_with_pregate(plans, s["starts"], s["goals"], s["reference"], s["cal"],
                                          rp.rope_area(s["reference"]), checker)
    assert n_pregated == 1 and "lower bound" in v[1].reason
    assert v[0].reason == check_plans_tracked(s["real"][:1], s["starts"][:1], s["goals"][:1], s["reference"],
                                              s["cal"], s["step"])[0].reason


def test_step_test_files_round_trip_and_bad_ones_are_named(setting, tmp_path):
    st = setting["step"]
    st.save(tmp_path / "st.json")
    again = StepTest.load(tmp_path / "st.json")
    assert again.one_poke == st.one_poke and again.gate == "either" and np.array_equal(again.profile.body, st.profile.body)
    d = json.loads((tmp_path / "st.json").read_text())
    del d["replay_residual"]
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(CiganError, match=r"bad.json: missing field\(s\) replay_residual"):
        StepTest.load(tmp_path / "bad.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(CiganError, match="broken.json: cannot read"):
        StepTest.load(tmp_path / "broken.json")
    with pytest.raises(CiganError, match="gate is 'either' or 'chamfer'"):
        StepTest(st.profile, 0.1, 0.04, gate="rms")
    with pytest.raises(CiganError, match="plans of one length"):
        check_plans_tracked([setting["real"][0], setting["real"][1][:4]], setting["starts"], setting["goals"],
                            setting["reference"], setting["cal"], st)
