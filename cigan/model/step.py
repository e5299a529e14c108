"""One training iteration of Causal InfoGAN for one model, in three parts shared by the loop of `cigan.model.train`
and the batched ensemble of `cigan.model.ensemble`:

1. `draw`: everything random in the iteration (the real batch, the codes' noise, z, instance noise, the coverage
   term's z), from the run's own generator, in one fixed order. Nothing below draws, so an ensemble can draw per
   member from each member's generator and run the rest batched with the same numbers.
2. `generate` and `what_d_sees`: the pairs of the iteration and D's inputs.
3. `loss_d` (the D step) and `losses_g` (the G + Q + T step), each a function of the model's parameters only.

Parts 2 and 3 also take an ensemble's stacked model (`cigan.model.ensemble`): every tensor then has one leading
member axis, (E, n, ...) for (n, ...), rows are concatenated and sliced along the axis after it, and each loss is
a mean over its own member's rows, (E,) for (). `_lead` tells the two apart by the observations' rank, so one
model's ops are exactly the ops they were.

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

__all__ = ["Sample", "bce", "hinge", "draw", "generate", "what_d_sees", "loss_d", "losses_g", "LOSS_NAMES",
           "loss_weights"]

Sample = Callable[[Tensor, torch.Generator], tuple[Tensor, Tensor]]
"""sample(idx, gen) -> (o, o'): the real training pairs idx (n,), augmented with `gen` if need be."""


def bce(logits: Tensor, target: float) -> Tensor:
    """The mean BCE-with-logits of logits (n,) against `target`; (E,) for an ensemble's (E, n), member by member
    (one call over (E, n) with a per-row mean would round its gradient differently from one model's call)."""
    if logits.dim() > 1:
        return torch.stack([bce(row, target) for row in logits])
    return F.binary_cross_entropy_with_logits(logits, torch.full_like(logits, target))


def hinge(logits: Tensor, sign: float) -> Tensor:
    """The mean hinge loss of D's logits (n,): relu(1 - logits) for reals (sign +1), relu(1 + logits) for generated
    ones (sign -1); (E,) for an ensemble's (E, n)."""
    return F.relu(1.0 - sign * logits).mean(-1)


def _lead(config: TrainConfig, o: Tensor) -> int:
    """1 for an ensemble's stacked batch (a leading member axis), else 0: one observation is a vector for the MLP
    networks, a (C, H, W) image for the DCGAN ones."""
    return o.dim() - (2 if config.network == "mlp" else 4)


def _pair_mi_loss(latent, params: Tensor, params_next: Tensor) -> Tensor:
    """-I(s; s') of the symmetrised joint P(s, s') = mean over the pairs of Q(s|o) Q(s'|o')ᵀ (IIC); params (..., n, p)."""
    q, q_next = latent.posterior_log_prob_all(params).softmax(-1), latent.posterior_log_prob_all(params_next).softmax(-1)
    joint = q.mT @ q_next / q.shape[-2]
    joint = ((joint + joint.mT) / 2).clamp_min(1e-8)
    joint = joint / joint.sum((-2, -1), keepdim=True)
    marg = joint.sum(-1)
    return -(joint * (joint.log() - marg.log()[..., :, None] - marg.log()[..., None, :])).sum((-2, -1))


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


def loss_d(model, seen: tuple[Tensor, Tensor, Tensor, Tensor], config: TrainConfig) -> Tensor:
    """D step: BCE, real → 1 (or the smoothed label), generated → 0; or the hinge loss (`config.gan_loss`)."""
    D = model.discriminator
    d_real, d_real_next, d_fake, d_fake_next = seen
    lead = _lead(config, d_real)
    n = d_real.shape[lead]
    if config.network == "dcgan":  # batch norm: pure real and generated batches, as DCGAN and the released
        # rope code. One mixed batch here vs a generated-only batch in the G step normalise differently, and D
        # then called every generated-only batch real (loss_d ≈ 0 and loss_gan ≈ 0.01: G got no signal).
        logits = torch.cat([D(d_real, d_real_next), D(d_fake.detach(), d_fake_next.detach())])
    else:
        logits = D(torch.cat([d_real, d_fake.detach()], lead), torch.cat([d_real_next, d_fake_next.detach()], lead))
    if config.gan_loss == "hinge":
        return hinge(logits[..., :n], 1.0) + hinge(logits[..., n:], -1.0)
    return bce(logits[..., :n], config.real_label) + bce(logits[..., n:], 0.0)


def losses_g(model, pairs: dict, seen: tuple, draws: dict, config: TrainConfig) -> tuple[Tensor, Tensor]:
    """G + Q + T step: (the weighted loss, its six terms stacked in LOSS_NAMES[1:]'s order)."""
    latent, G, Q = model.latent, model.generator, model.posterior
    w = loss_weights(config, latent)
    s, s_next, o_fake, o_next_fake = pairs["s"], pairs["s_next"], pairs["o_fake"], pairs["o_next_fake"]
    o_real, o_next_real = pairs["o_real"], pairs["o_next_real"]
    lead = _lead(config, o_fake)
    n = o_fake.shape[lead]
    zero = o_fake.new_zeros(o_fake.shape[:lead])  # an absent term: () for one model, (E,) for an ensemble

    def first(x: Tensor) -> Tensor:  # the first n rows (o's), of 2n rows (o's, then o''s)
        return x.narrow(lead, 0, n)

    def second(x: Tensor) -> Tensor:
        return x.narrow(lead, n, n)

    # ---------------------------------------------------------------- non-saturating GAN loss (or the hinge's G)
    fake_logits = model.discriminator(seen[2], seen[3])
    loss_gan = -fake_logits.mean(-1) if config.gan_loss == "hinge" else bce(fake_logits, 1.0)

    # ---------------------------------------------------------------- mutual information (variational bound)
    # -E[log Q(s|o) + log Q(s'|o')] on the generated pair, one Q for both observations (one batched pass).
    if single_frame(config):  # o' = o and s' = s: one pass, the term counted twice
        loss_mi = -2 * latent.posterior_log_prob(Q(o_fake), s).mean(-1)
    else:
        q_fake = Q(torch.cat([o_fake, o_next_fake], lead))
        loss_mi = -(latent.posterior_log_prob(first(q_fake), s)
                    + latent.posterior_log_prob(second(q_fake), s_next)).mean(-1)

    # ---------------------------------------------------------------- L_cont (continuous latent only)
    if w["cont"] > 0 and not latent.discrete:
        loss_cont = latent.regulariser(s, squared=config.cont_squared)
    else:
        loss_cont = zero

    # ---------------------------------------------------------------- Q on the real pairs
    # (image models use only the first frame of each real pair for the coverage term: every frame is the first
    # of some pair, and a second pass through G and Q would cost a third of an iteration)
    frame_cover = (config.network == "dcgan" and config.image_generator == "frame" and w["sc"] == 0
                   and w["real_mi"] == 0)
    if frame_cover and w["cover"] > 0:
        q_real = Q(o_real)
    elif w["sc"] > 0 or w["real_mi"] > 0 or w["cover"] > 0:
        q_real = Q(torch.cat([o_real, o_next_real], lead))
    else:
        q_real = None

    # ---------------------------------------------------------------- self-consistency on real pairs
    # -log T(s*(o')|s*(o)), s* = hard Q labels of the real observations (trains T, not Q).
    if w["sc"] > 0 and config.soft_self_consistency and latent.discrete:
        q_all = latent.posterior_log_prob_all(q_real).exp()  # (2n, S)
        loss_sc = -((first(q_all) @ latent.log_transition_matrix()) * second(q_all)).sum(-1).mean(-1)
    elif w["sc"] > 0:
        s_star = latent.posterior_hard(q_real.detach())
        loss_sc = -latent.log_prob_next(first(s_star), second(s_star)).mean(-1)
    else:
        loss_sc = zero

    # ---------------------------------------------------------------- IIC term on real pairs (trains Q)
    loss_real_mi = _pair_mi_loss(latent, first(q_real), second(q_real)) if w["real_mi"] > 0 else zero

    # ---------------------------------------------------------------- coverage (IMLE) on real pairs
    # each real pair pulls the nearest of K pairs generated for its own states s*(o), s*(o')
    if w["cover"] > 0:
        k = config.coverage_samples
        trains_q = config.coverage_trains_q and config.network == "dcgan"
        s_star = latent.posterior_hard(q_real if trains_q else q_real.detach())
        if not latent.discrete:  # Q's mean may leave the prior's support; G was never trained there
            s_star = s_star.clamp(-1.0, 1.0)
        if frame_cover:  # the first frame of each pair, from its own code
            c = G.frames(draws["z_cover"], first(s_star).repeat_interleave(k, lead))
            diff = c - o_real.repeat_interleave(k, lead)
        else:
            c_o, c_next = G(draws["z_cover"], first(s_star).repeat_interleave(k, lead),
                            second(s_star).repeat_interleave(k, lead))
            real_pair = torch.cat([o_real, o_next_real], lead + 1).repeat_interleave(k, lead)
            diff = torch.cat([c_o, c_next], lead + 1) - real_pair
        dist = diff.flatten(lead + 1).norm(dim=-1).unflatten(-1, (n, k))
        loss_cover = dist.min(-1).values.mean(-1)
    else:
        loss_cover = zero

    loss_g = (loss_gan + w["mi"] * loss_mi + w["cont"] * loss_cont + w["sc"] * loss_sc
              + w["real_mi"] * loss_real_mi + w["cover"] * loss_cover)
    return loss_g, torch.stack([loss_gan, loss_mi, loss_sc, loss_real_mi, loss_cont, loss_cover], -1)
