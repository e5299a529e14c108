"""cigan.rope.refiner: R starts as the identity, learns a fixed corruption of G's frames, round-trips through its
folder, and plans decode R(G) when the abstraction has one."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_rope_model import fake_rope

from cigan.errors import CiganError
from cigan.rope.model import RopeAbstraction
from cigan.rope.refiner import FrameRefiner, train_refiner

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_an_untrained_refiner_is_the_identity():
    x = torch.rand(3, 1, 64, 64) * 1.9 - 0.95
    assert torch.allclose(FrameRefiner(4).refine(x), x, atol=1e-5)


def test_it_learns_to_undo_a_corruption_of_the_generator_and_round_trips(tmp_path):
    """The 'generator' draws each frame dimmed and shifted by a pixel; R learns to undo it (L1 falls well below
    the generator's own), and the saved folder loads to the same function."""
    frames = np.asarray(fake_rope().frames[:16], np.float32)
    target = torch.as_tensor(frames)[:, None]
    codes = {"s": torch.linspace(-1, 1, 16)[:, None], "z": torch.zeros(16, 1)}

    def generator_frames(s, z):
        i = ((s[:, 0] + 1) / 2 * 15).round().long()
        return (torch.roll(target[i], 1, dims=-1) + 1) * 0.6 - 1  # dimmer, one pixel to the right

    r, hist = train_refiner(generator_frames, codes, frames, iterations=150, batch=8, width=4, code_jitter=0.0,
                            noise_jitter=0.0, lr=3e-3)
    assert hist["loss_l1"][-1] < 0.5 * hist["loss_l1_identity"][-1]
    r.save(tmp_path / "ref", meta={"note": "test"})
    again = FrameRefiner.load(tmp_path / "ref")
    x = generator_frames(codes["s"][:4], codes["z"][:4])
    assert torch.equal(again.refine(x), r.refine(x))
    with pytest.raises(CiganError, match="refiner.safetensors: not found"):
        (tmp_path / "ref" / "refiner.safetensors").unlink()
        FrameRefiner.load(tmp_path / "ref")
    with pytest.raises(CiganError, match="metadata is not JSON"):
        r.save(tmp_path / "bad", meta={"path": tmp_path})
    assert not (tmp_path / "bad").exists()  # nothing half-written
    rb, hb = train_refiner(generator_frames, codes, frames, iterations=150, batch=8, width=4, code_jitter=0.0,
                           noise_jitter=0.0, lr=3e-3, loss="balanced")
    assert hb["loss_l1"][-1] < hb["loss_l1_identity"][-1]  # the balanced loss learns the same correction
    with pytest.raises(CiganError, match="loss must be one of l1, balanced, got 'l2'"):
        train_refiner(generator_frames, codes, frames, iterations=1, loss="l2")
    with pytest.raises(CiganError, match="codes"):
        train_refiner(generator_frames, {"s": codes["s"][:3], "z": codes["z"]}, frames, iterations=1)


def test_plans_decode_through_the_refiner():
    data = fake_rope()
    torch.manual_seed(0)
    ab = RopeAbstraction("causal", width=4, batch=8, iterations=4, log_every=2, restarts=2, steps=3, hybrid_steps=2,
                         hybrid_restarts=2, encoder_iterations=3, n_frames=5, progress=False).fit(data)
    starts, goals = np.asarray(data.frames[:2]), np.asarray(data.frames[5:7])
    plain = ab.plan_observations(starts, goals)
    ab.fit_refiner(np.asarray(data.frames), iterations=3, batch=4, width=4)
    refined = ab.plan_observations(starts, goals)
    assert refined[0].shape == plain[0].shape == (5, 64, 64)
    want = ab.refiner_.refine(torch.as_tensor(plain[0])).numpy()  # encoding does not involve R: R of G's frames
    assert np.allclose(refined[0], want, atol=1e-6)
    assert not np.allclose(refined[0], plain[0])  # R, trained, changes G's frames
    with pytest.raises(CiganError, match="amortised encoder"):
        RopeAbstraction.from_model(ab.model_, None).fit_refiner(np.asarray(data.frames), iterations=1)


def test_benchmark_trains_a_refiner_beside_a_checkpoint_and_plans_read_it(tmp_path):
    """benchmarks/rope_refiner.py on a tiny rope_train.py run writes RUN/refiner, which rope_samples.py and
    rope_plans.py --refiner load; a missing refiner folder is a clear error."""
    from benchmark_modules import load_benchmark

    rt, rr = load_benchmark("rope_train"), load_benchmark("rope_refiner")
    rt.main(rt.Args(iterations=2, width=4, n_runs=8, log_every=1, grid_every=2, encoder_iterations=2, eval_images=2,
                    save_data=True, out=tmp_path, progress=False))
    run = tmp_path / "causal_w4_s0"
    out = rr.main(rr.Args(runs=tmp_path, models=("causal_w4_s0",), data=run / "data", iterations=2, batch=4,
                          width=4, eval_frames=4, progress=False))
    row = out["causal_w4_s0"]
    assert row["eval_frames"] == 4 and row["held_out_l1_redraw"] > 0 and row["held_out_l1_refined"] > 0
    assert FrameRefiner.load(run / "refiner").width == 4
    rp = load_benchmark("rope_plans")
    models, _ = rp.load_models(rp.Args(runs=tmp_path, models=("causal_w4_s0",), refiner="refiner"), None)
    assert models["causal_w4_s0"][0].refiner_ is not None
    with pytest.raises(SystemExit, match="nothing/refiner.json: not found"):
        rp.load_models(rp.Args(runs=tmp_path, models=("causal_w4_s0",), refiner="nothing"), None)
