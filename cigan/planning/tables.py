"""Causal InfoGAN's planning tables: what the data protocol reads from Q's labels of the training data (the data
graph's counts, the routes and edges decoders' tables), saved in the checkpoint beside the weights."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from cigan.data import Dataset
from cigan.errors import CiganError
from cigan.planning.routes import RouteTables

if TYPE_CHECKING:
    from cigan.model.model import CausalInfoGANModel

__all__ = ["PlanningTables"]


@dataclass(frozen=True)
class PlanningTables:
    """What the data protocol reads, from Q's labels of the training data: the counts of the data graph and the
    tables of the routes and edges decoders. Stored in the checkpoint beside the weights (`to_arrays`)."""

    pair_counts: np.ndarray
    """(S, S) training pairs (o, o') by (Q label of o, Q label of o'), pairs that stay in one state included."""
    routes: RouteTables

    @classmethod
    def of(cls, model: CausalInfoGANModel, data: Dataset) -> "PlanningTables | None":
        """`build`'s tables for a discrete latent; None for the continuous one (it plans by interpolating codes)."""
        return cls.build(model, data) if model.latent.discrete else None

    @classmethod
    def build(cls, model: CausalInfoGANModel, data: Dataset) -> "PlanningTables":
        n_states = model.latent.num_states
        lab, lab_next = model.encode_index(data.o), model.encode_index(data.o_next)
        counts = np.zeros((n_states, n_states))
        np.add.at(counts, (lab, lab_next), 1.0)
        labels = model.encode_index(data.observations).reshape(data.trajectories.shape[:2])
        routes = RouteTables.build(labels, data.trajectories, n_states, pairs=(data.o, data.o_next, lab, lab_next))
        return cls(counts, routes)

    def by_field(self) -> dict[str, np.ndarray]:
        """The arrays by field name: "pair_counts" and each `RouteTables` field ("state_means", "walks", ...)."""
        routes = self.routes
        return {"pair_counts": self.pair_counts, **{k: getattr(routes, k) for k in routes.__dataclass_fields__}}

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Named arrays for the checkpoint: "pair_counts" and "routes.FIELD" (float32, labels int32)."""
        return {"pair_counts": self.pair_counts.astype(np.float32),
                **{f"routes.{k}": v for k, v in self.routes.to_arrays().items()}}

    @classmethod
    def from_arrays(cls, arrays: dict) -> "PlanningTables":
        """Inverse of `to_arrays`; also reads the layout of checkpoints saved before it (`_from_legacy_arrays`)."""
        arrays = {k: np.asarray(v) for k, v in arrays.items()}
        if "routes.walks" not in arrays:
            return _from_legacy_arrays(arrays)
        routes = RouteTables.from_arrays({k[len("routes."):]: v for k, v in arrays.items() if k.startswith("routes.")})
        return cls(arrays["pair_counts"].astype(np.float64), routes)

    def to_extras(self) -> dict[str, torch.Tensor]:
        """`to_arrays` as tensors: the extras `cigan.model.checkpoint.save` stores beside the weights."""
        return {k: torch.from_numpy(v) for k, v in self.to_arrays().items()}

    @classmethod
    def from_extras(cls, extras: dict[str, torch.Tensor], where: str) -> "PlanningTables":
        """Inverse of `to_extras` (the extras `cigan.model.checkpoint.load` returns); a missing table is a
        CiganError naming `where`."""
        try:
            return cls.from_arrays({k: v.numpy() for k, v in extras.items()})
        except KeyError as e:
            raise CiganError(f"{where} has incomplete planning tables ({e})") from None


def _from_legacy_arrays(a: dict[str, np.ndarray]) -> PlanningTables:
    """The first checkpoint layout (the shipped models): the walks flattened as "route_points" with
    "route_labels" stored as floats and the walk length as "route_length"; "state_counts" unused."""
    length, d = int(a["route_length"].ravel()[0]), a["route_points"].shape[1]
    routes = RouteTables(walks=a["route_points"].astype(np.float64).reshape(-1, length, d),
                         labels=a["route_labels"].astype(np.int64).reshape(-1, length),
                         **{k: a[k].astype(np.float64) for k in ("state_means", "exits", "entries", "crossings",
                                                                 "crossing_entries")})
    return PlanningTables(a["pair_counts"].astype(np.float64), routes)
