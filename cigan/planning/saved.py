"""What a Causal InfoGAN checkpoint holds beside the weights (`cigan.model.checkpoint`): the planning tables, the
imagined protocol's hallucinated graph once built, the planning options and each restart's dev feasibility.
`CausalInfoGAN.save` and `load` go through `write` and `read`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from cigan.domains import PlanarDomain
from cigan.errors import CiganError
from cigan.model import checkpoint
from cigan.planning.graph_extras import SAVED_PREFIX
from cigan.planning.options import check_saved
from cigan.planning.tables import PlanningTables

if TYPE_CHECKING:
    from cigan.model.model import CausalInfoGANModel
    from cigan.planning.imagined import HallucinatedGraph

__all__ = ["SavedPlanner", "read", "write"]


@dataclass(frozen=True)
class SavedPlanner:
    """A checkpoint's model with its planning side, as `read` finds it."""

    model: CausalInfoGANModel
    tables: PlanningTables | None
    """None for the continuous latent and for a checkpoint saved without tables."""
    graph: dict[str, torch.Tensor] = field(default_factory=dict)
    """The saved `HallucinatedGraph`'s tensors (`SAVED_PREFIX`), empty if none was built before the save."""
    planning: dict = field(default_factory=dict)
    """The planning options saved (`CausalInfoGAN.planning_options`), checked by kind (`check_saved`)."""
    restart_dev: list[float] = field(default_factory=list)
    """The dev feasibility of each restart of the fit, in training order."""


def write(directory: str | Path, domain: PlanarDomain, model: CausalInfoGANModel, tables: PlanningTables | None,
          graph: HallucinatedGraph | None, planning: dict, restart_dev: list[float]) -> Path:
    """`checkpoint.save` of the model with the tables and the graph as extras, the rest as meta."""
    extras = {} if tables is None else tables.to_extras()
    if graph is not None:  # a load then skips the graph's build
        extras.update(graph.to_extras())
    return checkpoint.save(model, directory, extras=extras, meta={
        "planning": planning, "restart_dev_feasibility": restart_dev, **domain.checkpoint_meta()})


def read(directory: str | Path, domain: PlanarDomain, *, latent: str | None = None) -> SavedPlanner:
    """`checkpoint.load` of a folder `write` wrote (or one saved before the graph or the tables' present layout);
    CiganError naming the folder and the field for a bad one."""
    loaded = checkpoint.load(directory, domain, latent=latent)
    where, cfg = repr(str(directory)), repr(str(Path(directory) / checkpoint.CONFIG))
    domain.check_checkpoint_meta(loaded.meta, where)
    planning = loaded.meta.get("planning", {})
    if not isinstance(planning, dict):
        raise CiganError(f"{cfg}: field 'meta.planning' must be a JSON object, got {planning!r} "
                         f"({type(planning).__name__})")
    check_saved(planning, cfg)
    restart_dev = loaded.meta.get("restart_dev_feasibility", [])
    if not (isinstance(restart_dev, list) and all(isinstance(f, (int, float)) and not isinstance(f, bool)
                                                  for f in restart_dev)):
        raise CiganError(f"{cfg}: field 'meta.restart_dev_feasibility' must be a list of numbers, got "
                         f"{restart_dev!r}")
    graph = {k: v for k, v in loaded.extras.items() if k.startswith(SAVED_PREFIX)}
    table_extras = {k: v for k, v in loaded.extras.items() if not k.startswith(SAVED_PREFIX)}
    tables = None
    if loaded.model.latent.discrete and table_extras:
        tables = PlanningTables.from_extras(table_extras, f"checkpoint {where}")
    return SavedPlanner(loaded.model, tables, graph, planning, [float(f) for f in restart_dev])
