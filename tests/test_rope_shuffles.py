"""benchmarks/rope_shuffles.py: the shuffled control with several shuffles a task, each checked by the tracked check
and judged on its true states; a rerun keeps the sets already done. A tiny generated data set, one thread."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from cigan.errors import CiganError

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_more_shuffles_are_checked_judged_on_the_truth_and_resumed(tmp_path):
    from benchmark_modules import load_benchmark
    from cigan.rope import check, dataset
    from cigan.rope.simulator import curve_distance
    from cigan.rope.tracked_check import StepTest

    bench = load_benchmark("rope_shuffles")
    dataset.save(dataset.generate(30, pokes_per_run=20, seed=5), tmp_path / "data")
    # the shipped thresholds with no replay limit, so the truth's verdict is the step sizes alone
    st = StepTest.load(bench.STEP_TEST)
    replace(st, replay_residual=1.0).save(tmp_path / "step_test.json")
    args = bench.Args(data=tmp_path / "data", shuffles=0, step_test=tmp_path / "step_test.json", n_tasks=2,
                      n_frames=6, calibration=tmp_path / "cal.json", calib_pairs=6, bootstrap=200,
                      out=tmp_path / "out")
    bench.main(args)
    # a rerun with one more set checks only the new one
    saved = json.loads((tmp_path / "out" / "results.json").read_text())
    saved["sets"][0]["reasons"] = ["kept"] * 2  # marks the set a rerun must not redo
    (tmp_path / "out" / "results.json").write_text(json.dumps(saved))
    r = bench.main(replace(args, shuffles=1))
    assert r["sets"][0]["reasons"] == ["kept"] * 2
    data = dataset.load(tmp_path / "data")
    tk = np.asarray(r["key"]["tasks"])
    assert [s["set"] for s in r["sets"]] == [0, 1] and [s["seed"] for s in r["sets"]] == [0, 1000]
    for s in r["sets"]:
        # set j's plans show check.shuffled_path's frames at seed 1000·j + k for task k (set 0: the benchmark's)
        assert len(s["passed"]) == len(s["truth_feasible"]) == len(tk)
        for k, (a, b) in enumerate(tk):
            order = check.shuffled_order(6, s["seed"] + k)
            true = data.nodes[check.real_path(data, int(a), int(b), 6)[1][order]].astype(np.float64)
            # no replay limit: the truth's verdict is the step sizes alone
            assert s["truth_feasible"][k] == bool(curve_distance(true[1:], true[:-1]).max() <= st.one_poke)
    summ = r["summary"]
    assert summ["plans"] == 2 * len(tk) and summ["per_set_passed"] == [sum(s["passed"]) for s in r["sets"]]
    passed, truth = (np.array([s[k] for s in r["sets"]], bool) for k in ("passed", "truth_feasible"))
    assert summ["false_passes"] == int((passed & ~truth).sum()) and summ["infeasible"] == int((~truth).sum())
    assert 0 <= summ["passed_interval"][0] <= summ["passed_share"] <= summ["passed_interval"][1] <= 1
    assert "2 shuffles a task" in (tmp_path / "out" / "table.md").read_text()
    with pytest.raises(CiganError, match="--shuffles must be"):
        bench.main(replace(args, shuffles=-1))
