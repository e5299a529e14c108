"""The Causal InfoGAN network bundle (paper §3–§4): the latent system (P, T), generator G, discriminator D and
posterior Q, the optional reachability critic, and the observation scaling the networks see. Trained by
`cigan.model.train`, saved and loaded by `cigan.model.checkpoint`."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from cigan.errors import CiganError
from cigan.model.config import TrainConfig
from cigan.model.critic import CriticConfig, ReachabilityCritic
from cigan.model.latent import BinaryLatent, ContinuousLatent, LatentSystem, OneHotLatent
from cigan.model.networks import Discriminator, Generator, Posterior

__all__ = ["CausalInfoGANModel"]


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
            self.latent = ContinuousLatent(config.code_dim, config.transition_hidden, min_log_var=config.min_log_var,
                                           max_log_var=config.max_log_var,
                                           posterior_log_var=config.posterior_log_var)
        if config.network == "dcgan":  # 64×64 grayscale images (Appendix B.2); obs_dim = 64 * 64
            from cigan.model.dcgan import DCGANDiscriminator, DCGANGenerator, DCGANPosterior

            self.generator = DCGANGenerator(noise_dim=config.noise_dim, code_dim=self.latent.dim, width=config.width,
                                            frame=config.image_generator == "frame", output=config.image_output,
                                            upsample=config.g_upsample, resolution=config.net_resolution)
            self.discriminator = DCGANDiscriminator(width=config.width, resolution=config.net_resolution,
                                                    norm=config.d_norm)
            self.posterior = DCGANPosterior(out_dim=self.latent.posterior_param_dim, width=config.width,
                                            resolution=config.net_resolution)
        else:
            self.generator = Generator(obs_dim=obs_dim, noise_dim=config.noise_dim, code_dim=self.latent.dim,
                                       hidden=config.hidden, residual=config.residual)
            self.discriminator = Discriminator(obs_dim=obs_dim, hidden=config.hidden)
            self.posterior = Posterior(obs_dim=obs_dim, out_dim=self.latent.posterior_param_dim, hidden=config.hidden)
        if config.network == "mlp":  # per-dimension scaling (config.obs_scaling), identity until fitted
            self.register_buffer("obs_shift", torch.zeros(obs_dim))
            self.register_buffer("obs_scale", torch.ones(obs_dim))
        self.critic: ReachabilityCritic | None = None
        """The reachability critic C(o, o') of the imagined protocol (`cigan.model.critic`), trained after the GAN."""
        if config.network == "mlp" and config.critic_iterations > 0:
            self.critic = ReachabilityCritic(obs_dim, CriticConfig.of(config.critic_iterations, config.critic_features,
                                                                        config.critic_field),
                                             seed=config.seed)
        self.history: dict[str, list[float]] = {}
        """Losses recorded every `config.log_every` iterations (key "iteration" holds the x axis)."""
        self.train_time_s: float | None = None

    # ------------------------------------------------------------------ sampling
    def sample_codes(self, n: int, temperature: float, generator: torch.Generator | None = None
                     ) -> tuple[Tensor, Tensor]:
        """(s, s'): s ~ P(s) hard; s' ~ T(s'|s) relaxed (causal) or ~ P(s') relaxed, independent (infogan/gan)."""
        return self.codes_from_draws(self.code_draws(n, temperature, generator), temperature)

    def code_draws(self, n: int, temperature: float, generator: torch.Generator | None = None) -> dict:
        """The random part of `sample_codes`: s ~ P(s), and T's noise (causal) or s' itself (infogan / gan)."""
        s = self.latent.sample_prior(n, generator)
        if self.config.variant == "causal":
            return {"s": s, "next_noise": self.latent.next_noise(n, s, generator)}
        if self.latent.discrete:
            return {"s": s, "s_next": self.latent.sample_prior(n, generator, temperature=temperature)}
        return {"s": s, "s_next": self.latent.sample_prior(n, generator)}

    def codes_from_draws(self, draws: dict, temperature: float) -> tuple[Tensor, Tensor]:
        """(s, s') from `code_draws`: s' through T where there is one (differentiable w.r.t. T)."""
        s = draws["s"]
        if "next_noise" in draws:
            return s, self.latent.next_from_noise(s, draws["next_noise"], temperature)
        return s, draws["s_next"]

    def noise(self, n: int, generator: torch.Generator | None = None) -> Tensor:
        ref = next(self.parameters())
        return torch.randn(n, self.config.noise_dim, generator=generator, dtype=ref.dtype, device=ref.device)

    # ------------------------------------------------------------------ observation space ↔ network space
    def to_net(self, obs: Tensor) -> Tensor:
        """Observations as the networks see them (scaled per config.obs_scaling)."""
        return (obs - self.obs_shift) / self.obs_scale if hasattr(self, "obs_shift") else obs

    def from_net(self, x: Tensor) -> Tensor:
        """The inverse of `to_net`: generated outputs back to observations."""
        return x * self.obs_scale + self.obs_shift if hasattr(self, "obs_shift") else x

    # ------------------------------------------------------------------ encoding
    @torch.no_grad()
    def posterior_params(self, obs: np.ndarray | Tensor) -> Tensor:
        obs = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        return self.posterior(self.to_net(obs))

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
