"""What a map draws for a default model, saved to disk, so that a tab is drawn before the model has loaded.

Loading a Causal InfoGAN checkpoint imports torch (≈ 1.4 s of the explorer's 3 s launch on one core, measured
with `python benchmarks/explorer_launch.py`), and nothing of its map can be drawn without it: the cluster map and
the latent view are its encoder's answers. The answers do not change between launches, so they are kept here — the
cluster images, the latent view (points, nodes, PCA), the state centres and the fitted transition graph — as `.npz`
(numpy arrays, no pickle) under `assets/views` for the shipped models (written by `python -m explorer.saved_views`)
and in the user's fit cache for any other, and a tab draws them at once. They stand in only until the model has
loaded: then its views are computed afresh (`explorer.derived.model_views`) and drawn over them, and the map
plans only from then on, so a stale file could mislead only until the model is in;
tests/test_explorer_saved_views.py checks that the shipped ones equal a fresh computation.

A file's key holds everything the views depend on: the domain's fingerprint (`explorer.fitcache.fingerprint`), the
method, the model's file digest (a checkpoint) or k (a cached baseline: K-means, temporal K-means, whose fit is a
function of it and the seed), the data seed, the raster size, the number of data points and `VERSION`. The data
points themselves are not stored: they are the registry's sample of the domain's data (`ModelRegistry.sample`,
shipped in `assets/baselines`), which the same key fixes. Methods with neither (the
spectral baseline, the replay graph, a live training run) are not saved.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from cigan.domains import ASSETS, PlanarDomain
from cigan.io import hash_checkpoint, write_atomic
from cigan.names import CACHEABLE
from explorer import fitcache
from explorer.derived import DATA_POINTS, RASTER, ModelViews
from explorer.latent import LatentView

VERSION = 1
"""Bump when what `explorer.derived.model_views` computes changes: older files are then ignored."""
SHIPPED = ASSETS / "views"
"""Read-only views of the shipped default models (`main`), tried after the user's cache."""


def key(domain: PlanarDomain, method: str, *, checkpoint: Path | None = None, k: int | None = None,
        seed: int = 0) -> str | None:
    """The file name of `method`'s views on `domain`, or None where nothing identifies its fit (see the module
    docstring). `checkpoint`: a Causal InfoGAN's folder; `k`, `seed`: a cached baseline's."""
    if checkpoint is not None:
        try:
            fit = "ckpt-" + hash_checkpoint(checkpoint).hexdigest()[:16]
        except OSError:
            return None
    elif method in CACHEABLE and k is not None:
        fit = f"k{k}-s{seed}"
    else:
        return None
    kind = method.split(":")[0]  # a checkpoint is named by its digest, not by where it lies
    tag = hashlib.sha1(repr([VERSION, RASTER, DATA_POINTS, seed, kind, fit]).encode()).hexdigest()[:12]
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in kind)
    return f"views-{safe}-{fitcache.fingerprint(domain)}-{tag}.npz"


def save(folder: Path | None, name: str | None, views: ModelViews) -> Path | None:
    """Write `views` (best effort, atomically: a read-only folder only costs the next launch the model's load)."""
    if folder is None or name is None:
        return None
    lv = views.latent
    meta = {"version": VERSION, "n_states": int(views.n_states), "abstract": bool(views.abstract),
            "family": views.family, "scale": float(lv.scale), "epsilon": views.epsilon,
            "epsilon_tunable": bool(views.epsilon_tunable)}
    arrays = {"meta": np.frombuffer(json.dumps(meta).encode(), np.uint8),
              "states": _compact(np.asarray(lv.states)), "points": lv.points.astype(np.float32),
              "nodes": lv.nodes.astype(np.float32),
              "mean": lv.mean, "axes": lv.axes, "centre": lv.centre, "centres": views.centres,
              "n_images": np.int64(len(views.cluster_images))}
    for i, image in enumerate(views.cluster_images):
        arrays[f"image{i}"] = np.asarray(image)
    if views.transition is not None:
        arrays["transition"] = views.transition
    try:
        folder.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        path = folder / name
        write_atomic(path, buf.getvalue())
        return path
    except OSError:
        return None


def _compact(states: np.ndarray) -> np.ndarray:
    """Abstract-state ids as int32 (codes of a continuous model as float32): a third of the file."""
    return states.astype(np.int32 if np.issubdtype(states.dtype, np.integer) else np.float32)


def load(folders, name: str | None, domain: PlanarDomain, obs: np.ndarray) -> ModelViews | None:
    """The saved views named `name` from the first of `folders` that holds a readable, current file, as a
    `ModelViews` without its model (None where there is none). `obs`: the data points they were computed on (the
    registry's sample of the domain's data, `ModelRegistry.sample`: not stored twice)."""
    if name is None:
        return None
    for folder in folders:
        if folder is None:
            continue
        try:
            with np.load(Path(folder) / name, allow_pickle=False) as f:
                meta = json.loads(f["meta"].tobytes().decode())
                if meta.get("version") != VERSION:
                    continue
                images = [f[f"image{i}"] for i in range(int(f["n_images"]))]
                lv = LatentView(obs, f["states"], f["points"].astype(np.float64), f["nodes"].astype(np.float64),
                                f["mean"], f["axes"], f["centre"], float(meta["scale"]), None)
                centres = f["centres"]
                transition = f["transition"] if "transition" in f.files else None
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):  # a truncated or foreign file
            continue
        if obs.ndim != 2 or obs.shape[1] != domain.obs_dim or len(lv.points) != len(obs) or len(lv.states) != len(obs):
            continue
        return ModelViews(None, int(meta["n_states"]), images, lv, centres, bool(meta["abstract"]),
                          family=str(meta["family"]), transition=transition, epsilon=meta["epsilon"],
                          epsilon_tunable=bool(meta["epsilon_tunable"]))
    return None


def main(out: Path = SHIPPED, domains: list[str] | None = None) -> None:
    """Write the views of every shipped domain's default pair of methods into `out` (run after a shipped model or
    baseline fit changes; tests/test_explorer_saved_views.py says when)."""
    from explorer.derived import model_views
    from explorer.registry import ModelRegistry

    registry = ModelRegistry(extra_domains=domains)
    for name in domains or registry.domain_names:
        domain = registry.domain(name)
        for method in registry.default_pair(name):
            file = registry.views_key(name, method)
            if file is None:
                print(f"{name} {method}: nothing identifies its fit; not saved", flush=True)
                continue
            views = model_views(domain, registry.get(name, method), registry.sample(name))
            path = save(out, file, views)
            print(f"{name} {method}: {path} ({path.stat().st_size // 1024} KB)", flush=True)
    registry.close()


if __name__ == "__main__":
    import tyro

    tyro.cli(main)
