"""The nodes of the hallucinated graph (`cigan.planning.imagined`): observations the generator G(z, s, s')
hallucinates for the abstract states, or uniform random points (`ImaginedConfig.nodes`, a control)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:
    from cigan.model.critic import ReachabilityCritic
    from cigan.model.model import CausalInfoGANModel
    from cigan.planning.imagined import ImaginedConfig

__all__ = ["hallucinate"]


@torch.no_grad()
def hallucinate(model: CausalInfoGANModel, critic: ReachabilityCritic, config: ImaginedConfig) -> np.ndarray:
    """The nodes (m, obs_dim): G's o and o' for `n_nodes // 2` pairs of codes (s' from T, or from the prior; see
    `ImaginedConfig`) and `chain_steps` further steps of G2, or uniform random points; a one-way flag rounded to off
    or on, those outside the data's extent (`critic.low`, `critic.high`) left out. Seeded by `config.seed`."""
    gen = torch.Generator().manual_seed(config.seed)
    half = config.n_nodes // 2
    lo, hi = critic.low.double().numpy(), critic.high.double().numpy()
    if config.nodes == "uniform":
        u = torch.rand(config.n_nodes, len(lo), generator=gen, dtype=torch.float64).numpy()
        nodes = lo + u * (hi - lo)
        nodes[:, 2:] = np.where(u[:, 2:] > 0.5, hi[2:], 0.0)
        return nodes
    latent = model.latent
    if latent.discrete and model.config.variant == "causal" and config.uniform_transitions:
        # every transition T allows, in equal numbers: a rare transition (through a tunnel) is as well
        # represented as a common one, where sampling s' ~ T(s'|s) would almost never draw it
        allowed = torch.nonzero(latent.transition_matrix() > config.min_transition)
        pick = allowed[torch.arange(half) % len(allowed)]
        codes = latent.state_codes()
        s, s_next = codes[pick[:, 0]], codes[pick[:, 1]]
    elif latent.discrete:
        s = latent.state_codes()[torch.arange(half) % latent.num_states]
        s_next = (latent.sample_next(s, 1e-2, generator=gen) if model.config.variant == "causal"
                  else latent.sample_prior(half, gen))
    else:
        s, s_next = latent.sample_prior(half, gen), latent.sample_prior(half, gen)
    z = config.noise_scale * model.noise(half, gen)
    o, o_next = model.generator(z, s, s_next)
    out = [o, o_next]
    for _ in range(config.chain_steps):
        out.append(model.generator.step(z, out[-1], s, s_next))
    nodes = torch.cat([model.from_net(x) for x in out]).double().numpy()
    flags = critic.one_way.numpy()
    if flags.any():  # a one-way flag (the key) is off or on: G's value rounded to the nearer of the two
        high = critic.high.double().numpy()
        nodes[:, flags] = np.where(nodes[:, flags] > high[flags] / 2, high[flags], 0.0)
    inside = np.all((nodes[:, :2] >= lo[:2]) & (nodes[:, :2] <= hi[:2]), axis=1)  # the data's extent
    return nodes[inside]
