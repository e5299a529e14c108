"""Shapes and math of the latent planning systems (cigan.model.latent)."""

from __future__ import annotations

import itertools
import math

import pytest
import torch
import torch.nn.functional as F

from cigan.model.latent import BinaryLatent, ContinuousLatent, DiscreteLatent, LatentSystem, OneHotLatent

N_BATCH = 6


def make_systems() -> list[LatentSystem]:
    torch.manual_seed(0)
    return [
        OneHotLatent(5),
        OneHotLatent(5, straight_through=True),
        BinaryLatent(n_bits=4, n_action_bits=3, hidden=10),
        BinaryLatent(n_bits=3, n_action_bits=2, hidden=10, straight_through=True),
        ContinuousLatent(dim=7, hidden=64),
        ContinuousLatent(dim=3, hidden=16, min_log_var=-6.0, max_log_var=-2.0),
    ]


SYSTEMS = make_systems()
DISCRETE = [m for m in SYSTEMS if isinstance(m, DiscreteLatent)]
IDS = [f"{type(m).__name__}-{i}" for i, m in enumerate(SYSTEMS)]
DISCRETE_IDS = [i for i, m in zip(IDS, SYSTEMS) if isinstance(m, DiscreteLatent)]


@pytest.mark.parametrize("system", SYSTEMS, ids=IDS)
def test_shapes(system: LatentSystem) -> None:
    s = system.sample_prior(N_BATCH, torch.Generator().manual_seed(1))
    assert s.shape == (N_BATCH, system.dim)
    assert system.sample_prior(N_BATCH, temperature=0.5).shape == (N_BATCH, system.dim)
    s_next = system.sample_next(s, 0.5)
    assert s_next.shape == (N_BATCH, system.dim)
    assert system.log_prob_next(s, s_next).shape == (N_BATCH,)
    assert system.prior_log_prob(s).shape == (N_BATCH,)
    assert system.next_entropy(s).shape == (N_BATCH,)
    params = torch.randn(N_BATCH, system.posterior_param_dim)
    hard = system.posterior_hard(params)
    assert hard.shape == (N_BATCH, system.dim)
    assert system.posterior_log_prob(params, hard).shape == (N_BATCH,)
    assert system.regulariser(s).shape == ()
    assert system.discrete == isinstance(system, DiscreteLatent)


def test_sample_prior_is_seeded() -> None:
    for system in SYSTEMS:
        a = system.sample_prior(8, torch.Generator().manual_seed(3))
        b = system.sample_prior(8, torch.Generator().manual_seed(3))
        assert torch.equal(a, b)


@pytest.mark.parametrize("system", DISCRETE, ids=DISCRETE_IDS)
def test_discrete_prior_is_hard_and_valid(system: DiscreteLatent) -> None:
    s = system.sample_prior(200)
    assert torch.all((s == 0) | (s == 1))
    if isinstance(system, OneHotLatent):
        assert torch.all(s.sum(-1) == 1)
    assert torch.all(system.prior_log_prob(s) == -math.log(system.num_states))


@pytest.mark.parametrize("system", DISCRETE, ids=DISCRETE_IDS)
def test_transition_matrix_is_row_stochastic(system: DiscreteLatent) -> None:
    T = system.transition_matrix()
    assert T.shape == (system.num_states, system.num_states)
    assert torch.all(T >= 0)
    torch.testing.assert_close(T.sum(-1), torch.ones(system.num_states))


@pytest.mark.parametrize("system", DISCRETE, ids=DISCRETE_IDS)
def test_transition_matrix_matches_log_prob_next(system: DiscreteLatent) -> None:
    codes = system.state_codes()
    S = system.num_states
    s = codes.repeat_interleave(S, dim=0)
    s_next = codes.repeat(S, 1)
    expected = system.log_prob_next(s, s_next).reshape(S, S)
    torch.testing.assert_close(system.log_transition_matrix(), expected)


@pytest.mark.parametrize("system", DISCRETE, ids=DISCRETE_IDS)
def test_code_index_round_trip(system: DiscreteLatent) -> None:
    codes = system.state_codes()
    assert codes.shape == (system.num_states, system.dim)
    assert torch.equal(system.code_to_index(codes), torch.arange(system.num_states))
    assert system.code_to_index(codes).dtype == torch.long


@pytest.mark.parametrize("system", DISCRETE, ids=DISCRETE_IDS)
def test_discrete_next_entropy_is_exact(system: DiscreteLatent) -> None:
    T = system.transition_matrix()
    expected = -(T * T.log()).sum(-1)
    torch.testing.assert_close(system.next_entropy(system.state_codes()), expected)


def test_binary_marginal_matches_brute_force_over_actions() -> None:
    torch.manual_seed(2)
    system = BinaryLatent(n_bits=4, n_action_bits=3, hidden=10)
    s = system.sample_prior(5)
    s_next = system.sample_prior(5)
    got = system.log_prob_next(s, s_next)
    for row in range(5):
        total = 0.0
        for bits in itertools.product([0.0, 1.0], repeat=3):
            a = torch.tensor(bits)
            p1 = torch.sigmoid(system.mlp(torch.cat([s[row], a])))
            lik = 1.0
            for i in range(4):
                lik = lik * (p1[i] if s_next[row, i] == 1 else 1 - p1[i])
            total = total + lik / 8.0
        torch.testing.assert_close(got[row], torch.log(total))


def test_binary_codes_are_msb_first() -> None:
    codes = BinaryLatent(n_bits=3).state_codes()
    torch.testing.assert_close(codes[1], torch.tensor([0.0, 0.0, 1.0]))
    torch.testing.assert_close(codes[6], torch.tensor([1.0, 1.0, 0.0]))


def test_binary_posterior() -> None:
    system = BinaryLatent(n_bits=4)
    logits = torch.randn(N_BATCH, 4)
    hard = system.posterior_hard(logits)
    torch.testing.assert_close(hard, (torch.sigmoid(logits) > 0.5).float())
    expected = -F.binary_cross_entropy_with_logits(logits, hard, reduction="none").sum(-1)
    torch.testing.assert_close(system.posterior_log_prob(logits, hard), expected)


def test_one_hot_log_prob_is_log_softmax_of_theta_rows() -> None:
    system = OneHotLatent(6)
    with torch.no_grad():
        system.theta.normal_()
    codes = system.state_codes()
    i = torch.tensor([0, 3, 5, 2])
    j = torch.tensor([1, 3, 0, 4])
    got = system.log_prob_next(codes[i], codes[j])
    torch.testing.assert_close(got, F.log_softmax(system.theta, dim=-1)[i, j])
    torch.testing.assert_close(system.transition_matrix(), F.softmax(system.theta, dim=-1))


def test_one_hot_posterior() -> None:
    system = OneHotLatent(5)
    logits = torch.randn(N_BATCH, 5)
    hard = system.posterior_hard(logits)
    assert torch.equal(system.code_to_index(hard), logits.argmax(-1))
    expected = F.log_softmax(logits, -1).gather(1, logits.argmax(-1, keepdim=True)).squeeze(1)
    torch.testing.assert_close(system.posterior_log_prob(logits, hard), expected)


def test_one_hot_samples_are_on_the_simplex() -> None:
    soft = OneHotLatent(5).sample_next(OneHotLatent(5).sample_prior(50), 0.5)
    assert torch.all(soft >= 0)
    torch.testing.assert_close(soft.sum(-1), torch.ones(50))
    hard = OneHotLatent(5, straight_through=True).sample_next(torch.eye(5), 0.5)
    assert torch.all((hard == 0) | (hard == 1))


def test_continuous_log_prob_matches_torch_normal() -> None:
    torch.manual_seed(4)
    system = ContinuousLatent(dim=7)
    s = system.sample_prior(N_BATCH)
    s_next = system.sample_next(s)
    std = system.variance(s).sqrt()
    expected = torch.distributions.Normal(s, std).log_prob(s_next).sum(-1)
    torch.testing.assert_close(system.log_prob_next(s, s_next), expected)
    expected_entropy = torch.distributions.Normal(s, std).entropy().sum(-1)
    torch.testing.assert_close(system.next_entropy(s), expected_entropy)
    params = torch.randn(N_BATCH, 14)
    mean, log_var = params.chunk(2, -1)
    expected_q = torch.distributions.Normal(mean, (0.5 * log_var).exp()).log_prob(s).sum(-1)
    torch.testing.assert_close(system.posterior_log_prob(params, s), expected_q)
    torch.testing.assert_close(system.posterior_hard(params), mean)
    # a fixed posterior variance ignores Q's log-variance output (InfoGAN's fixed-std posterior)
    fixed = ContinuousLatent(dim=7, posterior_log_var=math.log(0.1))
    expected_fixed = torch.distributions.Normal(mean, math.sqrt(0.1)).log_prob(s).sum(-1)
    torch.testing.assert_close(fixed.posterior_log_prob(params, s), expected_fixed)


def test_continuous_prior_and_regulariser() -> None:
    system = ContinuousLatent(dim=3)
    s = system.sample_prior(1000)
    assert s.min() >= -1 and s.max() <= 1 and s.min() < -0.9 and s.max() > 0.9
    torch.testing.assert_close(system.prior_log_prob(s), torch.full((1000,), -3 * math.log(2.0)))
    assert system.prior_log_prob(torch.tensor([[1.5, 0.0, 0.0]])).item() == -math.inf
    var = system.variance(s)
    torch.testing.assert_close(system.regulariser(s), var.norm(dim=-1).mean())
    torch.testing.assert_close(system.regulariser(s, squared=True), (var**2).sum(-1).mean())


@pytest.mark.parametrize(("lo", "hi"), [(-6.0, -2.0), (-3.0, None), (None, -3.0), (-4.0, -4.0)])
def test_continuous_log_var_bounds(lo: float | None, hi: float | None) -> None:
    system = ContinuousLatent(dim=3, hidden=8, min_log_var=lo, max_log_var=hi)
    with torch.no_grad():
        system.mlp[-1].bias.fill_(50.0 if hi is None else -50.0)
    log_var = system.log_var(torch.rand(20, 3) * 2 - 1)
    if lo is not None:
        assert torch.all(log_var >= lo - 1e-5)
    if hi is not None:
        assert torch.all(log_var <= hi + 1e-5)
    with pytest.raises(ValueError):
        ContinuousLatent(dim=3, min_log_var=0.0, max_log_var=-1.0)


@pytest.mark.parametrize("system", SYSTEMS, ids=IDS)
def test_gradients_flow_through_relaxed_samples(system: LatentSystem) -> None:
    s = system.sample_prior(32, temperature=0.5).requires_grad_(True)
    s_next = system.sample_next(s, 0.5, generator=torch.Generator().manual_seed(5))
    # a random weighting: a Gumbel-softmax sample always sums to 1, so .sum() has zero gradient
    weights = torch.randn(s_next.shape, generator=torch.Generator().manual_seed(6))
    system.zero_grad()
    (s_next * weights).sum().backward()
    grads = [p.grad for p in system.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert sum(g.abs().sum() for g in grads) > 0
    assert s.grad is not None and torch.isfinite(s.grad).all() and s.grad.abs().sum() > 0


@pytest.mark.parametrize("system", SYSTEMS, ids=IDS)
def test_gradients_flow_through_log_prob_and_entropy(system: LatentSystem) -> None:
    s = system.sample_prior(16)
    s_next = system.sample_prior(16) if system.discrete else system.sample_next(s).detach()
    system.zero_grad()
    (system.log_prob_next(s, s_next).sum() + system.next_entropy(s).sum() + system.regulariser(s)).backward()
    grads = [p.grad for p in system.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert sum(g.abs().sum() for g in grads) > 0


def test_binary_relaxed_prior_is_in_unit_box() -> None:
    s = BinaryLatent(n_bits=4).sample_prior(100, temperature=0.5)
    assert torch.all((s > 0) & (s < 1))
