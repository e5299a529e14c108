"""cigan.rope.decoder: the decoder phase lowers G's redraw error at the encoder's codes, changes G and E only
(D, Q and T, BN statistics included, as they were), pulls a real pair's codes together with the step term, refuses
what it cannot do by name, and its provenance travels with the checkpoint."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from test_rope_model import fake_rope

from cigan.errors import CiganError
from cigan.rope.decoder import DecoderConfig, fit_decoder
from cigan.rope.model import RopeAbstraction, RopePairs

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _fitted(variant: str = "causal", seed: int = 0) -> tuple[RopeAbstraction, object]:
    data = fake_rope(spread=True)
    torch.manual_seed(seed)
    ab = RopeAbstraction(variant, width=4, batch=8, iterations=6, log_every=3, restarts=2, steps=3, hybrid_steps=2,
                         hybrid_restarts=2, encoder_iterations=20, n_frames=5, code_dim=3, progress=False,
                         seed=seed).fit(data)
    return ab, data


def _redraw(ab: RopeAbstraction, frames: np.ndarray) -> float:
    return float(ab.encode_full(frames, "amortised")["rmse"].mean())


def _state(module) -> dict:
    return {k: v.clone() for k, v in module.state_dict().items()}


def test_it_lowers_the_redraw_error_and_leaves_d_q_t_as_they_were():
    ab, data = _fitted()
    m = ab.model_
    frozen = {name: _state(getattr(m, name)) for name in ("discriminator", "posterior", "latent")}
    g_before = _state(m.generator)
    before = _redraw(ab, data.frames)
    ab.fit_decoder(data, iterations=60, lr=2e-3, redraw_weight=1.0)
    after = _redraw(ab, data.frames)
    assert after < 0.8 * before, (before, after)
    for name, state in frozen.items():
        now = getattr(m, name).state_dict()
        assert all(torch.equal(state[k], now[k]) for k in state), name
    assert any(not torch.equal(g_before[k], v) for k, v in m.generator.state_dict().items())
    assert not m.training and not ab.encoder_.training  # back in eval mode for planning
    hist = ab.decoder_phase_["history"]
    assert hist["iteration"][-1] == 60 and len(hist["redraw"]) == len(hist["iteration"])


def test_the_step_term_pulls_a_real_pairs_codes_together():
    """With the same seed and steps, a large step weight leaves the codes of consecutive real frames closer than
    no step term does."""
    gaps = []
    for w in (0.0, 5.0):
        ab, data = _fitted()
        ab.fit_decoder(data, iterations=40, lr=2e-3, step_weight=w)
        pairs = np.asarray(data.pairs(1, moved_only=True))
        s = ab.encode_full(data.frames, "amortised")["s"]
        gaps.append(float((s[pairs[:, 1]] - s[pairs[:, 0]]).norm(dim=1).mean()))
    assert gaps[1] < 0.7 * gaps[0], gaps


def test_a_frozen_encoder_stays_as_it_was():
    ab, data = _fitted()
    e_before = _state(ab.encoder_)
    ab.fit_decoder(data, iterations=5, trains_encoder=False)
    assert all(torch.equal(e_before[k], v) for k, v in ab.encoder_.state_dict().items())


def test_what_it_cannot_do_is_refused_by_name():
    ab, data = _fitted("infogan")
    with pytest.raises(CiganError, match="step_weight needs a transition model T: the infogan variant has none"):
        ab.fit_decoder(data, iterations=2, step_weight=0.1)
    with pytest.raises(CiganError, match="iterations ≥ 0, lr > 0"):
        DecoderConfig(lr=0.0).validate()
    with pytest.raises(CiganError, match="fit_decoder: unknown option.s. steps; expected DecoderConfig's iterations"):
        ab.fit_decoder(data, steps=3)
    bare = RopeAbstraction.from_model(ab.model_, None, progress=False)
    with pytest.raises(CiganError, match="fit_decoder needs the amortised encoder"):
        bare.fit_decoder(data, iterations=2)
    # zero steps: nothing changes and the history is empty
    m = ab.model_
    g = _state(m.generator)
    hist = fit_decoder(m, ab.encoder_, RopePairs(data.frames, data.pairs(1, moved_only=True)), 4,
                       DecoderConfig(iterations=0))
    assert hist["iteration"] == [] and all(torch.equal(g[k], v) for k, v in m.generator.state_dict().items())


def test_the_phase_is_saved_with_the_checkpoint_and_plans_load_the_same(tmp_path):
    ab, data = _fitted()
    ab.fit_decoder(data, iterations=5)
    ab.save(tmp_path / "ck")
    meta = json.loads((tmp_path / "ck" / "config.json").read_text())["meta"]
    assert meta["decoder_phase"]["config"]["iterations"] == 5
    again = RopeAbstraction.load(tmp_path / "ck")
    again.save(tmp_path / "again")  # saved again (as shipping does), the record stays
    kept = json.loads((tmp_path / "again" / "config.json").read_text())["meta"]["decoder_phase"]
    assert kept == meta["decoder_phase"]
    x = torch.as_tensor(np.asarray(data.frames[:4], np.float32))
    s, z = torch.zeros(2, 3), torch.zeros(2, 2)
    with torch.no_grad():
        assert torch.allclose(again.model_.generator.frames(z, s), ab.model_.generator.frames(z, s))
        assert torch.allclose(again.encoder_(x[:, None])[0], ab.encoder_(x[:, None])[0])


def test_the_line_term_trains_d_against_the_lines_steps_and_is_refused_without_t():
    ab, data = _fitted()
    m = ab.model_
    d_before, q_before = _state(m.discriminator), _state(m.posterior)
    ab.fit_decoder(data, iterations=30, lr=2e-3, line_weight=1.0, line_tasks=4, line_frames=4)
    hist = ab.decoder_phase_["history"]
    assert hist["line"][-1] > 0 and hist["loss_d"][-1] > 0
    assert any(not torch.equal(d_before[k], v) for k, v in m.discriminator.state_dict().items())  # D learns
    assert all(torch.equal(q_before[k], v) for k, v in m.posterior.state_dict().items())  # Q does not
    ig, igdata = _fitted("infogan")
    with pytest.raises(CiganError, match="line_weight needs a discriminator of one-poke pairs: the infogan "
                                         "variant's judges single frames"):
        ig.fit_decoder(igdata, iterations=2, line_weight=1.0)
    with pytest.raises(CiganError, match="line_weight needs the lines' real ends"):
        fit_decoder(m, ab.encoder_, RopePairs(data.frames, data.pairs(1, moved_only=True)), 4,
                    DecoderConfig(iterations=1, line_weight=1.0))
