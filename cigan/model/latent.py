"""Latent planning systems M = (P(s), T(s'|s)) of Kurutach et al. 2018, §4.3 (and its Table 1).

Three systems behind one interface, `LatentSystem`:

* `OneHotLatent`     — s one-hot over N states, T(s'|s) = Softmax(sᵀθ), θ ∈ R^{N×N} (§4.3.1).
* `BinaryLatent`     — s ∈ {0,1}^N, a random action a ∈ {0,1}^M, T(s'_i=1|s,a) = σ(MLP(s,a)_i),
                       marginalised over a in closed form (§4.3.2, eq. binary_trans).
* `ContinuousLatent` — s ∈ R^N, prior U(-1,1)^N, s' = s + δ, δ ~ N(0, diag σ²_θ(s)) (§4.3.3).

Samples of s' are reparametrised (Gumbel-softmax / binary concrete / Gaussian) so the GAN and the
mutual-information losses train T (Appendix A). `log_prob_next` serves the self-consistency loss
-log T(s*(o')|s*(o)) (Appendix A) and the log T(s'|s) term of the information bound. Q's output format
lives here too (`posterior_*`), so the networks stay agnostic of the latent type.
"""

from __future__ import annotations

import abc
import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cigan.model.networks import mlp

__all__ = ["LatentSystem", "DiscreteLatent", "OneHotLatent", "BinaryLatent", "ContinuousLatent"]

DEFAULT_TAU = 0.5  # ours: the paper gives no relaxation temperature; the tunnels experiment used 0.5
_EPS = 1e-6  # keeps uniform noise away from 0 and 1 before taking logs
Gen = torch.Generator | None  # an optional RNG, for reproducible samples


def _uniform(shape: tuple[int, ...], like: Tensor, generator: Gen) -> Tensor:
    u = torch.rand(shape, generator=generator, device=like.device, dtype=like.dtype)
    return u.clamp(_EPS, 1.0 - _EPS)


def _straight_through(soft: Tensor, hard: Tensor) -> Tensor:
    """Forward value `hard`, gradient of `soft`."""
    return hard + (soft - soft.detach())  # exactly `hard` in the forward pass


def _bernoulli_log_prob(logits: Tensor, x: Tensor) -> Tensor:
    """Σ_i log Bern(x_i; σ(logits_i)) over the last dim; a cross-entropy for relaxed x."""
    return (x * F.logsigmoid(logits) + (1.0 - x) * F.logsigmoid(-logits)).sum(-1)


def _all_bit_vectors(n_bits: int, like: Tensor) -> Tensor:
    """(2^n, n) codes; row i is i in binary, most significant bit first."""
    idx = torch.arange(2**n_bits, device=like.device)
    shifts = torch.arange(n_bits - 1, -1, -1, device=like.device)
    return ((idx[:, None] >> shifts) & 1).to(like.dtype)


class LatentSystem(nn.Module, abc.ABC):
    """A latent planning system: prior P(s), transition T(s'|s), and Q(s|o)'s output format."""

    dim: int  # size of s as fed to the generator
    discrete: bool
    posterior_param_dim: int  # size of Q's output head

    def _ref(self) -> Tensor:
        return next(self.parameters())

    @abc.abstractmethod
    def sample_prior(self, n: int, generator: Gen = None, *, temperature: float | None = None) -> Tensor:
        """(n, dim) samples s ~ P(s). The priors are fixed, so samples are hard codes unless a
        `temperature` asks for a relaxed sample (discrete systems only)."""

    def sample_next(self, s: Tensor, temperature: float = DEFAULT_TAU, *, generator: Gen = None) -> Tensor:
        """(n, dim) reparametrised s' ~ T(s'|s), differentiable w.r.t. T's parameters and s."""
        return self.next_from_noise(s, self.next_noise(s.shape[0], s, generator), temperature)

    @abc.abstractmethod
    def next_noise(self, n: int, like: Tensor, generator: Gen = None) -> tuple[Tensor, ...]:
        """The random draws of `sample_next` for n states (in its order), apart from T: a batched ensemble
        (`cigan.model.ensemble`) draws them per member from the member's own generator."""

    @abc.abstractmethod
    def next_from_noise(self, s: Tensor, noise: tuple[Tensor, ...], temperature: float = DEFAULT_TAU) -> Tensor:
        """The deterministic, differentiable part of `sample_next`, given `next_noise`'s draws."""

    @abc.abstractmethod
    def log_prob_next(self, s: Tensor, s_next: Tensor) -> Tensor:
        """(n,) log T(s'|s) for hard s' (a smooth surrogate for a discrete system's relaxed s')."""

    @abc.abstractmethod
    def prior_log_prob(self, s: Tensor) -> Tensor:
        """(n,) log P(s)."""

    @abc.abstractmethod
    def next_entropy(self, s: Tensor) -> Tensor:
        """(n,) exact entropy H(T(·|s)), differentiable w.r.t. T's parameters."""

    @abc.abstractmethod
    def posterior_log_prob(self, params: Tensor, s: Tensor) -> Tensor:
        """(n,) log Q(s|o) from Q's output `params` (n, posterior_param_dim)."""

    @abc.abstractmethod
    def posterior_hard(self, params: Tensor) -> Tensor:
        """(n, dim) s*(o) = argmax_s Q(s|o)."""

    def regulariser(self, s: Tensor) -> Tensor:
        """Scalar added to the loss; zero except for the continuous system (L_cont, §4.3.3)."""
        return s.new_zeros(())


class DiscreteLatent(LatentSystem):
    """A finite latent MDP: states are indexed 0..num_states-1 for graph planning (§4.3)."""

    discrete = True
    num_states: int

    @abc.abstractmethod
    def state_codes(self) -> Tensor:
        """(num_states, dim): row i is the code of state i."""

    @abc.abstractmethod
    def code_to_index(self, codes: Tensor) -> Tensor:
        """LongTensor (n,) of state indices for hard codes (n, dim)."""

    @abc.abstractmethod
    def log_transition_matrix(self) -> Tensor:
        """(num_states, num_states) log T(s'=j|s=i)."""

    def transition_matrix(self) -> Tensor:
        """(num_states, num_states) row-stochastic T(s'=j|s=i)."""
        return self.log_transition_matrix().exp()

    def posterior_log_prob_all(self, params: Tensor) -> Tensor:
        """(n, num_states) log Q(s = i | o) for every state i at once (generic: one call per state)."""
        codes = self.state_codes()
        return torch.stack([self.posterior_log_prob(params, c.expand(*params.shape[:-1], -1)) for c in codes], -1)

    def next_entropy(self, s: Tensor) -> Tensor:
        codes = self.state_codes()  # (S, dim): score every s' for every s at once
        n, n_states = s.shape[0], codes.shape[0]
        log_p = self.log_prob_next(s.repeat_interleave(n_states, 0), codes.repeat(n, 1)).view(n, n_states)
        return -(log_p.exp() * log_p).sum(-1)


class OneHotLatent(DiscreteLatent):
    """s one-hot over N states; T(s'|s) = Softmax(sᵀθ); uniform prior; Gumbel-softmax samples."""

    def __init__(self, n_states: int, *, straight_through: bool = False) -> None:
        super().__init__()
        self.dim = self.num_states = self.posterior_param_dim = n_states
        self.straight_through = straight_through
        # ours: a small random θ (θ = 0 would start at the uniform, maximum-entropy T)
        self.theta = nn.Parameter(0.01 * torch.randn(n_states, n_states))

    def _gumbel_softmax(self, logits: Tensor, temperature: float, generator: Gen) -> Tensor:
        return self._gumbel_softmax_from(logits, _uniform(tuple(logits.shape), logits, generator), temperature)

    def _gumbel_softmax_from(self, logits: Tensor, u: Tensor, temperature: float) -> Tensor:
        gumbel = -torch.log(-torch.log(u))
        soft = F.softmax((logits + gumbel) / temperature, dim=-1)
        if not self.straight_through:
            return soft
        return _straight_through(soft, F.one_hot(soft.argmax(-1), self.num_states).to(soft.dtype))

    def sample_prior(self, n: int, generator: Gen = None, *, temperature: float | None = None) -> Tensor:
        logits = self._ref().new_zeros(n, self.num_states)
        if temperature is not None:
            return self._gumbel_softmax(logits, temperature, generator)
        idx = torch.randint(self.num_states, (n,), generator=generator, device=logits.device)
        return F.one_hot(idx, self.num_states).to(logits.dtype)

    def transition_logits(self, s: Tensor) -> Tensor:
        """(n, N) logits sᵀθ of T(·|s)."""
        return s @ self.theta

    def next_noise(self, n: int, like: Tensor, generator: Gen = None) -> tuple[Tensor, ...]:
        return (_uniform((n, self.num_states), like, generator),)

    def next_from_noise(self, s: Tensor, noise: tuple[Tensor, ...], temperature: float = DEFAULT_TAU) -> Tensor:
        return self._gumbel_softmax_from(self.transition_logits(s), noise[0], temperature)

    def log_prob_next(self, s: Tensor, s_next: Tensor) -> Tensor:
        return (s_next * F.log_softmax(self.transition_logits(s), dim=-1)).sum(-1)

    def prior_log_prob(self, s: Tensor) -> Tensor:
        return s.new_full(s.shape[:-1], -math.log(self.num_states))

    def next_entropy(self, s: Tensor) -> Tensor:
        log_p = F.log_softmax(self.transition_logits(s), dim=-1)
        return -(log_p.exp() * log_p).sum(-1)

    def log_transition_matrix(self) -> Tensor:
        return F.log_softmax(self.theta, dim=-1)

    def state_codes(self) -> Tensor:
        return torch.eye(self.num_states, device=self.theta.device, dtype=self.theta.dtype)

    def code_to_index(self, codes: Tensor) -> Tensor:
        return codes.argmax(-1)

    def posterior_log_prob(self, params: Tensor, s: Tensor) -> Tensor:
        return (s * F.log_softmax(params, dim=-1)).sum(-1)

    def posterior_hard(self, params: Tensor) -> Tensor:
        return F.one_hot(params.argmax(-1), self.num_states).to(params.dtype)

    def posterior_log_prob_all(self, params: Tensor) -> Tensor:
        return F.log_softmax(params, dim=-1)


class BinaryLatent(DiscreteLatent):
    """s ∈ {0,1}^N with an action a ∈ {0,1}^M; Bernoulli(0.5) priors on both (§4.3.2).

    T(s'|s) = 2^{-M} Σ_a Π_i Bern(s'_i; σ(MLP(s,a)_i)), computed over all 2^M actions at once.
    State index i ↔ code: i written in binary, most significant bit first.
    """

    def __init__(
        self, n_bits: int = 4, n_action_bits: int = 3, hidden: int = 10, *, straight_through: bool = False
    ) -> None:
        super().__init__()
        self.dim = self.posterior_param_dim = n_bits
        self.n_action_bits = n_action_bits
        self.num_states = 2**n_bits
        self.straight_through = straight_through
        self.mlp = mlp(n_bits + n_action_bits, hidden, n_bits)  # two hidden layers of 10 (App. B.1)

    def _concrete(self, logits: Tensor, temperature: float, generator: Gen) -> Tensor:
        """Binary-concrete (logistic) relaxation of Bern(σ(logits)), element-wise."""
        return self._concrete_from(logits, _uniform(tuple(logits.shape), logits, generator), temperature)

    def _concrete_from(self, logits: Tensor, u: Tensor, temperature: float) -> Tensor:
        soft = torch.sigmoid((logits + torch.log(u) - torch.log1p(-u)) / temperature)
        return _straight_through(soft, (soft > 0.5).to(soft.dtype)) if self.straight_through else soft

    def sample_prior(self, n: int, generator: Gen = None, *, temperature: float | None = None) -> Tensor:
        logits = self._ref().new_zeros(n, self.dim)
        if temperature is not None:
            return self._concrete(logits, temperature, generator)
        return (_uniform((n, self.dim), logits, generator) < 0.5).to(logits.dtype)

    def transition_logits(self, s: Tensor, a: Tensor) -> Tensor:
        """MLP(s, a): the logits of T(s'_i = 1 | s, a)."""
        return self.mlp(torch.cat([s, a], dim=-1))

    def next_noise(self, n: int, like: Tensor, generator: Gen = None) -> tuple[Tensor, ...]:
        a = (_uniform((n, self.n_action_bits), like, generator) < 0.5).to(like.dtype)  # the action, then
        return a, _uniform((n, self.dim), like, generator)  # the concrete relaxation's uniforms

    def next_from_noise(self, s: Tensor, noise: tuple[Tensor, ...], temperature: float = DEFAULT_TAU) -> Tensor:
        a, u = noise
        return self._concrete_from(self.transition_logits(s, a), u, temperature)

    def _logits_all_actions(self, s: Tensor) -> Tensor:
        """(..., n, 2^M, N) logits of T(s'|s, a) for every action a, for s (..., n, N)."""
        actions = _all_bit_vectors(self.n_action_bits, s)
        rows, n_a = s.shape[:-1], actions.shape[0]
        return self.transition_logits(
            s[..., None, :].expand(*rows, n_a, self.dim), actions.expand(*rows, n_a, self.n_action_bits)
        )

    def log_prob_next(self, s: Tensor, s_next: Tensor) -> Tensor:
        log_p_a = _bernoulli_log_prob(self._logits_all_actions(s), s_next[..., None, :])  # (..., n, 2^M)
        return torch.logsumexp(log_p_a, dim=-1) - self.n_action_bits * math.log(2.0)

    def prior_log_prob(self, s: Tensor) -> Tensor:
        return s.new_full(s.shape[:-1], -self.dim * math.log(2.0))

    def log_transition_matrix(self) -> Tensor:
        codes = self.state_codes()  # (S, N)
        members = self.mlp[0].weight.shape[:-2]  # (E,) for an ensemble's stacked T (`cigan.model.ensemble`), else ()
        logits = self._logits_all_actions(codes.expand(*members, *codes.shape))  # (..., S, A, N)
        # log Bern(s'=c_j | s_i, a) for every (i, a, j) at once
        log_p = torch.einsum("...san,tn->...sat", F.logsigmoid(logits), codes)
        log_p = log_p + torch.einsum("...san,tn->...sat", F.logsigmoid(-logits), 1.0 - codes)
        return torch.logsumexp(log_p, dim=-2) - self.n_action_bits * math.log(2.0)

    def state_codes(self) -> Tensor:
        return _all_bit_vectors(self.dim, self._ref())

    def code_to_index(self, codes: Tensor) -> Tensor:
        weights = 2 ** torch.arange(self.dim - 1, -1, -1, device=codes.device)
        return ((codes > 0.5).long() * weights).sum(-1)

    def posterior_log_prob(self, params: Tensor, s: Tensor) -> Tensor:
        return _bernoulli_log_prob(params, s)

    def posterior_hard(self, params: Tensor) -> Tensor:
        return (params > 0).to(params.dtype)

    def posterior_log_prob_all(self, params: Tensor) -> Tensor:
        # Σ_k c_ik log σ(p_k) + (1 - c_ik) log σ(-p_k) for every code c_i: two matmuls, not 2^N calls
        codes = self.state_codes()
        return F.logsigmoid(params) @ codes.T + F.logsigmoid(-params) @ (1.0 - codes).T


class ContinuousLatent(LatentSystem):
    """s ∈ R^N, prior U(-1,1)^N, s' = s + δ with δ ~ N(0, diag σ²_θ(s)), σ² = exp(MLP(s)) (§4.3.3).

    The rope notes show a learned σ² drifts to wherever the losses balance (σ ≈ 0.5–0.7, or collapse
    to ≈ 0), neither of which suits interpolation planning. So log σ² can be bounded (ours): with both
    bounds, log σ² = min + (max - min)·sigmoid(MLP(s)) (min == max fixes it); with one, a softplus
    keeps it on the right side. The bounds are smooth, so gradients survive.
    """

    discrete = False

    def __init__(
        self,
        dim: int = 7,
        hidden: int = 64,
        *,
        min_log_var: float | None = None,
        max_log_var: float | None = None,
        posterior_log_var: float | None = None,
    ) -> None:
        super().__init__()
        if min_log_var is not None and max_log_var is not None and min_log_var > max_log_var:
            raise ValueError(f"min_log_var {min_log_var} > max_log_var {max_log_var}")
        self.dim = dim
        self.posterior_log_var = posterior_log_var  # None: Q's own log-variance output; else Q's variance fixed
        self.posterior_param_dim = 2 * dim  # Q outputs mean and log-variance
        self.min_log_var, self.max_log_var = min_log_var, max_log_var
        self.mlp = mlp(dim, hidden, dim)  # 7 -> 64 -> 64 -> 7 in the released rope code

    def log_var(self, s: Tensor) -> Tensor:
        """(n, N) log σ²_θ(s), bounded if the constructor asked for it."""
        raw = self.mlp(s)
        lo, hi = self.min_log_var, self.max_log_var
        if lo is not None and hi is not None:
            return lo + (hi - lo) * torch.sigmoid(raw)
        if lo is not None:
            return lo + F.softplus(raw - lo)
        if hi is not None:
            return hi - F.softplus(hi - raw)
        return raw

    def variance(self, s: Tensor) -> Tensor:
        """(n, N) the diagonal of Σ_θ(s)."""
        return self.log_var(s).exp()

    def sample_prior(self, n: int, generator: Gen = None, *, temperature: float | None = None) -> Tensor:
        del temperature  # continuous prior: nothing to relax
        ref = self._ref()
        return 2.0 * torch.rand(n, self.dim, generator=generator, device=ref.device, dtype=ref.dtype) - 1.0

    def next_noise(self, n: int, like: Tensor, generator: Gen = None) -> tuple[Tensor, ...]:
        return (torch.randn((n, self.dim), generator=generator, device=like.device, dtype=like.dtype),)

    def next_from_noise(self, s: Tensor, noise: tuple[Tensor, ...], temperature: float = DEFAULT_TAU) -> Tensor:
        del temperature  # Gaussian reparametrisation needs no temperature
        return s + noise[0] * torch.exp(0.5 * self.log_var(s))

    @staticmethod
    def _gaussian_log_prob(x: Tensor, mean: Tensor, log_var: Tensor) -> Tensor:
        return (-0.5 * ((x - mean) ** 2 * torch.exp(-log_var) + log_var + math.log(2 * math.pi))).sum(-1)

    def log_prob_next(self, s: Tensor, s_next: Tensor) -> Tensor:
        return self._gaussian_log_prob(s_next, s, self.log_var(s))

    def prior_log_prob(self, s: Tensor) -> Tensor:
        inside = (s.abs() <= 1.0).all(-1)
        return torch.where(inside, -self.dim * math.log(2.0), -math.inf).to(s.dtype)

    def next_entropy(self, s: Tensor) -> Tensor:
        return 0.5 * (self.log_var(s) + 1.0 + math.log(2 * math.pi)).sum(-1)

    def posterior_log_prob(self, params: Tensor, s: Tensor) -> Tensor:
        mean, log_var = params.chunk(2, dim=-1)
        if self.posterior_log_var is not None:  # InfoGAN's fixed-std posterior (see TrainConfig.posterior_log_var)
            log_var = torch.full_like(mean, self.posterior_log_var)
        return self._gaussian_log_prob(s, mean, log_var)

    def posterior_hard(self, params: Tensor) -> Tensor:
        return params.chunk(2, dim=-1)[0]

    def regulariser(self, s: Tensor, *, squared: bool = False) -> Tensor:
        """L_cont = E_s ‖Σ_θ(s)‖₂ (§4.3.3); `squared=True`: E Σ σ⁴, as the released code."""
        var = self.variance(s)
        return (var**2).sum(-1).mean(-1) if squared else var.norm(dim=-1).mean(-1)
