"""Networks for low-dimensional observations (Kurutach et al. 2018, Appendix B.1 and §4.4).

The generator, discriminator and posterior Q(s|o) are MLPs with two hidden layers of 100 units
(Appendix B.1). The generator has the sequential, observation-conditional form of §4.4:

    o = G1(z, s, s'),    o' = G2(z, o, s, s'),

so a plan s_1, ..., s_T can be decoded step by step (`Generator.first`, then `Generator.step`).

The paper does not name the activations; LeakyReLU(0.2) is our choice (the DCGAN default it uses for
images). The discriminator returns a logit, not a probability: use BCE-with-logits downstream.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["mlp", "Generator", "Discriminator", "Posterior"]

LEAKY_SLOPE = 0.2  # ours: the paper gives no activation for the 2D networks


def mlp(in_dim: int, hidden: int, out_dim: int, *, n_hidden: int = 2) -> nn.Sequential:
    """`n_hidden` hidden layers of `hidden` units with LeakyReLU(0.2), then a linear head."""
    layers: list[nn.Module] = []
    width = in_dim
    for _ in range(n_hidden):
        layers += [nn.Linear(width, hidden), nn.LeakyReLU(LEAKY_SLOPE)]
        width = hidden
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


class Generator(nn.Module):
    """Sequential generator G(z, s, s') -> (o, o') of §4.4.

    Args:
        obs_dim: size of one observation o.
        noise_dim: size of the noise z (4 in Appendix B.1).
        code_dim: size of one abstract state s (the latent system's `dim`).
        hidden: width of both hidden layers of G1 and G2 (100 in Appendix B.1).
        residual: if True, o' = o + 0.5 * tanh(G2 head) — ours, not the paper's; it helped in the
            tunnels experiment (shared/notes/tunnels-experiment.md), since a step is a small move.
        tanh_output: if True, bound the heads with tanh (observations live in [-1, 1]). Off by
            default because key dimensions may be rescaled or noised beyond that range. With
            `residual=True` only G1's head is affected.
    """

    def __init__(
        self,
        *,
        obs_dim: int,
        noise_dim: int,
        code_dim: int,
        hidden: int = 100,
        residual: bool = False,
        tanh_output: bool = False,
    ) -> None:
        super().__init__()
        self.obs_dim = obs_dim
        self.noise_dim = noise_dim
        self.code_dim = code_dim
        self.residual = residual
        self.tanh_output = tanh_output
        self.g1 = mlp(noise_dim + 2 * code_dim, hidden, obs_dim)
        self.g2 = mlp(noise_dim + obs_dim + 2 * code_dim, hidden, obs_dim)

    def first(self, z: Tensor, s: Tensor, s_next: Tensor) -> Tensor:
        """o = G1(z, s, s'): the first observation of a pair (or of a decoded plan)."""
        o = self.g1(torch.cat([z, s, s_next], dim=-1))
        return torch.tanh(o) if self.tanh_output else o

    def step(self, z: Tensor, o: Tensor, s: Tensor, s_next: Tensor) -> Tensor:
        """o' = G2(z, o, s, s'): the next observation, given the current one."""
        head = self.g2(torch.cat([z, o, s, s_next], dim=-1))
        if self.residual:
            return o + 0.5 * torch.tanh(head)
        return torch.tanh(head) if self.tanh_output else head

    def forward(
        self, z: Tensor, s: Tensor, s_next: Tensor, *, detach_o: bool = False
    ) -> tuple[Tensor, Tensor]:
        """(o, o') = G(z, s, s').

        `detach_o=True` stops G2's gradient from flowing back into G1 through o — one reading of
        the paper's "no autoregression on the autoregressive sub module" (Appendix B.1), which is
        ambiguous; the default trains G1 and G2 jointly.
        """
        o = self.first(z, s, s_next)
        o_next = self.step(z, o.detach() if detach_o else o, s, s_next)
        return o, o_next


class Discriminator(nn.Module):
    """D(o, o'): a logit that the pair is a real transition from the data (§3, eq. 2)."""

    def __init__(self, *, obs_dim: int, hidden: int = 100) -> None:
        super().__init__()
        self.obs_dim = obs_dim
        self.net = mlp(2 * obs_dim, hidden, 1)

    def forward(self, o: Tensor, o_next: Tensor) -> Tensor:
        """Logits of shape (n,)."""
        return self.net(torch.cat([o, o_next], dim=-1)).squeeze(-1)


class Posterior(nn.Module):
    """Q(s|o) on one observation (the disentangled posterior of §3: the same Q for o and o').

    Outputs `out_dim` = the latent system's `posterior_param_dim` parameters: logits for the
    discrete systems, mean and log-variance for the continuous one. No weights are shared with D
    (as in the released rope code).
    """

    def __init__(self, *, obs_dim: int, out_dim: int, hidden: int = 100) -> None:
        super().__init__()
        self.obs_dim = obs_dim
        self.out_dim = out_dim
        self.net = mlp(obs_dim, hidden, out_dim)

    def forward(self, o: Tensor) -> Tensor:
        return self.net(o)
