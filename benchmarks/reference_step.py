"""The plain reference for the training benchmark: Causal InfoGAN's 2D training step as a user would write it from
the paper in straightforward PyTorch — one model, each loss on its own batch (D on the real and the generated pairs
separately, Q on o and on o' separately, T marginalised over the actions by a loop), stock Adam (default options).

The same networks and loss terms as `cigan.model.train` with the default TrainConfig (binary latent, 4 + 3 bits,
non-saturating GAN loss, mutual information, self-consistency, our IIC term on real pairs), so an iteration here
is the same work. Used only by `benchmarks/run.py`, which reports `cigan`'s iterations per second as a ratio to
this one's, measured in the same run.
"""

from __future__ import annotations

import itertools
import math

import torch
import torch.nn.functional as F
from torch import nn

N_BITS, N_ACTION_BITS, NOISE, HIDDEN, BATCH = 4, 3, 4, 100, 128


def mlp(i: int, h: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), nn.LeakyReLU(0.2), nn.Linear(h, h), nn.LeakyReLU(0.2), nn.Linear(h, o))


class Reference:
    def __init__(self, o: torch.Tensor, o_next: torch.Tensor, seed: int = 0) -> None:
        torch.manual_seed(seed)
        d = o.shape[1]
        self.o, self.o_next = o, o_next
        self.g1 = mlp(NOISE + 2 * N_BITS, HIDDEN, d)
        self.g2 = mlp(NOISE + d + 2 * N_BITS, HIDDEN, d)
        self.d = mlp(2 * d, HIDDEN, 1)
        self.q = mlp(d, HIDDEN, N_BITS)
        self.t = mlp(N_BITS + N_ACTION_BITS, 10, N_BITS)
        self.opt_d = torch.optim.Adam(self.d.parameters(), lr=1e-3, betas=(0.5, 0.999))
        g_params = [*self.g1.parameters(), *self.g2.parameters(), *self.q.parameters(), *self.t.parameters()]
        self.opt_g = torch.optim.Adam(g_params, lr=3e-4, betas=(0.5, 0.999))
        self.actions = torch.tensor(list(itertools.product([0.0, 1.0], repeat=N_ACTION_BITS)))
        self.codes = torch.tensor(list(itertools.product([0.0, 1.0], repeat=N_BITS)))

    def log_t(self, s: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        """log T(s'|s) = log mean over the actions of Π Bern(s'_i; σ(T(s, a)_i)), one action at a time."""
        terms = []
        for a in self.actions:
            logits = self.t(torch.cat([s, a.expand(len(s), -1)], 1))
            terms.append(-F.binary_cross_entropy_with_logits(logits, s_next, reduction="none").sum(1))
        return torch.logsumexp(torch.stack(terms, 1), 1) - math.log(len(self.actions))

    def step(self, tau: float) -> None:
        n = BATCH
        idx = torch.randint(len(self.o), (n,))
        o, o_next = self.o[idx], self.o_next[idx]
        s = torch.bernoulli(torch.full((n, N_BITS), 0.5))
        a = torch.bernoulli(torch.full((n, N_ACTION_BITS), 0.5))
        u = torch.rand(n, N_BITS).clamp(1e-6, 1 - 1e-6)
        s_next = torch.sigmoid((self.t(torch.cat([s, a], 1)) + u.log() - (-u).log1p()) / tau)
        z = torch.randn(n, NOISE)
        fake = self.g1(torch.cat([z, s, s_next], 1))
        fake_next = fake + 0.5 * torch.tanh(self.g2(torch.cat([z, fake, s, s_next], 1)))

        # D step
        real_logits = self.d(torch.cat([o, o_next], 1))
        fake_logits = self.d(torch.cat([fake, fake_next], 1).detach())
        loss_d = (F.binary_cross_entropy_with_logits(real_logits, torch.ones_like(real_logits))
                  + F.binary_cross_entropy_with_logits(fake_logits, torch.zeros_like(fake_logits)))
        self.opt_d.zero_grad()
        loss_d.backward()
        self.opt_d.step()

        # G + Q + T step
        logits = self.d(torch.cat([fake, fake_next], 1))
        loss_gan = F.binary_cross_entropy_with_logits(logits, torch.ones_like(logits))
        loss_mi = (F.binary_cross_entropy_with_logits(self.q(fake), s, reduction="none").sum(1)
                   + F.binary_cross_entropy_with_logits(self.q(fake_next), s_next, reduction="none").sum(1)).mean()
        q_o, q_next = self.q(o), self.q(o_next)
        loss_sc = -self.log_t((q_o > 0).float().detach(), (q_next > 0).float().detach()).mean()
        # IIC on real pairs: -I(s; s') of the batch's joint of Q(s|o) Q(s'|o')
        p = torch.stack([-F.binary_cross_entropy_with_logits(q_o, c.expand(n, -1), reduction="none").sum(1)
                         for c in self.codes], 1).softmax(1)
        p_next = torch.stack([-F.binary_cross_entropy_with_logits(q_next, c.expand(n, -1), reduction="none").sum(1)
                              for c in self.codes], 1).softmax(1)
        joint = p.T @ p_next / n
        joint = ((joint + joint.T) / 2).clamp_min(1e-8)
        joint = joint / joint.sum()
        marg = joint.sum(1)
        loss_iic = -(joint * (joint.log() - marg.log()[:, None] - marg.log()[None, :])).sum()
        self.opt_g.zero_grad()
        (loss_gan + loss_mi + loss_sc + loss_iic).backward()
        self.opt_g.step()
