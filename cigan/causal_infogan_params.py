"""The parameters of Causal InfoGAN (`cigan.causal_infogan.CausalInfoGAN`): stored as the constructor got them
(scikit-learn's contract, `cigan.abstraction`), the graph and decoder they resolve to under the protocol, and the
check of which go together (`cigan.planning.options`)."""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

from cigan.abstraction import Abstraction
from cigan.domains import PlanarDomain
from cigan.errors import CiganError
from cigan.model.config import TrainConfig
from cigan.names import Decoder, Graph, Protocol
from cigan.planning.options import SAVED_KINDS, changed_protocol, check_options, check_variant, protocol_options
from cigan.planning.routes import ROUTE_RADIUS

__all__ = ["CausalInfoGANParams"]

P = TypeVar("P", bound="CausalInfoGANParams")


class CausalInfoGANParams(Abstraction):
    """Causal InfoGAN's parameters (`cigan.causal_infogan.CausalInfoGAN` is the trained planner made with them).

    The constructor stores its arguments as given; `check_params` (run by `fit`, `load` and `from_model`) checks
    them, so a bad choice is a CiganError before any training. `with_params` re-plans a trained model with other
    `PLAN_PARAMS`.

    Args:
        domain: the planar domain.
        seed: training seed (TrainConfig.seed).
        protocol: "data" (default) or "imagined"; sets `graph` and `decoder` when they are not given
            (`protocol_options`).
        graph: "data", "model" or "hallucinated" (see `cigan.causal_infogan`); None: the protocol's
            (`planning_graph` is the one in use).
        decoder: "routes", "edges", "generator" or "sequential"; None: the protocol's (`planning_decoder`).
        route_radius: decoder "routes": links between observations closer than this (`cigan.planning.routes`).
        epsilon: edge threshold ε on P(s'|s) (data graph) or T(s'|s) (model graph); e⁻³ ≈ 0.05 as the authors.
        count_self: data graph — count pairs that stay in one state (see TransitionGraph.from_labels).
        n_samples: generator decoders — best of this many noise samples z, scored by D.
        n_interp: continuous latent — interpolation steps between start and goal codes.
        restarts: train up to this many models (seeds seed, seed + 1000, ...) and keep the one with the best
            feasibility on the domain's dev pairs (never the test pairs), stopping at the first that reaches
            `restart_target`. The time of every restart is part of `fit`. Why: on some seeds one state mixes two
            sides of a wall or two key layers, and one false edge answers half of door-key's unreachable pairs
            with a plan (see README).
        restart_target: dev feasibility at which no further restart is trained.
        progress: show a tqdm bar while training.
        log_dir: TensorBoard log folder for training (None: no logs).
        **config: any TrainConfig field (latent, iterations, lr_g, ...).
    """

    PLAN_PARAMS = tuple(SAVED_KINDS)  # the options a checkpoint stores: one list (cigan.planning.options)

    def __init__(self, domain: PlanarDomain, *, seed: int = 0, protocol: Protocol = "data", graph: Graph | None = None,
                 decoder: Decoder | None = None, epsilon: float = 0.05, count_self: bool = False, n_samples: int = 32,
                 n_interp: int = 10, route_radius: float = ROUTE_RADIUS, restarts: int = 1,
                 restart_target: float = 0.99, progress: bool = True, log_dir: str | Path | None = None,
                 **config) -> None:
        self.domain = domain
        self.seed = seed
        self.protocol = protocol
        self.graph = graph
        self.decoder = decoder
        self.epsilon = epsilon
        self.count_self = count_self
        self.n_samples = n_samples
        self.n_interp = n_interp
        self.route_radius = route_radius
        self.restarts = restarts
        self.restart_target = restart_target
        self.progress = progress
        self.log_dir = log_dir
        self.config = config

    @property
    def planning_graph(self) -> str:
        """The graph this model plans over: `graph`, else the protocol's (`protocol_options`)."""
        return protocol_options(self.protocol)["graph"] if self.graph is None else self.graph

    @property
    def planning_decoder(self) -> str:
        """The decoder this model decodes with: `decoder`, else the protocol's."""
        return protocol_options(self.protocol)["decoder"] if self.decoder is None else self.decoder

    @property
    def train_config(self) -> TrainConfig:
        """The training config of restart 0: `seed` and the TrainConfig fields given as keywords (checked as it
        is made, `TrainConfig.validate`)."""
        return TrainConfig(seed=self.seed, **self.config)

    def get_params(self) -> dict:
        """The constructor's arguments and every TrainConfig field but the seed (the given ones, else defaults)."""
        defaults = TrainConfig().to_dict()
        defaults.pop("seed")
        return {**super().get_params(), **defaults, **self.config}

    def with_params(self: P, **changes) -> P:
        """The same trained model with other planning options (`PLAN_PARAMS`), without retraining; a new protocol
        brings its own graph and decoder unless they are given too."""
        return super().with_params(**changed_protocol(self.protocol, changes))

    def check_params(self) -> None:
        """CiganError for parameters that cannot go together, naming them (run by fit and by every loader)."""
        graph, _ = check_options(self.protocol, self.graph, self.decoder)
        if self.restarts < 1:
            raise CiganError(f"restarts must be ≥ 1, got {self.restarts}")
        if self.restarts > 1 and not self.domain.has_oracle:
            raise CiganError(f"restarts keep the best model on the dev pairs' feasibility, which "
                             f"{self.domain.name!r} cannot measure (recorded data has no oracle): use 1 restart")
        check_variant(self.protocol, graph, self.train_config.variant)  # train_config checks every field

    @property
    def planning_options(self) -> dict:
        """The `PLAN_PARAMS` with graph and decoder resolved (`planning_graph`, `planning_decoder`): what `save`
        stores, so that a checkpoint plans the same whatever the protocol's defaults become."""
        options = {k: getattr(self, k) for k in self.PLAN_PARAMS}
        return {**options, "graph": self.planning_graph, "decoder": self.planning_decoder}
