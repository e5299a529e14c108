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
from the prior, independent of s (no T); "gan" also drops the MI term. For images with a frame generator the two
baselines are single-frame models (D sees a frame twice). Options for D (TrainConfig): instance noise on its
inputs, annealed to 0, and one-sided label smoothing.

Faults: with `state_path`, the loop saves its whole state every `checkpoint_every` iterations and after the last
one (`cigan.model.train_state`), and a run started again with the same path continues from it exactly. At every
log point and before every save, non-finite losses or weights stop the run with `TrainingDiverged`; the last state
saved before stays as it was. The reachability critic that follows the GAN is not checkpointed inside: it is a
deterministic function of the trained GAN's data scale, the data and the seed (its own generators), so a run killed
during it resumes from the GAN's final state and trains the critic again, with the same result.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import Tensor, nn
from tqdm import tqdm

from cigan.data import Dataset
from cigan.domains import PlanarDomain
from cigan.errors import CiganError, TrainingDiverged
from cigan.model import step
from cigan.model.config import TrainConfig
from cigan.model.coverage import CoverageConfig, fit_coverage
from cigan.model.critic import CriticConfig, fit_critic
from cigan.model.ema import WeightAverage, recalibrate_batch_norm
from cigan.model.model import CausalInfoGANModel
from cigan.model.train_state import TrainState

__all__ = ["build_model", "prepare", "train", "fit_pairs", "attach_critic", "attach_imagination"]


def build_model(domain: PlanarDomain, config: TrainConfig) -> CausalInfoGANModel:
    """A freshly initialised model for `domain` (seeded with config.seed)."""
    torch.manual_seed(config.seed)
    return CausalInfoGANModel(config, domain_name=domain.name, obs_dim=domain.obs_dim, key_scale=domain.key_scale)


RealPairs = Callable[[Tensor, torch.Generator], tuple[Tensor, Tensor]]
"""sample(idx, gen) -> (o, o'): the real training pairs with indices idx (LongTensor (n,)), augmented with gen."""
Callback = Callable[["CausalInfoGANModel", int, dict[str, float]], object]
"""callback(model, iteration, losses) after every `log_every` iterations; returning False stops training."""


def prepare(domain: PlanarDomain, data: Dataset, config: TrainConfig) -> tuple[CausalInfoGANModel, RealPairs]:
    """A freshly initialised model, its observation scaling fitted to `data`, and `sample(idx, gen)` for `data`'s
    training pairs as the networks see them (the key dimension noised on door-key domains)."""
    model = build_model(domain, config)  # torch.manual_seed(config.seed) inside: the initialisation
    real_o = torch.as_tensor(data.o, dtype=torch.float32)
    real_o_next = torch.as_tensor(data.o_next, dtype=torch.float32)
    key_std = config.key_noise_std * domain.key_scale if domain.key is not None else 0.0
    if config.network == "mlp" and config.obs_scaling != "none":
        obs = torch.as_tensor(data.observations, dtype=torch.float32)
        if config.obs_scaling == "std":
            model.obs_shift.copy_(obs.mean(0))
            model.obs_scale.copy_(obs.std(0).clamp_min(1e-6))
        else:  # "range": equal widths, no shift
            span = (obs.max(0).values - obs.min(0).values).clamp_min(1e-6)
            model.obs_scale.copy_(span / span.max())

    def sample(idx: Tensor, gen: torch.Generator) -> tuple[Tensor, Tensor]:
        o, o_next = real_o[idx], real_o_next[idx]
        if key_std > 0:  # noise on the key dimension (paper §6.1 / B.1)
            o, o_next = o.clone(), o_next.clone()
            o[:, 2] += key_std * torch.randn(len(idx), generator=gen)
            o_next[:, 2] += key_std * torch.randn(len(idx), generator=gen)
        return model.to_net(o), model.to_net(o_next)

    return model, sample


def train(domain: PlanarDomain, data: Dataset, config: TrainConfig | None = None, *, log_dir: str | Path | None = None,
          progress: bool = True, callback: Callback | None = None, state_path: str | Path | None = None,
          checkpoint_every: int = 500) -> CausalInfoGANModel:
    """Train Causal InfoGAN (or the InfoGAN / GAN variant) on `data`'s training pairs. Seeded by config.seed.

    state_path: a file for the resumable training state, saved every `checkpoint_every` iterations; if it holds the
    state of this run (same config, domain and data), training continues from it (see the module doc)."""
    config = (config or TrainConfig()).validate()
    if data.o.shape[1] != domain.obs_dim:
        raise CiganError(f"data has observations of size {data.o.shape[1]}, domain {domain.name!r} has {domain.obs_dim}")
    model, sample = prepare(domain, data, config)

    state = None
    if state_path is not None:
        digest = hashlib.sha256(np.ascontiguousarray(data.o).tobytes() + np.ascontiguousarray(data.o_next).tobytes())
        state = TrainState(Path(state_path), checkpoint_every, {"config": config.to_dict(), "domain": domain.name,
                                                                 "data_sha256": digest.hexdigest()})
    model = fit_pairs(model, sample, len(data.o), config, log_dir=log_dir, progress=progress, callback=callback,
                      desc=f"cigan {config.latent} on {domain.name}", state=state)
    if model.critic is not None:  # the imagined protocol's parts, each its own short loop after the GAN
        t0 = time.perf_counter()
        attach_imagination(model, data)
        model.train_time_s = (model.train_time_s or 0.0) + time.perf_counter() - t0
    return model


def attach_imagination(model: CausalInfoGANModel, data: Dataset, *, coverage_iterations: int | None = None,
                       critic_iterations: int | None = None, features: int | None = None) -> CausalInfoGANModel:
    """What the imagined protocol needs, after the GAN: G fine-tuned to cover every state's region
    (`cigan.model.coverage`; Q, T, D frozen, so the abstraction and the data protocol are unchanged), then the
    reachability critic on the walks' one-step moves (`attach_critic`). Records both in the model's config.

    Steps left out come from the model's config, capped by its GAN iterations so that a short run gets short
    phases: coverage at most a 20th of them, the critic at most as many."""
    cfg = model.config
    if coverage_iterations is None:
        coverage_iterations = min(cfg.coverage_iterations, cfg.iterations // 20)
    if critic_iterations is None:
        critic_iterations = min(cfg.critic_iterations, cfg.iterations)
    o = model.to_net(torch.as_tensor(data.o, dtype=torch.float32))
    o_next = model.to_net(torch.as_tensor(data.o_next, dtype=torch.float32))
    fit_coverage(model, o, o_next, CoverageConfig(iterations=coverage_iterations), seed=model.config.seed)
    model.config.coverage_iterations = coverage_iterations
    return attach_critic(model, data, critic_iterations, features)


def attach_critic(model: CausalInfoGANModel, data: Dataset, iterations: int, features: int | None = None
                  ) -> CausalInfoGANModel:
    """Train the reachability critic on `data`'s walks and set it as `model.critic` (G, Q, T are untouched, so
    the data protocol plans as before); also records `critic_iterations` (and `features`, default: the model
    config's `critic_features`) in the model's config."""
    features = model.config.critic_features if features is None else features
    config = CriticConfig.of(iterations, features, model.config.critic_field)
    model.critic = fit_critic(data.trajectories, model.obs_scale, config, seed=model.config.seed)
    model.config.critic_iterations = iterations
    model.config.critic_features = features
    return model


def fit_pairs(model: CausalInfoGANModel, sample: Callable[[Tensor, torch.Generator], tuple[Tensor, Tensor]],
              n_pairs: int, config: TrainConfig, *, log_dir: str | Path | None = None, progress: bool = True,
              callback: Callback | None = None, desc: str = "cigan", state: TrainState | None = None
              ) -> CausalInfoGANModel:
    """The training loop, for any observation type: `sample(idx, gen)` returns the real pairs idx (n,) ⊂ [0, n_pairs).

    2D domains come through `train`; the rope images through `cigan.rope` with the DCGAN networks."""
    old_threads = torch.get_num_threads()
    torch.set_num_threads(config.num_threads)
    try:
        return _fit_pairs(model, sample, n_pairs, config, log_dir, progress, callback, desc, state)
    finally:
        torch.set_num_threads(old_threads)


def use_weight_average(model: CausalInfoGANModel, average: WeightAverage, config: TrainConfig) -> None:
    """Swap G's weight average in (G's last state kept as `model.last_generator_state`, for comparisons) and
    re-estimate its batch-norm statistics on prior draws, as the training step draws them (a separate RNG stream)."""
    model.last_generator_state = {k: v.detach().clone() for k, v in model.generator.state_dict().items()}
    average.swap_in()
    gen = torch.Generator().manual_seed(config.seed + 2)
    tau = config.temperature_at(config.iterations - 1)

    def draw() -> None:
        s, s_next = model.sample_codes(config.batch, tau, gen)
        z = model.noise(config.batch, gen)
        if step.single_frame(config):
            model.generator.frames(z, s)
        else:
            model.generator(z, s, s_next)

    recalibrate_batch_norm(model.generator, draw)


def non_finite(model: nn.Module, acc: Tensor, names: tuple[str, ...]) -> str | None:
    """What is NaN or inf, if anything: a loss summed since the last log point, or a weight."""
    for name, v in zip(names, acc.tolist()):
        if not np.isfinite(v):
            return f"{name} is {v}"
    for name, p in model.state_dict().items():
        if p.is_floating_point() and not bool(torch.isfinite(p).all()):
            return f"weight {name!r} is not finite"
    return None


def _fit_pairs(model, sample, n_pairs, config, log_dir, progress, callback, desc, state) -> CausalInfoGANModel:
    gen = torch.Generator().manual_seed(config.seed + 1)  # batches, noise, codes
    latent, G, D, Q = model.latent, model.generator, model.discriminator, model.posterior
    causal = config.variant == "causal"

    # foreach: one fused update per optimiser instead of a Python loop over parameters (CPU default is off)
    betas = (config.beta1, 0.999)
    opt_d = torch.optim.Adam(D.parameters(), lr=config.lr_d, betas=betas, foreach=True)
    g_params = list(G.parameters()) + list(Q.parameters()) + (list(latent.parameters()) if causal else [])
    opt_g = torch.optim.Adam(g_params, lr=config.lr_g, betas=betas, foreach=True)

    names = step.LOSS_NAMES
    history: dict[str, list[float]] = {k: [] for k in ("iteration", *names, "temperature")}
    acc = torch.zeros(len(names))
    n_acc, start, elapsed = 0, 0, 0.0
    optimisers = {"opt_d": opt_d, "opt_g": opt_g}
    average = WeightAverage(G, config.g_ema) if config.g_ema > 0 else None
    extra = average.tensors() if average is not None else None
    if state is not None and state.exists():  # resume: everything the rest of the run depends on
        start, n_acc, elapsed = state.restore(model, optimisers, gen, history, acc, extra)

    writer = None
    if log_dir is not None:
        from torch.utils.tensorboard import SummaryWriter
        writer = SummaryWriter(str(log_dir), purge_step=start + 1 if start else None)  # drop the events after it

    model.history = history
    model.train()
    t0 = time.perf_counter() - elapsed
    diverged = None
    bar = tqdm(range(start, config.iterations), desc=desc, disable=not progress, leave=False, mininterval=1.0,
               initial=start, total=config.iterations)
    for it in bar:
        tau = config.temperature_at(it)

        # ---------------------------------------------------------------- this iteration's randomness, then pairs
        draws = step.draw(model, sample, n_pairs, config, it, tau, gen)
        pairs = step.generate(model, draws, tau, config)
        seen = step.what_d_sees(pairs, draws, step.instance_noise_std(config, it), config)

        # ---------------------------------------------------------------- D step: BCE, real → 1, generated → 0
        loss_d = step.loss_d(model, seen, config)
        opt_d.zero_grad(set_to_none=True)
        loss_d.backward()
        opt_d.step()

        # ---------------------------------------------------------------- G + Q + T step (GAN, MI, L_cont,
        # self-consistency, IIC, coverage terms: `cigan.model.step.losses_g`)
        loss_g, terms = step.losses_g(model, pairs, seen, draws, config)
        opt_g.zero_grad(set_to_none=True)
        loss_g.backward()
        opt_g.step()
        if average is not None:
            average.update()

        # ---------------------------------------------------------------- divergence guard, logging, state
        acc += torch.cat([loss_d[None], terms]).detach()
        n_acc += 1
        at_log = (it + 1) % config.log_every == 0 or it + 1 == config.iterations
        at_save = state is not None and ((it + 1) % state.every == 0 or it + 1 == config.iterations)
        if (at_log or at_save) and (bad := non_finite(model, acc, names)) is not None:
            diverged = (it + 1, bad)  # stop before logging or saving anything non-finite
            break
        if at_log:
            means = dict(zip(names, (acc / n_acc).tolist()))
            history["iteration"].append(it + 1)
            history["temperature"].append(tau)
            for k, v in means.items():
                history[k].append(v)
                if writer is not None:
                    writer.add_scalar(f"loss/{k[5:]}", v, it + 1)
            if writer is not None:
                writer.add_scalar("temperature", tau, it + 1)
            if progress:
                bar.set_postfix(d=f"{means['loss_d']:.3f}", mi=f"{means['loss_mi']:.3f}",
                                sc=f"{means['loss_sc']:.3f}", refresh=False)
            acc.zero_()
            n_acc = 0
            if callback is not None:
                model.train_time_s = time.perf_counter() - t0
                model.eval()
                keep_going = callback(model, it + 1, means)
                model.train()
                if keep_going is False:
                    break
        if at_save:
            state.save(model, optimisers, gen, it + 1, history, acc, n_acc, time.perf_counter() - t0, extra)
    bar.close()
    if writer is not None:
        writer.close()
    if average is not None and diverged is None:
        use_weight_average(model, average, config)
    model.train_time_s = time.perf_counter() - t0
    model.eval()
    if diverged is not None:
        raise TrainingDiverged(f"training diverged at iteration {diverged[0]}: {diverged[1]} (non-finite losses or "
                               "weights); lower the learning rates (--lr-g, --lr-d)", diverged[0])
    return model
