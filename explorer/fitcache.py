"""A disk cache of fitted centroid baselines, so the explorer opens at once after the first launch.

K-means with k = 256 takes ~11 s to fit on two cores; what it learns is only the centroids and the transition
matrix (`Abstraction.fitted_state`), stored here as `.npz` (numpy arrays, no pickle) under `~/.cache/cigan/explorer`
(or $CIGAN_CACHE). The key holds a fingerprint of every field of the domain's dataclass (`fingerprint`), the
method, k and the seed, so an edited maze file never reuses a stale fit. Only the methods `cigan.names` marks
cacheable are kept (K-means, temporal K-means: they encode by the nearest centroid); spectral keeps a neighbour
classifier and is refitted.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import os
import zipfile
from pathlib import Path

import numpy as np

from cigan.abstraction import Abstraction
from cigan.domains import ASSETS, PlanarDomain
from cigan.io import write_atomic
from cigan.names import CACHEABLE

VERSION = 2
"""2: the fingerprint covers every field of the domain's dataclass (1 listed 13 by hand)."""
DEFAULT_DIR = Path(os.environ.get("CIGAN_CACHE", Path.home() / ".cache" / "cigan")) / "explorer"
SHIPPED = ASSETS / "baselines"
"""Read-only fits shipped with the repository (written by `python -m explorer.fitcache`), tried after the cache."""

__all__ = ["CACHEABLE", "DEFAULT_DIR", "SHIPPED", "fingerprint", "load", "load_sample", "make", "save",
           "save_sample"]


def make(domain: PlanarDomain, method: str, n_clusters: int, seed: int) -> Abstraction:
    """An unfitted baseline, as the harness makes it (`cigan.evaluation.methods`). Imported here, not at import
    time: the baselines pull in scipy (and scikit-learn when they fit), which the explorer should not pay before
    its server is up."""
    from cigan.evaluation.methods import method_spec

    return method_spec(method).make(domain, seed=seed, n_clusters=n_clusters)


def fingerprint(domain: PlanarDomain) -> str:
    """A digest of every field of the domain's dataclass (nested dataclasses such as walls field by field,
    arrays such as recorded walks by their bytes), so that any change to what generates the data gives a new
    key. A field marked `metadata={"fingerprint": False}` (the description) is left out."""
    return hashlib.sha1(repr([VERSION, type(domain).__name__, _canonical(domain)]).encode()).hexdigest()[:16]


def _canonical(value):
    """`value` as plain, repr-stable Python: dataclasses as {field: value}, arrays as their digest."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _canonical(getattr(value, f.name)) for f in dataclasses.fields(value)
                if f.metadata.get("fingerprint", True)}
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        return ("array", a.shape, str(a.dtype), hashlib.sha256(a.tobytes()).hexdigest())
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (np.generic,)):
        return value.item()
    return value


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
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):  # a truncated or foreign file
        return None
    template = make(domain, method, k, seed)
    return template.from_fitted_state(domain, {"centroids": centroids, "transition": transition,
                                               "epsilon": np.float64(epsilon)}, **template.get_params())


def save(cache_dir: Path | None, domain: PlanarDomain, method: str, k: int, seed: int, model: Abstraction) -> None:
    """Best effort: a read-only home folder only costs the next launch a refit."""
    state = None if cache_dir is None or method not in CACHEABLE else model.fitted_state()
    if state is None:
        return
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez_compressed(buf, **state)  # mostly-zero transitions: ~20× smaller
        write_atomic(_path(cache_dir, domain, method, k, seed), buf.getvalue())
    except OSError:
        pass


def _sample_path(cache_dir: Path, domain: PlanarDomain, seed: int, n: int) -> Path:
    return cache_dir / f"data-n{n}-s{seed}-{fingerprint(domain)}.npz"


def load_sample(cache_dir: Path | None, domain: PlanarDomain, seed: int, n: int) -> np.ndarray | None:
    """The cached sample of the domain's training observations the views draw (explorer.derived.sample_data of
    `Dataset.generate(domain, seed)`), or None. Generating the data costs ~0.2 s of CPU at start-up."""
    if cache_dir is None:
        return None
    try:
        with np.load(_sample_path(cache_dir, domain, seed, n), allow_pickle=False) as f:
            obs = f["observations"].astype(np.float64)
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):  # a truncated or foreign file
        return None
    return obs if obs.ndim == 2 and obs.shape[1] == domain.obs_dim else None


def save_sample(cache_dir: Path | None, domain: PlanarDomain, seed: int, n: int, obs: np.ndarray) -> None:
    """Best effort, as `save`."""
    if cache_dir is None:
        return
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez_compressed(buf, observations=np.asarray(obs, dtype=np.float64))
        write_atomic(_sample_path(cache_dir, domain, seed, n), buf.getvalue())
    except OSError:
        pass


def main(out: Path = SHIPPED, domains: list[str] | None = None, methods: tuple[str, ...] = CACHEABLE,
         fits: bool = True) -> None:
    """Write the explorer's default baseline fits (k chosen on dev, seed 0) and the sample of training data the
    views draw, for every shipped domain, into `out`, so that a fresh clone opens without fitting or generating
    data (`--no-fits`: only the data samples). Reuses the user cache where it holds a fit."""
    from explorer.registry import ModelRegistry

    registry = ModelRegistry(extra_domains=domains)
    for name in domains or registry.domain_names:
        domain = registry.domain(name)
        for method in methods if fits else ():
            k = registry.clusters(name, method)
            model = registry.get(name, method)
            save(out, domain, method, k, registry.seed, model)
            path = _path(out, domain, method, k, registry.seed)
            print(f"{name} {method} k={k}: {path} ({path.stat().st_size // 1024} KB)", flush=True)
        obs = registry.sample(name)
        save_sample(out, domain, registry.seed, len(obs), obs)
        path = _sample_path(out, domain, registry.seed, len(obs))
        print(f"{name} data sample: {path} ({path.stat().st_size // 1024} KB)", flush=True)
    registry.close()


if __name__ == "__main__":
    import tyro

    tyro.cli(main)
