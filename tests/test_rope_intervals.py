"""benchmarks/rope_intervals.py: intervals over runs, seeds resampled together, and clear errors on bad inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from benchmark_modules import load_benchmark

from cigan.errors import CiganError

ri = load_benchmark("rope_intervals")


def test_bootstrap_over_runs():
    runs = np.repeat(np.arange(10), 4)  # 10 runs of 4 tasks
    all_or_none = np.repeat(np.arange(10) < 3, 4)  # runs 0-2 pass every task, the rest none: 30%
    spread = np.tile([True, False, False, False], 10)  # every run passes one task in four: 25%
    r = ri.bootstrap(runs, {"clustered": [all_or_none], "spread": [spread], "two seeds": [all_or_none, spread]},
                     2000, 0)
    c, s, two = r["rows"]["clustered"], r["rows"]["spread"], r["rows"]["two seeds"]
    assert c["mean"] == pytest.approx(0.3) and s["mean"] == pytest.approx(0.25)
    assert c["low"] < 0.15 and c["high"] > 0.5  # whole runs pass or fail together: a wide interval
    assert s["low"] == s["high"] == pytest.approx(0.25)  # every resample of runs has the same rate
    assert two["seeds"] == 2 and two["mean"] == pytest.approx(0.275) and two["per_seed"] == [0.3, 0.25]
    assert r["n_runs"] == 10 and r["tasks_per_run_max"] == 4


def test_missing_or_mismatched_results_are_clear_errors(tmp_path, monkeypatch):
    monkeypatch.setattr(ri, "SOURCES", {("a", 0): ("x", "m"), ("b", 0): ("y", "m")})
    with pytest.raises(CiganError, match="x/results.json: not found"):
        ri.load(ri.Args(results=tmp_path))
    for folder, tasks in (("x", [[0, 5]]), ("y", [[31, 40]])):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "results.json").write_text(json.dumps(
            {"tasks": tasks, "per_task": {"m": {"feasible": [True]}}}))
    with pytest.raises(CiganError, match="tasks differ"):
        ri.load(ri.Args(results=tmp_path))
    (tmp_path / "y" / "results.json").write_text(json.dumps({"tasks": [[0, 5]], "per_task": {"m": {}}}))
    with pytest.raises(CiganError, match="no per-task exact-check verdicts"):
        ri.load(ri.Args(results=tmp_path))


def test_tasks_outside_the_held_out_runs_are_a_clear_error(tmp_path, monkeypatch):
    """A task's run is its start frame // 31: data with another run length is caught by the held-out runs."""
    monkeypatch.setattr(ri, "SOURCES", {("a", 0): ("x", "m")})
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "results.json").write_text(json.dumps(
        {"tasks": [[0, 5]], "held_out_runs": [3], "per_task": {"m": {"feasible": [True]}}}))
    with pytest.raises(CiganError, match="not its held-out runs"):
        ri.load(ri.Args(results=tmp_path))


def test_tracked_judge_reads_the_controls_saved_fits_at_the_step_test_thresholds(tmp_path, monkeypatch):
    """--judge tracked: a rope_subpixel.py control passes where its gate (the chosen one), both ends, every step and
    every replay are within the step-test file's thresholds; a model's verdicts come from its per_task."""
    monkeypatch.setattr(ri, "TRACKED_SOURCES", {("model", 0): ("m", "M"), ("real", 0): ("c", "real path", "m")})
    tasks = [[0, 5], [0, 6], [31, 40], [31, 41]]
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "results.json").write_text(json.dumps({"tasks": tasks, "per_task": {
        "M": {"feasible": [True, False, False, False], "trajectory_score": [0.1, 0.2, 0.3, 0.4]},
        "real path": {"trajectory_score": [0.9, 0.8, 0.7, 0.6]}}}))
    tracked = {"steps": [[0.1, 0.1], [0.1, 0.19], [0.1, 0.1], [0.1, 0.1]],  # plan 1: a step over one poke (0.18)
               "start_error": [0.0, 0.0, 0.0, 0.0], "goal_error": [0.1, 0.1, 0.1, 0.1],
               "replay": [[0.03, 0.0], [0.0, 0.0], [0.05, 0.0], [0.0, 0.0]],  # plan 2: a replay over 0.04
               "gate_ok_either": [True, True, True, True]}
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "results.json").write_text(json.dumps(
        {"tasks": tasks, "real path": {"gate_ok": [True, True, True, False], "tracked": tracked}}))
    step_test = tmp_path / "step_test.json"
    step_test.write_text(json.dumps({"one_poke": 0.18, "replay_residual": 0.04, "gate": "either"}))
    args = ri.Args(results=tmp_path, judge="tracked", step_test=step_test)
    runs, flags, scores = ri.load(args)
    assert runs.tolist() == [0, 0, 1, 1]
    assert flags["real"][0].tolist() == [True, False, False, True]  # plan 3: off the chamfer gate, on the either
    assert flags["model"][0].tolist() == [True, False, False, False]
    assert scores == {"model": [pytest.approx(0.25)], "real": [pytest.approx(0.75)]}
    step_test.write_text(json.dumps({"one_poke": 0.18, "replay_residual": 0.04, "gate": "chamfer"}))
    assert ri.load(args)[1]["real"][0].tolist() == [True, False, False, False]
    step_test.write_text(json.dumps({"one_poke": 0.18}))
    with pytest.raises(CiganError, match="no gate, replay_residual"):
        ri.load(args)


def test_the_shuffled_control_is_also_read_among_the_shuffles_infeasible_on_their_true_states(tmp_path, monkeypatch):
    """--judge tracked: a shuffle that is feasible on its true states and passes is the judge being right; the
    rate among the infeasible shuffles counts only the others."""
    monkeypatch.setattr(ri, "CONTROLS_TRACKED", "c")
    (tmp_path / "c").mkdir()
    path = tmp_path / "c" / "results.json"
    path.write_text(json.dumps({"truth_feasible": {"shuffled": {"feasible": [False, True, False, False]}}}))
    args = ri.Args(results=tmp_path, judge="tracked")
    flags = {"shuffled (control)": [np.array([True, True, False, False])]}
    sh = ri.infeasible_shuffles(args, flags)
    assert (sh["infeasible"], sh["passed"], sh["false_passes"], sh["true_passes"]) == (3, 1, [0], [1])
    assert sh["rate"] == pytest.approx(1 / 3)
    assert ri.infeasible_shuffles(ri.Args(results=tmp_path), flags) is None  # the chamfer judge: not asked
    path.write_text(json.dumps({"truth_feasible": {"shuffled": {"feasible": [False, True]}}}))
    with pytest.raises(CiganError, match="truth_feasible holds 2 shuffled plans, the verdicts 4"):
        ri.infeasible_shuffles(args, flags)
    path.write_text(json.dumps({}))
    assert ri.infeasible_shuffles(args, flags) is None


def test_the_w32_recipe_reads_its_own_models_beside_the_presets_and_only_under_the_tracked_judge(tmp_path,
                                                                                                monkeypatch):
    """--recipe w32-code24-floor swaps the models' sources, keeps the controls, and pairs Causal InfoGAN with the
    preset's models; the chamfer judge has no such recipe."""
    monkeypatch.setattr(ri, "W32_SOURCES", {("Causal InfoGAN", 0): ("w", "Causal InfoGAN"),
                                            ("Causal InfoGAN, preset", 0): ("p", "Causal InfoGAN")})
    tasks = [[0, 5], [31, 40]]
    for folder, feasible in (("w", [True, True]), ("p", [False, True])):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "results.json").write_text(json.dumps(
            {"tasks": tasks, "per_task": {"Causal InfoGAN": {"feasible": feasible}}}))
    step_test = tmp_path / "step_test.json"
    step_test.write_text(json.dumps({"one_poke": 0.18, "replay_residual": 0.04, "gate": "either"}))
    args = ri.Args(results=tmp_path, judge="tracked", step_test=step_test, recipe="w32-code24-floor")
    runs, flags, _ = ri.load(args)
    assert flags["Causal InfoGAN"][0].tolist() == [True, True] and flags["Causal InfoGAN, preset"][0].tolist() == [
        False, True]
    d = ri.bootstrap(runs, flags, 200, 0)["differences"]
    assert d["Causal InfoGAN − Causal InfoGAN, preset"]["mean"] == pytest.approx(0.5)
    with pytest.raises(CiganError, match="--recipe w32-code24-floor is read by the tracked check only"):
        ri.load(ri.Args(results=tmp_path, recipe="w32-code24-floor"))


def test_a_same_g_pair_differs_over_the_seeds_both_rows_have(monkeypatch):
    """A planner run on one seed's G against the line on three seeds: the difference pairs seed 2 with seed 2, not
    with the mean of all three; without seeds the means are differenced as for any pair."""
    monkeypatch.setattr(ri, "PAIRS", (("planner", "line"),))
    monkeypatch.setattr(ri, "SAME_G", {("planner", "line")})
    runs = np.arange(4)
    line = [np.array([False] * 4), np.array([False] * 4), np.array([True, True, False, False])]  # seeds 0, 1, 2
    flags = {"planner": [np.array([True, True, True, False])], "line": line}
    d = ri.bootstrap(runs, flags, 500, 0, {"planner": [2], "line": [0, 1, 2]})["differences"]
    assert list(d) == ["planner − line (seed 2, the same G)"]
    assert d["planner − line (seed 2, the same G)"]["mean"] == pytest.approx(0.75 - 0.5)
    assert d["planner − line (seed 2, the same G)"]["passes"] == {"both": 2, "only_first": 1, "only_second": 0}
    plain = ri.bootstrap(runs, flags, 500, 0)["differences"]["planner − line"]
    assert plain["mean"] == pytest.approx(0.75 - 0.5 / 3) and "passes" not in plain
    none = ri.bootstrap(runs, flags, 500, 0, {"planner": [2], "line": [0, 1]})["differences"]
    assert none == {}  # no seed in common: no difference


def test_any_seed_passes_a_task_that_one_seed_of_one_label_passes():
    flags = {"a": [np.array([True, False, False, False]), np.array([False, True, False, False])],
             "b": [np.array([False, False, True, False])]}
    rows = ri.any_seed(flags, {"a": ("a",), "a or b": ("a", "b"), "a or c": ("a", "c")})
    assert set(rows) == {"a", "a or b"}  # a group with a label not read is left out, not half-counted
    assert rows["a"][0].tolist() == [True, True, False, False]
    assert rows["a or b"][0].tolist() == [True, True, True, False]


def test_the_figure_draws_the_named_rows_that_exist(tmp_path):
    """--figure: a PNG of the named rows present in the results (a name without a row is left out, not an error)."""
    runs = np.repeat(np.arange(4), 2)
    r = ri.bootstrap(runs, {"a": [np.ones(8, bool), np.zeros(8, bool)], "b": [np.arange(8) < 2]}, 200, 0)
    out = tmp_path / "fig.png"
    ri.figure(r, {"a": "model A", "missing": "not run", "b": "control B"}, out, "title")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]  # written atomically: no temporary left


def test_the_imagined_graph_is_read_on_the_tasks_it_found_a_path_for(tmp_path, monkeypatch):
    """graph_paths: per HTM seed, the tasks with a graph path, and how many of them the graph's plan and the line
    (same seed) pass; the rest of the graph row is the line standing in."""
    monkeypatch.setattr(ri, "W32_SOURCES", {(ri.LONG, 0): ("line", "Causal InfoGAN"),
                                            (ri.HTM, 0): ("htm", "Causal InfoGAN, imagined graph")})
    tasks = [[0, 5], [31, 40], [62, 70], [93, 100]]
    (tmp_path / "line").mkdir()
    (tmp_path / "line" / "results.json").write_text(json.dumps(
        {"tasks": tasks, "per_task": {"Causal InfoGAN": {"feasible": [True, True, False, True]}}}))
    (tmp_path / "htm").mkdir()
    (tmp_path / "htm" / "results.json").write_text(json.dumps(
        {"tasks": tasks, "per_task": {"Causal InfoGAN, imagined graph": {"feasible": [False, False, True, True]}},
         "hallucinated": {"Causal InfoGAN, imagined graph": {"found": [True, True, True, False], "edges": 9}}}))
    step_test = tmp_path / "step_test.json"
    step_test.write_text(json.dumps({"one_poke": 0.18, "replay_residual": 0.04, "gate": "either"}))
    args = ri.Args(results=tmp_path, judge="tracked", step_test=step_test, recipe="w32-code24-floor")
    _, flags, _ = ri.load(args)
    (p,) = ri.graph_paths(args, flags)
    assert p == {"seed": 0, "found": 3, "graph_passes": 1, "line_passes": 2, "edges": 9, "elsewhere": [1, 1]}
    (tmp_path / "htm" / "results.json").write_text(json.dumps(
        {"tasks": tasks, "per_task": {"Causal InfoGAN, imagined graph": {"feasible": [False] * 4}}}))
    _, flags, _ = ri.load(args)
    with pytest.raises(CiganError, match="no imagined-graph record"):
        ri.graph_paths(args, flags)
