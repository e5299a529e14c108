"""Several Causal InfoGANs trained at once as one batched ensemble: the 2D networks are tiny (100 hidden units,
batch 128), so one model's iteration is dominated by per-operation overhead, and E models stacked along a leading
axis cost little more than one.

Each member is still its own model: its own seed (initialisation, `build_model`), its own data and observation
scaling (`prepare`), and its own training generator, from which `cigan.model.step.draw` takes the member's batch
and noise in the same order as `cigan.model.train`'s loop. Only the arithmetic after the draws is batched: the
members' parameters are stacked into one model of the same modules (`_stacked_model`: each parameter (E, ...),
each linear layer E layers computed by one batched product, `_StackedLinear`), and the step's functions
(`cigan.model.step`) run on it as they run on one model, with one more leading axis on every tensor. The sum of
the members' losses is backpropagated (each member's parameters get exactly its own loss's gradient: the other
terms do not depend on them), and one Adam per phase updates the stacked parameters, element-wise as E separate
Adams would (same step count, same hyper-parameters).

The members come out bit for bit as `train()` makes them one at a time (`tests/test_ensemble.py`). Two
operations needed care for that: a one-output linear layer (D's head) is a matrix-vector product for one model,
a batched matrix product for E, so it runs member by member (`_StackedLinear`); and the BCE losses are taken per
member (`step.bce`), since one call with a per-row mean rounds its gradient differently. Every other op (products
with more than one output, element-wise ops, reductions, Adam) was checked to give the same bits batched — on
that machine's CPU: on an AMD EPYC (2026-12-18) T's first layer came out 1.5e-8 apart after 40 iterations (the
test allows 1e-6), the plans equal. The post-GAN phases (coverage, reachability critic: `attach_imagination`)
run per member afterwards, as `train()` runs them.

This stacked model replaced `torch.func.vmap` over `functional_call` (2026-12-24): the same products and bits,
without vmap's per-operation and functional_call's per-call costs — 5 tunnels seeds went from 144 to 191-200
model-iterations a second on one thread, 158 to 238-257 on two (`benchmarks/ensemble_scaling.py`).
"""

from __future__ import annotations

import copy
import time
from dataclasses import replace

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cigan.data import Dataset
from cigan.domains import PlanarDomain
from cigan.errors import CiganError, TrainingDiverged
from cigan.model import step
from cigan.model.config import TrainConfig
from cigan.model.model import CausalInfoGANModel
from cigan.model.train import attach_imagination, non_finite, prepare

__all__ = ["train_ensemble", "check_ensemble_configs"]


class _StackedLinear(nn.Module):
    """E linear layers as one: weight (E, out, in), bias (E, out); x (E, ..., in) -> (E, ..., out)."""

    def __init__(self, weight: Tensor, bias: Tensor) -> None:
        super().__init__()
        self.weight, self.bias = nn.Parameter(weight), nn.Parameter(bias)

    def forward(self, x: Tensor) -> Tensor:
        members, out, width = self.weight.shape
        if out == 1:  # one model's product is a matrix-vector one here: the same kernel, member by member
            return torch.stack([F.linear(x[e], self.weight[e], self.bias[e]) for e in range(members)])
        rows = x.shape[1:-1]
        y = torch.baddbmm(self.bias[:, None, :], x.reshape(members, -1, width), self.weight.transpose(1, 2))
        return y.view(members, *rows, out)


def _stacked_model(models: list[CausalInfoGANModel], names: list[str]) -> CausalInfoGANModel:
    """One model of `models[0]`'s modules whose parameters `names` are the members' stacked along a new first
    axis, the linear layers holding them `_StackedLinear`. The rest, which the GAN phase does not train (InfoGAN's
    unused T), stay member 0's; the critic is dropped."""
    own = [dict(m.named_parameters()) for m in models]
    stacked = copy.deepcopy(models[0])
    stacked.critic = None
    for module_name, module in list(stacked.named_modules()):
        for child_name, child in list(module.named_children()):
            full = f"{module_name}.{child_name}" if module_name else child_name
            if type(child) is nn.Linear and f"{full}.weight" in names:
                weight, bias = (torch.stack([o[f"{full}.{k}"].detach() for o in own]) for k in ("weight", "bias"))
                setattr(module, child_name, _StackedLinear(weight, bias))
    for name, param in list(stacked.named_parameters()):
        if name in names and param.dim() < own[0][name].dim() + 1:  # a bare parameter (one-hot T's θ)
            module_name, _, attr = name.rpartition(".")
            setattr(stacked.get_submodule(module_name), attr,
                    nn.Parameter(torch.stack([o[name].detach() for o in own])))
    return stacked


def check_ensemble_configs(configs: list[TrainConfig]) -> None:
    """The members must differ in their seed only, and use the 2D (MLP) networks; CiganError otherwise."""
    if not configs:
        raise CiganError("an ensemble needs at least one member")
    first = replace(configs[0], seed=0)
    for c in configs[1:]:
        if replace(c, seed=0) != first:
            raise CiganError("the members of an ensemble must differ in their seed only")
    if first.network != "mlp":
        raise CiganError("the batched ensemble trains the 2D (MLP) networks only; train image models one by one")


def train_ensemble(domain: PlanarDomain, datas: list[Dataset], configs: list[TrainConfig], *,
                   imagination: bool = True) -> list[CausalInfoGANModel]:
    """Train one model per (data, config) pair at once; returns the trained models, in order.

    Each member's `train_time_s` is its share of the batched GAN phase (wall time / members) plus its own post-GAN
    phases. `imagination=False` skips those phases (the coverage fine-tune and the critic), which the data
    protocol does not use.

    The batched GAN phase runs on the configs' `num_threads` (1 by default, as `train()`). One model's products
    are too small to share, E members' are not: 5 tunnels seeds trained 1.2-1.35x faster on 2 threads than on 1
    (`benchmarks/run.py`), with the same bits on the AMD EPYC this was measured on; elsewhere a product split over
    threads may round differently (`tests/test_ensemble.py` allows `ROUNDING`)."""
    configs = [c.validate() for c in configs]
    check_ensemble_configs(configs)
    if len(datas) != len(configs):
        raise CiganError(f"{len(datas)} data sets for {len(configs)} members")
    config = configs[0]
    old_threads = torch.get_num_threads()
    torch.set_num_threads(config.num_threads)
    try:
        members = [prepare(domain, d, c) for d, c in zip(datas, configs)]
        t0 = time.perf_counter()
        _fit_batched([m for m, _ in members], [s for _, s in members], [len(d.o) for d in datas], configs)
        share = (time.perf_counter() - t0) / len(members)
    finally:
        torch.set_num_threads(old_threads)
    models = []
    for (model, _), data in zip(members, datas):
        model.train_time_s = share
        if imagination and model.critic is not None:
            t1 = time.perf_counter()
            attach_imagination(model, data)
            model.train_time_s += time.perf_counter() - t1
        models.append(model)
    return models


def _stack(draws: list[dict]) -> dict:
    """The members' draws stacked along a new first axis (a tensor, or a tuple of tensors, per key)."""
    out = {}
    for k, v in draws[0].items():
        if isinstance(v, tuple):
            out[k] = tuple(torch.stack(x) for x in zip(*(d[k] for d in draws)))
        else:
            out[k] = torch.stack([d[k] for d in draws])
    return out


def _fit_batched(models: list[CausalInfoGANModel], samples: list, n_pairs: list[int], configs: list[TrainConfig]
                 ) -> None:
    config = configs[0]
    gens = [torch.Generator().manual_seed(c.seed + 1) for c in configs]  # as train(): batches, noise, codes
    causal = config.variant == "causal"
    prefixes = {"d": ("discriminator.",), "g": ("generator.", "posterior.") + (("latent.",) if causal else ())}
    trained = [name for name, _ in models[0].named_parameters() if name.startswith(prefixes["d"] + prefixes["g"])]
    stacked = _stacked_model(models, trained)
    params = {k: v for k, v in stacked.named_parameters() if k in trained}
    d_params = [params[k] for k in trained if k.startswith(prefixes["d"])]
    g_params = [params[k] for k in trained if k.startswith(prefixes["g"])]
    # the loop's optimisers, over the stacked tensors (Adam is element-wise, so one Adam = E Adams)
    betas = (config.beta1, 0.999)
    opt_d = torch.optim.Adam(d_params, lr=config.lr_d, betas=betas, foreach=True)
    opt_g = torch.optim.Adam(g_params, lr=config.lr_g, betas=betas, foreach=True)

    names = step.LOSS_NAMES
    histories = [{k: [] for k in ("iteration", *names, "temperature")} for _ in models]
    acc = torch.zeros(len(models), len(names))
    n_acc = 0
    for m in models:
        m.train()
    stacked.train()
    for it in range(config.iterations):
        tau = config.temperature_at(it)

        # ---------------------------------------------------------------- each member's draws, from its generator
        draws = _stack([step.draw(m, s, n, c, it, tau, g) for m, s, n, c, g in zip(models, samples, n_pairs, configs,
                                                                                   gens)])
        pairs = step.generate(stacked, draws, tau, config)
        seen = step.what_d_sees(pairs, draws, step.instance_noise_std(config, it), config)

        # ---------------------------------------------------------------- D step (every member at once)
        loss_d = step.loss_d(stacked, seen, config)
        opt_d.zero_grad(set_to_none=True)
        loss_d.sum().backward()
        opt_d.step()

        # ---------------------------------------------------------------- G + Q + T step; D's updated weights
        # frozen (train() also fills D's gradients here, but clears them before they are used)
        for p in d_params:
            p.requires_grad_(False)
        loss_g, terms = step.losses_g(stacked, pairs, seen, draws, config)
        opt_g.zero_grad(set_to_none=True)
        loss_g.sum().backward()
        opt_g.step()
        for p in d_params:
            p.requires_grad_(True)

        # ---------------------------------------------------------------- divergence guard, logging
        acc += torch.cat([loss_d[:, None], terms], 1).detach()
        n_acc += 1
        if (it + 1) % config.log_every == 0 or it + 1 == config.iterations:
            _unstack(models, params)
            for e, (m, h) in enumerate(zip(models, histories)):
                if (bad := non_finite(m, acc[e], names)) is not None:
                    raise TrainingDiverged(f"training diverged at iteration {it + 1} (ensemble member with seed "
                                           f"{configs[e].seed}): {bad}; lower the learning rates", it + 1)
                h["iteration"].append(it + 1)
                h["temperature"].append(tau)
                for k, v in zip(names, (acc[e] / n_acc).tolist()):
                    h[k].append(v)
            acc.zero_()
            n_acc = 0
    _unstack(models, params)
    for m, h in zip(models, histories):
        m.history = h
        m.eval()


@torch.no_grad()
def _unstack(models: list[CausalInfoGANModel], params: dict[str, torch.Tensor]) -> None:
    """Copy each member's slice of the stacked parameters into its own model."""
    for e, m in enumerate(models):
        own = dict(m.named_parameters())
        for k, v in params.items():
            own[k].copy_(v[e])
