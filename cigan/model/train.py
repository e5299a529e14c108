"""The Causal InfoGAN training loop (paper §3–§4, Appendix A and B.1), in one visible function: `train`.

Each iteration has two steps:

1. D step: BCE-with-logits, real pairs (o, o') from the data → 1, generated pairs G(z, s, s') → 0.
2. G + Q + T step (one Adam optimiser):
   - the non-saturating GAN loss  -log σ(D(G(z, s, s')));
   - the mutual-information loss  -E[log Q(s|o) + log Q(s'|o')] on the generated pair — the variational lower
     bound of I(s, s'; o, o') with one Q applied to o and to o' (the disentangled posterior of §3);
   - L_cont (continuous latent, §4.3.3);
   - the self-consistency loss -log T(s*(o')|s*(o)) on real pairs, s* = hard Q labels (Appendix A).

with s ~ P(s) and s' ~ T(s'|s) reparametrised (so the GAN and MI losses train T). Variants: "infogan" draws s'
from the prior, independent of s (no T); "gan" also drops the MI term.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn
from tqdm import tqdm

from cigan.data import Dataset
from cigan.domains import PlanarDomain
from cigan.errors import CiganError
from cigan.model.config import TrainConfig
from cigan.model.latent import BinaryLatent, ContinuousLatent, LatentSystem, OneHotLatent
from cigan.model.networks import Discriminator, Generator, Posterior

__all__ = ["CausalInfoGANModel", "build_model", "train"]


class CausalInfoGANModel(nn.Module):
    """A trained (or freshly built) Causal InfoGAN: latent system (P, T), generator G, discriminator D and
    posterior Q, plus what is needed to rebuild it (config, domain name, obs_dim)."""

    def __init__(self, config: TrainConfig, *, domain_name: str, obs_dim: int, key_scale: float = 1.0) -> None:
        super().__init__()
        config.validate()
        self.config = config
        self.domain_name = domain_name
        self.obs_dim = obs_dim
        self.key_scale = key_scale
        if config.latent == "binary":
            self.latent: LatentSystem = BinaryLatent(config.n_bits, config.n_action_bits, config.transition_hidden)
        elif config.latent == "onehot":
            self.latent = OneHotLatent(config.n_states)
        else:
            self.latent = ContinuousLatent(config.code_dim, config.transition_hidden)
        self.generator = Generator(obs_dim=obs_dim, noise_dim=config.noise_dim, code_dim=self.latent.dim,
                                   hidden=config.hidden, residual=config.residual)
        self.discriminator = Discriminator(obs_dim=obs_dim, hidden=config.hidden)
        self.posterior = Posterior(obs_dim=obs_dim, out_dim=self.latent.posterior_param_dim, hidden=config.hidden)
        self.history: dict[str, list[float]] = {}
        """Losses recorded every `config.log_every` iterations (key "iteration" holds the x axis)."""
        self.train_time_s: float | None = None

    # ------------------------------------------------------------------ sampling
    def sample_codes(self, n: int, temperature: float, generator: torch.Generator | None = None
                     ) -> tuple[Tensor, Tensor]:
        """(s, s'): s ~ P(s) hard; s' ~ T(s'|s) relaxed (causal) or ~ P(s') relaxed, independent (infogan/gan)."""
        s = self.latent.sample_prior(n, generator)
        if self.config.variant == "causal":
            s_next = self.latent.sample_next(s, temperature, generator=generator)
        elif self.latent.discrete:
            s_next = self.latent.sample_prior(n, generator, temperature=temperature)
        else:
            s_next = self.latent.sample_prior(n, generator)
        return s, s_next

    def noise(self, n: int, generator: torch.Generator | None = None) -> Tensor:
        ref = next(self.parameters())
        return torch.randn(n, self.config.noise_dim, generator=generator, dtype=ref.dtype, device=ref.device)

    # ------------------------------------------------------------------ encoding
    @torch.no_grad()
    def posterior_params(self, obs: np.ndarray | Tensor) -> Tensor:
        obs = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        return self.posterior(obs)

    @torch.no_grad()
    def encode_codes(self, obs: np.ndarray | Tensor) -> Tensor:
        """s*(o) = argmax_s Q(s|o) as codes (n, dim); the Q mean for the continuous latent."""
        return self.latent.posterior_hard(self.posterior_params(obs))

    @torch.no_grad()
    def encode_index(self, obs: np.ndarray | Tensor) -> np.ndarray:
        """Discrete latents: the state index of s*(o), (n,) int."""
        if not self.latent.discrete:
            raise CiganError("encode_index needs a discrete latent (binary or onehot)")
        return self.latent.code_to_index(self.encode_codes(obs)).numpy().astype(np.int64)


def build_model(domain: PlanarDomain, config: TrainConfig) -> CausalInfoGANModel:
    """A freshly initialised model for `domain` (seeded with config.seed)."""
    torch.manual_seed(config.seed)
    return CausalInfoGANModel(config, domain_name=domain.name, obs_dim=domain.obs_dim, key_scale=domain.key_scale)


def _bce(logits: Tensor, target: float) -> Tensor:
    return F.binary_cross_entropy_with_logits(logits, torch.full_like(logits, target))


def _pair_mi_loss(latent: LatentSystem, params: Tensor, params_next: Tensor) -> Tensor:
    """-I(s; s') of the symmetrised joint P(s, s') = mean over the pairs of Q(s|o) Q(s'|o')ᵀ (IIC)."""
    codes = latent.state_codes()
    q, q_next = (torch.stack([latent.posterior_log_prob(p, c.expand(p.shape[0], -1)) for c in codes], -1)
                 .softmax(-1) for p in (params, params_next))  # (n, S) each
    joint = q.T @ q_next / q.shape[0]
    joint = ((joint + joint.T) / 2).clamp_min(1e-8)
    joint = joint / joint.sum()
    marg = joint.sum(1)
    return -(joint * (joint.log() - marg.log()[:, None] - marg.log()[None, :])).sum()


def train(domain: PlanarDomain, data: Dataset, config: TrainConfig | None = None, *, log_dir: str | Path | None = None,
          progress: bool = True) -> CausalInfoGANModel:
    """Train Causal InfoGAN (or the InfoGAN / GAN variant) on `data`'s training pairs. Seeded by config.seed."""
    config = (config or TrainConfig()).validate()
    if data.o.shape[1] != domain.obs_dim:
        raise CiganError(f"data has observations of size {data.o.shape[1]}, domain {domain.name!r} has {domain.obs_dim}")
    old_threads = torch.get_num_threads()
    torch.set_num_threads(config.num_threads)
    try:
        return _train(domain, data, config, log_dir, progress)
    finally:
        torch.set_num_threads(old_threads)


def _train(domain: PlanarDomain, data: Dataset, config: TrainConfig, log_dir, progress: bool) -> CausalInfoGANModel:
    model = build_model(domain, config)  # torch.manual_seed(config.seed) inside: the initialisation
    gen = torch.Generator().manual_seed(config.seed + 1)  # batches, noise, codes
    latent, G, D, Q = model.latent, model.generator, model.discriminator, model.posterior
    causal = config.variant == "causal"
    mi_weight = 0.0 if config.variant == "gan" else config.mi_weight
    sc_weight = config.self_consistency_weight if causal else 0.0

    betas = (config.beta1, 0.999)
    opt_d = torch.optim.Adam(D.parameters(), lr=config.lr_d, betas=betas)
    g_params = list(G.parameters()) + list(Q.parameters()) + (list(latent.parameters()) if causal else [])
    opt_g = torch.optim.Adam(g_params, lr=config.lr_g, betas=betas)

    real_o = torch.as_tensor(data.o, dtype=torch.float32)
    real_o_next = torch.as_tensor(data.o_next, dtype=torch.float32)
    n_pairs, n = len(real_o), config.batch
    key_std = config.key_noise_std * domain.key_scale if domain.key is not None else 0.0

    writer = None
    if log_dir is not None:
        from torch.utils.tensorboard import SummaryWriter
        writer = SummaryWriter(str(log_dir))

    history: dict[str, list[float]] = {k: [] for k in ("iteration", "loss_d", "loss_gan", "loss_mi", "loss_sc",
                                                       "loss_cont", "temperature")}
    acc = {k: 0.0 for k in history if k not in ("iteration", "temperature")}
    n_acc = 0
    t0 = time.perf_counter()
    bar = tqdm(range(config.iterations), desc=f"cigan {config.latent} on {domain.name}", disable=not progress,
               leave=False, mininterval=1.0)
    for it in bar:
        tau = config.temperature_at(it)

        # ---------------------------------------------------------------- real and generated pairs
        idx = torch.randint(n_pairs, (n,), generator=gen)
        o_real, o_next_real = real_o[idx], real_o_next[idx]
        if key_std > 0:  # noise on the key dimension (paper §6.1 / B.1)
            o_real = o_real.clone()
            o_next_real = o_next_real.clone()
            o_real[:, 2] += key_std * torch.randn(n, generator=gen)
            o_next_real[:, 2] += key_std * torch.randn(n, generator=gen)
        s, s_next = model.sample_codes(n, tau, gen)
        z = model.noise(n, gen)
        o_fake, o_next_fake = G(z, s, s_next)

        # ---------------------------------------------------------------- D step: BCE, real → 1, generated → 0
        loss_d = _bce(D(o_real, o_next_real), 1.0) + _bce(D(o_fake.detach(), o_next_fake.detach()), 0.0)
        opt_d.zero_grad(set_to_none=True)
        loss_d.backward()
        opt_d.step()

        # ---------------------------------------------------------------- G + T step: non-saturating GAN loss
        loss_gan = _bce(D(o_fake, o_next_fake), 1.0)

        # ---------------------------------------------------------------- mutual information (variational bound)
        # -E[log Q(s|o) + log Q(s'|o')] on the generated pair, one Q for both observations.
        loss_mi = -(latent.posterior_log_prob(Q(o_fake), s) + latent.posterior_log_prob(Q(o_next_fake), s_next)).mean()

        # ---------------------------------------------------------------- L_cont (continuous latent only)
        loss_cont = latent.regulariser(s) if causal else o_fake.new_zeros(())

        # ---------------------------------------------------------------- self-consistency on real pairs
        # -log T(s*(o')|s*(o)), s* = hard Q labels of the real observations (trains T, not Q).
        if sc_weight > 0 and config.soft_self_consistency and latent.discrete:
            codes = latent.state_codes()  # (S, dim)
            log_q, log_q_next = (torch.stack([latent.posterior_log_prob(p, c.expand_as(p)) for c in codes], -1)
                                 for p in (Q(o_real), Q(o_next_real)))  # (n, S) each
            log_t = latent.log_transition_matrix()  # (S, S)
            loss_sc = -((log_q.exp() @ log_t) * log_q_next.exp()).sum(-1).mean()
        elif sc_weight > 0:
            with torch.no_grad():
                s_star = latent.posterior_hard(Q(o_real))
                s_star_next = latent.posterior_hard(Q(o_next_real))
            loss_sc = -latent.log_prob_next(s_star, s_star_next).mean()
        else:
            loss_sc = o_fake.new_zeros(())

        # ---------------------------------------------------------------- IIC term on real pairs (trains Q)
        if config.real_mi_weight > 0 and latent.discrete:
            loss_real_mi = _pair_mi_loss(latent, Q(o_real), Q(o_next_real))
        else:
            loss_real_mi = o_fake.new_zeros(())

        loss_g = (loss_gan + mi_weight * loss_mi + config.cont_weight * loss_cont + sc_weight * loss_sc
                  + config.real_mi_weight * loss_real_mi)
        opt_g.zero_grad(set_to_none=True)
        loss_g.backward()
        opt_g.step()

        # ---------------------------------------------------------------- logging
        for k, v in (("loss_d", loss_d), ("loss_gan", loss_gan), ("loss_mi", loss_mi), ("loss_sc", loss_sc),
                     ("loss_cont", loss_cont)):
            acc[k] += float(v.detach())
        n_acc += 1
        if (it + 1) % config.log_every == 0 or it + 1 == config.iterations:
            history["iteration"].append(it + 1)
            history["temperature"].append(tau)
            for k in acc:
                history[k].append(acc[k] / n_acc)
                if writer is not None:
                    writer.add_scalar(f"loss/{k[5:]}", acc[k] / n_acc, it + 1)
            if writer is not None:
                writer.add_scalar("temperature", tau, it + 1)
            if progress:
                bar.set_postfix(d=f"{acc['loss_d'] / n_acc:.3f}", mi=f"{acc['loss_mi'] / n_acc:.3f}",
                                sc=f"{acc['loss_sc'] / n_acc:.3f}", refresh=False)
            acc = {k: 0.0 for k in acc}
            n_acc = 0
    bar.close()
    if writer is not None:
        writer.close()
    model.history = history
    model.train_time_s = time.perf_counter() - t0
    model.eval()
    return model
