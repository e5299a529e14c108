"""The command line through cigan.cli.main: JSON output, exit codes, and one-line errors for user mistakes."""

from __future__ import annotations

import json

import pytest

from cigan.cli import main

PLAN = ["plan", "--domain", "tunnels", "--method", "reachable-straight"]


def run_plan_json(capsys, argv):
    rc = main(argv + ["--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    return json.loads(out)


def assert_user_error(capsys, argv, *words):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2
    assert "Traceback" not in err and "Traceback" not in out
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, err
    for w in words:
        assert w in errors[0], (w, errors[0])
    return errors[0]


# ============================================================================ plan
def test_plan_kmeans_prints_json_with_plan_feasible_reason(capsys):
    out = run_plan_json(capsys, ["plan", "--domain", "tunnels", "--method", "kmeans", "--n-clusters", "16",
                                 "--start", "0.5,0.5", "--goal", "0.5,-0.5"])
    assert {"plan", "feasible", "reason"} <= out.keys()
    assert isinstance(out["feasible"], bool) and isinstance(out["reason"], str) and out["reason"]
    if out["plan"] is not None:
        assert out["plan"][0] == [0.5, 0.5] and out["plan"][-1] == [0.5, -0.5]
        assert not out["feasible"]  # the two rooms never connect: any plan crosses the meridian
    else:
        assert out["feasible"]


def test_plan_reachable_straight_across_rooms_is_no_plan_and_correct(capsys):
    out = run_plan_json(capsys, PLAN + ["--start", "0.5,0.5", "--goal", "0.5,-0.5"])
    assert out["plan"] is None
    assert out["feasible"] is True
    assert "unreachable" in out["reason"]


def test_plan_reachable_straight_within_a_room_is_a_straight_segment(capsys):
    out = run_plan_json(capsys, PLAN + ["--start", "0.5,0.5", "--goal", "0.6,0.4"])
    assert out["plan"] == [[0.5, 0.5], [0.6, 0.4]]
    assert out["feasible"] is True and out["reason"] == "feasible"


def test_plan_accepts_negative_coordinates(capsys):
    out = run_plan_json(capsys, PLAN + ["--start", "-0.5,0.5", "--goal", "-0.6,0.4"])
    assert out["plan"] == [[-0.5, 0.5], [-0.6, 0.4]] and out["feasible"] is True


def test_plan_door_key_takes_three_values(capsys):
    out = run_plan_json(capsys, ["plan", "--domain", "door-key", "--method", "straight", "--start", "-0.55,0.5,1",
                                 "--goal", "-0.55,-0.5,1"])
    assert out["plan"] == [[-0.55, 0.5, 1.0], [-0.55, -0.5, 1.0]] and out["feasible"] is True


def test_plan_human_readable_output(capsys):
    assert main(PLAN + ["--start", "0.5,0.5", "--goal", "0.5,-0.5"]) == 0
    out = capsys.readouterr().out
    assert "no plan" in out and "oracle:" in out


@pytest.mark.parametrize("argv, words", [
    (["plan", "--domain", "tunnel", "--method", "straight", "--start", "0.5,0.5", "--goal", "0.6,0.6"],
     ["unknown domain", "'tunnel'"]),
    (["plan", "--domain", "tunnels", "--method", "k-means", "--start", "0.5,0.5", "--goal", "0.6,0.6"],
     ["unknown method", "'k-means'"]),
    (PLAN + ["--start", "0.0,0.5", "--goal", "0.6,0.6"], ["start", "inside wall 'top divider'"]),
    (PLAN + ["--start", "0.5,0.5", "--goal", "0.5,-0.1"], ["goal", "inside wall 'meridian'"]),
    (PLAN + ["--start", "1.5,0.5", "--goal", "0.6,0.6"], ["start", "outside the map"]),
    (PLAN + ["--start", "0.5,0.5", "--goal", "0.6,-1.2"], ["goal", "outside the map"]),
    (PLAN + ["--start", "0.5,0.5,0", "--goal", "0.6,0.6"], ["start has 3 values", "expected 2"]),
    (PLAN + ["--start", "0.5", "--goal", "0.6,0.6"], ["start has 1 values"]),
    (PLAN + ["--start", "0.5,abc", "--goal", "0.6,0.6"], ["--start", "'0.5,abc'", "not a comma-separated"]),
    (PLAN + ["--start", "0.5,0.5", "--goal", ""], ["--goal", "not a comma-separated"]),
    (PLAN + ["--start", "nan,0.5", "--goal", "0.6,0.6"], ["not finite"]),
    (["plan", "--domain", "door-key", "--method", "straight", "--start", "0.7,0.7,0", "--goal", "0.5,0.5,0"],
     ["key region"]),
    (["plan", "--domain", "door-key", "--method", "straight", "--start", "0.5,0.5,2", "--goal", "0.5,0.4,0"],
     ["key flag is 2"]),
    (["plan", "--domain", "tunnels", "--method", "kmeans", "--n-clusters", "0", "--start", "0.5,0.5", "--goal",
      "0.6,0.6"], ["--n-clusters must be at least 1"]),
])
def test_plan_user_errors_exit_2_with_one_line(capsys, argv, words):
    assert_user_error(capsys, argv, *words)


@pytest.mark.parametrize("text, words", [
    ("....\n...\n....\n", ["line 2", "rectangular"]),
    ("....\n..x.\n....\n", ["line 2, column 3", "'x'"]),
    ("####\n####\n", ["no free cell"]),
    ("", ["empty"]),
])
def test_plan_bad_maze_files_exit_2_with_one_line(capsys, tmp_path, text, words):
    path = tmp_path / "maze.txt"
    path.write_text(text)
    line = assert_user_error(capsys, ["plan", "--domain", f"maze:{path}", "--method", "straight", "--start",
                                      "0.5,0.5", "--goal", "0.6,0.6"], *words)
    assert str(path) in line


def test_plan_missing_maze_file_exits_2(capsys, tmp_path):
    assert_user_error(capsys, ["plan", "--domain", f"maze:{tmp_path / 'nope.txt'}", "--method", "straight",
                               "--start", "0.5,0.5", "--goal", "0.6,0.6"], "does not exist")


def test_plan_on_a_user_maze_file(capsys, tmp_path):
    path = tmp_path / "maze.txt"
    path.write_text("....\n.##.\n....\n....\n")
    out = run_plan_json(capsys, ["plan", "--domain", f"maze:{path}", "--method", "straight", "--start",
                                 "-0.75,0.25", "--goal", "0.75,0.25"])
    assert out["feasible"] is False and "crosses wall" in out["reason"]


# ============================================================================ evaluate
def test_evaluate_reference_writes_json_with_saved_plans(capsys, tmp_path):
    path = tmp_path / "results.json"
    rc = main(["evaluate", "--domain", "tunnels", "--method", "reachable-straight", "--seeds", "1", "--out",
               str(path), "--save-plans"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "reachable-straight on tunnels" in out and str(path) in out
    result = json.loads(path.read_text())
    assert {"domain", "method", "split", "feasibility_mean", "feasibility_std", "seeds"} <= result.keys()
    assert (result["domain"], result["method"], result["split"]) == ("tunnels", "reachable-straight", "test")
    assert len(result["seeds"]) == 1
    entry = result["seeds"][0]
    assert {"seed", "feasibility", "plans"} <= entry.keys() and entry["seed"] == 0
    assert result["feasibility_mean"] == pytest.approx(entry["feasibility"]) and result["feasibility_std"] == 0
    plans = entry["plans"]
    assert plans
    for p in plans:
        assert {"start", "goal", "plan", "feasible", "reason"} <= p.keys()
        assert isinstance(p["feasible"], bool) and isinstance(p["reason"], str)
        assert len(p["start"]) == 2 and len(p["goal"]) == 2
        if p["plan"] is None:
            assert p["feasible"] and "no plan: correct" in p["reason"]  # it only says "no plan" when right
        else:
            assert p["plan"] == [p["start"], p["goal"]]
    assert entry["feasibility"] == pytest.approx(sum(p["feasible"] for p in plans) / len(plans))
    assert any(p["plan"] is None for p in plans) and any(p["plan"] is not None for p in plans)


def test_evaluate_without_save_plans_omits_them(capsys, tmp_path):
    path = tmp_path / "r.json"
    assert main(["evaluate", "--domain", "tunnels", "--method", "no-plan", "--seeds", "2", "--out", str(path)]) == 0
    capsys.readouterr()
    result = json.loads(path.read_text())
    assert "plans" not in result["seeds"][0]
    assert len(result["seeds"]) == 1  # a deterministic reference runs once for every seed


def test_evaluate_out_in_a_missing_folder_exits_2_and_writes_nothing(capsys, tmp_path):
    target = tmp_path / "missing" / "results.json"
    assert_user_error(capsys, ["evaluate", "--domain", "tunnels", "--method", "reachable-straight", "--seeds", "1",
                               "--out", str(target)], "does not exist")
    assert not target.parent.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv, words", [
    (["evaluate", "--domain", "nowhere", "--method", "no-plan"], ["unknown domain"]),
    (["evaluate", "--domain", "tunnels", "--method", "nothing"], ["unknown method"]),
    (["evaluate", "--domain", "tunnels", "--method", "no-plan", "--seeds", "0"], ["--seeds must be at least 1"]),
])
def test_evaluate_user_errors_exit_2(capsys, argv, words):
    assert_user_error(capsys, argv, *words)


# ============================================================================ train → plan with the checkpoint
def test_train_writes_a_checkpoint_that_plan_loads(capsys, tmp_path):
    out = tmp_path / "ckpt"
    assert main(["train", "--domain", "tunnels", "--out", str(out), "--iterations", "40", "--log-every", "20"]) == 0
    assert (out / "model.safetensors").exists() and (out / "config.json").exists()
    capsys.readouterr()
    result = run_plan_json(capsys, ["plan", "--domain", "tunnels", "--method", "cigan", "--checkpoint", str(out),
                                    "--start", "0.5,0.5", "--goal", "0.5,-0.5"])
    assert set(result) >= {"plan", "feasible", "reason"}


@pytest.mark.parametrize("domain,folder", [("tunnels", "tunnels-cigan"), ("maze:serpentine", "maze-serpentine-cigan")])
def test_plan_without_a_checkpoint_uses_the_shipped_one(capsys, domain, folder):
    """No --checkpoint: the shipped assets/models/DOMAIN-cigan (a maze's named maze-NAME-cigan), not a training."""
    result = run_plan_json(capsys, ["plan", "--domain", domain, "--method", "cigan", "--protocol", "imagined",
                                    "--start", "-0.9,0.9", "--goal", "-0.9,0.8"])
    assert result["params"]["checkpoint"].endswith(f"assets/models/{folder}") and result["protocol"] == "imagined"


def test_train_into_a_missing_folder_is_a_user_error(capsys, tmp_path):
    assert_user_error(capsys, ["train", "--domain", "tunnels", "--out", str(tmp_path / "no" / "such"),
                               "--iterations", "10"], "does not exist")


def test_plan_with_a_checkpoint_of_another_domain_is_a_user_error(capsys, tmp_path):
    out = tmp_path / "ckpt"
    assert main(["train", "--domain", "tunnels", "--out", str(out), "--iterations", "10"]) == 0
    capsys.readouterr()
    assert_user_error(capsys, ["plan", "--domain", "door-key", "--method", "cigan", "--checkpoint", str(out),
                               "--start", "0.5,0.5,0", "--goal", "0.5,0.6,0"], "tunnels")


# ============================================================================ protocols
def test_evaluate_records_the_protocol(capsys, tmp_path):
    path = tmp_path / "r.json"
    assert main(["evaluate", "--domain", "tunnels", "--method", "no-plan", "--seeds", "1", "--protocol", "imagined",
                 "--out", str(path)]) == 0
    assert "imagined protocol" in capsys.readouterr().out
    assert json.loads(path.read_text())["protocol"] == "imagined"


@pytest.mark.parametrize("argv,words", [
    (["evaluate", "--domain", "tunnels", "--method", "replay-graph", "--protocol", "imagined"],
     ["replay-graph", "imagined", "--protocol data"]),
    (["evaluate", "--domain", "tunnels", "--method", "kmeans", "--protocol", "dreamt"], ["protocol", "dreamt"]),
    (PLAN + ["--start", "0.5,0.5", "--goal", "0.6,0.6", "--protocol", "dreamt"], ["protocol", "dreamt"]),
])
def test_an_unknown_or_impossible_protocol_exits_2(capsys, argv, words):
    assert_user_error(capsys, argv, *words)


def test_plan_with_the_replay_graph(capsys):
    out = run_plan_json(capsys, ["plan", "--domain", "tunnels", "--method", "replay-graph", "--start", "0.5,0.5",
                                 "--goal", "-0.5,0.5"])
    assert out["protocol"] == "data" and out["feasible"] is True and out["plan"][0] == [0.5, 0.5]
    out = run_plan_json(capsys, ["plan", "--domain", "tunnels", "--method", "replay-graph", "--start", "0.5,0.5",
                                 "--goal", "0.5,-0.5"])
    assert out["plan"] is None and out["feasible"] is True  # the other room: "no plan" is right


def test_what_each_protocol_means_per_method():
    from cigan.evaluation import method_options

    assert method_options("kmeans", "imagined") == {"decoder": "centroids"}
    assert method_options("spectral", "data") == {"decoder": "routes"}
    assert method_options("cigan", "imagined") == {"protocol": "imagined"}
    assert method_options("infogan", "data") == {"protocol": "data"}
    assert method_options("reachable-straight", "imagined") == {} == method_options("no-plan", "data")
