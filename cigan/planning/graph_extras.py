"""The hallucinated graph (`cigan.planning.imagined.HallucinatedGraph`) as checkpoint extras: the config it was
built under, its nodes and the critic's verdict on each candidate hop (one bit each), and each edge's margin check
once all are made. Only trained networks made them, so a checkpoint holding them still holds no training data (the
imagined protocol). `cigan.planning.saved` writes and reads them with the checkpoint."""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["SAVED_PREFIX", "SavedGraph", "hops_digest", "to_extras", "read"]

log = logging.getLogger(__name__)

SAVED_PREFIX = "imagined."
"""Checkpoint extras of a saved hallucinated graph (`HallucinatedGraph.to_extras`) start with this."""

_KEYS = ("config", "nodes", "counts", "verdicts", "hops_sha256")
"""The extras every saved graph has, after SAVED_PREFIX (`margins` may be absent)."""


@dataclass(frozen=True)
class SavedGraph:
    """A saved graph as `read` finds it."""

    nodes: np.ndarray
    ok: np.ndarray
    """The verdict on each of the first look's candidate hops."""
    more_ok: np.ndarray
    """... and on each of the second look's."""
    digest: bytes
    """SHA-256 of those candidate hops (`hops_digest`)."""
    margins: np.ndarray | None
    """Each edge's margin check (packed bits, unpacked: up to 7 more than edges), or None."""


def hops_digest(pairs: np.ndarray, more: np.ndarray) -> bytes:
    """SHA-256 of the candidate hops of both looks, so that a load knows the saved verdicts are of these hops."""
    return hashlib.sha256(pairs.astype(np.int64).tobytes() + more.astype(np.int64).tobytes()).digest()


def to_extras(config: str, nodes: np.ndarray, ok: np.ndarray, more_ok: np.ndarray, digest: bytes,
              margins: np.ndarray | None) -> dict[str, torch.Tensor]:
    """The extras of a graph built under `config` (JSON); `margins`: each edge's margin check passed, or None
    while some are not made."""
    text = np.frombuffer(config.encode(), dtype=np.uint8)
    stored = nodes.astype(np.float32)  # G's outputs are float32: half the bytes, nothing lost ...
    if not np.array_equal(stored, nodes):  # ... unless they are not
        stored = nodes
    values = (torch.from_numpy(text.copy()), torch.from_numpy(stored.copy()),
              torch.tensor([len(ok), len(more_ok)], dtype=torch.int64),
              torch.from_numpy(np.packbits(np.concatenate([ok, more_ok]))),
              torch.from_numpy(np.frombuffer(digest, np.uint8).copy()))
    extras = {f"{SAVED_PREFIX}{k}": v for k, v in zip(_KEYS, values, strict=True)}
    if margins is not None:
        extras[f"{SAVED_PREFIX}margins"] = torch.from_numpy(np.packbits(margins))
    return extras


def read(saved: dict[str, torch.Tensor], config: str, obs_dim: int) -> SavedGraph | None:
    """`to_extras`'s graph, or None (logged) when it was made under another `config` (JSON) or is not a whole saved
    graph of `obs_dim`-dimensional nodes."""
    keys = [f"{SAVED_PREFIX}{k}" for k in _KEYS]
    if not all(k in saved for k in keys):
        log.warning("a saved hallucinated graph lacks %s: the graph is built afresh",
                    [k for k in keys if k not in saved])
        return None
    text, nodes, counts, bits, digest = (saved[k].numpy() for k in keys)
    if text.tobytes().decode(errors="replace") != config:
        log.info("the saved hallucinated graph was built under another config: the graph is built afresh")
        return None
    n_first, n_more = (int(c) for c in counts)
    verdicts = np.unpackbits(bits, count=n_first + n_more).astype(bool) if len(bits) * 8 >= n_first + n_more \
        else None
    if verdicts is None or nodes.ndim != 2 or nodes.shape[1] != obs_dim:
        log.warning("a saved hallucinated graph has nodes of shape %s or too few verdicts: the graph is built "
                    "afresh", nodes.shape)
        return None
    margins = saved.get(f"{SAVED_PREFIX}margins")  # absent in graphs saved before 2026-12-20
    margins = None if margins is None else np.unpackbits(margins.numpy()).astype(bool)
    return SavedGraph(nodes.astype(np.float64), verdicts[:n_first], verdicts[n_first:], digest.tobytes(), margins)
