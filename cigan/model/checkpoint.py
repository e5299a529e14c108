"""Save and load a trained Causal InfoGAN: `model.safetensors` (weights, plus optional extra tensors such as the
planning tables, `cigan.planning.saved`) and `config.json` (domain, latent type, obs_dim, training config, format
version, the SHA-256 of the weights, and the caller's meta, which its caller checks). Every problem on load is a `CiganError` naming it.

The two files are one unit. `save` writes the new weights beside the old ones as `model.safetensors.next`, then
`config.json` (naming the new weights' hash: the commit point, one atomic rename), then renames the `.next` file over
`model.safetensors`. A kill at any moment leaves either the old pair or the new one: before the commit the old
config names the old weights; after it the config names the `.next` weights until the last rename, and `load`
reads whichever file has the hash the config names (a `model.safetensors` that matches neither is refused, never
loaded beside a config it was not saved with). The next `save` finishes or drops a pending `.next` and deletes the
stale temporaries a killed write leaves (`.NAME.XXXX.tmp`). Weights must be finite on save and on load, and every
config field is type-checked and bounded before any tensor is built.

`save(..., storage="float16")` stores the weight matrices and kernels (float32 tensors of two or more dimensions,
the bulk of a network) at half precision and records `"storage": "float16"`; `load` casts them back to float32,
so the model computes in float32 as trained. Biases, norm statistics and 1-d tensors stay float32. It halves a
shipped image model (the rope's w = 32 checkpoint: 11.5 → 5.8 MB) at a relative rounding of each weight of at
most 2⁻¹¹ (≈ 5e-4).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from cigan.domains import PlanarDomain
from cigan.errors import CiganError
from cigan.io import fsync_dir, read_capped, read_text_capped, sha256, stale_temporaries, write_atomic, write_json
from cigan.model.config import LATENTS, TrainConfig
from cigan.model.model import CausalInfoGANModel

FORMAT_VERSION = 1
KIND = "causal-infogan"
WEIGHTS = "model.safetensors"
CONFIG = "config.json"
NEXT = WEIGHTS + ".next"
"""The new weights of a save in progress (or of one killed after its commit point, see the module doc)."""
EXTRA_PREFIX = "extra."
MAX_CONFIG_BYTES = 16 << 20
MAX_WEIGHTS_BYTES = 4 << 30
MAX_OBS_DIM = 64 * 64  # the rope's 64×64 frames are the largest observations
STORAGES = ("float32", "float16")
"""How `save` stores the weight matrices (see the module doc)."""

__all__ = ["save", "load", "Loaded", "recover", "is_checkpoint", "FORMAT_VERSION", "WEIGHTS", "CONFIG", "KIND",
           "STORAGES"]


@dataclass(frozen=True)
class Loaded:
    """What `load` reads: the model (in eval mode) and what was saved beside it, kept off the module."""

    model: CausalInfoGANModel
    extras: dict[str, torch.Tensor] = field(default_factory=dict)
    """The `extras` tensors given to `save`, by name."""
    meta: dict = field(default_factory=dict)
    """The `meta` given to `save`."""


def is_checkpoint(directory: str | Path) -> bool:
    """Whether `directory` holds a config.json of this kind (a Causal InfoGAN checkpoint, complete or not)."""
    try:
        info = json.loads(read_text_capped(Path(directory) / CONFIG, MAX_CONFIG_BYTES, "checkpoint config"))
    except (CiganError, ValueError):
        return False
    return isinstance(info, dict) and info.get("kind", KIND) == KIND and "format_version" in info


def recover(directory: str | Path) -> None:
    """Finish a save killed after its commit point (rename a `.next` whose hash config.json names), drop one killed
    before it, and delete stale temporaries. Run by `save`; `load` reads such a folder without changing it."""
    directory = Path(directory)
    nxt = directory / NEXT
    if nxt.is_file():
        try:
            want = json.loads(read_text_capped(directory / CONFIG, MAX_CONFIG_BYTES, "checkpoint config")
                              ).get("weights_sha256")
        except (CiganError, ValueError, AttributeError):
            want = None
        if want is not None and sha256(read_capped(nxt, MAX_WEIGHTS_BYTES, "checkpoint weights")) == want:
            os.replace(nxt, directory / WEIGHTS)
            fsync_dir(directory)
        else:
            nxt.unlink()
    for name in (WEIGHTS, NEXT, CONFIG):
        for tmp in stale_temporaries(directory, name):
            tmp.unlink(missing_ok=True)


def _check_finite(tensors: dict[str, torch.Tensor], where: str) -> None:
    for k, v in sorted(tensors.items()):
        if v.is_floating_point() and not bool(torch.isfinite(v).all()):
            bad = int((~torch.isfinite(v)).sum())
            raise CiganError(f"{where}: tensor {k!r} has {bad} non-finite value(s) (NaN or inf), expected finite "
                             "weights; the training run diverged (try lower --lr-g / --lr-d)")


def _halved(t: torch.Tensor) -> bool:
    """Whether storage="float16" stores `t` at half precision: float32 matrices and kernels only."""
    return t.dtype == torch.float32 and t.ndim >= 2


def save(model: CausalInfoGANModel, directory: str | Path, *, extras: dict[str, torch.Tensor] | None = None,
         meta: dict | None = None, storage: str = "float32") -> Path:
    """Write `directory`/model.safetensors and `directory`/config.json as one unit (see the module doc; the folder
    is created if missing). Non-finite weights are refused: nothing is written.

    `extras`: more tensors stored beside the weights; `meta`: JSON-ready metadata stored in config.json (both
    come back with the model from `load`); `storage`: one of `STORAGES` (see the module doc)."""
    directory = Path(directory)
    if storage not in STORAGES:
        raise CiganError(f"checkpoint storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    if directory.exists() and not directory.is_dir():
        raise CiganError(f"cannot save a checkpoint to {str(directory)!r}: it is a file, expected a folder")
    tensors = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    _check_finite(tensors, f"refusing to save {str(directory)!r}")
    for k, v in (extras or {}).items():
        tensors[EXTRA_PREFIX + k] = torch.as_tensor(v).detach().contiguous().cpu()
    if storage == "float16":
        if any(bool((v.abs() > torch.finfo(torch.float16).max).any()) for v in tensors.values() if _halved(v)):
            raise CiganError(f"refusing to save {str(directory)!r} at float16: a weight exceeds float16's range "
                             f"({torch.finfo(torch.float16).max:g}); save it at float32")
        tensors = {k: v.half() if _halved(v) else v for k, v in tensors.items()}
    data = st_save(tensors)
    config = {
        "format_version": FORMAT_VERSION,
        "kind": KIND,
        "domain": model.domain_name,
        "latent": model.config.latent,
        "variant": model.config.variant,
        "obs_dim": model.obs_dim,
        "key_scale": model.key_scale,
        "config": model.config.to_dict(),
        "extras": sorted((extras or {}).keys()),
        "meta": meta or {},
        "train_time_s": model.train_time_s,
        "weights_sha256": sha256(data),
        **({"storage": storage} if storage != "float32" else {}),  # float32 checkpoints stay as they were
    }
    try:
        json.dumps(config, allow_nan=False)  # a config that cannot be written fails before any file is touched
    except (TypeError, ValueError) as e:
        raise CiganError(f"refusing to save {str(directory)!r}: its config is not valid JSON ({e})") from None
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CiganError(f"cannot create the checkpoint folder {str(directory)!r}: {e.strerror or e}") from None
    recover(directory)
    write_atomic(directory / NEXT, data)
    write_json(directory / CONFIG, config)  # the commit point: from here on the checkpoint is the new one
    os.replace(directory / NEXT, directory / WEIGHTS)
    fsync_dir(directory)
    return directory


def load(directory: str | Path, domain: PlanarDomain | str | None = None, *, latent: str | None = None) -> Loaded:
    """Load a checkpoint written by `save`: the model with its extras and meta (`Loaded`). With `domain` (a domain
    or its name) or `latent`, a checkpoint of another domain / latent type is refused; with a domain, its obs_dim
    must match too."""
    directory = Path(directory)
    cfg_path, w_path = directory / CONFIG, directory / WEIGHTS
    if not directory.is_dir():
        raise CiganError(f"checkpoint folder {str(directory)!r} " +
                         ("is a file, expected a folder" if directory.exists() else "does not exist"))
    for p in (cfg_path, w_path):
        if not p.exists() and not (p == w_path and (directory / NEXT).is_file()):
            raise CiganError(f"checkpoint file {str(p)!r} not found (expected {CONFIG} and {WEIGHTS} in "
                             f"{str(directory)!r})")
    try:
        info = json.loads(read_text_capped(cfg_path, MAX_CONFIG_BYTES, "checkpoint config"))
        if not isinstance(info, dict):
            raise ValueError(f"not a JSON object but a {type(info).__name__}")
    except ValueError as e:
        raise CiganError(f"{str(cfg_path)!r} is not a valid checkpoint config ({e})") from None
    info = _check_info(info, cfg_path)
    if isinstance(domain, PlanarDomain) and not domain.has_oracle and info["obs_dim"] != domain.obs_dim:
        # recorded data: a different --dims also renames the domain; say what is wrong, not just the name
        raise CiganError(f"checkpoint {str(directory)!r} was trained on {info['obs_dim']}-dimensional observations "
                         f"({info['domain']!r}), the data {domain.name!r} has {domain.obs_dim}: choose the same "
                         "--obs-field and --dims as for training")
    want_domain = domain if isinstance(domain, str) or domain is None else domain.name
    if want_domain is not None and info["domain"] != want_domain:
        raise CiganError(f"checkpoint {str(directory)!r} was trained on domain {info['domain']!r}, "
                         f"expected {want_domain!r}")
    if latent is not None and info["latent"] != latent:
        raise CiganError(f"checkpoint {str(directory)!r} has a {info['latent']!r} latent, expected {latent!r}")
    if isinstance(domain, PlanarDomain) and info["obs_dim"] != domain.obs_dim:
        raise CiganError(f"checkpoint {str(directory)!r} has obs_dim {info['obs_dim']}, domain {domain.name!r} "
                         f"has {domain.obs_dim}")
    if "critic_iterations" not in info["config"]:
        info["config"] = {**info["config"], "critic_iterations": 0}  # saved before the critic existed: none
    if "critic_features" not in info["config"]:
        info["config"] = {**info["config"], "critic_features": 96}  # a critic saved before the 4th scale
    if "coverage_iterations" not in info["config"]:
        info["config"] = {**info["config"], "coverage_iterations": 0}  # G saved before the coverage phase
    try:
        config = TrainConfig.from_dict(info["config"])
    except (CiganError, TypeError) as e:
        raise CiganError(f"{str(cfg_path)!r}: bad training config, field \"config\": {e}") from None
    if config.latent != info["latent"]:
        raise CiganError(f"{str(cfg_path)!r}: latent {info['latent']!r} disagrees with its config "
                         f"({config.latent!r})")
    if config.network == "mlp" and info["obs_dim"] > 64:
        raise CiganError(f"{str(cfg_path)!r}: field \"obs_dim\" is {info['obs_dim']}, expected at most 64 for the "
                         "MLP networks (the 2D domains have 2 or 3)")

    tensors = _parse(_read_weights(directory, info.get("weights_sha256")), w_path)
    if info["storage"] == "float16":  # stored at half precision: computed at float32, as trained
        tensors = {k: v.float() if v.dtype == torch.float16 else v for k, v in tensors.items()}

    model = CausalInfoGANModel(config, domain_name=info["domain"], obs_dim=info["obs_dim"],
                               key_scale=info["key_scale"])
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
    for k, v in sorted(state.items()):  # sorted: the same file always names the same tensor
        if tuple(v.shape) != tuple(expected[k].shape):
            raise CiganError(f"{str(w_path)!r}: tensor {k!r} has shape {tuple(v.shape)}, the config implies "
                             f"{tuple(expected[k].shape)} (dimension mismatch)")
        if v.dtype != expected[k].dtype:
            raise CiganError(f"{str(w_path)!r}: tensor {k!r} is {v.dtype}, expected {expected[k].dtype}")
    _check_finite(state, repr(str(w_path)))
    model.load_state_dict(state)
    model.eval()
    extras = {k[len(EXTRA_PREFIX):]: v for k, v in tensors.items() if k.startswith(EXTRA_PREFIX)}
    missing_extras = sorted(set(info["extras"]) - set(extras))
    if missing_extras:
        raise CiganError(f"{str(w_path)!r} lacks the tensors {missing_extras} named in {CONFIG}")
    if model.latent.discrete:
        _check_tables(extras, model.latent.num_states, info["obs_dim"], w_path)
    model.train_time_s = info.get("train_time_s")
    return Loaded(model, extras, info["meta"])


def _parse(data: bytes, w_path: Path) -> dict[str, torch.Tensor]:
    try:
        return st_load(data)
    except Exception as e:  # safetensors raises its own error types for truncated / corrupted headers
        raise CiganError(f"{str(w_path)!r} is corrupted or truncated ({type(e).__name__}: {e})") from None


def _read_weights(directory: Path, want: str | None) -> bytes:
    """The weights whose hash config.json names: model.safetensors, or the `.next` of a save killed after its
    commit point. Checkpoints from before the hash (the shipped ones) have no `weights_sha256`: read as they are."""
    w_path, nxt = directory / WEIGHTS, directory / NEXT
    if w_path.exists():
        data = read_capped(w_path, MAX_WEIGHTS_BYTES, "checkpoint weights")
        if want is None or sha256(data) == want:
            return data
    if want is not None and nxt.is_file():
        data = read_capped(nxt, MAX_WEIGHTS_BYTES, "checkpoint weights")
        if sha256(data) == want:
            return data
    if w_path.exists():
        _parse(data, w_path)  # a truncated or garbage file says so first
    raise CiganError(f"{str(w_path)!r} does not match {str(directory / CONFIG)!r} (its SHA-256 is not the "
                     "weights_sha256 the config names): the two files come from different saves; save or train "
                     "the checkpoint again")


def _field(info: dict, key: str, cfg_path: Path, kind: str, *, required: bool = True, default=None):
    """info[key] checked against `kind` ("str", "int", "number", "list", "dict"); a one-line error otherwise."""
    if key not in info:
        if required:
            raise CiganError(f"{str(cfg_path)!r}: missing field {key!r}")
        return default
    v = info[key]
    ok = {"str": lambda: isinstance(v, str),
          "int": lambda: isinstance(v, int) and not isinstance(v, bool),
          "number": lambda: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v),
          "list": lambda: isinstance(v, list),
          "dict": lambda: isinstance(v, dict)}[kind]()
    if not ok:
        expected = {"str": "a string", "int": "an integer", "number": "a finite number", "list": "a list",
                    "dict": "a JSON object"}[kind]
        raise CiganError(f"{str(cfg_path)!r}: field {key!r} must be {expected}, got {v!r} ({type(v).__name__})")
    return v


def _check_info(info: dict, cfg_path: Path) -> dict:
    """config.json's fields type-checked and bounded (before any tensor is built); returns them normalised."""
    version = info.get("format_version")
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise CiganError(f"{str(cfg_path)!r}: checkpoint format version {version!r}, expected {FORMAT_VERSION}")
    kind = _field(info, "kind", cfg_path, "str", required=False, default=KIND)
    if kind != KIND:
        raise CiganError(f"{str(cfg_path)!r}: field 'kind' is {kind!r}, expected {KIND!r}")
    out = dict(info)
    _field(info, "domain", cfg_path, "str")
    latent = _field(info, "latent", cfg_path, "str")
    if latent not in LATENTS:
        raise CiganError(f"{str(cfg_path)!r}: field 'latent' must be one of {', '.join(LATENTS)}, got {latent!r}")
    obs_dim = _field(info, "obs_dim", cfg_path, "int")
    if not 1 <= obs_dim <= MAX_OBS_DIM:
        raise CiganError(f"{str(cfg_path)!r}: field 'obs_dim' must be from 1 to {MAX_OBS_DIM}, got {obs_dim}")
    out["key_scale"] = float(_field(info, "key_scale", cfg_path, "number", required=False, default=1.0))
    if not out["key_scale"] > 0:
        raise CiganError(f"{str(cfg_path)!r}: field 'key_scale' must be > 0, got {out['key_scale']}")
    _field(info, "config", cfg_path, "dict")
    extras = _field(info, "extras", cfg_path, "list", required=False, default=[])
    if not all(isinstance(e, str) for e in extras):
        raise CiganError(f"{str(cfg_path)!r}: field 'extras' must be a list of tensor names, got {extras!r}")
    out["extras"] = extras
    if info.get("train_time_s") is not None:
        _field(info, "train_time_s", cfg_path, "number")
    want = _field(info, "weights_sha256", cfg_path, "str", required=False)
    if want is not None and (len(want) != 64 or any(c not in "0123456789abcdef" for c in want)):
        raise CiganError(f"{str(cfg_path)!r}: field 'weights_sha256' must be 64 hex digits, got {want!r}")
    out["meta"] = _field(info, "meta", cfg_path, "dict", required=False, default={})
    out["storage"] = _field(info, "storage", cfg_path, "str", required=False, default="float32")
    if out["storage"] not in STORAGES:
        raise CiganError(f"{str(cfg_path)!r}: field 'storage' must be one of {', '.join(STORAGES)}, "
                         f"got {out['storage']!r}")
    return out


def _check_tables(extras: dict[str, torch.Tensor], n_states: int, d: int, w_path: Path) -> None:
    """The planning tables' shapes (and labels' range) against the model's n_states and obs_dim, so that a wrong
    table is a load error and not an index error at the first plan."""
    walks = extras.get("routes.walks")
    shapes = {"pair_counts": (n_states, n_states), "routes.state_means": (n_states, d),
              **{f"routes.{k}": (n_states, n_states, d) for k in ("exits", "entries", "crossings",
                                                                   "crossing_entries")}}
    if walks is not None:
        if walks.ndim != 3 or walks.shape[2] != d:
            raise CiganError(f"{str(w_path)!r}: tensor 'extra.routes.walks' has shape {tuple(walks.shape)}, "
                             f"expected (walks, steps, {d})")
        shapes["routes.labels"] = tuple(walks.shape[:2])
    for k, shape in shapes.items():
        if k in extras and tuple(extras[k].shape) != shape:
            raise CiganError(f"{str(w_path)!r}: tensor 'extra.{k}' has shape {tuple(extras[k].shape)}, expected "
                             f"{shape} ({n_states} states, obs_dim {d})")
    for k in ("routes.labels", "route_labels"):
        if k in extras and len(extras[k]) and not bool(((extras[k] >= 0) & (extras[k] < n_states)).all()):
            raise CiganError(f"{str(w_path)!r}: tensor 'extra.{k}' has labels outside 0..{n_states - 1}")
