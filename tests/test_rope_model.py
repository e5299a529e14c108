"""Rope image models (cigan.rope.model) and the causal classifier (cigan.rope.classifier) on tiny synthetic data.

The synthetic data follows the RopeData contract of cigan.rope.dataset (frames in [-1, 1], contiguous runs, pairs)
with a bent polyline that drifts a little per step, so the tests do not depend on the simulator."""

from __future__ import annotations

import json
from dataclasses import dataclass

import cv2
import numpy as np
import pytest
import torch
from benchmark_modules import load_benchmark

from cigan.errors import CiganError
from cigan.rope.classifier import CausalClassifier, ClassifierConfig, train_classifier
from cigan.rope.model import (STEP_SIGMA, RopeAbstraction, RopePairs, clear_haze, frame_diversity, latent_search,
                              noise_path, rope_config, train_rope)


@dataclass
class FakeRopeData:
    frames: np.ndarray
    run: np.ndarray
    step: np.ndarray

    def pairs(self, k: int = 1, *, moved_only: bool = False) -> np.ndarray:
        i = np.arange(len(self.frames) - k)
        i = i[self.run[i] == self.run[i + k]]
        p = np.stack([i, i + k], 1)
        if moved_only:
            p = p[np.abs(self.frames[p[:, 0]] - self.frames[p[:, 1]]).max((1, 2)) > 0.5]
        return p.astype(np.int64)

    def __len__(self) -> int:
        return len(self.frames)


def _render(points: np.ndarray) -> np.ndarray:
    img = np.zeros((64, 64), np.uint8)
    cv2.polylines(img, [np.round(points * 64 * 16).astype(np.int32)], False, 255, 2, cv2.LINE_AA, shift=4)
    return img.astype(np.float32) / 127.5 - 1.0


def fake_rope(n_runs: int = 6, steps: int = 12, seed: int = 0, *, spread: bool = False) -> FakeRopeData:
    """`spread`: run r starts at angle r·π/n_runs with little drift, so that runs are easy to tell apart."""
    rng = np.random.default_rng(seed)
    frames, run, step = [], [], []
    u = np.linspace(-0.3, 0.3, 8)
    for r in range(n_runs):
        ang, curv, c = rng.uniform(0, np.pi), rng.uniform(-1, 1), rng.uniform(0.35, 0.65, 2)
        if spread:
            ang, c = r * np.pi / n_runs, np.full(2, 0.5)
        for t in range(steps):
            x = c[0] + u * np.cos(ang) - curv * u**2 * np.sin(ang)
            y = c[1] + u * np.sin(ang) + curv * u**2 * np.cos(ang)
            frames.append(_render(np.stack([x, y], 1)))
            run.append(r)
            step.append(t)
            ang += rng.normal(0, 0.03 if spread else 0.15)
            curv = np.clip(curv + rng.normal(0, 0.3), -2, 2)
            c = np.clip(c + rng.normal(0, 0.02, 2), 0.3, 0.7)
    return FakeRopeData(np.stack(frames), np.array(run, np.int64), np.array(step, np.int64))


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def data():
    return fake_rope()


@pytest.fixture(scope="module")
def fitted(data):
    """A tiny trained RopeAbstraction with an amortised encoder (seconds)."""
    torch.manual_seed(0)
    ab = RopeAbstraction("causal", width=4, batch=8, iterations=6, log_every=3, restarts=3, steps=5, hybrid_steps=3,
                         hybrid_restarts=2, encoder_iterations=3, n_samples=4, n_frames=6, progress=False)
    return ab.fit(data)


class BrightnessScorer:
    """A stand-in classifier: mean pixel of a trajectory (deterministic, easy to check)."""

    def trajectory_scores(self, frames):
        return torch.as_tensor(frames).flatten(1).mean(1).numpy()


def test_preset():
    cfg = rope_config()
    assert (cfg.network, cfg.latent, cfg.code_dim, cfg.noise_dim, cfg.width) == ("dcgan", "continuous", 7, 2, 16)
    assert cfg.lr_g == cfg.lr_d == 2e-4 and cfg.mi_weight == 0.1 and cfg.batch == 64
    assert (cfg.g_upsample, cfg.image_output, cfg.iterations, cfg.instance_noise_iterations, cfg.g_ema) == (
        "resize", "clamped", 1500, 1125, 0.0)
    assert RopeAbstraction().noise == "encoded"
    assert np.isclose(np.exp(0.5 * cfg.min_log_var), STEP_SIGMA) and cfg.min_log_var == cfg.max_log_var
    assert rope_config("gan", width=8).width == 8
    with pytest.raises(CiganError, match="variant"):
        rope_config("vae")


def test_train_rope_logs_sigma_and_diversity(fitted):
    h = fitted.model_.history
    assert h["iteration"] == [3, 6]
    assert np.allclose(h["sigma"], STEP_SIGMA, atol=1e-5)
    assert len(h["diversity"]) == 2 and len(h["diversity_ratio"]) == 2 and h["real_diversity"][0] > 0
    assert all(np.isfinite(v).all() for v in h.values())


def test_frame_diversity():
    x = np.random.default_rng(0).uniform(-1, 1, (4, 64, 64)).astype(np.float32)
    assert frame_diversity(np.repeat(x[:1], 3, 0)) == 0.0
    assert frame_diversity(x) > 0.5


def test_rope_pairs_checks_shapes(data):
    with pytest.raises(CiganError, match="pairs"):
        RopePairs(data.frames, np.zeros((3, 3), np.int64))
    with pytest.raises(CiganError, match="lie in"):
        RopePairs(data.frames, np.array([[0, 10_000]]))
    with pytest.raises(CiganError, match="64×64"):
        RopePairs(np.zeros((4, 32, 32), np.float32), np.array([[0, 1]]))
    o, o2 = RopePairs(data.frames, data.pairs(1))(torch.tensor([0, 1]))
    assert o.shape == o2.shape == (2, 1, 64, 64)


def sharp_model(code_dim: int = 3, **config) -> "CausalInfoGANModel":
    """A random width-4 Causal InfoGAN whose images depend strongly on the codes (larger output weights, BN running
    statistics set from 256 samples), in eval mode: a stand-in for a trained G."""
    from cigan.model.model import CausalInfoGANModel

    cfg = rope_config(width=4, code_dim=code_dim, **config)
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    G = model.generator
    with torch.no_grad():
        last = [m for m in G.net.modules() if isinstance(m, (torch.nn.Conv2d, torch.nn.ConvTranspose2d))][-1]
        last.weight.mul_(30)  # G's output layer (a transposed or a resize convolution)
        for m in G.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.momentum = None
        G(torch.randn(256, 2), torch.rand(256, code_dim) * 2 - 1, torch.rand(256, code_dim) * 2 - 1)
    return model.eval()


def test_latent_search_recovers_a_generated_code():
    model = sharp_model()
    g = torch.Generator().manual_seed(3)
    s, z = torch.rand(2, 3, generator=g) * 1.6 - 0.8, torch.randn(2, 2, generator=g)
    with torch.no_grad():
        target = model.generator.first(z, s, s)
        other = model.generator.first(torch.randn(2, 2, generator=g), torch.rand(2, 3, generator=g) * 2 - 1,
                                      torch.rand(2, 3, generator=g) * 2 - 1)
    baseline = float((target - other).pow(2).mean().sqrt())
    start = latent_search(model, target, restarts=8, steps=0)  # the best of the random starts, no descent
    found = latent_search(model, target, restarts=8, steps=150, lr=0.05)
    assert found["s"].shape == (2, 3) and found["z"].shape == (2, 2) and "s_next" not in found
    assert (found["rmse"] < 0.5 * start["rmse"]).all(), (found["rmse"], start["rmse"])
    assert float(found["rmse"].max()) < 0.1 * baseline, (found["rmse"], baseline)
    assert float(found["s"].abs().max()) <= 1.0
    assert not model.generator.training and all(p.requires_grad for p in model.generator.parameters())
    with pytest.raises(CiganError, match="restarts"):
        latent_search(model, target, restarts=0)


def test_latent_search_two_channel_infogan_searches_a_free_next_code():
    model = sharp_model(variant="infogan", image_generator="two-channel")
    out = latent_search(model, np.zeros((2, 64, 64), np.float32), restarts=2, steps=3)
    assert out["s_next"].shape == (2, 3)
    # a frame generator renders o from s alone: there is no s' to search, whatever the variant
    out = latent_search(sharp_model(variant="infogan"), np.zeros((2, 64, 64), np.float32), restarts=2, steps=3)
    assert "s_next" not in out


def test_latent_search_trace_reads_each_restart_as_if_searched_alone():
    # benchmarks/rope_encoding_budget.py reads smaller budgets off one long search: that holds only if restart 0
    # moves the same in a batch of 4 as alone (G in eval mode, Adam elementwise, the loss a sum over restarts)
    model = sharp_model()
    g = torch.Generator().manual_seed(4)
    with torch.no_grad():
        s = torch.rand(2, 3, generator=g) * 2 - 1
        target = model.generator.first(torch.randn(2, 2, generator=g), s, s)
    init = (torch.rand(2, 3, generator=g) * 2 - 1, torch.randn(2, 2, generator=g), None)
    many = latent_search(model, target, restarts=4, steps=12, init=init, record_at=(0, 5, 12))
    alone = latent_search(model, target, restarts=1, steps=12, init=init, record_at=(0, 5, 12))
    assert many["trace"].shape == (3, 2, 4) and alone["trace"].shape == (3, 2, 1)
    torch.testing.assert_close(many["trace"][:, :, 0], alone["trace"][:, :, 0], rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(many["trace"][-1].min(1).values, many["rmse"], rtol=1e-5, atol=1e-7)
    assert (many["trace"][-1, :, 0] < many["trace"][0, :, 0]).all()  # the descent lowered restart 0's error
    assert "trace" not in latent_search(model, target, restarts=1, steps=2)
    with pytest.raises(CiganError, match="record_at"):
        latent_search(model, target, restarts=1, steps=2, record_at=(3,))


def test_amortised_encoder_learns_the_inverse_of_g():
    from cigan.rope.model import train_encoder

    model = sharp_model()
    g = torch.Generator().manual_seed(5)
    s = torch.rand(64, 3, generator=g) * 2 - 1
    z = torch.randn(64, 2, generator=g)
    with torch.no_grad():
        x = model.generator.first(z, s, s)

    def code_error(enc) -> float:
        with torch.no_grad():
            e_s, _, _ = enc(x)
        return float((e_s - s).pow(2).mean())

    from cigan.rope.model import RopeEncoder

    torch.manual_seed(0)
    untrained = code_error(RopeEncoder(3, 2, 4).eval())
    enc, hist = train_encoder(model, x.numpy()[:, 0], iterations=60, batch=16, lr=3e-3)
    assert hist["iteration"] == [50, 60] and np.isfinite(hist["loss_recon"]).all()
    assert code_error(enc) < 0.5 * untrained, (code_error(enc), untrained)
    assert not model.generator.training  # G stays in eval mode and frozen-then-restored
    assert all(p.requires_grad for p in model.generator.parameters())


def test_plan_endpoints_and_length(fitted):
    a, b = np.full((2, 7), -0.5), np.full((2, 7), 0.5)
    paths = fitted.plan(a, b)
    assert len(paths) == 2 and paths[0].shape == (6, 7)
    assert np.allclose(paths[1][0], a[1]) and np.allclose(paths[1][-1], b[1])
    assert np.allclose(np.diff(paths[0], axis=0), 0.2)
    with pytest.raises(CiganError, match="codes"):
        fitted.plan(np.zeros((2, 7)), np.zeros((2, 6)))


def test_encode_methods(fitted, data):
    x = data.frames[:3]
    for method in ("search", "amortised", "hybrid"):
        out = fitted.encode_full(x, method)
        assert out["s"].shape == (3, 7) and out["rmse"].shape == (3,)
        assert float(out["s"].abs().max()) <= 1.0
    assert fitted.encode(x).shape == (3, 7)
    with pytest.raises(CiganError, match="64×64"):
        fitted.encode(np.zeros((2, 10, 10)))


def test_best_of_k_picks_the_highest_scoring_sample(fitted):
    ab = RopeAbstraction.from_model(fitted.model_, fitted.encoder_, classifier=BrightnessScorer(), n_samples=5,
                                    n_frames=4)
    path = ab.plan(np.zeros((1, 7)), np.full((1, 7), 0.3))[0]
    frames, scores = ab.decode_scored([path])
    g = torch.Generator().manual_seed(0)  # RopeAbstraction seeds plan i with seed·1000003 + i
    z = ab.model_.noise(5, g)
    with torch.no_grad():
        all_frames = ab.model_.generator.decode_path(z, torch.as_tensor(path, dtype=torch.float32)[None].expand(5, -1, -1))
    all_scores = BrightnessScorer().trajectory_scores(all_frames)
    assert np.isclose(scores[0], all_scores.max())
    assert np.allclose(frames[0], all_frames[int(all_scores.argmax())].numpy())
    # without a classifier: one sample and no score (never a silent fallback to D)
    _, none = RopeAbstraction.from_model(fitted.model_, n_samples=5).decode_scored([path])
    assert np.isnan(none[0])


def test_encoded_noise_plans_start_and_end_at_the_reconstructions(fitted, data):
    """noise="encoded": the plan's first and last frames are G(s, z) of the encoded start and goal, and the noise
    path keeps unit variance midway (a straight line would halve it)."""
    ab = RopeAbstraction.from_model(fitted.model_, fitted.encoder_, classifier=BrightnessScorer(), n_samples=5,
                                    n_frames=5, noise="encoded", encoder="amortised")
    start, goal = data.frames[:2], data.frames[20:22]
    frames, scores, codes = ab.plan_scored(start, goal)
    with torch.no_grad():
        rec = ab.model_.generator.first(codes["z"], codes["s"], codes["s"])[:, 0].numpy()
    assert np.allclose(frames[1][0], rec[1], atol=1e-5) and np.allclose(frames[1][-1], rec[3], atol=1e-5)
    assert np.all(np.isfinite(scores))
    a, b = torch.randn(2000, 2, generator=torch.Generator().manual_seed(0)), torch.randn(2000, 2)
    mid = torch.stack([noise_path(x, y, 5)[2] for x, y in zip(a, b)])
    assert abs(float(mid.var()) - 1.0) < 0.1
    assert torch.allclose(noise_path(a[0], b[0], 5)[0], a[0]) and torch.allclose(noise_path(a[0], b[0], 5)[-1], b[0])
    with pytest.raises(CiganError, match="noise"):
        RopeAbstraction(noise="best")
    with pytest.raises(CiganError, match="noise_ends"):
        ab.decode_scored(ab.plan(np.zeros((2, 7)), np.zeros((2, 7))), (np.zeros((1, 2)), np.zeros((1, 2))))


def test_save_load_gives_identical_plans(fitted, data, tmp_path):
    fitted.classifier = BrightnessScorer()
    try:
        start, goal = data.frames[:2], data.frames[20:22]
        plans = fitted.plan_observations(start, goal)
        fitted.save(tmp_path / "ck")
        loaded = RopeAbstraction.load(tmp_path / "ck", classifier=BrightnessScorer())
        again = loaded.plan_observations(start, goal)
    finally:
        fitted.classifier = None
    assert loaded.encoder_ is not None and loaded.model_.config == fitted.model_.config
    assert len(again) == 2 and again[0].shape == (6, 64, 64)
    for a, b in zip(plans, again):
        assert np.array_equal(a, b)


def test_the_haze_floor_clears_dim_pixels_of_decoded_frames_only(fitted, data, tmp_path):
    """clear_haze sets pixels dimmer than the floor to the background and keeps the rest; a 50/50 crossfade of two
    ropes keeps its half-bright ropes (the floor cannot make a half-and-half blend one rope); the abstraction
    applies it to every decoded plan frame, and it is saved with the checkpoint."""
    f = torch.tensor([-1.0, -0.95, -0.85, 0.0, 1.0])  # intensities 0, 0.025, 0.075, 0.5, 1
    assert torch.equal(clear_haze(f, 0.05), torch.tensor([-1.0, -1.0, -0.85, 0.0, 1.0]))
    assert torch.equal(clear_haze(f, 0.0), f)
    blend = torch.as_tensor((data.frames[0] + data.frames[20]) / 2.0)  # two ropes at half brightness
    kept = clear_haze(blend, 0.1)
    bright = (blend + 1) / 2 >= 0.1
    assert torch.equal(kept[bright], blend[bright]) and int(((blend + 1) / 2 > 0.4).sum()) > 0
    ab = RopeAbstraction.from_model(fitted.model_, fitted.encoder_, n_frames=4, noise="encoded", encoder="amortised",
                                    haze_floor=0.3)
    start, goal = data.frames[:2], data.frames[20:22]
    for plan in ab.plan_observations(start, goal):
        i = (plan + 1.0) / 2.0
        assert not np.any((i > 1e-6) & (i < 0.3))
    ab.save(tmp_path / "ck")
    assert RopeAbstraction.load(tmp_path / "ck").haze_floor == 0.3
    with pytest.raises(CiganError, match=r"haze_floor must be in \[0, 1\)"):
        RopeAbstraction(haze_floor=1.5)


def test_unfitted_and_bad_loads_raise(tmp_path):
    with pytest.raises(CiganError, match="not fitted"):
        RopeAbstraction().encode(np.zeros((1, 64, 64)))
    with pytest.raises(CiganError, match="not found"):
        RopeAbstraction.load(tmp_path)
    with pytest.raises(CiganError, match="encoder"):
        RopeAbstraction(encoder="nearest")


def test_classifier_learns_a_separable_task(tmp_path):
    data = fake_rope(n_runs=12, steps=8, seed=1, spread=True)  # positives overlap, other runs are rotated ≥ 15°
    cfg = ClassifierConfig(width=4, iterations=150, batch=32, share_far=0, share_crossfade=0, share_static=0,
                           held_out=0.25)
    clf, report = train_classifier(data, cfg)
    assert report["train"]["paper_task"] > 0.9, report["train"]
    assert report["held_out"]["paper_task"] > 0.8, report["held_out"]
    sv = report["score_vs_pokes"]
    assert sv["1"] > sv["different_runs"]
    # save / load round trip, batched trajectory scores = one by one
    clf.save(tmp_path / "clf")
    again = CausalClassifier.load(tmp_path / "clf")
    traj = data.frames[:12].reshape(3, 4, 64, 64)
    assert np.allclose(clf.trajectory_scores(traj), again.trajectory_scores(traj))
    assert np.isclose(clf.trajectory_score(traj[1]), clf.trajectory_scores(traj)[1])
    with pytest.raises(CiganError, match="trajectories"):
        clf.trajectory_scores(data.frames[:4])
    with pytest.raises(CiganError, match="not found"):
        CausalClassifier.load(tmp_path / "nothing")


def test_classifier_hard_negatives_sampler(data):
    from cigan.rope.classifier import PairSampler

    smp = PairSampler(data, np.unique(data.run), far_min=4)
    o, o2, y = smp.batch(64, np.random.default_rng(0))
    assert o.shape == o2.shape == (64, 64, 64) and int(y.sum()) == 32
    i, j = smp.same_run(50, 4, np.random.default_rng(1), k_max=4)
    assert (data.run[i] == data.run[j]).all() and (np.abs(data.step[i] - data.step[j]) == 4).all()


def test_train_rope_on_simulated_data():
    """The real data side (cigan.rope.dataset.generate) through train_rope and the classifier's sampler."""
    from cigan.rope import dataset
    from cigan.rope.classifier import PairSampler

    data = dataset.generate(3, pokes_per_run=6, seed=0)
    model = train_rope(data, rope_config(width=4, batch=8, iterations=2, log_every=1), progress=False)
    assert model.history["iteration"] == [1, 2] and np.isfinite(model.history["loss_d"]).all()
    o, o2, y = PairSampler(data, data.runs(), far_min=2).batch(16, np.random.default_rng(0))
    assert o.shape == (16, 64, 64) and int(y.sum()) == 8
    with pytest.raises(CiganError, match="dcgan"):
        train_rope(data, rope_config(network="mlp"))


def test_benchmark_scripts_end_to_end(tmp_path):
    """rope_train.py (GAN + encoder + classifier) then rope_plans.py on its checkpoint, tiny budgets."""
    rt, rp = load_benchmark("rope_train"), load_benchmark("rope_plans")
    summary = rt.main(rt.Args(iterations=4, width=4, n_runs=8, log_every=2, grid_every=2, encoder_iterations=4,
                              classifier=True, classifier_iterations=4, classifier_width=4, eval_images=2,
                              code_dim=5, out=tmp_path, progress=False))
    run = tmp_path / "causal_w4_s0"
    assert summary["training"]["iterations"] == 4 and summary["held_out_runs"] == [6, 7]
    assert json.loads((run / "checkpoint" / "config.json").read_text())["config"]["code_dim"] == 5  # --code-dim
    with pytest.raises(CiganError, match="code_dim must be from 1 to 64, got 0"):
        rt.main(rt.Args(iterations=2, code_dim=0, out=tmp_path / "bad", progress=False))
    assert not (tmp_path / "bad").exists()  # a bad option fails before the run folder is made
    one = rt.main(rt.Args(iterations=1, width=4, n_runs=8, log_every=1, grid_every=1, encoder_iterations=0,
                          eval_images=1, out=tmp_path / "one", progress=False))["encoding"]
    assert "search" in one and "plan_scores" not in one  # one frame makes no start/goal pair: timings only
    for f in ("checkpoint/config.json", "classifier/classifier.json", "summary.json", "plans.png",
              "grids/it_000004.png"):
        assert (run / f).is_file(), f
    res = rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0", "gan_w4_s0"), n_tasks=2, samples=2, exact=False,
                          min_distance=0.0, strips=1, hybrid_restarts=2, hybrid_steps=3, out=tmp_path / "plans"))
    assert res["missing"] == ["gan_w4_s0"] and set(res["methods"]) == {"Causal InfoGAN", rp.REFERENCE, *rp.CONTROLS}
    assert (res["args"]["hybrid_restarts"], res["args"]["hybrid_steps"]) == (2, 3)
    assert all(np.isin(np.asarray(res["tasks"]) // 31, [6, 7]).ravel())  # tasks from the held-out runs only
    for f in ("boxplot.png", "strips.png", "table.md", "results.json"):
        assert (tmp_path / "plans" / f).is_file(), f
    assert "missing run folder: gan_w4_s0" in (tmp_path / "plans" / "table.md").read_text()
    # --reuse-encodings: the first run's encodings give the same plans; other encoder settings are refused by name
    again = rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), n_tasks=2, samples=2, exact=False,
                            min_distance=0.0, strips=1, hybrid_restarts=2, hybrid_steps=3, replay=False,
                            reuse_encodings=tmp_path / "plans", out=tmp_path / "again"))
    first, second = (np.load(d / "encodings" / "causal_w4_s0.npz") for d in (tmp_path / "plans", tmp_path / "again"))
    assert np.array_equal(first["s"], second["s"]) and np.array_equal(first["z"], second["z"])
    assert again["per_task"]["Causal InfoGAN"]["trajectory_score"] == res["per_task"]["Causal InfoGAN"][
        "trajectory_score"]
    assert any("reused from" in n for n in again["notes"])
    with pytest.raises(CiganError, match="encoded with other hybrid_steps \\(saved 3, this run 4\\)"):
        rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), n_tasks=2, samples=2, exact=False,
                        min_distance=0.0, hybrid_restarts=2, hybrid_steps=4, replay=False,
                        reuse_encodings=tmp_path / "plans", out=tmp_path / "b6"))
    (tmp_path / "broken" / "encodings").mkdir(parents=True)
    (tmp_path / "broken" / "encodings" / "causal_w4_s0.npz").write_bytes(b"not a zip")
    with pytest.raises(CiganError, match="is not an encodings file of rope_plans.py"):
        rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), n_tasks=2, samples=2, exact=False,
                        min_distance=0.0, replay=False, reuse_encodings=tmp_path / "broken", out=tmp_path / "b8"))
    with pytest.raises(CiganError, match="encodings/causal_w4_s0.npz not found"):
        rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), n_tasks=2, samples=2, exact=False,
                        min_distance=0.0, replay=False, reuse_encodings=tmp_path / "bridge0", out=tmp_path / "b7"))
    # the planners beside the line: T's bridge and the diagnostic redraw of the real paths
    res = rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), n_tasks=2, samples=2, exact=False,
                          min_distance=0.0, strips=1, noise="encoded", bridge=3, redrawn=True, encoder="amortised",
                          replay=False, haze_floor=0.1, out=tmp_path / "bridge"))
    bridge, redrawn = "Causal InfoGAN, T bridge (D)", "Causal InfoGAN, real path redrawn (diagnostic)"
    assert {bridge, redrawn} <= set(res["methods"]) and res["timing"][bridge]["bridge"]["k"] == 3
    assert len(res["per_task"][redrawn]["trajectory_score"]) == 2
    with pytest.raises(CiganError, match="--bridge decodes with the encoded noise path"):
        rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), n_tasks=2, samples=2, exact=False,
                        min_distance=0.0, bridge=2, noise="sampled", replay=False, out=tmp_path / "b2"))
    with pytest.raises(CiganError, match="--bridge-judge must be discriminator or classifier, got 'gate'"):
        rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), bridge=2, bridge_judge="gate", out=tmp_path / "b4"))
    with pytest.raises(SystemExit, match="hybrid_restarts must be ≥ 1 and hybrid_steps ≥ 0; got 0, 50"):
        rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), hybrid_restarts=0, out=tmp_path / "b5"))
    with pytest.raises(CiganError, match="--refiner applies to the straight line's plans only"):
        rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), refiner="refiner", redrawn=True, out=tmp_path / "b3"))
    with pytest.raises(CiganError, match="--trellis-cleared clears the frames .* needs --trellis K"):
        rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), trellis_cleared=True, out=tmp_path / "b6"))
    with pytest.raises(CiganError, match="other than discriminator"):
        rp.main(rp.Args(runs=tmp_path, models=("causal_w4_s0",), trellis=4, trellis_cleared=True, out=tmp_path / "b7"))
    rs = load_benchmark("rope_samples")
    args = rs.Args(runs=tmp_path, models=("causal_w4_s0",), n=3, calib_pairs=8, calibration=tmp_path / "cal.json",
                   haze_floors=(0.0, 0.2), out=tmp_path / "samples")
    out = rs.main(args)
    row = out["models"]["causal_w4_s0"]
    assert out["models"]["causal_w4_s0, haze floor 0.2"]["haze_floor"] == 0.2
    assert row["n"] == 3 and 0 <= row["ends_match"] <= row["ends_within_one_poke"] <= 1
    assert 0 <= row["samples_pass_gate"] <= 1 and (tmp_path / "samples" / "samples.json").is_file()
    assert rs.main(args)["calibration"] == out["calibration"]  # the cached calibration is read back
    with pytest.raises(SystemExit, match="nothing/checkpoint"):
        rs.main(rs.Args(runs=tmp_path, models=("nothing",), out=tmp_path / "s2"))
    with pytest.raises(SystemExit, match="--pool must be test or dev, got 'train'"):
        rs.main(rs.Args(runs=tmp_path, models=("causal_w4_s0",), pool="train", out=tmp_path / "s3"))
    with pytest.raises(SystemExit, match="classifier"):
        rp.main(rp.Args(runs=tmp_path, classifier=tmp_path / "nothing", out=tmp_path / "p2"))


def test_rope_train_resume_finishes_a_run_cut_off_after_the_gan(tmp_path, monkeypatch):
    """A run cut off while its encoder trains leaves G's checkpoint and a partial summary; --resume reads that G
    (it does not retrain it) and does the rest; a complete run, or other arguments, are refused by name."""
    from cigan.rope.model import RopeAbstraction

    rt = load_benchmark("rope_train")
    args = dict(iterations=2, width=4, n_runs=6, log_every=1, grid_every=2, encoder_iterations=2, eval_images=2,
                out=tmp_path, progress=False)
    fit_encoder = RopeAbstraction.fit_encoder

    def cut_off(self, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(RopeAbstraction, "fit_encoder", cut_off)
    with pytest.raises(KeyboardInterrupt):
        rt.main(rt.Args(**args))
    run = tmp_path / "causal_w4_s0"
    assert "partial" in json.loads((run / "summary.json").read_text())
    g = (run / "checkpoint" / "model.safetensors").read_bytes()
    monkeypatch.setattr(RopeAbstraction, "fit_encoder", fit_encoder)
    with pytest.raises(CiganError, match="--resume must name the same run; n_runs: the run had 6, got 7"):
        rt.main(rt.Args(**{**args, "n_runs": 7}, resume=True))
    with pytest.raises(CiganError, match="no summary.json and checkpoint/ to resume"):
        rt.main(rt.Args(**{**args, "seed": 3}, resume=True))
    assert not (tmp_path / "causal_w4_s3").exists()  # refused before the run folder is made
    summary = rt.main(rt.Args(**args, resume=True, threads=2))
    assert "partial" not in summary and "encoder" in summary and "resumed" in summary
    assert summary["training"]["iterations"] == 2 and "search" in summary["encoding"]
    ab = RopeAbstraction.load(run / "checkpoint")
    assert ab.encoder_ is not None  # the encoder was trained on the G read back
    assert g != (run / "checkpoint" / "model.safetensors").read_bytes()  # the encoder's tensors were added ...
    from safetensors.numpy import load as st_load
    old, new = st_load(g), st_load((run / "checkpoint" / "model.safetensors").read_bytes())
    assert all(np.array_equal(old[k], new[k]) for k in old)  # ... and G's are the first run's
    with pytest.raises(CiganError, match="the run is complete"):
        rt.main(rt.Args(**args, resume=True))


def test_gate_lower_bound_never_exceeds_the_true_residual():
    """The benchmark fails a plan without fitting only when no rope could pass the gate."""
    from cigan.rope import check, dataset

    rp = load_benchmark("rope_plans")
    data = dataset.generate(2, pokes_per_run=10, seed=1)
    area = rp.rope_area(data)
    lb = rp.gate_lower_bound(data.frames, area)
    assert (lb <= check.residual(data.frames, data.nodes.astype(np.float64)) + 1e-6).all()
    assert rp.gate_lower_bound(np.zeros((1, 64, 64), np.float32), area)[0] > 0.9  # a grey frame is no rope


def test_verdict_numbers_are_what_the_thresholds_see(tmp_path):
    """rope_plans.py saves, per plan, the numbers the check thresholds (so a table can be re-thresholded) and the
    recovered states, NaN for a plan failed without a fit."""
    from cigan.rope import check

    rp = load_benchmark("rope_plans")
    nan = float("nan")
    fitted = check.PlanVerdict(True, "feasible", residual=np.array([0.1, 0.2, 0.15]), states=np.zeros((3, 4, 2)),
                               steps=np.array([0.05, 0.12]), to_goal=np.zeros(3), start_error=0.01, goal_error=0.02,
                               n_off=0, n_jumps=0, n_stays=0, n_moves=2, n_away=0, unexplained=np.array([1.0, 3.0, 2.0]))
    pregated = check.PlanVerdict(False, "frame 0 is not a rope", residual=np.array([0.5, 0.4, 0.3]),
                                 states=np.full((3, 4, 2), nan), steps=np.full(2, nan), to_goal=np.full(3, nan),
                                 start_error=nan, goal_error=nan, n_off=3, n_jumps=0, n_stays=0, n_moves=0, n_away=0)
    out = rp.verdict_numbers([fitted, pregated])
    assert out["max_step"][0] == 0.12 and out["max_residual"] == [0.2, 0.5] and out["max_unexplained"][0] == 3.0
    assert out["start_error"][0] == 0.01 and out["goal_error"][0] == 0.02
    assert np.isnan(out["max_step"][1]) and np.isnan(out["max_unexplained"][1]) and np.isnan(out["start_error"][1])
    rp.save_states(tmp_path / "states.npz", {"Causal InfoGAN": [fitted, pregated]})
    saved = np.load(tmp_path / "states.npz")["Causal InfoGAN"]
    assert saved.shape == (2, 3, 4, 2) and (saved[0] == 0).all() and np.isnan(saved[1]).all()


@pytest.mark.parametrize("variant", ["causal", "infogan"])
def test_coverage_term_reconstructs_real_frames_through_q(data, variant):
    """Images: the coverage term is the mean over the real pairs' first frames of the nearest of K frames G draws at
    Q's mean code of that frame (clamped to the prior's box) — a reconstruction through Q; it trains G, not Q."""
    from cigan.model import step
    from cigan.model.model import CausalInfoGANModel

    cfg = rope_config(variant, width=4, batch=6, coverage_weight=0.5, coverage_samples=3)
    torch.manual_seed(0)
    model = CausalInfoGANModel(cfg, domain_name="rope", obs_dim=64 * 64)
    sampler = RopePairs(data.frames, data.pairs(1))
    gen = torch.Generator().manual_seed(0)
    draws = step.draw(model, sampler, len(sampler), cfg, 0, 1.0, gen)
    pairs = step.generate(model, draws, 1.0, cfg)
    seen = step.what_d_sees(pairs, draws, 0.0, cfg)
    loss, terms = step.losses_g(model, pairs, seen, draws, cfg)
    cover = terms[step.LOSS_NAMES.index("loss_cover") - 1]

    o = draws["o_real"]
    with torch.no_grad():
        s = model.latent.posterior_hard(model.posterior(o)).clamp(-1, 1)
        c = model.generator.frames(draws["z_cover"], s.repeat_interleave(3, 0))
    want = (c - o.repeat_interleave(3, 0)).flatten(1).norm(dim=1).view(6, 3).min(1).values.mean()
    assert draws["z_cover"].shape == (18, cfg.noise_dim)
    assert torch.allclose(cover, want, rtol=1e-4) and float(cover.detach()) > 0
    q_grads = torch.autograd.grad(cover, list(model.posterior.parameters()), allow_unused=True, retain_graph=True)
    assert all(g is None or float(g.abs().max()) == 0 for g in q_grads)
    g_grads = torch.autograd.grad(cover, list(model.generator.parameters()), allow_unused=True)
    assert any(g is not None and float(g.abs().max()) > 0 for g in g_grads)
    # with coverage_trains_q the same term is an autoencoder through Q: its gradient reaches Q too
    cfg_q = rope_config(variant, width=4, batch=6, coverage_weight=0.5, coverage_samples=3, coverage_trains_q=True)
    cover_q = step.losses_g(model, pairs, seen, draws, cfg_q)[1][step.LOSS_NAMES.index("loss_cover") - 1]
    assert torch.allclose(cover_q, cover)
    q_grads = torch.autograd.grad(cover_q, list(model.posterior.parameters()), allow_unused=True)
    assert any(g is not None and float(g.abs().max()) > 0 for g in q_grads)
    # the plain GAN has no trained Q to encode with: no such term
    assert step.loss_weights(rope_config("gan", coverage_weight=0.5), model.latent)["cover"] == 0.0


def test_the_trellis_keeps_the_ends_and_scores_at_least_the_line(fitted, data):
    """cigan.rope.trellis: with one candidate it is the line's own decode; with more, the ends stay the encoded
    start and goal, and the chosen chain's log D is at least the line's (the line is one of the chains)."""
    from cigan.rope.model import noise_path
    from cigan.rope.trellis import trellis_decode

    m = fitted.model_
    enc = fitted.encode_full(data.frames[[0, 5]])
    codes = torch.as_tensor(fitted.plan(enc["s"][:1].numpy(), enc["s"][1:].numpy())[0], dtype=torch.float32)
    z = noise_path(enc["z"][0], enc["z"][1], codes.shape[0])
    with torch.no_grad():
        line = m.generator.decode_path(z[None], codes[None])[0].numpy()
    one, line_score = trellis_decode(m, codes, z, k=1)
    np.testing.assert_allclose(one, line, atol=1e-6)
    many, score = trellis_decode(m, codes, z, k=8, seed=3)
    assert many.shape == line.shape and np.isfinite(many).all()
    np.testing.assert_allclose(many[[0, -1]], line[[0, -1]], atol=1e-6)
    assert score >= line_score - 1e-6
    again, _ = trellis_decode(m, codes, z, k=8, seed=3)
    np.testing.assert_array_equal(again, many)  # reproducible by its seed
    with pytest.raises(CiganError, match="k ≥ 1"):
        trellis_decode(m, codes, z, k=0)


def test_the_bridge_is_a_random_walk_bridge_of_t_between_the_ends():
    """cigan.rope.bridge.bridge_codes: every path starts at the start, lands exactly on the goal, candidate 0 is the
    straight line (and scale 0 makes every candidate the line); with scale 1 each coordinate's spread midway is the
    Brownian bridge's σ²·t(n − t)/n, and the codes stay in the prior's support."""
    from cigan.rope.bridge import bridge_codes

    a, b = torch.tensor([-0.2, 0.1, 0.0]), torch.tensor([0.3, -0.1, 0.2])
    line = a + torch.linspace(0, 1, 10)[:, None] * (b - a)
    c = bridge_codes(a, b, 10, 0.1, 4000, generator=torch.Generator().manual_seed(0))
    assert c.shape == (4000, 10, 3)
    assert torch.equal(c[:, 0], a.expand(4000, 3)) and torch.equal(c[:, -1], b.expand(4000, 3))
    torch.testing.assert_close(c[0], line)
    torch.testing.assert_close(c.mean(0), line, atol=0.01, rtol=0)
    var_mid = c[:, 4].var(0)  # t = 4 of n = 9 steps: σ² · 4 · 5 / 9
    torch.testing.assert_close(var_mid, torch.full((3,), 0.01 * 20 / 9), rtol=0.1, atol=0)
    flat = bridge_codes(a, b, 10, 0.1, 5, scale=0.0)
    torch.testing.assert_close(flat, line.expand(5, 10, 3))
    wide = bridge_codes(torch.full((3,), 0.95), torch.full((3,), 0.9), 10, 0.5, 50)
    assert wide.abs().max() <= 1.0
    with pytest.raises(CiganError, match="n_frames ≥ 2"):
        bridge_codes(a, b, 1, 0.1, 4)
    with pytest.raises(CiganError, match="k ≥ 1"):
        bridge_codes(a, b, 10, 0.1, 0)
    with pytest.raises(CiganError, match="shaped"):
        bridge_codes(a, b[:2], 10, 0.1, 4)


def test_the_bridge_decodes_the_best_of_k_by_its_judge(fitted, data):
    """cigan.rope.bridge.bridge_decode: the plan's frames are G's decode of the returned codes with the noise path;
    with k = 1 it is the straight line's decode; with more candidates D's score is at least the line's; a judge
    with `trajectory_scores` (the classifier's contract) picks the candidate it scores highest."""
    from cigan.rope.bridge import bridge_codes, bridge_decode
    from cigan.rope.model import noise_path

    m = fitted.model_
    enc = fitted.encode_full(data.frames[[0, 5]])
    s_a, s_b = enc["s"][0], enc["s"][1]
    z = noise_path(enc["z"][0], enc["z"][1], fitted.n_frames)
    codes_line = torch.as_tensor(fitted.plan(s_a[None].numpy(), s_b[None].numpy())[0], dtype=torch.float32)
    with torch.no_grad():
        line = m.generator.decode_path(z[None], codes_line[None])[0].numpy()
    one, c1, line_score = bridge_decode(m, s_a, s_b, z, k=1)
    np.testing.assert_allclose(one, line, atol=1e-5)
    many, c8, score = bridge_decode(m, s_a, s_b, z, k=8, seed=2)
    assert score >= line_score - 1e-6 and np.isfinite(many).all()
    np.testing.assert_allclose(c8[[0, -1]], np.stack([s_a.numpy(), s_b.numpy()]), atol=1e-6)
    with torch.no_grad():
        redrawn = m.generator.decode_path(z[None], torch.as_tensor(c8)[None])[0].numpy()
    np.testing.assert_allclose(many, redrawn, atol=1e-5)

    class Brightest:  # prefers the brightest trajectory
        def trajectory_scores(self, frames):
            return np.asarray(torch.as_tensor(frames).mean((1, 2, 3)))

    with torch.no_grad():
        sigma = float(torch.exp(0.5 * m.latent.log_var(s_a[None])).mean())
        cands = bridge_codes(s_a, s_b, fitted.n_frames, sigma, 8, generator=torch.Generator().manual_seed(2))
        means = m.generator.decode_path(z[None].expand(8, -1, -1), cands).mean((1, 2, 3))
    picked, cb, sb = bridge_decode(m, s_a, s_b, z, k=8, seed=2, judge=Brightest())
    np.testing.assert_allclose(cb, cands[int(torch.argmax(means))].numpy(), atol=1e-6)
    assert sb == pytest.approx(float(means.max()), abs=1e-5)


def test_a_frame_critic_trains_and_judges_the_trellis(fitted, data):
    """cigan.rope.frame_critic: trained on real frames against G's (G untouched), it scores frames, and as a pair
    judge (alone or beside the classifier) it drives the trellis, whose ends stay the encoded ones."""
    from cigan.rope.frame_critic import train_frame_critic
    from cigan.rope.model import noise_path
    from cigan.rope.trellis import trellis_decode

    m = fitted.model_
    before = {k: v.clone() for k, v in m.generator.state_dict().items()}
    critic, hist = train_frame_critic(m, data.frames, iterations=5, batch=8, width=4)
    assert all(torch.equal(before[k], v) for k, v in m.generator.state_dict().items())
    assert 0.0 <= hist["accuracy_real_last50"] <= 1.0 and not critic.training
    logits = critic(torch.as_tensor(data.frames[:3]))
    assert logits.shape == (3,) and torch.isfinite(logits).all()
    enc = fitted.encode_full(data.frames[[0, 5]])
    codes = torch.as_tensor(fitted.plan(enc["s"][:1].numpy(), enc["s"][1:].numpy())[0], dtype=torch.float32)
    z = noise_path(enc["z"][0], enc["z"][1], codes.shape[0])
    line, _ = trellis_decode(m, codes, z, k=1)
    for judge in (critic.pair(), [critic.pair(), critic.pair()]):
        frames, score = trellis_decode(m, codes, z, k=4, judge=judge)
        np.testing.assert_allclose(frames[[0, -1]], line[[0, -1]], atol=1e-6)
        assert np.isfinite(score)


def test_the_trellis_follows_a_frame_cost_and_moves_its_ends_only_when_asked(fitted, data):
    """cigan.rope.trellis with `frame_cost`: a cost weighted far above the judge picks, at every inner step, the
    candidate of least cost; the ends stay the encoded ones unless `end_images` is given, and with end images equal
    to the line's own ends (and their pixel distance weighted far above all else) the chain ends there again."""
    from cigan.rope.model import noise_path
    from cigan.rope.trellis import trellis_decode

    m = fitted.model_
    enc = fitted.encode_full(data.frames[[0, 5]])
    codes = torch.as_tensor(fitted.plan(enc["s"][:1].numpy(), enc["s"][1:].numpy())[0], dtype=torch.float32)
    z = noise_path(enc["z"][0], enc["z"][1], codes.shape[0])
    line, _ = trellis_decode(m, codes, z, k=1)
    seen = []

    def brightness(frames):  # (N, 64, 64) → (N,): a cost that prefers dark frames
        seen.append(frames.copy())
        return frames.mean((1, 2)) + 1.0

    frames, score = trellis_decode(m, codes, z, k=6, seed=1, frame_cost=brightness, cost_weight=1e6, log_floor=-5.0)
    cand = seen[0].reshape(codes.shape[0] - 2, 6, 64, 64)  # the inner steps (the ends are pinned), step-major
    np.testing.assert_allclose(frames[[0, -1]], line[[0, -1]], atol=1e-6)
    for t in range(1, codes.shape[0] - 1):
        np.testing.assert_allclose(frames[t], cand[t - 1][np.argmin(cand[t - 1].mean((1, 2)))], atol=1e-6)
    assert -5.0 - 1e-6 <= score <= 0.0
    ends, _ = trellis_decode(m, codes, z, k=6, seed=1, end_images=line[[0, -1]], end_weight=1e6)
    np.testing.assert_allclose(ends[[0, -1]], line[[0, -1]], atol=1e-6)
    with pytest.raises(CiganError, match="end_images"):
        trellis_decode(m, codes, z, k=6, end_images=line[:1])


def test_a_cleared_judge_scores_the_frames_after_the_haze_floor():
    """rope_plans --trellis-cleared: the pair judge sees what the check will (pixels under the floor → background)."""
    rp = load_benchmark("rope_plans")
    seen = []

    class Record(torch.nn.Module):
        def forward(self, a, b):
            seen.append((a.clone(), b.clone()))
            return torch.zeros(len(a))

    a = torch.full((2, 1, 4, 4), -1.0)
    a[:, :, 0, 0] = -0.6  # brightness 0.2: under a floor of 0.3
    a[:, :, 1, 1] = 0.0   # 0.5: over it
    judge = rp.ClearedJudge(Record(), 0.3)
    judge.eval()
    assert not judge.judge.training  # the wrapped judge follows the trellis's eval()
    judge(a, a.clone())
    for x in seen[0]:
        assert (x[:, :, 0, 0] == -1.0).all() and (x[:, :, 1, 1] == 0.0).all()
    assert (a[:, :, 0, 0] == -0.6).all()  # the caller's frames are left as they were
