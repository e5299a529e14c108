"""The rope data: simulator invariants, rendering + background subtraction, the on-disk format, the user-folder
loader and its errors, and `cigan data rope`."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cigan.cli import main
from cigan.errors import CiganError
from cigan.rope import dataset, render
from cigan.rope.simulator import RopeParams, curve_distance, joint_angles, link_lengths, simulate, state_distance


@pytest.fixture(scope="module")
def data() -> dataset.RopeData:
    return dataset.generate(12, pokes_per_run=30, seed=3)


# ============================================================================ simulator
def test_links_stay_exact_and_bends_within_the_limit_over_long_runs():
    p = RopeParams()
    nodes, actions = simulate(16, 80, np.random.default_rng(0), p)
    stretch = np.abs(link_lengths(nodes) / p.link - 1)
    assert stretch.max() < 1e-9  # exact up to float rounding (the plain projection stretched links up to 32%)
    bend = np.abs(joint_angles(nodes))
    assert bend.max() <= p.bend_limit + 1e-6
    # ... and the rope does not crumple over a long run: few joints sit at the limit, it stays mostly open
    assert bend.mean() < np.radians(15) and (bend[:, -1] > p.bend_limit - 1e-3).mean() < 0.15
    end_to_end = np.linalg.norm(nodes[:, -1, -1] - nodes[:, -1, 0], axis=-1) / p.length
    assert np.median(end_to_end) > 0.6
    m = p.margin - 1e-9
    assert (nodes >= m).all() and (nodes <= 1 - m).all()


def test_misses_do_not_move_the_rope_and_hits_do():
    p = RopeParams()
    nodes, actions = simulate(20, 30, np.random.default_rng(1), p)
    hit = actions[:, 1:, 3]
    moved = state_distance(nodes[:, 1:], nodes[:, :-1])
    assert 0.1 < (hit == 0).mean() < 0.3  # 20% misses
    assert (moved[hit == 0] == 0).all()
    assert (moved[hit == 1] > 0.5 * p.poke_min).all()
    assert np.isnan(actions[:, 0]).all()


def test_the_same_seed_gives_the_same_data():
    a, b = dataset.generate(2, pokes_per_run=5, seed=7), dataset.generate(2, pokes_per_run=5, seed=7)
    assert np.array_equal(a.raw, b.raw) and np.array_equal(a.frames, b.frames) and np.array_equal(a.nodes, b.nodes)


def test_curve_distance_is_a_reversal_invariant_lower_bound_of_node_distance(data):
    a, b = data.nodes[:50].astype(np.float64), data.nodes[50:100].astype(np.float64)
    c = curve_distance(a, b)
    assert np.all(c <= state_distance(a, b) + 1e-9)
    assert np.allclose(curve_distance(a, a[:, ::-1]), 0)
    assert np.allclose(c, curve_distance(b, a))


# ============================================================================ frames
def test_processed_frames_are_in_range_and_match_the_clean_render(data):
    f = data.frames
    assert f.shape == (len(data), 64, 64) and f.dtype == np.float32
    assert f.min() >= -1 and f.max() <= 1
    assert data.raw.shape == (len(data), 64, 64, 3) and data.raw.dtype == np.uint8
    clean = render.render_clean(data.nodes)
    ious = np.array([render.iou(f[i] > 0, clean[i] > 0) for i in range(len(data))])
    assert ious.min() > 0.6 and np.median(ious) > 0.75, (ious.min(), np.median(ious))
    assert (f < -0.99).mean() > 0.85  # the table is clean black, not noise


def test_moved_only_pairs_are_the_hits(data):
    p = data.pairs(1, moved_only=True)
    hit = data.actions[data.pairs(1)[:, 1], 3] == 1
    assert len(data.pairs(1)) == 12 * 30
    got = data.actions[p[:, 1], 3] == 1
    assert got.mean() > 0.97 and len(p) >= 0.95 * hit.sum()
    assert (data.step[p[:, 1]] == data.step[p[:, 0]] + 1).all() and (data.run[p[:, 0]] == data.run[p[:, 1]]).all()
    p3 = data.pairs(3)
    assert (data.step[p3[:, 1]] - data.step[p3[:, 0]] == 3).all() and len(p3) == 12 * 28
    with pytest.raises(CiganError, match="k must be"):
        data.pairs(0)


# ============================================================================ save / load
def test_save_load_round_trip_is_exact(data, tmp_path):
    out = dataset.save(data.subset([0, 1, 2]), tmp_path / "rope")
    back = dataset.load(out)
    sub = data.subset([0, 1, 2])
    for name in ("frames", "run", "step", "raw", "nodes", "actions"):
        a, b = getattr(sub, name), getattr(back, name)
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), name
    assert back.meta["seed"] == 3 and back.meta["n_frames"] == len(sub)
    assert sorted(p.name for p in out.iterdir()) == ["processed.npz", "rope.json", "run000", "run001", "run002"]
    with pytest.raises(CiganError, match="refusing to overwrite"):
        dataset.save(sub, out)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left behind


@pytest.mark.parametrize("error", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_a_failed_save_leaves_nothing_behind(data, tmp_path, monkeypatch, error):
    calls = []

    def failing_png(img, where):
        calls.append(where)
        if len(calls) > 40:  # fail in the second run folder
            raise error
        return cv2.imencode(".png", img)[1].tobytes()

    monkeypatch.setattr(dataset, "_png", failing_png)
    with pytest.raises(CiganError if isinstance(error, OSError) else KeyboardInterrupt,
                       match="No space left on device" if isinstance(error, OSError) else None):
        dataset.save(data.subset([0, 1, 2]), tmp_path / "rope")
    assert list(tmp_path.iterdir()) == []  # neither the folder nor its temporary twin


def _user_folder(data, root: Path, runs=(0, 1, 2), size: int = 64) -> Path:
    for r in runs:
        d = root / f"run{r:02d}"
        d.mkdir(parents=True)
        for k, i in enumerate(np.flatnonzero(data.run == r)):
            img = data.raw[i] if size == 64 else cv2.resize(data.raw[i], (size, size), interpolation=cv2.INTER_CUBIC)
            cv2.imwrite(str(d / f"img_{k:04d}.png"), img)
    return root


def test_user_folder_loads_with_background_estimated(data, tmp_path):
    root = _user_folder(data, tmp_path / "mine", runs=range(6))
    got = dataset.load(root)
    sub = data.subset(range(6))
    assert len(got) == len(sub) and got.nodes is None and got.actions is None
    assert np.array_equal(got.raw, sub.raw) and np.array_equal(got.run, sub.run) and np.array_equal(got.step, sub.step)
    assert got.frames.min() >= -1 and got.frames.max() <= 1
    clean = render.render_clean(sub.nodes)
    ious = [render.iou(got.frames[i] > 0, clean[i] > 0) for i in range(len(got))]
    # Each generated run has its own table, so the loader estimates each run's background as the median of its 31
    # frames, which keeps some of the rope where it moved little: IoU ~0.47 against ~0.80 with the true background.
    assert np.median(ious) > 0.4, np.median(ious)
    assert len(got.pairs(1, moved_only=True)) > 0.5 * len(got.pairs(1))


def test_user_folder_reads_actions_per_frame_or_per_transition(data, tmp_path):
    root = _user_folder(data, tmp_path / "act", runs=(0, 1))
    a0, a1 = data.actions[data.run == 0], data.actions[data.run == 1]
    np.save(root / "run00" / "actions.npy", a0)  # one row per frame (NaN first)
    np.save(root / "run01" / "actions.npy", a1[1:])  # one row per transition
    got = dataset.load(root)
    assert np.array_equal(got.actions, np.concatenate([a0, a1]), equal_nan=True)
    np.save(root / "run01" / "actions.npy", a1[3:])
    with pytest.raises(CiganError, match=r"run01.*actions\.npy.*shape \(28, 4\), expected \(31, 4\) or \(30, 4\)"):
        dataset.load(root)


def test_user_folder_of_larger_images_is_resized_to_64(data, tmp_path):
    got = dataset.load(_user_folder(data, tmp_path / "big", runs=(0, 1), size=128))
    assert got.frames.shape == (2 * 31, 64, 64) and got.raw.shape == (2 * 31, 64, 64, 3)


def test_user_folder_mixed_sizes_is_a_clear_error(data, tmp_path):
    root = _user_folder(data, tmp_path / "mixed", runs=(0,))
    cv2.imwrite(str(root / "run00" / "img_0005.png"), np.zeros((48, 80, 3), np.uint8))
    with pytest.raises(CiganError, match=r"img_0005\.png.*80x48.*64x64"):
        dataset.load(root)


def test_user_folder_unreadable_file_is_a_clear_error(data, tmp_path):
    root = _user_folder(data, tmp_path / "bad", runs=(0,))
    (root / "run00" / "img_0003.png").write_bytes(b"not a png")
    with pytest.raises(CiganError, match=r"cannot read image .*img_0003\.png"):
        dataset.load(root)


def test_user_folder_run_of_one_frame_is_a_clear_error(data, tmp_path):
    root = _user_folder(data, tmp_path / "short", runs=(0,))
    (root / "run07").mkdir()
    cv2.imwrite(str(root / "run07" / "img_0000.png"), data.raw[0])
    with pytest.raises(CiganError, match=r"run07.*1 frame"):
        dataset.load(root)


def test_user_folder_gap_in_frame_numbers_is_a_clear_error(data, tmp_path):
    root = _user_folder(data, tmp_path / "gap", runs=(0,))
    (root / "run00" / "img_0004.png").unlink()
    with pytest.raises(CiganError, match=r"run00.*img_0005\.png follows img_0003\.png: frames 4\.\.4 are missing"):
        dataset.load(root)


@pytest.mark.parametrize("make, words", [
    (lambda p: p.mkdir(), "has no runs"),
    (lambda p: (p / "run00").mkdir(parents=True), "has no images"),
    (lambda p: None, "does not exist"),
])
def test_empty_or_missing_folders_are_clear_errors(tmp_path, make, words):
    make(tmp_path / "x")
    with pytest.raises(CiganError, match=words):
        dataset.load(tmp_path / "x")


# ============================================================================ cigan data rope
def test_cli_data_rope_writes_a_loadable_folder(tmp_path, capsys):
    out = tmp_path / "rope"
    assert main(["data", "rope", "--runs", "2", "--pokes-per-run", "4", "--seed", "5", "--out", str(out),
                 "--no-progress"]) == 0
    assert "wrote 10 frames" in capsys.readouterr().out
    back = dataset.load(out)
    ref = dataset.generate(2, pokes_per_run=4, seed=5)
    assert np.array_equal(back.frames, ref.frames) and np.array_equal(back.nodes, ref.nodes)


@pytest.mark.parametrize("argv, words", [
    (["--runs", "0"], ["--runs must be at least 1"]),
    (["--runs", "1", "--pokes-per-run", "0"], ["--pokes-per-run must be at least 1"]),
])
def test_cli_data_rope_bad_input_is_one_line(tmp_path, capsys, argv, words):
    rc = main(["data", "rope", "--out", str(tmp_path / "o"), "--no-progress"] + argv)
    _, err = capsys.readouterr()
    assert rc == 2 and "Traceback" not in err
    assert any(line.startswith("error: ") and all(w in line for w in words) for line in err.splitlines()), err
    assert not (tmp_path / "o").exists()


def test_cli_data_rope_refuses_a_non_empty_folder_and_missing_parent(tmp_path, capsys):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    assert main(["data", "rope", "--runs", "1", "--out", str(tmp_path / "full"), "--no-progress"]) == 2
    assert main(["data", "rope", "--runs", "1", "--out", str(tmp_path / "no" / "such"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "refusing to overwrite" in err and "does not exist" in err and "Traceback" not in err
    assert (tmp_path / "full" / "keep.txt").read_text() == "mine"
