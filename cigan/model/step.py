"""One training iteration of Causal InfoGAN for one model, in three parts shared by the loop of `cigan.model.train`
and the batched ensemble of `cigan.model.ensemble`:

1. `draw`: everything random in the iteration (the real batch, the codes' noise, z, instance noise, the coverage
   term's z), from the run's own generator, in one fixed order. Nothing below draws, so an ensemble can draw per
   member from each member's generator and run the rest batched (`torch.func.vmap`) with the same numbers.
2. `generate` and `what_d_sees`: the pairs of the iteration and D's inputs.
3. `loss_d` (the D step) and `losses_g` (the G + Q + T step), each a function of the model's parameters only.

The loss terms are those of the paper (§3–§4, Appendix A); `cigan.model.train`'s docstring lists them.
"""

from __future__ import annotations

from typing import Callable

import torch
import torch.nn.functional as F
from torch import Tensor

from cigan.model import augment
from cigan.model.config import TrainConfig
from cigan.names import LOSS_NAMES

__all__ = ["Sample", "bce", "draw", "generate", "what_d_sees", "loss_d", "losses_g", "LOSS_NAMES", "loss_weights"]

Sample = Callable[[Tensor, torch.Generator], tuple[Tensor, Tensor]]
"""sample(idx, gen) -> (o, o'): the real training pairs idx (n,), augmented with `gen` if need be."""


def bce(logits: Tensor, target: float) -> Tensor:
    return F.binary_cross_entropy_with_logits(logits, torch.full_like(logits, target))


def _pair_mi_loss(latent, params: Tensor, params_next: Tensor) -> Tensor:
    """-I(s; s') of the symmetrised joint P(s, s') = mean over the pairs of Q(s|o) Q(s'|o')ᵀ (IIC)."""
    q, q_next = latent.posterior_log_prob_all(params).softmax(-1), latent.posterior_log_prob_all(params_next).softmax(-1)
    joint = q.T @ q_next / q.shape[0]
    joint = ((joint + joint.T) / 2).clamp_min(1e-8)
    joint = joint / joint.sum()
    marg = joint.sum(1)
    return -(joint * (joint.log() - marg.log()[:, None] - marg.log()[None, :])).sum()


def single_frame(config: TrainConfig) -> bool:
    """Image baselines with a frame generator are single-frame models (the paper's DCGAN / InfoGAN): D sees (o, o)
    for a real frame and (g(z, s), g(z, s)) for a generated one. Pairs of unrelated codes would never pass as real
    pairs (TrainConfig.image_generator)."""
    return config.network == "dcgan" and config.image_generator == "frame" and config.variant != "causal"


def instance_noise_std(config: TrainConfig, it: int) -> float:
    """The instance noise on D's inputs at iteration `it`: annealed linearly to 0."""
    if config.instance_noise <= 0:
        return 0.0
    span = config.instance_noise_iterations or config.iterations
    return config.instance_noise * max(0.0, 1.0 - it / span)


def loss_weights(config: TrainConfig, latent) -> dict[str, float]:
    """The weight of each G-step term under this config and latent (0: the term is not computed)."""
    causal = config.variant == "causal"
    return {"mi": 0.0 if config.variant == "gan" else config.mi_weight,
            "sc": config.self_consistency_weight if causal else 0.0,
            "real_mi": config.real_mi_weight if latent.discrete else 0.0,
            "cont": config.cont_weight if causal else 0.0,
            "cover": config.coverage_weight if _covers(config, latent) else 0.0}


def _covers(config: TrainConfig, latent) -> bool:
    """Where the coverage term is defined: discrete 2D models (s* = Q's hard label), and image models whose Q is
    trained (Causal InfoGAN, InfoGAN; s* = Q's posterior mean, in the prior's box): there it is a reconstruction
    of the real frames through Q, which is what ties G's range to the real ropes (`rope_config`)."""
    if config.network == "mlp":
        return latent.discrete
    return config.variant != "gan"


def draw(model, sample: Sample, n_pairs: int, config: TrainConfig, it: int, tau: float,
         gen: torch.Generator) -> dict:
    """Iteration `it`'s random draws from `gen`, in this order: the batch's indices and augmentation, the codes'
    noise, z, instance noise (4 tensors, when on), the coverage term's z (when on), D's augmentation (when on)."""
    n = config.batch
    o_real, o_next_real = sample(torch.randint(n_pairs, (n,), generator=gen), gen)
    out = {"o_real": o_real, "o_next_real": o_next_real, **model.code_draws(n, tau, gen), "z": model.noise(n, gen)}
    if instance_noise_std(config, it) > 0:  # the shape of every input of D (real and generated ones alike)
        out["d_noise"] = tuple(torch.randn(o_real.shape, generator=gen, dtype=o_real.dtype) for _ in range(4))
    if loss_weights(config, model.latent)["cover"] > 0:
        out["z_cover"] = model.noise(n * config.coverage_samples, gen)
    if config.augment_translation > 0 or config.augment_cutout > 0:  # last, so runs without it draw as before
        out["d_augment"] = augment.draws(n, o_real.shape[-1], config.augment_translation, config.augment_cutout, gen)
    return out


def generate(model, draws: dict, tau: float, config: TrainConfig) -> dict:
    """The iteration's real and generated pairs (and codes): s ~ P(s), s' ~ T(s'|s) reparametrised, (o, o') = G(z, s, s')."""
    s, s_next = model.codes_from_draws(draws, tau)
    o_real, o_next_real = draws["o_real"], draws["o_next_real"]
    if single_frame(config):
        s_next, o_next_real = s, o_real
        o_fake = o_next_fake = model.generator.frames(draws["z"], s)
    else:
        o_fake, o_next_fake = model.generator(draws["z"], s, s_next)
    return {"s": s, "s_next": s_next, "o_real": o_real, "o_next_real": o_next_real, "o_fake": o_fake,
            "o_next_fake": o_next_fake}


def what_d_sees(pairs: dict, draws: dict, std: float, config: TrainConfig) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """(real o, real o', generated o, generated o') as D sees them: augmented (`cigan.model.augment`, when the
    config asks for it: each pair shifted and cut out alike), then with the same instance noise level on each."""
    x = (pairs["o_real"], pairs["o_next_real"], pairs["o_fake"], pairs["o_next_fake"])
    if "d_augment" in draws:
        t, c = config.augment_translation, config.augment_cutout
        x = (*augment.apply(x[0], x[1], draws["d_augment"], 0, t, c), *augment.apply(x[2], x[3], draws["d_augment"], 1, t, c))
    if std > 0:
        return tuple(v + std * eps for v, eps in zip(x, draws["d_noise"]))
    return x


def loss_d(model, seen: tuple[Tensor, Tensor, Tensor, Tensor], config: TrainConfig, bce=bce) -> Tensor:
    """D step: BCE, real → 1 (or the smoothed label), generated → 0. `bce(logits, target)`: the ensemble's own."""
    D = model.discriminator
    d_real, d_real_next, d_fake, d_fake_next = seen
    n = d_real.shape[0]
    if config.network == "dcgan":  # batch norm: pure real and generated batches, as DCGAN and the released
        # rope code. One mixed batch here vs a generated-only batch in the G step normalise differently, and D
        # then called every generated-only batch real (loss_d ≈ 0 and loss_gan ≈ 0.01: G got no signal).
        logits = torch.cat([D(d_real, d_real_next), D(d_fake.detach(), d_fake_next.detach())])
    else:
        logits = D(torch.cat([d_real, d_fake.detach()]), torch.cat([d_real_next, d_fake_next.detach()]))
    return bce(logits[:n], config.real_label) + bce(logits[n:], 0.0)


def losses_g(model, pairs: dict, seen: tuple, draws: dict, config: TrainConfig, bce=bce) -> tuple[Tensor, Tensor]:
    """G + Q + T step: (the weighted loss, its six terms stacked in LOSS_NAMES[1:]'s order)."""
    latent, G, Q = model.latent, model.generator, model.posterior
    w = loss_weights(config, latent)
    s, s_next, o_fake, o_next_fake = pairs["s"], pairs["s_next"], pairs["o_fake"], pairs["o_next_fake"]
    o_real, o_next_real = pairs["o_real"], pairs["o_next_real"]
    n = o_fake.shape[0]

    # ---------------------------------------------------------------- non-saturating GAN loss
    loss_gan = bce(model.discriminator(seen[2], seen[3]), 1.0)

    # ---------------------------------------------------------------- mutual information (variational bound)
    # -E[log Q(s|o) + log Q(s'|o')] on the generated pair, one Q for both observations (one batched pass).
    if single_frame(config):  # o' = o and s' = s: one pass, the term counted twice
        loss_mi = -2 * latent.posterior_log_prob(Q(o_fake), s).mean()
    else:
        q_fake = Q(torch.cat([o_fake, o_next_fake]))
        loss_mi = -(latent.posterior_log_prob(q_fake[:n], s) + latent.posterior_log_prob(q_fake[n:], s_next)).mean()

    # ---------------------------------------------------------------- L_cont (continuous latent only)
    if w["cont"] > 0 and not latent.discrete:
        loss_cont = latent.regulariser(s, squared=config.cont_squared)
    else:
        loss_cont = o_fake.new_zeros(())

    # ---------------------------------------------------------------- Q on the real pairs
    # (image models use only the first frame of each real pair for the coverage term: every frame is the first
    # of some pair, and a second pass through G and Q would cost a third of an iteration)
    frame_cover = (config.network == "dcgan" and config.image_generator == "frame" and w["sc"] == 0
                   and w["real_mi"] == 0)
    if frame_cover and w["cover"] > 0:
        q_real = Q(o_real)
    elif w["sc"] > 0 or w["real_mi"] > 0 or w["cover"] > 0:
        q_real = Q(torch.cat([o_real, o_next_real]))
    else:
        q_real = None

    # ---------------------------------------------------------------- self-consistency on real pairs
    # -log T(s*(o')|s*(o)), s* = hard Q labels of the real observations (trains T, not Q).
    if w["sc"] > 0 and config.soft_self_consistency and latent.discrete:
        q_all = latent.posterior_log_prob_all(q_real).exp()  # (2n, S)
        loss_sc = -((q_all[:n] @ latent.log_transition_matrix()) * q_all[n:]).sum(-1).mean()
    elif w["sc"] > 0:
        s_star = latent.posterior_hard(q_real.detach())
        loss_sc = -latent.log_prob_next(s_star[:n], s_star[n:]).mean()
    else:
        loss_sc = o_fake.new_zeros(())

    # ---------------------------------------------------------------- IIC term on real pairs (trains Q)
    loss_real_mi = _pair_mi_loss(latent, q_real[:n], q_real[n:]) if w["real_mi"] > 0 else o_fake.new_zeros(())

    # ---------------------------------------------------------------- coverage (IMLE) on real pairs
    # each real pair pulls the nearest of K pairs generated for its own states s*(o), s*(o')
    if w["cover"] > 0:
        k = config.coverage_samples
        trains_q = config.coverage_trains_q and config.network == "dcgan"
        s_star = latent.posterior_hard(q_real if trains_q else q_real.detach())
        if not latent.discrete:  # Q's mean may leave the prior's support; G was never trained there
            s_star = s_star.clamp(-1.0, 1.0)
        if frame_cover:  # the first frame of each pair, from its own code
            c = G.frames(draws["z_cover"], s_star[:n].repeat_interleave(k, 0))
            dist = (c - o_real.repeat_interleave(k, 0)).flatten(1).norm(dim=1).view(n, k)
        else:
            c_o, c_next = G(draws["z_cover"], s_star[:n].repeat_interleave(k, 0), s_star[n:].repeat_interleave(k, 0))
            real_pair = torch.cat([o_real, o_next_real], 1).repeat_interleave(k, 0)
            dist = (torch.cat([c_o, c_next], 1) - real_pair).flatten(1).norm(dim=1).view(n, k)
        loss_cover = dist.min(1).values.mean()
    else:
        loss_cover = o_fake.new_zeros(())

    loss_g = (loss_gan + w["mi"] * loss_mi + w["cont"] * loss_cont + w["sc"] * loss_sc
              + w["real_mi"] * loss_real_mi + w["cover"] * loss_cover)
    return loss_g, torch.stack([loss_gan, loss_mi, loss_sc, loss_real_mi, loss_cont, loss_cover])
