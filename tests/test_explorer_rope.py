"""The explorer on a rope image model (explorer.rope_state, explorer.rope_view): where the data comes from, the
PCA latent view, picking frames by a click ray, a plan between two data frames with its exact-check verdict, and
the real server driven by a programmatic websocket client (explorer.testing.FakeClient), which must show the
generated strip in the panel and billboards along the latent path. A tiny model trained in seconds on a tiny
generated data set; one torch thread."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from cigan.errors import CiganError
from cigan.rope import dataset
from cigan.rope.model import RopeAbstraction
from explorer.rope_state import (BILLBOARD_WXYZ, RopeTab, find_data, hit_thumbnail, own_encoding, strip, to_uint8,
                                 upright)

N_FRAMES = 6
SHIPPED_STEP_TEST = Path(__file__).parent.parent / "assets" / "models" / "rope-cigan" / "step_test.json"


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A training run's folder as benchmarks/rope_train.py writes it: checkpoint/ and data/ side by side."""
    root = tmp_path_factory.mktemp("rope_run")
    data = dataset.generate(5, pokes_per_run=8, seed=3)
    torch.manual_seed(0)
    ab = RopeAbstraction("causal", width=4, batch=8, iterations=4, log_every=2, restarts=2, steps=3, hybrid_steps=2,
                         hybrid_restarts=2, encoder_iterations=3, n_samples=2, n_frames=N_FRAMES, progress=False)
    ab.fit(data).save(root / "checkpoint")
    dataset.save(data, root / "data")
    return root


@pytest.fixture(scope="module")
def world(run_dir):
    from explorer.rope_view import load_world

    # a short rope fit (the check's default is 80 Adam steps): this tests the wiring, not the check's accuracy
    w = load_world(run_dir / "checkpoint", max_points=30, n_thumbs=5, calib_pairs=6, fit={"iters": 15})
    yield w
    w.close()


def test_images_are_rgb_uint8():
    f = np.linspace(-1, 1, 3 * 64 * 64, dtype=np.float32).reshape(3, 64, 64)
    t = to_uint8(f, 2)
    assert t.shape == (3, 128, 128, 3) and t.dtype == np.uint8 and t.min() == 0 and t.max() == 255
    s = strip(f, per_row=2, scale=2, gap=2)
    assert s.shape == (2 * 130 + 2, 2 * 130 + 2, 3) and s.dtype == np.uint8
    assert np.array_equal(upright(t[0])[0], t[0][-1])
    assert np.isclose(np.linalg.norm(BILLBOARD_WXYZ), 1.0)


def test_a_ray_through_a_thumbnail_hits_it():
    centres = np.array([[0.0, 0.0, 0.0], [0.0, -0.5, 0.0], [1.0, 0.0, 0.0]])
    o = np.array([0.02, -3.0, 0.01])
    assert hit_thumbnail(o, [0.0, 1.0, 0.0], centres, 0.05) == 1  # the nearer of the two in line
    assert hit_thumbnail(o, [0.0, -1.0, 0.0], centres, 0.05) is None  # behind the camera
    assert hit_thumbnail(np.array([0.5, -3, 0]), [0.0, 1.0, 0.0], centres, 0.05) is None


def test_data_comes_from_the_flag_the_saved_run_or_the_recorded_seed(run_dir, tmp_path):
    ck = run_dir / "checkpoint"
    d, note = find_data(ck)
    assert "saved data" in note and len(d) == 5 * 9 and d.nodes is not None
    d, note = find_data(ck, run_dir / "data")
    assert "--rope-data" in note
    with pytest.raises(CiganError, match="not a folder"):
        find_data(ck, tmp_path / "nowhere")
    lone = tmp_path / "lone"
    shutil.copytree(ck, lone / "checkpoint")
    (lone / "summary.json").write_text(json.dumps({"args": {"data": None, "n_runs": 300, "pokes_per_run": 4,
                                                            "data_seed": 7}}))
    d, note = find_data(lone / "checkpoint", default_runs=2)
    assert "recorded data seed 7" in note and len(d) == 2 * 5


def test_a_pick_pair_plans_and_is_judged(world):
    w = world
    assert w.points.shape == (len(w.index), 3) and np.abs(w.points).max() <= 0.9 + 1e-5
    assert len(w.index) <= 30 and len(w.thumb_rows) == 5
    assert w.colours("run").shape == w.colours("step").shape == (len(w.index), 3)
    tab = RopeTab()
    a, b = int(w.index[0]), int(w.index[-1])
    # a click ray from the camera straight through a sampled point picks a frame there
    cam = np.array([0.3, -2.0, 0.75])
    i = w.pick_ray(cam, w.points[0] - cam)
    assert i is not None and np.linalg.norm(w.points[np.searchsorted(w.index, i)] - w.points[0]) < 0.2
    assert w.pick_ray(cam, -(w.points[0] - cam)) is None  # away from the cloud
    assert tab.pick(w, a) == "start" and tab.pick(w, None) == "ignored" and tab.pick(w, b) == "goal"
    plan = tab.plan_now(w, timeout=300)
    assert plan is tab.plan and (plan.i_start, plan.i_goal) == (a, b)
    assert plan.frames.shape == (N_FRAMES, 64, 64) and plan.codes.shape == (N_FRAMES, 7)
    assert plan.points.shape == (N_FRAMES, 3) and np.isfinite(plan.frames).all()
    assert plan.feasible in (True, False)  # the exact check ran (generated data: ground-truth states)
    assert plan.verdict.startswith("feasible" if plan.feasible else "infeasible")
    assert {"encode", "decode", "check"} <= set(plan.timing) and "ms" in plan.timing_text()
    assert tab.pick(w, a) == "start" and tab.plan is None  # a third pick starts over
    # planning from the cloud's own codes: the path starts and ends exactly at the picked points
    p2 = w.plan(a, b, "cloud codes")
    np.testing.assert_allclose(p2.points[[0, -1]], w.points[[0, -1]], atol=1e-5)
    with pytest.raises(CiganError, match="encode_with"):
        w.plan(a, b, "pixels")
    # a model whose noise is "encoded" (the default): the plan starts and ends at G's redraws of the two frames'
    # encodings (each encoded alone, as the world does); "sampled": the best of K, not those redraws
    assert w.model.noise == "encoded"
    p3 = w.plan(a, b)
    rows = [own_encoding(w.model, w.data.frames[i]) for i in (a, b)]
    enc = {k: torch.from_numpy(np.stack([r[j] for r in rows])) for j, k in enumerate(("s", "z"))}
    with torch.no_grad():
        rec = w.model.model_.generator.first(enc["z"], enc["s"], enc["s"])[:, 0].numpy()
    np.testing.assert_allclose(p3.frames[[0, -1]], rec, atol=1e-5)
    w.model.noise = "sampled"
    try:
        p4 = w.plan(a, b)
    finally:
        w.model.noise = "encoded"
    np.testing.assert_allclose(p4.codes, p3.codes)
    assert not np.allclose(p4.frames[0], rec[0], atol=1e-5)


@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")
def test_a_step_test_beside_the_checkpoint_makes_the_verdict_the_tracked_check(run_dir, tmp_path, monkeypatch):
    """With step_test.json beside the checkpoint (as ship_rope puts it), a plan is judged by the tracked check the
    benchmark reports (cigan.rope.tracked_check), and the header says so; without one, by the chamfer check; an
    unreadable file is refused by name."""
    from cigan.rope import tracked_check
    from explorer.rope_state import find_step_test
    from explorer.rope_view import load_world

    ck = tmp_path / "run" / "checkpoint"
    shutil.copytree(run_dir / "checkpoint", ck)
    shutil.copytree(run_dir / "data", tmp_path / "run" / "data")
    assert find_step_test(ck) == (None, None)
    shutil.copy(SHIPPED_STEP_TEST, ck.parent / "step_test.json")
    calls = []
    real = tracked_check.check_plans_tracked

    def spy(*a, **kw):
        calls.append(a[0].shape)
        return real(*a, **kw)

    monkeypatch.setattr(tracked_check, "check_plans_tracked", spy)
    w = load_world(ck, max_points=30, n_thumbs=5, calib_pairs=6, fit={"iters": 15})
    try:
        assert w.step_test.to_dict() == tracked_check.StepTest.load(SHIPPED_STEP_TEST).to_dict()
        assert w.check_note.startswith("tracked exact check") and "replayed" in w.check_note
        a, b = int(w.index[0]), int(w.index[-1])
        plan = w.judge(w.plan(a, b), timeout=300)
        assert calls == [(1, N_FRAMES, 64, 64)] and plan.feasible in (True, False) and "check" in plan.timing
        assert plan.verdict.startswith("feasible" if plan.feasible else "infeasible")
    finally:
        w.close()
    (ck.parent / "step_test.json").write_text('{"one_poke": 0.2}')
    with pytest.raises(CiganError, match="step_test.json: missing field"):
        find_step_test(ck)


@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")
def test_a_click_is_answered_while_the_last_plan_is_being_judged(world, monkeypatch):
    """The verdict is computed off the tab's worker (the tracked check takes seconds): a new start click is answered
    while the last plan is still being judged, and the superseded plan's verdict is never shown."""
    import threading

    from explorer.rope_view import CAMERA, RopeExplorer
    from explorer.testing import FakeClient, camera_message, click_message

    release, started = threading.Event(), threading.Event()
    real = world.judge

    def slow_judge(plan, timeout=None):
        started.set()
        release.wait(60)
        return real(plan, timeout)

    monkeypatch.setattr(world, "judge", slow_judge)
    app = RopeExplorer(world=world, port=0)
    try:
        a = FakeClient(app.port)
        a.send(camera_message(CAMERA[0], CAMERA[1]))
        deadline = time.time() + 20
        while not app.tabs and time.time() < deadline:
            time.sleep(0.05)
        (_, va), = app.tabs.items()
        cam = np.array(CAMERA[0])
        for t in (world.points[0], world.points[-1]):
            a.send(click_message(cam, t))
            time.sleep(0.3)
        assert va.plan_drawn.wait(120) and started.wait(60)  # the plan is drawn and its check has begun
        a.send(click_message(cam, world.points[len(world.points) // 2]))  # a new start, the check still running
        deadline = time.time() + 30
        while va.state.goal is not None and time.time() < deadline:
            time.sleep(0.05)
        assert va.state.goal is None and va.state.start is not None and not release.is_set()
        assert va.verdict.content == ""  # the new pick cleared the stale plan
        release.set()
        time.sleep(1.0)
        assert not va.judged.is_set() and va.verdict.content == ""  # the superseded plan's verdict is not shown
        a.close()
    finally:
        release.set()
        app.stop()


def test_server_draws_the_strip_and_billboards_per_tab(world):
    from explorer.rope_view import CAMERA, RopeExplorer
    from explorer.testing import FakeClient, camera_message, click_message

    app = RopeExplorer(world=world, port=0)
    try:
        a, b = FakeClient(app.port), FakeClient(app.port)
        a.send(camera_message(CAMERA[0], CAMERA[1]))
        b.send(camera_message(CAMERA[0], CAMERA[1]))
        deadline = time.time() + 20
        while len(app.tabs) < 2 and time.time() < deadline:
            time.sleep(0.05)
        (_, va), (_, vb) = sorted(app.tabs.items())
        cam = np.array(CAMERA[0])
        targets = [world.points[0], world.points[-1]]
        expected = [world.pick_ray(cam, t - cam, thumb_half=0.05) for t in targets]
        for t in targets:
            a.send(click_message(cam, t))
            time.sleep(0.3)  # clicks are handled on a thread pool: keep them in order
        assert va.plan_drawn.wait(120), va.message.content  # upper bounds: seconds on an idle CPU
        assert (va.state.start, va.state.goal) == tuple(expected)
        assert va.strip.visible and va.pair.visible and va.strip.image.shape[2] == 3
        assert "Generated walkthrough" in va.strip_title.content and "pick → strip" in va.timing.content
        assert "encoder hybrid (2 restarts × 2 steps from the amortised guess)" in va.header.content  # the fixture's
        assert va.judged.wait(300)
        assert va.verdict.content.startswith("**Verdict**: ") and "feasible" in va.verdict.content
        time.sleep(0.3)
        drawn = {m.get("name") for m in a.received}
        assert {"/rope/cloud", "/rope/plan/path", "/rope/plan/frame00", f"/rope/plan/frame{N_FRAMES - 1:02d}",
                "/rope/start", "/rope/goal"} <= drawn
        assert "/rope/plan/path" not in {m.get("name") for m in b.received} and vb.state.start is None
        assert "/rope/cloud" in {m.get("name") for m in b.received}
        a.close()
        b.close()
    finally:
        app.stop()


def test_own_encodings_are_saved_beside_the_checkpoint_and_match_a_click(world, run_dir, tmp_path):
    """The view's sample encoded once and saved (explorer.rope_encodings) gives a click the same encodings as
    encoding at the click (each frame alone); the file is used only for the model, frames and encoder it was made
    with."""
    from explorer import rope_encodings
    from explorer.rope_view import load_world

    w = world
    a, b = (int(i) for i in w.index[:2])
    ck = tmp_path / "checkpoint"
    shutil.copytree(run_dir / "checkpoint", ck)
    frames = w.data.frames[w.index]
    rows = [own_encoding(w.model, f) for f in frames]
    s, z = np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows])
    rope_encodings.save(ck, w.model, frames, w.index, s, z)
    got = rope_encodings.load(ck, w.model, frames, w.index)
    assert sorted(got) == sorted(int(i) for i in w.index)
    np.testing.assert_allclose(got[a][0], s[0], atol=1e-6)
    assert rope_encodings.load(ck, w.model, frames + 0.01, w.index) == {}  # other frames
    w.model.hybrid_steps += 1
    try:
        assert rope_encodings.load(ck, w.model, frames, w.index) == {}  # another encoder setting
    finally:
        w.model.hybrid_steps -= 1
    (ck / rope_encodings.FILE).write_bytes(b"not a zip")
    assert rope_encodings.load(ck, w.model, frames, w.index) == {}  # a broken file is ignored
    rope_encodings.save(ck, w.model, frames, w.index, s, z)
    w2 = load_world(ck, run_dir / "data", max_points=30, n_thumbs=5, calibrate=False)
    try:
        assert len(w2.own) == len(w2.index)  # every shown frame known: a click encodes nothing
        w.own.clear()  # the fixture's world encodes at the click
        np.testing.assert_allclose(w2.plan(a, b).frames, w.plan(a, b).frames, atol=1e-5)
        np.testing.assert_allclose(w2.plan(b, a).frames, w.plan(b, a).frames, atol=1e-5)  # order does not matter
    finally:
        w2.close()


def test_rope_encodings_refuses_a_folder_that_is_not_a_checkpoint(tmp_path):
    from explorer import rope_encodings

    with pytest.raises(CiganError, match="not a rope checkpoint folder"):
        rope_encodings.main(tmp_path)


def test_ship_rope_puts_a_run_in_place_with_its_planning_settings_and_leaves_the_old_one_on_failure(run_dir, tmp_path):
    """benchmarks/ship_rope.py: the run's model saved at float16 with the given planning settings in its config
    (what the explorer and the benchmark read back), the summary's data path cleared, the classifier folder kept;
    a run without a checkpoint is refused by name and the shipped model stays as it was."""
    from benchmark_modules import load_benchmark

    ship_rope = load_benchmark("ship_rope")
    run = tmp_path / "run"
    shutil.copytree(run_dir / "checkpoint", run / "checkpoint")
    (run / "summary.json").write_text(json.dumps({"args": {"data": "/somewhere/data", "data_seed": 3}}))
    out = tmp_path / "rope-cigan"
    (out / "classifier").mkdir(parents=True)
    (out / "classifier" / "classifier.json").write_text("{}")
    ship_rope.main(ship_rope.Args(run=run, out=out, hybrid_restarts=1, hybrid_steps=5, haze_floor=0.3))
    shipped = RopeAbstraction.load(out / "checkpoint")
    assert (shipped.hybrid_restarts, shipped.hybrid_steps, shipped.haze_floor) == (1, 5, 0.3)
    assert json.loads((out / "checkpoint" / "config.json").read_text())["storage"] == "float16"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["args"] == {"data": None, "data_seed": 3} and summary["shipped_from"]["storage"] == "float16"
    assert (out / "classifier" / "classifier.json").is_file()
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint", "classifier", "step_test.json", "summary.json"]
    from cigan.rope.tracked_check import StepTest

    # the benchmark's judge goes beside the model
    assert StepTest.load(out / "step_test.json").to_dict() == StepTest.load(ship_rope.STEP_TEST).to_dict()
    ship_rope.main(ship_rope.Args(run=run, out=out, step_test=None))  # none named: none left from before
    assert not (out / "step_test.json").exists()
    before = (out / "checkpoint" / "model.safetensors").read_bytes()
    (run / "summary.json").unlink()
    with pytest.raises(CiganError, match="has no summary.json"):
        ship_rope.main(ship_rope.Args(run=run, out=out))
    (run / "summary.json").write_text("{}")
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(CiganError, match="bad.json: missing field"):
        ship_rope.main(ship_rope.Args(run=run, out=out, step_test=tmp_path / "bad.json"))
    shutil.rmtree(run / "checkpoint")
    with pytest.raises(CiganError, match="has no checkpoint/config.json"):
        ship_rope.main(ship_rope.Args(run=run, out=out))
    assert (out / "checkpoint" / "model.safetensors").read_bytes() == before
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint", "classifier", "summary.json"]
