"""Causal InfoGAN's planning options: which graph and decoder a protocol plans with, which options go together, and
the graph and decoder they build. `cigan.causal_infogan.CausalInfoGAN` holds the options and composes what these
functions return; a checkpoint stores them (`SAVED_KINDS`, checked on load by `check_saved`).

Protocols (`cigan.protocols`): "imagined" plans with the trained networks only, "data" may also read the training
data. A protocol sets the default graph and decoder (`protocol_options`); an option given explicitly overrides it,
and the imagined protocol refuses the options that read data (`DATA_GRAPHS`, `DATA_DECODERS`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

import numpy as np
import torch

from cigan.errors import CiganError
from cigan.names import DATA_DECODERS, DATA_GRAPHS, DECODERS, GRAPHS
from cigan.planning.decoders import EdgePoints, GeneratedWaypoints, PathDecoder, RoutesWaypoints
from cigan.planning.graph import TransitionGraph
from cigan.planning.routes import RoutesDecoder
from cigan.protocols import check_protocol

if TYPE_CHECKING:
    from cigan.model.model import CausalInfoGANModel
    from cigan.planning.tables import PlanningTables

__all__ = ["SAVED_KINDS", "protocol_options", "changed_protocol", "check_options", "check_variant", "check_saved",
           "abstract_graph", "abstract_plans", "routes_decoder", "graph_decoder"]

SAVED_KINDS: dict[str, str] = {"protocol": "str", "graph": "str", "decoder": "str", "epsilon": "probability",
                               "count_self": "bool", "n_samples": "count", "n_interp": "count",
                               "route_radius": "positive"}
"""The planning options (`CausalInfoGAN.PLAN_PARAMS`, in this order) by the kind of value a checkpoint may hold
for each (`check_saved`); the choices of the names are checked by `check_options`."""


def protocol_options(protocol: str) -> dict[str, str]:
    """The planning options a protocol plans with unless given: "data" → the Q-label data graph and the routes
    decoder; "imagined" → the hallucinated graph (its waypoints are G's samples; `decoder` is not used)."""
    return {"data": {"graph": "data", "decoder": "routes"},
            "imagined": {"graph": "hallucinated", "decoder": "generator"}}[check_protocol(protocol)]


def changed_protocol(protocol: str, changes: dict) -> dict:
    """`changes` to options planned under `protocol`: a change of protocol brings the new protocol's graph and
    decoder (None: its defaults) unless `changes` gives them too."""
    if "protocol" in changes and changes["protocol"] != protocol:
        return {"graph": None, "decoder": None, **changes}
    return dict(changes)


def check_options(protocol: str, graph: str | None, decoder: str | None) -> tuple[str, str]:
    """The graph and decoder in use (`graph` / `decoder`, else the protocol's); CiganError naming the options
    that cannot go together."""
    defaults = protocol_options(protocol)  # checks the protocol
    graph = defaults["graph"] if graph is None else graph
    decoder = defaults["decoder"] if decoder is None else decoder
    if graph not in GRAPHS:
        raise CiganError(f"graph must be one of {', '.join(GRAPHS)}, got {graph!r}")
    if decoder not in DECODERS:
        raise CiganError(f"decoder must be one of {', '.join(DECODERS)}, got {decoder!r}")
    if protocol == "imagined" and (graph in DATA_GRAPHS or decoder in DATA_DECODERS):
        raise CiganError(f"protocol 'imagined' plans with the networks only; graph={graph!r} / "
                         f"decoder={decoder!r} read the training data (use protocol='data')")
    return graph, decoder


def check_variant(protocol: str, graph: str, variant: str) -> None:
    """CiganError if `graph` needs what the training `variant` does not train (graph="model": the causal T)."""
    if graph == "model" and variant != "causal":
        hint = "use graph='hallucinated'" if protocol == "imagined" else "use graph='data'"
        raise CiganError(f"graph='model' needs a transition model; variant {variant!r} has none ({hint})")


def check_saved(planning: dict, where: str) -> None:
    """The planning options a checkpoint stores (meta.planning), each by its `SAVED_KINDS` kind; CiganError
    naming `where` and the field, expected vs got."""
    for key, v in planning.items():
        field = f"{where}: field 'meta.planning.{key}'"
        kind = SAVED_KINDS.get(key)
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        if kind is None:
            raise CiganError(f"{field} is not a planning option, expected one of {', '.join(sorted(SAVED_KINDS))}")
        if kind == "str" and not isinstance(v, str):
            raise CiganError(f"{field} must be a string, got {v!r} ({type(v).__name__})")
        if kind == "bool" and not isinstance(v, bool):
            raise CiganError(f"{field} must be true or false, got {v!r} ({type(v).__name__})")
        if kind == "probability" and not (number and 0 < v <= 1):
            raise CiganError(f"{field} must be a number in (0, 1], got {v!r} ({type(v).__name__})")
        if kind == "positive" and not (number and math.isfinite(v) and v > 0):
            raise CiganError(f"{field} must be a finite number > 0, got {v!r} ({type(v).__name__})")
        if kind == "count" and not (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 4096):
            raise CiganError(f"{field} must be an integer from 1 to 4096, got {v!r} ({type(v).__name__})")


def abstract_graph(graph: str, model: CausalInfoGANModel, tables: PlanningTables | None, epsilon: float,
                   count_self: bool) -> TransitionGraph | None:
    """The graph `CausalInfoGAN.plan` searches: the data graph from the tables' pair counts or T's
    (graph="model"); None for the hallucinated graph (which needs the critic) and the continuous latent.
    CiganError for a model that lacks what the graph needs."""
    if graph == "hallucinated":
        if model.critic is None:
            raise CiganError("graph='hallucinated' needs the reachability critic; this model was trained "
                             "without one (critic_iterations=0): retrain, or use protocol='data'")
        return None
    if not model.latent.discrete:
        return None
    if graph == "data":
        if tables is None:
            raise CiganError("graph='data' needs the planning tables (fit, from_model, or a checkpoint saved with "
                             "them)")
        return TransitionGraph.from_counts(tables.pair_counts, epsilon, count_self=count_self)
    if model.config.variant != "causal":
        raise CiganError(f"graph='model' needs a transition model; variant {model.config.variant!r} has none (use "
                         "graph='data')")
    with torch.no_grad():
        return TransitionGraph(model.latent.transition_matrix().double().numpy(), epsilon)


def abstract_plans(graph: str, model: CausalInfoGANModel, transitions: TransitionGraph | None, s_start: np.ndarray,
                   s_goal: np.ndarray, *, n_interp: int) -> list[Sequence | None]:
    """`CausalInfoGAN.plan`: the shortest paths of `transitions` (discrete latents); for the continuous latent a
    linear interpolation of `n_interp` steps from each start code to its goal code; with graph="hallucinated" no
    abstract search, each plan just [start, goal] (the decoder finds the route among G's samples)."""
    if graph == "hallucinated":
        return [[a, b] for a, b in zip(np.asarray(s_start).tolist(), np.asarray(s_goal).tolist())]
    if model.latent.discrete:
        return transitions.shortest_paths(s_start, s_goal)
    s_start, s_goal = np.atleast_2d(s_start), np.atleast_2d(s_goal)
    w = np.linspace(0.0, 1.0, n_interp + 1)[:, None]
    return [(1 - w) * a[None] + w * b[None] for a, b in zip(s_start, s_goal)]


def routes_decoder(model: CausalInfoGANModel, tables: PlanningTables | None, route_radius: float, *, n_samples: int,
                   sequential: bool, seed: int) -> RoutesDecoder | None:
    """The routes and edges decoders' search over the tables (None without tables); a state no training
    observation has gets a generated observation (`GeneratedWaypoints.observation_of`, z seeded by `seed`)."""
    if tables is None:
        return None
    imagine = GeneratedWaypoints(model, n_samples, sequential=sequential, seed=seed)
    return RoutesDecoder(tables.routes, route_radius, missing=imagine.observation_of)


def graph_decoder(decoder: str, model: CausalInfoGANModel, routes: RoutesDecoder | None, *, n_samples: int,
                 seed: int) -> PathDecoder:
    """The decoder `decoder` names over an abstract graph (`cigan.planning.decoders`); the continuous latent always
    generates its waypoints (as a chain with "sequential", else as pairs). `seed`: of the generators' noise."""
    if decoder in DATA_DECODERS and not model.latent.discrete:
        decoder = "generator"
    elif decoder in DATA_DECODERS and routes is None:
        raise CiganError(f"decoder={decoder!r} needs the planning tables (fit, from_model, or a checkpoint saved "
                         "with them)")
    if decoder == "routes":
        return RoutesWaypoints(routes)
    if decoder == "edges":
        return EdgePoints(routes)
    return GeneratedWaypoints(model, n_samples, sequential=decoder == "sequential", seed=seed)
