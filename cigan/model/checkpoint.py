"""Save and load a trained Causal InfoGAN: `model.safetensors` (weights, plus optional extra tensors such as the
planning tables of `cigan.causal_infogan`) and `config.json` (domain, latent type, obs_dim, training config,
format version). Both are written atomically; every problem on load is a `CiganError` naming it.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from cigan.domains import PlanarDomain
from cigan.errors import CiganError
from cigan.io import write_atomic, write_json
from cigan.model.config import TrainConfig
from cigan.model.train import CausalInfoGANModel

FORMAT_VERSION = 1
WEIGHTS = "model.safetensors"
CONFIG = "config.json"
EXTRA_PREFIX = "extra."

__all__ = ["save", "load", "FORMAT_VERSION", "WEIGHTS", "CONFIG"]


def save(model: CausalInfoGANModel, directory: str | Path, *, extras: dict[str, torch.Tensor] | None = None,
         meta: dict | None = None) -> Path:
    """Write `directory`/model.safetensors and `directory`/config.json (the folder is created if missing).

    `extras`: more tensors stored beside the weights (loaded back into `model.extras`); `meta`: JSON-ready
    metadata stored in config.json (loaded back into `model.meta`)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    for k, v in (extras or {}).items():
        tensors[EXTRA_PREFIX + k] = torch.as_tensor(v).detach().contiguous().cpu()
    write_atomic(directory / WEIGHTS, st_save(tensors))
    write_json(directory / CONFIG, {
        "format_version": FORMAT_VERSION,
        "kind": "causal-infogan",
        "domain": model.domain_name,
        "latent": model.config.latent,
        "variant": model.config.variant,
        "obs_dim": model.obs_dim,
        "key_scale": model.key_scale,
        "config": model.config.to_dict(),
        "extras": sorted((extras or {}).keys()),
        "meta": meta or {},
        "train_time_s": model.train_time_s,
    })
    return directory


def load(directory: str | Path, domain: PlanarDomain | str | None = None, *, latent: str | None = None
         ) -> CausalInfoGANModel:
    """Load a checkpoint written by `save`. With `domain` (a domain or its name) or `latent`, a checkpoint of
    another domain / latent type is refused; with a domain, its obs_dim must match too."""
    directory = Path(directory)
    cfg_path, w_path = directory / CONFIG, directory / WEIGHTS
    for p in (cfg_path, w_path):
        if not p.is_file():
            raise CiganError(f"checkpoint file {str(p)!r} not found (expected {CONFIG} and {WEIGHTS} in "
                             f"{str(directory)!r})")
    try:
        info = json.loads(cfg_path.read_text())
        if not isinstance(info, dict):
            raise ValueError("not a JSON object")
    except (ValueError, UnicodeDecodeError) as e:
        raise CiganError(f"{str(cfg_path)!r} is not a valid checkpoint config ({e})") from None
    version = info.get("format_version")
    if version != FORMAT_VERSION:
        raise CiganError(f"{str(cfg_path)!r}: checkpoint format version {version!r}, expected {FORMAT_VERSION}")
    for key in ("domain", "latent", "obs_dim", "config"):
        if key not in info:
            raise CiganError(f"{str(cfg_path)!r}: missing field {key!r}")
    want_domain = domain if isinstance(domain, str) or domain is None else domain.name
    if want_domain is not None and info["domain"] != want_domain:
        raise CiganError(f"checkpoint {str(directory)!r} was trained on domain {info['domain']!r}, "
                         f"expected {want_domain!r}")
    if latent is not None and info["latent"] != latent:
        raise CiganError(f"checkpoint {str(directory)!r} has a {info['latent']!r} latent, expected {latent!r}")
    if isinstance(domain, PlanarDomain) and int(info["obs_dim"]) != domain.obs_dim:
        raise CiganError(f"checkpoint {str(directory)!r} has obs_dim {info['obs_dim']}, domain {domain.name!r} "
                         f"has {domain.obs_dim}")
    if isinstance(info["config"], dict) and "critic_iterations" not in info["config"]:
        info["config"] = {**info["config"], "critic_iterations": 0}  # saved before the critic existed: none
    try:
        config = TrainConfig.from_dict(info["config"])
    except TypeError as e:
        raise CiganError(f"{str(cfg_path)!r}: bad training config ({e})") from None
    if config.latent != info["latent"]:
        raise CiganError(f"{str(cfg_path)!r}: latent {info['latent']!r} disagrees with its config "
                         f"({config.latent!r})")

    try:
        tensors = st_load(w_path.read_bytes())
    except Exception as e:  # safetensors raises its own error types for truncated / corrupted headers
        raise CiganError(f"{str(w_path)!r} is corrupted or truncated ({type(e).__name__}: {e})") from None

    model = CausalInfoGANModel(config, domain_name=info["domain"], obs_dim=int(info["obs_dim"]),
                               key_scale=float(info.get("key_scale", 1.0)))
    state = {k: v for k, v in tensors.items() if not k.startswith(EXTRA_PREFIX)}
    expected = model.state_dict()
    for k in ("obs_shift", "obs_scale"):  # checkpoints from before standardization: identity
        if k in expected and k not in state:
            state[k] = expected[k]
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise CiganError(f"{str(w_path)!r} does not match its config: missing {missing[:5]}, "
                         f"unexpected {unexpected[:5]}")
    for k, v in state.items():
        if tuple(v.shape) != tuple(expected[k].shape):
            raise CiganError(f"{str(w_path)!r}: tensor {k!r} has shape {tuple(v.shape)}, the config implies "
                             f"{tuple(expected[k].shape)} (dimension mismatch)")
    model.load_state_dict(state)
    model.eval()
    model.extras = {k[len(EXTRA_PREFIX):]: v for k, v in tensors.items() if k.startswith(EXTRA_PREFIX)}
    missing_extras = sorted(set(info.get("extras", [])) - set(model.extras))
    if missing_extras:
        raise CiganError(f"{str(w_path)!r} lacks the tensors {missing_extras} named in {CONFIG}")
    model.meta = info.get("meta", {})
    model.train_time_s = info.get("train_time_s")
    return model
