"""The resumable state of a training run (`cigan.model.train.train(state_path=...)`): one safetensors file written
atomically every `every` iterations, so a kill leaves the previous state or the new one.

It holds everything the loop's future depends on: the model's parameters and buffers, both Adam optimisers' moments
and step counts, the state of the training torch.Generator (batches, noise, codes) and of torch's global RNG, the
loss accumulator between two log points, the loss history and the elapsed time. Restored into a freshly built model
and optimisers, the loop continues exactly as the uninterrupted run (bit for bit on the same machine and torch
version). A fingerprint (training config, domain, a hash of the training pairs) makes a state of another run a
clean error instead of a silent mix.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from cigan.errors import CiganError
from cigan.io import read_capped, stale_temporaries, write_atomic

FORMAT = "cigan-train-state"
VERSION = 1
MAX_BYTES = 8 << 30

__all__ = ["TrainState"]


@dataclass
class TrainState:
    path: Path
    """The state file (its folder must exist)."""
    every: int
    """Save every this many iterations (and after the last one)."""
    fingerprint: dict
    """What must match for a saved state to be resumed (JSON-ready)."""

    def exists(self) -> bool:
        return self.path.is_file()

    def save(self, model: torch.nn.Module, optimisers: dict[str, torch.optim.Optimizer], gen: torch.Generator,
             iteration: int, history: dict, acc: torch.Tensor, n_acc: int, elapsed_s: float,
             extra: dict[str, torch.Tensor] | None = None) -> None:
        """`extra`: more tensors the loop's future depends on (G's weight average), restored by name."""
        tensors = {f"model.{k}": v.detach().contiguous().cpu().clone() for k, v in model.state_dict().items()}
        tensors.update({f"extra.{k}": v.detach().contiguous().cpu().clone() for k, v in (extra or {}).items()})
        for name, opt in optimisers.items():
            for i, st in opt.state_dict()["state"].items():
                for k, v in st.items():
                    tensors[f"{name}.{i}.{k}"] = torch.as_tensor(v).detach().contiguous().cpu().clone()
        tensors["rng.train"] = gen.get_state()
        tensors["rng.torch"] = torch.get_rng_state()
        tensors["acc"] = acc.detach().clone()
        meta = {"format": FORMAT, "version": str(VERSION), "iteration": str(iteration), "n_acc": str(n_acc),
                "elapsed_s": repr(float(elapsed_s)), "fingerprint": json.dumps(self.fingerprint, sort_keys=True),
                "history": json.dumps(history)}
        for tmp in stale_temporaries(self.path.parent, self.path.name):
            tmp.unlink(missing_ok=True)
        write_atomic(self.path, st_save(tensors, metadata=meta))

    def restore(self, model: torch.nn.Module, optimisers: dict[str, torch.optim.Optimizer], gen: torch.Generator,
                history: dict, acc: torch.Tensor, extra: dict[str, torch.Tensor] | None = None
                ) -> tuple[int, int, float]:
        """Load the state into `model`, `optimisers`, `gen`, torch's RNG, `history`, `acc` and the `extra` tensors
        (in place); returns (iteration, n_acc, elapsed_s)."""
        where = str(self.path)
        data = read_capped(self.path, MAX_BYTES, "training state")
        try:
            header_len = int.from_bytes(data[:8], "little")
            meta = json.loads(data[8:8 + header_len]).get("__metadata__") or {}  # st_load drops the metadata
            tensors = st_load(data)
        except Exception as e:
            raise CiganError(f"training state {where!r} is corrupted or truncated ({type(e).__name__}: {e})") from None
        if meta.get("format") != FORMAT or meta.get("version") != str(VERSION):
            raise CiganError(f"{where!r} is not a training state of this version (format {meta.get('format')!r} "
                             f"version {meta.get('version')!r}, expected {FORMAT!r} version {VERSION})")
        try:
            saved = json.loads(meta["fingerprint"])
            iteration, n_acc, elapsed = int(meta["iteration"]), int(meta["n_acc"]), float(meta["elapsed_s"])
            saved_history = json.loads(meta["history"])
        except (KeyError, ValueError) as e:
            raise CiganError(f"training state {where!r} has a bad header ({type(e).__name__}: {e})") from None
        want = json.loads(json.dumps(self.fingerprint, sort_keys=True))
        if saved != want:
            diff = sorted(k for k in set(saved) | set(want) if saved.get(k) != want.get(k))
            detail = diff[0]
            if diff == ["config"]:
                keys = sorted(k for k in set(saved["config"]) | set(want["config"])
                              if saved["config"].get(k) != want["config"].get(k))
                detail = ", ".join(f"config.{k}: saved {saved['config'].get(k)!r}, now {want['config'].get(k)!r}"
                                   for k in keys[:3])
            raise CiganError(f"training state {where!r} belongs to another run ({detail}); resume with the run's "
                             "own settings, or start a new run")
        try:
            state = {k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")}
            model.load_state_dict(state)
            for name, opt in optimisers.items():
                sd = opt.state_dict()
                per: dict[int, dict] = {}
                for k, v in tensors.items():
                    if k.startswith(name + "."):
                        i, field = k[len(name) + 1:].split(".", 1)
                        per.setdefault(int(i), {})[field] = v
                opt.load_state_dict({"state": per, "param_groups": sd["param_groups"]})
            gen.set_state(tensors["rng.train"])
            torch.set_rng_state(tensors["rng.torch"])
            acc.copy_(tensors["acc"])
            for k, v in (extra or {}).items():
                v.copy_(tensors[f"extra.{k}"])
        except (KeyError, RuntimeError, ValueError) as e:
            raise CiganError(f"training state {where!r} does not fit this model ({type(e).__name__}: "
                             f"{str(e).splitlines()[0]})") from None
        history.clear()
        history.update(saved_history)
        return iteration, n_acc, elapsed
