"""A disk cache of fitted centroid baselines, so the explorer opens at once after the first launch.

K-means with k = 256 takes ~11 s to fit on two cores; what it learns is only the centroids and the transition
matrix, stored here as `.npz` (numpy arrays, no pickle) under `~/.cache/cigan/explorer` (or $CIGAN_CACHE).
The key holds a fingerprint of the domain's geometry and data settings, the method, k and the seed, so an
edited maze file never reuses a stale fit. Only baselines that encode by nearest centroid are cached
(K-means, temporal K-means); spectral keeps a neighbour classifier and is refitted.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path

import numpy as np

from cigan.abstraction import Abstraction
from cigan.baselines import KMeansAbstraction, SpectralAbstraction, TemporalKMeansAbstraction
from cigan.domains import PlanarDomain
from cigan.io import write_atomic
from cigan.planning import TransitionGraph

VERSION = 1
DEFAULT_DIR = Path(os.environ.get("CIGAN_CACHE", Path.home() / ".cache" / "cigan")) / "explorer"
CLASSES = {"kmeans": KMeansAbstraction, "temporal-kmeans": TemporalKMeansAbstraction, "spectral": SpectralAbstraction}
CACHEABLE = ("kmeans", "temporal-kmeans")


def make(domain: PlanarDomain, method: str, n_clusters: int, seed: int) -> Abstraction:
    return CLASSES[method](domain, n_clusters=n_clusters, seed=seed)


def fingerprint(domain: PlanarDomain) -> str:
    parts = [VERSION, domain.name, domain.wall_rects.round(9).tolist(), domain.step_std, domain.k_range,
             domain.n_trajectories, domain.trajectory_length, domain.key_scale,
             None if domain.door is None else domain.door.rect, None if domain.key is None else
             (domain.key.x, domain.key.y, domain.key.radius), [w.rect for w in domain.start_regions],
             domain.start_region_fraction, domain.max_tries]
    return hashlib.sha1(repr(parts).encode()).hexdigest()[:16]


def _path(cache_dir: Path, domain: PlanarDomain, method: str, k: int, seed: int) -> Path:
    return cache_dir / f"{method}-k{k}-s{seed}-{fingerprint(domain)}.npz"


def load(cache_dir: Path | None, domain: PlanarDomain, method: str, k: int, seed: int) -> Abstraction | None:
    """The cached fit, or None (no cache, not cacheable, or an unreadable file)."""
    if cache_dir is None or method not in CACHEABLE:
        return None
    path = _path(cache_dir, domain, method, k, seed)
    try:
        with np.load(path, allow_pickle=False) as f:
            centroids, transition, epsilon = f["centroids"], f["transition"], float(f["epsilon"])
    except (OSError, KeyError, ValueError):
        return None
    model = make(domain, method, k, seed)
    model.centroids_ = centroids.astype(np.float64)
    model.graph_ = TransitionGraph(transition, epsilon)
    return model


def save(cache_dir: Path | None, domain: PlanarDomain, method: str, k: int, seed: int, model: Abstraction) -> None:
    """Best effort: a read-only home folder only costs the next launch a refit."""
    if cache_dir is None or method not in CACHEABLE:
        return
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez(buf, centroids=model.centroids_, transition=model.graph_.transition,
                 epsilon=np.float64(model.graph_.epsilon))
        write_atomic(_path(cache_dir, domain, method, k, seed), buf.getvalue())
    except OSError:
        pass
