"""The gate as a score of single frames (`cigan.rope.gate_score`): held-out real frames pass (excess 0), a
crossfade of two ropes and a blank frame do not, a noise frame is failed by the lower bound without a fit and ranks
below every fitted frame, and the score does not depend on how frames are chunked."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cigan.errors import CiganError
from cigan.rope import check, dataset
from cigan.rope.gate_score import GateScore, lower_bound
from cigan.rope.simulator import RopeParams


@pytest.fixture(scope="module")
def setting():
    data = dataset.generate(30, pokes_per_run=20, seed=7)
    held = check.held_out_runs(data)
    reference = data.subset(np.setdiff1d(data.runs(), held))
    # the 300-run data set's calibration (as tests/test_rope_tracked_check.py): calibrating here costs most of it
    cal = check.Calibration(gate=0.209, unexplained=14.3, min_area=141.0, one_poke=0.16, stay=0.0105,
                            link=RopeParams().link)
    real = data.subset(held).frames[::7][:6]
    return dict(reference=reference, cal=cal, real=real)


def test_real_frames_pass_and_bad_frames_do_not(setting):
    gs = GateScore(setting["reference"], setting["cal"], chunk=4)
    real = setting["real"]
    blend = 0.5 * (real[0] + real[3])  # a crossfade's middle frame: two half-bright ropes
    blank = np.full_like(real[0], -1.0)
    noise = np.random.default_rng(0).uniform(-1, 1, real[0].shape).astype(np.float32)
    frames = np.concatenate([real, np.stack([blend, blank, noise])])
    n = gs.numbers(frames)
    ex = gs.excess(n)
    assert n["passes"][:len(real)].mean() >= 5 / 6 and (ex[:len(real)][n["passes"][:len(real)]] == 0).all()
    assert not n["passes"][len(real):].any() and (ex[len(real):] > 0).all()
    assert not n["fitted"][-1] and n["lower_bound"][-1] > setting["cal"].gate  # noise: failed without a fit
    assert ex[-1] > ex[:-1].max()  # ranked below every fitted frame
    # chunking changes nothing but the batches
    np.testing.assert_allclose(GateScore(setting["reference"], setting["cal"], chunk=64)(frames), ex, atol=1e-6)


def test_the_lower_bound_and_bad_references(setting):
    gs = GateScore(setting["reference"], setting["cal"])
    assert (lower_bound(setting["real"], gs.area) <= setting["cal"].gate).all()
    with pytest.raises(CiganError, match="ground-truth nodes"):
        GateScore(replace(setting["reference"], nodes=None), setting["cal"])
