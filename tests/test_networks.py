"""Shapes and a backward pass for the Appendix B.1 networks (cigan.model.networks)."""

from __future__ import annotations

import pytest
import torch

from cigan.model.latent import BinaryLatent
from cigan.model.networks import Discriminator, Generator, Posterior

N, OBS, NOISE, CODE = 8, 3, 4, 4


def inputs() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    z = torch.randn(N, NOISE, generator=g)
    return z, torch.rand(N, CODE, generator=g), torch.rand(N, CODE, generator=g)


@pytest.mark.parametrize("residual", [False, True])
@pytest.mark.parametrize("tanh_output", [False, True])
def test_generator_shapes_and_backward(residual: bool, tanh_output: bool) -> None:
    G = Generator(obs_dim=OBS, noise_dim=NOISE, code_dim=CODE, residual=residual, tanh_output=tanh_output)
    z, s, s_next = inputs()
    o, o_next = G(z, s, s_next)
    assert o.shape == o_next.shape == (N, OBS)
    (o.sum() + o_next.sum()).backward()
    for p in G.parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all()
    assert all(p.grad.abs().sum() > 0 for p in G.parameters())
    if tanh_output:
        assert o.abs().max() <= 1
        if not residual:
            assert o_next.abs().max() <= 1


def test_generator_step_by_step_equals_forward() -> None:
    G = Generator(obs_dim=OBS, noise_dim=NOISE, code_dim=CODE, hidden=16)
    z, s, s_next = inputs()
    o, o_next = G(z, s, s_next)
    torch.testing.assert_close(G.first(z, s, s_next), o)
    torch.testing.assert_close(G.step(z, o, s, s_next), o_next)


def test_generator_residual_step_is_bounded_move() -> None:
    G = Generator(obs_dim=OBS, noise_dim=NOISE, code_dim=CODE, residual=True)
    z, s, s_next = inputs()
    o = torch.randn(N, OBS)
    assert (G.step(z, o, s, s_next) - o).abs().max() <= 0.5


def test_generator_detach_o_blocks_g2_gradient_into_g1() -> None:
    G = Generator(obs_dim=OBS, noise_dim=NOISE, code_dim=CODE)
    z, s, s_next = inputs()
    _, o_next = G(z, s, s_next, detach_o=True)
    o_next.sum().backward()
    assert all(p.grad is None for p in G.g1.parameters())
    assert all(p.grad is not None for p in G.g2.parameters())


def test_discriminator_shapes_and_backward() -> None:
    D = Discriminator(obs_dim=OBS)
    o, o_next = torch.randn(N, OBS, requires_grad=True), torch.randn(N, OBS)
    logits = D(o, o_next)
    assert logits.shape == (N,)
    torch.nn.functional.binary_cross_entropy_with_logits(logits, torch.ones(N)).backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in D.parameters())
    assert o.grad is not None and o.grad.abs().sum() > 0


def test_posterior_shapes_and_backward() -> None:
    latent = BinaryLatent(n_bits=CODE)
    Q = Posterior(obs_dim=OBS, out_dim=latent.posterior_param_dim)
    o, o_next = torch.randn(N, OBS), torch.randn(N, OBS)
    params, params_next = Q(o), Q(o_next)  # the disentangled posterior: one Q for o and o'
    assert params.shape == params_next.shape == (N, CODE)
    s = latent.sample_prior(N)
    loss = -(latent.posterior_log_prob(params, s) + latent.posterior_log_prob(params_next, s)).mean()
    loss.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in Q.parameters())


def test_constructors_are_keyword_only() -> None:
    with pytest.raises(TypeError):
        Generator(OBS, NOISE, CODE)  # type: ignore[misc]
    with pytest.raises(TypeError):
        Discriminator(OBS)  # type: ignore[misc]
    with pytest.raises(TypeError):
        Posterior(OBS, 4)  # type: ignore[misc]
