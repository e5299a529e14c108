"""Several Causal InfoGANs trained at once as one batched ensemble: the 2D networks are tiny (100 hidden units,
batch 128), so one model's iteration is dominated by per-operation overhead, and E models stacked along a leading
axis cost little more than one.

Each member is still its own model: its own seed (initialisation, `build_model`), its own data and observation
scaling (`prepare`), and its own training generator, from which `cigan.model.step.draw` takes the member's batch
and noise in the same order as `cigan.model.train`'s loop. Only the arithmetic after the draws is batched: the
members' parameters are stacked (`torch.func.stack_module_state`) and the step's losses run under `torch.func.vmap`
over `functional_call`. The sum of the members' losses is backpropagated (each member's parameters get exactly its
own loss's gradient: the other terms do not depend on them), and one Adam per phase updates the stacked
parameters, element-wise as E separate Adams would (same step count, same hyper-parameters).

The members come out bit for bit as `train()` makes them one at a time (`tests/test_ensemble.py`). Two
operations needed care for that: batched, a one-output linear layer (D's head) becomes a batched matrix product
where one model's is a matrix-vector product, and vmap decomposes BCE-with-logits into a gradient that rounds
differently; both run member by member under vmap (`_linear_each`, `_bce_each`), so autograd records each member's
op with the very kernel `train()` uses. Every other op (products with more than one output, element-wise ops,
reductions, Adam) was checked to give the same bits batched — on that machine's CPU: on an AMD EPYC
(2026-12-18) T's first layer came out 1.5e-8 apart after 40 iterations (the test allows 1e-6), the plans equal.
The post-GAN phases (coverage, reachability critic: `attach_imagination`) run per member afterwards, as `train()`
runs them.
"""

from __future__ import annotations

import copy
import time
from dataclasses import replace

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.func import functional_call, stack_module_state, vmap
from torch.utils._pytree import tree_map

from cigan.data import Dataset
from cigan.domains import PlanarDomain
from cigan.errors import CiganError, TrainingDiverged
from cigan.model import step
from cigan.model.config import TrainConfig
from cigan.model.model import CausalInfoGANModel
from cigan.model.train import attach_imagination, non_finite, prepare

__all__ = ["train_ensemble", "check_ensemble_configs"]


@torch.library.custom_op("cigan::linear_each", mutates_args=())
def _linear_each(x: Tensor, weight: Tensor, bias: Tensor) -> Tensor:
    return F.linear(x, weight, bias)


@_linear_each.register_vmap
def _(info, in_dims, x, weight, bias):
    """Under vmap: one F.linear per member, so that autograd records (and differentiates) each member's product
    with the kernel `train()` uses (a one-output layer is a matrix-vector product for one model)."""
    x, weight, bias = (v.movedim(d, 0) if d is not None else v.expand(info.batch_size, *v.shape)
                       for v, d in zip((x, weight, bias), in_dims))
    return torch.stack([F.linear(x[e], weight[e], bias[e]) for e in range(info.batch_size)]), 0


@torch.library.custom_op("cigan::bce_each", mutates_args=())
def _bce_each(logits: Tensor, target: float) -> Tensor:
    return step.bce(logits, target)


@_bce_each.register_vmap
def _(info, in_dims, logits, target):
    """Under vmap: one BCE per member (vmap's own rule decomposes it, and its gradient rounds differently)."""
    logits = logits.movedim(in_dims[0], 0)
    return torch.stack([step.bce(logits[e], target) for e in range(info.batch_size)]), 0


class _LinearEach(nn.Linear):
    """nn.Linear computed by `_linear_each` (same parameters, same result for one model)."""

    def forward(self, x: Tensor) -> Tensor:
        return _linear_each(x, self.weight, self.bias)


def _template(model: CausalInfoGANModel) -> CausalInfoGANModel:
    """A copy of `model` for functional_call, its one-output linear layers computed member by member."""
    template = copy.deepcopy(model)
    for module in template.modules():
        for name, child in module.named_children():
            if type(child) is nn.Linear and child.out_features == 1:
                child.__class__ = _LinearEach
    return template


class _Apply(nn.Module):
    """functional_call needs a module's forward: this one applies `fn(model, *args)` to the wrapped model."""

    def __init__(self, model: CausalInfoGANModel) -> None:
        super().__init__()
        self.model = model

    def forward(self, fn, *args):
        return fn(self.model, *args)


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
    protocol does not use."""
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


def _stack(trees: list):
    return tree_map(lambda *xs: torch.stack(xs), *trees) if len(trees) > 1 else tree_map(lambda x: x[None], trees[0])


def _fit_batched(models: list[CausalInfoGANModel], samples: list, n_pairs: list[int], configs: list[TrainConfig]
                 ) -> None:
    config = configs[0]
    gens = [torch.Generator().manual_seed(c.seed + 1) for c in configs]  # as train(): batches, noise, codes
    causal = config.variant == "causal"
    prefixes = {"d": ("discriminator.",), "g": ("generator.", "posterior.") + (("latent.",) if causal else ())}
    trained = [name for name, _ in models[0].named_parameters() if name.startswith(prefixes["d"] + prefixes["g"])]
    params, buffers = stack_module_state(models)  # (E, ...) leaves; stack_module_state makes them require grad
    params = {k: params[k] for k in trained}
    for v in params.values():
        v.requires_grad_(True)
    buffers = {k: v for k, v in buffers.items() if not k.startswith("critic.")}
    d_names = [k for k in trained if k.startswith(prefixes["d"])]
    g_names = [k for k in trained if k.startswith(prefixes["g"])]
    # the loop's optimisers, over the stacked tensors (Adam is element-wise, so one Adam = E Adams)
    betas = (config.beta1, 0.999)
    opt_d = torch.optim.Adam([params[k] for k in d_names], lr=config.lr_d, betas=betas, foreach=True)
    opt_g = torch.optim.Adam([params[k] for k in g_names], lr=config.lr_g, betas=betas, foreach=True)

    apply = _Apply(_template(models[0]))  # the module whose parameters functional_call swaps for each member's

    def batched(fn, in_dims=0):
        def one(state, *args):
            return functional_call(apply, {f"model.{k}": v for k, v in state.items()}, (fn, *args))
        return vmap(one, in_dims=in_dims)

    run_generate = batched(lambda m, draws, tau: step.generate(m, draws, tau, config), (0, 0, None))
    run_loss_d = batched(lambda m, seen: step.loss_d(m, seen, config, bce=_bce_each))
    run_losses_g = batched(lambda m, pairs, seen, draws: step.losses_g(m, pairs, seen, draws, config,
                                                                         bce=_bce_each))

    names = step.LOSS_NAMES
    histories = [{k: [] for k in ("iteration", *names, "temperature")} for _ in models]
    acc = torch.zeros(len(models), len(names))
    n_acc = 0
    for m in models:
        m.train()
    for it in range(config.iterations):
        tau = config.temperature_at(it)

        # ---------------------------------------------------------------- each member's draws, from its generator
        draws = _stack([step.draw(m, s, n, c, it, tau, g) for m, s, n, c, g in zip(models, samples, n_pairs, configs,
                                                                                   gens)])
        state = {**params, **buffers}
        pairs = run_generate(state, draws, tau)
        seen = step.what_d_sees(pairs, draws, step.instance_noise_std(config, it), config)  # element-wise: no vmap needed

        # ---------------------------------------------------------------- D step (every member at once)
        loss_d = run_loss_d(state, seen)
        opt_d.zero_grad(set_to_none=True)
        loss_d.sum().backward()
        opt_d.step()

        # ---------------------------------------------------------------- G + Q + T step; D's updated weights,
        # detached (train() also fills D's gradients here, but clears them before they are used)
        state_g = {**params, **buffers, **{k: params[k].detach() for k in d_names}}
        loss_g, terms = run_losses_g(state_g, pairs, seen, draws)
        opt_g.zero_grad(set_to_none=True)
        loss_g.sum().backward()
        opt_g.step()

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
