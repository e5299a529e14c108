"""The latent view's data: a 3D PCA projection of an embedding of encoded data points, and one node per
abstract state (the mean projection of the points it encodes).

Embedding, by what the model exposes (`Abstraction.embedding`):
  * Causal InfoGAN: the posterior Q's parameters for each observation (bit logits, state logits or the code mean);
  * centroid baselines: soft assignments exp(-d²/2σ²) to every centroid (σ = median nearest-centroid distance),
    so points of neighbouring clusters sit near each other;
  * anything else: the one-hot abstract state next to the observation; for a model without a set of abstract
    states (no transition graph: the replay graph, whose state is a training observation's index), the
    observation itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cigan.abstraction import Abstraction
from explorer.graph import n_states


def embed(model: Abstraction, obs: np.ndarray) -> np.ndarray:
    obs = np.asarray(obs, dtype=np.float64)
    coords = model.embedding(obs)  # Q's posterior; a cluster baseline's soft memberships
    if coords is not None:
        return coords
    states = np.asarray(model.encode(obs))
    if states.ndim == 2:
        return states.astype(np.float64)
    k = n_states(model)
    if k == 0:
        return obs
    return np.concatenate([np.eye(max(k, int(states.max()) + 1))[states], obs], axis=1)


@dataclass
class LatentView:
    obs: np.ndarray
    """(n, obs_dim) the data points shown."""
    states: np.ndarray
    """(n,) abstract state of each point ((n, dim) codes for continuous models)."""
    points: np.ndarray
    """(n, 3) their projection, inside [-1, 1]³."""
    nodes: np.ndarray
    """(K, 3) one per abstract state (NaN where no shown point encodes to it); (0, 3) for continuous models."""
    mean: np.ndarray
    """PCA: the embedding's mean and (3, D) principal axes."""
    axes: np.ndarray
    centre: np.ndarray
    scale: float
    model: Abstraction

    def project(self, obs: np.ndarray) -> np.ndarray:
        """(m, 3) projection of new observations (e.g. the clicked start and goal)."""
        z = (embed(self.model, np.atleast_2d(obs)) - self.mean) @ self.axes.T
        return _pad3(z - self.centre) / self.scale


def pca_axes(emb: np.ndarray, n: int = 3, max_fit: int = 1000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean and top-n principal axes (n', D), n' = min(n, D), from an SVD of at most `max_fit` points; each
    axis's sign is fixed (largest loading positive) so the view does not flip between runs."""
    fit_on = emb if len(emb) <= max_fit else emb[np.random.default_rng(seed + 1).choice(len(emb), max_fit,
                                                                                        replace=False)]
    mean = fit_on.mean(axis=0)
    _, _, vt = np.linalg.svd(fit_on - mean, full_matrices=False)
    axes = vt[:min(n, vt.shape[0])]
    signs = np.sign(axes[np.arange(len(axes)), np.abs(axes).argmax(axis=1)])
    return mean, axes * np.where(signs == 0, 1.0, signs)[:, None]


def _pad3(z: np.ndarray) -> np.ndarray:
    return z if z.shape[1] >= 3 else np.concatenate([z, np.zeros((len(z), 3 - z.shape[1]))], axis=1)


def latent_view(model: Abstraction, obs: np.ndarray, max_points: int = 3000, seed: int = 0) -> LatentView:
    """Project up to `max_points` of `obs` (a fixed random subset)."""
    obs = np.asarray(obs, dtype=np.float64)
    if len(obs) > max_points:
        obs = obs[np.random.default_rng(seed).choice(len(obs), max_points, replace=False)]
    emb = embed(model, obs)
    mean, axes = pca_axes(emb, seed=seed)
    z = (emb - mean) @ axes.T
    centre = z.mean(axis=0)
    z = _pad3(z - centre)
    scale = float(np.abs(z).max()) or 1.0
    points = z / scale
    states = np.asarray(model.encode(obs))
    k = n_states(model)
    nodes = np.zeros((0, 3))
    if states.ndim == 1 and k:
        sums = np.zeros((k, 3))
        np.add.at(sums, states.astype(int), points)
        counts = np.bincount(states.astype(int), minlength=k)[:, None]
        nodes = np.divide(sums, counts, out=np.full_like(sums, np.nan), where=counts > 0)
    return LatentView(obs, states, points, nodes, mean, axes, centre, scale, model)
